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
//! Everything here is deterministic: the same data give the same batch.

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::inverse::solve_inverse;
use crate::pair::{PairSolution, solve_pair};
use crate::poly::{PolyFit, basis, quad_form};
use crate::stats;
use crate::surface::{Surface2, basis2};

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

/// χ²₂ 95 % quantile: radius² of the linearised 95 % region of the pair.
const CHI2_2_95: f64 = 5.991464547107979;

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

/// Delta-method precision of calibrated values (one entry per variable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Precision {
    /// Calibrated values.
    pub value: Vec<f64>,
    /// Standard uncertainties (lab + fit).
    pub sigma: Vec<f64>,
    /// The lab targets' part alone: the floor no simulation lowers.
    pub lab_sigma: Vec<f64>,
    /// The fit's part alone.
    pub fit_sigma: Vec<f64>,
    /// 95 % interval ends: value ∓ k·sigma with k from
    /// [`stats::predictive_coverage_factor`] (lab part known, fit part
    /// estimated with the noise dof).
    pub lo95: Vec<f64>,
    /// Upper ends.
    pub hi95: Vec<f64>,
    /// Coverage factors k.
    pub coverage_factor: Vec<f64>,
    /// Leverage h(x₀) of the fitted mean at the solution.
    pub leverage: f64,
}

fn interval(value: f64, var_lab: f64, var_fit: f64, dof: usize) -> (f64, f64, f64) {
    let k = stats::predictive_coverage_factor(var_lab, var_fit, dof as f64, 0.95);
    let s = (var_lab + var_fit).sqrt();
    (value - k * s, value + k * s, k)
}

/// Precision of a 1-D solve. `fit` must carry the noise estimate to use
/// (see [`with_noise`]); errors are those of [`solve_inverse`], plus
/// [`FitError::NoResidualDof`] when the noise has no dof and
/// [`FitError::FlatAtSolution`] when the slope vanishes.
pub fn precision_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
) -> Result<Precision, FitError> {
    if fit.dof == 0 {
        return Err(FitError::NoResidualDof {
            what: "precision",
            n: fit.n,
            p: fit.order + 1,
        });
    }
    let sol = solve_inverse(fit, target, lo, hi)?;
    if sol.slope == 0.0 {
        return Err(FitError::FlatAtSolution { x: sol.x });
    }
    let h = fit.leverage(sol.x);
    let s2 = fit.residual_se * fit.residual_se;
    let var_lab = (target_sigma / sol.slope).powi(2);
    let var_fit = s2 * h / (sol.slope * sol.slope);
    let (lo95, hi95, k) = interval(sol.x, var_lab, var_fit, fit.dof);
    Ok(Precision {
        value: vec![sol.x],
        sigma: vec![(var_lab + var_fit).sqrt()],
        lab_sigma: vec![var_lab.sqrt()],
        fit_sigma: vec![var_fit.sqrt()],
        lo95: vec![lo95],
        hi95: vec![hi95],
        coverage_factor: vec![k],
        leverage: h,
    })
}

/// J⁻¹ D J⁻ᵀ for diagonal D.
fn propagate(j: &[[f64; 2]; 2], d: [f64; 2]) -> Option<[[f64; 2]; 2]> {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = [
        [j[1][1] / det, -j[0][1] / det],
        [-j[1][0] / det, j[0][0] / det],
    ];
    let mut c = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            c[a][b] = (0..2).map(|i| inv[a][i] * d[i] * inv[b][i]).sum();
        }
    }
    Some(c)
}

/// Precision of the pair solve (linearised at the solution; see the module
/// docs). The surfaces must carry their noise estimates and be fitted to
/// the same design points. Also returns the solution and the linearised
/// covariance.
pub fn precision_pair(
    s: [&Surface2; 2],
    targets: [(f64, f64); 2],
    lo: [f64; 2],
    hi: [f64; 2],
) -> Result<(Precision, PairSolution, [[f64; 2]; 2]), FitError> {
    for si in s {
        if si.dof == 0 {
            return Err(FitError::NoResidualDof {
                what: "precision",
                n: si.n,
                p: 6,
            });
        }
    }
    let sol = solve_pair(s[0], targets[0].0, s[1], targets[1].0, lo, hi)?;
    let h = quad_form(&s[0].xtx_inv, &basis2(sol.x)).max(0.0);
    let lab = [targets[0].1.powi(2), targets[1].1.powi(2)];
    let fit = [s[0].residual_se.powi(2) * h, s[1].residual_se.powi(2) * h];
    let flat = FitError::FlatAtSolution { x: sol.x[0] };
    let c_lab = propagate(&sol.jacobian, lab).ok_or(flat.clone())?;
    let c_fit = propagate(&sol.jacobian, fit).ok_or(flat)?;
    let dof = s[0].dof.min(s[1].dof);
    let mut p = Precision {
        value: sol.x.to_vec(),
        sigma: Vec::new(),
        lab_sigma: Vec::new(),
        fit_sigma: Vec::new(),
        lo95: Vec::new(),
        hi95: Vec::new(),
        coverage_factor: Vec::new(),
        leverage: h,
    };
    let mut cov = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            cov[a][b] = c_lab[a][b] + c_fit[a][b];
        }
    }
    for k in 0..2 {
        let (l, u, cf) = interval(sol.x[k], c_lab[k][k], c_fit[k][k], dof);
        p.sigma.push(cov[k][k].max(0.0).sqrt());
        p.lab_sigma.push(c_lab[k][k].max(0.0).sqrt());
        p.fit_sigma.push(c_fit[k][k].max(0.0).sqrt());
        p.lo95.push(l);
        p.hi95.push(u);
        p.coverage_factor.push(cf);
    }
    Ok((p, sol, cov))
}

/// Why a sequential design stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Stop {
    /// Every calibrated value is at or below its goal.
    TargetReached,
    /// The lab part of variable `variable` (0-based) alone exceeds its goal:
    /// no number of simulations can reach it.
    LabLimited {
        /// Which variable.
        variable: usize,
        /// Its lab part.
        lab_sigma: f64,
        /// Its goal.
        goal: f64,
    },
}

/// One simulation point to add.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Addition {
    /// Design point.
    pub x: Vec<f64>,
    /// A replicate of an existing design point (new seed) rather than a new point.
    pub replicate: bool,
    /// Which kind of candidate: `replicate`, `at_solution`,
    /// `along_contour_<i>`, `across_contour_<i>`, `region_axis_<i>` (1-based).
    pub candidate: String,
    /// Predicted standard uncertainties once this and the earlier additions
    /// of the batch have run.
    pub predicted_sigma: Vec<f64>,
}

/// What one round decides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundPlan {
    /// Precision of the data so far.
    pub precision: Precision,
    /// Goals as standard uncertainties at the current values.
    pub goal: Vec<f64>,
    /// Noise estimate per response.
    pub noise: Vec<Noise>,
    /// Set when no more simulations are needed or can help.
    pub stop: Option<Stop>,
    /// The batch (empty when stopped).
    pub additions: Vec<Addition>,
}

/// Batch and candidate settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SequentialOptions {
    /// Largest number of points in one round.
    pub batch: usize,
    /// Steps of the candidate grid per variable over the design range.
    pub grid: usize,
}

fn snap(v: f64, lo: f64, hi: f64, grid: usize) -> f64 {
    let step = (hi - lo) / grid as f64;
    let i = ((v - lo) / step).round().clamp(0.0, grid as f64);
    // lo + i·step, with the ends exact.
    if i == grid as f64 { hi } else { lo + i * step }
}

fn same_point(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .zip(lo.iter().zip(hi))
        .all(|((x, y), (l, h))| (x - y).abs() <= 1e-9 * (h - l))
}

struct Candidate {
    x: Vec<f64>,
    phi: Vec<f64>,
    replicate: bool,
    kind: String,
}

fn matvec(m: &[Vec<f64>], v: &[f64]) -> Vec<f64> {
    m.iter()
        .map(|r| r.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Greedy batch: picks candidates by the largest drop of h(x₀) until
/// `batch` are chosen or `done(h)` (goal reached at leverage h).
fn greedy(
    mut a_inv: Vec<Vec<f64>>,
    phi0: &[f64],
    candidates: &[Candidate],
    batch: usize,
    sigma_at: &dyn Fn(f64) -> Vec<f64>,
    done: &dyn Fn(&[f64]) -> bool,
) -> Vec<Addition> {
    let mut out = Vec::new();
    for _ in 0..batch {
        let mut best: Option<(usize, f64, Vec<f64>, f64)> = None;
        for (i, c) in candidates.iter().enumerate() {
            let u = matvec(&a_inv, &c.phi);
            let hc = dot(&c.phi, &u);
            let drop = dot(phi0, &u).powi(2) / (1.0 + hc);
            // Strictly larger (relative 1e-12) wins: ties keep the earlier
            // candidate, so the choice is deterministic.
            if best
                .as_ref()
                .is_none_or(|b| drop > b.1 * (1.0 + 1e-12) + f64::MIN_POSITIVE)
            {
                best = Some((i, drop, u, hc));
            }
        }
        let Some((i, _, u, hc)) = best else { break };
        for r in 0..a_inv.len() {
            for s in 0..a_inv.len() {
                a_inv[r][s] -= u[r] * u[s] / (1.0 + hc);
            }
        }
        let h = quad_form(&a_inv, phi0).max(0.0);
        let sigma = sigma_at(h);
        let c = &candidates[i];
        out.push(Addition {
            x: c.x.clone(),
            replicate: c.replicate,
            candidate: c.kind.clone(),
            predicted_sigma: sigma.clone(),
        });
        if done(&sigma) {
            break;
        }
    }
    out
}

fn reached(sigma: &[f64], goal: &[f64]) -> bool {
    sigma.iter().zip(goal).all(|(s, g)| s <= g)
}

/// `lab_floor[k]`: a lower bound of the lab part that the data support
/// (the lab part at the steepest slope consistent with the fit), so a
/// noisy, flat-looking initial fit does not end the rounds as lab-limited.
fn stop_reason(p: &Precision, goal: &[f64], noise_dof: usize, lab_floor: &[f64]) -> Option<Stop> {
    if reached(&p.sigma, goal) && noise_dof >= MIN_STOP_DOF {
        return Some(Stop::TargetReached);
    }
    (0..goal.len())
        .find(|&k| lab_floor[k] >= goal[k])
        .map(|k| Stop::LabLimited {
            variable: k,
            lab_sigma: p.lab_sigma[k],
            goal: goal[k],
        })
}

/// Distinct design points in first-seen order.
fn distinct(points: &[Vec<f64>], lo: &[f64], hi: &[f64]) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::new();
    for p in points {
        if !out.iter().any(|q| same_point(p, q, lo, hi)) {
            out.push(p.clone());
        }
    }
    out
}

fn push_new(
    cands: &mut Vec<Candidate>,
    x: Vec<f64>,
    phi: Vec<f64>,
    kind: String,
    existing: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
) {
    if cands.iter().any(|c| same_point(&c.x, &x, lo, hi)) {
        return;
    }
    let replicate = existing.iter().any(|e| same_point(e, &x, lo, hi));
    cands.push(Candidate {
        x,
        phi,
        replicate,
        kind: if replicate { "replicate".into() } else { kind },
    });
}

/// The batch when no solution exists yet (a noisy initial fit that misses
/// the target inside the range): replicates of the existing design points,
/// those with the fewest runs first (first-listed on ties), so the fit
/// firms up everywhere, as replicating the whole design would.
pub fn replicate_design(
    points: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    batch: usize,
) -> Vec<Addition> {
    let existing = distinct(points, lo, hi);
    let mut counts: Vec<usize> = existing
        .iter()
        .map(|e| points.iter().filter(|p| same_point(p, e, lo, hi)).count())
        .collect();
    let mut out = Vec::new();
    for _ in 0..batch {
        let Some(i) = (0..existing.len()).min_by_key(|&i| (counts[i], i)) else {
            break;
        };
        counts[i] += 1;
        out.push(Addition {
            x: existing[i].clone(),
            replicate: true,
            candidate: "replicate_design".into(),
            predicted_sigma: Vec::new(),
        });
    }
    out
}

/// Decide round k+1 of a 1-D stage from the runs so far (`x`, `y`), the
/// lab target `(value, σ)`, the design range and the goal. Errors: those of
/// the fit and of [`precision_1d`] (the caller reports them; no batch can
/// be chosen without a solution).
pub fn plan_round_1d(
    x: &[f64],
    y: &[f64],
    order: usize,
    target: (f64, f64),
    lo: f64,
    hi: f64,
    goal: Goal,
    opts: SequentialOptions,
) -> Result<RoundPlan, FitError> {
    let raw = crate::fit_polynomial(x, y, order)?;
    let noise = noise_of(&raw);
    let fit = with_noise(&raw, &noise);
    let p = precision_1d(&fit, target.0, target.1, lo, hi)?;
    let goal = vec![goal.sigma_at(p.value[0])];
    // The steepest slope the fit supports at ~95 %: |f'| + t·se(f').
    let x0 = p.value[0];
    let d: Vec<f64> = (0..=order)
        .map(|k| {
            if k == 0 {
                0.0
            } else {
                k as f64 * x0.powi(k as i32 - 1)
            }
        })
        .collect();
    let se_slope = quad_form(&fit.covariance, &d).max(0.0).sqrt();
    let steep = fit.derivative(x0).abs() + stats::t_quantile(0.975, fit.dof as f64) * se_slope;
    let floor = [target.1 / steep];
    let stop = stop_reason(&p, &goal, noise.dof, &floor);
    let confirm = noise.dof < MIN_STOP_DOF;
    let mut additions = Vec::new();
    if stop.is_none() {
        let pts: Vec<Vec<f64>> = x.iter().map(|v| vec![*v]).collect();
        let existing = distinct(&pts, &[lo], &[hi]);
        let mut cands = Vec::new();
        for e in &existing {
            push_new(
                &mut cands,
                e.clone(),
                basis(e[0], order),
                String::new(),
                &existing,
                &[lo],
                &[hi],
            );
        }
        let at = snap(p.value[0], lo, hi, opts.grid);
        push_new(
            &mut cands,
            vec![at],
            basis(at, order),
            "at_solution".into(),
            &existing,
            &[lo],
            &[hi],
        );
        for i in 0..=opts.grid {
            let v = snap(
                lo + (hi - lo) * i as f64 / opts.grid as f64,
                lo,
                hi,
                opts.grid,
            );
            push_new(
                &mut cands,
                vec![v],
                basis(v, order),
                "grid".into(),
                &existing,
                &[lo],
                &[hi],
            );
        }
        let slope2 = fit.derivative(p.value[0]).powi(2);
        let s2 = fit.residual_se * fit.residual_se;
        let var_lab = p.lab_sigma[0] * p.lab_sigma[0];
        let sigma_at = |h: f64| vec![(var_lab + s2 * h / slope2).sqrt()];
        let g = goal.clone();
        // Until the noise has MIN_STOP_DOF dof the whole batch runs, so a
        // predicted σ at the goal is confirmed on a stable noise estimate.
        additions = greedy(
            fit.xtx_inv.clone(),
            &basis(p.value[0], order),
            &cands,
            opts.batch,
            &sigma_at,
            &|s| !confirm && reached(s, &g),
        );
    }
    Ok(RoundPlan {
        precision: p,
        goal,
        noise: vec![noise],
        stop,
        additions,
    })
}

/// Decide round k+1 of a two-variable stage: both responses are simulated
/// at every point `x`; `y[i]` are response i's values, `targets[i]` its lab
/// target `(value, σ)`.
pub fn plan_round_pair(
    x: &[[f64; 2]],
    y: [&[f64]; 2],
    targets: [(f64, f64); 2],
    lo: [f64; 2],
    hi: [f64; 2],
    goal: [Goal; 2],
    opts: SequentialOptions,
) -> Result<RoundPlan, FitError> {
    let raw = [crate::fit_surface2(x, y[0])?, crate::fit_surface2(x, y[1])?];
    let noise = [noise_of_surface(&raw[0]), noise_of_surface(&raw[1])];
    let s = [
        with_noise_surface(&raw[0], &noise[0]),
        with_noise_surface(&raw[1], &noise[1]),
    ];
    let (p, sol, cov) = precision_pair([&s[0], &s[1]], targets, lo, hi)?;
    let goal: Vec<f64> = (0..2).map(|k| goal[k].sigma_at(p.value[k])).collect();
    let dof = noise[0].dof.min(noise[1].dof);
    // The pair's lab part depends on both gradients; it ends the rounds
    // only once the noise estimate (and so the fitted gradients) is firm.
    let floor: Vec<f64> = if dof >= MIN_STOP_DOF {
        p.lab_sigma.clone()
    } else {
        vec![0.0; 2]
    };
    let stop = stop_reason(&p, &goal, dof, &floor);
    let confirm = dof < MIN_STOP_DOF;
    let mut additions = Vec::new();
    if stop.is_none() {
        let (lo_v, hi_v) = (lo.to_vec(), hi.to_vec());
        let pts: Vec<Vec<f64>> = x.iter().map(|v| v.to_vec()).collect();
        let existing = distinct(&pts, &lo_v, &hi_v);
        let snap2 = |v: [f64; 2]| -> Vec<f64> {
            (0..2)
                .map(|k| snap(v[k], lo[k], hi[k], opts.grid))
                .collect()
        };
        let phi = |v: &[f64]| basis2([v[0], v[1]]).to_vec();
        let mut cands = Vec::new();
        for e in &existing {
            push_new(
                &mut cands,
                e.clone(),
                phi(e),
                String::new(),
                &existing,
                &lo_v,
                &hi_v,
            );
        }
        let x0 = sol.x;
        let at = snap2(x0);
        push_new(
            &mut cands,
            at.clone(),
            phi(&at),
            "at_solution".into(),
            &existing,
            &lo_v,
            &hi_v,
        );
        // Where a direction d from x0 leaves the linearised 95 % region:
        // x0 + r d with r² dᵀ Cov⁻¹ d = χ²₂(0.95).
        let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
        let mut dirs: Vec<([f64; 2], String)> = Vec::new();
        for i in 0..2 {
            let g = sol.jacobian[i];
            let n = g[0].hypot(g[1]);
            if n > 0.0 {
                dirs.push(([-g[1] / n, g[0] / n], format!("along_contour_{}", i + 1)));
                dirs.push(([g[0] / n, g[1] / n], format!("across_contour_{}", i + 1)));
            }
        }
        // Axes of the region (eigenvectors of Cov).
        let tr = cov[0][0] + cov[1][1];
        let disc = ((cov[0][0] - cov[1][1]).powi(2) + 4.0 * cov[0][1] * cov[0][1]).sqrt();
        for (k, lambda) in [0.5 * (tr + disc), 0.5 * (tr - disc)]
            .into_iter()
            .enumerate()
        {
            let v = if cov[0][1].abs() > 0.0 {
                [lambda - cov[1][1], cov[0][1]]
            } else if (cov[0][0] - lambda).abs() <= (cov[1][1] - lambda).abs() {
                [1.0, 0.0]
            } else {
                [0.0, 1.0]
            };
            let n = v[0].hypot(v[1]);
            if n > 0.0 {
                dirs.push(([v[0] / n, v[1] / n], format!("region_axis_{}", k + 1)));
            }
        }
        if det > 0.0 {
            let inv = [
                [cov[1][1] / det, -cov[0][1] / det],
                [-cov[1][0] / det, cov[0][0] / det],
            ];
            for (d, kind) in &dirs {
                let q = d[0] * (inv[0][0] * d[0] + inv[0][1] * d[1])
                    + d[1] * (inv[1][0] * d[0] + inv[1][1] * d[1]);
                if q <= 0.0 {
                    continue;
                }
                let r = (CHI2_2_95 / q).sqrt();
                for sign in [1.0, -1.0] {
                    let v = snap2([x0[0] + sign * r * d[0], x0[1] + sign * r * d[1]]);
                    push_new(
                        &mut cands,
                        v.clone(),
                        phi(&v),
                        kind.clone(),
                        &existing,
                        &lo_v,
                        &hi_v,
                    );
                }
            }
        }
        let jac = sol.jacobian;
        let lab = [targets[0].1.powi(2), targets[1].1.powi(2)];
        let s2 = [s[0].residual_se.powi(2), s[1].residual_se.powi(2)];
        let sigma_at = |h: f64| {
            propagate(&jac, [lab[0] + s2[0] * h, lab[1] + s2[1] * h])
                .map(|c| vec![c[0][0].max(0.0).sqrt(), c[1][1].max(0.0).sqrt()])
                .unwrap_or_else(|| vec![f64::INFINITY; 2])
        };
        let g = goal.clone();
        additions = greedy(
            s[0].xtx_inv.clone(),
            &basis2(x0),
            &cands,
            opts.batch,
            &sigma_at,
            &|s| !confirm && reached(s, &g),
        );
    }
    Ok(RoundPlan {
        precision: p,
        goal,
        noise: noise.to_vec(),
        stop,
        additions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snap_hits_grid_and_ends() {
        assert_eq!(snap(0.0, 0.0, 80000.0, 20), 0.0);
        assert_eq!(snap(80000.0, 0.0, 80000.0, 20), 80000.0);
        assert_eq!(snap(41000.0, 0.0, 80000.0, 20), 40000.0);
        assert_eq!(snap(-5.0, 0.0, 80000.0, 20), 0.0);
    }

    #[test]
    fn greedy_update_matches_refit_leverage() {
        // Sherman–Morrison update of (XᵀX)⁻¹ must equal the inverse of the
        // augmented design: compare h(x0) after adding x=3 with a refit.
        let x = [0.0, 1.0, 2.0, 4.0];
        let y = [0.1, 1.1, 1.9, 4.2];
        let f = crate::fit_polynomial(&x, &y, 1).unwrap();
        let phi0 = basis(2.5, 1);
        let c = [Candidate {
            x: vec![3.0],
            phi: basis(3.0, 1),
            replicate: false,
            kind: "grid".into(),
        }];
        let got = greedy(f.xtx_inv.clone(), &phi0, &c, 1, &|h| vec![h], &|_| false);
        let x2 = [0.0, 1.0, 2.0, 4.0, 3.0];
        let f2 = crate::fit_polynomial(&x2, &[0.0; 5], 1).unwrap();
        let want = f2.leverage(2.5);
        // Rank-1 updates of a 2×2 inverse: agreement to rounding (1e-12).
        assert!((got[0].predicted_sigma[0] - want).abs() < 1e-12 * want.max(1.0));
    }

    #[test]
    fn lab_limited_when_lab_alone_exceeds_goal() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 1.01, 1.98, 3.02, 4.0];
        let opts = SequentialOptions { batch: 4, grid: 20 };
        let r = plan_round_1d(&x, &y, 1, (2.0, 0.5), 0.0, 4.0, Goal::Absolute(0.1), opts).unwrap();
        assert!(matches!(r.stop, Some(Stop::LabLimited { variable: 0, .. })));
        assert!(r.additions.is_empty());
    }
}
