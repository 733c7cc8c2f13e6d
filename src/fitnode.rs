//! What a `fit/<stage>` node computes: both fit orders side by side, the
//! solve for the lab target(s), and (issue 8) the uncertainty of the result.

use std::collections::BTreeMap;

use demflow_core::NodeError;
use demflow_fit::{FitError, PolyFit, Surface2};
use serde_json::{Value, json};

use crate::campaign::{FitModel, Stage};
use crate::expand::bounds;

fn fit_err(stage: &Stage, what: &str, e: FitError) -> NodeError {
    NodeError::new(format!("stage `{}`: {what}: {e}", stage.name))
}

/// Data of one response: design points and responses, and the target.
struct Data {
    label: String,
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    target: f64,
    target_sigma: f64,
}

fn data(stage: &Stage, resolved: &BTreeMap<String, Value>) -> Result<Vec<Data>, NodeError> {
    let mut out = Vec::new();
    for r in &stage.responses {
        let label = format!("{}/{}", r.rig, r.response);
        let d = resolved
            .get(&format!("data:{label}"))
            .and_then(Value::as_array)
            .ok_or_else(|| NodeError::new(format!("internal: no data for {label}")))?;
        let mut x = Vec::new();
        let mut y = Vec::new();
        for p in d {
            x.push(
                p["x"]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .unwrap_or_default(),
            );
            y.push(p["y"].as_f64().unwrap_or(f64::NAN));
        }
        let t = &resolved[&format!("target:{label}")];
        out.push(Data {
            label,
            x,
            y,
            target: t["value"].as_f64().unwrap_or(f64::NAN),
            target_sigma: t["uncertainty"].as_f64().unwrap_or(0.0),
        });
    }
    Ok(out)
}

/// Evaluate a fit node. `seed` seeds the uncertainty Monte Carlo.
pub fn evaluate(
    stage: &Stage,
    resolved: &BTreeMap<String, Value>,
    seed: u64,
) -> Result<Value, NodeError> {
    let data = data(stage, resolved)?;
    let (lo, hi) = bounds(&stage.points);
    match stage.fit {
        FitModel::Poly { order } => poly(stage, &data[0], order, lo[0], hi[0], seed),
        FitModel::Surface => surface(stage, &data, [lo[0], lo[1]], [hi[0], hi[1]], seed),
    }
}

fn poly(
    stage: &Stage,
    d: &Data,
    order: usize,
    lo: f64,
    hi: f64,
    seed: u64,
) -> Result<Value, NodeError> {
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
    let mut other = Value::Null;
    let other_order = 3 - order;
    if let Ok(f) = &fits[other_order - 1].1 {
        other = match demflow_fit::solve_inverse(f, d.target, lo, hi) {
            Ok(s) => json!({ "order": other_order, "value": s.x }),
            Err(e) => json!({ "order": other_order, "error": e.to_string() }),
        };
    }
    let r2 = |o: usize| fits[o - 1].1.as_ref().ok().map(|f| f.r2);
    let mut param = json!({
        "value": solution.x,
        "order_used": order,
        "r2": chosen.r2,
        "r2_first_order": r2(1),
        "r2_second_order": r2(2),
    });
    match crate::uncertainty::interval_1d(&chosen, d.target, d.target_sigma, lo, hi, seed, &mut warnings) {
        Some(u) => {
            for (k, v) in u {
                param[k] = v;
            }
        }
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
    Ok(json!({
        "stage": stage.name,
        "parameters": { name: param },
        "fits": [{
            "response": d.label,
            "target": d.target,
            "target_uncertainty": d.target_sigma,
            "order_used": order,
            "first_order": fits[0].1.as_ref().ok(),
            "second_order": fits[1].1.as_ref().ok(),
            "r2_first_order": r2(1),
            "r2_second_order": r2(2),
        }],
        "solution": solution,
        "other_order": other,
        "warnings": warnings,
    }))
}

fn surface(
    stage: &Stage,
    d: &[Data],
    lo: [f64; 2],
    hi: [f64; 2],
    seed: u64,
) -> Result<Value, NodeError> {
    let mut surfaces: Vec<Surface2> = Vec::new();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for di in d {
        let x: Vec<[f64; 2]> = di.x.iter().map(|p| [p[0], p[1]]).collect();
        let s = demflow_fit::fit_surface2(&x, &di.y)
            .map_err(|e| fit_err(stage, &format!("response surface of {}", di.label), e))?;
        surfaces.push(s);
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
    let mut params = serde_json::Map::new();
    for (k, name) in stage.calibrates.iter().enumerate() {
        params.insert(
            name.clone(),
            json!({
                "value": sol.x[k],
                "order_used": 2,
                // Per-variable R² is not defined for a pair; report the
                // weaker of the two surfaces' fits.
                "r2": surfaces[0].r2.min(surfaces[1].r2),
                "r2_second_order": surfaces[0].r2.min(surfaces[1].r2),
                "r2_first_order": surfaces[0].r2_first_order.min(surfaces[1].r2_first_order),
            }),
        );
    }
    let mut extra = Value::Null;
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
        for (k, name) in stage.calibrates.iter().enumerate() {
            if let Some(p) = params.get_mut(name) {
                for (key, v) in &u.per_param[k] {
                    p[key] = v.clone();
                }
            }
        }
        extra = u.report;
    }
    let fits: Vec<Value> = d
        .iter()
        .zip(&surfaces)
        .map(|(di, s)| {
            json!({
                "response": di.label,
                "target": di.target,
                "target_uncertainty": di.target_sigma,
                "surface": s,
                "r2_first_order": s.r2_first_order,
                "r2_second_order": s.r2,
            })
        })
        .collect();
    Ok(json!({
        "stage": stage.name,
        "parameters": params,
        "fits": fits,
        "solution": sol,
        "uncertainty": extra,
        "warnings": warnings,
    }))
}
