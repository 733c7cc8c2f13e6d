//! Checkpoints of a rig run in progress, and the replay that continues a
//! killed run from its last one bit for bit.
//!
//! A rig procedure is straight-line code: set-up, then phases
//! ([`Runner::phase`](crate::common::Runner::phase)) with code between them
//! that reads and changes the world (adds a blade, removes a pipe, measures
//! the heap's top). A checkpoint therefore holds, in the simulation's work
//! directory ([`CheckpointSpec::dir`]):
//!
//! - `phase-NNN.ckpt`, one per completed phase: the world at the phase's
//!   end, the runner's record (phase list, warnings, time series) and the
//!   phase observer's state, written once;
//! - `current.ckpt`, rewritten at every checkpoint: the request's
//!   fingerprint, the hash of every phase file, and (mid-phase) the state of
//!   the phase in progress: the world, the runner's record, the observer's
//!   state and where the phase's run stands (steps into its current chunk,
//!   its stop conditions);
//! - `files-N/`: a copy of the files the run had written into its output
//!   directory (the silo's snapshots during the discharge).
//!
//! Every file is written atomically with its blake3 hash
//! ([`demflow_dem::checkpoint`]); a file that fails its check, a missing
//! phase file or a fingerprint of another request makes the run start
//! over, saying so on stderr and in `restarts.log`: a damaged checkpoint is
//! never loaded.
//!
//! Resuming re-runs the procedure's code from the start. A phase the
//! checkpoint has completed is not simulated: its end state replaces the
//! world, its record the runner's, its observer state the observer's, so
//! the code after it sees exactly what it saw the first time. The phase in
//! progress continues from its mid-phase state with
//! [`World::run_continued`](demflow_dem::World::run_continued). Both are
//! bitwise: the engine restores its state bitwise and is deterministic.
//! The invariant this needs from a rig: everything a phase changes that
//! later code reads is in the world, the runner or the phase's observer
//! state ([`Runner::phase_with`](crate::common::Runner::phase_with); plain
//! `phase` observers are `Fn` and so cannot hold any).
//!
//! Phase ends are kept in memory and written only when a checkpoint is
//! due, so a run shorter than the interval writes nothing.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use demflow_dem::checkpoint::{read_checked, write_checked};
use demflow_dem::{StopCondition, World, WorldState};
use demflow_engine_api::{CheckpointSpec, EngineError};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::common::SeriesState;

/// Format version of the checkpoint files.
const VERSION: u32 = 1;
pub(crate) const MANIFEST: &str = "current.ckpt";

/// The runner's record as of a checkpoint.
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct RunnerState {
    pub phases: Vec<Value>,
    pub warnings: Vec<String>,
    pub series: SeriesState,
}

/// The state at the end of a completed phase.
#[derive(Serialize, Deserialize)]
pub(crate) struct PhaseEnd {
    pub index: usize,
    pub phase: String,
    pub settled: bool,
    pub runner: RunnerState,
    pub observer: Value,
    pub world: WorldState,
}

/// The state of a phase in progress.
#[derive(Serialize, Deserialize)]
pub(crate) struct MidPhase {
    pub index: usize,
    pub phase: String,
    /// Simulated time at the phase's start.
    pub t0: f64,
    /// Steps of the phase's completed chunks.
    pub steps: u64,
    /// Fallen clumps removed so far.
    pub removed: usize,
    /// Steps the chunk in progress had taken.
    pub already: u64,
    /// The stop conditions of the chunk in progress.
    pub stop: Vec<StopCondition>,
    pub runner: RunnerState,
    pub observer: Value,
    pub world: WorldState,
}

#[derive(Serialize, Deserialize)]
struct Manifest {
    version: u32,
    fingerprint: String,
    /// blake3 of the payload of `phase-NNN.ckpt`, by phase index.
    phases: Vec<String>,
    /// The copy of the output files (a directory in the work dir).
    files: Option<String>,
    mid: Option<MidPhase>,
}

/// Writes a run's checkpoints and hands a loaded one back phase by phase.
pub(crate) struct Checkpointer {
    dir: PathBuf,
    out_dir: PathBuf,
    every: Duration,
    every_steps: Option<u64>,
    fingerprint: String,
    last: Instant,
    last_step: Option<u64>,
    /// Hashes of the phase files on disk, by phase index.
    written: Vec<String>,
    /// Completed phases not yet written.
    pending: Vec<PhaseEnd>,
    /// Loaded phase ends still to replay, in phase order.
    replay: std::collections::VecDeque<PhaseEnd>,
    /// The loaded mid-phase state, until its phase resumes.
    mid: Option<MidPhase>,
    /// The loaded copy of the output files, restored at the resume point.
    files: Option<PathBuf>,
    /// Counter naming the copies of the output files.
    files_seq: u64,
}

fn ck_err(dir: &Path, message: impl std::fmt::Display) -> EngineError {
    EngineError::Io {
        path: dir.display().to_string(),
        source: std::io::Error::other(format!("checkpoint: {message}")),
    }
}

fn phase_file(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("phase-{index:03}.ckpt"))
}

impl Checkpointer {
    /// The checkpointer of a run of `spec` whose request has `fingerprint`
    /// and whose files go into `out_dir`: loads the checkpoint in
    /// `spec.dir` if there is a usable one, else starts clean (and says why
    /// when one was there but damaged or of another request).
    pub fn open(
        spec: &CheckpointSpec,
        fingerprint: &str,
        out_dir: &Path,
    ) -> Result<Checkpointer, EngineError> {
        if !(spec.every_seconds > 0.0) || spec.every_steps == Some(0) {
            return Err(ck_err(
                &spec.dir,
                format!(
                    "the interval must be > 0 s and > 0 steps (got {} s, {:?} steps)",
                    spec.every_seconds, spec.every_steps
                ),
            ));
        }
        let mut ck = Checkpointer {
            dir: spec.dir.clone(),
            out_dir: out_dir.to_path_buf(),
            every: Duration::from_secs_f64(spec.every_seconds.min(1e9)),
            every_steps: spec.every_steps,
            fingerprint: fingerprint.to_string(),
            last: Instant::now(),
            last_step: None,
            written: Vec::new(),
            pending: Vec::new(),
            replay: Default::default(),
            mid: None,
            files: None,
            files_seq: 0,
        };
        let manifest = ck.dir.join(MANIFEST);
        if !manifest.exists() {
            // Phase files without a manifest are from a run killed before
            // its first complete checkpoint: unusable.
            ck.clean()?;
            return Ok(ck);
        }
        match ck.load() {
            Ok(()) => {
                let at = match &ck.mid {
                    Some(m) => format!("in phase `{}` at t = {:.4} s", m.phase, m.world.time()),
                    None => format!("after {} phases", ck.replay.len()),
                };
                eprintln!(
                    "resuming from the checkpoint in {} ({at})",
                    ck.dir.display()
                );
            }
            Err(why) => {
                let msg = format!(
                    "the checkpoint in {} cannot be used ({why}); the simulation starts over",
                    ck.dir.display()
                );
                eprintln!("{msg}");
                ck.replay.clear();
                ck.mid = None;
                ck.files = None;
                ck.written.clear();
                ck.clean()?;
                let log = ck.dir.join("restarts.log");
                let mut old = std::fs::read_to_string(&log).unwrap_or_default();
                old.push_str(&msg);
                old.push('\n');
                std::fs::write(&log, old).map_err(|e| ck_err(&log, e))?;
            }
        }
        Ok(ck)
    }

    /// Reads and checks the manifest and every phase file it names.
    fn load(&mut self) -> Result<(), String> {
        let text = read_checked(&self.dir.join(MANIFEST)).map_err(|e| e.to_string())?;
        let m: Manifest = serde_json::from_slice(&text).map_err(|e| format!("{MANIFEST}: {e}"))?;
        if m.version != VERSION {
            return Err(format!(
                "format version {}, this build reads {VERSION}",
                m.version
            ));
        }
        if m.fingerprint != self.fingerprint {
            return Err("it belongs to another request (fingerprint differs)".into());
        }
        for (k, hash) in m.phases.iter().enumerate() {
            let p = phase_file(&self.dir, k);
            let payload = read_checked(&p).map_err(|e| e.to_string())?;
            if blake3::hash(&payload).to_hex().as_str() != hash {
                return Err(format!(
                    "{} is not the file the manifest names (hash differs)",
                    p.display()
                ));
            }
            let end: PhaseEnd =
                serde_json::from_slice(&payload).map_err(|e| format!("{}: {e}", p.display()))?;
            if end.index != k {
                return Err(format!("{} holds phase {}", p.display(), end.index));
            }
            self.replay.push_back(end);
        }
        if let Some(f) = &m.files {
            let d = self.dir.join(f);
            if !d.is_dir() {
                return Err(format!(
                    "the copy of the output files {} is missing",
                    d.display()
                ));
            }
            self.files = Some(d);
        }
        self.written = m.phases;
        self.mid = m.mid;
        if let Some(mid) = &self.mid
            && mid.index != self.written.len()
        {
            return Err(format!(
                "the phase in progress is {}, after {} completed phases",
                mid.index,
                self.written.len()
            ));
        }
        Ok(())
    }

    /// Removes every file of the work directory (creating it if needed).
    fn clean(&self) -> Result<(), EngineError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| ck_err(&self.dir, e))?;
        for e in std::fs::read_dir(&self.dir).map_err(|e| ck_err(&self.dir, e))? {
            let p = e.map_err(|e| ck_err(&self.dir, e))?.path();
            if p.file_name().is_some_and(|n| n == "restarts.log") {
                continue;
            }
            let r = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            r.map_err(|e| ck_err(&p, e))?;
        }
        Ok(())
    }

    /// The saved end of phase `index` when the checkpoint has completed it.
    pub fn replay_end(
        &mut self,
        index: usize,
        phase: &str,
    ) -> Result<Option<PhaseEnd>, EngineError> {
        let Some(end) = self.replay.pop_front() else {
            return Ok(None);
        };
        if end.index != index || end.phase != phase {
            return Err(ck_err(
                &self.dir,
                format!(
                    "the procedure reached phase {index} `{phase}` where the checkpoint has phase {} `{}`",
                    end.index, end.phase
                ),
            ));
        }
        if self.replay.is_empty() && self.mid.is_none() {
            self.restore_files()?;
        }
        Ok(Some(end))
    }

    /// The saved state of phase `index` when the checkpoint is inside it.
    pub fn take_mid(&mut self, index: usize, phase: &str) -> Result<Option<MidPhase>, EngineError> {
        match &self.mid {
            Some(m) if m.index == index => {
                if m.phase != phase {
                    return Err(ck_err(
                        &self.dir,
                        format!(
                            "the procedure reached phase {index} `{phase}` where the checkpoint has `{}`",
                            m.phase
                        ),
                    ));
                }
                self.restore_files()?;
                Ok(self.mid.take())
            }
            _ => Ok(None),
        }
    }

    fn restore_files(&mut self) -> Result<(), EngineError> {
        let Some(src) = self.files.take() else {
            return Ok(());
        };
        std::fs::create_dir_all(&self.out_dir).map_err(|e| ck_err(&self.out_dir, e))?;
        for e in std::fs::read_dir(&src).map_err(|e| ck_err(&src, e))? {
            let p = e.map_err(|e| ck_err(&src, e))?.path();
            let to = self.out_dir.join(p.file_name().expect("a file name"));
            std::fs::copy(&p, &to).map_err(|e| ck_err(&to, e))?;
        }
        Ok(())
    }

    /// True when a checkpoint is due at world step `step` (the interval has
    /// passed in wall time or in steps since the last one).
    pub fn due(&mut self, step: u64) -> bool {
        let last = *self.last_step.get_or_insert(step);
        self.last.elapsed() >= self.every
            || self
                .every_steps
                .is_some_and(|n| step.saturating_sub(last) >= n)
    }

    /// Records the end of a phase; writes a checkpoint when one is due.
    pub fn phase_end(&mut self, end: PhaseEnd, step: u64) -> Result<(), EngineError> {
        self.pending.push(end);
        if self.due(step) {
            self.write(None, step)?;
        }
        Ok(())
    }

    /// Writes a checkpoint inside a phase.
    pub fn write_mid(&mut self, mid: MidPhase, step: u64) -> Result<(), EngineError> {
        self.write(Some(mid), step)
    }

    fn write(&mut self, mid: Option<MidPhase>, step: u64) -> Result<(), EngineError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| ck_err(&self.dir, e))?;
        for end in std::mem::take(&mut self.pending) {
            let payload = serde_json::to_vec(&end).map_err(|e| ck_err(&self.dir, e))?;
            let p = phase_file(&self.dir, end.index);
            write_checked(&p, &payload).map_err(|e| ck_err(&p, e))?;
            self.written
                .push(blake3::hash(&payload).to_hex().to_string());
        }
        // Copy the output files, then name the copy in the manifest: the
        // manifest is what a resume trusts, so it is written last.
        self.files_seq += 1;
        let name = format!("files-{}-{}", std::process::id(), self.files_seq);
        let copy = self.dir.join(&name);
        std::fs::create_dir_all(&copy).map_err(|e| ck_err(&copy, e))?;
        if self.out_dir.is_dir() {
            for e in std::fs::read_dir(&self.out_dir).map_err(|e| ck_err(&self.out_dir, e))? {
                let p = e.map_err(|e| ck_err(&self.out_dir, e))?.path();
                if p.is_file() {
                    let to = copy.join(p.file_name().expect("a file name"));
                    std::fs::copy(&p, &to).map_err(|e| ck_err(&to, e))?;
                }
            }
        }
        let m = Manifest {
            version: VERSION,
            fingerprint: self.fingerprint.clone(),
            phases: self.written.clone(),
            files: Some(name.clone()),
            mid,
        };
        let payload = serde_json::to_vec(&m).map_err(|e| ck_err(&self.dir, e))?;
        let p = self.dir.join(MANIFEST);
        write_checked(&p, &payload).map_err(|e| ck_err(&p, e))?;
        // Older copies of the output files are no longer named.
        for e in std::fs::read_dir(&self.dir).map_err(|e| ck_err(&self.dir, e))? {
            let p = e.map_err(|e| ck_err(&self.dir, e))?.path();
            let n = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if n.starts_with("files-") && n != name {
                std::fs::remove_dir_all(&p).map_err(|e| ck_err(&p, e))?;
            }
        }
        self.last = Instant::now();
        self.last_step = Some(step);
        Ok(())
    }
}

/// Replaces `world` by a saved state, keeping its thread count.
pub(crate) fn restore_world(
    rig: &str,
    world: &mut World,
    state: WorldState,
) -> Result<(), EngineError> {
    world.load_state(state).map_err(crate::common::dem_err(rig))
}

/// Serde of an `f64` as its bits: JSON has no NaN or infinity, and a
/// checkpoint must give back every value exactly (tracked columns and
/// observer records hold NaN where a quantity does not exist yet).
pub mod bits {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the bits.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }

    /// Reads the bits.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

/// [`bits`] for a `Vec<f64>`.
pub mod bits_vec {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the bits.
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| x.to_bits()))
    }

    /// Reads the bits.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<u64>::deserialize(d).map(|v| v.into_iter().map(f64::from_bits).collect())
    }
}

/// Rows of numbers that a checkpoint gives back bit for bit, NaN included
/// (a rig's CSV rows recorded by a phase observer).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ExactRows(#[serde(with = "rows_bits")] pub Vec<Vec<f64>>);

mod rows_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(
            v.iter()
                .map(|r| r.iter().map(|x| x.to_bits()).collect::<Vec<u64>>()),
        )
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
        Vec::<Vec<u64>>::deserialize(d).map(|v| {
            v.into_iter()
                .map(|r| r.into_iter().map(f64::from_bits).collect())
                .collect()
        })
    }
}
