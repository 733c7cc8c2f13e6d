//! Fixed-point iteration of a sequential calibration: has a round of
//! re-calibration moved the values that earlier stages used?
//!
//! A sequential framework calibrates stage by stage; a stage that runs
//! before the stage calibrating one of its parameters uses a provisional
//! value of it. Re-running the calibration with the calibrated values in
//! place of the provisional ones is one Gauss–Seidel step of the joint
//! problem x = F(x); it has converged when the values used are, within a
//! tolerance, the values the round produced. [`decide`] compares them in
//! units of each produced value's standard uncertainty, so "moved" means
//! "moved by more than the calibration can tell apart".

use serde::{Deserialize, Serialize};

/// Default tolerance, in standard uncertainties of each calibrated value:
/// a move of half a σ changes a 95 % interval by a quarter of its
/// half-width, below what the calibration resolves.
pub const DEFAULT_TOLERANCE: f64 = 0.5;

/// One value that an earlier stage used, and what the round produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Move {
    /// Parameter name.
    pub name: String,
    /// The value the round's simulations used (provisional, or the
    /// previous round's calibrated value).
    pub used: f64,
    /// The value the round calibrated.
    pub value: f64,
    /// Its standard uncertainty.
    pub sigma: f64,
    /// |value − used| / sigma (infinite when sigma is 0 and the value moved;
    /// JSON has no infinity, so it is written as `null` and read back so).
    #[serde(deserialize_with = "null_as_infinity")]
    pub sigmas: f64,
    /// Whether it moved by more than the tolerance.
    pub moved: bool,
}

fn null_as_infinity<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// The decision after a round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Every compared value.
    pub moves: Vec<Move>,
    /// No value moved by more than the tolerance: another round would
    /// reproduce this one within the calibration's resolution.
    pub converged: bool,
}

/// Compares `(name, used, value, sigma)` per value: converged when every
/// |value − used| ≤ tolerance·sigma. Non-finite inputs or a negative sigma
/// are errors (a fit without an uncertainty cannot say what "moved" means).
pub fn decide(values: &[(String, f64, f64, f64)], tolerance: f64) -> Result<Decision, String> {
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(format!("tolerance {tolerance}: expected a number > 0"));
    }
    let mut moves = Vec::new();
    for (name, used, value, sigma) in values {
        if !(used.is_finite() && value.is_finite() && sigma.is_finite() && *sigma >= 0.0) {
            return Err(format!(
                "`{name}`: used {used}, calibrated {value} ± {sigma}: expected finite values and an uncertainty ≥ 0"
            ));
        }
        let delta = (value - used).abs();
        let sigmas = if *sigma > 0.0 {
            delta / sigma
        } else if delta == 0.0 {
            0.0
        } else {
            f64::INFINITY
        };
        moves.push(Move {
            name: name.clone(),
            used: *used,
            value: *value,
            sigma: *sigma,
            sigmas,
            moved: delta > tolerance * sigma,
        });
    }
    let converged = moves.iter().all(|m| !m.moved);
    Ok(Decision { moves, converged })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(name: &str, used: f64, value: f64, sigma: f64) -> (String, f64, f64, f64) {
        (name.into(), used, value, sigma)
    }

    #[test]
    fn moves_are_measured_in_sigmas() {
        let d = decide(&[v("a", 0.5, 0.6, 0.1), v("b", 1.0, 1.04, 0.1)], 0.5).unwrap();
        assert!(!d.converged);
        assert!((d.moves[0].sigmas - 1.0).abs() < 1e-12);
        assert!(d.moves[0].moved);
        assert!(!d.moves[1].moved, "0.4 σ is within 0.5 σ");
        let d = decide(&[v("a", 0.5, 0.54, 0.1)], 0.5).unwrap();
        assert!(d.converged);
    }

    #[test]
    fn zero_sigma_converges_only_on_equal_values() {
        assert!(decide(&[v("a", 1.0, 1.0, 0.0)], 0.5).unwrap().converged);
        let d = decide(&[v("a", 1.0, 1.1, 0.0)], 0.5).unwrap();
        assert!(!d.converged);
        assert!(d.moves[0].sigmas.is_infinite());
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(decide(&[v("a", f64::NAN, 1.0, 0.1)], 0.5).is_err());
        assert!(decide(&[v("a", 1.0, 1.0, -0.1)], 0.5).is_err());
        assert!(decide(&[], 0.0).is_err());
    }
}
