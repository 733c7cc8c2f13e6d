//! Rig 6, the double cell (appendix B.3).
//!
//! Two perspex chambers in a slab (x across, z up, y the depth): the lower
//! one from z = 0 to its height, the upper one standing on it, with a gate
//! in the middle of the upper floor. The fill (a cached state) fills the
//! upper cell and levels it at the fill height; the run removes the gate and
//! lets the material drain into the lower cell and settle. Responses: the
//! drained angle either side of the gate in the upper cell and the poured
//! angle of the heap in the lower cell (demflow-measure double_cell_angles).

use std::ops::ControlFlow;

use demflow_dem::{TriMesh, Vec3, Wall, WallId};
use demflow_engine_api::{EngineError, SimOutput, SimStats};
use demflow_measure::{DoubleCellLayout, PlanarConfig, PlanarRegion, double_cell_angles};
use serde_json::json;

use crate::common::{
    Footprint, Runner, Scene, Settle, add_sleeve_if_overfull, base_details, dem_err, insert_column,
    sub_seed, write_final,
};
use crate::{RunCtx, Settings, failed};

/// Settings that determine the double-cell fill (the fill node's key).
pub const FILL_SETTINGS: &[&str] = &[
    "scale",
    "dt_factor",
    "dt",
    "upper_width_mm",
    "lower_width_mm",
    "upper_height_mm",
    "lower_height_mm",
    "depth_mm",
    "gate_width_mm",
    "fill_height_mm",
    "fill_overfill",
    "fill_max_time",
    "fill_settle_ke_per_clump",
    "fill_params",
];

const GATE: WallId = WallId(2);

/// Double-cell dimensions [m] from the rig settings (shared with the
/// LIGGGHTS backend, which builds the same cell).
pub struct Geometry {
    /// Width of the upper cell.
    pub upper_w: f64,
    /// Width of the lower cell.
    pub lower_w: f64,
    /// Height of the upper cell.
    pub upper_h: f64,
    /// Height of the lower cell.
    pub lower_h: f64,
    /// Depth (y extent) of both cells.
    pub depth: f64,
    /// Width of the gate in the upper cell's floor.
    pub gate: f64,
    /// Fill height of the upper cell.
    pub fill_h: f64,
}

/// The cell's dimensions from resolved double-cell settings.
pub fn geometry(s: &Settings) -> Geometry {
    let k = 1e-3 * s.f64("scale");
    Geometry {
        upper_w: s.f64("upper_width_mm") * k,
        lower_w: s.f64("lower_width_mm") * k,
        upper_h: s.f64("upper_height_mm") * k,
        lower_h: s.f64("lower_height_mm") * k,
        depth: s.f64("depth_mm") * k,
        gate: s.f64("gate_width_mm") * k,
        fill_h: s.f64("fill_height_mm") * k,
    }
}

/// A vertical rectangle in the x–z plane at `y` from (x0, z0) to (x1, z1).
fn xz_rect(x0: f64, x1: f64, z0: f64, z1: f64, y: f64) -> TriMesh {
    demflow_dem::mesh::rectangle(
        Vec3::new(x0, y, z0),
        Vec3::new(x1 - x0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, z1 - z0),
        4,
        2,
    )
}

/// A vertical rectangle in the y–z plane at `x`.
fn yz_rect(y0: f64, y1: f64, z0: f64, z1: f64, x: f64) -> TriMesh {
    demflow_dem::mesh::rectangle(
        Vec3::new(x, y0, z0),
        Vec3::new(0.0, y1 - y0, 0.0),
        Vec3::new(0.0, 0.0, z1 - z0),
        1,
        2,
    )
}

/// A horizontal rectangle at `z` over x ∈ [x0, x1], y ∈ [y0, y1].
fn xy_rect(x0: f64, x1: f64, y0: f64, y1: f64, z: f64) -> TriMesh {
    demflow_dem::mesh::rectangle(
        Vec3::new(x0, y0, z),
        Vec3::new(x1 - x0, 0.0, 0.0),
        Vec3::new(0.0, y1 - y0, 0.0),
        4,
        1,
    )
}

/// Lower cell (walls 0), upper cell with its gated floor (1), gate (2).
pub fn meshes(g: &Geometry) -> (TriMesh, TriMesh, TriMesh) {
    let (hy, zl, zu) = (0.5 * g.depth, g.lower_h, g.lower_h + g.upper_h);
    let (lw, uw, hg) = (0.5 * g.lower_w, 0.5 * g.upper_w, 0.5 * g.gate);
    let mut lower = xy_rect(-lw, lw, -hy, hy, 0.0);
    for m in [
        xz_rect(-lw, lw, 0.0, zl, -hy),
        xz_rect(-lw, lw, 0.0, zl, hy),
        yz_rect(-hy, hy, 0.0, zl, -lw),
        yz_rect(-hy, hy, 0.0, zl, lw),
    ] {
        lower.merge(&m);
    }
    let mut upper = xy_rect(-uw, -hg, -hy, hy, zl);
    for m in [
        xy_rect(hg, uw, -hy, hy, zl),
        xz_rect(-uw, uw, zl, zu, -hy),
        xz_rect(-uw, uw, zl, zu, hy),
        yz_rect(-hy, hy, zl, zu, -uw),
        yz_rect(-hy, hy, zl, zu, uw),
    ] {
        upper.merge(&m);
    }
    let gate = xy_rect(-hg - 1e-4, hg + 1e-4, -hy, hy, zl);
    (lower, upper, gate)
}

/// The double-cell fill: the upper cell filled and levelled at the fill height.
pub fn fill(ctx: &RunCtx) -> Result<SimStats, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    let (lower, upper, gate) = meshes(&g);
    scene
        .world
        .add_wall(Wall::mesh("lower_cell", lower, scene.wall))
        .map_err(&e)?;
    scene
        .world
        .add_wall(Wall::mesh("upper_cell", upper, scene.wall))
        .map_err(&e)?;
    scene
        .world
        .add_wall(Wall::mesh("gate", gate, scene.wall))
        .map_err(&e)?;
    let volume = g.upper_w * g.depth * g.fill_h;
    let count = (s.f64("fill_overfill") * 0.6 * volume / scene.clump_volume).ceil() as usize;
    let (uw, hy) = (0.5 * g.upper_w, 0.5 * g.depth);
    let z0 = g.lower_h + 0.1 * scene.clump_length;
    let top = insert_column(
        rig,
        &mut scene,
        Footprint::Rect {
            min: [-uw, -hy],
            max: [uw, hy],
        },
        z0,
        count,
        sub_seed(ctx.seed, 4),
    )?;
    // A loose column taller than the cell gets a sleeve, as above the pipe.
    let cell_top = g.lower_h + g.upper_h;
    let sleeve_id = add_sleeve_if_overfull(rig, &mut scene, g.upper_w, g.depth, cell_top, top)?;
    let max_time = s.f64("fill_max_time");
    let settle = Settle {
        ke_per_clump: s.f64("fill_settle_ke_per_clump"),
        min_duration: 0.05,
    };
    let mut runner = Runner::new(ctx, 1.2 * max_time)?;
    runner.phase(&mut scene.world, "fill", max_time, Some(settle), 0, |_| {
        ControlFlow::Continue(())
    })?;
    if let Some(id) = sleeve_id {
        scene.world.remove_wall(id).map_err(&e)?;
    }
    // Level at the fill height.
    let level = g.lower_h + g.fill_h;
    let removed = scene.world.remove_bodies_where(|b| b.position.z > level);
    runner.phase(
        &mut scene.world,
        "settle_after_levelling",
        0.2 * max_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    let meta = json!({
        "fill": "double_cell_fill", "inserted": count, "levelled_off": removed, "clumps": scene.world.body_count(),
        "phases": runner.phases, "warnings": runner.warnings, "settings": s.to_json(),
    });
    // The fill's own record (collapse of the loose column, settling).
    runner.write_series(ctx.out_dir, "fill_series")?;
    scene.save(rig, ctx.out_dir, meta)?;
    Ok(runner.stats)
}

/// Opens the gate and measures the drained and poured angles.
pub fn run(ctx: &RunCtx) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let fill_dir = ctx
        .fill_dir
        .ok_or_else(|| failed(rig, "no double-cell fill"))?;
    let (mut scene, fill_meta) = Scene::restore(rig, fill_dir, &ctx.params, ctx.threads)?;
    let settle_time = s.f64("settle_time");
    let mut runner = Runner::new(ctx, scene.world.time() + settle_time)?;
    runner.kill_below = Some(-0.05);
    let gate_mesh = scene.world.wall_mesh(GATE);
    scene.world.remove_wall(GATE).map_err(&e)?;
    let settle = Settle {
        ke_per_clump: s.f64("settle_ke_per_clump"),
        min_duration: 0.2,
    };
    // The series tracks the drainage: mass left in the upper cell and
    // mass arrived in the lower one (centres of mass in each chamber).
    let (zl, uw, lw) = (g.lower_h, 0.5 * g.upper_w, 0.5 * g.lower_w);
    runner.series.track("upper_cell_mass_kg", move |w| {
        w.bodies()
            .filter(|b| b.position.z >= zl && b.position.x.abs() <= uw)
            .map(|b| b.mass)
            .sum()
    });
    runner.series.track("lower_cell_mass_kg", move |w| {
        w.bodies()
            .filter(|b| b.position.z >= 0.0 && b.position.z < zl && b.position.x.abs() <= lw)
            .map(|b| b.mass)
            .sum()
    });
    runner.phase(
        &mut scene.world,
        "drain",
        settle_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;

    let (pos, radii) = scene.sphere_arrays();
    let r = scene.r_max;
    let layout = DoubleCellLayout {
        gate_x: 0.0,
        gate_width: g.gate,
        upper: PlanarRegion {
            x_min: -0.5 * g.upper_w,
            x_max: 0.5 * g.upper_w,
            z_min: g.lower_h,
            z_max: g.lower_h + g.upper_h,
            y_range: None,
        },
        upper_floor_z: g.lower_h,
        lower: PlanarRegion {
            x_min: -0.5 * g.lower_w,
            x_max: 0.5 * g.lower_w,
            z_min: 0.0,
            z_max: g.lower_h - 2.0 * r,
            y_range: None,
        },
        lower_floor_z: 0.0,
    };
    let mut cfg = PlanarConfig {
        particle_size: Some(scene.clump_length),
        ..PlanarConfig::default()
    };
    let cell = s.f64("surface_cell_mm") * 1e-3;
    if cell > 0.0 {
        cfg.surface.cell_size = Some(cell);
    }
    cfg.surface.min_points = s.f64("surface_min_points") as usize;
    let angles = double_cell_angles(&pos, &radii, &layout, &cfg)
        .map_err(|m| failed(rig, format!("double cell angles: {m}")))?;
    let extra: Vec<(&str, TriMesh)> = gate_mesh.into_iter().map(|m| ("gate_removed", m)).collect();
    let files = write_final(rig, &scene, ctx.out_dir, &extra)?;
    let series = runner.write_series(ctx.out_dir, "time_series")?;
    let mut details = base_details(&scene, &runner, s);
    details["angles"] = serde_json::to_value(&angles).expect("serialises");
    details["angle_warnings"] = json!(
        angles
            .warnings
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
    );
    details["fill"] = json!({"clumps": fill_meta["clumps"], "warnings": fill_meta["warnings"]});
    let mut responses = std::collections::BTreeMap::new();
    if angles.drained_mean_deg.is_finite() {
        responses.insert("drained_angle".to_string(), angles.drained_mean_deg);
    }
    if angles.poured_mean_deg.is_finite() {
        responses.insert("poured_angle".to_string(), angles.poured_mean_deg);
    }
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses,
        series,
        files,
        details,
    })
}
