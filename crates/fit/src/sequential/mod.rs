//! Sequential designs: which simulations to add next so that a calibrated
//! value reaches a stated precision, and when to stop.
//!
//! # Noise: pure error vs lack of fit
//!
//! With replicated design points the seed scatter is estimated by the pooled
//! within-point variance (pure error, [`crate::PureError`]), independent of
//! the fitted model. [`noise_of`] uses it in place of the residual standard
//! error when it has at least [`MIN_PURE_ERROR_DOF`] degrees of freedom and
//! the lack-of-fit F test is not significant at [`LACK_OF_FIT_ALPHA`]; a
//! significant lack of fit keeps the (larger) residual error, because the
//! model then misses a trend that the pure error does not contain, and the
//! caller is told to raise the fit order or add points.
//!
//! # Precision
//!
//! The precision of a calibrated value is its delta-method standard
//! uncertainty: for one variable σ_x² = (σ_t² + σ²·h(x₀))/f'(x₀)², for the
//! pair Cov_x = J⁻¹ diag(σ_t,i² + σ_i²·h(x₀)) J⁻ᵀ, with h(x) = φ(x)ᵀ(XᵀX)⁻¹φ(x)
//! the leverage of the fitted mean at x (the pair's two responses are
//! simulated at the same points, so they share XᵀX). The lab part alone,
//! σ_t/|f'| (or J⁻¹ diag(σ_t²) J⁻ᵀ), is a floor no simulation lowers.
//!
//! # Criterion for the next batch
//!
//! Every term that simulations can reduce goes through h(x₀): adding a run
//! at a point c with basis φ_c changes (XᵀX)⁻¹ by the Sherman–Morrison rank-1
//! update and lowers h(x₀) by (φ₀ᵀ(XᵀX)⁻¹φ_c)²/(1 + φ_cᵀ(XᵀX)⁻¹φ_c). So the
//! expected reduction of the calibrated value's variance (and, for the pair,
//! of Σ_k Var(x_k)/goal_k²) is largest for the candidate with the largest
//! such drop; the batch is filled greedily, one candidate at a time, each
//! pick updating (XᵀX)⁻¹, until the batch is full or the predicted
//! uncertainty reaches the goal. The noise σ is the plug-in estimate (pure
//! error when available). Candidates: replicates of every existing design
//! point, and new points on a grid of [`SequentialOptions::grid`] steps per
//! variable over the design range (grid values are exact numbers, so a
//! small change of the solution does not change the choice, and equal
//! choices give equal simulation keys). For the pair the new candidates are
//! the grid points nearest to the solution and to where the directions
//! along and across each target contour, and the axes of the linearised
//! 95 % region, cut that region's boundary.
//!
//! # Stop rules
//!
//! A round stops (no batch) for one of the reasons of [`Stop`], checked in
//! this order:
//!
//! 1. **Target reached**: every σ at or below its goal, on a noise estimate
//!    with at least [`MIN_STOP_DOF`] dof.
//! 2. **Lab-limited**: the lab part alone exceeds a goal even at the most
//!    favourable gradients the fit supports (1-D: the steepest slope at
//!    ~95 %; pair: see 3, with contours at right angles).
//! 3. **Unidentifiable (pair)**: with zero fit variance (no seed scatter, or
//!    infinitely many runs) the pair's variance is the lab floor
//!    J⁻¹ diag(σ_t,i²) J⁻ᵀ, whose k-th diagonal is N_k/det J² with
//!    N_k = Σ_i σ_t,i² adj(J)_{ki}² and det J = |g₁||g₂| sin θ (θ the angle
//!    between the target contours, [`crate::contours`]). Holding the
//!    gradients' lengths and N_k, the floor is below goal_k only if
//!    sin θ ≥ sin θ*_k = √N_k / (|g₁||g₂| goal_k): θ*_k is the critical
//!    angle. The fit knows θ only to within its standard error, so the rule
//!    uses the largest |det J| the fit supports, |det J| + t₀.₉₇₅,ν·se(det J)
//!    (delta method on the surfaces' coefficient covariances, ν the noise
//!    dof): if even that leaves √N_k/det_hi above goal_k, no number of
//!    simulations of these two responses can reach the goal. The reason is
//!    *unidentifiable* when the runs cannot tell the contours from parallel
//!    (the angle's 95 % interval reaches 0°) or a critical angle exists: a
//!    third response, or another rig whose contour crosses these at a wider
//!    angle, would help (with no critical angle, sin θ*_k > 1, more precise
//!    lab targets are needed as well). It is *lab-limited* when the contours
//!    are clearly apart and no angle would do. The bound makes the rule safe
//!    on a small, noisy initial design: it fires only when the data already
//!    exclude every angle wide enough.
//! 4. **Out of reach**: the rest of the budget ([`SequentialOptions::remaining`]
//!    points), spent greedily by the criterion above, is predicted not to
//!    bring σ to the goal even at the most favourable noise and gradients
//!    the fit supports (σ at its lower 97.5 % bound σ̂·√(ν/χ²₀.₉₇₅,ν); slope
//!    or |det J| at its upper bound): each round's expected reduction is
//!    then too small to matter, so the budget is not spent.
//!
//! Everything here is deterministic: the same data give the same batch.

use serde::{Deserialize, Serialize};

use crate::poly::PolyFit;
use crate::surface::Surface2;

mod candidates;
mod plan;
mod precision;
mod stop;

pub use plan::{Addition, RoundPlan, plan_round_1d, plan_round_pair, replicate_design};
pub use precision::{Precision, precision_1d, precision_pair};
pub use stop::Stop;

/// Pure-error dof below which the residual error is used instead (one dof
/// estimates σ to within a factor of ~3 at 95 %: too unstable to rely on).
pub const MIN_PURE_ERROR_DOF: usize = 2;

/// Significance level of the lack-of-fit F test.
pub const LACK_OF_FIT_ALPHA: f64 = 0.05;

/// Noise dof below which a σ at or below the goal does not stop the
/// rounds: with ν dof σ̂ is uncertain by ≈ 1/√(2ν) (22 % at 10), and
/// stopping on a σ̂ that happens to be low right after the initial design
/// (ν = 3 for five levels and a line) would make the final interval too
/// short (the coverage tests show it).
pub const MIN_STOP_DOF: usize = 10;

/// Where the noise estimate of a fit comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSource {
    /// Pooled within-point scatter of replicated design points.
    PureError,
    /// Residual standard error (no usable replicates).
    Residual,
    /// Residual standard error, because the lack of fit is significant.
    ResidualLackOfFit,
}

/// The noise estimate a fit's uncertainty uses, with both components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// σ used in the uncertainty.
    pub sigma: f64,
    /// Its degrees of freedom.
    pub dof: usize,
    /// Which estimate it is.
    pub source: NoiseSource,
    /// Residual standard error and its dof.
    pub residual_se: f64,
    /// Residual dof.
    pub residual_dof: usize,
    /// Pure-error σ and dof, when some point is replicated.
    pub pure_error_sigma: Option<f64>,
    /// Pure-error dof (0 without replicates).
    pub pure_error_dof: usize,
    /// Lack-of-fit F test p-value, when it can be computed.
    pub lack_of_fit_p: Option<f64>,
    /// The lack of fit is significant at [`LACK_OF_FIT_ALPHA`].
    pub lack_of_fit: bool,
}

fn noise_from(pe: Option<&crate::PureError>, residual_se: f64, residual_dof: usize) -> Noise {
    let p = pe.and_then(|p| p.lack_of_fit_p);
    let lof = p.is_some_and(|p| p < LACK_OF_FIT_ALPHA);
    let usable = pe.filter(|p| p.dof >= MIN_PURE_ERROR_DOF);
    let (sigma, dof, source) = match usable {
        Some(p) if !lof => (p.sigma, p.dof, NoiseSource::PureError),
        _ if lof => (residual_se, residual_dof, NoiseSource::ResidualLackOfFit),
        _ => (residual_se, residual_dof, NoiseSource::Residual),
    };
    Noise {
        sigma,
        dof,
        source,
        residual_se,
        residual_dof,
        pure_error_sigma: pe.map(|p| p.sigma),
        pure_error_dof: pe.map(|p| p.dof).unwrap_or(0),
        lack_of_fit_p: p,
        lack_of_fit: lof,
    }
}

/// The noise estimate of a polynomial fit (see the module docs).
pub fn noise_of(fit: &PolyFit) -> Noise {
    noise_from(fit.pure_error.as_ref(), fit.residual_se, fit.dof)
}

/// The noise estimate of a response surface.
pub fn noise_of_surface(s: &Surface2) -> Noise {
    noise_from(s.pure_error.as_ref(), s.residual_se, s.dof)
}

fn rescale(xtx_inv: &[Vec<f64>], sigma: f64) -> Vec<Vec<f64>> {
    let s2 = sigma * sigma;
    xtx_inv
        .iter()
        .map(|r| r.iter().map(|v| v * s2).collect())
        .collect()
}

/// The fit with its covariance, `residual_se` and `dof` taken from `noise`,
/// so every uncertainty computed from it (intervals, Monte Carlo) uses that
/// estimate.
pub fn with_noise(fit: &PolyFit, noise: &Noise) -> PolyFit {
    PolyFit {
        covariance: rescale(&fit.xtx_inv, noise.sigma),
        residual_se: noise.sigma,
        dof: noise.dof,
        ..fit.clone()
    }
}

/// [`with_noise`] for a response surface.
pub fn with_noise_surface(s: &Surface2, noise: &Noise) -> Surface2 {
    Surface2 {
        covariance: rescale(&s.xtx_inv, noise.sigma),
        residual_se: noise.sigma,
        dof: noise.dof,
        ..s.clone()
    }
}

/// A precision goal for one calibrated value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Goal {
    /// Standard uncertainty at most this, in the parameter's unit.
    Absolute(f64),
    /// Standard uncertainty at most this fraction of |value|.
    Relative(f64),
}

impl Goal {
    /// The goal as a standard uncertainty at `value`.
    pub fn sigma_at(self, value: f64) -> f64 {
        match self {
            Goal::Absolute(s) => s,
            Goal::Relative(f) => f * value.abs(),
        }
    }
}

/// Batch and candidate settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SequentialOptions {
    /// Largest number of points in one round.
    pub batch: usize,
    /// Steps of the candidate grid per variable over the design range.
    pub grid: usize,
    /// Design points the budget still allows, this round's batch included
    /// (0: the budget is spent, and the out-of-reach rule is not checked).
    pub remaining: usize,
}
