//! Plan reasons, root causes and transparency of unchanged cheap outputs.

mod common;

use std::collections::BTreeMap;

use common::*;
use demflow_core::*;
use serde_json::json;

/// A small campaign-shaped graph. `file_hash` stands for the content hash of
/// the lab file `lab/data.csv`, `par_v` is the parity node's input.
fn campaign(file_hash: &str, par_v: serde_json::Value, sim3_v: i64) -> Graph {
    let mut lab = node("lab", "cat", Cost::Cheap, &[], json!("raw"));
    lab.inputs
        .insert("file:lab/data.csv".into(), json!(file_hash));
    let mut nodes = vec![
        lab,
        node("other_lab", "cat", Cost::Cheap, &[], json!("o")),
        node("fit", "cat", Cost::Cheap, &["lab"], json!("f")),
        node("sim1", "pick", Cost::Expensive, &["fit"], json!(1)),
        node("sim2", "pick", Cost::Expensive, &["fit"], json!(2)),
        node(
            "sim3",
            "cat",
            Cost::Expensive,
            &["other_lab"],
            json!(sim3_v),
        ),
        node("fit2", "cat", Cost::Cheap, &["sim1", "sim2"], json!("g")),
        node("par", "parity", Cost::Cheap, &[], par_v),
        node("after_par", "cat", Cost::Expensive, &["par"], json!("a")),
    ];
    for n in &mut nodes {
        n.stage = Some("s".into());
    }
    Graph::new(nodes).unwrap()
}

fn will_run(p: &Plan) -> Vec<&str> {
    p.will_run().map(|n| n.id.as_str()).collect()
}

#[test]
fn plan_explains_changes_and_stops_at_unchanged_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path().join("cache")).unwrap();
    let toy = Toy::new();

    // Empty cache: everything is new; cheap nodes with known inputs are
    // evaluated so their dependents' keys are exact.
    let g = campaign("h1", json!(1), 3);
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(p.nodes.len(), 9);
    assert!(
        p.nodes
            .iter()
            .all(|n| n.will_run && n.reason == Reason::New),
        "{p:#?}"
    );
    for id in ["lab", "other_lab", "fit", "par"] {
        assert_eq!(toy.plans(id), 1, "{id} evaluated during plan");
        assert!(p.get(id).unwrap().output.is_some());
    }
    assert_eq!(toy.plans("fit2"), 0, "fit2 waits for simulations");
    assert!(
        p.get("sim1").unwrap().key.is_some(),
        "sim key exact: fit was evaluated"
    );
    assert!(p.get("fit2").unwrap().key.is_none());
    assert_eq!(p.get("sim1").unwrap().root_causes, ["new:sim1"]);
    assert_eq!(toy.total_runs(), 0, "plan never runs anything for real");
    assert!(cache.keys().unwrap().is_empty(), "plan writes no entries");

    let r = run_all(&g, &toy, &cache, 1, false);
    assert!(r.success(), "{r:?}");
    assert_eq!(r.ran.len(), 9);
    // The plan's exact keys are the keys run used.
    for n in &p.nodes {
        if let Some(k) = &n.key {
            assert_eq!(&r.outputs[&n.id].key, k, "{}", n.id);
        }
    }

    let plans_before = toy.plan_counts.lock().unwrap().clone();
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert!(p.is_up_to_date(), "{:?}", will_run(&p));
    assert!(
        p.nodes
            .iter()
            .all(|n| n.reason == Reason::Cached && n.root_causes.is_empty())
    );
    assert_eq!(
        *toy.plan_counts.lock().unwrap(),
        plans_before,
        "cached nodes are not re-evaluated"
    );

    // 1 vs 1.0 in an input is the same key.
    let p = plan(&campaign("h1", json!(1.0), 3), &toy, &cache, &[], "t").unwrap();
    assert!(p.is_up_to_date());

    // A changed lab file: that lab node, the fit reading it, the simulations
    // using the fitted value and what follows them, nothing else.
    let g = campaign("h2", json!(1), 3);
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(will_run(&p), ["lab", "fit", "sim1", "sim2", "fit2"]);
    let lab = p.get("lab").unwrap();
    match &lab.reason {
        Reason::InputsChanged {
            changed,
            upstream_changed,
        } => {
            assert_eq!(changed.len(), 1);
            assert_eq!(changed[0].name, "file:lab/data.csv");
            assert_eq!(changed[0].section, Section::Input);
            assert_eq!(changed[0].before, Some(json!("h1")));
            assert_eq!(changed[0].after, Some(json!("h2")));
            assert!(upstream_changed.is_empty());
        }
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(lab.reason.describe(), "file lab/data.csv changed");
    let sim1 = p.get("sim1").unwrap();
    match &sim1.reason {
        Reason::InputsChanged {
            changed,
            upstream_changed,
        } => {
            assert_eq!(changed.len(), 1);
            assert_eq!(changed[0].name, "param:x");
            assert_eq!(changed[0].section, Section::Resolved);
            assert_eq!(upstream_changed, &["fit"]);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(
        sim1.reason
            .describe()
            .starts_with("param:x changed |raw#h1|f → |raw#h2|f"),
        "{}",
        sim1.reason.describe()
    );
    for id in ["lab", "fit", "sim1", "sim2", "fit2"] {
        assert_eq!(
            p.get(id).unwrap().root_causes,
            ["file:lab/data.csv"],
            "{id}"
        );
    }
    match &p.get("fit2").unwrap().reason {
        Reason::UpstreamWillRun { upstream, changed } => {
            assert_eq!(upstream, &["sim1", "sim2"]);
            assert!(changed.is_empty());
        }
        other => panic!("unexpected {other:?}"),
    }
    let before = toy.run_counts.lock().unwrap().clone();
    let r = run_all(&g, &toy, &cache, 2, false);
    assert_eq!(ids(&r.ran), ["lab", "fit", "sim1", "sim2", "fit2"]);
    for (id, n) in before {
        let expect = if r.ran.contains(&id) { n + 1 } else { n };
        assert_eq!(toy.runs(&id), expect, "{id}");
    }

    // A cheap node recomputed with an identical output leaves its downstream
    // cached: 1 and 3 have the same parity.
    let g = campaign("h2", json!(3), 3);
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(will_run(&p), ["par"]);
    assert!(p.get("par").unwrap().output_unchanged);
    assert_eq!(p.get("after_par").unwrap().reason, Reason::Cached);
    let r = run_all(&g, &toy, &cache, 1, false);
    assert_eq!(ids(&r.ran), ["par"]);
    assert_eq!(toy.runs("after_par"), 1);

    // An expensive node's static input: only that node.
    let g = campaign("h2", json!(3), 4);
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(will_run(&p), ["sim3"]);
    assert_eq!(p.get("sim3").unwrap().reason.describe(), "v changed 3 → 4");
    assert_eq!(p.get("sim3").unwrap().root_causes, ["v"]);

    // Default `upstream:<id>` components are described by the dependency,
    // not by its hash: change other_lab's input, sim3 depends on it.
    let mut nodes = g.nodes().to_vec();
    nodes[1].inputs.insert("v".into(), json!("o2"));
    let p2 = plan(&Graph::new(nodes).unwrap(), &toy, &cache, &[], "t").unwrap();
    assert_eq!(
        p2.get("sim3").unwrap().reason.describe(),
        "v changed 3 → 4; output of other_lab changed; upstream output changed: other_lab"
    );
    assert_eq!(p2.get("sim3").unwrap().root_causes, ["v"]);

    // Targets restrict the walk to the upstream closure.
    let p = plan(&g, &toy, &cache, &["sim1".into()], "t").unwrap();
    assert_eq!(
        p.nodes.iter().map(|n| n.id.as_str()).collect::<Vec<_>>(),
        ["lab", "fit", "sim1"]
    );
    assert!(matches!(
        plan(&g, &toy, &cache, &["nope".into()], "t"),
        Err(CoreError::Graph(GraphError::UnknownTarget { .. }))
    ));

    // Another namespace has no manifests: the same cached entries, but
    // changed nodes are simply new there.
    let p = plan(&g, &toy, &cache, &[], "other").unwrap();
    assert_eq!(p.get("sim3").unwrap().reason, Reason::New);
    assert_eq!(p.get("sim1").unwrap().reason, Reason::Cached);
}

#[test]
fn upstream_expensive_change_propagates_root_causes() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    run_all(&campaign("h1", json!(1), 3), &toy, &cache, 1, false);
    // Make sim1 depend on a changed static input via its own input: it is
    // expensive, so fit2's key is unknown and its reason says so.
    let mut nodes: Vec<NodeSpec> = campaign("h1", json!(1), 3).nodes().to_vec();
    nodes
        .iter_mut()
        .find(|n| n.id == "sim1")
        .unwrap()
        .inputs
        .insert("v".into(), json!(10));
    nodes
        .iter_mut()
        .find(|n| n.id == "fit2")
        .unwrap()
        .inputs
        .insert("v".into(), json!("g2"));
    let g = Graph::new(nodes).unwrap();
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(will_run(&p), ["sim1", "fit2"]);
    let fit2 = p.get("fit2").unwrap();
    match &fit2.reason {
        Reason::UpstreamWillRun { upstream, changed } => {
            assert_eq!(upstream, &["sim1"]);
            assert_eq!(changed.len(), 1);
            assert_eq!(changed[0].name, "v");
        }
        other => panic!("unexpected {other:?}"),
    }
    assert_eq!(fit2.root_causes, ["v"]);
    assert!(
        fit2.reason.describe().contains("upstream will run: sim1"),
        "{}",
        fit2.reason.describe()
    );
}

#[test]
fn missing_entry_and_planning_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = campaign("h1", json!(1), 3);
    let r = run_all(&g, &toy, &cache, 1, false);
    std::fs::remove_dir_all(&r.outputs["sim3"].dir).unwrap();
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert_eq!(will_run(&p), ["sim3"]);
    assert_eq!(p.get("sim3").unwrap().reason, Reason::Missing);

    // A cheap node failing while planning stops the plan with its id and inputs.
    toy.set_fail("lab", true);
    let err = plan(&campaign("h9", json!(1), 3), &toy, &cache, &[], "t").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("`lab`")
            && msg.contains("toy failure")
            && msg.contains("file:lab/data.csv=h9"),
        "{msg}"
    );

    // A namespace that is not a safe directory name is hashed into one.
    toy.set_fail("lab", false);
    let p = plan(&g, &toy, &cache, &[], "../x y").unwrap();
    assert_eq!(p.get("sim3").unwrap().reason, Reason::New);
    assert_eq!(cache::namespace_dir("../x y").len(), 35);
    assert_eq!(cache::namespace_dir("iron-ore"), "iron-ore");
}

#[test]
fn plan_scratch_outputs_carry_files() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = Graph::new(vec![
        node("a", "file", Cost::Cheap, &[], json!("x")),
        node("b", "file", Cost::Cheap, &["a"], json!("y")),
    ])
    .unwrap();
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    let b = p.get("b").unwrap().output.as_ref().unwrap();
    assert_eq!(b.files, ["data.txt"]);
    assert_eq!(std::fs::read_to_string(b.file("data.txt")).unwrap(), "|x|y");
    assert!(
        !b.dir.join("scratch.tmp").exists(),
        "unlisted files are discarded"
    );
    assert!(
        !b.dir.starts_with(dir.path()),
        "plan's scratch is outside the cache"
    );
    let r = run_all(&g, &toy, &cache, 1, false);
    assert_eq!(
        r.outputs["b"].output_hash, b.output_hash,
        "plan and run agree on the output hash"
    );
}

/// A planner (cheap) decides which of its slots (declared expensive) are
/// active; inactive slots report `Cost::Cheap` through `Evaluator::cost`.
struct Slots {
    expensive_runs: std::sync::Mutex<Vec<String>>,
}

impl Evaluator for Slots {
    fn resolve(
        &self,
        node: &NodeSpec,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
    ) -> Result<BTreeMap<String, serde_json::Value>, NodeError> {
        let mut r = default_resolve(node, upstream);
        if node.kind == "slot" {
            let i = node.inputs["index"].as_u64().unwrap() as usize;
            let active = upstream["planner"].value["active"][i].as_bool().unwrap();
            r = BTreeMap::from([("active".to_string(), json!(active))]);
        }
        Ok(r)
    }

    fn cost(&self, node: &NodeSpec, resolved: &BTreeMap<String, serde_json::Value>) -> Cost {
        if node.kind == "slot" && resolved["active"] == json!(false) {
            Cost::Cheap
        } else {
            node.cost
        }
    }

    fn evaluate(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, serde_json::Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        Ok(Output::value(match node.kind.as_str() {
            "planner" => json!({ "active": node.inputs["v"] }),
            "slot" if resolved["active"] == json!(false) => json!({ "inactive": true }),
            "slot" => {
                assert!(!ctx.planning, "an active slot is expensive: never evaluated by plan");
                self.expensive_runs.lock().unwrap().push(node.id.clone());
                json!({ "out": node.inputs["index"] })
            }
            _ => json!(upstream.values().filter(|o| o.value.get("out").is_some()).count()),
        }))
    }
}

#[test]
fn inactive_expensive_nodes_are_planned_like_cheap_ones() {
    let slot = |i: u64| {
        let mut n = node(&format!("slot{i}"), "slot", Cost::Expensive, &["planner"], json!(0));
        n.inputs = BTreeMap::from([("index".to_string(), json!(i))]);
        n
    };
    let graph = |active: [bool; 2]| {
        Graph::new(vec![
            node("planner", "planner", Cost::Cheap, &[], json!(active)),
            slot(0),
            slot(1),
            node("sum", "sum", Cost::Cheap, &["slot0", "slot1"], json!(0)),
        ])
        .unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let ev = Slots {
        expensive_runs: Default::default(),
    };
    let g = graph([true, false]);
    let p = plan(&g, &ev, &cache, &[], "t").unwrap();
    // The active slot's output is unknown, the inactive one's is computed.
    assert_eq!(p.get("slot0").unwrap().cost, Cost::Expensive);
    assert!(p.get("slot0").unwrap().output.is_none());
    assert_eq!(p.get("slot1").unwrap().cost, Cost::Cheap);
    assert_eq!(
        p.get("slot1").unwrap().output.as_ref().unwrap().value,
        json!({ "inactive": true })
    );
    // Downstream of the active slot: will run, output unknown until it has.
    let sum = p.get("sum").unwrap();
    assert!(sum.will_run && sum.output.is_none() && sum.key.is_none());
    let opts = RunOptions {
        jobs: 2,
        namespace: "t".into(),
        ..RunOptions::default()
    };
    let report = run(&g, &ev, &cache, &[], &opts, &NoopObserver).unwrap();
    assert_eq!(report.outputs["sum"].value, json!(1));
    assert_eq!(*ev.expensive_runs.lock().unwrap(), vec!["slot0".to_string()]);
    assert!(plan(&g, &ev, &cache, &[], "t").unwrap().is_up_to_date());
    // The planner now leaves both slots unused: plan computes everything,
    // nothing expensive is left to run.
    let g = graph([false, false]);
    let p = plan(&g, &ev, &cache, &[], "t").unwrap();
    assert!(p.will_run().all(|n| n.cost == Cost::Cheap && n.output.is_some()));
    assert_eq!(p.get("sum").unwrap().output.as_ref().unwrap().value, json!(0));
    run(&g, &ev, &cache, &[], &opts, &NoopObserver).unwrap();
    assert_eq!(ev.expensive_runs.lock().unwrap().len(), 1);
}
