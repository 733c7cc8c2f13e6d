//! Uncertainty of calibrated values (GitHub issue 8).
//!
//! Every calibrated parameter gets a value and an uncertainty from the
//! simulations the campaign already runs:
//!
//! - lab uncertainty: [`combine_lab_uncertainty`];
//! - 1-D stages: [`interval_1d`] (delta method, the set of consistent x,
//!   and a seeded Monte Carlo check);
//! - the friction pair: [`pair_monte_carlo`] and [`pair_identifiability`];
//! - order sensitivity: [`order_sensitivity_warning`], [`compare_orders_1d`].
//!
//! # Small residual degrees of freedom
//!
//! A 9-point CCD fitted with 6 coefficients leaves 3 residual dof, a 4-point
//! quadratic 1. The fitted σ̂ is then itself very uncertain (with ν = 3 its
//! relative standard error is ~40 %), and intervals built as if σ̂ were σ
//! under-cover badly. So:
//!
//! - [`interval_1d`] uses a coverage factor for (target variance + fit
//!   variance) in which the target variance is known and the fit variance
//!   is integrated over the posterior of σ² (ν = residual dof): exactly the
//!   Student-t quantile when the fit dominates, 1.96 when the target does.
//!   The Welch–Satterthwaite effective-dof t quantile was tried first; the
//!   coverage of |f̂(x_true) − t| ≤ k·s over 2000 synthetic replications
//!   (x_true = 0.5 on [0.2, 0.9]) was:
//!
//!   | design | ν | σ_sim / σ_t | posterior k | Welch–Satterthwaite |
//!   | --- | --- | --- | --- | --- |
//!   | 4 points, quadratic | 1 | 0.4 / 0.5 | 98.5 % | 94.1 % |
//!   | 4 points, quadratic | 1 | 1.0 / 0.3 | 96.2 % | 86.0 % |
//!   | 4 points, quadratic | 1 | 0.3 / 1.0 | 98.4 % | 94.8 % |
//!   | 5 points, quadratic | 2 | 1.0 / 0.3 | 96.2 % | 92.5 % |
//!   | 7 points, line | 5 | 1.0 / 0.3 | 96.0 % | 94.8 % |
//!   | 4 points, line | 2 | 1.0 / 0.3 | 96.7 % | 93.0 % |
//!
//!   The posterior factor never under-covers and is at most ~3.5 points
//!   conservative at ν = 1; Welch–Satterthwaite is up to 9 points liberal.
//!   No exact answer exists (this is the Behrens–Fisher problem); erring
//!   wide is the safe side for a calibrated value.
//! - both Monte Carlo procedures draw σ² from its posterior σ̂²ν/χ²_ν before
//!   drawing coefficients from N(b̂, σ²(XᵀX)⁻¹). Under a flat prior this is
//!   the exact posterior of the coefficients (a multivariate t), so the
//!   Monte Carlo spread includes the uncertainty of σ̂ itself.
//!
//! All Monte Carlo is seeded (ChaCha8) and deterministic.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared, Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::inverse::{InverseSolution, solve_inverse};
use crate::pair::{
    PairSolution, compromise_warning, condition2, jacobian, solve_pair, solve_pair_multistart,
};
use crate::poly::{PolyFit, fit_polynomial};
use crate::stats;
use crate::surface::Surface2;

// ---------------------------------------------------------------- lab ----

/// How a stated reading error (e.g. "±1°" on an angle read off a
/// photograph) is turned into a standard uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ReadingErrorConvention {
    /// The stated value is the half-width `a` of a uniform distribution:
    /// u = a/√3 (GUM 4.3.7). The default: "±1°" read by hand off a picture
    /// is a bound on how far the reading can be off, with no reason to
    /// prefer any value inside it, which is what a uniform distribution
    /// expresses.
    #[default]
    UniformHalfWidth,
    /// The stated value already is a standard uncertainty: u = a. Use it
    /// when the reading error was itself estimated as a standard deviation
    /// (e.g. from repeated readings of one photograph).
    StandardUncertainty,
}

/// Standard uncertainty of a lab target: root-sum-square of the standard
/// error of the mean of the replicates and the reading error, the latter
/// taken as `convention` says (by default a uniform half-width, u = a/√3,
/// see [`ReadingErrorConvention::UniformHalfWidth`]).
///
/// The reading error is treated as systematic (the same person reads every
/// photograph the same way), so it is not divided by √n; its random part is
/// already in the scatter of the replicates, so this slightly over-counts it,
/// which errs on the safe side. Give 0 for either term that does not apply.
/// Negative or non-finite inputs are taken by magnitude / propagate NaN.
/// `convention` says how the reading error is read
/// ([`ReadingErrorConvention::default`]: a uniform half-width).
pub fn combine_lab_uncertainty(
    sem: f64,
    reading_error: f64,
    convention: ReadingErrorConvention,
) -> f64 {
    let u_read = match convention {
        ReadingErrorConvention::UniformHalfWidth => reading_error.abs() / 3f64.sqrt(),
        ReadingErrorConvention::StandardUncertainty => reading_error.abs(),
    };
    sem.hypot(u_read)
}

/// Standard error of the mean s/√n of replicate values; `None` for fewer than 2.
pub fn standard_error_of_mean(values: &[f64]) -> Option<f64> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let m = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64;
    Some((var / n as f64).sqrt())
}

// --------------------------------------------------------- monte carlo ----

/// Monte Carlo settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MonteCarloOptions {
    /// Number of draws.
    pub draws: usize,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
}

impl Default for MonteCarloOptions {
    /// 4000 draws: the standard deviation is then estimated to ~1.1 %
    /// (relative sd of a sample sd ≈ 1/√(2N)), and the 2.5 % / 97.5 %
    /// percentiles from ~100 draws in each tail. Seed 8, after the issue.
    fn default() -> Self {
        MonteCarloOptions {
            draws: 4000,
            seed: 8,
        }
    }
}

fn check_sigma(what: &'static str, field: &'static str, v: f64) -> Result<(), FitError> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(FitError::InvalidArgument {
            what,
            field,
            value: v,
            expected: "a finite standard uncertainty >= 0",
        });
    }
    Ok(())
}

/// Lower Cholesky factor of a symmetric positive semi-definite matrix.
/// Pivots that are (numerically) zero get a zero column: such directions
/// carry no variance (e.g. the absent quadratic terms of a plane).
pub(crate) fn cholesky_psd(m: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = m.len();
    let max_diag = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
    let tiny = 1e-13 * max_diag;
    let mut l = vec![vec![0.0; n]; n];
    for j in 0..n {
        let d = m[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d <= tiny {
            continue;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        for i in j + 1..n {
            let s = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = s / ljj;
        }
    }
    l
}

/// Draws coefficient vectors from the posterior of a linear fit: σ² from
/// σ̂²ν/χ²_ν, then b ~ N(b̂, σ²(XᵀX)⁻¹).
struct CoeffSampler {
    mean: Vec<f64>,
    chol: Vec<Vec<f64>>,
    sigma_hat: f64,
    chi2: ChiSquared<f64>,
    dof: f64,
}

impl CoeffSampler {
    fn new(mean: &[f64], xtx_inv: &[Vec<f64>], sigma_hat: f64, dof: usize) -> Self {
        CoeffSampler {
            mean: mean.to_vec(),
            chol: cholesky_psd(xtx_inv),
            sigma_hat,
            chi2: ChiSquared::new(dof as f64).expect("dof > 0 checked by the caller"),
            dof: dof as f64,
        }
    }

    fn draw(&self, rng: &mut ChaCha8Rng, out: &mut [f64]) {
        let std_normal = Normal::new(0.0, 1.0).expect("unit normal");
        let sigma = self.sigma_hat * (self.dof / self.chi2.sample(rng)).sqrt();
        let z: Vec<f64> = (0..self.mean.len())
            .map(|_| std_normal.sample(rng))
            .collect();
        for (i, o) in out.iter_mut().enumerate() {
            let lz: f64 = (0..=i).map(|k| self.chol[i][k] * z[k]).sum();
            *o = self.mean[i] + sigma * lz;
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    // Linear interpolation between order statistics (type 7).
    let h = (sorted.len() - 1) as f64 * p;
    let i = h.floor() as usize;
    let f = h - i as f64;
    if i + 1 < sorted.len() {
        sorted[i] + f * (sorted[i + 1] - sorted[i])
    } else {
        sorted[i]
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

// ----------------------------------------------------------------- 1-D ----

/// Uncertainty of a 1-D calibrated value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interval1D {
    /// The calibrated value: the x where the fit equals the target.
    pub value: f64,
    /// Delta-method standard uncertainty, σ_x² = (σ_t² + se_fit(x)²)/f'(x)²,
    /// with se_fit from the fitted σ̂. With few residual dof the 95 %
    /// interval is wider than `value ± 1.96 sigma` (it accounts for the
    /// uncertainty of σ̂); report `lo95`/`hi95` as the interval.
    pub sigma: f64,
    /// Lower end of the 95 % interval: the connected set of x around `value`
    /// whose predicted response is consistent with the target,
    /// |f(x) − t| ≤ k·√(σ_t² + se_fit(x)²), clipped to [lo, hi].
    pub lo95: f64,
    /// Upper end of the 95 % interval.
    pub hi95: f64,
    /// The interval was cut at `lo` (the consistent set continues below it).
    pub clipped_lo: bool,
    /// The interval was cut at `hi`.
    pub clipped_hi: bool,
    /// `clipped_lo || clipped_hi`: the design range does not contain the
    /// whole interval; widen the design.
    pub clipped: bool,
    /// Coverage factor k: the 95 % point of |f̂ − t|/√(σ_t² + se_fit²) with
    /// σ_t known and the fit's σ² integrated over its posterior (ν = the
    /// fit's residual dof); between the normal 1.96 and Student t_{0.975,ν}.
    pub coverage_factor: f64,
    /// Mean of the Monte Carlo solutions (successful draws).
    pub mc_mean: f64,
    /// Standard deviation of the Monte Carlo solutions: the check on `sigma`.
    /// With 1 or 2 residual dof the drawn σ² has no finite mean (ν/χ²_ν), so
    /// this is inflated and unstable: compare the percentiles instead.
    pub mc_sigma: f64,
    /// 2.5 % percentile of the successful Monte Carlo draws.
    pub mc_lo95: f64,
    /// 97.5 % percentile of the successful Monte Carlo draws.
    pub mc_hi95: f64,
    /// Number of Monte Carlo draws.
    pub mc_draws: usize,
    /// Draws with no root in [lo, hi] (target outside the drawn fit's range,
    /// or two roots): counted here, absent from the statistics above.
    pub mc_failed: usize,
    /// The value lies within [`crate::EDGE_FRACTION`] of the range width from
    /// an end, or the 95 % interval is clipped.
    pub near_edge: bool,
    /// The nominal inverse solution.
    pub solution: InverseSolution,
    /// Plain-language warnings (edge, clipping, failed draws, delta vs MC).
    pub warnings: Vec<String>,
}

/// Value and uncertainty of the x in [lo, hi] where `fit` equals `target`
/// (standard uncertainty `target_sigma`), combining the target's uncertainty
/// with the fit's prediction uncertainty, checked by Monte Carlo as `mc`
/// says ([`MonteCarloOptions::default`]: 4000 draws, seed 8). See
/// [`Interval1D`] for each field.
///
/// Errors: those of [`solve_inverse`]; [`FitError::NoResidualDof`] when the
/// fit has no residual dof (its uncertainty is unknown);
/// [`FitError::FlatAtSolution`] when the slope vanishes at the solution;
/// [`FitError::MonteCarloFailed`] when fewer than 2 draws have a solution.
pub fn interval_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    mc: MonteCarloOptions,
) -> Result<Interval1D, FitError> {
    const WHAT: &str = "1-D interval";
    check_sigma(WHAT, "target_sigma", target_sigma)?;
    if fit.dof == 0 {
        return Err(FitError::NoResidualDof {
            what: WHAT,
            n: fit.n,
            p: fit.order + 1,
        });
    }
    if mc.draws < 2 {
        return Err(FitError::InvalidArgument {
            what: WHAT,
            field: "draws",
            value: mc.draws as f64,
            expected: "at least 2 Monte Carlo draws (a few thousand for stable percentiles)",
        });
    }
    let sol = solve_inverse(fit, target, lo, hi)?;
    let x0 = sol.x;
    if sol.slope == 0.0 {
        return Err(FitError::FlatAtSolution { x: x0 });
    }
    let var_t = target_sigma * target_sigma;
    let se0 = fit.prediction_se(x0);
    let var_f = se0 * se0;
    let sigma = (var_t + var_f).sqrt() / sol.slope.abs();

    // Coverage factor with the fit variance integrated over the posterior of
    // σ² (see stats::predictive_coverage_factor for why not Welch–Satterthwaite).
    let k = stats::predictive_coverage_factor(var_t, var_f, fit.dof as f64, 0.95);
    // The coverage factor is fixed at its value at the solution: across the
    // interval se_fit changes little, and one quadrature instead of one per
    // bisection step keeps the computation (and the coverage tests) fast.
    let h = |x: f64| {
        let se = fit.prediction_se(x);
        (fit.predict(x) - target).abs() - k * (var_t + se * se).sqrt()
    };
    let (lo95, clipped_lo) = consistent_edge(&h, x0, lo);
    let (hi95, clipped_hi) = consistent_edge(&h, x0, hi);

    // Monte Carlo check.
    let sampler = CoeffSampler::new(&fit.coeffs, &fit.xtx_inv, fit.residual_se, fit.dof);
    let mut rng = ChaCha8Rng::seed_from_u64(mc.seed);
    let target_dist = Normal::new(target, target_sigma).expect("sigma checked finite and >= 0");
    let mut draw_fit = fit.clone();
    let mut xs = Vec::with_capacity(mc.draws);
    let mut failed = 0;
    for _ in 0..mc.draws {
        sampler.draw(&mut rng, &mut draw_fit.coeffs);
        let t = target_dist.sample(&mut rng);
        match solve_inverse(&draw_fit, t, lo, hi) {
            Ok(s) => xs.push(s.x),
            Err(_) => failed += 1,
        }
    }
    if xs.len() < 2 {
        return Err(FitError::MonteCarloFailed {
            what: WHAT,
            succeeded: xs.len(),
            draws: mc.draws,
        });
    }
    xs.sort_by(f64::total_cmp);
    let (mc_mean, mc_sigma) = mean_std(&xs);
    let (mc_lo95, mc_hi95) = (percentile(&xs, 0.025), percentile(&xs, 0.975));

    let clipped = clipped_lo || clipped_hi;
    let near_edge = sol.near_edge || clipped;
    let mut warnings = Vec::new();
    if sol.near_edge {
        warnings.push(format!(
            "the calibrated value {x0:.4} lies within {:.0} % of the design range [{lo}, {hi}] from an \
             end, where the fit is least certain; extend the design past it",
            100.0 * crate::EDGE_FRACTION
        ));
    }
    if clipped {
        warnings.push(format!(
            "the 95 % interval [{lo95:.4}, {hi95:.4}] is cut by the design range [{lo}, {hi}]; the true \
             value may lie outside the design: widen the design"
        ));
    }
    if failed > 0 {
        warnings.push(format!(
            "{failed} of {} Monte Carlo draws had no solution inside [{lo}, {hi}] (the drawn fit did not \
             reach the drawn target there); the Monte Carlo statistics use the other draws",
            mc.draws
        ));
    }
    if sigma > 0.0 && ((mc_sigma - sigma) / sigma).abs() > 0.3 {
        warnings.push(format!(
            "the delta-method uncertainty {sigma:.4} and the Monte Carlo one {mc_sigma:.4} differ by more \
             than 30 %: the fit is strongly non-linear over the uncertainty or has very few residual \
             degrees of freedom ({}); prefer the 95 % interval",
            fit.dof
        ));
    }
    if let Some(p) = fit.pure_error.as_ref().and_then(|pe| pe.lack_of_fit_p)
        && p < 0.05
    {
        let pe = fit.pure_error.as_ref().map(|pe| pe.sigma).unwrap_or(0.0);
        let next = if fit.order == 1 {
            "try `fit: {order: 2}`".to_string()
        } else {
            "add design points between the levels near the solution or narrow the range".to_string()
        };
        warnings.push(format!(
            "the replicated design points show lack of fit (p = {p:.3}): the residual error {:.3} \
             exceeds the pure error (seed scatter) {pe:.3}, so the order-{} fit misses a trend; {next} \
             (the uncertainty uses the residual error until then)",
            fit.residual_se, fit.order
        ));
    }
    Ok(Interval1D {
        value: x0,
        sigma,
        lo95,
        hi95,
        clipped_lo,
        clipped_hi,
        clipped,
        coverage_factor: k,
        mc_mean,
        mc_sigma,
        mc_lo95,
        mc_hi95,
        mc_draws: mc.draws,
        mc_failed: failed,
        near_edge,
        solution: sol,
        warnings,
    })
}

/// Walk from `x0` (where h < 0) towards `end` and return the first x where
/// h crosses 0, refined by bisection, and whether `end` was reached instead.
fn consistent_edge(h: &dyn Fn(f64) -> f64, x0: f64, end: f64) -> (f64, bool) {
    if h(x0) > 0.0 {
        // Zero total variance: the interval degenerates to the point.
        return (x0, false);
    }
    // 400 steps over the half-range resolve any crossing the fit's shape can
    // produce (a quadratic's consistent set has at most 4 edges); bisection
    // then refines the bracketing step to f64 resolution.
    let steps = 400;
    let dx = (end - x0) / steps as f64;
    let mut a = x0;
    for i in 1..=steps {
        let b = if i == steps { end } else { x0 + dx * i as f64 };
        if h(b) > 0.0 {
            let (mut inside, mut outside) = (a, b);
            for _ in 0..100 {
                let m = 0.5 * (inside + outside);
                if h(m) > 0.0 {
                    outside = m;
                } else {
                    inside = m;
                }
            }
            return (0.5 * (inside + outside), false);
        }
        a = b;
    }
    (end, true)
}

// ---------------------------------------------------------------- pair ----

/// A 95 % region as an ellipse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ellipse95 {
    /// Centre (the nominal solution).
    pub centre: [f64; 2],
    /// Semi-axes `[major, minor]`.
    pub semi_axes: [f64; 2],
    /// Angle of the major axis from the x1 axis, degrees in (−90, 90].
    pub angle_deg: f64,
    /// Mahalanobis radius r of the ellipse (xᵀC⁻¹x = r², C = `covariance`
    /// of the [`PairUncertainty`]), chosen so that 95 % of *all* draws
    /// (failed ones counted as outside) fall inside.
    pub mahalanobis_radius: f64,
    /// More than 5 % of the draws failed, so no region inside the box holds
    /// 95 % of them: the ellipse holds all successful draws and the true
    /// region extends beyond the design box.
    pub exceeds_box: bool,
}

/// Monte Carlo uncertainty of the friction pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairUncertainty {
    /// The nominal solution (targets and fitted coefficients as given).
    pub nominal: PairSolution,
    /// Mean of the successful draws.
    pub mean: [f64; 2],
    /// Standard deviations of the successful draws.
    pub std: [f64; 2],
    /// Correlation of x1 and x2 over the successful draws.
    pub correlation: f64,
    /// Sample covariance of the successful draws.
    pub covariance: [[f64; 2]; 2],
    /// 95 % region from the sample covariance and the draws' Mahalanobis
    /// distances (empirical, because with 3 residual dof the draws are
    /// heavy-tailed and a χ² radius would misstate the coverage).
    pub region95: Ellipse95,
    /// Per-variable 2.5 % and 97.5 % percentiles of the successful draws.
    pub lo95: [f64; 2],
    /// See `lo95`.
    pub hi95: [f64; 2],
    /// Number of draws.
    pub draws: usize,
    /// Draws with no solution in the box (counted, not silently dropped).
    pub failed_draws: usize,
    /// Identifiability at the nominal solution.
    pub identifiability: Identifiability,
    /// Plain-language warnings (failed draws, identifiability).
    pub warnings: Vec<String>,
}

fn check_surface(what: &'static str, s: &Surface2) -> Result<(), FitError> {
    if s.dof == 0 {
        return Err(FitError::NoResidualDof {
            what,
            n: s.n,
            p: if s.order == 1 { 3 } else { 6 },
        });
    }
    Ok(())
}

/// Monte Carlo over both lab targets (N(t_i, σ_i)) and both surfaces'
/// coefficients (σ² drawn from its posterior, then multivariate normal via
/// Cholesky of (XᵀX)⁻¹), solving each draw in the box from the nominal
/// solution. Draws without a solution in the box are counted in
/// `failed_draws`. `opts` gives the draws, the seed (deterministic for a
/// given seed) and the names the warnings use.
///
/// Errors: the nominal solve fails ([`solve_pair`]'s errors), a surface has
/// no residual dof, a σ is negative, fewer than 3 draws, or fewer than 3 draws
/// have a solution ([`FitError::MonteCarloFailed`]).
#[allow(clippy::too_many_arguments)]
pub fn pair_monte_carlo(
    s1: &Surface2,
    t1: f64,
    sigma1: f64,
    s2: &Surface2,
    t2: f64,
    sigma2: f64,
    lo: [f64; 2],
    hi: [f64; 2],
    opts: &PairOptions,
) -> Result<PairUncertainty, FitError> {
    const WHAT: &str = "pair Monte Carlo";
    let (draws, seed, labels) = (opts.mc.draws, opts.mc.seed, &opts.labels);
    check_sigma(WHAT, "sigma1", sigma1)?;
    check_sigma(WHAT, "sigma2", sigma2)?;
    check_surface(WHAT, s1)?;
    check_surface(WHAT, s2)?;
    if draws < 3 {
        return Err(FitError::InvalidArgument {
            what: WHAT,
            field: "draws",
            value: draws as f64,
            expected: "at least 3 draws (a few thousand for a stable 95 % region)",
        });
    }
    let nominal = solve_pair(s1, t1, s2, t2, lo, hi)?;
    let at = |f0: f64, f1: f64| [lo[0] + f0 * (hi[0] - lo[0]), lo[1] + f1 * (hi[1] - lo[1])];
    let starts = [
        nominal.x,
        at(0.5, 0.5),
        at(0.25, 0.25),
        at(0.75, 0.25),
        at(0.25, 0.75),
        at(0.75, 0.75),
    ];
    let samp1 = CoeffSampler::new(&s1.coeffs, &s1.xtx_inv, s1.residual_se, s1.dof);
    let samp2 = CoeffSampler::new(&s2.coeffs, &s2.xtx_inv, s2.residual_se, s2.dof);
    let d1 = Normal::new(t1, sigma1).expect("sigma checked");
    let d2 = Normal::new(t2, sigma2).expect("sigma checked");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut c1, mut c2) = ([0.0; 6], [0.0; 6]);
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(draws);
    let mut failed = 0;
    for _ in 0..draws {
        samp1.draw(&mut rng, &mut c1);
        samp2.draw(&mut rng, &mut c2);
        let (a, b) = (d1.sample(&mut rng), d2.sample(&mut rng));
        let (f1, f2) = (s1.with_coeffs(c1), s2.with_coeffs(c2));
        // From the nominal solution first, so each draw follows the same
        // intersection; the usual starts only if that stalls.
        match solve_pair_multistart(&f1, a, &f2, b, lo, hi, &starts) {
            Ok(s) => pts.push(s.x),
            Err(_) => failed += 1,
        }
    }
    let ident = pair_identifiability(s1, s2, nominal.x, sigma1, sigma2, labels);
    let mut warnings = Vec::new();
    // A compromise is the calibration only with its warning attached.
    if let Some(c) = &nominal.compromise {
        warnings.push(compromise_warning(
            c,
            nominal.x,
            [&labels.x[0], &labels.x[1]],
            [&labels.responses[0], &labels.responses[1]],
            &labels.unit,
        ));
    }
    warnings.extend(ident.warnings.iter().cloned());
    if failed > 0 {
        warnings.push(format!(
            "{failed} of {draws} Monte Carlo draws found no solution inside the design box; the targets \
             may be reachable only outside it for plausible values: widen the design"
        ));
    }
    if pts.len() < 3 {
        return Err(FitError::MonteCarloFailed {
            what: WHAT,
            succeeded: pts.len(),
            draws,
        });
    }
    let n = pts.len() as f64;
    let mean = [
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    let mut cov = [[0.0; 2]; 2];
    for p in &pts {
        let d = [p[0] - mean[0], p[1] - mean[1]];
        for i in 0..2 {
            for j in 0..2 {
                cov[i][j] += d[i] * d[j] / (n - 1.0);
            }
        }
    }
    let std = [cov[0][0].sqrt(), cov[1][1].sqrt()];
    let correlation = if std[0] > 0.0 && std[1] > 0.0 {
        cov[0][1] / (std[0] * std[1])
    } else {
        0.0
    };
    let mut lo95 = [0.0; 2];
    let mut hi95 = [0.0; 2];
    for k in 0..2 {
        let mut v: Vec<f64> = pts.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        lo95[k] = percentile(&v, 0.025);
        hi95[k] = percentile(&v, 0.975);
    }
    let region95 = ellipse(&pts, nominal.x, cov, draws);
    if region95.exceeds_box {
        warnings.push(
            "more than 5 % of the draws have no solution in the design box, so the 95 % region reaches \
             outside it: widen the design"
                .to_string(),
        );
    }
    Ok(PairUncertainty {
        nominal,
        mean,
        std,
        correlation,
        covariance: cov,
        region95,
        lo95,
        hi95,
        draws,
        failed_draws: failed,
        identifiability: ident,
        warnings,
    })
}

/// The ellipse centred at `centre` with the shape of `cov` that holds 95 %
/// of all `total` draws (failed draws counted as outside).
fn ellipse(pts: &[[f64; 2]], centre: [f64; 2], cov: [[f64; 2]; 2], total: usize) -> Ellipse95 {
    let [[a, b], [_, d]] = cov;
    let det = a * d - b * b;
    let mut d2: Vec<f64> = if det > 0.0 {
        pts.iter()
            .map(|p| {
                let (u, v) = (p[0] - centre[0], p[1] - centre[1]);
                (d * u * u - 2.0 * b * u * v + a * v * v) / det
            })
            .collect()
    } else {
        vec![0.0; pts.len()]
    };
    d2.sort_by(f64::total_cmp);
    let level = 0.95 * total as f64 / pts.len() as f64;
    let exceeds_box = level > 1.0;
    let r2 = percentile(&d2, level.min(1.0));
    // Eigen-decomposition of the symmetric 2×2 covariance.
    let mid = 0.5 * (a + d);
    let rad = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (l1, l2) = (mid + rad, (mid - rad).max(0.0));
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    let mut angle_deg = angle.to_degrees();
    if angle_deg <= -90.0 {
        angle_deg += 180.0;
    }
    Ellipse95 {
        centre,
        semi_axes: [(l1 * r2).sqrt(), (l2 * r2).sqrt()],
        angle_deg,
        mahalanobis_radius: r2.sqrt(),
        exceeds_box,
    }
}

// ------------------------------------------------------ identifiability ----

/// Below this angle between the two target contours the pair is reported
/// as poorly identified. At 20° the row-normalised Jacobian has condition
/// cot(10°) ≈ 5.7: target errors are amplified ~6× more along the contours
/// than across, and a small bias in either response slides the crossing
/// point a long way.
pub const CONTOUR_ANGLE_WARN_DEG: f64 = 20.0;

/// Above this 2-norm condition number of the raw Jacobian a warning is
/// given: relative errors in the targets can be amplified 1000-fold.
pub const CONDITION_WARN: f64 = 1e3;

/// A 1-σ linearised uncertainty (from the targets alone) above this fraction
/// of the design width of a variable is reported as "barely pinned down".
pub const LOOSE_FRACTION: f64 = 0.10;

/// Names used in plain-language warnings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairLabels {
    /// Names of the two unknowns, e.g. `["mu_pp_s", "mu_pp_r"]`.
    pub x: [String; 2],
    /// Names of the two responses, e.g. `["full-pipe angle", "split-pipe angle"]`.
    pub responses: [String; 2],
    /// Unit of the responses, e.g. `"°"` (may be empty).
    pub unit: String,
}

impl Default for PairLabels {
    fn default() -> Self {
        PairLabels {
            x: ["x1".into(), "x2".into()],
            responses: ["response 1".into(), "response 2".into()],
            unit: String::new(),
        }
    }
}

/// Options of [`pair_monte_carlo`]: its draws and seed, and the names its
/// warnings use.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PairOptions {
    /// Draws and seed.
    pub mc: MonteCarloOptions,
    /// Names of the variables and responses.
    pub labels: PairLabels,
}

/// How well two responses pin down two unknowns at a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// The point examined.
    pub x: [f64; 2],
    /// `jacobian[i][j] = ∂s_i/∂x_j`.
    pub jacobian: [[f64; 2]; 2],
    /// 2-norm condition number of the Jacobian (units-dependent; ∞ → 1e300).
    pub jacobian_condition: f64,
    /// Condition number with each row scaled to a unit gradient: cot(θ/2)
    /// for contour angle θ; scale-free.
    pub normalized_condition: f64,
    /// Angle between the two target contours at `x` (between the gradients),
    /// folded into [0°, 90°]. 90° is ideal, 0° means parallel contours.
    pub contour_angle_deg: f64,
    /// `sensitivities[j][i] = ∂x_j/∂t_i` (inverse Jacobian): one unit on
    /// response i moves x_j by this much.
    pub sensitivities: [[f64; 2]; 2],
    /// Linearised standard uncertainty of each x_j from the target
    /// uncertainties alone: √Σ_i (∂x_j/∂t_i σ_i)².
    pub linearized_std: [f64; 2],
    /// Sentences stating the sensitivities.
    pub sensitivity_text: Vec<String>,
    /// Plain-language warnings (shallow angle, large condition, loose variable).
    pub warnings: Vec<String>,
}

/// Condition number, contour angle, sensitivities and warnings for the
/// pair at `x` (normally the solution), with target uncertainties σ1, σ2;
/// `labels` name the variables and responses in the warnings
/// ([`PairLabels::default`]: generic names).
pub fn pair_identifiability(
    s1: &Surface2,
    s2: &Surface2,
    x: [f64; 2],
    sigma1: f64,
    sigma2: f64,
    labels: &PairLabels,
) -> Identifiability {
    let j = jacobian(s1, s2, x);
    let n1 = j[0][0].hypot(j[0][1]);
    let n2 = j[1][0].hypot(j[1][1]);
    let cos = if n1 > 0.0 && n2 > 0.0 {
        ((j[0][0] * j[1][0] + j[0][1] * j[1][1]) / (n1 * n2))
            .abs()
            .min(1.0)
    } else {
        1.0
    };
    let angle = cos.acos().to_degrees();
    let finite = |c: f64| if c.is_finite() { c } else { 1e300 };
    let cond = finite(condition2(j));
    let ncond = if n1 > 0.0 && n2 > 0.0 {
        finite(condition2([
            [j[0][0] / n1, j[0][1] / n1],
            [j[1][0] / n2, j[1][1] / n2],
        ]))
    } else {
        1e300
    };
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let sens = if det != 0.0 {
        [
            [j[1][1] / det, -j[0][1] / det],
            [-j[1][0] / det, j[0][0] / det],
        ]
    } else {
        [[f64::MAX; 2]; 2]
    };
    let sig = [sigma1, sigma2];
    let lin = [
        (sens[0][0] * sig[0]).hypot(sens[0][1] * sig[1]),
        (sens[1][0] * sig[0]).hypot(sens[1][1] * sig[1]),
    ];
    let u = if labels.unit.is_empty() {
        " unit".to_string()
    } else {
        labels.unit.clone()
    };
    let mut text = Vec::new();
    for i in 0..2 {
        text.push(format!(
            "1{u} on the {} moves {} by {:+.4} and {} by {:+.4}",
            labels.responses[i], labels.x[0], sens[0][i], labels.x[1], sens[1][i]
        ));
    }
    let mut warnings = Vec::new();
    if angle < CONTOUR_ANGLE_WARN_DEG {
        warnings.push(format!(
            "the two responses barely pin ({}, {}) down: their target contours cross at {angle:.1}° \
             (warning below {CONTOUR_ANGLE_WARN_DEG}°), so an error in either target slides the solution \
             along the contours; {}; {}. Replace one response by one that depends differently on the two \
             parameters",
            labels.x[0], labels.x[1], text[0], text[1]
        ));
    }
    if cond > CONDITION_WARN {
        warnings.push(format!(
            "the Jacobian of the pair is ill-conditioned (condition number {cond:.3e} > {CONDITION_WARN:.0e}): \
             small target errors are strongly amplified"
        ));
    }
    for k in 0..2 {
        let width = s1.x_max[k].max(s2.x_max[k]) - s1.x_min[k].min(s2.x_min[k]);
        if width > 0.0 && lin[k] > LOOSE_FRACTION * width {
            warnings.push(format!(
                "{} is barely pinned down: the target uncertainties alone give it a standard uncertainty \
                 of {:.4}, more than {:.0} % of its design width {width:.4}",
                labels.x[k],
                lin[k],
                100.0 * LOOSE_FRACTION
            ));
        }
    }
    Identifiability {
        x,
        jacobian: j,
        jacobian_condition: cond,
        normalized_condition: ncond,
        contour_angle_deg: angle,
        sensitivities: sens,
        linearized_std: lin,
        sensitivity_text: text,
        warnings,
    }
}

// ---------------------------------------------------- order sensitivity ----

/// A warning when the higher-order fit moves the calibrated value `name`
/// from `lower_order` to `higher_order` by more than `sigma`, the standard
/// uncertainty of the higher-order answer (its uncertainty does not explain
/// the shift, so the choice of model matters more than the noise).
/// `None` when the shift is within `sigma`.
pub fn order_sensitivity_warning(
    name: &str,
    lower_order: f64,
    higher_order: f64,
    sigma: f64,
) -> Option<String> {
    let shift = higher_order - lower_order;
    if shift.abs() > sigma {
        Some(format!(
            "{name}: the higher-order fit gives {higher_order:.4}, the lower-order fit {lower_order:.4}; \
             the order changes the answer by {:.4}, more than its uncertainty {sigma:.4}: report both, \
             and add design points near the solution to settle the curvature",
            shift.abs()
        ))
    } else {
        None
    }
}

/// [`order_sensitivity_warning`] for both unknowns of a pair, with the
/// higher-order Monte Carlo standard deviations as the uncertainty.
pub fn order_sensitivity_warning_pair(
    labels: &PairLabels,
    lower_order: [f64; 2],
    higher_order: [f64; 2],
    std: [f64; 2],
) -> Vec<String> {
    (0..2)
        .filter_map(|k| {
            order_sensitivity_warning(&labels.x[k], lower_order[k], higher_order[k], std[k])
        })
        .collect()
}

/// First- and second-order answers of a 1-D stage side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderComparison {
    /// The first-order fit.
    pub first: PolyFit,
    /// The second-order fit (absent with fewer than 3 distinct points).
    pub second: Option<PolyFit>,
    /// Interval from the first-order fit, or the error message.
    pub first_interval: Result<Interval1D, String>,
    /// Interval from the second-order fit, or the error message.
    pub second_interval: Option<Result<Interval1D, String>>,
    /// The order-sensitivity warning, when both solved and they differ by
    /// more than the second-order uncertainty.
    pub warning: Option<String>,
}

#[allow(clippy::too_many_arguments)]
/// Fit orders 1 and 2 to (x, y), solve both for the target and compare
/// (see [`order_sensitivity_warning`]). Errors only when the first-order
/// fit itself fails.
pub fn compare_orders_1d(
    name: &str,
    x: &[f64],
    y: &[f64],
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
    mc: MonteCarloOptions,
) -> Result<OrderComparison, FitError> {
    let first = fit_polynomial(x, y, 1)?;
    let second = fit_polynomial(x, y, 2).ok();
    let first_interval =
        interval_1d(&first, target, target_sigma, lo, hi, mc).map_err(|e| e.to_string());
    let second_interval = second
        .as_ref()
        .map(|f| interval_1d(f, target, target_sigma, lo, hi, mc).map_err(|e| e.to_string()));
    let warning = match (&first_interval, &second_interval) {
        (Ok(a), Some(Ok(b))) => order_sensitivity_warning(name, a.value, b.value, b.sigma),
        _ => None,
    };
    Ok(OrderComparison {
        first,
        second,
        first_interval,
        second_interval,
        warning,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reproduces_matrix_and_skips_null_directions() {
        // [[4, 2, 0], [2, 5, 0], [0, 0, 0]]: L = [[2, 0, 0], [1, 2, 0], [0, 0, 0]].
        let m = vec![
            vec![4.0, 2.0, 0.0],
            vec![2.0, 5.0, 0.0],
            vec![0.0, 0.0, 0.0],
        ];
        let l = cholesky_psd(&m);
        assert_eq!(
            l,
            vec![
                vec![2.0, 0.0, 0.0],
                vec![1.0, 2.0, 0.0],
                vec![0.0, 0.0, 0.0]
            ]
        );
    }

    #[test]
    fn ellipse_of_a_known_rotated_cloud() {
        // Shape covariance R diag(4, 1) Rᵀ, R a rotation by 30°, given
        // directly; the points lie on its contours (u = 2r cos a, v = r sin a
        // rotated by R has Mahalanobis distance r).
        let th = 30f64.to_radians();
        let (c, s) = (th.cos(), th.sin());
        let cov = [
            [4.0 * c * c + s * s, 3.0 * c * s],
            [3.0 * c * s, 4.0 * s * s + c * c],
        ];
        // 20 points at Mahalanobis distance 1 and one at 3: the type-7 95 %
        // percentile of the 21 sorted d² sits at index 20·0.95 = 19, a d² of 1.
        let mut pts = Vec::new();
        for i in 0..21 {
            let r = if i < 20 { 1.0 } else { 3.0 };
            let a = i as f64 * 0.3;
            let (u, v) = (2.0 * r * a.cos(), r * a.sin());
            pts.push([c * u - s * v, s * u + c * v]);
        }
        let e = ellipse(&pts, [0.0, 0.0], cov, pts.len());
        assert!((e.angle_deg - 30.0).abs() < 1e-9, "{}", e.angle_deg);
        let r = e.mahalanobis_radius;
        assert!((r - 1.0).abs() < 1e-9, "{r}");
        assert!((e.semi_axes[0] - 2.0 * r).abs() < 1e-9 && (e.semi_axes[1] - r).abs() < 1e-9);
        assert!(!e.exceeds_box);
        // Counting 2 failed draws among 23: level 0.95·23/21 > 1 → exceeds the box.
        assert!(ellipse(&pts, [0.0, 0.0], cov, 23).exceeds_box);
    }
}
