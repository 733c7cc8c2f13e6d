//! The pour benchmark (issue 3's reference case), in the embedded engine and
//! in LIGGGHTS, with the same bed-height and packing-fraction definitions.
//!
//! Reference case: 5 000 two-sphere clumps (radii 1.5 mm and 0.5 mm, centres
//! 2 mm apart, ρ = 3609 kg/m³) inserted at random, non-overlapping, in
//! x, y ∈ [−45, 45] mm, z ∈ [100, 290] mm with velocity (0, 0, −0.5) m/s,
//! falling under gravity into a box with walls at x, y = ±50 mm and a floor at
//! z = 0; E = 1e7 Pa, ν = 0.24, e = 0.61, μ = 0.73, μ_r = 0.28 for
//! particle–particle and particle–wall; Δt = 1e-5 s; 50 000 steps.
//!
//! Bed height: the box's central 80 × 80 mm is divided into 8 × 8 columns of
//! 10 mm; in each column the highest sphere top (z + r) of the spheres whose
//! centre lies in it is taken, and the bed height is the mean over the
//! columns (columns are 2.5 clump lengths wide, so every column holds many
//! spheres; the 10 mm margin keeps wall effects out). Packing fraction: total
//! sphere volume / (box floor area × bed height).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use serde::Serialize;

use crate::clump::ClumpTemplate;
use crate::error::DemError;
use crate::insert::{InsertionSpec, Region};
use crate::material::{Interaction, Material};
use crate::math::Vec3;
use crate::wall::Wall;
use crate::world::{SimConfig, StepCounters, World};

/// Options of the pour benchmark.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PourBenchOptions {
    /// Worker threads (LIGGGHTS: MPI processes; 1 runs it without mpirun).
    pub threads: usize,
    /// Steps to run (reference: 50 000).
    pub steps: u64,
    /// Clumps to insert (reference: 5 000).
    pub clumps: usize,
    /// Neighbour skin (m), the same in both engines.
    pub skin: f64,
    /// Insertion seed (the embedded engine's; LIGGGHTS uses its own prime seeds).
    pub seed: u64,
    /// MPI processes for the LIGGGHTS run; `None` uses `threads` (like for
    /// like). `fix multisphere` barely scales, and on a loaded machine MPI's
    /// busy-waiting makes 2 processes slower than 1, so also compare with 1.
    pub liggghts_processes: Option<usize>,
}

impl Default for PourBenchOptions {
    fn default() -> Self {
        PourBenchOptions {
            threads: 2,
            steps: 50_000,
            clumps: 5_000,
            skin: 5e-4,
            seed: 1,
            liggghts_processes: None,
        }
    }
}

/// Result of one pour benchmark run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PourBenchResult {
    /// Which engine produced it ("demflow-dem" or "liggghts").
    pub engine: String,
    /// spheres × steps / wall seconds of the stepping loop.
    pub sphere_steps_per_second: f64,
    /// Wall time of the stepping loop (s).
    pub wall_seconds: f64,
    /// Settled bed height (m), see the module docs.
    pub bed_height: f64,
    /// Packing fraction of the bed, see the module docs.
    pub packing_fraction: f64,
    /// Number of spheres.
    pub spheres: usize,
    /// Steps run.
    pub steps: u64,
    /// Threads (or MPI processes) used.
    pub threads: usize,
    /// Per-stage counters (embedded engine only).
    pub counters: Option<StepCounters>,
}

const HALF_BOX: f64 = 0.05;

/// Bed height and packing fraction of spheres (centre, radius) in the box.
pub fn bed_metrics(spheres: &[(Vec3, f64)]) -> (f64, f64) {
    let n = 8usize;
    let lo = -0.04;
    let w = 0.01;
    let mut top = vec![f64::NEG_INFINITY; n * n];
    for (x, r) in spheres {
        let ix = ((x.x - lo) / w).floor();
        let iy = ((x.y - lo) / w).floor();
        if ix >= 0.0 && iy >= 0.0 && (ix as usize) < n && (iy as usize) < n {
            let k = iy as usize * n + ix as usize;
            top[k] = top[k].max(x.z + r);
        }
    }
    let filled: Vec<f64> = top.into_iter().filter(|t| t.is_finite()).collect();
    let h = if filled.is_empty() {
        0.0
    } else {
        filled.iter().sum::<f64>() / filled.len() as f64
    };
    let vol: f64 = spheres
        .iter()
        .filter(|(x, _)| x.x.abs() <= HALF_BOX && x.y.abs() <= HALF_BOX)
        .map(|(_, r)| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        .sum();
    let phi = if h > 0.0 {
        vol / (4.0 * HALF_BOX * HALF_BOX * h)
    } else {
        0.0
    };
    (h, phi)
}

/// Builds the reference pour world (without stepping it).
pub fn pour_world(opts: &PourBenchOptions) -> Result<World, DemError> {
    let mut w = World::new(SimConfig {
        dt: 1e-5,
        gravity: Vec3::new(0.0, 0.0, -9.81),
        skin: opts.skin,
        threads: opts.threads,
        check_timestep: true,
    })?;
    let m = w.add_material(Material {
        name: "particle".into(),
        young: 1e7,
        poisson: 0.24,
    })?;
    w.set_interaction(
        m,
        m,
        Interaction {
            restitution: 0.61,
            friction: 0.73,
            rolling_friction: 0.28,
            cohesion_energy_density: 0.0,
        },
    )?;
    let t = w.add_template(ClumpTemplate::iron_ore(), 3609.0, m)?;
    for (name, p, n) in [
        ("x-", Vec3::new(-HALF_BOX, 0.0, 0.0), Vec3::x()),
        ("x+", Vec3::new(HALF_BOX, 0.0, 0.0), -Vec3::x()),
        ("y-", Vec3::new(0.0, -HALF_BOX, 0.0), Vec3::y()),
        ("y+", Vec3::new(0.0, HALF_BOX, 0.0), -Vec3::y()),
        ("floor", Vec3::zeros(), Vec3::z()),
    ] {
        w.add_wall(Wall::plane(name, p, n, m))?;
    }
    let mut spec = InsertionSpec::all_at_once(
        t,
        Region::Box {
            min: Vec3::new(-0.045, -0.045, 0.100),
            max: Vec3::new(0.045, 0.045, 0.290),
        },
        opts.clumps,
        opts.seed,
    );
    spec.velocity = Vec3::new(0.0, 0.0, -0.5);
    w.insert_now(spec)?;
    Ok(w)
}

/// Runs the reference case in the embedded engine.
pub fn run_pour(opts: &PourBenchOptions) -> Result<PourBenchResult, DemError> {
    let mut w = pour_world(opts)?;
    w.check_timestep()?;
    let start = Instant::now();
    w.run(&[crate::StopCondition::Steps(opts.steps)], 0, |_| {
        std::ops::ControlFlow::Continue(())
    })?;
    let wall_seconds = start.elapsed().as_secs_f64();
    let spheres: Vec<(Vec3, f64)> = w.spheres().map(|s| (s.position, s.radius)).collect();
    let (bed_height, packing_fraction) = bed_metrics(&spheres);
    Ok(PourBenchResult {
        engine: "demflow-dem".into(),
        sphere_steps_per_second: spheres.len() as f64 * opts.steps as f64 / wall_seconds,
        wall_seconds,
        bed_height,
        packing_fraction,
        spheres: spheres.len(),
        steps: opts.steps,
        threads: opts.threads,
        counters: Some(*w.counters()),
    })
}

/// The LIGGGHTS input of the same case (seeds are primes above 10 000, as
/// LIGGGHTS 3.8 requires; one command per line).
pub fn liggghts_input(opts: &PourBenchOptions) -> String {
    let wall = |name: &str, kind: &str, pos: f64| {
        format!(
            "fix {name} all wall/gran model hertz tangential history rolling_friction cdt primitive type 2 {kind} {pos}\n"
        )
    };
    let mut s = String::new();
    s += "# demflow pour benchmark (crates/dem/src/bench.rs)\n";
    s += "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\ncommunicate single vel yes\nunits si\n";
    s +=
        "region domain block -0.051 0.051 -0.051 0.051 -0.001 0.3 units box\ncreate_box 2 domain\n";
    s += &format!("neighbor {} bin\nneigh_modify delay 0\n", opts.skin);
    s += "fix m1 all property/global youngsModulus peratomtype 1.e7 1.e7\n";
    s += "fix m2 all property/global poissonsRatio peratomtype 0.24 0.24\n";
    s +=
        "fix m3 all property/global coefficientRestitution peratomtypepair 2 0.61 0.61 0.61 0.61\n";
    s += "fix m4 all property/global coefficientFriction peratomtypepair 2 0.73 0.73 0.73 0.73\n";
    s += "fix m5 all property/global coefficientRollingFriction peratomtypepair 2 0.28 0.28 0.28 0.28\n";
    s += "pair_style gran model hertz tangential history rolling_friction cdt\npair_coeff * *\n";
    s += "timestep 0.00001\n";
    s += &wall("wx1", "xplane", -HALF_BOX);
    s += &wall("wx2", "xplane", HALF_BOX);
    s += &wall("wy1", "yplane", -HALF_BOX);
    s += &wall("wy2", "yplane", HALF_BOX);
    s += &wall("wz1", "zplane", 0.0);
    s += "fix pts all particletemplate/multisphere 15485863 atom_type 1 density constant 3609 nspheres 2 ntry 1000000 spheres 0. 0. 0. 0.0015 0.002 0. 0. 0.0005 type 1\n";
    s += "fix pdd all particledistribution/discrete 32452843 1 pts 1.0\n";
    s += "region ins block -0.045 0.045 -0.045 0.045 0.1 0.29 units box\n";
    s += &format!(
        "fix ins all insert/pack seed 49979687 distributiontemplate pdd vel constant 0. 0. -0.5 insert_every once overlapcheck yes all_in yes particles_in_region {} region ins ntry_mc 10000\n",
        opts.clumps
    );
    s += "fix integr all multisphere\n";
    s += "fix grav all gravity 9.81 vector 0.0 0.0 -1.0\n";
    s += "thermo 5000\nthermo_style custom step atoms ke cpu\nthermo_modify lost ignore norm no\n";
    s += &format!(
        "dump dfinal all custom {} final_*.dump id type x y z radius\n",
        opts.steps
    );
    s += &format!("run {}\n", opts.steps);
    s
}

/// Runs the same case in LIGGGHTS (`liggghts_binary`, run in `work_dir`; with
/// more than one thread through `mpirun -np N`), timing the stepping loop by
/// LIGGGHTS's own "Loop time" and measuring the bed from its final dump.
pub fn run_pour_liggghts(
    opts: &PourBenchOptions,
    liggghts_binary: &Path,
    work_dir: &Path,
) -> Result<PourBenchResult, DemError> {
    std::fs::create_dir_all(work_dir).map_err(|e| DemError::io(work_dir, e))?;
    let input = work_dir.join("in.pour");
    std::fs::write(&input, liggghts_input(opts)).map_err(|e| DemError::io(&input, e))?;
    let procs = opts.liggghts_processes.unwrap_or(opts.threads).max(1);
    let mut cmd = if procs > 1 {
        let mut c = Command::new("mpirun");
        c.args([
            "--allow-run-as-root",
            "--oversubscribe",
            "-np",
            &procs.to_string(),
        ])
        .arg(liggghts_binary);
        c
    } else {
        Command::new(liggghts_binary)
    };
    cmd.current_dir(work_dir)
        .args(["-in", "in.pour", "-echo", "both", "-log", "log.liggghts"]);
    let start = Instant::now();
    let out = cmd.output().map_err(|e| DemError::io(liggghts_binary, e))?;
    let elapsed = start.elapsed().as_secs_f64();
    let log_path = work_dir.join("log.liggghts");
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    if !out.status.success() {
        let tail: String = log
            .lines()
            .rev()
            .take(15)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n");
        return Err(DemError::Liggghts(format!(
            "{} exited with {} (log {}):\n{}\n{}",
            liggghts_binary.display(),
            out.status,
            log_path.display(),
            tail,
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    // The last "Loop time of T on P procs for N steps" is the timed run.
    let loop_time = log
        .lines()
        .rfind(|l| l.starts_with("Loop time of"))
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|t| t.parse::<f64>().ok())
        .unwrap_or(elapsed);
    // The dump with the highest step is the final state.
    let mut best: Option<(u64, std::path::PathBuf)> = None;
    for e in std::fs::read_dir(work_dir)
        .map_err(|e| DemError::io(work_dir, e))?
        .flatten()
    {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(step) = name
            .strip_prefix("final_")
            .and_then(|n| n.strip_suffix(".dump"))
            .and_then(|n| n.parse::<u64>().ok())
            && best.as_ref().is_none_or(|(s, _)| step > *s)
        {
            best = Some((step, e.path()));
        }
    }
    let (_, dump) = best
        .ok_or_else(|| DemError::Liggghts(format!("no final_*.dump in {}", work_dir.display())))?;
    let spheres = read_liggghts_dump(&dump)?;
    let (bed_height, packing_fraction) = bed_metrics(&spheres);
    Ok(PourBenchResult {
        engine: "liggghts".into(),
        sphere_steps_per_second: spheres.len() as f64 * opts.steps as f64 / loop_time,
        wall_seconds: loop_time,
        bed_height,
        packing_fraction,
        spheres: spheres.len(),
        steps: opts.steps,
        threads: procs,
        counters: None,
    })
}

/// Reads (centre, radius) from a LIGGGHTS `dump custom` with columns including x y z radius.
pub fn read_liggghts_dump(path: &Path) -> Result<Vec<(Vec3, f64)>, DemError> {
    let text = std::fs::read_to_string(path).map_err(|e| DemError::io(path, e))?;
    let fmt = |m: String| DemError::Format {
        path: path.to_path_buf(),
        message: m,
    };
    let mut lines = text.lines().enumerate();
    let mut cols: Vec<&str> = Vec::new();
    for (_, l) in lines.by_ref() {
        if let Some(rest) = l.strip_prefix("ITEM: ATOMS") {
            cols = rest.split_whitespace().collect();
            break;
        }
    }
    let idx = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .ok_or_else(|| fmt(format!("no column '{name}' in ITEM: ATOMS")))
    };
    let (ix, iy, iz, ir) = (idx("x")?, idx("y")?, idx("z")?, idx("radius")?);
    let mut out = Vec::new();
    for (k, l) in lines {
        let v: Vec<&str> = l.split_whitespace().collect();
        if v.len() < cols.len() {
            continue;
        }
        let p = |i: usize| {
            v[i].parse::<f64>()
                .map_err(|_| fmt(format!("line {}: '{}' is not a number", k + 1, v[i])))
        };
        out.push((Vec3::new(p(ix)?, p(iy)?, p(iz)?), p(ir)?));
    }
    Ok(out)
}
