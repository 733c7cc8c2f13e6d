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
//! ([`Resolved`]), with the field path in the message.

pub mod embedded;
pub mod expr;
pub mod geometry;
pub mod measure;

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

impl Procedure {
    /// Checks names and references once, when the file loads: every name an
    /// expression reads is a setting, a particle quantity or a derived
    /// quantity; walls are added before they are moved or removed and
    /// never twice; every measurement is sampled at most once and exists.
    pub fn check(&self, settings: &[&str]) -> Result<(), Problem> {
        let mut known: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
        known.extend(PARTICLE_NAMES.iter().map(|(n, _)| n.to_string()));
        for name in self.derived.keys() {
            if known.contains(name) || name == "pi" {
                return Err(problem(
                    format!("procedure.derived.{name}"),
                    "this name is already a setting or a particle quantity; choose another",
                ));
            }
        }
        known.extend(self.derived.keys().cloned());
        let mut exprs: Vec<(String, &Expr)> = Vec::new();
        for (k, e) in &self.derived {
            exprs.push((format!("procedure.derived.{k}"), e));
        }
        self.visit_exprs(&mut |field, e| exprs.push((field, e)));
        for (field, e) in exprs {
            if let Some(n) = e.names().into_iter().find(|n| !known.contains(n)) {
                return Err(problem(
                    field,
                    format!(
                        "`{e}` reads `{n}`, which is neither a setting, a particle quantity ({}) nor a derived quantity",
                        PARTICLE_NAMES
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        let mut walls: Vec<&str> = Vec::new();
        for (i, w) in self.walls.iter().enumerate() {
            add_wall_name(&mut walls, w, &format!("procedure.walls[{i}]"))?;
        }
        let mut sampled: Vec<&str> = Vec::new();
        for (i, step) in self.steps.iter().enumerate() {
            let at = format!("procedure.steps[{i}]");
            match step {
                Step::AddWall(w) => add_wall_name(&mut walls, w, &format!("{at}.add_wall"))?,
                Step::RemoveWall(name) => {
                    let k = walls.iter().position(|w| w == name).ok_or_else(|| {
                        problem(
                            format!("{at}.remove_wall"),
                            format!(
                                "no wall `{name}` is present here; present: {}",
                                walls.join(", ")
                            ),
                        )
                    })?;
                    walls.remove(k);
                }
                Step::Motion { wall, .. } => {
                    if !walls.contains(&wall.as_str()) {
                        return Err(problem(
                            format!("{at}.motion.wall"),
                            format!(
                                "no wall `{wall}` is present here; present: {}",
                                walls.join(", ")
                            ),
                        ));
                    }
                }
                Step::Run(r) => {
                    if r.phase.is_empty()
                        || !r
                            .phase
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_')
                    {
                        return Err(problem(
                            format!("{at}.run.phase"),
                            format!("`{}`: a phase name is letters, digits and _", r.phase),
                        ));
                    }
                    for m in &r.sample {
                        if !self.measure.contains_key(m) {
                            return Err(problem(
                                format!("{at}.run.sample"),
                                format!(
                                    "`{m}` is not a measurement of this rig (procedure.measure)"
                                ),
                            ));
                        }
                        if sampled.contains(&m.as_str()) {
                            return Err(problem(
                                format!("{at}.run.sample"),
                                format!("`{m}` is already sampled in an earlier step"),
                            ));
                        }
                        sampled.push(m);
                    }
                    if !r.sample.is_empty() && r.settle.is_some() {
                        return Err(problem(
                            format!("{at}.run"),
                            "a step samples or settles, not both: sample in a step of fixed time (after a settling step)",
                        ));
                    }
                    if r.sample.is_empty() != r.sample_every.is_none() {
                        return Err(problem(
                            format!("{at}.run"),
                            "`sample` and `sample_every` go together: list the measurements and the time between samples",
                        ));
                    }
                }
                Step::Insert(_) | Step::DeleteBelow(_) => {}
            }
        }
        let mut all_walls: Vec<&str> = self.walls.iter().map(|w| w.name.as_str()).collect();
        for step in &self.steps {
            if let Step::AddWall(w) = step {
                all_walls.push(&w.name);
            }
        }
        for (name, t) in &self.series {
            let at = format!("procedure.series.{name}");
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                || RESERVED_SERIES.contains(&name.as_str())
                || name.starts_with("wall_")
            {
                return Err(problem(
                    at,
                    format!(
                        "`{name}`: a series column is lower-case letters, digits and _, and not one every record has ({}, wall_*)",
                        RESERVED_SERIES.join(", ")
                    ),
                ));
            }
            if let Tracked::WallPosition { wall, .. } = t
                && !all_walls.contains(&wall.as_str())
            {
                return Err(problem(
                    format!("{at}.wall_position.wall"),
                    format!(
                        "no wall `{wall}` in this procedure; walls: {}",
                        all_walls.join(", ")
                    ),
                ));
            }
        }
        if self.measure.is_empty() {
            return Err(problem(
                "procedure.measure",
                "a procedure measures at least one response",
            ));
        }
        Ok(())
    }

    /// Calls `f` with every expression outside `derived` and its field path.
    fn visit_exprs<'a>(&'a self, f: &mut dyn FnMut(String, &'a Expr)) {
        let v3 = |f: &mut dyn FnMut(String, &'a Expr), at: &str, v: &'a Vec3Expr| {
            for (i, e) in v.iter().enumerate() {
                f(format!("{at}[{i}]"), e);
            }
        };
        v3(f, "procedure.domain.min", &self.domain.min);
        v3(f, "procedure.domain.max", &self.domain.max);
        if let Some(e) = &self.remove_below {
            f("procedure.remove_below".into(), e);
        }
        let wall = |f: &mut dyn FnMut(String, &'a Expr), at: &str, w: &'a WallDef| {
            for (i, s) in w.mesh.iter().enumerate() {
                let at = format!("{at}.mesh[{i}]");
                match s {
                    Shape::Cylinder {
                        base,
                        radius,
                        height,
                        segments,
                        rings,
                        ..
                    } => {
                        v3(f, &format!("{at}.cylinder.base"), base);
                        f(format!("{at}.cylinder.radius"), radius);
                        f(format!("{at}.cylinder.height"), height);
                        f(format!("{at}.cylinder.segments"), segments);
                        if let Some(r) = rings {
                            f(format!("{at}.cylinder.rings"), r);
                        }
                    }
                    Shape::Disc {
                        center,
                        radius,
                        segments,
                    } => {
                        v3(f, &format!("{at}.disc.center"), center);
                        f(format!("{at}.disc.radius"), radius);
                        f(format!("{at}.disc.segments"), segments);
                    }
                    Shape::Rectangle {
                        corner,
                        u,
                        v,
                        nu,
                        nv,
                    } => {
                        v3(f, &format!("{at}.rectangle.corner"), corner);
                        v3(f, &format!("{at}.rectangle.u"), u);
                        v3(f, &format!("{at}.rectangle.v"), v);
                        for (k, n) in [("nu", nu), ("nv", nv)] {
                            if let Some(n) = n {
                                f(format!("{at}.rectangle.{k}"), n);
                            }
                        }
                    }
                    Shape::BoxOpenTop { min, max } => {
                        v3(f, &format!("{at}.box_open_top.min"), min);
                        v3(f, &format!("{at}.box_open_top.max"), max);
                    }
                }
            }
            if let Some(r) = &w.rotate {
                v3(f, &format!("{at}.rotate.origin"), &r.origin);
                v3(f, &format!("{at}.rotate.axis"), &r.axis);
                f(format!("{at}.rotate.angle_deg"), &r.angle_deg);
            }
            if let Some(m) = &w.motion {
                motion_exprs(f, &format!("{at}.motion"), m);
            }
        };
        for (i, w) in self.walls.iter().enumerate() {
            wall(f, &format!("procedure.walls[{i}]"), w);
        }
        for (i, step) in self.steps.iter().enumerate() {
            let at = format!("procedure.steps[{i}]");
            match step {
                Step::Insert(s) => {
                    match &s.region {
                        RegionDef::Box { min, max } => {
                            v3(f, &format!("{at}.insert.region.box.min"), min);
                            v3(f, &format!("{at}.insert.region.box.max"), max);
                        }
                        RegionDef::Cylinder {
                            center,
                            radius,
                            z_min,
                            z_max,
                        } => {
                            let at = format!("{at}.insert.region.cylinder");
                            v3(f, &format!("{at}.center"), center);
                            f(format!("{at}.radius"), radius);
                            f(format!("{at}.z_min"), z_min);
                            f(format!("{at}.z_max"), z_max);
                        }
                    }
                    f(format!("{at}.insert.count"), &s.count);
                    f(format!("{at}.insert.rate"), &s.rate);
                    if let Some(v) = &s.velocity {
                        v3(f, &format!("{at}.insert.velocity"), v);
                    }
                }
                Step::Run(r) => {
                    f(format!("{at}.run.time"), &r.time);
                    if let Some(s) = &r.settle {
                        f(format!("{at}.run.settle.ke_per_clump"), &s.ke_per_clump);
                        f(format!("{at}.run.settle.min_time"), &s.min_time);
                    }
                    if let Some(e) = &r.sample_every {
                        f(format!("{at}.run.sample_every"), e);
                    }
                }
                Step::Motion { motion, .. } => {
                    motion_exprs(f, &format!("{at}.motion.motion"), motion)
                }
                Step::AddWall(w) => wall(f, &format!("{at}.add_wall"), w),
                Step::RemoveWall(_) => {}
                Step::DeleteBelow(e) => f(format!("{at}.delete_below"), e),
            }
        }
        for (name, t) in &self.series {
            let at = format!("procedure.series.{name}");
            match t {
                Tracked::MassInCylinder {
                    centre,
                    radius,
                    z_min,
                    z_max,
                } => {
                    let at = format!("{at}.mass_in_cylinder");
                    f(format!("{at}.centre[0]"), &centre[0]);
                    f(format!("{at}.centre[1]"), &centre[1]);
                    f(format!("{at}.radius"), radius);
                    f(format!("{at}.z_min"), z_min);
                    f(format!("{at}.z_max"), z_max);
                }
                Tracked::TopOfParticles => {}
                Tracked::WallPosition { start, .. } => {
                    f(format!("{at}.wall_position.start"), start)
                }
            }
        }
        for (name, m) in &self.measure {
            let at = format!("procedure.measure.{name}.method");
            match &m.method {
                Measurement::BulkDensity {
                    centre,
                    radius,
                    z_min,
                    z_max,
                } => {
                    let at = format!("{at}.bulk_density");
                    f(format!("{at}.centre[0]"), &centre[0]);
                    f(format!("{at}.centre[1]"), &centre[1]);
                    f(format!("{at}.radius"), radius);
                    f(format!("{at}.z_min"), z_min);
                    f(format!("{at}.z_max"), z_max);
                }
                Measurement::FlankAngle(fa) => {
                    let FlankAngleDef {
                        x_range,
                        z_range,
                        y_range,
                        base_z,
                        flank,
                        lo_frac,
                        hi_frac,
                        min_height_particles,
                        ..
                    } = &**fa;
                    let at = format!("{at}.flank_angle");
                    for (k, pair) in [
                        ("x_range", Some(x_range)),
                        ("z_range", Some(z_range)),
                        ("y_range", y_range.as_ref()),
                        ("flank", Some(flank)),
                    ] {
                        if let Some(p) = pair {
                            f(format!("{at}.{k}[0]"), &p[0]);
                            f(format!("{at}.{k}[1]"), &p[1]);
                        }
                    }
                    f(format!("{at}.base_z"), base_z);
                    for (k, e) in [
                        ("lo_frac", lo_frac),
                        ("hi_frac", hi_frac),
                        ("min_height_particles", min_height_particles),
                    ] {
                        if let Some(e) = e {
                            f(format!("{at}.{k}"), e);
                        }
                    }
                }
            }
        }
    }
}

fn motion_exprs<'a>(f: &mut dyn FnMut(String, &'a Expr), at: &str, m: &'a Motion) {
    match m {
        Motion::Fixed => {}
        Motion::Linear { velocity } => {
            for (i, e) in velocity.iter().enumerate() {
                f(format!("{at}.linear.velocity[{i}]"), e);
            }
        }
        Motion::Rotate { origin, axis, rpm } => {
            for (i, e) in origin.iter().enumerate() {
                f(format!("{at}.rotate.origin[{i}]"), e);
            }
            for (i, e) in axis.iter().enumerate() {
                f(format!("{at}.rotate.axis[{i}]"), e);
            }
            f(format!("{at}.rotate.rpm"), rpm);
        }
    }
}

fn add_wall_name<'a>(walls: &mut Vec<&'a str>, w: &'a WallDef, at: &str) -> Result<(), Problem> {
    if w.name.is_empty()
        || !w
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(problem(
            format!("{at}.name"),
            format!("`{}`: a wall name is letters, digits and _", w.name),
        ));
    }
    if walls.contains(&w.name.as_str()) {
        return Err(problem(
            format!("{at}.name"),
            format!("a wall `{}` is already present", w.name),
        ));
    }
    if w.mesh.is_empty() {
        return Err(problem(
            format!("{at}.mesh"),
            "a wall needs at least one shape",
        ));
    }
    walls.push(&w.name);
    Ok(())
}

/// The values a run works with: the scope (settings, particle quantities,
/// derived quantities) and the evaluation of expressions in it, each error
/// naming its field.
pub struct Resolved {
    /// Every name and its value.
    pub scope: Scope,
}

impl Resolved {
    /// The scope of a run: the settings' values (`Settings::values`: this
    /// module sits below `settings.rs`, which parses the procedure), the
    /// particle quantities, then the derived quantities of `procedure`.
    pub fn new(
        procedure: &Procedure,
        settings: &BTreeMap<String, serde_json::Value>,
        particle: &[(&str, f64)],
    ) -> Result<Resolved, Problem> {
        let mut scope = Scope::new();
        for (k, v) in settings {
            let value = match v {
                serde_json::Value::Number(n) => Value::Num(n.as_f64().unwrap_or(f64::NAN)),
                serde_json::Value::String(s) => Value::Str(s.clone()),
                serde_json::Value::Bool(b) => Value::Bool(*b),
                // Parameter maps are not readable from expressions.
                _ => continue,
            };
            scope.insert(k.clone(), value);
        }
        for (k, v) in particle {
            scope.insert((*k).to_string(), Value::Num(*v));
        }
        expr::evaluate_derived(&procedure.derived, &mut scope)
            .map_err(|(name, m)| problem(format!("procedure.derived.{name}"), m))?;
        Ok(Resolved { scope })
    }

    /// A finite number.
    pub fn num(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        e.number(&self.scope).map_err(|m| problem(field, m))
    }

    /// A finite number > 0.
    pub fn positive(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        let x = self.num(e, field)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a value > 0"),
            ))
        }
    }

    /// A finite number ≥ 0.
    pub fn non_negative(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        let x = self.num(e, field)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a value ≥ 0"),
            ))
        }
    }

    /// A whole number ≥ `min` (a count of facets, clumps).
    pub fn count(&self, e: &Expr, field: &str, min: usize) -> Result<usize, Problem> {
        let x = self.num(e, field)?;
        if x.fract() == 0.0 && x >= min as f64 && x < 1e12 {
            Ok(x as usize)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a whole number ≥ {min} (use ceil() or round())"),
            ))
        }
    }

    /// A point or vector.
    pub fn vec3(&self, v: &Vec3Expr, field: &str) -> Result<[f64; 3], Problem> {
        Ok([
            self.num(&v[0], &format!("{field}[0]"))?,
            self.num(&v[1], &format!("{field}[1]"))?,
            self.num(&v[2], &format!("{field}[2]"))?,
        ])
    }

    /// A run step's settling criterion, (threshold per clump \[J\],
    /// earliest end \[s\]), when it has one.
    pub fn settle(&self, r: &RunStep, at: &str) -> Result<Option<(f64, f64)>, Problem> {
        let Some(st) = &r.settle else {
            return Ok(None);
        };
        Ok(Some((
            self.non_negative(&st.ke_per_clump, &format!("{at}.run.settle.ke_per_clump"))?,
            self.non_negative(&st.min_time, &format!("{at}.run.settle.min_time"))?,
        )))
    }

    /// A sampling run step's interval in steps of `dt` (both engines sample
    /// after every this many steps of the step's own).
    pub fn sample_steps(&self, r: &RunStep, at: &str, dt: f64) -> Result<u64, Problem> {
        let e = r.sample_every.as_ref().ok_or_else(|| {
            problem(
                format!("{at}.run.sample_every"),
                "a sampling step needs `sample_every`",
            )
        })?;
        let every_s = self.positive(e, &format!("{at}.run.sample_every"))?;
        Ok(((every_s / dt).round() as u64).max(1))
    }

    /// An ascending pair.
    pub fn range(&self, v: &[Expr; 2], field: &str) -> Result<[f64; 2], Problem> {
        let a = self.num(&v[0], &format!("{field}[0]"))?;
        let b = self.num(&v[1], &format!("{field}[1]"))?;
        if a < b {
            Ok([a, b])
        } else {
            Err(problem(
                field,
                format!("[{a}, {b}]: expected the smaller value first"),
            ))
        }
    }
}

#[cfg(test)]
mod tests;
