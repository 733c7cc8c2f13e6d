//! The pipe and ring fills in LIGGGHTS (two invocations: settle, then
//! scrape by atom id and settle), and what a run restarting from a fill
//! reads back.

use std::path::{Path, PathBuf};

use demflow_dem::Vec3;
use demflow_engine_api::EngineError;
use serde_json::{Value, json};

use crate::dump::{Dump, phases_from_log};
use crate::script::{Script, WALL_TYPE, num, prime_seed};

use super::ctx::{Ctx, delete_atoms, dump_err, failed, read_meta, write_meta};

#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum FillKind {
    /// Pipe on a pedestal (rigs 3–5).
    Pipe,
    /// Shear ring on the liner (rig 2).
    Ring,
}

/// The pipe or ring fill's script up to its first run: box, meshes, walls,
/// dynamics and the insertion of the loose column (the embedded
/// `pipe::fill_start`), with what the rest of the fill needs to know.
pub(super) struct ColumnStart {
    pub(super) script: Script,
    /// Rim height.
    pub(super) height: f64,
    pub(super) radius: f64,
    pub(super) floor_half: f64,
    pub(super) kill: f64,
    pub(super) count: usize,
    pub(super) floor_file: String,
    pub(super) wall_file: String,
    /// Mesh ids of the floor and the container wall.
    pub(super) cf: String,
    pub(super) cw: String,
}

pub(super) fn column_fill_start(ctx: &Ctx, kind: FillKind) -> Result<ColumnStart, EngineError> {
    let rig = ctx.rig;
    let scale = ctx.s("scale");
    let l = ctx.clump_length;
    let (radius, height, segments, floor, floor_half, z0, kill, salt) = match kind {
        FillKind::Pipe => {
            let r = 0.5 * ctx.s("pipe_diameter_mm") * 1e-3 * scale;
            let pr = 0.5 * ctx.s("pedestal_diameter_mm") * 1e-3 * scale;
            if pr <= r {
                return Err(EngineError::InvalidSetting {
                    rig: "split_pipe".into(),
                    field: "pedestal_diameter_mm".into(),
                    message: "the pedestal must be wider than the pipe".into(),
                });
            }
            let segs = ctx.s("pipe_segments") as usize;
            (
                r,
                ctx.s("pipe_height_mm") * 1e-3 * scale,
                segs,
                demflow_dem::mesh::disc(Vec3::zeros(), pr, 2 * segs),
                pr,
                (5e-3 * scale).max(0.1 * l),
                -2.0 * l,
                3,
            )
        }
        FillKind::Ring => {
            let r = 0.5 * ctx.s("ring_diameter_mm") * 1e-3 * scale;
            let half = r + ctx.s("liner_margin_mm") * 1e-3 * scale;
            let liner = demflow_dem::mesh::rectangle(
                Vec3::new(-half, -half, 0.0),
                Vec3::new(2.0 * half, 0.0, 0.0),
                Vec3::new(0.0, 2.0 * half, 0.0),
                4,
                4,
            );
            // The embedded ring fill removes nothing that falls: the liner is
            // wider than the ring, so a floor a little below it is the same.
            (
                r,
                ctx.s("ring_depth_mm") * 1e-3 * scale,
                ctx.s("ring_segments") as usize,
                liner,
                half,
                0.1 * l,
                -2.0 * l,
                2,
            )
        }
    };
    let (floor_name, wall_name) = match kind {
        FillKind::Pipe => ("pedestal", "pipe"),
        FillKind::Ring => ("liner", "ring"),
    };
    let floor_file = ctx.stl(floor_name, &floor)?;
    let wall = demflow_dem::mesh::cylinder(Vec3::zeros(), radius, height, segments, 1, false);
    let wall_file = ctx.stl(wall_name, &wall)?;
    let volume = std::f64::consts::PI * radius * radius * height;
    let count = (ctx.s("fill_overfill") * 0.6 * volume / ctx.clump_volume).ceil() as usize;
    // The loose column of the embedded `insert_column`: a fifth of its volume.
    let r_col = radius - 0.3 * l;
    let area = std::f64::consts::PI * r_col * r_col;
    if r_col.is_nan() || r_col <= 0.0 {
        return Err(failed(rig, "the fill column is narrower than a clump"));
    }
    let top = z0 + count as f64 * ctx.clump_volume / (0.2 * area) + l;
    let sleeve = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, height),
        radius,
        top + l - height,
        segments,
        1,
        false,
    );
    let sleeve_file = ctx.stl("sleeve", &sleeve)?;
    // Room for the liner's shear travel (a few mm) beyond the floor mesh.
    let half = floor_half + 2.0 * l + 0.01;
    let mut s = ctx.fresh(
        &format!("{rig} (fill)"),
        [-half, -half, kill],
        [half, half, top + 3.0 * l],
    );
    let m = ctx.model();
    let (cf, cw) = (format!("cad_{floor_name}"), format!("cad_{wall_name}"));
    s.mesh(&cf, &floor_file, WALL_TYPE, kind == FillKind::Ring)
        .mesh(&cw, &wall_file, WALL_TYPE, false)
        .mesh("cad_sleeve", &sleeve_file, WALL_TYPE, false);
    s.walls(m, &[&cf, &cw, "cad_sleeve"]);
    s.dynamics(ctx.dt, ctx.spheres.len());
    s.cmd(format!(
        "region column cylinder z 0 0 {} {} {} units box",
        num(r_col),
        num(z0),
        num(top)
    ));
    s.cmd(format!(
        "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. insert_every once overlapcheck yes all_in yes particles_in_region {count} region column ntry_mc 100000",
        prime_seed(ctx.seed, salt)
    ));
    Ok(ColumnStart {
        script: s,
        height,
        radius,
        floor_half,
        kill,
        count,
        floor_file,
        wall_file,
        cf,
        cw,
    })
}

/// The pipe or ring fill: a loose column inside the container and a sleeve
/// above it settles in, the sleeve goes, the fill is scraped level with the
/// rim and settles again (the embedded `pipe::fill` / `wall_shear::fill`).
pub(super) fn column_fill(ctx: &Ctx, kind: FillKind) -> Result<(), EngineError> {
    let rig = ctx.rig;
    let l = ctx.clump_length;
    let ColumnStart {
        script: mut s,
        height,
        radius,
        floor_half,
        kill,
        count,
        floor_file,
        wall_file,
        cf,
        cw,
    } = column_fill_start(ctx, kind)?;
    let m = ctx.model();
    let max_time = ctx.s("fill_max_time");
    let ke = ctx.s("fill_settle_ke_per_clump");
    s.settle("fill", max_time, 0.05, ke, ctx.dt);
    s.write_dump("settled.dump");
    s.cmd("write_restart settled.restart");
    ctx.report("fill", 0.0, 1.2 * max_time);
    let log1 = ctx.run("fill", &s)?;
    // The scrape, exactly as the embedded fill does it: every clump whose
    // centre of mass lies above the rim goes. LIGGGHTS cannot select clumps
    // by their centre of mass, so this run's ids come from the dump.
    let settled = Dump::read(&ctx.out_dir.join("settled.dump")).map_err(dump_err(rig))?;
    let (ids, scraped) = above_rim(&settled, height);
    let mut s = ctx.restarted_from(
        &format!("{rig} (scrape)"),
        &ctx.out_dir.join("settled.restart"),
    )?;
    s.mesh(&cf, &floor_file, WALL_TYPE, kind == FillKind::Ring)
        .mesh(&cw, &wall_file, WALL_TYPE, false);
    s.walls(m, &[&cf, &cw]);
    s.dynamics(ctx.dt, ctx.spheres.len());
    // LIGGGHTS 3.8 refuses delete_atoms after read_restart before a run.
    s.cmd("run 1");
    delete_atoms(&mut s, &ids);
    s.settle("settle_after_scrape", 0.2 * max_time, 0.05, ke, ctx.dt);
    s.write_dump("fill.dump");
    s.cmd("write_restart fill.restart");
    let mut log = ctx.run("scrape", &s)?;
    log.log = format!("{}{}", log1.log, log.log);
    log.wall_seconds += log1.wall_seconds;
    let dump = Dump::read(&ctx.out_dir.join("fill.dump")).map_err(dump_err(rig))?;
    let clumps = dump.bodies().len();
    let top_sphere = dump
        .spheres
        .iter()
        .map(|x| x.position[2] + x.radius)
        .fold(0.0, f64::max);
    let meta = json!({
        "fill": rig, "engine": "liggghts", "inserted": count, "scraped": scraped, "clumps": clumps, "top": top_sphere,
        "meshes": {"floor": floor_file, "wall": wall_file, "floor_mesh": cf, "wall_mesh": cw},
        "geometry": {"radius": radius, "height": height, "floor_half": floor_half, "kill": kill},
        "phases": phases_from_log(&log.log), "liggghts_wall_seconds": log.wall_seconds,
        "scene": {"dt": ctx.dt, "clump_length": l, "r_max": ctx.r_max},
        "settings": ctx.settings.to_json(),
    });
    write_meta(rig, ctx.out_dir, &meta)
}

/// The atom ids of the clumps whose centre of mass lies above `height`
/// (sorted), and how many clumps that is: the scrape of the fills.
pub(super) fn above_rim(dump: &Dump, height: f64) -> (Vec<u64>, usize) {
    let above: std::collections::BTreeSet<i64> = dump
        .bodies()
        .into_iter()
        .filter(|b| b.com[2] > height)
        .map(|b| b.id)
        .collect();
    let mut ids: Vec<u64> = dump
        .spheres
        .iter()
        .filter(|x| above.contains(&x.body))
        .map(|x| x.id)
        .collect();
    ids.sort_unstable();
    (ids, above.len())
}

/// The fill's meshes, box and timestep, for a run that restarts from it.
pub(super) struct FillInfo {
    pub(super) meta: Value,
    pub(super) floor_file: PathBuf,
    pub(super) wall_file: PathBuf,
    pub(super) floor_mesh: String,
    pub(super) wall_mesh: String,
    pub(super) dt: f64,
}

pub(super) fn fill_info(ctx: &Ctx, fill_dir: &Path) -> Result<FillInfo, EngineError> {
    let meta = read_meta(ctx.rig, fill_dir)?;
    let str_of = |k: &str| {
        meta["meshes"][k]
            .as_str()
            .map(str::to_string)
            .ok_or_else(|| failed(ctx.rig, format!("fill.json lacks meshes.{k}")))
    };
    let dt = meta["scene"]["dt"]
        .as_f64()
        .ok_or_else(|| failed(ctx.rig, "fill.json lacks scene.dt"))?;
    Ok(FillInfo {
        floor_file: fill_dir.join(str_of("floor")?),
        wall_file: fill_dir.join(str_of("wall")?),
        floor_mesh: str_of("floor_mesh")?,
        wall_mesh: str_of("wall_mesh")?,
        dt,
        meta,
    })
}
