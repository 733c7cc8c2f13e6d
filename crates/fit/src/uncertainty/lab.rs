//! Lab uncertainty: the reading-error convention and the combination of
//! scatter and reading error.

use serde::{Deserialize, Serialize};

/// How a stated reading error (e.g. "±1°" on an angle read off a
/// photograph) is turned into a standard uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ReadingErrorConvention {
    /// The stated value is the half-width `a` of a uniform distribution:
    /// u = a/√3 (GUM 4.3.7). The default: "±1°" read by hand off a picture
    /// is a bound on how far the reading can be off, with no reason to
    /// prefer any value inside it, which is what a uniform distribution
    /// expresses.
    #[default]
    UniformHalfWidth,
    /// The stated value already is a standard uncertainty: u = a. Use it
    /// when the reading error was itself estimated as a standard deviation
    /// (e.g. from repeated readings of one photograph).
    StandardUncertainty,
}

/// Standard uncertainty of a lab target: root-sum-square of the standard
/// error of the mean of the replicates and the reading error, the latter
/// taken as `convention` says (by default a uniform half-width, u = a/√3,
/// see [`ReadingErrorConvention::UniformHalfWidth`]).
///
/// The reading error is treated as systematic (the same person reads every
/// photograph the same way), so it is not divided by √n; its random part is
/// already in the scatter of the replicates, so this slightly over-counts it,
/// which errs on the safe side. Give 0 for either term that does not apply.
/// Negative or non-finite inputs are taken by magnitude / propagate NaN.
/// `convention` says how the reading error is read
/// ([`ReadingErrorConvention::default`]: a uniform half-width).
pub fn combine_lab_uncertainty(
    sem: f64,
    reading_error: f64,
    convention: ReadingErrorConvention,
) -> f64 {
    let u_read = match convention {
        ReadingErrorConvention::UniformHalfWidth => reading_error.abs() / 3f64.sqrt(),
        ReadingErrorConvention::StandardUncertainty => reading_error.abs(),
    };
    sem.hypot(u_read)
}

/// Standard error of the mean s/√n of replicate values; `None` for fewer than 2.
pub fn standard_error_of_mean(values: &[f64]) -> Option<f64> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let m = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64;
    Some((var / n as f64).sqrt())
}
