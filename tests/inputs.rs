//! Input hardening (issue 16, the input half): lab files are hashed and
//! parsed from the same bytes, rig settings and responses are checked
//! against the rig schema for every engine, and malformed or hostile inputs
//! get a diagnostic that names the file and field, never a panic or a hang.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use common::*;
use demflow::campaign;
use demflow::engines::make_engine;
use demflow::eval::DemflowEvaluator;
use demflow::expand::expand;
use demflow_core::{Cache, Graph, RunOptions};

const DROP_PP: &str = "lab/iron-ore/drop_test_particle_particle.csv";

/// The drop test with every rebound 5 mm higher: another e_pp.
fn other_drop_test(ws: &Workspace) -> String {
    let text = std::fs::read_to_string(ws.path(DROP_PP)).unwrap();
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if i == 0 || cells.len() < 3 {
            out.push_str(line);
        } else {
            let rebound: f64 = cells[2].trim().parse().unwrap();
            out.push_str(&format!("{},{},{}", cells[0], cells[1], rebound + 5.0));
        }
        out.push('\n');
    }
    out
}

/// e of a drop-test file's content, as demflow-lab computes it.
fn e_of(content: &str) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("d.csv"), content).unwrap();
    let test: demflow_lab::LabTest =
        serde_json::from_str(r#"{"kind":"drop_test","file":"d.csv"}"#).unwrap();
    demflow_lab::process(&test, dir.path()).unwrap().quantities["e"].value
}

/// Replace `path` with `content` atomically (write a sibling, rename it).
fn swap_in(path: &Path, content: &str, tag: usize) {
    let tmp = path.with_extension(format!("swap{tag}"));
    std::fs::write(&tmp, content).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

fn opts(c: &campaign::Campaign) -> RunOptions {
    RunOptions {
        estimates: Default::default(),
        jobs: 1,
        keep_going: false,
        namespace: c.name.clone(),
        wait_for_lock: true,
    }
}

/// e_pp that `params` reports for the files as they are now: the cached
/// output when the current content's key is cached, else a fresh evaluation
/// (lab nodes are cheap and evaluated while planning).
fn params_e(ws: &Workspace, cache: &Path) -> f64 {
    let out = ws.demflow(&[
        "params",
        ws.campaign().to_str().unwrap(),
        "--json",
        "--cache",
        cache.to_str().unwrap(),
    ]);
    json(&out)["lab"]["drop_pp"]["quantities"]["e"]["value"]
        .as_f64()
        .unwrap()
}

/// Whether `plan` finds `lab/drop_pp` cached for the files as they are now.
fn drop_pp_cached(ws: &Workspace, cache: &Path) -> bool {
    let out = ws.demflow(&[
        "plan",
        ws.campaign().to_str().unwrap(),
        "lab/drop_pp",
        "--json",
        "--cache",
        cache.to_str().unwrap(),
    ]);
    json(&out)["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .any(|n| n["id"] == "lab/drop_pp" && n["will_run"] == false)
}

#[test]
fn a_lab_file_changed_after_planning_is_processed_as_keyed() {
    // The exact fault, without timing: expand (which hashes the file), then
    // replace the file, then evaluate. The node must compute from the bytes
    // its key names, so the cache holds e(A) under key(A).
    let ws = Workspace::new();
    let a = std::fs::read_to_string(ws.path(DROP_PP)).unwrap();
    let b = other_drop_test(&ws);
    let (ea, eb) = (e_of(&a), e_of(&b));
    assert!(
        (ea - eb).abs() > 1e-3,
        "the two versions must differ: {ea} {eb}"
    );

    let c = campaign::load(&ws.campaign()).unwrap();
    let import = ws.write_import("results.csv", true);
    let engine = make_engine(&format!("import:{}", import.display()), Path::new(".")).unwrap();
    let x = expand(&c, engine.as_ref()).unwrap();
    let graph = Graph::new(x.nodes.clone()).unwrap();
    let cache = Cache::open(ws.cache()).unwrap();
    let ev = DemflowEvaluator::new(&c, engine.as_ref(), &x);

    swap_in(&ws.path(DROP_PP), &b, 0);
    let target = vec!["lab/drop_pp".to_string()];
    let report = demflow_core::run(
        &graph,
        &ev,
        &cache,
        &target,
        &opts(&c),
        &demflow_core::NoopObserver,
    )
    .unwrap();
    assert!(report.success(), "{:?}", report.failed);
    let stored = report.outputs["lab/drop_pp"].value["quantities"]["e"]["value"]
        .as_f64()
        .unwrap();
    assert_eq!(stored, ea, "evaluated from other bytes than its key names");

    // Planning again with the expansion that keyed version A finds it
    // cached with A's value; the file as it is now (B) gets its own key.
    let plan = demflow_core::plan(&graph, &ev, &cache, &target, &c.name).unwrap();
    let node = plan.get("lab/drop_pp").unwrap();
    assert!(!node.will_run);
    assert_eq!(
        node.output.as_ref().unwrap().value["quantities"]["e"]["value"].as_f64(),
        Some(ea)
    );
    assert!(!drop_pp_cached(&ws, &ws.cache()));
    assert_eq!(params_e(&ws, &ws.cache()), eb);
    swap_in(&ws.path(DROP_PP), &a, 0);
    assert!(drop_pp_cached(&ws, &ws.cache()));
    assert_eq!(params_e(&ws, &ws.cache()), ea);
}

#[test]
fn a_lab_file_swapped_while_runs_start_never_poisons_a_cache() {
    // The reported fault: a drop-test CSV swapped between two versions
    // (atomic rename) while runs start. Each run has its own cache; after
    // the swapping stops, every cache must report, for either version in
    // place, that version's e_pp (cached or freshly computed), never the
    // other's.
    const RUNS: usize = 20;
    let ws = Workspace::new();
    let a = std::fs::read_to_string(ws.path(DROP_PP)).unwrap();
    let b = other_drop_test(&ws);
    let (ea, eb) = (e_of(&a), e_of(&b));
    let import = ws.write_import("results.csv", true);
    let engine = format!("import:{}", import.display());

    let stop = Arc::new(AtomicBool::new(false));
    let swapper = {
        let (stop, path, a, b) = (stop.clone(), ws.path(DROP_PP), a.clone(), b.clone());
        std::thread::spawn(move || {
            let mut i = 0;
            while !stop.load(Ordering::Relaxed) {
                swap_in(&path, if i % 2 == 0 { &b } else { &a }, 1);
                i += 1;
                std::thread::sleep(Duration::from_micros(300));
            }
            swap_in(&path, &a, 1);
        })
    };
    let caches: Vec<PathBuf> = (0..RUNS).map(|i| ws.path(&format!("cache{i}"))).collect();
    for pair in caches.chunks(2) {
        let children: Vec<_> = pair
            .iter()
            .map(|cache| {
                Command::new(bin())
                    .args([
                        "run",
                        ws.campaign().to_str().unwrap(),
                        "lab/drop_pp",
                        "--engine",
                        &engine,
                        "--cache",
                        cache.to_str().unwrap(),
                    ])
                    .current_dir(ws.dir.path())
                    .env_remove("DEMFLOW_IMPORT_DELAY_MS")
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for ch in children {
            let out = ch.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    stop.store(true, Ordering::Relaxed);
    swapper.join().unwrap();

    // Plan each cache in-process (cheap) with each version in place.
    let mut poisoned = Vec::new();
    for (content, e) in [(&a, ea), (&b, eb)] {
        swap_in(&ws.path(DROP_PP), content, 2);
        let c = campaign::load(&ws.campaign()).unwrap();
        let engine = make_engine(&engine, Path::new(".")).unwrap();
        let x = expand(&c, engine.as_ref()).unwrap();
        let graph = Graph::new(x.nodes.clone()).unwrap();
        let ev = DemflowEvaluator::new(&c, engine.as_ref(), &x);
        for cache in &caches {
            let cache_dir = cache;
            let cache = Cache::open(cache).unwrap();
            let plan =
                demflow_core::plan(&graph, &ev, &cache, &["lab/drop_pp".into()], &c.name).unwrap();
            let got = plan
                .get("lab/drop_pp")
                .unwrap()
                .output
                .as_ref()
                .unwrap()
                .value["quantities"]["e"]["value"]
                .as_f64()
                .unwrap();
            if got != e {
                poisoned.push(format!("{}: {got} instead of {e}", cache_dir.display()));
            }
        }
    }
    assert!(poisoned.is_empty(), "poisoned caches: {poisoned:#?}");
}

/// Where an edit goes: the campaign or the import file.
#[derive(Clone, Copy)]
enum In {
    Campaign,
    Import,
}

/// `plan` with the import engine after one edit; (success, stderr).
fn plan_import_after(what: In, from: &str, to: &str) -> (bool, String) {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    match what {
        In::Campaign => edit(&ws.campaign(), from, to),
        In::Import => edit(&import, from, to),
    }
    let out = ws.demflow(&[
        "plan",
        ws.campaign().to_str().unwrap(),
        "--engine",
        &format!("import:{}", import.display()),
    ]);
    (out.status.success(), stderr(&out))
}

/// Each edit must fail `plan` with a message holding every expected part.
fn plan_fails_naming(cases: &[(In, &str, &str, &[&str])]) {
    for (what, from, to, parts) in cases {
        let (ok, err) = plan_import_after(*what, from, to);
        assert!(!ok, "`{to}` was accepted");
        for p in *parts {
            assert!(err.contains(p), "`{to}`: the error lacks {p:?}:\n{err}");
        }
    }
}

#[test]
fn an_unknown_setting_is_an_error_for_the_import_engine_in_the_campaign() {
    // Before: the typo silently matched the small-container row.
    plan_fails_naming(&[
        (
            In::Campaign,
            "settings: {container: large}",
            "settings: {contaner: large}",
            &[
                "iron-ore.yaml",
                "verification.bulk_large.settings.contaner",
                "container, ",
                "cup_segments",
            ],
        ),
        // A value outside the schema, and a base setting, likewise.
        (
            In::Campaign,
            "settings: {container: large}",
            "settings: {container: huge}",
            &["verification.bulk_large.settings.container", "small, large"],
        ),
        (
            In::Campaign,
            "  silo:           {preset: full}",
            "  silo:           {preset: fast}",
            &["rigs.silo.preset", "full, quick"],
        ),
    ]);
}

#[test]
fn an_unknown_setting_column_in_the_import_file_is_an_error() {
    plan_fails_naming(&[
        (
            In::Import,
            "settings.container",
            "settings.contaner",
            &["results.csv:1", "settings.contaner", "container"],
        ),
        // A cell that is not a value of the setting names its line.
        (
            In::Import,
            "dry,large,",
            "dry,huge,",
            &["results.csv:", "huge", "small, large"],
        ),
        // A campaign setting that the file has no column for cannot be told
        // apart: before, it silently matched the row computed without it.
        (
            In::Campaign,
            "settings: {container: large}",
            "settings: {container: large, scale: 0.5}",
            &[
                "verification.bulk_large.settings",
                "no column `settings.scale`",
            ],
        ),
    ]);
}

#[test]
fn a_response_the_rig_does_not_report_fails_at_plan() {
    // Before: accepted by plan, failing only after the simulations ran.
    let from = "- {rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}";
    let to = "- {rig: wall_shear, response: mass_flow_rate, target: {lab: wall_shear.wall_friction_angle}}";
    let parts = [
        "stages.wall_friction.responses[0].response",
        "mass_flow_rate",
        "it reports: wall_friction_angle",
    ];
    plan_fails_naming(&[(In::Campaign, from, to, &parts)]);
    // The embedded engine (the campaign's own) declares the same.
    let ws = Workspace::new();
    edit(&ws.campaign(), from, to);
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    assert!(!out.status.success());
    for p in parts {
        assert!(stderr(&out).contains(p), "{}", stderr(&out));
    }
}

#[test]
fn a_parse_error_past_column_65535_renders() {
    // One-line JSON (valid YAML): a wrong type ~70 000 columns in.
    let ws = Workspace::new();
    let pad = "x".repeat(70_000);
    let text = format!(
        r#"{{"campaign": "long", "engine": "embedded", "parameters": {{"e_pp": {{"note": "{pad}", "literature": "high"}}}}, "particle": {{"spheres": []}}}}"#
    );
    let path = ws.path("long.json");
    std::fs::write(&path, text).unwrap();
    let out = ws.demflow(&["plan", path.to_str().unwrap()]);
    let err = stderr(&out);
    // 2: an invalid campaign, as for every other one (before: 101, a panic
    // inside the diagnostic renderer).
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("long.json:1:") && err.contains("parameters.e_pp.literature"),
        "{err}"
    );
    assert!(err.contains("the line is cut"), "{err}");
    // The snippet is cut, not the whole 70 kB line.
    assert!(err.len() < 10_000, "{} bytes of diagnostic", err.len());
}

#[test]
fn a_bad_import_delay_is_an_error() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    let out = ws.demflow_env(
        &[
            "plan",
            ws.campaign().to_str().unwrap(),
            "--engine",
            &format!("import:{}", import.display()),
        ],
        &[("DEMFLOW_IMPORT_DELAY_MS", "abc")],
    );
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("DEMFLOW_IMPORT_DELAY_MS") && err.contains("abc"),
        "{err}"
    );
}

#[test]
fn a_duplicate_lab_column_is_an_error() {
    let ws = Workspace::new();
    let path = ws.path(DROP_PP);
    let text = std::fs::read_to_string(&path).unwrap();
    let header = text.lines().next().unwrap().to_string();
    // Rename the first column to the name of the rebound column.
    let cols: Vec<&str> = header.split(',').collect();
    let dup = format!("{},{}", cols[2], cols[1..].join(","));
    edit(&path, &header, &dup);
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("drop_test_particle_particle.csv")
            && err.contains(&format!("`{}` appears twice", cols[2])),
        "{err}"
    );
}

#[test]
fn a_lab_file_that_is_a_device_is_refused_promptly() {
    let ws = Workspace::new();
    edit(&ws.campaign(), DROP_PP, "/dev/zero");
    let mut child = Command::new(bin())
        .args(["plan", ws.campaign().to_str().unwrap()])
        .current_dir(ws.dir.path())
        .env("DEMFLOW_CACHE", ws.cache())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    // Before the fix this read never ended; a plan takes well under a second.
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("plan with a lab file on /dev/zero did not finish in 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/dev/zero")
            && err.contains("not a regular file")
            && err.contains("lab.drop_pp"),
        "{err}"
    );
}

#[test]
fn a_nan_target_says_a_target_must_be_finite() {
    let ws = Workspace::new();
    edit(
        &ws.campaign(),
        "target: {lab: bulk_small.bulk_density}}\n    fit",
        "target: {value: .nan}}\n    fit",
    );
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("stages.density.responses[0].target.value")
            && err.contains("a target must be a finite number")
            && !err.contains("exactly one of"),
        "{err}"
    );
}

#[test]
fn a_wrong_type_names_the_dotted_field() {
    let ws = Workspace::new();
    edit(
        &ws.campaign(),
        "levels: [2000, 3000, 4000, 5000]",
        "levels: [2000, abc, 4000, 5000]",
    );
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("stages[2].design.levels[1]"), "{err}");
}
