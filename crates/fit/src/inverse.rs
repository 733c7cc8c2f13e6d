//! Inverse solve of a one-variable fit: which x gives the lab target.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::poly::PolyFit;

/// A target closer than this fraction of the range width to either end of
/// the range is flagged `near_edge`: the fit is least reliable there (its
/// prediction variance is largest at the ends) and a small change in the
/// target or the fit pushes the answer out of the design.
pub const EDGE_FRACTION: f64 = 0.10;

/// Relative slack (of the range width) allowed when checking that the solve
/// range lies inside the fitted design range, so that a range copied from
/// rounded design values is not rejected for a last-digit difference.
const RANGE_SLACK: f64 = 1e-9;

/// The x that reproduces a target response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseSolution {
    /// The solution, inside [lo, hi].
    pub x: f64,
    /// The target it reproduces.
    pub target: f64,
    /// Slope dy/dx of the fit at the solution.
    pub slope: f64,
    /// Smallest predicted response over [lo, hi].
    pub response_min: f64,
    /// Largest predicted response over [lo, hi].
    pub response_max: f64,
    /// Range searched.
    pub lo: f64,
    /// Range searched.
    pub hi: f64,
    /// Whether the fit is monotone over [lo, hi] (always for order 1; for
    /// order 2 when the turning point lies outside the range).
    pub monotone: bool,
    /// Whether the solution lies within [`EDGE_FRACTION`] of the range width
    /// from either end.
    pub near_edge: bool,
}

pub(crate) fn check_range(lo: f64, hi: f64) -> Result<(), FitError> {
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(FitError::InvalidRange { lo, hi });
    }
    Ok(())
}

/// Predicted response range over [lo, hi] and the turning point of a
/// quadratic if it lies strictly inside.
fn response_range(fit: &PolyFit, lo: f64, hi: f64) -> (f64, f64, Option<f64>) {
    let (a, b) = (fit.predict(lo), fit.predict(hi));
    let (mut rmin, mut rmax) = (a.min(b), a.max(b));
    let mut turning = None;
    if fit.order == 2 && fit.coeffs[2] != 0.0 {
        let v = -fit.coeffs[1] / (2.0 * fit.coeffs[2]);
        if v > lo && v < hi {
            let fv = fit.predict(v);
            rmin = rmin.min(fv);
            rmax = rmax.max(fv);
            turning = Some(v);
        }
    }
    (rmin, rmax, turning)
}

/// Which x in [lo, hi] makes the fit equal to `target`.
///
/// [lo, hi] must lie inside the fitted design range [x_min, x_max]: the
/// fit is never extrapolated. A target outside the predicted response range
/// over [lo, hi] is [`FitError::TargetOutsideRange`] (widen the design).
///
/// Root choice for order 2: the root inside [lo, hi]. If the quadratic turns
/// over inside the range and both roots are inside, the answer is ambiguous
/// and the solve refuses with [`FitError::TwoRoots`] rather than guess: a
/// calibration response that is not monotone over its design cannot pick a
/// parameter value, and the message says how to fix the design. Orders other
/// than 1 and 2 give [`FitError::UnsupportedOrder`].
pub fn solve_inverse(
    fit: &PolyFit,
    target: f64,
    lo: f64,
    hi: f64,
) -> Result<InverseSolution, FitError> {
    check_range(lo, hi)?;
    if !target.is_finite() {
        return Err(FitError::NonFinite {
            what: "inverse solve",
            field: "target",
            index: 0,
            value: target,
        });
    }
    let slack = RANGE_SLACK * (hi - lo);
    if lo < fit.x_min - slack || hi > fit.x_max + slack {
        return Err(FitError::RangeBeyondDesign {
            lo,
            hi,
            x_min: fit.x_min,
            x_max: fit.x_max,
        });
    }
    if fit.order == 0 || fit.order > 2 {
        return Err(FitError::UnsupportedOrder { order: fit.order });
    }
    let (rmin, rmax, turning) = response_range(fit, lo, hi);
    if !(target >= rmin && target <= rmax) || rmin == rmax {
        return Err(FitError::TargetOutsideRange {
            target,
            response_min: rmin,
            response_max: rmax,
            lo,
            hi,
        });
    }
    let x = match turning {
        // Monotone over the range (order 1, or a quadratic turning outside):
        // exactly one root, found by safeguarded bisection + Newton on the
        // bracketing range. Bisection on a bracketed monotone function
        // cannot miss, and is exact to f64 resolution.
        None => bracketed_root(fit, target, lo, hi),
        Some(v) => {
            // Two monotone branches [lo, v] and [v, hi]; the target may lie on either or both.
            let on = |a: f64, b: f64| {
                let (fa, fb) = (fit.predict(a) - target, fit.predict(b) - target);
                fa * fb <= 0.0
            };
            match (on(lo, v), on(v, hi)) {
                (true, true) => {
                    let x1 = bracketed_root(fit, target, lo, v);
                    let x2 = bracketed_root(fit, target, v, hi);
                    if (x2 - x1).abs() <= 1e-12 * (hi - lo) {
                        // Target equals the extremum: a double root.
                        x1
                    } else {
                        return Err(FitError::TwoRoots {
                            target,
                            x1,
                            x2,
                            turning_point: v,
                            lo,
                            hi,
                        });
                    }
                }
                (true, false) => bracketed_root(fit, target, lo, v),
                (false, true) => bracketed_root(fit, target, v, hi),
                (false, false) => unreachable!("target inside the response range lies on a branch"),
            }
        }
    };
    let margin = EDGE_FRACTION * (hi - lo);
    Ok(InverseSolution {
        x,
        target,
        slope: fit.derivative(x),
        response_min: rmin,
        response_max: rmax,
        lo,
        hi,
        monotone: turning.is_none(),
        near_edge: x - lo < margin || hi - x < margin,
    })
}

/// Root of fit(x) = target on [a, b], where fit − target changes sign (or
/// vanishes) and is monotone.
pub(crate) fn bracketed_root(fit: &PolyFit, target: f64, a: f64, b: f64) -> f64 {
    let g = |x: f64| fit.predict(x) - target;
    let (mut a, mut b) = (a, b);
    let (mut ga, gb) = (g(a), g(b));
    if ga == 0.0 {
        return a;
    }
    if gb == 0.0 {
        return b;
    }
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        let gm = g(m);
        if gm == 0.0 || (b - a) <= 4.0 * f64::EPSILON * m.abs().max(1e-300) {
            return m;
        }
        if (gm < 0.0) == (ga < 0.0) {
            a = m;
            ga = gm;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}
