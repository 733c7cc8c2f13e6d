//! Rig 7, inclined plane with a single particle (appendix B.6).
//!
//! A perspex plate in the plane z = 0 turns about the y axis through the
//! origin (the +x half goes down); one clump is dropped onto it at the axis,
//! comes to rest, and the tilt, the clump's position along the plate and its
//! kinetic energy are recorded until it has slid a few millimetres. The
//! response is the onset tilt of [`demflow_measure::sliding_onset`].

use std::ops::ControlFlow;

use demflow_dem::{InsertionSpec, Region, Vec3, Wall, WallMotion};
use demflow_engine_api::{EngineError, MaterialState, SimOutput};
use demflow_measure::{SlidingConfig, TiltSample, sliding_onset};
use serde_json::json;

use crate::common::{Runner, Scene, base_details, dem_err, sub_seed, write_csv, write_final};
use crate::resume::ExactRows;
use crate::{RunCtx, failed};

/// Parameters the rig depends on: particle–wall only, and not μ_pw,r,
/// which the rig fixes (setting `mu_pw_r`, as B.6 does).
pub fn parameters_used(state: MaterialState) -> Vec<String> {
    let mut v: Vec<String> = [
        "E_particle",
        "E_wall",
        "nu_particle",
        "nu_wall",
        "e_pw",
        "mu_pw_s",
        "rho_p",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if state == MaterialState::Moist {
        v.push("ed_a".into());
    }
    v
}

/// Puts the clump on the plate at the axis.
///
/// A two-sphere clump is laid down at rest on both spheres, its axis along
/// the slope, tilted by asin((r₁ − r₂)/d) so that both spheres touch: dropped
/// in a random pose (B.6 inserts it from a region over the plate), the clump
/// can come to rest balanced on its large sphere, held there by the
/// rolling friction of 1.0, and then roll off that pose while the plate
/// turns, which reads as an early, false onset. Any other particle model is
/// dropped from just above the plate in a random orientation from the seed.
fn place_clump(ctx: &RunCtx, scene: &mut Scene) -> Result<(), EngineError> {
    let e = dem_err(ctx.rig);
    let sp = ctx.particle.simulated_spheres();
    if let [a, b] = sp.as_slice() {
        let ca = Vec3::new(a.center[0], a.center[1], a.center[2]);
        let cb = Vec3::new(b.center[0], b.center[1], b.center[2]);
        let (ra, rb) = (a.radius, b.radius);
        let d = (cb - ca).norm();
        if d > 0.0 && d >= (ra - rb).abs() {
            // Rotate the template so that its axis points along +x, then tilt it.
            let axis = (cb - ca) / d;
            let align = rotation_between(&axis, &Vec3::x());
            let tilt = demflow_dem::math::quat_from_axis_angle(&Vec3::y(), ((ra - rb) / d).asin());
            let q = demflow_dem::math::qmul(&tilt, &align);
            let rot = demflow_dem::math::quat_to_mat(&q);
            // Disjoint spheres: the centre of mass is the volume-weighted mean.
            let (va, vb) = (ra.powi(3), rb.powi(3));
            let com_local = (ca * va + cb * vb) / (va + vb);
            let wa = rot * (ca - com_local);
            let wb = rot * (cb - com_local);
            // Both bottoms at z = 0 (equal by construction), plus 0.1 µm.
            let z = -(wa.z - ra).min(wb.z - rb) + 1e-7;
            scene
                .world
                .add_body(
                    scene.template,
                    Vec3::new(0.0, 0.0, z),
                    q,
                    Vec3::zeros(),
                    Vec3::zeros(),
                )
                .map_err(&e)?;
            return Ok(());
        }
    }
    let l = scene.clump_length;
    let region = Region::Cylinder {
        center: Vec3::zeros(),
        radius: 0.6 * l,
        z_min: 0.05 * l,
        z_max: 1.4 * l,
    };
    let mut spec = InsertionSpec::all_at_once(scene.template, region, 1, sub_seed(ctx.seed, 7));
    spec.max_attempts = 100_000;
    scene.world.insert_now(spec).map_err(&e)?;
    Ok(())
}

/// The rotation taking unit vector `from` to unit vector `to`.
fn rotation_between(from: &Vec3, to: &Vec3) -> demflow_dem::Quat {
    let c = from.dot(to);
    let axis = from.cross(to);
    let n = axis.norm();
    if n < 1e-12 {
        if c > 0.0 {
            return demflow_dem::math::QUAT_IDENTITY;
        }
        return demflow_dem::math::quat_from_axis_angle(&Vec3::z(), std::f64::consts::PI);
    }
    demflow_dem::math::quat_from_axis_angle(&(axis / n), n.atan2(c))
}

/// Runs the rig.
pub fn run(ctx: &RunCtx) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let mut params = ctx.params;
    params.mu_pw_r = s.f64("mu_pw_r");
    let mut scene = Scene::new(rig, &params, ctx.particle, s, ctx.threads)?;
    let e = dem_err(rig);
    let (len, wid) = (
        s.f64("plate_length_mm") * 1e-3,
        s.f64("plate_width_mm") * 1e-3,
    );
    let plate = demflow_dem::mesh::rectangle(
        Vec3::new(-len / 2.0, -wid / 2.0, 0.0),
        Vec3::new(len, 0.0, 0.0),
        Vec3::new(0.0, wid, 0.0),
        2,
        1,
    );
    let plate_id = scene
        .world
        .add_wall(Wall::mesh("plate", plate, scene.wall))
        .map_err(&e)?;
    place_clump(ctx, &mut scene)?;
    let period = s.f64("period");
    let omega_deg = 360.0 / period;
    let max_tilt = s.f64("max_tilt_deg");
    let settle_time = s.f64("settle_time");
    let mut runner = Runner::new(ctx, settle_time + max_tilt / omega_deg)?;
    runner.phase(&mut scene.world, "drop", settle_time, None, 0, |_| {
        ControlFlow::Continue(())
    })?;
    let t_rot = scene.world.time();
    scene
        .world
        .set_wall_motion(
            plate_id,
            WallMotion::Rotate {
                origin: Vec3::zeros(),
                axis: Vec3::y(),
                period,
            },
        )
        .map_err(&e)?;

    let every = ((s.f64("sample_every_deg") / omega_deg / scene.dt).round() as u64).max(1);
    let threshold = s.f64("threshold_mm") * 1e-3;
    let stop_after = s.f64("stop_after_mm") * 1e-3;
    // The record: [time, tilt, position along the plate, kinetic energy,
    // z] per sample, the observer's state (a resumed run continues it).
    let record = |w: &demflow_dem::World, rows: &mut ExactRows| {
        let tilt = omega_deg * (w.time() - t_rot);
        let b = w.bodies().next();
        let (pos, ke, z) = match b {
            Some(b) => {
                let th = tilt.to_radians();
                // The plate's x axis after turning by θ about +y.
                let along = Vec3::new(th.cos(), 0.0, -th.sin());
                (b.position.dot(&along), w.kinetic_energy(), b.position.z)
            }
            None => (f64::NAN, 0.0, f64::NAN),
        };
        rows.0.push(vec![w.time(), tilt, pos, ke, z]);
    };
    let mut rows = ExactRows::default();
    record(&scene.world, &mut rows);
    let rest = rows.0[0][2];
    runner.phase_with(
        &mut scene.world,
        "tilt",
        max_tilt / omega_deg,
        None,
        every,
        &mut rows,
        |w, rows| {
            record(w, rows);
            let last = rows.0.last().expect("recorded")[2];
            if !last.is_finite() || (last - rest).abs() > threshold + stop_after {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )?;
    let rows = rows.0;
    let series: Vec<TiltSample> = rows
        .iter()
        .map(|r| TiltSample {
            tilt_deg: r[1],
            position: r[2],
            kinetic_energy: r[3],
        })
        .collect();
    if series.iter().any(|x| !x.position.is_finite()) {
        return Err(failed(rig, "the clump left the world during the tilt"));
    }
    write_csv(
        &ctx.out_dir.join("tilt.csv"),
        &[
            "time_s",
            "tilt_deg",
            "position_m",
            "kinetic_energy_J",
            "z_m",
        ],
        &rows,
    )?;
    let cfg = SlidingConfig {
        threshold,
        start_fraction: s.f64("start_fraction"),
        ..SlidingConfig::default()
    };
    let onset = sliding_onset(&series, &cfg)
        .map_err(|m| failed(rig, format!("sliding onset: {m}")))?
        .ok_or_else(|| {
            failed(
                rig,
                format!(
                    "the clump did not slide by the maximum tilt of {max_tilt}° (max_tilt_deg); raise it or check μ_pw,s and ED_a"
                ),
            )
        })?;
    let files = write_final(rig, &scene, ctx.out_dir, &[])?;
    let mut details = base_details(&scene, &runner, s);
    details["sliding_onset"] = serde_json::to_value(&onset).expect("serialises");
    details["mu_pw_r_used"] = json!(params.mu_pw_r);
    details["samples"] = json!(series.len());
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses: [("sliding_angle".to_string(), onset.onset_tilt_deg)]
            .into_iter()
            .collect(),
        series: [("tilt".to_string(), "tilt.csv".to_string())]
            .into_iter()
            .collect(),
        files,
        details,
    })
}
