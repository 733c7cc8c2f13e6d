//! The evidence case of the unidentifiable stop rule, on real runs: the
//! friction pair of `pipelines/iron-ore-quick-precision.yaml` (quick full
//! and split pipes, embedded engine 0.1.0+code.e6f55dfc72c33fb4), as the
//! planner of its round 5 saw it (`data/quick-friction-rounds.json`: the
//! resolved `data:` and `target:` inputs of `round/friction/5`, 9 CCD runs
//! per rig then 8 round replicates, copied from that run's cache). With the
//! old rules those rounds only added replicates (pure error 2.09° → 1.53°)
//! while the two contours stayed parallel at the solution.
//!
//! The planner must stop after the initial design, and at every later
//! prefix, with `Unidentifiable` for μ_pp,s: the fitted contours touch or
//! nearly so (angle 0–13°, not distinguishable from parallel), and even at
//! the widest angle the runs support the lab floor alone is above the
//! 0.05 goal.

use demflow_fit::sequential::{Goal, SequentialOptions, Stop, plan_round_pair};
use serde_json::Value;

/// The campaign's design box (axial points included), goal and budget.
const LO: [f64; 2] = [0.18, 0.28];
const HI: [f64; 2] = [1.02, 1.42];
const GOAL: f64 = 0.05;
const BUDGET_POINTS: usize = 18;

#[test]
fn quick_rig_friction_pair_stops_as_unidentifiable_after_the_initial_design() {
    let v: Value = serde_json::from_str(include_str!("data/quick-friction-rounds.json")).unwrap();
    let series = |k: &str| -> (Vec<[f64; 2]>, Vec<f64>) {
        let a = v[k].as_array().unwrap();
        let x = a
            .iter()
            .map(|p| [p["x"][0].as_f64().unwrap(), p["x"][1].as_f64().unwrap()])
            .collect();
        (x, a.iter().map(|p| p["y"].as_f64().unwrap()).collect())
    };
    let target = |k: &str| {
        let t = &v[k];
        (
            t["value"].as_f64().unwrap(),
            t["uncertainty"].as_f64().unwrap(),
        )
    };
    let (x, full) = series("data:full_pipe/repose_angle");
    let (_, split) = series("data:split_pipe/repose_angle");
    let t = [
        target("target:full_pipe/repose_angle"),
        target("target:split_pipe/repose_angle"),
    ];
    assert_eq!(x.len(), 17);
    for n in 9..=x.len() {
        let r = plan_round_pair(
            &x[..n],
            [&full[..n], &split[..n]],
            t,
            LO,
            HI,
            [Goal::Absolute(GOAL); 2],
            SequentialOptions {
                batch: 2,
                grid: 20,
                remaining: BUDGET_POINTS - n,
            },
        )
        .unwrap();
        match r.stop {
            Some(Stop::Unidentifiable {
                variable: 0,
                floor_sigma,
                angle_deg,
                angle_se_deg,
                angle_hi_deg,
                critical_angle_deg,
                ..
            }) => {
                // The floor is the goal-relevant quantity: above the goal,
                // though far below the fitted σ (the fitted angle is ~0°).
                assert!(floor_sigma > GOAL && floor_sigma < r.precision.sigma[0]);
                // Unidentifiable although no angle would do (lab σ 2.1° and
                // 1.5° on slopes of ~10–20°/unit): the runs cannot tell the
                // contours from parallel ones (fitted 0–13°, ± 5–9°).
                assert_eq!(critical_angle_deg, None);
                assert!(angle_deg < 3.0 * angle_se_deg, "{n} runs: {:?}", r.stop);
                assert!(angle_hi_deg > angle_deg && angle_hi_deg < 90.0);
            }
            ref s => panic!("{n} runs: {s:?}"),
        }
        assert!(r.additions.is_empty());
    }
}
