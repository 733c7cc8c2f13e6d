//! The 1-D stages' interval: delta method, the set of consistent x, and a
//! seeded Monte Carlo check.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::inverse::{InverseSolution, solve_inverse};
use crate::poly::PolyFit;
use crate::stats;

use super::sampling::{CoeffSampler, MonteCarloOptions, check_sigma, mean_std, percentile};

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
pub(super) fn consistent_edge(h: &dyn Fn(f64) -> f64, x0: f64, end: f64) -> (f64, bool) {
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
