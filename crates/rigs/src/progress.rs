//! How far an unfinished run got, read from the checkpoint manifest it
//! left (`resume.rs` writes it; `plan` and `status` show it). Outside the
//! results code hash (`build.rs`): reading decides no result, the run
//! checks the checkpoint again when it resumes.

use std::path::Path;

use demflow_dem::checkpoint::read_checked;
use demflow_engine_api::CheckpointProgress;
use serde::Deserialize;

/// The manifest's fields progress needs (the rest, the world state above
/// all, is skipped while parsing).
#[derive(Deserialize)]
struct ManifestView {
    phases: Vec<String>,
    mid: Option<MidView>,
}

#[derive(Deserialize)]
struct MidView {
    phase: String,
    world: WorldView,
}

/// `demflow_dem::WorldState` as serialised: `{version, core: {time, …}}`.
#[derive(Deserialize)]
struct WorldView {
    core: CoreTime,
}

#[derive(Deserialize)]
struct CoreTime {
    time: f64,
}

/// The progress a checkpoint directory records; `None` when it holds no
/// manifest or one that fails its hash check (a resume would start over).
pub fn read(dir: &Path) -> Option<CheckpointProgress> {
    let path = dir.join(crate::resume::MANIFEST);
    let payload = read_checked(&path).ok()?;
    let m: ManifestView = serde_json::from_slice(&payload).ok()?;
    let written_unix = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_secs());
    Some(CheckpointProgress {
        phases_done: m.phases.len(),
        phase: m.mid.as_ref().map(|p| p.phase.clone()),
        simulated_seconds: m.mid.map(|p| p.world.core.time),
        written_unix,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use demflow_dem::checkpoint::write_checked;

    #[test]
    fn a_manifest_gives_its_phases_and_time_and_a_damaged_one_nothing() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read(dir.path()).is_none(), "no checkpoint yet");
        let manifest = serde_json::json!({
            "version": 1, "fingerprint": "f", "phases": ["a", "b"], "files": null,
            "mid": {"phase": "lift", "t0": 1.0, "world": {"version": 1, "core": {"time": 1.25, "step": 9}}, "steps": 3}
        });
        let path = dir.path().join(crate::resume::MANIFEST);
        write_checked(&path, &serde_json::to_vec(&manifest).unwrap()).unwrap();
        let p = read(dir.path()).unwrap();
        assert_eq!(p.phases_done, 2);
        assert_eq!(p.phase.as_deref(), Some("lift"));
        assert_eq!(p.simulated_seconds, Some(1.25));
        assert!(p.written_unix.is_some());
        // One byte changed: the hash check fails, as a resume's would.
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 3;
        bytes[last] ^= 1;
        std::fs::write(&path, bytes).unwrap();
        assert!(read(dir.path()).is_none());
    }

    #[test]
    fn the_view_reads_the_time_of_a_real_world_state() {
        // The manifest embeds `WorldState` as the engine serialises it; a
        // change of that format must fail here, not hide every run's
        // progress from `plan`.
        let w = demflow_dem::World::new(demflow_dem::SimConfig::default()).unwrap();
        let state = serde_json::to_value(w.save_state()).unwrap();
        let view: WorldView = serde_json::from_value(state).unwrap();
        assert_eq!(view.core.time, 0.0);
    }
}
