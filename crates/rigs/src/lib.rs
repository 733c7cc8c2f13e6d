//! The calibration and validation rigs on the embedded DEM engine.
//!
//! **Architecture invariant:** rigs join the engine (`demflow-dem`) and the
//! measurements (`demflow-measure`) behind the engine API
//! (`demflow-engine-api`); they know nothing about campaigns, graphs or caches.
//!
//! Each rig is the numerical twin of a physical test of
//! `docs/rigs.md`, following the procedure of the dissertation's
//! LIGGGHTS input files (appendix B) so that a LIGGGHTS backend can run the
//! same rig. Its geometry, procedure settings, their defaults, units and
//! presets live in a rig file `rigs/<rig>.yaml` (see [`settings`]), embedded
//! at compile time and hashed into [`EmbeddedEngine::version`].
//!
//! | rig | module | fill (shared, cached state) | responses |
//! | --- | --- | --- | --- |
//! | `bulk_density` | `rigs/bulk_density.yaml` ([`procedure`]) | – | `bulk_density` |
//! | `wall_shear` | [`wall_shear`] | `ring_fill` | `wall_friction_angle` |
//! | `full_pipe` | [`pipe`] | `pipe_fill` | `repose_angle` |
//! | `split_pipe` | [`pipe`] | `pipe_fill` | `repose_angle` |
//! | `double_cell` | [`double_cell`] | `double_cell_fill` | `drained_angle`, `poured_angle` |
//! | `inclined_plane` | [`inclined_plane`] | – | `sliding_angle` |
//! | `silo` | [`silo`] | `silo_fill` | `mass_flow_rate` |
//! | `chute` | [`silo`] | `silo_fill` | `remaining_mass`, `mass_flow_rate` |
//!
//! **Fills and their parameters.** A fill is keyed by exactly the
//! parameters its [`FillSpec`] lists. The fill settings name the parameter
//! values the fill uses instead of the run's (`fill_params`, default: the
//! framework's provisional μ_pp,s = μ_pp,r = 0.5 and dry material), as the
//! dissertation did when it saved one pipe fill and started every full-pipe
//! and split-pipe run from it; those parameters are then *not* in the
//! fill's `parameters_used`, so the nine CCD points share one fill, while a
//! change to any other parameter (density, restitution, wall friction,
//! elasticity) refills. After restoring a fill, the run replaces the pair
//! table by its own parameters. Set `fill_params: {}` to fill with each
//! run's own values instead (then every design point refills).
//!
//! **Timestep and stop criteria.** Δt = `dt_factor` × the Rayleigh time of
//! the smallest (scaled) sphere unless `dt` fixes it; settling phases stop
//! when the mean kinetic energy per clump falls below a threshold, or at a
//! maximum simulated time, which the details report as a warning.
//!
//! **Time series.** Every run records one CSV through
//! [`common::TimeSeries`], sampled by [`common::Runner::phase`] in every
//! phase: time, phase, clump count and mass, kinetic energy, the rig's
//! tracked quantities (mass in the cup or in each chamber, mass in the silo
//! and on the chute, …) and the force on every wall by name. Bulk density
//! and double cell write it as `time_series.csv` (series `time_series`), the
//! silo and chute as `discharge.csv` (series `discharge`); the double-cell
//! and silo fills add `fill_series.csv` to the fill state.

// `!(x >= 0.0)` is meant: it rejects NaN, which `x < 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bench;
pub mod common;
pub mod cost;
mod ctx;
pub mod double_cell;
pub mod inclined_plane;
pub mod pipe;
pub mod procedure;
pub mod progress;
pub mod resume;
pub mod settings;
pub mod silo;
pub mod wall_shear;

use std::path::Path;

use demflow_engine_api::{
    Engine, EngineError, FillRequest, FillSpec, MaterialState, ParticleModel, ProgressSink,
    SimOutput, SimRequest, SimStats,
};

pub use common::Params;
pub use ctx::{CheckpointCtx, RunCtx, failed};
pub use settings::{RigFile, Settings};

/// The request as JSON without its checkpoint field (what the result
/// depends on).
fn request_json(r: &impl serde::Serialize) -> serde_json::Value {
    let mut v = serde_json::to_value(r).expect("a request serialises");
    if let Some(m) = v.as_object_mut() {
        m.remove("checkpoint");
        // Threads change nothing a run computes: a checkpoint written on 2
        // threads resumes on 1.
        m.remove("threads");
    }
    v
}

/// The `embedded` engine: runs rigs on demflow's own DEM engine: the
/// built-in rigs and any rig files registered with [`EmbeddedEngine::with_rig_file`].
#[derive(Debug, Default, Clone, PartialEq)]
pub struct EmbeddedEngine {
    files: std::collections::BTreeMap<String, std::sync::Arc<RigFile>>,
}

impl EmbeddedEngine {
    /// A new embedded engine.
    pub fn new() -> Self {
        EmbeddedEngine::default()
    }

    /// The engine with a rig file outside the build (its rig name must not
    /// be a built-in one, which [`RigFile::from_path`] checks).
    pub fn with_rig_file(mut self, file: RigFile) -> Self {
        self.files
            .insert(file.rig.clone(), std::sync::Arc::new(file));
        self
    }

    /// The registered rig file of `rig` (not the built-in rigs' files).
    pub fn rig_file(&self, rig: &str) -> Option<std::sync::Arc<RigFile>> {
        self.files.get(rig).cloned()
    }

    /// The rig file of `rig` when its procedure is data (a registered rig
    /// file, or a built-in rig whose file has a `procedure:`), for the
    /// engines that interpret or translate it.
    pub fn procedure_file(&self, rig: &str) -> Option<std::sync::Arc<RigFile>> {
        self.file(rig).ok().filter(|f| f.procedure.is_some())
    }

    /// The rig file of `rig`: a registered one, else the embedded file.
    fn file(&self, rig: &str) -> Result<std::sync::Arc<RigFile>, EngineError> {
        if let Some(f) = self.files.get(rig) {
            return Ok(f.clone());
        }
        check_rig(rig, &self.files)?;
        Ok(std::sync::Arc::new(RigFile::load(rig)?))
    }

    fn resolve(&self, rig: &str, settings: &serde_json::Value) -> Result<Settings, EngineError> {
        Settings::resolve_with(&*self.file(rig)?, settings)
    }
}

/// Fill name and the settings that determine it, for rigs that start from a fill.
fn fill_of(rig: &str) -> Option<(&'static str, &'static [&'static str])> {
    match rig {
        "full_pipe" | "split_pipe" => Some(("pipe_fill", pipe::FILL_SETTINGS)),
        "wall_shear" => Some(("ring_fill", wall_shear::FILL_SETTINGS)),
        "double_cell" => Some(("double_cell_fill", double_cell::FILL_SETTINGS)),
        "silo" | "chute" => Some(("silo_fill", silo::FILL_SETTINGS)),
        _ => None,
    }
}

/// The rig whose settings a fill's settings are a subset of (they resolve
/// as that rig's).
fn fill_rig(fill: &str) -> Option<&'static str> {
    Some(match fill {
        "pipe_fill" => "split_pipe",
        "ring_fill" => "wall_shear",
        "double_cell_fill" => "double_cell",
        "silo_fill" => "silo",
        _ => return None,
    })
}

fn check_rig(
    rig: &str,
    files: &std::collections::BTreeMap<String, std::sync::Arc<RigFile>>,
) -> Result<(), EngineError> {
    if demflow_engine_api::RIGS.contains(&rig) || files.contains_key(rig) {
        Ok(())
    } else {
        let known: Vec<&str> = demflow_engine_api::RIGS
            .iter()
            .copied()
            .chain(files.keys().map(String::as_str))
            .collect();
        Err(EngineError::UnknownRig {
            engine: "embedded".into(),
            rig: rig.into(),
            known: format!("{} (or a rig file: --rig-file PATH)", known.join(", ")),
        })
    }
}

/// Parameters a fill with `fill_params` depends on: every particle-rig
/// parameter except those the fill fixes.
pub(crate) fn fill_parameters(
    fixed: &std::collections::BTreeMap<String, f64>,
    state: MaterialState,
) -> Vec<String> {
    common::all_parameters(state)
        .into_iter()
        .filter(|p| !fixed.contains_key(p))
        .collect()
}

impl Engine for EmbeddedEngine {
    fn name(&self) -> &str {
        "embedded"
    }

    /// The crate version and a hash of the engine's, the measurements' and
    /// the rigs' source code (`build.rs`): results computed by different
    /// physics or procedure code are never reused. The rig files are not
    /// hashed in here: a changed default or preset reaches the key through
    /// [`Engine::effective_settings`], so it invalidates only that rig's results.
    fn version(&self) -> String {
        format!(
            "{}+code.{}",
            env!("CARGO_PKG_VERSION"),
            env!("DEMFLOW_RESULTS_CODE_HASH")
        )
    }

    /// The schema declared by `rigs/<rig>.yaml`.
    fn rig_schema(&self, rig: &str) -> Result<demflow_engine_api::RigSchema, EngineError> {
        self.file(rig)?.schema()
    }

    fn validate_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<(), EngineError> {
        self.resolve(rig, settings).map(|_| ())
    }

    /// Every setting of the rig, resolved (defaults, preset, campaign), without
    /// the preset's name: a preset and the same values spelled out are one key.
    fn effective_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<serde_json::Value, EngineError> {
        let mut resolved = self.resolve(rig, settings)?.to_json();
        if let Some(m) = resolved.as_object_mut() {
            m.remove("preset");
        }
        Ok(resolved)
    }

    /// A rig whose procedure is data (a registered rig file, or a built-in
    /// one such as `bulk_density`): its responses and procedure in canonical
    /// form (expressions fully parenthesised), so the key covers what the
    /// file does, not its formatting; the version's code hash does not
    /// cover rig files.
    fn rig_definition(&self, rig: &str) -> Option<serde_json::Value> {
        let f = self.procedure_file(rig)?;
        Some(serde_json::json!({"responses": f.responses, "procedure": f.procedure}))
    }

    fn parameters_used(&self, rig: &str, state: MaterialState) -> Vec<String> {
        match rig {
            "inclined_plane" => inclined_plane::parameters_used(state),
            _ => common::all_parameters(state),
        }
    }

    fn fill_for(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
    ) -> Option<FillSpec> {
        let (name, keys) = fill_of(rig)?;
        let s = self.resolve(rig, settings).ok()?;
        let fixed = s.params("fill_params");
        Some(FillSpec {
            name: name.into(),
            settings: s.subset(keys),
            parameters_used: fill_parameters(&fixed, state),
        })
    }

    /// The embedded rigs' cost model ([`cost`]).
    fn estimate(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
        params: &demflow_engine_api::ParamSet,
        particle: &ParticleModel,
    ) -> Option<demflow_engine_api::CostEstimate> {
        let s = self.resolve(rig, settings).ok()?;
        if let Some(file) = self.files.get(rig) {
            return cost::estimate_procedure(file, &s, params, particle);
        }
        cost::estimate(rig, &s, state, params, particle)
    }

    fn checkpoint_progress(&self, dir: &Path) -> Option<demflow_engine_api::CheckpointProgress> {
        progress::read(dir)
    }

    fn estimate_fill(
        &self,
        fill: &FillSpec,
        state: MaterialState,
        params: &demflow_engine_api::ParamSet,
        particle: &ParticleModel,
    ) -> Option<demflow_engine_api::CostEstimate> {
        let rig = fill_rig(&fill.name)?;
        let s = Settings::resolve(rig, &fill.settings).ok()?;
        cost::estimate_fill(&fill.name, &s, state, params, particle)
    }

    fn run_fill(
        &self,
        request: &FillRequest,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<SimStats, EngineError> {
        let name = request.fill.name.as_str();
        let rig = fill_rig(name).ok_or_else(|| failed(name, "unknown fill"))?;
        let settings = Settings::resolve(rig, &request.fill.settings)?;
        let fixed = settings.params("fill_params");
        let used = fill_parameters(&fixed, request.material_state);
        let params =
            Params::from_set(&request.params, &used, request.material_state)?.with(&fixed)?;
        let ctx = RunCtx {
            rig: name,
            settings,
            params,
            state: request.material_state,
            particle: &request.particle,
            seed: request.seed,
            fill_dir: None,
            out_dir,
            progress,
            checkpoint: CheckpointCtx::new(
                request.checkpoint.as_ref(),
                &self.version(),
                &request_json(request),
            ),
            threads: request.threads,
        };
        match name {
            "pipe_fill" => pipe::fill(&ctx),
            "ring_fill" => wall_shear::fill(&ctx),
            "double_cell_fill" => double_cell::fill(&ctx),
            _ => silo::fill(&ctx),
        }
    }

    fn run(
        &self,
        request: &SimRequest,
        fill_dir: Option<&Path>,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        let rig = request.rig.as_str();
        let file = self.file(rig)?;
        let settings = Settings::resolve_with(&file, &request.settings)?;
        let used = self.parameters_used(rig, request.material_state);
        let params = Params::from_set(&request.params, &used, request.material_state)?;
        if fill_of(rig).is_some() && fill_dir.is_none() {
            return Err(failed(
                rig,
                "this rig starts from a fill state (fill_for) but none was given",
            ));
        }
        std::fs::create_dir_all(out_dir).map_err(common::io_err(out_dir))?;
        let ctx = RunCtx {
            rig,
            settings,
            params,
            state: request.material_state,
            particle: &request.particle,
            seed: request.seed,
            fill_dir,
            out_dir,
            progress,
            checkpoint: CheckpointCtx::new(
                request.checkpoint.as_ref(),
                &self.version(),
                &request_json(request),
            ),
            threads: request.threads,
        };
        let mut out = match rig {
            _ if file.procedure.is_some() => procedure::embedded::run(&ctx, &file)?,
            "inclined_plane" => inclined_plane::run(&ctx)?,
            "wall_shear" => wall_shear::run(&ctx)?,
            "full_pipe" => pipe::run(&ctx, pipe::Removal::Lift)?,
            "split_pipe" => pipe::run(&ctx, pipe::Removal::Split)?,
            "double_cell" => double_cell::run(&ctx)?,
            "silo" => silo::run(&ctx, false)?,
            _ => silo::run(&ctx, true)?,
        };
        out.details["engine_version"] = serde_json::Value::String(self.version());
        out.details["material_state"] =
            serde_json::to_value(request.material_state).expect("serialises");
        Ok(out)
    }
}
