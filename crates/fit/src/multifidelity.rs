//! Multi-fidelity calibration of one parameter: a cheap design gives the
//! response curve's shape, a few expensive runs correct it.
//!
//! **Model.** The linear form of Kennedy and O'Hagan (2000) without its
//! Gaussian-process discrepancy term: `y_hi(x) ≈ ρ · y_lo(x) + δ`, where
//! `y_lo` is the curve fitted to the cheap design and `y_hi` the expensive
//! response. A scale and an offset are the least a correction needs:
//! coarse-graining and faster procedures shift a rig's response (an
//! offset) and change its sensitivity to the parameter (a scale, e.g. a
//! faster lift flattens every heap by a share of its angle). A GP
//! discrepancy would need many expensive runs, which is what the cheap
//! design is there to avoid. The scale is used when the expensive points
//! determine it to [`SCALE_MAX_RELATIVE_SE`] (one standard error);
//! otherwise, and with a single point, the offset alone (`ρ = 1`,
//! [`CorrectionModel::Offset`]): points placed close around the solution
//! support a local offset better than a slope.
//!
//! **Estimate.** Weighted least squares of the expensive observations on
//! the cheap curve's predictions at the same points, `y_hi,j = ρ u_j + δ`,
//! `u_j = ŷ_lo(x_j)`. Each observation's variance is the expensive runs'
//! seed scatter σ² plus ρ² times the cheap curve's prediction variance at
//! `x_j` (the predictions are estimates too). σ is the stated seed scatter
//! of the expensive rig when given, else the residual scatter of the
//! correction (which needs more points than coefficients).
//!
//! **Solve.** The corrected curve equals the target where `ŷ_lo(x) = t' =
//! (t − δ)/ρ`: the cheap curve's own inverse solve at a transformed target
//! whose variance adds the correction's (delta method in ρ, δ), so the
//! existing 1-D interval machinery (delta and Monte Carlo) gives the value
//! and its uncertainty. Treating the correction's error as independent of
//! the cheap curve's at the solution is conservative: with correction
//! points near the solution the two partly cancel (a cheap curve biased
//! there shifts δ the other way).

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::poly::PolyFit;
use crate::uncertainty::{Interval1D, MonteCarloOptions, interval_1d};

/// Which correction was fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CorrectionModel {
    /// `y_hi = y_lo + δ`.
    Offset,
    /// `y_hi = ρ y_lo + δ`.
    ScaleOffset,
}

/// Where the correction's seed scatter came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScatterSource {
    /// Stated by the caller (the expensive rig's known seed scatter).
    Stated,
    /// The correction fit's residuals.
    Residuals,
}

/// A fitted correction from the cheap curve to the expensive response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correction {
    /// The model fitted.
    pub model: CorrectionModel,
    /// Scale ρ (1 for [`CorrectionModel::Offset`]).
    pub rho: f64,
    /// Offset δ.
    pub delta: f64,
    /// Variance of ρ (0 for the offset model).
    pub var_rho: f64,
    /// Variance of δ.
    pub var_delta: f64,
    /// Covariance of ρ and δ.
    pub cov_rho_delta: f64,
    /// The expensive runs' seed scatter σ used.
    pub scatter: f64,
    /// Where σ came from.
    pub scatter_source: ScatterSource,
    /// Expensive points used.
    pub points: usize,
    /// The expensive points' parameter values.
    pub x: Vec<f64>,
    /// Their responses.
    pub y: Vec<f64>,
}

const WHAT: &str = "multi-fidelity correction";

/// Fit the correction from the cheap curve `lo` to expensive runs at
/// `x_hi` with responses `y_hi`; `scatter` is the expensive rig's seed
/// scatter when known.
pub fn fit_correction(
    lo: &PolyFit,
    x_hi: &[f64],
    y_hi: &[f64],
    scatter: Option<f64>,
) -> Result<Correction, FitError> {
    if x_hi.len() != y_hi.len() {
        return Err(FitError::LengthMismatch {
            what: WHAT,
            x_len: x_hi.len(),
            y_len: y_hi.len(),
        });
    }
    for (i, v) in x_hi.iter().chain(y_hi).enumerate() {
        if !v.is_finite() {
            return Err(FitError::NonFinite {
                what: WHAT,
                field: if i < x_hi.len() { "x" } else { "y" },
                index: i % x_hi.len().max(1),
                value: *v,
            });
        }
    }
    let n = x_hi.len();
    if n == 0 {
        return Err(FitError::TooFewPoints {
            what: WHAT,
            n: 0,
            needed: 1,
        });
    }
    if let Some(s) = scatter
        && !(s.is_finite() && s > 0.0)
    {
        return Err(FitError::InvalidArgument {
            what: WHAT,
            field: "scatter",
            value: s,
            expected: "the expensive rig's seed scatter must be a positive finite number",
        });
    }
    let u: Vec<f64> = x_hi.iter().map(|&x| lo.predict(x)).collect();
    let se_lo: Vec<f64> = x_hi.iter().map(|&x| lo.prediction_se(x)).collect();
    let u_mean = u.iter().sum::<f64>() / n as f64;
    let u_spread = u.iter().map(|v| (v - u_mean).abs()).fold(0.0, f64::max);
    // The scale needs two distinct cheap predictions; whether it is
    // determined well enough to use is decided after the fit (below).
    let model = if n >= 2 && u_spread > 0.0 {
        CorrectionModel::ScaleOffset
    } else {
        CorrectionModel::Offset
    };
    fit_model(model, x_hi, &u, &se_lo, y_hi, scatter)
}

/// A scale known to worse than this relative standard error is not used:
/// the offset alone is what such points support (near the solution, where
/// they are placed, the two models predict alike).
pub const SCALE_MAX_RELATIVE_SE: f64 = 0.25;

fn fit_model(
    model: CorrectionModel,
    x_hi: &[f64],
    u: &[f64],
    se_lo: &[f64],
    y_hi: &[f64],
    scatter: Option<f64>,
) -> Result<Correction, FitError> {
    let n = u.len();
    let stated = scatter;
    let p = match model {
        CorrectionModel::Offset => 1,
        CorrectionModel::ScaleOffset => 2,
    };
    let (scatter, scatter_source) = match scatter {
        Some(s) => (s, ScatterSource::Stated),
        None if n > p => (f64::NAN, ScatterSource::Residuals),
        None => {
            return Err(FitError::TooFewPoints {
                what: "multi-fidelity correction without a stated seed scatter",
                n,
                needed: p + 1,
            });
        }
    };
    // Weighted least squares, weights from the scatter and ρ² × the cheap
    // prediction variance; ρ from an unweighted first pass.
    let solve = |rho_guess: f64, s2: f64| -> (f64, f64, [[f64; 2]; 2]) {
        let w: Vec<f64> = se_lo
            .iter()
            .map(|se| 1.0 / (s2 + rho_guess * rho_guess * se * se))
            .collect();
        match model {
            CorrectionModel::Offset => {
                let sw: f64 = w.iter().sum();
                let d = w
                    .iter()
                    .zip(y_hi.iter().zip(u))
                    .map(|(w, (y, u))| w * (y - u))
                    .sum::<f64>()
                    / sw;
                (1.0, d, [[0.0, 0.0], [0.0, 1.0 / sw]])
            }
            CorrectionModel::ScaleOffset => {
                let (mut a, mut b, mut c, mut e, mut f) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for j in 0..n {
                    a += w[j] * u[j] * u[j];
                    b += w[j] * u[j];
                    c += w[j];
                    e += w[j] * u[j] * y_hi[j];
                    f += w[j] * y_hi[j];
                }
                let det = a * c - b * b;
                let rho = (c * e - b * f) / det;
                let delta = (a * f - b * e) / det;
                // (UᵀWU)⁻¹ for U = [u 1].
                (rho, delta, [[c / det, -b / det], [-b / det, a / det]])
            }
        }
    };
    let s2_first = if scatter.is_finite() {
        scatter * scatter
    } else {
        1.0
    };
    let (rho0, _, _) = solve(1.0, s2_first);
    let s2 = if scatter.is_finite() {
        scatter * scatter
    } else {
        // Residual scatter of an unweighted fit, less the cheap curve's
        // share (never below a tenth of the residual variance: a
        // correction that fits its points exactly still has seed noise).
        let (r, d, _) = solve(rho0, 1.0);
        let sse: f64 = (0..n).map(|j| (y_hi[j] - r * u[j] - d).powi(2)).sum();
        let raw = sse / (n - p) as f64;
        let lo_share = se_lo.iter().map(|s| r * r * s * s).sum::<f64>() / n as f64;
        (raw - lo_share).max(0.1 * raw)
    };
    let (rho, delta, cov) = solve(rho0, s2);
    if model == CorrectionModel::ScaleOffset
        && !(cov[0][0].sqrt() <= SCALE_MAX_RELATIVE_SE * rho.abs())
    {
        return fit_model(CorrectionModel::Offset, x_hi, u, se_lo, y_hi, stated);
    }
    Ok(Correction {
        model,
        rho,
        delta,
        var_rho: cov[0][0],
        var_delta: cov[1][1],
        cov_rho_delta: cov[0][1],
        scatter: s2.sqrt(),
        scatter_source,
        points: n,
        x: x_hi.to_vec(),
        y: y_hi.to_vec(),
    })
}

impl Correction {
    /// The corrected expensive response predicted from a cheap one.
    pub fn apply(&self, y_lo: f64) -> f64 {
        self.rho * y_lo + self.delta
    }

    /// The cheap-curve target `t' = (t − δ)/ρ` equivalent to the expensive
    /// target `t` (standard uncertainty `target_sigma`), with its standard
    /// uncertainty including the correction's (delta method).
    pub fn cheap_target(&self, target: f64, target_sigma: f64) -> (f64, f64) {
        let t = (target - self.delta) / self.rho;
        let var = (target_sigma * target_sigma
            + t * t * self.var_rho
            + self.var_delta
            + 2.0 * t * self.cov_rho_delta)
            / (self.rho * self.rho);
        (t, var.max(0.0).sqrt())
    }
}

/// The parameter value in [lo, hi] where the corrected curve meets
/// `target`, with its uncertainty (cheap fit, correction and target).
///
/// For the offset model the corrected curve is built exactly,
/// `ŷ(x) = ŷ_lo(x) − mean_j ŷ_lo(x_j) + mean_j y_hi,j`: linear in the cheap
/// coefficients and the expensive mean, so its covariance carries the
/// cancellation between the cheap curve's error at the solution and at the
/// nearby correction points. The scaled model goes through the transformed
/// target ([`Correction::cheap_target`]), which ignores that cancellation
/// (conservative).
pub fn solve_corrected(
    cheap: &PolyFit,
    correction: &Correction,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
) -> Result<Interval1D, FitError> {
    match correction.model {
        CorrectionModel::Offset if cheap.residual_se > 0.0 => interval_1d(
            &offset_corrected(cheap, correction),
            target,
            target_sigma,
            lo,
            hi,
            MonteCarloOptions::default(),
        ),
        _ => {
            let (t, s) = correction.cheap_target(target, target_sigma);
            interval_1d(cheap, t, s, lo, hi, MonteCarloOptions::default())
        }
    }
}

/// The offset-corrected curve as a fit: coefficients `A b + e₀ ȳ` with
/// `A = I − e₀ φ̄ᵀ` (φ̄ the mean basis at the correction points), and
/// covariance `A C Aᵀ + e₀e₀ᵀ σ²/n` expressed per unit of the cheap fit's
/// residual variance, as the interval machinery samples it.
fn offset_corrected(cheap: &PolyFit, c: &Correction) -> PolyFit {
    let k = cheap.coeffs.len();
    let n = c.x.len() as f64;
    let mut phi = vec![0.0; k];
    for &x in &c.x {
        for (p, b) in phi.iter_mut().zip(cheap.basis(x)) {
            *p += b / n;
        }
    }
    let y_mean = c.y.iter().sum::<f64>() / n;
    let mut out = cheap.clone();
    let shift = y_mean
        - cheap
            .coeffs
            .iter()
            .zip(&phi)
            .map(|(b, p)| b * p)
            .sum::<f64>();
    out.coeffs[0] += shift;
    // A = I − e₀ φ̄ᵀ: row 0 is e₀ᵀ − φ̄ᵀ, the other rows are those of I.
    let a = |i: usize, j: usize| -> f64 {
        let id = if i == j { 1.0 } else { 0.0 };
        if i == 0 { id - phi[j] } else { id }
    };
    let s2 = cheap.residual_se * cheap.residual_se;
    let hi_share = c.scatter * c.scatter / n / s2;
    let mut m = vec![vec![0.0; k]; k];
    for i in 0..k {
        for j in 0..k {
            let mut v = 0.0;
            for p in 0..k {
                for q in 0..k {
                    v += a(i, p) * cheap.xtx_inv[p][q] * a(j, q);
                }
            }
            if i == 0 && j == 0 {
                v += hi_share;
            }
            m[i][j] = v;
        }
    }
    out.covariance = m
        .iter()
        .map(|r| r.iter().map(|v| v * s2).collect())
        .collect();
    out.xtx_inv = m;
    out.pure_error = None;
    out
}

/// Where to run `n` expensive correction points: at and around the cheap
/// solution `x0`, a tenth of the design width [lo, hi] apart (close enough
/// that the correction is local to the solution, far enough apart that the
/// scale is identifiable), kept inside the design.
pub fn correction_points(x0: f64, lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let h = 0.1 * (hi - lo);
    let offsets: Vec<f64> = match n {
        0 => vec![],
        1 => vec![0.0],
        _ => (0..n)
            .map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64)
            .map(|f| f * h * (n - 1) as f64 / 2.0)
            .collect(),
    };
    // Shift the set inside [lo, hi] as a whole (keeping its spacing).
    let (min, max) = offsets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
            (a.min(x0 + o), b.max(x0 + o))
        });
    let shift = if min < lo {
        lo - min
    } else if max > hi {
        hi - max
    } else {
        0.0
    };
    offsets
        .iter()
        .map(|o| (x0 + o + shift).clamp(lo, hi))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::fit_polynomial;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn y_hi(x: f64) -> f64 {
        20.0 + 30.0 * x
    }

    #[test]
    fn an_exact_linear_correction_is_recovered() {
        let xs = [0.2, 0.375, 0.55, 0.725, 0.9];
        // A tiny wobble gives the cheap fit residual dof without noise.
        let ys: Vec<f64> = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| 0.9 * y_hi(x) - 3.0 + 1e-6 * (i as f64 - 2.0).powi(2))
            .collect();
        let cheap = fit_polynomial(&xs, &ys, 1).unwrap();
        let x_hi = [0.5, 0.6];
        let y: Vec<f64> = x_hi.iter().map(|&x| y_hi(x)).collect();
        let c = fit_correction(&cheap, &x_hi, &y, Some(0.01)).unwrap();
        assert_eq!(c.model, CorrectionModel::ScaleOffset);
        // y_hi = (y_lo + 3) / 0.9: ρ = 1/0.9, δ = 3/0.9.
        assert!((c.rho - 1.0 / 0.9).abs() < 1e-4, "{c:?}");
        assert!((c.delta - 3.0 / 0.9).abs() < 1e-3, "{c:?}");
        let sol = solve_corrected(&cheap, &c, y_hi(0.55), 0.01, 0.2, 0.9).unwrap();
        assert!((sol.value - 0.55).abs() < 1e-3, "{}", sol.value);
    }

    #[test]
    fn one_point_fits_the_offset_and_two_without_scatter_are_refused() {
        let xs = [0.2, 0.4, 0.6, 0.8];
        let ys = [10.0, 14.1, 17.9, 22.0];
        let cheap = fit_polynomial(&xs, &ys, 1).unwrap();
        let c = fit_correction(&cheap, &[0.5], &[19.0], Some(0.5)).unwrap();
        assert_eq!(c.model, CorrectionModel::Offset);
        assert_eq!(c.rho, 1.0);
        assert!((c.delta - (19.0 - cheap.predict(0.5))).abs() < 1e-12);
        let e = fit_correction(&cheap, &[0.4, 0.6], &[17.0, 21.0], None).unwrap_err();
        assert!(e.to_string().contains("seed scatter"), "{e}");
        assert!(fit_correction(&cheap, &[0.4], &[f64::NAN], Some(0.5)).is_err());
    }

    #[test]
    fn points_sit_around_the_cheap_solution_inside_the_design() {
        assert_eq!(correction_points(0.5, 0.0, 1.0, 1), vec![0.5]);
        let p = correction_points(0.5, 0.0, 1.0, 2);
        assert!(
            (p[0] - 0.45).abs() < 1e-12 && (p[1] - 0.55).abs() < 1e-12,
            "{p:?}"
        );
        let p = correction_points(0.98, 0.0, 1.0, 3);
        assert!(
            (p[2] - 1.0).abs() < 1e-12 && (p[0] - 0.8).abs() < 1e-12,
            "{p:?}"
        );
    }

    /// The coverage test: cheap = expensive × 0.9 − 3° + noise.
    /// Over 500 seeded replications (cheap 5-level design, two expensive
    /// points at ± 5 % of the width around the cheap solution, a noisy lab
    /// target), the 95 % interval of the corrected solve must contain the
    /// expensive response's true solution in ≥ 90 % (the bar; the
    /// nominal rate is 95 %, and 500 draws put the observed rate within
    /// ± 2 % of it at 2σ, so 90 % fails only a badly mis-stated interval).
    #[test]
    fn corrected_solve_covers_the_expensive_solution_in_90_percent_of_500_replications() {
        let (sigma_lo, sigma_hi, sigma_t) = (1.0, 0.6, 0.5);
        let x_true = 0.47;
        let t_true = y_hi(x_true);
        let xs = [0.2, 0.375, 0.55, 0.725, 0.9];
        let mut rng = ChaCha8Rng::seed_from_u64(20261217);
        let n_lo = Normal::new(0.0, sigma_lo).unwrap();
        let n_hi = Normal::new(0.0, sigma_hi).unwrap();
        let n_t = Normal::new(0.0, sigma_t).unwrap();
        let (mut covered, mut solved, mut scaled, mut width) = (0, 0, 0, 0.0);
        for _ in 0..500 {
            let ys: Vec<f64> = xs
                .iter()
                .map(|&x| 0.9 * y_hi(x) - 3.0 + n_lo.sample(&mut rng))
                .collect();
            let cheap = fit_polynomial(&xs, &ys, 1).unwrap();
            let target = t_true + n_t.sample(&mut rng);
            // The cheap solution (against the uncorrected target) places
            // the expensive points.
            let Ok(x0) = crate::solve_inverse(&cheap, 0.9 * target - 3.0, 0.2, 0.9) else {
                continue;
            };
            let x_hi = correction_points(x0.x, 0.2, 0.9, 2);
            let y: Vec<f64> = x_hi
                .iter()
                .map(|&x| y_hi(x) + n_hi.sample(&mut rng))
                .collect();
            let Ok(c) = fit_correction(&cheap, &x_hi, &y, Some(sigma_hi)) else {
                continue;
            };
            let Ok(sol) = solve_corrected(&cheap, &c, target, sigma_t, 0.2, 0.9) else {
                continue;
            };
            solved += 1;
            scaled += (c.model == CorrectionModel::ScaleOffset) as usize;
            width += sol.hi95 - sol.lo95;
            if sol.lo95 <= x_true && x_true <= sol.hi95 {
                covered += 1;
            }
        }
        assert!(solved >= 490, "solved {solved} of 500");
        let rate = covered as f64 / solved as f64;
        eprintln!(
            "coverage {rate:.3} ({covered} of {solved}); scale fitted in {scaled}; mean 95 % width {:.4}",
            width / solved as f64
        );
        assert!(rate >= 0.90, "coverage {rate:.3} ({covered} of {solved})");
    }
}
