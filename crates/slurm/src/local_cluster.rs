//! A throw-away single-node Slurm cluster on this machine, for tests and
//! demonstrations: its own munged, slurmctld and slurmd with their own
//! socket, ports, cluster name, state and logs in a temporary directory.
//!
//! Needs root and the Debian packages `slurm-wlm` and `munge`
//! (`apt-get install -y slurm-wlm munge`). Accounting is off
//! (`accounting_storage/none`, so the driver polls with `squeue`) and
//! `jobcomp/filetxt` writes one line per finished job to
//! [`LocalCluster::jobcomp_path`], the scheduler's own record of what ran.
//!
//! Daemons are stopped on drop by the pids in their pid files, never by name.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use crate::slurm::SlurmCli;

/// The apt line that installs what [`LocalCluster`] needs.
pub const APT_LINE: &str = "apt-get install -y slurm-wlm munge";

/// Environment variable that turns a missing Slurm into a skipped test.
pub const SKIP_ENV: &str = "DEMFLOW_SKIP_SLURM";

static SEQ: AtomicU32 = AtomicU32::new(0);

/// A running single-node cluster (see the module docs).
pub struct LocalCluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
    node: String,
    cpus: usize,
}

fn free_port() -> std::io::Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn read_pid(path: &Path) -> Option<u32> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn alive(pid: u32) -> bool {
    // A zombie still has /proc/<pid>; its state letter is Z.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => s
            .rsplit_once(')')
            .map(|(_, r)| !r.trim_start().starts_with('Z'))
            .unwrap_or(true),
        Err(_) => false,
    }
}

fn stop_pid(pid: u32) {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(pid.to_string())
        .status();
    let t = Instant::now();
    while alive(pid) && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    if alive(pid) {
        let _ = Command::new("kill")
            .arg("-KILL")
            .arg(pid.to_string())
            .status();
    }
}

fn which(program: &str) -> bool {
    let Some(path) = std::env::var_os("PATH") else {
        return false;
    };
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/sbin")])
        .any(|d| d.join(program).is_file())
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(1).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

fn sbin(program: &str) -> PathBuf {
    for d in ["/usr/sbin", "/sbin"] {
        let p = Path::new(d).join(program);
        if p.is_file() {
            return p;
        }
    }
    PathBuf::from(program)
}

fn total_memory_mb() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map(|kb| kb / 1024)
        .unwrap_or(2048)
}

impl LocalCluster {
    /// Starts a cluster; `Ok(None)` when Slurm is unavailable and
    /// `DEMFLOW_SKIP_SLURM=1` is set. Without that variable a machine
    /// lacking Slurm, munge or root is an error naming the packages, so
    /// that a test never passes silently.
    pub fn start_or_skip() -> Result<Option<LocalCluster>, String> {
        LocalCluster::start_or_skip_with_cpus(None)
    }

    /// [`LocalCluster::start_or_skip`] with a node of `cpus` CPUs (default:
    /// this machine's). More CPUs than the machine has (allowed by
    /// `SlurmdParameters=config_overrides`) run many tiny jobs at once.
    pub fn start_or_skip_with_cpus(cpus: Option<usize>) -> Result<Option<LocalCluster>, String> {
        let missing: Vec<&str> = [
            "munged",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scontrol",
        ]
        .into_iter()
        .filter(|p| !which(p))
        .collect();
        let problem = if !missing.is_empty() {
            Some(format!(
                "missing {} (install with `{APT_LINE}`)",
                missing.join(", ")
            ))
        } else if !is_root() {
            Some("the test cluster's daemons must run as root".to_string())
        } else {
            None
        };
        if let Some(p) = problem {
            if std::env::var(SKIP_ENV).as_deref() == Ok("1") {
                return Ok(None);
            }
            return Err(format!(
                "Slurm tests need a local Slurm cluster: {p}. Install it with `{APT_LINE}` and run as root, or set {SKIP_ENV}=1 to skip them"
            ));
        }
        LocalCluster::start(cpus).map(Some)
    }

    /// Starts a cluster whose node has `cpus` CPUs (default: this
    /// machine's); see [`LocalCluster::start_or_skip`].
    pub fn start(cpus: Option<usize>) -> Result<LocalCluster, String> {
        let seq = SEQ.fetch_add(1, Ordering::SeqCst);
        let tag = format!("df{}x{seq}", std::process::id());
        // Short path: munge's socket path must fit in sun_path (108 bytes).
        let dir = tempfile::Builder::new()
            .prefix(&format!("{tag}-"))
            .tempdir_in("/tmp")
            .map_err(|e| format!("temp dir: {e}"))?;
        let d = dir.path().to_path_buf();
        for sub in ["state", "spool", "log", "munge", "msock"] {
            std::fs::create_dir_all(d.join(sub))
                .map_err(|e| format!("{}: {e}", d.join(sub).display()))?;
        }
        let cpus = cpus.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        let mut cluster = LocalCluster {
            dir,
            conf: d.join("slurm.conf"),
            node: format!("{tag}n"),
            cpus,
        };

        // munged with its own key and socket, so clusters of parallel
        // test binaries do not share (or kill) one munged.
        let key = d.join("munge/munge.key");
        let mut bytes = vec![0u8; 1024];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut bytes))
            .map_err(|e| format!("/dev/urandom: {e}"))?;
        std::fs::write(&key, &bytes).map_err(|e| format!("{}: {e}", key.display()))?;
        let chmod = |mode: &str, p: &Path| {
            Command::new("chmod")
                .arg(mode)
                .arg(p)
                .status()
                .map(|_| ())
                .map_err(|e| format!("chmod: {e}"))
        };
        chmod("400", &key)?;
        chmod("700", &d.join("munge"))?;
        chmod("755", &d.join("msock"))?;
        chmod("755", &d)?;
        let sock = d.join("msock/munge.socket");
        let status = Command::new(sbin("munged"))
            .arg("--force")
            .arg(format!("--socket={}", sock.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!(
                "--pid-file={}",
                d.join("munge/munged.pid").display()
            ))
            .arg(format!("--log-file={}", d.join("log/munged.log").display()))
            .arg(format!("--seed-file={}", d.join("munge/seed").display()))
            .status()
            .map_err(|e| format!("starting munged: {e}"))?;
        if !status.success() {
            return Err(format!(
                "munged failed ({status}); see {}",
                d.join("log/munged.log").display()
            ));
        }

        let (ctld_port, d_port) = (
            free_port().map_err(|e| e.to_string())?,
            free_port().map_err(|e| e.to_string())?,
        );
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_owned())
            .unwrap_or_else(|_| "localhost".into());
        let mem = (total_memory_mb() / 2).max(512);
        let p = |s: &str| d.join(s).display().to_string();
        let mut conf = String::new();
        let _ = writeln!(conf, "ClusterName={tag}");
        let _ = writeln!(conf, "SlurmctldHost={host}(127.0.0.1)");
        let _ = writeln!(conf, "SlurmctldPort={ctld_port}");
        let _ = writeln!(conf, "SlurmdPort={d_port}");
        let _ = writeln!(conf, "SlurmUser=root\nSlurmdUser=root");
        let _ = writeln!(conf, "AuthType=auth/munge\nCredType=cred/munge");
        let _ = writeln!(conf, "AuthInfo=socket={}", sock.display());
        let _ = writeln!(conf, "StateSaveLocation={}", p("state"));
        let _ = writeln!(conf, "SlurmdSpoolDir={}", p("spool"));
        let _ = writeln!(conf, "SlurmctldPidFile={}", p("slurmctld.pid"));
        let _ = writeln!(conf, "SlurmdPidFile={}", p("slurmd.pid"));
        let _ = writeln!(conf, "SlurmctldLogFile={}", p("log/slurmctld.log"));
        let _ = writeln!(conf, "SlurmdLogFile={}", p("log/slurmd.log"));
        conf.push_str(
            "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nReturnToService=2\n\
             SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/filetxt\nMpiDefault=none\nSlurmdParameters=config_overrides\n\
             KillWait=2\nMinJobAge=300\n",
        );
        let _ = writeln!(conf, "JobCompLoc={}", p("log/jobcomp.txt"));
        let _ = writeln!(
            conf,
            "NodeName={} NodeHostname={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem} State=UNKNOWN",
            cluster.node
        );
        let _ = writeln!(
            conf,
            "PartitionName=debug Nodes={} Default=YES MaxTime=INFINITE State=UP",
            cluster.node
        );
        std::fs::write(&cluster.conf, conf)
            .map_err(|e| format!("{}: {e}", cluster.conf.display()))?;

        let run = |cmd: &mut Command, what: &str| -> Result<(), String> {
            let out = cmd
                .env("SLURM_CONF", &cluster.conf)
                .output()
                .map_err(|e| format!("{what}: {e}"))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!(
                    "{what} failed: {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                ))
            }
        };
        run(&mut Command::new(sbin("slurmctld")), "slurmctld")?;
        run(
            Command::new(sbin("slurmd")).arg("-N").arg(&cluster.node),
            "slurmd",
        )?;
        // Wait for the node to report idle.
        let t = Instant::now();
        loop {
            let out = Command::new("sinfo")
                .args(["--noheader", "--format=%t"])
                .env("SLURM_CONF", &cluster.conf)
                .output();
            if let Ok(o) = out
                && String::from_utf8_lossy(&o.stdout).trim() == "idle"
            {
                break;
            }
            if t.elapsed() > Duration::from_secs(30) {
                let log = std::fs::read_to_string(d.join("log/slurmctld.log")).unwrap_or_default();
                let tail: Vec<&str> = log.lines().rev().take(10).collect();
                cluster.stop();
                return Err(format!(
                    "the test cluster's node did not become idle within 30 s; slurmctld log ends:\n{}",
                    tail.join("\n")
                ));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(cluster)
    }

    /// Its `slurm.conf` (clients find the cluster through `SLURM_CONF`).
    pub fn conf(&self) -> &Path {
        &self.conf
    }

    /// CPUs of its one node.
    pub fn cpus(&self) -> usize {
        self.cpus
    }

    /// The scratch directory.
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// A [`SlurmCli`] talking to this cluster.
    pub fn cli(&self) -> SlurmCli {
        SlurmCli::new().with_env("SLURM_CONF", &self.conf)
    }

    /// The `jobcomp/filetxt` log: one line per finished job.
    pub fn jobcomp_path(&self) -> PathBuf {
        self.dir.path().join("log/jobcomp.txt")
    }

    /// The `jobcomp` lines as `Key=Value` maps, oldest first.
    pub fn jobcomp(&self) -> Vec<BTreeMap<String, String>> {
        let text = std::fs::read_to_string(self.jobcomp_path()).unwrap_or_default();
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                l.split_whitespace()
                    .filter_map(|t| t.split_once('=').map(|(k, v)| (k.to_owned(), v.to_owned())))
                    .collect()
            })
            .collect()
    }

    /// [`LocalCluster::jobcomp`] once it holds at least `n` lines, or
    /// after 30 s: slurmctld appends a job's completion line after the job
    /// has left the queue, so a caller that saw the job finish may read the
    /// log before the line is there (seen under load).
    pub fn jobcomp_settled(&self, n: usize) -> Vec<BTreeMap<String, String>> {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
        loop {
            let lines = self.jobcomp();
            if lines.len() >= n || std::time::Instant::now() > until {
                return lines;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }

    fn stop(&mut self) {
        let d = self.dir.path().to_path_buf();
        // Running jobs first, so no slurmstepd outlives its cluster.
        let out = Command::new("squeue")
            .args(["--noheader", "--format=%A"])
            .env("SLURM_CONF", &self.conf)
            .output();
        if let Ok(o) = out {
            let ids: Vec<String> = String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .map(str::to_owned)
                .collect();
            if !ids.is_empty() {
                let _ = Command::new("scancel")
                    .args(&ids)
                    .env("SLURM_CONF", &self.conf)
                    .status();
                let t = Instant::now();
                while t.elapsed() < Duration::from_secs(5) {
                    let o = Command::new("squeue")
                        .args(["--noheader"])
                        .env("SLURM_CONF", &self.conf)
                        .output();
                    if o.map(|o| o.stdout.is_empty()).unwrap_or(true) {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        }
        for pidfile in ["slurmd.pid", "slurmctld.pid", "munge/munged.pid"] {
            if let Some(pid) = read_pid(&d.join(pidfile)) {
                stop_pid(pid);
            }
        }
    }
}

impl Drop for LocalCluster {
    fn drop(&mut self) {
        self.stop();
    }
}
