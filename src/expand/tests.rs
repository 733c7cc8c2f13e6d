//! Expansion tests on the iron-ore campaign with a test engine.

use super::*;
use demflow_engine_api::{EngineError, ProgressSink, SimOutput, SimRequest};
use std::path::{Path, PathBuf};

/// An engine whose pipe rigs start from a fill that depends on density
/// and restitution only, and whose bulk density rig ignores wall
/// friction (so we can see keys follow `parameters_used`).
struct FillEngine;

impl Engine for FillEngine {
    fn name(&self) -> &str {
        "fill-test"
    }
    fn version(&self) -> String {
        "1".into()
    }
    fn validate_settings(&self, _: &str, _: &serde_json::Value) -> Result<(), EngineError> {
        Ok(())
    }
    fn rig_schema(&self, rig: &str) -> Result<demflow_engine_api::RigSchema, EngineError> {
        demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
    }
    fn parameters_used(&self, rig: &str, state: MaterialState) -> Vec<String> {
        let all = demflow_engine_api::PARAMETERS
            .iter()
            .filter(|p| state == MaterialState::Moist || !matches!(**p, "ed_a" | "ed_c"))
            .map(|p| p.to_string());
        if rig == "bulk_density" {
            all.filter(|p| p != "mu_pw_s").collect()
        } else {
            all.collect()
        }
    }
    fn fill_for(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        _: MaterialState,
    ) -> Option<FillSpec> {
        matches!(rig, "full_pipe" | "split_pipe").then(|| FillSpec {
            name: "pipe_fill".into(),
            settings: settings.clone(),
            parameters_used: vec!["rho_p".into(), "e_pp".into()],
        })
    }
    fn run(
        &self,
        _: &SimRequest,
        _: Option<&Path>,
        _: &Path,
        _: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        Ok(SimOutput::default())
    }
}

fn campaign(edit: impl Fn(String) -> String) -> Campaign {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines/iron-ore.yaml");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    crate::campaign::parse_str(&text, &path).unwrap()
}

fn sim_params<'a>(x: &'a Expanded, id: &str) -> &'a BTreeMap<String, ParamRef> {
    match &x.info[id] {
        NodeInfo::Sim { params, .. } => params,
        other => panic!("{id}: {other:?}"),
    }
}

#[test]
fn ccd_runs_share_one_fill_keyed_by_its_own_parameters() {
    let c = campaign(|t| t);
    let x = expand(&c, &FillEngine).unwrap();
    let fills: Vec<&NodeSpec> = x
        .nodes
        .iter()
        .filter(|n| n.kind == "fill" && n.stage.as_deref() == Some("friction"))
        .collect();
    // full_pipe and split_pipe have equal settings here, so all 18 runs share it.
    assert_eq!(
        fills.len(),
        1,
        "{:?}",
        fills.iter().map(|n| &n.id).collect::<Vec<_>>()
    );
    let fill = fills[0];
    assert_eq!(fill.id, "fill/friction/pipe_fill");
    match &x.info[&fill.id] {
        NodeInfo::Fill { params, .. } => {
            assert_eq!(
                params.keys().cloned().collect::<Vec<_>>(),
                ["e_pp", "rho_p"]
            );
            // Before the density stage: the provisional density.
            assert_eq!(params["rho_p"], ParamRef::Literal(3609.0));
        }
        other => panic!("{other:?}"),
    }
    let p3 = x
        .nodes
        .iter()
        .find(|n| n.id == "sim/friction/split_pipe/p3")
        .unwrap();
    assert!(p3.deps.contains(&fill.id));
    // Fills of the cohesion stage (moist, after density) are separate nodes.
    assert!(
        x.nodes
            .iter()
            .any(|n| n.id == "fill/cohesion/pipe_fill-moist")
    );
}

#[test]
fn simulations_depend_on_exactly_the_parameters_they_use() {
    let c = campaign(|t| t);
    let x = expand(&c, &FillEngine).unwrap();
    // Stage 2 uses the calibrated wall friction and provisional density.
    let p = sim_params(&x, "sim/friction/full_pipe/p1");
    assert_eq!(
        p["mu_pw_s"],
        ParamRef::Fit {
            node: "fit/wall_friction".into(),
            name: "mu_pw_s".into()
        }
    );
    assert_eq!(p["mu_pp_s"], ParamRef::Literal(0.18));
    assert_eq!(p["rho_p"], ParamRef::Literal(3609.0));
    assert_eq!(
        p["e_pp"],
        ParamRef::Lab {
            node: "lab/drop_pp".into(),
            quantity: "e".into()
        }
    );
    assert!(!p.contains_key("ed_c"), "dry runs do not use cohesion");
    // A sensitivity run at mu_pp_s = 0.1 takes every other calibrated value...
    let s = sim_params(&x, "sens/silo/mu_pp_s=0.1");
    assert_eq!(s["mu_pp_s"], ParamRef::Literal(0.1));
    assert_eq!(
        s["mu_pp_r"],
        ParamRef::Fit {
            node: "fit/friction".into(),
            name: "mu_pp_r".into()
        }
    );
    assert_eq!(
        s["rho_p"],
        ParamRef::Fit {
            node: "fit/density".into(),
            name: "rho_p".into()
        }
    );
    let free_of_wall_friction = |id: &str| {
        let n = x.nodes.iter().find(|n| n.id == id).unwrap();
        assert!(
            !n.deps.contains(&"fit/wall_friction".to_string()),
            "{id}: {:?}",
            n.deps
        );
    };
    // ...and one varying mu_pw_s does not depend on the wall-friction stage at all.
    free_of_wall_friction("sens/silo/mu_pw_s=0.1");
    // The bulk-density rig does not use mu_pw_s on this engine: not a dependency.
    free_of_wall_friction("sim/density/bulk_density/p1");
    assert!(
        x.warnings
            .iter()
            .any(|w| w.contains("varies `mu_pw_s`") && w.contains("bulk_density")),
        "{:?}",
        x.warnings
    );
}

#[test]
fn replicates_get_their_own_nodes_and_seeds() {
    let c = campaign(|t| {
        t.replacen(
            "    design: {levels: [2000, 3000, 4000, 5000]}\n",
            "    design: {levels: [2000, 3000, 4000, 5000]}\n    replicates: 2\n",
            1,
        )
    });
    let x = expand(&c, &FillEngine).unwrap();
    let seed = |id: &str| match &x.info[id] {
        NodeInfo::Sim { seed, .. } => *seed,
        other => panic!("{other:?}"),
    };
    assert_eq!(seed("sim/density/bulk_density/p2.r1"), 10007);
    assert_ne!(seed("sim/density/bulk_density/p2.r2"), 10007);
    assert_eq!(
        seed("sim/density/bulk_density/p2.r2"),
        seed("sim/density/bulk_density/p4.r2")
    );
    assert_eq!(
        x.stages
            .iter()
            .find(|s| s.name == "density")
            .unwrap()
            .simulations,
        8
    );
    match &x.info["fit/density"] {
        NodeInfo::Fit { runs, .. } => assert_eq!(runs[0].len(), 8),
        other => panic!("{other:?}"),
    }
}

#[test]
fn too_few_simulations_warn() {
    let c = campaign(|t| t.replace("levels: [2000, 3000, 4000, 5000]", "levels: [2000, 5000]"));
    let x = expand(&c, &FillEngine).unwrap();
    assert!(
        x.warnings.iter().any(|w| w
            .contains("`density` declares 2 simulations, fewer than the recommended minimum of 3")),
        "{:?}",
        x.warnings
    );
}

#[test]
fn ccd_design_is_generated_and_rounded() {
    let c = campaign(|t| {
        let start = t.find("    design:\n      points:").unwrap();
        let end = t[start..].find("    responses:").unwrap() + start;
        format!(
            "{}    design: {{ccd: {{lower: [0.3, 0.3], upper: [0.9, 0.9], round: 2}}}}\n{}",
            &t[..start],
            &t[end..]
        )
    });
    let s = c.stage("friction").unwrap();
    assert_eq!(s.points.len(), 9);
    for v in [0.18, 0.30, 0.60, 0.90, 1.02] {
        assert!(
            s.points.iter().any(|p| p.contains(&v)),
            "{v} missing from {:?}",
            s.points
        );
    }
}
