//! The split and full pipe rigs (rigs 3–5) in LIGGGHTS.

use std::path::Path;

use demflow_engine_api::{EngineError, SimOutput};
use demflow_measure::{HeapCentre, HeapConfig, Pedestal, repose_angle};
use serde_json::json;

use crate::dump::{Dump, phases_from_log};
use crate::script::{WALL_TYPE, num};
use demflow_engine_api::SimStats;

use super::ctx::{Ctx, dump_err, failed};
use super::fills::fill_info;

pub(super) fn pipe(ctx: &Ctx, fill_dir: &Path, lift: bool) -> Result<SimOutput, EngineError> {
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
