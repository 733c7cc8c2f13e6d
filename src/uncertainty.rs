//! Issue 8: uncertainty of calibrated values, computed in fit nodes with
//! demflow-fit's `uncertainty` module (delta method checked by Monte Carlo
//! for 1-D stages; Monte Carlo over targets and surface coefficients plus
//! identifiability for the pair). Monte Carlo seeds derive from the
//! campaign seed, so results are deterministic and cacheable.

use demflow_fit::uncertainty::{self as unc, MonteCarloOptions, PairLabels};
use demflow_fit::{FitError, PolyFit, Surface2};
use serde_json::{Value, json};

use crate::campaign::Stage;

/// Monte Carlo draws of a 1-D interval (relative precision of the MC sd
/// ≈ 1/√(2N) ≈ 1.1 %).
pub const DRAWS_1D: usize = 4000;

/// Monte Carlo draws of the pair (each draw is a 2-D Levenberg–Marquardt
/// solve; 2000 keep a fit node well under a second and the sd to ~1.6 %).
pub const DRAWS_PAIR: usize = 2000;

/// Uncertainty fields of a 1-D solve (`uncertainty`, `lo95`, `hi95`, ...);
/// `None` when it cannot be computed (the reason is pushed to `warnings`).
pub fn interval_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    seed: u64,
    warnings: &mut Vec<String>,
) -> Option<Vec<(&'static str, Value)>> {
    match unc::interval_1d(
        fit,
        target,
        target_sigma,
        lo,
        hi,
        MonteCarloOptions {
            draws: DRAWS_1D,
            seed,
        },
    ) {
        Ok(iv) => Some(interval_fields(&iv, warnings)),
        Err(e) => {
            warnings.push(format!("uncertainty not computed: {e}"));
            None
        }
    }
}

/// A computed 1-D interval as a parameter's fields (its own warnings are
/// pushed to `warnings`).
pub fn interval_fields(
    iv: &unc::Interval1D,
    warnings: &mut Vec<String>,
) -> Vec<(&'static str, Value)> {
    warnings.extend(iv.warnings.iter().cloned());
    vec![
        ("uncertainty", json!(iv.sigma)),
        ("lo95", json!(iv.lo95)),
        ("hi95", json!(iv.hi95)),
        ("mc_sigma", json!(iv.mc_sigma)),
        ("mc_failed", json!(iv.mc_failed)),
        ("interval_clipped", json!(iv.clipped)),
        ("near_edge", json!(iv.near_edge)),
        ("interval", serde_json::to_value(iv).unwrap_or(Value::Null)),
    ]
}

/// A warning when the second-order fit moves the answer of the first by
/// more than the second-order answer's uncertainty.
pub fn order_warning(
    stage: &Stage,
    fits: &[(usize, Result<PolyFit, FitError>)],
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    seed: u64,
) -> Option<String> {
    let (Ok(first), Ok(second)) = (&fits[0].1, &fits[1].1) else {
        return None;
    };
    let v1 = demflow_fit::solve_inverse(first, target, lo, hi).ok()?.x;
    let iv2 = unc::interval_1d(
        second,
        target,
        target_sigma,
        lo,
        hi,
        MonteCarloOptions { draws: 1000, seed },
    )
    .ok()?;
    unc::order_sensitivity_warning(&stage.calibrates[0], v1, iv2.value, iv2.sigma)
}

/// Pair uncertainty: per-parameter fields and a report object.
pub struct PairReport {
    /// Per calibrated parameter: fields to merge into its entry.
    pub per_param: Vec<Vec<(String, Value)>>,
    /// Monte Carlo and identifiability report.
    pub report: Value,
}

/// Monte Carlo over targets and surface coefficients, plus identifiability
/// and the first- vs second-order comparison.
#[allow(clippy::too_many_arguments)]
pub fn pair(
    stage: &Stage,
    surfaces: &[Surface2],
    data_x: &[Vec<[f64; 2]>],
    data_y: &[Vec<f64>],
    targets: &[(f64, f64)],
    lo: [f64; 2],
    hi: [f64; 2],
    seed: u64,
    warnings: &mut Vec<String>,
) -> Option<PairReport> {
    let labels = PairLabels {
        x: [stage.calibrates[0].clone(), stage.calibrates[1].clone()],
        responses: [
            format!("{} {}", stage.responses[0].rig, stage.responses[0].response),
            format!("{} {}", stage.responses[1].rig, stage.responses[1].response),
        ],
        unit: demflow_engine_api::response_unit(&stage.responses[0].response)
            .unwrap_or("")
            .to_string(),
    };
    let (t1, s1) = targets[0];
    let (t2, s2) = targets[1];
    let opts = unc::PairOptions {
        mc: MonteCarloOptions {
            draws: DRAWS_PAIR,
            seed,
        },
        labels,
    };
    let u = match unc::pair_monte_carlo(&surfaces[0], t1, s1, &surfaces[1], t2, s2, lo, hi, &opts) {
        Ok(u) => u,
        Err(e) => {
            warnings.push(format!("uncertainty not computed: {e}"));
            return None;
        }
    };
    warnings.extend(u.warnings.iter().cloned());
    // First-order planes' answer, for the order comparison.
    let planes: Option<Vec<Surface2>> = (0..2)
        .map(|i| demflow_fit::fit_surface2_first_order(&data_x[i], &data_y[i]).ok())
        .collect();
    let mut first_order = Value::Null;
    if let Some(p) = planes {
        match demflow_fit::solve_pair(&p[0], t1, &p[1], t2, lo, hi) {
            Ok(sol) => {
                first_order = json!({ "x": sol.x });
                warnings.extend(unc::order_sensitivity_warning_pair(
                    &opts.labels,
                    sol.x,
                    u.nominal.x,
                    u.std,
                ));
            }
            Err(e) => first_order = json!({ "error": e.to_string() }),
        }
    }
    let per_param = (0..2)
        .map(|k| {
            vec![
                ("uncertainty".to_string(), json!(u.std[k])),
                ("lo95".to_string(), json!(u.lo95[k])),
                ("hi95".to_string(), json!(u.hi95[k])),
                ("mc_mean".to_string(), json!(u.mean[k])),
            ]
        })
        .collect();
    let mut report = serde_json::to_value(&u).unwrap_or(Value::Null);
    report["first_order_solution"] = first_order;
    Some(PairReport { per_param, report })
}
