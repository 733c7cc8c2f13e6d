//! DEM and I/O errors as engine errors of a rig.

use std::path::Path;

use demflow_dem::DemError;
use demflow_engine_api::EngineError;

/// Maps a DEM error to an engine error of `rig`.
pub fn dem_err(rig: &str) -> impl Fn(DemError) -> EngineError + '_ {
    move |e| EngineError::Failed {
        rig: rig.into(),
        message: e.to_string(),
    }
}

/// Maps an I/O error on `path`.
pub fn io_err(path: &Path) -> impl Fn(std::io::Error) -> EngineError + '_ {
    move |source| EngineError::Io {
        path: path.display().to_string(),
        source,
    }
}
