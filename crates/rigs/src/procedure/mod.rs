//! A rig procedure written as data: the `procedure:` section of a rig file
//! (`docs/rigs.md`, "Rig files"), the one definition both engines run.
//!
//! A procedure names derived quantities (expressions over the settings and
//! the particle model), the walls present from the start, a list of steps
//! (insert, run, change a wall's motion, add or remove a wall, delete the
//! clumps below a level) and the measurements that make the rig's
//! responses. [`embedded`] interprets it on demflow's engine; the LIGGGHTS
//! engine translates the same steps into an input script. Nothing in
//! either interpreter is specific to one rig.
//!
//! Everything is checked when the file loads ([`Procedure::check`]): names
//! of walls and measurements, expressions that parse, every name an
//! expression reads. Values are checked when a run resolves them
//! ([`resolve::Resolved`]), with the field path in the message.

mod check;
pub mod embedded;
pub mod expr;
pub mod geometry;
pub mod measure;
pub mod resolve;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use expr::{Expr, Scope, Value};

/// A point or vector: three expressions.
pub type Vec3Expr = [Expr; 3];

/// What a rig file's `procedure:` section declares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Procedure {
    /// Named quantities computed from the settings, the particle model and
    /// each other (in dependency order).
    #[serde(default)]
    pub derived: BTreeMap<String, Expr>,
    /// The simulation box, which must hold every wall and clump: LIGGGHTS
    /// needs one and drops clumps that leave it; the embedded engine's
    /// space is unbounded and ignores it.
    pub domain: Domain,
    /// Clumps whose centre falls below this level are removed during every
    /// run step (material that left the rig).
    #[serde(default)]
    pub remove_below: Option<Expr>,
    /// Walls present from the start.
    #[serde(default)]
    pub walls: Vec<WallDef>,
    /// The procedure, in order.
    pub steps: Vec<Step>,
    /// Time-series columns the run's record adds, by column name.
    #[serde(default)]
    pub series: BTreeMap<String, Tracked>,
    /// The measurements, by response name.
    pub measure: BTreeMap<String, MeasureDef>,
}

/// An axis-aligned box \[m\].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower corner.
    pub min: Vec3Expr,
    /// Upper corner.
    pub max: Vec3Expr,
}

/// Which material a wall is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallMaterial {
    /// The rig's wall material (particle–wall friction and restitution).
    #[default]
    Wall,
    /// The particle material (a lid made of the bulk itself).
    Particle,
}

/// A wall: one triangle mesh made of shapes, optionally rotated, with a motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallDef {
    /// Its name (unique in the rig; steps refer to it).
    pub name: String,
    /// Its material.
    #[serde(default)]
    pub material: WallMaterial,
    /// The shapes merged into the wall's mesh.
    pub mesh: Vec<Shape>,
    /// A rotation of the merged mesh about an axis through `origin`.
    #[serde(default)]
    pub rotate: Option<MeshRotation>,
    /// Its motion from when it is added (default: at rest).
    #[serde(default)]
    pub motion: Option<Motion>,
}

/// A rotation of a mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshRotation {
    /// A point on the axis \[m\].
    pub origin: Vec3Expr,
    /// The axis direction.
    pub axis: Vec3Expr,
    /// The angle, right-handed about the axis \[deg\].
    pub angle_deg: Expr,
}

/// A mesh primitive (`demflow_dem::mesh`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// A vertical cylindrical shell (axis z), optionally with a floor.
    Cylinder {
        /// Centre of its bottom \[m\].
        base: Vec3Expr,
        /// Radius \[m\].
        radius: Expr,
        /// Height \[m\].
        height: Expr,
        /// Facets around.
        segments: Expr,
        /// Facet rings along the height (default 1).
        #[serde(default)]
        rings: Option<Expr>,
        /// Close the bottom with a disc.
        #[serde(default)]
        closed_bottom: bool,
    },
    /// A horizontal disc.
    Disc {
        /// Centre \[m\].
        center: Vec3Expr,
        /// Radius \[m\].
        radius: Expr,
        /// Facets around.
        segments: Expr,
    },
    /// A parallelogram `corner + a·u + b·v`, a, b ∈ [0, 1].
    Rectangle {
        /// One corner \[m\].
        corner: Vec3Expr,
        /// First edge \[m\].
        u: Vec3Expr,
        /// Second edge \[m\].
        v: Vec3Expr,
        /// Facet columns along `u` (default 1).
        #[serde(default)]
        nu: Option<Expr>,
        /// Facet rows along `v` (default 1).
        #[serde(default)]
        nv: Option<Expr>,
    },
    /// An open-top box: floor at `min.z`, side walls up to `max.z`.
    BoxOpenTop {
        /// Lower corner \[m\].
        min: Vec3Expr,
        /// Upper corner \[m\].
        max: Vec3Expr,
    },
}

/// How a wall moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// At rest.
    Fixed,
    /// Constant velocity \[m/s\].
    Linear {
        /// Velocity \[m/s\].
        velocity: Vec3Expr,
    },
    /// Rotation about an axis at a constant rate (LIGGGHTS `fix move/mesh rotate`).
    Rotate {
        /// A point on the axis \[m\].
        origin: Vec3Expr,
        /// Axis direction (the rotation is right-handed about it).
        axis: Vec3Expr,
        /// Revolutions per minute (negative: the other way).
        rpm: Expr,
    },
}

/// A region clumps are inserted into.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RegionDef {
    /// An axis-aligned box \[m\].
    Box {
        /// Lower corner.
        min: Vec3Expr,
        /// Upper corner.
        max: Vec3Expr,
    },
    /// A vertical cylinder \[m\].
    Cylinder {
        /// Centre (x, y; z ignored).
        center: Vec3Expr,
        /// Radius.
        radius: Expr,
        /// Bottom.
        z_min: Expr,
        /// Top.
        z_max: Expr,
    },
}

/// One step of the procedure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Step {
    /// Start inserting clumps (insertion continues during the following
    /// run steps until `count` are in).
    Insert(Box<InsertStep>),
    /// Advance the simulation.
    Run(RunStep),
    /// Change a wall's motion.
    Motion {
        /// The wall.
        wall: String,
        /// Its new motion.
        motion: Motion,
    },
    /// Add a wall.
    AddWall(Box<WallDef>),
    /// Remove a wall (by name).
    RemoveWall(String),
    /// Delete every clump whose centre lies below this level \[m\].
    DeleteBelow(Expr),
}

/// Clump insertion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InsertStep {
    /// Where.
    pub region: RegionDef,
    /// How many clumps in all.
    pub count: Expr,
    /// Clumps per second (inserted every 0.01 s of simulated time).
    pub rate: Expr,
    /// Initial velocity \[m/s\] (default at rest).
    #[serde(default)]
    pub velocity: Option<Vec3Expr>,
    /// Which random stream of the run's seed places them (distinct streams
    /// for distinct insertions).
    pub stream: u64,
}

/// Advancing the simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunStep {
    /// Phase name (time series, progress, details).
    pub phase: String,
    /// Simulated time, or the maximum when `settle` is given \[s\].
    pub time: Expr,
    /// End early once settled.
    #[serde(default)]
    pub settle: Option<SettleDef>,
    /// Measurements sampled during this step; their response is the mean
    /// over the samples.
    #[serde(default)]
    pub sample: Vec<String>,
    /// Time between samples \[s\] (required with `sample`).
    #[serde(default)]
    pub sample_every: Option<Expr>,
}

/// A settling criterion: the mean kinetic energy per clump below a threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettleDef {
    /// Threshold \[J per clump\] (0: never early).
    pub ke_per_clump: Expr,
    /// Earliest end after the step's start \[s\].
    pub min_time: Expr,
}

/// A time-series column a procedure adds to the run's record (the embedded
/// engine's `time_series.csv`; the LIGGGHTS engine writes no time series).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Tracked {
    /// Mass of the clumps whose centre lies in a vertical cylinder \[kg\].
    MassInCylinder {
        /// Axis position (x, y) \[m\].
        centre: [Expr; 2],
        /// Radius \[m\].
        radius: Expr,
        /// Bottom \[m\].
        z_min: Expr,
        /// Top \[m\].
        z_max: Expr,
    },
    /// The highest sphere top \[m\].
    TopOfParticles,
    /// A wall's position along an axis: `start` plus its displacement
    /// \[m\]; empty while the wall is absent.
    WallPosition {
        /// The wall.
        wall: String,
        /// The axis.
        axis: Axis,
        /// Its position when added \[m\].
        start: Expr,
    },
}

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl Axis {
    /// Its index (x 0, y 1, z 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// A response's measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureDef {
    /// The response's unit.
    pub unit: String,
    /// What the response is.
    pub doc: String,
    /// How it is measured (`demflow-measure`).
    pub method: Measurement,
}

/// A measurement of `demflow-measure` with its configuration.
// Parsed once per rig file: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Measurement {
    /// Mass of the clumps whose centre lies in a vertical cylinder over its
    /// volume \[kg/m³\] (`demflow_measure::bulk_density`).
    BulkDensity {
        /// Axis position (x, y) \[m\].
        centre: [Expr; 2],
        /// Radius \[m\].
        radius: Expr,
        /// Bottom \[m\].
        z_min: Expr,
        /// Top \[m\].
        z_max: Expr,
    },
    /// The angle of a free surface in an x–z slab \[deg\]
    /// (`demflow_measure::planar_flank_angle`).
    FlankAngle(Box<FlankAngleDef>),
}

/// The configuration of a free-surface angle measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlankAngleDef {
    /// The slab the surface is detected in \[m\].
    pub x_range: [Expr; 2],
    /// Its heights \[m\].
    pub z_range: [Expr; 2],
    /// Its depth (default: all y) \[m\].
    #[serde(default)]
    pub y_range: Option<[Expr; 2]>,
    /// The level heights are measured from \[m\].
    pub base_z: Expr,
    /// The x range of the flank \[m\].
    pub flank: [Expr; 2],
    /// Which way the surface falls.
    pub descends: demflow_measure::Descends,
    /// Lower end of the fitted window as a fraction of the flank height
    /// (default 0.2).
    #[serde(default)]
    pub lo_frac: Option<Expr>,
    /// Upper end (default 0.8).
    #[serde(default)]
    pub hi_frac: Option<Expr>,
    /// Warn below this flank height in particle sizes (default 10).
    #[serde(default)]
    pub min_height_particles: Option<Expr>,
}

/// Where a problem lies in a rig file, for messages: `procedure.steps[2].run.time`.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Field path.
    pub field: String,
    /// What is wrong and what is expected.
    pub message: String,
}

fn problem(field: impl Into<String>, message: impl Into<String>) -> Problem {
    Problem {
        field: field.into(),
        message: message.into(),
    }
}

/// The columns every run's time series has (a procedure's `series` may
/// not reuse them; the walls' force columns are `wall_<name>_f{x,y,z}_N`).
pub const RESERVED_SERIES: &[&str] = &["time_s", "phase", "clumps", "mass_kg", "kinetic_energy_J"];

/// The particle-model quantities every procedure may read.
pub const PARTICLE_NAMES: &[(&str, &str)] = &[
    ("clump_length", "m: the clump's largest extent"),
    ("clump_volume", "m³: the clump's volume"),
    ("clump_mass", "kg: the clump's mass"),
    ("r_max", "m: the largest sphere radius"),
    ("r_min", "m: the smallest sphere radius"),
    ("dt", "s: the time step"),
];

#[cfg(test)]
mod tests;
