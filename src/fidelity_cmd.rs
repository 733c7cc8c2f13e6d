//! `demflow fidelity RIG --vary SETTING=V1,V2,...`: run a ladder of one rig
//! setting at one parameter point, N seeds per rung, and print what each
//! rung costs and how far its response lies from the lab-faithful rung's
//! (statistics in `demflow::fidelity`).

use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::Instant;

use demflow::engines::make_engine;
use demflow::expand::replicate_seed;
use demflow::fidelity::{self, RungRun};
use demflow_engine_api::{MaterialState, SimRequest};
use indicatif::ProgressBar;
use miette::{IntoDiagnostic, Result, miette};
use serde_json::{Value, json};

use crate::cli::{FidelityArgs, Preset};
use crate::commands::{
    Spinner, check_parameters_used, param_overrides, rig_particle, run_once, setting_value,
};

pub fn fidelity(a: &FidelityArgs) -> Result<ExitCode> {
    if !demflow_engine_api::RIGS.contains(&a.rig.as_str()) {
        return Err(miette!(
            "unknown rig `{}`; canonical names: {}",
            a.rig,
            demflow_engine_api::RIGS.join(", ")
        ));
    }
    if a.seeds == 0 {
        return Err(miette!("--seeds 0: a rung needs at least one seed"));
    }
    let engine = make_engine(
        a.engine.engine.as_deref().unwrap_or("embedded"),
        ".".as_ref(),
    )
    .map_err(|e| miette!("{e}"))?;
    engine.check_available().map_err(|e| miette!("{e}"))?;
    let schema = engine.rig_schema(&a.rig).map_err(|e| miette!("{e}"))?;

    let (setting, raw_values) = a
        .vary
        .split_once('=')
        .ok_or_else(|| miette!("--vary {}: expected SETTING=V1,V2,...", a.vary))?;
    let values: Vec<Value> = raw_values
        .split(',')
        .map(|v| setting_value(&schema, setting, v.trim(), "--vary"))
        .collect::<Result<_>>()?;
    if values.len() < 2 {
        return Err(miette!(
            "--vary {}: a ladder needs at least two values",
            a.vary
        ));
    }
    let preset = match a.preset {
        Preset::Quick => "quick",
        Preset::Full => "full",
    };
    let mut base = serde_json::Map::new();
    base.insert("preset".into(), json!(preset));
    for s in &a.settings {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| miette!("--setting {s}: expected SETTING=VALUE"))?;
        if k == setting {
            return Err(miette!(
                "--setting {s}: `{k}` is the setting the ladder varies (--vary)"
            ));
        }
        base.insert(k.into(), setting_value(&schema, k, v, "--setting")?);
    }

    // The lab-faithful rung: the value the full preset runs (a rig's
    // defaults are the dissertation's settings; `full` overrides nothing
    // a lab test would not), unless stated.
    let reference_value = match &a.reference {
        Some(v) => setting_value(&schema, setting, v, "--reference")?,
        None => {
            let full = engine
                .effective_settings(&a.rig, &json!({ "preset": "full" }))
                .map_err(|e| miette!("{e}"))?;
            full.get(setting).cloned().ok_or_else(|| {
                miette!(
                    "rig `{}`'s full preset resolves no value for `{setting}`; \
                     state the lab-faithful value with --reference",
                    a.rig
                )
            })?
        }
    };
    let reference = values
        .iter()
        .position(|v| same_value(v, &reference_value))
        .ok_or_else(|| {
            miette!(
                "--vary {}: the ladder must include the lab-faithful value {reference_value} \
                 (the full preset's `{setting}`), so every rung's bias is measured against it; \
                 add it, or name another reference with --reference",
                a.vary
            )
        })?;

    let mut tolerance = BTreeMap::new();
    for t in &a.tolerance {
        let (k, v) = t
            .split_once('=')
            .ok_or_else(|| miette!("--tolerance {t}: expected RESPONSE=U"))?;
        let u: f64 = v
            .parse()
            .ok()
            .filter(|u: &f64| u.is_finite() && *u >= 0.0)
            .ok_or_else(|| miette!("--tolerance {t}: `{v}` is not a non-negative number"))?;
        tolerance.insert(k.to_string(), u);
    }

    let (params, design_point) = param_overrides(&a.set)?;
    let particle = rig_particle(&a.particle)?;
    let state = if a.moist {
        MaterialState::Moist
    } else {
        MaterialState::Dry
    };
    check_parameters_used(engine.as_ref(), &a.rig, state, a.moist, &design_point)?;
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));

    let rung_settings: Vec<Value> = values
        .iter()
        .map(|v| {
            let mut s = base.clone();
            s.insert(setting.into(), v.clone());
            let s = Value::Object(s);
            engine
                .validate_settings(&a.rig, &s)
                .map(|_| s)
                .map_err(|e| miette!("{e}"))
        })
        .collect::<Result<_>>()?;

    let mut runs = Vec::with_capacity(values.len());
    for settings in &rung_settings {
        let mut rung = Vec::with_capacity(a.seeds as usize);
        for j in 0..a.seeds {
            let request = SimRequest {
                threads,
                rig: a.rig.clone(),
                settings: settings.clone(),
                params: params.clone(),
                material_state: state,
                particle: particle.clone(),
                seed: replicate_seed(a.seed, j),
                design_point: design_point.clone(),
                checkpoint: None,
            };
            let spinner = Spinner(ProgressBar::new_spinner());
            let cpu0 = demflow_core::exec::process_cpu_seconds()
                + demflow_core::exec::children_cpu_seconds();
            let t0 = Instant::now();
            let out = run_once(engine.as_ref(), &request, &spinner)?;
            let wall_seconds = t0.elapsed().as_secs_f64();
            let cpu_seconds = demflow_core::exec::process_cpu_seconds()
                + demflow_core::exec::children_cpu_seconds()
                - cpu0;
            drop(spinner);
            rung.push(RungRun {
                responses: out.responses,
                cpu_seconds,
                wall_seconds,
            });
        }
        runs.push(rung);
    }

    let unit = schema
        .settings
        .get(setting)
        .map_or("-".to_string(), |s| s.unit.clone());
    let ladder = fidelity::summarise(setting, &unit, &values, reference, &runs, &tolerance)
        .map_err(|m| miette!("{m}"))?;
    let doc = json!({
        "rig": a.rig,
        "engine": engine.name(),
        "preset": preset,
        "settings": Value::Object(base),
        "material_state": if a.moist { "moist" } else { "dry" },
        "design_point": design_point,
        "seed": a.seed,
        "threads": threads,
        "particle": demflow::particle::summary(&particle, params.get("rho_p").copied()),
        "ladder": ladder,
    });
    let out_path = a
        .out
        .clone()
        .unwrap_or_else(|| format!("fidelity-{}-{setting}.json", a.rig).into());
    let text = serde_json::to_string_pretty(&doc).into_diagnostic()?;
    std::fs::write(&out_path, format!("{text}\n"))
        .map_err(|e| miette!("cannot write {}: {e}", out_path.display()))?;
    if a.json {
        println!("{text}");
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "rig {} on engine {}, preset {preset}, {} seed(s) per rung, particle model: {}",
        a.rig,
        engine.name(),
        a.seeds,
        demflow::particle::summary(&particle, params.get("rho_p").copied()).line()
    );
    for (i, r) in ladder.rungs.iter().enumerate() {
        let mut line = format!(
            "  {setting} = {:<10} cpu {:>8.1} s  ×{:<5.2}",
            r.value.to_string(),
            r.cpu_seconds,
            r.cost_ratio
        );
        for (name, s) in &r.responses {
            line.push_str(&format!(
                "  {name} {:.3}{} bias {:+.3}",
                s.mean,
                s.scatter.map_or(String::new(), |x| format!(" ± {x:.3}")),
                s.bias
            ));
        }
        if i == ladder.reference {
            line.push_str("  (lab-faithful)");
        } else if r.within {
            line.push_str("  within");
        }
        if ladder.cheapest_within == Some(i) {
            line.push_str("  ← cheapest within");
        }
        println!("{line}");
    }
    println!(
        "within: |bias| ≤ {}; saved {}",
        ladder
            .tolerance_source
            .iter()
            .map(|(k, s)| format!(
                "{k}: {}",
                if s == "lab" {
                    "the stated lab uncertainty"
                } else {
                    "the lab-faithful rung's seed scatter"
                }
            ))
            .collect::<Vec<_>>()
            .join(", "),
        out_path.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Setting values compare as numbers when both are numbers (300 = 300.0).
fn same_value(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}
