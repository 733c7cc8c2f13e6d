//! Scheduling: longest critical path first, spare cores to the last
//! runnable expensive nodes, cost records, and the wall-time estimate that
//! simulates the same policy.

use std::collections::BTreeMap;
use std::sync::Mutex;

use demflow_core::*;
use serde_json::{Value, json};

/// Records the order in which nodes start and the threads each was given;
/// burns a little CPU so that its cost record is not zero.
#[derive(Default)]
struct Recorder {
    started: Mutex<Vec<(String, usize)>>,
}

impl Evaluator for Recorder {
    fn evaluate(
        &self,
        node: &NodeSpec,
        _resolved: &BTreeMap<String, Value>,
        _upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        self.started
            .lock()
            .unwrap()
            .push((node.id.clone(), ctx.threads));
        ctx.cost.metric("steps", json!(7));
        // A fixed amount of work (not of wall time: on a loaded machine a
        // wall-time loop may get no CPU at all): ~10–50 ms.
        let mut x = 0u64;
        for _ in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        Ok(Output::value(json!({ "id": node.id, "x": x % 2 })))
    }
}

fn node(id: &str, cost: Cost, deps: &[&str]) -> NodeSpec {
    NodeSpec {
        id: id.into(),
        kind: "k".into(),
        stage: None,
        cost,
        deps: deps.iter().map(|d| d.to_string()).collect(),
        inputs: [("id".to_string(), json!(id))].into_iter().collect(),
        label: String::new(),
    }
}

fn opts(jobs: usize, est: &[(&str, f64)]) -> RunOptions {
    RunOptions {
        jobs,
        estimates: est.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        namespace: "t".into(),
        wait_for_lock: false,
        ..RunOptions::default()
    }
}

#[test]
fn the_longest_critical_path_starts_first() {
    // `short` alone is cheaper than `long`, but `short` leads to `tail`,
    // a chain longer than `long`: short (10) + tail (100) > long (50).
    let g = Graph::new(vec![
        node("long", Cost::Expensive, &[]),
        node("short", Cost::Expensive, &[]),
        node("tail", Cost::Expensive, &["short"]),
        node("other", Cost::Expensive, &[]),
    ])
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let ev = Recorder::default();
    let est = [
        ("long", 50.0),
        ("short", 10.0),
        ("tail", 100.0),
        ("other", 1.0),
    ];
    let r = run(&g, &ev, &cache, &[], &opts(1, &est), &NoopObserver).unwrap();
    assert!(r.success());
    let order: Vec<String> = ev
        .started
        .into_inner()
        .unwrap()
        .into_iter()
        .map(|x| x.0)
        .collect();
    assert_eq!(order, ["short", "tail", "long", "other"]);
}

#[test]
fn a_lone_expensive_node_gets_the_spare_cores_and_a_cost_record() {
    // a → {b, c}: `a` runs alone (2 threads), then b and c share the two
    // cores (1 thread each), then `d`, cheap, gets 1.
    let g = Graph::new(vec![
        node("a", Cost::Expensive, &[]),
        node("b", Cost::Expensive, &["a"]),
        node("c", Cost::Expensive, &["a"]),
        node("d", Cost::Cheap, &["b", "c"]),
    ])
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let ev = Recorder::default();
    let r = run(&g, &ev, &cache, &[], &opts(2, &[]), &NoopObserver).unwrap();
    assert!(r.success());
    let threads: BTreeMap<String, usize> = ev.started.into_inner().unwrap().into_iter().collect();
    assert_eq!(threads["a"], 2);
    assert_eq!((threads["b"], threads["c"], threads["d"]), (1, 1, 1));
    let meta = &r.outputs["a"].meta;
    let cost = meta.cost.as_ref().expect("a cost record");
    assert_eq!(cost.threads, 2);
    assert_eq!(cost.metrics["steps"], json!(7));
    // The node burnt 10–50 ms of CPU on one thread (getrusage counts it to
    // the microsecond), and the split cannot hand a node more CPU time than
    // the process spent while it ran: (0, wall × cores] (+ 20 ms for the
    // bookkeeping around the evaluation).
    assert!(
        cost.cpu_seconds > 0.0 && cost.cpu_seconds <= meta.wall_seconds * 2.0 + 0.02,
        "{cost:?} wall {}",
        meta.wall_seconds
    );
    // The record survives a reload from disk.
    let again = cache.get(&r.outputs["a"].key).unwrap().unwrap();
    assert_eq!(again.meta.cost, meta.cost);
}

#[test]
fn the_wall_estimate_follows_the_executor_policy() {
    let g = [
        node("a", Cost::Expensive, &[]),
        node("b", Cost::Expensive, &["a"]),
        node("c", Cost::Expensive, &["a"]),
        node("fit", Cost::Cheap, &["b", "c"]),
    ];
    let nodes: Vec<&NodeSpec> = g.iter().collect();
    let cpu = [100.0, 40.0, 40.0, 0.0];
    // Perfect scaling: t threads take cpu / t.
    let wall_of = |i: usize, t: usize| cpu[i] / t as f64;
    let two = WallModel {
        jobs: 2,
        fixed_threads: None,
        wall_of: &wall_of,
    };
    // a alone on 2 cores (50 s), then b and c side by side (40 s).
    assert_eq!(estimate_wall(&nodes, &cpu, &two), 90.0);
    let one = WallModel {
        jobs: 1,
        fixed_threads: None,
        wall_of: &wall_of,
    };
    assert_eq!(estimate_wall(&nodes, &cpu, &one), 180.0);
    // A batch system: 10 jobs of 1 CPU at once.
    let slurm = WallModel {
        jobs: 10,
        fixed_threads: Some(1),
        wall_of: &wall_of,
    };
    assert_eq!(estimate_wall(&nodes, &cpu, &slurm), 140.0);
}
