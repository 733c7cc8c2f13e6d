//! The Slurm executor against a REAL single-node Slurm cluster started by
//! the test (see `demflow_slurm::local_cluster`), with a toy evaluator.
//!
//! This test binary is also the worker and the (killable) driver: a job
//! runs `<this binary> worker_entry --exact --ignored`, which reads the
//! spec path from `DEMFLOW_JOB_SPEC`; the SIGKILL test spawns
//! `<this binary> driver_entry --exact --ignored`.
//!
//! Without Slurm these tests FAIL with the apt line, unless
//! `DEMFLOW_SKIP_SLURM=1`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use demflow_core::{
    Cache, CachedOutput, Cost, EvalContext, Evaluator, Graph, NodeError, NodeId, NodeSpec,
    NoopObserver, Output, RunOptions, RunReport, run,
};
use demflow_slurm::{
    ExecutorConfig, ExecutorKind, JobDir, JobSpec, LocalCluster, SlurmEvaluator, SlurmOptions,
};
use serde_json::{Value, json};

/// Squares `x` (writing `y.txt`), optionally after a sleep, failing, or
/// failing on its first try; `double` reads its dependency's file; `sum`
/// (cheap) adds its dependencies' `y`.
struct Toy;

impl Evaluator for Toy {
    fn evaluate(
        &self,
        node: &NodeSpec,
        _resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let num = |k: &str| node.inputs.get(k).and_then(Value::as_f64).unwrap_or(0.0);
        match node.kind.as_str() {
            "sq" => {
                std::thread::sleep(Duration::from_millis(num("sleep_ms") as u64));
                if node.inputs.get("fail") == Some(&json!(true)) {
                    return Err(NodeError::new(format!("x = {} is unphysical", num("x"))));
                }
                if let Some(dir) = node.inputs.get("flaky").and_then(Value::as_str) {
                    let tried = Path::new(dir).join(format!("{}.tried", node.id.replace('/', "_")));
                    if !tried.exists() {
                        std::fs::write(&tried, b"1").unwrap();
                        return Err(NodeError::new("flaky: first attempt fails"));
                    }
                }
                let y = num("x") * num("x");
                std::fs::write(ctx.work_dir.join("y.txt"), y.to_string())
                    .map_err(|e| NodeError::new(e.to_string()))?;
                Ok(Output {
                    value: json!({ "y": y }),
                    files: vec!["y.txt".into()],
                })
            }
            "double" => {
                let (_, up) = upstream.iter().next().ok_or("double needs a dependency")?;
                let y: f64 = std::fs::read_to_string(up.file("y.txt"))
                    .map_err(|e| NodeError::new(e.to_string()))?
                    .parse()
                    .unwrap();
                Ok(Output::value(json!({ "y": 2.0 * y })))
            }
            "sum" => Ok(Output::value(
                json!({ "y": upstream.values().filter_map(|o| o.value["y"].as_f64()).sum::<f64>() }),
            )),
            k => Err(NodeError::new(format!("unknown kind {k}"))),
        }
    }
}

fn leaf(id: &str, x: f64, extra: &[(&str, Value)]) -> NodeSpec {
    let mut inputs: BTreeMap<String, Value> = BTreeMap::from([("x".to_string(), json!(x))]);
    for (k, v) in extra {
        inputs.insert(k.to_string(), v.clone());
    }
    NodeSpec {
        id: id.into(),
        kind: "sq".into(),
        stage: None,
        cost: Cost::Expensive,
        deps: vec![],
        inputs,
        label: String::new(),
    }
}

fn node(id: &str, kind: &str, cost: Cost, deps: &[&str]) -> NodeSpec {
    NodeSpec {
        id: id.into(),
        kind: kind.into(),
        stage: None,
        cost,
        deps: deps.iter().map(|d| d.to_string()).collect(),
        inputs: BTreeMap::new(),
        label: String::new(),
    }
}

/// `n` sleeping leaves plus a cheap sum (the SIGKILL test's graph).
fn sleepy_graph(n: usize, sleep_ms: u64) -> Graph {
    let mut nodes: Vec<NodeSpec> = (0..n)
        .map(|i| leaf(&format!("s{i}"), i as f64, &[("sleep_ms", json!(sleep_ms))]))
        .collect();
    let ids: Vec<String> = nodes.iter().map(|n| n.id.clone()).collect();
    let refs: Vec<&str> = ids.iter().map(String::as_str).collect();
    nodes.push(node("sum", "sum", Cost::Cheap, &refs));
    Graph::new(nodes).unwrap()
}

fn worker_command() -> Vec<String> {
    let exe = std::env::current_exe().unwrap().display().to_string();
    // `--skip {spec}` only keeps libtest from reading the appended spec
    // path as a test-name filter; the worker reads DEMFLOW_JOB_SPEC.
    [
        exe.as_str(),
        "worker_entry",
        "--exact",
        "--ignored",
        "--nocapture",
        "--test-threads=1",
        "--skip",
        "{spec}",
    ]
    .map(String::from)
    .to_vec()
}

fn fast_config() -> ExecutorConfig {
    // Tests poll every 0.5 s; real clusters use the 5 s default.
    ExecutorConfig {
        kind: ExecutorKind::Slurm,
        poll_interval: 0.5,
        submit_window: 0.5,
        marker_grace: 1.0,
        memory: Some("100M".into()),
        ..Default::default()
    }
}

fn slurm_eval(cluster_conf: &Path, retry: u32) -> SlurmEvaluator<Toy> {
    let opts = SlurmOptions {
        worker_command: worker_command(),
        app: json!({ "toy": true }),
        workdir: None,
        retry,
        cli: demflow_slurm::SlurmCli::new().with_env("SLURM_CONF", cluster_conf),
    };
    SlurmEvaluator::new(Toy, fast_config(), opts).unwrap()
}

fn run_graph<E: Evaluator>(g: &Graph, ev: &E, cache: &Cache, keep_going: bool) -> RunReport {
    let opts = RunOptions {
        estimates: Default::default(),
        jobs: 64,
        keep_going,
        namespace: "toy".into(),
        wait_for_lock: true,
    };
    run(g, ev, cache, &[], &opts, &NoopObserver).unwrap()
}

/// The cluster tests share the machine's 2 CPUs: run them one at a time.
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

fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(
            t.elapsed() < timeout,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Entry point of the jobs (not a test of its own: ignored unless a job
/// runs it with `--ignored`).
#[test]
#[ignore]
fn worker_entry() {
    let Ok(spec_path) = std::env::var("DEMFLOW_JOB_SPEC") else {
        return;
    };
    let spec = JobSpec::load(Path::new(&spec_path)).unwrap();
    let code = match demflow_slurm::execute_job(&spec, &spec.node, &Toy, &|_| {}) {
        Ok(_) => 0,
        Err(e) => {
            eprintln!("worker: {e}");
            1
        }
    };
    std::process::exit(code);
}

/// Entry point of the driver that the SIGKILL test kills.
#[test]
#[ignore]
fn driver_entry() {
    let (Ok(cache), Ok(conf)) = (std::env::var("TOY_CACHE"), std::env::var("TOY_SLURM_CONF"))
    else {
        return;
    };
    let g = sleepy_graph(6, 2500);
    let ev = slurm_eval(Path::new(&conf), 0);
    let report = run_graph(&g, &ev, &Cache::open(cache).unwrap(), false);
    assert!(report.success());
}

/// Waits until the job of `jd` runs; returns its Slurm task id.
fn wait_running(cluster: &LocalCluster, jd: &JobDir, what: &str) -> String {
    let mut task = String::new();
    wait_until(&format!("{what} to run"), Duration::from_secs(30), || {
        let Some(r) = jd.submitted().ok().flatten().filter(|r| r.job_id.is_some()) else {
            return false;
        };
        task = r.task_id();
        let out = Command::new("squeue")
            .args(["--noheader", "--array", "--states=RUNNING", "--format=%i"])
            .env("SLURM_CONF", cluster.conf())
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .any(|l| l.trim() == task)
    });
    task
}

fn values(r: &RunReport) -> BTreeMap<String, (String, Value, String)> {
    r.outputs
        .iter()
        .map(|(id, o)| {
            (
                id.clone(),
                (
                    o.key.as_str().to_owned(),
                    o.value.clone(),
                    o.output_hash.clone(),
                ),
            )
        })
        .collect()
}

#[test]
fn slurm_gives_the_local_results_in_one_array() {
    let Some((_g, cluster)) = cluster(Some(8)) else {
        return;
    };
    let mut nodes: Vec<NodeSpec> = (1..=4)
        .map(|i| leaf(&format!("x{i}"), i as f64, &[("sleep_ms", json!(200))]))
        .collect();
    nodes.push(node("d1", "double", Cost::Expensive, &["x1"]));
    nodes.push(node(
        "sum",
        "sum",
        Cost::Cheap,
        &["x1", "x2", "x3", "x4", "d1"],
    ));
    let g = Graph::new(nodes).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let local = run_graph(
        &g,
        &Toy,
        &Cache::open(tmp.path().join("local")).unwrap(),
        false,
    );
    assert!(local.success());

    let cache = Cache::open(tmp.path().join("slurm")).unwrap();
    let ev = slurm_eval(cluster.conf(), 0);
    let remote = run_graph(&g, &ev, &cache, false);
    assert!(remote.success(), "{:?}", remote.failed);
    assert_eq!(
        values(&remote),
        values(&local),
        "Slurm and local results differ"
    );
    assert_eq!(
        remote.outputs["sum"].value["y"],
        json!(1.0 + 4.0 + 9.0 + 16.0 + 2.0)
    );

    // One line per simulation; the four leaves, ready together, went into
    // one array; d1 (ready later) into another.
    let lines = cluster.jobcomp_settled(5);
    assert_eq!(lines.len(), 5, "{lines:?}");
    assert!(
        lines.iter().all(|l| l["JobState"] == "COMPLETED"),
        "{lines:?}"
    );
    let arrays: BTreeSet<&String> = lines.iter().map(|l| &l["ArrayJobId"]).collect();
    assert_eq!(arrays.len(), 2, "{lines:?}");
    // Each node's record names its task, and its log exists.
    for id in ["x1", "x2", "x3", "x4", "d1"] {
        let jd = JobDir::new(&cache.jobs_dir(), &remote.outputs[id].key);
        let rec = jd.submitted().unwrap().unwrap();
        assert!(rec.log.is_file(), "{}", rec.log.display());
        assert!(jd.marker().unwrap().unwrap().success);
    }

    // Everything is cached now: nothing is submitted again.
    let again = run_graph(&g, &ev, &cache, false);
    assert_eq!(again.cached.len(), 6);
    drop(ev);
    assert_eq!(cluster.jobcomp_settled(5).len(), 5);
}

#[test]
fn failed_and_cancelled_jobs_are_reported_and_keep_going_finishes_the_rest() {
    let Some((_g, cluster)) = cluster(Some(8)) else {
        return;
    };
    let g = Graph::new(vec![
        leaf("ok", 1.0, &[]),
        leaf("bad", 2.0, &[("fail", json!(true))]),
        leaf("long", 3.0, &[("sleep_ms", json!(60_000))]),
        leaf("ok2", 4.0, &[("sleep_ms", json!(300))]),
        node("sum", "sum", Cost::Cheap, &["ok", "bad", "long", "ok2"]),
    ])
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cache = Cache::open(tmp.path()).unwrap();
    let long_key =
        demflow_core::node_key("sq", &g.node("long").unwrap().inputs, &BTreeMap::new()).unwrap();
    let jd = JobDir::new(&cache.jobs_dir(), &long_key);
    let cli = cluster.cli();
    let report = std::thread::scope(|s| {
        let h = s.spawn(|| run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, true));
        // Cancel `long` once it runs.
        let task = wait_running(&cluster, &jd, "`long`");
        cli.cancel(std::slice::from_ref(&task)).unwrap();
        h.join().unwrap()
    });
    let failed: BTreeMap<&str, &str> = report
        .failed
        .iter()
        .map(|(id, e)| (id.as_str(), e.as_str()))
        .collect();
    assert_eq!(failed.len(), 2, "{:?}", report.failed);
    let bad = failed["bad"];
    let bad_rec = JobDir::new(
        &cache.jobs_dir(),
        &demflow_core::node_key("sq", &g.node("bad").unwrap().inputs, &BTreeMap::new()).unwrap(),
    )
    .submitted()
    .unwrap()
    .unwrap();
    for want in [
        format!("Slurm job {}", bad_rec.task_id()),
        "FAILED".into(),
        "exit code 1".into(),
        "x = 2 is unphysical".into(),
        bad_rec.log.display().to_string(),
    ] {
        assert!(bad.contains(&want), "missing {want:?} in {bad}");
    }
    let long = failed["long"];
    let long_rec = jd.submitted().unwrap().unwrap();
    for want in [
        format!("Slurm job {}", long_rec.task_id()),
        "CANCELLED".into(),
        long_rec.log.display().to_string(),
    ] {
        assert!(long.contains(&want), "missing {want:?} in {long}");
    }
    // --keep-going: the healthy simulations finished, the sum was skipped.
    assert!(
        report.ran.contains(&"ok".to_string()) && report.ran.contains(&"ok2".to_string()),
        "{report:?}"
    );
    assert_eq!(report.skipped, vec!["sum".to_string()]);
}

#[test]
fn an_earlier_failure_is_collected_and_retry_resubmits_it() {
    let Some((_g, cluster)) = cluster(None) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let flaky_dir = tmp.path().join("flaky");
    std::fs::create_dir_all(&flaky_dir).unwrap();
    let g = Graph::new(vec![leaf(
        "f",
        5.0,
        &[("flaky", json!(flaky_dir.display().to_string()))],
    )])
    .unwrap();
    let cache = Cache::open(tmp.path().join("cache")).unwrap();

    let first = run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, false);
    assert_eq!(first.failed.len(), 1, "{first:?}");
    assert!(
        first.failed[0].1.contains("flaky: first attempt fails"),
        "{}",
        first.failed[0].1
    );
    assert_eq!(cluster.jobcomp_settled(1).len(), 1);

    // Without --retry the recorded failure is reported, nothing submitted.
    let second = run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, false);
    assert_eq!(second.failed.len(), 1, "{second:?}");
    assert!(
        second.failed[0].1.contains("--retry"),
        "{}",
        second.failed[0].1
    );
    assert_eq!(
        cluster.jobcomp_settled(1).len(),
        1,
        "a recorded failure was resubmitted without --retry"
    );

    // --retry 1 resubmits it once; the second attempt succeeds.
    let third = run_graph(&g, &slurm_eval(cluster.conf(), 1), &cache, false);
    assert!(third.success(), "{:?}", third.failed);
    assert_eq!(third.outputs["f"].value["y"], json!(25.0));
    let states: Vec<String> = cluster
        .jobcomp_settled(2)
        .iter()
        .map(|l| l["JobState"].clone())
        .collect();
    assert_eq!(states, ["FAILED", "COMPLETED"]);
}

#[test]
fn a_killed_driver_restarts_without_resubmitting_anything() {
    let Some((_g, cluster)) = cluster(None) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let cache_dir = tmp.path().join("cache");
    let cache = Cache::open(&cache_dir).unwrap();
    let g = sleepy_graph(6, 2500);
    let keys: Vec<demflow_core::Key> = (0..6)
        .map(|i| {
            demflow_core::node_key(
                "sq",
                &g.node(&format!("s{i}")).unwrap().inputs,
                &BTreeMap::new(),
            )
            .unwrap()
        })
        .collect();
    let dirs: Vec<JobDir> = keys
        .iter()
        .map(|k| JobDir::new(&cache.jobs_dir(), k))
        .collect();

    let mut driver = Command::new(std::env::current_exe().unwrap())
        .args(["driver_entry", "--exact", "--ignored", "--nocapture"])
        .env("TOY_CACHE", &cache_dir)
        .env("TOY_SLURM_CONF", cluster.conf())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once every simulation is submitted and some are running
    // (6 jobs of 2.5 s on this node's CPUs take several waves).
    let cli = cluster.cli();
    wait_until(
        "all six submissions and a running job",
        Duration::from_secs(60),
        || {
            let submitted = dirs.iter().all(|d| {
                d.submitted()
                    .ok()
                    .flatten()
                    .is_some_and(|r| r.job_id.is_some())
            });
            let running = Command::new("squeue")
                .args(["--noheader", "--states=RUNNING", "--format=%i"])
                .env("SLURM_CONF", cluster.conf())
                .output()
                .map(|o| !o.stdout.is_empty())
                .unwrap_or(false);
            submitted && running
        },
    );
    driver.kill().unwrap(); // SIGKILL
    driver.wait().unwrap();
    let before: Vec<_> = dirs
        .iter()
        .map(|d| d.submitted().unwrap().unwrap())
        .collect();
    let queued = cli
        .query(&before.iter().map(|r| r.job_name.clone()).collect(), 0)
        .unwrap()
        .into_iter()
        .filter(|t| t.state.is_active())
        .count();
    assert!(
        queued > 0,
        "every job finished before the driver was restarted; the test proves nothing"
    );
    // `status` sees them from the records plus one query.
    let ids: Vec<(String, Option<demflow_core::Key>)> = keys
        .iter()
        .enumerate()
        .map(|(i, k)| (format!("s{i}"), Some(k.clone())))
        .collect();
    let st = demflow_slurm::status(&cache, &ids, &cli).unwrap();
    let words: Vec<&str> = st.iter().map(|r| r.state.word()).collect();
    assert!(
        words
            .iter()
            .all(|w| ["finished", "running", "queued"].contains(w)),
        "{st:?}"
    );
    assert!(words.iter().any(|w| *w != "finished"), "{st:?}");

    let report = run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, false);
    assert!(report.success(), "{:?}", report.failed);
    assert_eq!(
        report.outputs["sum"].value["y"],
        json!((0..6).map(|i| (i * i) as f64).sum::<f64>())
    );
    // The restarted driver re-attached: every record is the one written
    // before the kill, and the scheduler ran each simulation exactly once.
    for (d, b) in dirs.iter().zip(&before) {
        assert_eq!(&d.submitted().unwrap().unwrap(), b);
    }
    let lines = cluster.jobcomp();
    let tasks: BTreeSet<(String, String)> = lines
        .iter()
        .map(|l| (l["ArrayJobId"].clone(), l["ArrayTaskId"].clone()))
        .collect();
    assert_eq!(lines.len(), 6, "{lines:?}");
    assert_eq!(tasks.len(), 6, "a task ran twice: {lines:?}");
}

#[test]
fn a_record_whose_sbatch_never_got_through_is_submitted_again() {
    let Some((_g, cluster)) = cluster(None) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let cache = Cache::open(tmp.path()).unwrap();
    let g = Graph::new(vec![leaf("a", 7.0, &[])]).unwrap();
    let key = demflow_core::node_key("sq", &g.node("a").unwrap().inputs, &BTreeMap::new()).unwrap();
    let jd = JobDir::new(&cache.jobs_dir(), &key);
    // What a driver killed during `sbatch` leaves: a record without job id
    // whose job name the scheduler never saw.
    jd.write_submitted(&demflow_slurm::SubmissionRecord {
        format: demflow_slurm::records::RECORD_FORMAT,
        job_id: None,
        array_index: 0,
        job_name: "demflow-never-0".into(),
        run_id: "never".into(),
        submitted_unix: 0,
        log: tmp.path().join("none.log"),
        attempt: 0,
    })
    .unwrap();
    let report = run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, false);
    assert!(report.success(), "{:?}", report.failed);
    assert_eq!(report.outputs["a"].value["y"], json!(49.0));
    let rec = jd.submitted().unwrap().unwrap();
    assert!(
        rec.job_id.is_some() && rec.job_name != "demflow-never-0",
        "{rec:?}"
    );
    assert_eq!(cluster.jobcomp_settled(1).len(), 1);
}

/// A worker killed by `scancel` in the middle of its job (issue #16): the
/// node fails as CANCELLED, nothing partial becomes visible in the cache
/// (`cache verify` finds nothing), and the resumed run (with `--retry`)
/// computes only the cancelled node, giving the uninterrupted results.
#[test]
fn a_worker_cancelled_mid_job_leaves_nothing_partial_and_resumes() {
    let Some((_g, cluster)) = cluster(Some(4)) else {
        return;
    };
    let g = Graph::new(vec![
        leaf("a", 2.0, &[]),
        leaf("b", 3.0, &[("sleep_ms", json!(1500))]),
        node("db", "double", Cost::Expensive, &["b"]),
        node("sum", "sum", Cost::Cheap, &["a", "b", "db"]),
    ])
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let local = run_graph(
        &g,
        &Toy,
        &Cache::open(tmp.path().join("local")).unwrap(),
        false,
    );
    assert!(local.success());

    let cache = Cache::open(tmp.path().join("slurm")).unwrap();
    let b_key =
        demflow_core::node_key("sq", &g.node("b").unwrap().inputs, &BTreeMap::new()).unwrap();
    let jd = JobDir::new(&cache.jobs_dir(), &b_key);
    let cli = cluster.cli();
    let first = std::thread::scope(|s| {
        let h = s.spawn(|| run_graph(&g, &slurm_eval(cluster.conf(), 0), &cache, true));
        let task = wait_running(&cluster, &jd, "`b`");
        // Inside its 1.5 s of work.
        std::thread::sleep(Duration::from_millis(300));
        cli.cancel(std::slice::from_ref(&task)).unwrap();
        h.join().unwrap()
    });
    let failed: Vec<&str> = first.failed.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(failed, ["b"], "{:?}", first.failed);
    assert!(
        first.failed[0].1.contains("CANCELLED"),
        "{}",
        first.failed[0].1
    );
    assert!(!cache.contains(&b_key));
    let v = cache.verify().unwrap();
    assert!(v.is_clean(), "{:?}", v.findings);

    let resumed = run_graph(&g, &slurm_eval(cluster.conf(), 1), &cache, false);
    assert!(resumed.success(), "{:?}", resumed.failed);
    assert_eq!(resumed.cached, ["a"]);
    assert_eq!(values(&resumed), values(&local));
    assert!(cache.verify().unwrap().is_clean());
}
