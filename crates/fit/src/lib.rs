//! Fits and their uncertainty for DEM calibration: pure functions of numbers.
//!
//! - [`fit_polynomial`] / [`PolyFit`]: one-variable polynomial response curves.
//! - [`solve_inverse`]: which design value gives a lab target (never extrapolated).
//! - [`pure_error`]: simulation noise from replicated design points.

mod error;
mod lsq;
mod poly;
mod pure_error;
pub mod stats;

pub use error::FitError;
pub use poly::{PolyFit, fit_polynomial};
pub use pure_error::{PureError, pure_error};
