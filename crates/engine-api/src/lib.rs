//! The boundary between demflow's pipeline and its DEM backends.
//!
//! A backend (the embedded Rust engine, LIGGGHTS, or the `import` engine that
//! answers from a CSV of results computed elsewhere) implements [`Engine`]:
//! given a rig, its settings, a full parameter set and a seed, it returns the
//! rig's responses plus any time series and files.
//!
//! **Architecture invariant:** this crate knows nothing about YAML, graphs or
//! caches, and nothing about how a backend simulates. It only fixes the
//! vocabulary (canonical parameter, rig and response names) and the shapes of
//! a request and a result, so that campaigns, imported results and reports
//! agree.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

mod schema;
pub use schema::{RigSchema, SettingKind, SettingSchema};

pub mod params;
pub use params::{MaterialState, ParamSet};

/// Canonical DEM parameter names (SI units; energy densities in J/m³), in
/// the order of the parameter table ([`params::TABLE`], printed in
/// `docs/campaign.md`, "The parameter table").
pub const PARAMETERS: [&str; 13] = params::NAMES;

/// The unit of a canonical parameter, for tables and messages.
pub fn parameter_unit(name: &str) -> Option<&'static str> {
    params::info(name).map(|p| p.unit)
}

/// Canonical rig names.
pub const RIGS: [&str; 8] = [
    "bulk_density",
    "wall_shear",
    "full_pipe",
    "split_pipe",
    "double_cell",
    "inclined_plane",
    "silo",
    "chute",
];

/// Canonical response names with their units.
pub const RESPONSES: [(&str, &str); 8] = [
    ("bulk_density", "kg/m³"),
    ("wall_friction_angle", "deg"),
    ("repose_angle", "deg"),
    ("drained_angle", "deg"),
    ("poured_angle", "deg"),
    ("sliding_angle", "deg"),
    ("mass_flow_rate", "kg/s"),
    ("remaining_mass", "kg"),
];

/// The unit of a canonical response.
pub fn response_unit(name: &str) -> Option<&'static str> {
    RESPONSES.iter().find(|(n, _)| *n == name).map(|(_, u)| *u)
}

/// One sphere of a clump in the particle template (box 4 of the framework).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateSphere {
    /// Sphere centre in the template frame, metres.
    pub center: [f64; 3],
    /// Sphere radius, metres.
    pub radius: f64,
}

/// The DEM particle model: one rigid clump of spheres, declared once per
/// campaign (box 4) and simulated identically by every rig. Calibrated values
/// hold only for this model, so it is part of every simulation's cache key.
///
/// A coarse-grained model is the declared clump with every centre and radius
/// multiplied by `scale` (a user who will run a plant model with ×2 particles
/// calibrates ×2 particles); the same clump may equally be declared with its
/// scaled spheres and `scale` 1. Engines simulate
/// [`ParticleModel::simulated_spheres`] and nothing else of it: no rig setting
/// or preset changes the particle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleModel {
    /// The spheres of the clump as declared, metres.
    pub spheres: Vec<TemplateSphere>,
    /// Coarse-graining factor applied to every declared centre and radius
    /// (1 = the declared clump).
    pub scale: f64,
}

impl ParticleModel {
    /// Largest accepted coarse-graining factor: beyond ×10 a clump of
    /// millimetre spheres no longer fits the rigs' geometry (a 95 mm cup is
    /// 2–3 such clumps across); the dissertation cites ×2–×4.
    pub const MAX_SCALE: f64 = 10.0;

    /// The campaign's clump: radius 1.5 mm at the origin and 0.5 mm at
    /// (2 mm, 0, 0), touching (box 4; `docs/campaign.md`, "The particle
    /// model"), unscaled.
    pub fn iron_ore_clump() -> Self {
        ParticleModel {
            spheres: vec![
                TemplateSphere {
                    center: [0.0, 0.0, 0.0],
                    radius: 1.5e-3,
                },
                TemplateSphere {
                    center: [2.0e-3, 0.0, 0.0],
                    radius: 0.5e-3,
                },
            ],
            scale: 1.0,
        }
    }

    /// The same declared clump at coarse-graining factor `scale`.
    pub fn with_scale(mut self, scale: f64) -> Self {
        self.scale = scale;
        self
    }

    /// The spheres the engines simulate: the declared ones, centres and
    /// radii multiplied by `scale`.
    pub fn simulated_spheres(&self) -> Vec<TemplateSphere> {
        self.spheres
            .iter()
            .map(|s| TemplateSphere {
                center: s.center.map(|c| c * self.scale),
                radius: s.radius * self.scale,
            })
            .collect()
    }
}

fn one_thread() -> usize {
    1
}

/// Everything that determines one simulation's result (and, in
/// `threads`, how many cores it may use).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimRequest {
    /// Canonical rig name, e.g. `split_pipe`.
    pub rig: String,
    /// Rig settings from the campaign (scale factors, speeds, stop criteria,
    /// preset name). Opaque to the pipeline; validated by the engine.
    pub settings: serde_json::Value,
    /// The full parameter set the run uses.
    pub params: ParamSet,
    /// Dry or moist.
    pub material_state: MaterialState,
    /// The DEM particle model.
    pub particle: ParticleModel,
    /// Random seed (insertion positions and orientations).
    pub seed: u64,
    /// The values of the enclosing stage's design variables at this point
    /// (empty outside a design). The `import` engine matches on these.
    pub design_point: BTreeMap<String, f64>,
    /// Worker threads the engine may use (at least 1). Results do not
    /// depend on it (engines are deterministic across thread counts), so it
    /// is in no key; the executor raises it when fewer simulations are
    /// runnable than cores.
    #[serde(default = "one_thread")]
    pub threads: usize,
    /// Where and how often to checkpoint the run (`None`: never). Not part
    /// of what determines the result: a resumed run returns bit for bit
    /// what the uninterrupted one would.
    #[serde(default)]
    pub checkpoint: Option<CheckpointSpec>,
}

/// Checkpointing of one long simulation: its full state is written into
/// `dir` at the given interval, and a run that finds a valid checkpoint
/// there continues from it instead of starting over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointSpec {
    /// The simulation's own work directory: stable across attempts (one
    /// per simulation, e.g. per cache key), created by the engine when it
    /// writes the first checkpoint.
    pub dir: std::path::PathBuf,
    /// Wall-clock seconds between checkpoints.
    pub every_seconds: f64,
    /// Also checkpoint after this many steps since the last one (for
    /// tests, which need checkpoints at points they control).
    pub every_steps: Option<u64>,
}

impl CheckpointSpec {
    /// The default interval: a killed run loses at most ten minutes.
    pub const DEFAULT_EVERY_SECONDS: f64 = 600.0;
}

/// Where an unfinished, checkpointed run stands ([`Engine::checkpoint_progress`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointProgress {
    /// Phases of the procedure completed.
    pub phases_done: usize,
    /// The phase in progress at the last checkpoint (`None`: the checkpoint
    /// was written between phases).
    pub phase: Option<String>,
    /// Simulated time at the last checkpoint, s (`None`: between phases).
    pub simulated_seconds: Option<f64>,
    /// When the last checkpoint was written (Unix seconds).
    pub written_unix: Option<u64>,
}

/// A cacheable intermediate state that several simulations share (the pipe
/// fill that nine CCD runs start from). Its identity is everything that
/// produced it: the fill name, its settings and the parameters it used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FillSpec {
    /// Name of the fill, e.g. `pipe_fill`; rigs that share a fill give the
    /// same name and settings.
    pub name: String,
    /// Settings that determine the fill (a subset of the rig settings).
    pub settings: serde_json::Value,
    /// Parameters the fill's result depends on. A fill node is keyed by
    /// exactly these values, so a change to another parameter reuses the fill.
    pub parameters_used: Vec<String>,
}

/// A request to compute a fill state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FillRequest {
    /// Which fill.
    pub fill: FillSpec,
    /// Values of `fill.parameters_used` (other parameters may be present but
    /// must not influence the result).
    pub params: ParamSet,
    /// Dry or moist.
    pub material_state: MaterialState,
    /// The DEM particle model.
    pub particle: ParticleModel,
    /// Random seed.
    pub seed: u64,
    /// Worker threads the engine may use (at least 1). Results do not
    /// depend on it (engines are deterministic across thread counts), so it
    /// is in no key; the executor raises it when fewer simulations are
    /// runnable than cores.
    #[serde(default = "one_thread")]
    pub threads: usize,
    /// Where and how often to checkpoint the fill (`None`: never); as
    /// [`SimRequest::checkpoint`].
    #[serde(default)]
    pub checkpoint: Option<CheckpointSpec>,
}

/// What a simulation returns. Files are written by the engine into the
/// output directory it was given and listed here by file name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SimOutput {
    /// Responses by canonical name (e.g. `repose_angle`), in the units of
    /// [`RESPONSES`].
    pub responses: BTreeMap<String, f64>,
    /// Time series written as CSV, by series name → file name.
    pub series: BTreeMap<String, String>,
    /// Other files (VTK particle snapshots, STL meshes, logs), by file name.
    pub files: Vec<String>,
    /// Measurement details worth keeping (per-sector angles, fit quality,
    /// particle counts, simulated time, step counters): free-form JSON.
    pub details: serde_json::Value,
    /// What the run cost, as the engine counted it. Not part of the result
    /// (never serialised with it), so it cannot change an output hash; the
    /// pipeline records it in the cache entry's metadata.
    #[serde(skip)]
    pub stats: SimStats,
}

/// The work one simulation (or fill) did, as its engine counted it: what a
/// cost model multiplies by a cost per sphere-step. All zero when the
/// engine does not count (the `import` engine).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SimStats {
    /// Engine name (`embedded`, `liggghts`).
    pub engine: String,
    /// Time steps this run took (a run from a fill counts only its own).
    pub steps: u64,
    /// Simulated time this run advanced, seconds.
    pub simulated_seconds: f64,
    /// Largest sphere count during the run.
    pub spheres_max: u64,
    /// Σ over steps of the sphere count, in steps while no mesh wall existed.
    pub sphere_steps_plain: f64,
    /// Σ over steps of the sphere count, in steps with at least one mesh wall.
    pub sphere_steps_mesh: f64,
    /// Worker threads (the embedded engine) or MPI processes (LIGGGHTS).
    pub threads: usize,
    /// CPU seconds spent in child processes the engine ran and waited for
    /// (LIGGGHTS); `None` when the engine computes in-process, where the
    /// caller's CPU clock sees the work.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub child_cpu_seconds: Option<f64>,
}

impl SimStats {
    /// Mean sphere count over the run's steps (0 for a run without steps).
    pub fn spheres_mean(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            (self.sphere_steps_plain + self.sphere_steps_mesh) / self.steps as f64
        }
    }

    /// Adds another run's counts (a rig's phases, or a fill and its run).
    pub fn add(&mut self, other: &SimStats) {
        if self.engine.is_empty() {
            self.engine = other.engine.clone();
        }
        self.steps += other.steps;
        self.simulated_seconds += other.simulated_seconds;
        self.spheres_max = self.spheres_max.max(other.spheres_max);
        self.sphere_steps_plain += other.sphere_steps_plain;
        self.sphere_steps_mesh += other.sphere_steps_mesh;
        self.threads = self.threads.max(other.threads);
        if let Some(c) = other.child_cpu_seconds {
            *self.child_cpu_seconds.get_or_insert(0.0) += c;
        }
    }
}

/// A cost model's prediction for one simulation or fill, before it runs:
/// the work ([`SimStats`]'s counts, predicted) and the CPU time it takes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CostEstimate {
    /// Predicted phases, in order.
    pub phases: Vec<PhaseEstimate>,
    /// Predicted CPU seconds on one thread.
    pub cpu_seconds: f64,
    /// Extra CPU time per extra thread, as a fraction of `cpu_seconds`
    /// (threads save wall time, not CPU time): on `t` threads the run
    /// takes `cpu_seconds × (1 + thread_overhead × (t − 1)) / t` wall.
    pub thread_overhead: f64,
    /// Where the cost per sphere-step came from (one line, for `plan`).
    pub basis: String,
}

impl CostEstimate {
    /// Predicted sphere-steps with and without mesh walls, `(plain, mesh)`.
    pub fn sphere_steps(&self) -> (f64, f64) {
        let mut plain = 0.0;
        let mut mesh = 0.0;
        for p in &self.phases {
            if p.mesh {
                mesh += p.sphere_steps();
            } else {
                plain += p.sphere_steps();
            }
        }
        (plain, mesh)
    }

    /// Predicted simulated seconds.
    pub fn simulated_seconds(&self) -> f64 {
        self.phases.iter().map(|p| p.simulated_seconds).sum()
    }
}

/// One phase of a [`CostEstimate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseEstimate {
    /// Phase name as the rig reports it (`fill`, `lift`, `settle`, ...).
    pub name: String,
    /// Predicted simulated time, seconds.
    pub simulated_seconds: f64,
    /// Time step, seconds.
    pub dt: f64,
    /// Mean sphere count during the phase.
    pub spheres: f64,
    /// Whether mesh walls are present (mesh-facet contacts cost more).
    pub mesh: bool,
    /// How densely the spheres touch, which sets the cost per sphere-step.
    #[serde(default)]
    pub packing: Packing,
}

/// How densely a phase's spheres touch one another: contacts per sphere
/// set the cost of a sphere-step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Packing {
    /// A settled bed at rest or in slow flow.
    #[default]
    Settled,
    /// A loose, falling packing (a fill's insertion column).
    Loose,
    /// A heap spreading after its support is removed, part of it flowing
    /// out of the domain (the split pipe).
    Spreading,
    /// A bed pressed by a servo lid (the wall-shear sample under load).
    Loaded,
}

impl PhaseEstimate {
    /// Steps × mean spheres.
    pub fn sphere_steps(&self) -> f64 {
        if self.dt > 0.0 {
            (self.simulated_seconds / self.dt).ceil() * self.spheres
        } else {
            0.0
        }
    }
}

/// Progress of a running simulation, reported to the caller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Simulated time so far, seconds.
    pub simulated: f64,
    /// Simulated time the run aims for (its maximum), seconds.
    pub target: f64,
    /// A short label for the current procedure phase (`fill`, `settle`, `lift`...).
    pub phase: &'static str,
}

/// Receives progress reports; the CLI turns them into progress bars.
pub trait ProgressSink: Sync {
    /// Called now and then while a simulation runs.
    fn report(&self, progress: Progress);
}

/// A sink that drops every report.
pub struct NoProgress;

impl ProgressSink for NoProgress {
    fn report(&self, _progress: Progress) {}
}

/// Why an engine could not produce a result.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The engine cannot be used on this machine (e.g. LIGGGHTS not installed).
    #[error("engine `{engine}` is not available: {reason}")]
    Unavailable {
        /// Engine name.
        engine: String,
        /// What is missing and how to install it.
        reason: String,
    },
    /// The rig is unknown to this engine.
    #[error("engine `{engine}` has no rig `{rig}` (known: {known})")]
    UnknownRig {
        /// Engine name.
        engine: String,
        /// The requested rig.
        rig: String,
        /// Comma-separated known rigs.
        known: String,
    },
    /// A rig setting is unknown, missing or out of range.
    #[error("rig `{rig}` setting `{field}`: {message}")]
    InvalidSetting {
        /// Rig name.
        rig: String,
        /// The setting's name (dotted path).
        field: String,
        /// What is wrong and what is expected.
        message: String,
    },
    /// A parameter value is unphysical for this engine.
    #[error("parameter `{name}` = {value}: {message}")]
    InvalidParameter {
        /// Canonical parameter name.
        name: String,
        /// The offending value.
        value: f64,
        /// What is expected.
        message: String,
    },
    /// No result available for this request (the `import` engine without a
    /// matching row).
    #[error("no result for rig `{rig}` at {point}: {message}")]
    NoResult {
        /// Rig name.
        rig: String,
        /// The design point, formatted.
        point: String,
        /// Details.
        message: String,
    },
    /// The simulation ran and failed.
    #[error("rig `{rig}` failed: {message}")]
    Failed {
        /// Rig name.
        rig: String,
        /// What went wrong (for an external code, the tail of its log).
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// A DEM backend.
///
/// Implementations must be deterministic: the same request gives the same
/// responses (the cache relies on "same inputs, same result").
pub trait Engine: Send + Sync {
    /// Engine name as used in `--engine NAME[:ARG]`: `embedded`, `import`, `liggghts`.
    fn name(&self) -> &str;

    /// Engine version; part of every simulation's cache key, so bump it when
    /// a change alters results.
    fn version(&self) -> String;

    /// Plan-time check that the engine can run here (e.g. the LIGGGHTS binary
    /// exists). The error names the install command.
    fn check_available(&self) -> Result<(), EngineError> {
        Ok(())
    }

    /// The rig's schema: its settings (names, types, ranges), presets and
    /// the responses a run reports. The pipeline checks every campaign
    /// against it before anything runs, so it must describe exactly what
    /// [`Engine::run`] accepts and returns.
    fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError>;

    /// Check a rig's settings (unknown keys, types, ranges) before anything
    /// runs. Default: against [`Engine::rig_schema`]; engines may add checks
    /// of their own.
    fn validate_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<(), EngineError> {
        self.rig_schema(rig)?.check_settings(settings)
    }

    /// The rig's procedure as the cache key sees it, for a rig whose
    /// procedure is data (a rig file): canonical JSON (formatting-free), part
    /// of every simulation node's key beside its settings. `None` (the
    /// default) for a rig whose procedure is code, which the engine's
    /// version covers.
    fn rig_definition(&self, rig: &str) -> Option<serde_json::Value> {
        let _ = rig;
        None
    }

    /// The settings as the cache key sees them. Default: as given.
    ///
    /// Engines whose rigs have definition files with defaults and presets
    /// return them resolved (defaults, then preset, then the campaign's
    /// values), so that a default changed in one rig's file changes only that
    /// rig's keys, while a comment or reformat of the file changes none.
    fn effective_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<serde_json::Value, EngineError> {
        let _ = rig;
        Ok(settings.clone())
    }

    /// The parameters this rig's result can depend on. A simulation node is
    /// keyed by exactly these values. Default: every parameter.
    fn parameters_used(&self, rig: &str, state: MaterialState) -> Vec<String> {
        let _ = rig;
        params::used_in(state)
    }

    /// If this rig starts from a shared, cacheable fill state, describe it.
    fn fill_for(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
    ) -> Option<FillSpec> {
        let _ = (rig, settings, state);
        None
    }

    /// Compute a fill state into `out_dir` (which the caller caches whole);
    /// returns what it cost.
    fn run_fill(
        &self,
        request: &FillRequest,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<SimStats, EngineError> {
        let _ = (out_dir, progress);
        Err(EngineError::Failed {
            rig: request.fill.name.clone(),
            message: format!("engine `{}` does not compute fill states", self.name()),
        })
    }

    /// The cost model: what running `rig` with these settings, parameters
    /// and particle model will cost on this engine, before it runs. `None`
    /// when the engine cannot tell (the `import` engine costs nothing
    /// worth predicting). `params` holds the values known before the run
    /// (later stages' calibrated values are not): the engine says which
    /// ones it needs and what it assumes for a missing one in
    /// [`CostEstimate::basis`].
    fn estimate(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
        params: &ParamSet,
        particle: &ParticleModel,
    ) -> Option<CostEstimate> {
        let _ = (rig, settings, state, params, particle);
        None
    }

    /// The cost model of a fill ([`Engine::estimate`] for [`FillSpec`]s).
    fn estimate_fill(
        &self,
        fill: &FillSpec,
        state: MaterialState,
        params: &ParamSet,
        particle: &ParticleModel,
    ) -> Option<CostEstimate> {
        let _ = (fill, state, params, particle);
        None
    }

    /// How far an unfinished run got, from the checkpoints it left in
    /// `dir` ([`CheckpointSpec::dir`]), for `plan` and `status` to show;
    /// `None` when there are none (or the engine does not checkpoint).
    /// Reading never decides a result: the run checks its checkpoint again
    /// (fingerprint and hashes) when it resumes.
    fn checkpoint_progress(&self, dir: &Path) -> Option<CheckpointProgress> {
        let _ = dir;
        None
    }

    /// Run one simulation. `fill_dir` holds the fill state when
    /// [`Engine::fill_for`] returned one; files go into `out_dir`.
    fn run(
        &self,
        request: &SimRequest,
        fill_dir: Option<&Path>,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_and_response_has_a_unit() {
        for p in PARAMETERS {
            assert!(parameter_unit(p).is_some(), "{p}");
        }
        assert_eq!(response_unit("mass_flow_rate"), Some("kg/s"));
        assert_eq!(response_unit("nope"), None);
    }

    #[test]
    fn dry_runs_do_not_depend_on_cohesion() {
        struct Dummy;
        impl Engine for Dummy {
            fn name(&self) -> &str {
                "dummy"
            }
            fn version(&self) -> String {
                "0".into()
            }
            fn rig_schema(&self, rig: &str) -> Result<RigSchema, EngineError> {
                Ok(RigSchema {
                    rig: rig.into(),
                    settings: BTreeMap::new(),
                    presets: vec!["full".into()],
                    responses: vec!["repose_angle".into()],
                    response_units: Default::default(),
                })
            }
            fn run(
                &self,
                _: &SimRequest,
                _: Option<&Path>,
                _: &Path,
                _: &dyn ProgressSink,
            ) -> Result<SimOutput, EngineError> {
                Ok(SimOutput::default())
            }
        }
        let dry = Dummy.parameters_used("split_pipe", MaterialState::Dry);
        assert!(!dry.iter().any(|p| p == "ed_c"));
        let moist = Dummy.parameters_used("split_pipe", MaterialState::Moist);
        assert!(moist.iter().any(|p| p == "ed_c"));
        // The default settings check is the schema's.
        assert!(
            Dummy
                .validate_settings("split_pipe", &serde_json::json!({"preset": "full"}))
                .is_ok()
        );
        assert!(
            Dummy
                .validate_settings("split_pipe", &serde_json::json!({"bogus": 1}))
                .is_err()
        );
    }
}
