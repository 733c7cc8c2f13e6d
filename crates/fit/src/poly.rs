//! Polynomial fits in one variable.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::lsq;
use crate::pure_error::{PureError, pure_error_1d};

/// A least-squares polynomial `y = c0 + c1 x + c2 x² + …` with its
/// goodness of fit and coefficient covariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolyFit {
    /// Polynomial order (1 = straight line, 2 = quadratic).
    pub order: usize,
    /// Coefficients, constant first: `coeffs[k]` multiplies `x^k`.
    pub coeffs: Vec<f64>,
    /// Coefficient of determination, 1 − SSE/SST. When all y are equal
    /// (SST = 0) it is reported as 1 if the fit is exact and 0 otherwise.
    pub r2: f64,
    /// R² adjusted for the number of coefficients,
    /// 1 − (1 − R²)(n − 1)/(n − p). Equal to `r2` when n = p (nothing to adjust with).
    pub adjusted_r2: f64,
    /// Residual standard error √(SSE/(n − p)); 0 when n = p (unknown, see `dof`).
    pub residual_se: f64,
    /// Coefficient covariance (XᵀX)⁻¹ σ̂², σ̂ = `residual_se`. All zeros when
    /// `dof == 0`: the uncertainty is then unknown, not zero, and the
    /// uncertainty functions refuse such a fit.
    pub covariance: Vec<Vec<f64>>,
    /// Number of points fitted.
    pub n: usize,
    /// Smallest x fitted (the design range; never extrapolate beyond it).
    pub x_min: f64,
    /// Largest x fitted.
    pub x_max: f64,
    /// Residual degrees of freedom n − (order + 1); the Student-t dof of
    /// any interval built from `residual_se`.
    pub dof: usize,
    /// Residual sum of squares.
    pub sse: f64,
    /// (XᵀX)⁻¹ itself, so that the covariance can be rescaled with another
    /// noise estimate (e.g. the pure error).
    pub xtx_inv: Vec<Vec<f64>>,
    /// Pure-error estimate of the simulation noise, present when some x
    /// values are repeated (replicated design points).
    pub pure_error: Option<PureError>,
}

impl PolyFit {
    /// Fitted mean response at `x`.
    pub fn predict(&self, x: f64) -> f64 {
        // Horner's scheme: fewer roundings than summing powers.
        self.coeffs.iter().rev().fold(0.0, |acc, c| acc * x + c)
    }

    /// First derivative dy/dx of the fitted polynomial at `x`.
    pub fn derivative(&self, x: f64) -> f64 {
        self.coeffs
            .iter()
            .enumerate()
            .skip(1)
            .rev()
            .fold(0.0, |acc, (k, c)| acc * x + k as f64 * c)
    }

    /// Basis vector (1, x, x², …) of the fit at `x`.
    pub fn basis(&self, x: f64) -> Vec<f64> {
        basis(x, self.order)
    }

    /// Standard error of the fitted mean at `x`: √(φᵀ C φ) with φ the basis
    /// at `x` and C the coefficient covariance. This is the uncertainty of
    /// the curve, not of a new single simulation (which adds `residual_se`²).
    pub fn prediction_se(&self, x: f64) -> f64 {
        quad_form(&self.covariance, &self.basis(x)).max(0.0).sqrt()
    }

    /// Variance of the fitted mean at `x` per unit σ², φᵀ(XᵀX)⁻¹φ; multiply
    /// by any noise variance estimate.
    pub fn leverage(&self, x: f64) -> f64 {
        quad_form(&self.xtx_inv, &self.basis(x)).max(0.0)
    }
}

pub(crate) fn basis(x: f64, order: usize) -> Vec<f64> {
    let mut b = Vec::with_capacity(order + 1);
    let mut p = 1.0;
    for _ in 0..=order {
        b.push(p);
        p *= x;
    }
    b
}

pub(crate) fn quad_form(m: &[Vec<f64>], v: &[f64]) -> f64 {
    let mut acc = 0.0;
    for (i, row) in m.iter().enumerate() {
        for (j, mij) in row.iter().enumerate() {
            acc += v[i] * mij * v[j];
        }
    }
    acc
}

pub(crate) fn check_finite(
    what: &'static str,
    field: &'static str,
    v: &[f64],
) -> Result<(), FitError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(FitError::NonFinite {
            what,
            field,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// R², adjusted R² and residual standard error from the sums of squares.
pub(crate) fn summary(sse: f64, sst: f64, n: usize, p: usize) -> (f64, f64, f64) {
    let r2 = if sst > 0.0 {
        1.0 - sse / sst
    } else if sse <= f64::EPSILON {
        1.0
    } else {
        0.0
    };
    let dof = n - p;
    let (adj, se) = if dof > 0 {
        (
            1.0 - (1.0 - r2) * (n as f64 - 1.0) / dof as f64,
            (sse / dof as f64).sqrt(),
        )
    } else {
        (r2, 0.0)
    };
    (r2, adj, se)
}

/// Least-squares polynomial of the given `order` through the points (x, y).
///
/// Errors: lengths differ, fewer than `order + 1` points, a non-finite
/// value, or a singular design (fewer than `order + 1` distinct x).
pub fn fit_polynomial(x: &[f64], y: &[f64], order: usize) -> Result<PolyFit, FitError> {
    const WHAT: &str = "polynomial fit";
    if x.len() != y.len() {
        return Err(FitError::LengthMismatch {
            what: WHAT,
            x_len: x.len(),
            y_len: y.len(),
        });
    }
    let p = order + 1;
    let n = x.len();
    if n < p {
        return Err(FitError::TooFewPoints {
            what: WHAT,
            n,
            needed: p,
        });
    }
    check_finite(WHAT, "x", x)?;
    check_finite(WHAT, "y", y)?;
    let rows: Vec<Vec<f64>> = x.iter().map(|&xi| basis(xi, order)).collect();
    let sol = lsq::solve(&rows, y).map_err(|s| FitError::SingularDesign {
        what: WHAT,
        ratio: s.ratio,
    })?;
    let (r2, adjusted_r2, residual_se) = summary(sol.sse, lsq::sst(y), n, p);
    let s2 = residual_se * residual_se;
    let covariance = sol
        .xtx_inv
        .iter()
        .map(|r| r.iter().map(|v| v * s2).collect())
        .collect();
    Ok(PolyFit {
        order,
        coeffs: sol.coeffs,
        r2,
        adjusted_r2,
        residual_se,
        covariance,
        n,
        x_min: x.iter().copied().fold(f64::INFINITY, f64::min),
        x_max: x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        dof: n - p,
        sse: sol.sse,
        xtx_inv: sol.xtx_inv,
        pure_error: pure_error_1d(x, y, sol.sse, n - p),
    })
}
