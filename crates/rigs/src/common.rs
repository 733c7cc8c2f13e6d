//! What every rig shares: the DEM parameter set, the scene (materials,
//! pair table, scaled clump template, timestep), run phases with a
//! kinetic-energy stop criterion and progress reports, and the output files.

use std::collections::BTreeMap;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::Path;

use demflow_dem::{
    ClumpTemplate, DemError, Interaction, Material, MaterialId, Region, SimConfig, StopCondition,
    StopReason, TemplateId, Vec3, World,
};
use demflow_engine_api::{
    EngineError, MaterialState, ParamSet, Progress, ProgressSink, SimStats, params,
};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::RunCtx;
use crate::resume::{Checkpointer, MidPhase, PhaseEnd, RunnerState, restore_world};
use crate::settings::Settings;

/// Every canonical parameter the rigs read, by value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Young's modulus of the particle [Pa].
    pub e_particle: f64,
    /// Young's modulus of the walls [Pa].
    pub e_wall: f64,
    /// Poisson's ratio of the particle.
    pub nu_particle: f64,
    /// Poisson's ratio of the walls.
    pub nu_wall: f64,
    /// Restitution particle–particle.
    pub e_pp: f64,
    /// Restitution particle–wall.
    pub e_pw: f64,
    /// Sliding friction particle–wall.
    pub mu_pw_s: f64,
    /// Rolling friction particle–wall.
    pub mu_pw_r: f64,
    /// Sliding friction particle–particle.
    pub mu_pp_s: f64,
    /// Rolling friction particle–particle.
    pub mu_pp_r: f64,
    /// Particle density [kg/m³].
    pub rho_p: f64,
    /// Adhesion energy density particle–wall [J/m³] (0 when dry).
    pub ed_a: f64,
    /// Cohesion energy density particle–particle [J/m³] (0 when dry).
    pub ed_c: f64,
}

impl Params {
    /// Reads the parameters `used` from `set`; the others take their
    /// default from the parameter table, which the rig does not read (so a
    /// missing unused parameter is no error, a missing used one is). A run
    /// in a state that ignores a parameter (dry: `ed_a`, `ed_c`) takes the
    /// table's `DRY_VALUE` whatever the set says. Every value is then
    /// checked against the table's range: campaign validation decided it
    /// already, so this refuses only a request that bypassed validation.
    pub fn from_set(
        set: &ParamSet,
        used: &[String],
        state: MaterialState,
    ) -> Result<Params, EngineError> {
        let mut p = Params::table_defaults();
        for info in &params::TABLE {
            let value = if !info.used_in(state) {
                params::DRY_VALUE
            } else {
                match set.get(info.name) {
                    Some(v) => *v,
                    None if used.iter().any(|u| u == info.name) => {
                        return Err(EngineError::InvalidParameter {
                            name: info.name.into(),
                            value: f64::NAN,
                            message: "missing from the request but used by this rig".into(),
                        });
                    }
                    None => info.default,
                }
            };
            *p.slot(info.name).expect("every table parameter is a field") = value;
        }
        p.check()?;
        Ok(p)
    }

    /// Every parameter at the table's default.
    fn table_defaults() -> Params {
        let d = |name: &str| params::info(name).map_or(f64::NAN, |p| p.default);
        Params {
            e_particle: d("E_particle"),
            e_wall: d("E_wall"),
            nu_particle: d("nu_particle"),
            nu_wall: d("nu_wall"),
            e_pp: d("e_pp"),
            e_pw: d("e_pw"),
            mu_pw_s: d("mu_pw_s"),
            mu_pw_r: d("mu_pw_r"),
            mu_pp_s: d("mu_pp_s"),
            mu_pp_r: d("mu_pp_r"),
            rho_p: d("rho_p"),
            ed_a: d("ed_a"),
            ed_c: d("ed_c"),
        }
    }

    /// The field of a canonical parameter name.
    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "E_particle" => &mut self.e_particle,
            "E_wall" => &mut self.e_wall,
            "nu_particle" => &mut self.nu_particle,
            "nu_wall" => &mut self.nu_wall,
            "e_pp" => &mut self.e_pp,
            "e_pw" => &mut self.e_pw,
            "mu_pw_s" => &mut self.mu_pw_s,
            "mu_pw_r" => &mut self.mu_pw_r,
            "mu_pp_s" => &mut self.mu_pp_s,
            "mu_pp_r" => &mut self.mu_pp_r,
            "rho_p" => &mut self.rho_p,
            "ed_a" => &mut self.ed_a,
            "ed_c" => &mut self.ed_c,
            _ => return None,
        })
    }

    /// Returns a copy with the named values replaced (e.g. a fill's `fill_params`).
    pub fn with(mut self, values: &BTreeMap<String, f64>) -> Result<Params, EngineError> {
        for (k, v) in values {
            match self.slot(k) {
                Some(slot) => *slot = *v,
                None => {
                    return Err(EngineError::InvalidParameter {
                        name: k.clone(),
                        value: *v,
                        message: "not a canonical parameter".into(),
                    });
                }
            }
        }
        self.check()?;
        Ok(self)
    }

    /// Every value against the parameter table's range.
    fn check(&self) -> Result<(), EngineError> {
        let mut copy = *self;
        for info in &params::TABLE {
            let value = *copy
                .slot(info.name)
                .expect("every table parameter is a field");
            if !info.range.contains(value) {
                return Err(EngineError::InvalidParameter {
                    name: info.name.into(),
                    value,
                    message: format!("expected {}", info.expected()),
                });
            }
        }
        Ok(())
    }

    /// Particle–particle interaction.
    pub fn pp(&self) -> Interaction {
        Interaction {
            restitution: self.e_pp,
            friction: self.mu_pp_s,
            rolling_friction: self.mu_pp_r,
            cohesion_energy_density: self.ed_c,
        }
    }

    /// Particle–wall interaction.
    pub fn pw(&self) -> Interaction {
        Interaction {
            restitution: self.e_pw,
            friction: self.mu_pw_s,
            rolling_friction: self.mu_pw_r,
            cohesion_energy_density: self.ed_a,
        }
    }
}

/// Parameters every particle rig can depend on: all that a run in `state`
/// reads (the parameter table's).
pub fn all_parameters(state: MaterialState) -> Vec<String> {
    params::used_in(state)
}

/// Maps a DEM error to an engine error of `rig`.
/// A loose fill column taller than its rectangular container gets a
/// temporary sleeve (`width_x` × `width_y`, from `container_top` to the
/// column's top plus one clump) so nothing spills before it settles; the
/// caller removes it after the fill phase. `None` when the column fits.
pub fn add_sleeve_if_overfull(
    rig: &str,
    scene: &mut Scene,
    width_x: f64,
    width_y: f64,
    container_top: f64,
    column_top: f64,
) -> Result<Option<demflow_dem::WallId>, EngineError> {
    if column_top <= container_top {
        return Ok(None);
    }
    let sleeve = demflow_dem::mesh::rect_tube(
        demflow_dem::Vec3::new(0.0, 0.0, container_top),
        width_x,
        width_y,
        column_top + scene.clump_length - container_top,
    );
    let id = scene
        .world
        .add_wall(demflow_dem::Wall::mesh("sleeve", sleeve, scene.wall))
        .map_err(dem_err(rig))?;
    Ok(Some(id))
}

pub fn dem_err(rig: &str) -> impl Fn(DemError) -> EngineError + '_ {
    move |e| EngineError::Failed {
        rig: rig.into(),
        message: e.to_string(),
    }
}

/// Maps an I/O error on `path`.
pub fn io_err(path: &Path) -> impl Fn(std::io::Error) -> EngineError + '_ {
    move |source| EngineError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Rayleigh time of the smallest sphere (`docs/physics.md` §13, "The timestep").
pub fn rayleigh_time(r_min: f64, rho: f64, young: f64, nu: f64) -> f64 {
    let g = young / (2.0 * (1.0 + nu));
    std::f64::consts::PI * r_min * (rho / g).sqrt() / (0.1631 * nu + 0.8766)
}

/// The materials, template and timestep of one rig run.
pub struct Scene {
    /// The world.
    pub world: World,
    /// Particle material (also the wall-shear lid's).
    pub particle: MaterialId,
    /// Wall material (perspex).
    pub wall: MaterialId,
    /// The (scaled) clump template.
    pub template: TemplateId,
    /// Clump mass [kg].
    pub clump_mass: f64,
    /// Clump volume [m³].
    pub clump_volume: f64,
    /// Clump bounding length [m] (the particle size of the measurements).
    pub clump_length: f64,
    /// Largest sphere radius [m].
    pub r_max: f64,
    /// Rayleigh time [s].
    pub rayleigh: f64,
    /// Timestep used [s].
    pub dt: f64,
}

impl Scene {
    /// A world with the particle and wall materials, the pair table from
    /// `params`, and the campaign's clump (`particle.simulated_spheres()`:
    /// the one particle model of the campaign; no rig setting changes it).
    /// Δt = `dt_factor` × Rayleigh time unless `dt_fixed` > 0. `threads`
    /// worker threads step it (results do not depend on them: the engine is
    /// bitwise deterministic across thread counts).
    pub fn new(
        rig: &str,
        params: &Params,
        particle: &demflow_engine_api::ParticleModel,
        settings: &Settings,
        threads: usize,
    ) -> Result<Scene, EngineError> {
        let spheres: Vec<demflow_dem::TemplateSphere> = particle
            .simulated_spheres()
            .iter()
            .map(|s| demflow_dem::TemplateSphere {
                center: Vec3::new(s.center[0], s.center[1], s.center[2]),
                radius: s.radius,
            })
            .collect();
        if spheres.is_empty() {
            return Err(EngineError::Failed {
                rig: rig.into(),
                message: "the particle model has no spheres".into(),
            });
        }
        let r_min = spheres
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min);
        let r_max = spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
        // Bounding length: the largest extent of the clump along any sphere-pair axis.
        let mut length: f64 = 2.0 * r_max;
        for a in &spheres {
            for b in &spheres {
                length = length.max((a.center - b.center).norm() + a.radius + b.radius);
            }
        }
        let rayleigh = rayleigh_time(r_min, params.rho_p, params.e_particle, params.nu_particle);
        let dt_fixed = settings.f64("dt");
        let dt = if dt_fixed > 0.0 {
            dt_fixed
        } else {
            settings.f64("dt_factor") * rayleigh
        };
        let config = SimConfig {
            dt,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            // Half the large radius: rebuilds stay rare at settling speeds
            // while the neighbour lists stay short.
            skin: 0.5 * r_max,
            threads: threads.max(1),
            check_timestep: true,
        };
        let e = dem_err(rig);
        let mut world = World::new(config).map_err(&e)?;
        let pm = world
            .add_material(Material {
                name: "particle".into(),
                young: params.e_particle,
                poisson: params.nu_particle,
            })
            .map_err(&e)?;
        let wm = world
            .add_material(Material {
                name: "perspex".into(),
                young: params.e_wall,
                poisson: params.nu_wall,
            })
            .map_err(&e)?;
        let template = world
            .add_template(
                ClumpTemplate {
                    name: "clump".into(),
                    spheres,
                },
                params.rho_p,
                pm,
            )
            .map_err(&e)?;
        let clump_mass = world
            .template_mass_properties(template)
            .map(|m| m.mass)
            .unwrap_or(0.0);
        let clump_volume = clump_mass / params.rho_p;
        let mut scene = Scene {
            world,
            particle: pm,
            wall: wm,
            template,
            clump_mass,
            clump_volume,
            clump_length: length,
            r_max,
            rayleigh,
            dt,
        };
        scene.set_params(rig, params)?;
        Ok(scene)
    }

    /// Sets the pair table from `params` (particle–particle, particle–wall,
    /// and wall–wall, which no contact uses but the table wants complete).
    pub fn set_params(&mut self, rig: &str, params: &Params) -> Result<(), EngineError> {
        let e = dem_err(rig);
        self.world
            .set_interaction(self.particle, self.particle, params.pp())
            .map_err(&e)?;
        self.world
            .set_interaction(self.particle, self.wall, params.pw())
            .map_err(&e)?;
        self.world
            .set_interaction(self.wall, self.wall, params.pw())
            .map_err(&e)?;
        Ok(())
    }

    /// The scene of a saved fill, with the pair table replaced by `params`
    /// (the parameters the fill did not depend on may differ from the
    /// fill's; those it depends on are equal by construction of its key).
    pub fn restore(
        rig: &str,
        fill_dir: &Path,
        params: &Params,
        threads: usize,
    ) -> Result<(Scene, Value), EngineError> {
        let meta_path = fill_dir.join("fill.json");
        let meta: Value =
            serde_json::from_slice(&std::fs::read(&meta_path).map_err(io_err(&meta_path))?)
                .map_err(|e| EngineError::Failed {
                    rig: rig.into(),
                    message: format!("{}: {e}", meta_path.display()),
                })?;
        let state_path = fill_dir.join("state.json");
        let state = demflow_dem::WorldState::load(&state_path).map_err(dem_err(rig))?;
        let mut world = World::from_state(state).map_err(dem_err(rig))?;
        world.set_threads(threads).map_err(dem_err(rig))?;
        let f = |k: &str| meta["scene"][k].as_f64().unwrap_or(f64::NAN);
        let mut scene = Scene {
            world,
            particle: MaterialId(0),
            wall: MaterialId(1),
            template: TemplateId(0),
            clump_mass: f("clump_mass"),
            clump_volume: f("clump_volume"),
            clump_length: f("clump_length"),
            r_max: f("r_max"),
            rayleigh: f("rayleigh"),
            dt: f("dt"),
        };
        scene.set_params(rig, params)?;
        Ok((scene, meta))
    }

    /// Saves the state and `meta` (rig geometry the run needs) into `dir`.
    ///
    /// The state is saved as of one thread: the thread count is in the
    /// engine's state but is no physics, and a fill's files make its output
    /// hash, which keys every run from it; a fill computed on 2 threads
    /// must be the same fill as on 1.
    pub fn save(&mut self, rig: &str, dir: &Path, mut meta: Value) -> Result<(), EngineError> {
        meta["scene"] = json!({
            "clump_mass": self.clump_mass, "clump_volume": self.clump_volume, "clump_length": self.clump_length, "r_max": self.r_max,
            "rayleigh": self.rayleigh, "dt": self.dt,
        });
        let state_path = dir.join("state.json");
        let threads = self.world.config().threads;
        self.world.set_threads(1).map_err(dem_err(rig))?;
        let state = self.world.save_state();
        self.world.set_threads(threads).map_err(dem_err(rig))?;
        state.save(&state_path).map_err(dem_err(rig))?;
        let meta_path = dir.join("fill.json");
        std::fs::write(
            &meta_path,
            serde_json::to_vec_pretty(&meta).expect("serialises"),
        )
        .map_err(io_err(&meta_path))
    }

    /// Sphere positions as arrays (for the measurements).
    pub fn sphere_arrays(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        let pos = self
            .world
            .sphere_positions()
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect();
        (pos, self.world.sphere_radii().to_vec())
    }

    /// Clump centres of mass and masses.
    pub fn body_arrays(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        self.world
            .bodies()
            .map(|b| ([b.position.x, b.position.y, b.position.z], b.mass))
            .unzip()
    }

    /// Removes clumps whose centre is below `z` (fallen off the rig).
    pub fn remove_below(&mut self, z: f64) -> usize {
        self.world.remove_bodies_where(|b| b.position.z < z)
    }
}

/// Tracks the run's phases: progress reports, simulated-time budget,
/// whether each settling phase settled or hit its maximum time, and the
/// run's time series ([`TimeSeries`], sampled in every phase).
pub struct Runner<'a> {
    rig: &'a str,
    progress: &'a dyn ProgressSink,
    /// Simulated time the whole run aims for at most (for progress).
    pub target: f64,
    /// Per-phase records for the details.
    pub phases: Vec<Value>,
    /// Warnings for the details (e.g. a phase that hit its maximum time).
    pub warnings: Vec<String>,
    /// Clumps whose centre falls below this z are removed between chunks.
    pub kill_below: Option<f64>,
    /// The run's time series, recorded by [`Runner::phase`]; write it with
    /// [`Runner::write_series`].
    pub series: TimeSeries<'a>,
    /// Writes checkpoints and replays a loaded one (see [`crate::resume`]).
    ckpt: Option<Checkpointer>,
    /// Phases begun so far (the index of the next one).
    phase_count: usize,
    /// The work of every phase so far (steps, sphere-steps with and
    /// without mesh walls), for the cost record.
    pub stats: SimStats,
}

/// A rig-specific column of a [`TimeSeries`]: a scalar of the world.
type Tracked<'a> = (String, Box<dyn Fn(&World) -> f64 + 'a>);

/// One sample of a [`TimeSeries`].
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct Sample {
    #[serde(with = "crate::resume::bits")]
    time: f64,
    phase: String,
    clumps: usize,
    #[serde(with = "crate::resume::bits")]
    mass: f64,
    #[serde(with = "crate::resume::bits")]
    kinetic_energy: f64,
    #[serde(with = "crate::resume::bits_vec")]
    tracked: Vec<f64>,
    /// (index into `TimeSeries::walls`, force on that wall).
    walls: Vec<(usize, Vec3)>,
}

/// The per-interval scalars of one rig run, the simulation node's time
/// series (one CSV): time since the run's first phase began, phase, clump
/// count, total clump mass, kinetic energy, the rig's tracked quantities
/// ([`TimeSeries::track`]: mass in the container, lid height, …) and the
/// force the particles exert on every wall, summed by wall name (x, y, z;
/// empty while no wall of that name exists, e.g. a removed gate).
///
/// Samples are taken at the phases' callback steps ([`Runner::phase`]'s
/// `every`, ~0.01 s by default) once `interval` has passed since the last
/// one, and at the start and end of every phase, so the end state of each
/// phase is always in the record. Wall forces are those of the last step
/// (instantaneous, as LIGGGHTS prints them), not averages.
pub struct TimeSeries<'a> {
    /// Simulated time between samples [s].
    pub interval: f64,
    origin: Option<f64>,
    tracked: Vec<Tracked<'a>>,
    walls: Vec<String>,
    samples: Vec<Sample>,
}

/// What a [`TimeSeries`] has recorded (its tracked columns are code, not
/// state): saved in a checkpoint.
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct SeriesState {
    origin: Option<f64>,
    walls: Vec<String>,
    samples: Vec<Sample>,
}

impl<'a> TimeSeries<'a> {
    /// The recorded samples, for a checkpoint.
    pub(crate) fn state(&self) -> SeriesState {
        SeriesState {
            origin: self.origin,
            walls: self.walls.clone(),
            samples: self.samples.clone(),
        }
    }

    /// Replaces the recorded samples by a checkpoint's.
    pub(crate) fn restore(&mut self, s: SeriesState) {
        self.origin = s.origin;
        self.walls = s.walls;
        self.samples = s.samples;
    }

    /// An empty series sampled every `interval` s.
    pub fn new(interval: f64) -> TimeSeries<'a> {
        TimeSeries {
            interval,
            origin: None,
            tracked: Vec::new(),
            walls: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// Adds a rig-specific column `name` (with its unit, e.g.
    /// `cup_mass_kg`) computed from the world at every sample. Columns
    /// tracked after the first sample read NaN (empty) before.
    pub fn track(&mut self, name: &str, f: impl Fn(&World) -> f64 + 'a) {
        self.tracked.push((name.to_string(), Box::new(f)));
    }

    /// Records a sample when `interval` has passed since the last one (or
    /// always with `force`, unless the last sample is of this very time).
    pub fn sample(&mut self, world: &World, phase: &'static str, force: bool) {
        let t = world.time();
        let dt = world.config().dt;
        let origin = *self.origin.get_or_insert(t);
        if let Some(last) = self.samples.last() {
            let since = t - origin - last.time;
            // Callbacks every round(interval/dt) steps come at most half a
            // step early; 0.6 dt keeps every one of them.
            let due = since >= self.interval - 0.6 * dt;
            if since < 0.5 * dt || !(force || due) {
                return;
            }
        }
        let mut walls: Vec<(usize, Vec3)> = Vec::new();
        for id in world.live_walls() {
            let (Some(name), Some(load)) = (world.wall_name(id), world.wall_load(id)) else {
                continue;
            };
            let k = match self.walls.iter().position(|w| w == name) {
                Some(k) => k,
                None => {
                    self.walls.push(name.to_string());
                    self.walls.len() - 1
                }
            };
            match walls.iter_mut().find(|(j, _)| *j == k) {
                Some((_, f)) => *f += load.force,
                None => walls.push((k, load.force)),
            }
        }
        self.samples.push(Sample {
            time: t - origin,
            phase: phase.to_string(),
            clumps: world.body_count(),
            mass: world.bodies().map(|b| b.mass).sum(),
            kinetic_energy: world.kinetic_energy(),
            tracked: self.tracked.iter().map(|(_, f)| f(world)).collect(),
            walls,
        });
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// (time since the first phase began [s], value) of a tracked column,
    /// over the samples of `phase` (all phases when `None`).
    pub fn column(&self, name: &str, phase: Option<&str>) -> Option<Vec<(f64, f64)>> {
        let k = self.tracked.iter().position(|(n, _)| n == name)?;
        Some(
            self.samples
                .iter()
                .filter(|s| phase.is_none_or(|p| p == s.phase))
                .map(|s| (s.time, s.tracked.get(k).copied().unwrap_or(f64::NAN)))
                .collect(),
        )
    }

    /// The CSV header: fixed columns, tracked columns, wall force columns.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["time_s", "phase", "clumps", "mass_kg", "kinetic_energy_J"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        h.extend(self.tracked.iter().map(|(n, _)| n.clone()));
        for w in &self.walls {
            for c in ["x", "y", "z"] {
                h.push(format!("wall_{w}_f{c}_N"));
            }
        }
        h
    }

    /// Writes the series as CSV to `path` (numbers in full precision,
    /// missing values as empty cells).
    pub fn write(&self, path: &Path) -> Result<(), EngineError> {
        let cell = |x: f64| {
            if x.is_finite() {
                // + 0.0 turns the −0 of an empty sum into 0.
                format!("{:e}", x + 0.0)
            } else {
                String::new()
            }
        };
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
        writeln!(f, "{}", self.header().join(",")).map_err(io_err(path))?;
        for s in &self.samples {
            let mut line = vec![
                cell(s.time),
                s.phase.clone(),
                s.clumps.to_string(),
                cell(s.mass),
                cell(s.kinetic_energy),
            ];
            for k in 0..self.tracked.len() {
                line.push(cell(s.tracked.get(k).copied().unwrap_or(f64::NAN)));
            }
            for k in 0..self.walls.len() {
                match s.walls.iter().find(|(j, _)| *j == k) {
                    Some((_, f)) => line.extend([cell(f.x), cell(f.y), cell(f.z)]),
                    None => line.extend([String::new(), String::new(), String::new()]),
                }
            }
            writeln!(f, "{}", line.join(",")).map_err(io_err(path))?;
        }
        f.flush().map_err(io_err(path))
    }
}

/// A settling criterion: mean kinetic energy per clump below `ke_per_clump`.
#[derive(Debug, Clone, Copy)]
pub struct Settle {
    /// Threshold of the mean kinetic energy per clump [J].
    pub ke_per_clump: f64,
    /// Earliest stop, as simulated time from the phase start [s].
    pub min_duration: f64,
}

impl<'a> Runner<'a> {
    /// The runner of the run `ctx`, reporting its progress; it checkpoints
    /// the run and resumes it from a checkpoint when `ctx` asks for that.
    pub fn new(ctx: &RunCtx<'a>, target: f64) -> Result<Runner<'a>, EngineError> {
        let ckpt = match &ctx.checkpoint {
            Some(c) => Some(Checkpointer::open(c.spec, &c.fingerprint, ctx.out_dir)?),
            None => None,
        };
        Ok(Runner {
            rig: ctx.rig,
            progress: ctx.progress,
            target,
            phases: Vec::new(),
            warnings: Vec::new(),
            kill_below: None,
            series: TimeSeries::new(0.01),
            ckpt,
            phase_count: 0,
            stats: SimStats {
                engine: "embedded".into(),
                ..SimStats::default()
            },
        })
    }

    /// Writes the time series as `<name>.csv` into `out_dir` and returns
    /// the [`SimOutput::series`](demflow_engine_api::SimOutput) entry
    /// (`name` → file name).
    pub fn write_series(
        &self,
        out_dir: &Path,
        name: &str,
    ) -> Result<BTreeMap<String, String>, EngineError> {
        let file = format!("{name}.csv");
        self.series.write(&out_dir.join(&file))?;
        Ok([(name.to_string(), file)].into_iter().collect())
    }

    /// Runs `phase` until `duration` more simulated seconds have passed, or
    /// earlier when `settle` holds; `every` steps `observe` is called (it may
    /// stop the phase by returning `Break`). Returns true when the phase
    /// ended by settling or by `observe` (not by the time limit).
    ///
    /// `observe` is `Fn`, so it keeps no state across calls that a resumed
    /// run would lose; an observer that records must use
    /// [`Runner::phase_with`].
    pub fn phase(
        &mut self,
        world: &mut World,
        phase: &'static str,
        duration: f64,
        settle: Option<Settle>,
        every: u64,
        observe: impl Fn(&World) -> ControlFlow<()>,
    ) -> Result<bool, EngineError> {
        self.phase_with(world, phase, duration, settle, every, &mut (), |w, _| {
            observe(w)
        })
    }

    fn state(&self) -> RunnerState {
        RunnerState {
            phases: self.phases.clone(),
            warnings: self.warnings.clone(),
            series: self.series.state(),
        }
    }

    fn restore(&mut self, s: RunnerState) {
        self.phases = s.phases;
        self.warnings = s.warnings;
        self.series.restore(s.series);
    }

    /// [`Runner::phase`] with an observer that records into `state`: the
    /// state is part of every checkpoint, so a resumed run continues with
    /// what the observer had recorded.
    #[allow(clippy::too_many_arguments)]
    pub fn phase_with<S: Serialize + DeserializeOwned>(
        &mut self,
        world: &mut World,
        phase: &'static str,
        duration: f64,
        settle: Option<Settle>,
        every: u64,
        state: &mut S,
        mut observe: impl FnMut(&World, &mut S) -> ControlFlow<()>,
    ) -> Result<bool, EngineError> {
        let rig = self.rig;
        let index = self.phase_count;
        self.phase_count += 1;
        let de = |e: serde_json::Error| {
            crate::failed(rig, format!("checkpoint of phase `{phase}`: {e}"))
        };
        // A phase the loaded checkpoint has completed: its end, not a rerun.
        if let Some(end) = match self.ckpt.as_mut() {
            Some(ck) => ck.replay_end(index, phase)?,
            None => None,
        } {
            restore_world(rig, world, end.world)?;
            self.restore(end.runner);
            *state = serde_json::from_value(end.observer).map_err(de)?;
            return Ok(end.settled);
        }
        let dt = world.config().dt;
        let every = if every == 0 {
            ((0.01 / dt).round() as u64).max(1)
        } else {
            every
        };
        let target = self.target;
        let progress = self.progress;
        let mut last_report = f64::NEG_INFINITY;
        // The phase in progress when the checkpoint was written: continue it.
        let mid = match self.ckpt.as_mut() {
            Some(ck) => ck.take_mid(index, phase)?,
            None => None,
        };
        let (t0, mut steps, mut removed, mut resumed) = match mid {
            Some(m) => {
                restore_world(rig, world, m.world)?;
                self.restore(m.runner);
                *state = serde_json::from_value(m.observer).map_err(de)?;
                (m.t0, m.steps, m.removed, Some((m.already, m.stop)))
            }
            None => {
                self.series.sample(world, phase, true);
                (world.time(), 0u64, 0usize, None)
            }
        };
        let t_end = t0 + duration;
        // Chunks of about 0.05 s, between which fallen clumps are removed:
        // a clump in free fall would otherwise speed up without bound and
        // force neighbour rebuilds every few steps. A chunk is a whole
        // number of callback intervals, so the callbacks (and the series'
        // samples) keep one grid across chunk ends.
        let chunk_steps = if self.kill_below.is_some() {
            every * ((0.05 / (every as f64 * dt)).round() as u64).max(1)
        } else {
            u64::MAX
        };
        let reason = loop {
            let (already, stop) = match resumed.take() {
                Some(r) => r,
                None => {
                    let mut stop = vec![
                        StopCondition::Time(t_end),
                        StopCondition::Steps(chunk_steps),
                    ];
                    if let Some(s) = settle
                        && s.ke_per_clump > 0.0
                    {
                        // The threshold is per clump, so the total follows the count.
                        let n = world.body_count().max(1) as f64;
                        stop.push(StopCondition::KineticEnergyBelow {
                            threshold: s.ke_per_clump * n,
                            check_every: ((0.01 / dt).round() as u64).max(1),
                            min_time: t0 + s.min_duration,
                        });
                    }
                    (0, stop)
                }
            };
            let run_start = world.step_count() - already;
            let mut ck_failed = None;
            let (phases, warnings, series, ckpt) = (
                &self.phases,
                &self.warnings,
                &mut self.series,
                &mut self.ckpt,
            );
            let spheres_before = world.sphere_count();
            let outcome = world
                .run_continued(already, &stop, every, |w| {
                    // Progress about every 0.02 s of simulated time.
                    if w.time() - last_report >= 0.02 {
                        progress.report(Progress {
                            simulated: w.time(),
                            target,
                            phase,
                        });
                        last_report = w.time();
                    }
                    series.sample(w, phase, false);
                    let flow = observe(w, state);
                    if flow.is_continue()
                        && let Some(ck) = ckpt.as_mut()
                        && ck.due(w.step_count())
                    {
                        let written =
                            serde_json::to_value(&*state)
                                .map_err(de)
                                .and_then(|observer| {
                                    ck.write_mid(
                                        MidPhase {
                                            index,
                                            phase: phase.to_string(),
                                            t0,
                                            steps,
                                            removed,
                                            already: w.step_count() - run_start,
                                            stop: stop.clone(),
                                            runner: RunnerState {
                                                phases: phases.clone(),
                                                warnings: warnings.clone(),
                                                series: series.state(),
                                            },
                                            observer,
                                            world: w.save_state(),
                                        },
                                        w.step_count(),
                                    )
                                });
                        if let Err(e) = written {
                            ck_failed = Some(e);
                            return ControlFlow::Break(());
                        }
                    }
                    flow
                })
                .map_err(dem_err(rig))?;
            if let Some(e) = ck_failed {
                return Err(e);
            }
            steps += outcome.steps;
            count_work(&mut self.stats, world, outcome.steps, spheres_before);
            if let Some(z) = self.kill_below {
                removed += world.remove_bodies_where(|b| b.position.z < z);
            }
            match outcome.reason {
                StopReason::Time | StopReason::Steps if world.time() >= t_end - 0.5 * dt => {
                    break StopReason::Time;
                }
                StopReason::Time | StopReason::Steps => {}
                other => break other,
            }
        };
        self.series.sample(world, phase, true);
        let settled = reason != StopReason::Time;
        self.phases.push(json!({
            "phase": phase, "from": t0, "to": world.time(), "steps": steps,
            "stopped_by": format!("{reason:?}"), "removed_fallen": removed,
            "kinetic_energy": world.kinetic_energy(), "clumps": world.body_count(),
        }));
        if settle.is_some_and(|s| s.ke_per_clump > 0.0) && !settled {
            self.warnings.push(format!(
                "phase `{phase}` did not settle: it hit its maximum of {duration} s with a mean kinetic energy of {:.3e} J per clump",
                world.kinetic_energy() / world.body_count().max(1) as f64
            ));
        }
        if self.ckpt.is_some() {
            let end = PhaseEnd {
                index,
                phase: phase.to_string(),
                settled,
                runner: self.state(),
                observer: serde_json::to_value(&*state).map_err(de)?,
                world: world.save_state(),
            };
            let ck = self.ckpt.as_mut().expect("checked");
            ck.phase_end(end, world.step_count())?;
        }
        Ok(settled)
    }
}

/// Adds `steps` steps of `world` to `stats`: the sphere count is taken as
/// the mean of the counts before and after the steps (insertion and removal
/// change it within a chunk), and the steps count as mesh steps when any
/// live wall is a mesh (mesh-facet contacts cost more per sphere).
fn count_work(stats: &mut SimStats, world: &World, steps: u64, spheres_before: usize) {
    let after = world.sphere_count();
    let mean = 0.5 * (spheres_before + after) as f64;
    let mesh = world
        .live_walls()
        .into_iter()
        .any(|id| world.wall_mesh(id).is_some());
    let work = steps as f64 * mean;
    if mesh {
        stats.sphere_steps_mesh += work;
    } else {
        stats.sphere_steps_plain += work;
    }
    stats.steps += steps;
    stats.simulated_seconds += steps as f64 * world.config().dt;
    stats.spheres_max = stats.spheres_max.max(spheres_before.max(after) as u64);
    stats.threads = stats.threads.max(world.config().threads);
}

/// Writes a CSV with a header and rows.
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<f64>]) -> Result<(), EngineError> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
    writeln!(f, "{}", header.join(",")).map_err(io_err(path))?;
    for r in rows {
        let line: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
        writeln!(f, "{}", line.join(",")).map_err(io_err(path))?;
    }
    f.flush().map_err(io_err(path))
}

/// The final particle snapshot and the rig meshes; returns the file names.
pub fn write_final(
    rig: &str,
    scene: &Scene,
    out_dir: &Path,
    extra_meshes: &[(&str, demflow_dem::TriMesh)],
) -> Result<Vec<String>, EngineError> {
    let mut files = Vec::new();
    let vtk = out_dir.join("particles_final.vtk");
    demflow_dem::write_vtk_particles(&vtk, &scene.world).map_err(dem_err(rig))?;
    files.push("particles_final.vtk".to_string());
    for p in demflow_dem::output::write_wall_meshes(out_dir, "mesh", &scene.world)
        .map_err(dem_err(rig))?
    {
        if let Some(n) = p.file_name().and_then(|n| n.to_str()) {
            files.push(n.to_string());
        }
    }
    for (name, m) in extra_meshes {
        let file = format!("mesh_{name}.stl");
        demflow_dem::mesh::write_stl(&out_dir.join(&file), m, name).map_err(dem_err(rig))?;
        files.push(file);
    }
    Ok(files)
}

/// Details every rig reports: timestep, counts, phases, warnings.
pub fn base_details(scene: &Scene, runner: &Runner, settings: &Settings) -> Value {
    json!({
        "dt": scene.dt,
        "rayleigh_time": scene.rayleigh,
        "dt_over_rayleigh": scene.dt / scene.rayleigh,
        "clump_mass": scene.clump_mass,
        "clump_length": scene.clump_length,
        "clumps": scene.world.body_count(),
        "simulated_time": scene.world.time(),
        "steps": scene.world.step_count(),
        "phases": runner.phases,
        "warnings": runner.warnings,
        "settled": runner.warnings.is_empty(),
        "settings": settings.to_json(),
    })
}

/// A random-looking but deterministic sub-seed for one use of the run seed.
pub fn sub_seed(seed: u64, salt: u64) -> u64 {
    // SplitMix64 finaliser: distinct salts give unrelated streams.
    let mut z = seed.wrapping_add(salt.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The horizontal footprint of a column of clumps to insert.
#[derive(Debug, Clone, Copy)]
pub enum Footprint {
    /// A circle of `radius` about (x, y).
    Circle {
        /// Centre (x, y) [m].
        center: [f64; 2],
        /// Radius [m].
        radius: f64,
    },
    /// An axis-aligned rectangle.
    Rect {
        /// Lower corner (x, y) [m].
        min: [f64; 2],
        /// Upper corner (x, y) [m].
        max: [f64; 2],
    },
}

/// Inserts `count` clumps at once, at rest, in a column on `footprint`
/// from `z0` up, as loosely as random placement allows (a fifth of the
/// column's volume, far below where random placement of clumps jams), and
/// returns the column's top. The caller walls the column in (a sleeve above
/// the container) so that the loose column settles into the container, the
/// numerical twin of filling "from 5 mm above until overflowing".
pub fn insert_column(
    rig: &str,
    scene: &mut Scene,
    footprint: Footprint,
    z0: f64,
    count: usize,
    seed: u64,
) -> Result<f64, EngineError> {
    let vc = scene.clump_volume;
    let l = scene.clump_length;
    let (area, region_of): (f64, Box<dyn Fn(f64) -> Region>) = match footprint {
        Footprint::Circle { center, radius } => {
            let r = radius - 0.3 * l;
            (
                std::f64::consts::PI * r * r,
                Box::new(move |top| Region::Cylinder {
                    center: Vec3::new(center[0], center[1], 0.0),
                    radius: r,
                    z_min: z0,
                    z_max: top,
                }),
            )
        }
        Footprint::Rect { min, max } => {
            let (a, b) = (
                [min[0] + 0.3 * l, min[1] + 0.3 * l],
                [max[0] - 0.3 * l, max[1] - 0.3 * l],
            );
            (
                (b[0] - a[0]) * (b[1] - a[1]),
                Box::new(move |top| Region::Box {
                    min: Vec3::new(a[0], a[1], z0),
                    max: Vec3::new(b[0], b[1], top),
                }),
            )
        }
    };
    if !(area > 0.0) {
        return Err(EngineError::Failed {
            rig: rig.into(),
            message: "the fill column is narrower than a clump".into(),
        });
    }
    let top = z0 + count as f64 * vc / (0.2 * area) + l;
    let mut spec =
        demflow_dem::InsertionSpec::all_at_once(scene.template, region_of(top), count, seed);
    spec.max_attempts = 20_000;
    scene.world.insert_now(spec).map_err(dem_err(rig))?;
    Ok(top)
}
