//! The worker side: what a Slurm task runs (`demflow worker --job SPEC`).
//!
//! The worker evaluates one node with the application's evaluator, commits
//! the result to the cache atomically ([`Cache::put`]) and then writes the
//! completion marker `done.json` (success or failure). It never touches
//! manifests: the driver records those when it collects the result.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::time::Instant;

use demflow_core::{
    Cache, CachedOutput, EvalContext, Evaluator, NewEntry, NodeSpec, ProgressEvent, node_key,
};

use crate::SlurmError;
use crate::records::{CompletionMarker, JobSpec, RECORD_FORMAT, io_err, now_unix};

fn host() -> String {
    std::env::var("SLURMD_NODENAME")
        .ok()
        .or_else(|| fs::read_to_string("/proc/sys/kernel/hostname").ok())
        .map(|h| h.trim().to_owned())
        .unwrap_or_else(|| "unknown".into())
}

fn slurm_task() -> Option<String> {
    match (
        std::env::var("SLURM_ARRAY_JOB_ID"),
        std::env::var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Ok(j), Ok(t)) => Some(format!("{j}_{t}")),
        _ => std::env::var("SLURM_JOB_ID").ok(),
    }
}

fn marker(
    success: bool,
    error: Option<String>,
    output_hash: Option<String>,
    wall: f64,
) -> CompletionMarker {
    CompletionMarker {
        format: RECORD_FORMAT,
        success,
        exit_status: if success { 0 } else { 1 },
        error,
        output_hash,
        slurm_task: slurm_task(),
        host: host(),
        wall_seconds: wall,
        finished_unix: now_unix(),
    }
}

/// Records that the job failed before it could evaluate (e.g. the campaign
/// no longer loads): writes a failure marker with `message`.
pub fn fail_job(spec: &JobSpec, message: &str) -> Result<(), SlurmError> {
    spec.job_dir()
        .write_marker(&marker(false, Some(message.to_owned()), None, 0.0))
}

/// Hard-links (or, across filesystems, copies) `files` from `from` to `to`.
pub(crate) fn link_files(from: &Path, to: &Path, files: &[String]) -> Result<(), SlurmError> {
    for f in files {
        let (src, dst) = (from.join(f), to.join(f));
        if let Some(parent) = dst.parent() {
            fs::create_dir_all(parent).map_err(io_err(parent))?;
        }
        if fs::hard_link(&src, &dst).is_err() {
            fs::copy(&src, &dst).map_err(io_err(&src))?;
        }
    }
    Ok(())
}

/// Runs the job described by `spec` with `evaluator`, whose current view of
/// the node is `node` (the application rebuilds it from its campaign; it
/// must give the spec's key, else the campaign changed since submission
/// and the job fails instead of committing a result under a wrong key).
///
/// Always writes the completion marker, after the cache commit. Returns the
/// committed entry, or the error that the marker also records.
pub fn execute_job<E: Evaluator + ?Sized>(
    spec: &JobSpec,
    node: &NodeSpec,
    evaluator: &E,
    progress: &(dyn Fn(ProgressEvent) + Sync),
) -> Result<CachedOutput, SlurmError> {
    let jd = spec.job_dir();
    let t0 = Instant::now();
    let result = execute_inner(spec, node, evaluator, progress);
    let wall = t0.elapsed().as_secs_f64();
    let m = match &result {
        Ok(out) => marker(true, None, Some(out.output_hash.clone()), wall),
        // The driver adds the node id itself.
        Err(SlurmError::Worker { message, .. }) => marker(false, Some(message.clone()), None, wall),
        Err(e) => marker(false, Some(e.to_string()), None, wall),
    };
    jd.write_marker(&m)?;
    result
}

fn execute_inner<E: Evaluator + ?Sized>(
    spec: &JobSpec,
    node: &NodeSpec,
    evaluator: &E,
    progress: &(dyn Fn(ProgressEvent) + Sync),
) -> Result<CachedOutput, SlurmError> {
    let failed = |message: String| SlurmError::Worker {
        node: spec.node.id.clone(),
        message,
    };
    let jd = spec.job_dir();
    fs::create_dir_all(jd.path()).map_err(io_err(jd.path()))?;
    // A second worker for the same key (a resubmission racing a slow
    // filesystem) waits here and then finds the entry committed.
    let lock_path = jd.lock_path();
    let lock = fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(io_err(&lock_path))?;
    lock.lock().map_err(io_err(&lock_path))?;

    let cache = Cache::open(&spec.cache_dir).map_err(|e| failed(e.to_string()))?;
    // A verified entry is the result; a damaged one is recomputed (`put`
    // quarantines it when the commit meets it).
    if let demflow_core::Lookup::Hit(hit) = cache
        .lookup_node(&spec.key, &spec.node.id)
        .map_err(|e| failed(e.to_string()))?
    {
        return Ok(hit);
    }
    let mut upstream_owned: BTreeMap<String, CachedOutput> = BTreeMap::new();
    for (id, key) in &spec.upstream {
        let o = cache
            .get(key)
            .map_err(|e| failed(format!("reading upstream `{id}`: {e}")))?
            .ok_or_else(|| {
                failed(format!(
                    "upstream `{id}` (key {}) is not in the cache {}",
                    key.short(),
                    spec.cache_dir.display()
                ))
            })?;
        upstream_owned.insert(id.clone(), o);
    }
    let upstream: BTreeMap<String, &CachedOutput> =
        upstream_owned.iter().map(|(k, v)| (k.clone(), v)).collect();
    let resolved = evaluator
        .resolve(node, &upstream)
        .map_err(|e| failed(format!("resolving inputs: {e}")))?;
    let key = node_key(&node.kind, &node.inputs, &resolved).map_err(|e| failed(e.to_string()))?;
    if key != spec.key {
        return Err(failed(format!(
            "the node's key is now {} but the job was submitted for {}: the campaign or its inputs changed since submission; rerun `demflow run`",
            key.short(),
            spec.key.short()
        )));
    }

    // The work directory lives in the job dir, not in the cache's tmp/:
    // a driver that restarts meanwhile cleans tmp/ when it takes the lock.
    // Work dirs of killed attempts (TIMEOUT, OUT_OF_MEMORY) are debris:
    // holding the worker lock, nobody else uses them.
    if let Ok(rd) = fs::read_dir(jd.path()) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with("work-") {
                let _ = fs::remove_dir_all(e.path());
            }
        }
    }
    let work = jd
        .path()
        .join(format!("work-{}-{}", std::process::id(), now_unix()));
    fs::create_dir_all(&work).map_err(io_err(&work))?;
    let jobs_dir = spec.cache_dir.join("jobs");
    let work_area = cache.work_area(&spec.key);
    // The task's CPUs (`--cpus-per-task`) are the simulation's threads.
    let threads = std::env::var("SLURM_CPUS_PER_TASK")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(1);
    let recorder = demflow_core::CostRecorder::default();
    let ctx = EvalContext {
        node_id: &node.id,
        work_dir: &work,
        progress,
        planning: false,
        key: &spec.key,
        jobs_dir: &jobs_dir,
        work_area: Some(&work_area),
        threads,
        cost: &recorder,
    };
    // One worker process evaluates one node: its CPU time is the node's.
    let cpu0 = demflow_core::exec::process_cpu_seconds();
    let t0 = Instant::now();
    let output = evaluator
        .evaluate(node, &resolved, &upstream, &ctx)
        .map_err(|e| failed(e.to_string()));
    let wall_seconds = t0.elapsed().as_secs_f64();
    let output = match output {
        Ok(o) => o,
        Err(e) => {
            let _ = fs::remove_dir_all(&work);
            return Err(e);
        }
    };
    let (child_cpu, metrics) = recorder.take();
    let cost = demflow_core::RunCost {
        cpu_seconds: demflow_core::exec::process_cpu_seconds() - cpu0 + child_cpu,
        threads,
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
    // The commit goes through a fresh tmp/ dir (the only kind `put`
    // accepts). A driver taking the cache lock right then would remove
    // it, so retry a few times; the files stay in `work` until committed.
    let mut last = None;
    for _ in 0..3 {
        let wd = cache.new_work_dir().map_err(|e| failed(e.to_string()))?;
        if let Err(e) = link_files(&work, wd.path(), &output.files) {
            last = Some(e.to_string());
            continue;
        }
        match cache.put(&spec.key, wd, &output, entry) {
            Ok(c) => {
                let _ = fs::remove_dir_all(&work);
                cache
                    .remove_work_area(&spec.key)
                    .map_err(|e| failed(format!("removing the work area: {e}")))?;
                return Ok(c);
            }
            Err(e) => last = Some(e.to_string()),
        }
    }
    let _ = fs::remove_dir_all(&work);
    Err(failed(format!(
        "committing the result: {}",
        last.unwrap_or_default()
    )))
}
