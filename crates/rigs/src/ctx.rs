//! The context of one rig run ([`RunCtx`]) and the failure every rig
//! reports ([`failed`]): what the rig procedures read from the engine,
//! in a file of its own so that they do not import `lib.rs`, which
//! dispatches to them.

use std::path::Path;

use demflow_engine_api::{CheckpointSpec, EngineError, MaterialState, ParticleModel, ProgressSink};

use crate::common::Params;
use crate::settings::Settings;

/// Everything a rig run needs.
pub struct RunCtx<'a> {
    /// Canonical rig name.
    pub rig: &'a str,
    /// Resolved settings.
    pub settings: Settings,
    /// The run's parameters (dry: energy densities zero).
    pub params: Params,
    /// Dry or moist.
    pub state: MaterialState,
    /// The DEM particle.
    pub particle: &'a ParticleModel,
    /// Random seed.
    pub seed: u64,
    /// The fill state, for rigs that start from one.
    pub fill_dir: Option<&'a Path>,
    /// Where files go.
    pub out_dir: &'a Path,
    /// Progress reports.
    pub progress: &'a dyn ProgressSink,
    /// Worker threads of the DEM engine (results do not depend on them).
    pub threads: usize,
    /// Checkpointing, when the request asks for it.
    pub checkpoint: Option<CheckpointCtx<'a>>,
}

/// Where a run checkpoints, and what identifies its request (a checkpoint
/// of another request is never resumed).
pub struct CheckpointCtx<'a> {
    /// Directory and interval.
    pub spec: &'a CheckpointSpec,
    /// blake3 of the engine version and the request without its checkpoint.
    pub fingerprint: String,
}

impl<'a> CheckpointCtx<'a> {
    /// The context of `spec` for the request serialised as `request`
    /// (with its `checkpoint` field cleared).
    pub(crate) fn new(
        spec: Option<&'a CheckpointSpec>,
        version: &str,
        request: &serde_json::Value,
    ) -> Option<Self> {
        let spec = spec?;
        let mut h = blake3::Hasher::new();
        h.update(version.as_bytes());
        h.update(b"\n");
        h.update(request.to_string().as_bytes());
        Some(CheckpointCtx {
            spec,
            fingerprint: h.finalize().to_hex().to_string(),
        })
    }
}

/// A rig failure with a message.
pub fn failed(rig: &str, message: impl Into<String>) -> EngineError {
    EngineError::Failed {
        rig: rig.into(),
        message: message.into(),
    }
}
