//! Checkpoint and resume are bitwise: a rig run killed (SIGKILL) at random
//! points and restarted each time from its checkpoint returns exactly what
//! the uninterrupted run returns, files included; a damaged checkpoint is
//! refused and the run starts over.
//!
//! The killed runs are child processes of this test binary: the test
//! re-executes itself with only the ignored `child` test selected and the
//! work directory in an environment variable.

#[allow(dead_code)] // the helpers other rig tests use
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use demflow_engine_api::{
    CheckpointSpec, Engine, MaterialState, NoProgress, ParticleModel, SimOutput, SimRequest,
};
use demflow_rigs::EmbeddedEngine;
use serde_json::json;

const CHILD_ENV: &str = "DEMFLOW_RESUME_TEST_DIR";

/// A bulk-density cup small enough to run in a few seconds that still has
/// every kind of phase: a rate insertion, a settling phase with the
/// kinetic-energy stop, a moving blade added between phases, fallen clumps
/// removed between chunks, and a time series.
fn request(checkpoint: Option<CheckpointSpec>) -> SimRequest {
    SimRequest {
        // The child's engine threads (`spawn` sets them): requests carry
        // their threads since the executor chooses them per simulation.
        threads: std::env::var("DEMFLOW_DEM_THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1),
        rig: "bulk_density".into(),
        settings: json!({"preset": "quick", "scale": 0.5, "settle_time": 0.1,
            "final_settle_time": 0.06, "blade_speed": 0.8}),
        params: common::params(&[]),
        material_state: MaterialState::Dry,
        particle: ParticleModel::iron_ore_clump(),
        seed: 10007,
        design_point: Default::default(),
        checkpoint,
    }
}

/// Every file of a run's output directory, by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// The child: runs the request with checkpoints every 150 steps into
/// `$DIR/ckpt`, its files into a fresh `$DIR/out-PID` (as a new attempt of
/// the pipeline gets a fresh work dir), and on success renames that to
/// `$DIR/done` and writes the output to `$DIR/done.json`.
#[test]
#[ignore = "run by killed_runs_resume_bitwise as its child process"]
fn child() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let dir = PathBuf::from(dir);
    let out = dir.join(format!("out-{}", std::process::id()));
    let req = request(Some(CheckpointSpec {
        dir: dir.join("ckpt"),
        every_seconds: 1e6,
        every_steps: Some(150),
    }));
    let o = EmbeddedEngine::new()
        .run(&req, None, &out, &NoProgress)
        .unwrap();
    std::fs::write(dir.join("done.json"), serde_json::to_vec(&o).unwrap()).unwrap();
    std::fs::rename(&out, dir.join("done")).unwrap();
}

/// Starts the child on `dir` with `threads` engine threads; its stderr goes
/// to `dir/stderr-N`.
fn spawn(dir: &Path, threads: usize, n: usize) -> std::process::Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(CHILD_ENV, dir)
        .env("DEMFLOW_DEM_THREADS", threads.to_string())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join(format!("stderr-{n}"))).unwrap())
        .spawn()
        .unwrap()
}

fn stderr_of(dir: &Path, n: usize) -> String {
    std::fs::read_to_string(dir.join(format!("stderr-{n}"))).unwrap()
}

/// The uninterrupted run, in process and without checkpoints.
fn reference(dir: &Path) -> (SimOutput, Vec<(String, Vec<u8>)>, Duration) {
    let out = dir.join("reference");
    let t = Instant::now();
    let o = EmbeddedEngine::new()
        .run(&request(None), None, &out, &NoProgress)
        .unwrap();
    (o, files(&out), t.elapsed())
}

/// A small deterministic generator (xorshift64*) for the kill times: the
/// test is reproducible in what it asks, if not in where the kernel stops
/// the child.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Runs the child on `dir` to completion, killing it after a random
/// fraction `lo..hi` of an uninterrupted run's time each time, at most
/// `max_kills` times; returns the kills, the attempts that resumed from a
/// checkpoint, and those of them that resumed inside a phase.
fn kill_until_done(
    dir: &Path,
    max_kills: usize,
    run_time: Duration,
    (lo, hi): (f64, f64),
    seed: u64,
) -> (usize, usize, usize) {
    let mut rng = Rng(seed);
    let (mut kills, mut resumed, mut mid) = (0, 0, 0);
    for n in 0.. {
        // Alternate the thread count: a checkpoint written with one count
        // resumes with another (the engine is bitwise across counts).
        let mut child = spawn(dir, 1 + n % 2, n);
        let done = if kills < max_kills {
            let deadline = Instant::now() + run_time.mul_f64(lo + (hi - lo) * rng.uniform());
            loop {
                if let Some(status) = child.try_wait().unwrap() {
                    break Some(status);
                }
                if Instant::now() >= deadline {
                    let _ = child.kill(); // SIGKILL on Unix
                    let _ = child.wait();
                    kills += 1;
                    break None;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        } else {
            Some(child.wait().unwrap())
        };
        let err = stderr_of(dir, n);
        if err.contains("resuming from the checkpoint") {
            resumed += 1;
            mid += err.contains("(in phase `") as usize;
        }
        assert!(!err.contains("cannot be used"), "attempt {n}: {err}");
        if let Some(status) = done {
            assert!(status.success(), "attempt {n} failed:\n{err}");
            return (kills, resumed, mid);
        }
    }
    unreachable!()
}

#[test]
fn killed_runs_resume_bitwise() {
    let tmp = tempfile::tempdir().unwrap();
    let (want, want_files, run_time) = reference(tmp.path());
    let dir = tmp.path().join("killed");
    std::fs::create_dir_all(&dir).unwrap();
    // Each attempt runs 8–30 % of an uninterrupted run's time before its
    // kill (start-up and replay included), so it takes several.
    let (kills, resumed, mid) =
        kill_until_done(&dir, 12, run_time, (0.08, 0.3), 0x9e37_79b9_7f4a_7c15);
    // The test means something only if there were kills and attempts did
    // resume, some inside a phase (a kill before the first checkpoint
    // resumes nothing).
    assert!(
        kills >= 5 && resumed >= 4 && mid >= 2,
        "{kills} kills, {resumed} attempts resumed, {mid} inside a phase"
    );
    let got: SimOutput =
        serde_json::from_slice(&std::fs::read(dir.join("done.json")).unwrap()).unwrap();
    // Bit for bit: the serialised outputs are equal byte for byte (floats
    // are written exactly), and so is every file.
    assert_eq!(
        serde_json::to_string(&got).unwrap(),
        serde_json::to_string(&want).unwrap()
    );
    let got_files = files(&dir.join("done"));
    assert_eq!(
        got_files.iter().map(|f| &f.0).collect::<Vec<_>>(),
        want_files.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, a), (_, b)) in got_files.iter().zip(&want_files) {
        assert!(a == b, "{name} differs from the uninterrupted run's");
    }
}

#[test]
fn a_damaged_checkpoint_is_refused_and_the_run_starts_over() {
    let tmp = tempfile::tempdir().unwrap();
    let (want, want_files, run_time) = reference(tmp.path());
    let dir = tmp.path().join("damaged");
    std::fs::create_dir_all(&dir).unwrap();
    // Run until a checkpoint inside a phase exists, then kill.
    let manifest = dir.join("ckpt").join("current.ckpt");
    let mut child = spawn(&dir, 1, 0);
    let t = Instant::now();
    while !manifest.exists() && t.elapsed() < 20 * run_time {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(run_time / 10);
    let _ = child.kill();
    let _ = child.wait();
    assert!(manifest.exists(), "no checkpoint was written");
    // One flipped bit in the middle of the manifest.
    let mut bytes = std::fs::read(&manifest).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(&manifest, &bytes).unwrap();
    let mut child = spawn(&dir, 2, 1);
    assert!(child.wait().unwrap().success(), "{}", stderr_of(&dir, 1));
    let err = stderr_of(&dir, 1);
    assert!(
        err.contains("cannot be used") && err.contains("damaged") && err.contains("starts over"),
        "{err}"
    );
    assert!(!err.contains("resuming"), "{err}");
    let log = std::fs::read_to_string(dir.join("ckpt").join("restarts.log")).unwrap();
    assert!(log.contains("damaged"), "{log}");
    // Started over, it computes the same result.
    let got: SimOutput =
        serde_json::from_slice(&std::fs::read(dir.join("done.json")).unwrap()).unwrap();
    assert_eq!(
        serde_json::to_string(&got).unwrap(),
        serde_json::to_string(&want).unwrap()
    );
    assert!(files(&dir.join("done")) == want_files);
}

/// The long variant: many more, shorter attempts (run it by hand,
/// `cargo test --release -p demflow-rigs --test resume -- --ignored many_kills`).
#[test]
#[ignore = "long: 40 kills"]
fn many_kills() {
    let tmp = tempfile::tempdir().unwrap();
    let (want, _, run_time) = reference(tmp.path());
    let dir = tmp.path().join("killed");
    std::fs::create_dir_all(&dir).unwrap();
    let (kills, resumed, mid) = kill_until_done(&dir, 40, run_time, (0.03, 0.1), 0x1234_5678);
    assert!(
        kills >= 20 && resumed >= 15 && mid >= 10,
        "{kills} kills, {resumed} resumed, {mid} mid-phase"
    );
    let got: SimOutput =
        serde_json::from_slice(&std::fs::read(dir.join("done.json")).unwrap()).unwrap();
    assert_eq!(
        serde_json::to_string(&got).unwrap(),
        serde_json::to_string(&want).unwrap()
    );
}
