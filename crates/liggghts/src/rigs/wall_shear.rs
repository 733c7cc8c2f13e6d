//! The wall-shear ring (rig 2) in LIGGGHTS.

use std::path::Path;

use demflow_dem::Vec3;
use demflow_engine_api::{EngineError, SimOutput};
use demflow_measure::{
    ShearSample, ShearWindow, ring_area, steady_stress, wall_friction_from_stresses,
};
use serde_json::{Value, json};

use crate::dump::read_table;
use crate::script::{PARTICLE_TYPE, WALL_TYPE, num};
use demflow_engine_api::SimStats;

use super::ctx::{Ctx, dump_err, failed};
use super::fills::fill_info;

pub(super) fn wall_shear(ctx: &Ctx, fill_dir: &Path) -> Result<SimOutput, EngineError> {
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
