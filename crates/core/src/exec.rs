//! The executor: runs the upstream closure of the targets in parallel,
//! committing every finished node to the cache at once.

use std::collections::{BTreeMap, HashMap};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use serde::Serialize;
use serde_json::Value;

use crate::CoreError;
use crate::cache::{self, Cache, CacheLock, CachedOutput, Manifest, NewEntry, RunCost};
use crate::eval::{CostRecorder, EvalContext, Evaluator, ProgressEvent};
use crate::graph::{Cost, Graph, NodeId, NodeSpec};
use crate::key::{self, Key};
use crate::plan::inputs_summary;
use crate::verify::{Corruption, Lookup, ManifestRead};

/// Options for [`run`].
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Cores the run may use (0 is treated as 1): at most this many nodes
    /// run at once, and an expensive node that starts while fewer
    /// expensive nodes are ready than cores are free is given the spare
    /// cores as threads ([`EvalContext::threads`]).
    pub jobs: usize,
    /// Estimated CPU seconds per node (missing: 0). Ready nodes start
    /// longest critical path first: a node's own estimate plus the longest
    /// chain of estimates downstream of it, so the long simulations of a
    /// stage start before its short ones and the run does not end on one
    /// long simulation while the other cores idle.
    pub estimates: BTreeMap<NodeId, f64>,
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
            estimates: BTreeMap::new(),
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
    /// Ready nodes (all dependencies done), not yet started.
    ready: Vec<usize>,
    missing_deps: Vec<usize>,
    status: Vec<Status>,
    outputs: Vec<Option<Arc<CachedOutput>>>,
    failures: Vec<Option<String>>,
    running: usize,
    /// Cores held by running expensive nodes (their threads).
    cores_busy: usize,
    /// Threads of each running node (0 when not running).
    threads: Vec<usize>,
    cpu: CpuMeter,
    stop: bool,
}

/// Splits this process's CPU time between the nodes running at the same
/// time, in proportion to their threads. Between two scheduler events the
/// set of running nodes is fixed, so each interval's CPU time is shared out
/// among exactly the nodes that spent it (up to how evenly their threads
/// kept busy: simulations keep theirs busy, cheap nodes are short).
struct CpuMeter {
    last: f64,
    acc: Vec<f64>,
}

impl CpuMeter {
    fn settle(&mut self, threads: &[usize]) {
        let now = process_cpu_seconds();
        let delta = (now - self.last).max(0.0);
        self.last = now;
        let total: usize = threads.iter().sum();
        if total == 0 {
            return;
        }
        for (acc, &t) in self.acc.iter_mut().zip(threads) {
            if t > 0 {
                *acc += delta * t as f64 / total as f64;
            }
        }
    }
}

/// User + system CPU seconds of this process so far (all threads).
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage writes one plain-old-data struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// User + system CPU seconds of this process's waited-for child processes
/// so far (an external engine's runs).
pub fn children_cpu_seconds() -> f64 {
    // SAFETY: as in `process_cpu_seconds`.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Each node's critical path: its estimate plus the longest chain of
/// estimates through its dependents (`closure` in topological order).
fn critical_paths(
    closure: &[&NodeSpec],
    dependents: &[Vec<usize>],
    est: &BTreeMap<NodeId, f64>,
) -> Vec<f64> {
    let mut cp = vec![0.0; closure.len()];
    for i in (0..closure.len()).rev() {
        let own = est
            .get(&closure[i].id)
            .copied()
            .filter(|x| x.is_finite())
            .unwrap_or(0.0)
            .max(0.0);
        let down = dependents[i].iter().map(|&j| cp[j]).fold(0.0, f64::max);
        cp[i] = own + down;
    }
    cp
}

/// The next ready node to start, longest critical path first (ties: the
/// topologically first), with its threads; `None` when none may start now.
/// An expensive node needs a free core and gets the free cores shared
/// between the ready expensive nodes (`fixed_threads`: exactly that many,
/// as a batch system gives each job); a cheap node needs only a worker.
fn pick(
    ready: &[usize],
    cores_busy: usize,
    expensive: &dyn Fn(usize) -> bool,
    cp: &[f64],
    jobs: usize,
    fixed_threads: Option<usize>,
) -> Option<(usize, usize)> {
    let free = jobs.saturating_sub(cores_busy);
    let expensive_ready = ready.iter().filter(|&&i| expensive(i)).count();
    let best = ready
        .iter()
        .copied()
        .filter(|&i| !expensive(i) || free > 0)
        .max_by(|&a, &b| cp[a].total_cmp(&cp[b]).then(b.cmp(&a)))?;
    let threads = match (expensive(best), fixed_threads) {
        (false, _) => 1,
        (true, Some(t)) => t.max(1),
        (true, None) => (free / expensive_ready.max(1)).max(1),
    };
    Some((best, threads))
}

/// How [`estimate_wall`] runs the nodes.
pub struct WallModel<'a> {
    /// Cores (the executor's `jobs`), or the batch system's concurrent jobs.
    pub jobs: usize,
    /// Threads of every expensive node (a batch job's cpus); `None`: the
    /// local executor's rule (spare cores go to the last runnable nodes).
    pub fixed_threads: Option<usize>,
    /// Wall seconds of node `i` (index into the nodes given) on `threads`
    /// threads.
    pub wall_of: &'a dyn Fn(usize, usize) -> f64,
}

/// The wall time of running `nodes` (topologically ordered; dependencies
/// outside the list count as done) with the executor's policy: longest
/// critical path first by `cpu` (estimated CPU seconds per node), spare
/// cores to the last runnable expensive nodes, at most `jobs` at once.
/// An event simulation of [`run`]'s scheduler, for `plan`.
pub fn estimate_wall(nodes: &[&NodeSpec], cpu: &[f64], model: &WallModel) -> f64 {
    let n = nodes.len();
    let pos: HashMap<&str, usize> = nodes
        .iter()
        .enumerate()
        .map(|(i, s)| (s.id.as_str(), i))
        .collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut missing = vec![0usize; n];
    for (i, s) in nodes.iter().enumerate() {
        for d in &s.deps {
            if let Some(&j) = pos.get(d.as_str()) {
                dependents[j].push(i);
                missing[i] += 1;
            }
        }
    }
    let est: BTreeMap<NodeId, f64> = nodes
        .iter()
        .zip(cpu)
        .map(|(s, &c)| (s.id.clone(), c))
        .collect();
    let cp = critical_paths(nodes, &dependents, &est);
    let expensive = |i: usize| nodes[i].cost == Cost::Expensive;
    let jobs = model.jobs.max(1);
    let mut ready: Vec<usize> = (0..n).filter(|&i| missing[i] == 0).collect();
    // (finish time, node, threads)
    let mut running: Vec<(f64, usize, usize)> = Vec::new();
    let (mut now, mut busy) = (0.0f64, 0usize);
    loop {
        while running.len() < jobs
            && let Some((i, t)) = pick(&ready, busy, &expensive, &cp, jobs, model.fixed_threads)
        {
            ready.retain(|&r| r != i);
            if expensive(i) {
                busy += t;
            }
            running.push((now + (model.wall_of)(i, t).max(0.0), i, t));
        }
        let Some(k) = (0..running.len()).min_by(|&a, &b| running[a].0.total_cmp(&running[b].0))
        else {
            return now;
        };
        let (t_end, i, t) = running.swap_remove(k);
        now = t_end;
        if expensive(i) {
            busy -= t;
        }
        for &j in &dependents[i] {
            missing[j] -= 1;
            if missing[j] == 0 {
                ready.push(j);
            }
        }
    }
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
    let ready = (0..n).filter(|&i| missing_deps[i] == 0).collect();
    let cp = critical_paths(&closure, &dependents, &opts.estimates);
    let expensive = |i: usize| closure[i].cost == Cost::Expensive;
    let jobs = opts.jobs.max(1);
    let state = Mutex::new(State {
        ready,
        missing_deps,
        status: vec![Status::Waiting; n],
        outputs: vec![None; n],
        failures: vec![None; n],
        running: 0,
        cores_busy: 0,
        threads: vec![0; n],
        cpu: CpuMeter {
            last: process_cpu_seconds(),
            acc: vec![0.0; n],
        },
        stop: false,
    });
    let wake = Condvar::new();
    let workers = jobs.min(n.max(1));
    // The CPU time node `i` has spent so far (settles the meter first).
    let cpu_of = |i: usize| {
        let mut st = state.lock().expect("executor state poisoned");
        let State { cpu, threads, .. } = &mut *st;
        cpu.settle(threads);
        cpu.acc[i]
    };

    let worker = || {
        loop {
            let (i, threads, upstream) = {
                let mut st = state.lock().expect("executor state poisoned");
                let (i, threads) = loop {
                    if !st.stop
                        && let Some(p) = pick(&st.ready, st.cores_busy, &expensive, &cp, jobs, None)
                    {
                        break p;
                    }
                    if st.running == 0 && (st.stop || st.ready.is_empty()) {
                        return;
                    }
                    st = wake.wait(st).expect("executor state poisoned");
                };
                st.ready.retain(|&r| r != i);
                let State {
                    cpu, threads: held, ..
                } = &mut *st;
                cpu.settle(held);
                st.running += 1;
                st.threads[i] = threads;
                if closure[i].cost == Cost::Expensive {
                    st.cores_busy += threads;
                }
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
                (i, threads, upstream)
            };
            let node = closure[i];
            let outcome = catch_unwind(AssertUnwindSafe(|| {
                let run = NodeRun {
                    threads,
                    cpu_seconds: &|| cpu_of(i),
                };
                process(
                    node,
                    evaluator,
                    cache,
                    &lock,
                    &opts.namespace,
                    &upstream,
                    observer,
                    &run,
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
            let State {
                cpu, threads: held, ..
            } = &mut *st;
            cpu.settle(held);
            st.running -= 1;
            st.threads[i] = 0;
            if node.cost == Cost::Expensive {
                st.cores_busy -= threads;
            }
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
            st.ready.push(j);
        }
    }
}

/// How the executor runs one node: its threads and its CPU clock.
struct NodeRun<'a> {
    threads: usize,
    /// CPU seconds the node has used so far (its share of the process).
    cpu_seconds: &'a dyn Fn() -> f64,
}

fn process<E: Evaluator + ?Sized>(
    node: &NodeSpec,
    evaluator: &E,
    cache: &Cache,
    lock: &CacheLock,
    namespace: &str,
    upstream: &[(NodeId, Arc<CachedOutput>)],
    observer: &dyn Observer,
    run: &NodeRun,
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
            // A run killed between committing an entry and removing its
            // work area leaves checkpoints of a finished result behind:
            // they are of no further use, so the next run removes them.
            if let Err(e) = cache.remove_work_area(&key) {
                return fail(Some(&resolved), format!("removing the work area: {e}"));
            }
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
    let recorder = CostRecorder::default();
    let ctx = EvalContext {
        node_id: &node.id,
        work_dir: work.path(),
        progress: &progress,
        planning: false,
        key: &key,
        jobs_dir: &jobs_dir,
        work_area: Some(&work_area),
        threads: run.threads,
        cost: &recorder,
    };
    let t0 = Instant::now();
    let cpu0 = (run.cpu_seconds)();
    let output = match evaluator.evaluate(node, &resolved, &up, &ctx) {
        Ok(o) => o,
        Err(e) => return fail(Some(&resolved), e.to_string()),
    };
    let wall_seconds = t0.elapsed().as_secs_f64();
    let (child_cpu, metrics) = recorder.take();
    let cost = RunCost {
        cpu_seconds: (run.cpu_seconds)() - cpu0 + child_cpu,
        threads: run.threads,
        metrics,
    };
    let entry = NewEntry {
        node_id: &node.id,
        kind: &node.kind,
        inputs: &node.inputs,
        resolved: &resolved,
        wall_seconds,
        cost: Some(&cost),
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
