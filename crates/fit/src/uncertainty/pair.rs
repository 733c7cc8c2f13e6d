//! The friction pair: Monte Carlo of the joint solution and its
//! identifiability.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::pair::{
    PairSolution, compromise_warning, condition2, jacobian, solve_pair, solve_pair_multistart,
};
use crate::surface::Surface2;

use super::sampling::{CoeffSampler, MonteCarloOptions, check_sigma, percentile};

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

pub(super) fn check_surface(what: &'static str, s: &Surface2) -> Result<(), FitError> {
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
pub(super) fn ellipse(
    pts: &[[f64; 2]],
    centre: [f64; 2],
    cov: [[f64; 2]; 2],
    total: usize,
) -> Ellipse95 {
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
    // 1/det J has no bound the data support when the runs cannot tell the
    // contours from parallel ones: say so instead of printing its value
    // at the fitted (near-zero) det J.
    let geo = crate::contours::contour_geometry(s1, s2, x);
    let unbounded = det == 0.0 || geo.parallel_not_excluded();
    let mut text = Vec::new();
    for i in 0..2 {
        text.push(if unbounded {
            format!(
                "1{u} on the {} moves {} and {} by unbounded amounts (the contours' angle {:.1}° ± {:.1}° does not exclude parallel contours)",
                labels.responses[i], labels.x[0], labels.x[1], geo.angle_deg, geo.angle_se_deg
            )
        } else {
            format!(
                "1{u} on the {} moves {} by {:+.4} and {} by {:+.4}",
                labels.responses[i], labels.x[0], sens[0][i], labels.x[1], sens[1][i]
            )
        });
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
            let sd = if unbounded {
                "an unbounded standard uncertainty".to_string()
            } else {
                format!("a standard uncertainty of {:.4}", lin[k])
            };
            warnings.push(format!(
                "{} is barely pinned down: the target uncertainties alone give it {sd}, more than {:.0} % \
                 of its design width {width:.4}",
                labels.x[k],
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

#[cfg(test)]
mod tests {
    use super::*;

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
