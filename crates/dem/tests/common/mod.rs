//! Shared set-up for the physics tests: one material (the campaign's soft
//! iron-ore values E = 1e7 Pa, ν = 0.24) for particles and walls.
#![allow(dead_code)]

use demflow_dem::*;

pub const RHO: f64 = 3609.0;
pub const YOUNG: f64 = 1e7;
pub const POISSON: f64 = 0.24;

/// A world with one material interacting with itself by `it`.
pub fn world(dt: f64, gravity: Vec3, it: Interaction) -> (World, MaterialId) {
    ore_world(
        SimConfig {
            dt,
            gravity,
            skin: 5e-4,
            threads: 1,
            check_timestep: true,
        },
        it,
    )
}

/// A world run by `config` with the ore material (material 0) interacting
/// with itself by `it`; tests that need more materials add them afterwards.
pub fn ore_world(config: SimConfig, it: Interaction) -> (World, MaterialId) {
    let mut w = World::new(config).unwrap();
    let m = w
        .add_material(Material {
            name: "ore".into(),
            young: YOUNG,
            poisson: POISSON,
        })
        .unwrap();
    w.set_interaction(m, m, it).unwrap();
    (w, m)
}

pub fn inter(e: f64, mu: f64, mur: f64, ed: f64) -> Interaction {
    Interaction {
        restitution: e,
        friction: mu,
        rolling_friction: mur,
        cohesion_energy_density: ed,
    }
}

/// E* of the material with itself: 1/(2(1−ν²)/E).
pub fn e_star() -> f64 {
    YOUNG / (2.0 * (1.0 - POISSON * POISSON))
}

pub fn sphere_mass(r: f64) -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
}
