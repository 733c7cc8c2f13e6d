//! The typed outputs of the campaign's own nodes, written and read
//! through the same structs: [`fit`] (a stage's fits and its round
//! planners), [`fixed_point`] (the fixed-point planners and result),
//! [`summary`] (verification, sensitivity, validation and coupling rows)
//! and [`params`] (the parameter set). The cache stores their JSON;
//! reading one back refuses a field the struct does not know, so a
//! writer cannot add a field no reader sees and a damaged entry is not
//! half-read. Simulation outputs are `demflow_engine_api::SimOutput`, lab
//! outputs `demflow_lab::LabResult`.
//!
//! The serialised field names are the stable `params --json`/report
//! vocabulary (`value`, `uncertainty`, `lo95`, …); changing one is a
//! format change and needs the node version of its kind bumped
//! (`crate::node_versions`).

use serde::{Serialize, de::DeserializeOwned};
use serde_json::Value;

pub mod fit;
pub mod fixed_point;
pub mod params;
pub mod summary;

pub use fit::*;
pub use fixed_point::*;
pub use params::*;
pub use summary::*;

/// Serialises a node output; the structs here have no map with non-string
/// keys and no non-finite number reaches them from a successful fit, so a
/// failure is a programming error reported as the node's error.
pub(crate) fn to_value<T: Serialize>(v: &T, what: &str) -> Result<Value, demflow_core::NodeError> {
    serde_json::to_value(v).map_err(|e| {
        demflow_core::NodeError::new(format!("internal: {what} not serialisable: {e}"))
    })
}

pub(crate) fn from_value<T: DeserializeOwned>(v: &Value, what: &str) -> Result<T, String> {
    T::deserialize(v).map_err(|e| format!("{what} output is not in the expected form: {e}"))
}
