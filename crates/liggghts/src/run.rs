//! Running LIGGGHTS on a generated input in a run directory, and turning a
//! failure into an error that names the rig, the node (the run directory)
//! and the tail of the log.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use demflow_engine_api::EngineError;

use crate::script::Script;

/// How LIGGGHTS is launched.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Launcher {
    /// The LIGGGHTS binary.
    pub binary: PathBuf,
    /// MPI processes; 1 runs the binary directly, more through `mpirun -np N`.
    pub np: usize,
}

/// What one LIGGGHTS invocation left behind.
#[derive(Debug, Clone)]
pub struct RunLog {
    /// The log (`log.liggghts`; the screen output when the log is missing).
    pub log: String,
    /// Wall time of the invocation \[s\].
    pub wall_seconds: f64,
}

/// Lines of the log quoted in a failure.
const TAIL_LINES: usize = 25;

/// The last `n` lines of `text`.
pub fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

impl Launcher {
    /// Writes `script` as `dir/<name>.in` and runs it in `dir` with
    /// `-echo both` and the log in `dir/<name>.log` (LIGGGHTS often dies
    /// with only MPI_ABORT on screen; the reason is in the log, if anywhere).
    pub fn run(
        &self,
        rig: &str,
        dir: &Path,
        name: &str,
        script: &Script,
    ) -> Result<RunLog, EngineError> {
        std::fs::create_dir_all(dir).map_err(|source| EngineError::Io {
            path: dir.display().to_string(),
            source,
        })?;
        let input = format!("{name}.in");
        let log_name = format!("{name}.log");
        let input_path = dir.join(&input);
        std::fs::write(&input_path, script.text()).map_err(|source| EngineError::Io {
            path: input_path.display().to_string(),
            source,
        })?;
        let mut cmd = if self.np > 1 {
            let mut c = Command::new("mpirun");
            c.args([
                "--allow-run-as-root",
                "--oversubscribe",
                "-np",
                &self.np.to_string(),
            ])
            .arg(&self.binary);
            c
        } else {
            Command::new(&self.binary)
        };
        cmd.current_dir(dir)
            .args(["-in", &input, "-echo", "both", "-log", &log_name])
            .stdin(Stdio::null());
        let start = Instant::now();
        let out = cmd.output().map_err(|e| EngineError::Failed {
            rig: rig.into(),
            message: format!(
                "could not start {} in {}: {e}",
                self.binary.display(),
                dir.display()
            ),
        })?;
        let wall_seconds = start.elapsed().as_secs_f64();
        let screen = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let _ = std::fs::write(dir.join(format!("{name}.screen")), &screen);
        let log = std::fs::read_to_string(dir.join(&log_name)).unwrap_or_else(|_| screen.clone());
        // LIGGGHTS exits 0 after some `ERROR:` lines (a failing `if`), so
        // both count as failure.
        let error_line = log
            .lines()
            .chain(screen.lines())
            .find(|l| l.starts_with("ERROR"));
        if !out.status.success() || error_line.is_some() {
            return Err(EngineError::Failed {
                rig: rig.into(),
                message: format!(
                    "LIGGGHTS ({}) failed with {} in node {} (input {input}, log {log_name}){}; last lines of the log:\n{}\n--- screen:\n{}",
                    self.binary.display(),
                    out.status,
                    dir.display(),
                    error_line.map(|l| format!(": {l}")).unwrap_or_default(),
                    tail(&log, TAIL_LINES),
                    tail(&screen, 8),
                ),
            });
        }
        Ok(RunLog { log, wall_seconds })
    }
}
