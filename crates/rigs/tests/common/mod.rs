//! Helpers of the rig tests: run a rig (and its fill) with given settings
//! and parameter overrides in a temporary directory.

use std::collections::BTreeMap;

use demflow_engine_api::{
    Engine, FillRequest, MaterialState, NoProgress, ParticleModel, SimOutput, SimRequest,
};
use demflow_rigs::EmbeddedEngine;

/// The quick campaign's particle model (the iron-ore clump ×2), which the
/// quick presets are sized for.
pub fn particle() -> ParticleModel {
    ParticleModel::iron_ore_clump().with_scale(2.0)
}

/// The framework's iron-ore values with μ_pw,s at its calibrated 0.47.
pub fn params(overrides: &[(&str, f64)]) -> BTreeMap<String, f64> {
    let mut p: BTreeMap<String, f64> = [
        ("E_particle", 1.0e7),
        ("E_wall", 1.0e7),
        ("nu_particle", 0.24),
        ("nu_wall", 0.37),
        ("e_pp", 0.61),
        ("e_pw", 0.56),
        ("mu_pw_s", 0.47),
        ("mu_pw_r", 0.10),
        ("mu_pp_s", 0.5),
        ("mu_pp_r", 0.5),
        ("rho_p", 3609.0),
        ("ed_a", 0.0),
        ("ed_c", 0.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    for (k, v) in overrides {
        p.insert(k.to_string(), *v);
    }
    p
}

/// Computes the rig's fill (if any) into `dir/fill` and returns its path.
pub fn fill(
    rig: &str,
    settings: &serde_json::Value,
    p: &BTreeMap<String, f64>,
    state: MaterialState,
    dir: &std::path::Path,
) -> Option<std::path::PathBuf> {
    fill_threads(rig, settings, p, state, dir, 1)
}

/// [`fill`] on `threads` worker threads.
pub fn fill_threads(
    rig: &str,
    settings: &serde_json::Value,
    p: &BTreeMap<String, f64>,
    state: MaterialState,
    dir: &std::path::Path,
    threads: usize,
) -> Option<std::path::PathBuf> {
    let engine = EmbeddedEngine::new();
    let spec = engine.fill_for(rig, settings, state)?;
    let fd = dir.join(format!("fill-{}-{threads}", spec.name));
    std::fs::create_dir_all(&fd).unwrap();
    let req = FillRequest {
        threads,
        fill: spec,
        params: p.clone(),
        material_state: state,
        particle: particle(),
        seed: 10007,
        checkpoint: None,
    };
    engine
        .run_fill(&req, &fd, &NoProgress)
        .unwrap_or_else(|e| panic!("fill of {rig}: {e}"));
    Some(fd)
}

/// Runs `rig` from `fill_dir` with `p`.
pub fn run_from(
    rig: &str,
    settings: &serde_json::Value,
    p: &BTreeMap<String, f64>,
    state: MaterialState,
    fill_dir: Option<&std::path::Path>,
    dir: &std::path::Path,
    tag: &str,
) -> SimOutput {
    run_from_threads(rig, settings, p, state, fill_dir, dir, tag, 1)
}

/// [`run_from`] on `threads` worker threads.
#[allow(clippy::too_many_arguments)]
pub fn run_from_threads(
    rig: &str,
    settings: &serde_json::Value,
    p: &BTreeMap<String, f64>,
    state: MaterialState,
    fill_dir: Option<&std::path::Path>,
    dir: &std::path::Path,
    tag: &str,
    threads: usize,
) -> SimOutput {
    let engine = EmbeddedEngine::new();
    engine.validate_settings(rig, settings).unwrap();
    let req = SimRequest {
        threads,
        rig: rig.into(),
        settings: settings.clone(),
        params: p.clone(),
        material_state: state,
        particle: particle(),
        seed: 10007,
        design_point: BTreeMap::new(),
        checkpoint: None,
    };
    let out = dir.join(format!("out-{rig}-{tag}"));
    engine
        .run(&req, fill_dir, &out, &NoProgress)
        .unwrap_or_else(|e| panic!("{rig} ({tag}): {e}"))
}

/// Fill (if the rig has one) and run.
pub fn run(
    rig: &str,
    settings: serde_json::Value,
    p: &BTreeMap<String, f64>,
    state: MaterialState,
) -> SimOutput {
    let dir = tempfile::tempdir().unwrap();
    let fd = fill(rig, &settings, p, state, dir.path());
    run_from(rig, &settings, p, state, fd.as_deref(), dir.path(), "run")
}
