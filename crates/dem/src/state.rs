//! Full state save and restore: bodies, walls (pose and servo state), contact
//! histories, neighbour lists and insertion progress, so that a filled
//! container can be reused by many runs and a restored run continues bitwise
//! identically.
//!
//! The format is JSON (serde_json with `float_roundtrip`, so every f64 reads
//! back to the same bits).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::DemError;
use crate::world::{Core, World};

/// A complete, serialisable snapshot of a world.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WorldState {
    /// Format version, checked on load.
    pub version: u32,
    core: Core,
}

const VERSION: u32 = 1;

impl WorldState {
    /// Serialises to JSON bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, DemError> {
        serde_json::to_vec(self).map_err(|e| DemError::State(format!("cannot serialise: {e}")))
    }

    /// Parses JSON bytes written by [`WorldState::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<WorldState, DemError> {
        let s: WorldState = serde_json::from_slice(bytes)
            .map_err(|e| DemError::State(format!("cannot parse saved state: {e}")))?;
        s.check_version()?;
        Ok(s)
    }

    /// Writes the state to a file.
    pub fn save(&self, path: &Path) -> Result<(), DemError> {
        std::fs::write(path, self.to_bytes()?).map_err(|e| DemError::io(path, e))
    }

    /// Reads a state file.
    pub fn load(path: &Path) -> Result<WorldState, DemError> {
        let b = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
        WorldState::from_bytes(&b).map_err(|e| match e {
            DemError::State(m) => DemError::Format {
                path: path.to_path_buf(),
                message: m,
            },
            e => e,
        })
    }

    /// Refuses a state of another format version (one embedded in a
    /// caller's own serialised record reaches `from_state` unchecked).
    fn check_version(&self) -> Result<(), DemError> {
        if self.version != VERSION {
            return Err(DemError::State(format!(
                "saved state has format version {}, this engine reads {VERSION}",
                self.version
            )));
        }
        Ok(())
    }

    /// Simulated time of the snapshot.
    pub fn time(&self) -> f64 {
        self.core.time
    }
}

impl World {
    /// A snapshot of the whole state.
    pub fn save_state(&self) -> WorldState {
        WorldState {
            version: VERSION,
            core: self.core.clone(),
        }
    }

    /// A world continuing from `state` (the thread count is taken from the state's config;
    /// change it with [`World::set_threads`]).
    pub fn from_state(state: WorldState) -> Result<World, DemError> {
        state.check_version()?;
        World::from_core(state.core)
    }

    /// Replaces this world's state by `state`.
    pub fn load_state(&mut self, state: WorldState) -> Result<(), DemError> {
        state.check_version()?;
        let threads = self.config().threads;
        let mut w = World::from_core(state.core)?;
        w.set_threads(threads)?;
        *self = w;
        Ok(())
    }
}
