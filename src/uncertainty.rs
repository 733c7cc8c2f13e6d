//! Issue 8: uncertainty of calibrated values, computed in fit nodes with
//! demflow-fit's `uncertainty` module (delta method checked by Monte Carlo
//! for 1-D stages; Monte Carlo over targets and surface coefficients plus
//! identifiability for the pair). Monte Carlo seeds derive from the
//! campaign seed, so results are deterministic and cacheable.

use demflow_fit::uncertainty::{self as unc, MonteCarloOptions, PairLabels};
use demflow_fit::{FitError, PolyFit, Surface2};

use crate::campaign::Stage;
use crate::outputs::{FirstOrderSolution, PairReport};

/// Monte Carlo draws of a 1-D interval (relative precision of the MC sd
/// ≈ 1/√(2N) ≈ 1.1 %).
pub const DRAWS_1D: usize = 4000;

/// Monte Carlo draws of the pair (each draw is a 2-D Levenberg–Marquardt
/// solve; 2000 keep a fit node well under a second and the sd to ~1.6 %).
pub const DRAWS_PAIR: usize = 2000;

/// The interval of a 1-D solve (set on the estimate with
/// [`crate::outputs::Estimate::set_interval`]); `None` when it cannot be computed (the reason is pushed to `warnings`).
pub fn interval_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    seed: u64,
    warnings: &mut Vec<String>,
) -> Option<unc::Interval1D> {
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
        Ok(iv) => Some(iv),
        Err(e) => {
            warnings.push(format!("uncertainty not computed: {e}"));
            None
        }
    }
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
    let mut first_order = None;
    if let Some(p) = planes {
        match demflow_fit::solve_pair(&p[0], t1, &p[1], t2, lo, hi) {
            Ok(sol) => {
                first_order = Some(FirstOrderSolution { x: Some(sol.x), error: None });
                warnings.extend(unc::order_sensitivity_warning_pair(
                    &opts.labels,
                    sol.x,
                    u.nominal.x,
                    u.std,
                ));
            }
            Err(e) => {
                first_order = Some(FirstOrderSolution { x: None, error: Some(e.to_string()) })
            }
        }
    }
    Some(PairReport {
        monte_carlo: u,
        first_order_solution: first_order,
    })
}
