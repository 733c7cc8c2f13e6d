//! The cost model of the embedded rigs: what a run will cost before it runs.
//!
//! Per rig (and per fill) the model predicts the procedure's phases as the
//! rig code runs them: the clump count (from the container volume, the fill
//! overfill and a packing fraction of 0.6, exactly as the rig computes its
//! insertion count), the simulated time of each phase (fixed durations from
//! the settings: pour time, lift time `height / lift_speed`, shear travel /
//! speed; settling phases, which end when the kinetic energy falls below
//! their threshold, as a measured fraction of their maximum, [`SETTLED`]),
//! the time step (Δt = `dt_factor` × the Rayleigh time of the smallest
//! scaled sphere, as [`crate::common::Scene::new`] computes it) and whether
//! mesh walls are present. CPU seconds = steps × [`C_STEP`] + sphere-steps ×
//! [`C_MESH`] (or [`C_PLAIN`] without mesh walls).
//!
//! This file is not part of the results code hash (`build.rs`): it decides
//! no result, so recalibrating it reuses every cached simulation.
//!
//! **Where the constants come from**: CPU seconds of one thread of the
//! release build, fitted to the cost records of the whole quick campaign
//! run on an idle 2-core AMD EPYC machine (`tests/data/quick-costs.json`,
//! 54 simulations and fills, 2026-12-17; `docs/PERFORMANCE.md`, "Cost
//! model"). Machines of this kind differ by up to ~1.7× per core: on
//! another machine `plan` rescales the model by the cache's own records
//! (`src/cost.rs`), per rig and settings where it has them and by a
//! machine factor over all records otherwise.

use demflow_engine_api::{
    CostEstimate, MaterialState, Packing, ParamSet, ParticleModel, PhaseEstimate,
};

use crate::settings::Settings;

/// CPU seconds per sphere-step in a packing with mesh walls (every rig has
/// some: cups, pipes, rings, liners, cells, hoppers, plates): the median of
/// the recorded quick campaign's one-thread runs, which range from 1.2e-7
/// (a silo emptying: few contacts per sphere) to 2.1e-7 (the wall-shear
/// sample under load), so one constant is within ±30 % of every rig.
pub const C_MESH: f64 = 1.65e-7;

/// The same with planar walls only: the pour benchmark, run K of
/// `docs/PERFORMANCE.md` (5e8 sphere-steps, ~51 CPU s on one thread, 1.0e-7
/// per sphere-step), measured on the earlier Intel machine where the mesh
/// rigs cost 2.5e-7: scaled by the same 1.65/2.5 to this model's machine.
/// No quick rig runs without mesh walls.
pub const C_PLAIN: f64 = 0.66e-7;

/// The falling, loose column of a fill's `fill` phase costs this fraction of
/// [`C_MESH`] per sphere-step (few contacts per sphere for much of it):
/// the recorded quick fills (pipe, ring, double cell, silo) cost
/// 1.36–1.74e-7 per sphere-step over both phases on one thread, against
/// the dense rigs' 1.65e-7, with the loose phase most of their steps.
pub const FILL_FACTOR: f64 = 0.8;

/// A split-pipe heap spreading after the split, per sphere-step of the
/// fill's clump count, as a fraction of [`C_MESH`]: 0.82–0.88 of the clumps
/// stay in the domain on average (the rest flows off the pedestal and is
/// removed), and a spreading heap has fewer contacts per sphere. Recorded
/// quick split pipes: 0.80–0.82.
pub const SPREADING_FACTOR: f64 = 0.8;

/// The wall-shear sample pressed by its servo lid, as a multiple of
/// [`C_MESH`]: recorded quick wall-shear runs cost 2.06–2.14e-7 per
/// sphere-step (more contacts per sphere in a consolidated sample).
pub const LOADED_FACTOR: f64 = 1.27;

/// CPU seconds per step independent of the sphere count (stop checks,
/// wall updates, entering the thread pool): the recorded quick
/// `inclined_plane` runs (one clump of two spheres, 1.0–1.1 µs per step, of
/// which 0.33 µs are its two sphere-steps at [`C_MESH`]).
pub const C_STEP: f64 = 0.75e-6;

/// Extra CPU time per extra thread, as a fraction of the 1-thread CPU time
/// (synchronisation, and the serial parts other threads spin through): 2
/// threads run the pour ~1.6× faster than 1 (`docs/PERFORMANCE.md`,
/// session 3), i.e. 2/1.6 = 1.25× the CPU time.
pub const THREAD_OVERHEAD: f64 = 0.25;

/// Measured fraction of a settling phase's maximum time that settling took:
/// (`rig or fill`, `phase`, kinetic-energy threshold per clump [J] it was
/// measured at, fraction). A phase not listed, or run at another threshold
/// (the full presets settle to 2.8e-13 J, the quick ones to 2e-10), is
/// predicted at its maximum: an upper bound, until the cache has a
/// recorded run of it. From the phase records (`details.phases`, `from` /
/// `to`; the fills' `fill.json`) of the quick campaign's runs, mean over
/// the design points (docs/PERFORMANCE.md, "Cost model").
pub const SETTLED: &[(&str, &str, f64, f64)] = &[
    // Recorded quick fills (fill phase as a fraction of `fill_max_time`,
    // the settling after the scrape or levelling of its 0.2 × that): ring
    // 0.76, 0.84 then 1.0, 0.9; pipe 0.85, 0.77, 0.77 (moist) then 1.0;
    // double cell 0.62 then 1.0; silo 0.76, 1.0 (moist) then 1.0.
    ("ring_fill", "fill", 2.0e-10, 0.8),
    ("ring_fill", "settle_after_scrape", 2.0e-10, 0.95),
    ("pipe_fill", "fill", 2.0e-10, 0.8),
    ("pipe_fill", "settle_after_scrape", 2.0e-10, 1.0),
    ("double_cell_fill", "fill", 2.0e-10, 0.62),
    ("double_cell_fill", "settle_after_levelling", 2.0e-10, 1.0),
    ("silo_fill", "fill", 2.0e-10, 0.88),
    ("silo_fill", "settle_after_levelling", 2.0e-10, 1.0),
    // Recorded quick split pipes (14 runs over the friction and cohesion
    // designs): 0.76–1.0 of the 0.8 s, mean 0.94.
    ("split_pipe", "settle", 2.0e-10, 0.94),
    // Recorded quick double cell (one run): 2.13 s of 2.5.
    ("double_cell", "settle", 2.0e-10, 0.85),
    // Recorded quick silo (dry, moist): 0.13, 0.14 of 3 s; chute 0.31, 0.26
    // of 4 s. One run each: in-sample, not a tested prediction.
    ("silo", "discharge", 2.0e-10, 0.135),
    ("chute", "discharge", 2.0e-10, 0.29),
];

/// Fraction of the pipe's height the full pipe lifts before its bottom
/// clears the heap (the lift ends then, not at the top of the column):
/// the recorded quick full pipes lifted 0.39–0.56 of it over the friction
/// design (higher friction, taller heap), mean 0.50. The heap's height over
/// the pipe's is set by the angle and the pedestal-to-pipe ratio, which the
/// full preset shares with the quick one, so the fraction carries over as
/// an estimate, until the cache has a recorded full run.
pub const LIFT_CLEARS: f64 = 0.5;

/// The particle model as every rig simulates it (its coarse-graining scale
/// applied): the campaign's, never a rig setting.
fn scaled(particle: &ParticleModel) -> Vec<([f64; 3], f64)> {
    particle
        .simulated_spheres()
        .iter()
        .map(|t| (t.center, t.radius))
        .collect()
}

/// What every phase estimate of one rig run shares.
struct Clump {
    /// Spheres per clump.
    spheres: f64,
    /// Clump volume (sum of the sphere volumes: the campaign's spheres
    /// touch, they do not overlap) [m³].
    volume: f64,
    /// Bounding length [m], as `Scene::new` computes it.
    length: f64,
    /// Time step [s].
    dt: f64,
}

fn clump(particle: &ParticleModel, s: &Settings, params: &ParamSet) -> Option<Clump> {
    let sp = scaled(particle);
    if sp.is_empty() {
        return None;
    }
    let r_min = sp.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    let r_max = sp.iter().map(|x| x.1).fold(0.0, f64::max);
    let mut length: f64 = 2.0 * r_max;
    for a in &sp {
        for b in &sp {
            let d =
                ((a.0[0] - b.0[0]).powi(2) + (a.0[1] - b.0[1]).powi(2) + (a.0[2] - b.0[2]).powi(2))
                    .sqrt();
            length = length.max(d + a.1 + b.1);
        }
    }
    let volume = sp
        .iter()
        .map(|x| 4.0 / 3.0 * std::f64::consts::PI * x.1.powi(3))
        .sum();
    let dt_fixed = s.f64("dt");
    let dt = if dt_fixed > 0.0 {
        dt_fixed
    } else {
        let rho = *params.get("rho_p")?;
        let young = *params.get("E_particle")?;
        let nu = *params.get("nu_particle")?;
        s.f64("dt_factor") * crate::common::rayleigh_time(r_min, rho, young, nu)
    };
    (dt > 0.0 && dt.is_finite()).then_some(Clump {
        spheres: sp.len() as f64,
        volume,
        length,
        dt,
    })
}

/// Builds the phase list of one run.
struct Phases<'a> {
    rig: &'a str,
    c: &'a Clump,
    out: Vec<PhaseEstimate>,
}

impl Phases<'_> {
    /// A phase of fixed duration with `clumps` clumps on average.
    fn fixed(&mut self, name: &str, seconds: f64, clumps: f64) {
        self.out.push(PhaseEstimate {
            name: name.into(),
            simulated_seconds: seconds.max(0.0),
            dt: self.c.dt,
            spheres: clumps * self.c.spheres,
            mesh: true,
            packing: Packing::Settled,
        });
    }

    /// Marks the last phase's packing.
    fn packed(&mut self, packing: Packing) {
        if let Some(p) = self.out.last_mut() {
            p.packing = packing;
        }
    }

    /// A settling phase of at most `max` and at least `min` seconds that
    /// ends early below `threshold` J per clump (0: never early).
    fn settling(&mut self, name: &str, max: f64, min: f64, threshold: f64, clumps: f64) {
        let f = SETTLED
            .iter()
            .find(|(r, p, ke, _)| {
                *r == self.rig
                    && *p == name
                    && threshold > 0.0
                    && (ke / threshold - 1.0).abs() < 1e-9
            })
            .map_or(1.0, |x| x.3);
        self.fixed(name, (f * max).max(min.min(max)), clumps);
    }
}

/// The derived quantities of a built-in rig's procedure for this run.
struct Derived(crate::procedure::Scope);

impl Derived {
    fn get(&self, name: &str) -> Option<f64> {
        match self.0.get(name) {
            Some(crate::procedure::Value::Num(x)) => Some(*x),
            _ => None,
        }
    }
}

fn particle_quantities(
    c: &Clump,
    particle: &ParticleModel,
    params: &ParamSet,
) -> Option<Vec<(&'static str, f64)>> {
    let sp = scaled(particle);
    let radii: Vec<f64> = sp.iter().map(|x| x.1).collect();
    let rho = *params.get("rho_p")?;
    Some(crate::procedure::embedded::particle_quantities(
        c.dt,
        c.length,
        c.volume,
        c.volume * rho,
        &radii,
    ))
}

fn procedure_scope(
    rig: &str,
    s: &Settings,
    c: &Clump,
    params: &ParamSet,
    particle: &ParticleModel,
) -> Option<Derived> {
    let file = crate::settings::RigFile::load(rig).ok()?;
    let q = particle_quantities(c, particle, params)?;
    let res = crate::procedure::resolve::Resolved::new(file.procedure.as_ref()?, &s.values, &q).ok()?;
    Some(Derived(res.scope))
}

/// The cost of a rig file's procedure, from its steps alone: each run step
/// lasts its time (a settling step its maximum, an upper bound), with the
/// clumps inserted so far present (an insertion at `rate` up to `count`;
/// removals are not foreseen, another upper bound) and loose while they
/// are being inserted.
pub fn estimate_procedure(
    file: &crate::settings::RigFile,
    s: &Settings,
    params: &ParamSet,
    particle: &ParticleModel,
) -> Option<CostEstimate> {
    let procedure = file.procedure.as_ref()?;
    let c = clump(particle, s, params)?;
    let q = particle_quantities(&c, particle, params)?;
    let res = crate::procedure::resolve::Resolved::new(procedure, &s.values, &q).ok()?;
    let mut p = Phases {
        rig: &file.rig,
        c: &c,
        out: Vec::new(),
    };
    // (start, count, rate) of every insertion so far.
    let mut inserts: Vec<(f64, f64, f64)> = Vec::new();
    let mut t = 0.0;
    for step in &procedure.steps {
        match step {
            crate::procedure::Step::Insert(ins) => {
                let count = res.num(&ins.count, "count").ok()?;
                let rate = res.num(&ins.rate, "rate").ok()?;
                inserts.push((t, count, rate));
            }
            crate::procedure::Step::Run(r) => {
                let duration = res.num(&r.time, "time").ok()?.max(0.0);
                // Mean clumps present over [t, t + duration], on 64 midpoints.
                let present = |tau: f64| -> f64 {
                    inserts
                        .iter()
                        .map(|&(t0, n, rate)| (rate * (tau - t0)).clamp(0.0, n))
                        .sum()
                };
                let k = 64;
                let mean = (0..k)
                    .map(|i| present(t + duration * (i as f64 + 0.5) / k as f64))
                    .sum::<f64>()
                    / k as f64;
                let loose = inserts.iter().any(|&(t0, n, rate)| t < t0 + n / rate);
                p.fixed(&r.phase, duration, mean);
                if loose {
                    p.packed(Packing::Loose);
                }
                t += duration;
            }
            _ => {}
        }
    }
    Some(finish(&file.rig, p.out))
}

/// CPU seconds of `phases` on one thread.
pub fn cpu_seconds(phases: &[PhaseEstimate]) -> f64 {
    phases
        .iter()
        .map(|p| {
            let steps = if p.dt > 0.0 {
                (p.simulated_seconds / p.dt).ceil()
            } else {
                0.0
            };
            let per = if p.mesh { C_MESH } else { C_PLAIN };
            let packing = match p.packing {
                Packing::Settled => 1.0,
                Packing::Loose => FILL_FACTOR,
                Packing::Spreading => SPREADING_FACTOR,
                Packing::Loaded => LOADED_FACTOR,
            };
            steps * C_STEP + p.sphere_steps() * per * packing
        })
        .sum()
}

/// CPU seconds of a 1-thread estimate run on `threads` threads.
pub fn with_threads(cpu_one_thread: f64, threads: usize) -> f64 {
    cpu_one_thread * (1.0 + THREAD_OVERHEAD * threads.saturating_sub(1) as f64)
}

fn finish(rig: &str, phases: Vec<PhaseEstimate>) -> CostEstimate {
    let _ = rig;
    CostEstimate {
        cpu_seconds: cpu_seconds(&phases),
        thread_overhead: THREAD_OVERHEAD,
        phases,
        basis: format!(
            "embedded cost model: {C_MESH:.2e} CPU s per sphere-step with mesh walls ({FILL_FACTOR} of it in a falling fill), {C_STEP:.1e} per step (docs/PERFORMANCE.md, Cost model)"
        ),
    }
}

/// Clumps a fill inserts into `volume` and keeps after levelling off.
fn fill_counts(s: &Settings, volume: f64, c: &Clump) -> (f64, f64) {
    let overfill = s.f64("fill_overfill");
    let inserted = (overfill * 0.6 * volume / c.volume).ceil();
    (inserted, inserted / overfill)
}

/// The clumps a rig's fill keeps (what its runs start from).
fn fill_volume(rig: &str, s: &Settings, state: MaterialState) -> Option<f64> {
    Some(match rig {
        "pipe_fill" | "split_pipe" | "full_pipe" => {
            let g = crate::pipe::geometry(s);
            std::f64::consts::PI * g.radius * g.radius * g.height
        }
        "ring_fill" | "wall_shear" => {
            let g = crate::wall_shear::geometry(s);
            std::f64::consts::PI * g.radius * g.radius * g.depth
        }
        "double_cell_fill" | "double_cell" => {
            let g = crate::double_cell::geometry(s);
            g.upper_w * g.depth * g.fill_h
        }
        "silo_fill" | "silo" | "chute" => {
            let g = crate::silo::geometry(s);
            let level = crate::silo::fill_level(s, state);
            0.5 * (g.bin_x + g.slot) * g.bin_y * g.hopper_h + g.bin_x * g.bin_y * level
        }
        _ => return None,
    })
}

/// The estimate of a fill (`pipe_fill`, `ring_fill`, `double_cell_fill`,
/// `silo_fill`) with its rig's resolved settings.
pub fn estimate_fill(
    fill: &str,
    s: &Settings,
    state: MaterialState,
    params: &ParamSet,
    particle: &ParticleModel,
) -> Option<CostEstimate> {
    let c = clump(particle, s, params)?;
    let (inserted, kept) = fill_counts(s, fill_volume(fill, s, state)?, &c);
    let max = s.f64("fill_max_time");
    let mut p = Phases {
        rig: fill,
        c: &c,
        out: Vec::new(),
    };
    let second = match fill {
        "silo_fill" => "settle_after_levelling",
        "double_cell_fill" => "settle_after_levelling",
        _ => "settle_after_scrape",
    };
    let ke = s.f64("fill_settle_ke_per_clump");
    p.settling("fill", max, 0.05, ke, inserted);
    p.packed(Packing::Loose);
    p.settling(second, 0.2 * max, 0.05, ke, kept);
    Some(finish(fill, p.out))
}

/// The estimate of one run of `rig` (from its fill, for rigs with one).
pub fn estimate(
    rig: &str,
    s: &Settings,
    state: MaterialState,
    params: &ParamSet,
    particle: &ParticleModel,
) -> Option<CostEstimate> {
    let c = clump(particle, s, params)?;
    let mut p = Phases {
        rig,
        c: &c,
        out: Vec::new(),
    };
    match rig {
        "split_pipe" | "full_pipe" => {
            let (_, n) = fill_counts(s, fill_volume(rig, s, state)?, &c);
            if rig == "split_pipe" {
                p.fixed("before_split", s.f64("split_delay"), n);
            } else {
                let g = crate::pipe::geometry(s);
                let lift =
                    (LIFT_CLEARS * g.height / s.f64("lift_speed")).min(s.f64("lift_max_time"));
                p.fixed("lift", lift, n);
            }
            p.settling(
                "settle",
                s.f64("settle_time"),
                0.1,
                s.f64("settle_ke_per_clump"),
                n,
            );
            if rig == "split_pipe" {
                p.packed(Packing::Spreading);
            }
        }
        "wall_shear" => {
            let (_, n) = fill_counts(s, fill_volume(rig, s, state)?, &c);
            let loads = match s.f64("load_count") as usize {
                2 => 2,
                3 => 3,
                _ => 4,
            };
            let travel = (s.f64("window_to_mm") + s.f64("shear_extra_mm")) * 1e-3;
            for _ in 0..loads {
                p.fixed("compress", s.f64("compress_time"), n);
                p.packed(Packing::Loaded);
                p.fixed("shear", travel / s.f64("shear_speed"), n);
                p.packed(Packing::Loaded);
            }
        }
        "double_cell" => {
            let (_, n) = fill_counts(s, fill_volume(rig, s, state)?, &c);
            p.settling(
                "settle",
                s.f64("settle_time"),
                0.2,
                s.f64("settle_ke_per_clump"),
                n,
            );
        }
        "silo" | "chute" => {
            let (_, n) = fill_counts(s, fill_volume(rig, s, state)?, &c);
            // The silo empties over the phase: on average about half its
            // clumps are in the domain.
            // It ends when the silo is empty: a measured fraction of
            // `max_time` at the quick threshold, as for a settling phase.
            p.settling(
                "discharge",
                s.f64("max_time"),
                0.0,
                s.f64("settle_ke_per_clump"),
                0.5 * n,
            );
        }
        "bulk_density" => {
            // The clump count, pour rate and sweep are the procedure's own
            // (rigs/bulk_density.yaml, `derived`): one definition.
            let d = procedure_scope("bulk_density", s, &c, params, particle)?;
            let (count, pour, sweep, overfill) = (
                d.get("count")?,
                d.get("pour_time")?,
                d.get("sweep")?,
                d.get("overfill")?,
            );
            // The pour inserts at a constant rate: half the clumps on average.
            p.fixed("pour", pour + 0.02, 0.5 * count);
            let ke = s.f64("settle_ke_per_clump");
            p.settling("settle", s.f64("settle_time"), 0.02, ke, count);
            p.fixed("scrape", sweep / s.f64("blade_speed"), count);
            p.settling(
                "final_settle",
                s.f64("final_settle_time"),
                0.02,
                ke,
                count / overfill,
            );
        }
        "inclined_plane" => {
            let omega = 360.0 / s.f64("period");
            // The clump slides near tan θ = μ_pw,s (then `stop_after_mm` more).
            let mu = params.get("mu_pw_s").copied().unwrap_or(0.5);
            let onset = mu.atan().to_degrees().min(s.f64("max_tilt_deg"));
            p.fixed("drop", s.f64("settle_time"), 1.0);
            p.fixed("tilt", onset / omega, 1.0);
        }
        _ => return None,
    }
    Some(finish(rig, p.out))
}
