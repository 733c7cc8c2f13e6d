//! The rig-segment benchmark in LIGGGHTS (`demflow_rigs::bench`): the same
//! window of the same rig procedure as the embedded engine times, from this
//! backend's own fill script (`column_fill_start`), in one invocation for
//! `fill` and `dense` and two for `lift` (the scrape needs the clumps'
//! centres from a dump, as in the fill node).

use std::path::Path;
use std::time::Instant;

use demflow_engine_api::{EngineError, NoProgress, SimRequest};
use demflow_rigs::bench::{Phase, Segment, SegmentTiming, segment_params};

use super::ctx::{Ctx, delete_atoms, dump_err, failed};
use super::fills::{FillKind, above_rim, column_fill_start};
use crate::dump::Dump;
use crate::run::{Launcher, loop_lines};
use crate::script::{WALL_TYPE, num};

/// Runs `segment` of `request.rig` in LIGGGHTS (`launcher`; its inputs,
/// logs and meshes in `out_dir`) and times its window by LIGGGHTS's own
/// `Loop time` of the last run.
pub fn run_segment(
    launcher: &Launcher,
    request: &SimRequest,
    segment: &Segment,
    out_dir: &Path,
) -> Result<SegmentTiming, EngineError> {
    let rig = request.rig.as_str();
    segment.check(rig)?;
    let (settings, params) = segment_params(request)?;
    let ctx = Ctx::new(
        rig,
        settings,
        params,
        request.material_state,
        &request.particle,
        request.seed,
        launcher,
        out_dir,
        &NoProgress,
    )?;
    let started = Instant::now();
    let start = column_fill_start(&ctx, FillKind::Pipe)?;
    let (before, window) = segment.steps(ctx.dt);
    let mut s = start.script;
    s.cmd(format!("run {before}"));
    // Steps before the window: the lift's restart takes one more (`run 1`).
    let (log, before_steps) = match segment.phase {
        Phase::Fill | Phase::Dense => {
            s.cmd(format!("run {window}"));
            (ctx.run("segment", &s)?, before)
        }
        Phase::Lift => {
            s.write_dump("before_lift.dump");
            s.cmd("write_restart before_lift.restart");
            ctx.run("segment_prep", &s)?;
            let dump = Dump::read(&out_dir.join("before_lift.dump")).map_err(dump_err(rig))?;
            let (ids, _) = above_rim(&dump, start.height);
            let mut s = ctx.restarted_from(
                &format!("{rig} (lift segment)"),
                &out_dir.join("before_lift.restart"),
            )?;
            let m = ctx.model();
            s.mesh(&start.cf, &start.floor_file, WALL_TYPE, false).mesh(
                &start.cw,
                &start.wall_file,
                WALL_TYPE,
                false,
            );
            s.walls(m, &[&start.cf, &start.cw]);
            s.dynamics(ctx.dt, ctx.spheres.len());
            // LIGGGHTS 3.8 refuses delete_atoms after read_restart before a run.
            s.cmd("run 1");
            delete_atoms(&mut s, &ids);
            s.cmd(format!(
                "fix mvpipe all move/mesh mesh {} linear 0. 0. {}",
                start.cw,
                num(ctx.s("lift_speed"))
            ));
            s.cmd(format!("run {window}"));
            (ctx.run("segment", &s)?, before + 1)
        }
    };
    let total = started.elapsed().as_secs_f64();
    let last = loop_lines(&log.log)
        .last()
        .filter(|l| l.steps == window)
        .ok_or_else(|| {
            failed(
                rig,
                format!(
                    "the segment's log in {} has no `Loop time` line for its {window} steps",
                    out_dir.display()
                ),
            )
        })?;
    Ok(SegmentTiming {
        engine: "liggghts".into(),
        threads: last.procs,
        loop_seconds: last.seconds,
        steps: window,
        spheres: last.atoms,
        sphere_steps_per_second: last.atoms as f64 * window as f64 / last.seconds,
        start_time: before_steps as f64 * ctx.dt,
        dt: ctx.dt,
        prep_seconds: (total - last.seconds).max(0.0),
        contacts: None,
    })
}
