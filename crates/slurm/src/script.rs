//! The batch script of one submission: an `sbatch --array` job whose task
//! `i` runs the worker on the i-th job spec.

use std::path::{Path, PathBuf};

use crate::config::{ExecutorConfig, sbatch_option};

/// Placeholder in a worker command for the job spec path.
pub const SPEC_PLACEHOLDER: &str = "{spec}";

/// Quotes `s` for a POSIX shell (single quotes; `'` becomes `'\''`).
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@%".contains(&b))
    {
        return s.to_owned();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What one submission contains.
#[derive(Clone, Debug)]
pub struct BatchScript<'a> {
    /// `--job-name`.
    pub job_name: &'a str,
    /// Spec file of each array index.
    pub specs: &'a [PathBuf],
    /// Directory of the task logs (`<dir>/<index>.log`).
    pub log_dir: &'a Path,
    /// `--chdir` (the driver's working directory).
    pub workdir: &'a Path,
    /// The worker command; [`SPEC_PLACEHOLDER`] is replaced by the spec
    /// path, or the path is appended if there is none.
    pub worker: &'a [String],
}

/// Renders the script.
pub fn render(cfg: &ExecutorConfig, b: &BatchScript<'_>) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let mut sb = |opt: String| {
        s.push_str("#SBATCH ");
        s.push_str(&opt);
        s.push('\n');
    };
    sb(format!("--job-name={}", b.job_name));
    sb(format!("--array=0-{}", b.specs.len().saturating_sub(1)));
    sb(format!("--output={}", b.log_dir.join("%a.log").display()));
    sb(format!("--chdir={}", b.workdir.display()));
    if let Some(p) = &cfg.partition {
        sb(format!("--partition={p}"));
    }
    if let Some(t) = &cfg.time {
        sb(format!("--time={t}"));
    }
    sb(format!("--ntasks={}", cfg.ntasks.unwrap_or(1)));
    sb(format!("--cpus-per-task={}", cfg.cpus.unwrap_or(1)));
    if let Some(m) = &cfg.memory {
        sb(format!("--mem={m}"));
    }
    for line in &cfg.sbatch {
        sb(sbatch_option(line).to_owned());
    }
    s.push_str("# Written by demflow: task i runs the worker on SPECS[i].\n");
    s.push_str("SPECS=(\n");
    for p in b.specs {
        s.push_str("  ");
        s.push_str(&shell_quote(&p.display().to_string()));
        s.push('\n');
    }
    s.push_str(")\n");
    s.push_str("SPEC=\"${SPECS[$SLURM_ARRAY_TASK_ID]}\"\n");
    s.push_str("export DEMFLOW_JOB_SPEC=\"$SPEC\"\n");
    if let Some(l) = cfg.effective_launcher() {
        s.push_str(&format!("export DEMFLOW_LAUNCHER={}\n", shell_quote(&l)));
    }
    s.push_str(
        "echo \"demflow: task ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID} on $(hostname), spec $SPEC\"\n",
    );
    if !cfg.modules.is_empty() {
        let mods: Vec<String> = cfg.modules.iter().map(|m| shell_quote(m)).collect();
        // Without its modules the worker would fail later and less clearly.
        s.push_str(&format!(
            "module load {} || {{ echo \"demflow: module load failed\" >&2; exit 97; }}\n",
            mods.join(" ")
        ));
    }
    if let Some(p) = &cfg.prologue {
        s.push_str("# prologue\n");
        s.push_str(p.trim_end());
        s.push('\n');
    }
    let mut cmd: Vec<String> = Vec::new();
    let mut placed = false;
    for a in b.worker {
        if a.contains(SPEC_PLACEHOLDER) {
            placed = true;
            let parts: Vec<String> = a
                .split(SPEC_PLACEHOLDER)
                .map(shell_quote_or_empty)
                .collect();
            cmd.push(parts.join("\"$SPEC\""));
        } else {
            cmd.push(shell_quote(a));
        }
    }
    if !placed {
        cmd.push("\"$SPEC\"".into());
    }
    s.push_str("exec ");
    s.push_str(&cmd.join(" "));
    s.push('\n');
    s
}

fn shell_quote_or_empty(s: &str) -> String {
    if s.is_empty() {
        String::new()
    } else {
        shell_quote(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_has_the_options_specs_and_worker() {
        let cfg = ExecutorConfig {
            partition: Some("compute".into()),
            time: Some("01:00:00".into()),
            cpus: Some(4),
            memory: Some("2G".into()),
            ntasks: Some(8),
            sbatch: vec!["#SBATCH --account=p1".into()],
            modules: vec!["openmpi/4.1".into()],
            prologue: Some("export A=1\n".into()),
            ..Default::default()
        };
        let specs = vec![
            PathBuf::from("/c/jobs/k1/spec.json"),
            PathBuf::from("/c/it's/spec.json"),
        ];
        let worker = vec![
            "/bin/demflow".to_string(),
            "worker".into(),
            "--job".into(),
            "{spec}".into(),
        ];
        let s = render(
            &cfg,
            &BatchScript {
                job_name: "demflow-r-0",
                specs: &specs,
                log_dir: Path::new("/c/jobs/batches/demflow-r-0"),
                workdir: Path::new("/home/u"),
                worker: &worker,
            },
        );
        for want in [
            "#SBATCH --job-name=demflow-r-0\n",
            "#SBATCH --array=0-1\n",
            "#SBATCH --output=/c/jobs/batches/demflow-r-0/%a.log\n",
            "#SBATCH --partition=compute\n",
            "#SBATCH --time=01:00:00\n",
            "#SBATCH --ntasks=8\n",
            "#SBATCH --cpus-per-task=4\n",
            "#SBATCH --mem=2G\n",
            "#SBATCH --account=p1\n",
            "  /c/jobs/k1/spec.json\n",
            "  '/c/it'\\''s/spec.json'\n",
            "export DEMFLOW_LAUNCHER=srun\n",
            "module load openmpi/4.1 ||",
            "export A=1\n",
            "exec /bin/demflow worker --job \"$SPEC\"\n",
        ] {
            assert!(s.contains(want), "missing {want:?} in\n{s}");
        }
        // All #SBATCH lines come before the first command (sbatch stops
        // reading directives there).
        let last_directive = s.rfind("#SBATCH").unwrap();
        assert!(last_directive < s.find("SPECS=(").unwrap());
    }

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("/a/b-c_d.json"), "/a/b-c_d.json");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("$x"), "'$x'");
    }
}
