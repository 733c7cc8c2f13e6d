//! Issue 14, multi-fidelity stages (`fidelity: {design, correct, points}`).
//!
//! - In process, on a SYNTHETIC engine (known responses plus seeded noise,
//!   not DEM results): the `quick` preset answers 0.9 × the `full` response
//!   − 60 kg/m³ (a cheap rig biased in offset and scale, like the issue's
//!   "× 0.9 − 3°"). Over 200 seeded replications the corrected stage must
//!   contain the full-fidelity answer in its 95 % interval in ≥ 90 %, where
//!   the quick design alone must not. The real validation, expansion,
//!   evaluator and executor run; only the engine is synthetic.
//! - The expansion: the correction runs are a chain of slots, each placed
//!   by the fit before it, at the expensive preset; a rerun runs nothing.
//! - The campaign errors, and `plan` on `pipelines/iron-ore-multifidelity.yaml`
//!   (embedded engine, nothing runs): both fidelities' counts and costs.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::in_process::{normal, run_campaign, scratch};
use common::*;
use demflow::campaign;
use demflow::expand::{NodeInfo, expand};
use demflow_engine_api::{
    Engine, EngineError, FillSpec, MaterialState, ProgressSink, RigSchema, SimOutput, SimRequest,
};
use serde_json::Value;

/// Packing of the full cup: bulk density = PACKING × ρ_p.
const PACKING: f64 = 0.5;
/// The quick cup's response: SCALE × full − OFFSET.
const SCALE: f64 = 0.9;
const OFFSET: f64 = 60.0;
/// Seed scatter of one run (kg/m³) at each preset, and the lab target's
/// standard uncertainty.
const NOISE_FULL: f64 = 6.0;
const NOISE_QUICK: f64 = 10.0;
const TARGET_U: f64 = 10.0;
/// The particle density the lab targets are drawn around.
const TRUTH: f64 = 3600.0;

fn full(rho: f64) -> f64 {
    PACKING * rho
}

/// SYNTHETIC engine: the bulk-density rig answers by preset, with noise
/// drawn from the seed, the preset and the design point.
struct TwoFidelity;

impl Engine for TwoFidelity {
    fn name(&self) -> &str {
        "two-fidelity-synthetic"
    }
    fn version(&self) -> String {
        "1".into()
    }
    fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError> {
        demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
    }
    fn validate_settings(&self, _: &str, _: &Value) -> Result<(), EngineError> {
        Ok(())
    }
    fn parameters_used(&self, _: &str, _: MaterialState) -> Vec<String> {
        vec!["rho_p".into()]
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
        let preset = r.settings["preset"].as_str().unwrap_or("full").to_string();
        let rho = r.params["rho_p"];
        let z = normal(
            "synthetic-noise",
            &[r.seed],
            &format!("{preset}{:?}", r.design_point),
        );
        let y = match preset.as_str() {
            "quick" => SCALE * full(rho) - OFFSET + NOISE_QUICK * z,
            _ => full(rho) + NOISE_FULL * z,
        };
        Ok(SimOutput {
            responses: BTreeMap::from([("bulk_density".to_string(), y)]),
            ..SimOutput::default()
        })
    }
}

fn campaign_text(seed: u64, target: f64, fidelity: &str) -> String {
    format!(
        "campaign: two-fidelity-{seed}
seed: {seed}
particle:
  spheres:
    - {{center: [0.0, 0.0, 0.0], radius: 1.5e-3}}
parameters:
  rho_p: {{stage: density}}
rigs:
  bulk_density: {{preset: full}}
stages:
  - name: density
    calibrates: [rho_p]
    design: {{levels: [3000, 3500, 4000, 4500]}}
    responses:
      - {{rig: bulk_density, response: bulk_density, target: {{value: {target}, uncertainty: {TARGET_U}}}}}
    fit: {{order: 1}}
{fidelity}"
    )
}

const FIDELITY: &str = "    fidelity: {design: quick, correct: full, points: 2, scatter: 6.0}\n";

struct Outcome {
    fit: Value,
    ran: Vec<String>,
}

fn calibrate(dir: &Path, text: &str) -> Outcome {
    let report = run_campaign(dir, text, &TwoFidelity);
    Outcome {
        fit: report.outputs["fit/density"].value.clone(),
        ran: report.ran.clone(),
    }
}

#[test]
fn corrected_stage_covers_the_full_fidelity_answer_in_90_percent_of_200_replications() {
    let dir = scratch();
    let n = 200;
    let (mut covered, mut design_covered, mut scaled) = (0, 0, 0);
    let mut spread = 0.0;
    let started = std::time::Instant::now();
    for i in 0..n {
        let seed = 30_000 + i as u64;
        let target = full(TRUTH) + TARGET_U * normal("lab", &[seed], "t");
        // The full-fidelity answer at this replication's target: where the
        // noise-free full response meets it.
        let answer = target / PACKING;
        let out = calibrate(dir.path(), &campaign_text(seed, target, FIDELITY));
        let p = &out.fit["parameters"]["rho_p"];
        let (lo, hi) = (p["lo95"].as_f64().unwrap(), p["hi95"].as_f64().unwrap());
        covered += (lo <= answer && answer <= hi) as usize;
        let m = &p["multifidelity"];
        let dv = m["design_value"].as_f64().unwrap();
        let du = m["design_uncertainty"].as_f64().unwrap();
        design_covered += ((dv - answer).abs() <= 1.96 * du) as usize;
        let c = &m["corrections"][0];
        scaled += (c["model"] == "scale_offset") as usize;
        let xs: Vec<f64> = c["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|q| q["x"][0].as_f64().unwrap())
            .collect();
        assert_eq!(xs.len(), 2);
        spread += (xs[1] - xs[0]).abs() / n as f64;
        // Four quick runs and two full ones, nothing else.
        assert_eq!(
            out.ran.iter().filter(|id| id.starts_with("sim/")).count(),
            6
        );
    }
    eprintln!(
        "{n} replications: {covered} corrected intervals contain the full-fidelity answer, \
         {design_covered} quick-only ones; scale fitted in {scaled}; correction runs {spread:.0} kg/m³ apart on average; {:.1} s",
        started.elapsed().as_secs_f64()
    );
    // The bar (nominal 95 %; 200 draws put the rate within ±3 %
    // of it at 2σ, so 90 % fails only a mis-stated interval).
    assert!(covered * 10 >= n * 9, "{covered} of {n}");
    // The quick design alone is biased by (0.1·1800 + 60)/0.45 ≈ 530 kg/m³,
    // ~10 of its σ: it must fail here, else this test could not tell a
    // correction from none.
    assert!(
        design_covered * 2 < n,
        "quick alone: {design_covered} of {n}"
    );
}

#[test]
fn correction_runs_are_a_chain_of_slots_at_the_expensive_preset_and_a_rerun_runs_nothing() {
    let dir = scratch();
    let text = campaign_text(5, 1800.0, FIDELITY);
    let c = campaign::parse_str(&text, &dir.path().join("campaign.yaml")).unwrap();
    let x = expand(&c, &TwoFidelity).unwrap();
    let node = |id: &str| {
        x.nodes
            .iter()
            .find(|n| n.id == id)
            .unwrap_or_else(|| panic!("no node {id}"))
    };
    let preset = |id: &str| match &x.info[id] {
        NodeInfo::Sim { settings, .. } => settings["preset"].as_str().unwrap().to_string(),
        other => panic!("{id}: {other:?}"),
    };
    for p in 1..=4 {
        assert_eq!(preset(&format!("sim/density/bulk_density/p{p}")), "quick");
    }
    assert_eq!(preset("sim/density/bulk_density/c1"), "full");
    assert_eq!(preset("sim/density/bulk_density/c2"), "full");
    // c1 is placed by the design fit, c2 by the fit corrected with c1, and
    // the stage's fit reads both.
    assert!(
        node("sim/density/bulk_density/c1")
            .deps
            .contains(&"fit/density/design".to_string())
    );
    assert!(
        node("fit/density/c1")
            .deps
            .contains(&"sim/density/bulk_density/c1".to_string())
    );
    assert!(
        node("sim/density/bulk_density/c2")
            .deps
            .contains(&"fit/density/c1".to_string())
    );
    for d in [
        "sim/density/bulk_density/c1",
        "sim/density/bulk_density/c2",
        "fit/density/c1",
    ] {
        assert!(node("fit/density").deps.contains(&d.to_string()), "{d}");
    }
    let count = &x.stages[0];
    assert_eq!((count.simulations, count.max_simulations), (6, 6));
    let f = count.fidelity.as_ref().unwrap();
    assert_eq!((f.design_simulations, f.correct_simulations), (4, 2));

    let first = calibrate(dir.path(), &text);
    assert_eq!(
        first.ran.iter().filter(|id| id.starts_with("sim/")).count(),
        6
    );
    let again = calibrate(dir.path(), &text);
    assert!(again.ran.is_empty(), "{:?}", again.ran);
    assert_eq!(first.fit, again.fit);
    // A new lab target moves the quick solution: the quick runs are kept,
    // the correction runs follow it.
    let moved = calibrate(dir.path(), &campaign_text(5, 1850.0, FIDELITY));
    let sims: Vec<&String> = moved
        .ran
        .iter()
        .filter(|id| id.starts_with("sim/"))
        .collect();
    assert_eq!(
        sims,
        ["sim/density/bulk_density/c1", "sim/density/bulk_density/c2"],
        "{:?}",
        moved.ran
    );
}

/// The friction pair's responses at full fidelity: linear in (μ_pp,s,
/// μ_pp,r), a full pipe steeper in sliding and a split pipe in rolling
/// friction, as the pipes behave.
fn pipe_full(rig: &str, s: f64, r: f64) -> f64 {
    match rig {
        "full_pipe" => 20.0 + 15.0 * s + 10.0 * r,
        _ => 15.0 + 5.0 * s + 12.0 * r,
    }
}
/// The pair's truth and the pipes' noise (degrees).
const PAIR_TRUTH: [f64; 2] = [0.55, 0.6];
const PIPE_NOISE_FULL: f64 = 0.3;
const PIPE_NOISE_QUICK: f64 = 0.3;
const PIPE_TARGET_U: f64 = 0.2;

/// SYNTHETIC engine for the pair: the quick pipes answer 0.95 × full − 1°
/// (biased enough to move the quick solution ~0.3 in μ_pp,r, several σ,
/// and little enough to keep it inside the design).
struct PipePair;

impl Engine for PipePair {
    fn name(&self) -> &str {
        "pipe-pair-synthetic"
    }
    fn version(&self) -> String {
        "1".into()
    }
    fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError> {
        demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
    }
    fn validate_settings(&self, _: &str, _: &Value) -> Result<(), EngineError> {
        Ok(())
    }
    fn parameters_used(&self, _: &str, _: MaterialState) -> Vec<String> {
        vec!["mu_pp_s".into(), "mu_pp_r".into()]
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
        let preset = r.settings["preset"].as_str().unwrap_or("full").to_string();
        let y = pipe_full(&r.rig, r.params["mu_pp_s"], r.params["mu_pp_r"]);
        let z = normal(
            "synthetic-noise",
            &[r.seed],
            &format!("{}{preset}{:?}", r.rig, r.design_point),
        );
        let y = match preset.as_str() {
            "quick" => 0.95 * y - 1.0 + PIPE_NOISE_QUICK * z,
            _ => y + PIPE_NOISE_FULL * z,
        };
        Ok(SimOutput {
            responses: BTreeMap::from([("repose_angle".to_string(), y)]),
            ..SimOutput::default()
        })
    }
}

/// The pair stage at two fidelities: 40 seeded replications (each fit
/// node of the pair runs a 2 000-draw Monte Carlo, so this is the count
/// the suite affords). The corrected 95 % intervals must contain the
/// full-fidelity pair in ≥ 34 of 40 for both parameters (nominal 95 %:
/// fewer than 34 has probability ~0.5 % if the intervals are right), the
/// quick design's alone (both within 1.96σ) in fewer than half. The quick
/// bias moves μ_pp,r by ~0.3 and μ_pp,s hardly (both quick pipes flatten
/// alike); the noise is small enough that 0.3 is several σ.
#[test]
fn corrected_pair_covers_the_full_fidelity_pair() {
    let dir = scratch();
    let n = 40;
    let (mut covered, mut design_covered) = (0, 0);
    for i in 0..n {
        let seed = 40_000 + i as u64;
        let tf = pipe_full("full_pipe", PAIR_TRUTH[0], PAIR_TRUTH[1])
            + PIPE_TARGET_U * normal("lab", &[seed], "f");
        let ts = pipe_full("split_pipe", PAIR_TRUTH[0], PAIR_TRUTH[1])
            + PIPE_TARGET_U * normal("lab", &[seed], "s");
        // The full-fidelity answer: both noise-free full responses meet
        // the targets (a 2×2 linear solve).
        let det = 15.0 * 12.0 - 10.0 * 5.0;
        let (rf, rs) = (tf - 20.0, ts - 15.0);
        let answer = [(rf * 12.0 - 10.0 * rs) / det, (15.0 * rs - 5.0 * rf) / det];
        let text = format!(
            "campaign: pipe-pair-{seed}
seed: {seed}
particle:
  spheres:
    - {{center: [0.0, 0.0, 0.0], radius: 1.5e-3}}
parameters:
  mu_pp_s: {{stage: friction}}
  mu_pp_r: {{stage: friction}}
rigs:
  full_pipe: {{preset: full}}
  split_pipe: {{preset: full}}
stages:
  - name: friction
    calibrates: [mu_pp_s, mu_pp_r]
    design: {{ccd: {{lower: [0.3, 0.3], upper: [0.9, 0.9]}}}}
    responses:
      - {{rig: full_pipe, response: repose_angle, target: {{value: {tf}, uncertainty: {PIPE_TARGET_U}}}}}
      - {{rig: split_pipe, response: repose_angle, target: {{value: {ts}, uncertainty: {PIPE_TARGET_U}}}}}
    fit: {{surface: 2}}
    fidelity: {{design: quick, correct: full, points: 2, scatter: {PIPE_NOISE_FULL}}}
"
        );
        let report = run_campaign(dir.path(), &text, &PipePair);
        // Nine quick points × 2 pipes, two correction points × 2 pipes.
        assert_eq!(
            report
                .ran
                .iter()
                .filter(|id| id.starts_with("sim/"))
                .count(),
            22
        );
        let fit = &report.outputs["fit/friction"].value;
        let inside = |name: &str, k: usize| {
            let p = &fit["parameters"][name];
            p["lo95"].as_f64().unwrap() <= answer[k] && answer[k] <= p["hi95"].as_f64().unwrap()
        };
        covered += (inside("mu_pp_s", 0) && inside("mu_pp_r", 1)) as usize;
        let quick_within = |name: &str, k: usize| {
            let m = &fit["parameters"][name]["multifidelity"];
            let (dv, du) = (
                m["design_value"].as_f64().unwrap(),
                m["design_uncertainty"].as_f64().unwrap(),
            );
            (dv - answer[k]).abs() <= 1.96 * du
        };
        design_covered += (quick_within("mu_pp_s", 0) && quick_within("mu_pp_r", 1)) as usize;
    }
    eprintln!(
        "{n} pair replications: {covered} corrected covered both, quick alone {design_covered}"
    );
    assert!(covered >= 34, "{covered} of {n}");
    assert!(
        design_covered * 2 < n,
        "quick alone: {design_covered} of {n}"
    );
}

/// A quick design biased beyond its range: quick = 0.45 ρ − 60 reaches
/// only 1 965 kg/m³ at the design's top (4 500), so for a 2 100 target
/// the quick design has no solution (it would need 4 800), while the full
/// answer, 4 200, lies inside. The first correction point goes where the
/// quick fit comes closest (the top), and the corrected curve reaches
/// the target at the full-fidelity answer.
#[test]
fn a_quick_design_that_misses_the_target_still_places_its_correction() {
    let dir = scratch();
    let out = calibrate(dir.path(), &campaign_text(9, 2100.0, FIDELITY));
    let p = &out.fit["parameters"]["rho_p"];
    let m = &p["multifidelity"];
    let xs: Vec<f64> = m["corrections"][0]["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q["x"][0].as_f64().unwrap())
        .collect();
    assert!(m["design_value"].is_null(), "{m}");
    assert_eq!(xs[0], 4500.0, "{xs:?}");
    let answer = 2100.0 / PACKING;
    let (lo, hi) = (p["lo95"].as_f64().unwrap(), p["hi95"].as_f64().unwrap());
    assert!(
        lo <= answer && answer <= hi,
        "{answer} not in [{lo}, {hi}]: {p}"
    );
    let warned = out.fit["warnings"].to_string();
    assert!(warned.contains("no solution"), "{warned}");
}

/// Each campaign error names the field and says what is expected.
#[test]
fn fidelity_errors_name_the_field() {
    let dir = scratch();
    let path = dir.path().join("campaign.yaml");
    let err = |fidelity: &str| -> String {
        let text = campaign_text(5, 1800.0, fidelity);
        match campaign::parse_str(&text, &path) {
            Err(e) => e.to_string(),
            Ok(c) => match expand(&c, &demflow_rigs::EmbeddedEngine::new()) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("accepted: {fidelity}"),
            },
        }
    };
    let e = err("    fidelity: {design: quick, correct: quick, points: 2}\n");
    assert!(
        e.contains("stages.density.fidelity.correct") && e.contains("two different presets"),
        "{e}"
    );
    let e = err("    fidelity: {design: quick, correct: full, points: 0}\n");
    assert!(
        e.contains("stages.density.fidelity.points") && e.contains("1 to 5"),
        "{e}"
    );
    let e = err("    fidelity: {design: quick, correct: full, points: 2, scatter: -1}\n");
    assert!(e.contains("stages.density.fidelity.scatter"), "{e}");
    let e = err("    fidelity: {design: quik, correct: full, points: 2}\n");
    assert!(
        e.contains("stages.density.fidelity.design") && e.contains("quik"),
        "{e}"
    );
    let e = err("    fidelity: {design: quick, correct: ful, points: 2}\n");
    assert!(
        e.contains("stages.density.fidelity.correct") && e.contains("ful"),
        "{e}"
    );
    let e = err("    fidelity: {design: quick, correct: full, point: 2}\n");
    assert!(e.contains("point"), "{e}");
    let e = err(
        "    fidelity: {design: quick, correct: full, points: 2}\n    precision: {rho_p: 10}\n    budget: {simulations: 8}\n",
    );
    assert!(e.contains("cannot be combined"), "{e}");
}

/// The multi-fidelity variant of the dissertation campaign: `plan` (nothing
/// runs) shows each multi-fidelity stage's two presets with run counts and
/// estimated costs, and the total beside the single-fidelity campaign's.
#[test]
fn plan_shows_both_fidelities_counts_and_costs() {
    let ws = Workspace::new();
    let plan = |file: &str| {
        let c = root().join("pipelines").join(file);
        let out = ws.demflow(&["plan", c.to_str().unwrap(), "--json"]);
        assert!(out.status.success(), "{}", stderr(&out));
        json(&out)
    };
    let mf = plan("iron-ore-multifidelity.yaml");
    let full = plan("iron-ore.yaml");
    let mut corrected = 0;
    for s in mf["stages"].as_array().unwrap() {
        let f = &s["fidelity"];
        if f.is_null() {
            continue;
        }
        corrected += 1;
        assert!(f["est_cpu_seconds_design"].as_f64().unwrap() > 0.0, "{s}");
        assert!(f["est_cpu_seconds_correct"].as_f64().unwrap() > 0.0, "{s}");
        // The point of the cheap design: it costs less than the same
        // design at the expensive preset.
        assert!(
            f["est_cpu_seconds_design"].as_f64().unwrap()
                < f["est_cpu_seconds_design_at_correct"].as_f64().unwrap(),
            "{s}"
        );
        assert_eq!(
            s["simulations"].as_u64().unwrap(),
            f["design_simulations"].as_u64().unwrap() + f["correct_simulations"].as_u64().unwrap()
        );
        // Correction runs are counted and costed as runs that will happen.
        assert_eq!(s["pending"], 0, "{s}");
    }
    assert!(corrected >= 2, "{mf}");
    let cost = |p: &Value| p["est_cpu_seconds"].as_f64().unwrap();
    assert!(cost(&mf) < cost(&full), "{} vs {}", cost(&mf), cost(&full));
}
