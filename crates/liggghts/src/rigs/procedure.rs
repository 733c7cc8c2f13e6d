//! Rig procedures (`demflow_rigs::procedure`) translated into LIGGGHTS
//! input scripts, step by step: the same rig file the embedded engine
//! interprets, the same meshes (written as STL), the same measurement code
//! on the dumps.
//!
//! | step | LIGGGHTS |
//! | --- | --- |
//! | walls, `add_wall` | `fix mesh/surface` + `fix wall/gran` over every present mesh |
//! | `motion` | `fix move/mesh` (`linear`, `rotate … period`), replaced on a change |
//! | `insert` | `fix insert/rate/region`, every 0.01 s; LIGGGHTS places the clump's centre in the region (its default, as in the built-in rigs' scripts), the embedded engine every sphere: a region needs half a clump length of room to the walls |
//! | `run` | `run N`; with `settle`, the chunked settle loop of the built-in rigs |
//! | `run` with `sample` | a loop of `run every` + `write_dump sample_i.dump` |
//! | `remove_wall` | `unfix` of its move and mesh, `wall/gran` redefined |
//! | `remove_below` | the box floor at that level (atoms leaving are deleted with their clump) |
//!
//! `delete_below` (selecting clumps by their centre of mass) needs a second
//! invocation, as the built-in fills do; it is not translated yet and a rig
//! that uses it is refused on this engine with that reason.

use std::path::Path;

use demflow_engine_api::{EngineError, ProgressSink, SimOutput, SimRequest};
use demflow_rigs::procedure::embedded::{particle_quantities, problem_err, target_time};
use demflow_rigs::procedure::geometry::{ResolvedMotion, motion, region, wall_mesh};
use demflow_rigs::procedure::measure::{ParticleArrays, Sampled, measure, responses};
use demflow_rigs::procedure::resolve::Resolved;
use demflow_rigs::procedure::{Step, WallDef, WallMaterial};
use demflow_rigs::{RigFile, Settings};
use serde_json::{Value as Json, json};

use crate::dump::Dump;
use crate::run::Launcher;
use crate::script::{PARTICLE_TYPE, Script, WALL_TYPE, num, prime_seed};

use super::ctx::{Ctx, dump_err, failed};

/// The meshes present, in the order they were added (`wall/gran` lists them).
struct Walls {
    present: Vec<String>,
    moving: Vec<String>,
}

impl Walls {
    fn ids(&self) -> Vec<String> {
        self.present.iter().map(|n| format!("cad_{n}")).collect()
    }

    fn redefine(&self, s: &mut Script, ctx: &Ctx, had_walls: bool) {
        if had_walls {
            s.unwalls();
        }
        let ids = self.ids();
        if !ids.is_empty() {
            let refs: Vec<&str> = ids.iter().map(String::as_str).collect();
            s.walls(ctx.model(), &refs);
        }
    }
}

fn move_fix(s: &mut Script, wall: &str, m: ResolvedMotion) {
    match m {
        ResolvedMotion::Fixed => {}
        ResolvedMotion::Linear(v) => {
            s.cmd(format!(
                "fix mv_{wall} all move/mesh mesh cad_{wall} linear {} {} {}",
                num(v[0]),
                num(v[1]),
                num(v[2])
            ));
        }
        ResolvedMotion::Rotate {
            origin,
            axis,
            period,
        } => {
            s.cmd(format!(
                "fix mv_{wall} all move/mesh mesh cad_{wall} rotate origin {} {} {} axis {} {} {} period {}",
                num(origin[0]),
                num(origin[1]),
                num(origin[2]),
                num(axis[0]),
                num(axis[1]),
                num(axis[2]),
                num(period)
            ));
        }
    }
}

/// What translating one rig file reads: the run's context, the file and
/// its resolved scope.
struct Translation<'a> {
    ctx: &'a Ctx<'a>,
    file: &'a RigFile,
    res: &'a Resolved,
}

fn add_wall(
    t: &Translation,
    s: &mut Script,
    walls: &mut Walls,
    w: &WallDef,
    at: &str,
    files: &mut Vec<String>,
) -> Result<(), EngineError> {
    let (ctx, res) = (t.ctx, t.res);
    let pe = problem_err(t.file);
    let mesh = wall_mesh(w, res, at).map_err(&pe)?;
    let stl = ctx.stl(&format!("mesh_{}", w.name), &mesh)?;
    let atom_type = match w.material {
        WallMaterial::Wall => WALL_TYPE,
        WallMaterial::Particle => PARTICLE_TYPE,
    };
    s.mesh(&format!("cad_{}", w.name), &stl, atom_type, false);
    let had = !walls.present.is_empty();
    walls.present.push(w.name.clone());
    walls.redefine(s, ctx, had);
    if let Some(m) = &w.motion {
        let m = motion(m, res, &format!("{at}.motion")).map_err(&pe)?;
        if m != ResolvedMotion::Fixed {
            move_fix(s, &w.name, m);
            walls.moving.push(w.name.clone());
        }
    }
    files.push(stl);
    Ok(())
}

/// Runs the rig file `file` for `request` in LIGGGHTS.
pub fn run(
    launcher: &Launcher,
    file: &RigFile,
    request: &SimRequest,
    out_dir: &Path,
    progress: &dyn ProgressSink,
) -> Result<SimOutput, EngineError> {
    let rig = request.rig.as_str();
    let procedure = file.procedure.as_ref().ok_or_else(|| {
        failed(
            rig,
            format!("{} has no `procedure:` section to run", file.origin),
        )
    })?;
    let pe = problem_err(file);
    let settings = Settings::resolve_with(file, &request.settings)?;
    let used = demflow_rigs::common::all_parameters(request.material_state);
    let ctx = Ctx::of_request(request, settings, &used, launcher, out_dir, progress)?;
    let radii: Vec<f64> = ctx.spheres.iter().map(|(_, r)| *r).collect();
    let clump_mass = ctx.clump_volume * ctx.params.rho_p;
    let quantities = particle_quantities(
        ctx.dt,
        ctx.clump_length,
        ctx.clump_volume,
        clump_mass,
        &radii,
    );
    let res = Resolved::new(procedure, &ctx.settings.values, &quantities).map_err(&pe)?;
    if let Some(i) = procedure
        .steps
        .iter()
        .position(|s| matches!(s, Step::DeleteBelow(_)))
    {
        return Err(failed(
            rig,
            format!(
                "{}: procedure.steps[{i}] is `delete_below`, which the LIGGGHTS engine does not translate yet (it needs a second invocation that deletes clumps by id, as the built-in fills do); run this rig on the embedded engine",
                file.origin
            ),
        ));
    }
    let mut lo = res
        .vec3(&procedure.domain.min, "procedure.domain.min")
        .map_err(&pe)?;
    let hi = res
        .vec3(&procedure.domain.max, "procedure.domain.max")
        .map_err(&pe)?;
    if let Some(z) = &procedure.remove_below {
        // Atoms leaving the fixed boundary are deleted, and with them their
        // clump: the box floor is the removal level.
        lo[2] = res.num(z, "procedure.remove_below").map_err(&pe)?;
    }
    if !(0..3).all(|k| lo[k] < hi[k]) {
        return Err((pe)(demflow_rigs::procedure::Problem {
            field: "procedure.domain".into(),
            message: format!("min {lo:?} must lie below max {hi:?} on every axis"),
        }));
    }
    let title = format!("{rig} ({})", file.origin);
    let mut s = ctx.fresh(&title, lo, hi);
    let mut files = vec![format!("{rig}.in"), format!("{rig}.log")];
    let mut walls = Walls {
        present: Vec::new(),
        moving: Vec::new(),
    };
    let tr = Translation {
        ctx: &ctx,
        file,
        res: &res,
    };
    for (i, w) in procedure.walls.iter().enumerate() {
        add_wall(
            &tr,
            &mut s,
            &mut walls,
            w,
            &format!("procedure.walls[{i}]"),
            &mut files,
        )?;
    }
    s.dynamics(ctx.dt, ctx.spheres.len());
    let insert_every = ((0.01 / ctx.dt).round() as u64).max(1);
    // Sampled steps: (measurement names, number of samples, steps between).
    let mut sampled_steps: Vec<(Vec<String>, usize, u64, String)> = Vec::new();
    let mut n_insert = 0;
    for (i, step) in procedure.steps.iter().enumerate() {
        let at = format!("procedure.steps[{i}]");
        match step {
            Step::Insert(ins) => {
                let at = format!("{at}.insert");
                n_insert += 1;
                let rname = format!("ins{n_insert}");
                match region(&ins.region, &res, &format!("{at}.region")).map_err(&pe)? {
                    demflow_dem::Region::Box { min, max } => s.cmd(format!(
                        "region {rname} block {} {} {} {} {} {} units box",
                        num(min.x),
                        num(max.x),
                        num(min.y),
                        num(max.y),
                        num(min.z),
                        num(max.z)
                    )),
                    demflow_dem::Region::Cylinder {
                        center,
                        radius,
                        z_min,
                        z_max,
                    } => s.cmd(format!(
                        "region {rname} cylinder z {} {} {} {} {} units box",
                        num(center.x),
                        num(center.y),
                        num(radius),
                        num(z_min),
                        num(z_max)
                    )),
                };
                let count = res
                    .count(&ins.count, &format!("{at}.count"), 1)
                    .map_err(&pe)?;
                let rate = res
                    .positive(&ins.rate, &format!("{at}.rate"))
                    .map_err(&pe)?;
                let v = match &ins.velocity {
                    Some(v) => res.vec3(v, &format!("{at}.velocity")).map_err(&pe)?,
                    None => [0.0; 3],
                };
                s.cmd(format!(
                    "fix {rname} all insert/rate/region seed {} distributiontemplate pdd nparticles {count} particlerate {} insert_every {insert_every} overlapcheck yes vel constant {} {} {} region {rname} ntry_mc 10000",
                    prime_seed(ctx.seed, ins.stream),
                    num(rate),
                    num(v[0]),
                    num(v[1]),
                    num(v[2])
                ));
            }
            Step::Run(r) => {
                let time = res
                    .non_negative(&r.time, &format!("{at}.run.time"))
                    .map_err(&pe)?;
                if !r.sample.is_empty() {
                    // The embedded engine samples after every `every` steps of
                    // the phase's ones: the same count here.
                    let every = res.sample_steps(r, &at, ctx.dt).map_err(&pe)?;
                    let total = ((time / ctx.dt).round() as u64).max(1);
                    let n = (total / every) as usize;
                    if n == 0 {
                        return Err(failed(
                            rig,
                            format!(
                                "`{}` samples every {} s but lasts {time} s: no sample",
                                r.phase,
                                every as f64 * ctx.dt
                            ),
                        ));
                    }
                    let tag = format!("s{i}");
                    s.cmd(format!("variable {tag} loop {n}"));
                    s.cmd(format!("label loop_{tag}"));
                    s.cmd(format!("run {every}"));
                    s.cmd(format!(
                        "write_dump all custom sample_{tag}_${{{tag}}}.dump {}",
                        crate::script::DUMP_COLUMNS
                    ));
                    s.cmd(format!("next {tag}"));
                    s.cmd(format!("jump SELF loop_{tag}"));
                    let rest = total - every * n as u64;
                    if rest > 0 {
                        s.cmd(format!("run {rest}"));
                    }
                    s.cmd(format!(
                        "print \"demflow-phase {} 0 ${{simtime}}\"",
                        r.phase
                    ));
                    sampled_steps.push((r.sample.clone(), n, every, tag));
                } else if let Some((ke, min)) = res.settle(r, &at).map_err(&pe)? {
                    s.settle(&r.phase, time, min, ke, ctx.dt);
                } else {
                    s.run_time(time, ctx.dt);
                    s.cmd(format!(
                        "print \"demflow-phase {} 0 ${{simtime}}\"",
                        r.phase
                    ));
                }
            }
            Step::Motion { wall, motion: m } => {
                let m = motion(m, &res, &format!("{at}.motion.motion")).map_err(&pe)?;
                if let Some(k) = walls.moving.iter().position(|w| w == wall) {
                    s.cmd(format!("unfix mv_{wall}"));
                    walls.moving.remove(k);
                }
                if m != ResolvedMotion::Fixed {
                    move_fix(&mut s, wall, m);
                    walls.moving.push(wall.clone());
                }
            }
            Step::AddWall(w) => add_wall(
                &tr,
                &mut s,
                &mut walls,
                w,
                &format!("{at}.add_wall"),
                &mut files,
            )?,
            Step::RemoveWall(name) => {
                if let Some(k) = walls.moving.iter().position(|w| w == name) {
                    s.cmd(format!("unfix mv_{name}"));
                    walls.moving.remove(k);
                }
                s.unwalls();
                s.cmd(format!("unfix cad_{name}"));
                walls.present.retain(|w| w != name);
                walls.redefine(&mut s, &ctx, false);
            }
            Step::DeleteBelow(_) => unreachable!("refused above"),
        }
    }
    s.write_dump("final.dump");
    files.push("final.dump".into());
    ctx.report("liggghts", 0.0, target_time(procedure, &res).map_err(&pe)?);
    let log = ctx.run(rig, &s)?;

    let arrays_of = |dump: &Dump| {
        let (positions, radii) = dump.sphere_arrays();
        let (coms, masses) = dump.body_arrays();
        ParticleArrays {
            positions,
            radii,
            coms,
            masses,
        }
    };
    let mut sampled = Sampled::new();
    for (names, n, _every, tag) in &sampled_steps {
        for k in 1..=*n {
            let f = format!("sample_{tag}_{k}.dump");
            let dump = Dump::read(&out_dir.join(&f)).map_err(dump_err(rig))?;
            let arrays = arrays_of(&dump);
            let view = arrays.view();
            let t = dump.step as f64 * ctx.dt;
            for name in names {
                let m = measure(name, &procedure.measure[name], &res, &view).map_err(|p| {
                    failed(
                        rig,
                        format!(
                            "sample of `{name}` at t = {t:.4} s ({f}): {} ({})",
                            p.message, p.field
                        ),
                    )
                })?;
                sampled.entry(name.clone()).or_default().push((t, m));
            }
            files.push(f);
        }
    }
    let dump = Dump::read(&out_dir.join("final.dump")).map_err(dump_err(rig))?;
    let arrays = arrays_of(&dump);
    let (responses, measured) = responses(procedure, &sampled, &res, &arrays.view())
        .map_err(|p| failed(rig, format!("{}: {} ({})", file.origin, p.message, p.field)))?;
    let mut details = ctx.details(&log, arrays.coms.len());
    details["measurements"] = Json::Object(measured);
    details["rig_file"] = json!(file.origin);
    Ok(SimOutput {
        stats: ctx.take_stats(),
        responses,
        series: Default::default(),
        files,
        details,
    })
}
