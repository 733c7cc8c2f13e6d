//! A run killed with SIGKILL resumes: finished nodes are reused and the
//! cache holds only complete entries. Uses the import engine's test hook
//! `DEMFLOW_IMPORT_DELAY_MS` to make each simulation take a while.

mod common;

use std::time::{Duration, Instant};

use common::*;

#[test]
fn sigkill_midway_then_resume_reuses_finished_nodes() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let engine = format!("import:{}", import.display());
    let campaign = ws.campaign();
    let c = campaign.to_str().unwrap();
    let mut child = ws.spawn_env(
        &["run", c, "cohesion", "--engine", &engine, "--jobs", "2"],
        &[("DEMFLOW_IMPORT_DELAY_MS", "150")],
    );
    // 40 simulations at 150 ms on 2 workers take ~3 s; kill once about a
    // quarter has finished.
    let t = Instant::now();
    while scan_objects(&ws.cache()).0 < 10 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "run made no progress"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "run ended before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let (finished, partial) = scan_objects(&ws.cache());
    assert_eq!(partial, 0, "a partial entry is visible in objects/");
    assert!(finished < 40, "the run finished before the kill");

    let rerun = json(&ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--json"]));
    assert_eq!(rerun["success"], true);
    let cached_sims = rerun["cached"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|id| id.as_str().unwrap().starts_with("sim/"))
        .count();
    assert_eq!(
        cached_sims, finished,
        "every simulation finished before the kill is reused"
    );
    assert_eq!(
        rerun["simulations_ran"].as_u64().unwrap() as usize,
        40 - finished
    );
    let (all, partial) = scan_objects(&ws.cache());
    assert_eq!((all, partial), (40, 0));
    // Stale tmp/ dirs of the killed run are cleaned by the next run's lock.
    let leftovers = std::fs::read_dir(ws.cache().join("tmp"))
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(leftovers, 0, "tmp/ not cleaned");
}

#[test]
fn a_second_run_on_the_same_cache_waits_or_says_who_holds_it() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let engine = format!("import:{}", import.display());
    let campaign = ws.campaign();
    let c = campaign.to_str().unwrap();
    let mut first = ws.spawn_env(
        &["run", c, "cohesion", "--engine", &engine],
        &[("DEMFLOW_IMPORT_DELAY_MS", "100")],
    );
    let t = Instant::now();
    while scan_objects(&ws.cache()).0 < 1 {
        assert!(t.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--no-wait"]);
    assert!(!second.status.success());
    let err = stderr(&second);
    assert!(err.contains("lock") || err.contains("another"), "{err}");
    // Waiting (the default) succeeds once the first run is done, reusing its work.
    let waited = json(&ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--json"]));
    assert!(first.wait().unwrap().success());
    assert_eq!(waited["success"], true);
    assert_eq!(waited["simulations_ran"], 0);
}
