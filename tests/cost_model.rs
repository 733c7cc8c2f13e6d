//! The embedded engine's cost model against real measured runs.
//!
//! `tests/data/quick-costs.json` holds the cost records (CPU seconds,
//! threads, steps, sphere-steps) that `demflow run
//! pipelines/iron-ore-quick.yaml` wrote into its cache's `meta.json` files,
//! with each node's rig or fill, resolved settings, material state,
//! particle model and parameters: measured data, not computed here (the
//! command, the machine and its load are in the file's `source`, and in
//! `docs/PERFORMANCE.md`, "Cost model"). The model is evaluated from those
//! inputs alone, without the history refinement `plan` adds, as it would
//! be before the run.

use std::collections::BTreeMap;

use demflow::cost::CostModel;
use demflow_rigs::EmbeddedEngine;
use serde_json::Value;

fn fixture() -> Value {
    serde_json::from_str(include_str!("data/quick-costs.json")).expect("fixture parses")
}

#[test]
fn the_model_predicts_the_recorded_cpu_time_within_30_percent() {
    let data = fixture();
    let engine = EmbeddedEngine::new();
    let model = CostModel::new(&engine, demflow::default_parameters());
    let nodes = data["nodes"].as_array().expect("nodes");
    assert!(!nodes.is_empty());
    let mut report = Vec::new();
    let mut worst: f64 = 0.0;
    for n in nodes {
        let id = n["id"].as_str().unwrap();
        let kind = n["kind"].as_str().unwrap();
        let inputs: BTreeMap<String, Value> = serde_json::from_value(n["inputs"].clone()).unwrap();
        let params: BTreeMap<String, f64> = serde_json::from_value(n["params"].clone()).unwrap();
        let est = model
            .model(kind, &inputs, &params)
            .unwrap_or_else(|| panic!("{id}: no estimate"));
        let threads = n["threads"].as_u64().unwrap() as f64;
        // The estimate is for one thread; the run used `threads`.
        let predicted = est.cpu_seconds * (1.0 + est.thread_overhead * (threads - 1.0));
        let recorded = n["cpu_seconds"].as_f64().unwrap();
        let ratio = recorded / predicted;
        report.push(format!(
            "{id}: recorded {recorded:.1} s, predicted {predicted:.1} s ({ratio:.2})"
        ));
        eprintln!("{}", report.last().unwrap());
        // Runs under 2 CPU seconds (the single-clump inclined plane) are
        // held to 1 s absolute instead: at that size process start-up,
        // output writing and the clock's granularity are a large share,
        // and no schedule or estimate a user reads depends on them.
        if recorded < 2.0 && predicted < 2.0 {
            assert!(
                (recorded - predicted).abs() <= 1.0,
                "{}",
                report.last().unwrap()
            );
            continue;
        }
        worst = worst.max((ratio - 1.0).abs());
    }
    // The acceptance line: every recorded cost within 30 % of the
    // estimate made before the run.
    assert!(
        worst <= 0.30,
        "worst deviation {worst:.2}:\n{}",
        report.join("\n")
    );
}

#[test]
fn fixed_duration_rigs_predict_their_simulated_time_and_work() {
    // The wall-shear procedure has no settling phase (compress and shear,
    // per load): its simulated time follows from the settings alone, and its
    // sphere count from the ring fill's count formula (fill count /
    // overfill). 1 % covers the rounding of whole steps per phase; 3 % the
    // scraped fill's real packing against the formula's.
    let data = fixture();
    let engine = EmbeddedEngine::new();
    let model = CostModel::new(&engine, demflow::default_parameters());
    let mut seen = 0;
    for n in data["nodes"].as_array().unwrap() {
        if n["inputs"]["rig"] != "wall_shear" {
            continue;
        }
        seen += 1;
        let inputs: BTreeMap<String, Value> = serde_json::from_value(n["inputs"].clone()).unwrap();
        let params: BTreeMap<String, f64> = serde_json::from_value(n["params"].clone()).unwrap();
        let est = model.model("sim", &inputs, &params).unwrap();
        let m = &n["metrics"];
        let sim = m["simulated_seconds"].as_f64().unwrap();
        assert!(
            (est.simulated_seconds() / sim - 1.0).abs() < 0.01,
            "{} vs {sim}",
            est.simulated_seconds()
        );
        let (plain, mesh) = est.sphere_steps();
        let recorded =
            m["sphere_steps_mesh"].as_f64().unwrap() + m["sphere_steps_plain"].as_f64().unwrap();
        assert!(
            ((plain + mesh) / recorded - 1.0).abs() < 0.03,
            "{} vs {recorded}",
            plain + mesh
        );
    }
    assert!(seen > 0, "the fixture has wall-shear runs");
}

/// A cache holding the fixture's records for `ids`, with their recorded
/// CPU seconds multiplied by `slowdown` (a machine that slow).
fn cache_with(ids: &[&str], slowdown: f64) -> (tempfile::TempDir, demflow_core::Cache) {
    let dir = tempfile::tempdir().unwrap();
    let cache = demflow_core::Cache::open(dir.path()).unwrap();
    let data = fixture();
    for (i, id) in ids.iter().enumerate() {
        let n = data["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["id"] == *id)
            .unwrap_or_else(|| panic!("{id} in the fixture"));
        let inputs: BTreeMap<String, Value> = serde_json::from_value(n["inputs"].clone()).unwrap();
        let resolved: BTreeMap<String, Value> = n["params"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (format!("param:{k}"), v.clone()))
            .collect();
        let cost = demflow_core::RunCost {
            cpu_seconds: n["cpu_seconds"].as_f64().unwrap() * slowdown,
            threads: n["threads"].as_u64().unwrap() as usize,
            metrics: Default::default(),
        };
        let key = demflow_core::Key::parse(&format!("{:064x}", i + 1)).unwrap();
        let work = cache.new_work_dir().unwrap();
        cache
            .put(
                &key,
                work,
                &demflow_core::Output {
                    value: serde_json::json!({}),
                    files: vec![],
                },
                demflow_core::NewEntry {
                    node_id: id,
                    kind: n["kind"].as_str().unwrap(),
                    inputs: &inputs,
                    resolved: &resolved,
                    wall_seconds: 1.0,
                    cost: Some(&cost),
                },
            )
            .unwrap();
    }
    (dir, cache)
}

fn spec_of(id: &str) -> (demflow_core::NodeSpec, BTreeMap<String, f64>) {
    let data = fixture();
    let n = data["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == id)
        .unwrap()
        .clone();
    let spec = demflow_core::NodeSpec {
        id: demflow_core::NodeId::from(id),
        kind: n["kind"].as_str().unwrap().into(),
        stage: None,
        cost: demflow_core::Cost::Expensive,
        deps: vec![],
        inputs: serde_json::from_value(n["inputs"].clone()).unwrap(),
        label: id.into(),
    };
    (spec, serde_json::from_value(n["params"].clone()).unwrap())
}

#[test]
fn history_refines_the_same_rig_and_scales_other_rigs_by_the_machine_factor() {
    let engine = EmbeddedEngine::new();
    let shear = [
        "sim/wall_friction/wall_shear/p1",
        "sim/wall_friction/wall_shear/p2",
        "sim/wall_friction/wall_shear/p3",
    ];
    // A machine 1.5× slower than the one the fixture was recorded on.
    let (_d, cache) = cache_with(&shear, 1.5);
    let model = CostModel::new(&engine, demflow::default_parameters()).with_history(&cache);

    // The fourth wall-shear run: same rig and settings, refined by the
    // three records (their recorded / model ratio, ~1.25 × 1.5).
    let (spec, params) = spec_of("sim/wall_friction/wall_shear/p4");
    let c = model.node(&spec, &params).unwrap();
    let h = c.history.unwrap();
    assert!(h.same_rig && h.runs == 3, "{h:?}");
    let recorded = fixture()["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "sim/wall_friction/wall_shear/p4")
        .unwrap()["cpu_seconds"]
        .as_f64()
        .unwrap()
        * 1.5;
    // The four runs differ by < 4 % (11.8–12.2 s): the refined estimate
    // must land within 5 % of the slowed record.
    assert!(
        (c.cpu_seconds / recorded - 1.0).abs() < 0.05,
        "{} vs {recorded}",
        c.cpu_seconds
    );

    // A full pipe has no records of its own: the machine factor applies,
    // and the estimate moves by it.
    let (spec, params) = spec_of("sim/friction/full_pipe/p1");
    let c = model.node(&spec, &params).unwrap();
    let h = c.history.unwrap();
    assert!(!h.same_rig && h.runs == 3, "{h:?}");
    assert!((c.cpu_seconds / c.model_cpu_seconds - h.ratio).abs() < 1e-12);
    assert!(
        h.ratio > 1.5 && h.ratio < 2.2,
        "slowdown 1.5 × the wall shear's own 1.25: {h:?}"
    );

    // Fewer records than MACHINE_FACTOR_MIN_RUNS: no machine factor.
    let (_d2, cache2) = cache_with(&shear[..2], 1.5);
    let model = CostModel::new(&engine, demflow::default_parameters()).with_history(&cache2);
    let c = model.node(&spec, &params).unwrap();
    assert!(c.history.is_none() && c.cpu_seconds == c.model_cpu_seconds);
}
