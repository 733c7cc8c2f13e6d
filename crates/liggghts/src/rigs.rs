//! The rigs as LIGGGHTS runs: each function writes the meshes and the input
//! script of the embedded rig's procedure (`demflow-rigs`), runs it, reads
//! the outputs and measures them with `demflow-measure`.
//!
//! Where LIGGGHTS cannot do literally what the embedded engine does, the
//! script does the nearest equivalent, noted at the spot:
//! - fallen clumps: the box floor lies where the embedded engine removes
//!   them (`kill_below`); atoms leaving a fixed boundary are deleted, and
//!   `fix multisphere` deletes their clump;
//! - scraping by deletion (fills): LIGGGHTS cannot select clumps by their
//!   centre of mass, so a fill runs in two invocations: settle and write a
//!   restart and a dump; the backend picks the clumps whose centre of mass
//!   lies above the rim from the dump, and the second invocation deletes
//!   their atoms by id (`delete_atoms group`) and settles;
//! - the bulk-density blade reaches to the top of the pour region instead of
//!   the heap top measured at run time (it only has to be taller).
//! - the double-cell and silo fills level the same way (two invocations);
//!   opening a gate is restarting without its mesh; the silo's mass record
//!   comes from a dump per sampling interval (see [`bins`]);
//! - the chute's walls reach below the shared silo fill's box: the run
//!   widens it with `change_box` after a `run 0`.

pub mod bins;
mod segment;

pub use bins::{chute_geometry, double_cell_meshes, silo_meshes};
pub use segment::run_segment;

use std::path::{Path, PathBuf};

use demflow_dem::{TriMesh, Vec3};
use demflow_engine_api::{
    EngineError, FillRequest, MaterialState, Progress, ProgressSink, SimOutput, SimRequest,
};
use demflow_measure::{
    Cylinder, HeapCentre, HeapConfig, Pedestal, ShearSample, ShearWindow, SlidingConfig,
    TiltSample, bulk_density, repose_angle, ring_area, sliding_onset, steady_stress,
    wall_friction_from_stresses,
};
use demflow_rigs::common::Scene;
use demflow_rigs::{Params, Settings};
use serde_json::{Value, json};

use crate::dump::{Dump, phases_from_log, read_table};
use crate::run::Launcher;
use crate::script::{ContactModel, PARTICLE_TYPE, Script, WALL_TYPE, num, prime_seed};
use demflow_engine_api::SimStats;

fn failed(rig: &str, message: impl Into<String>) -> EngineError {
    EngineError::Failed {
        rig: rig.into(),
        message: message.into(),
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> EngineError + '_ {
    move |source| EngineError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn dump_err(rig: &str) -> impl Fn(crate::dump::DumpError) -> EngineError + '_ {
    move |e| failed(rig, e.to_string())
}

/// What a rig run knows before it writes a script.
struct Ctx<'a> {
    rig: &'a str,
    settings: Settings,
    params: Params,
    state: MaterialState,
    seed: u64,
    launcher: &'a Launcher,
    out_dir: &'a Path,
    progress: &'a dyn ProgressSink,
    /// The campaign's clump as simulated (centre, radius).
    spheres: Vec<([f64; 3], f64)>,
    /// Timestep, clump length, largest radius, clump volume, Rayleigh time:
    /// computed by `demflow-rigs` exactly as for the embedded engine.
    dt: f64,
    clump_length: f64,
    r_max: f64,
    clump_volume: f64,
    rayleigh: f64,
    /// The work of every LIGGGHTS invocation so far.
    stats: std::cell::RefCell<SimStats>,
    /// The phase and target of the last [`Ctx::report`], for the progress
    /// read from the thermo output while LIGGGHTS runs.
    reported: std::cell::Cell<(&'static str, f64)>,
}

impl<'a> Ctx<'a> {
    #[allow(clippy::too_many_arguments)]
    fn new(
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

    fn model(&self) -> ContactModel {
        ContactModel {
            cohesion: self.state == MaterialState::Moist
                && (self.params.ed_a > 0.0 || self.params.ed_c > 0.0),
        }
    }

    fn s(&self, k: &str) -> f64 {
        self.settings.f64(k)
    }

    /// Writes `mesh` as `<name>.stl` in the run directory; returns the file name.
    fn stl(&self, name: &str, mesh: &TriMesh) -> Result<String, EngineError> {
        let file = format!("{name}.stl");
        demflow_dem::mesh::write_stl(&self.out_dir.join(&file), mesh, name)
            .map_err(|e| failed(self.rig, e.to_string()))?;
        Ok(file)
    }

    /// The neighbour skin of the embedded engine: half the largest radius.
    fn skin(&self) -> f64 {
        0.5 * self.r_max
    }

    /// Preamble, box, neighbours, materials, pair style and template of a fresh run.
    fn fresh(&self, title: &str, lo: [f64; 3], hi: [f64; 3]) -> Script {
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
    fn restarted(&self, title: &str, fill_dir: &Path) -> Result<Script, EngineError> {
        self.restarted_from(title, &fill_dir.join("fill.restart"))
    }

    fn restarted_from(&self, title: &str, restart: &Path) -> Result<Script, EngineError> {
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

    fn report(&self, phase: &'static str, simulated: f64, target: f64) {
        self.reported.set((phase, target));
        self.progress.report(Progress {
            simulated,
            target,
            phase,
        });
    }

    fn run(&self, name: &str, script: &Script) -> Result<crate::run::RunLog, EngineError> {
        self.run_with(self.launcher, name, script)
    }

    /// Runs `script` with `launcher`, reporting its thermo rows as progress
    /// (LIGGGHTS's own simulated time, against the target of the last
    /// report) and adding its work to the run's stats.
    fn run_with(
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
    fn take_stats(&self) -> SimStats {
        self.stats.take()
    }

    fn details(&self, log: &crate::run::RunLog, clumps: usize) -> Value {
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
fn delete_atoms(s: &mut Script, atom_ids: &[u64]) {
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

fn write_meta(rig: &str, dir: &Path, meta: &Value) -> Result<(), EngineError> {
    let p = dir.join("fill.json");
    std::fs::write(&p, serde_json::to_vec_pretty(meta).expect("serialises")).map_err(io_err(&p))?;
    let _ = rig;
    Ok(())
}

fn read_meta(rig: &str, dir: &Path) -> Result<Value, EngineError> {
    let p = dir.join("fill.json");
    let bytes = std::fs::read(&p).map_err(io_err(&p))?;
    serde_json::from_slice(&bytes).map_err(|e| failed(rig, format!("{}: {e}", p.display())))
}

/// Parameters a fill depends on (the embedded engine's rule).
fn fill_parameters(
    fixed: &std::collections::BTreeMap<String, f64>,
    state: MaterialState,
) -> Vec<String> {
    demflow_rigs::common::all_parameters(state)
        .into_iter()
        .filter(|p| !fixed.contains_key(p))
        .collect()
}

/// Computes a fill state (`pipe_fill`, `ring_fill`).
pub fn run_fill(
    launcher: &Launcher,
    request: &FillRequest,
    out_dir: &Path,
    progress: &dyn ProgressSink,
) -> Result<SimStats, EngineError> {
    let name = request.fill.name.as_str();
    let rig = match name {
        "pipe_fill" => "split_pipe",
        "ring_fill" => "wall_shear",
        "double_cell_fill" => "double_cell",
        "silo_fill" => "silo",
        other => {
            return Err(failed(
                other,
                "the liggghts engine computes the fills pipe_fill, ring_fill, double_cell_fill and silo_fill only",
            ));
        }
    };
    let settings = Settings::resolve(rig, &request.fill.settings)?;
    let fixed = settings.params("fill_params");
    let used = fill_parameters(&fixed, request.material_state);
    let params = Params::from_set(&request.params, &used, request.material_state)?.with(&fixed)?;
    let ctx = Ctx::new(
        name,
        settings,
        params,
        request.material_state,
        &request.particle,
        request.seed,
        launcher,
        out_dir,
        progress,
    )?;
    match name {
        "pipe_fill" => column_fill(&ctx, FillKind::Pipe),
        "double_cell_fill" => bins::double_cell_fill(&ctx),
        "silo_fill" => bins::silo_fill(&ctx),
        _ => column_fill(&ctx, FillKind::Ring),
    }?;
    Ok(ctx.take_stats())
}

/// Runs one rig.
pub fn run(
    launcher: &Launcher,
    request: &SimRequest,
    fill_dir: Option<&Path>,
    out_dir: &Path,
    progress: &dyn ProgressSink,
) -> Result<SimOutput, EngineError> {
    let rig = request.rig.as_str();
    let settings = Settings::resolve(rig, &request.settings)?;
    let used = demflow_engine_api::Engine::parameters_used(
        &demflow_rigs::EmbeddedEngine::new(),
        rig,
        request.material_state,
    );
    let params = Params::from_set(&request.params, &used, request.material_state)?;
    let ctx = Ctx::new(
        rig,
        settings,
        params,
        request.material_state,
        &request.particle,
        request.seed,
        launcher,
        out_dir,
        progress,
    )?;
    let need_fill = || {
        fill_dir.ok_or_else(|| {
            failed(
                rig,
                "this rig starts from a fill state (fill_for) but none was given",
            )
        })
    };
    let mut out = match rig {
        "inclined_plane" => inclined_plane(&ctx),
        "bulk_density" => bulk(&ctx),
        "split_pipe" => pipe(&ctx, need_fill()?, false),
        "full_pipe" => pipe(&ctx, need_fill()?, true),
        "wall_shear" => wall_shear(&ctx, need_fill()?),
        "double_cell" => bins::double_cell(&ctx, need_fill()?),
        "silo" => bins::silo(&ctx, need_fill()?, false),
        "chute" => bins::silo(&ctx, need_fill()?, true),
        other => Err(EngineError::UnknownRig {
            engine: "liggghts".into(),
            rig: other.into(),
            known: crate::SUPPORTED_RIGS.join(", "),
        }),
    }?;
    // A rig that ran on a modified copy of the context returned that
    // copy's work in its output; add this context's.
    out.stats.add(&ctx.take_stats());
    Ok(out)
}

// ---------------------------------------------------------------- inclined plane

fn inclined_plane(ctx: &Ctx) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let mut params = ctx.params;
    // B.6: the rig fixes the particle–wall rolling friction.
    params.mu_pw_r = ctx.s("mu_pw_r");
    let mut ctx = clone_ctx(ctx);
    ctx.params = params;
    if let Some((_, posed)) = laid_on_both_spheres(&ctx.spheres) {
        ctx.spheres = posed;
    }
    let (len, wid) = (
        ctx.s("plate_length_mm") * 1e-3,
        ctx.s("plate_width_mm") * 1e-3,
    );
    let plate = demflow_dem::mesh::rectangle(
        Vec3::new(-len / 2.0, -wid / 2.0, 0.0),
        Vec3::new(len, 0.0, 0.0),
        Vec3::new(0.0, wid, 0.0),
        2,
        1,
    );
    let plate_file = ctx.stl("plate", &plate)?;
    let l = ctx.clump_length;
    let max_tilt = ctx.s("max_tilt_deg");
    // The box holds the plate at any tilt up to max_tilt (and the drop).
    let half = 0.5 * len + 2.0 * l;
    let mut s = ctx.fresh(
        "inclined plane (B.6)",
        [-half, -0.5 * wid - 2.0 * l, -half],
        [half, 0.5 * wid + 2.0 * l, half.max(3.0 * l)],
    );
    s.mesh("cad_plate", &plate_file, WALL_TYPE, false)
        .walls(ctx.model(), &["cad_plate"]);
    match laid_on_both_spheres(&ctx.spheres) {
        // The embedded rig's pose: a two-sphere clump at rest on both
        // spheres, its axis along the slope (x), at the axis of rotation.
        // LIGGGHTS inserts a template in its own frame with `orientation
        // template`, so the template is written in that pose and its centre
        // of mass put in a small region just above the embedded height
        // (LIGGGHTS refuses smaller insertion regions: the clump drops at
        // most 0.1 mm and lands within 1 mm of the axis).
        Some((z, _)) => {
            s.cmd(format!(
                "region drop cylinder z 0 0 {} {} {} units box",
                num(1e-3),
                num(z),
                num(z + 1e-4)
            ));
            s.cmd(format!(
                "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. orientation template insert_every once overlapcheck yes all_in no particles_in_region 1 region drop ntry_mc 100000",
                prime_seed(ctx.seed, 7)
            ));
        }
        None => {
            s.cmd(format!(
                "region drop cylinder z 0 0 {} {} {} units box",
                num(0.6 * l),
                num(0.05 * l),
                num(1.4 * l)
            ));
            s.cmd(format!(
                "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. insert_every once overlapcheck yes all_in yes particles_in_region 1 region drop ntry_mc 100000",
                prime_seed(ctx.seed, 7)
            ));
        }
    }
    s.dynamics(ctx.dt, ctx.spheres.len());
    s.run_time(ctx.s("settle_time"), ctx.dt);
    // The single clump's atoms are ids 1..n in template order; its centre of
    // mass is their volume-weighted mean (checked against the dump below).
    let wsum: f64 = ctx.spheres.iter().map(|x| x.1.powi(3)).sum();
    let com = |axis: &str| {
        ctx.spheres
            .iter()
            .enumerate()
            .map(|(k, x)| format!("{}*{axis}[{}]", num(x.1.powi(3) / wsum), k + 1))
            .collect::<Vec<_>>()
            .join("+")
    };
    let period = ctx.s("period");
    let omega_deg = 360.0 / period;
    s.cmd("variable trot equal ${simtime}");
    s.cmd(format!("variable cx equal {}", com("x")));
    s.cmd(format!("variable cz equal {}", com("z")));
    s.cmd(format!(
        "variable tilt equal (step*dt-${{trot}})*{}",
        num(omega_deg)
    ));
    s.cmd("variable pos equal v_cx*cos(v_tilt*PI/180)-v_cz*sin(v_tilt*PI/180)");
    s.cmd("variable rest equal ${pos}");
    s.cmd("variable moved equal abs(v_pos-v_rest)");
    // The embedded rotation: +x half goes down (right-handed about +y).
    // A positive period turns +x down in LIGGGHTS too (checked: the clump
    // slides towards +x); B.6's `period -300` tilts the other way.
    s.cmd(format!(
        "fix rot all move/mesh mesh cad_plate rotate origin 0. 0. 0. axis 0. 1. 0. period {}",
        num(period)
    ));
    let every = ((ctx.s("sample_every_deg") / omega_deg / ctx.dt).round() as u64).max(1);
    s.cmd(format!("fix out all print {every} \"${{simtime}} ${{tilt}} ${{pos}} ${{ke}} ${{cz}}\" file tilt.txt screen no title \"# time_s tilt_deg position_m kinetic_energy_J z_m\""));
    let threshold = ctx.s("threshold_mm") * 1e-3;
    let stop_after = ctx.s("stop_after_mm") * 1e-3;
    // Check the stop every ~0.05° of tilt (the embedded run checks every sample).
    let chunk = every * 5;
    let n = ((max_tilt / omega_deg / ctx.dt).ceil() as u64).div_ceil(chunk);
    s.cmd(format!("variable k loop {n}"));
    s.cmd("label tilt");
    s.cmd(format!("run {chunk}"));
    s.cmd(format!(
        "if \"${{moved}} > {}\" then \"jump SELF slid\"",
        num(threshold + stop_after)
    ));
    s.cmd("next k");
    s.cmd("jump SELF tilt");
    s.cmd("label slid");
    s.write_dump("final.dump");
    ctx.report("tilt", 0.0, ctx.s("settle_time") + max_tilt / omega_deg);
    // One clump gains nothing from MPI, and under `mpirun -np 2` LIGGGHTS 3.8
    // loses it (an empty final dump, zero positions): always one process.
    let serial = Launcher {
        binary: ctx.launcher.binary.clone(),
        np: 1,
    };
    let log = ctx.run_with(&serial, "inclined_plane", &s)?;
    let dump = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;
    let mut ids: Vec<(u64, f64)> = dump.spheres.iter().map(|x| (x.id, x.radius)).collect();
    ids.sort_by_key(|x| x.0);
    let expected: Vec<(u64, f64)> = ctx
        .spheres
        .iter()
        .enumerate()
        .map(|(k, x)| (k as u64 + 1, x.1))
        .collect();
    let same = ids.len() == expected.len()
        && ids
            .iter()
            .zip(&expected)
            .all(|(a, b)| a.0 == b.0 && (a.1 - b.1).abs() <= 1e-9 * b.1);
    if !same {
        return Err(failed(
            rig,
            format!(
                "the clump's atoms are not ids 1..n in template order ({ids:?}, expected {expected:?}): the recorded position would be wrong"
            ),
        ));
    }
    let rows = read_table(&ctx.out_dir.join("tilt.txt")).map_err(dump_err(rig))?;
    let series: Vec<TiltSample> = rows
        .iter()
        .filter(|r| r.len() >= 4)
        .map(|r| TiltSample {
            tilt_deg: r[1],
            position: r[2],
            kinetic_energy: r[3],
        })
        .collect();
    let cfg = SlidingConfig {
        threshold,
        start_fraction: ctx.s("start_fraction"),
        ..SlidingConfig::default()
    };
    let onset = sliding_onset(&series, &cfg).map_err(|m| failed(rig, format!("sliding onset: {m}")))?.ok_or_else(|| {
        failed(rig, format!("the clump did not slide by the maximum tilt of {max_tilt}° (max_tilt_deg); raise it or check μ_pw,s and ED_a"))
    })?;
    // The same CSV as the embedded rig.
    let csv: Vec<Vec<f64>> = rows
        .iter()
        .filter(|r| r.len() >= 5)
        .map(|r| vec![r[0], r[1], r[2], r[3], r[4]])
        .collect();
    demflow_rigs::common::write_csv(
        &ctx.out_dir.join("tilt.csv"),
        &[
            "time_s",
            "tilt_deg",
            "position_m",
            "kinetic_energy_J",
            "z_m",
        ],
        &csv,
    )?;
    let mut details = ctx.details(&log, 1);
    details["sliding_onset"] = serde_json::to_value(&onset).expect("serialises");
    details["mu_pw_r_used"] = json!(params.mu_pw_r);
    details["samples"] = json!(series.len());
    Ok(SimOutput {
        stats: ctx.take_stats(),
        responses: [("sliding_angle".to_string(), onset.onset_tilt_deg)]
            .into_iter()
            .collect(),
        series: [("tilt".to_string(), "tilt.csv".to_string())]
            .into_iter()
            .collect(),
        files: vec![
            "inclined_plane.in".into(),
            "inclined_plane.log".into(),
            "final.dump".into(),
            plate_file,
        ],
        details,
    })
}

/// For a two-sphere clump: its spheres about the centre of mass, turned so
/// that the axis lies along +x and tilted about +y by asin((r₁ − r₂)/d) so
/// that both touch the plane below (the embedded `place_clump`), and the
/// height of the centre of mass above the plate (both bottoms at z = 0,
/// plus 0.1 µm). None for other particle models (they are dropped).
#[allow(clippy::type_complexity)]
fn laid_on_both_spheres(spheres: &[([f64; 3], f64)]) -> Option<(f64, Vec<([f64; 3], f64)>)> {
    let [(ca, ra), (cb, rb)] = spheres else {
        return None;
    };
    let (ca, cb) = (Vec3::from(*ca), Vec3::from(*cb));
    let d = (cb - ca).norm();
    if !(d > 0.0 && d >= (ra - rb).abs()) {
        return None;
    }
    let axis = (cb - ca) / d;
    // Rotation taking `axis` to +x (Rodrigues), then the tilt about +y.
    let rotate = |v: Vec3, k: Vec3, angle: f64| {
        v * angle.cos() + k.cross(&v) * angle.sin() + k * k.dot(&v) * (1.0 - angle.cos())
    };
    let c = axis.dot(&Vec3::x());
    let cross = axis.cross(&Vec3::x());
    let (k1, a1) = if cross.norm() < 1e-12 {
        (Vec3::z(), if c > 0.0 { 0.0 } else { std::f64::consts::PI })
    } else {
        (cross / cross.norm(), cross.norm().atan2(c))
    };
    let tilt = ((ra - rb) / d).asin();
    let (va, vb) = (ra.powi(3), rb.powi(3));
    let com = (ca * va + cb * vb) / (va + vb);
    let pose = |p: Vec3| rotate(rotate(p - com, k1, a1), Vec3::y(), tilt);
    let (wa, wb) = (pose(ca), pose(cb));
    let z = -(wa.z - ra).min(wb.z - rb) + 1e-7;
    Some((
        z,
        vec![([wa.x, wa.y, wa.z], *ra), ([wb.x, wb.y, wb.z], *rb)],
    ))
}

fn clone_ctx<'a>(c: &Ctx<'a>) -> Ctx<'a> {
    Ctx {
        rig: c.rig,
        settings: c.settings.clone(),
        params: c.params,
        state: c.state,
        seed: c.seed,
        launcher: c.launcher,
        out_dir: c.out_dir,
        progress: c.progress,
        spheres: c.spheres.clone(),
        dt: c.dt,
        clump_length: c.clump_length,
        r_max: c.r_max,
        clump_volume: c.clump_volume,
        rayleigh: c.rayleigh,
        // The clone's runs are its own; its rig returns them in its output.
        stats: Default::default(),
        reported: c.reported.clone(),
    }
}

// ---------------------------------------------------------------- bulk density

fn bulk(ctx: &Ctx) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let scale = ctx.s("scale");
    let container = ctx.settings.str("container").to_string();
    let (d, depth, overfill) = match container.as_str() {
        "large" => (
            ctx.s("large_diameter_mm"),
            ctx.s("large_depth_mm"),
            ctx.s("large_overfill"),
        ),
        _ => (
            ctx.s("small_diameter_mm"),
            ctx.s("small_depth_mm"),
            ctx.s("small_overfill"),
        ),
    };
    let (radius, depth) = (0.5 * d * 1e-3 * scale, depth * 1e-3 * scale);
    let segments = ctx.s("cup_segments") as usize;
    let cup = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, -depth),
        radius,
        depth,
        segments,
        1,
        true,
    );
    let cup_file = ctx.stl("cup", &cup)?;
    let l = ctx.clump_length;
    let volume = std::f64::consts::PI * radius * radius * depth;
    let count = (overfill * 0.6 * volume / ctx.clump_volume).ceil() as usize;
    let rate = demflow_rigs::bulk_density::pour_rate(&ctx.settings, ctx.clump_volume);
    let pour_time = count as f64 / rate;
    let pour_r = (ctx.s("pour_radius_mm") * 1e-3 * scale).max(1.2 * l);
    let zmin = ctx.s("pour_zmin_mm") * 1e-3 * scale;
    let zmax = (ctx.s("pour_zmax_mm") * 1e-3 * scale).max(zmin + 3.0 * l);
    let margin = 2.0 * l;
    let sweep = 2.0 * (radius + margin);
    let speed = ctx.s("blade_speed");
    let blade_top = zmax + l;
    let blade = demflow_dem::mesh::rectangle(
        Vec3::new(-radius - margin, -radius - margin, 0.0),
        Vec3::new(0.0, 2.0 * (radius + margin), 0.0),
        Vec3::new(0.0, 0.0, blade_top),
        8,
        2,
    );
    let blade_file = ctx.stl("blade", &blade)?;
    let kill = -depth - 2.0 * l;
    let half = radius + 3.0 * margin;
    let mut s = ctx.fresh(
        "bulk density cup (B.1)",
        [-half, -half, kill],
        [half, half, blade_top + 2.0 * l],
    );
    let m = ctx.model();
    s.mesh("cad_cup", &cup_file, WALL_TYPE, false)
        .walls(m, &["cad_cup"]);
    s.dynamics(ctx.dt, ctx.spheres.len());
    let insert_every = ((0.01 / ctx.dt).round() as u64).max(1);
    s.cmd(format!(
        "region pour cylinder z 0 0 {} {} {} units box",
        num(pour_r),
        num(zmin),
        num(zmax)
    ));
    s.cmd(format!(
        "fix ins all insert/rate/region seed {} distributiontemplate pdd nparticles {count} particlerate {} insert_every {insert_every} overlapcheck yes vel constant 0. 0. {} region pour ntry_mc 10000",
        prime_seed(ctx.seed, 1),
        num(rate),
        num(-ctx.s("pour_velocity"))
    ));
    s.run_time(pour_time + 0.02, ctx.dt);
    let ke = ctx.s("settle_ke_per_clump");
    s.settle("settle", ctx.s("settle_time"), 0.02, ke, ctx.dt);
    s.mesh("cad_blade", &blade_file, WALL_TYPE, false)
        .unwalls()
        .walls(m, &["cad_cup", "cad_blade"]);
    s.cmd(format!(
        "fix mvblade all move/mesh mesh cad_blade linear {} 0. 0.",
        num(speed)
    ));
    s.run_time(sweep / speed, ctx.dt);
    s.cmd("unfix mvblade")
        .unwalls()
        .cmd("unfix cad_blade")
        .walls(m, &["cad_cup"]);
    s.settle("final_settle", ctx.s("final_settle_time"), 0.02, ke, ctx.dt);
    s.write_dump("final.dump");
    ctx.report(
        "pour",
        0.0,
        pour_time + ctx.s("settle_time") + sweep / speed + ctx.s("final_settle_time"),
    );
    let log = ctx.run("bulk_density", &s)?;
    let dump = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;
    let (coms, masses) = dump.body_arrays();
    let cyl = Cylinder {
        centre: [0.0, 0.0],
        radius,
        z_min: -depth,
        z_max: 0.0,
    };
    let bd = bulk_density(&coms, &masses, &cyl)
        .map_err(|m| failed(rig, format!("bulk density: {m}")))?;
    let mut details = ctx.details(&log, coms.len());
    details["bulk_density"] = serde_json::to_value(&bd).expect("serialises");
    details["container"] =
        json!({"name": container, "radius": radius, "depth": depth, "volume": volume});
    details["poured"] = json!({"count": count, "rate": rate, "pour_time": pour_time});
    Ok(SimOutput {
        stats: SimStats::default(),
        responses: [("bulk_density".to_string(), bd.value)]
            .into_iter()
            .collect(),
        series: Default::default(),
        files: vec![
            "bulk_density.in".into(),
            "bulk_density.log".into(),
            "final.dump".into(),
            cup_file,
            blade_file,
        ],
        details,
    })
}

// ---------------------------------------------------------------- fills

#[derive(Clone, Copy, PartialEq, Eq)]
enum FillKind {
    /// Pipe on a pedestal (rigs 3–5).
    Pipe,
    /// Shear ring on the liner (rig 2).
    Ring,
}

/// The pipe or ring fill's script up to its first run: box, meshes, walls,
/// dynamics and the insertion of the loose column (the embedded
/// `pipe::fill_start`), with what the rest of the fill needs to know.
struct ColumnStart {
    script: Script,
    /// Rim height.
    height: f64,
    radius: f64,
    floor_half: f64,
    kill: f64,
    count: usize,
    floor_file: String,
    wall_file: String,
    /// Mesh ids of the floor and the container wall.
    cf: String,
    cw: String,
}

fn column_fill_start(ctx: &Ctx, kind: FillKind) -> Result<ColumnStart, EngineError> {
    let rig = ctx.rig;
    let scale = ctx.s("scale");
    let l = ctx.clump_length;
    let (radius, height, segments, floor, floor_half, z0, kill, salt) = match kind {
        FillKind::Pipe => {
            let r = 0.5 * ctx.s("pipe_diameter_mm") * 1e-3 * scale;
            let pr = 0.5 * ctx.s("pedestal_diameter_mm") * 1e-3 * scale;
            if pr <= r {
                return Err(EngineError::InvalidSetting {
                    rig: "split_pipe".into(),
                    field: "pedestal_diameter_mm".into(),
                    message: "the pedestal must be wider than the pipe".into(),
                });
            }
            let segs = ctx.s("pipe_segments") as usize;
            (
                r,
                ctx.s("pipe_height_mm") * 1e-3 * scale,
                segs,
                demflow_dem::mesh::disc(Vec3::zeros(), pr, 2 * segs),
                pr,
                (5e-3 * scale).max(0.1 * l),
                -2.0 * l,
                3,
            )
        }
        FillKind::Ring => {
            let r = 0.5 * ctx.s("ring_diameter_mm") * 1e-3 * scale;
            let half = r + ctx.s("liner_margin_mm") * 1e-3 * scale;
            let liner = demflow_dem::mesh::rectangle(
                Vec3::new(-half, -half, 0.0),
                Vec3::new(2.0 * half, 0.0, 0.0),
                Vec3::new(0.0, 2.0 * half, 0.0),
                4,
                4,
            );
            // The embedded ring fill removes nothing that falls: the liner is
            // wider than the ring, so a floor a little below it is the same.
            (
                r,
                ctx.s("ring_depth_mm") * 1e-3 * scale,
                ctx.s("ring_segments") as usize,
                liner,
                half,
                0.1 * l,
                -2.0 * l,
                2,
            )
        }
    };
    let (floor_name, wall_name) = match kind {
        FillKind::Pipe => ("pedestal", "pipe"),
        FillKind::Ring => ("liner", "ring"),
    };
    let floor_file = ctx.stl(floor_name, &floor)?;
    let wall = demflow_dem::mesh::cylinder(Vec3::zeros(), radius, height, segments, 1, false);
    let wall_file = ctx.stl(wall_name, &wall)?;
    let volume = std::f64::consts::PI * radius * radius * height;
    let count = (ctx.s("fill_overfill") * 0.6 * volume / ctx.clump_volume).ceil() as usize;
    // The loose column of the embedded `insert_column`: a fifth of its volume.
    let r_col = radius - 0.3 * l;
    let area = std::f64::consts::PI * r_col * r_col;
    if r_col.is_nan() || r_col <= 0.0 {
        return Err(failed(rig, "the fill column is narrower than a clump"));
    }
    let top = z0 + count as f64 * ctx.clump_volume / (0.2 * area) + l;
    let sleeve = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, height),
        radius,
        top + l - height,
        segments,
        1,
        false,
    );
    let sleeve_file = ctx.stl("sleeve", &sleeve)?;
    // Room for the liner's shear travel (a few mm) beyond the floor mesh.
    let half = floor_half + 2.0 * l + 0.01;
    let mut s = ctx.fresh(
        &format!("{rig} (fill)"),
        [-half, -half, kill],
        [half, half, top + 3.0 * l],
    );
    let m = ctx.model();
    let (cf, cw) = (format!("cad_{floor_name}"), format!("cad_{wall_name}"));
    s.mesh(&cf, &floor_file, WALL_TYPE, kind == FillKind::Ring)
        .mesh(&cw, &wall_file, WALL_TYPE, false)
        .mesh("cad_sleeve", &sleeve_file, WALL_TYPE, false);
    s.walls(m, &[&cf, &cw, "cad_sleeve"]);
    s.dynamics(ctx.dt, ctx.spheres.len());
    s.cmd(format!(
        "region column cylinder z 0 0 {} {} {} units box",
        num(r_col),
        num(z0),
        num(top)
    ));
    s.cmd(format!(
        "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. insert_every once overlapcheck yes all_in yes particles_in_region {count} region column ntry_mc 100000",
        prime_seed(ctx.seed, salt)
    ));
    Ok(ColumnStart {
        script: s,
        height,
        radius,
        floor_half,
        kill,
        count,
        floor_file,
        wall_file,
        cf,
        cw,
    })
}

/// The pipe or ring fill: a loose column inside the container and a sleeve
/// above it settles in, the sleeve goes, the fill is scraped level with the
/// rim and settles again (the embedded `pipe::fill` / `wall_shear::fill`).
fn column_fill(ctx: &Ctx, kind: FillKind) -> Result<(), EngineError> {
    let rig = ctx.rig;
    let l = ctx.clump_length;
    let ColumnStart {
        script: mut s,
        height,
        radius,
        floor_half,
        kill,
        count,
        floor_file,
        wall_file,
        cf,
        cw,
    } = column_fill_start(ctx, kind)?;
    let m = ctx.model();
    let max_time = ctx.s("fill_max_time");
    let ke = ctx.s("fill_settle_ke_per_clump");
    s.settle("fill", max_time, 0.05, ke, ctx.dt);
    s.write_dump("settled.dump");
    s.cmd("write_restart settled.restart");
    ctx.report("fill", 0.0, 1.2 * max_time);
    let log1 = ctx.run("fill", &s)?;
    // The scrape, exactly as the embedded fill does it: every clump whose
    // centre of mass lies above the rim goes. LIGGGHTS cannot select clumps
    // by their centre of mass, so this run's ids come from the dump.
    let settled = Dump::read(&ctx.out_dir.join("settled.dump")).map_err(dump_err(rig))?;
    let (ids, scraped) = above_rim(&settled, height);
    let mut s = ctx.restarted_from(
        &format!("{rig} (scrape)"),
        &ctx.out_dir.join("settled.restart"),
    )?;
    s.mesh(&cf, &floor_file, WALL_TYPE, kind == FillKind::Ring)
        .mesh(&cw, &wall_file, WALL_TYPE, false);
    s.walls(m, &[&cf, &cw]);
    s.dynamics(ctx.dt, ctx.spheres.len());
    // LIGGGHTS 3.8 refuses delete_atoms after read_restart before a run.
    s.cmd("run 1");
    delete_atoms(&mut s, &ids);
    s.settle("settle_after_scrape", 0.2 * max_time, 0.05, ke, ctx.dt);
    s.write_dump("fill.dump");
    s.cmd("write_restart fill.restart");
    let mut log = ctx.run("scrape", &s)?;
    log.log = format!("{}{}", log1.log, log.log);
    log.wall_seconds += log1.wall_seconds;
    let dump = Dump::read(&ctx.out_dir.join("fill.dump")).map_err(dump_err(rig))?;
    let clumps = dump.bodies().len();
    let top_sphere = dump
        .spheres
        .iter()
        .map(|x| x.position[2] + x.radius)
        .fold(0.0, f64::max);
    let meta = json!({
        "fill": rig, "engine": "liggghts", "inserted": count, "scraped": scraped, "clumps": clumps, "top": top_sphere,
        "meshes": {"floor": floor_file, "wall": wall_file, "floor_mesh": cf, "wall_mesh": cw},
        "geometry": {"radius": radius, "height": height, "floor_half": floor_half, "kill": kill},
        "phases": phases_from_log(&log.log), "liggghts_wall_seconds": log.wall_seconds,
        "scene": {"dt": ctx.dt, "clump_length": l, "r_max": ctx.r_max},
        "settings": ctx.settings.to_json(),
    });
    write_meta(rig, ctx.out_dir, &meta)
}

/// The atom ids of the clumps whose centre of mass lies above `height`
/// (sorted), and how many clumps that is: the scrape of the fills.
fn above_rim(dump: &Dump, height: f64) -> (Vec<u64>, usize) {
    let above: std::collections::BTreeSet<i64> = dump
        .bodies()
        .into_iter()
        .filter(|b| b.com[2] > height)
        .map(|b| b.id)
        .collect();
    let mut ids: Vec<u64> = dump
        .spheres
        .iter()
        .filter(|x| above.contains(&x.body))
        .map(|x| x.id)
        .collect();
    ids.sort_unstable();
    (ids, above.len())
}

/// The fill's meshes, box and timestep, for a run that restarts from it.
struct FillInfo {
    meta: Value,
    floor_file: PathBuf,
    wall_file: PathBuf,
    floor_mesh: String,
    wall_mesh: String,
    dt: f64,
}

fn fill_info(ctx: &Ctx, fill_dir: &Path) -> Result<FillInfo, EngineError> {
    let meta = read_meta(ctx.rig, fill_dir)?;
    let str_of = |k: &str| {
        meta["meshes"][k]
            .as_str()
            .map(str::to_string)
            .ok_or_else(|| failed(ctx.rig, format!("fill.json lacks meshes.{k}")))
    };
    let dt = meta["scene"]["dt"]
        .as_f64()
        .ok_or_else(|| failed(ctx.rig, "fill.json lacks scene.dt"))?;
    Ok(FillInfo {
        floor_file: fill_dir.join(str_of("floor")?),
        wall_file: fill_dir.join(str_of("wall")?),
        floor_mesh: str_of("floor_mesh")?,
        wall_mesh: str_of("wall_mesh")?,
        dt,
        meta,
    })
}

// ---------------------------------------------------------------- pipes

fn pipe(ctx: &Ctx, fill_dir: &Path, lift: bool) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let f = fill_info(ctx, fill_dir)?;
    let dt = f.dt;
    let pedestal_radius = 0.5 * ctx.s("pedestal_diameter_mm") * 1e-3 * ctx.s("scale");
    let height = ctx.s("pipe_height_mm") * 1e-3 * ctx.s("scale");
    let mut s = ctx.restarted(
        if lift {
            "full pipe (B.4)"
        } else {
            "split pipe (B.5)"
        },
        fill_dir,
    )?;
    let m = ctx.model();
    let (cf, cw) = (f.floor_mesh.as_str(), f.wall_mesh.as_str());
    s.mesh(cf, &f.floor_file.display().to_string(), WALL_TYPE, false)
        .mesh(cw, &f.wall_file.display().to_string(), WALL_TYPE, false);
    s.walls(m, &[cf, cw]);
    s.dynamics(dt, ctx.spheres.len());
    let settle_time = ctx.s("settle_time");
    let target;
    if lift {
        let v = ctx.s("lift_speed");
        let max = ctx.s("lift_max_time");
        target = (height / v).min(max) + settle_time;
        s.cmd("variable tlift equal ${simtime}");
        s.cmd(format!(
            "fix mvpipe all move/mesh mesh {cw} linear 0. 0. {}",
            num(v)
        ));
        s.cmd(format!(
            "variable bottom equal (step*dt-${{tlift}})*{}",
            num(v)
        ));
        s.cmd(format!(
            "variable top equal bound(all,zmax)+{}",
            num(ctx.r_max)
        ));
        let chunk = ((0.01 / dt).round() as u64).max(1);
        let n = ((max / dt).ceil() as u64).div_ceil(chunk);
        s.cmd(format!("variable k loop {n}"));
        s.cmd("label lift");
        s.cmd(format!("run {chunk}"));
        s.cmd("if \"${bottom} > ${top}\" then \"jump SELF clear\"");
        s.cmd("next k");
        s.cmd("jump SELF lift");
        s.cmd("print \"demflow-phase lift 0 ${simtime}\"");
        s.cmd("jump SELF lifted");
        s.cmd("label clear");
        s.cmd("print \"demflow-phase lift 1 ${simtime}\"");
        s.cmd("label lifted");
        s.cmd("unfix mvpipe");
    } else {
        target = ctx.s("split_delay") + settle_time;
        s.run_time(ctx.s("split_delay"), dt);
    }
    s.unwalls().cmd(format!("unfix {cw}")).walls(m, &[cf]);
    s.settle("settle", settle_time, 0.1, ctx.s("settle_ke_per_clump"), dt);
    s.write_dump("final.dump");
    ctx.report("settle", 0.0, target);
    let log = ctx.run(rig, &s)?;
    let dump = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;
    // The embedded run removes what fell below the pedestal (−10 mm).
    let kept: Vec<&crate::dump::DumpSphere> = {
        let low: std::collections::BTreeSet<i64> = dump
            .bodies()
            .into_iter()
            .filter(|b| b.com[2] < -0.01)
            .map(|b| b.id)
            .collect();
        dump.spheres
            .iter()
            .filter(|x| !low.contains(&x.body))
            .collect()
    };
    let pos: Vec<[f64; 3]> = kept.iter().map(|x| x.position).collect();
    let radii: Vec<f64> = kept.iter().map(|x| x.radius).collect();
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.0, 0.0]),
        base_z: Some(0.0),
        pedestal: Some(Pedestal {
            centre: [0.0, 0.0],
            radius: pedestal_radius,
        }),
        sectors: ctx.s("sectors") as usize,
        particle_size: Some(ctx.clump_length),
        ..HeapConfig::default()
    };
    let heap = repose_angle(&pos, &radii, &cfg)
        .map_err(|m| failed(rig, format!("angle of repose: {m}")))?;
    let mut details = ctx.details(&log, dump.bodies().len());
    if lift
        && phases_from_log(&log.log)
            .iter()
            .any(|p| p.phase == "lift" && !p.settled)
    {
        details["warnings"]
            .as_array_mut()
            .expect("array")
            .push(json!(format!(
                "the pipe was not clear of the material after lift_max_time = {} s",
                ctx.s("lift_max_time")
            )));
    }
    details["heap"] = serde_json::to_value(&heap).expect("serialises");
    details["heap_warnings"] = json!(
        heap.warnings
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
    );
    details["fill"] = json!({"clumps": f.meta["clumps"], "phases": f.meta["phases"]});
    Ok(SimOutput {
        stats: SimStats::default(),
        responses: [("repose_angle".to_string(), heap.mean_deg)]
            .into_iter()
            .collect(),
        series: Default::default(),
        files: vec![
            format!("{rig}.in"),
            format!("{rig}.log"),
            "final.dump".into(),
        ],
        details,
    })
}

// ---------------------------------------------------------------- wall shear

fn wall_shear(ctx: &Ctx, fill_dir: &Path) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    // A lid of a third material would need a third atom type (every
    // property matrix 3×3); the B.2 lid is particle material.
    if ctx
        .settings
        .values
        .get("lid_friction")
        .and_then(Value::as_f64)
        .is_some_and(|m| m >= 0.0)
    {
        return Err(EngineError::InvalidSetting {
            rig: rig.into(),
            field: "lid_friction".into(),
            message: "the liggghts engine runs the lid as particle material only (B.2); use lid_friction: -1".into(),
        });
    }
    let f = fill_info(ctx, fill_dir)?;
    let dt = f.dt;
    let scale = ctx.s("scale");
    let radius = 0.5 * ctx.s("ring_diameter_mm") * 1e-3 * scale;
    let area = ring_area(2.0 * radius);
    let window = ShearWindow {
        from: ctx.s("window_from_mm") * 1e-3,
        to: ctx.s("window_to_mm") * 1e-3,
    };
    let shear_to = window.to + ctx.s("shear_extra_mm") * 1e-3;
    let speed = ctx.s("shear_speed");
    let compress = ctx.s("compress_time");
    let picks: &[usize] = match ctx.s("load_count") as usize {
        2 => &[1, 4],
        3 => &[1, 2, 3],
        _ => &[1, 2, 3, 4],
    };
    let loads: Vec<f64> = picks
        .iter()
        .map(|k| ctx.s(&format!("load_{k}_N")) * scale * scale)
        .collect();
    // The lid: a disc of particle material just above the fill's highest sphere.
    let fill_top = f.meta["top"]
        .as_f64()
        .ok_or_else(|| failed(rig, "fill.json lacks top"))?;
    let r_min = ctx
        .spheres
        .iter()
        .map(|x| x.1)
        .fold(f64::INFINITY, f64::min);
    let z_lid = fill_top + ctx.s("lid_gap_mm") * 1e-3 * scale;
    let lid = demflow_dem::mesh::disc(Vec3::new(0.0, 0.0, z_lid), radius - 0.5 * r_min, 48);
    let lid_file = ctx.stl("lid", &lid)?;
    let v_max = ctx.s("servo_v_max").min(0.9 * ctx.skin() / (2.0 * dt));
    let every = ((ctx.s("sample_every_mm") * 1e-3 / speed / dt).round() as u64).max(1);
    let m = ctx.model();
    let (cf, cw) = (f.floor_mesh.as_str(), f.wall_mesh.as_str());
    let mut per_load = Vec::new();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut files = vec![lid_file.clone()];
    let mut logs = Vec::new();
    for (k, &load) in loads.iter().enumerate() {
        let mut s = ctx.restarted(&format!("wall shear (B.2), load {load} N"), fill_dir)?;
        s.mesh(cf, &f.floor_file.display().to_string(), WALL_TYPE, true)
            .mesh(cw, &f.wall_file.display().to_string(), WALL_TYPE, false);
        s.cmd(format!(
            "fix cad_lid all mesh/surface/stress/servo file {lid_file} type {PARTICLE_TYPE} com 0. 0. {} ctrlPV force axis 0. 0. 1. target_val {} vel_max {}",
            num(z_lid),
            num(-load),
            num(v_max)
        ));
        s.walls(m, &[cf, cw, "cad_lid"]);
        s.dynamics(dt, ctx.spheres.len());
        s.run_time(compress, dt);
        s.cmd("variable tshear equal ${simtime}");
        s.cmd(format!(
            "variable d equal (step*dt-${{tshear}})*{}",
            num(speed)
        ));
        s.cmd(format!("variable fx equal f_{cf}[1]"));
        s.cmd(format!("variable fz equal f_{cf}[3]"));
        s.cmd("variable flid equal f_cad_lid[3]");
        s.cmd(format!(
            "fix mvliner all move/mesh mesh {cf} linear {} 0. 0.",
            num(speed)
        ));
        let table = format!("shear_{}.txt", k + 1);
        s.cmd(format!("fix out all print {every} \"${{simtime}} ${{d}} ${{fz}} ${{fx}} ${{flid}}\" file {table} screen no title \"# time_s displacement_m fz_N fx_N lid_fz_N\""));
        s.run_time(shear_to / speed, dt);
        ctx.report("shear", k as f64, loads.len() as f64);
        let name = format!("wall_shear_{}", k + 1);
        let log = ctx.run(&name, &s)?;
        logs.push(log.wall_seconds);
        files.extend([format!("{name}.in"), format!("{name}.log"), table.clone()]);
        let t = read_table(&ctx.out_dir.join(&table)).map_err(dump_err(rig))?;
        let series: Vec<ShearSample> = t
            .iter()
            .filter(|r| r.len() >= 5)
            .map(|r| ShearSample {
                displacement: r[1],
                normal_force: r[2],
                shear_force: r[3],
            })
            .collect();
        for r in t.iter().filter(|r| r.len() >= 5) {
            rows.push(vec![(k + 1) as f64, load, r[0], r[1], -r[2], -r[3], r[4]]);
        }
        per_load.push(
            steady_stress(&series, area, window)
                .map_err(|m| failed(rig, format!("load {load} N: {m}")))?,
        );
    }
    demflow_rigs::common::write_csv(
        &ctx.out_dir.join("shear.csv"),
        &[
            "load_index",
            "load_N",
            "time_s",
            "displacement_m",
            "normal_force_N",
            "shear_force_N",
            "lid_force_N",
        ],
        &rows,
    )?;
    let wf = wall_friction_from_stresses(per_load)
        .map_err(|m| failed(rig, format!("wall friction: {m}")))?;
    let mut details = json!({
        "dt": dt, "clump_length": ctx.clump_length, "settings": ctx.settings.to_json(),
        "liggghts_wall_seconds": logs, "warnings": [],
    });
    details["wall_friction"] = serde_json::to_value(&wf).expect("serialises");
    details["loads_N"] = json!(loads);
    details["ring_area"] = json!(area);
    details["fill"] = json!({"clumps": f.meta["clumps"], "phases": f.meta["phases"]});
    Ok(SimOutput {
        stats: SimStats::default(),
        responses: [("wall_friction_angle".to_string(), wf.angle_deg)]
            .into_iter()
            .collect(),
        series: [("shear".to_string(), "shear.csv".to_string())]
            .into_iter()
            .collect(),
        files,
        details,
    })
}
