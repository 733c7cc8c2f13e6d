//! `demflow-core`: a generic, content-addressed build graph with a
//! persistent cache, a planner that explains itself, and a parallel
//! executor that resumes after a crash.
//!
//! **Architecture invariant:** this crate knows nothing about DEM, rigs,
//! parameters, lab tests or YAML. Nodes are opaque: an id, a kind, a cost,
//! dependencies and named JSON input components. The application (the
//! `demflow` CLI crate) expands its campaign into [`NodeSpec`]s and computes
//! them through the [`Evaluator`] trait. Resume semantics follow
//! Snakemake/DVC/Nextflow: a node's result is reused when its key is
//! unchanged.
//!
//! # Module map
//!
//! * [`key`]: canonical JSON encoding, [`Key`], [`node_key`], output hashes.
//! * [`graph`]: [`NodeSpec`], [`Cost`], the validated DAG [`Graph`]
//!   (duplicate ids, unknown dependencies and cycles are errors; the cycle
//!   is named `a -> b -> c -> a`, `x -> y` meaning "x depends on y"), topological
//!   order, upstream closure, DOT and Mermaid export.
//! * [`eval`]: the [`Evaluator`] trait, [`Output`], [`EvalContext`],
//!   [`NodeError`].
//! * [`cache`]: the on-disk [`Cache`]: entries, manifests, quarantine, gc.
//! * [`verify`]: verified reads, the only way to read an entry or manifest
//!   ([`Lookup`], [`ManifestRead`], [`Corruption`]).
//! * [`lock`]: the exclusive lock and what it promises (NFS included).
//! * [`fsck`]: [`Cache::verify`] / [`Cache::repair`] (`demflow cache verify`).
//! * [`plan`](mod@plan): [`plan()`](plan::plan), [`Plan`], [`Reason`].
//! * [`exec`]: [`run()`](exec::run), [`RunOptions`], [`Observer`],
//!   [`RunReport`].
//!
//! # Keys
//!
//! A node's key is `blake3` of the canonical encoding of `{kind, inputs,
//! resolved}` (see [`key`] for the exact encoding: sorted object keys, no
//! whitespace, `1.0` ≡ `1`, `-0.0` ≡ `0`, NaN/∞ rejected). `inputs` are the
//! node's static components ([`NodeSpec::inputs`], e.g. `file:<path>` = the
//! content hash of a file it reads); `resolved` are derived from upstream
//! *outputs* by [`Evaluator::resolve`] (default: `upstream:<id>` = output
//! hash of each dependency). Keys therefore depend on upstream outputs,
//! never on upstream inputs: a recomputed node with an identical output
//! invalidates nothing downstream. Ids, stages and labels are not part of
//! the key, so renaming a node reuses its result.
//!
//! An output hash is `blake3` of the canonical output value plus each
//! file's name and content hash.
//!
//! # Cache layout
//!
//! ```text
//! <root>/
//!   lock                          lock file; `run`/`gc` lock it *and* the root directory (see [`lock`])
//!   objects/<k0k1>/<key>/         one complete entry per key (k0k1 = first two hex digits)
//!       output.json               {"value", "files", "output_hash", "meta_hash"}; written last
//!       meta.json                 node id, kind, inputs, resolved, created, wall seconds, output hash,
//!                                 cost (CPU seconds, threads, the evaluator's counts: RunCost)
//!       <files...>                the evaluator's files, names relative to the entry dir
//!   tmp/<unique>/                 entries being built; manifests being written
//!   manifests/<namespace>/<blake3(node id)>.json
//!                                 last key, inputs, resolved inputs, upstream output hashes and
//!                                 output hash recorded for that node id (plan's "why")
//!   jobs/                         reserved for executors (e.g. batch-system bookkeeping)
//!   quarantine/<unique>/          damaged objects moved aside (`entry/` or `manifest.json`)
//!                                 with `record.json`: node id, recorded and actual hash
//! ```
//!
//! # Invariants
//!
//! * **Only complete entries are visible.** An entry is built in
//!   `tmp/<unique>/`, every file fsynced, `meta.json` then `output.json`
//!   written and fsynced, the directory fsynced and then renamed into
//!   `objects/` (a single atomic `rename(2)`). If the target exists, another
//!   writer committed the same key first: its entry is kept and ours deleted
//!   (equal keys mean equivalent results). A process killed at any moment
//!   leaves at most a directory in `tmp/`, which the next holder of the
//!   exclusive lock removes. A live work directory is protected from that
//!   cleaning by an OS lock its [`WorkDir`] holds (released by the OS when
//!   its process dies), so a batch worker that builds and commits an entry
//!   in its own process while a restarted driver takes the cache lock is
//!   safe; [`Cache::put`] needs no cache lock. Manifests are replaced the same way (temp file,
//!   then rename). An entry damaged from outside (disk error, hand edit) is
//!   never used (next point) and is replaced by the next commit of its key.
//! * **Verified reads.** Every entry and manifest read recomputes the
//!   hashes its writer recorded ([`verify`]); a mismatch yields a
//!   [`Corruption`] and no data. [`plan()`](plan::plan) reports it
//!   ([`Reason::Corrupt`], [`Plan::corrupt`]) and moves nothing;
//!   [`run()`](exec::run) quarantines it ([`RunEvent::Quarantined`]) and
//!   computes the node again.
//! * **One writer at a time.** [`run()`](exec::run) holds the cache lock
//!   ([`lock`]: the root directory and `<root>/lock`)
//!   exclusively for its whole duration and either waits for another holder
//!   (reporting [`RunEvent::WaitingForLock`]) or fails with
//!   [`cache::CacheError::Locked`]. The lock is an OS advisory lock
//!   (`flock` on Unix) that the OS releases when its holder dies, so a
//!   killed run never leaves a stale lock behind. [`plan()`](plan::plan) takes no lock: it
//!   only reads complete entries and manifests (both appear atomically).
//!   Plan's cheap evaluations go to scratch directories in the system temp
//!   dir, never into the cache.
//! * **Plan walk.** In topological order over the upstream closure of the
//!   targets: a node with a dependency that will run without a known output
//!   will run ([`Reason::UpstreamWillRun`], root causes propagated); else its
//!   inputs are resolved and its key computed; a cache hit is
//!   [`Reason::Cached`]; otherwise the node will run with a reason from the
//!   manifest diff ([`Reason::New`], [`Reason::InputsChanged`] naming the
//!   components and the upstream outputs that changed, ...), and a
//!   [`Cost::Cheap`] node is evaluated on the spot so that downstream keys
//!   are exact. A cheap node whose output equals the manifest's leaves its
//!   downstream cached. The cost that counts is [`Evaluator::cost`] of the
//!   resolved node (default: the declared one), so an expensive node whose
//!   resolved inputs make it *inactive* (a sequential-design slot its
//!   planner left unused) is evaluated during `plan` like a cheap one and
//!   reported with [`PlannedNode::cost`] `Cheap`.
//! * **Run walk.** The same, executed: ready nodes (all dependencies done)
//!   go to `jobs` worker threads, longest critical path first (a node's
//!   estimated CPU seconds, [`RunOptions::estimates`], plus the longest
//!   chain of estimates below it; ties in topological order). `jobs` is a
//!   core budget: an expensive node that starts while fewer expensive nodes
//!   are ready than cores are free gets the free cores as threads
//!   ([`EvalContext::threads`]); cheap nodes need only a free worker. Every
//!   evaluated node's entry records its CPU seconds (this process's CPU
//!   time split among the nodes running at the same time by their threads,
//!   plus child processes' CPU the evaluator reports through
//!   [`EvalContext::cost`]) and threads ([`RunCost`]); [`estimate_wall`]
//!   simulates the same policy for `plan`. Each finished node
//!   is committed and its manifest updated immediately, so a killed run
//!   resumes where it stopped. A failure skips everything downstream of it;
//!   without `keep_going` no new node starts (running ones finish and are
//!   committed). Error messages name the node, its inputs and the cause.
//!   If an entry for the node's key exists when [`Evaluator::evaluate`]
//!   returns (a batch worker committed it), that entry is the result.
//! * **Manifests are per namespace** (normally one per campaign), so two
//!   campaigns sharing a cache explain their changes independently while
//!   sharing entries with equal keys.
//! * **gc** removes entries whose keys are not in a live set the caller
//!   computes (e.g. the union of [`Plan::live_keys`] of its campaigns);
//!   removal renames the entry into `tmp/` first so it disappears
//!   atomically.
//!
//! This crate never prints; callers observe runs through [`Observer`].
//!
//! # Example
//!
//! ```
//! use std::collections::BTreeMap;
//! use demflow_core::*;
//! use serde_json::{json, Value};
//!
//! /// Doubles its input `x`, or sums its dependencies' outputs.
//! struct Doubler;
//! impl Evaluator for Doubler {
//!     fn evaluate(&self, node: &NodeSpec, _resolved: &BTreeMap<String, Value>,
//!                 upstream: &BTreeMap<NodeId, &CachedOutput>, _ctx: &EvalContext)
//!                 -> Result<Output, NodeError> {
//!         let v = match node.inputs.get("x") {
//!             Some(x) => 2.0 * x.as_f64().ok_or("x must be a number")?,
//!             None => upstream.values().filter_map(|o| o.value.as_f64()).sum(),
//!         };
//!         Ok(Output::value(json!(v)))
//!     }
//! }
//!
//! let spec = |id: &str, deps: &[&str], x: Option<f64>| NodeSpec {
//!     id: id.into(), kind: "toy".into(), stage: None,
//!     cost: if deps.is_empty() { Cost::Expensive } else { Cost::Cheap },
//!     deps: deps.iter().map(|d| d.to_string()).collect(),
//!     inputs: x.map(|x| ("x".to_string(), json!(x))).into_iter().collect(),
//!     label: String::new(),
//! };
//! let graph = Graph::new(vec![spec("a", &[], Some(1.0)), spec("b", &[], Some(2.0)),
//!                             spec("sum", &["a", "b"], None)])?;
//! let dir = tempfile::tempdir()?;
//! let cache = Cache::open(dir.path())?;
//! let opts = RunOptions { jobs: 2, namespace: "example".into(), ..RunOptions::default() };
//!
//! let p = plan(&graph, &Doubler, &cache, &[], "example")?;
//! assert_eq!(p.will_run().count(), 3);
//! let report = run(&graph, &Doubler, &cache, &[], &opts, &NoopObserver)?;
//! assert_eq!(report.outputs["sum"].value, json!(6.0));
//! assert!(plan(&graph, &Doubler, &cache, &[], "example")?.is_up_to_date());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod cache;
pub mod entry;
pub mod eval;
pub mod exec;
pub mod fsck;
pub mod graph;
pub mod key;
pub mod lock;
pub mod plan;
pub mod verify;

pub use cache::{
    Cache, CacheError, CacheLock, CachedOutput, EntryMeta, GcEntry, GcReport, Manifest, NewEntry,
    RunCost, WorkDir,
};
pub use eval::{
    CostRecorder, EvalContext, Evaluator, NodeError, Output, ProgressEvent, default_resolve,
};
pub use exec::{
    NoopObserver, Observer, RunEvent, RunOptions, RunReport, WallModel, estimate_wall, run,
};
pub use fsck::{Finding, FindingKind, VerifyReport};
pub use graph::{Cost, Graph, GraphError, NodeId, NodeSpec};
pub use key::{Key, KeyError, canonical_json, finite, node_key, output_hash};
pub use plan::{ChangedInput, Plan, PlannedNode, Reason, Section, plan};
pub use verify::{CorruptObject, Corruption, Lookup, ManifestRead};

/// Errors from [`plan()`](plan::plan) and [`run()`](exec::run) that stop
/// the whole operation (node failures during `run` are reported in
/// [`RunReport::failed`] instead).
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// Graph structure or target selection.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Cache I/O or locking.
    #[error(transparent)]
    Cache(#[from] CacheError),
    /// A node's inputs could not be encoded into a key.
    #[error("node `{id}`: {source}")]
    Key {
        /// The node.
        id: NodeId,
        /// The encoding problem (names the component).
        #[source]
        source: KeyError,
    },
    /// A cheap node failed while planning (or its inputs could not be
    /// resolved); the message includes its inputs.
    #[error("node `{id}` failed: {message}")]
    Node {
        /// The node.
        id: NodeId,
        /// Cause plus an inputs summary.
        message: String,
    },
}
