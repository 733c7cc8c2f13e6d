//! Rig 2, Jenike wall shear tester (appendix B.2).
//!
//! The liner plate lies in z = 0, the ring (axis z, fixed) stands on it from
//! z = 0 to the rim. The ring fill (a cached state) is the ring filled to
//! overflowing and scraped level. For each load, the run restores the fill,
//! places a lid of particle material just above the sample, servo-controls
//! it to press with the load, and then moves the liner along +x; the force
//! the particles exert on the liner gives the normal (z) and shear (x)
//! force per displacement sample.

use std::ops::ControlFlow;

use demflow_dem::{ServoSpec, Vec3, Wall, WallId, WallMotion, WorldState};
use demflow_engine_api::{EngineError, SimOutput, SimStats};
use demflow_measure::{
    BodySample, FailureMode, LinerContact, ShearSample, ShearWindow, SlipAccumulator, ring_area,
    steady_stress, wall_friction_from_stresses,
};
use serde_json::json;

use crate::common::{
    Footprint, Runner, Scene, Settle, base_details, dem_err, insert_column, sub_seed, write_csv,
    write_final,
};
use crate::resume::ExactRows;
use crate::settings::Settings;
use crate::{RunCtx, failed};

/// Settings that determine the ring fill (the fill node's key).
pub const FILL_SETTINGS: &[&str] = &[
    "scale",
    "dt_factor",
    "dt",
    "ring_diameter_mm",
    "ring_depth_mm",
    "liner_margin_mm",
    "ring_segments",
    "fill_overfill",
    "fill_max_time",
    "fill_settle_ke_per_clump",
    "fill_params",
];

pub(crate) struct Geometry {
    pub(crate) radius: f64,
    pub(crate) depth: f64,
}

pub(crate) fn geometry(s: &Settings) -> Geometry {
    let scale = s.f64("scale");
    Geometry {
        radius: 0.5 * s.f64("ring_diameter_mm") * 1e-3 * scale,
        depth: s.f64("ring_depth_mm") * 1e-3 * scale,
    }
}

/// The ring fill: ring and liner, filled to overflowing, settled, scraped level.
pub fn fill(ctx: &RunCtx) -> Result<SimStats, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    let margin = s.f64("liner_margin_mm") * 1e-3 * s.f64("scale");
    let half = g.radius + margin;
    let liner = demflow_dem::mesh::rectangle(
        Vec3::new(-half, -half, 0.0),
        Vec3::new(2.0 * half, 0.0, 0.0),
        Vec3::new(0.0, 2.0 * half, 0.0),
        4,
        4,
    );
    scene
        .world
        .add_wall(Wall::mesh("liner", liner, scene.wall))
        .map_err(&e)?;
    let segments = s.f64("ring_segments") as usize;
    let ring = demflow_dem::mesh::cylinder(Vec3::zeros(), g.radius, g.depth, segments, 1, false);
    scene
        .world
        .add_wall(Wall::mesh("ring", ring, scene.wall))
        .map_err(&e)?;
    let volume = std::f64::consts::PI * g.radius * g.radius * g.depth;
    let count = (s.f64("fill_overfill") * 0.6 * volume / scene.clump_volume).ceil() as usize;
    let z0 = 0.1 * scene.clump_length;
    let top = insert_column(
        rig,
        &mut scene,
        Footprint::Circle {
            center: [0.0, 0.0],
            radius: g.radius,
        },
        z0,
        count,
        sub_seed(ctx.seed, 2),
    )?;
    let sleeve = demflow_dem::mesh::cylinder(
        Vec3::new(0.0, 0.0, g.depth),
        g.radius,
        top + scene.clump_length - g.depth,
        segments,
        1,
        false,
    );
    let sleeve_id = scene
        .world
        .add_wall(Wall::mesh("sleeve", sleeve, scene.wall))
        .map_err(&e)?;
    let max_time = s.f64("fill_max_time");
    let settle = Settle {
        ke_per_clump: s.f64("fill_settle_ke_per_clump"),
        min_duration: 0.05,
    };
    let mut runner = Runner::new(ctx, max_time * 1.2)?;
    runner.phase(&mut scene.world, "fill", max_time, Some(settle), 0, |_| {
        ControlFlow::Continue(())
    })?;
    // Scrape level with the rim: remove every clump whose centre lies above it.
    scene.world.remove_wall(sleeve_id).map_err(&e)?;
    let scraped = scene.world.remove_bodies_where(|b| b.position.z > g.depth);
    runner.phase(
        &mut scene.world,
        "settle_after_scrape",
        0.2 * max_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    let meta = json!({
        "fill": "ring_fill", "inserted": count, "scraped": scraped,
        "phases": runner.phases, "warnings": runner.warnings, "settings": s.to_json(),
    });
    scene.save(rig, ctx.out_dir, meta)?;
    Ok(runner.stats)
}

/// Runs the four loads from the ring fill.
pub fn run(ctx: &RunCtx) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let fill_dir = ctx.fill_dir.ok_or_else(|| failed(rig, "no ring fill"))?;
    let (scene0, _meta) = Scene::restore(rig, fill_dir, &ctx.params, ctx.threads)?;
    let scale = s.f64("scale");
    let area = ring_area(2.0 * g.radius);
    let window = ShearWindow {
        from: s.f64("window_from_mm") * 1e-3,
        to: s.f64("window_to_mm") * 1e-3,
    };
    let shear_to = window.to + s.f64("shear_extra_mm") * 1e-3;
    let speed = s.f64("shear_speed");
    let compress = s.f64("compress_time");
    // Two loads: the lightest and the heaviest (a straight wall yield locus
    // is fixed by its ends); three: the first three.
    let picks: &[usize] = match s.f64("load_count") as usize {
        2 => &[1, 4],
        3 => &[1, 2, 3],
        _ => &[1, 2, 3, 4],
    };
    let loads: Vec<f64> = picks
        .iter()
        .map(|k| s.f64(&format!("load_{k}_N")) * scale * scale)
        .collect();
    let mut runner = Runner::new(
        ctx,
        scene0.world.time() + loads.len() as f64 * (compress + shear_to / speed),
    )?;
    let mut per_load = Vec::new();
    let mut slips = Vec::new();
    let mut rows = ExactRows::default();
    let mut scene = scene0;
    let liner = WallId(0);
    // The lid's material: the particle's (B.2), or a rougher lid material
    // when `lid_friction` is set (≥ 0), with the particle's elasticity.
    let lid_mu = s.f64("lid_friction");
    let lid_material = if lid_mu >= 0.0 {
        let m = scene
            .world
            .add_material(demflow_dem::Material {
                name: "lid".into(),
                young: ctx.params.e_particle,
                poisson: ctx.params.nu_particle,
            })
            .map_err(&e)?;
        let mut it = ctx.params.pp();
        it.friction = lid_mu;
        it.rolling_friction = it.rolling_friction.max(s.f64("lid_rolling_friction"));
        it.cohesion_energy_density = 0.0;
        scene
            .world
            .set_interaction(scene.particle, m, it)
            .map_err(&e)?;
        scene
            .world
            .set_interaction(scene.wall, m, ctx.params.pw())
            .map_err(&e)?;
        scene
            .world
            .set_interaction(m, m, ctx.params.pp())
            .map_err(&e)?;
        m
    } else {
        scene.particle
    };
    let start: WorldState = scene.world.save_state();
    for (k, &load) in loads.iter().enumerate() {
        scene.world.load_state(start.clone()).map_err(&e)?;
        scene.set_params(rig, &ctx.params)?;
        // The lid: a disc of particle material (B.2: a rough lid gripping
        // the sample), a little narrower than the ring so that it never
        // touches it, placed just above the highest sphere.
        let top = scene
            .world
            .spheres()
            .map(|p| p.position.z + p.radius)
            .fold(0.0, f64::max);
        let r_min = scene
            .world
            .sphere_radii()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let lid = demflow_dem::mesh::disc(
            Vec3::new(0.0, 0.0, top + s.f64("lid_gap_mm") * 1e-3 * scale),
            g.radius - 0.5 * r_min,
            48,
        );
        let cfg = scene.world.config().clone();
        let v_max = s.f64("servo_v_max").min(0.9 * cfg.skin / (2.0 * cfg.dt));
        let lid_id = scene
            .world
            .add_wall(
                Wall::mesh("lid", lid, lid_material)
                    .with_motion(WallMotion::Servo(ServoSpec::new(Vec3::z(), -load, v_max))),
            )
            .map_err(&e)?;
        runner.phase(&mut scene.world, "compress", compress, None, 0, |_| {
            ControlFlow::Continue(())
        })?;
        let t_shear = scene.world.time();
        scene
            .world
            .set_wall_motion(
                liner,
                WallMotion::Linear {
                    velocity: Vec3::new(speed, 0.0, 0.0),
                },
            )
            .map_err(&e)?;
        let every = ((s.f64("sample_every_mm") * 1e-3 / speed / scene.dt).round() as u64).max(1);
        // The observer's record: this load's samples, the CSV rows of all
        // loads so far (a resumed run continues both) and the slip
        // diagnostic of the steady window (issue 19: where the sample
        // fails), from the liner contacts and the bodies' velocities along
        // the liner's motion, binned in layers one clump length thick
        // above the liner (z = 0; the ring holds the sample, so velocities
        // are in the ring's frame).
        let slip0 = SlipAccumulator::new(speed, scene.clump_length)
            .map_err(|m| failed(rig, format!("slip diagnostic: {m}")))?;
        let mut rec: (Vec<ShearSample>, ExactRows, SlipAccumulator) =
            (Vec::new(), std::mem::take(&mut rows), slip0);
        runner.phase_with(
            &mut scene.world,
            "shear",
            shear_to / speed,
            None,
            every,
            &mut rec,
            |w, (series, rows, slip)| {
                let f = w.wall_load(liner).map(|l| l.force).unwrap_or_default();
                let lid_f = w.wall_load(lid_id).map(|l| l.force.z).unwrap_or(0.0);
                let d = speed * (w.time() - t_shear);
                series.push(ShearSample {
                    displacement: d,
                    normal_force: f.z,
                    shear_force: f.x,
                });
                rows.0
                    .push(vec![(k + 1) as f64, load, w.time(), d, -f.z, -f.x, lid_f]);
                if d >= window.from && d <= window.to {
                    let contacts: Vec<LinerContact> = w
                        .wall_contacts(liner)
                        .into_iter()
                        .flatten()
                        .map(|c| LinerContact {
                            normal_force: c.normal_force,
                            tangential_force: c.tangential_force.norm(),
                            friction: c.friction,
                        })
                        .collect();
                    let bodies: Vec<BodySample> = w
                        .bodies()
                        .map(|b| BodySample {
                            height: b.position.z,
                            velocity: b.velocity.x,
                        })
                        .collect();
                    slip.add(&contacts, &bodies);
                }
                ControlFlow::Continue(())
            },
        )?;
        let series = rec.0;
        rows = rec.1;
        let slip = rec
            .2
            .finish()
            .map_err(|m| failed(rig, format!("load {load} N: slip diagnostic: {m}")))?;
        if slip.mode != FailureMode::SlidesOnLiner {
            runner.warnings.push(format!(
                "load {load:.2} N: the sample does not slide on the liner ({}: {:.0} % of the \
                 liner's motion is taken up at the liner, {:.0} % of the liner contacts are at the \
                 Coulomb limit); the rig then measures the sample's own strength, not wall \
                 friction (docs/rigs.md, wall shear: where the sample fails)",
                match slip.mode {
                    FailureMode::Mixed => "part slip, part internal shear",
                    _ => "it shears internally",
                },
                100.0 * slip.liner_slip_share,
                100.0 * slip.at_limit_fraction
            ));
        }
        slips.push(slip);
        let stress = steady_stress(&series, area, window)
            .map_err(|m| failed(rig, format!("load {load} N: {m}")))?;
        per_load.push(stress);
    }
    write_csv(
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
        &rows.0,
    )?;
    let wf = wall_friction_from_stresses(per_load)
        .map_err(|m| failed(rig, format!("wall friction: {m}")))?;
    let files = write_final(rig, &scene, ctx.out_dir, &[])?;
    let mut details = base_details(&scene, &runner, s);
    details["wall_friction"] = serde_json::to_value(&wf).expect("serialises");
    details["loads_N"] = json!(loads);
    details["slip"] = serde_json::to_value(&slips).expect("serialises");
    details["ring_area"] = json!(area);
    Ok(SimOutput {
        stats: runner.stats.clone(),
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
