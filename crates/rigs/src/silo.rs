//! Rigs 8 and 9: silo discharge and chute flow (validation).
//!
//! The silo: a rectangular bin over a wedge hopper whose slot outlet lies
//! in z = 0, centred on the origin; the hopper converges along x (the
//! 184 mm side) to the slot, whose long side (120 mm) runs along y; a gate
//! plate closes the slot. The fill (a cached state) fills it to the fill
//! level above the bin–hopper transition (dry and moist levels differ). The
//! run opens the gate and records the mass left in the silo; the chute rig
//! adds a chute inclined at 37° below the slot, descending towards +x, with
//! two ledges at its lower end, and measures the mass remaining on it once
//! the silo is empty and the chute at rest.

use std::ops::ControlFlow;

use demflow_dem::{TriMesh, Vec3, Wall, WallId};
use demflow_engine_api::{EngineError, MaterialState, SimOutput, SimStats};
use demflow_measure::{
    DEFAULT_SNAPSHOT_FRACTIONS, OrientedBox, mass_flow_rate, mass_in_region, snapshot_times,
};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::common::{
    Footprint, Runner, Scene, Settle, add_sleeve_if_overfull, base_details, dem_err, insert_column,
    sub_seed, write_final,
};
use crate::settings::Settings;
use crate::{RunCtx, failed};

/// Settings that determine the silo fill (the fill node's key); silo and
/// chute declare them identically, so their fills are one node.
pub const FILL_SETTINGS: &[&str] = &[
    "scale",
    "dt_factor",
    "dt",
    "bin_x_mm",
    "bin_y_mm",
    "bin_height_mm",
    "hopper_height_mm",
    "slot_mm",
    "fill_level_dry_mm",
    "fill_level_moist_mm",
    "fill_overfill",
    "fill_max_time",
    "fill_settle_ke_per_clump",
    "fill_params",
];

const GATE: WallId = WallId(2);

pub(crate) struct Geometry {
    pub(crate) bin_x: f64,
    pub(crate) bin_y: f64,
    pub(crate) bin_h: f64,
    pub(crate) hopper_h: f64,
    pub(crate) slot: f64,
}

pub(crate) fn geometry(s: &Settings) -> Geometry {
    let k = 1e-3 * s.f64("scale");
    Geometry {
        bin_x: s.f64("bin_x_mm") * k,
        bin_y: s.f64("bin_y_mm") * k,
        bin_h: s.f64("bin_height_mm") * k,
        hopper_h: s.f64("hopper_height_mm") * k,
        slot: s.f64("slot_mm") * k,
    }
}

pub(crate) fn fill_level(s: &Settings, state: MaterialState) -> f64 {
    let mm = match state {
        MaterialState::Dry => s.f64("fill_level_dry_mm"),
        MaterialState::Moist => s.f64("fill_level_moist_mm"),
    };
    mm * 1e-3 * s.f64("scale")
}

/// Turns a mesh built converging along y into one converging along x.
fn quarter_turn(m: TriMesh) -> TriMesh {
    m.rotated(Vec3::zeros(), Vec3::z(), std::f64::consts::FRAC_PI_2)
}

/// The silo fill.
pub fn fill(ctx: &RunCtx) -> Result<SimStats, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    if g.slot >= g.bin_x {
        return Err(EngineError::InvalidSetting {
            rig: "silo".into(),
            field: "slot_mm".into(),
            message: "the slot must be narrower than the bin".into(),
        });
    }
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    // hopper_wedge converges along y; build with the bin's x side as its y and turn.
    let hopper = quarter_turn(demflow_dem::mesh::hopper_wedge(
        g.bin_y, g.bin_x, g.slot, g.hopper_h, 0.0,
    ));
    let bin =
        demflow_dem::mesh::rect_tube(Vec3::new(0.0, 0.0, g.hopper_h), g.bin_x, g.bin_y, g.bin_h);
    let gate = demflow_dem::mesh::plate(Vec3::zeros(), g.slot + 2e-3, g.bin_y + 2e-3);
    scene
        .world
        .add_wall(Wall::mesh("hopper", hopper, scene.wall))
        .map_err(&e)?;
    scene
        .world
        .add_wall(Wall::mesh("bin", bin, scene.wall))
        .map_err(&e)?;
    scene
        .world
        .add_wall(Wall::mesh("gate", gate, scene.wall))
        .map_err(&e)?;
    let level = fill_level(&ctx.settings, ctx.state);
    let volume = 0.5 * (g.bin_x + g.slot) * g.bin_y * g.hopper_h + g.bin_x * g.bin_y * level;
    let count = (s.f64("fill_overfill") * 0.6 * volume / scene.clump_volume).ceil() as usize;
    let (hx, hy) = (0.5 * g.bin_x, 0.5 * g.bin_y);
    let z0 = g.hopper_h + 0.1 * scene.clump_length;
    let top = insert_column(
        rig,
        &mut scene,
        Footprint::Rect {
            min: [-hx, -hy],
            max: [hx, hy],
        },
        z0,
        count,
        sub_seed(ctx.seed, 5),
    )?;
    let bin_top = g.hopper_h + g.bin_h;
    let sleeve_id = add_sleeve_if_overfull(rig, &mut scene, g.bin_x, g.bin_y, bin_top, top)?;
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
    let z_level = g.hopper_h + level;
    let removed = scene.world.remove_bodies_where(|b| b.position.z > z_level);
    runner.phase(
        &mut scene.world,
        "settle_after_levelling",
        0.2 * max_time,
        Some(settle),
        0,
        |_| ControlFlow::Continue(()),
    )?;
    let mass: f64 = scene.world.bodies().map(|b| b.mass).sum();
    let meta = json!({
        "fill": "silo_fill", "inserted": count, "levelled_off": removed, "clumps": scene.world.body_count(), "mass": mass,
        "phases": runner.phases, "warnings": runner.warnings, "settings": s.to_json(),
    });
    // The fill's own record (collapse of the loose column, settling).
    runner.write_series(ctx.out_dir, "fill_series")?;
    scene.save(rig, ctx.out_dir, meta)?;
    Ok(runner.stats)
}

/// The chute below the slot: surface, side walls and ledges, and the box
/// that counts the mass remaining on it.
fn chute(ctx: &RunCtx, g: &Geometry) -> (TriMesh, OrientedBox, f64) {
    let s = &ctx.settings;
    let k = 1e-3 * s.f64("scale");
    let angle = s.f64("chute_angle_deg").to_radians();
    let (len, wid, wall_h) = (
        s.f64("chute_length_mm") * k,
        s.f64("chute_width_mm") * k,
        s.f64("chute_wall_mm") * k,
    );
    let drop = s.f64("chute_drop_mm") * k;
    let back = s.f64("chute_back_mm") * k;
    let along = Vec3::new(angle.cos(), 0.0, -angle.sin());
    let normal = Vec3::new(angle.sin(), 0.0, angle.cos());
    // The chute's upper end lies `back` behind the slot centre (−x) and
    // its surface passes `drop` below the slot at the slot centre.
    let start = Vec3::new(-back, 0.0, -drop - back * angle.tan());
    let corner = start - Vec3::new(0.0, 0.5 * wid, 0.0);
    let mut m = demflow_dem::mesh::rectangle(corner, along * len, Vec3::new(0.0, wid, 0.0), 8, 4);
    for y in [-0.5 * wid, 0.5 * wid] {
        m.merge(&demflow_dem::mesh::rectangle(
            start + Vec3::new(0.0, y, 0.0),
            along * len,
            normal * wall_h,
            8,
            1,
        ));
    }
    // The upper end is closed too, so that nothing runs off backwards.
    m.merge(&demflow_dem::mesh::rectangle(
        corner,
        Vec3::new(0.0, wid, 0.0),
        normal * wall_h,
        2,
        1,
    ));
    let ledge_h = s.f64("ledge_mm") * k;
    let spacing = s.f64("ledge_spacing_mm") * k;
    for d in [len, len - spacing] {
        m.merge(&demflow_dem::mesh::ledge(
            corner + along * d,
            Vec3::new(0.0, wid, 0.0),
            normal,
            ledge_h,
        ));
    }
    let _ = g;
    let centre = start + along * (0.5 * len) + normal * (0.5 * wall_h);
    let region = OrientedBox::inclined_about_y(
        [centre.x, centre.y, centre.z],
        [0.5 * len, 0.5 * wid, 0.5 * wall_h],
        s.f64("chute_angle_deg"),
    );
    let bottom = (start + along * len).z - wall_h;
    (m, region, bottom)
}

/// What the discharge phase's observer records (checkpointed with it).
#[derive(Default, Serialize, Deserialize)]
struct Discharge {
    /// The next snapshot fraction to write.
    snap_next: usize,
    /// The snapshot files written.
    files: Vec<String>,
    /// A snapshot that could not be written.
    snap_err: Option<String>,
    /// When the silo held `empty_fraction` of its mass.
    empty_at: Option<f64>,
    /// When it was drained (see below).
    drained_at: Option<f64>,
}

/// Opens the gate; the silo's mass against time, and for the chute the
/// mass remaining on it.
pub fn run(ctx: &RunCtx, with_chute: bool) -> Result<SimOutput, EngineError> {
    let s = &ctx.settings;
    let rig = ctx.rig;
    let e = dem_err(rig);
    let g = geometry(&ctx.settings);
    let fill_dir = ctx.fill_dir.ok_or_else(|| failed(rig, "no silo fill"))?;
    let (mut scene, fill_meta) = Scene::restore(rig, fill_dir, &ctx.params, ctx.threads)?;
    let max_time = s.f64("max_time");
    let mut runner = Runner::new(ctx, scene.world.time() + max_time)?;
    let mut chute_region = None;
    let kill = if with_chute {
        let (mesh, region, bottom) = chute(ctx, &g);
        scene
            .world
            .add_wall(Wall::mesh("chute", mesh, scene.wall))
            .map_err(&e)?;
        chute_region = Some(region);
        bottom - 0.05
    } else {
        -0.05
    };
    runner.kill_below = Some(kill);
    let gate_mesh = scene.world.wall_mesh(GATE);
    scene.world.remove_wall(GATE).map_err(&e)?;
    let t_open = scene.world.time();
    let (hx, hy) = (0.5 * g.bin_x, 0.5 * g.bin_y);
    let in_silo = move |p: &Vec3| p.z > 0.0 && p.x.abs() <= hx && p.y.abs() <= hy;
    let silo_mass = move |w: &demflow_dem::World| -> f64 {
        w.bodies()
            .filter(|b| in_silo(&b.position))
            .map(|b| b.mass)
            .sum()
    };
    let initial = silo_mass(&scene.world);
    // The node's time series (discharge.csv): the shared per-interval
    // scalars plus the mass in the silo and, for the chute, on the chute.
    runner.series.interval = s.f64("sample_every");
    runner.series.track("silo_mass_kg", silo_mass);
    if let Some(r) = chute_region {
        runner.series.track("chute_mass_kg", move |w| {
            w.bodies()
                .filter(|b| r.contains([b.position.x, b.position.y, b.position.z]))
                .map(|b| b.mass)
                .sum()
        });
    }
    let every = ((s.f64("sample_every") / scene.dt).round() as u64).max(1);
    let fractions = DEFAULT_SNAPSHOT_FRACTIONS;
    let out_dir = ctx.out_dir;
    let first = out_dir.join("particles_frac_1.000.vtk");
    demflow_dem::write_vtk_particles(&first, &scene.world).map_err(&e)?;
    let mut rec = Discharge {
        snap_next: 1, // fraction 1.0 is the state at opening
        files: vec!["particles_frac_1.000.vtk".into()],
        ..Discharge::default()
    };
    let empty_frac = s.f64("empty_fraction");
    let ke_rest = s.f64("settle_ke_per_clump");
    runner.phase_with(
        &mut scene.world,
        "discharge",
        max_time,
        None,
        every,
        &mut rec,
        |w, rec| {
            let Discharge {
                snap_next,
                files,
                snap_err,
                empty_at,
                drained_at,
            } = rec;
            let (mut m, mut n_silo, mut ke_silo, mut in_flight) = (0.0, 0usize, 0.0, 0usize);
            for b in w.bodies() {
                if in_silo(&b.position) {
                    m += b.mass;
                    n_silo += 1;
                    ke_silo += 0.5 * b.mass * b.velocity.norm_squared();
                } else if b.position.z > kill {
                    in_flight += 1;
                }
            }
            let t = w.time() - t_open;
            while *snap_next < fractions.len() && m <= fractions[*snap_next] * initial {
                let name = format!("particles_frac_{:.3}.vtk", fractions[*snap_next]);
                if let Err(err) = demflow_dem::write_vtk_particles(&out_dir.join(&name), w) {
                    *snap_err = Some(err.to_string());
                }
                files.push(name);
                *snap_next += 1;
            }
            if empty_at.is_none() && m <= empty_frac * initial {
                *empty_at = Some(t);
            }
            // Empty means nothing left in the silo, or only clumps that have
            // come to rest there (a hang-up, reported as the retained mass),
            // and, without a chute, nothing still falling from the outlet:
            // stopping at `empty_fraction` alone ended the run with the last
            // clumps leaving the hopper and a stream of them in the air. (With
            // the chute, the at-rest criterion below covers what is in flight;
            // a clump may also come to rest off the chute's counting box.)
            if drained_at.is_none()
                && empty_at.is_some()
                && (n_silo == 0 || ke_silo < ke_rest * n_silo as f64)
                && (with_chute || in_flight == 0)
            {
                *drained_at = Some(t);
            }
            if drained_at.is_some()
                && (!with_chute || w.kinetic_energy() < ke_rest * w.body_count().max(1) as f64)
            {
                // The chute run goes on until the flow on the chute has stopped.
                return ControlFlow::Break(());
            }
            ControlFlow::Continue(())
        },
    )?;
    let Discharge {
        mut files,
        snap_err,
        empty_at,
        drained_at,
        ..
    } = rec;
    if let Some(err) = snap_err {
        return Err(failed(rig, err));
    }
    if empty_at.is_none() {
        runner.warnings.push(format!(
            "the silo did not empty to {empty_frac} of its mass within max_time = {max_time} s (the outlet may have arched)"
        ));
    } else if drained_at.is_none() {
        runner.warnings.push(format!(
            "the silo emptied to {empty_frac} of its mass but its last clumps were still moving at max_time = {max_time} s"
        ));
    }
    let series: Vec<(f64, f64)> = runner
        .series
        .column("silo_mass_kg", Some("discharge"))
        .expect("tracked above");
    let retained = silo_mass(&scene.world);
    let series_files = runner.write_series(out_dir, "discharge")?;
    let mut responses = std::collections::BTreeMap::new();
    let mut details_extra = json!({});
    match mass_flow_rate(&series, s.f64("flow_window_lo"), s.f64("flow_window_hi")) {
        Ok(rate) => {
            responses.insert("mass_flow_rate".to_string(), rate.rate);
            details_extra["mass_flow_rate"] = serde_json::to_value(&rate).expect("serialises");
        }
        Err(m) if !with_chute => return Err(failed(rig, format!("mass flow rate: {m}"))),
        Err(m) => details_extra["mass_flow_rate_error"] = json!(m.to_string()),
    }
    if let Ok(snaps) = snapshot_times(&series, &fractions) {
        details_extra["snapshots"] = serde_json::to_value(&snaps).expect("serialises");
    }
    if let Some(region) = chute_region {
        let (coms, masses) = scene.body_arrays();
        let rm = mass_in_region(&coms, &masses, &region)
            .map_err(|m| failed(rig, format!("remaining mass: {m}")))?;
        responses.insert("remaining_mass".to_string(), rm.mass);
        details_extra["remaining"] = serde_json::to_value(&rm).expect("serialises");
    }
    let extra: Vec<(&str, TriMesh)> = gate_mesh.into_iter().map(|m| ("gate_removed", m)).collect();
    files.extend(write_final(rig, &scene, out_dir, &extra)?);
    let mut details = base_details(&scene, &runner, s);
    details["discharge"] = details_extra;
    details["initial_mass"] = json!(initial);
    details["empty_at"] = json!(empty_at);
    details["drained_at"] = json!(drained_at);
    details["retained_in_silo_kg"] = json!(retained + 0.0); // + 0.0: no −0 of an empty sum
    details["fill"] = json!({"clumps": fill_meta["clumps"], "mass": fill_meta["mass"], "warnings": fill_meta["warnings"]});
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses,
        series: series_files,
        files,
        details,
    })
}
