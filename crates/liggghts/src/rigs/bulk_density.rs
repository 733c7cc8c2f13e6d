//! The bulk-density rig in LIGGGHTS.

use demflow_dem::Vec3;
use demflow_engine_api::{EngineError, SimOutput};
use demflow_measure::{Cylinder, bulk_density};
use serde_json::json;

use crate::dump::Dump;
use crate::script::{WALL_TYPE, num, prime_seed};
use demflow_engine_api::SimStats;

use super::ctx::{Ctx, dump_err, failed};

pub(super) fn bulk(ctx: &Ctx) -> Result<SimOutput, EngineError> {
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
