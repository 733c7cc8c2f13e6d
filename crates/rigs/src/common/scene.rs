//! The scene of one rig run: materials, pair table, scaled clump
//! template, timestep ([`Scene`]).

use std::path::Path;

use demflow_dem::{ClumpTemplate, Material, MaterialId, SimConfig, TemplateId, Vec3, World};
use demflow_engine_api::EngineError;
use serde_json::{Value, json};

use crate::settings::Settings;

use super::errors::{dem_err, io_err};
use super::params::Params;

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
