//! Second-order response surfaces in two variables.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::lsq;
use crate::poly::{check_finite, quad_form, summary};
use crate::pure_error::{PureError, pure_error_groups};

/// A response surface `y = b0 + b1 x1 + b2 x2 + b11 x1² + b22 x2² + b12 x1 x2`
/// fitted by least squares, with the first-order plane's fit alongside for
/// side-by-side reporting.
///
/// A first-order surface ([`fit_surface2_first_order`]) has `order == 1` and
/// b11 = b22 = b12 = 0 with zero variance, so every function taking a
/// `Surface2` works for both orders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Surface2 {
    /// Coefficients `[b0, b1, b2, b11, b22, b12]`.
    pub coeffs: [f64; 6],
    /// R² of this surface.
    pub r2: f64,
    /// R² of the first-order plane `b0 + b1 x1 + b2 x2` fitted to the same data.
    pub r2_first_order: f64,
    /// Residual standard error √(SSE/(n − p)); 0 when n = p (unknown, see `dof`).
    pub residual_se: f64,
    /// 6×6 coefficient covariance (XᵀX)⁻¹ σ̂², in the order of `coeffs`.
    pub covariance: Vec<Vec<f64>>,
    /// Number of points fitted.
    pub n: usize,
    /// Componentwise smallest design point.
    pub x_min: [f64; 2],
    /// Componentwise largest design point.
    pub x_max: [f64; 2],
    /// 2 for the full quadratic, 1 for the plane.
    pub order: usize,
    /// Residual degrees of freedom n − p (p = 6 or 3). A 9-point CCD with
    /// the quadratic has 3: intervals need Student-t quantiles.
    pub dof: usize,
    /// R² adjusted for the number of coefficients.
    pub adjusted_r2: f64,
    /// Adjusted R² of the first-order plane.
    pub adjusted_r2_first_order: f64,
    /// Coefficients of the first-order plane `[b0, b1, b2]`.
    pub coeffs_first_order: [f64; 3],
    /// Residual sum of squares.
    pub sse: f64,
    /// (XᵀX)⁻¹, 6×6 (zero rows/columns for terms a first-order surface omits).
    pub xtx_inv: Vec<Vec<f64>>,
    /// Pure-error noise estimate when design points are replicated.
    pub pure_error: Option<PureError>,
}

pub(crate) fn basis2(x: [f64; 2]) -> [f64; 6] {
    [1.0, x[0], x[1], x[0] * x[0], x[1] * x[1], x[0] * x[1]]
}

impl Surface2 {
    /// Fitted mean response at `x`.
    pub fn predict(&self, x: [f64; 2]) -> f64 {
        basis2(x).iter().zip(&self.coeffs).map(|(a, b)| a * b).sum()
    }

    /// Gradient `[∂y/∂x1, ∂y/∂x2]` at `x`.
    pub fn gradient(&self, x: [f64; 2]) -> [f64; 2] {
        let [_, b1, b2, b11, b22, b12] = self.coeffs;
        [
            b1 + 2.0 * b11 * x[0] + b12 * x[1],
            b2 + 2.0 * b22 * x[1] + b12 * x[0],
        ]
    }

    /// Standard error of the fitted mean at `x` from the coefficient covariance.
    pub fn prediction_se(&self, x: [f64; 2]) -> f64 {
        quad_form(&self.covariance, &basis2(x)).max(0.0).sqrt()
    }

    /// Same surface with other coefficients (used by the Monte Carlo).
    pub(crate) fn with_coeffs(&self, coeffs: [f64; 6]) -> Surface2 {
        Surface2 {
            coeffs,
            ..self.clone()
        }
    }
}

fn check_inputs(what: &'static str, x: &[[f64; 2]], y: &[f64], p: usize) -> Result<(), FitError> {
    if x.len() != y.len() {
        return Err(FitError::LengthMismatch {
            what,
            x_len: x.len(),
            y_len: y.len(),
        });
    }
    if x.len() < p {
        return Err(FitError::TooFewPoints {
            what,
            n: x.len(),
            needed: p,
        });
    }
    let flat: Vec<f64> = x.iter().flatten().copied().collect();
    if let Some(i) = flat.iter().position(|v| !v.is_finite()) {
        return Err(FitError::NonFinite {
            what,
            field: if i % 2 == 0 { "x1" } else { "x2" },
            index: i / 2,
            value: flat[i],
        });
    }
    check_finite(what, "y", y)
}

fn plane(x: &[[f64; 2]], y: &[f64], what: &'static str) -> Result<lsq::Lsq, FitError> {
    let rows: Vec<Vec<f64>> = x.iter().map(|p| vec![1.0, p[0], p[1]]).collect();
    lsq::solve(&rows, y).map_err(|s| FitError::SingularDesign {
        what,
        ratio: s.ratio,
    })
}

fn bounds(x: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in x {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Fit the full second-order surface (6 coefficients) to responses `y` at
/// design points `x`; also fits the first-order plane for comparison.
///
/// Errors: lengths differ, fewer than 6 points, non-finite values, or a
/// design that cannot separate the six terms (e.g. all points on a line).
pub fn fit_surface2(x: &[[f64; 2]], y: &[f64]) -> Result<Surface2, FitError> {
    const WHAT: &str = "second-order response surface";
    check_inputs(WHAT, x, y, 6)?;
    let rows: Vec<Vec<f64>> = x.iter().map(|&p| basis2(p).to_vec()).collect();
    let q = lsq::solve(&rows, y).map_err(|s| FitError::SingularDesign {
        what: WHAT,
        ratio: s.ratio,
    })?;
    let l = plane(x, y, WHAT)?;
    let n = x.len();
    let sst = lsq::sst(y);
    let (r2, adjusted_r2, residual_se) = summary(q.sse, sst, n, 6);
    let (r2_1, adj_1, _) = summary(l.sse, sst, n, 3);
    let s2 = residual_se * residual_se;
    let (x_min, x_max) = bounds(x);
    Ok(Surface2 {
        coeffs: q.coeffs.clone().try_into().expect("six coefficients"),
        r2,
        r2_first_order: r2_1,
        residual_se,
        covariance: q
            .xtx_inv
            .iter()
            .map(|r| r.iter().map(|v| v * s2).collect())
            .collect(),
        n,
        x_min,
        x_max,
        order: 2,
        dof: n - 6,
        adjusted_r2,
        adjusted_r2_first_order: adj_1,
        coeffs_first_order: l.coeffs.clone().try_into().expect("three coefficients"),
        sse: q.sse,
        xtx_inv: q.xtx_inv,
        pure_error: pure_error_groups(x, y, q.sse, n - 6),
    })
}

/// Fit only the first-order plane `b0 + b1 x1 + b2 x2`, returned as a
/// [`Surface2`] with `order == 1` and zero (and zero-variance) quadratic
/// terms, so it can be solved and propagated like the full surface.
pub fn fit_surface2_first_order(x: &[[f64; 2]], y: &[f64]) -> Result<Surface2, FitError> {
    const WHAT: &str = "first-order response surface";
    check_inputs(WHAT, x, y, 3)?;
    let l = plane(x, y, WHAT)?;
    let n = x.len();
    let (r2, adjusted_r2, residual_se) = summary(l.sse, lsq::sst(y), n, 3);
    let s2 = residual_se * residual_se;
    let mut xtx_inv = vec![vec![0.0; 6]; 6];
    for i in 0..3 {
        for j in 0..3 {
            xtx_inv[i][j] = l.xtx_inv[i][j];
        }
    }
    let (x_min, x_max) = bounds(x);
    Ok(Surface2 {
        coeffs: [l.coeffs[0], l.coeffs[1], l.coeffs[2], 0.0, 0.0, 0.0],
        r2,
        r2_first_order: r2,
        residual_se,
        covariance: xtx_inv
            .iter()
            .map(|r| r.iter().map(|v| v * s2).collect())
            .collect(),
        n,
        x_min,
        x_max,
        order: 1,
        dof: n - 3,
        adjusted_r2,
        adjusted_r2_first_order: adjusted_r2,
        coeffs_first_order: [l.coeffs[0], l.coeffs[1], l.coeffs[2]],
        sse: l.sse,
        xtx_inv,
        pure_error: pure_error_groups(x, y, l.sse, n - 3),
    })
}
