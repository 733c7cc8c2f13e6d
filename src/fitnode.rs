//! What a `fit/<stage>` node computes: both fit orders side by side, the
//! solve for the lab target(s), and (issue 8) the uncertainty of the result.

use std::collections::BTreeMap;

use demflow_core::NodeError;
use demflow_fit::sequential::{
    self as seq, Goal, RoundPlan, SequentialOptions, Stop, noise_of, noise_of_surface, with_noise,
    with_noise_surface,
};
use demflow_fit::{FitError, PolyFit, Surface2};
use serde_json::Value;

use crate::campaign::{CANDIDATE_GRID, FitModel, Stage};
use crate::expand::{FitPart, bounds, replicate_seed};
use crate::outputs::{
    Addition, Estimate, FitOutput, OtherOrder, PrecisionEntry, ResponseFit, RoundDecision,
    RoundSummary, Solution,
};
use serde::Deserialize;
use crate::fitdata::{Data, data, order_of};
use crate::numbers::short;

fn fit_err(stage: &Stage, what: &str, e: FitError) -> NodeError {
    NodeError::new(format!("stage `{}`: {what}: {e}", stage.name))
}

/// Evaluate a fit node. `seed` seeds the uncertainty Monte Carlo (and,
/// for a multi-fidelity design fit, the correction runs).
pub fn evaluate(
    stage: &Stage,
    resolved: &BTreeMap<String, Value>,
    seed: u64,
    part: &FitPart,
) -> Result<FitOutput, NodeError> {
    let data = data(stage, resolved)?;
    let (lo, hi) = bounds(&stage.points);
    let fitted = match stage.fit {
        FitModel::Poly { order } => poly(stage, &data[0], order, lo[0], hi[0], seed),
        FitModel::Surface => surface(stage, &data, [lo[0], lo[1]], [hi[0], hi[1]], seed),
    };
    let mut out = match (fitted, part) {
        (Ok(v), _) => v,
        // A biased cheap design may miss its target inside the design: the
        // correction can still bring the solution in.
        (Err(e), FitPart::Design) => {
            return crate::correction::place_without_solution(stage, &data, &e, &lo, &hi, seed);
        }
        // The corrected fits solve the corrected curve or surfaces: the
        // design alone need not have a solution.
        (Err(e), FitPart::Corrected { .. }) => FitOutput {
            stage: stage.name.clone(),
            warnings: vec![format!("no solution from the design alone: {e}")],
            ..FitOutput::default()
        },
        (Err(e), FitPart::Whole) => return Err(e),
    };
    match part {
        FitPart::Whole => {}
        FitPart::Design => crate::correction::place(stage, &mut out, &[], &lo, &hi, seed)?,
        FitPart::Corrected { places_next, .. } => {
            let corr = data
                .iter()
                .map(|d| crate::correction::correction_data(resolved, &d.label))
                .collect::<Result<Vec<_>, _>>()?;
            let solve_pair = |moved: &[Data]| {
                surface(stage, moved, [lo[0], lo[1]], [hi[0], hi[1]], seed)
            };
            out = crate::correction::corrected(
                stage,
                &data,
                out,
                &corr,
                &lo,
                &hi,
                seed,
                &solve_pair,
            )?;
            if *places_next {
                crate::correction::place(stage, &mut out, &corr[0].x, &lo, &hi, seed)?;
            }
        }
    }
    // The rounds' decisions, in round order (the report's history).
    let mut rounds = Vec::new();
    for (k, v) in resolved.iter().filter(|(k, _)| k.starts_with("round:")) {
        let r = RoundSummary::deserialize(v).map_err(|e| {
            NodeError::new(format!("stage `{}`: `{k}` is not a round summary: {e}", stage.name))
        })?;
        rounds.push(r);
    }
    rounds.sort_by_key(|r| r.round);
    out.rounds = rounds;
    Ok(out)
}

fn poly(
    stage: &Stage,
    d: &Data,
    order: usize,
    lo: f64,
    hi: f64,
    seed: u64,
) -> Result<FitOutput, NodeError> {
    let x: Vec<f64> = d.x.iter().map(|p| p[0]).collect();
    let name = &stage.calibrates[0];
    let fits: Vec<(usize, Result<PolyFit, FitError>)> = (1..=2)
        .map(|o| (o, demflow_fit::fit_polynomial(&x, &d.y, o)))
        .collect();
    let chosen = match &fits[order - 1].1 {
        Ok(f) => f.clone(),
        Err(e) => {
            return Err(fit_err(
                stage,
                &format!("order-{order} fit of {}", d.label),
                e.clone(),
            ));
        }
    };
    let solution = demflow_fit::solve_inverse(&chosen, d.target, lo, hi).map_err(|e| {
        fit_err(
            stage,
            &format!("solving {} = {} for {name}", d.label, d.target),
            e,
        )
    })?;
    let mut warnings = Vec::new();
    // The other order's answer, for the side-by-side report.
    let other_order = 3 - order;
    let other = fits[other_order - 1].1.as_ref().ok().map(|f| {
        match demflow_fit::solve_inverse(f, d.target, lo, hi) {
            Ok(s) => OtherOrder { order: other_order, value: Some(s.x), error: None },
            Err(e) => OtherOrder { order: other_order, value: None, error: Some(e.to_string()) },
        }
    });
    let r2 = |o: usize| fits[o - 1].1.as_ref().ok().map(|f| f.r2);
    let mut param = Estimate {
        value: solution.x,
        order_used: order,
        r2: Some(chosen.r2),
        r2_first_order: r2(1),
        r2_second_order: r2(2),
        ..Estimate::default()
    };
    // The uncertainty uses the pure error when replicates give one (and the
    // lack of fit is not significant), else the residual error.
    let noise = noise_of(&chosen);
    let used = with_noise(&chosen, &noise);
    match crate::uncertainty::interval_1d(&used, d.target, d.target_sigma, lo, hi, seed, &mut warnings) {
        Some(iv) => param.set_interval(&iv, &mut warnings),
        None if solution.near_edge => warnings.push(format!(
            "{name} = {:.4} lies near the edge of the design range [{lo}, {hi}]; consider widening the design",
            solution.x
        )),
        None => {}
    }
    if let Some(w) =
        crate::uncertainty::order_warning(stage, &fits, d.target, d.target_sigma, lo, hi, seed)
    {
        warnings.push(w);
    }
    if let Some(p) =
        precision(stage, std::slice::from_ref(d), order, lo, hi).and_then(|p| p.into_iter().next())
    {
        param.precision = Some(p);
    }
    Ok(FitOutput {
        stage: stage.name.clone(),
        parameters: [(name.clone(), param)].into(),
        fits: vec![ResponseFit {
            response: d.label.clone(),
            target: d.target,
            target_uncertainty: d.target_sigma,
            noise,
            order_used: Some(order),
            first_order: fits[0].1.as_ref().ok().cloned(),
            second_order: fits[1].1.as_ref().ok().cloned(),
            surface: None,
            r2_first_order: r2(1),
            r2_second_order: r2(2),
        }],
        solution: Some(Solution::One(solution)),
        other_order: other,
        warnings,
        ..FitOutput::default()
    })
}

fn surface(
    stage: &Stage,
    d: &[Data],
    lo: [f64; 2],
    hi: [f64; 2],
    seed: u64,
) -> Result<FitOutput, NodeError> {
    let mut surfaces: Vec<Surface2> = Vec::new();
    let mut noises = Vec::new();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for di in d {
        let x: Vec<[f64; 2]> = di.x.iter().map(|p| [p[0], p[1]]).collect();
        let raw = demflow_fit::fit_surface2(&x, &di.y)
            .map_err(|e| fit_err(stage, &format!("response surface of {}", di.label), e))?;
        // Pure error in place of the residual error where replicates allow.
        let noise = noise_of_surface(&raw);
        let s = with_noise_surface(&raw, &noise);
        surfaces.push(s);
        noises.push(noise);
        xs.push(x);
        ys.push(di.y.clone());
    }
    let sol = demflow_fit::solve_pair(&surfaces[0], d[0].target, &surfaces[1], d[1].target, lo, hi)
        .map_err(|e| {
            fit_err(
                stage,
                &format!(
                    "solving {} = {} and {} = {} for ({})",
                    d[0].label,
                    d[0].target,
                    d[1].label,
                    d[1].target,
                    stage.calibrates.join(", ")
                ),
                e,
            )
        })?;
    let mut warnings = Vec::new();
    let mut params = BTreeMap::new();
    for (k, name) in stage.calibrates.iter().enumerate() {
        params.insert(
            name.clone(),
            Estimate {
                value: sol.x[k],
                order_used: 2,
                // Per-variable R² is not defined for a pair; report the
                // weaker of the two surfaces' fits.
                r2: Some(surfaces[0].r2.min(surfaces[1].r2)),
                r2_second_order: Some(surfaces[0].r2.min(surfaces[1].r2)),
                r2_first_order: Some(surfaces[0].r2_first_order.min(surfaces[1].r2_first_order)),
                ..Estimate::default()
            },
        );
    }
    let mut extra = None;
    let targets: Vec<(f64, f64)> = d.iter().map(|x| (x.target, x.target_sigma)).collect();
    if let Some(u) = crate::uncertainty::pair(
        stage,
        &surfaces,
        &xs,
        &ys,
        &targets,
        lo,
        hi,
        seed,
        &mut warnings,
    ) {
        let mc = &u.monte_carlo;
        for (k, name) in stage.calibrates.iter().enumerate() {
            if let Some(p) = params.get_mut(name) {
                p.uncertainty = Some(mc.std[k]);
                p.lo95 = Some(mc.lo95[k]);
                p.hi95 = Some(mc.hi95[k]);
                p.mc_mean = Some(mc.mean[k]);
            }
        }
        extra = Some(u);
    }
    if let Some(p) = precision(stage, d, 2, lo[0], hi[0]) {
        for (name, pk) in stage.calibrates.iter().zip(p) {
            if let Some(entry) = params.get_mut(name) {
                entry.precision = Some(pk);
            }
        }
    }
    let fits = d
        .iter()
        .zip(surfaces.into_iter().zip(noises))
        .map(|(di, (s, noise))| ResponseFit {
            response: di.label.clone(),
            target: di.target,
            target_uncertainty: di.target_sigma,
            noise,
            order_used: None,
            first_order: None,
            second_order: None,
            r2_first_order: Some(s.r2_first_order),
            r2_second_order: Some(s.r2),
            surface: Some(s),
        })
        .collect();
    Ok(FitOutput {
        stage: stage.name.clone(),
        parameters: params,
        fits,
        solution: Some(Solution::Pair(sol)),
        uncertainty: extra,
        warnings,
        ..FitOutput::default()
    })
}

// ------------------------------------------------------------- rounds ---

fn goals(stage: &Stage) -> Vec<Goal> {
    let p = stage
        .precision
        .as_ref()
        .expect("a stage with rounds has precision goals");
    // A parameter without a goal never holds the rounds back.
    p.goals
        .iter()
        .map(|g| g.unwrap_or(Goal::Absolute(f64::INFINITY)))
        .collect()
}

/// The sequential-design decision on the data so far: refit, precision,
/// stop, and (with `batch > 0`) the next batch.
fn decide(stage: &Stage, d: &[Data], order: usize, batch: usize) -> Result<RoundPlan, FitError> {
    let (lo, hi) = bounds(&stage.points);
    // Points the budget still allows (a point is one run per distinct rig).
    let per_point = stage.rigs().len().max(1);
    let opts = SequentialOptions {
        batch,
        grid: CANDIDATE_GRID,
        remaining: (stage.max_simulations() / per_point).saturating_sub(d[0].x.len()),
    };
    let g = goals(stage);
    match stage.fit {
        FitModel::Poly { .. } => {
            let x: Vec<f64> = d[0].x.iter().map(|p| p[0]).collect();
            seq::plan_round_1d(
                &x,
                &d[0].y,
                order,
                (d[0].target, d[0].target_sigma),
                lo[0],
                hi[0],
                g[0],
                opts,
            )
        }
        FitModel::Surface => {
            let x: Vec<[f64; 2]> = d[0].x.iter().map(|p| [p[0], p[1]]).collect();
            if d[1].x != d[0].x {
                return Err(FitError::LengthMismatch {
                    what: "sequential design (both responses are simulated at the same points)",
                    x_len: d[0].x.len(),
                    y_len: d[1].x.len(),
                });
            }
            seq::plan_round_pair(
                &x,
                [&d[0].y, &d[1].y],
                [
                    (d[0].target, d[0].target_sigma),
                    (d[1].target, d[1].target_sigma),
                ],
                [lo[0], lo[1]],
                [hi[0], hi[1]],
                [g[0], g[1]],
                opts,
            )
        }
    }
}


fn stop_text(stage: &Stage, stop: &Stop, r: &RoundPlan) -> String {
    // " unit", or nothing for a dimensionless parameter (the table's "-").
    let unit = |k: usize| match demflow_engine_api::parameter_unit(&stage.calibrates[k]) {
        Some("-") | None => String::new(),
        Some(u) => format!(" {u}"),
    };
    match stop {
        Stop::TargetReached => {
            let parts: Vec<String> = (0..stage.calibrates.len())
                .filter(|&k| r.goal[k].is_finite())
                .map(|k| {
                    format!(
                        "σ({}) = {:.4} ≤ {:.4}{}",
                        stage.calibrates[k],
                        r.precision.sigma[k],
                        r.goal[k],
                        unit(k)
                    )
                })
                .collect();
            format!("target reached: {}", parts.join(", "))
        }
        Stop::LabLimited {
            variable,
            lab_sigma,
            goal,
        } => format!(
            "the lab uncertainty alone gives σ({}) = {lab_sigma:.4}{}, above the target {goal:.4}: more simulations cannot reach it (measure the lab target more precisely or relax the target)",
            stage.calibrates[*variable],
            unit(*variable)
        ),
        Stop::Unidentifiable {
            variable,
            floor_sigma,
            goal,
            angle_deg,
            angle_se_deg,
            critical_angle_deg,
            angle_hi_deg,
        } => {
            let rig = |i: usize| stage.responses.get(i).map_or("", |r| r.rig.as_str());
            let (angle, se, hi) = (
                short(*angle_deg),
                short(*angle_se_deg),
                short(*angle_hi_deg),
            );
            let need = match critical_angle_deg {
                Some(c) => format!("; the target needs contours at least {}° apart", short(*c)),
                None => "; even contours at right angles would leave it above the target with these lab uncertainties".into(),
            };
            format!(
                "unidentifiable: the {} and {} target contours cross at {angle}° ± {se}° at the solution, so even with no seed scatter (any number of simulations) σ({}) stays at least {}{}, above the target {}, at the widest angle the runs support ({hi}°){need}. More simulations of these two rigs cannot pin the pair: add a third response, or another rig whose target contour crosses these at a wider angle{}",
                rig(0),
                rig(1),
                stage.calibrates[*variable],
                short(*floor_sigma),
                unit(*variable),
                short(*goal),
                if critical_angle_deg.is_none() {
                    ", and measure the lab targets more precisely"
                } else {
                    ""
                },
            )
        }
        Stop::OutOfReach {
            variable,
            predicted_sigma,
            goal,
            remaining,
        } => format!(
            "out of reach: the rest of the budget ({remaining} points, {} simulations), spent where it lowers the variance most and at the most favourable noise and slope the runs support, is predicted to bring σ({}) only to {}{}, above the target {}: the expected reduction is too small to spend the budget on (raise the budget or relax the target)",
            remaining * stage.rigs().len().max(1),
            stage.calibrates[*variable],
            short(*predicted_sigma),
            unit(*variable),
            short(*goal),
        ),
    }
}

/// Equal design points (relative to the design range, as the planner compares).
fn same_point(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .enumerate()
        .all(|(k, (x, y))| (x - y).abs() <= 1e-9 * (hi[k] - lo[k]))
}

/// A design value as written: grid values are computed (lo + i·step), so
/// 12 significant digits drop the last bits' noise (0.47400000000000003).
fn design_value(v: f64) -> f64 {
    format!("{v:.11e}").parse().unwrap_or(v)
}

fn point_text(stage: &Stage, x: &[f64]) -> String {
    stage
        .calibrates
        .iter()
        .zip(x)
        .map(|(n, v)| format!("{n}={}", design_value(*v)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn why_text(stage: &Stage, a: &seq::Addition, run: usize, r: &RoundPlan) -> String {
    let point = point_text(stage, &a.x);
    let resp = |i: usize| {
        stage
            .responses
            .get(i)
            .map(|r| format!("{} {}", r.rig, r.response))
            .unwrap_or_default()
    };
    let noise = &r.noise[0];
    let what = match a.candidate.as_str() {
        "replicate" => format!(
            "replicate at {point} (run {run} there): seed scatter (σ = {:.3}, from the {}) dominates the uncertainty of the fitted response at the solution",
            noise.sigma,
            match noise.source {
                seq::NoiseSource::PureError => "pure error of the replicates",
                seq::NoiseSource::Residual => "fit residuals",
                seq::NoiseSource::ResidualLackOfFit =>
                    "fit residuals, since the lack of fit is significant",
            }
        ),
        "at_solution" => format!("new point {point}, the grid point nearest the current solution"),
        "grid" => format!("new point {point} on the candidate grid"),
        c => {
            let i: usize = c
                .rsplit('_')
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or(1);
            if c.starts_with("along_contour") {
                format!(
                    "new point {point} along the {} target contour, where it leaves the 95 % region",
                    resp(i - 1)
                )
            } else if c.starts_with("across_contour") {
                format!(
                    "new point {point} across the {} target contour, at the edge of the 95 % region",
                    resp(i - 1)
                )
            } else {
                format!(
                    "new point {point} on the {} axis of the 95 % region, at its edge",
                    if i == 1 { "major" } else { "minor" }
                )
            }
        }
    };
    let pred: Vec<String> = stage
        .calibrates
        .iter()
        .zip(&a.predicted_sigma)
        .map(|(n, s)| format!("σ({n}) → {}", short(*s)))
        .collect();
    format!(
        "{what}; largest expected reduction of the calibrated value's variance among the candidates (predicted {})",
        pred.join(", ")
    )
}

/// What `round/<stage>/<k>` computes: the decision of round k from every
/// run before it. Never fails: a fit that cannot be solved yet stops the
/// rounds with the reason (the fit node then reports the error itself).
pub fn plan_round(
    stage: &Stage,
    resolved: &BTreeMap<String, Value>,
    round: usize,
    slots: usize,
    seed: u64,
) -> RoundDecision {
    let stopped = |reason: String| RoundDecision {
        stage: stage.name.clone(),
        round,
        slots,
        stopped: true,
        stop_reason: Some(reason),
        ..RoundDecision::default()
    };
    let d = match data(stage, resolved) {
        Ok(d) => d,
        Err(e) => return stopped(e.to_string()),
    };
    let (lo, hi) = bounds(&stage.points);
    let r = match decide(stage, &d, order_of(stage), slots) {
        Ok(r) => r,
        Err(e) => {
            // No solution yet (a noisy initial fit can miss the target):
            // firm up the whole design, fewest-run points first.
            let adds = seq::replicate_design(&d[0].x, &lo, &hi, slots);
            let mut points: Vec<Vec<f64>> = d[0].x.clone();
            let additions = adds
                .iter()
                .map(|a| {
                    let n = points.iter().filter(|p| same_point(p, &a.x, &lo, &hi)).count();
                    points.push(a.x.clone());
                    Addition {
                        x: a.x.clone(),
                        seed: replicate_seed(seed, n as u32),
                        replicate: Some(true),
                        candidate: Some(a.candidate.clone()),
                        predicted_sigma: Some(Vec::new()),
                        why: format!("replicate at {} (run {} there): the fit has no solution on the runs so far ({e}); the design is replicated where it has the fewest runs until it does (if the target lies outside the response range, widen the design instead)", point_text(stage, &a.x), n + 1),
                    }
                })
                .collect();
            return RoundDecision {
                stage: stage.name.clone(),
                round,
                slots,
                stopped: false,
                stop_reason: None,
                runs_before: Some(d[0].x.len()),
                error: Some(e.to_string()),
                additions,
                ..RoundDecision::default()
            };
        }
    };
    // Seeds: the n-th run at a point uses replicate seed n (0-based), as
    // the initial design's replicates do.
    let mut points: Vec<Vec<f64>> = d[0].x.clone();
    let mut additions = Vec::new();
    for a in &r.additions {
        let n = points
            .iter()
            .filter(|p| same_point(p, &a.x, &lo, &hi))
            .count();
        let why = why_text(stage, a, n + 1, &r);
        additions.push(Addition {
            x: a.x.clone(),
            seed: replicate_seed(seed, n as u32),
            replicate: Some(a.replicate),
            candidate: Some(a.candidate.clone()),
            predicted_sigma: Some(a.predicted_sigma.clone()),
            why,
        });
        points.push(a.x.clone());
    }
    let sigma = stage
        .calibrates
        .iter()
        .cloned()
        .zip(r.precision.sigma.iter().copied())
        .collect();
    RoundDecision {
        stage: stage.name.clone(),
        round,
        slots,
        stopped: r.stop.is_some(),
        stop_reason: r.stop.as_ref().map(|s| stop_text(stage, s, &r)),
        runs_before: Some(d[0].x.len()),
        sigma_before: Some(sigma),
        goal: Some(r.goal.iter().map(|g| g.is_finite().then_some(*g)).collect()),
        noise: Some(r.noise.clone()),
        precision: Some(r.precision),
        error: None,
        additions,
    }
}

/// Per calibrated parameter: `{target, achieved, lab_sigma, simulations,
/// stop_reason, rounds}` for a stage with precision goals.
fn precision(
    stage: &Stage,
    d: &[Data],
    order: usize,
    _lo: f64,
    _hi: f64,
) -> Option<Vec<PrecisionEntry>> {
    let p = stage.precision.as_ref()?;
    let rigs = stage.rigs();
    let sims: usize = rigs
        .iter()
        .filter_map(|(rig, set)| {
            stage
                .responses
                .iter()
                .position(|r| r.rig == *rig && r.settings == **set)
                .and_then(|i| d.get(i))
                .map(|di| di.x.len())
        })
        .sum();
    let max = stage.max_simulations();
    let decision = decide(stage, d, order, 0);
    Some(
        (0..stage.calibrates.len())
            .map(|k| {
                let goal = p.goals[k];
                let mut v = PrecisionEntry {
                    target: None,
                    simulations: sims,
                    max_simulations: max,
                    initial_simulations: stage.declared_simulations(),
                    ..PrecisionEntry::default()
                };
                if let Some(Goal::Relative(f)) = goal {
                    v.target_relative = Some(f);
                }
                match &decision {
                    Ok(r) => {
                        if r.goal[k].is_finite() {
                            v.target = Some(r.goal[k]);
                        }
                        v.achieved = Some(r.precision.sigma[k]);
                        v.lab_sigma = Some(r.precision.lab_sigma[k]);
                        v.noise = Some(r.noise.clone());
                        v.stop_reason = Some(match &r.stop {
                            Some(s) => stop_text(stage, s, r),
                            None if sims >= max && r.precision.sigma[k] <= r.goal[k] => format!(
                                "budget of {} simulations spent: σ is at the target but its noise estimate has only {} dof, fewer than the {} needed to stop on it",
                                p.budget,
                                r.noise.iter().map(|n| n.dof).min().unwrap_or(0),
                                seq::MIN_STOP_DOF
                            ),
                            None if sims >= max => format!(
                                "budget of {} simulations spent ({max} usable) before the target was reached",
                                p.budget
                            ),
                            None => format!(
                                "the last round's points did not reach the target as predicted ({sims} of {max} simulations used)"
                            ),
                        });
                    }
                    Err(e) => v.stop_reason = Some(format!("no precision: {e}")),
                }
                v
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn design_values_print_without_float_noise() {
        // 0.3 + 29·0.006 on the candidate grid.
        assert_eq!(
            format!("{}", super::design_value(0.47400000000000003)),
            "0.474"
        );
        assert_eq!(format!("{}", super::design_value(82500.0)), "82500");
    }
}
