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
    if let Some((index, &value)) = x_hi.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(FitError::NonFinite {
            what: WHAT,
            field: "x",
            index,
            value,
        });
    }
    let u: Vec<f64> = x_hi.iter().map(|&x| lo.predict(x)).collect();
    let se_lo: Vec<f64> = x_hi.iter().map(|&x| lo.prediction_se(x)).collect();
    let mut c = fit_correction_predicted(&u, &se_lo, y_hi, scatter)?;
    c.x = x_hi.to_vec();
    Ok(c)
}

/// [`fit_correction`] from the cheap fit's predictions `u` at the
/// expensive points and their standard errors `se_lo`: for a cheap fit of
/// any dimension (a response surface of the friction pair). The returned
/// `x` is empty (the points are the caller's).
pub fn fit_correction_predicted(
    u: &[f64],
    se_lo: &[f64],
    y_hi: &[f64],
    scatter: Option<f64>,
) -> Result<Correction, FitError> {
    if u.len() != y_hi.len() || se_lo.len() != y_hi.len() {
        return Err(FitError::LengthMismatch {
            what: WHAT,
            x_len: u.len(),
            y_len: y_hi.len(),
        });
    }
    for (i, v) in u.iter().chain(y_hi).enumerate() {
        if !v.is_finite() {
            return Err(FitError::NonFinite {
                what: WHAT,
                field: if i < u.len() { "cheap prediction" } else { "y" },
                index: i % u.len().max(1),
                value: *v,
            });
        }
    }
    let n = u.len();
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
    let u_mean = u.iter().sum::<f64>() / n as f64;
    let u_spread = u.iter().map(|v| (v - u_mean).abs()).fold(0.0, f64::max);
    // The scale needs two distinct cheap predictions; whether it is
    // determined well enough to use is decided after the fit (below).
    let model = if n >= 2 && u_spread > 0.0 {
        CorrectionModel::ScaleOffset
    } else {
        CorrectionModel::Offset
    };
    fit_model(model, u, se_lo, y_hi, scatter)
}

/// A scale known to worse than this relative standard error is not used:
/// the offset alone is what such points support (near the solution, where
/// they are placed, the two models predict alike).
pub const SCALE_MAX_RELATIVE_SE: f64 = 0.25;

fn fit_model(
    model: CorrectionModel,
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
        return fit_model(CorrectionModel::Offset, u, se_lo, y_hi, stated);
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
        x: Vec::new(),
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
/// `target`, with its uncertainty (cheap fit, correction and target);
/// `mc` sets the Monte Carlo check of the interval.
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
    mc: MonteCarloOptions,
) -> Result<Interval1D, FitError> {
    match correction.model {
        CorrectionModel::Offset if cheap.residual_se > 0.0 => interval_1d(
            &offset_corrected(cheap, correction),
            target,
            target_sigma,
            lo,
            hi,
            mc,
        ),
        _ => {
            let (t, s) = correction.cheap_target(target, target_sigma);
            interval_1d(cheap, t, s, lo, hi, mc)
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

/// Spacing of the correction runs as a fraction of the design width: close
/// enough that the correction is local to the solution, far enough apart
/// that a scale can show.
pub const CORRECTION_SPACING: f64 = 0.1;

/// Where to run the next expensive correction run: at `x`, the current
/// best estimate of the expensive solution (the cheap solution for the
/// first run, the corrected solution for each later one), so the runs
/// follow the correction towards the answer. A cheap fidelity that is
/// biased far from the expensive one thus spreads the runs over the
/// distance it is biased by (which determines a scale), and an unbiased
/// one keeps them together (an offset, as precise as it gets). A point
/// closer than [`CORRECTION_SPACING`] of the design range (in every
/// variable) to an earlier run moves to that distance from it along one
/// variable (the nearest such free spot inside [lo, hi]), so the runs
/// stay distinct.
pub fn next_correction_point(x: &[f64], earlier: &[Vec<f64>], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let d = x.len();
    let h: Vec<f64> = (0..d).map(|k| CORRECTION_SPACING * (hi[k] - lo[k])).collect();
    let x: Vec<f64> = (0..d).map(|k| x[k].clamp(lo[k], hi[k])).collect();
    // Distance in units of the spacing, the largest over the variables.
    let dist = |a: &[f64], b: &[f64]| -> f64 {
        (0..d)
            .map(|k| if h[k] > 0.0 { (a[k] - b[k]).abs() / h[k] } else { 0.0 })
            .fold(0.0, f64::max)
    };
    let too_close = |p: &[f64]| earlier.iter().any(|e| dist(e, p) < 1.0 - 1e-9);
    if !too_close(&x) {
        return x;
    }
    let inside = |p: &[f64]| (0..d).all(|k| lo[k] <= p[k] && p[k] <= hi[k]);
    let mut candidates: Vec<Vec<f64>> = Vec::new();
    for e in earlier {
        for k in 0..d {
            for sign in [-1.0, 1.0] {
                // Off the earlier run along variable k; the other variables
                // stay at the estimate's values.
                let mut p = x.clone();
                p[k] = e[k] + sign * h[k];
                if inside(&p) && !too_close(&p) {
                    candidates.push(p);
                }
            }
        }
    }
    let euclid = |p: &[f64]| -> f64 {
        (0..d)
            .map(|k| if h[k] > 0.0 { ((p[k] - x[k]) / h[k]).powi(2) } else { 0.0 })
            .sum::<f64>()
    };
    candidates.sort_by(|a, b| euclid(a).total_cmp(&euclid(b)).then(a[0].total_cmp(&b[0])));
    candidates.into_iter().next().unwrap_or(x)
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
        let sol = solve_corrected(&cheap, &c, y_hi(0.55), 0.01, 0.2, 0.9, MonteCarloOptions::default()).unwrap();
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
    fn a_run_goes_to_the_estimate_and_keeps_a_spacing_from_earlier_runs() {
        let one = |x: f64, earlier: &[f64]| -> f64 {
            let e: Vec<Vec<f64>> = earlier.iter().map(|&v| vec![v]).collect();
            next_correction_point(&[x], &e, &[0.0], &[1.0])[0]
        };
        // Free: where the estimate is (clamped into the design).
        assert_eq!(one(0.5, &[]), 0.5);
        assert_eq!(one(1.3, &[]), 1.0);
        assert_eq!(one(0.8, &[0.5]), 0.8);
        // Too close to 0.5: a spacing (0.1) away, on the estimate's side.
        assert!((one(0.52, &[0.5]) - 0.6).abs() < 1e-12);
        assert!((one(0.47, &[0.5]) - 0.4).abs() < 1e-12);
        // At the edge the only side left is inward.
        assert!((one(1.0, &[0.98]) - 0.88).abs() < 1e-12);
        // Between two runs closer than two spacings: the nearest free spot.
        let p = one(0.55, &[0.5, 0.6]);
        assert!((p - 0.4).abs() < 1e-12 || (p - 0.7).abs() < 1e-12, "{p}");
        // Two variables, spacings 0.1 and 1.0: close in both, so it moves
        // along the variable that costs the least shift in spacings (0.7
        // of one up in the second against 0.8 up in the first).
        let p = next_correction_point(&[0.52, 5.3], &[vec![0.5, 5.0]], &[0.0, 0.0], &[1.0, 10.0]);
        assert!((p[0] - 0.52).abs() < 1e-12 && (p[1] - 6.0).abs() < 1e-12, "{p:?}");
        // Far in one variable is far enough.
        let p = next_correction_point(&[0.52, 7.0], &[vec![0.5, 5.0]], &[0.0, 0.0], &[1.0, 10.0]);
        assert_eq!(p, vec![0.52, 7.0]);
    }

    /// The coverage test: cheap = expensive × 0.9 − 3° + noise.
    /// Over 500 seeded replications (cheap 5-level design, a noisy lab
    /// target, two expensive runs placed as a campaign places them: the
    /// first at the cheap curve's own solution for the target, the second
    /// at the solution corrected by the first), the 95 % interval of the
    /// corrected solve must contain the expensive response's true solution
    /// in ≥ 90 % (the bar; the nominal rate is 95 %, and 500 draws
    /// put the observed rate within ± 2 % of it at 2σ, so 90 % fails only a
    /// badly mis-stated interval). The cheap solution alone lies ~0.2 off
    /// the truth here (the cheap curve is 4–5° low at the solution), so an
    /// uncorrected answer cannot pass.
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
        let mut cheap_off = 0.0;
        for _ in 0..500 {
            let ys: Vec<f64> = xs
                .iter()
                .map(|&x| 0.9 * y_hi(x) - 3.0 + n_lo.sample(&mut rng))
                .collect();
            let cheap = fit_polynomial(&xs, &ys, 1).unwrap();
            let target = t_true + n_t.sample(&mut rng);
            // The cheap curve's own solution for the lab target places the
            // first expensive run; the solution corrected by it the second.
            let Ok(x0) = crate::solve_inverse(&cheap, target, 0.2, 0.9) else {
                continue;
            };
            let place = |x: f64, earlier: &[f64]| -> f64 {
                let e: Vec<Vec<f64>> = earlier.iter().map(|&v| vec![v]).collect();
                next_correction_point(&[x], &e, &[0.2], &[0.9])[0]
            };
            let mut x_hi = vec![place(x0.x, &[])];
            let mut y = vec![y_hi(x_hi[0]) + n_hi.sample(&mut rng)];
            let mc = MonteCarloOptions::default();
            let Ok(c1) = fit_correction(&cheap, &x_hi, &y, Some(sigma_hi)) else {
                continue;
            };
            let Ok(s1) = solve_corrected(&cheap, &c1, target, sigma_t, 0.2, 0.9, mc) else {
                continue;
            };
            cheap_off += (x0.x - x_true).abs() / 500.0;
            x_hi.push(place(s1.value, &x_hi));
            y.push(y_hi(x_hi[1]) + n_hi.sample(&mut rng));
            let Ok(c) = fit_correction(&cheap, &x_hi, &y, Some(sigma_hi)) else {
                continue;
            };
            let Ok(sol) = solve_corrected(&cheap, &c, target, sigma_t, 0.2, 0.9, mc) else {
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
            "coverage {rate:.3} ({covered} of {solved}); scale fitted in {scaled}; mean 95 % width {:.4}; cheap solution off the truth by {cheap_off:.3} on average",
            width / solved as f64
        );
        assert!(rate >= 0.90, "coverage {rate:.3} ({covered} of {solved})");
    }
}
