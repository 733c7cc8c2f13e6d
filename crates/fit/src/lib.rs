//! Fits and their uncertainty for DEM calibration: pure functions of numbers.
//!
//! - [`fit_polynomial`] / [`PolyFit`]: one-variable polynomial response curves.
//! - [`solve_inverse`]: which design value gives a lab target (never extrapolated).
//! - [`fit_surface2`] / [`Surface2`]: second-order response surfaces in two variables.
//! - [`solve_pair`]: two surfaces equal to two targets at once (projected Levenberg–Marquardt).
//! - [`central_composite`]: the 9-point two-factor central composite design.
//! - [`contours`]: the angle between two target contours and how well the fit knows it.
//! - [`pure_error`]: simulation noise from replicated design points.
//! - [`sequential`]: precision goals, pure error vs lack of fit, and the next batch of a sequential design.
//! - [`fixed_point`]: has a round of re-calibration moved the values earlier stages used?
//! - [`uncertainty`]: lab uncertainty, 1-D intervals, pair Monte Carlo, identifiability.
//!
//! Every result struct is serde-serializable (results are cached as JSON).
//! Nothing here prints; warnings are returned as plain-language strings.

// Small fixed-size matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod ccd;
pub mod contours;
mod error;
pub mod fixed_point;
mod inverse;
mod lsq;
pub mod multifidelity;
mod pair;
mod poly;
mod pure_error;
pub mod sequential;
pub mod stats;
mod surface;
pub mod uncertainty;

pub use ccd::{CCD_ALPHA, central_composite};
pub use error::FitError;
pub use inverse::{EDGE_FRACTION, InverseSolution, solve_inverse};
pub use pair::{
    CHI2_2DOF_95, PAIR_MAX_ITERATIONS, PairCompromise, PairSolution, solve_pair, solve_pair_from,
};
pub use poly::{PolyFit, fit_polynomial};
pub use pure_error::{PureError, pure_error};
pub use surface::{Surface2, fit_surface2, fit_surface2_first_order};
