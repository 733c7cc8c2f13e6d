//! The interface between the generic executor and whatever computes nodes.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::entry::CachedOutput;
pub use crate::entry::Output;
use crate::graph::{Cost, NodeId, NodeSpec};
use crate::key::Key;

/// A progress report from a running evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProgressEvent {
    /// Fraction done in `[0, 1]`, if known.
    pub fraction: Option<f64>,
    /// Short free text ("step 1200/5000", "settling").
    pub message: String,
}

/// Everything an evaluation may use besides its inputs.
pub struct EvalContext<'a> {
    /// Id of the node being evaluated.
    pub node_id: &'a str,
    /// A fresh, empty directory for the node's files. During `run` it lies
    /// inside the cache's `tmp/` and becomes the entry directory on commit;
    /// during `plan` it is a scratch directory that is deleted afterwards.
    pub work_dir: &'a Path,
    /// Progress sink (forwarded to the run's observer).
    pub progress: &'a (dyn Fn(ProgressEvent) + Sync),
    /// True when called from `plan` (the result is not committed).
    pub planning: bool,
    /// The key the result will be committed under.
    pub key: &'a Key,
    /// The cache's `jobs/` directory: persistent state for evaluators whose
    /// work outlives a run (batch-system jobs). Keep it under
    /// `jobs_dir/<key>/`; unlike `work_dir` (in `tmp/`, wiped when the next
    /// run takes the lock) it survives a killed run, so a resumed run can
    /// reattach to a job instead of submitting it again. Do not write to it
    /// while `planning`.
    pub jobs_dir: &'a Path,
    /// The node's persistent work area ([`crate::Cache::work_area`]) for
    /// state that should survive a killed attempt (checkpoints); removed
    /// once the result is committed. `None` while `planning`.
    pub work_area: Option<&'a Path>,
    /// Worker threads the evaluation may use (at least 1): the executor
    /// gives a node more than one when fewer nodes are runnable than it has
    /// cores. Must not change the result.
    pub threads: usize,
    /// Where the evaluation records what it cost (kept in the entry's
    /// metadata, never in its key or output hash).
    pub cost: &'a CostRecorder,
}

/// Collects an evaluation's cost notes: the CPU time of child processes it
/// waited for (which this process's CPU clock does not see) and
/// evaluator-defined counts.
#[derive(Debug, Default)]
pub struct CostRecorder {
    inner: std::sync::Mutex<(f64, BTreeMap<String, Value>)>,
}

impl CostRecorder {
    /// Adds the CPU seconds of a child process the evaluation ran.
    pub fn add_child_cpu_seconds(&self, seconds: f64) {
        if seconds.is_finite() && seconds > 0.0 {
            self.inner.lock().expect("cost recorder poisoned").0 += seconds;
        }
    }

    /// Records a named count (replacing an earlier one of that name).
    pub fn metric(&self, name: &str, value: Value) {
        self.inner
            .lock()
            .expect("cost recorder poisoned")
            .1
            .insert(name.to_string(), value);
    }

    /// `(child CPU seconds, metrics)` recorded so far.
    pub fn take(&self) -> (f64, BTreeMap<String, Value>) {
        std::mem::take(&mut *self.inner.lock().expect("cost recorder poisoned"))
    }
}

impl EvalContext<'_> {
    /// Reports progress.
    pub fn report(&self, fraction: Option<f64>, message: impl Into<String>) {
        (self.progress)(ProgressEvent {
            fraction,
            message: message.into(),
        });
    }
}

/// An evaluator's error. The executor adds the node id and a summary of its
/// resolved inputs, so the message only needs to say what went wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeError {
    /// What went wrong, e.g. "no row in results.csv for rig split_pipe at ed_c=75000".
    pub message: String,
    /// Optional further lines (causes, hints).
    pub details: Vec<String>,
}

impl NodeError {
    /// An error with a message and no details.
    pub fn new(message: impl Into<String>) -> NodeError {
        NodeError {
            message: message.into(),
            details: Vec::new(),
        }
    }

    /// Adds a detail line.
    pub fn with_detail(mut self, detail: impl Into<String>) -> NodeError {
        self.details.push(detail.into());
        self
    }
}

impl fmt::Display for NodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)?;
        for d in &self.details {
            write!(f, "\n  {d}")?;
        }
        Ok(())
    }
}

impl std::error::Error for NodeError {}

impl From<String> for NodeError {
    fn from(message: String) -> NodeError {
        NodeError::new(message)
    }
}

impl From<&str> for NodeError {
    fn from(message: &str) -> NodeError {
        NodeError::new(message)
    }
}

/// Computes nodes. Implemented by the application (the CLI crate); the core
/// only calls it.
pub trait Evaluator: Sync {
    /// Derives the node's key-determining inputs from its upstream outputs
    /// (e.g. the parameter values a simulation uses, picked out of fit
    /// outputs). The key is `hash(kind, inputs, resolved)`, so a refit that
    /// produces the same value does not invalidate anything downstream.
    ///
    /// Default: one component per dependency, `upstream:<id>` = the output
    /// hash of that dependency.
    fn resolve(
        &self,
        node: &NodeSpec,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
    ) -> Result<BTreeMap<String, Value>, NodeError> {
        Ok(default_resolve(node, upstream))
    }

    /// The node's cost once its inputs are resolved. Default:
    /// [`NodeSpec::cost`].
    ///
    /// An evaluator may return [`Cost::Cheap`] for a node declared
    /// [`Cost::Expensive`] when its resolved inputs leave nothing expensive
    /// to do: an *inactive* node, e.g. a slot of a sequential design that
    /// the planner node it resolves from left unused. `plan` then evaluates
    /// it on the spot like any cheap node (so everything downstream keeps an
    /// exact key), and batch executors run it locally. The evaluator must
    /// then compute it quickly, typically returning a fixed "not needed"
    /// output its dependents recognise and skip. The graph stays static:
    /// every potential node exists up front, and only its resolved inputs
    /// decide whether it does work.
    fn cost(&self, node: &NodeSpec, _resolved: &BTreeMap<String, Value>) -> Cost {
        node.cost
    }

    /// Computes the node. Files go into `ctx.work_dir`; return their names.
    ///
    /// An evaluator that hands the work to another process (a batch job)
    /// may instead let that process commit the entry under `ctx.key` itself
    /// ([`crate::Cache::new_work_dir`] + [`crate::Cache::put`]); if an entry
    /// for `ctx.key` exists when `evaluate` returns, the executor uses it and
    /// ignores the returned [`Output`].
    fn evaluate(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError>;
}

/// The default [`Evaluator::resolve`]: `upstream:<id>` = output hash of
/// each dependency.
pub fn default_resolve(
    node: &NodeSpec,
    upstream: &BTreeMap<NodeId, &CachedOutput>,
) -> BTreeMap<String, Value> {
    node.deps
        .iter()
        .filter_map(|d| {
            upstream.get(d).map(|o| {
                (
                    format!("upstream:{d}"),
                    Value::String(o.output_hash.clone()),
                )
            })
        })
        .collect()
}
