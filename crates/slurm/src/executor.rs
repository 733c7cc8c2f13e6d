//! The driver side: [`SlurmEvaluator`], an [`Evaluator`] that runs cheap
//! nodes in the driver and submits expensive ones to Slurm.
//!
//! Three kinds of thread cooperate:
//!
//! * the core's worker threads call [`Evaluator::evaluate`]; for an
//!   expensive node it writes the job spec, asks the submitter for a
//!   submission (or re-attaches to an earlier one) and blocks until the
//!   poller says the job finished;
//! * one submitter thread collects the requests that arrive within
//!   [`ExecutorConfig::submit_window`] into one `sbatch --array` job;
//! * one poller thread checks the completion markers and makes ONE
//!   scheduler query per [`ExecutorConfig::poll_interval`] for all jobs
//!   being waited on.
//!
//! Nodes of one design become ready together, and the core runs them on
//! `jobs` threads: give the core a high job count (the CLI uses the number
//! of nodes) so that they are all submitted in one array.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use demflow_core::{
    CachedOutput, Cost, EvalContext, Evaluator, NodeError, NodeId, NodeSpec, Output,
};
use serde_json::Value;

use crate::SlurmError;
use crate::config::ExecutorConfig;
use crate::records::{
    CompletionMarker, JobDir, JobSpec, RECORD_FORMAT, SubmissionRecord, io_err, now_unix,
};
use crate::script::{BatchScript, render};
use crate::slurm::{JobState, SlurmCli, TaskState};
use crate::worker::link_files;

/// How the driver starts workers and what they need to rebuild the evaluator.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// The worker command, e.g. `[demflow, worker, --job, {spec}]`
    /// ([`crate::SPEC_PLACEHOLDER`] is replaced by the spec path, or the
    /// path is appended).
    pub worker_command: Vec<String>,
    /// Stored in every [`JobSpec::app`] (demflow: campaign path, engine).
    pub app: Value,
    /// The jobs' working directory (`--chdir`); default: the current one.
    pub workdir: Option<PathBuf>,
    /// Resubmit a failed simulation up to this many times in this run
    /// (a failure recorded by an earlier run counts as one to resubmit).
    pub retry: u32,
    /// The Slurm tools.
    pub cli: SlurmCli,
}

/// Why a job did not produce its result.
#[derive(Clone, Debug, PartialEq)]
pub struct JobFailure {
    /// The task, `<array job id>_<index>`.
    pub task: String,
    /// Slurm's final state (or what is known of it).
    pub state: String,
    /// Exit code, when known.
    pub exit_code: Option<i32>,
    /// The worker's own error, from its completion marker.
    pub error: Option<String>,
    /// The task's log file.
    pub log: PathBuf,
    /// Whether this failure happened before this driver started.
    pub earlier_run: bool,
}

impl JobFailure {
    fn to_node_error(&self, retries: u32) -> NodeError {
        let exit = self
            .exit_code
            .map(|c| format!(" (exit code {c})"))
            .unwrap_or_default();
        let mut msg = format!("Slurm job {} ended {}{exit}", self.task, self.state);
        if let Some(e) = &self.error {
            msg.push_str(&format!(": {e}"));
        }
        msg.push_str(&format!("; log: {}", self.log.display()));
        let mut err = NodeError::new(msg);
        if retries > 0 {
            err = err.with_detail(format!("gave up after {retries} resubmission(s) (--retry)"));
        }
        if self.earlier_run {
            err = err.with_detail("the job was submitted by an earlier driver run; `demflow run --retry 1` resubmits it");
        }
        for line in log_tail(&self.log, 8) {
            err = err.with_detail(format!("log | {line}"));
        }
        err
    }
}

fn log_tail(path: &Path, n: usize) -> Vec<String> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// What waiting on a submission ended with.
#[derive(Clone, Debug)]
enum Waited {
    Success,
    Failed(JobFailure),
    /// The record had no job id and the scheduler does not know its name:
    /// `sbatch` never got through (the driver died during it).
    NeverSubmitted,
}

struct Watch {
    dir: JobDir,
    rec: SubmissionRecord,
    live: Option<JobState>,
    gone_since: Option<Instant>,
    done: Option<Waited>,
    earlier_run: bool,
}

struct SubmitRequest {
    dir: JobDir,
    jobs_dir: PathBuf,
    attempt: u32,
    reply: mpsc::Sender<Result<SubmissionRecord, String>>,
}

struct Shared {
    cfg: ExecutorConfig,
    opts: SlurmOptions,
    workdir: PathBuf,
    run_id: String,
    batch_seq: AtomicU64,
    stop: AtomicBool,
    queue: Mutex<Vec<SubmitRequest>>,
    queue_cv: Condvar,
    watches: Mutex<HashMap<String, Watch>>,
    /// Signalled by the poller after each round and on stop.
    changed: Condvar,
    /// Wakes the poller early (new watch, stop).
    poke: Condvar,
    poke_flag: Mutex<bool>,
    /// The last scheduler query problem, shown as progress.
    query_error: Mutex<Option<String>>,
}

/// An [`Evaluator`] that delegates cheap nodes to `inner` in this process
/// and runs expensive nodes as Slurm array tasks (see the module docs).
/// Dropping it stops its threads; submitted jobs keep running and a later
/// driver re-attaches to them.
pub struct SlurmEvaluator<E> {
    inner: E,
    shared: Arc<Shared>,
    threads: Mutex<Vec<JoinHandle<()>>>,
}

fn run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let h = blake3::hash(format!("{}-{nanos}", std::process::id()).as_bytes());
    h.to_hex()[..10].to_string()
}

impl<E: Evaluator> SlurmEvaluator<E> {
    /// Starts the submitter and poller threads.
    pub fn new(
        inner: E,
        cfg: ExecutorConfig,
        opts: SlurmOptions,
    ) -> Result<SlurmEvaluator<E>, SlurmError> {
        cfg.validate()?;
        if opts.worker_command.is_empty() {
            return Err(SlurmError::Config {
                field: "worker_command".into(),
                message: "must name the worker program".into(),
            });
        }
        let workdir = match &opts.workdir {
            Some(w) => w.clone(),
            None => std::env::current_dir().map_err(io_err(Path::new(".")))?,
        };
        let shared = Arc::new(Shared {
            cfg,
            opts,
            workdir,
            run_id: run_id(),
            batch_seq: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            queue: Mutex::new(Vec::new()),
            queue_cv: Condvar::new(),
            watches: Mutex::new(HashMap::new()),
            changed: Condvar::new(),
            poke: Condvar::new(),
            poke_flag: Mutex::new(false),
            query_error: Mutex::new(None),
        });
        let s1 = shared.clone();
        let s2 = shared.clone();
        let threads = vec![
            std::thread::Builder::new()
                .name("slurm-submit".into())
                .spawn(move || submitter(&s1))
                .map_err(io_err(Path::new("<thread>")))?,
            std::thread::Builder::new()
                .name("slurm-poll".into())
                .spawn(move || poller(&s2))
                .map_err(io_err(Path::new("<thread>")))?,
        ];
        Ok(SlurmEvaluator {
            inner,
            shared,
            threads: Mutex::new(threads),
        })
    }

    /// This driver's run id (part of every job name it submits).
    pub fn run_id(&self) -> &str {
        &self.shared.run_id
    }

    /// The wrapped evaluator.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E> Drop for SlurmEvaluator<E> {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.queue_cv.notify_all();
        poke(&self.shared);
        self.shared.changed.notify_all();
        for t in self.threads.lock().expect("not poisoned").drain(..) {
            let _ = t.join();
        }
    }
}

fn poke(s: &Shared) {
    *s.poke_flag.lock().expect("not poisoned") = true;
    s.poke.notify_all();
}

impl<E: Evaluator> Evaluator for SlurmEvaluator<E> {
    fn resolve(
        &self,
        node: &NodeSpec,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
    ) -> Result<BTreeMap<String, Value>, NodeError> {
        self.inner.resolve(node, upstream)
    }

    fn cost(&self, node: &NodeSpec, resolved: &BTreeMap<String, Value>) -> Cost {
        self.inner.cost(node, resolved)
    }

    fn evaluate(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        if self.inner.cost(node, resolved) == Cost::Cheap || ctx.planning {
            return self.inner.evaluate(node, resolved, upstream, ctx);
        }
        self.remote(node, resolved, upstream, ctx)
    }
}

impl<E: Evaluator> SlurmEvaluator<E> {
    fn remote(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let s = &self.shared;
        let ne = |e: SlurmError| NodeError::new(e.to_string());
        let jobs_dir = ctx.jobs_dir.to_path_buf();
        let cache_dir = jobs_dir.parent().map(Path::to_path_buf).ok_or_else(|| {
            NodeError::new(format!(
                "jobs dir {} has no parent (the cache root)",
                jobs_dir.display()
            ))
        })?;
        let cache_dir = std::fs::canonicalize(&cache_dir).unwrap_or(cache_dir);
        // Absolute, so that records and logs name paths valid anywhere.
        let abs_jobs_dir = cache_dir.join("jobs");
        let jd = JobDir::new(&abs_jobs_dir, ctx.key);
        let spec = JobSpec {
            format: RECORD_FORMAT,
            node: node.clone(),
            key: ctx.key.clone(),
            resolved: resolved.clone(),
            upstream: upstream
                .iter()
                .map(|(id, o)| (id.clone(), o.key.clone()))
                .collect(),
            cache_dir: cache_dir.clone(),
            app: s.opts.app.clone(),
        };
        let cache =
            demflow_core::Cache::open(&cache_dir).map_err(|e| NodeError::new(e.to_string()))?;
        if jd.marker().map_err(ne)?.is_some_and(|m| m.success) && !cache.contains(ctx.key) {
            // Committed once, then removed from the cache (gc): compute anew.
            jd.archive_attempt().map_err(ne)?;
        }
        let mut attempt = 0;
        let mut retried = 0;
        // What an earlier driver left: a marker decides; else a record to
        // re-attach to; else nothing, and we submit.
        let mut outcome = match (jd.marker().map_err(ne)?, jd.submitted().map_err(ne)?) {
            (Some(m), rec) => {
                attempt = rec.as_ref().map(|r| r.attempt).unwrap_or(0);
                from_marker(&m, rec.as_ref(), &jd, true)
            }
            (None, Some(rec)) => {
                attempt = rec.attempt;
                ctx.report(None, format!("re-attached to Slurm job {}", rec.task_id()));
                self.wait(&jd, rec, true, ctx)
            }
            (None, None) => {
                jd.write_spec(&spec).map_err(ne)?;
                let rec = self.submit(&jd, &abs_jobs_dir, 0, ctx)?;
                self.wait(&jd, rec, false, ctx)
            }
        };
        loop {
            match outcome {
                Waited::Success => break,
                Waited::NeverSubmitted => {
                    jd.remove_submitted().map_err(ne)?;
                    jd.write_spec(&spec).map_err(ne)?;
                    let rec = self.submit(&jd, &abs_jobs_dir, attempt, ctx)?;
                    outcome = self.wait(&jd, rec, false, ctx);
                }
                Waited::Failed(f) => {
                    // `retry` counts the resubmissions of this run, so that
                    // a rerun after raising a time limit gets them again.
                    if retried >= s.opts.retry {
                        return Err(f.to_node_error(retried));
                    }
                    retried += 1;
                    attempt += 1;
                    ctx.report(
                        None,
                        format!(
                            "job {} ended {}; resubmitting (retry {attempt})",
                            f.task, f.state
                        ),
                    );
                    jd.archive_attempt().map_err(ne)?;
                    jd.write_spec(&spec).map_err(ne)?;
                    let rec = self.submit(&jd, &abs_jobs_dir, attempt, ctx)?;
                    outcome = self.wait(&jd, rec, false, ctx);
                }
            }
        }
        // The worker committed the entry; hand the core the same output
        // (its own commit then finds the entry and keeps it).
        // Verified like every read: a damaged commit is an error, not a value.
        let hit = cache
            .get(ctx.key)
            .map_err(|e| NodeError::new(e.to_string()))?
            .ok_or_else(|| {
                NodeError::new(format!(
                    "the worker reported success but the cache {} has no entry for key {}",
                    cache_dir.display(),
                    ctx.key.short()
                ))
            })?;
        link_files(&hit.dir, ctx.work_dir, &hit.files).map_err(ne)?;
        Ok(Output {
            value: hit.value.clone(),
            files: hit.files.clone(),
        })
    }

    fn submit(
        &self,
        jd: &JobDir,
        jobs_dir: &Path,
        attempt: u32,
        ctx: &EvalContext,
    ) -> Result<SubmissionRecord, NodeError> {
        let s = &self.shared;
        let (tx, rx) = mpsc::channel();
        s.queue.lock().expect("not poisoned").push(SubmitRequest {
            dir: jd.clone(),
            jobs_dir: jobs_dir.to_path_buf(),
            attempt,
            reply: tx,
        });
        s.queue_cv.notify_all();
        let rec = rx
            .recv()
            .map_err(|_| NodeError::new("the Slurm submitter stopped"))?
            .map_err(NodeError::new)?;
        ctx.report(None, format!("submitted as Slurm job {}", rec.task_id()));
        Ok(rec)
    }

    fn wait(
        &self,
        jd: &JobDir,
        rec: SubmissionRecord,
        earlier_run: bool,
        ctx: &EvalContext,
    ) -> Waited {
        let s = &self.shared;
        let key = jd.path().to_string_lossy().into_owned();
        s.watches.lock().expect("not poisoned").insert(
            key.clone(),
            Watch {
                dir: jd.clone(),
                rec,
                live: None,
                gone_since: None,
                done: None,
                earlier_run,
            },
        );
        // Not while holding `watches`: the poller takes `poke_flag` first.
        poke(s);
        let mut w = s.watches.lock().expect("not poisoned");
        let mut shown: Option<String> = None;
        loop {
            let watch = w.get(&key).expect("our watch stays until we remove it");
            if let Some(done) = watch.done.clone() {
                w.remove(&key);
                return done;
            }
            let mut status = match &watch.live {
                Some(st) => format!("Slurm job {} {}", watch.rec.task_id(), st),
                None => format!("Slurm job {} submitted", watch.rec.task_id()),
            };
            if let Some(e) = s.query_error.lock().expect("not poisoned").as_ref() {
                status.push_str(&format!(" (scheduler query failed: {e})"));
            }
            if shown.as_ref() != Some(&status) {
                let fraction = matches!(watch.live, Some(JobState::Running)).then_some(0.0);
                ctx.report(fraction, status.clone());
                shown = Some(status);
            }
            if s.stop.load(Ordering::SeqCst) {
                w.remove(&key);
                return Waited::Failed(JobFailure {
                    task: shown.unwrap_or_default(),
                    state: "UNKNOWN (driver stopping)".into(),
                    exit_code: None,
                    error: None,
                    log: PathBuf::new(),
                    earlier_run: false,
                });
            }
            w = s
                .changed
                .wait_timeout(w, Duration::from_secs(1))
                .expect("not poisoned")
                .0;
        }
    }
}

fn from_marker(
    m: &CompletionMarker,
    rec: Option<&SubmissionRecord>,
    jd: &JobDir,
    earlier_run: bool,
) -> Waited {
    if m.success {
        return Waited::Success;
    }
    Waited::Failed(JobFailure {
        task: rec
            .map(|r| r.task_id())
            .or_else(|| m.slurm_task.clone())
            .unwrap_or_else(|| "?".into()),
        state: "FAILED".into(),
        exit_code: Some(m.exit_status),
        error: m.error.clone(),
        log: rec
            .map(|r| r.log.clone())
            .unwrap_or_else(|| jd.path().to_path_buf()),
        earlier_run,
    })
}

fn submitter(s: &Shared) {
    loop {
        {
            let mut q = s.queue.lock().expect("not poisoned");
            while q.is_empty() && !s.stop.load(Ordering::SeqCst) {
                q = s.queue_cv.wait(q).expect("not poisoned");
            }
            if s.stop.load(Ordering::SeqCst) {
                for r in q.drain(..) {
                    let _ = r.reply.send(Err("the driver is stopping".into()));
                }
                return;
            }
        }
        // Let the other nodes that became ready with this one arrive.
        let deadline = Instant::now() + Duration::from_secs_f64(s.cfg.submit_window);
        while Instant::now() < deadline && !s.stop.load(Ordering::SeqCst) {
            std::thread::sleep(
                Duration::from_millis(20).min(deadline.saturating_duration_since(Instant::now())),
            );
        }
        let batch: Vec<SubmitRequest> = {
            let mut q = s.queue.lock().expect("not poisoned");
            let n = q.len().min(s.cfg.max_array_size);
            q.drain(..n).collect()
        };
        if !batch.is_empty() {
            submit_batch(s, batch);
        }
    }
}

fn submit_batch(s: &Shared, batch: Vec<SubmitRequest>) {
    let seq = s.batch_seq.fetch_add(1, Ordering::SeqCst);
    let job_name = format!("demflow-{}-{seq}", s.run_id);
    let jobs_dir = &batch[0].jobs_dir;
    let bdir = jobs_dir.join("batches").join(&job_name);
    let result = (|| -> Result<Vec<SubmissionRecord>, SlurmError> {
        std::fs::create_dir_all(&bdir).map_err(io_err(&bdir))?;
        let specs: Vec<PathBuf> = batch.iter().map(|r| r.dir.spec_path()).collect();
        let script = render(
            &s.cfg,
            &BatchScript {
                job_name: &job_name,
                specs: &specs,
                log_dir: &bdir,
                workdir: &s.workdir,
                worker: &s.opts.worker_command,
            },
        );
        let script_path = bdir.join("job.sh");
        crate::records::write_atomic(&script_path, script.as_bytes())?;
        let mut recs: Vec<SubmissionRecord> = batch
            .iter()
            .enumerate()
            .map(|(i, r)| SubmissionRecord {
                format: RECORD_FORMAT,
                job_id: None,
                array_index: i as u32,
                job_name: job_name.clone(),
                run_id: s.run_id.clone(),
                submitted_unix: now_unix(),
                log: bdir.join(format!("{i}.log")),
                attempt: r.attempt,
            })
            .collect();
        // Recorded before sbatch: a driver killed during it finds the job
        // by name instead of submitting the node a second time.
        for (r, rec) in batch.iter().zip(&recs) {
            r.dir.write_submitted(rec)?;
        }
        let id = match s.opts.cli.submit(&script_path) {
            Ok(id) => id,
            Err(e) => {
                for r in &batch {
                    let _ = r.dir.remove_submitted();
                }
                return Err(e);
            }
        };
        for (r, rec) in batch.iter().zip(recs.iter_mut()) {
            rec.job_id = Some(id.clone());
            r.dir.write_submitted(rec)?;
        }
        Ok(recs)
    })();
    match result {
        Ok(recs) => {
            for (r, rec) in batch.into_iter().zip(recs) {
                let _ = r.reply.send(Ok(rec));
            }
        }
        Err(e) => {
            let msg = format!("submitting to Slurm: {e}");
            for r in batch {
                let _ = r.reply.send(Err(msg.clone()));
            }
        }
    }
}

fn poller(s: &Shared) {
    let interval = Duration::from_secs_f64(s.cfg.poll_interval);
    let grace = Duration::from_secs_f64(s.cfg.marker_grace);
    // Markers are cheap to check (one small file each): a finished job is
    // noticed within a fraction of the query interval. Bounded below so
    // that a shared filesystem is not hammered.
    let marker_period = (interval / 5).clamp(Duration::from_millis(100), Duration::from_secs(1));
    let has_open = || {
        s.watches
            .lock()
            .expect("not poisoned")
            .values()
            .any(|v| v.done.is_none())
    };
    loop {
        {
            // Idle until something is waited on.
            let mut f = s.poke_flag.lock().expect("not poisoned");
            while !*f && !s.stop.load(Ordering::SeqCst) && !has_open() {
                f = s
                    .poke
                    .wait_timeout(f, Duration::from_secs(1))
                    .expect("not poisoned")
                    .0;
            }
            *f = false;
        }
        if s.stop.load(Ordering::SeqCst) {
            s.changed.notify_all();
            return;
        }
        poll_once(s, grace);
        s.changed.notify_all();
        // At most one scheduler query per interval, however many jobs.
        let until = Instant::now() + interval;
        while Instant::now() < until && !s.stop.load(Ordering::SeqCst) {
            std::thread::sleep(marker_period.min(until.saturating_duration_since(Instant::now())));
            if check_markers(s) {
                s.changed.notify_all();
            }
        }
    }
}

/// Marks every watch whose marker appeared; returns whether any did.
fn check_markers(s: &Shared) -> bool {
    let pending: Vec<(String, JobDir)> = {
        let w = s.watches.lock().expect("not poisoned");
        w.iter()
            .filter(|(_, v)| v.done.is_none())
            .map(|(k, v)| (k.clone(), v.dir.clone()))
            .collect()
    };
    let mut any = false;
    for (k, dir) in pending {
        if let Ok(Some(m)) = dir.marker() {
            let mut w = s.watches.lock().expect("not poisoned");
            if let Some(v) = w.get_mut(&k)
                && v.done.is_none()
            {
                v.done = Some(from_marker(&m, Some(&v.rec), &v.dir, v.earlier_run));
                any = true;
            }
        }
    }
    any
}

fn poll_once(s: &Shared, grace: Duration) {
    check_markers(s);
    let (names, since) = {
        let w = s.watches.lock().expect("not poisoned");
        let open: Vec<&Watch> = w.values().filter(|v| v.done.is_none()).collect();
        let names: BTreeSet<String> = open.iter().map(|v| v.rec.job_name.clone()).collect();
        let since = open.iter().map(|v| v.rec.submitted_unix).min().unwrap_or(0);
        (names, since)
    };
    if names.is_empty() {
        return;
    }
    let tasks = match s.opts.cli.query(&names, since) {
        Ok(t) => {
            *s.query_error.lock().expect("not poisoned") = None;
            t
        }
        Err(e) => {
            // Never conclude anything from a failed query: the jobs may be
            // fine and the controller merely busy.
            *s.query_error.lock().expect("not poisoned") = Some(e.to_string());
            return;
        }
    };
    let by_name: HashMap<(String, Option<u32>), &TaskState> = tasks
        .iter()
        .map(|t| ((t.name.clone(), t.index), t))
        .collect();
    let by_id: HashMap<(String, Option<u32>), &TaskState> = tasks
        .iter()
        .map(|t| ((t.job_id.clone(), t.index), t))
        .collect();
    // A job that left the queue: recheck its marker (it may have finished
    // between the marker check and the query) and give the filesystem a
    // grace period before calling it failed.
    let mut need_final: BTreeSet<String> = BTreeSet::new();
    {
        let mut w = s.watches.lock().expect("not poisoned");
        for v in w.values_mut().filter(|v| v.done.is_none()) {
            let idx = Some(v.rec.array_index);
            let t = match &v.rec.job_id {
                Some(id) => by_id.get(&(id.clone(), idx)).copied(),
                None => by_name.get(&(v.rec.job_name.clone(), idx)).copied(),
            };
            if v.rec.job_id.is_none()
                && let Some(t) = t
            {
                v.rec.job_id = Some(t.job_id.clone());
                let _ = v.dir.write_submitted(&v.rec);
            }
            match t {
                Some(t) if t.state.is_active() => {
                    v.live = Some(t.state.clone());
                    v.gone_since = None;
                }
                _ => {
                    if let Ok(Some(m)) = v.dir.marker() {
                        v.done = Some(from_marker(&m, Some(&v.rec), &v.dir, v.earlier_run));
                        continue;
                    }
                    let since = *v.gone_since.get_or_insert_with(Instant::now);
                    if since.elapsed() < grace {
                        continue;
                    }
                    match (&v.rec.job_id, t) {
                        (None, _) => v.done = Some(Waited::NeverSubmitted),
                        (Some(_), Some(t)) => v.done = Some(failure(v, Some(t))),
                        (Some(id), None) => {
                            need_final.insert(id.clone());
                        }
                    }
                }
            }
        }
    }
    if need_final.is_empty() {
        return;
    }
    let finals = s.opts.cli.final_states(&need_final);
    let finals: HashMap<(String, Option<u32>), &TaskState> = finals
        .iter()
        .map(|t| ((t.job_id.clone(), t.index), t))
        .collect();
    let mut w = s.watches.lock().expect("not poisoned");
    for v in w
        .values_mut()
        .filter(|v| v.done.is_none() && v.gone_since.is_some_and(|g| g.elapsed() >= grace))
    {
        let Some(id) = v.rec.job_id.clone() else {
            continue;
        };
        if !need_final.contains(&id) {
            continue;
        }
        let t = finals.get(&(id, Some(v.rec.array_index))).copied();
        v.done = Some(failure(v, t));
    }
}

fn failure(v: &Watch, t: Option<&TaskState>) -> Waited {
    let state = match t {
        Some(t) if t.state == JobState::Completed => {
            "COMPLETED without a completion marker (the worker did not finish its job; see the log)".to_string()
        }
        Some(t) => t.state.to_string(),
        // Without accounting, a task cancelled while pending leaves no
        // record at all (not even in scontrol): that is the one way a
        // pending task vanishes.
        None if v.live == Some(JobState::Pending) => "CANCELLED (while pending; the scheduler kept no record)".into(),
        None => "UNKNOWN (gone from the queue without a completion marker; the scheduler no longer knows it)".into(),
    };
    Waited::Failed(JobFailure {
        task: v.rec.task_id(),
        state,
        exit_code: t.and_then(|t| t.exit_code).filter(|&c| c != 0),
        error: None,
        log: v.rec.log.clone(),
        earlier_run: v.earlier_run,
    })
}
