//! The executor: runs the upstream closure of the targets in parallel,
//! committing every finished node to the cache at once.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use serde::Serialize;
use serde_json::Value;

use crate::CoreError;
use crate::cache::{self, Cache, CacheLock, CachedOutput, Manifest, NewEntry};
use crate::eval::{EvalContext, Evaluator, ProgressEvent};
use crate::graph::{Graph, NodeId, NodeSpec};
use crate::key::{self, Key};
use crate::plan::inputs_summary;
use crate::verify::{Corruption, Lookup, ManifestRead};

/// Options for [`run`].
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Worker threads (0 is treated as 1).
    pub jobs: usize,
    /// After a failure, keep running everything that does not depend on it.
    pub keep_going: bool,
    /// Manifest namespace (usually the campaign name).
    pub namespace: String,
    /// If another process holds the cache lock: wait (true, reporting
    /// [`RunEvent::WaitingForLock`]) or fail with a clear error (false).
    pub wait_for_lock: bool,
}

impl Default for RunOptions {
    fn default() -> RunOptions {
        RunOptions {
            jobs: 1,
            keep_going: false,
            namespace: "default".into(),
            wait_for_lock: true,
        }
    }
}

/// What happens during a run, for progress displays.
#[derive(Clone, Debug, PartialEq)]
pub enum RunEvent {
    /// Another process holds the cache lock; the run waits for it.
    WaitingForLock {
        /// Human-readable explanation.
        message: String,
    },
    /// Evaluation of a node begins.
    NodeStarted {
        /// Node id.
        id: NodeId,
        /// Its key.
        key: Key,
    },
    /// A damaged cache entry or manifest of a node was moved into the
    /// cache's `quarantine/` (none of its data was used); the node is then
    /// computed again.
    Quarantined {
        /// The node.
        id: NodeId,
        /// What was wrong.
        corruption: Corruption,
        /// Where it went (`None`: it had disappeared meanwhile).
        moved_to: Option<std::path::PathBuf>,
    },
    /// A node's result was found in the cache.
    NodeCached {
        /// Node id.
        id: NodeId,
    },
    /// A node was evaluated and committed.
    NodeFinished {
        /// Node id.
        id: NodeId,
        /// Evaluation wall time.
        wall_seconds: f64,
    },
    /// A node failed (message names node, inputs and cause).
    NodeFailed {
        /// Node id.
        id: NodeId,
        /// Full error message.
        error: String,
    },
    /// A node was not run because a dependency failed.
    NodeSkipped {
        /// Node id.
        id: NodeId,
        /// The failed node it (transitively) depends on.
        because: NodeId,
    },
    /// Progress reported by a running evaluation.
    Progress {
        /// Node id.
        id: NodeId,
        /// The report.
        progress: ProgressEvent,
    },
}

/// Receives [`RunEvent`]s, from any worker thread.
///
/// Events are causally ordered: a node's `NodeFinished`/`NodeCached` is
/// delivered before any dependent's `NodeStarted`. Completion events are
/// delivered while the scheduler's state is locked, so keep `event` quick
/// (update a progress bar, push to a channel).
pub trait Observer: Sync {
    /// Called for every event.
    fn event(&self, e: RunEvent);
}

/// An observer that ignores everything.
pub struct NoopObserver;

impl Observer for NoopObserver {
    fn event(&self, _e: RunEvent) {}
}

impl<F: Fn(RunEvent) + Sync> Observer for F {
    fn event(&self, e: RunEvent) {
        self(e)
    }
}

/// The outcome of [`run`]. Every list is in topological order.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunReport {
    /// Nodes evaluated and committed by this run.
    pub ran: Vec<NodeId>,
    /// Nodes whose result was already cached.
    pub cached: Vec<NodeId>,
    /// Nodes that failed, with the full message (node, inputs, cause).
    pub failed: Vec<(NodeId, String)>,
    /// Nodes not run because a dependency failed.
    pub skipped: Vec<NodeId>,
    /// Nodes not started because the run stopped after a failure (without
    /// `keep_going`).
    pub not_started: Vec<NodeId>,
    /// Outputs of every node that ran or was cached.
    pub outputs: BTreeMap<NodeId, CachedOutput>,
    /// Total wall time of the run.
    pub wall_seconds: f64,
}

impl RunReport {
    /// Whether every selected node ran or was cached.
    pub fn success(&self) -> bool {
        self.failed.is_empty() && self.skipped.is_empty() && self.not_started.is_empty()
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Status {
    Waiting,
    Running,
    Ran,
    Cached,
    Failed,
    Skipped,
}

struct State {
    ready: BinaryHeap<Reverse<usize>>,
    missing_deps: Vec<usize>,
    status: Vec<Status>,
    outputs: Vec<Option<Arc<CachedOutput>>>,
    failures: Vec<Option<String>>,
    running: usize,
    stop: bool,
}

enum Outcome {
    Cached(CachedOutput),
    Ran(CachedOutput),
    Failed(String),
}

/// Runs the upstream closure of `targets` (empty: the whole graph) with
/// `opts.jobs` worker threads, holding the cache's exclusive lock. Only
/// setup problems (unknown target, lock, cache not usable) are errors;
/// node failures are reported in [`RunReport::failed`].
pub fn run<E: Evaluator + ?Sized>(
    graph: &Graph,
    evaluator: &E,
    cache: &Cache,
    targets: &[NodeId],
    opts: &RunOptions,
    observer: &dyn Observer,
) -> Result<RunReport, CoreError> {
    let started = Instant::now();
    let closure = graph.upstream_closure(targets)?;
    let lock = cache.lock_exclusive(opts.wait_for_lock, |m| {
        observer.event(RunEvent::WaitingForLock {
            message: m.to_owned(),
        })
    })?;

    let n = closure.len();
    let pos: HashMap<&str, usize> = closure
        .iter()
        .enumerate()
        .map(|(i, s)| (s.id.as_str(), i))
        .collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut missing_deps = vec![0; n];
    for (i, s) in closure.iter().enumerate() {
        missing_deps[i] = s.deps.len();
        for d in &s.deps {
            dependents[pos[d.as_str()]].push(i);
        }
    }
    let ready = (0..n)
        .filter(|&i| missing_deps[i] == 0)
        .map(Reverse)
        .collect();
    let state = Mutex::new(State {
        ready,
        missing_deps,
        status: vec![Status::Waiting; n],
        outputs: vec![None; n],
        failures: vec![None; n],
        running: 0,
        stop: false,
    });
    let wake = Condvar::new();
    let workers = opts.jobs.max(1).min(n.max(1));

    let worker = || {
        loop {
            let (i, upstream) = {
                let mut st = state.lock().expect("executor state poisoned");
                let i = loop {
                    if !st.stop
                        && let Some(Reverse(i)) = st.ready.pop()
                    {
                        break i;
                    }
                    if st.running == 0 && (st.stop || st.ready.is_empty()) {
                        return;
                    }
                    st = wake.wait(st).expect("executor state poisoned");
                };
                st.running += 1;
                st.status[i] = Status::Running;
                let upstream: Vec<(NodeId, Arc<CachedOutput>)> = closure[i]
                    .deps
                    .iter()
                    .map(|d| {
                        (
                            d.clone(),
                            st.outputs[pos[d.as_str()]]
                                .clone()
                                .expect("ready node has all dependency outputs"),
                        )
                    })
                    .collect();
                (i, upstream)
            };
            let node = closure[i];
            let outcome = catch_unwind(AssertUnwindSafe(|| {
                process(
                    node,
                    evaluator,
                    cache,
                    &lock,
                    &opts.namespace,
                    &upstream,
                    observer,
                )
            }))
            .unwrap_or_else(|panic| {
                let msg = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                Outcome::Failed(format!(
                    "node `{}` failed: evaluator panicked: {msg}{}",
                    node.id,
                    inputs_summary(node, None)
                ))
            });
            let mut st = state.lock().expect("executor state poisoned");
            st.running -= 1;
            match outcome {
                Outcome::Cached(o) => {
                    observer.event(RunEvent::NodeCached {
                        id: node.id.clone(),
                    });
                    finish(&mut st, i, Status::Cached, o, &dependents);
                }
                Outcome::Ran(o) => {
                    observer.event(RunEvent::NodeFinished {
                        id: node.id.clone(),
                        wall_seconds: o.meta.wall_seconds,
                    });
                    finish(&mut st, i, Status::Ran, o, &dependents);
                }
                Outcome::Failed(msg) => {
                    observer.event(RunEvent::NodeFailed {
                        id: node.id.clone(),
                        error: msg.clone(),
                    });
                    st.status[i] = Status::Failed;
                    st.failures[i] = Some(msg);
                    // Everything downstream of the failure can never run.
                    let mut stack = dependents[i].clone();
                    while let Some(j) = stack.pop() {
                        if st.status[j] == Status::Waiting {
                            st.status[j] = Status::Skipped;
                            observer.event(RunEvent::NodeSkipped {
                                id: closure[j].id.clone(),
                                because: node.id.clone(),
                            });
                            stack.extend(dependents[j].iter().copied());
                        }
                    }
                    if !opts.keep_going {
                        st.stop = true;
                    }
                }
            }
            drop(st);
            wake.notify_all();
        }
    };
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(worker);
        }
    });

    let st = state.into_inner().expect("executor state poisoned");
    let mut report = RunReport::default();
    for (i, node) in closure.iter().enumerate() {
        let id = node.id.clone();
        match st.status[i] {
            Status::Ran => report.ran.push(id.clone()),
            Status::Cached => report.cached.push(id.clone()),
            Status::Failed => report
                .failed
                .push((id.clone(), st.failures[i].clone().unwrap_or_default())),
            Status::Skipped => report.skipped.push(id.clone()),
            Status::Waiting | Status::Running => report.not_started.push(id.clone()),
        }
        if let Some(o) = &st.outputs[i] {
            report.outputs.insert(id, (**o).clone());
        }
    }
    report.wall_seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

fn finish(st: &mut State, i: usize, status: Status, o: CachedOutput, dependents: &[Vec<usize>]) {
    st.status[i] = status;
    st.outputs[i] = Some(Arc::new(o));
    for &j in &dependents[i] {
        st.missing_deps[j] -= 1;
        if st.missing_deps[j] == 0 && st.status[j] == Status::Waiting {
            st.ready.push(Reverse(j));
        }
    }
}

fn process<E: Evaluator + ?Sized>(
    node: &NodeSpec,
    evaluator: &E,
    cache: &Cache,
    lock: &CacheLock,
    namespace: &str,
    upstream: &[(NodeId, Arc<CachedOutput>)],
    observer: &dyn Observer,
) -> Outcome {
    // Damaged objects are moved aside before anything replaces them, so
    // the evidence survives and nothing reads them again.
    let quarantine = |c: Box<Corruption>| -> Result<(), String> {
        let moved_to = cache
            .quarantine(lock, &c)
            .map_err(|e| format!("quarantining a damaged cache object: {e}"))?;
        observer.event(RunEvent::Quarantined {
            id: node.id.clone(),
            corruption: *c,
            moved_to,
        });
        Ok(())
    };
    let fail = |resolved: Option<&BTreeMap<String, Value>>, why: String| {
        Outcome::Failed(format!(
            "node `{}` ({}) failed: {why}{}",
            node.id,
            node.kind,
            inputs_summary(node, resolved)
        ))
    };
    let up: BTreeMap<NodeId, &CachedOutput> =
        upstream.iter().map(|(id, o)| (id.clone(), &**o)).collect();
    let resolved = match evaluator.resolve(node, &up) {
        Ok(r) => r,
        Err(e) => return fail(None, format!("resolving inputs: {e}")),
    };
    let key = match key::node_key(&node.kind, &node.inputs, &resolved) {
        Ok(k) => k,
        Err(e) => return fail(Some(&resolved), e.to_string()),
    };
    let record = |o: &CachedOutput| -> Result<(), String> {
        let upstream_hashes: BTreeMap<NodeId, String> = up
            .iter()
            .map(|(id, o)| (id.clone(), o.output_hash.clone()))
            .collect();
        // Only a verified manifest may spare the rewrite; a legacy one is
        // upgraded, a damaged one quarantined.
        let old = match cache.read_manifest(namespace, &node.id) {
            Ok(ManifestRead::Found(m)) => Some(m),
            Ok(ManifestRead::Corrupt(c)) => {
                quarantine(c)?;
                None
            }
            _ => None,
        };
        let unchanged = old.as_ref().is_some_and(|m| {
            m.key == key
                && m.upstream == upstream_hashes
                && m.output_hash == o.output_hash
                && m.inputs == node.inputs
                && m.resolved == resolved
        });
        if unchanged {
            return Ok(());
        }
        let m = Manifest {
            node_id: node.id.clone(),
            key: key.clone(),
            kind: node.kind.clone(),
            inputs: node.inputs.clone(),
            resolved: resolved.clone(),
            upstream: upstream_hashes,
            output_hash: o.output_hash.clone(),
            updated_unix: cache::now_unix(),
        };
        cache
            .write_manifest(namespace, &m)
            .map_err(|e| format!("recording manifest: {e}"))
    };
    match cache.lookup_node(&key, &node.id) {
        Ok(Lookup::Hit(hit)) => {
            return match record(&hit) {
                Ok(()) => Outcome::Cached(hit),
                Err(e) => fail(Some(&resolved), e),
            };
        }
        Ok(Lookup::Absent) => {}
        Ok(Lookup::Corrupt(c)) => {
            if let Err(e) = quarantine(c) {
                return fail(Some(&resolved), e);
            }
        }
        Err(e) => return fail(Some(&resolved), e.to_string()),
    }
    observer.event(RunEvent::NodeStarted {
        id: node.id.clone(),
        key: key.clone(),
    });
    let work = match cache.new_work_dir() {
        Ok(w) => w,
        Err(e) => return fail(Some(&resolved), e.to_string()),
    };
    let progress = |p: ProgressEvent| {
        observer.event(RunEvent::Progress {
            id: node.id.clone(),
            progress: p,
        })
    };
    let jobs_dir = cache.jobs_dir();
    let work_area = cache.work_area(&key);
    let ctx = EvalContext {
        node_id: &node.id,
        work_dir: work.path(),
        progress: &progress,
        planning: false,
        key: &key,
        jobs_dir: &jobs_dir,
        work_area: Some(&work_area),
    };
    let t0 = Instant::now();
    let output = match evaluator.evaluate(node, &resolved, &up, &ctx) {
        Ok(o) => o,
        Err(e) => return fail(Some(&resolved), e.to_string()),
    };
    let wall_seconds = t0.elapsed().as_secs_f64();
    let entry = NewEntry {
        node_id: &node.id,
        kind: &node.kind,
        inputs: &node.inputs,
        resolved: &resolved,
        wall_seconds,
    };
    // An evaluator that delegates to another process (a batch worker) may
    // have committed the entry itself; then that entry is the result.
    // (A damaged entry there is quarantined by `put`.)
    let committed = match cache.lookup_node(&key, &node.id) {
        Ok(Lookup::Hit(theirs)) => {
            drop(work);
            theirs
        }
        _ => match cache.put(&key, work, &output, entry) {
            Ok(c) => c,
            Err(e) => return fail(Some(&resolved), format!("committing the result: {e}")),
        },
    };
    // The checkpoints of a committed result are of no further use.
    if let Err(e) = cache.remove_work_area(&key) {
        return fail(Some(&resolved), format!("removing the work area: {e}"));
    }
    match record(&committed) {
        Ok(()) => Outcome::Ran(committed),
        Err(e) => fail(Some(&resolved), e),
    }
}
