//! The `liggghts` engine: runs demflow's rigs in LIGGGHTS-PUBLIC 3.8
//! (Debian package `liggghts`, binary `/usr/bin/liggghts`; MPI through
//! `mpirun -np N`).
//!
//! **Architecture invariant:** one rig definition, one measurement
//! implementation, two engines. The rig settings, presets, parameter
//! handling, timestep and clump geometry come from `demflow-rigs` (the same
//! resolution the embedded engine uses); the meshes are built with
//! `demflow-dem`'s generators and written as STL in metres; the procedure of
//! each rig is the embedded one written as a LIGGGHTS input script
//! ([`script`]); the outputs (`dump custom` text dumps, `fix print` tables)
//! are parsed ([`dump`]) into plain sphere / clump / time-series data and
//! measured by the very `demflow-measure` functions the embedded rigs call.
//!
//! Same parameters, same physics: property matrices per atom-type pair
//! (particle type 1, wall type 2), `pair_style gran model hertz tangential
//! history (cohesion sjkr) rolling_friction cdt`, `fix wall/gran` on the
//! meshes, `fix multisphere` clumps, the same Δt, skin and settling
//! criterion (mean kinetic energy per clump, checked every 0.01 s).
//!
//! Fill states are LIGGGHTS restart files (`write_restart`) plus the fill's
//! meshes and a `fill.json`, cached as fill nodes exactly like the embedded
//! engine's snapshots; a run starts with `read_restart`.
//!
//! | rig | status |
//! | --- | --- |
//! | `inclined_plane`, `bulk_density`, `split_pipe`, `full_pipe`, `wall_shear` (+ `pipe_fill`, `ring_fill`) | implemented |
//! | `double_cell` (+ `double_cell_fill`), `silo`, `chute` (+ `silo_fill`) | implemented |

#![warn(missing_docs)]

pub mod dump;
pub mod rigs;
pub mod run;
pub mod script;

use std::path::{Path, PathBuf};

use demflow_engine_api::{
    Engine, EngineError, FillRequest, FillSpec, MaterialState, ProgressSink, SimOutput, SimRequest,
};
use demflow_rigs::EmbeddedEngine;

pub use rigs::SUPPORTED_RIGS;
pub use run::Launcher;

/// The command that installs LIGGGHTS (named in every "not available" error).
pub const INSTALL_COMMAND: &str = "apt-get install -y liggghts";

/// Revision of the generated scripts: raise it whenever a change to this
/// crate changes what LIGGGHTS computes, so that cached results of the old
/// scripts are not reused (the crate version stays fixed in this workspace).
/// 2: the double cell, silo and chute; the silo's drained stop rule.
pub const SCRIPT_REVISION: u32 = 2;

/// The default binary.
pub const DEFAULT_BINARY: &str = "/usr/bin/liggghts";

/// The `liggghts` engine.
#[derive(Debug, Clone, PartialEq)]
pub struct LiggghtsEngine {
    launcher: Launcher,
    /// The rig definitions: the embedded engine's, with any rig files
    /// registered ([`LiggghtsEngine::with_rig_files`]).
    definitions: EmbeddedEngine,
}

impl Default for LiggghtsEngine {
    fn default() -> Self {
        LiggghtsEngine::new()
    }
}

impl LiggghtsEngine {
    /// The engine on `$DEMFLOW_LIGGGHTS` or [`DEFAULT_BINARY`] (or `liggghts`
    /// on the `PATH` when that does not exist), one process.
    pub fn new() -> LiggghtsEngine {
        let binary = std::env::var_os("DEMFLOW_LIGGGHTS")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                let d = PathBuf::from(DEFAULT_BINARY);
                if d.exists() {
                    d
                } else {
                    find_on_path("liggghts").unwrap_or(d)
                }
            });
        LiggghtsEngine {
            definitions: EmbeddedEngine::new(),
            launcher: Launcher { binary, np: 1 },
        }
    }

    /// The engine with `np` MPI processes (1: no `mpirun`).
    pub fn with_np(mut self, np: usize) -> LiggghtsEngine {
        self.launcher.np = np.max(1);
        self
    }

    /// The engine with another binary.
    pub fn with_binary(mut self, binary: impl Into<PathBuf>) -> LiggghtsEngine {
        self.launcher.binary = binary.into();
        self
    }

    /// Parses the argument of `--engine liggghts[:ARG]`: none, or `np=N`.
    pub fn from_arg(arg: Option<&str>) -> Result<LiggghtsEngine, EngineError> {
        let e = LiggghtsEngine::new();
        match arg {
            None | Some("") => Ok(e),
            Some(a) => {
                let n = a
                    .strip_prefix("np=")
                    .and_then(|n| n.parse::<usize>().ok())
                    .filter(|&n| n >= 1);
                match n {
                    Some(n) => Ok(e.with_np(n)),
                    None => Err(EngineError::Unavailable {
                        engine: "liggghts".into(),
                        reason: format!(
                            "unknown argument `{a}`; expected `liggghts` or `liggghts:np=N` with N ≥ 1"
                        ),
                    }),
                }
            }
        }
    }

    /// How this engine launches LIGGGHTS.
    pub fn launcher(&self) -> &Launcher {
        &self.launcher
    }

    /// The engine with rig files outside the build, translated to LIGGGHTS
    /// scripts step by step ([`rigs::procedure`]).
    pub fn with_rig_files(mut self, files: Vec<demflow_rigs::RigFile>) -> Self {
        for f in files {
            self.definitions = self.definitions.with_rig_file(f);
        }
        self
    }

    fn check_rig(&self, rig: &str) -> Result<(), EngineError> {
        if SUPPORTED_RIGS.contains(&rig) || self.definitions.rig_file(rig).is_some() {
            Ok(())
        } else {
            Err(EngineError::UnknownRig {
                engine: "liggghts".into(),
                rig: rig.into(),
                known: format!(
                    "{} (or a rig file: --rig-file PATH)",
                    SUPPORTED_RIGS.join(", ")
                ),
            })
        }
    }
}

fn find_on_path(name: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

impl Engine for LiggghtsEngine {
    fn name(&self) -> &str {
        "liggghts"
    }

    /// The crate version, the script revision ([`SCRIPT_REVISION`]) and,
    /// above one, the process count: the domain decomposition changes the
    /// order of force summation, and a granular flow amplifies that into
    /// different results (the quick bulk density: 1001 kg/m³ on one
    /// process, 951 on two), so runs with different counts must not share
    /// cache entries; plus the embedded engine's version, whose code hash
    /// covers the rig and measurement code shared with it. The rig files'
    /// settings reach the key resolved ([`Engine::effective_settings`]).
    fn version(&self) -> String {
        let np = if self.launcher.np > 1 {
            format!("+np{}", self.launcher.np)
        } else {
            String::new()
        };
        // The embedded engine's version hashes the rig and measurement code
        // this backend also runs (settings, timestep, measurements).
        format!(
            "{}+scripts.{SCRIPT_REVISION}+rigs.{}{np}",
            env!("CARGO_PKG_VERSION"),
            EmbeddedEngine::new().version()
        )
    }

    /// The embedded engine's resolution: one rig definition, one key rule.
    fn effective_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<serde_json::Value, EngineError> {
        self.check_rig(rig)?;
        self.definitions.effective_settings(rig, settings)
    }

    /// The rig definitions' procedure, when it is data: the same file runs here.
    fn rig_definition(&self, rig: &str) -> Option<serde_json::Value> {
        self.definitions.rig_definition(rig)
    }

    fn check_available(&self) -> Result<(), EngineError> {
        let b = &self.launcher.binary;
        if !b.is_file() {
            return Err(EngineError::Unavailable {
                engine: "liggghts".into(),
                reason: format!(
                    "{} not found; install LIGGGHTS-PUBLIC 3.8 with `{INSTALL_COMMAND}` (or set DEMFLOW_LIGGGHTS to the binary)",
                    b.display()
                ),
            });
        }
        if self.launcher.np > 1 && find_on_path("mpirun").is_none() {
            return Err(EngineError::Unavailable {
                engine: "liggghts".into(),
                reason: format!(
                    "`mpirun` is not on the PATH (np={}); `{INSTALL_COMMAND}` pulls in its MPI",
                    self.launcher.np
                ),
            });
        }
        Ok(())
    }

    /// The embedded engine's rig definitions: same settings, same responses.
    fn rig_schema(&self, rig: &str) -> Result<demflow_engine_api::RigSchema, EngineError> {
        self.check_rig(rig)?;
        self.definitions.rig_schema(rig)
    }

    fn validate_settings(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Result<(), EngineError> {
        self.check_rig(rig)?;
        self.definitions.validate_settings(rig, settings)
    }

    fn parameters_used(&self, rig: &str, state: MaterialState) -> Vec<String> {
        self.definitions.parameters_used(rig, state)
    }

    /// The same fills (name, settings, parameters) as the embedded engine:
    /// the fill's identity is the rig definition's; its content is this
    /// engine's restart file (the cache keys include the engine).
    fn fill_for(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
    ) -> Option<FillSpec> {
        if !SUPPORTED_RIGS.contains(&rig) {
            return None;
        }
        self.definitions.fill_for(rig, settings, state)
    }

    /// The embedded engine's phase model at LIGGGHTS's measured cost: the
    /// whole quick campaign took 2 544 CPU s in LIGGGHTS 3.8 (1 process per
    /// simulation) against 1 370 embedded (docs/PERFORMANCE.md, runs N and
    /// O), so [`LIGGGHTS_CPU_RATIO`] × the embedded estimate. The executor's
    /// threads do not speed LIGGGHTS up (its processes are `np`).
    fn estimate(
        &self,
        rig: &str,
        settings: &serde_json::Value,
        state: MaterialState,
        params: &demflow_engine_api::ParamSet,
        particle: &demflow_engine_api::ParticleModel,
    ) -> Option<demflow_engine_api::CostEstimate> {
        if !SUPPORTED_RIGS.contains(&rig) {
            return None;
        }
        let e = self
            .definitions
            .estimate(rig, settings, state, params, particle)?;
        Some(as_liggghts(e))
    }

    fn estimate_fill(
        &self,
        fill: &FillSpec,
        state: MaterialState,
        params: &demflow_engine_api::ParamSet,
        particle: &demflow_engine_api::ParticleModel,
    ) -> Option<demflow_engine_api::CostEstimate> {
        let e = self
            .definitions
            .estimate_fill(fill, state, params, particle)?;
        Some(as_liggghts(e))
    }

    fn run_fill(
        &self,
        request: &FillRequest,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<demflow_engine_api::SimStats, EngineError> {
        rigs::run_fill(&self.launcher, request, out_dir, progress)
    }

    fn run(
        &self,
        request: &SimRequest,
        fill_dir: Option<&Path>,
        out_dir: &Path,
        progress: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        self.check_rig(&request.rig)?;
        self.check_available()?;
        let mut out = match self.definitions.procedure_file(&request.rig) {
            Some(file) => rigs::procedure::run(&self.launcher, &file, request, out_dir, progress)?,
            None => rigs::run(&self.launcher, request, fill_dir, out_dir, progress)?,
        };
        out.details["engine_version"] = serde_json::Value::String(self.version());
        out.details["engine"] = serde_json::json!({"name": "liggghts", "binary": self.launcher.binary.display().to_string(), "np": self.launcher.np});
        out.details["material_state"] =
            serde_json::to_value(request.material_state).expect("serialises");
        Ok(out)
    }
}

/// LIGGGHTS CPU seconds per embedded-engine CPU second on the same rigs:
/// 2 544 / 1 370, the whole quick campaign in both engines on this
/// repository's machine (docs/PERFORMANCE.md, runs N and O).
pub const LIGGGHTS_CPU_RATIO: f64 = 2544.0 / 1370.0;

fn as_liggghts(mut e: demflow_engine_api::CostEstimate) -> demflow_engine_api::CostEstimate {
    e.cpu_seconds *= LIGGGHTS_CPU_RATIO;
    // Extra executor threads give LIGGGHTS no speed-up: wall = CPU.
    e.thread_overhead = 1.0;
    e.basis = format!(
        "{} × {LIGGGHTS_CPU_RATIO:.2} (LIGGGHTS/embedded, quick campaign)",
        e.basis
    );
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_binary_names_the_install_command() {
        let e = LiggghtsEngine::new()
            .with_binary("/nonexistent/liggghts")
            .check_available()
            .unwrap_err()
            .to_string();
        assert!(e.contains(INSTALL_COMMAND), "{e}");
    }

    #[test]
    fn engine_arguments() {
        assert_eq!(
            LiggghtsEngine::from_arg(Some("np=2"))
                .unwrap()
                .launcher()
                .np,
            2
        );
        assert_eq!(LiggghtsEngine::from_arg(None).unwrap().launcher().np, 1);
        assert!(LiggghtsEngine::from_arg(Some("np=0")).is_err());
        assert!(LiggghtsEngine::from_arg(Some("threads=2")).is_err());
        // Different process counts give different results: different keys.
        assert_ne!(
            LiggghtsEngine::new().version(),
            LiggghtsEngine::new().with_np(2).version()
        );
    }

    #[test]
    fn unsupported_rigs_are_refused_at_validation() {
        let e = LiggghtsEngine::new()
            .validate_settings("vibrating_table", &serde_json::Value::Null)
            .unwrap_err();
        assert!(matches!(e, EngineError::UnknownRig { .. }), "{e}");
        LiggghtsEngine::new()
            .validate_settings("split_pipe", &serde_json::json!({"preset": "quick"}))
            .unwrap();
        assert!(
            LiggghtsEngine::new()
                .effective_settings("vibrating_table", &serde_json::Value::Null)
                .is_err()
        );
    }

    #[test]
    fn keys_use_the_rig_definitions_resolved_settings() {
        // One rig definition: a preset and its values spelled out are one
        // key on both engines, and the key follows a changed setting.
        let q = serde_json::json!({"preset": "quick"});
        let a = LiggghtsEngine::new()
            .effective_settings("chute", &q)
            .unwrap();
        assert_eq!(
            a,
            EmbeddedEngine::new()
                .effective_settings("chute", &q)
                .unwrap()
        );
        assert_eq!(
            LiggghtsEngine::new()
                .effective_settings("chute", &a)
                .unwrap(),
            a
        );
        let b = LiggghtsEngine::new()
            .effective_settings(
                "chute",
                &serde_json::json!({"preset": "quick", "ledge_mm": 12.0}),
            )
            .unwrap();
        assert_ne!(a, b);
    }
}
