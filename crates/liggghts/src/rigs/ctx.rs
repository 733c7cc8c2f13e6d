//! What every LIGGGHTS rig run shares: its context (settings, parameters,
//! the clump, the launcher and the work done so far), errors, and the fill
//! metadata written between invocations.

use std::path::Path;

use demflow_dem::TriMesh;
use demflow_engine_api::{EngineError, MaterialState, Progress, ProgressSink};
use demflow_rigs::common::Scene;
use demflow_rigs::{Params, Settings};
use serde_json::{Value, json};

use crate::dump::phases_from_log;
use crate::run::Launcher;
use crate::script::{ContactModel, Script};
use demflow_engine_api::SimStats;

pub(super) fn failed(rig: &str, message: impl Into<String>) -> EngineError {
    EngineError::Failed {
        rig: rig.into(),
        message: message.into(),
    }
}

pub(super) fn io_err(path: &Path) -> impl Fn(std::io::Error) -> EngineError + '_ {
    move |source| EngineError::Io {
        path: path.display().to_string(),
        source,
    }
}

pub(super) fn dump_err(rig: &str) -> impl Fn(crate::dump::DumpError) -> EngineError + '_ {
    move |e| failed(rig, e.to_string())
}

/// What a rig run knows before it writes a script.
pub(super) struct Ctx<'a> {
    pub(super) rig: &'a str,
    pub(super) settings: Settings,
    pub(super) params: Params,
    pub(super) state: MaterialState,
    pub(super) seed: u64,
    pub(super) launcher: &'a Launcher,
    pub(super) out_dir: &'a Path,
    pub(super) progress: &'a dyn ProgressSink,
    /// The campaign's clump as simulated (centre, radius).
    pub(super) spheres: Vec<([f64; 3], f64)>,
    /// Timestep, clump length, largest radius, clump volume, Rayleigh time:
    /// computed by `demflow-rigs` exactly as for the embedded engine.
    pub(super) dt: f64,
    pub(super) clump_length: f64,
    pub(super) r_max: f64,
    pub(super) clump_volume: f64,
    pub(super) rayleigh: f64,
    /// The work of every LIGGGHTS invocation so far.
    pub(super) stats: std::cell::RefCell<SimStats>,
    /// The phase and target of the last [`Ctx::report`], for the progress
    /// read from the thermo output while LIGGGHTS runs.
    pub(super) reported: std::cell::Cell<(&'static str, f64)>,
}

impl<'a> Ctx<'a> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        rig: &'a str,
        settings: Settings,
        params: Params,
        state: MaterialState,
        particle: &demflow_engine_api::ParticleModel,
        seed: u64,
        launcher: &'a Launcher,
        out_dir: &'a Path,
        progress: &'a dyn ProgressSink,
    ) -> Result<Ctx<'a>, EngineError> {
        // The embedded scene computes Δt, the clump's mass properties and
        // sizes; building it costs microseconds and guarantees the two
        // engines agree on them.
        let scene = Scene::new(rig, &params, particle, &settings, 1)?;
        let spheres = particle
            .simulated_spheres()
            .iter()
            .map(|s| (s.center, s.radius))
            .collect();
        std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
        Ok(Ctx {
            rig,
            settings,
            params,
            state,
            seed,
            launcher,
            out_dir,
            progress,
            spheres,
            dt: scene.dt,
            clump_length: scene.clump_length,
            r_max: scene.r_max,
            clump_volume: scene.clump_volume,
            rayleigh: scene.rayleigh,
            stats: Default::default(),
            reported: std::cell::Cell::new(("liggghts", 0.0)),
        })
    }

    /// The context of a simulation request: its parameters (those in
    /// `used`, dry values applied), state, particle and seed.
    pub(super) fn of_request(
        request: &'a demflow_engine_api::SimRequest,
        settings: Settings,
        used: &[String],
        launcher: &'a Launcher,
        out_dir: &'a Path,
        progress: &'a dyn ProgressSink,
    ) -> Result<Ctx<'a>, EngineError> {
        let params = Params::from_set(&request.params, used, request.material_state)?;
        Ctx::new(
            &request.rig,
            settings,
            params,
            request.material_state,
            &request.particle,
            request.seed,
            launcher,
            out_dir,
            progress,
        )
    }

    pub(super) fn model(&self) -> ContactModel {
        ContactModel {
            cohesion: self.state == MaterialState::Moist
                && (self.params.ed_a > 0.0 || self.params.ed_c > 0.0),
        }
    }

    pub(super) fn s(&self, k: &str) -> f64 {
        self.settings.f64(k)
    }

    /// Writes `mesh` as `<name>.stl` in the run directory; returns the file name.
    pub(super) fn stl(&self, name: &str, mesh: &TriMesh) -> Result<String, EngineError> {
        let file = format!("{name}.stl");
        demflow_dem::mesh::write_stl(&self.out_dir.join(&file), mesh, name)
            .map_err(|e| failed(self.rig, e.to_string()))?;
        Ok(file)
    }

    /// The neighbour skin of the embedded engine: half the largest radius.
    pub(super) fn skin(&self) -> f64 {
        0.5 * self.r_max
    }

    /// Preamble, box, neighbours, materials, pair style and template of a fresh run.
    pub(super) fn fresh(&self, title: &str, lo: [f64; 3], hi: [f64; 3]) -> Script {
        let mut s = Script::new(title);
        s.preamble().create_box(lo, hi).neighbor(self.skin());
        let m = self.model();
        s.materials(&self.params, m.cohesion)
            .pair_style(m)
            .template(&self.spheres, self.params.rho_p, self.seed);
        s
    }

    /// The same after `read_restart` of a fill: the run's own parameters
    /// replace the fill's pair table, as in the embedded `Scene::restore`.
    pub(super) fn restarted(&self, title: &str, fill_dir: &Path) -> Result<Script, EngineError> {
        self.restarted_from(title, &fill_dir.join("fill.restart"))
    }

    pub(super) fn restarted_from(
        &self,
        title: &str,
        restart: &Path,
    ) -> Result<Script, EngineError> {
        if !restart.is_file() {
            return Err(failed(
                self.rig,
                format!(
                    "the fill state {} is missing: the fill node is damaged or from another engine",
                    restart.display()
                ),
            ));
        }
        let mut s = Script::new(title);
        s.cmd("atom_style granular")
            .cmd("atom_modify map array")
            .cmd("newton off")
            .cmd("communicate single vel yes");
        s.cmd(format!("read_restart {}", restart.display()));
        s.neighbor(self.skin());
        let m = self.model();
        s.materials(&self.params, m.cohesion).pair_style(m);
        Ok(s)
    }

    pub(super) fn report(&self, phase: &'static str, simulated: f64, target: f64) {
        self.reported.set((phase, target));
        self.progress.report(Progress {
            simulated,
            target,
            phase,
        });
    }

    pub(super) fn run(
        &self,
        name: &str,
        script: &Script,
    ) -> Result<crate::run::RunLog, EngineError> {
        self.run_with(self.launcher, name, script)
    }

    /// Runs `script` with `launcher`, reporting its thermo rows as progress
    /// (LIGGGHTS's own simulated time, against the target of the last
    /// report) and adding its work to the run's stats.
    pub(super) fn run_with(
        &self,
        launcher: &Launcher,
        name: &str,
        script: &Script,
    ) -> Result<crate::run::RunLog, EngineError> {
        let watch = |t: &crate::run::Thermo| {
            let (phase, target) = self.reported.get();
            self.progress.report(Progress {
                simulated: t.simulated,
                target,
                phase,
            });
        };
        let log = launcher.run(self.rig, self.out_dir, name, script, &watch)?;
        let mut st = log.stats.clone();
        st.simulated_seconds = st.steps as f64 * self.dt;
        self.stats.borrow_mut().add(&st);
        Ok(log)
    }

    /// The work of every invocation so far.
    pub(super) fn take_stats(&self) -> SimStats {
        self.stats.take()
    }

    pub(super) fn details(&self, log: &crate::run::RunLog, clumps: usize) -> Value {
        let phases = phases_from_log(&log.log);
        let warnings: Vec<String> = phases
            .iter()
            .filter(|p| !p.settled && p.phase.contains("settle"))
            .map(|p| format!("phase `{}` did not settle by its maximum time", p.phase))
            .collect();
        json!({
            "dt": self.dt, "rayleigh_time": self.rayleigh, "dt_over_rayleigh": self.dt / self.rayleigh,
            "clump_length": self.clump_length, "clumps": clumps, "phases": phases,
            "warnings": warnings, "liggghts_wall_seconds": log.wall_seconds,
            "settings": self.settings.to_json(),
        })
    }
}

/// Deletes the clumps `ids` (by their atoms' ids): the scrape of the fills.
pub(super) fn delete_atoms(s: &mut Script, atom_ids: &[u64]) {
    if atom_ids.is_empty() {
        return;
    }
    // Several `group` commands of a few hundred ids keep the lines short.
    for chunk in atom_ids.chunks(200) {
        let list: Vec<String> = chunk.iter().map(u64::to_string).collect();
        s.cmd(format!("group scraped id {}", list.join(" ")));
    }
    s.cmd("delete_atoms group scraped");
    s.cmd("group scraped delete");
}

pub(super) fn write_meta(rig: &str, dir: &Path, meta: &Value) -> Result<(), EngineError> {
    let p = dir.join("fill.json");
    std::fs::write(&p, serde_json::to_vec_pretty(meta).expect("serialises")).map_err(io_err(&p))?;
    let _ = rig;
    Ok(())
}

pub(super) fn read_meta(rig: &str, dir: &Path) -> Result<Value, EngineError> {
    let p = dir.join("fill.json");
    let bytes = std::fs::read(&p).map_err(io_err(&p))?;
    serde_json::from_slice(&bytes).map_err(|e| failed(rig, format!("{}: {e}", p.display())))
}
