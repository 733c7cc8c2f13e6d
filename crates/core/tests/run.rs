//! Executor: parallelism, failures, keep-going, resume, observer events.

mod common;

use std::sync::Mutex;

use common::*;
use demflow_core::*;
use serde_json::json;

fn diamond() -> Graph {
    Graph::new(vec![
        node("a", "cat", Cost::Cheap, &[], json!("a")),
        node("b", "cat", Cost::Expensive, &["a"], json!("b")),
        node("c", "cat", Cost::Expensive, &["a"], json!("c")),
        node("d", "cat", Cost::Cheap, &["b", "c"], json!("d")),
    ])
    .unwrap()
}

#[test]
fn diamond_runs_in_parallel_once() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    // b and c become ready together; with 2 jobs they must overlap while
    // each sleeps 300 ms (the other is started as soon as a finishes).
    toy.set_delay("b", 300);
    toy.set_delay("c", 300);
    let events = Mutex::new(Vec::new());
    let obs = |e: RunEvent| events.lock().unwrap().push(e);
    let opts = RunOptions {
        estimates: Default::default(),
        jobs: 2,
        keep_going: false,
        namespace: "t".into(),
        wait_for_lock: false,
    };
    let r = run(&diamond(), &toy, &cache, &[], &opts, &obs).unwrap();
    assert!(r.success(), "{r:?}");
    assert_eq!(ids(&r.ran), ["a", "b", "c", "d"]);
    assert_eq!(
        toy.peak.load(std::sync::atomic::Ordering::SeqCst),
        2,
        "b and c overlapped"
    );
    assert_eq!(r.outputs["d"].value, json!({"out": "|a|b,|a|c|d"}));
    let events = events.into_inner().unwrap();
    let started = events
        .iter()
        .filter(|e| matches!(e, RunEvent::NodeStarted { .. }))
        .count();
    let finished = events
        .iter()
        .filter(|e| matches!(e, RunEvent::NodeFinished { .. }))
        .count();
    assert_eq!((started, finished), (4, 4));
    assert!(
        events
            .iter()
            .any(|e| matches!(e, RunEvent::Progress { id, .. } if id == "b"))
    );
    // d finished last and only after both b and c.
    let pos = |want: &str| {
        events
            .iter()
            .position(|e| matches!(e, RunEvent::NodeFinished { id, .. } if id == want))
            .unwrap()
    };
    let start_d = events
        .iter()
        .position(|e| matches!(e, RunEvent::NodeStarted { id, .. } if id == "d"))
        .unwrap();
    assert!(pos("b") < start_d && pos("c") < start_d);

    // Evaluators are told the key their result is committed under.
    for id in ["a", "b", "c", "d"] {
        assert_eq!(toy.keys.lock().unwrap()[id], r.outputs[id].key, "{id}");
    }

    // Second run: all cached, nothing evaluated again.
    let r = run(&diamond(), &toy, &cache, &[], &opts, &NoopObserver).unwrap();
    assert!(r.ran.is_empty());
    assert_eq!(ids(&r.cached), ["a", "b", "c", "d"]);
    for id in ["a", "b", "c", "d"] {
        assert_eq!(toy.runs(id), 1, "{id}");
    }
    // Committed entries hold their files and provenance.
    let d = &r.outputs["d"];
    assert_eq!(d.meta.node_id, "d");
    assert!(d.dir.starts_with(dir.path().join("objects")));
}

/// a → fail → after; a → x → y (independent branch declared after the failure).
fn with_failure() -> Graph {
    Graph::new(vec![
        node("a", "cat", Cost::Cheap, &[], json!("a")),
        node("fail", "cat", Cost::Expensive, &["a"], json!(7)),
        node("after", "cat", Cost::Cheap, &["fail"], json!("z")),
        node("after2", "cat", Cost::Cheap, &["after"], json!("z")),
        node("x", "cat", Cost::Expensive, &["a"], json!("x")),
        node("y", "cat", Cost::Cheap, &["x"], json!("y")),
    ])
    .unwrap()
}

#[test]
fn failure_stops_without_keep_going_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    toy.set_fail("fail", true);
    let r = run_all(&with_failure(), &toy, &cache, 1, false);
    assert!(!r.success());
    assert_eq!(ids(&r.ran), ["a"]);
    assert_eq!(r.failed.len(), 1);
    let (id, msg) = &r.failed[0];
    assert_eq!(id, "fail");
    // Which node, with what inputs, and why.
    assert!(
        msg.contains("node `fail` (cat) failed: toy failure in fail"),
        "{msg}"
    );
    assert!(msg.contains("because the test said so"), "{msg}");
    assert!(
        msg.contains("inputs: v=7") && msg.contains("resolved: upstream:a="),
        "{msg}"
    );
    assert_eq!(ids(&r.skipped), ["after", "after2"]);
    assert_eq!(ids(&r.not_started), ["x", "y"]);

    // Resume: the finished node is reused, the rest runs once.
    toy.set_fail("fail", false);
    let r = run_all(&with_failure(), &toy, &cache, 1, false);
    assert!(r.success(), "{r:?}");
    assert_eq!(ids(&r.cached), ["a"]);
    assert_eq!(ids(&r.ran), ["fail", "after", "after2", "x", "y"]);
    assert_eq!(toy.runs("a"), 1);
    assert_eq!(toy.runs("fail"), 2, "one failed attempt, one success");
}

#[test]
fn keep_going_runs_everything_independent() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    toy.set_fail("fail", true);
    let r = run_all(&with_failure(), &toy, &cache, 2, true);
    assert_eq!(ids(&r.ran), ["a", "x", "y"]);
    assert_eq!(
        r.failed.iter().map(|f| f.0.as_str()).collect::<Vec<_>>(),
        ["fail"]
    );
    assert_eq!(ids(&r.skipped), ["after", "after2"]);
    assert!(r.not_started.is_empty());
    // The independent branch is committed: a plan now only wants the failed part.
    toy.set_fail("fail", false);
    let p = plan(&with_failure(), &toy, &cache, &[], "t").unwrap();
    let want: Vec<&str> = p.will_run().map(|n| n.id.as_str()).collect();
    assert_eq!(want, ["fail", "after", "after2"]);
}

#[test]
fn panicking_evaluator_is_a_node_failure() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    toy.panic_on.lock().unwrap().insert("b".into());
    let r = run_all(&diamond(), &toy, &cache, 2, true);
    assert_eq!(r.failed.len(), 1);
    assert!(
        r.failed[0].1.contains("evaluator panicked: toy panic in b"),
        "{}",
        r.failed[0].1
    );
    assert_eq!(ids(&r.skipped), ["d"]);
    assert_eq!(ids(&r.ran), ["a", "c"]);
}

#[test]
fn targets_select_upstream_closure() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let opts = RunOptions {
        namespace: "t".into(),
        ..RunOptions::default()
    };
    let r = run(
        &diamond(),
        &toy,
        &cache,
        &["b".into()],
        &opts,
        &NoopObserver,
    )
    .unwrap();
    assert_eq!(ids(&r.ran), ["a", "b"]);
    let err = run(
        &diamond(),
        &toy,
        &cache,
        &["zz".into()],
        &opts,
        &NoopObserver,
    )
    .unwrap_err();
    assert_eq!(err.to_string(), "unknown target `zz`");
}

#[test]
fn bad_output_file_fails_the_node() {
    struct Liar;
    impl Evaluator for Liar {
        fn evaluate(
            &self,
            _node: &NodeSpec,
            _resolved: &std::collections::BTreeMap<String, serde_json::Value>,
            _upstream: &std::collections::BTreeMap<NodeId, &CachedOutput>,
            _ctx: &EvalContext,
        ) -> Result<Output, NodeError> {
            Ok(Output {
                value: json!(1),
                files: vec!["missing.csv".into()],
            })
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let g = Graph::new(vec![node("a", "cat", Cost::Expensive, &[], json!(1))]).unwrap();
    let r = run(
        &g,
        &Liar,
        &cache,
        &[],
        &RunOptions::default(),
        &NoopObserver,
    )
    .unwrap();
    assert_eq!(r.failed.len(), 1);
    assert!(
        r.failed[0].1.contains("missing.csv") && r.failed[0].1.contains("not found"),
        "{}",
        r.failed[0].1
    );
    assert!(cache.keys().unwrap().is_empty());
    assert_eq!(
        std::fs::read_dir(dir.path().join("tmp")).unwrap().count(),
        0,
        "work dir removed"
    );
}

#[test]
fn running_nodes_finish_and_commit_after_a_failure() {
    // a → {b (fails at once), c (slow)} → d; e after c. With 2 jobs, b and c
    // start together; b's failure stops new starts, but c completes and is
    // committed, so a rerun reuses it.
    let g = Graph::new(vec![
        node("a", "cat", Cost::Cheap, &[], json!("a")),
        node("b", "cat", Cost::Expensive, &["a"], json!("b")),
        node("c", "cat", Cost::Expensive, &["a"], json!("c")),
        node("d", "cat", Cost::Cheap, &["b", "c"], json!("d")),
        node("e", "cat", Cost::Cheap, &["c"], json!("e")),
    ])
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    toy.set_fail("b", true);
    // b fails after 200 ms, so c has certainly been started by then.
    toy.set_delay("b", 200);
    toy.set_delay("c", 500);
    let r = run_all(&g, &toy, &cache, 2, false);
    assert_eq!(ids(&r.ran), ["a", "c"]);
    assert_eq!(ids(&r.skipped), ["d"]);
    assert_eq!(ids(&r.not_started), ["e"]);
    assert!(cache.contains(&r.outputs["c"].key));

    toy.set_fail("b", false);
    let r = run_all(&g, &toy, &cache, 2, false);
    assert_eq!(ids(&r.cached), ["a", "c"]);
    assert_eq!(ids(&r.ran), ["b", "d", "e"]);
    assert_eq!(toy.runs("c"), 1);
}

/// Random DAGs with random failures: every node lands in exactly one list,
/// nothing starts before its dependencies finished, nothing downstream of a
/// failure runs, and a rerun without failures runs exactly the rest.
#[test]
fn random_dags_keep_scheduling_invariants() {
    let mut state: u64 = 0x2545_F491_4F6C_DD1D;
    let mut rnd = move |n: u64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state % n
    };
    for round in 0..8 {
        let n = 20;
        let mut nodes = Vec::new();
        for i in 0..n {
            let deps: Vec<String> = (0..i)
                .filter(|_| rnd(6) == 0)
                .map(|j| format!("n{j}"))
                .collect();
            let deps: Vec<&str> = deps.iter().map(String::as_str).collect();
            let cost = if rnd(2) == 0 {
                Cost::Cheap
            } else {
                Cost::Expensive
            };
            nodes.push(node(&format!("n{i}"), "cat", cost, &deps, json!(i)));
        }
        let g = Graph::new(nodes).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path()).unwrap();
        let toy = Toy::new();
        let failing: Vec<String> = (0..n)
            .filter(|_| rnd(8) == 0)
            .map(|i| format!("n{i}"))
            .collect();
        for f in &failing {
            toy.set_fail(f, true);
        }
        let keep_going = round % 2 == 0;
        let events = Mutex::new(Vec::new());
        let obs = |e: RunEvent| events.lock().unwrap().push(e);
        let opts = RunOptions {
            estimates: Default::default(),
            jobs: 1 + round % 3,
            keep_going,
            namespace: "t".into(),
            wait_for_lock: false,
        };
        let r = run(&g, &toy, &cache, &[], &opts, &obs).unwrap();

        let mut all: Vec<&str> = r
            .ran
            .iter()
            .chain(&r.cached)
            .chain(r.failed.iter().map(|f| &f.0))
            .chain(&r.skipped)
            .chain(&r.not_started)
            .map(String::as_str)
            .collect();
        all.sort();
        all.dedup();
        assert_eq!(
            all.len(),
            n,
            "round {round}: every node in exactly one list"
        );
        assert_eq!(
            r.ran.len() + r.cached.len() + r.failed.len() + r.skipped.len() + r.not_started.len(),
            n
        );
        let events = events.into_inner().unwrap();
        let done_at = |id: &str| {
            events
                .iter()
                .position(|e| matches!(e, RunEvent::NodeFinished { id: x, .. } if x == id))
        };
        for (i, e) in events.iter().enumerate() {
            if let RunEvent::NodeStarted { id, .. } = e {
                for d in &g.node(id).unwrap().deps {
                    assert!(
                        done_at(d).is_some_and(|j| j < i),
                        "round {round}: {id} started before {d}"
                    );
                }
            }
        }
        for (f, _) in &r.failed {
            assert!(failing.contains(f));
        }
        for s in &r.skipped {
            // Some transitive dependency failed.
            let mut stack = g.node(s).unwrap().deps.clone();
            let mut hit = false;
            while let Some(d) = stack.pop() {
                hit |= r.failed.iter().any(|f| f.0 == d);
                stack.extend(g.node(&d).unwrap().deps.iter().cloned());
            }
            assert!(hit, "round {round}: {s} skipped without a failed ancestor");
        }
        if keep_going {
            assert!(r.not_started.is_empty());
        }

        for f in &failing {
            toy.set_fail(f, false);
        }
        let before: usize = toy.total_runs();
        let r2 = run(&g, &toy, &cache, &[], &opts, &NoopObserver).unwrap();
        assert!(r2.success());
        let mut cached2 = r2.cached.clone();
        cached2.sort();
        let mut ran1 = r.ran.clone();
        ran1.sort();
        assert_eq!(
            cached2, ran1,
            "round {round}: exactly the finished nodes are reused"
        );
        assert_eq!(toy.total_runs() - before, r2.ran.len());
    }
}
