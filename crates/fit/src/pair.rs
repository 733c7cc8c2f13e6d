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
    /// Whether the residual fell below the tolerance (false for a
    /// [`PairCompromise`]).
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
    /// Set when the target contours do not cross and `x` is instead the
    /// interior least-squares compromise whose misses lie within the fits'
    /// noise (see [`PairCompromise`]); `None` for an exact solution.
    #[serde(default)]
    pub compromise: Option<PairCompromise>,
}

/// 95 % quantile of χ² with 2 degrees of freedom: its CDF is 1 − e^(−q/2),
/// so the quantile is −2 ln 0.05.
pub const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// An accepted least-squares compromise of the pair solve: the two fitted
/// target contours miss each other inside the box, and the point of least
/// residual misses both targets by no more than the fits' own uncertainty.
///
/// The test: if the true mean responses' contours did cross at `x`, the
/// fitted surfaces' misses `r_i = s_i(x) − t_i` there would be the fits'
/// estimation errors, independent (two rigs, separate simulations) and
/// about normal with the standard errors of the fitted means `se_i(x)`
/// ([`Surface2::prediction_se`]). Then `χ² = Σ (r_i/se_i)²` follows χ² with
/// 2 degrees of freedom and exceeds [`CHI2_2DOF_95`] with 5 % probability:
/// a smaller miss cannot be told from a crossing. The `se_i` come from
/// residual standard errors with few degrees of freedom (3 for a 9-point
/// CCD), whose t-like heavier tails would allow a larger limit; keeping the
/// normal-theory limit accepts fewer compromises, not more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairCompromise {
    /// The targets `[t1, t2]`.
    pub targets: [f64; 2],
    /// `[s1(x) − t1, s2(x) − t2]` at the compromise (response units).
    pub misses: [f64; 2],
    /// Standard errors of the two fitted means at `x` (response units).
    pub prediction_se: [f64; 2],
    /// `Σ (misses_i / prediction_se_i)²`.
    pub chi2: f64,
    /// The acceptance limit, [`CHI2_2DOF_95`].
    pub chi2_limit: f64,
    /// Plain-language warning naming both misses and their noise.
    pub warning: String,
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
/// When no start converges and the best point is interior, noisy surfaces'
/// contours may just miss each other: if both misses lie within the fits'
/// noise the point is returned with [`PairSolution::compromise`] set (its
/// warning names both misses); callers must pass that warning on.
///
/// Errors: when no start converges, a best point on the box boundary with a
/// nonzero residual is [`FitError::PairNotReachable`] (widen the design); an
/// interior one that misses by more than the noise is
/// [`FitError::PairNotConverged`].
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

/// Try each start in turn; return the first converged solution. If none
/// converges, the attempt with the smallest residual decides: an interior
/// one within the fits' noise is a [`PairCompromise`], anything else the
/// error of that attempt. Exact solutions are always preferred to a
/// compromise, whichever start finds them.
pub(crate) fn solve_pair_multistart(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    starts: &[[f64; 2]],
) -> Result<PairSolution, FitError> {
    check_args(s1, t1, s2, t2, lo, hi)?;
    let mut best: Option<Attempt> = None;
    for &start in starts {
        let a = levenberg_marquardt(s1, t1, s2, t2, lo, hi, start);
        if a.converged {
            return finish(s1, t1, s2, t2, lo, hi, a);
        }
        if best.as_ref().is_none_or(|b| a.residual < b.residual) {
            best = Some(a);
        }
    }
    finish(s1, t1, s2, t2, lo, hi, best.expect("at least one start"))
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
    check_args(s1, t1, s2, t2, lo, hi)?;
    let a = levenberg_marquardt(s1, t1, s2, t2, lo, hi, start);
    finish(s1, t1, s2, t2, lo, hi, a)
}

fn check_args(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
) -> Result<(), FitError> {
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
    Ok(())
}

/// Where one Levenberg–Marquardt run ended.
struct Attempt {
    x: [f64; 2],
    residual: f64,
    iterations: usize,
    converged: bool,
    on_boundary: bool,
}

/// Projected Levenberg–Marquardt on `[s1 − t1, s2 − t2]` from `start`.
fn levenberg_marquardt(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    start: [f64; 2],
) -> Attempt {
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
    let eps = 1e-12;
    let on_boundary =
        (0..2).any(|k| (x[k] - lo[k]) <= eps * width[k] || (hi[k] - x[k]) <= eps * width[k]);
    Attempt {
        x,
        residual: rn,
        iterations,
        converged,
        on_boundary,
    }
}

/// The compromise at an interior point where the solve stalled, if its
/// misses lie within the fits' noise (the test of [`PairCompromise`]).
fn compromise(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    x: [f64; 2],
) -> Option<PairCompromise> {
    let misses = residual_vec(s1, t1, s2, t2, x);
    let se = [s1.prediction_se(x), s2.prediction_se(x)];
    // No noise estimate (a saturated fit, dof 0): nothing to compare with.
    if se.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return None;
    }
    let chi2 = (misses[0] / se[0]).powi(2) + (misses[1] / se[1]).powi(2);
    // (NaN fails the test: the se are finite and positive, the misses too.)
    if chi2.is_nan() || chi2 > CHI2_2DOF_95 {
        return None;
    }
    let mut c = PairCompromise {
        targets: [t1, t2],
        misses,
        prediction_se: se,
        chi2,
        chi2_limit: CHI2_2DOF_95,
        warning: String::new(),
    };
    c.warning = compromise_warning(&c, x, ["x1", "x2"], ["surface 1", "surface 2"], "");
    Some(c)
}

/// The compromise's warning with names for the unknowns and responses.
pub(crate) fn compromise_warning(
    c: &PairCompromise,
    x: [f64; 2],
    xnames: [&str; 2],
    responses: [&str; 2],
    unit: &str,
) -> String {
    format!(
        "the two target contours do not cross inside the design box; ({} = {:.4}, {} = {:.4}) is \
         the least-squares compromise: {} misses its target {:.3}{unit} by {:+.3}{unit} (standard \
         error of the fit there {:.3}{unit}), {} misses {:.3}{unit} by {:+.3}{unit} (standard \
         error {:.3}{unit}); χ² = {:.2} ≤ {:.2}, within the fits' noise at 95 %, so it is accepted \
         as the calibration. At such a point the two contours touch (their gradients are \
         parallel), so linearised sensitivities there are unbounded: the Monte Carlo spread is the \
         uncertainty. Replicate or refine the design to separate the contours",
        xnames[0],
        x[0],
        xnames[1],
        x[1],
        responses[0],
        c.targets[0],
        c.misses[0],
        c.prediction_se[0],
        responses[1],
        c.targets[1],
        c.misses[1],
        c.prediction_se[1],
        c.chi2,
        c.chi2_limit
    )
}

/// Newton's method on f = ½|r|² from where Levenberg–Marquardt stalled.
///
/// Gauss–Newton drops the second-order term Σ rᵢ ∇²sᵢ of f's Hessian, which
/// is exact at a zero residual but not at a compromise (r ≠ 0), so there it
/// creeps, especially along a direction where the Jacobian is nearly
/// singular. The surfaces are quadratics, so the full Hessian is cheap and
/// exact; steps are projected into the box and halved until f decreases.
fn polish_minimum(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    a: Attempt,
) -> Attempt {
    let hess = |s: &Surface2| {
        let [_, _, _, b11, b22, b12] = s.coeffs;
        [[2.0 * b11, b12], [b12, 2.0 * b22]]
    };
    let (h1, h2) = (hess(s1), hess(s2));
    let f = |x: [f64; 2]| 0.5 * norm(residual_vec(s1, t1, s2, t2, x)).powi(2);
    let mut x = a.x;
    let mut iterations = a.iterations;
    for _ in 0..50 {
        let r = residual_vec(s1, t1, s2, t2, x);
        let j = jacobian(s1, s2, x);
        let g = [
            j[0][0] * r[0] + j[1][0] * r[1],
            j[0][1] * r[0] + j[1][1] * r[1],
        ];
        // Stationary to rounding: |∇f| ≤ 1e-13 |J| |r|.
        let jn = (j[0][0].powi(2) + j[0][1].powi(2) + j[1][0].powi(2) + j[1][1].powi(2)).sqrt();
        if g[0].hypot(g[1]) <= 1e-13 * jn * norm(r) {
            break;
        }
        iterations += 1;
        let mut h = [[0.0; 2]; 2];
        for p in 0..2 {
            for q in 0..2 {
                h[p][q] = j[0][p] * j[0][q] + j[1][p] * j[1][q] + r[0] * h1[p][q] + r[1] * h2[p][q];
            }
        }
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        // Newton where the Hessian is positive definite, else steepest
        // descent scaled by the Gauss–Newton curvature.
        let mut step = if h[0][0] > 0.0 && det > 0.0 {
            [
                -(h[1][1] * g[0] - h[0][1] * g[1]) / det,
                -(h[0][0] * g[1] - h[1][0] * g[0]) / det,
            ]
        } else {
            let c = (jn * jn).max(1e-300);
            [-g[0] / c, -g[1] / c]
        };
        let f0 = f(x);
        let mut moved = false;
        for _ in 0..40 {
            let xn = [
                (x[0] + step[0]).clamp(lo[0], hi[0]),
                (x[1] + step[1]).clamp(lo[1], hi[1]),
            ];
            if f(xn) < f0 {
                moved = xn != x;
                x = xn;
                break;
            }
            step = [0.5 * step[0], 0.5 * step[1]];
        }
        if !moved {
            break;
        }
    }
    let width = [hi[0] - lo[0], hi[1] - lo[1]];
    let eps = 1e-12;
    Attempt {
        x,
        residual: norm(residual_vec(s1, t1, s2, t2, x)),
        iterations,
        converged: false,
        on_boundary: (0..2)
            .any(|k| (x[k] - lo[k]) <= eps * width[k] || (hi[k] - x[k]) <= eps * width[k]),
    }
}

/// The solution from where the solve ended: exact, an accepted compromise,
/// or the error that says why neither.
fn finish(
    s1: &Surface2,
    t1: f64,
    s2: &Surface2,
    t2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    a: Attempt,
) -> Result<PairSolution, FitError> {
    // An interior stall is polished to the residual's true minimum before
    // it is judged (it may slide onto the boundary while polished).
    let a = if a.converged || a.on_boundary {
        a
    } else {
        polish_minimum(s1, t1, s2, t2, lo, hi, a)
    };
    let accepted = if a.converged {
        None
    } else if a.on_boundary {
        return Err(FitError::PairNotReachable {
            x0: a.x[0],
            x1: a.x[1],
            residual: a.residual,
            iterations: a.iterations,
        });
    } else {
        match compromise(s1, t1, s2, t2, a.x) {
            Some(c) => Some(c),
            None => {
                return Err(FitError::PairNotConverged {
                    x0: a.x[0],
                    x1: a.x[1],
                    residual: a.residual,
                    iterations: a.iterations,
                });
            }
        }
    };
    let j = jacobian(s1, s2, a.x);
    Ok(PairSolution {
        x: a.x,
        converged: a.converged,
        iterations: a.iterations,
        residual: a.residual,
        jacobian: j,
        jacobian_condition: condition2(j),
        on_boundary: a.on_boundary,
        compromise: accepted,
    })
}
