//! The files under `jobs_dir/<key>/` that make a submission survive the
//! driver: the job spec, the submission record and the completion marker.
//!
//! ```text
//! <cache>/jobs/<key>/
//!     spec.json          JobSpec: what the worker computes
//!     submitted.json     SubmissionRecord: job id, array index, run id, time, log
//!     done.json          CompletionMarker: written by the worker, last
//!     attempt-<n>-*.json records of earlier attempts (kept for `--retry`)
//!     worker.lock        held by a running worker
//!     work-<unique>/     the worker's evaluation directory
//! <cache>/jobs/batches/<job name>/
//!     job.sh, <index>.log
//! ```
//!
//! Every file is written to a temp file in the same directory, fsynced and
//! renamed, so a reader sees either the old or the new complete file.

use std::collections::BTreeMap;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use demflow_core::{Key, NodeId, NodeSpec};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::SlurmError;

/// Version of the record formats.
pub const RECORD_FORMAT: u32 = 1;

pub(crate) fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(io::Error) -> SlurmError + '_ {
    move |source| SlurmError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically (temp file in the same directory,
/// fsync, rename, directory fsync).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SlurmError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".tmp-")
        .tempfile_in(dir)
        .map_err(io_err(dir))?;
    tmp.write_all(bytes).map_err(io_err(path))?;
    tmp.as_file().sync_all().map_err(io_err(path))?;
    tmp.persist(path).map_err(|e| io_err(path)(e.error))?;
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), SlurmError> {
    write_atomic(
        path,
        &serde_json::to_vec_pretty(v).expect("records serialise"),
    )
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, SlurmError> {
    let bytes = match fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io_err(path)(e)),
    };
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|e| SlurmError::Corrupt {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// What a worker computes: one node, fully described.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// [`RECORD_FORMAT`].
    pub format: u32,
    /// The node as the driver saw it.
    pub node: NodeSpec,
    /// The key the result is committed under.
    pub key: Key,
    /// The node's resolved inputs.
    pub resolved: BTreeMap<String, Value>,
    /// Key of each dependency's cache entry (the worker reads them).
    pub upstream: BTreeMap<NodeId, Key>,
    /// The cache root (absolute; must be visible from the compute nodes).
    pub cache_dir: PathBuf,
    /// Application data for rebuilding the evaluator (for demflow: the
    /// campaign path and the engine override). Opaque to this crate.
    pub app: Value,
}

impl JobSpec {
    /// Reads a spec file.
    pub fn load(path: &Path) -> Result<JobSpec, SlurmError> {
        let spec: JobSpec = read_json(path)?.ok_or_else(|| SlurmError::Io {
            path: path.to_path_buf(),
            source: io::Error::new(io::ErrorKind::NotFound, "job spec not found"),
        })?;
        if spec.format != RECORD_FORMAT {
            return Err(SlurmError::Corrupt {
                path: path.to_path_buf(),
                message: format!(
                    "record format {} (this demflow reads {RECORD_FORMAT})",
                    spec.format
                ),
            });
        }
        Ok(spec)
    }

    /// The node's job directory.
    pub fn job_dir(&self) -> JobDir {
        JobDir::new(&self.cache_dir.join("jobs"), &self.key)
    }
}

/// One submission of a node: written (without `job_id`) just before
/// `sbatch`, completed with the job id right after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubmissionRecord {
    /// [`RECORD_FORMAT`].
    pub format: u32,
    /// Slurm's array job id; `None` while `sbatch` is in flight (a driver
    /// killed then finds the job by its name).
    pub job_id: Option<String>,
    /// Index of this node in the array.
    pub array_index: u32,
    /// The array's job name (`demflow-<run id>-<n>`), unique per submission.
    pub job_name: String,
    /// The driver run that submitted it.
    pub run_id: String,
    /// Submission time, seconds since the Unix epoch.
    pub submitted_unix: u64,
    /// The task's log file (`sbatch --output`).
    pub log: PathBuf,
    /// 0 for the first submission, n for the n-th `--retry`.
    pub attempt: u32,
}

impl SubmissionRecord {
    /// `<array job id>_<index>`, as Slurm names the task (`?` while unknown).
    pub fn task_id(&self) -> String {
        format!(
            "{}_{}",
            self.job_id.as_deref().unwrap_or("?"),
            self.array_index
        )
    }
}

/// Written by the worker when it is done, success or failure; its presence
/// (not the appearance of an output file) says the job finished.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompletionMarker {
    /// [`RECORD_FORMAT`].
    pub format: u32,
    /// Whether the result was committed to the cache.
    pub success: bool,
    /// The worker's exit status.
    pub exit_status: i32,
    /// The error, on failure.
    pub error: Option<String>,
    /// The committed output's hash, on success.
    pub output_hash: Option<String>,
    /// Slurm task id (`SLURM_ARRAY_JOB_ID_SLURM_ARRAY_TASK_ID`) if run under Slurm.
    pub slurm_task: Option<String>,
    /// Host that ran the worker.
    pub host: String,
    /// Evaluation wall time.
    pub wall_seconds: f64,
    /// Completion time, seconds since the Unix epoch.
    pub finished_unix: u64,
}

/// `jobs_dir/<key>/` of one node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobDir {
    dir: PathBuf,
}

impl JobDir {
    /// The job directory of `key` under `jobs_dir`.
    pub fn new(jobs_dir: &Path, key: &Key) -> JobDir {
        JobDir {
            dir: jobs_dir.join(key.as_str()),
        }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// `spec.json`.
    pub fn spec_path(&self) -> PathBuf {
        self.dir.join("spec.json")
    }

    /// `submitted.json`.
    pub fn submitted_path(&self) -> PathBuf {
        self.dir.join("submitted.json")
    }

    /// `done.json`.
    pub fn marker_path(&self) -> PathBuf {
        self.dir.join("done.json")
    }

    /// `worker.lock`.
    pub fn lock_path(&self) -> PathBuf {
        self.dir.join("worker.lock")
    }

    /// Writes the spec.
    pub fn write_spec(&self, spec: &JobSpec) -> Result<(), SlurmError> {
        write_json(&self.spec_path(), spec)
    }

    /// The submission record, if any.
    pub fn submitted(&self) -> Result<Option<SubmissionRecord>, SlurmError> {
        read_json(&self.submitted_path())
    }

    /// Replaces the submission record.
    pub fn write_submitted(&self, r: &SubmissionRecord) -> Result<(), SlurmError> {
        write_json(&self.submitted_path(), r)
    }

    /// Removes the submission record (after `sbatch` failed).
    pub fn remove_submitted(&self) -> Result<(), SlurmError> {
        let p = self.submitted_path();
        match fs::remove_file(&p) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => Err(io_err(&p)(e)),
            _ => Ok(()),
        }
    }

    /// The completion marker, if any.
    pub fn marker(&self) -> Result<Option<CompletionMarker>, SlurmError> {
        read_json(&self.marker_path())
    }

    /// Writes the completion marker.
    pub fn write_marker(&self, m: &CompletionMarker) -> Result<(), SlurmError> {
        write_json(&self.marker_path(), m)
    }

    /// Moves the current record and marker aside as `attempt-<n>-*.json`
    /// so that the node can be submitted again.
    pub fn archive_attempt(&self) -> Result<(), SlurmError> {
        let n = self.submitted()?.map(|r| r.attempt).unwrap_or(0);
        for (p, name) in [
            (self.submitted_path(), "submitted"),
            (self.marker_path(), "done"),
        ] {
            if p.exists() {
                let to = self.dir.join(format!("attempt-{n}-{name}.json"));
                fs::rename(&p, &to).map_err(io_err(&p))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_archive() {
        let tmp = tempfile::tempdir().unwrap();
        let key = Key::parse(&"ab".repeat(32)).unwrap();
        let jd = JobDir::new(tmp.path(), &key);
        assert_eq!(jd.submitted().unwrap(), None);
        let rec = SubmissionRecord {
            format: RECORD_FORMAT,
            job_id: Some("17".into()),
            array_index: 3,
            job_name: "demflow-x-0".into(),
            run_id: "x".into(),
            submitted_unix: 5,
            log: "/l/3.log".into(),
            attempt: 0,
        };
        jd.write_submitted(&rec).unwrap();
        assert_eq!(jd.submitted().unwrap().as_ref(), Some(&rec));
        assert_eq!(rec.task_id(), "17_3");
        std::fs::write(jd.marker_path(), b"{ not json").unwrap();
        let e = jd.marker().unwrap_err().to_string();
        assert!(e.contains("done.json"), "{e}");
        jd.archive_attempt().unwrap();
        assert_eq!(jd.submitted().unwrap(), None);
        assert_eq!(jd.marker().unwrap(), None);
        assert!(jd.path().join("attempt-0-submitted.json").is_file());
        assert!(jd.path().join("attempt-0-done.json").is_file());
    }
}
