//! The calibration and validation rigs on the embedded DEM engine.
//!
//! **Architecture invariant:** rigs join the engine (`demflow-dem`) and the
//! measurements (`demflow-measure`) behind the engine API
//! (`demflow-engine-api`); they know nothing about campaigns, graphs or caches.
//!
//! Work in progress: [`EmbeddedEngine`] is wired into the CLI but refuses
//! every rig until the rig procedures land (GitHub issue 4).

use std::path::Path;

use demflow_engine_api::{Engine, EngineError, ProgressSink, SimOutput, SimRequest};

/// The `embedded` engine: runs rigs on demflow's own DEM engine.
#[derive(Debug, Default, Clone)]
pub struct EmbeddedEngine;

impl EmbeddedEngine {
    /// A new embedded engine.
    pub fn new() -> Self {
        EmbeddedEngine
    }
}

impl Engine for EmbeddedEngine {
    fn name(&self) -> &str {
        "embedded"
    }

    fn version(&self) -> String {
        env!("CARGO_PKG_VERSION").to_string()
    }

    fn validate_settings(&self, _rig: &str, _settings: &serde_json::Value) -> Result<(), EngineError> {
        Ok(())
    }

    fn run(
        &self,
        request: &SimRequest,
        _fill_dir: Option<&Path>,
        _out_dir: &Path,
        _progress: &dyn ProgressSink,
    ) -> Result<SimOutput, EngineError> {
        Err(EngineError::Unavailable {
            engine: "embedded".into(),
            reason: format!("rig `{}` is not implemented on the embedded engine yet", request.rig),
        })
    }
}
