//! The inclined plane (rig 1) in LIGGGHTS.

use demflow_dem::Vec3;
use demflow_engine_api::{EngineError, SimOutput};
use demflow_measure::{SlidingConfig, TiltSample, sliding_onset};
use serde_json::json;

use crate::dump::{Dump, read_table};
use crate::run::Launcher;
use crate::script::{WALL_TYPE, num, prime_seed};

use super::ctx::{Ctx, dump_err, failed};

pub(super) fn inclined_plane(ctx: &Ctx) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let mut params = ctx.params;
    // B.6: the rig fixes the particle–wall rolling friction.
    params.mu_pw_r = ctx.s("mu_pw_r");
    let mut ctx = clone_ctx(ctx);
    ctx.params = params;
    if let Some((_, posed)) = laid_on_both_spheres(&ctx.spheres) {
        ctx.spheres = posed;
    }
    let (len, wid) = (
        ctx.s("plate_length_mm") * 1e-3,
        ctx.s("plate_width_mm") * 1e-3,
    );
    let plate = demflow_dem::mesh::rectangle(
        Vec3::new(-len / 2.0, -wid / 2.0, 0.0),
        Vec3::new(len, 0.0, 0.0),
        Vec3::new(0.0, wid, 0.0),
        2,
        1,
    );
    let plate_file = ctx.stl("plate", &plate)?;
    let l = ctx.clump_length;
    let max_tilt = ctx.s("max_tilt_deg");
    // The box holds the plate at any tilt up to max_tilt (and the drop).
    let half = 0.5 * len + 2.0 * l;
    let mut s = ctx.fresh(
        "inclined plane (B.6)",
        [-half, -0.5 * wid - 2.0 * l, -half],
        [half, 0.5 * wid + 2.0 * l, half.max(3.0 * l)],
    );
    s.mesh("cad_plate", &plate_file, WALL_TYPE, false)
        .walls(ctx.model(), &["cad_plate"]);
    match laid_on_both_spheres(&ctx.spheres) {
        // The embedded rig's pose: a two-sphere clump at rest on both
        // spheres, its axis along the slope (x), at the axis of rotation.
        // LIGGGHTS inserts a template in its own frame with `orientation
        // template`, so the template is written in that pose and its centre
        // of mass put in a small region just above the embedded height
        // (LIGGGHTS refuses smaller insertion regions: the clump drops at
        // most 0.1 mm and lands within 1 mm of the axis).
        Some((z, _)) => {
            s.cmd(format!(
                "region drop cylinder z 0 0 {} {} {} units box",
                num(1e-3),
                num(z),
                num(z + 1e-4)
            ));
            s.cmd(format!(
                "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. orientation template insert_every once overlapcheck yes all_in no particles_in_region 1 region drop ntry_mc 100000",
                prime_seed(ctx.seed, 7)
            ));
        }
        None => {
            s.cmd(format!(
                "region drop cylinder z 0 0 {} {} {} units box",
                num(0.6 * l),
                num(0.05 * l),
                num(1.4 * l)
            ));
            s.cmd(format!(
                "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. insert_every once overlapcheck yes all_in yes particles_in_region 1 region drop ntry_mc 100000",
                prime_seed(ctx.seed, 7)
            ));
        }
    }
    s.dynamics(ctx.dt, ctx.spheres.len());
    s.run_time(ctx.s("settle_time"), ctx.dt);
    // The single clump's atoms are ids 1..n in template order; its centre of
    // mass is their volume-weighted mean (checked against the dump below).
    let wsum: f64 = ctx.spheres.iter().map(|x| x.1.powi(3)).sum();
    let com = |axis: &str| {
        ctx.spheres
            .iter()
            .enumerate()
            .map(|(k, x)| format!("{}*{axis}[{}]", num(x.1.powi(3) / wsum), k + 1))
            .collect::<Vec<_>>()
            .join("+")
    };
    let period = ctx.s("period");
    let omega_deg = 360.0 / period;
    s.cmd("variable trot equal ${simtime}");
    s.cmd(format!("variable cx equal {}", com("x")));
    s.cmd(format!("variable cz equal {}", com("z")));
    s.cmd(format!(
        "variable tilt equal (step*dt-${{trot}})*{}",
        num(omega_deg)
    ));
    s.cmd("variable pos equal v_cx*cos(v_tilt*PI/180)-v_cz*sin(v_tilt*PI/180)");
    s.cmd("variable rest equal ${pos}");
    s.cmd("variable moved equal abs(v_pos-v_rest)");
    // The embedded rotation: +x half goes down (right-handed about +y).
    // A positive period turns +x down in LIGGGHTS too (checked: the clump
    // slides towards +x); B.6's `period -300` tilts the other way.
    s.cmd(format!(
        "fix rot all move/mesh mesh cad_plate rotate origin 0. 0. 0. axis 0. 1. 0. period {}",
        num(period)
    ));
    let every = ((ctx.s("sample_every_deg") / omega_deg / ctx.dt).round() as u64).max(1);
    s.cmd(format!("fix out all print {every} \"${{simtime}} ${{tilt}} ${{pos}} ${{ke}} ${{cz}}\" file tilt.txt screen no title \"# time_s tilt_deg position_m kinetic_energy_J z_m\""));
    let threshold = ctx.s("threshold_mm") * 1e-3;
    let stop_after = ctx.s("stop_after_mm") * 1e-3;
    // Check the stop every ~0.05° of tilt (the embedded run checks every sample).
    let chunk = every * 5;
    let n = ((max_tilt / omega_deg / ctx.dt).ceil() as u64).div_ceil(chunk);
    s.cmd(format!("variable k loop {n}"));
    s.cmd("label tilt");
    s.cmd(format!("run {chunk}"));
    s.cmd(format!(
        "if \"${{moved}} > {}\" then \"jump SELF slid\"",
        num(threshold + stop_after)
    ));
    s.cmd("next k");
    s.cmd("jump SELF tilt");
    s.cmd("label slid");
    s.write_dump("final.dump");
    ctx.report("tilt", 0.0, ctx.s("settle_time") + max_tilt / omega_deg);
    // One clump gains nothing from MPI, and under `mpirun -np 2` LIGGGHTS 3.8
    // loses it (an empty final dump, zero positions): always one process.
    let serial = Launcher {
        binary: ctx.launcher.binary.clone(),
        np: 1,
    };
    let log = ctx.run_with(&serial, "inclined_plane", &s)?;
    let dump = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;
    let mut ids: Vec<(u64, f64)> = dump.spheres.iter().map(|x| (x.id, x.radius)).collect();
    ids.sort_by_key(|x| x.0);
    let expected: Vec<(u64, f64)> = ctx
        .spheres
        .iter()
        .enumerate()
        .map(|(k, x)| (k as u64 + 1, x.1))
        .collect();
    let same = ids.len() == expected.len()
        && ids
            .iter()
            .zip(&expected)
            .all(|(a, b)| a.0 == b.0 && (a.1 - b.1).abs() <= 1e-9 * b.1);
    if !same {
        return Err(failed(
            rig,
            format!(
                "the clump's atoms are not ids 1..n in template order ({ids:?}, expected {expected:?}): the recorded position would be wrong"
            ),
        ));
    }
    let rows = read_table(&ctx.out_dir.join("tilt.txt")).map_err(dump_err(rig))?;
    let series: Vec<TiltSample> = rows
        .iter()
        .filter(|r| r.len() >= 4)
        .map(|r| TiltSample {
            tilt_deg: r[1],
            position: r[2],
            kinetic_energy: r[3],
        })
        .collect();
    let cfg = SlidingConfig {
        threshold,
        start_fraction: ctx.s("start_fraction"),
        ..SlidingConfig::default()
    };
    let onset = sliding_onset(&series, &cfg).map_err(|m| failed(rig, format!("sliding onset: {m}")))?.ok_or_else(|| {
        failed(rig, format!("the clump did not slide by the maximum tilt of {max_tilt}° (max_tilt_deg); raise it or check μ_pw,s and ED_a"))
    })?;
    // The same CSV as the embedded rig.
    let csv: Vec<Vec<f64>> = rows
        .iter()
        .filter(|r| r.len() >= 5)
        .map(|r| vec![r[0], r[1], r[2], r[3], r[4]])
        .collect();
    demflow_rigs::common::write_csv(
        &ctx.out_dir.join("tilt.csv"),
        &[
            "time_s",
            "tilt_deg",
            "position_m",
            "kinetic_energy_J",
            "z_m",
        ],
        &csv,
    )?;
    let mut details = ctx.details(&log, 1);
    details["sliding_onset"] = serde_json::to_value(&onset).expect("serialises");
    details["mu_pw_r_used"] = json!(params.mu_pw_r);
    details["samples"] = json!(series.len());
    Ok(SimOutput {
        stats: ctx.take_stats(),
        responses: [("sliding_angle".to_string(), onset.onset_tilt_deg)]
            .into_iter()
            .collect(),
        series: [("tilt".to_string(), "tilt.csv".to_string())]
            .into_iter()
            .collect(),
        files: vec![
            "inclined_plane.in".into(),
            "inclined_plane.log".into(),
            "final.dump".into(),
            plate_file,
        ],
        details,
    })
}

/// For a two-sphere clump: its spheres about the centre of mass, turned so
/// that the axis lies along +x and tilted about +y by asin((r₁ − r₂)/d) so
/// that both touch the plane below (the embedded `place_clump`), and the
/// height of the centre of mass above the plate (both bottoms at z = 0,
/// plus 0.1 µm). None for other particle models (they are dropped).
#[allow(clippy::type_complexity)]
pub(super) fn laid_on_both_spheres(
    spheres: &[([f64; 3], f64)],
) -> Option<(f64, Vec<([f64; 3], f64)>)> {
    let [(ca, ra), (cb, rb)] = spheres else {
        return None;
    };
    let (ca, cb) = (Vec3::from(*ca), Vec3::from(*cb));
    let d = (cb - ca).norm();
    if !(d > 0.0 && d >= (ra - rb).abs()) {
        return None;
    }
    let axis = (cb - ca) / d;
    // Rotation taking `axis` to +x (Rodrigues), then the tilt about +y.
    let rotate = |v: Vec3, k: Vec3, angle: f64| {
        v * angle.cos() + k.cross(&v) * angle.sin() + k * k.dot(&v) * (1.0 - angle.cos())
    };
    let c = axis.dot(&Vec3::x());
    let cross = axis.cross(&Vec3::x());
    let (k1, a1) = if cross.norm() < 1e-12 {
        (Vec3::z(), if c > 0.0 { 0.0 } else { std::f64::consts::PI })
    } else {
        (cross / cross.norm(), cross.norm().atan2(c))
    };
    let tilt = ((ra - rb) / d).asin();
    let (va, vb) = (ra.powi(3), rb.powi(3));
    let com = (ca * va + cb * vb) / (va + vb);
    let pose = |p: Vec3| rotate(rotate(p - com, k1, a1), Vec3::y(), tilt);
    let (wa, wb) = (pose(ca), pose(cb));
    let z = -(wa.z - ra).min(wb.z - rb) + 1e-7;
    Some((
        z,
        vec![([wa.x, wa.y, wa.z], *ra), ([wb.x, wb.y, wb.z], *rb)],
    ))
}

pub(super) fn clone_ctx<'a>(c: &Ctx<'a>) -> Ctx<'a> {
    Ctx {
        rig: c.rig,
        settings: c.settings.clone(),
        params: c.params,
        state: c.state,
        seed: c.seed,
        launcher: c.launcher,
        out_dir: c.out_dir,
        progress: c.progress,
        spheres: c.spheres.clone(),
        dt: c.dt,
        clump_length: c.clump_length,
        r_max: c.r_max,
        clump_volume: c.clump_volume,
        rayleigh: c.rayleigh,
        // The clone's runs are its own; its rig returns them in its output.
        stats: Default::default(),
        reported: c.reported.clone(),
    }
}
