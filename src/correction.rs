//! What a multi-fidelity stage's fit nodes add to its fit (issue 14,
//! `docs/fidelity.md`). The correction points are placed one by one:
//! `fit/<stage>/design` solves the cheap design and places the first at
//! its solution; each `fit/<stage>/c<k>` corrects the cheap fit with the
//! first k points, `y_correct ≈ ρ·y_design + δ` per response
//! (`demflow_fit::multifidelity`), solves it and places the next point at
//! the corrected solution; `fit/<stage>` corrects with all of them and is
//! the stage's result. One parameter: the corrected curve is solved
//! directly. The pair: each response's target is moved onto its cheap
//! surface, t' = (t − δ)/ρ, with the correction's variance added to the
//! target's, and the cheap surfaces are solved for the moved targets by the
//! pair machinery unchanged (conservative: it ignores that a cheap surface
//! biased at the solution is partly corrected by points near it).

use std::collections::BTreeMap;

use demflow_core::NodeError;
use demflow_fit::multifidelity::{
    CORRECTION_SPACING, Correction, fit_correction, fit_correction_predicted,
    next_correction_point, solve_corrected,
};
use demflow_fit::sequential::{noise_of, noise_of_surface, with_noise, with_noise_surface};
use demflow_fit::uncertainty::MonteCarloOptions;
use serde_json::Value;

use crate::campaign::{FitModel, Stage, StageFidelity};
use crate::expand::replicate_seed;
use crate::outputs::{
    Addition, CorrectedSolution, CorrectionPoint, CorrectionView, Estimate, FitOutput,
    MultiFidelityEntry, Solution,
};
use crate::fitdata::{Data, order_of, runs_of};
use crate::numbers::short;

/// Correction points needed before their own residuals estimate the
/// expensive rig's seed scatter: with a scale and an offset (2
/// coefficients), 4 points leave 2 degrees of freedom. With fewer, and no
/// stated `scatter`, the design fit's noise stands for it.
pub const RESIDUAL_SCATTER_MIN: usize = 4;

fn fidelity(stage: &Stage) -> Result<&StageFidelity, NodeError> {
    stage.fidelity.as_ref().ok_or_else(|| {
        NodeError::new(format!(
            "internal: stage `{}` has a multi-fidelity fit but no `fidelity`",
            stage.name
        ))
    })
}

/// One response's correction points and responses.
pub struct CorrectionData {
    /// Points (one value per calibrated parameter).
    pub x: Vec<Vec<f64>>,
    /// The expensive runs' responses.
    pub y: Vec<f64>,
}

/// `correction:<rig>/<response>` of the resolved inputs.
pub fn correction_data(
    resolved: &BTreeMap<String, Value>,
    label: &str,
) -> Result<CorrectionData, NodeError> {
    let d = resolved
        .get(&format!("correction:{label}"))
        .and_then(Value::as_array)
        .ok_or_else(|| NodeError::new(format!("internal: no correction data for {label}")))?;
    let (x, y) = runs_of(d);
    Ok(CorrectionData { x, y })
}

/// Adds `additions` (the next correction point and its seed, read by the
/// slots of every rig) to a fit `out` of the correction chain: at the
/// fit's solution (the cheap design's for the first point, the corrected
/// one after the `earlier` points), kept a spacing away from them.
pub fn place(
    stage: &Stage,
    out: &mut FitOutput,
    earlier: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    seed: u64,
) -> Result<(), NodeError> {
    let f = fidelity(stage)?;
    let x0: Vec<f64> = stage
        .calibrates
        .iter()
        .map(|name| {
            out.value_of(name).ok_or_else(|| {
                    NodeError::new(format!(
                        "stage `{}`: no value for {name}, so correction point {} cannot be placed",
                        stage.name,
                        earlier.len() + 1
                    ))
                })
        })
        .collect::<Result<_, _>>()?;
    let x = next_correction_point(&x0, earlier, lo, hi);
    let text = |p: &[f64]| -> String {
        stage
            .calibrates
            .iter()
            .zip(p)
            .map(|(n, v)| format!("{n} = {}", short(*v)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let whose = if earlier.is_empty() {
        format!("the `{}` design's solution", f.design)
    } else {
        format!(
            "the solution corrected by {} `{}` point(s)",
            earlier.len(),
            f.correct
        )
    };
    let moved = if x == x0 {
        String::new()
    } else {
        format!(
            ", moved from {} to keep {} of the design range from the earlier points",
            text(&x0),
            short(CORRECTION_SPACING)
        )
    };
    let why = format!(
        "correction point {} of {} at {}: {whose}{moved}",
        earlier.len() + 1,
        f.points,
        text(&x),
    );
    out.additions = vec![Addition {
        x,
        // Distinct seeds: the points' noise must be independent for the
        // correction's scatter to average out.
        seed: replicate_seed(seed, earlier.len() as u32),
        replicate: None,
        candidate: None,
        predicted_sigma: None,
        why,
    }];
    Ok(())
}

/// Grid steps per variable of [`place_without_solution`]'s search.
const NEAREST_GRID: usize = 40;

/// `fit/<stage>/design` when the cheap design has no solution inside its
/// range (its curve or surfaces do not reach the target there: the cheap
/// fidelity is biased by more than the design's margin): the first
/// correction point goes where the cheap fit comes closest to the
/// target(s), in units of each target's uncertainty, so the correction
/// can still move the solution inside. Fails, with `solve_error`, only if
/// the cheap fit itself cannot be made.
pub fn place_without_solution(
    stage: &Stage,
    d: &[Data],
    solve_error: &NodeError,
    lo: &[f64],
    hi: &[f64],
    seed: u64,
) -> Result<FitOutput, NodeError> {
    let f = fidelity(stage)?;
    let predict: Vec<Box<dyn Fn(&[f64]) -> f64>> = match stage.fit {
        FitModel::Poly { order } => {
            let x: Vec<f64> = d[0].x.iter().map(|p| p[0]).collect();
            let Ok(fit) = demflow_fit::fit_polynomial(&x, &d[0].y, order) else {
                return Err(solve_error.clone());
            };
            vec![Box::new(move |p: &[f64]| fit.predict(p[0]))]
        }
        FitModel::Surface => {
            let mut v: Vec<Box<dyn Fn(&[f64]) -> f64>> = Vec::new();
            for di in d {
                let x: Vec<[f64; 2]> = di.x.iter().map(|p| [p[0], p[1]]).collect();
                let Ok(s) = demflow_fit::fit_surface2(&x, &di.y) else {
                    return Err(solve_error.clone());
                };
                v.push(Box::new(move |p: &[f64]| s.predict([p[0], p[1]])));
            }
            v
        }
    };
    let dims = lo.len();
    let scale: Vec<f64> = d.iter().map(|di| di.target_sigma.max(1e-12)).collect();
    let misfit = |p: &[f64]| -> f64 {
        predict
            .iter()
            .zip(d)
            .zip(&scale)
            .map(|((f, di), s)| ((f(p) - di.target) / s).powi(2))
            .sum()
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    let steps = if dims == 1 {
        NEAREST_GRID * 5
    } else {
        NEAREST_GRID
    };
    let count = (steps + 1).pow(dims as u32);
    for i in 0..count {
        let mut rest = i;
        let p: Vec<f64> = (0..dims)
            .map(|k| {
                let j = rest % (steps + 1);
                rest /= steps + 1;
                lo[k] + (hi[k] - lo[k]) * j as f64 / steps as f64
            })
            .collect();
        let m = misfit(&p);
        if best.as_ref().is_none_or(|(b, _)| m < *b) {
            best = Some((m, p));
        }
    }
    let (_, x) = best.expect("a non-empty grid");
    let text = stage
        .calibrates
        .iter()
        .zip(&x)
        .map(|(n, v)| format!("{n} = {}", short(*v)))
        .collect::<Vec<_>>()
        .join(", ");
    Ok(FitOutput {
        stage: stage.name.clone(),
        part: Some("design".into()),
        error: Some(solve_error.to_string()),
        warnings: vec![format!(
            "the `{}` design has no solution inside its range ({solve_error}); correction point 1 runs where its fit comes closest to the target(s), at {text}",
            f.design
        )],
        additions: vec![Addition {
            x,
            seed: replicate_seed(seed, 0),
            replicate: None,
            candidate: None,
            predicted_sigma: None,
            why: format!(
                "correction point 1 of {} at {text}: where the `{}` design's fit comes closest to the target(s) (it has no solution inside the design range)",
                f.points, f.design
            ),
        }],
        ..FitOutput::default()
    })
}

/// The seed scatter the correction of one response uses, and whence.
fn scatter(
    stage: &Stage,
    f: &StageFidelity,
    points: usize,
    design_noise: f64,
) -> Result<(Option<f64>, &'static str), NodeError> {
    match f.scatter {
        Some(s) => Ok((Some(s), "stated (fidelity.scatter)")),
        None if points >= RESIDUAL_SCATTER_MIN => Ok((None, "the correction runs' residuals")),
        None if design_noise > 0.0 => Ok((Some(design_noise), "the design fit's noise")),
        None => Err(NodeError::new(format!(
            "stage `{}`: the `{}` design fits its runs exactly, so its noise cannot stand for the `{}` runs' seed scatter; state it as `fidelity.scatter` (a standard deviation in the response's unit) or use {RESIDUAL_SCATTER_MIN} correction points",
            stage.name, f.design, f.correct
        ))),
    }
}

/// One response's correction as the fit output reports it.
fn correction_view(
    label: &str,
    c: &Correction,
    scatter_from: &str,
    data: &CorrectionData,
    y_design: &[f64],
) -> CorrectionView {
    CorrectionView {
        response: label.to_string(),
        model: c.model,
        rho: c.rho,
        delta: c.delta,
        se_rho: c.var_rho.max(0.0).sqrt(),
        se_delta: c.var_delta.max(0.0).sqrt(),
        cov_rho_delta: c.cov_rho_delta,
        scatter: c.scatter,
        scatter_from: scatter_from.to_string(),
        points: data
            .x
            .iter()
            .zip(&data.y)
            .zip(y_design)
            .map(|((x, y), yd)| CorrectionPoint {
                x: x.clone(),
                y: *y,
                y_design: *yd,
            })
            .collect(),
        target: None,
        design_target: None,
        design_target_uncertainty: None,
    }
}

/// `fit/<stage>` (and each `fit/<stage>/c<k>`): the cheap design's fit
/// `cheap_out` with its parameters replaced by the corrected solve, and
/// the corrections beside them. `corr` is per response, as `d`.
#[allow(clippy::too_many_arguments)]
pub fn corrected(
    stage: &Stage,
    d: &[Data],
    cheap_out: FitOutput,
    corr: &[CorrectionData],
    lo: &[f64],
    hi: &[f64],
    seed: u64,
    solve_pair: &dyn Fn(&[Data]) -> Result<FitOutput, NodeError>,
) -> Result<FitOutput, NodeError> {
    let f = fidelity(stage)?;
    let (mut out, corrections) = match stage.fit {
        FitModel::Poly { .. } => {
            corrected_curve(stage, f, &d[0], &cheap_out, &corr[0], lo[0], hi[0], seed)?
        }
        FitModel::Surface => corrected_pair(stage, f, d, corr, solve_pair)?,
    };
    let mut warnings: Vec<String> = cheap_out
        .warnings
        .iter()
        .map(|w| format!("`{}` design: {w}", f.design))
        .collect();
    warnings.append(&mut out.warnings);
    // Farther than a point spacing from every correction point, in some
    // variable: the correction is extrapolated to the solution.
    let points = &corr[0].x;
    let value: Vec<f64> = stage
        .calibrates
        .iter()
        .map(|n| out.value_of(n).unwrap_or(f64::NAN))
        .collect();
    let far = points.iter().all(|p| {
        (0..value.len())
            .any(|k| (p[k] - value[k]).abs() > CORRECTION_SPACING * (hi[k] - lo[k]) * 1.000_001)
    });
    if far && !points.is_empty() {
        warnings.push(format!(
            "the corrected solution ({}) lies farther than a point spacing from every `{}` correction point: the correction is extrapolated there; more correction points (each placed at the latest solution) would reach it",
            stage
                .calibrates
                .iter()
                .zip(&value)
                .map(|(n, v)| format!("{n} = {}", short(*v)))
                .collect::<Vec<_>>()
                .join(", "),
            f.correct
        ));
    }
    for name in &stage.calibrates {
        let design = cheap_out.parameters.get(name);
        if let Some(e) = out.parameters.get_mut(name) {
            e.multifidelity = Some(MultiFidelityEntry {
                design: f.design.clone(),
                correct: f.correct.clone(),
                design_value: design.map(|e| e.value),
                design_uncertainty: design.and_then(|e| e.uncertainty),
                design_simulations: d[0].x.len(),
                correct_points: points.len(),
                corrections: corrections.clone(),
            });
        }
    }
    out.design_solution = cheap_out.solution;
    out.corrections = corrections;
    out.warnings = warnings;
    out.part = Some("corrected".into());
    Ok(out)
}

/// One parameter: the cheap curve corrected and solved directly
/// (`solve_corrected`); returns the output and the one correction.
#[allow(clippy::too_many_arguments)]
fn corrected_curve(
    stage: &Stage,
    f: &StageFidelity,
    d: &Data,
    cheap_out: &FitOutput,
    corr: &CorrectionData,
    lo: f64,
    hi: f64,
    seed: u64,
) -> Result<(FitOutput, Vec<CorrectionView>), NodeError> {
    let name = &stage.calibrates[0];
    let err = |what: String, e: demflow_fit::FitError| {
        NodeError::new(format!("stage `{}`: {what}: {e}", stage.name))
    };
    let x: Vec<f64> = d.x.iter().map(|p| p[0]).collect();
    let order = order_of(stage);
    let cheap = demflow_fit::fit_polynomial(&x, &d.y, order)
        .map_err(|e| err(format!("order-{order} fit of the `{}` design", f.design), e))?;
    // The same noise as the design's own solve (pure error when replicated).
    let noise = noise_of(&cheap);
    let cheap = with_noise(&cheap, &noise);
    let (scatter, scatter_from) = scatter(stage, f, corr.y.len(), noise.sigma)?;
    let x_hi: Vec<f64> = corr.x.iter().map(|p| p[0]).collect();
    let c = fit_correction(&cheap, &x_hi, &corr.y, scatter).map_err(|e| {
        err(
            format!(
                "correction of the `{}` curve by the `{}` runs",
                f.design, f.correct
            ),
            e,
        )
    })?;
    let iv = solve_corrected(
        &cheap,
        &c,
        d.target,
        d.target_sigma,
        lo,
        hi,
        MonteCarloOptions {
            draws: crate::uncertainty::DRAWS_1D,
            seed,
        },
    )
    .map_err(|e| {
        err(
            format!(
                "solving the corrected curve ({} at `{}`) = {} for {name} in the design range [{}, {}]",
                d.label,
                f.correct,
                short(d.target),
                short(lo),
                short(hi)
            ),
            e,
        )
    })?;
    let mut warnings = Vec::new();
    let design = cheap_out.parameters.get(name);
    let mut param = Estimate {
        value: iv.value,
        order_used: order,
        r2: design.and_then(|e| e.r2),
        r2_first_order: design.and_then(|e| e.r2_first_order),
        r2_second_order: design.and_then(|e| e.r2_second_order),
        ..Estimate::default()
    };
    param.set_interval(&iv, &mut warnings);
    let mut out = cheap_out.clone();
    out.parameters.insert(name.clone(), param);
    out.solution = Some(Solution::Corrected(CorrectedSolution {
        x: iv.value,
        target: d.target,
    }));
    out.warnings = warnings;
    let y_design: Vec<f64> = x_hi.iter().map(|&x| cheap.predict(x)).collect();
    Ok((
        out,
        vec![correction_view(&d.label, &c, scatter_from, corr, &y_design)],
    ))
}

/// The pair: each response's target moved onto its cheap surface by its
/// correction, then `solve_pair`, the ordinary pair solve of the cheap
/// surfaces (the fit node's).
fn corrected_pair(
    stage: &Stage,
    f: &StageFidelity,
    d: &[Data],
    corr: &[CorrectionData],
    solve_pair: &dyn Fn(&[Data]) -> Result<FitOutput, NodeError>,
) -> Result<(FitOutput, Vec<CorrectionView>), NodeError> {
    let mut moved = Vec::new();
    let mut views = Vec::new();
    for (di, ci) in d.iter().zip(corr) {
        let x: Vec<[f64; 2]> = di.x.iter().map(|p| [p[0], p[1]]).collect();
        let raw = demflow_fit::fit_surface2(&x, &di.y).map_err(|e| {
            NodeError::new(format!(
                "stage `{}`: response surface of {} (`{}` design): {e}",
                stage.name, di.label, f.design
            ))
        })?;
        let noise = noise_of_surface(&raw);
        let s = with_noise_surface(&raw, &noise);
        let pts: Vec<[f64; 2]> = ci.x.iter().map(|p| [p[0], p[1]]).collect();
        let u: Vec<f64> = pts.iter().map(|&p| s.predict(p)).collect();
        let se: Vec<f64> = pts.iter().map(|&p| s.prediction_se(p)).collect();
        let (scatter, scatter_from) = scatter(stage, f, ci.y.len(), noise.sigma)?;
        let c = fit_correction_predicted(&u, &se, &ci.y, scatter).map_err(|e| {
            NodeError::new(format!(
                "stage `{}`: correction of the `{}` surface of {} by the `{}` runs: {e}",
                stage.name, f.design, di.label, f.correct
            ))
        })?;
        let (t, ts) = c.cheap_target(di.target, di.target_sigma);
        let mut v = correction_view(&di.label, &c, scatter_from, ci, &u);
        v.target = Some(di.target);
        v.design_target = Some(t);
        v.design_target_uncertainty = Some(ts);
        views.push(v);
        moved.push(Data {
            label: di.label.clone(),
            x: di.x.clone(),
            y: di.y.clone(),
            target: t,
            target_sigma: ts,
        });
    }
    let out = solve_pair(&moved).map_err(|e| {
        NodeError::new(format!(
            "{e} (the targets moved onto the `{}` surfaces by the `{}` corrections)",
            f.design, f.correct
        ))
    })?;
    Ok((out, views))
}
