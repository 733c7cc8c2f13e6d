//! `demflow params`: the calibrated parameter set with its sources and uncertainties.

use std::path::Path;
use std::process::ExitCode;

use demflow::campaign::Source;
use demflow::eval::describe_source;
use demflow_core::Cache;
use miette::{IntoDiagnostic, Result};
use std::collections::BTreeMap;

use demflow::outputs::{FitOutput, ParamEntry, ParameterSet};
use demflow_fit::multifidelity::CorrectionModel;
use serde::Deserialize;
use serde_json::{Value, json};

use super::format::fmt_num;
use super::loaded::{do_plan, load};
use crate::warnings::warn_corrupt;

pub fn params(
    path: &Path,
    as_json: bool,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let cache = Cache::at(cache_dir);
    // Plan the params node: lab nodes are cheap and evaluated even on an
    // empty cache, fits are available once their simulations are cached.
    let mut targets = vec!["params".to_string()];
    targets.extend(l.campaign.lab.keys().map(|k| format!("lab/{k}")));
    let plan = do_plan(&l, &cache, &targets)?;
    warn_corrupt(&plan);
    let output_of = |id: &str| {
        plan.get(id)
            .and_then(|n| n.output.as_ref())
            .map(|o| &o.value)
    };

    let mut lab = serde_json::Map::new();
    for name in l.campaign.lab.keys() {
        if let Some(v) = output_of(&format!("lab/{name}")) {
            lab.insert(name.clone(), v.clone());
        }
    }
    // A computed set that does not read back is a format this build does
    // not know (its key would differ): said, not papered over.
    let final_params = output_of("params")
        .map(ParameterSet::from_value)
        .transpose()
        .map_err(|e| miette::miette!("the cached `params` node: {e}"))?;
    let mut params: BTreeMap<String, ParamEntry> = BTreeMap::new();
    for (name, p) in &l.campaign.parameters {
        let mut entry = match final_params.as_ref().and_then(|f| f.parameters.get(name)) {
            Some(e) => e.clone(),
            None => {
                // The lab quantity, or the stage's estimate, where computed.
                let lab = match &p.source {
                    Source::Lab { test, quantity } => output_of(&format!("lab/{test}"))
                        .and_then(|o| demflow_lab::LabResult::deserialize(o).ok())
                        .and_then(|r| r.quantities.get(quantity).cloned()),
                    _ => None,
                };
                let estimate = match &p.source {
                    Source::Stage { stage, .. } => output_of(&format!("fit/{stage}"))
                        .and_then(|o| FitOutput::from_value(o).ok())
                        .and_then(|f| f.parameters.get(name).cloned()),
                    _ => None,
                };
                let mut e = ParamEntry {
                    value: match &p.source {
                        Source::Literature(v) | Source::Provisional(v) => Some(*v),
                        Source::Lab { .. } => lab.as_ref().map(|q| q.value),
                        Source::Stage { .. } => estimate.as_ref().map(|e| e.value),
                    },
                    unit: demflow_engine_api::parameter_unit(name).unwrap_or("").into(),
                    source: describe_source(&p.source),
                    uncertainty: lab.as_ref().map(|q| q.uncertainty),
                    ..ParamEntry::default()
                };
                if let Source::Stage { provisional, .. } = &p.source {
                    match &estimate {
                        Some(fp) => e.set_stage_fields(fp),
                        None => {
                            e.calibrated = Some(false);
                            e.provisional = *provisional;
                        }
                    }
                }
                e
            }
        };
        if entry.calibrated.is_none() {
            entry.calibrated =
                Some(matches!(p.source, Source::Stage { .. }) && entry.value.is_some());
        }
        params.insert(name.clone(), entry);
    }
    // The particle model the set is valid for (box 4), its mass at the
    // set's ρ_p (calibrated, or the value the table shows).
    let rho_p = params.get("rho_p").and_then(|e| e.value);
    let particle = demflow::particle::summary(&l.campaign.particle, rho_p);
    // Simulation warnings, grouped per stage (calibration stages, then
    // verification, sensitivity and validation).
    let sim_outputs: Vec<(&str, &str, &Value)> = plan
        .nodes
        .iter()
        .filter(|n| n.kind == "sim")
        .filter_map(|n| Some((n.stage.as_deref()?, n.id.as_str(), output_of(&n.id)?)))
        .collect();
    let sim_warnings = demflow::sim_warnings::summarise(sim_outputs);
    let fixed_point = l
        .expanded
        .fixed_point
        .as_ref()
        .map(|fp| demflow::fixed_point::plan_view(fp, &plan));
    if as_json {
        let mut out = json!({ "campaign": l.campaign.name, "particle": particle, "parameters": params, "lab": lab, "simulation_warnings": sim_warnings });
        if let Some(fp) = &fixed_point {
            out["fixed_point"] = fp.clone();
        }
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "particle model: {}\nthe values below hold for this particle model only\n",
        particle.line()
    );
    println!(
        "{:<12} {:>26} {:<6} {:<36} R² (1st / 2nd order)",
        "parameter", "value", "unit", "source"
    );
    for (name, e) in &params {
        let value = match e.value {
            Some(v) => {
                let mut s = fmt_num(v);
                if let Some(u) = e.uncertainty {
                    s.push_str(&format!(" ± {}", fmt_num(u)));
                }
                s
            }
            None => match e.provisional {
                Some(p) => format!("(provisional {})", fmt_num(p)),
                None => "(not calibrated yet)".into(),
            },
        };
        let r2 = match (e.r2_first_order, e.r2_second_order) {
            (Some(a), Some(b)) => format!("{a:.4} / {b:.4}"),
            (Some(a), None) => format!("{a:.4} / -"),
            (None, Some(b)) => format!("- / {b:.4}"),
            _ => String::new(),
        };
        println!(
            "{:<12} {:>26} {:<6} {:<36} {r2}",
            name, value, e.unit, e.source
        );
    }
    let num = |v: Option<f64>| v.map_or_else(|| "-".into(), fmt_num);
    for (name, e) in &params {
        let Some(p) = &e.precision else {
            continue;
        };
        // The stop rule's σ is the delta method's. Where it exceeds the
        // quoted (Monte Carlo) σ tenfold, far beyond the 30 % at which the
        // fit already warns that the two disagree, the linearisation is
        // meaningless at the solution (a response that barely changes
        // there, parallel contours): say so rather than print a number
        // that contradicts the table above.
        let achieved = match (p.achieved, e.uncertainty) {
            (Some(a), Some(u)) if a > 10.0 * u => format!(
                "{} by the delta method the stop rule uses (the responses barely change along the solution there; the Monte Carlo σ above is {})",
                fmt_num(a),
                fmt_num(u)
            ),
            (a, _) => num(a),
        };
        println!(
            "precision {name}: target {}, achieved {} (lab part alone {}), {} simulations used ({} max); {}",
            num(p.target),
            achieved,
            num(p.lab_sigma),
            p.simulations,
            p.max_simulations,
            p.stop_reason.as_deref().unwrap_or("")
        );
    }
    for (name, e) in &params {
        let Some(m) = &e.multifidelity else {
            continue;
        };
        let (design, correct) = (&m.design, &m.correct);
        let corrections: Vec<String> = m
            .corrections
            .iter()
            .map(|c| {
                let form = match c.model {
                    CorrectionModel::ScaleOffset => format!(
                        "{} · y_{design} + {}",
                        fmt_num(c.rho),
                        fmt_num(c.delta)
                    ),
                    _ => format!("y_{design} + {} ± {}", fmt_num(c.delta), fmt_num(c.se_delta)),
                };
                format!(
                    "{}: y_{correct} = {form} (seed scatter {} from {})",
                    c.response,
                    fmt_num(c.scatter),
                    c.scatter_from
                )
            })
            .collect();
        println!(
            "multi-fidelity {name}: {} design runs at `{design}` give {} ± {}; {} correction points at `{correct}` fit {}; the value above is the corrected one",
            m.design_simulations,
            num(m.design_value),
            num(m.design_uncertainty),
            m.correct_points,
            corrections.join("; "),
        );
    }
    let warnings: Vec<String> = l
        .campaign
        .stages
        .iter()
        .filter_map(|s| demflow::fixed_point::final_fit(output_of, &s.name).map(|o| (s, o)))
        .flat_map(|(s, o)| o.warnings.into_iter().map(move |w| format!("{}: {w}", s.name)))
        .collect();
    if let Some(fp) = &fixed_point {
        print_fixed_point_rounds(fp);
    }
    for w in warnings {
        println!("warning: {w}");
    }
    for g in &sim_warnings {
        println!("simulation warning: {}", g.line());
    }
    Ok(ExitCode::SUCCESS)
}

/// Each fixed-point round's values in `params`, and how the iteration ended.
fn print_fixed_point_rounds(fp: &Value) {
    let Ok(result) = demflow::outputs::FixedPointResult::from_value(&fp["result"]) else {
        println!(
            "\nfixed point: not computed yet ({} rounds at most); the values above are the first calibration's",
            fp["max_rounds"]
        );
        return;
    };
    println!("\nfixed point ({}σ): {}", result.tolerance, result.stop_reason);
    for r in &result.rounds {
        let values: Vec<String> = r
            .values
            .iter()
            .map(|(p, v)| format!("{p} {} ± {}", fmt_num(v.value), fmt_num(v.uncertainty)))
            .collect();
        match &r.failed {
            Some(why) => println!("  round {}: abandoned, no solution: {why}", r.round),
            None => println!("  round {}: {}", r.round, values.join(", ")),
        }
    }
}
