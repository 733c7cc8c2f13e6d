//! The Slurm command-line tools: `sbatch`, `squeue`, `sacct`, `scontrol`.
//!
//! Queries are batched: one `squeue`/`sacct` call covers every job of a run
//! (filtered by job name), never one call per job. `sacct` is used where
//! accounting works (it also knows finished jobs); where it answers
//! "accounting storage is disabled" the driver falls back to `squeue` for
//! live jobs plus the completion markers, and asks `scontrol show job` for
//! the final state of a job that left the queue without a marker.

use std::collections::BTreeSet;
use std::ffi::OsString;
use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::SlurmError;

/// A Slurm job state (`squeue %T`, `sacct State`, `scontrol JobState`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum JobState {
    /// Waiting for resources.
    Pending,
    /// Running (incl. configuring, completing, suspended: not finished).
    Running,
    /// Finished with exit code 0.
    Completed,
    /// Finished with a non-zero exit code.
    Failed,
    /// Killed at its time limit.
    Timeout,
    /// Killed for exceeding its memory.
    OutOfMemory,
    /// Cancelled (`scancel`, an administrator, a dependency).
    Cancelled,
    /// Its node failed.
    NodeFail,
    /// Preempted by another job.
    Preempted,
    /// Its node could not boot.
    BootFail,
    /// Missed its deadline.
    Deadline,
    /// Any other state, as Slurm spells it.
    Other(String),
}

impl JobState {
    /// Parses Slurm's spelling (`CANCELLED by 0` → `Cancelled`).
    pub fn parse(s: &str) -> JobState {
        let word = s
            .split_whitespace()
            .next()
            .unwrap_or("")
            .to_ascii_uppercase();
        match word.trim_end_matches('+') {
            "PENDING" | "PD" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" | "RESV_DEL_HOLD" => {
                JobState::Pending
            }
            "RUNNING" | "R" | "CONFIGURING" | "CF" | "COMPLETING" | "CG" | "SUSPENDED" | "S"
            | "STOPPED" | "ST" | "RESIZING" | "SIGNALING" | "STAGE_OUT" | "SO" => JobState::Running,
            "COMPLETED" | "CD" => JobState::Completed,
            "FAILED" | "F" => JobState::Failed,
            "TIMEOUT" | "TO" => JobState::Timeout,
            "OUT_OF_MEMORY" | "OOM" => JobState::OutOfMemory,
            "CANCELLED" | "CA" => JobState::Cancelled,
            "NODE_FAIL" | "NF" => JobState::NodeFail,
            "PREEMPTED" | "PR" => JobState::Preempted,
            "BOOT_FAIL" | "BF" => JobState::BootFail,
            "DEADLINE" | "DL" => JobState::Deadline,
            _ => JobState::Other(s.trim().to_owned()),
        }
    }

    /// Whether the job may still run (queued or running).
    pub fn is_active(&self) -> bool {
        matches!(self, JobState::Pending | JobState::Running)
    }

    /// Slurm's spelling.
    pub fn name(&self) -> &str {
        match self {
            JobState::Pending => "PENDING",
            JobState::Running => "RUNNING",
            JobState::Completed => "COMPLETED",
            JobState::Failed => "FAILED",
            JobState::Timeout => "TIMEOUT",
            JobState::OutOfMemory => "OUT_OF_MEMORY",
            JobState::Cancelled => "CANCELLED",
            JobState::NodeFail => "NODE_FAIL",
            JobState::Preempted => "PREEMPTED",
            JobState::BootFail => "BOOT_FAIL",
            JobState::Deadline => "DEADLINE",
            JobState::Other(s) => s,
        }
    }
}

impl std::fmt::Display for JobState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One array task as the scheduler reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskState {
    /// The array job id.
    pub job_id: String,
    /// The array index (`None` for a job that is not an array).
    pub index: Option<u32>,
    /// The job name.
    pub name: String,
    /// The state.
    pub state: JobState,
    /// Exit code, when known (`sacct`/`scontrol` `ExitCode=3:0` → 3).
    pub exit_code: Option<i32>,
    /// Signal that ended it, when known (`ExitCode=0:9` → 9).
    pub signal: Option<i32>,
}

/// Expands a Slurm task id into `(array job id, indices)`: `12_3` → `(12,
/// [3])`, `12_[0-3,7%2]` → `(12, [0,1,2,3,7])`, `12` → `(12, [])`.
pub fn parse_task_id(s: &str) -> Option<(String, Vec<u32>)> {
    let s = s.trim();
    let Some((job, rest)) = s.split_once('_') else {
        return (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| (s.to_owned(), Vec::new()));
    };
    if job.is_empty() || !job.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let inner = rest
        .strip_prefix('[')
        .map(|r| r.trim_end_matches(']'))
        .unwrap_or(rest);
    // `%N` is an array's concurrency limit, not part of the indices.
    let inner = inner.split('%').next().unwrap_or("");
    let mut out = Vec::new();
    for part in inner.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u32, u32) = (a.parse().ok()?, b.parse().ok()?);
                if b < a || b - a > 100_000 {
                    return None;
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().ok()?),
        }
    }
    Some((job.to_owned(), out))
}

fn parse_exit(s: &str) -> (Option<i32>, Option<i32>) {
    match s.split_once(':') {
        Some((c, sig)) => (c.trim().parse().ok(), sig.trim().parse().ok()),
        None => (s.trim().parse().ok(), None),
    }
}

/// Parses `squeue --noheader --array --format=%i|%T|%j` output.
pub fn parse_squeue(out: &str) -> Vec<TaskState> {
    let mut v = Vec::new();
    for line in out.lines() {
        let mut f = line.splitn(3, '|');
        let (Some(id), Some(state), Some(name)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        let Some((job, idx)) = parse_task_id(id) else {
            continue;
        };
        let state = JobState::parse(state);
        let mk = |index| TaskState {
            job_id: job.clone(),
            index,
            name: name.trim().to_owned(),
            state: state.clone(),
            exit_code: None,
            signal: None,
        };
        if idx.is_empty() {
            v.push(mk(None));
        } else {
            v.extend(idx.into_iter().map(|i| mk(Some(i))));
        }
    }
    v
}

/// Parses `sacct --noheader --parsable2 --allocations
/// --format=JobID,JobName,State,ExitCode` output.
pub fn parse_sacct(out: &str) -> Vec<TaskState> {
    let mut v = Vec::new();
    for line in out.lines() {
        let f: Vec<&str> = line.split('|').collect();
        if f.len() < 4 {
            continue;
        }
        let Some((job, idx)) = parse_task_id(f[0]) else {
            continue;
        };
        let state = JobState::parse(f[2]);
        let (exit_code, signal) = parse_exit(f[3]);
        let mk = |index| TaskState {
            job_id: job.clone(),
            index,
            name: f[1].trim().to_owned(),
            state: state.clone(),
            exit_code,
            signal,
        };
        if idx.is_empty() {
            v.push(mk(None));
        } else {
            v.extend(idx.into_iter().map(|i| mk(Some(i))));
        }
    }
    v
}

/// Parses `scontrol --oneliner show job ID` output (one line per task).
pub fn parse_scontrol(out: &str) -> Vec<TaskState> {
    let mut v = Vec::new();
    for line in out.lines() {
        let field = |k: &str| {
            line.split_whitespace()
                .find_map(|t| t.strip_prefix(k).and_then(|r| r.strip_prefix('=')))
        };
        let Some(state) = field("JobState") else {
            continue;
        };
        let (job, index) = match (field("ArrayJobId"), field("ArrayTaskId")) {
            (Some(a), Some(t)) => match t.parse::<u32>() {
                Ok(i) => (a.to_owned(), Some(i)),
                // A collapsed line of still-pending tasks (`3-5`): not final.
                Err(_) => continue,
            },
            _ => match field("JobId") {
                Some(j) => (j.to_owned(), None),
                None => continue,
            },
        };
        let (exit_code, signal) = field("ExitCode").map(parse_exit).unwrap_or((None, None));
        v.push(TaskState {
            job_id: job,
            index,
            name: field("JobName").unwrap_or("").to_owned(),
            state: JobState::parse(state),
            exit_code,
            signal,
        });
    }
    v
}

/// Runs the Slurm tools. Extra environment variables (e.g. `SLURM_CONF` of
/// a test cluster) are passed to every command.
#[derive(Debug, Default)]
pub struct SlurmCli {
    env: Vec<(OsString, OsString)>,
    /// `Some(false)` once `sacct` said accounting is disabled.
    accounting: Mutex<Option<bool>>,
}

impl Clone for SlurmCli {
    fn clone(&self) -> SlurmCli {
        SlurmCli {
            env: self.env.clone(),
            accounting: Mutex::new(*self.accounting.lock().expect("not poisoned")),
        }
    }
}

impl SlurmCli {
    /// The tools on `PATH`, with the caller's environment.
    pub fn new() -> SlurmCli {
        SlurmCli::default()
    }

    /// Adds an environment variable for every command.
    pub fn with_env(mut self, key: impl Into<OsString>, value: impl Into<OsString>) -> SlurmCli {
        self.env.push((key.into(), value.into()));
        self
    }

    fn run(&self, program: &str, args: &[String]) -> Result<String, SlurmError> {
        let mut c = Command::new(program);
        c.args(args);
        for (k, v) in &self.env {
            c.env(k, v);
        }
        let shown = || format!("{program} {}", args.join(" "));
        let out = c.output().map_err(|e| SlurmError::Command {
            command: shown(),
            message: if e.kind() == std::io::ErrorKind::NotFound {
                format!("`{program}` not found on PATH (is this a Slurm login node?)")
            } else {
                e.to_string()
            },
        })?;
        if !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr).trim().to_owned();
            return Err(SlurmError::Command {
                command: shown(),
                message: format!(
                    "{} ({})",
                    if stderr.is_empty() {
                        "no message"
                    } else {
                        &stderr
                    },
                    out.status
                ),
            });
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// `sbatch --parsable SCRIPT`; returns the job id.
    pub fn submit(&self, script: &Path) -> Result<String, SlurmError> {
        let out = self.run(
            "sbatch",
            &["--parsable".into(), script.display().to_string()],
        )?;
        // `--parsable` prints `id` or `id;cluster`.
        let id = out.trim().split(';').next().unwrap_or("").trim().to_owned();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(SlurmError::Command {
                command: format!("sbatch --parsable {}", script.display()),
                message: format!("unexpected output `{}` (expected a job id)", out.trim()),
            });
        }
        Ok(id)
    }

    /// Whether `sacct` is known to work (`None`: not tried yet).
    pub fn accounting(&self) -> Option<bool> {
        *self.accounting.lock().expect("not poisoned")
    }

    /// One query for every task of the jobs named `names`: through `sacct`
    /// (active and finished tasks) where accounting works, else `squeue`
    /// (active tasks only). `since_unix` bounds the `sacct` search.
    pub fn query(
        &self,
        names: &BTreeSet<String>,
        since_unix: u64,
    ) -> Result<Vec<TaskState>, SlurmError> {
        if names.is_empty() {
            return Ok(Vec::new());
        }
        let list = names.iter().cloned().collect::<Vec<_>>().join(",");
        if self.accounting() != Some(false) {
            // sacct's default window starts at midnight; reach back to the
            // oldest submission (plus a margin for clock skew).
            let ago = crate::records::now_unix().saturating_sub(since_unix) + 3600;
            let args = [
                "--noheader".to_string(),
                "--parsable2".into(),
                "--allocations".into(),
                "--format=JobID,JobName,State,ExitCode".into(),
                format!("--name={list}"),
                format!("--starttime=now-{ago}"),
            ];
            match self.run("sacct", &args) {
                Ok(out) => {
                    *self.accounting.lock().expect("not poisoned") = Some(true);
                    return Ok(parse_sacct(&out));
                }
                Err(SlurmError::Command { message, .. })
                    if message
                        .to_ascii_lowercase()
                        .contains("accounting storage is disabled")
                        || message.contains("not found on PATH") =>
                {
                    *self.accounting.lock().expect("not poisoned") = Some(false);
                }
                // A transient sacct problem: use squeue this time.
                Err(_) => {}
            }
        }
        let out = self.run(
            "squeue",
            &[
                "--noheader".into(),
                "--array".into(),
                "--format=%i|%T|%j".into(),
                format!("--name={list}"),
            ],
        )?;
        Ok(parse_squeue(&out))
    }

    /// Final states of the tasks of the given array jobs
    /// (`scontrol show job`, one call per array job; Slurm forgets a
    /// finished job after `MinJobAge`, 300 s by default).
    pub fn final_states(&self, job_ids: &BTreeSet<String>) -> Vec<TaskState> {
        let mut v = Vec::new();
        for id in job_ids {
            if let Ok(out) = self.run(
                "scontrol",
                &["--oneliner".into(), "show".into(), "job".into(), id.clone()],
            ) {
                v.extend(parse_scontrol(&out));
            }
        }
        v
    }

    /// `scancel` the given job ids (`12`, `12_3`).
    pub fn cancel(&self, ids: &[String]) -> Result<(), SlurmError> {
        if ids.is_empty() {
            return Ok(());
        }
        self.run("scancel", ids).map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_ids() {
        assert_eq!(parse_task_id("12_3"), Some(("12".into(), vec![3])));
        assert_eq!(
            parse_task_id("12_[0-2,7%2]"),
            Some(("12".into(), vec![0, 1, 2, 7]))
        );
        assert_eq!(parse_task_id("12"), Some(("12".into(), vec![])));
        assert_eq!(parse_task_id("12_[x]"), None);
        assert_eq!(parse_task_id("ab_1"), None);
    }

    #[test]
    fn squeue_lines() {
        let out = "2_0|RUNNING|demflow-a-0\n2_[1-2]|PENDING|demflow-a-0\n9|COMPLETING|other\n";
        let v = parse_squeue(out);
        assert_eq!(v.len(), 4);
        assert_eq!((v[0].index, &v[0].state), (Some(0), &JobState::Running));
        assert_eq!((v[2].index, &v[2].state), (Some(2), &JobState::Pending));
        assert_eq!(
            (v[3].job_id.as_str(), v[3].index, &v[3].state),
            ("9", None, &JobState::Running)
        );
    }

    #[test]
    fn sacct_lines() {
        let out = "5_0|demflow-a-0|COMPLETED|0:0\n5_1|demflow-a-0|FAILED|3:0\n5_2|demflow-a-0|CANCELLED by 0|0:15\n5_3|demflow-a-0|TIMEOUT|0:0\n5_4|demflow-a-0|OUT_OF_MEMORY|0:125\n5_[5-6]|demflow-a-0|PENDING|0:0\n";
        let v = parse_sacct(out);
        let states: Vec<&str> = v.iter().map(|t| t.state.name()).collect();
        assert_eq!(
            states,
            [
                "COMPLETED",
                "FAILED",
                "CANCELLED",
                "TIMEOUT",
                "OUT_OF_MEMORY",
                "PENDING",
                "PENDING"
            ]
        );
        assert_eq!((v[1].exit_code, v[1].signal), (Some(3), Some(0)));
        assert_eq!(v[2].signal, Some(15));
        assert!(!v[1].state.is_active() && v[6].state.is_active());
    }

    #[test]
    fn scontrol_lines() {
        let out = "JobId=5 ArrayJobId=2 ArrayTaskId=2 JobName=demflow-t JobState=FAILED Reason=NonZeroExitCode ExitCode=3:0\n\
                   JobId=2 ArrayJobId=2 ArrayTaskId=3-5 JobName=demflow-t JobState=PENDING ExitCode=0:0\n\
                   JobId=7 JobName=x JobState=NODE_FAIL ExitCode=0:0\n";
        let v = parse_scontrol(out);
        assert_eq!(v.len(), 2);
        assert_eq!(
            (v[0].job_id.as_str(), v[0].index, v[0].exit_code),
            ("2", Some(2), Some(3))
        );
        assert_eq!(v[0].state, JobState::Failed);
        assert_eq!(
            (v[1].job_id.as_str(), &v[1].state),
            ("7", &JobState::NodeFail)
        );
    }

    #[test]
    fn states() {
        assert_eq!(JobState::parse("CANCELLED+"), JobState::Cancelled);
        assert_eq!(JobState::parse("out_of_memory"), JobState::OutOfMemory);
        assert_eq!(JobState::parse("WEIRD"), JobState::Other("WEIRD".into()));
        assert!(JobState::parse("COMPLETING").is_active());
    }
}
