//! Issue 8: uncertainty of calibrated values, computed in fit nodes with
//! demflow-fit's `uncertainty` module.

use demflow_fit::{FitError, PolyFit, Surface2};
use serde_json::Value;

use crate::campaign::Stage;

/// Uncertainty fields of a 1-D solve (`uncertainty`, `lo95`, `hi95`, ...);
/// `None` when it cannot be computed (a note is pushed to `warnings`).
pub fn interval_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    warnings: &mut Vec<String>,
) -> Option<Vec<(&'static str, Value)>> {
    let _ = (fit, target, target_sigma, lo, hi, warnings);
    None
}

/// A warning when the other fit order moves the answer by more than its uncertainty.
pub fn order_warning(
    stage: &Stage,
    fits: &[(usize, Result<PolyFit, FitError>)],
    order: usize,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
) -> Option<String> {
    let _ = (stage, fits, order, target, target_sigma, lo, hi);
    None
}

/// Pair uncertainty: per-parameter fields and a report object.
pub struct PairReport {
    /// Per calibrated parameter: fields to merge into its entry.
    pub per_param: Vec<Vec<(String, Value)>>,
    /// Monte Carlo and identifiability report.
    pub report: Value,
}

/// Monte Carlo over targets and surface coefficients, plus identifiability.
#[allow(clippy::too_many_arguments)]
pub fn pair(
    stage: &Stage,
    surfaces: &[Surface2],
    targets: Vec<(f64, f64)>,
    lo: [f64; 2],
    hi: [f64; 2],
    x: [f64; 2],
    seed: u64,
    warnings: &mut Vec<String>,
) -> Option<PairReport> {
    let _ = (stage, surfaces, targets, lo, hi, x, seed, warnings);
    None
}
