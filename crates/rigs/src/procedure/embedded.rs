//! The embedded engine's interpreter of rig procedures: each step calls one
//! reusable primitive of `demflow-dem` or of the rig runner ([`Runner`]),
//! so a file rig gets the same time series, settling criterion, progress
//! reports and checkpoints as the built-in rigs.

use std::collections::{BTreeMap, BTreeSet};
use std::ops::ControlFlow;
use std::sync::Mutex;

use demflow_dem::{InsertionSpec, Vec3, Wall, WallId, World};
use demflow_engine_api::{EngineError, SimOutput};
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use super::geometry::{motion, region, wall_mesh};
use super::measure::{Measured, ParticleArrays, Sampled, measure, responses};
use super::resolve::Resolved;
use super::{Problem, Procedure, Step, Tracked, WallDef, WallMaterial};
use crate::common::{Runner, Scene, Settle, base_details, dem_err, sub_seed, write_final};
use crate::settings::RigFile;
use crate::{RunCtx, failed};

/// A problem of the rig file as the engine's error: the file, the field and
/// what is expected.
pub fn problem_err(file: &RigFile) -> impl Fn(Problem) -> EngineError + '_ {
    move |p| EngineError::InvalidSetting {
        rig: file.rig.clone(),
        field: p.field,
        message: format!("{}: {}", file.origin, p.message),
    }
}

/// Phase names are `&'static str` in the progress reports and the runner;
/// a file's names are interned once each (a handful per rig file).
fn intern(name: &str) -> &'static str {
    static NAMES: Mutex<BTreeSet<&'static str>> = Mutex::new(BTreeSet::new());
    let mut names = NAMES.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(n) = names.get(name) {
        return n;
    }
    let leaked: &'static str = Box::leak(name.to_string().into_boxed_str());
    names.insert(leaked);
    leaked
}

/// The particle quantities a procedure reads, from the run's scene.
pub fn particle_quantities(
    scene_dt: f64,
    clump_length: f64,
    clump_volume: f64,
    clump_mass: f64,
    radii: &[f64],
) -> Vec<(&'static str, f64)> {
    vec![
        ("clump_length", clump_length),
        ("clump_volume", clump_volume),
        ("clump_mass", clump_mass),
        ("r_max", radii.iter().copied().fold(0.0, f64::max)),
        ("r_min", radii.iter().copied().fold(f64::INFINITY, f64::min)),
        ("dt", scene_dt),
    ]
}

/// The simulated time a procedure aims for: the sum of its run steps' times.
pub fn target_time(p: &Procedure, res: &Resolved) -> Result<f64, Problem> {
    let mut t = 0.0;
    for (i, s) in p.steps.iter().enumerate() {
        if let Step::Run(r) = s {
            t += res.non_negative(&r.time, &format!("procedure.steps[{i}].run.time"))?;
        }
    }
    Ok(t)
}

/// Samples taken during one run step (serialisable: they are checkpointed
/// with the phase).
#[derive(Debug, Default, Serialize, Deserialize)]
struct Samples {
    taken: Vec<(String, f64, f64, Json)>,
    error: Option<String>,
}

fn arrays_of(w: &World) -> ParticleArrays {
    let positions = w
        .sphere_positions()
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    let radii = w.sphere_radii().to_vec();
    let (coms, masses) = w
        .bodies()
        .map(|b| ([b.position.x, b.position.y, b.position.z], b.mass))
        .unzip();
    ParticleArrays {
        positions,
        radii,
        coms,
        masses,
    }
}

fn add_wall(
    scene: &mut Scene,
    walls: &mut BTreeMap<String, WallId>,
    w: &WallDef,
    res: &Resolved,
    at: &str,
    file: &RigFile,
) -> Result<(), EngineError> {
    let pe = problem_err(file);
    let mesh = wall_mesh(w, res, at).map_err(&pe)?;
    let material = match w.material {
        WallMaterial::Wall => scene.wall,
        WallMaterial::Particle => scene.particle,
    };
    let mut wall = Wall::mesh(&w.name, mesh, material);
    if let Some(m) = &w.motion {
        wall = wall.with_motion(
            motion(m, res, &format!("{at}.motion"))
                .map_err(&pe)?
                .to_dem(),
        );
    }
    let id = scene.world.add_wall(wall).map_err(dem_err(&file.rig))?;
    walls.insert(w.name.clone(), id);
    Ok(())
}

/// Adds the time-series column `name` to the runner's record.
fn track(runner: &mut Runner, name: &str, t: &Tracked, res: &Resolved) -> Result<(), Problem> {
    let at = format!("procedure.series.{name}");
    match t {
        Tracked::MassInCylinder {
            centre,
            radius,
            z_min,
            z_max,
        } => {
            let at = format!("{at}.mass_in_cylinder");
            let (cx, cy) = (
                res.num(&centre[0], &format!("{at}.centre[0]"))?,
                res.num(&centre[1], &format!("{at}.centre[1]"))?,
            );
            let r = res.positive(radius, &format!("{at}.radius"))?;
            let (z0, z1) = (
                res.num(z_min, &format!("{at}.z_min"))?,
                res.num(z_max, &format!("{at}.z_max"))?,
            );
            let r2 = r * r;
            // The criterion of `demflow_measure::bulk_density`: the centre
            // of mass inside, so that the last sample equals the response's mass.
            runner.series.track(name, move |w| {
                w.bodies()
                    .filter(|b| {
                        let p = b.position;
                        let (dx, dy) = (p.x - cx, p.y - cy);
                        dx * dx + dy * dy <= r2 && p.z >= z0 && p.z <= z1
                    })
                    .map(|b| b.mass)
                    .sum()
            });
        }
        Tracked::TopOfParticles => runner.series.track(name, |w| {
            w.spheres()
                .map(|p| p.position.z + p.radius)
                .fold(f64::NAN, f64::max)
        }),
        Tracked::WallPosition { wall, axis, start } => {
            let start = res.num(start, &format!("{at}.wall_position.start"))?;
            let (wall, k) = (wall.clone(), axis.index());
            runner.series.track(name, move |w| {
                w.live_walls()
                    .into_iter()
                    .find(|&id| w.wall_name(id) == Some(wall.as_str()))
                    .and_then(|id| w.wall_displacement(id))
                    .map_or(f64::NAN, |d| start + d[k])
            });
        }
    }
    Ok(())
}

/// Runs the procedure of `file` for `ctx`.
pub fn run(ctx: &RunCtx, file: &RigFile) -> Result<SimOutput, EngineError> {
    let rig = ctx.rig;
    let procedure = file.procedure.as_ref().ok_or_else(|| {
        failed(
            rig,
            format!("{} has no `procedure:` section to run", file.origin),
        )
    })?;
    let pe = problem_err(file);
    let s = &ctx.settings;
    let mut scene = Scene::new(rig, &ctx.params, ctx.particle, s, ctx.threads)?;
    let radii: Vec<f64> = ctx
        .particle
        .simulated_spheres()
        .iter()
        .map(|s| s.radius)
        .collect();
    let quantities = particle_quantities(
        scene.dt,
        scene.clump_length,
        scene.clump_volume,
        scene.clump_mass,
        &radii,
    );
    let res = Resolved::new(procedure, &s.values, &quantities).map_err(&pe)?;
    let mut runner = Runner::new(ctx, target_time(procedure, &res).map_err(&pe)?)?;
    if let Some(z) = &procedure.remove_below {
        runner.kill_below = Some(res.num(z, "procedure.remove_below").map_err(&pe)?);
    }
    for (name, t) in &procedure.series {
        track(&mut runner, name, t, &res).map_err(&pe)?;
    }
    let mut walls = BTreeMap::new();
    for (i, w) in procedure.walls.iter().enumerate() {
        add_wall(
            &mut scene,
            &mut walls,
            w,
            &res,
            &format!("procedure.walls[{i}]"),
            file,
        )?;
    }
    let e = dem_err(rig);
    let mut sampled = Sampled::new();
    for (i, step) in procedure.steps.iter().enumerate() {
        let at = format!("procedure.steps[{i}]");
        match step {
            Step::Insert(ins) => {
                let at = format!("{at}.insert");
                let velocity = match &ins.velocity {
                    Some(v) => res.vec3(v, &format!("{at}.velocity")).map_err(&pe)?,
                    None => [0.0; 3],
                };
                let dt = scene.dt;
                scene
                    .world
                    .add_insertion(InsertionSpec {
                        template: scene.template,
                        region: region(&ins.region, &res, &format!("{at}.region")).map_err(&pe)?,
                        count: res
                            .count(&ins.count, &format!("{at}.count"), 1)
                            .map_err(&pe)?,
                        rate: Some(
                            res.positive(&ins.rate, &format!("{at}.rate"))
                                .map_err(&pe)?,
                        ),
                        // Every 0.01 s of simulated time, as the built-in rigs and
                        // the LIGGGHTS translation (`insert_every`).
                        insert_every: ((0.01 / dt).round() as u64).max(1),
                        velocity: Vec3::new(velocity[0], velocity[1], velocity[2]),
                        seed: sub_seed(ctx.seed, ins.stream),
                        max_attempts: 1000,
                    })
                    .map_err(&e)?;
            }
            Step::Run(r) => {
                let duration = res
                    .non_negative(&r.time, &format!("{at}.run.time"))
                    .map_err(&pe)?;
                let settle =
                    res.settle(r, &at)
                        .map_err(&pe)?
                        .map(|(ke_per_clump, min_duration)| Settle {
                            ke_per_clump,
                            min_duration,
                        });
                let phase = intern(&r.phase);
                if r.sample.is_empty() {
                    runner.phase(&mut scene.world, phase, duration, settle, 0, |_| {
                        ControlFlow::Continue(())
                    })?;
                    continue;
                }
                let every = res.sample_steps(r, &at, scene.dt).map_err(&pe)?;
                let mut samples = Samples::default();
                runner.phase_with(
                    &mut scene.world,
                    phase,
                    duration,
                    settle,
                    every,
                    &mut samples,
                    |w, st| {
                        let arrays = arrays_of(w);
                        let view = arrays.view();
                        for name in &r.sample {
                            match measure(name, &procedure.measure[name], &res, &view) {
                                Ok(m) => {
                                    st.taken.push((name.clone(), w.time(), m.value, m.details))
                                }
                                Err(p) => {
                                    st.error = Some(format!(
                                        "sample of `{name}` at t = {:.4} s: {} ({})",
                                        w.time(),
                                        p.message,
                                        p.field
                                    ));
                                    return ControlFlow::Break(());
                                }
                            }
                        }
                        ControlFlow::Continue(())
                    },
                )?;
                if let Some(msg) = samples.error {
                    return Err(failed(rig, msg));
                }
                for (name, t, value, details) in samples.taken {
                    sampled
                        .entry(name)
                        .or_default()
                        .push((t, Measured { value, details }));
                }
                for name in &r.sample {
                    if !sampled.contains_key(name) {
                        return Err(failed(
                            rig,
                            format!(
                                "`{name}` was to be sampled every {} s during `{}`, which ended before the first sample",
                                every as f64 * scene.dt,
                                r.phase
                            ),
                        ));
                    }
                }
            }
            Step::Motion { wall, motion: m } => {
                let id = walls[wall];
                let m = motion(m, &res, &format!("{at}.motion.motion")).map_err(&pe)?;
                scene.world.set_wall_motion(id, m.to_dem()).map_err(&e)?;
            }
            Step::AddWall(w) => add_wall(
                &mut scene,
                &mut walls,
                w,
                &res,
                &format!("{at}.add_wall"),
                file,
            )?,
            Step::RemoveWall(name) => {
                let id = walls.remove(name).expect("checked at load");
                scene.world.remove_wall(id).map_err(&e)?;
            }
            Step::DeleteBelow(z) => {
                let z = res.num(z, &format!("{at}.delete_below")).map_err(&pe)?;
                scene.remove_below(z);
            }
        }
    }

    let arrays = arrays_of(&scene.world);
    let (responses, measured) = responses(procedure, &sampled, &res, &arrays.view())
        .map_err(|p| failed(rig, format!("{}: {} ({})", file.origin, p.message, p.field)))?;
    let files = write_final(rig, &scene, ctx.out_dir, &[])?;
    let series = runner.write_series(ctx.out_dir, "time_series")?;
    let mut details = base_details(&scene, &runner, s);
    details["measurements"] = Json::Object(measured);
    details["rig_file"] = json!(file.origin);
    Ok(SimOutput {
        stats: runner.stats.clone(),
        responses,
        series,
        files,
        details,
    })
}
