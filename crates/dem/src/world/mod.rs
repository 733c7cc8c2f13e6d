//! The simulation world and its step pipeline.
//!
//! [`World::step`] reads top to bottom as the stages of one velocity-Verlet
//! step (modelled on rapier's `PhysicsPipeline::step`), each timed by one
//! helper into its [`StepCounters`] field: first half kick and drift of the
//! bodies ([`integrate`]) → wall motion, removal and insertion ([`walls`],
//! [`build`]) → neighbour maintenance, a rebuild when the largest
//! displacement exceeds half the skin ([`neighbor`]) → sphere–sphere forces
//! ([`pairs`]) → the body pass: wall contacts of each body's spheres
//! ([`walls`]), per-body gather and second half kick ([`integrate`]) → wall
//! loads and servo update ([`walls`]). [`World::run`] takes the steps between
//! two points where a stop condition or its callback can apply inside one
//! entry into the world's thread pool, so that no step waits for a worker to
//! wake.
//!
//! Module map: `state` holds what defines the state ([`state::Core`],
//! serialised by `save_state`) and the reusable buffers
//! ([`state::Workspace`], derived, never saved); `build` adds and removes
//! materials, templates, bodies, walls and insertions; `query` reads the
//! state back (including the per-contact wall forces of the last step,
//! recomputed from the stored contacts on demand) and checks the timestep; the stage modules above change it.
//! `World` itself holds only the state, the buffers, the thread pool and the
//! counters.
//!
//! Determinism: every parallel pass writes only to its own index (a pair, a
//! sphere or a body), parallel chunks are fixed ranges (not thread-count
//! dependent), and every sum is taken in a fixed order (a sphere sums its
//! pairs as sphere i in pair-list order, then its pairs as sphere j in
//! pair-list order), so a run is bitwise identical whatever the thread count.

mod build;
mod config;
mod integrate;
mod neighbor;
mod pairs;
mod query;
pub(crate) mod state;
mod walls;

use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::DemError;
use crate::material::MaterialTable;
use crate::math::{QUAT_IDENTITY, Quat, Vec3};

pub use crate::clump::TemplateId;
pub use config::SimConfig;
pub use query::WallContactInfo;
pub(crate) use state::Core;
use state::Workspace;

/// Stable identifier of a body (never reused, survives removal of others).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct BodyId(pub u64);

/// Wall-clock time per stage (nanoseconds, summed over steps) and event counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepCounters {
    /// Steps taken.
    pub steps: u64,
    /// Neighbour-list rebuilds.
    pub rebuilds: u64,
    /// Sphere–sphere contacts in the last step.
    pub pair_contacts: u64,
    /// Sphere–wall contacts in the last step.
    pub wall_contacts: u64,
    /// Listed neighbour pairs after the last rebuild.
    pub neighbour_pairs: u64,
    /// First half step: kick, drift, rotation, sphere update, displacement.
    pub ns_integrate: u64,
    /// Wall motion, removal and insertion.
    pub ns_walls: u64,
    /// Displacement check and neighbour rebuilds.
    pub ns_neighbour: u64,
    /// Sphere–sphere contact forces.
    pub ns_pair_forces: u64,
    /// Body pass: wall contacts of each body's spheres, per-body gather of
    /// pair forces, second half kick.
    pub ns_body_pass: u64,
    /// Wall-load sums and servo update.
    pub ns_wall_loads: u64,
}

/// Result of the timestep check (contact-model.md, "Timestep check").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimestepReport {
    /// The timestep.
    pub dt: f64,
    /// Rayleigh time t_R = π r sqrt(ρ/G)/(0.1631ν + 0.8766), minimum over spheres.
    pub rayleigh: f64,
    /// Hertz time t_H = 2.87 [m²/(R E*² v)]^0.2 at the current speeds (∞ when nothing moves).
    pub hertz: f64,
    /// The speed used for t_H: max(2 v_max, v_max + v_mesh).
    pub speed: f64,
    /// True when v_max Δt exceeds the skin or the smallest radius (LIGGGHTS warns then).
    pub warn_displacement: bool,
}

/// When a run stops.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum StopCondition {
    /// At simulated time t (absolute).
    Time(f64),
    /// After this many steps of this run.
    Steps(u64),
    /// When the total kinetic energy falls below `threshold` (J), checked every
    /// `check_every` steps once the simulated time is at least `min_time`.
    KineticEnergyBelow {
        /// Threshold in J.
        threshold: f64,
        /// Check interval in steps.
        check_every: u64,
        /// Earliest time to stop.
        min_time: f64,
    },
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The time condition was met.
    Time,
    /// The step-count condition was met.
    Steps,
    /// The kinetic energy fell below the threshold.
    KineticEnergy,
    /// The callback asked to stop.
    Callback,
}

/// Summary of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// Why it stopped.
    pub reason: StopReason,
    /// Steps taken in this run.
    pub steps: u64,
    /// Simulated time at the end.
    pub time: f64,
}

/// A read-only view of one body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyView {
    /// Stable id.
    pub id: BodyId,
    /// Template.
    pub template: TemplateId,
    /// Centre of mass.
    pub position: Vec3,
    /// Velocity of the centre of mass.
    pub velocity: Vec3,
    /// Angular velocity (world frame).
    pub omega: Vec3,
    /// Orientation (body principal frame → world).
    pub orientation: Quat,
    /// Mass.
    pub mass: f64,
    /// Number of spheres.
    pub spheres: usize,
}

/// A read-only view of one sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereView {
    /// The body it belongs to.
    pub body: BodyId,
    /// Centre.
    pub position: Vec3,
    /// Velocity of the centre.
    pub velocity: Vec3,
    /// Radius.
    pub radius: f64,
}

/// A DEM world: materials, clump templates, bodies, walls and insertions.
pub struct World {
    pub(crate) core: Core,
    ws: Workspace,
    pool: Arc<rayon::ThreadPool>,
    counters: StepCounters,
}

impl World {
    /// An empty world.
    pub fn new(config: SimConfig) -> Result<World, DemError> {
        if !(config.dt > 0.0 && config.dt.is_finite()) {
            return Err(DemError::InvalidConfig {
                field: "dt",
                value: config.dt,
                expected: "a finite Δt > 0 s".into(),
            });
        }
        if !(config.skin > 0.0 && config.skin.is_finite()) {
            return Err(DemError::InvalidConfig {
                field: "skin",
                value: config.skin,
                expected: "a finite skin > 0 m".into(),
            });
        }
        let pool = build_pool(config.threads)?;
        let core = Core {
            config,
            time: 0.0,
            step: 0,
            next_body_id: 0,
            materials: MaterialTable::default(),
            templates: Vec::new(),
            b_id: Vec::new(),
            b_template: Vec::new(),
            b_x: Vec::new(),
            b_v: Vec::new(),
            b_q: Vec::new(),
            b_l: Vec::new(),
            b_w: Vec::new(),
            b_f: Vec::new(),
            b_t: Vec::new(),
            b_mass: Vec::new(),
            b_moments: Vec::new(),
            b_sph: vec![0],
            s_body: Vec::new(),
            s_local: Vec::new(),
            s_r: Vec::new(),
            s_mat: Vec::new(),
            s_mass: Vec::new(),
            s_x: Vec::new(),
            s_v: Vec::new(),
            s_w: Vec::new(),
            walls: Vec::new(),
            nb_valid: false,
            x_ref: Vec::new(),
            wall_ref: Vec::new(),
            pair_i: Vec::new(),
            pair_j: Vec::new(),
            pair_hist: Vec::new(),
            cand_start: vec![0],
            cand: Vec::new(),
            wall_slots: Vec::new(),
            wall_n: Vec::new(),
            insertions: Vec::new(),
            forces_valid: false,
            timestep_checked: false,
        };
        Ok(World {
            core,
            ws: Workspace::default(),
            pool,
            counters: StepCounters::default(),
        })
    }

    // ----- the step -----

    /// Advances the world by one timestep.
    pub fn step(&mut self) -> Result<(), DemError> {
        self.steps(1)
    }

    /// Advances the world by `n` timesteps inside one entry into the thread
    /// pool: handing each step to the pool separately costs a wake-up of a
    /// worker per step (~40 µs on a VM, 2 s over the 50 000-step pour).
    fn steps(&mut self, n: u64) -> Result<(), DemError> {
        let pool = self.pool.clone();
        pool.install(|| {
            for _ in 0..n {
                if !self.core.timestep_checked {
                    self.check_interactions()?;
                    if self.core.config.check_timestep {
                        self.check_timestep()?;
                    }
                    self.core.timestep_checked = true;
                }
                self.step_inner()?;
            }
            Ok(())
        })
    }

    /// Recomputes the contact forces and wall loads of the current state
    /// without moving anything (tangential histories advance by one Δt of the
    /// current relative velocity, as at the start of a LIGGGHTS run).
    pub fn refresh_forces(&mut self) -> Result<(), DemError> {
        self.check_interactions()?;
        let pool = self.pool.clone();
        pool.install(|| self.compute_forces());
        Ok(())
    }

    /// Forces and wall loads of the current state without moving anything:
    /// at the first step and after a change (a body added, a material
    /// changed) that invalidates the last step's forces.
    fn compute_forces(&mut self) {
        self.update_spheres();
        self.neighbour_stage(true);
        self.pair_pass();
        self.body_pass(false);
        self.wall_loads();
        self.core.forces_valid = true;
    }

    /// Runs one stage of the step and adds its wall-clock time to the
    /// counter `ns` selects.
    #[inline(always)]
    fn timed<R>(
        &mut self,
        ns: fn(&mut StepCounters) -> &mut u64,
        stage: impl FnOnce(&mut World) -> R,
    ) -> R {
        let t0 = Instant::now();
        let r = stage(self);
        *ns(&mut self.counters) += t0.elapsed().as_nanos() as u64;
        r
    }

    /// One velocity-Verlet step as its named stages.
    fn step_inner(&mut self) -> Result<(), DemError> {
        if !self.core.forces_valid {
            self.compute_forces();
        }
        let max_disp = self.timed(|c| &mut c.ns_integrate, World::integrate_first_half);
        self.timed(
            |c| &mut c.ns_walls,
            |w| {
                w.advance_clock();
                w.move_walls();
                w.run_insertions();
            },
        );
        self.timed(
            |c| &mut c.ns_neighbour,
            |w| {
                if w.needs_rebuild(max_disp) {
                    w.rebuild();
                }
            },
        );
        self.timed(|c| &mut c.ns_pair_forces, World::pair_pass);
        self.timed(|c| &mut c.ns_body_pass, |w| w.body_pass(true));
        self.timed(
            |c| &mut c.ns_wall_loads,
            |w| {
                w.wall_loads();
                w.update_servos();
                w.core.step += 1;
                w.counters.steps += 1;
            },
        );
        if self.core.step.is_multiple_of(1000) {
            self.check_finite()?;
        }
        Ok(())
    }

    /// Sets the clock to the end of the step being taken (a product, not a
    /// running sum, so that no rounding accumulates).
    fn advance_clock(&mut self) {
        self.core.time = (self.core.step + 1) as f64 * self.core.config.dt;
    }

    // ----- running -----

    /// Steps until one of `stop` holds or `callback` (called every `every`
    /// steps, and once more at the end) returns `ControlFlow::Break`.
    pub fn run(
        &mut self,
        stop: &[StopCondition],
        every: u64,
        callback: impl FnMut(&World) -> ControlFlow<()>,
    ) -> Result<RunOutcome, DemError> {
        self.run_continued(0, stop, every, callback)
    }

    /// Continues a run of `stop` and `every` that had taken `already` steps
    /// when it was interrupted (a world restored from a checkpoint written
    /// in its callback): step counts, the kinetic-energy check grid and the
    /// callback grid count from the original start, so the continued run
    /// stops and calls back at exactly the steps the uninterrupted one
    /// would. [`RunOutcome::steps`] counts from the original start too.
    pub fn run_continued(
        &mut self,
        already: u64,
        stop: &[StopCondition],
        every: u64,
        mut callback: impl FnMut(&World) -> ControlFlow<()>,
    ) -> Result<RunOutcome, DemError> {
        let start = self.core.step.checked_sub(already).ok_or_else(|| {
            DemError::State(format!(
                "cannot continue a run of {already} steps in a world that has taken {} steps",
                self.core.step
            ))
        })?;
        let dt = self.core.config.dt;
        loop {
            let done = self.core.step - start;
            for s in stop {
                let reason = match *s {
                    StopCondition::Time(t) if self.core.time >= t - 0.5 * dt => {
                        Some(StopReason::Time)
                    }
                    StopCondition::Steps(n) if done >= n => Some(StopReason::Steps),
                    StopCondition::KineticEnergyBelow {
                        threshold,
                        check_every,
                        min_time,
                    } if done > 0
                        && self.core.time >= min_time
                        && done.is_multiple_of(check_every.max(1))
                        && self.kinetic_energy() < threshold =>
                    {
                        Some(StopReason::KineticEnergy)
                    }
                    _ => None,
                };
                if let Some(reason) = reason {
                    return Ok(RunOutcome {
                        reason,
                        steps: done,
                        time: self.core.time,
                    });
                }
            }
            // Steps until a condition or the callback could next apply, taken
            // in one go (they are checked at the end of exactly these steps).
            let mut batch = u64::MAX;
            for s in stop {
                let until = match *s {
                    StopCondition::Time(t) => {
                        // Conservative: end at or before the step that reaches t.
                        let left = ((t - 0.5 * dt - self.core.time) / dt).floor() - 1.0;
                        if left >= 1.0 {
                            left.min(u64::MAX as f64) as u64
                        } else {
                            1
                        }
                    }
                    StopCondition::Steps(n) => n.saturating_sub(done).max(1),
                    StopCondition::KineticEnergyBelow { check_every, .. } => {
                        let k = check_every.max(1);
                        k - done % k
                    }
                };
                batch = batch.min(until);
            }
            if every > 0 {
                batch = batch.min(every - done % every);
            }
            self.steps(batch.clamp(1, 100_000))?;
            if every > 0
                && (self.core.step - start).is_multiple_of(every)
                && callback(self).is_break()
            {
                return Ok(RunOutcome {
                    reason: StopReason::Callback,
                    steps: self.core.step - start,
                    time: self.core.time,
                });
            }
        }
    }

    /// Steps until simulated time `t`.
    pub fn run_until_time(&mut self, t: f64) -> Result<RunOutcome, DemError> {
        self.run(&[StopCondition::Time(t)], 0, |_| ControlFlow::Continue(()))
    }

    /// Changes the number of worker threads (results do not change).
    pub fn set_threads(&mut self, threads: usize) -> Result<(), DemError> {
        self.pool = build_pool(threads)?;
        self.core.config.threads = threads.max(1);
        Ok(())
    }

    pub(crate) fn from_core(core: Core) -> Result<World, DemError> {
        let pool = build_pool(core.config.threads)?;
        let mut w = World {
            core,
            ws: Workspace::default(),
            pool,
            counters: StepCounters::default(),
        };
        for wall in &mut w.core.walls {
            wall.ensure_bvh();
        }
        w.core.wall_n = w.core.wall_slots.iter().map(|sl| sl.n).collect();
        w.rebuild_id_index();
        w.build_gather();
        Ok(w)
    }

    /// Default orientation for `add_body`.
    pub const IDENTITY: Quat = QUAT_IDENTITY;
}

/// The thread pool of a world with `threads` workers.
fn build_pool(threads: usize) -> Result<Arc<rayon::ThreadPool>, DemError> {
    let threads = threads.max(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map(Arc::new)
        .map_err(|e| DemError::ThreadPool {
            threads,
            message: e.to_string(),
        })
}
