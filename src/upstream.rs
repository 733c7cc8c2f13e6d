//! Reading the values a node takes from its upstream outputs: parameter
//! references, lab quantities, planners' slot choices, and the markers of
//! nodes that did nothing (an unused slot, a round that did not run or
//! failed). Shared by the evaluator (`eval.rs`) and the fixed-point nodes
//! (`fixed_point.rs`), which both read upstream outputs and neither of which
//! may depend on the other.

use std::collections::BTreeMap;

use demflow_core::{CachedOutput, NodeError, NodeId};
use serde_json::Value;

use crate::expand::{ParamRef, SlotRef};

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
        ParamRef::Fit { node, name: p } => upstream_value(upstream, node)?
            .pointer(&format!("/parameters/{p}/value"))
            .and_then(Value::as_f64)
            .ok_or_else(|| {
                NodeError::new(format!("`{node}` did not produce a value for `{name}`"))
            }),
        ParamRef::Slot { slot, var } => slot_choice(upstream, slot)?
            .and_then(|a| a.pointer(&format!("/x/{var}")).and_then(Value::as_f64))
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
pub fn slot_choice<'u>(
    upstream: &'u BTreeMap<NodeId, &CachedOutput>,
    slot: &SlotRef,
) -> Result<Option<&'u Value>, NodeError> {
    Ok(upstream_value(upstream, &slot.planner)?
        .get("additions")
        .and_then(Value::as_array)
        .and_then(|a| a.get(slot.index)))
}

pub(crate) fn lab_quantity(
    out: &Value,
    node: &str,
    quantity: &str,
) -> Result<(f64, f64), NodeError> {
    let q = out
        .pointer(&format!("/quantities/{quantity}"))
        .ok_or_else(|| {
            let known: Vec<String> = out
                .get("quantities")
                .and_then(Value::as_object)
                .map(|m| m.keys().cloned().collect())
                .unwrap_or_default();
            NodeError::new(format!(
                "lab test `{node}` has no quantity `{quantity}` (it has: {})",
                known.join(", ")
            ))
        })?;
    let value = q
        .get("value")
        .and_then(Value::as_f64)
        .ok_or_else(|| NodeError::new(format!("`{node}`.{quantity} has no numeric value")))?;
    let u = q.get("uncertainty").and_then(Value::as_f64).unwrap_or(0.0);
    Ok((value, u))
}
