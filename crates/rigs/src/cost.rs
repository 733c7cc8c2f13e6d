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
//! **Where the constants come from** (all CPU seconds of one thread of the
//! release build on this repository's 2-core machine, "Intel(R) Xeon(R)
//! Processor", x86-64 baseline): see each constant, and
//! `docs/PERFORMANCE.md`, section "Cost model".

use demflow_engine_api::{CostEstimate, MaterialState, ParamSet, ParticleModel, PhaseEstimate};

use crate::settings::Settings;

/// CPU seconds per sphere-step in a dense packing with mesh walls (every
/// rig has some: cups, pipes, rings, liners, cells, hoppers, plates): the
/// quick `wall_shear` runs p1–p3 of the recorded quick campaign
/// (`tests/data/quick-costs.json`), 2.43–2.55e-7 on one thread.
pub const C_MESH: f64 = 2.5e-7;

/// The same with planar walls only: the pour benchmark, run K of
/// `docs/PERFORMANCE.md` (5e8 sphere-steps, 32.1 s wall on 2 threads, i.e.
/// ~64 CPU s, ~51 on one thread by [`THREAD_OVERHEAD`]).
pub const C_PLAIN: f64 = 1.0e-7;

/// The falling, loose column of a fill's `fill` phase costs this fraction of
/// [`C_MESH`] per sphere-step (few contacts per sphere for much of it):
/// the recorded quick `ring_fill` (17.8 CPU s on 2 threads, of which 2.8
/// are its dense settling phase at [`C_MESH`]).
pub const FILL_FACTOR: f64 = 0.6;

/// CPU seconds per step independent of the sphere count (stop checks,
/// wall updates, entering the thread pool): `demflow rig inclined_plane
/// --preset quick` (one clump, 1 030 284 steps, 1.13 s user CPU, of which
/// 0.52 s are its 2.06e6 sphere-steps at [`C_MESH`]).
pub const C_STEP: f64 = 0.6e-6;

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
    // Recorded quick ring fill: settled at 0.270 s of 0.5, then at its
    // 0.05 s minimum of 0.1.
    ("ring_fill", "fill", 3.0e-11, 0.54),
    ("ring_fill", "settle_after_scrape", 3.0e-11, 0.5),
    // Recorded quick pipe fill: 0.530 s of 0.6, then 0.060 s of 0.12.
    ("pipe_fill", "fill", 2.0e-10, 0.88),
    ("pipe_fill", "settle_after_scrape", 2.0e-10, 0.5),
];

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
            loose: false,
        });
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
            steps * C_STEP + p.sphere_steps() * per * if p.loose { FILL_FACTOR } else { 1.0 }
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
    if let Some(f) = p.out.last_mut() {
        f.loose = true;
    }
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
                // The pipe clears the heap once its bottom edge passes the
                // top of the scraped column, the pipe's height.
                let lift = (g.height / s.f64("lift_speed")).min(s.f64("lift_max_time"));
                p.fixed("lift", lift, n);
            }
            p.settling(
                "settle",
                s.f64("settle_time"),
                0.1,
                s.f64("settle_ke_per_clump"),
                n,
            );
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
                p.fixed("shear", travel / s.f64("shear_speed"), n);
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
            let scale = s.f64("scale");
            let (d, depth, overfill) = if s.str("container") == "large" {
                (
                    s.f64("large_diameter_mm"),
                    s.f64("large_depth_mm"),
                    s.f64("large_overfill"),
                )
            } else {
                (
                    s.f64("small_diameter_mm"),
                    s.f64("small_depth_mm"),
                    s.f64("small_overfill"),
                )
            };
            let (radius, depth) = (0.5 * d * 1e-3 * scale, depth * 1e-3 * scale);
            let volume = std::f64::consts::PI * radius * radius * depth;
            let count = (overfill * 0.6 * volume / c.volume).ceil();
            let rate = crate::bulk_density::pour_rate(s, c.volume);
            let pour = count / rate;
            let sweep = 2.0 * (radius + 2.0 * c.length);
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
