//! Simultaneous solve of two response surfaces for two unknowns.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::surface::Surface2;

/// Iteration cap of the Levenberg–Marquardt solve. Two smooth quadratics
/// converge in well under 50 iterations from inside the box; the cap only
/// bounds pathological (flat) draws in the Monte Carlo.
pub const PAIR_MAX_ITERATIONS: usize = 200;

/// The point where both surfaces reach their targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairSolution {
    /// The solution `[x1, x2]` inside the box.
    pub x: [f64; 2],
    /// Whether the residual fell below the tolerance.
    pub converged: bool,
    /// Iterations used.
    pub iterations: usize,
    /// Euclidean norm of `[s1(x) − t1, s2(x) − t2]` (response units).
    pub residual: f64,
    /// Jacobian at `x`: `jacobian[i][j] = ∂s_i/∂x_j`.
    pub jacobian: [[f64; 2]; 2],
    /// 2-norm condition number σ_max/σ_min of the Jacobian (1e300 if
    /// singular, so that the value survives JSON).
    /// It depends on the units of responses and variables; the scale-free
    /// measure is the angle between the contours (see `pair_identifiability`).
    pub jacobian_condition: f64,
    /// Whether `x` lies on the box boundary.
    pub on_boundary: bool,
}

/// Singular values of a 2×2 matrix, largest first.
pub(crate) fn singular_values2(m: [[f64; 2]; 2]) -> (f64, f64) {
    let [[a, b], [c, d]] = m;
    // σ² are the eigenvalues of MᵀM: (S ± √(S² − 4 det²))/2 with S = ‖M‖_F².
    let s = a * a + b * b + c * c + d * d;
    let det = a * d - b * c;
    let disc = (s * s - 4.0 * det * det).max(0.0).sqrt();
    let smax = (0.5 * (s + disc)).sqrt();
    // σ_min from det/σ_max avoids cancellation in (S − disc).
    let smin = if smax > 0.0 { det.abs() / smax } else { 0.0 };
    (smax, smin)
}

pub(crate) fn condition2(m: [[f64; 2]; 2]) -> f64 {
    let (smax, smin) = singular_values2(m);
    if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    }
}

pub(crate) fn jacobian(s1: &Surface2, s2: &Surface2, x: [f64; 2]) -> [[f64; 2]; 2] {
    [s1.gradient(x), s2.gradient(x)]
}

fn residual_vec(s1: &Surface2, t1: f64, s2: &Surface2, t2: f64, x: [f64; 2]) -> [f64; 2] {
    [s1.predict(x) - t1, s2.predict(x) - t2]
}

fn norm(r: [f64; 2]) -> f64 {
    r[0].hypot(r[1])
}

/// Solve `s1(x) = t1`, `s2(x) = t2` for `x` inside the box [lo, hi] by
/// projected Levenberg–Marquardt from the design centre (lo + hi)/2.
///
/// If the solve from the centre stalls (a local minimum of the residual, or
/// a boundary point), it is retried from the four points at ¼ and ¾ of the
/// box in each variable; the first start that converges wins, so the
/// centre's basin is always preferred when two intersections exist.
///
/// The box must lie inside both surfaces' design ranges (never extrapolate):
/// otherwise [`FitError::BoxBeyondDesign`].
///
/// Errors: when no start converges, a best point on the box boundary with a
/// nonzero residual is [`FitError::PairNotReachable`] (widen the design); an
/// interior one is [`FitError::PairNotConverged`].
pub fn solve_pair(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
) -> Result<PairSolution, FitError> {
    let at = |f0: f64, f1: f64| [lo[0] + f0 * (hi[0] - lo[0]), lo[1] + f1 * (hi[1] - lo[1])];
    let starts = [
        at(0.5, 0.5),
        at(0.25, 0.25),
        at(0.75, 0.25),
        at(0.25, 0.75),
        at(0.75, 0.75),
    ];
    solve_pair_multistart(s1, t1, s2, t2, lo, hi, &starts)
}

/// Try each start in turn; return the first converged solution, else the
/// error of the attempt with the smallest residual.
pub(crate) fn solve_pair_multistart(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    starts: &[[f64; 2]],
) -> Result<PairSolution, FitError> {
    let mut best: Option<(f64, FitError)> = None;
    for &start in starts {
        match solve_pair_from(s1, t1, s2, t2, lo, hi, start) {
            Ok(s) => return Ok(s),
            Err(e) => {
                let r = match &e {
                    FitError::PairNotReachable { residual, .. }
                    | FitError::PairNotConverged { residual, .. } => *residual,
                    // Argument errors do not depend on the start.
                    _ => return Err(e),
                };
                if best.as_ref().is_none_or(|(b, _)| r < *b) {
                    best = Some((r, e));
                }
            }
        }
    }
    Err(best.map(|(_, e)| e).expect("at least one start"))
}

fn check_box(s1: &Surface2, s2: &Surface2, lo: [f64; 2], hi: [f64; 2]) -> Result<(), FitError> {
    for k in 0..2 {
        crate::inverse::check_range(lo[k], hi[k])?;
        // Slack of 1e-9 of the width, so a box copied from rounded design
        // values is not rejected for a last-digit difference.
        let slack = 1e-9 * (hi[k] - lo[k]);
        let x_min = s1.x_min[k].max(s2.x_min[k]);
        let x_max = s1.x_max[k].min(s2.x_max[k]);
        if lo[k] < x_min - slack || hi[k] > x_max + slack {
            return Err(FitError::BoxBeyondDesign {
                variable: k + 1,
                lo: lo[k],
                hi: hi[k],
                x_min,
                x_max,
            });
        }
    }
    Ok(())
}

/// [`solve_pair`] from a given starting point (clamped into the box). The
/// Monte Carlo starts each draw from the nominal solution so that every
/// draw follows the same branch of the intersection.
pub fn solve_pair_from(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    start: [f64; 2],
) -> Result<PairSolution, FitError> {
    check_box(s1, s2, lo, hi)?;
    for (i, t) in [t1, t2].into_iter().enumerate() {
        if !t.is_finite() {
            return Err(FitError::NonFinite {
                what: "pair solve",
                field: "target",
                index: i,
                value: t,
            });
        }
    }
    let clamp = |x: [f64; 2]| [x[0].clamp(lo[0], hi[0]), x[1].clamp(lo[1], hi[1])];
    let mut x = clamp(start);
    let mut r = residual_vec(s1, t1, s2, t2, x);
    let mut rn = norm(r);
    // Tolerance: 1e-10 of the response scale. The responses are smooth
    // quadratics, so once inside the basin Gauss–Newton converges
    // quadratically to rounding level; 1e-10 is far below any lab precision.
    let scale = 1.0_f64.max(t1.abs()).max(t2.abs());
    let tol = 1e-10 * scale;
    let width = [hi[0] - lo[0], hi[1] - lo[1]];
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = rn <= tol;
    while !converged && iterations < PAIR_MAX_ITERATIONS {
        iterations += 1;
        let j = jacobian(s1, s2, x);
        // Normal equations (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀ r, 2×2.
        let a11 = j[0][0] * j[0][0] + j[1][0] * j[1][0];
        let a22 = j[0][1] * j[0][1] + j[1][1] * j[1][1];
        let a12 = j[0][0] * j[0][1] + j[1][0] * j[1][1];
        let g1 = j[0][0] * r[0] + j[1][0] * r[1];
        let g2 = j[0][1] * r[0] + j[1][1] * r[1];
        let mut improved = false;
        // Inner loop: raise λ until the projected step lowers the residual.
        for _ in 0..60 {
            // Marquardt scaling, floored so a zero gradient column still damps.
            let d1 = a11.max(1e-12 * (a11 + a22).max(1e-300));
            let d2 = a22.max(1e-12 * (a11 + a22).max(1e-300));
            let m11 = a11 + lambda * d1;
            let m22 = a22 + lambda * d2;
            let det = m11 * m22 - a12 * a12;
            if !(det.is_finite()) || det <= 0.0 {
                lambda *= 10.0;
                continue;
            }
            let dx = [(-g1 * m22 + g2 * a12) / det, (-g2 * m11 + g1 * a12) / det];
            let xn = clamp([x[0] + dx[0], x[1] + dx[1]]);
            let rnew = residual_vec(s1, t1, s2, t2, xn);
            let rnn = norm(rnew);
            if rnn < rn {
                let moved = ((xn[0] - x[0]) / width[0])
                    .abs()
                    .max(((xn[1] - x[1]) / width[1]).abs());
                x = xn;
                r = rnew;
                rn = rnn;
                lambda = (lambda / 3.0).max(1e-12);
                improved = moved > 0.0;
                break;
            }
            lambda *= 4.0;
        }
        converged = rn <= tol;
        if !improved {
            break;
        }
    }
    let j = jacobian(s1, s2, x);
    let eps = 1e-12;
    let on_boundary =
        (0..2).any(|k| (x[k] - lo[k]) <= eps * width[k] || (hi[k] - x[k]) <= eps * width[k]);
    if !converged {
        return Err(if on_boundary {
            FitError::PairNotReachable {
                x0: x[0],
                x1: x[1],
                residual: rn,
                iterations,
            }
        } else {
            FitError::PairNotConverged {
                x0: x[0],
                x1: x[1],
                residual: rn,
                iterations,
            }
        });
    }
    Ok(PairSolution {
        x,
        converged,
        iterations,
        residual: rn,
        jacobian: j,
        jacobian_condition: condition2(j),
        on_boundary,
    })
}
