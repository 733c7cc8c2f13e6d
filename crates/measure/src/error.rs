//! The crate's error type and the input checks every measurement shares.

use thiserror::Error;

/// Everything that can stop a measurement. Messages say which input was
/// wrong and what a caller (usually a rig run) should check.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeasureError {
    /// Two inputs that must pair up element by element differ in length.
    #[error(
        "{what}: {left_name} has {left} entries but {right_name} has {right}; give one per particle/sample"
    )]
    LengthMismatch {
        /// The measurement being made.
        what: &'static str,
        /// Name of the first input.
        left_name: &'static str,
        /// Its length.
        left: usize,
        /// Name of the second input.
        right_name: &'static str,
        /// Its length.
        right: usize,
    },
    /// A NaN or infinity (or a non-positive radius/mass) in particle data or a series.
    #[error("{what}: {field}[{index}] = {value} is invalid; expected {expected}")]
    InvalidValue {
        /// The measurement being made.
        what: &'static str,
        /// Which input ("positions", "radii", "series", ...).
        field: &'static str,
        /// Position in that input.
        index: usize,
        /// The offending value.
        value: f64,
        /// What is expected instead.
        expected: &'static str,
    },
    /// A setting (geometry, window, fraction, count) is out of its range.
    #[error("{what}: setting {name} = {value} is invalid; expected {expected}")]
    InvalidSetting {
        /// The measurement being made.
        what: &'static str,
        /// Setting name as it appears in the config struct.
        name: &'static str,
        /// Its value (counts converted to f64).
        value: f64,
        /// What is expected instead.
        expected: &'static str,
    },
    /// Nothing to measure: no particles (or no clumps) in the region of interest.
    #[error("{what}: {detail}")]
    Empty {
        /// The measurement being made.
        what: &'static str,
        /// What was empty and the likely cause.
        detail: String,
    },
    /// Too few data points for a statistic or fit.
    #[error("{what}: only {got} {unit} (need at least {need}); {hint}")]
    TooFewPoints {
        /// The measurement being made.
        what: &'static str,
        /// Points available.
        got: usize,
        /// Points needed.
        need: usize,
        /// What the points are ("samples in the steady window", "surface points", ...).
        unit: &'static str,
        /// What to do about it.
        hint: &'static str,
    },
    /// No sector or flank could be fitted.
    #[error("{what}: no flank could be fitted ({detail})")]
    NoFlank {
        /// The measurement being made.
        what: &'static str,
        /// Why each candidate failed.
        detail: String,
    },
    /// The underlying least-squares fit failed.
    #[error("{what}: line fit failed: {source}")]
    Fit {
        /// The measurement being made.
        what: &'static str,
        /// The fit crate's error.
        #[source]
        source: demflow_fit::FitError,
    },
}

/// Check that two inputs pair up.
pub(crate) fn check_len(
    what: &'static str,
    left_name: &'static str,
    left: usize,
    right_name: &'static str,
    right: usize,
) -> Result<(), MeasureError> {
    if left == right {
        Ok(())
    } else {
        Err(MeasureError::LengthMismatch {
            what,
            left_name,
            left,
            right_name,
            right,
        })
    }
}

/// Check that every coordinate is finite.
pub(crate) fn check_points(
    what: &'static str,
    field: &'static str,
    points: &[[f64; 3]],
) -> Result<(), MeasureError> {
    for (index, p) in points.iter().enumerate() {
        if let Some(&value) = p.iter().find(|v| !v.is_finite()) {
            return Err(MeasureError::InvalidValue {
                what,
                field,
                index,
                value,
                expected: "finite coordinates [m]",
            });
        }
    }
    Ok(())
}

/// Check that every value is finite and strictly positive (radii, masses).
pub(crate) fn check_positive(
    what: &'static str,
    field: &'static str,
    values: &[f64],
    expected: &'static str,
) -> Result<(), MeasureError> {
    for (index, &value) in values.iter().enumerate() {
        if !(value.is_finite() && value > 0.0) {
            return Err(MeasureError::InvalidValue {
                what,
                field,
                index,
                value,
                expected,
            });
        }
    }
    Ok(())
}

/// Check a fraction pair 0 <= lo < hi <= 1.
pub(crate) fn check_fractions(
    what: &'static str,
    lo_name: &'static str,
    lo: f64,
    hi_name: &'static str,
    hi: f64,
) -> Result<(), MeasureError> {
    if !(lo.is_finite() && (0.0..1.0).contains(&lo)) {
        return Err(MeasureError::InvalidSetting {
            what,
            name: lo_name,
            value: lo,
            expected: "a fraction in [0, 1) below the upper fraction",
        });
    }
    if !(hi.is_finite() && hi > lo && hi <= 1.0) {
        return Err(MeasureError::InvalidSetting {
            what,
            name: hi_name,
            value: hi,
            expected: "a fraction in (lower fraction, 1]",
        });
    }
    Ok(())
}

/// Check a strictly positive finite setting.
pub(crate) fn check_setting_positive(
    what: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), MeasureError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MeasureError::InvalidSetting {
            what,
            name,
            value,
            expected: "a finite value > 0",
        })
    }
}

/// Check that every sample of a series has finite values; the error names the
/// first non-finite value and its sample index (field "series").
pub(crate) fn check_series_finite<T, const N: usize>(
    what: &'static str,
    series: &[T],
    values: impl Fn(&T) -> [f64; N],
    expected: &'static str,
) -> Result<(), MeasureError> {
    for (index, s) in series.iter().enumerate() {
        for value in values(s) {
            if !value.is_finite() {
                return Err(MeasureError::InvalidValue {
                    what,
                    field: "series",
                    index,
                    value,
                    expected,
                });
            }
        }
    }
    Ok(())
}
