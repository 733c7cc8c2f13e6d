//! Rigs 3–5: the pipe fill and the full-pipe and split-pipe angles of
//! repose (appendices B.4, B.5, B.7).
//!
//! The pedestal (a disc) lies in z = 0, the pipe (axis z) stands on it up to
//! the rim. The fill inserts a loose column inside the pipe and a sleeve
//! above it, lets it settle into the pipe, removes the sleeve and scrapes
//! level with the rim (every clump whose centre lies above it is removed).
//! The full pipe lifts the pipe until its bottom clears the material; the
//! split pipe deletes it after a few steps. Material that falls off the
//! pedestal is removed.

use std::ops::ControlFlow;

use demflow_dem::{Vec3, Wall, WallId, WallMotion};
use demflow_engine_api::{EngineError, SimOutput, SimStats};
use demflow_measure::{HeapCentre, HeapConfig, Pedestal, repose_angle};
use serde_json::json;

use crate::common::{
    Footprint, Runner, Scene, Settle, base_details, dem_err, insert_column, sub_seed, write_final,
};
use crate::settings::Settings;
use crate::{RunCtx, failed};

/// Settings that determine the pipe fill (the fill node's key); full_pipe
/// and split_pipe declare them identically, so their fills are one node.
pub const FILL_SETTINGS: &[&str] = &[
    "scale",
    "dt_factor",
    "dt",
    "pipe_diameter_mm",
    "pipe_height_mm",
    "pedestal_diameter_mm",
    "pipe_segments",
    "fill_overfill",
    "fill_max_time",
    "fill_settle_ke_per_clump",
    "fill_params",
];

/// How the pipe leaves the heap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Removal {
    /// Lifted vertically (full pipe).
    Lift,
    /// Removed instantly (split pipe).
    Split,
}

pub(crate) const PIPE: WallId = WallId(1);

pub(crate) struct Geometry {
    pub(crate) radius: f64,
    pub(crate) height: f64,
    pub(crate) pedestal_radius: f64,
}

pub(crate) fn geometry(s: &Settings) -> Geometry {
    let k = 1e-3 * s.f64("scale");
    Geometry {
        radius: 0.5 * s.f64("pipe_diameter_mm") * k,
        height: s.f64("pipe_height_mm") * k,
        pedestal_radius: 0.5 * s.f64("pedestal_diameter_mm") * k,
    }
}

/// The pipe fill as it stands before it runs: pedestal (wall 0) and pipe
/// (wall 1), the loose column of clumps inside and the sleeve above the
/// rim that walls it in (what [`fill`] then settles, and what the rig
/// benchmark of `crate::bench` times).
pub(crate) struct FillStart {
    pub(crate) scene: Scene,
    pub(crate) sleeve: WallId,
    /// Clumps inserted.
    pub(crate) count: usize,
    pub(crate) geometry: Geometry,
}

/// Builds the pipe fill's start ([`FillStart`]).
pub(crate) fn fill_start(ctx: &RunCtx) -> Result<FillStart, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    if g.pedestal_radius <= g.radius {
        return Err(EngineError::InvalidSetting {
            rig: "split_pipe".into(),
            field: "pedestal_diameter_mm".into(),
            message: "the pedestal must be wider than the pipe".into(),
        });
    }
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    let segments = s.f64("pipe_segments") as usize;
    let pedestal = demflow_dem::mesh::disc(Vec3::zeros(), g.pedestal_radius, 2 * segments);
    scene
        .world
        .add_wall(Wall::mesh("pedestal", pedestal, scene.wall))
        .map_err(&e)?;
    let pipe = demflow_dem::mesh::cylinder(Vec3::zeros(), g.radius, g.height, segments, 1, false);
    scene
        .world
        .add_wall(Wall::mesh("pipe", pipe, scene.wall))
        .map_err(&e)?;
    let volume = std::f64::consts::PI * g.radius * g.radius * g.height;
    let count = (s.f64("fill_overfill") * 0.6 * volume / scene.clump_volume).ceil() as usize;
    // "Fill from 5 mm above": the loose column starts 5 mm above the pedestal.
    let z0 = (5e-3 * s.f64("scale")).max(0.1 * scene.clump_length);
    let top = insert_column(
        rig,
        &mut scene,
        Footprint::Circle {
            center: [0.0, 0.0],
            radius: g.radius,
        },
        z0,
        count,
        sub_seed(ctx.seed, 3),
    )?;
    let sleeve = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, g.height),
        g.radius,
        top + scene.clump_length - g.height,
        segments,
        1,
        false,
    );
    let sleeve = scene
        .world
        .add_wall(Wall::mesh("sleeve", sleeve, scene.wall))
        .map_err(&e)?;
    Ok(FillStart {
        scene,
        sleeve,
        count,
        geometry: g,
    })
}

/// The pipe fill.
pub fn fill(ctx: &RunCtx) -> Result<SimStats, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let FillStart {
        mut scene,
        sleeve: sleeve_id,
        count,
        geometry: g,
    } = fill_start(ctx)?;
    let max_time = s.f64("fill_max_time");
    let settle = Settle {
        ke_per_clump: s.f64("fill_settle_ke_per_clump"),
        min_duration: 0.05,
    };
    let mut runner = Runner::new(ctx, 1.2 * max_time)?;
    runner.kill_below = Some(-2.0 * scene.clump_length);
    runner.phase(&mut scene.world, "fill", max_time, Some(settle), 0, |_| {
        ControlFlow::Continue(())
    })?;
    scene.world.remove_wall(sleeve_id).map_err(&e)?;
    let scraped = scene.world.remove_bodies_where(|b| b.position.z > g.height);
    runner.phase(
        &mut scene.world,
        "settle_after_scrape",
        0.2 * max_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    let meta = json!({
        "fill": "pipe_fill", "inserted": count, "scraped": scraped, "clumps": scene.world.body_count(),
        "phases": runner.phases, "warnings": runner.warnings, "settings": s.to_json(),
    });
    scene.save(rig, ctx.out_dir, meta)?;
    Ok(runner.stats)
}

/// Runs the full pipe (lift) or the split pipe from the pipe fill.
pub fn run(ctx: &RunCtx, removal: Removal) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let fill_dir = ctx.fill_dir.ok_or_else(|| failed(rig, "no pipe fill"))?;
    let (mut scene, fill_meta) = Scene::restore(rig, fill_dir, &ctx.params, ctx.threads)?;
    let settle = Settle {
        ke_per_clump: s.f64("settle_ke_per_clump"),
        min_duration: 0.1,
    };
    let settle_time = s.f64("settle_time");
    let t0 = scene.world.time();
    let mut runner = match removal {
        Removal::Lift => Runner::new(
            ctx,
            t0 + (g.height / s.f64("lift_speed")).min(s.f64("lift_max_time")) + settle_time,
        )?,
        Removal::Split => Runner::new(ctx, t0 + s.f64("split_delay") + settle_time)?,
    };
    runner.kill_below = Some(-2.0 * scene.clump_length);
    let mut pipe_mesh = scene.world.wall_mesh(PIPE);
    match removal {
        Removal::Split => {
            runner.phase(
                &mut scene.world,
                "before_split",
                s.f64("split_delay"),
                None,
                0,
                |_| ControlFlow::Continue(()),
            )?;
            scene.world.remove_wall(PIPE).map_err(&e)?;
        }
        Removal::Lift => {
            let v = s.f64("lift_speed");
            scene
                .world
                .set_wall_motion(
                    PIPE,
                    WallMotion::Linear {
                        velocity: Vec3::new(0.0, 0.0, v),
                    },
                )
                .map_err(&e)?;
            let t_lift = scene.world.time();
            let mut clear = false;
            runner.phase_with(
                &mut scene.world,
                "lift",
                s.f64("lift_max_time"),
                None,
                0,
                &mut clear,
                |w, clear| {
                    // Clear once the pipe's bottom edge is above every sphere.
                    let bottom = v * (w.time() - t_lift);
                    let top = w
                        .spheres()
                        .map(|p| p.position.z + p.radius)
                        .fold(0.0, f64::max);
                    if bottom > top {
                        *clear = true;
                        ControlFlow::Break(())
                    } else {
                        ControlFlow::Continue(())
                    }
                },
            )?;
            if !clear {
                runner.warnings.push(format!(
                    "the pipe was not clear of the material after lift_max_time = {} s",
                    s.f64("lift_max_time")
                ));
            }
            pipe_mesh = scene.world.wall_mesh(PIPE);
            scene.world.remove_wall(PIPE).map_err(&e)?;
        }
    }
    runner.phase(
        &mut scene.world,
        "settle",
        settle_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    scene.remove_below(-0.01);

    let (pos, radii) = scene.sphere_arrays();
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.0, 0.0]),
        base_z: Some(0.0),
        pedestal: Some(Pedestal {
            centre: [0.0, 0.0],
            radius: g.pedestal_radius,
        }),
        sectors: s.f64("sectors") as usize,
        particle_size: Some(scene.clump_length),
        ..HeapConfig::default()
    };
    let heap = repose_angle(&pos, &radii, &cfg)
        .map_err(|m| failed(rig, format!("angle of repose: {m}")))?;
    let extra: Vec<(&str, demflow_dem::TriMesh)> =
        pipe_mesh.into_iter().map(|m| ("pipe_removed", m)).collect();
    let files = write_final(rig, &scene, ctx.out_dir, &extra)?;
    let mut details = base_details(&scene, &runner, s);
    details["heap"] = serde_json::to_value(&heap).expect("serialises");
    details["heap_warnings"] = json!(
        heap.warnings
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
    );
    details["fill"] = json!({"clumps": fill_meta["clumps"], "warnings": fill_meta["warnings"]});
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses: [("repose_angle".to_string(), heap.mean_deg)]
            .into_iter()
            .collect(),
        series: Default::default(),
        files,
        details,
    })
}
