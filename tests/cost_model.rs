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
