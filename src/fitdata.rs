//! What a stage's fit nodes read: each response's runs and target from
//! the resolved inputs, and the fit order. A leaf, so the fit nodes
//! (`fitnode.rs`) and the multi-fidelity correction (`correction.rs`)
//! share it without importing each other.

use std::collections::BTreeMap;

use demflow_core::NodeError;
use serde_json::Value;

use crate::campaign::{FitModel, Stage};

/// Data of one response: design points and responses, and the target.
pub(crate) struct Data {
    pub(crate) label: String,
    pub(crate) x: Vec<Vec<f64>>,
    pub(crate) y: Vec<f64>,
    pub(crate) target: f64,
    pub(crate) target_sigma: f64,
}

pub(crate) fn data(
    stage: &Stage,
    resolved: &BTreeMap<String, Value>,
) -> Result<Vec<Data>, NodeError> {
    let mut out = Vec::new();
    for r in &stage.responses {
        let label = format!("{}/{}", r.rig, r.response);
        let d = resolved
            .get(&format!("data:{label}"))
            .and_then(Value::as_array)
            .ok_or_else(|| NodeError::new(format!("internal: no data for {label}")))?;
        let (x, y) = runs_of(d);
        let t = &resolved[&format!("target:{label}")];
        out.push(Data {
            label,
            x,
            y,
            target: t["value"].as_f64().unwrap_or(f64::NAN),
            target_sigma: t["uncertainty"].as_f64().unwrap_or(0.0),
        });
    }
    Ok(out)
}

/// The points and responses of `[{x: [..], y}]`, the form in which a fit
/// node's resolved inputs carry runs.
pub(crate) fn runs_of(d: &[Value]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for p in d {
        x.push(
            p["x"]
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_default(),
        );
        y.push(p["y"].as_f64().unwrap_or(f64::NAN));
    }
    (x, y)
}

/// The polynomial order of a one-parameter stage; 2 for a surface.
pub(crate) fn order_of(stage: &Stage) -> usize {
    match stage.fit {
        FitModel::Poly { order } => order,
        FitModel::Surface => 2,
    }
}
