//! Reading the values a node takes from its upstream outputs: parameter
//! references, lab quantities, planners' slot choices, and the markers of
//! nodes that did nothing (an unused slot, a round that did not run or
//! failed). Shared by the evaluator (`eval.rs`) and the fixed-point nodes
//! (`fixed_point.rs`), which both read upstream outputs and neither of which
//! may depend on the other.

use std::collections::BTreeMap;

use demflow_core::{CachedOutput, NodeError, NodeId};
use serde::Deserialize;
use serde_json::Value;

use crate::expand::{FIXPOINT, ParamRef, SlotRef};
use crate::outputs::{Addition, FitOutput, FixedPointResult, additions_of};

/// The resolved component (and output field) of an inactive slot node: its
/// planner left it unused, so it does nothing and its dependents skip it.
pub const INACTIVE: &str = "inactive";

/// The output field (and resolved component) of a fixed-point round's node
/// that cannot run because its round failed: a fit of the round had no
/// solution, so the round is abandoned and the iteration keeps the last
/// complete round's values (`src/fixed_point.rs`). Its value is the reason.
pub const ROUND_FAILED: &str = "round_failed";

pub(crate) fn upstream_value<'u>(
    upstream: &'u BTreeMap<NodeId, &CachedOutput>,
    node: &str,
) -> Result<&'u Value, NodeError> {
    upstream
        .get(node)
        .map(|o| &o.value)
        .ok_or_else(|| NodeError::new(format!("internal: output of `{node}` not available")))
}

/// The value a [`ParamRef`] points to.
pub fn param_value(
    r: &ParamRef,
    name: &str,
    upstream: &BTreeMap<NodeId, &CachedOutput>,
) -> Result<f64, NodeError> {
    match r {
        ParamRef::Literal(v) => Ok(*v),
        ParamRef::Lab { node, quantity } => {
            let (v, _) = lab_quantity(upstream_value(upstream, node)?, node, quantity)?;
            // A lab value is known only once its node is processed (at
            // `plan`, lab nodes are cheap): it meets the parameter table's
            // range here, before any simulation is asked to run with it.
            demflow_engine_api::params::check(name, v).map_err(|m| {
                NodeError::new(format!("parameter `{name}` from `{node}`.{quantity}: {m}"))
            })?;
            Ok(v)
        }
        ParamRef::Fit { node, name: p } => {
            let v = upstream_value(upstream, node)?;
            // A stage's fit, or the fixed-point result's final values.
            let value = if node == FIXPOINT {
                FixedPointResult::from_value(v).map(|r| r.parameters.get(p).map(|e| e.value))
            } else {
                FitOutput::from_value(v).map(|f| f.value_of(p))
            };
            value
                .map_err(|e| NodeError::new(format!("`{node}`: {e}")))?
                .ok_or_else(|| {
                    NodeError::new(format!("`{node}` did not produce a value for `{name}`"))
                })
        }
        ParamRef::Slot { slot, var } => slot_choice(upstream, slot)?
            .and_then(|a| a.x.get(*var).copied())
            .ok_or_else(|| {
                NodeError::new(format!(
                    "`{}` chose no point for slot {} (`{name}`)",
                    slot.planner,
                    slot.index + 1
                ))
            }),
    }
}

/// The planner's choice for a slot, `None` when it left the slot unused.
pub fn slot_choice(
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    slot: &SlotRef,
) -> Result<Option<Addition>, NodeError> {
    let mut additions = additions_of(upstream_value(upstream, &slot.planner)?)
        .map_err(|e| NodeError::new(format!("`{}`: {e}", slot.planner)))?;
    Ok((slot.index < additions.len()).then(|| additions.swap_remove(slot.index)))
}

/// A lab node's output, read through its type.
pub(crate) fn lab_result(out: &Value, node: &str) -> Result<demflow_lab::LabResult, NodeError> {
    demflow_lab::LabResult::deserialize(out).map_err(|e| {
        NodeError::new(format!("lab test `{node}`: output is not in the expected form: {e}"))
    })
}

/// A lab quantity's value and standard uncertainty.
pub(crate) fn lab_quantity(
    out: &Value,
    node: &str,
    quantity: &str,
) -> Result<(f64, f64), NodeError> {
    let lab = lab_result(out, node)?;
    let q = lab.quantities.get(quantity).ok_or_else(|| {
        let known: Vec<&str> = lab.quantities.keys().map(String::as_str).collect();
        NodeError::new(format!(
            "lab test `{node}` has no quantity `{quantity}` (it has: {})",
            known.join(", ")
        ))
    })?;
    Ok((q.value, q.uncertainty))
}
