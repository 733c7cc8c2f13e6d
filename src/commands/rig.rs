//! `demflow rig`: one ad-hoc simulation of a rig.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use demflow::engines::make_engine_with_rigs;
use demflow_engine_api::{MaterialState, SimRequest};
use indicatif::ProgressBar;
use miette::{IntoDiagnostic, Result, miette};
use serde_json::{Value, json};

use super::helpers::{
    Spinner, check_parameters_used, param_overrides, rig_particle, run_once_in, setting_value,
};
use crate::cli::Preset;

/// `demflow rig`'s options beyond the parameter point.
pub struct RigRunOptions {
    /// `SETTING=VALUE` overrides over the preset.
    pub settings: Vec<String>,
    /// Keep the run's files here.
    pub out: Option<PathBuf>,
    /// Threads (default every core).
    pub threads: Option<usize>,
}

#[allow(clippy::too_many_arguments)]
pub fn rig(
    name: Option<&str>,
    rig_file: Option<&Path>,
    set: &[String],
    preset: Preset,
    moist: bool,
    seed: u64,
    opts: &RigRunOptions,
    as_json: bool,
    particle: &crate::cli::ParticleArgs,
    engine: Option<&str>,
) -> Result<ExitCode> {
    let file = rig_file
        .map(|p| demflow_rigs::RigFile::from_path(p).map_err(|e| miette!("{e}")))
        .transpose()?;
    let name: String = match (name, &file) {
        (Some(n), Some(f)) if n != f.rig => {
            return Err(miette!(
                "rig `{n}` and --rig-file {}, which defines rig `{}`: give one or the other, or the same name",
                f.origin,
                f.rig
            ));
        }
        (_, Some(f)) => f.rig.clone(),
        (Some(n), None) => n.to_string(),
        (None, None) => return Err(miette!("name a rig, or give --rig-file PATH")),
    };
    let name = name.as_str();
    if file.is_none() && !demflow_engine_api::RIGS.contains(&name) {
        return Err(miette!(
            "unknown rig `{name}`; canonical names: {} (or run a rig file: --rig-file PATH)",
            demflow_engine_api::RIGS.join(", ")
        ));
    }
    let files: Vec<demflow_rigs::RigFile> = file.into_iter().collect();
    let engine = make_engine_with_rigs(engine.unwrap_or("embedded"), Path::new("."), &files)
        .map_err(|e| miette!("{e}"))?;
    engine.check_available().map_err(|e| miette!("{e}"))?;
    let (params, design_point) = param_overrides(set)?;
    let schema = engine.rig_schema(name).map_err(|e| miette!("{e}"))?;
    let mut settings = serde_json::Map::new();
    settings.insert(
        "preset".into(),
        json!(match preset {
            Preset::Quick => "quick",
            Preset::Full => "full",
        }),
    );
    for s in &opts.settings {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| miette!("--setting {s}: expected SETTING=VALUE"))?;
        settings.insert(k.into(), setting_value(&schema, k, v, "--setting")?);
    }
    let settings = Value::Object(settings);
    engine
        .validate_settings(name, &settings)
        .map_err(|e| miette!("{e}"))?;
    let state = if moist {
        MaterialState::Moist
    } else {
        MaterialState::Dry
    };
    check_parameters_used(engine.as_ref(), name, state, moist, &design_point)?;
    let keep = opts.out.as_deref().map(new_output_dir).transpose()?;
    // One simulation: it may use every core (results do not depend on it).
    let threads = opts
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let request = SimRequest {
        threads,
        rig: name.into(),
        settings: settings.clone(),
        params,
        material_state: state,
        particle: rig_particle(particle)?,
        seed,
        design_point,
        checkpoint: None,
    };
    let spinner = Spinner(ProgressBar::new_spinner());
    let started = Instant::now();
    let out = run_once_in(engine.as_ref(), &request, &spinner, keep.as_deref())?;
    drop(spinner);
    if as_json {
        let v = json!({ "rig": name, "engine": engine.name(), "particle": demflow::particle::summary(&request.particle, request.params.get("rho_p").copied()), "settings": request.settings, "params": request.params, "responses": out.responses, "details": out.details, "files": keep.as_ref().map(|d| json!({ "dir": d, "out": out.files, "series": out.series })), "wall_seconds": started.elapsed().as_secs_f64() });
        println!("{}", serde_json::to_string_pretty(&v).into_diagnostic()?);
    } else {
        println!(
            "rig {name} on engine {} ({:.1} s), particle model: {}",
            engine.name(),
            started.elapsed().as_secs_f64(),
            demflow::particle::summary(&request.particle, request.params.get("rho_p").copied())
                .line()
        );
        for (k, v) in &out.responses {
            println!(
                "  {k:<22} {v:>12.4} {}",
                schema.response_units.get(k).map_or("", String::as_str)
            );
        }
        if let Some(d) = &keep {
            println!("  files kept in {}", d.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--out DIR`: a directory that does not exist yet, or an empty one (a
/// run never writes over earlier results).
fn new_output_dir(dir: &Path) -> Result<PathBuf> {
    if dir.exists() {
        let empty = std::fs::read_dir(dir)
            .map_err(|e| miette!("--out {}: {e}", dir.display()))?
            .next()
            .is_none();
        if !empty {
            return Err(miette!(
                "--out {}: the directory exists and is not empty; name a new one (a run never writes over earlier results)",
                dir.display()
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| miette!("--out {}: {e}", dir.display()))?;
    Ok(dir.to_path_buf())
}
