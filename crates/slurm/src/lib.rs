//! `demflow-slurm`: runs a demflow-core build graph's expensive nodes as
//! Slurm array jobs, with per-node resume. Like the core it knows nothing
//! about DEM: it wraps any [`demflow_core::Evaluator`].
//!
//! # How it works
//!
//! * **Driver.** [`SlurmEvaluator`] wraps the application's evaluator.
//!   Cheap nodes run in the driver; for an expensive node it writes a
//!   [`JobSpec`] to `<cache>/jobs/<key>/spec.json`, a submitter thread
//!   coalesces the nodes that become ready together into ONE `sbatch
//!   --array` job, and the evaluation blocks until the node's completion
//!   marker appears. One poller thread makes one scheduler query per
//!   interval for all jobs of the run (see [`slurm`]).
//! * **Worker.** The job runs `demflow worker --job SPEC`, which rebuilds
//!   the evaluator, calls [`execute_job`]: evaluate, commit to the cache
//!   atomically ([`demflow_core::Cache::put`]), then write `done.json`
//!   ([`CompletionMarker`]). The marker, never the appearance of an output
//!   file, says that a job finished.
//! * **Resume.** Every submission is recorded in `submitted.json`
//!   ([`SubmissionRecord`], written before `sbatch` and completed with the
//!   job id after it). A restarted driver finds: the entry in the cache →
//!   cached (the core never calls the evaluator); a record whose job is
//!   queued or running → re-attached, not resubmitted; a job that ended
//!   without a success marker → failed (or resubmitted with `retry`);
//!   nothing → submitted. No simulation is submitted twice.
//! * **Failures** name the Slurm task (`<job id>_<index>`), its state
//!   (FAILED with the exit code, TIMEOUT, OUT_OF_MEMORY, CANCELLED,
//!   NODE_FAIL, ...) and its log file, plus the log's last lines.
//!
//! [`local_cluster`] starts a throw-away single-node cluster for tests.

pub mod config;
pub mod executor;
pub mod local_cluster;
pub mod records;
pub mod script;
pub mod slurm;
pub mod status;
pub mod worker;

use std::path::PathBuf;

pub use config::{ExecutorConfig, ExecutorKind};
pub use executor::{JobFailure, SlurmEvaluator, SlurmOptions};
pub use local_cluster::LocalCluster;
pub use records::{CompletionMarker, JobDir, JobSpec, SubmissionRecord};
pub use script::SPEC_PLACEHOLDER;
pub use slurm::{JobState, SlurmCli, TaskState};
pub use status::{NodeState, NodeStatus, status};
pub use worker::{execute_job, fail_job};

/// Errors of the Slurm executor.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A field of the `executor:` section is invalid.
    #[error("executor.{field}: {message}")]
    Config {
        /// The field (`time`, `sbatch[2]`, ...).
        field: String,
        /// What is wrong and what is expected.
        message: String,
    },
    /// A filesystem operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A record file cannot be parsed.
    #[error("corrupt job record {}: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A Slurm command failed.
    #[error("`{command}` failed: {message}")]
    Command {
        /// The command line.
        command: String,
        /// Its error output and exit status.
        message: String,
    },
    /// The worker could not compute or commit its node.
    #[error("node `{node}`: {message}")]
    Worker {
        /// The node id.
        node: String,
        /// The cause.
        message: String,
    },
}
