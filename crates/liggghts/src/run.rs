//! Running LIGGGHTS on a generated input in a run directory, and turning a
//! failure into an error that names the rig, the node (the run directory)
//! and the tail of the log.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::Instant;

use demflow_engine_api::{EngineError, SimStats};

use crate::script::Script;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thermo_rows_and_loop_lines_are_read_from_a_log() {
        // Lines as LIGGGHTS 3.8 prints them with `thermo_style custom step
        // atoms v_simtime v_ke cpu`.
        let log = "Step Atoms simtime ke CPU \n       0     4400            0            0            0 \n    1300     4400        0.013 2.1e-05    1.2345 \nLoop time of 1.2345 on 1 procs for 1300 steps with 4400 atoms\n\nrun 200\nLoop time of 0.2 on 1 procs for 200 steps with 4398 atoms\n";
        let rows: Vec<Thermo> = log.lines().filter_map(parse_thermo).collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            rows[1],
            Thermo {
                step: 1300,
                atoms: 4400,
                simulated: 0.013
            }
        );
        assert_eq!(parse_thermo("run 200"), None);
        assert_eq!(parse_thermo("Step Atoms simtime ke CPU"), None);
        let st = loop_stats(log, true);
        assert_eq!(st.steps, 1500);
        assert_eq!(st.spheres_max, 4400);
        assert_eq!(st.sphere_steps_mesh, 1300.0 * 4400.0 + 200.0 * 4398.0);
        assert_eq!(st.sphere_steps_plain, 0.0);
    }
}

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
    /// Steps, sphere-steps and CPU time, from the log's `Loop time` lines
    /// and the process's resource usage.
    pub stats: SimStats,
}

/// One row of the thermo output (`thermo_style custom step atoms v_simtime
/// v_ke cpu`, see `Script::dynamics`), read while LIGGGHTS runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thermo {
    /// Step.
    pub step: u64,
    /// Atoms (spheres).
    pub atoms: u64,
    /// Simulated time, seconds (step × Δt).
    pub simulated: f64,
}

/// A thermo row of the `custom step atoms v_simtime v_ke cpu` style: five
/// numbers, the first two integers. Other output (commands echoed,
/// warnings, headers) is not.
pub fn parse_thermo(line: &str) -> Option<Thermo> {
    let v: Vec<&str> = line.split_whitespace().collect();
    if v.len() != 5 {
        return None;
    }
    let step = v[0].parse().ok()?;
    let atoms = v[1].parse().ok()?;
    let simulated: f64 = v[2].parse().ok()?;
    v[3].parse::<f64>().ok()?;
    v[4].parse::<f64>().ok()?;
    simulated.is_finite().then_some(Thermo {
        step,
        atoms,
        simulated,
    })
}

/// One `Loop time of T on P procs for N steps with A atoms` line of a log
/// (A: the atoms at the end of that run).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopLine {
    /// Wall seconds of the run's stepping loop.
    pub seconds: f64,
    /// MPI processes.
    pub procs: usize,
    /// Steps.
    pub steps: u64,
    /// Atoms (spheres) at the end of the run.
    pub atoms: u64,
}

/// The `Loop time` line of every `run` in a log, in order.
pub fn loop_lines(log: &str) -> impl Iterator<Item = LoopLine> + '_ {
    log.lines().filter_map(|l| {
        let rest = l.trim().strip_prefix("Loop time of ")?;
        let v: Vec<&str> = rest.split_whitespace().collect();
        // T on P procs for N steps with A atoms
        if v.len() < 9 || v[1] != "on" || v[3] != "procs" || v[4] != "for" {
            return None;
        }
        Some(LoopLine {
            seconds: v[0].parse().ok()?,
            procs: v[2].parse().ok()?,
            steps: v[5].parse().ok()?,
            atoms: v[8].parse().ok()?,
        })
    })
}

/// Steps and sphere-steps of every `run` in a log, from its `Loop time`
/// lines ([`loop_lines`]; insertion within one run is counted at its final
/// count).
pub fn loop_stats(log: &str, mesh: bool) -> SimStats {
    let mut st = SimStats {
        engine: "liggghts".into(),
        ..SimStats::default()
    };
    for l in loop_lines(log) {
        st.steps += l.steps;
        st.spheres_max = st.spheres_max.max(l.atoms);
        st.threads = st.threads.max(l.procs);
        let work = l.steps as f64 * l.atoms as f64;
        if mesh {
            st.sphere_steps_mesh += work;
        } else {
            st.sphere_steps_plain += work;
        }
    }
    st
}

/// Waits for `child` and returns its exit status and CPU seconds (user +
/// system of it and of the processes it waited for, e.g. mpirun's ranks).
fn wait_with_cpu(child: &mut std::process::Child) -> std::io::Result<(ExitStatus, f64)> {
    use std::os::unix::process::ExitStatusExt;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: wait4 on our own child; both out-pointers are ours.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
        if r == pid {
            break;
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Ok((
        ExitStatus::from_raw(status),
        tv(ru.ru_utime) + tv(ru.ru_stime),
    ))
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
    /// `watch` sees every thermo row as LIGGGHTS prints it (progress).
    pub fn run(
        &self,
        rig: &str,
        dir: &Path,
        name: &str,
        script: &Script,
        watch: &dyn Fn(&Thermo),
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
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let start = Instant::now();
        let could_not = |e: std::io::Error| EngineError::Failed {
            rig: rig.into(),
            message: format!(
                "could not run {} in {}: {e}",
                self.binary.display(),
                dir.display()
            ),
        };
        let mut child = cmd.spawn().map_err(could_not)?;
        let mut stderr_pipe = child.stderr.take().expect("stderr is piped");
        let err_reader = std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = stderr_pipe.read_to_end(&mut buf);
            buf
        });
        // The screen, line by line as LIGGGHTS writes it: thermo rows are
        // the run's progress.
        let mut stdout = String::new();
        if let Some(out) = child.stdout.take() {
            let mut reader = BufReader::new(out);
            let mut line = String::new();
            while reader.read_line(&mut line).unwrap_or(0) > 0 {
                if let Some(t) = parse_thermo(&line) {
                    watch(&t);
                }
                stdout.push_str(&line);
                line.clear();
            }
        }
        let (status, cpu_seconds) = wait_with_cpu(&mut child).map_err(could_not)?;
        let stderr = err_reader.join().unwrap_or_default();
        let wall_seconds = start.elapsed().as_secs_f64();
        let screen = format!("{stdout}{}", String::from_utf8_lossy(&stderr));
        let _ = std::fs::write(dir.join(format!("{name}.screen")), &screen);
        let log = std::fs::read_to_string(dir.join(&log_name)).unwrap_or_else(|_| screen.clone());
        // LIGGGHTS exits 0 after some `ERROR:` lines (a failing `if`), so
        // both count as failure.
        let error_line = log
            .lines()
            .chain(screen.lines())
            .find(|l| l.starts_with("ERROR"));
        if !status.success() || error_line.is_some() {
            return Err(EngineError::Failed {
                rig: rig.into(),
                message: format!(
                    "LIGGGHTS ({}) failed with {} in node {} (input {input}, log {log_name}){}; last lines of the log:\n{}\n--- screen:\n{}",
                    self.binary.display(),
                    status,
                    dir.display(),
                    error_line.map(|l| format!(": {l}")).unwrap_or_default(),
                    tail(&log, TAIL_LINES),
                    tail(&screen, 8),
                ),
            });
        }
        let mut stats = loop_stats(&log, script.text().contains("mesh/surface"));
        stats.child_cpu_seconds = Some(cpu_seconds);
        Ok(RunLog {
            log,
            wall_seconds,
            stats,
        })
    }
}
