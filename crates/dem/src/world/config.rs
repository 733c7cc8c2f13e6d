//! A world's global settings: their own file so that the state
//! (`state.rs`) and the world (`mod.rs`) both read them without reading
//! each other.

use serde::{Deserialize, Serialize};

use crate::math::Vec3;

/// Global settings of a world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Timestep Δt (s).
    pub dt: f64,
    /// Gravity (m/s²), applied to each body's centre of mass.
    pub gravity: Vec3,
    /// Neighbour skin (m): pairs closer than r_i + r_j + skin are listed; the
    /// lists are rebuilt when a sphere has moved more than skin/2.
    pub skin: f64,
    /// Worker threads (1 = serial). Results do not depend on it.
    pub threads: usize,
    /// Refuse to step when Δt > 0.2 × the Rayleigh time (contact-model.md).
    pub check_timestep: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt: 1e-5,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            skin: 5e-4,
            threads: 1,
            check_timestep: true,
        }
    }
}
