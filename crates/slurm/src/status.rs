//! `demflow status`: where each simulation stands, from the records plus
//! ONE scheduler query.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;

use demflow_core::{Cache, Key, NodeId};
use serde::Serialize;

use crate::SlurmError;
use crate::records::{JobDir, SubmissionRecord};
use crate::slurm::{JobState, SlurmCli, TaskState};

/// Where one node stands.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum NodeState {
    /// Its result is in the cache.
    Finished,
    /// Nothing was submitted for its current key.
    NotSubmitted,
    /// Submitted and waiting in the queue.
    Queued {
        /// `<array job id>_<index>`.
        task: String,
    },
    /// Running.
    Running {
        /// `<array job id>_<index>`.
        task: String,
    },
    /// Ended without committing a result.
    Failed {
        /// `<array job id>_<index>`.
        task: String,
        /// Slurm state, or what is known of it.
        slurm_state: String,
        /// The worker's error, if it wrote one.
        error: Option<String>,
        /// The task's log.
        log: PathBuf,
    },
    /// Its key is not known yet (an upstream node has not run).
    Waiting,
}

impl NodeState {
    /// One word for tables: finished, queued, running, failed, ...
    pub fn word(&self) -> &'static str {
        match self {
            NodeState::Finished => "finished",
            NodeState::NotSubmitted => "not submitted",
            NodeState::Queued { .. } => "queued",
            NodeState::Running { .. } => "running",
            NodeState::Failed { .. } => "failed",
            NodeState::Waiting => "waiting",
        }
    }
}

/// One row of the status table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeStatus {
    /// Node id.
    pub id: NodeId,
    /// Its key, when known.
    pub key: Option<Key>,
    /// Where it stands.
    #[serde(flatten)]
    pub state: NodeState,
}

/// The status of `nodes` (id, key if known) in `cache`. Makes at most one
/// `sacct`/`squeue` query, for the jobs whose records have no marker.
pub fn status(
    cache: &Cache,
    nodes: &[(NodeId, Option<Key>)],
    cli: &SlurmCli,
) -> Result<Vec<NodeStatus>, SlurmError> {
    let jobs = cache.jobs_dir();
    let mut open: Vec<(usize, SubmissionRecord)> = Vec::new();
    let mut out = Vec::with_capacity(nodes.len());
    for (i, (id, key)) in nodes.iter().enumerate() {
        let state = match key {
            None => NodeState::Waiting,
            Some(k) if cache.contains(k) => NodeState::Finished,
            Some(k) => {
                let jd = JobDir::new(&jobs, k);
                match (jd.marker()?, jd.submitted()?) {
                    (Some(m), rec) if !m.success => NodeState::Failed {
                        task: rec
                            .as_ref()
                            .map(|r| r.task_id())
                            .unwrap_or_else(|| "?".into()),
                        slurm_state: "FAILED".into(),
                        error: m.error,
                        log: rec.map(|r| r.log).unwrap_or_default(),
                    },
                    // A success marker whose entry is gone (gc'd): runs again.
                    (Some(_), _) | (None, None) => NodeState::NotSubmitted,
                    (None, Some(rec)) => {
                        open.push((i, rec));
                        NodeState::Queued {
                            task: String::new(),
                        }
                    }
                }
            }
        };
        out.push(NodeStatus {
            id: id.clone(),
            key: key.clone(),
            state,
        });
    }
    if open.is_empty() {
        return Ok(out);
    }
    let names: BTreeSet<String> = open.iter().map(|(_, r)| r.job_name.clone()).collect();
    let since = open
        .iter()
        .map(|(_, r)| r.submitted_unix)
        .min()
        .unwrap_or(0);
    let tasks = cli.query(&names, since)?;
    let by_name: HashMap<(String, Option<u32>), &TaskState> = tasks
        .iter()
        .map(|t| ((t.name.clone(), t.index), t))
        .collect();
    for (i, rec) in open {
        let t = by_name
            .get(&(rec.job_name.clone(), Some(rec.array_index)))
            .copied();
        let task = match (&rec.job_id, t) {
            (Some(_), _) => rec.task_id(),
            (None, Some(t)) => format!("{}_{}", t.job_id, rec.array_index),
            (None, None) => rec.task_id(),
        };
        out[i].state = match t.map(|t| &t.state) {
            Some(JobState::Pending) => NodeState::Queued { task },
            Some(JobState::Running) => NodeState::Running { task },
            Some(other) => NodeState::Failed {
                task,
                slurm_state: other.to_string(),
                error: None,
                log: rec.log,
            },
            None if rec.job_id.is_none() => NodeState::NotSubmitted,
            None => NodeState::Failed {
                task,
                slurm_state: "ended without a completion marker".into(),
                error: None,
                log: rec.log,
            },
        };
    }
    Ok(out)
}
