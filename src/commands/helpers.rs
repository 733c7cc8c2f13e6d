//! Helpers of the ad-hoc runs (`demflow rig`, `demflow fidelity`): parameter
//! and setting overrides, one run in a temporary directory, its progress.

use std::collections::BTreeMap;
use std::path::Path;

use demflow::campaign::{self};
use demflow_engine_api::{Engine, MaterialState, Progress, ProgressSink, SimRequest};
use indicatif::ProgressBar;
use miette::{IntoDiagnostic, Result, miette};
use serde_json::{Value, json};

use super::loaded::campaign_error;

/// A `--set` parameter the rig's result cannot depend on is an error: the
/// run would print it among its parameters and ignore it (adhesion and
/// cohesion act on moist runs only).
pub(crate) fn check_parameters_used(
    engine: &dyn Engine,
    rig: &str,
    state: MaterialState,
    moist: bool,
    design_point: &BTreeMap<String, f64>,
) -> Result<()> {
    let used = engine.parameters_used(rig, state);
    for k in design_point.keys() {
        if !used.contains(k) {
            return Err(miette!(
                "--set {k}: rig `{rig}` does not use `{k}`{} (it uses {}); a run at a value that changes nothing would mislead",
                if !moist && matches!(k.as_str(), "ed_a" | "ed_c") {
                    " when dry: add --moist"
                } else {
                    ""
                },
                used.join(", ")
            ));
        }
    }
    Ok(())
}

/// Parse one rig setting's value by the type the rig declares for it.
pub(crate) fn setting_value(
    schema: &demflow_engine_api::RigSchema,
    name: &str,
    raw: &str,
    flag: &str,
) -> Result<Value> {
    use demflow_engine_api::SettingKind;
    let def = schema.settings.get(name).ok_or_else(|| {
        miette!(
            "{flag}: rig `{}` has no setting `{name}`; it has: {}",
            schema.rig,
            schema.setting_names()
        )
    })?;
    let v = match &def.kind {
        SettingKind::Number { .. } => json!(
            raw.parse::<f64>()
                .map_err(|_| miette!("{flag} {name}={raw}: `{raw}` is not a number"))?
        ),
        SettingKind::Bool => json!(
            raw.parse::<bool>()
                .map_err(|_| miette!("{flag} {name}={raw}: expected true or false"))?
        ),
        SettingKind::Text { .. } => json!(raw),
        SettingKind::ParameterMap => {
            return Err(miette!(
                "{flag} {name}: a parameter map cannot be set on the command line"
            ));
        }
    };
    schema
        .check_setting(name, &v)
        .map_err(|e| miette!("{flag} {name}={raw}: {e}"))?;
    Ok(v)
}

/// `demflow::default_parameters()` with the `--set PARAM=VALUE` overrides,
/// and the overrides alone (the ad-hoc run's design point).
pub(crate) fn param_overrides(
    set: &[String],
) -> Result<(demflow_engine_api::ParamSet, BTreeMap<String, f64>)> {
    let mut params = demflow::default_parameters();
    let mut design_point = BTreeMap::new();
    for s in set {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| miette!("--set {s}: expected PARAM=VALUE"))?;
        if demflow_rigs::settings::PARTICLE_MODEL_SETTINGS.contains(&k) {
            return Err(miette!(
                "--set {s}: {}",
                demflow_rigs::settings::particle_setting_error(k)
            ));
        }
        let v: f64 = v
            .parse()
            .map_err(|_| miette!("--set {s}: `{v}` is not a number"))?;
        campaign::check_parameter_value(k, v).map_err(|m| miette!("--set {k}: {m}"))?;
        params.insert(k.to_string(), v);
        design_point.insert(k.to_string(), v);
    }
    Ok((params, design_point))
}

/// Runs `request` (its fill first, when the rig has one) in a temporary
/// directory: one ad-hoc simulation, as `demflow rig` and `demflow
/// fidelity` run them.
pub(crate) fn run_once(
    engine: &dyn Engine,
    request: &SimRequest,
    progress: &dyn ProgressSink,
) -> Result<demflow_engine_api::SimOutput> {
    run_once_in(engine, request, progress, None)
}

/// [`run_once`], keeping the fill and run directories under `keep` when
/// given (`keep/fill`, `keep/out`).
pub(crate) fn run_once_in(
    engine: &dyn Engine,
    request: &SimRequest,
    progress: &dyn ProgressSink,
    keep: Option<&Path>,
) -> Result<demflow_engine_api::SimOutput> {
    let temp = tempfile::tempdir().into_diagnostic()?;
    let root = keep.unwrap_or(temp.path());
    let state = request.material_state;
    let fill_dir = match engine.fill_for(&request.rig, &request.settings, state) {
        Some(fill) => {
            let req = demflow_engine_api::FillRequest {
                threads: request.threads,
                fill,
                params: request.params.clone(),
                material_state: state,
                particle: request.particle.clone(),
                seed: request.seed,
                checkpoint: None,
            };
            let fd = root.join("fill");
            std::fs::create_dir_all(&fd).into_diagnostic()?;
            engine
                .run_fill(&req, &fd, progress)
                .map_err(|e| miette!("{e}"))?;
            Some(fd)
        }
        None => None,
    };
    let out_dir = root.join("out");
    std::fs::create_dir_all(&out_dir).into_diagnostic()?;
    engine
        .run(request, fill_dir.as_deref(), &out_dir, progress)
        .map_err(|e| miette!("{e}"))
}

/// The particle model of `demflow rig`: a campaign's, or the iron-ore clump
/// at `--particle-scale`.
pub(crate) fn rig_particle(
    p: &crate::cli::ParticleArgs,
) -> Result<demflow_engine_api::ParticleModel> {
    if let Some(path) = &p.particle_from {
        return Ok(campaign::load(path).map_err(campaign_error)?.particle);
    }
    let s = p.particle_scale;
    let max = demflow_engine_api::ParticleModel::MAX_SCALE;
    if !(s.is_finite() && s > 0.0 && s <= max) {
        return Err(miette!(
            "--particle-scale {s}: expected a coarse-graining factor in (0, {max}] (1 = the iron-ore clump, 2 = every radius doubled)"
        ));
    }
    Ok(demflow_engine_api::ParticleModel::iron_ore_clump().with_scale(s))
}

/// Progress of an ad-hoc rig run: a spinner with the phase and simulated
/// time (hidden when stderr is not a terminal).
pub(crate) struct Spinner(pub(crate) ProgressBar);

impl ProgressSink for Spinner {
    fn report(&self, p: Progress) {
        self.0.set_message(format!(
            "{} t = {:.3} / {:.3} s",
            p.phase, p.simulated, p.target
        ));
        self.0.tick();
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
