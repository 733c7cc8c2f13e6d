//! Uncertainty of calibrated values (GitHub issue 8).
//!
//! Every calibrated parameter gets a value and an uncertainty from the
//! simulations the campaign already runs:
//!
//! - lab uncertainty: [`combine_lab_uncertainty`];
//! - 1-D stages: [`interval_1d`] (delta method, the set of consistent x,
//!   and a seeded Monte Carlo check);
//! - the friction pair: [`pair_monte_carlo`] and [`pair_identifiability`];
//! - order sensitivity: [`order_sensitivity_warning`], [`compare_orders_1d`].
//!
//! # Small residual degrees of freedom
//!
//! A 9-point CCD fitted with 6 coefficients leaves 3 residual dof, a 4-point
//! quadratic 1. The fitted σ̂ is then itself very uncertain (with ν = 3 its
//! relative standard error is ~40 %), and intervals built as if σ̂ were σ
//! under-cover badly. So:
//!
//! - [`interval_1d`] uses a coverage factor for (target variance + fit
//!   variance) in which the target variance is known and the fit variance
//!   is integrated over the posterior of σ² (ν = residual dof): exactly the
//!   Student-t quantile when the fit dominates, 1.96 when the target does.
//!   The Welch–Satterthwaite effective-dof t quantile was tried first; the
//!   coverage of |f̂(x_true) − t| ≤ k·s over 2000 synthetic replications
//!   (x_true = 0.5 on [0.2, 0.9]) was:
//!
//!   | design | ν | σ_sim / σ_t | posterior k | Welch–Satterthwaite |
//!   | --- | --- | --- | --- | --- |
//!   | 4 points, quadratic | 1 | 0.4 / 0.5 | 98.5 % | 94.1 % |
//!   | 4 points, quadratic | 1 | 1.0 / 0.3 | 96.2 % | 86.0 % |
//!   | 4 points, quadratic | 1 | 0.3 / 1.0 | 98.4 % | 94.8 % |
//!   | 5 points, quadratic | 2 | 1.0 / 0.3 | 96.2 % | 92.5 % |
//!   | 7 points, line | 5 | 1.0 / 0.3 | 96.0 % | 94.8 % |
//!   | 4 points, line | 2 | 1.0 / 0.3 | 96.7 % | 93.0 % |
//!
//!   The posterior factor never under-covers and is at most ~3.5 points
//!   conservative at ν = 1; Welch–Satterthwaite is up to 9 points liberal.
//!   No exact answer exists (this is the Behrens–Fisher problem); erring
//!   wide is the safe side for a calibrated value.
//! - both Monte Carlo procedures draw σ² from its posterior σ̂²ν/χ²_ν before
//!   drawing coefficients from N(b̂, σ²(XᵀX)⁻¹). Under a flat prior this is
//!   the exact posterior of the coefficients (a multivariate t), so the
//!   Monte Carlo spread includes the uncertainty of σ̂ itself.
//!
//! All Monte Carlo is seeded (ChaCha8) and deterministic.

mod interval;
mod lab;
mod order;
mod pair;
mod sampling;

pub use interval::{Interval1D, interval_1d};
pub use lab::{ReadingErrorConvention, combine_lab_uncertainty, standard_error_of_mean};
pub use order::{
    OrderComparison, compare_orders_1d, order_sensitivity_warning, order_sensitivity_warning_pair,
};
pub use pair::{
    CONDITION_WARN, CONTOUR_ANGLE_WARN_DEG, Ellipse95, Identifiability, LOOSE_FRACTION, PairLabels,
    PairOptions, PairUncertainty, pair_identifiability, pair_monte_carlo,
};
pub use sampling::MonteCarloOptions;
