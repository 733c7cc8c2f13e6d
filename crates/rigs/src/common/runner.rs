//! Run phases with a kinetic-energy stop criterion, progress reports and
//! checkpoints ([`Runner`], [`Settle`]).

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;

use demflow_dem::{StopCondition, StopReason, World};
use demflow_engine_api::{EngineError, Progress, ProgressSink, SimStats};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

use crate::RunCtx;
use crate::resume::{Checkpointer, MidPhase, PhaseEnd, RunnerState, restore_world};

use super::errors::dem_err;
use super::series::TimeSeries;

/// Tracks the run's phases: progress reports, simulated-time budget,
/// whether each settling phase settled or hit its maximum time, and the
/// run's time series ([`TimeSeries`], sampled in every phase).
pub struct Runner<'a> {
    rig: &'a str,
    progress: &'a dyn ProgressSink,
    /// Simulated time the whole run aims for at most (for progress).
    pub target: f64,
    /// Per-phase records for the details.
    pub phases: Vec<Value>,
    /// Warnings for the details (e.g. a phase that hit its maximum time).
    pub warnings: Vec<String>,
    /// Clumps whose centre falls below this z are removed between chunks.
    pub kill_below: Option<f64>,
    /// The run's time series, recorded by [`Runner::phase`]; write it with
    /// [`Runner::write_series`].
    pub series: TimeSeries<'a>,
    /// Writes checkpoints and replays a loaded one (see [`crate::resume`]).
    ckpt: Option<Checkpointer>,
    /// Phases begun so far (the index of the next one).
    phase_count: usize,
    /// The work of every phase so far (steps, sphere-steps with and
    /// without mesh walls), for the cost record.
    pub stats: SimStats,
}

/// A settling criterion: mean kinetic energy per clump below `ke_per_clump`.
#[derive(Debug, Clone, Copy)]
pub struct Settle {
    /// Threshold of the mean kinetic energy per clump [J].
    pub ke_per_clump: f64,
    /// Earliest stop, as simulated time from the phase start [s].
    pub min_duration: f64,
}

impl<'a> Runner<'a> {
    /// The runner of the run `ctx`, reporting its progress; it checkpoints
    /// the run and resumes it from a checkpoint when `ctx` asks for that.
    pub fn new(ctx: &RunCtx<'a>, target: f64) -> Result<Runner<'a>, EngineError> {
        let ckpt = match &ctx.checkpoint {
            Some(c) => Some(Checkpointer::open(c.spec, &c.fingerprint, ctx.out_dir)?),
            None => None,
        };
        Ok(Runner {
            rig: ctx.rig,
            progress: ctx.progress,
            target,
            phases: Vec::new(),
            warnings: Vec::new(),
            kill_below: None,
            series: TimeSeries::new(0.01),
            ckpt,
            phase_count: 0,
            stats: SimStats {
                engine: "embedded".into(),
                ..SimStats::default()
            },
        })
    }

    /// Writes the time series as `<name>.csv` into `out_dir` and returns
    /// the [`SimOutput::series`](demflow_engine_api::SimOutput) entry
    /// (`name` → file name).
    pub fn write_series(
        &self,
        out_dir: &Path,
        name: &str,
    ) -> Result<BTreeMap<String, String>, EngineError> {
        let file = format!("{name}.csv");
        self.series.write(&out_dir.join(&file))?;
        Ok([(name.to_string(), file)].into_iter().collect())
    }

    /// Runs `phase` until `duration` more simulated seconds have passed, or
    /// earlier when `settle` holds; `every` steps `observe` is called (it may
    /// stop the phase by returning `Break`). Returns true when the phase
    /// ended by settling or by `observe` (not by the time limit).
    ///
    /// `observe` is `Fn`, so it keeps no state across calls that a resumed
    /// run would lose; an observer that records must use
    /// [`Runner::phase_with`].
    pub fn phase(
        &mut self,
        world: &mut World,
        phase: &'static str,
        duration: f64,
        settle: Option<Settle>,
        every: u64,
        observe: impl Fn(&World) -> ControlFlow<()>,
    ) -> Result<bool, EngineError> {
        self.phase_with(world, phase, duration, settle, every, &mut (), |w, _| {
            observe(w)
        })
    }

    fn state(&self) -> RunnerState {
        RunnerState {
            phases: self.phases.clone(),
            warnings: self.warnings.clone(),
            series: self.series.state(),
        }
    }

    fn restore(&mut self, s: RunnerState) {
        self.phases = s.phases;
        self.warnings = s.warnings;
        self.series.restore(s.series);
    }

    /// [`Runner::phase`] with an observer that records into `state`: the
    /// state is part of every checkpoint, so a resumed run continues with
    /// what the observer had recorded.
    #[allow(clippy::too_many_arguments)]
    pub fn phase_with<S: Serialize + DeserializeOwned>(
        &mut self,
        world: &mut World,
        phase: &'static str,
        duration: f64,
        settle: Option<Settle>,
        every: u64,
        state: &mut S,
        mut observe: impl FnMut(&World, &mut S) -> ControlFlow<()>,
    ) -> Result<bool, EngineError> {
        let rig = self.rig;
        let index = self.phase_count;
        self.phase_count += 1;
        let de = |e: serde_json::Error| {
            crate::failed(rig, format!("checkpoint of phase `{phase}`: {e}"))
        };
        // A phase the loaded checkpoint has completed: its end, not a rerun.
        if let Some(end) = match self.ckpt.as_mut() {
            Some(ck) => ck.replay_end(index, phase)?,
            None => None,
        } {
            restore_world(rig, world, end.world)?;
            self.restore(end.runner);
            *state = serde_json::from_value(end.observer).map_err(de)?;
            return Ok(end.settled);
        }
        let dt = world.config().dt;
        let every = if every == 0 {
            ((0.01 / dt).round() as u64).max(1)
        } else {
            every
        };
        let target = self.target;
        let progress = self.progress;
        let mut last_report = f64::NEG_INFINITY;
        // The phase in progress when the checkpoint was written: continue it.
        let mid = match self.ckpt.as_mut() {
            Some(ck) => ck.take_mid(index, phase)?,
            None => None,
        };
        let (t0, mut steps, mut removed, mut resumed) = match mid {
            Some(m) => {
                restore_world(rig, world, m.world)?;
                self.restore(m.runner);
                *state = serde_json::from_value(m.observer).map_err(de)?;
                (m.t0, m.steps, m.removed, Some((m.already, m.stop)))
            }
            None => {
                self.series.sample(world, phase, true);
                (world.time(), 0u64, 0usize, None)
            }
        };
        let t_end = t0 + duration;
        // Chunks of about 0.05 s, between which fallen clumps are removed:
        // a clump in free fall would otherwise speed up without bound and
        // force neighbour rebuilds every few steps. A chunk is a whole
        // number of callback intervals, so the callbacks (and the series'
        // samples) keep one grid across chunk ends.
        let chunk_steps = if self.kill_below.is_some() {
            every * ((0.05 / (every as f64 * dt)).round() as u64).max(1)
        } else {
            u64::MAX
        };
        let reason = loop {
            let (already, stop) = match resumed.take() {
                Some(r) => r,
                None => {
                    let mut stop = vec![
                        StopCondition::Time(t_end),
                        StopCondition::Steps(chunk_steps),
                    ];
                    if let Some(s) = settle
                        && s.ke_per_clump > 0.0
                    {
                        // The threshold is per clump, so the total follows the count.
                        let n = world.body_count().max(1) as f64;
                        stop.push(StopCondition::KineticEnergyBelow {
                            threshold: s.ke_per_clump * n,
                            check_every: ((0.01 / dt).round() as u64).max(1),
                            min_time: t0 + s.min_duration,
                        });
                    }
                    (0, stop)
                }
            };
            let run_start = world.step_count() - already;
            let mut ck_failed = None;
            let (phases, warnings, series, ckpt) = (
                &self.phases,
                &self.warnings,
                &mut self.series,
                &mut self.ckpt,
            );
            let spheres_before = world.sphere_count();
            let outcome = world
                .run_continued(already, &stop, every, |w| {
                    // Progress about every 0.02 s of simulated time.
                    if w.time() - last_report >= 0.02 {
                        progress.report(Progress {
                            simulated: w.time(),
                            target,
                            phase,
                        });
                        last_report = w.time();
                    }
                    series.sample(w, phase, false);
                    let flow = observe(w, state);
                    if flow.is_continue()
                        && let Some(ck) = ckpt.as_mut()
                        && ck.due(w.step_count())
                    {
                        let written =
                            serde_json::to_value(&*state)
                                .map_err(de)
                                .and_then(|observer| {
                                    ck.write_mid(
                                        MidPhase {
                                            index,
                                            phase: phase.to_string(),
                                            t0,
                                            steps,
                                            removed,
                                            already: w.step_count() - run_start,
                                            stop: stop.clone(),
                                            runner: RunnerState {
                                                phases: phases.clone(),
                                                warnings: warnings.clone(),
                                                series: series.state(),
                                            },
                                            observer,
                                            world: w.save_state(),
                                        },
                                        w.step_count(),
                                    )
                                });
                        if let Err(e) = written {
                            ck_failed = Some(e);
                            return ControlFlow::Break(());
                        }
                    }
                    flow
                })
                .map_err(dem_err(rig))?;
            if let Some(e) = ck_failed {
                return Err(e);
            }
            steps += outcome.steps;
            count_work(&mut self.stats, world, outcome.steps, spheres_before);
            if let Some(z) = self.kill_below {
                removed += world.remove_bodies_where(|b| b.position.z < z);
            }
            match outcome.reason {
                StopReason::Time | StopReason::Steps if world.time() >= t_end - 0.5 * dt => {
                    break StopReason::Time;
                }
                StopReason::Time | StopReason::Steps => {}
                other => break other,
            }
        };
        self.series.sample(world, phase, true);
        let settled = reason != StopReason::Time;
        self.phases.push(json!({
            "phase": phase, "from": t0, "to": world.time(), "steps": steps,
            "stopped_by": format!("{reason:?}"), "removed_fallen": removed,
            "kinetic_energy": world.kinetic_energy(), "clumps": world.body_count(),
        }));
        if settle.is_some_and(|s| s.ke_per_clump > 0.0) && !settled {
            self.warnings.push(format!(
                "phase `{phase}` did not settle: it hit its maximum of {duration} s with a mean kinetic energy of {:.3e} J per clump",
                world.kinetic_energy() / world.body_count().max(1) as f64
            ));
        }
        if self.ckpt.is_some() {
            let end = PhaseEnd {
                index,
                phase: phase.to_string(),
                settled,
                runner: self.state(),
                observer: serde_json::to_value(&*state).map_err(de)?,
                world: world.save_state(),
            };
            let ck = self.ckpt.as_mut().expect("checked");
            ck.phase_end(end, world.step_count())?;
        }
        Ok(settled)
    }
}

/// Adds `steps` steps of `world` to `stats`: the sphere count is taken as
/// the mean of the counts before and after the steps (insertion and removal
/// change it within a chunk), and the steps count as mesh steps when any
/// live wall is a mesh (mesh-facet contacts cost more per sphere).
fn count_work(stats: &mut SimStats, world: &World, steps: u64, spheres_before: usize) {
    let after = world.sphere_count();
    let mean = 0.5 * (spheres_before + after) as f64;
    let mesh = world
        .live_walls()
        .into_iter()
        .any(|id| world.wall_mesh(id).is_some());
    let work = steps as f64 * mean;
    if mesh {
        stats.sphere_steps_mesh += work;
    } else {
        stats.sphere_steps_plain += work;
    }
    stats.steps += steps;
    stats.simulated_seconds += steps as f64 * world.config().dt;
    stats.spheres_max = stats.spheres_max.max(spheres_before.max(after) as u64);
    stats.threads = stats.threads.max(world.config().threads);
}
