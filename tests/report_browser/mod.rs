//! Renders a report in headless Chromium (shared by the report tests).
//!
//! Checks that the browser loads the file without errors, that the DOM it
//! built holds every expected figure with an `<svg>` inside, and that the
//! page made no network request. Chromium contacts Google's update and
//! account services by itself even with `--disable-background-networking`;
//! those hosts are the browser's, not the page's (the report crate's own
//! tests check the HTML has no external `src`/`href`), so they are ignored.
//!
//! Set `DEMFLOW_SKIP_BROWSER=1` to skip the browser part where no Chromium
//! can be installed.

#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

const CHROMIUM: &str = "/usr/bin/chromium";

/// Hosts Chromium itself talks to (update checks, account probes).
const BROWSER_HOSTS: [&str; 4] = ["google.com", "googleapis.com", "gstatic.com", "gvt1.com"];

fn host(url: &str) -> Option<&str> {
    let rest = url.split_once("://")?.1;
    Some(rest.split(['/', ':', '?']).next().unwrap_or(""))
}

/// Whether the browser check is skipped (`DEMFLOW_SKIP_BROWSER=1`).
pub fn skipped() -> bool {
    std::env::var("DEMFLOW_SKIP_BROWSER").is_ok_and(|v| v == "1")
}

/// Loads `html` in headless Chromium; panics unless it renders cleanly with
/// every id in `figures` present as a figure containing an SVG, and every
/// id in `without_plot` present (figures whose data has nothing to draw).
pub fn check_renders(html: &Path, figures: &[String], without_plot: &[String]) {
    if skipped() {
        eprintln!("DEMFLOW_SKIP_BROWSER=1: not rendering {}", html.display());
        return;
    }
    assert!(
        Path::new(CHROMIUM).exists(),
        "{CHROMIUM} not found: install it with `apt-get install -y chromium` \
         (or set DEMFLOW_SKIP_BROWSER=1 to skip the browser check)"
    );
    let profile = tempfile::tempdir().unwrap();
    let netlog = profile.path().join("net.json");
    let url = format!("file://{}", html.canonicalize().unwrap().display());
    let out = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!(
            "--user-data-dir={}",
            profile.path().join("p").display()
        ))
        .arg(format!("--log-net-log={}", netlog.display()))
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .expect("chromium starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "chromium failed ({}): {stderr}",
        out.status
    );
    // Console errors of the page (there is no script, so any is a bug).
    for l in stderr.lines() {
        assert!(
            !(l.contains("CONSOLE")
                || l.contains("Uncaught")
                || l.contains("Failed to load resource")),
            "browser reported a page error: {l}"
        );
    }
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(dom.contains("</html>"), "no DOM dumped: {stderr}");
    for id in figures {
        let at = dom
            .find(&format!("id=\"{id}\""))
            .unwrap_or_else(|| panic!("figure {id} missing from the rendered DOM"));
        let end = dom[at..]
            .find("</figure>")
            .map(|e| at + e)
            .unwrap_or(dom.len());
        assert!(
            dom[at..end].contains("<svg"),
            "figure {id} has no SVG in the DOM"
        );
    }
    for id in without_plot {
        assert!(
            dom.contains(&format!("id=\"{id}\"")),
            "figure {id} missing from the rendered DOM"
        );
    }
    // Requests in the net log: only the file itself, and the browser's own hosts.
    let log = std::fs::read_to_string(&netlog).unwrap_or_default();
    let mut rest = log.as_str();
    while let Some(i) = rest.find("\"url\":\"") {
        rest = &rest[i + 7..];
        let url = &rest[..rest.find('"').unwrap_or(rest.len())];
        if url.starts_with("file://") || url.starts_with("data:") || url.starts_with("about:") {
            continue;
        }
        let h = host(url).unwrap_or(url);
        assert!(
            BROWSER_HOSTS
                .iter()
                .any(|b| h == *b || h.ends_with(&format!(".{b}"))),
            "the page made a network request: {url}"
        );
    }
}
