//! The report opens in a real browser, offline, and requests nothing.
//!
//! Runs headless Chromium (Debian package `chromium`) on the rendered file.
//! Without Chromium the test fails and says how to install it, unless
//! `DEMFLOW_SKIP_BROWSER=1` is set: a browser check must never pass by not
//! running.
//!
//! How "no network requests" is checked: Chromium writes every request of
//! its network stack to a NetLog (`--log-net-log`). Requests made for a page
//! carry the page's site in their network isolation key, here `file://`;
//! Chromium's own background traffic (update checks, time sync, account
//! lookups, which `--disable-background-networking` does not fully stop)
//! carries another key and is ignored. The detector is itself tested on a
//! control page with one external image, so it cannot pass vacuously. Host
//! resolution is mapped to NOTFOUND, so nothing leaves the machine even if
//! a request is made.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use demflow_report::{figure_ids, write_html};

/// Chromium's path: `$DEMFLOW_CHROMIUM`, else `chromium` or
/// `chromium-browser` in the usual places.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DEMFLOW_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    [
        "/usr/bin/chromium",
        "/usr/bin/chromium-browser",
        "/snap/bin/chromium",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.exists())
}

/// `None` when the browser tests are skipped on purpose; panics (fails the
/// test) when Chromium is missing and the skip was not asked for.
fn browser_or_fail() -> Option<PathBuf> {
    if let Some(p) = chromium() {
        return Some(p);
    }
    if std::env::var("DEMFLOW_SKIP_BROWSER").as_deref() == Ok("1") {
        eprintln!("DEMFLOW_SKIP_BROWSER=1: headless-browser check skipped");
        return None;
    }
    panic!(
        "headless Chromium not found (looked for $DEMFLOW_CHROMIUM, /usr/bin/chromium, \
         /usr/bin/chromium-browser): install it with `apt-get install -y chromium`, \
         or set DEMFLOW_SKIP_BROWSER=1 to skip this check on purpose"
    );
}

/// Runs Chromium headless on `page` with a fresh profile; `extra` adds the
/// mode (`--dump-dom`, `--screenshot=…`). Kills it after 90 s.
fn run_chromium(exe: &Path, profile: &Path, page: &Path, extra: &[String]) -> Output {
    let url = format!("file://{}", page.display());
    let mut cmd = Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(extra)
    .arg(&url)
    .stdin(Stdio::null())
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("start chromium");
    // Read stdout on a thread: a large --dump-dom would otherwise fill the
    // pipe and block the browser.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut stdout, &mut v).ok();
        v
    });
    let err_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut v).ok();
        v
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait chromium") {
            break s;
        }
        if start.elapsed() > Duration::from_secs(90) {
            child.kill().ok();
            panic!("chromium did not finish within 90 s on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output {
        status,
        stdout: out_t.join().unwrap(),
        stderr: err_t.join().unwrap(),
    }
}

/// URLs the page (not the browser itself) asked the network stack for.
fn page_requests(netlog: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(netlog)
        .unwrap_or_else(|e| panic!("read NetLog {}: {e}", netlog.display()));
    // A clean shutdown closes the JSON; be lenient if the tail is missing.
    let v: serde_json::Value = serde_json::from_str(&text)
        .or_else(|_| serde_json::from_str(&format!("{}]}}", text.trim_end().trim_end_matches(','))))
        .unwrap_or_else(|e| panic!("NetLog {} is not JSON: {e}", netlog.display()));
    let start_job = v["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
        .as_u64()
        .expect("NetLog has URL_REQUEST_START_JOB");
    let mut urls = Vec::new();
    for e in v["events"].as_array().expect("NetLog events") {
        if e["type"].as_u64() != Some(start_job) {
            continue;
        }
        let p = &e["params"];
        let nik = p["network_isolation_key"].as_str().unwrap_or("");
        if nik.contains("file://") {
            urls.push(p["url"].as_str().unwrap_or("?").to_string());
        }
    }
    urls
}

#[test]
fn headless_chromium_renders_the_report_offline_without_requests() {
    let Some(exe) = browser_or_fail() else { return };
    let dir = tempfile::tempdir().unwrap();

    // Control: a page with one external image must be caught by the
    // detector, or the real check below would prove nothing.
    let control = dir.path().join("control.html");
    std::fs::write(
        &control,
        r#"<!DOCTYPE html><html><body><p>x</p><img src="https://external.invalid/pixel.png"></body></html>"#,
    )
    .unwrap();
    let netlog = dir.path().join("control.netlog.json");
    let out = run_chromium(
        &exe,
        &dir.path().join("profile-control"),
        &control,
        &[
            "--dump-dom".into(),
            format!("--log-net-log={}", netlog.display()),
        ],
    );
    assert!(out.status.success(), "chromium failed on the control page");
    let reqs = page_requests(&netlog);
    assert!(
        reqs.iter().any(|u| u.contains("external.invalid")),
        "the NetLog detector missed the control page's external image: {reqs:?}"
    );

    for (name, data) in [
        ("full", common::full_report()),
        ("partial", common::partial_report()),
    ] {
        // As `demflow report ... -o DIR` writes it.
        let page = write_html(&dir.path().join(name), &data).unwrap();

        let netlog = dir.path().join(format!("{name}.netlog.json"));
        let out = run_chromium(
            &exe,
            &dir.path().join(format!("profile-{name}")),
            &page,
            &[
                "--dump-dom".into(),
                format!("--log-net-log={}", netlog.display()),
            ],
        );
        assert!(
            out.status.success(),
            "chromium exited with {} on the {name} report: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let dom = String::from_utf8_lossy(&out.stdout);
        let ids = figure_ids(&data);
        for id in ids.all() {
            assert!(
                dom.contains(&format!(r#"id="{id}""#)),
                "{name}: figure {id} not in the DOM"
            );
        }
        // Every figure's SVG survived parsing as an element.
        assert_eq!(
            dom.matches("<svg").count(),
            ids.all().len() - dom.matches(r#"class="plot-error""#).count(),
            "{name}: SVG count"
        );
        let reqs = page_requests(&netlog);
        assert!(
            reqs.is_empty(),
            "{name}: the report made network requests: {reqs:?}"
        );

        // And it paints: a full-page screenshot of real size.
        let png = dir.path().join(format!("{name}.png"));
        let out = run_chromium(
            &exe,
            &dir.path().join(format!("profile-{name}-shot")),
            &page,
            &[
                "--window-size=1400,4000".into(),
                format!("--screenshot={}", png.display()),
            ],
        );
        assert!(out.status.success(), "{name}: screenshot failed");
        let bytes = std::fs::read(&png).expect("screenshot written");
        assert_eq!(&bytes[1..4], b"PNG");
        // A blank 1400×4000 page compresses to a few kB; plots, tables and
        // text make it hundreds.
        assert!(
            bytes.len() > 50_000,
            "{name}: screenshot only {} bytes",
            bytes.len()
        );
    }
}
