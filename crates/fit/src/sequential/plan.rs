//! One round's decision: refit, precision, stop rules, and the greedy
//! batch (see the parent module's docs).

use serde::{Deserialize, Serialize};

use super::candidates::{distinct, line_candidates, pair_candidates, same_point};
use super::precision::{Precision, precision_1d, precision_pair};
use super::stop::{Stop, reached, stop_1d, stop_pair};
use super::{
    Goal, MIN_STOP_DOF, Noise, SequentialOptions, noise_of, noise_of_surface, with_noise,
    with_noise_surface,
};
use crate::contours::contour_geometry;
use crate::error::FitError;
use crate::poly::{basis, quad_form};
use crate::stats;
use crate::surface::basis2;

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
pub(super) fn greedy(
    mut a_inv: Vec<Vec<f64>>,
    phi0: &[f64],
    candidates: &[super::candidates::Candidate],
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

/// σ at its lower 97.5 % bound, σ̂·√(ν/χ²₀.₉₇₅,ν): the most favourable
/// noise the fit supports.
fn sigma_lo(n: &Noise) -> f64 {
    if n.dof == 0 {
        return 0.0;
    }
    let nu = n.dof as f64;
    n.sigma * (nu / stats::chi2_quantile(0.975, nu)).sqrt()
}

/// Rule 4: the remaining budget, spent greedily with the optimistic σ
/// model `sigma_opt`, does not reach `goal`.
fn out_of_reach(
    a_inv: &[Vec<f64>],
    phi0: &[f64],
    candidates: &[super::candidates::Candidate],
    remaining: usize,
    sigma_opt: &dyn Fn(f64) -> Vec<f64>,
    goal: &[f64],
) -> Option<Stop> {
    if remaining == 0 {
        return None;
    }
    let now = sigma_opt(quad_form(a_inv, phi0).max(0.0));
    if reached(&now, goal) {
        return None;
    }
    let plan = greedy(
        a_inv.to_vec(),
        phi0,
        candidates,
        remaining,
        sigma_opt,
        &|s| reached(s, goal),
    );
    let last = plan.last().map_or(now, |a| a.predicted_sigma.clone());
    (0..goal.len())
        .find(|&k| !(last[k] <= goal[k]))
        .map(|k| Stop::OutOfReach {
            variable: k,
            predicted_sigma: last[k],
            goal: goal[k],
            remaining,
        })
}

/// Decide round k+1 of a 1-D stage from the runs so far (`x`, `y`), the
/// lab target `(value, σ)`, the design range and the goal. Errors: those of
/// the fit and of [`precision_1d`] (the caller reports them; no batch can
/// be chosen without a solution).
#[allow(clippy::too_many_arguments)]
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
    let mut stop = stop_1d(&p, &goal, noise.dof, &floor);
    let confirm = noise.dof < MIN_STOP_DOF;
    let mut additions = Vec::new();
    if stop.is_none() {
        let pts: Vec<Vec<f64>> = x.iter().map(|v| vec![*v]).collect();
        let existing = distinct(&pts, &[lo], &[hi]);
        let cands = line_candidates(&existing, x0, lo, hi, order, opts.grid);
        let phi0 = basis(x0, order);
        let slope2 = fit.derivative(x0).powi(2);
        let s2 = fit.residual_se * fit.residual_se;
        let var_lab = p.lab_sigma[0] * p.lab_sigma[0];
        let sigma_at = |h: f64| vec![(var_lab + s2 * h / slope2).sqrt()];
        let s_lo2 = sigma_lo(&noise).powi(2);
        let sigma_opt = |h: f64| vec![(target.1.powi(2) + s_lo2 * h).sqrt() / steep];
        stop = out_of_reach(
            &fit.xtx_inv,
            &phi0,
            &cands,
            opts.remaining,
            &sigma_opt,
            &goal,
        );
        if stop.is_none() {
            let g = goal.clone();
            // Until the noise has MIN_STOP_DOF dof the whole batch runs, so a
            // predicted σ at the goal is confirmed on a stable noise estimate.
            additions = greedy(
                fit.xtx_inv.clone(),
                &phi0,
                &cands,
                opts.batch,
                &sigma_at,
                &|s| !confirm && reached(s, &g),
            );
        }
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
    let geo = contour_geometry(&s[0], &s[1], sol.x);
    let lab_sd = [targets[0].1, targets[1].1];
    let mut stop = stop_pair(&p, &goal, dof, &geo, lab_sd);
    let confirm = dof < MIN_STOP_DOF;
    let mut additions = Vec::new();
    if stop.is_none() {
        let pts: Vec<Vec<f64>> = x.iter().map(|v| v.to_vec()).collect();
        let existing = distinct(&pts, &lo, &hi);
        let x0 = sol.x;
        let cands = pair_candidates(&existing, x0, sol.jacobian, cov, lo, hi, opts.grid);
        let phi0 = basis2(x0);
        let jac = sol.jacobian;
        let lab = [lab_sd[0].powi(2), lab_sd[1].powi(2)];
        let s2 = [s[0].residual_se.powi(2), s[1].residual_se.powi(2)];
        // Cov = adj J diag(D) adj Jᵀ / det², adj J = [[d, −b], [−c, a]].
        let [[a, b], [c, d]] = jac;
        let adj = [[d, -b], [-c, a]];
        let sd = |dg: [f64; 2], det: f64| -> Vec<f64> {
            (0..2)
                .map(|k| (adj[k][0].powi(2) * dg[0] + adj[k][1].powi(2) * dg[1]).sqrt() / det)
                .collect()
        };
        let det = (a * d - b * c).abs();
        let sigma_at = |h: f64| sd([lab[0] + s2[0] * h, lab[1] + s2[1] * h], det);
        let lo2 = [sigma_lo(&noise[0]).powi(2), sigma_lo(&noise[1]).powi(2)];
        let det_hi = geo.det_hi();
        let sigma_opt = |h: f64| sd([lab[0] + lo2[0] * h, lab[1] + lo2[1] * h], det_hi);
        stop = out_of_reach(
            &s[0].xtx_inv,
            &phi0,
            &cands,
            opts.remaining,
            &sigma_opt,
            &goal,
        );
        if stop.is_none() {
            let g = goal.clone();
            additions = greedy(
                s[0].xtx_inv.clone(),
                &phi0,
                &cands,
                opts.batch,
                &sigma_at,
                &|s| !confirm && reached(s, &g),
            );
        }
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
    use super::super::candidates::Candidate;
    use super::*;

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
        let opts = SequentialOptions {
            batch: 4,
            grid: 20,
            remaining: 8,
        };
        let r = plan_round_1d(&x, &y, 1, (2.0, 0.5), 0.0, 4.0, Goal::Absolute(0.1), opts).unwrap();
        assert!(matches!(r.stop, Some(Stop::LabLimited { variable: 0, .. })));
        assert!(r.additions.is_empty());
    }

    fn opts(remaining: usize) -> SequentialOptions {
        SequentialOptions {
            batch: 4,
            grid: 20,
            remaining,
        }
    }

    /// Deterministic scatter in [−1, 1].
    fn wobble(i: usize) -> f64 {
        (i as f64 * 1.7 + 0.3).sin()
    }

    /// Plane i over a CCD on [0.3, 0.7]²: gradient 50 per unit at
    /// `theta[i]` degrees from the x₁ axis.
    fn plane(theta: f64, p: [f64; 2]) -> f64 {
        let t = theta.to_radians();
        30.0 + 50.0 * (t.cos() * (p[0] - 0.5) + t.sin() * (p[1] - 0.5))
    }

    fn pair_round(theta: [f64; 2]) -> RoundPlan {
        // Noise 0.05° keeps the angle well determined; lab σ 0.2° over
        // |g| = 50 is 0.004 per target, so at 1° apart the floor is
        // ≈ 0.004·√2/sin 1° ≈ 0.3, far above the 0.03 goal, and the goal
        // needs ≈ asin(0.004·√2/0.03) ≈ 11° (the exact value weighs each
        // target by the other contour's direction); at 20° the floor is
        // ≈ 0.017.
        let x = crate::central_composite([0.3, 0.3], [0.7, 0.7], None);
        let y = [0, 1].map(|i| -> Vec<f64> {
            x.iter()
                .enumerate()
                .map(|(j, &p)| plane(theta[i], p) + 0.05 * wobble(10 * i + j))
                .collect()
        });
        let truth = [0.55, 0.45];
        let (lo, hi) = (0.5 - 0.2 * crate::CCD_ALPHA, 0.5 + 0.2 * crate::CCD_ALPHA);
        plan_round_pair(
            &x,
            [&y[0], &y[1]],
            [(plane(theta[0], truth), 0.2), (plane(theta[1], truth), 0.2)],
            [lo; 2],
            [hi; 2],
            [Goal::Absolute(0.03); 2],
            opts(100),
        )
        .unwrap()
    }

    #[test]
    fn parallel_contours_stop_as_unidentifiable_with_the_angle_needed() {
        let r = pair_round([30.0, 31.0]);
        match r.stop {
            Some(Stop::Unidentifiable {
                critical_angle_deg: Some(c),
                angle_deg,
                floor_sigma,
                goal,
                ..
            }) => {
                assert!((angle_deg - 1.0).abs() < 0.5, "{r:?}");
                assert!(c > 5.0 && c < 20.0, "{r:?}");
                assert!(floor_sigma > goal);
            }
            ref s => panic!("{s:?}"),
        }
        assert!(r.additions.is_empty());
    }

    #[test]
    fn contours_20_degrees_apart_keep_adding_points() {
        let r = pair_round([30.0, 50.0]);
        assert_eq!(r.stop, None, "{r:?}");
        assert_eq!(r.additions.len(), 4);
    }

    #[test]
    fn a_budget_too_small_for_the_goal_is_out_of_reach() {
        // Unit slope, scatter ±0.5: σ ≈ 0.2 now; the 0.05 goal needs ~100
        // runs, so 1 more point cannot reach it and 400 can.
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.5 * wobble(i))
            .collect();
        let plan = |remaining| {
            plan_round_1d(
                &x,
                &y,
                1,
                (2.0, 0.01),
                0.0,
                4.0,
                Goal::Absolute(0.05),
                opts(remaining),
            )
            .unwrap()
        };
        let r = plan(1);
        assert!(
            matches!(
                r.stop,
                Some(Stop::OutOfReach {
                    variable: 0,
                    remaining: 1,
                    ..
                })
            ),
            "{r:?}"
        );
        assert!(r.additions.is_empty());
        let r = plan(400);
        assert_eq!(r.stop, None);
        assert_eq!(r.additions.len(), 4);
    }
}
