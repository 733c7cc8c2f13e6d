//! demflow's embedded DEM engine.
//!
//! It computes the same physics as LIGGGHTS 3.8 with `pair_style gran model
//! hertz tangential history rolling_friction cdt` (+ `cohesion sjkr`), `fix
//! multisphere` clumps and `fix wall/gran` planes and triangle meshes, as
//! written out equation by equation in `docs/physics.md`. It is a
//! library that knows nothing about pipelines: a caller builds a [`World`]
//! (materials, interactions, clump templates, walls, insertions), steps it
//! with [`World::step`] or [`World::run`], and reads positions, energies and
//! wall loads back.
//!
//! ```
//! use demflow_dem::*;
//! let mut w = World::new(SimConfig::default()).unwrap();
//! let ore = w.add_material(Material { name: "ore".into(), young: 1e7, poisson: 0.24 }).unwrap();
//! w.set_interaction(ore, ore, Interaction { restitution: 0.61, friction: 0.73, rolling_friction: 0.28, cohesion_energy_density: 0.0 }).unwrap();
//! let clump = w.add_template(ClumpTemplate::iron_ore(), 3609.0, ore).unwrap();
//! w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), ore)).unwrap();
//! w.add_body(clump, Vec3::new(0.0, 0.0, 0.01), World::IDENTITY, Vec3::zeros(), Vec3::zeros()).unwrap();
//! w.run_until_time(0.01).unwrap();
//! assert!(w.bodies().next().unwrap().position.z < 0.01);
//! ```

#![warn(missing_docs)]
// `!(x > 0.0)` is used on purpose: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Structure-of-arrays code indexes several arrays with one loop index.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

pub mod bench;
pub mod checkpoint;
pub mod clump;
pub mod contact;
pub mod error;
pub mod insert;
pub mod material;
pub mod math;
pub mod mesh;
pub mod output;
pub mod output_read;
pub mod state;
pub mod wall;
pub mod world;

pub use clump::{ClumpTemplate, MassProperties, TemplateId, TemplateSphere};
pub use error::DemError;
pub use insert::{InsertionSpec, Region};
pub use material::{Interaction, Material, MaterialId, MaterialTable};
pub use math::{Mat3, Quat, Vec3};
pub use mesh::TriMesh;
pub use output::{Recorder, write_vtk_particles};
pub use state::WorldState;
pub use wall::{ServoSpec, Wall, WallGeometry, WallId, WallLoad, WallMotion};
pub use world::{
    BodyId, BodyView, RunOutcome, SimConfig, SphereView, StepCounters, StopCondition, StopReason,
    TimestepReport, WallContactInfo, World,
};
