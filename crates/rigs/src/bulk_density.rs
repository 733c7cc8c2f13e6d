//! Rig 1, bulk density cup (appendix B.1).
//!
//! The cup's rim lies at z = 0, its floor at z = −depth, its axis on z. Clumps
//! are poured at a steady rate from a vertical cylinder above the rim; the
//! cup overflows, settles, a vertical blade (lower edge at the rim) sweeps
//! along +x across the whole cup, and the rest settles. Clumps that fall past
//! the cup are removed.

use std::ops::ControlFlow;

use demflow_dem::{InsertionSpec, Region, Vec3, Wall, WallMotion};
use demflow_engine_api::{EngineError, SimOutput};
use demflow_measure::{Cylinder, bulk_density};
use serde_json::json;

use crate::common::{Runner, Scene, Settle, base_details, dem_err, sub_seed, write_final};
use crate::{RunCtx, failed};

/// Volume of B.1's clump (radii 1.5 mm and 0.5 mm, touching) [m³], the unit
/// in which `insert_rate` counts clumps.
pub fn b1_clump_volume() -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * (1.5e-3_f64.powi(3) + 0.5e-3_f64.powi(3))
}

/// Clumps per second of the pour, for clumps of `clump_volume` [m³]:
/// `insert_rate` (clumps of B.1's volume per second at scale 1) × scale³,
/// converted to the campaign's clumps by volume. The pour then delivers the
/// same volume per second, and lasts as long, whatever the particle model
/// (a ×2 clump pours an eighth as many per second). Both engines use this.
pub fn pour_rate(s: &crate::Settings, clump_volume: f64) -> f64 {
    s.f64("insert_rate") * s.f64("scale").powi(3) * b1_clump_volume() / clump_volume
}

/// Runs the rig.
pub fn run(ctx: &RunCtx) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    let scale = s.f64("scale");
    let container = s.str("container");
    let (d, depth, overfill) = match container {
        "large" => (
            s.f64("large_diameter_mm"),
            s.f64("large_depth_mm"),
            s.f64("large_overfill"),
        ),
        _ => (
            s.f64("small_diameter_mm"),
            s.f64("small_depth_mm"),
            s.f64("small_overfill"),
        ),
    };
    let (radius, depth) = (0.5 * d * 1e-3 * scale, depth * 1e-3 * scale);
    let segments = s.f64("cup_segments") as usize;
    let cup = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, -depth),
        radius,
        depth,
        segments,
        1,
        true,
    );
    scene
        .world
        .add_wall(Wall::mesh("cup", cup, scene.wall))
        .map_err(&e)?;

    // Pour: as many clumps as fill the cup `overfill` times at a packing
    // fraction of 0.6, at a rate that keeps B.1's pour time.
    let volume = std::f64::consts::PI * radius * radius * depth;
    let clump_volume = scene.clump_mass / ctx.params.rho_p;
    let count = (overfill * 0.6 * volume / clump_volume).ceil() as usize;
    let rate = pour_rate(s, clump_volume);
    let pour_time = count as f64 / rate;
    let region = Region::Cylinder {
        center: Vec3::zeros(),
        radius: (s.f64("pour_radius_mm") * 1e-3 * scale).max(1.2 * scene.clump_length),
        z_min: s.f64("pour_zmin_mm") * 1e-3 * scale,
        z_max: (s.f64("pour_zmax_mm") * 1e-3 * scale)
            .max(s.f64("pour_zmin_mm") * 1e-3 * scale + 3.0 * scene.clump_length),
    };
    let dt = scene.dt;
    let insert_every = ((0.01 / dt).round() as u64).max(1);
    scene
        .world
        .add_insertion(InsertionSpec {
            template: scene.template,
            region,
            count,
            rate: Some(rate),
            insert_every,
            velocity: Vec3::new(0.0, 0.0, -s.f64("pour_velocity")),
            seed: sub_seed(ctx.seed, 1),
            max_attempts: 1000,
        })
        .map_err(&e)?;

    let margin = 2.0 * scene.clump_length;
    let sweep = 2.0 * (radius + margin);
    let blade_speed = s.f64("blade_speed");
    let settle = Settle {
        ke_per_clump: s.f64("settle_ke_per_clump"),
        min_duration: 0.02,
    };
    let target =
        pour_time + s.f64("settle_time") + sweep / blade_speed + s.f64("final_settle_time");
    let mut runner = Runner::new(ctx, target)?;
    runner.kill_below = Some(-depth - 2.0 * scene.clump_length);
    // The time series tracks what the procedure is about: the mass whose
    // centre lies in the cup (the response, as it builds up and is
    // scraped), the top of the pile above the rim and the blade's edge.
    let (r2, cup_floor) = (radius * radius, -depth);
    runner.series.track("cup_mass_kg", move |w| {
        w.bodies()
            .filter(|b| {
                let p = b.position;
                p.x * p.x + p.y * p.y <= r2 && p.z >= cup_floor && p.z <= 0.0
            })
            .map(|b| b.mass)
            .sum()
    });
    runner.series.track("pile_top_m", |w| {
        w.spheres()
            .map(|p| p.position.z + p.radius)
            .fold(f64::NAN, f64::max)
    });
    let blade_start = -radius - margin;
    runner.series.track("blade_x_m", move |w| {
        w.live_walls()
            .into_iter()
            .find(|&id| w.wall_name(id) == Some("blade"))
            .and_then(|id| w.wall_displacement(id))
            .map_or(f64::NAN, |d| blade_start + d.x)
    });
    runner.phase(&mut scene.world, "pour", pour_time + 0.02, None, 0, |_| {
        ControlFlow::Continue(())
    })?;
    runner.phase(
        &mut scene.world,
        "settle",
        s.f64("settle_time"),
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;

    // The blade: a vertical plate across the cup (y), from the rim up past
    // the heap, starting beside the cup at −x and sweeping to +x.
    let top = scene
        .world
        .spheres()
        .map(|p| p.position.z + p.radius)
        .fold(0.0, f64::max)
        + scene.clump_length;
    let blade = demflow_dem::mesh::rectangle(
        Vec3::new(-radius - margin, -radius - margin, 0.0),
        Vec3::new(0.0, 2.0 * (radius + margin), 0.0),
        Vec3::new(0.0, 0.0, top),
        8,
        2,
    );
    let blade_id = scene
        .world
        .add_wall(
            Wall::mesh("blade", blade, scene.wall).with_motion(WallMotion::Linear {
                velocity: Vec3::new(blade_speed, 0.0, 0.0),
            }),
        )
        .map_err(&e)?;
    runner.phase(
        &mut scene.world,
        "scrape",
        sweep / blade_speed,
        None,
        0,
        |_| ControlFlow::Continue(()),
    )?;
    scene.world.remove_wall(blade_id).map_err(&e)?;
    // What the blade pushed over the rim falls past the cup.
    runner.phase(
        &mut scene.world,
        "final_settle",
        s.f64("final_settle_time"),
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    scene.remove_below(-depth - 2.0 * scene.clump_length);

    let (coms, masses) = scene.body_arrays();
    let cyl = Cylinder {
        centre: [0.0, 0.0],
        radius,
        z_min: -depth,
        z_max: 0.0,
    };
    let bd = bulk_density(&coms, &masses, &cyl)
        .map_err(|m| failed(rig, format!("bulk density: {m}")))?;
    let files = write_final(rig, &scene, ctx.out_dir, &[])?;
    let series = runner.write_series(ctx.out_dir, "time_series")?;
    let mut details = base_details(&scene, &runner, s);
    details["bulk_density"] = serde_json::to_value(&bd).expect("serialises");
    details["container"] =
        json!({"name": container, "radius": radius, "depth": depth, "volume": volume});
    details["poured"] = json!({"count": count, "rate": rate, "pour_time": pour_time});
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses: [("bulk_density".to_string(), bd.value)]
            .into_iter()
            .collect(),
        series,
        files,
        details,
    })
}
