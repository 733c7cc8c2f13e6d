//! The `executor:` section of a campaign: where and how simulations run.

use serde::{Deserialize, Serialize};

use crate::SlurmError;

/// Which executor runs the expensive nodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// In the driver process, on `--jobs` threads.
    #[default]
    Local,
    /// One Slurm array task per simulation.
    Slurm,
}

impl std::str::FromStr for ExecutorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<ExecutorKind, String> {
        match s {
            "local" => Ok(ExecutorKind::Local),
            "slurm" => Ok(ExecutorKind::Slurm),
            other => Err(format!(
                "unknown executor `{other}` (expected `local` or `slurm`)"
            )),
        }
    }
}

/// The campaign's `executor:` section. Every field is optional; none of them
/// is part of any cache key (where a simulation ran does not change its
/// result).
///
/// ```yaml
/// executor:
///   type: slurm
///   partition: compute
///   time: "02:00:00"
///   cpus: 4
///   memory: 8G
///   sbatch: ["--account=proj42", "--qos=normal"]
///   modules: ["gcc/12.2", "openmpi/4.1"]
///   prologue: |
///     export OMP_NUM_THREADS=$SLURM_CPUS_PER_TASK
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    /// `local` (default) or `slurm`; `demflow run --executor` overrides it.
    #[serde(rename = "type")]
    pub kind: ExecutorKind,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`, in any Slurm format (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
    /// `D-HH:MM`, `D-HH:MM:SS`).
    pub time: Option<String>,
    /// `--cpus-per-task`: CPUs of one simulation task.
    pub cpus: Option<u32>,
    /// `--mem`: memory of one simulation, e.g. `4G`, `500M`.
    pub memory: Option<String>,
    /// `--ntasks`: tasks of one simulation (MPI ranks for LIGGGHTS). The
    /// worker itself is one process; an engine that starts an MPI program
    /// puts `$DEMFLOW_LAUNCHER` in front of it.
    pub ntasks: Option<u32>,
    /// Exported to the worker as `DEMFLOW_LAUNCHER`: the prefix an engine
    /// puts before a parallel program (default `srun` when `ntasks` > 1).
    pub launcher: Option<String>,
    /// Extra `#SBATCH` lines, with or without the `#SBATCH` prefix
    /// (`--account=proj42`).
    pub sbatch: Vec<String>,
    /// Environment modules loaded before the worker starts (`module load`).
    pub modules: Vec<String>,
    /// Shell lines run before the worker (after the modules).
    pub prologue: Option<String>,
    /// Seconds between the driver's scheduler queries (one query for all jobs).
    pub poll_interval: f64,
    /// Seconds to collect simulations that become ready together into one
    /// `sbatch --array` submission.
    pub submit_window: f64,
    /// Largest array per submission (Slurm's `MaxArraySize` is 1001 by default).
    pub max_array_size: usize,
    /// Seconds a job may be gone from the queue without a completion marker
    /// before it counts as failed (covers shared filesystems that show a
    /// file on the login node a little later than on the compute node).
    pub marker_grace: f64,
}

impl Default for ExecutorConfig {
    fn default() -> ExecutorConfig {
        ExecutorConfig {
            kind: ExecutorKind::Local,
            partition: None,
            time: None,
            cpus: None,
            memory: None,
            ntasks: None,
            launcher: None,
            sbatch: Vec::new(),
            modules: Vec::new(),
            prologue: None,
            poll_interval: 5.0,
            submit_window: 2.0,
            max_array_size: 1000,
            marker_grace: 10.0,
        }
    }
}

fn bad(field: &str, message: impl Into<String>) -> SlurmError {
    SlurmError::Config {
        field: field.to_owned(),
        message: message.into(),
    }
}

/// Whether `s` is a Slurm time limit: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`,
/// `D-H:M:S` (all parts decimal), or `UNLIMITED`/`INFINITE`.
fn valid_time(s: &str) -> bool {
    if matches!(s, "UNLIMITED" | "INFINITE" | "unlimited" | "infinite") {
        return true;
    }
    let num = |p: &str| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, s),
    };
    if days.is_some_and(|d| !num(d)) {
        return false;
    }
    let parts: Vec<&str> = rest.split(':').collect();
    parts.iter().all(|p| num(p)) && (1..=3).contains(&parts.len())
}

impl ExecutorConfig {
    /// Checks every field; errors name the field and what is expected.
    pub fn validate(&self) -> Result<(), SlurmError> {
        let one_line = |field: &str, v: &str| {
            if v.contains('\n') || v.contains('\r') {
                Err(bad(field, format!("`{v}` must be a single line")))
            } else if v.trim().is_empty() {
                Err(bad(field, "must not be empty"))
            } else {
                Ok(())
            }
        };
        if let Some(p) = &self.partition {
            one_line("partition", p)?;
            if p.contains(char::is_whitespace) {
                return Err(bad("partition", format!("`{p}` contains whitespace")));
            }
        }
        if let Some(t) = &self.time
            && !valid_time(t)
        {
            return Err(bad(
                "time",
                format!("`{t}` is not a Slurm time limit (MM, HH:MM:SS, D-HH:MM:SS, ...)"),
            ));
        }
        if self.cpus == Some(0) {
            return Err(bad("cpus", "must be at least 1"));
        }
        if self.ntasks == Some(0) {
            return Err(bad("ntasks", "must be at least 1"));
        }
        if let Some(m) = &self.memory {
            let digits = m.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
            if digits.is_empty()
                || !digits.bytes().all(|b| b.is_ascii_digit())
                || m.len() > digits.len() + 1
            {
                return Err(bad(
                    "memory",
                    format!(
                        "`{m}` is not a Slurm memory size (a number with an optional K, M, G or T suffix)"
                    ),
                ));
            }
        }
        if let Some(l) = &self.launcher {
            one_line("launcher", l)?;
        }
        for (i, line) in self.sbatch.iter().enumerate() {
            one_line(&format!("sbatch[{i}]"), line)?;
            let opt = sbatch_option(line);
            if !opt.starts_with('-') {
                return Err(bad(
                    &format!("sbatch[{i}]"),
                    format!("`{line}` is not an sbatch option (expected e.g. `--account=proj42`)"),
                ));
            }
            for managed in ["--array", "--job-name", "--output", "-o", "-J", "-a"] {
                if opt == managed
                    || opt.starts_with(&format!("{managed}="))
                    || opt.starts_with(&format!("{managed} "))
                {
                    return Err(bad(
                        &format!("sbatch[{i}]"),
                        format!("`{managed}` is set by demflow (it identifies and logs the jobs)"),
                    ));
                }
            }
        }
        for (i, m) in self.modules.iter().enumerate() {
            one_line(&format!("modules[{i}]"), m)?;
        }
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("must be a positive number of seconds, got {v}"),
                ))
            }
        };
        positive("poll_interval", self.poll_interval)?;
        positive("marker_grace", self.marker_grace)?;
        if !(self.submit_window.is_finite() && self.submit_window >= 0.0) {
            return Err(bad(
                "submit_window",
                "must be zero or a positive number of seconds",
            ));
        }
        if self.max_array_size == 0 {
            return Err(bad("max_array_size", "must be at least 1"));
        }
        Ok(())
    }

    /// The launcher exported to the worker: the configured one, else `srun`
    /// when a simulation has more than one task.
    pub fn effective_launcher(&self) -> Option<String> {
        self.launcher
            .clone()
            .or_else(|| (self.ntasks.unwrap_or(1) > 1).then(|| "srun".to_string()))
    }
}

/// An extra sbatch line without its `#SBATCH` prefix.
pub(crate) fn sbatch_option(line: &str) -> &str {
    let t = line.trim();
    t.strip_prefix("#SBATCH").map(str::trim).unwrap_or(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_local() {
        let c = ExecutorConfig::default();
        c.validate().unwrap();
        assert_eq!(c.kind, ExecutorKind::Local);
        assert_eq!(c.effective_launcher(), None);
    }

    #[test]
    fn parses_a_section_and_rejects_unknown_fields() {
        let c: ExecutorConfig = serde_json::from_value(serde_json::json!({
            "type": "slurm", "partition": "compute", "time": "1-02:00:00", "cpus": 4,
            "memory": "8G", "ntasks": 16, "sbatch": ["#SBATCH --account=p1", "--qos=low"],
            "modules": ["openmpi/4.1"], "poll_interval": 10
        }))
        .unwrap();
        c.validate().unwrap();
        assert_eq!(c.kind, ExecutorKind::Slurm);
        assert_eq!(c.effective_launcher().as_deref(), Some("srun"));
        let e = serde_json::from_value::<ExecutorConfig>(serde_json::json!({ "partiton": "x" }))
            .unwrap_err()
            .to_string();
        assert!(e.contains("partiton"), "{e}");
    }

    #[test]
    fn bad_values_name_the_field() {
        let check = |c: ExecutorConfig, field: &str| {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        };
        check(
            ExecutorConfig {
                time: Some("2h".into()),
                ..Default::default()
            },
            "time",
        );
        check(
            ExecutorConfig {
                time: Some("1:2:3:4".into()),
                ..Default::default()
            },
            "time",
        );
        check(
            ExecutorConfig {
                memory: Some("8GB".into()),
                ..Default::default()
            },
            "memory",
        );
        check(
            ExecutorConfig {
                cpus: Some(0),
                ..Default::default()
            },
            "cpus",
        );
        check(
            ExecutorConfig {
                sbatch: vec!["account=x".into()],
                ..Default::default()
            },
            "sbatch[0]",
        );
        check(
            ExecutorConfig {
                sbatch: vec!["--array=0-3".into()],
                ..Default::default()
            },
            "sbatch[0]",
        );
        check(
            ExecutorConfig {
                poll_interval: 0.0,
                ..Default::default()
            },
            "poll_interval",
        );
        check(
            ExecutorConfig {
                partition: Some("a b".into()),
                ..Default::default()
            },
            "partition",
        );
        for ok in [
            "30",
            "30:00",
            "02:00:00",
            "1-00",
            "1-02:30",
            "1-02:30:00",
            "UNLIMITED",
        ] {
            assert!(valid_time(ok), "{ok}");
        }
    }
}
