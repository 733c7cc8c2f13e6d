//! GitHub issue 7: `demflow run --executor slurm` against a REAL
//! single-node Slurm cluster that each test starts on this machine
//! (`demflow_slurm::LocalCluster`, needs root and
//! `apt-get install -y slurm-wlm munge`), with the import engine and the
//! synthetic results of tests/common.
//!
//! Without Slurm these tests FAIL naming the packages, unless
//! `DEMFLOW_SKIP_SLURM=1`. They run one at a time (the machine's CPUs are
//! the cluster's).

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::*;
use demflow_slurm::LocalCluster;

static SERIAL: Mutex<()> = Mutex::new(());

/// A fresh cluster (`cpus`: its node's CPU count, default this machine's;
/// more than the machine has runs many tiny jobs at once).
fn cluster(cpus: Option<usize>) -> Option<(std::sync::MutexGuard<'static, ()>, LocalCluster)> {
    let guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    match LocalCluster::start_or_skip_with_cpus(cpus) {
        Ok(Some(c)) => Some((guard, c)),
        Ok(None) => {
            eprintln!("DEMFLOW_SKIP_SLURM=1: skipping a Slurm test");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// The test executor settings: poll every 0.5 s (real clusters: 5 s).
const EXECUTOR: &str = "\nexecutor:\n  memory: 200M\n  poll_interval: 0.5\n  submit_window: 0.3\n  marker_grace: 1\n";

fn setup(ws: &Workspace) -> String {
    let mut text = std::fs::read_to_string(ws.campaign()).unwrap();
    text.push_str(EXECUTOR);
    std::fs::write(ws.campaign(), text).unwrap();
    let import = ws.write_import("results.csv", false);
    format!("import:{}", import.display())
}

fn demflow(ws: &Workspace, cluster: &LocalCluster, cache: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(bin());
    c.args(args)
        .arg("--cache")
        .arg(cache)
        .current_dir(ws.dir.path())
        .env("SLURM_CONF", cluster.conf())
        .env_remove("DEMFLOW_IMPORT_DELAY_MS");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// key → output hash of every complete cache entry.
fn entries(cache: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let Ok(shards) = std::fs::read_dir(cache.join("objects")) else { return out };
    for shard in shards.flatten() {
        for e in std::fs::read_dir(shard.path()).unwrap().flatten() {
            let Ok(bytes) = std::fs::read(e.path().join("output.json")) else { continue };
            let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            out.insert(e.file_name().to_string_lossy().into_owned(), v["output_hash"].as_str().unwrap().to_owned());
        }
    }
    out
}

/// Keys of the simulation entries (meta.json kind `sim`).
fn sim_keys(cache: &Path) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (k, _) in entries(cache) {
        let meta = cache.join("objects").join(&k[..2]).join(&k).join("meta.json");
        let m: serde_json::Value = serde_json::from_slice(&std::fs::read(meta).unwrap()).unwrap();
        if m["kind"] == "sim" {
            out.insert(k);
        }
    }
    out
}

#[test]
fn slurm_run_gives_exactly_the_local_results() {
    let Some((_g, cluster)) = cluster(Some(8)) else { return };
    let ws = Workspace::new();
    let engine = setup(&ws);
    let c = ws.campaign().display().to_string();
    let (local, slurm) = (ws.path("cache-local"), ws.path("cache-slurm"));
    let l = json(&demflow(&ws, &cluster, &local, &["run", &c, "friction", "--engine", &engine, "--jobs", "2", "--json"], &[]));
    assert_eq!(l["success"], true);
    let s = json(&demflow(&ws, &cluster, &slurm, &["run", &c, "friction", "--engine", &engine, "--executor", "slurm", "--json"], &[]));
    assert_eq!(s["success"], true, "{s}");
    assert_eq!(s["simulations_ran"], l["simulations_ran"]);
    // Same cache keys, same output hashes (hence the same values).
    assert_eq!(entries(&slurm), entries(&local));
    // Every simulation ran as exactly one Slurm job.
    let sims = sim_keys(&slurm).len();
    assert_eq!(sims, 22);
    let lines = cluster.jobcomp();
    assert_eq!(lines.len(), sims, "{lines:?}");
    assert!(lines.iter().all(|l| l["JobState"] == "COMPLETED"));
    // Nodes that became ready together share an array (how many arrays
    // depends on when the lab nodes finish, so only coalescing is checked).
    let mut per_array: BTreeMap<&String, usize> = BTreeMap::new();
    for l in &lines {
        *per_array.entry(&l["ArrayJobId"]).or_default() += 1;
    }
    assert!(per_array.values().any(|&n| n >= 4), "no array holds several simulations: {per_array:?}");

    // status: all finished.
    let st = json(&demflow(&ws, &cluster, &slurm, &["status", &c, "--engine", &engine, "--json"], &[]));
    assert_eq!(st["counts"]["finished"], 22, "{st}");
    assert_eq!(st["counts"]["failed"], 0, "{st}");
}

#[test]
fn a_failing_simulation_is_reported_with_its_job_and_keep_going_finishes_the_rest() {
    let Some((_g, cluster)) = cluster(Some(8)) else { return };
    let ws = Workspace::new();
    setup(&ws);
    // Drop the first wall-friction result: the engine rejects that request.
    let text = synthetic_import(false);
    let mut dropped = None;
    let kept: Vec<&str> = text
        .lines()
        .filter(|l| {
            let data = !l.starts_with('#') && !l.starts_with("rig,");
            if data && dropped.is_none() {
                dropped = Some(l.to_string());
                return false;
            }
            true
        })
        .collect();
    std::fs::write(ws.path("partial.csv"), kept.join("\n") + "\n").unwrap();
    let engine = format!("import:{}", ws.path("partial.csv").display());
    let c = ws.campaign().display().to_string();
    let cache = ws.path("cache");
    let out = demflow(&ws, &cluster, &cache, &["run", &c, "wall_friction", "--engine", &engine, "--executor", "slurm", "--keep-going", "--json"], &[]);
    assert!(!out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let failed = v["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1, "{v}");
    let err = failed[0]["error"].as_str().unwrap();
    let lines = cluster.jobcomp();
    let bad: Vec<&BTreeMap<String, String>> = lines.iter().filter(|l| l["JobState"] == "FAILED").collect();
    assert_eq!(bad.len(), 1, "{lines:?}");
    let task = format!("{}_{}", bad[0]["ArrayJobId"], bad[0]["ArrayTaskId"]);
    for want in [format!("Slurm job {task}"), "FAILED".into(), "exit code 1".into(), "has no row".into(), ".log".into()] {
        assert!(err.contains(&want), "missing {want:?} in {err}");
    }
    // The other three simulations finished; the fit was skipped.
    assert_eq!(v["simulations_ran"], 3, "{v}");
    assert!(v["skipped"].as_array().unwrap().iter().any(|s| s == "fit/wall_friction"), "{v}");
    assert_eq!(sim_keys(&cache).len(), 3);
    let st = json(&demflow(&ws, &cluster, &cache, &["status", &c, "--engine", &engine, "--json"], &[]));
    assert_eq!(st["counts"]["failed"], 1, "{st}");
}

#[test]
fn a_killed_driver_restarts_and_resubmits_nothing() {
    let Some((_g, cluster)) = cluster(None) else { return };
    let ws = Workspace::new();
    let engine = setup(&ws);
    let c = ws.campaign().display().to_string();
    let cache = ws.path("cache");
    let mut driver = Command::new(bin())
        .args(["run", &c, "wall_friction", "--engine", &engine, "--executor", "slurm", "--cache"])
        .arg(&cache)
        .current_dir(ws.dir.path())
        .env("SLURM_CONF", cluster.conf())
        // Reaches the jobs through sbatch's environment export.
        .env("DEMFLOW_IMPORT_DELAY_MS", "2500")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let records = || -> Vec<PathBuf> {
        let Ok(rd) = std::fs::read_dir(cache.join("jobs")) else { return Vec::new() };
        rd.flatten().map(|e| e.path().join("submitted.json")).filter(|p| p.is_file()).collect()
    };
    let running = || {
        Command::new("squeue")
            .args(["--noheader", "--states=RUNNING", "--format=%i"])
            .env("SLURM_CONF", cluster.conf())
            .output()
            .map(|o| !o.stdout.is_empty())
            .unwrap_or(false)
    };
    let t = Instant::now();
    // 4 simulations of 2.5 s on this node's CPUs: kill once all are
    // submitted (with job ids) and some run.
    while !(records().len() == 4
        && records().iter().all(|p| std::fs::read_to_string(p).unwrap_or_default().contains("\"job_id\": \""))
        && running())
    {
        assert!(t.elapsed() < Duration::from_secs(60), "the driver never submitted its four jobs");
        assert!(driver.try_wait().unwrap().is_none(), "the driver ended before it could be killed");
        std::thread::sleep(Duration::from_millis(50));
    }
    driver.kill().unwrap(); // SIGKILL
    driver.wait().unwrap();
    let before: BTreeMap<PathBuf, String> = records().into_iter().map(|p| (p.clone(), std::fs::read_to_string(&p).unwrap())).collect();
    assert!(cluster.jobcomp().len() < 4, "all jobs finished before the kill; the test proves nothing");

    let rerun = json(&demflow(&ws, &cluster, &cache, &["run", &c, "wall_friction", "--engine", &engine, "--executor", "slurm", "--json"], &[]));
    assert_eq!(rerun["success"], true, "{rerun}");
    // Same records (re-attached, not resubmitted), and the scheduler's own
    // log has one line per simulation.
    let after: BTreeMap<PathBuf, String> = records().into_iter().map(|p| (p.clone(), std::fs::read_to_string(&p).unwrap())).collect();
    assert_eq!(after, before);
    let lines = cluster.jobcomp();
    assert_eq!(lines.len(), 4, "{lines:?}");
    let tasks: BTreeSet<(String, String)> = lines.iter().map(|l| (l["ArrayJobId"].clone(), l["ArrayTaskId"].clone())).collect();
    assert_eq!(tasks.len(), 4);
    assert!(lines.iter().all(|l| l["JobState"] == "COMPLETED"), "{lines:?}");
    // And the result is the local one.
    let local = ws.path("cache-local");
    json(&demflow(&ws, &cluster, &local, &["run", &c, "wall_friction", "--engine", &engine, "--json"], &[]));
    assert_eq!(entries(&cache), entries(&local));
}

/// A one-stage campaign on the EMBEDDED engine, small enough for a test: the
/// adhesion stage alone (the single-clump inclined plane, quick preset), with
/// the wall friction and density given as literature values so nothing
/// upstream needs a granular rig.
const TINY_EMBEDDED: &str = r#"
campaign: tiny-embedded
engine: embedded
seed: 10007
particle:
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}
lab:
  drop_pw:       {kind: drop_test, file: lab/iron-ore/drop_test_particle_wall.csv}
  incline_dry:   {kind: inclined_plane, file: lab/iron-ore/inclined_plane_dry.csv}
  incline_moist: {kind: inclined_plane_moist, file: lab/iron-ore/inclined_plane_moist.csv}
parameters:
  E_particle:  {literature: 1.0e7}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {literature: 0.61}
  e_pw:        {lab: drop_pw.e}
  mu_pw_r:     {lab: incline_dry.mu_r}
  mu_pw_s:     {literature: 0.47}
  mu_pp_s:     {literature: 0.5}
  mu_pp_r:     {literature: 0.5}
  rho_p:       {literature: 3609}
  ed_a:        {stage: adhesion, provisional: 0}
  ed_c:        {literature: 0}
rigs:
  inclined_plane: {preset: quick}
stages:
  - name: adhesion
    calibrates: [ed_a]
    material: moist
    design: {levels: [0, 8000, 16000]}
    responses:
      - {rig: inclined_plane, response: sliding_angle, target: {lab: incline_moist.sliding_angle}}
    fit: {order: 1}
executor:
  memory: 500M
  poll_interval: 0.5
  submit_window: 0.3
  marker_grace: 1
"#;

#[test]
fn embedded_engine_on_slurm_gives_exactly_the_local_results() {
    let Some((_g, cluster)) = cluster(None) else { return };
    let ws = Workspace::new();
    let campaign = ws.path("tiny-embedded.yaml");
    std::fs::write(&campaign, TINY_EMBEDDED).unwrap();
    let c = campaign.display().to_string();
    let (local, slurm) = (ws.path("cache-local"), ws.path("cache-slurm"));
    let l = json(&demflow(&ws, &cluster, &local, &["run", &c, "--jobs", "2", "--json"], &[]));
    assert_eq!(l["success"], true, "{l}");
    let s = json(&demflow(&ws, &cluster, &slurm, &["run", &c, "--executor", "slurm", "--json"], &[]));
    assert_eq!(s["success"], true, "{s}");
    // The embedded engine is deterministic, so the Slurm workers must
    // reproduce the local results bit for bit: same keys, same output hashes.
    assert_eq!(entries(&slurm), entries(&local));
    let sims = sim_keys(&slurm).len();
    assert_eq!(sims, 3);
    let lines = cluster.jobcomp();
    assert_eq!(lines.len(), sims, "{lines:?}");
    assert!(lines.iter().all(|l| l["JobState"] == "COMPLETED"), "{lines:?}");
}
