//! Ordinary least squares shared by every fit in the crate.
//!
//! The design matrix is solved through a thin SVD (faer) after scaling every
//! column to unit Euclidean norm. Scaling makes the singularity test
//! independent of the units of x (a column of x² with x ~ 1000 is not
//! "singular", merely large), and the SVD gives both the solution and
//! (XᵀX)⁻¹ = V Σ⁻² Vᵀ without forming XᵀX, which would square the condition
//! number.

use faer::Mat;

/// Ratio of smallest to largest singular value of the column-scaled design
/// below which the design is reported as singular. At 1e-10 the coefficient
/// errors from f64 rounding (~1e-16 / ratio) are still below 1e-6 relative,
/// so anything that passes is numerically trustworthy.
pub(crate) const SINGULAR_RATIO: f64 = 1e-10;

/// Result of a least-squares solve of `X b ≈ y`.
#[derive(Debug, Clone)]
#[allow(dead_code)] // `fitted` is kept for diagnostics and future residual reports.
pub(crate) struct Lsq {
    /// Coefficients `b`.
    pub coeffs: Vec<f64>,
    /// `(XᵀX)⁻¹`, row-major; multiply by σ² for the coefficient covariance.
    pub xtx_inv: Vec<Vec<f64>>,
    /// Residual sum of squares.
    pub sse: f64,
    /// Fitted values `X b`.
    pub fitted: Vec<f64>,
}

/// Failure of [`solve`]: the ratio of singular values that triggered it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Singular {
    /// smallest / largest singular value of the column-scaled design.
    pub ratio: f64,
}

/// Solve `X b ≈ y` in the least-squares sense, `rows` being the rows of `X`.
///
/// Callers guarantee `rows.len() == y.len() >= p` and finite entries.
pub(crate) fn solve(rows: &[Vec<f64>], y: &[f64]) -> Result<Lsq, Singular> {
    let n = rows.len();
    let p = rows.first().map_or(0, Vec::len);
    let mut scale = vec![0.0; p];
    for r in rows {
        for (s, v) in scale.iter_mut().zip(r) {
            *s += v * v;
        }
    }
    for s in &mut scale {
        *s = s.sqrt();
        if *s == 0.0 {
            // An all-zero column (e.g. x ≡ 0 for a slope term) is singular.
            return Err(Singular { ratio: 0.0 });
        }
    }
    let a = Mat::<f64>::from_fn(n, p, |i, j| rows[i][j] / scale[j]);
    let svd = a.thin_svd().map_err(|_| Singular { ratio: f64::NAN })?;
    let s = svd.S().column_vector();
    let u = svd.U();
    let v = svd.V();
    let smax = s[0];
    let smin = s[p - 1];
    let ratio = if smax > 0.0 { smin / smax } else { 0.0 };
    if ratio.is_nan() || ratio < SINGULAR_RATIO {
        return Err(Singular { ratio });
    }
    // z = Σ⁻¹ Uᵀ y ; b_scaled = V z ; b = b_scaled / scale
    let mut z = vec![0.0; p];
    for k in 0..p {
        let mut acc = 0.0;
        for i in 0..n {
            acc += u[(i, k)] * y[i];
        }
        z[k] = acc / s[k];
    }
    let mut coeffs = vec![0.0; p];
    for j in 0..p {
        let mut acc = 0.0;
        for k in 0..p {
            acc += v[(j, k)] * z[k];
        }
        coeffs[j] = acc / scale[j];
    }
    // (XᵀX)⁻¹ = D⁻¹ V Σ⁻² Vᵀ D⁻¹ with D the column scales.
    let mut xtx_inv = vec![vec![0.0; p]; p];
    for i in 0..p {
        for j in 0..p {
            let mut acc = 0.0;
            for k in 0..p {
                acc += v[(i, k)] * v[(j, k)] / (s[k] * s[k]);
            }
            xtx_inv[i][j] = acc / (scale[i] * scale[j]);
        }
    }
    let fitted: Vec<f64> = rows
        .iter()
        .map(|r| r.iter().zip(&coeffs).map(|(a, b)| a * b).sum())
        .collect();
    let sse = fitted.iter().zip(y).map(|(f, y)| (y - f) * (y - f)).sum();
    Ok(Lsq {
        coeffs,
        xtx_inv,
        sse,
        fitted,
    })
}

/// Total sum of squares about the mean.
pub(crate) fn sst(y: &[f64]) -> f64 {
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    y.iter().map(|v| (v - mean) * (v - mean)).sum()
}
