//! Rig-segment benchmarks (`demflow bench rig`): one window of simulated
//! time of a real rig procedure, timed in the embedded engine here and in
//! LIGGGHTS by `demflow-liggghts` from the same rig code, so that both
//! engines step the same scene.
//!
//! The segments (`Phase`), all from the pipe fill of `full_pipe` and
//! `split_pipe` (`pipe::fill_start`: pedestal, pipe, the loose column and
//! the sleeve, exactly as the fill node builds them):
//!
//! - `fill`: the first `sim_time` of the fill (particles falling into the
//!   pipe);
//! - `dense`: `sim_time` of the same fill from `from` s on (default
//!   [`DENSE_FROM`]: the loose column has landed and the pipe is full and
//!   compacting). The steps up to `from` are a preparation that is not
//!   timed; each engine computes it itself (LIGGGHTS cannot adopt another
//!   engine's clumps: `fix multisphere` bodies are made only by its own
//!   insertion), from the same procedure and seed rules;
//! - `lift` (`full_pipe`): after `from` s of fill the sleeve is removed and
//!   the fill scraped level with the rim as the fill node does after
//!   settling, then the pipe is lifted at `lift_speed` for `sim_time`.
//!   The bed at `from` is dense but not settled to the fill's kinetic-energy
//!   threshold (that takes ~1.5 s of simulated time, hours at full size).
//!
//! Every segment uses the fill's parameter set (the request's parameters
//! with `fill_params` over them), in both engines. The loop time is the wall
//! time of the timed steps only (LIGGGHTS: its own `Loop time` of the last
//! `run`); sphere-steps/s = spheres × steps / loop time.

use std::path::Path;
use std::time::Instant;

use demflow_dem::{StopCondition, Vec3, WallMotion};
use demflow_engine_api::{EngineError, NoProgress, SimRequest};
use serde::Serialize;

use crate::common::{Params, dem_err};
use crate::settings::Settings;
use crate::{RunCtx, failed, pipe};

/// Default start of the `dense` and `lift` windows (s of fill): the full
/// pipe's loose column (top ~0.46 m above the pedestal) has fallen by
/// g t²/2 = 0.44 m at 0.3 s, so the material has landed.
pub const DENSE_FROM: f64 = 0.3;

/// Which window of the rig to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The first `sim_time` of the pipe fill.
    Fill,
    /// `sim_time` of the pipe fill from `from` on.
    Dense,
    /// The full pipe's lift for `sim_time` from the fill at `from`, scraped.
    Lift,
}

impl Phase {
    /// The phase named `name` (`fill`, `dense`, `lift`).
    pub fn parse(name: &str) -> Result<Phase, String> {
        match name {
            "fill" => Ok(Phase::Fill),
            "dense" => Ok(Phase::Dense),
            "lift" => Ok(Phase::Lift),
            other => Err(format!(
                "unknown segment phase `{other}`; expected fill, dense or lift"
            )),
        }
    }

    /// The phase's name as `--phase` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Fill => "fill",
            Phase::Dense => "dense",
            Phase::Lift => "lift",
        }
    }

    /// The rigs the phase exists for.
    pub fn rigs(self) -> &'static [&'static str] {
        match self {
            Phase::Fill | Phase::Dense => &["full_pipe", "split_pipe"],
            Phase::Lift => &["full_pipe"],
        }
    }
}

/// One segment to time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    /// Which window.
    pub phase: Phase,
    /// Simulated time before the window (s; 0 for `fill`).
    pub from: f64,
    /// Length of the window (s).
    pub sim_time: f64,
}

impl Segment {
    /// Checks the segment against `rig`.
    pub fn check(&self, rig: &str) -> Result<(), EngineError> {
        let bad = |field: &str, message: String| EngineError::InvalidSetting {
            rig: rig.into(),
            field: field.into(),
            message,
        };
        if !self.phase.rigs().contains(&rig) {
            return Err(bad(
                "phase",
                format!(
                    "phase `{}` is a segment of {} only",
                    self.phase.name(),
                    self.phase.rigs().join(", ")
                ),
            ));
        }
        if !(self.sim_time > 0.0 && self.sim_time.is_finite()) {
            return Err(bad(
                "sim_time",
                format!("{} is not a simulated time > 0 s", self.sim_time),
            ));
        }
        if !(self.from >= 0.0 && self.from.is_finite()) {
            return Err(bad(
                "from",
                format!("{} is not a simulated time ≥ 0 s", self.from),
            ));
        }
        if self.phase == Phase::Fill && self.from != 0.0 {
            return Err(bad(
                "from",
                "the fill segment starts at 0 (use phase dense for a later window)".into(),
            ));
        }
        Ok(())
    }

    /// Steps before the window and in it at timestep `dt`: whole steps, the
    /// window at least one; at least one step before it, because LIGGGHTS
    /// inserts the column in the first step of its first run while the
    /// embedded engine inserts before stepping, and the window must time
    /// the same work in both.
    pub fn steps(&self, dt: f64) -> (u64, u64) {
        let before = ((self.from / dt).round() as u64).max(1);
        let window = ((self.sim_time / dt).round() as u64).max(1);
        (before, window)
    }
}

/// What one engine measured over a segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentTiming {
    /// `embedded` or `liggghts`.
    pub engine: String,
    /// Worker threads (embedded) or MPI processes (LIGGGHTS).
    pub threads: usize,
    /// Wall seconds of the timed steps.
    pub loop_seconds: f64,
    /// Steps timed.
    pub steps: u64,
    /// Spheres during the window (at its end).
    pub spheres: u64,
    /// spheres × steps / loop seconds.
    pub sphere_steps_per_second: f64,
    /// Simulated time at the start of the window (s).
    pub start_time: f64,
    /// Timestep (s).
    pub dt: f64,
    /// Wall seconds of everything before the window (set-up, insertion,
    /// the steps before it).
    pub prep_seconds: f64,
    /// Sphere–sphere and sphere–wall contacts at the end of the window
    /// (embedded engine; LIGGGHTS does not report them).
    pub contacts: Option<(u64, u64)>,
}

/// The parameters, settings and rig context of a segment: the fill's
/// parameter set (see the module docs).
pub fn segment_params(request: &SimRequest) -> Result<(Settings, Params), EngineError> {
    let settings = Settings::resolve(&request.rig, &request.settings)?;
    let fixed = settings.params("fill_params");
    let used = crate::fill_parameters(&fixed, request.material_state);
    let params = Params::from_set(&request.params, &used, request.material_state)?.with(&fixed)?;
    Ok((settings, params))
}

/// The pipe fill of `request.rig` as it starts (`pipe::fill_start`), with
/// the fill's parameter set.
fn start_of(request: &SimRequest) -> Result<pipe::FillStart, EngineError> {
    let (settings, params) = segment_params(request)?;
    let ctx = RunCtx {
        rig: &request.rig,
        settings,
        params,
        state: request.material_state,
        particle: &request.particle,
        seed: request.seed,
        fill_dir: None,
        out_dir: Path::new("."),
        progress: &NoProgress,
        threads: request.threads,
        checkpoint: None,
    };
    pipe::fill_start(&ctx)
}

/// The world of the pipe fill of `request.rig` (`full_pipe`, `split_pipe`)
/// before its first step, for profiling the engine on a real rig
/// (`examples/segment_phase.rs`).
pub fn fill_world(request: &SimRequest) -> Result<demflow_dem::World, EngineError> {
    Ok(start_of(request)?.scene.world)
}

/// Runs `segment` of `request.rig` in the embedded engine.
pub fn run_segment(request: &SimRequest, segment: &Segment) -> Result<SegmentTiming, EngineError> {
    let rig = request.rig.as_str();
    segment.check(rig)?;
    let e = dem_err(rig);
    let started = Instant::now();
    let mut start = start_of(request)?;
    let world = &mut start.scene.world;
    let (before, window) = segment.steps(world.config().dt);
    world
        .run(&[StopCondition::Steps(before)], 0, |_| {
            std::ops::ControlFlow::Continue(())
        })
        .map_err(&e)?;
    if segment.phase == Phase::Lift {
        // The end of the fill node's procedure (`pipe::fill`) and the start
        // of the full pipe's (`pipe::run`): sleeve off, scrape, lift.
        world.remove_wall(start.sleeve).map_err(&e)?;
        let height = start.geometry.height;
        world.remove_bodies_where(|b| b.position.z > height);
        let v = Settings::resolve(rig, &request.settings)?.f64("lift_speed");
        world
            .set_wall_motion(
                pipe::PIPE,
                WallMotion::Linear {
                    velocity: Vec3::new(0.0, 0.0, v),
                },
            )
            .map_err(&e)?;
    }
    let prep_seconds = started.elapsed().as_secs_f64();
    let start_time = world.time();
    world.reset_counters();
    let t0 = Instant::now();
    world
        .run(&[StopCondition::Steps(window)], 0, |_| {
            std::ops::ControlFlow::Continue(())
        })
        .map_err(&e)?;
    let loop_seconds = t0.elapsed().as_secs_f64();
    let spheres = world.sphere_count() as u64;
    if spheres == 0 {
        return Err(failed(rig, "the segment has no particles"));
    }
    let c = world.counters();
    Ok(SegmentTiming {
        engine: "embedded".into(),
        threads: world.config().threads,
        loop_seconds,
        steps: window,
        spheres,
        sphere_steps_per_second: spheres as f64 * window as f64 / loop_seconds,
        start_time,
        dt: world.config().dt,
        prep_seconds,
        contacts: Some((c.pair_contacts, c.wall_contacts)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_checked() {
        let seg = |phase, from, sim_time| Segment {
            phase,
            from,
            sim_time,
        };
        assert!(seg(Phase::Fill, 0.0, 0.01).check("split_pipe").is_ok());
        assert!(seg(Phase::Lift, 0.1, 0.01).check("split_pipe").is_err());
        assert!(seg(Phase::Fill, 0.1, 0.01).check("full_pipe").is_err());
        assert!(seg(Phase::Dense, 0.1, 0.0).check("full_pipe").is_err());
        assert!(seg(Phase::Dense, -1.0, 0.1).check("full_pipe").is_err());
        assert!(seg(Phase::Fill, 0.0, 0.1).check("wall_shear").is_err());
        assert_eq!(Phase::parse("dense"), Ok(Phase::Dense));
        assert!(Phase::parse("shear").is_err());
        // 1 step before the window at least (LIGGGHTS inserts in its first).
        assert_eq!(seg(Phase::Fill, 0.0, 0.05).steps(1e-5), (1, 5000));
    }
}
