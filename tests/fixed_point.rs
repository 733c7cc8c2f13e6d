//! Issue 19, fixed-point iteration of the stages.
//!
//! - In process, on a SYNTHETIC engine (known linear responses plus seeded
//!   noise, not DEM results): stage 1's wall-friction angle depends on the
//!   particle friction that stage 2 calibrates, and stage 2's repose angle
//!   on the wall friction. Over 200 seeded replications (campaign seed and
//!   lab targets drawn per replication) the iteration must converge to the
//!   replication's exact joint solution within its uncertainty, where the
//!   first calibration alone does not; without the coupling it adds no
//!   node and no simulation. The real expansion, evaluator and executor
//!   run; only the engine is synthetic.
//! - Through the CLI on the iron-ore campaign with the import engine (whose
//!   answers depend on the design point only, tests/common/mod.rs): plan,
//!   run, params, a rerun that runs nothing, and the campaign errors.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::in_process::{normal, run_campaign, scratch};
use common::*;
use demflow::campaign;
use demflow::expand::expand;
use demflow_engine_api::{
    Engine, EngineError, FillSpec, MaterialState, ProgressSink, RigSchema, SimOutput, SimRequest,
};
use serde_json::Value;

/// φ_w = A0 + A1·μ_pw,s + A2·μ_pp,s: the wall-shear response leans on the
/// particle friction like the full-size ring of issue 19 (a few degrees
/// per 0.5 of μ_pp,s).
const A: [f64; 3] = [10.0, 25.0, 10.0];
/// Repose angle = B0 + B1·μ_pp,s + B2·μ_pw,s.
const B: [f64; 3] = [20.0, 15.0, 5.0];
/// The true parameters the lab targets are drawn around.
const TRUTH: [f64; 2] = [0.45, 0.62];
/// Seed scatter of one simulation and standard uncertainty of each lab
/// target, degrees.
const NOISE: f64 = 0.3;
const TARGET_U: f64 = 0.3;

fn wall_angle(w: f64, s: f64) -> f64 {
    A[0] + A[1] * w + A[2] * s
}
fn repose(w: f64, s: f64) -> f64 {
    B[0] + B[1] * s + B[2] * w
}

/// The exact joint solution (w, s) for two targets: the fixed point a
/// noise-free calibration reaches.
fn joint_solution(ta: f64, tb: f64) -> (f64, f64) {
    // [A1 A2; B2 B1] (w, s) = (ta − A0, tb − B0)
    let det = A[1] * B[1] - A[2] * B[2];
    let (ra, rb) = (ta - A[0], tb - B[0]);
    ((ra * B[1] - A[2] * rb) / det, (A[1] * rb - B[2] * ra) / det)
}

/// SYNTHETIC engine: the two rigs answer the functions above plus seeded
/// noise drawn, like the import engine's, from the seed, the rig and the
/// design point (so a stage re-run at other provisional values keeps its
/// seed scatter: the difference between rounds is the coupling alone).
struct Coupled {
    /// Whether the wall-shear rig uses μ_pp,s at all.
    coupled: bool,
    /// Seed scatter drawn from every parameter value too (a chaotic run:
    /// every round re-draws it); default: from the seed, rig and design point.
    fresh_noise: bool,
}

impl Engine for Coupled {
    fn name(&self) -> &str {
        "coupled-synthetic"
    }
    fn version(&self) -> String {
        format!("1-{}", self.coupled)
    }
    fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError> {
        demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
    }
    fn validate_settings(&self, _: &str, _: &Value) -> Result<(), EngineError> {
        Ok(())
    }
    fn parameters_used(&self, rig: &str, _: MaterialState) -> Vec<String> {
        let p: &[&str] = match (rig, self.coupled) {
            ("wall_shear", true) => &["mu_pw_s", "mu_pp_s"],
            ("wall_shear", false) => &["mu_pw_s"],
            _ => &["mu_pp_s", "mu_pw_s"],
        };
        p.iter().map(|s| s.to_string()).collect()
    }
    fn fill_for(&self, _: &str, _: &Value, _: MaterialState) -> Option<FillSpec> {
        None
    }
    fn run(
        &self,
        r: &SimRequest,
        _: Option<&Path>,
        _: &Path,
        _: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        let w = r.params["mu_pw_s"];
        let s = if self.coupled || r.rig != "wall_shear" {
            r.params["mu_pp_s"]
        } else {
            0.5
        };
        let point = if self.fresh_noise {
            format!("{:?}", r.params)
        } else {
            format!("{:?}", r.design_point)
        };
        let z = normal("synthetic-noise", &[r.seed], &format!("{}{point}", r.rig));
        let (name, y) = match r.rig.as_str() {
            "wall_shear" => ("wall_friction_angle", wall_angle(w, s)),
            _ => ("repose_angle", repose(w, s)),
        };
        Ok(SimOutput {
            responses: BTreeMap::from([(name.to_string(), y + NOISE * z)]),
            ..SimOutput::default()
        })
    }
}

fn campaign_text(seed: u64, ta: f64, tb: f64, fixed_point: &str) -> String {
    format!(
        "campaign: coupled-{seed}
seed: {seed}
particle:
  spheres:
    - {{center: [0.0, 0.0, 0.0], radius: 1.5e-3}}
parameters:
  mu_pw_s: {{stage: wall_friction}}
  mu_pp_s: {{stage: friction, provisional: 0.5}}
stages:
  - name: wall_friction
    calibrates: [mu_pw_s]
    design: {{levels: [0.2, 0.4, 0.6, 0.8]}}
    responses:
      - {{rig: wall_shear, response: wall_friction_angle, target: {{value: {ta}, uncertainty: {TARGET_U}}}}}
    fit: {{order: 1}}
  - name: friction
    calibrates: [mu_pp_s]
    design: {{levels: [0.3, 0.5, 0.7, 0.9]}}
    responses:
      - {{rig: full_pipe, response: repose_angle, target: {{value: {tb}, uncertainty: {TARGET_U}}}}}
    fit: {{order: 1}}
{fixed_point}"
    )
}

struct Outcome {
    /// The `fixpoint` node's output (absent without an iteration).
    fixpoint: Option<Value>,
    params: Value,
    simulations: usize,
}

fn calibrate(dir: &Path, engine: &Coupled, text: &str) -> Outcome {
    let report = run_campaign(dir, text, engine);
    let simulations = report
        .ran
        .iter()
        .filter(|id| id.starts_with("sim/"))
        .filter(|id| report.outputs[*id].value.get("inactive").is_none())
        .count();
    Outcome {
        fixpoint: report.outputs.get("fixpoint").map(|o| o.value.clone()),
        params: report.outputs["params"].value.clone(),
        simulations,
    }
}

/// |x − x_joint| ≤ 2σ for both calibrated values.
fn within(values: [(f64, f64); 2], joint: (f64, f64)) -> bool {
    let [(w, uw), (s, us)] = values;
    (w - joint.0).abs() <= 2.0 * uw && (s - joint.1).abs() <= 2.0 * us
}

#[test]
fn iteration_converges_to_the_joint_solution_in_200_replications() {
    let dir = scratch();
    let engine = Coupled {
        coupled: true,
        fresh_noise: false,
    };
    let (n, mut ok, mut first_ok, mut converged, mut rounds) = (200, 0, 0, 0, 0);
    let started = std::time::Instant::now();
    for i in 0..n {
        let seed = 20_000 + i as u64;
        // The lab targets of this replication: the true responses plus
        // their standard uncertainty's scatter.
        let ta = wall_angle(TRUTH[0], TRUTH[1]) + TARGET_U * normal("lab", &[seed], "a");
        let tb = repose(TRUTH[0], TRUTH[1]) + TARGET_U * normal("lab", &[seed], "b");
        let joint = joint_solution(ta, tb);
        let text = campaign_text(
            seed,
            ta,
            tb,
            "fixed_point: {max_rounds: 3, tolerance: 0.5}\n",
        );
        let out = calibrate(dir.path(), &engine, &text);
        let fp = out.fixpoint.expect("coupled: the iteration is expanded");
        let p = &out.params["parameters"];
        let value = |name: &str| {
            (
                p[name]["value"].as_f64().unwrap(),
                p[name]["uncertainty"].as_f64().unwrap(),
            )
        };
        let first = |name: &str| {
            let v = &fp["rounds"][0]["values"][name];
            (
                v["value"].as_f64().unwrap(),
                v["uncertainty"].as_f64().unwrap(),
            )
        };
        let conv = fp["converged"] == true;
        converged += conv as usize;
        rounds += fp["rounds_run"].as_u64().unwrap() as usize;
        ok += (conv && within([value("mu_pw_s"), value("mu_pp_s")], joint)) as usize;
        first_ok += within([first("mu_pw_s"), first("mu_pp_s")], joint) as usize;
        // The parameter set carries each round's values.
        assert_eq!(
            p["mu_pw_s"]["fixed_point"]["rounds"]
                .as_array()
                .unwrap()
                .len(),
            fp["rounds_run"].as_u64().unwrap() as usize + 1
        );
    }
    eprintln!(
        "{n} replications: {ok} converged within 2σ of the joint solution, {converged} converged, \
         mean rounds {:.2}; the first calibration alone within 2σ: {first_ok}; {:.1} s",
        rounds as f64 / n as f64,
        started.elapsed().as_secs_f64()
    );
    // Acceptance (issue 19): ≥ 90 %. The first calibration is biased by the
    // provisional μ_pp,s (A2·(0.62 − 0.5)/A1 ≈ 0.05 in μ_pw,s, ~3.5σ), so
    // it must fail here: otherwise this test could not tell iteration from
    // none.
    assert!(ok * 10 >= n * 9, "{ok} of {n}");
    assert!(
        first_ok * 2 < n,
        "first calibration alone: {first_ok} of {n}"
    );
}

#[test]
fn without_coupling_the_iteration_adds_nothing() {
    let dir = scratch();
    let engine = Coupled {
        coupled: false,
        fresh_noise: false,
    };
    let plain = campaign_text(7, 26.0, 31.0, "");
    let with = campaign_text(7, 26.0, 31.0, "fixed_point: {max_rounds: 3}\n");
    let c0 = campaign::parse_str(&plain, &dir.path().join("a.yaml")).unwrap();
    let c1 = campaign::parse_str(&with, &dir.path().join("a.yaml")).unwrap();
    let (x0, x1) = (expand(&c0, &engine).unwrap(), expand(&c1, &engine).unwrap());
    let ids =
        |x: &demflow::expand::Expanded| x.nodes.iter().map(|n| n.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&x0), ids(&x1));
    assert!(x1.fixed_point.is_none() && x1.gates.is_empty());
    assert!(
        x1.warnings.iter().any(|w| w.contains("nothing to iterate")),
        "{:?}",
        x1.warnings
    );
    let out = calibrate(dir.path(), &engine, &with);
    assert_eq!(
        out.simulations, 8,
        "the two 4-level designs and nothing else"
    );
    assert!(out.fixpoint.is_none());
}

#[test]
fn a_round_budget_too_small_says_it_did_not_converge_with_the_last_two_rounds() {
    let dir = scratch();
    let engine = Coupled {
        coupled: true,
        fresh_noise: false,
    };
    let text = campaign_text(
        11,
        wall_angle(0.45, 0.62),
        repose(0.45, 0.62),
        "fixed_point: {max_rounds: 1, tolerance: 0.01}\n",
    );
    let out = calibrate(dir.path(), &engine, &text);
    let fp = out.fixpoint.unwrap();
    assert_eq!(fp["converged"], false, "{fp}");
    assert_eq!(fp["rounds_run"], 1);
    let reason = fp["stop_reason"].as_str().unwrap();
    assert!(
        reason.starts_with("not converged in 1 rounds (rounds 0 → 1:"),
        "{reason}"
    );
    for p in ["mu_pw_s", "mu_pp_s"] {
        let r0 = fp["rounds"][0]["values"][p]["value"].as_f64().unwrap();
        let r1 = fp["rounds"][1]["values"][p]["value"].as_f64().unwrap();
        assert_ne!(r0, r1);
        assert!(reason.contains(p), "{reason}");
    }
    // Round 1 re-ran both stages (8 more runs).
    assert_eq!(out.simulations, 16);
}

/// A round one of whose stages has no solution inside its design range
/// ends the iteration, not the campaign: the first calibration puts
/// μ_pw,s at 0.70 (with the provisional μ_pp,s 0.5) and μ_pp,s at 0.12;
/// with that μ_pp,s round 1's wall-friction target needs μ_pw,s ≈ 0.85,
/// beyond the design's 0.8 (by 0.05, ~4× the seed scatter's 0.3°/25 =
/// 0.012 in μ_pw,s, so no seed reaches it), and the fit refuses to
/// extrapolate. The result keeps round 0's values and says why.
#[test]
fn a_round_without_a_solution_stops_the_iteration_with_the_last_complete_round() {
    let dir = scratch();
    let engine = Coupled {
        coupled: true,
        fresh_noise: false,
    };
    let (w0, s0) = (0.70, 0.12);
    let text = campaign_text(
        13,
        wall_angle(w0, 0.5),
        repose(w0, s0),
        "fixed_point: {max_rounds: 3, tolerance: 0.5}\n",
    )
    .replace("[0.3, 0.5, 0.7, 0.9]", "[0.1, 0.3, 0.5, 0.7]");
    let out = calibrate(dir.path(), &engine, &text);
    let fp = out.fixpoint.unwrap();
    assert_eq!(fp["converged"], false, "{fp}");
    assert_eq!(fp["rounds_run"], 1, "{fp}");
    assert_eq!(fp["final_round"], 0, "{fp}");
    assert_eq!(fp["failed_round"], 1, "{fp}");
    let reason = fp["stop_reason"].as_str().unwrap();
    assert!(
        reason.starts_with("not converged: round 1 could not be completed (`fit/wall_friction@1`"),
        "{reason}"
    );
    assert!(reason.contains("values are round 0's"), "{reason}");
    assert_eq!(fp["rounds"].as_array().unwrap().len(), 2, "{fp}");
    assert!(fp["rounds"][1]["failed"].is_string(), "{fp}");
    // What `plan` shows: round 1 failed with its fit's reason; the rounds
    // after it name the abandoned round instead of repeating its error.
    let c = campaign::parse_str(&text, &dir.path().join("campaign.yaml")).unwrap();
    let x = expand(&c, &engine).unwrap();
    let graph = demflow_core::Graph::new(x.nodes.clone()).unwrap();
    let cache = demflow_core::Cache::open(dir.path().join("cache")).unwrap();
    let ev = demflow::eval::DemflowEvaluator::new(&c, &engine, &x);
    let plan = demflow_core::plan(&graph, &ev, &cache, &["params".to_string()], &c.name).unwrap();
    let view = demflow::fixed_point::plan_view(x.fixed_point.as_ref().unwrap(), &plan);
    let rounds = view["rounds"].as_array().unwrap();
    assert_eq!(rounds[0]["status"], "failed", "{view}");
    assert!(
        rounds[0]["reason"].as_str().unwrap().contains("fit/wall_friction@1"),
        "{view}"
    );
    for r in &rounds[1..] {
        assert_eq!(r["status"], "not run: a round before it failed", "{view}");
        assert_eq!(
            r["reason"], "round 1 was abandoned (its reason is on its line)",
            "{view}"
        );
    }
    // The parameter set is round 0's, to the bit, with its history.
    let p = &out.params["parameters"];
    for name in ["mu_pw_s", "mu_pp_s"] {
        assert_eq!(
            p[name]["value"], fp["rounds"][0]["values"][name]["value"],
            "{name}"
        );
        assert_eq!(p[name]["fixed_point"]["final_round"], 0);
        assert_eq!(p[name]["fixed_point"]["converged"], false);
        assert_eq!(
            p[name]["fixed_point"]["rounds"].as_array().unwrap().len(),
            1
        );
    }
    let w = p["mu_pw_s"]["value"].as_f64().unwrap();
    assert!((w - w0).abs() < 0.05, "round 0's μ_pw,s {w}");
    // Round 0's 8 runs, round 1's 4 wall-shear runs; round 1's friction
    // stage and every later round never ran.
    assert_eq!(out.simulations, 12);
}

/// iron-ore.yaml with the iteration on, import engine (answers by design
/// point only: re-run stages reproduce their fits, so round 1 converges).
#[test]
fn cli_plans_runs_and_reports_rounds_and_a_rerun_runs_nothing() {
    let ws = Workspace::new();
    ws.write_import("results.csv", true);
    edit(
        &ws.campaign(),
        "\nstages:\n",
        "\nfixed_point: {max_rounds: 2, tolerance: 0.5}\n\nstages:\n",
    );
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let eng = ["--engine", "import:results.csv", "--json"];
    let plan = json(&ws.demflow(&[&["plan", c][..], &eng].concat()));
    let fp = &plan["fixed_point"];
    assert_eq!(fp["max_rounds"], 2);
    let stages: Vec<&str> = fp["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert_eq!(
        stages,
        [
            "wall_friction",
            "friction",
            "density",
            "adhesion",
            "cohesion"
        ]
    );
    assert!(
        fp["rounds"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["status"] == "pending")
    );
    assert_eq!(fp["rounds"][0]["pending"], fp["simulations_per_round"]);

    let out = ws.demflow(&[&["run", c][..], &eng].concat());
    let run = json(&out);
    assert_eq!(run["success"], true, "{}", stderr(&out));
    let ran: Vec<&str> = run["ran"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    // Round 1 re-ran the stages whose provisional inputs moved; the density
    // and cohesion runs of round 1 take only values that did not move
    // (the import engine reproduces every fit), so their keys equal the
    // first round's and nothing of them ran.
    assert!(
        ran.iter().any(|id| id.starts_with("sim/wall_friction@1/")),
        "{ran:?}"
    );
    assert!(
        ran.iter().any(|id| id.starts_with("sim/friction@1/")),
        "{ran:?}"
    );
    assert!(
        !ran.iter()
            .any(|id| id.starts_with("sim/density@1/") || id.starts_with("sim/cohesion@1/")),
        "{ran:?}"
    );

    let plan = json(&ws.demflow(&[&["plan", c][..], &eng].concat()));
    let fp = &plan["fixed_point"];
    assert_eq!(fp["rounds"][0]["status"], "runs", "{fp}");
    assert_eq!(fp["rounds"][1]["status"], "not needed", "{fp}");
    assert_eq!(fp["result"]["converged"], true);
    assert_eq!(fp["result"]["rounds_run"], 1);
    assert_eq!(plan["simulations_to_run"], 0);

    let params = json(&ws.demflow(&[&["params", c][..], &eng].concat()));
    let h = &params["parameters"]["mu_pw_s"]["fixed_point"];
    assert_eq!(h["rounds"].as_array().unwrap().len(), 2, "{h}");
    assert_eq!(h["converged"], true);
    assert!(
        params["fixed_point"]["result"]["stop_reason"]
            .as_str()
            .unwrap()
            .starts_with("converged after round 1")
    );
    let text = ws.demflow(&["params", c, "--engine", "import:results.csv"]);
    let text = String::from_utf8_lossy(&text.stdout).to_string();
    assert!(
        text.contains("fixed point (0.5σ): converged after round 1"),
        "{text}"
    );

    let rerun = json(&ws.demflow(&[&["run", c][..], &eng].concat()));
    assert_eq!(rerun["ran"].as_array().unwrap().len(), 0, "{rerun}");

    // The report's stage figures draw the fits whose values the set holds
    // (round 1's), not the first calibration's.
    let out = ws.path("report");
    let r = ws.demflow(&[
        "report",
        c,
        "-o",
        out.to_str().unwrap(),
        "--engine",
        "import:results.csv",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        html.contains("fixed-point round 1 (the values the set holds)"),
        "the stage figures name the round they draw"
    );
}

#[test]
fn fixed_point_errors_name_the_field_and_line() {
    let ws = Workspace::new();
    let c = ws.campaign();
    let cs = c.to_str().unwrap();
    let original = std::fs::read_to_string(&c).unwrap();
    for (text, field, msg) in [
        ("{max_rounds: 0}", "fixed_point.max_rounds", "from 1 to 10"),
        (
            "{max_rounds: 3, tolerance: -1}",
            "fixed_point.tolerance",
            "expected a number > 0",
        ),
        (
            "{max_rounds: 3, tolerence: 0.5}",
            "tolerence",
            "unknown field",
        ),
    ] {
        std::fs::write(
            &c,
            original.replace("\nstages:\n", &format!("\nfixed_point: {text}\nstages:\n")),
        )
        .unwrap();
        let out = ws.demflow(&["plan", cs]);
        let err = stderr(&out);
        assert!(!out.status.success());
        assert!(err.contains(field), "{err}");
        assert!(err.contains(msg), "{err}");
        let line = original[..original.find("\nstages:\n").unwrap()]
            .lines()
            .count()
            + 1;
        assert!(
            err.contains(&format!(":{line}")) || err.contains(&format!("line {line}")),
            "line {line}: {err}"
        );
    }
}

/// Item 4 on the import engine: the coupling sweep's runs are planned as
/// simulations, answered from rows whose response is a known linear
/// function of the swept provisional value, and `plan` reports exactly
/// that slope and the shift it implies.
#[test]
fn coupling_sensitivities_are_planned_and_measured() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    edit(
        &ws.campaign(),
        "\nstages:\n",
        "\ncoupling: {step: 0.1}\n\nstages:\n",
    );
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let eng = ["--engine", "import:results.csv", "--json"];
    let plan = json(&ws.demflow(&[&["plan", c][..], &eng].concat()));
    let couple: Vec<String> = plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n["id"].as_str())
        .filter(|id| id.starts_with("couple/"))
        .map(str::to_string)
        .collect();
    // Wall shear × (μ_pp,s, μ_pp,r, ρ_p), both pipes × ρ_p, the inclined
    // plane × ED_c: two runs each.
    assert!(
        couple.contains(&"couple/wall_friction/wall_shear/mu_pp_s=0.418".to_string()),
        "{couple:?}"
    );
    assert!(
        couple.contains(&"couple/adhesion/inclined_plane/ed_c=0".to_string()),
        "one-sided below 0: {couple:?}"
    );
    assert!(plan["coupling"].is_null(), "not computed before its runs");
    let section = plan["sections"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "coupling")
        .unwrap()
        .clone();
    assert_eq!(
        section["simulations"].as_u64().unwrap() as usize,
        couple.len()
    );

    // Known slopes per swept parameter (response units per unit).
    let slope = |p: &str| match p {
        "mu_pp_s" => 6.0,
        "mu_pp_r" => 4.0,
        "rho_p" => 1e-3,
        _ => 2e-5,
    };
    let header = std::fs::read_to_string(&import).unwrap();
    let cols: Vec<&str> = header
        .lines()
        .find(|l| l.starts_with("rig,"))
        .unwrap()
        .split(',')
        .collect();
    let mut rows = String::new();
    for id in &couple {
        let parts: Vec<&str> = id.split('/').collect();
        let (rig, pv) = (parts[2], parts[3]);
        let (p, v) = pv.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        let response = match rig {
            "wall_shear" => "wall_friction_angle",
            "inclined_plane" => "sliding_angle",
            _ => "repose_angle",
        };
        let line: Vec<String> = cols
            .iter()
            .map(|col| match *col {
                "rig" => rig.to_string(),
                c if c == p => format!("{v}"),
                c if c == response => format!("{}", 20.0 + slope(p) * v),
                _ => String::new(),
            })
            .collect();
        rows.push_str(&line.join(","));
        rows.push('\n');
    }
    std::fs::write(&import, header + &rows).unwrap();

    let out = ws.demflow(&[&["run", c][..], &eng].concat());
    assert_eq!(json(&out)["success"], true, "{}", stderr(&out));
    let plan = json(&ws.demflow(&[&["plan", c][..], &eng].concat()));
    let rows = plan["coupling"].as_array().unwrap();
    assert_eq!(rows.len(), couple.len() / 2);
    let params = json(&ws.demflow(&["params", c, "--engine", "import:results.csv", "--json"]));
    for r in rows {
        let p = r["parameter"].as_str().unwrap();
        let s = r["sensitivity"].as_f64().unwrap();
        // Exact up to rounding: two rows of a linear function.
        assert!((s - slope(p)).abs() <= 1e-9 * slope(p), "{r}");
        let cal = params["parameters"][p]["value"].as_f64().unwrap();
        let prov = r["provisional"].as_f64().unwrap();
        assert_eq!(r["calibrated"].as_f64().unwrap(), cal);
        let shift = r["shift"].as_f64().unwrap();
        assert!(
            (shift - slope(p) * (cal - prov)).abs() <= 1e-9 * shift.abs().max(1e-12),
            "{r}"
        );
    }
    let text = ws.demflow(&["plan", c, "--engine", "import:results.csv"]);
    let text = String::from_utf8_lossy(&text.stdout).to_string();
    assert!(
        text.contains("wall_friction wall_shear wall_friction_angle: d/dmu_pp_s = 6 per unit"),
        "{text}"
    );
}

/// Measurement, not a check (run with `--ignored`): the same 200
/// replications with seed scatter drawn afresh whenever any parameter
/// changes, as in a chaotic DEM run, so every round re-draws the fits'
/// noise. Prints how often the iteration converges and lands within 2σ.
#[test]
#[ignore]
fn fresh_noise_per_round_measurement() {
    let dir = scratch();
    let engine = Coupled {
        coupled: true,
        fresh_noise: true,
    };
    let (n, mut ok, mut converged) = (200, 0, 0);
    for i in 0..n {
        let seed = 20_000 + i as u64;
        let ta = wall_angle(TRUTH[0], TRUTH[1]) + TARGET_U * normal("lab", &[seed], "a");
        let tb = repose(TRUTH[0], TRUTH[1]) + TARGET_U * normal("lab", &[seed], "b");
        let joint = joint_solution(ta, tb);
        let text = campaign_text(
            seed,
            ta,
            tb,
            "fixed_point: {max_rounds: 3, tolerance: 0.5}\n",
        );
        let out = calibrate(dir.path(), &engine, &text);
        let fp = out.fixpoint.unwrap();
        let p = &out.params["parameters"];
        let v = |k: &str| {
            (
                p[k]["value"].as_f64().unwrap(),
                p[k]["uncertainty"].as_f64().unwrap(),
            )
        };
        let conv = fp["converged"] == true;
        converged += conv as usize;
        ok += (conv && within([v("mu_pw_s"), v("mu_pp_s")], joint)) as usize;
    }
    eprintln!(
        "fresh noise per round: {converged} of {n} converged in 3 rounds, {ok} converged within 2σ"
    );
}
