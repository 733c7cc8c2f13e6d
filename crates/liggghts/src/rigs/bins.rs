//! The rectangular-container rigs: the double cell (rig 6, B.3), the silo
//! (rig 8) and the chute (rig 9), with their fills (`double_cell_fill`,
//! `silo_fill`).
//!
//! The geometry is the embedded rigs' (`demflow-rigs` `double_cell.rs` and
//! `silo.rs`), built here from the same settings with the same
//! `demflow-dem` mesh generators, because those modules keep their mesh
//! builders private: any change to the embedded geometry must be mirrored
//! here (the script tests compare the two engines' meshes by their bounds
//! and areas, so a silent divergence fails a test).
//!
//! Where the embedded run samples the world in a callback (the silo's mass
//! against time), the script runs in chunks of the sampling interval and
//! writes a dump after each; the backend measures the dumps with the same
//! `demflow-measure` functions (clumps counted by their centre of mass, as
//! the embedded run counts them) and deletes all but the snapshot dumps.

use std::path::Path;

use demflow_dem::{TriMesh, Vec3};
use demflow_engine_api::{EngineError, MaterialState, SimOutput};
use demflow_measure::{
    DEFAULT_SNAPSHOT_FRACTIONS, DoubleCellLayout, OrientedBox, PlanarConfig, PlanarRegion,
    double_cell_angles, mass_flow_rate, mass_in_region, snapshot_times,
};
use demflow_rigs::Settings;
use demflow_rigs::double_cell::{self, geometry as cell};
use serde_json::{Value, json};

use super::ctx::{Ctx, delete_atoms, dump_err, failed, io_err, read_meta, write_meta};
use crate::dump::{Dump, phases_from_log};
use crate::script::{WALL_TYPE, num, prime_seed};

// ---------------------------------------------------------------- geometry

/// Lower cell, upper cell with its gated floor, gate: the embedded
/// engine's own builder, so both engines simulate one geometry.
pub fn double_cell_meshes(s: &Settings) -> (TriMesh, TriMesh, TriMesh) {
    double_cell::meshes(&cell(s))
}

/// Silo dimensions [m] (the embedded `silo::geometry`).
struct Silo {
    bin_x: f64,
    bin_y: f64,
    bin_h: f64,
    hopper_h: f64,
    slot: f64,
}

fn silo_dims(s: &Settings) -> Silo {
    let k = 1e-3 * s.f64("scale");
    Silo {
        bin_x: s.f64("bin_x_mm") * k,
        bin_y: s.f64("bin_y_mm") * k,
        bin_h: s.f64("bin_height_mm") * k,
        hopper_h: s.f64("hopper_height_mm") * k,
        slot: s.f64("slot_mm") * k,
    }
}

/// Hopper, bin and gate of the silo (the embedded `silo::fill`'s walls).
pub fn silo_meshes(s: &Settings) -> (TriMesh, TriMesh, TriMesh) {
    let g = silo_dims(s);
    // hopper_wedge converges along y: built with the bin's x side as its y
    // and turned a quarter about z, as the embedded rig does.
    let hopper = demflow_dem::mesh::hopper_wedge(g.bin_y, g.bin_x, g.slot, g.hopper_h, 0.0)
        .rotated(Vec3::zeros(), Vec3::z(), std::f64::consts::FRAC_PI_2);
    let bin =
        demflow_dem::mesh::rect_tube(Vec3::new(0.0, 0.0, g.hopper_h), g.bin_x, g.bin_y, g.bin_h);
    let gate = demflow_dem::mesh::plate(Vec3::zeros(), g.slot + 2e-3, g.bin_y + 2e-3);
    (hopper, bin, gate)
}

/// The fill level above the bin–hopper transition [m] for the material state.
fn silo_level(s: &Settings, state: MaterialState) -> f64 {
    let mm = match state {
        MaterialState::Dry => s.f64("fill_level_dry_mm"),
        MaterialState::Moist => s.f64("fill_level_moist_mm"),
    };
    mm * 1e-3 * s.f64("scale")
}

/// The chute below the slot (surface, side walls, closed upper end, two
/// ledges), the box that counts the mass remaining on it, and the z of its
/// lowest point: the embedded `silo::chute`.
pub fn chute_geometry(s: &Settings) -> (TriMesh, OrientedBox, f64) {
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
    let centre = start + along * (0.5 * len) + normal * (0.5 * wall_h);
    let region = OrientedBox::inclined_about_y(
        [centre.x, centre.y, centre.z],
        [0.5 * len, 0.5 * wid, 0.5 * wall_h],
        s.f64("chute_angle_deg"),
    );
    let bottom = (start + along * len).z - wall_h;
    (m, region, bottom)
}

// ---------------------------------------------------------------- the fills

/// The embedded `kill_below` of the double-cell and silo runs [m]: the box
/// floor of their fills, so that a run restarted from a fill deletes what
/// falls past the rig where the embedded run removes it.
const KILL_Z: f64 = -0.05;

/// A rectangular container filled from a loose column and levelled: the
/// embedded `insert_column` + `add_sleeve_if_overfull` + settle + level +
/// settle of the double-cell and silo fills.
struct BoxFill {
    /// The container's walls (name, mesh); fix ids `cad_<name>`.
    walls: Vec<(&'static str, TriMesh)>,
    /// The container's inner section (x, y) [m].
    width: [f64; 2],
    /// Bottom of the loose column [m].
    z0: f64,
    /// Top of the container [m] (a taller column gets a sleeve above it).
    container_top: f64,
    /// Clumps whose centre of mass lies above this z are levelled off [m].
    level: f64,
    /// Clumps to insert.
    count: usize,
    /// Salt of the insertion seed (the embedded rig's).
    salt: u64,
}

/// Runs a [`BoxFill`] and writes `fill.restart`, `fill.dump`, the meshes and
/// `fill.json` (with `extra` merged in).
fn box_fill(ctx: &Ctx, f: &BoxFill, extra: Value) -> Result<(), EngineError> {
    let rig = ctx.rig;
    let l = ctx.clump_length;
    let [wx, wy] = f.width;
    // The loose column of the embedded `insert_column`: inset 0.3 clump
    // lengths, a fifth of its volume filled.
    let (ax, ay) = (0.5 * wx - 0.3 * l, 0.5 * wy - 0.3 * l);
    if !(ax > 0.0 && ay > 0.0) {
        return Err(failed(rig, "the fill column is narrower than a clump"));
    }
    let area = 4.0 * ax * ay;
    let top = f.z0 + f.count as f64 * ctx.clump_volume / (0.2 * area) + l;
    let mut files = Vec::new();
    for (name, mesh) in &f.walls {
        files.push((format!("cad_{name}"), ctx.stl(name, mesh)?));
    }
    let sleeve = if top > f.container_top {
        let m = demflow_dem::mesh::rect_tube(
            Vec3::new(0.0, 0.0, f.container_top),
            wx,
            wy,
            top + l - f.container_top,
        );
        Some(("cad_sleeve".to_string(), ctx.stl("sleeve", &m)?))
    } else {
        None
    };
    // The box holds every wall, the sleeve and the column, and its floor
    // lies where the run removes fallen material.
    let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
    for (_, m) in &f.walls {
        let (a, b) = m.bounds();
        lo = lo.inf(&a);
        hi = hi.sup(&b);
    }
    let margin = 2.0 * l;
    let lo = [lo.x - margin, lo.y - margin, KILL_Z.min(lo.z - margin)];
    let hi = [hi.x + margin, hi.y + margin, hi.z.max(top + l) + 3.0 * l];
    let mut s = ctx.fresh(&format!("{rig} (fill)"), lo, hi);
    let m = ctx.model();
    let mut ids: Vec<&str> = Vec::new();
    for (id, file) in files.iter().chain(sleeve.iter()) {
        s.mesh(id, file, WALL_TYPE, false);
        ids.push(id);
    }
    s.walls(m, &ids);
    s.dynamics(ctx.dt, ctx.spheres.len());
    s.cmd(format!(
        "region column block {} {} {} {} {} {} units box",
        num(-ax),
        num(ax),
        num(-ay),
        num(ay),
        num(f.z0),
        num(top)
    ));
    s.cmd(format!(
        "fix ins all insert/pack seed {} distributiontemplate pdd vel constant 0. 0. 0. insert_every once overlapcheck yes all_in yes particles_in_region {} region column ntry_mc 100000",
        prime_seed(ctx.seed, f.salt),
        f.count
    ));
    let max_time = ctx.s("fill_max_time");
    let ke = ctx.s("fill_settle_ke_per_clump");
    s.settle("fill", max_time, 0.05, ke, ctx.dt);
    s.write_dump("settled.dump");
    s.cmd("write_restart settled.restart");
    ctx.report("fill", 0.0, 1.2 * max_time);
    let log1 = ctx.run("fill", &s)?;
    let settled = Dump::read(&ctx.out_dir.join("settled.dump")).map_err(dump_err(rig))?;
    let bodies = settled.bodies();
    let inserted = bodies.len();
    // Levelling, exactly as the embedded fill: every clump whose centre of
    // mass lies above the level goes (selected from the dump, deleted by
    // atom id: LIGGGHTS cannot select clumps by their centre of mass).
    let above: std::collections::BTreeSet<i64> = bodies
        .iter()
        .filter(|b| b.com[2] > f.level)
        .map(|b| b.id)
        .collect();
    let mut atom_ids: Vec<u64> = settled
        .spheres
        .iter()
        .filter(|x| above.contains(&x.body))
        .map(|x| x.id)
        .collect();
    atom_ids.sort_unstable();
    let mut s = ctx.restarted_from(
        &format!("{rig} (levelling)"),
        &ctx.out_dir.join("settled.restart"),
    )?;
    let mut ids: Vec<&str> = Vec::new();
    for (id, file) in &files {
        s.mesh(id, file, WALL_TYPE, false);
        ids.push(id);
    }
    s.walls(m, &ids);
    s.dynamics(ctx.dt, ctx.spheres.len());
    // LIGGGHTS 3.8 refuses delete_atoms after read_restart before a run.
    s.cmd("run 1");
    delete_atoms(&mut s, &atom_ids);
    s.settle("settle_after_levelling", 0.2 * max_time, 0.05, ke, ctx.dt);
    s.write_dump("fill.dump");
    s.cmd("write_restart fill.restart");
    let mut log = ctx.run("levelling", &s)?;
    log.log = format!("{}{}", log1.log, log.log);
    log.wall_seconds += log1.wall_seconds;
    let dump = Dump::read(&ctx.out_dir.join("fill.dump")).map_err(dump_err(rig))?;
    let (_, masses) = dump.body_arrays();
    let phases = phases_from_log(&log.log);
    let warnings: Vec<String> = phases
        .iter()
        .filter(|p| !p.settled)
        .map(|p| format!("phase `{}` did not settle by its maximum time", p.phase))
        .chain((inserted < f.count).then(|| {
            format!(
                "LIGGGHTS inserted {inserted} of {} clumps (insert/pack found no room for the rest)",
                f.count
            )
        }))
        .collect();
    let mut meta = json!({
        "fill": rig, "engine": "liggghts", "inserted": f.count, "inserted_actual": inserted,
        "levelled_off": above.len(), "clumps": masses.len(), "mass": masses.iter().sum::<f64>(),
        "walls": files.iter().map(|(id, file)| json!({"id": id, "file": file})).collect::<Vec<_>>(),
        "phases": phases, "warnings": warnings, "liggghts_wall_seconds": log.wall_seconds,
        "scene": {"dt": ctx.dt, "clump_length": l, "r_max": ctx.r_max},
        "box": {"lo": lo, "hi": hi},
        "settings": ctx.settings.to_json(),
    });
    if let (Value::Object(m), Value::Object(e)) = (&mut meta, extra) {
        m.extend(e);
    }
    write_meta(rig, ctx.out_dir, &meta)
}

/// The double-cell fill: the upper cell filled and levelled at the fill height.
pub(super) fn double_cell_fill(ctx: &Ctx) -> Result<(), EngineError> {
    let g = cell(&ctx.settings);
    let (lower, upper, gate) = double_cell_meshes(&ctx.settings);
    let volume = g.upper_w * g.depth * g.fill_h;
    let count = (ctx.s("fill_overfill") * 0.6 * volume / ctx.clump_volume).ceil() as usize;
    let f = BoxFill {
        walls: vec![("lower_cell", lower), ("upper_cell", upper), ("gate", gate)],
        width: [g.upper_w, g.depth],
        z0: g.lower_h + 0.1 * ctx.clump_length,
        container_top: g.lower_h + g.upper_h,
        level: g.lower_h + g.fill_h,
        count,
        salt: 4,
    };
    box_fill(ctx, &f, json!({}))
}

/// The silo fill (shared by the silo and the chute).
pub(super) fn silo_fill(ctx: &Ctx) -> Result<(), EngineError> {
    let g = silo_dims(&ctx.settings);
    if g.slot >= g.bin_x {
        return Err(EngineError::InvalidSetting {
            rig: "silo".into(),
            field: "slot_mm".into(),
            message: "the slot must be narrower than the bin".into(),
        });
    }
    let (hopper, bin, gate) = silo_meshes(&ctx.settings);
    let level = silo_level(&ctx.settings, ctx.state);
    let volume = 0.5 * (g.bin_x + g.slot) * g.bin_y * g.hopper_h + g.bin_x * g.bin_y * level;
    let count = (ctx.s("fill_overfill") * 0.6 * volume / ctx.clump_volume).ceil() as usize;
    let f = BoxFill {
        walls: vec![("hopper", hopper), ("bin", bin), ("gate", gate)],
        width: [g.bin_x, g.bin_y],
        z0: g.hopper_h + 0.1 * ctx.clump_length,
        container_top: g.hopper_h + g.bin_h,
        level: g.hopper_h + level,
        count,
        salt: 5,
    };
    box_fill(ctx, &f, json!({}))
}

/// The fill's walls except `without` (restarted runs redefine the mesh fixes).
fn fill_walls(
    ctx: &Ctx,
    fill_dir: &Path,
    without: &str,
) -> Result<Vec<(String, String)>, EngineError> {
    let meta = read_meta(ctx.rig, fill_dir)?;
    let walls = meta["walls"].as_array().ok_or_else(|| {
        failed(
            ctx.rig,
            format!(
                "{}/fill.json lacks walls: the fill node is from another engine version",
                fill_dir.display()
            ),
        )
    })?;
    Ok(walls
        .iter()
        .filter_map(|w| {
            Some((
                w["id"].as_str()?.to_string(),
                w["file"].as_str()?.to_string(),
            ))
        })
        .filter(|(id, _)| id != without)
        .map(|(id, file)| (id, fill_dir.join(file).display().to_string()))
        .collect())
}

fn fill_dt(ctx: &Ctx, meta: &Value) -> Result<f64, EngineError> {
    meta["scene"]["dt"]
        .as_f64()
        .ok_or_else(|| failed(ctx.rig, "fill.json lacks scene.dt"))
}

// ---------------------------------------------------------------- double cell

/// Opens the gate (the fill's gate mesh is not redefined) and measures the
/// drained and poured angles once the material has settled.
pub(super) fn double_cell(ctx: &Ctx, fill_dir: &Path) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let g = cell(&ctx.settings);
    let meta = read_meta(rig, fill_dir)?;
    let dt = fill_dt(ctx, &meta)?;
    let walls = fill_walls(ctx, fill_dir, "cad_gate")?;
    let mut s = ctx.restarted("double cell (B.3)", fill_dir)?;
    let m = ctx.model();
    let mut ids: Vec<&str> = Vec::new();
    for (id, file) in &walls {
        s.mesh(id, file, WALL_TYPE, false);
        ids.push(id);
    }
    s.walls(m, &ids);
    s.dynamics(dt, ctx.spheres.len());
    let settle_time = ctx.s("settle_time");
    s.settle("drain", settle_time, 0.2, ctx.s("settle_ke_per_clump"), dt);
    s.write_dump("final.dump");
    ctx.report("drain", 0.0, settle_time);
    let log = ctx.run(rig, &s)?;
    let dump = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;
    let (pos, radii) = dump.sphere_arrays();
    let r = ctx.r_max;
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
        particle_size: Some(ctx.clump_length),
        ..PlanarConfig::default()
    };
    let cell_size = ctx.s("surface_cell_mm") * 1e-3;
    if cell_size > 0.0 {
        cfg.surface.cell_size = Some(cell_size);
    }
    cfg.surface.min_points = ctx.s("surface_min_points") as usize;
    let angles = double_cell_angles(&pos, &radii, &layout, &cfg)
        .map_err(|m| failed(rig, format!("double cell angles: {m}")))?;
    let mut details = ctx.details(&log, dump.bodies().len());
    details["dt"] = json!(dt);
    details["angles"] = serde_json::to_value(&angles).expect("serialises");
    details["angle_warnings"] = json!(
        angles
            .warnings
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
    );
    details["fill"] =
        json!({"clumps": meta["clumps"], "phases": meta["phases"], "warnings": meta["warnings"]});
    let mut responses = std::collections::BTreeMap::new();
    if angles.drained_mean_deg.is_finite() {
        responses.insert("drained_angle".to_string(), angles.drained_mean_deg);
    }
    if angles.poured_mean_deg.is_finite() {
        responses.insert("poured_angle".to_string(), angles.poured_mean_deg);
    }
    Ok(SimOutput {
        stats: Default::default(),
        responses,
        series: Default::default(),
        files: vec![
            format!("{rig}.in"),
            format!("{rig}.log"),
            "final.dump".into(),
        ],
        details,
    })
}

// ---------------------------------------------------------------- silo and chute

/// The discharge dumps' columns (fewer than [`crate::script::DUMP_COLUMNS`]:
/// hundreds of them are written and read).
const SAMPLE_COLUMNS: &str = "id id_multisphere x y z radius mass";

/// Opens the gate; the silo's mass against time, and for the chute the
/// mass remaining on it (the embedded `silo::run`).
pub(super) fn silo(ctx: &Ctx, fill_dir: &Path, with_chute: bool) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let g = silo_dims(&ctx.settings);
    let meta = read_meta(rig, fill_dir)?;
    let dt = fill_dt(ctx, &meta)?;
    let walls = fill_walls(ctx, fill_dir, "cad_gate")?;
    let opening = Dump::read(&fill_dir.join("fill.dump")).map_err(dump_err(rig))?;
    let (hx, hy) = (0.5 * g.bin_x, 0.5 * g.bin_y);
    let in_silo = |p: &[f64; 3]| p[2] > 0.0 && p[0].abs() <= hx && p[1].abs() <= hy;
    let mut s = ctx.restarted(if with_chute { "chute" } else { "silo" }, fill_dir)?;
    let m = ctx.model();
    let chute = with_chute.then(|| chute_geometry(&ctx.settings));
    let mut files = Vec::new();
    let mut ids: Vec<&str> = Vec::new();
    for (id, file) in &walls {
        s.mesh(id, file, WALL_TYPE, false);
        ids.push(id);
    }
    s.walls(m, &ids);
    s.dynamics(dt, ctx.spheres.len());
    if let Some((mesh, _, bottom)) = &chute {
        // The fill's box knows nothing of the chute: widen it to hold the
        // chute and put its floor where the embedded run removes fallen
        // clumps (0.05 m below the chute). LIGGGHTS changes the box of a
        // restart only after a run has taken up the restart's per-atom
        // data; `run 0` integrates nothing.
        let (lo, hi) = mesh.bounds();
        let l = ctx.clump_length;
        let bx = |k: &str| -> Result<[f64; 3], EngineError> {
            serde_json::from_value(meta["box"][k].clone())
                .map_err(|e| failed(rig, format!("fill.json: box.{k}: {e}")))
        };
        let (blo, bhi) = (bx("lo")?, bx("hi")?);
        s.cmd("run 0");
        s.cmd(format!(
            "change_box all x final {} {} y final {} {} z final {} {} units box",
            num(lo.x.min(blo[0]) - 2.0 * l),
            num(hi.x.max(bhi[0]) + 2.0 * l),
            num(lo.y.min(blo[1]) - 2.0 * l),
            num(hi.y.max(bhi[1]) + 2.0 * l),
            num(bottom - 0.05),
            num(bhi[2])
        ));
        let file = ctx.stl("chute", mesh)?;
        files.push(file.clone());
        s.mesh("cad_chute", &file, WALL_TYPE, false);
        ids.push("cad_chute");
        s.unwalls().walls(m, &ids);
    }
    // The stop tests count atoms in the silo (LIGGGHTS's `count` is per
    // atom): they only decide when the record may end, well after the
    // flow-rate window; the record itself counts clumps by centre of mass.
    let atoms0 = opening
        .spheres
        .iter()
        .filter(|x| in_silo(&x.position))
        .count();
    let empty_frac = ctx.s("empty_fraction");
    s.cmd(format!(
        "region silo block {} {} {} {} 0. INF units box",
        num(-hx),
        num(hx),
        num(-hy),
        num(hy)
    ));
    s.cmd("variable nsilo equal count(all,silo)");
    // The embedded rule for "drained": the silo holds less than
    // empty_fraction of its mass and either nothing or only clumps at rest
    // (mean translational kinetic energy per clump below
    // settle_ke_per_clump: a hang-up), and, without a chute, nothing is
    // still falling from the outlet. LIGGGHTS gives every sphere its whole
    // clump's mass, so the per-atom kinetic energy summed over the silo,
    // against the threshold times the atoms there, is the per-clump test
    // (the factor of spheres per clump cancels; the spheres' orbital speed
    // about a turning clump's centre makes it slightly stricter).
    let ke_rest = ctx.s("settle_ke_per_clump");
    s.cmd("compute kea all ke/atom");
    s.cmd("compute kesilo all reduce/region silo sum c_kea");
    s.cmd("variable kesilo equal c_kesilo");
    s.cmd(format!("variable kelim equal {}*v_nsilo", num(ke_rest)));
    s.cmd("variable nout equal atoms-v_nsilo");
    // The thermo line of every run's last step makes the computes current
    // for the tests between runs.
    s.cmd("thermo_style custom step atoms v_simtime v_ke v_kesilo cpu")
        .cmd("thermo_modify lost ignore norm no");
    let max_time = ctx.s("max_time");
    let every = ((ctx.s("sample_every") / dt).round() as u64).max(1);
    let n = ((max_time / dt).round() as u64).div_ceil(every);
    s.cmd(format!("variable k loop {n}"));
    s.cmd("label discharge");
    s.cmd(format!("run {every}"));
    s.cmd(format!(
        "write_dump all custom sample_${{k}}.dump {SAMPLE_COLUMNS}"
    ));
    let drained = format!(
        "${{nsilo}} <= {} && (${{nsilo}} == 0 || ${{kesilo}} < ${{kelim}})",
        num(empty_frac * atoms0 as f64)
    );
    let drained = if with_chute {
        drained
    } else {
        format!("{drained} && ${{nout}} == 0")
    };
    s.cmd(format!("if \"{drained}\" then \"jump SELF empty\""));
    s.cmd("next k");
    s.cmd("jump SELF discharge");
    s.cmd("print \"demflow-phase discharge 0 ${simtime}\"");
    s.cmd("jump SELF done");
    s.cmd("label empty");
    s.cmd("print \"demflow-phase discharge 1 ${simtime}\"");
    if with_chute {
        // Once the silo is empty the run goes on, on the same time budget,
        // until the flow on the chute has stopped (checked at every sample,
        // the empty one included, as the embedded run does).
        s.cmd("label rest");
        s.cmd(format!(
            "if \"${{keclump}} < {}\" then \"jump SELF rested\"",
            num(ke_rest)
        ));
        s.cmd("next k");
        s.cmd("jump SELF rest_run");
        s.cmd("print \"demflow-phase chute_rest 0 ${simtime}\"");
        s.cmd("jump SELF done");
        s.cmd("label rest_run");
        s.cmd(format!("run {every}"));
        s.cmd(format!(
            "write_dump all custom sample_${{k}}.dump {SAMPLE_COLUMNS}"
        ));
        s.cmd("jump SELF rest");
        s.cmd("label rested");
        s.cmd("print \"demflow-phase chute_rest 1 ${simtime}\"");
    }
    s.cmd("label done");
    s.write_dump("final.dump");
    ctx.report("discharge", 0.0, max_time);
    let log = ctx.run(rig, &s)?;
    let last = Dump::read(&ctx.out_dir.join("final.dump")).map_err(dump_err(rig))?;

    // The record, from the opening state and every sample dump.
    let region = chute.as_ref().map(|c| c.1);
    let measure = |d: &Dump| -> (f64, f64) {
        let bodies = d.bodies();
        let silo_mass = bodies
            .iter()
            .filter(|b| in_silo(&b.com))
            .map(|b| b.mass)
            .sum();
        let on_chute = region.map_or(0.0, |r| {
            bodies
                .iter()
                .filter(|b| r.contains(b.com))
                .map(|b| b.mass)
                .sum()
        });
        (silo_mass, on_chute)
    };
    let mut samples: Vec<(u64, std::path::PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(ctx.out_dir).map_err(io_err(ctx.out_dir))? {
        let p = entry.map_err(io_err(ctx.out_dir))?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if let Some(k) = name
            .strip_prefix("sample_")
            .and_then(|r| r.strip_suffix(".dump"))
            .and_then(|k| k.parse::<u64>().ok())
        {
            samples.push((k, p));
        }
    }
    samples.sort();
    let step0 = opening.step;
    let (m0, c0) = measure(&opening);
    let mut series: Vec<(f64, f64)> = vec![(0.0, m0)];
    let mut rows: Vec<Vec<f64>> = vec![vec![0.0, m0, c0]];
    let mut snaps: Vec<(f64, std::path::PathBuf)> = Vec::new();
    for (_, p) in &samples {
        let d = Dump::read(p).map_err(dump_err(rig))?;
        let (ms, mc) = measure(&d);
        let t = (d.step.saturating_sub(step0)) as f64 * dt;
        series.push((t, ms));
        rows.push(vec![t, ms, mc]);
        snaps.push((ms, p.clone()));
    }
    // Snapshots at the embedded rig's mass fractions: the first sample at or
    // below each fraction is kept (the opening state is the fill's dump),
    // every other sample dump is deleted.
    let fractions = DEFAULT_SNAPSHOT_FRACTIONS;
    let mut keep = std::collections::BTreeSet::new();
    let mut out_files: Vec<String> = Vec::new();
    for &fr in &fractions[1..] {
        if let Some((_, p)) = snaps.iter().find(|(ms, _)| *ms <= fr * m0) {
            let name = format!("particles_frac_{fr:.3}.dump");
            keep.insert(p.clone());
            std::fs::copy(p, ctx.out_dir.join(&name)).map_err(io_err(p))?;
            out_files.push(name);
        }
    }
    for (_, p) in &samples {
        std::fs::remove_file(p).map_err(io_err(p))?;
    }
    demflow_rigs::common::write_csv(
        &ctx.out_dir.join("discharge.csv"),
        &["time_s", "silo_mass_kg", "chute_mass_kg"],
        &rows,
    )?;
    let phases = phases_from_log(&log.log);
    let empty = phases.iter().any(|p| p.phase == "discharge" && p.settled);
    let mut details = ctx.details(&log, 0);
    details["dt"] = json!(dt);
    // The first sample at or below empty_fraction of the initial mass (the
    // embedded `empty_at`, by centre of mass).
    let empty_at = series
        .iter()
        .find(|(_, m)| *m <= empty_frac * m0)
        .map(|(t, _)| *t);
    if !empty {
        let w = match empty_at {
            None => format!(
                "the silo did not empty to {empty_frac} of its mass within max_time = {max_time} s (the outlet may have arched)"
            ),
            Some(_) => format!(
                "the silo emptied to {empty_frac} of its mass but its last clumps were still moving at max_time = {max_time} s"
            ),
        };
        details["warnings"]
            .as_array_mut()
            .expect("array")
            .push(json!(w));
    }
    let mut responses = std::collections::BTreeMap::new();
    let mut extra = json!({});
    match mass_flow_rate(&series, ctx.s("flow_window_lo"), ctx.s("flow_window_hi")) {
        Ok(rate) => {
            responses.insert("mass_flow_rate".to_string(), rate.rate);
            extra["mass_flow_rate"] = serde_json::to_value(&rate).expect("serialises");
        }
        Err(e) if !with_chute => return Err(failed(rig, format!("mass flow rate: {e}"))),
        Err(e) => extra["mass_flow_rate_error"] = json!(e.to_string()),
    }
    if let Ok(snaps) = snapshot_times(&series, &fractions) {
        extra["snapshots"] = serde_json::to_value(&snaps).expect("serialises");
    }
    details["clumps"] = json!(last.bodies().len());
    if let Some(region) = region {
        let (coms, masses) = last.body_arrays();
        let rm = mass_in_region(&coms, &masses, &region)
            .map_err(|e| failed(rig, format!("remaining mass: {e}")))?;
        responses.insert("remaining_mass".to_string(), rm.mass);
        extra["remaining"] = serde_json::to_value(&rm).expect("serialises");
    }
    details["discharge"] = extra;
    details["initial_mass"] = json!(m0);
    details["empty_at"] = json!(empty_at);
    details["drained_at"] = json!(
        phases
            .iter()
            .find(|p| p.phase == "discharge" && p.settled)
            .map(|p| p.time - step0 as f64 * dt)
    );
    details["retained_in_silo_kg"] = json!(
        last.bodies()
            .iter()
            .filter(|b| in_silo(&b.com))
            .map(|b| b.mass)
            .sum::<f64>()
    );
    details["fill"] = json!({"clumps": meta["clumps"], "mass": meta["mass"], "phases": meta["phases"], "warnings": meta["warnings"]});
    let mut all_files = vec![
        format!("{rig}.in"),
        format!("{rig}.log"),
        "final.dump".to_string(),
        "discharge.csv".to_string(),
    ];
    all_files.extend(files);
    all_files.extend(out_files);
    Ok(SimOutput {
        stats: Default::default(),
        responses,
        series: [("discharge".to_string(), "discharge.csv".to_string())]
            .into_iter()
            .collect(),
        files: all_files,
        details,
    })
}
