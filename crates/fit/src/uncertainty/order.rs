//! Order sensitivity: how much the calibrated value depends on the fit's
//! polynomial order.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::poly::{PolyFit, fit_polynomial};

use super::interval::{Interval1D, interval_1d};
use super::pair::PairLabels;
use super::sampling::MonteCarloOptions;

/// A warning when the higher-order fit moves the calibrated value `name`
/// from `lower_order` to `higher_order` by more than `sigma`, the standard
/// uncertainty of the higher-order answer (its uncertainty does not explain
/// the shift, so the choice of model matters more than the noise).
/// `None` when the shift is within `sigma`.
pub fn order_sensitivity_warning(
    name: &str,
    lower_order: f64,
    higher_order: f64,
    sigma: f64,
) -> Option<String> {
    let shift = higher_order - lower_order;
    if shift.abs() > sigma {
        Some(format!(
            "{name}: the higher-order fit gives {higher_order:.4}, the lower-order fit {lower_order:.4}; \
             the order changes the answer by {:.4}, more than its uncertainty {sigma:.4}: report both, \
             and add design points near the solution to settle the curvature",
            shift.abs()
        ))
    } else {
        None
    }
}

/// [`order_sensitivity_warning`] for both unknowns of a pair, with the
/// higher-order Monte Carlo standard deviations as the uncertainty.
pub fn order_sensitivity_warning_pair(
    labels: &PairLabels,
    lower_order: [f64; 2],
    higher_order: [f64; 2],
    std: [f64; 2],
) -> Vec<String> {
    (0..2)
        .filter_map(|k| {
            order_sensitivity_warning(&labels.x[k], lower_order[k], higher_order[k], std[k])
        })
        .collect()
}

/// First- and second-order answers of a 1-D stage side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderComparison {
    /// The first-order fit.
    pub first: PolyFit,
    /// The second-order fit (absent with fewer than 3 distinct points).
    pub second: Option<PolyFit>,
    /// Interval from the first-order fit, or the error message.
    pub first_interval: Result<Interval1D, String>,
    /// Interval from the second-order fit, or the error message.
    pub second_interval: Option<Result<Interval1D, String>>,
    /// The order-sensitivity warning, when both solved and they differ by
    /// more than the second-order uncertainty.
    pub warning: Option<String>,
}

#[allow(clippy::too_many_arguments)]
/// Fit orders 1 and 2 to (x, y), solve both for the target and compare
/// (see [`order_sensitivity_warning`]). Errors only when the first-order
/// fit itself fails.
pub fn compare_orders_1d(
    name: &str,
    x: &[f64],
    y: &[f64],
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    mc: MonteCarloOptions,
) -> Result<OrderComparison, FitError> {
    let first = fit_polynomial(x, y, 1)?;
    let second = fit_polynomial(x, y, 2).ok();
    let first_interval =
        interval_1d(&first, target, target_sigma, lo, hi, mc).map_err(|e| e.to_string());
    let second_interval = second
        .as_ref()
        .map(|f| interval_1d(f, target, target_sigma, lo, hi, mc).map_err(|e| e.to_string()));
    let warning = match (&first_interval, &second_interval) {
        (Ok(a), Some(Ok(b))) => order_sensitivity_warning(name, a.value, b.value, b.sigma),
        _ => None,
    };
    Ok(OrderComparison {
        first,
        second,
        first_interval,
        second_interval,
        warning,
    })
}
