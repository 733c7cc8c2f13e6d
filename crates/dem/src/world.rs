//! The simulation world and its step pipeline.
//!
//! [`World::step`] reads top to bottom as the stages of one velocity-Verlet
//! step (modelled on rapier's `PhysicsPipeline::step`): first half kick and
//! drift of the bodies → wall motion and removal → insertion → neighbour
//! maintenance (rebuild when the largest displacement exceeds half the skin)
//! → pair and wall contact forces → per-body gather → second half kick →
//! servo update (the body is `step_inner`). Every stage is timed in
//! [`StepCounters`]. [`World::run`] takes the steps between two points where
//! a stop condition or its callback can apply inside one entry into the
//! world's thread pool, so that no step waits for a worker to wake.
//!
//! Determinism: every parallel pass writes only to its own index (a pair, a
//! sphere or a body), parallel chunks are fixed ranges (not thread-count
//! dependent), and every sum is taken in a fixed order (a sphere sums its
//! pairs as sphere i in pair-list order, then its pairs as sphere j in
//! pair-list order), so a run is bitwise identical whatever the thread count.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::clump::{ClumpTemplate, PreparedTemplate};
use crate::contact::{CoeffsR, ContactInput, contact_force, contact_force_r, pair_input_r};
use crate::error::DemError;
use crate::insert::{InsertionSpec, InsertionState};
use crate::material::{Interaction, Material, MaterialId, MaterialTable};
use crate::math::{
    Lanes, Mat3, QUAT_IDENTITY, Quat, Real, Vec3, inverse_moments, mq_to_omega, mq_to_omega_inv,
    qmul, qnormalize, quat_to_mat, r_quat_to_mat, rotate_first_half,
};
use crate::mesh::{Feature, TriMesh, closest_point_on_triangle};
use crate::wall::{Wall, WallGeometry, WallId, WallLoad, WallMotion, WallState};

/// Index of a clump template in the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TemplateId(pub u32);

/// Stable identifier of a body (never reused, survives removal of others).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct BodyId(pub u64);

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

/// Wall-clock time per stage (nanoseconds, summed over steps) and event counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepCounters {
    /// Steps taken.
    pub steps: u64,
    /// Neighbour-list rebuilds.
    pub rebuilds: u64,
    /// Sphere–sphere contacts in the last step.
    pub pair_contacts: u64,
    /// Sphere–wall contacts in the last step.
    pub wall_contacts: u64,
    /// Listed neighbour pairs after the last rebuild.
    pub neighbour_pairs: u64,
    /// First half step: kick, drift, rotation, sphere update, displacement.
    pub ns_integrate: u64,
    /// Wall motion, removal and insertion.
    pub ns_walls: u64,
    /// Displacement check and neighbour rebuilds.
    pub ns_neighbour: u64,
    /// Sphere–sphere contact forces.
    pub ns_pair_forces: u64,
    /// Body pass: wall contacts of each body's spheres, per-body gather of
    /// pair forces, second half kick.
    pub ns_body_pass: u64,
    /// Wall-load sums and servo update.
    pub ns_wall_loads: u64,
}

/// Result of the timestep check (contact-model.md, "Timestep check").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimestepReport {
    /// The timestep.
    pub dt: f64,
    /// Rayleigh time t_R = π r sqrt(ρ/G)/(0.1631ν + 0.8766), minimum over spheres.
    pub rayleigh: f64,
    /// Hertz time t_H = 2.87 [m²/(R E*² v)]^0.2 at the current speeds (∞ when nothing moves).
    pub hertz: f64,
    /// The speed used for t_H: max(2 v_max, v_max + v_mesh).
    pub speed: f64,
    /// True when v_max Δt exceeds the skin or the smallest radius (LIGGGHTS warns then).
    pub warn_displacement: bool,
}

/// When a run stops.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum StopCondition {
    /// At simulated time t (absolute).
    Time(f64),
    /// After this many steps of this run.
    Steps(u64),
    /// When the total kinetic energy falls below `threshold` (J), checked every
    /// `check_every` steps once the simulated time is at least `min_time`.
    KineticEnergyBelow {
        /// Threshold in J.
        threshold: f64,
        /// Check interval in steps.
        check_every: u64,
        /// Earliest time to stop.
        min_time: f64,
    },
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The time condition was met.
    Time,
    /// The step-count condition was met.
    Steps,
    /// The kinetic energy fell below the threshold.
    KineticEnergy,
    /// The callback asked to stop.
    Callback,
}

/// Summary of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// Why it stopped.
    pub reason: StopReason,
    /// Steps taken in this run.
    pub steps: u64,
    /// Simulated time at the end.
    pub time: f64,
}

/// A read-only view of one body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyView {
    /// Stable id.
    pub id: BodyId,
    /// Template.
    pub template: TemplateId,
    /// Centre of mass.
    pub position: Vec3,
    /// Velocity of the centre of mass.
    pub velocity: Vec3,
    /// Angular velocity (world frame).
    pub omega: Vec3,
    /// Orientation (body principal frame → world).
    pub orientation: Quat,
    /// Mass.
    pub mass: f64,
    /// Number of spheres.
    pub spheres: usize,
}

/// A read-only view of one sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereView {
    /// The body it belongs to.
    pub body: BodyId,
    /// Centre.
    pub position: Vec3,
    /// Velocity of the centre.
    pub velocity: Vec3,
    /// Radius.
    pub radius: f64,
}

pub(crate) const MAX_WALL_CONTACTS: usize = 4;
const NO_TRI: u32 = u32::MAX;

/// One sphere's contact with one wall feature, with its tangential history.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct WallSlot {
    pub wall: u32,
    pub tri: u32,
    pub normal: Vec3,
    pub hist: Vec3,
    /// Force on the sphere and its torque about the sphere centre (last step).
    pub force: Vec3,
    pub torque: Vec3,
}

/// The wall contacts of one sphere (at most [`MAX_WALL_CONTACTS`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct WallSlots {
    pub n: u8,
    pub slot: [WallSlot; MAX_WALL_CONTACTS],
}

/// Everything that defines the state (serialised by save_state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Core {
    pub config: SimConfig,
    pub time: f64,
    pub step: u64,
    pub next_body_id: u64,
    pub materials: MaterialTable,
    pub templates: Vec<PreparedTemplate>,
    // Bodies (structure of arrays).
    pub b_id: Vec<u64>,
    pub b_template: Vec<u32>,
    pub b_x: Vec<Vec3>,
    pub b_v: Vec<Vec3>,
    pub b_q: Vec<Quat>,
    pub b_l: Vec<Vec3>,
    pub b_w: Vec<Vec3>,
    pub b_f: Vec<Vec3>,
    pub b_t: Vec<Vec3>,
    pub b_mass: Vec<f64>,
    pub b_moments: Vec<Vec3>,
    pub b_sph: Vec<u32>,
    // Spheres (structure of arrays); the spheres of a body are contiguous.
    pub s_body: Vec<u32>,
    pub s_local: Vec<Vec3>,
    pub s_r: Vec<f64>,
    pub s_mat: Vec<u32>,
    pub s_mass: Vec<f64>,
    pub s_x: Vec<Vec3>,
    pub s_v: Vec<Vec3>,
    pub s_w: Vec<Vec3>,
    pub walls: Vec<WallState>,
    // Neighbour state: reference positions, sorted pair list with history.
    pub nb_valid: bool,
    pub x_ref: Vec<Vec3>,
    pub wall_ref: Vec<(Mat3, Vec3)>,
    pub pair_i: Vec<u32>,
    pub pair_j: Vec<u32>,
    pub pair_hist: Vec<Vec3>,
    pub cand_start: Vec<u32>,
    pub cand: Vec<(u32, u32)>,
    pub wall_slots: Vec<WallSlots>,
    /// Copy of each sphere's `wall_slots[s].n`, packed so that the many
    /// spheres without wall contacts are checked without touching their slots.
    /// Derived: not saved, rebuilt on load.
    #[serde(skip)]
    pub wall_n: Vec<u8>,
    pub insertions: Vec<InsertionState>,
    pub forces_valid: bool,
    pub timestep_checked: bool,
}

/// What a touching pair leaves for its sphere j: the force on i (j gets
/// −f) and the torque on j.
#[derive(Clone, Copy, Debug, Default)]
struct JOut {
    f: Vec3,
    tj: Vec3,
}

/// Reusable buffers (not part of the state).
#[derive(Default)]
struct Workspace {
    /// The j-side outputs of the touching pairs, packed per chunk of spheres;
    /// the last entry is always zero (see `pair_slot`).
    j_out: Vec<JOut>,
    /// Where in `j_out` each listed pair's output lies; pairs that do not
    /// touch point at the zero entry at the end, so the gather adds without
    /// a (badly predicted) branch.
    pair_slot: Vec<u32>,
    /// Sum of the pair forces and torques on each sphere from the pairs where
    /// it is sphere i, in pair order (written by the pair pass).
    s_pair_ft: Vec<(Vec3, Vec3)>,
    /// The pairs of sphere s as sphere i: `pair_start[s]..pair_start[s + 1]`
    /// (the pair list is sorted by i).
    pair_start: Vec<u32>,
    /// The pairs where sphere s is sphere j, in pair order:
    /// `j_pairs[j_start[s]..j_start[s + 1]]`.
    j_start: Vec<u32>,
    j_pairs: Vec<u32>,
    /// (r_i + r_j)² of each listed pair: the overlap test streams this
    /// instead of looking up both radii.
    pair_cut2: Vec<f64>,
    /// Whether each sphere was within its radius plus the skin of a fixed
    /// plane when the lists were last built (see `build_gather`).
    s_near_plane: Vec<bool>,
    /// The live planes that move (checked for every sphere).
    moving_planes: Vec<(u32, Vec3, Vec3)>,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    /// Position and radius of the spheres in `cell_items` order.
    cell_pos: Vec<[f64; 4]>,
    /// Body of the spheres in `cell_items` order.
    cell_body: Vec<u32>,
    /// Fill cursor per cell (scratch for the counting sort).
    cell_fill: Vec<u32>,
    s_cell: Vec<u32>,
    inv_mom_valid: bool,
    planes: Vec<(u32, Vec3, Vec3)>,
    /// Per body-pass chunk, in sphere order: (wall, force on the sphere,
    /// its torque about the origin) of each wall contact, for `wall_loads`.
    wall_contrib: Vec<Vec<(u32, Vec3, Vec3)>>,
    /// Inverse principal moments of each body.
    b_inv_mom: Vec<Vec3>,
    /// Body index of each body id (u32::MAX when removed).
    id_index: Vec<u32>,
}

/// Spheres (as sphere i of their pairs) per parallel chunk in the pair pass.
const PCH: usize = 256;

/// Pairs whose overlap test runs before their contacts are computed (see `pair_pass`).
const PAIR_BLOCK: usize = 64;

/// Touching pairs computed side by side (see [`Lanes`]).
const PAIR_LANES: usize = 2;

/// Bodies per parallel chunk in the body passes.
const BCH: usize = 64;

/// Bodies rotated side by side in the first half step (see [`Lanes`]).
const LANES: usize = 4;

/// Three [`Lanes`] (a vector per lane) from `f(lane, component)`.
#[inline(always)]
fn lanes3<const N: usize>(f: impl Fn(usize, usize) -> f64) -> [Lanes<N>; 3] {
    std::array::from_fn(|k| Lanes(std::array::from_fn(|l| f(l, k))))
}

/// A raw pointer that parallel chunks use to write disjoint elements.
#[derive(Clone, Copy)]
struct SyncPtr<T>(*mut T, usize);
// SAFETY: used only where every index is written by exactly one chunk.
unsafe impl<T> Send for SyncPtr<T> {}
unsafe impl<T> Sync for SyncPtr<T> {}
impl<T> SyncPtr<T> {
    fn new(v: &mut [T]) -> SyncPtr<T> {
        SyncPtr(v.as_mut_ptr(), v.len())
    }
    /// # Safety
    /// No other reference to element `i` may exist while the result lives.
    #[allow(clippy::mut_from_ref)]
    unsafe fn at(&self, i: usize) -> &mut T {
        assert!(i < self.1);
        unsafe { &mut *self.0.add(i) }
    }
    /// Elements `start..end` as one slice.
    /// # Safety
    /// No other reference to these elements may exist while the result lives.
    #[allow(clippy::mut_from_ref)]
    unsafe fn slice(&self, start: usize, end: usize) -> &mut [T] {
        assert!(start <= end && end <= self.1);
        unsafe { std::slice::from_raw_parts_mut(self.0.add(start), end - start) }
    }
}

/// A DEM world: materials, clump templates, bodies, walls and insertions.
pub struct World {
    pub(crate) core: Core,
    ws: Workspace,
    pool: Arc<rayon::ThreadPool>,
    counters: StepCounters,
}

fn build_pool(threads: usize) -> Result<Arc<rayon::ThreadPool>, DemError> {
    let threads = threads.max(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map(Arc::new)
        .map_err(|e| DemError::ThreadPool {
            threads,
            message: e.to_string(),
        })
}

/// Parallel passes split into pieces of at least this many items so that
/// the scheduling overhead stays small next to the work.
const MIN_LEN: usize = 256;

impl World {
    /// An empty world.
    pub fn new(config: SimConfig) -> Result<World, DemError> {
        if !(config.dt > 0.0 && config.dt.is_finite()) {
            return Err(DemError::InvalidConfig {
                field: "dt",
                value: config.dt,
                expected: "a finite Δt > 0 s".into(),
            });
        }
        if !(config.skin > 0.0 && config.skin.is_finite()) {
            return Err(DemError::InvalidConfig {
                field: "skin",
                value: config.skin,
                expected: "a finite skin > 0 m".into(),
            });
        }
        let pool = build_pool(config.threads)?;
        let core = Core {
            config,
            time: 0.0,
            step: 0,
            next_body_id: 0,
            materials: MaterialTable::default(),
            templates: Vec::new(),
            b_id: Vec::new(),
            b_template: Vec::new(),
            b_x: Vec::new(),
            b_v: Vec::new(),
            b_q: Vec::new(),
            b_l: Vec::new(),
            b_w: Vec::new(),
            b_f: Vec::new(),
            b_t: Vec::new(),
            b_mass: Vec::new(),
            b_moments: Vec::new(),
            b_sph: vec![0],
            s_body: Vec::new(),
            s_local: Vec::new(),
            s_r: Vec::new(),
            s_mat: Vec::new(),
            s_mass: Vec::new(),
            s_x: Vec::new(),
            s_v: Vec::new(),
            s_w: Vec::new(),
            walls: Vec::new(),
            nb_valid: false,
            x_ref: Vec::new(),
            wall_ref: Vec::new(),
            pair_i: Vec::new(),
            pair_j: Vec::new(),
            pair_hist: Vec::new(),
            cand_start: vec![0],
            cand: Vec::new(),
            wall_slots: Vec::new(),
            wall_n: Vec::new(),
            insertions: Vec::new(),
            forces_valid: false,
            timestep_checked: false,
        };
        Ok(World {
            core,
            ws: Workspace::default(),
            pool,
            counters: StepCounters::default(),
        })
    }

    // ----- building -----

    /// Adds a material.
    pub fn add_material(&mut self, m: Material) -> Result<MaterialId, DemError> {
        self.core.materials.add(m)
    }

    /// Sets the interaction of two materials (symmetric).
    pub fn set_interaction(
        &mut self,
        a: MaterialId,
        b: MaterialId,
        it: Interaction,
    ) -> Result<(), DemError> {
        self.core.materials.set_interaction(a, b, it)?;
        self.core.forces_valid = false;
        Ok(())
    }

    /// The material table.
    pub fn materials(&self) -> &MaterialTable {
        &self.core.materials
    }

    /// Registers a clump template made of `material` at `density` (kg/m³).
    pub fn add_template(
        &mut self,
        template: ClumpTemplate,
        density: f64,
        material: MaterialId,
    ) -> Result<TemplateId, DemError> {
        if material.0 as usize >= self.core.materials.len() {
            return Err(DemError::UnknownMaterial(material.0));
        }
        let p = PreparedTemplate::new(template, density, material.0)?;
        self.core.templates.push(p);
        self.core.timestep_checked = false;
        Ok(TemplateId(self.core.templates.len() as u32 - 1))
    }

    /// Mass properties of a registered template.
    pub fn template_mass_properties(&self, t: TemplateId) -> Option<&crate::clump::MassProperties> {
        self.core.templates.get(t.0 as usize).map(|p| &p.props)
    }

    /// Adds a body of template `t` with its template frame rotated by
    /// `orientation` (template frame → world) and its centre of mass at `position`.
    pub fn add_body(
        &mut self,
        t: TemplateId,
        position: Vec3,
        orientation: Quat,
        velocity: Vec3,
        omega: Vec3,
    ) -> Result<BodyId, DemError> {
        let tp = self
            .core
            .templates
            .get(t.0 as usize)
            .ok_or(DemError::UnknownTemplate(t.0))?;
        let mut q = qmul(&orientation, &tp.body_to_template);
        qnormalize(&mut q);
        Ok(self.push_body(t.0, position, q, velocity, omega))
    }

    pub(crate) fn push_body(
        &mut self,
        t: u32,
        position: Vec3,
        q: Quat,
        velocity: Vec3,
        omega: Vec3,
    ) -> BodyId {
        let c = &mut self.core;
        let tp = &c.templates[t as usize];
        let id = c.next_body_id;
        c.next_body_id += 1;
        let b = c.b_id.len() as u32;
        let rot = quat_to_mat(&q);
        let moments = tp.props.principal_moments;
        // Angular momentum L = R diag(I) Rᵀ ω.
        let wb = rot.transpose() * omega;
        let l = rot * Vec3::new(wb.x * moments.x, wb.y * moments.y, wb.z * moments.z);
        c.b_id.push(id);
        c.b_template.push(t);
        c.b_x.push(position);
        c.b_v.push(velocity);
        c.b_q.push(q);
        c.b_l.push(l);
        c.b_w.push(mq_to_omega(&l, &q, &moments));
        c.b_f.push(c.config.gravity * tp.props.mass);
        c.b_t.push(Vec3::zeros());
        c.b_mass.push(tp.props.mass);
        c.b_moments.push(moments);
        for (k, local) in tp.local.iter().enumerate() {
            let x = position + rot * local;
            c.s_body.push(b);
            c.s_local.push(*local);
            c.s_r.push(tp.radii[k]);
            c.s_mat.push(tp.material);
            c.s_mass.push(tp.props.mass);
            c.s_x.push(x);
            c.s_v.push(velocity + omega.cross(&(x - position)));
            c.s_w.push(omega);
            c.x_ref.push(x);
            c.wall_slots.push(WallSlots::default());
            c.wall_n.push(0);
        }
        c.b_sph.push(c.s_body.len() as u32);
        self.ws.id_index.resize(c.next_body_id as usize, u32::MAX);
        self.ws.id_index[id as usize] = b;
        self.ws.inv_mom_valid = false;
        c.nb_valid = false;
        c.forces_valid = false;
        c.timestep_checked = false;
        BodyId(id)
    }

    /// Adds a wall.
    pub fn add_wall(&mut self, wall: Wall) -> Result<WallId, DemError> {
        if wall.material.0 as usize >= self.core.materials.len() {
            return Err(DemError::UnknownMaterial(wall.material.0));
        }
        match &wall.geometry {
            WallGeometry::Mesh(m) => m.validate()?,
            WallGeometry::Plane { normal, .. } => {
                if !(normal.norm() > 0.0) {
                    return Err(DemError::InvalidMesh(format!(
                        "plane wall '{}' has a zero normal",
                        wall.name
                    )));
                }
            }
        }
        let id = self.core.walls.len() as u32;
        self.check_motion(id, &wall.motion)?;
        let mut wall = wall;
        if let WallGeometry::Plane { normal, .. } = &mut wall.geometry {
            *normal = normal.normalize();
        }
        let ws = WallState::new(wall, self.core.time);
        self.core.wall_ref.push((ws.rot_m, ws.trans));
        self.core.walls.push(ws);
        self.core.nb_valid = false;
        self.core.forces_valid = false;
        Ok(WallId(id))
    }

    fn check_motion(&self, id: u32, m: &WallMotion) -> Result<(), DemError> {
        match m {
            WallMotion::Servo(s) => {
                let limit = self.core.config.skin / (2.0 * self.core.config.dt);
                if !(s.v_max > 0.0) || s.v_max >= limit {
                    return Err(DemError::ServoTooFast {
                        wall: id,
                        v_max: s.v_max,
                        limit,
                    });
                }
                if s.target == 0.0 || !s.target.is_finite() {
                    return Err(DemError::InvalidConfig {
                        field: "servo target",
                        value: s.target,
                        expected: "a non-zero force (N)".into(),
                    });
                }
                if !(s.axis.norm() > 0.0) {
                    return Err(DemError::InvalidConfig {
                        field: "servo axis",
                        value: 0.0,
                        expected: "a non-zero axis".into(),
                    });
                }
            }
            WallMotion::Rotate { period, axis, .. }
                if (*period == 0.0 || !period.is_finite() || !(axis.norm() > 0.0)) =>
            {
                return Err(DemError::InvalidConfig {
                    field: "rotation period",
                    value: *period,
                    expected: "a finite non-zero period and a non-zero axis".into(),
                });
            }
            _ => {}
        }
        Ok(())
    }

    /// Changes a wall's motion from now on (the wall keeps its current pose).
    pub fn set_wall_motion(&mut self, id: WallId, motion: WallMotion) -> Result<(), DemError> {
        self.check_motion(id.0, &motion)?;
        let mut motion = motion;
        if let WallMotion::Servo(s) = &mut motion {
            s.axis = s.axis.normalize();
        }
        let time = self.core.time;
        let w = self.wall_mut(id)?;
        w.set_motion(motion, time);
        // The spheres' near-plane flags assume fixed planes stay fixed.
        self.core.nb_valid = false;
        Ok(())
    }

    /// Removes a wall now.
    pub fn remove_wall(&mut self, id: WallId) -> Result<(), DemError> {
        let w = self.wall_mut(id)?;
        w.alive = false;
        w.load = WallLoad::default();
        self.core.nb_valid = false;
        Ok(())
    }

    fn wall_mut(&mut self, id: WallId) -> Result<&mut WallState, DemError> {
        match self.core.walls.get_mut(id.0 as usize) {
            Some(w) if w.alive => Ok(w),
            _ => Err(DemError::UnknownWall(id.0)),
        }
    }

    /// Schedules an insertion (see [`InsertionSpec`]); one with no rate inserts
    /// everything at the next step. Use [`World::insert_now`] to insert at once.
    pub fn add_insertion(&mut self, spec: InsertionSpec) -> Result<(), DemError> {
        if spec.template.0 as usize >= self.core.templates.len() {
            return Err(DemError::UnknownTemplate(spec.template.0));
        }
        self.core
            .insertions
            .push(InsertionState::new(spec, self.core.step));
        self.core.timestep_checked = false;
        Ok(())
    }

    /// Inserts all particles of `spec` now; fails if they do not all fit.
    pub fn insert_now(&mut self, spec: InsertionSpec) -> Result<usize, DemError> {
        if spec.template.0 as usize >= self.core.templates.len() {
            return Err(DemError::UnknownTemplate(spec.template.0));
        }
        let mut st = InsertionState::new(spec, self.core.step);
        let want = st.spec.count;
        let placed = crate::insert::insert_batch(self, &mut st, want);
        if placed < want {
            return Err(DemError::InsertionFailed {
                placed,
                wanted: want,
                attempts: st.spec.max_attempts * want,
            });
        }
        Ok(placed)
    }

    /// Removes every body for which `pred` is true; returns how many.
    pub fn remove_bodies_where(&mut self, mut pred: impl FnMut(&BodyView) -> bool) -> usize {
        let nb = self.core.b_id.len();
        let keep: Vec<bool> = (0..nb).map(|b| !pred(&self.body_view(b))).collect();
        let removed = keep.iter().filter(|k| !**k).count();
        if removed > 0 {
            self.compact(&keep);
        }
        removed
    }

    /// Removes every body whose centre of mass lies inside `region`.
    pub fn remove_bodies_in(&mut self, region: &crate::insert::Region) -> usize {
        self.remove_bodies_where(|b| region.contains(&b.position))
    }

    /// Drops bodies with keep[b] == false, remapping sphere indices in the
    /// pair list (the mapping is monotonic, so the list stays sorted and the
    /// neighbour lists stay valid).
    fn compact(&mut self, keep: &[bool]) {
        let c = &mut self.core;
        let ns = c.s_body.len();
        let mut smap = vec![u32::MAX; ns];
        let mut next = 0u32;
        let mut bmap = vec![u32::MAX; keep.len()];
        let mut nbk = 0u32;
        for (b, &k) in keep.iter().enumerate() {
            if k {
                bmap[b] = nbk;
                nbk += 1;
                for s in c.b_sph[b]..c.b_sph[b + 1] {
                    smap[s as usize] = next;
                    next += 1;
                }
            }
        }
        fn filt<T: Copy>(v: &mut Vec<T>, keep: impl Fn(usize) -> bool) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep(i) {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        let kb = |b: usize| keep[b];
        filt(&mut c.b_id, kb);
        filt(&mut c.b_template, kb);
        filt(&mut c.b_x, kb);
        filt(&mut c.b_v, kb);
        filt(&mut c.b_q, kb);
        filt(&mut c.b_l, kb);
        filt(&mut c.b_w, kb);
        filt(&mut c.b_f, kb);
        filt(&mut c.b_t, kb);
        filt(&mut c.b_mass, kb);
        filt(&mut c.b_moments, kb);
        let ks = |s: usize| smap[s] != u32::MAX;
        // Rebuild the sphere ranges before the sphere arrays are filtered.
        let mut sph = vec![0u32];
        for (b, &k) in keep.iter().enumerate() {
            if k {
                let n = c.b_sph[b + 1] - c.b_sph[b];
                sph.push(sph.last().unwrap() + n);
            }
        }
        c.b_sph = sph;
        let old_body = c.s_body.clone();
        filt(&mut c.s_body, ks);
        for (s, b) in c.s_body.iter_mut().enumerate() {
            let _ = s;
            *b = bmap[*b as usize];
        }
        let _ = old_body;
        filt(&mut c.s_local, ks);
        filt(&mut c.s_r, ks);
        filt(&mut c.s_mat, ks);
        filt(&mut c.s_mass, ks);
        filt(&mut c.s_x, ks);
        filt(&mut c.s_v, ks);
        filt(&mut c.s_w, ks);
        filt(&mut c.x_ref, ks);
        filt(&mut c.wall_slots, ks);
        filt(&mut c.wall_n, ks);
        // Candidate lists per sphere.
        let mut cs = vec![0u32];
        let mut cand = Vec::with_capacity(c.cand.len());
        if c.cand_start.len() == ns + 1 {
            for s in 0..ns {
                if smap[s] != u32::MAX {
                    cand.extend_from_slice(
                        &c.cand[c.cand_start[s] as usize..c.cand_start[s + 1] as usize],
                    );
                    cs.push(cand.len() as u32);
                }
            }
            c.cand = cand;
            c.cand_start = cs;
        } else {
            c.nb_valid = false;
        }
        // Pair list.
        let mut k = 0;
        for p in 0..c.pair_i.len() {
            let (i, j) = (smap[c.pair_i[p] as usize], smap[c.pair_j[p] as usize]);
            if i != u32::MAX && j != u32::MAX {
                c.pair_i[k] = i;
                c.pair_j[k] = j;
                c.pair_hist[k] = c.pair_hist[p];
                k += 1;
            }
        }
        c.pair_i.truncate(k);
        c.pair_j.truncate(k);
        c.pair_hist.truncate(k);
        self.build_gather();
        self.rebuild_id_index();
        self.ws.inv_mom_valid = false;
        self.core.forces_valid = false;
    }

    // ----- accessors -----

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.core.config
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.core.time
    }

    /// Steps taken since the world was created.
    pub fn step_count(&self) -> u64 {
        self.core.step
    }

    /// Per-stage timings and counts.
    pub fn counters(&self) -> &StepCounters {
        &self.counters
    }

    /// Resets the counters.
    pub fn reset_counters(&mut self) {
        self.counters = StepCounters::default();
    }

    /// Number of bodies.
    pub fn body_count(&self) -> usize {
        self.core.b_id.len()
    }

    /// Number of spheres.
    pub fn sphere_count(&self) -> usize {
        self.core.s_body.len()
    }

    fn body_view(&self, b: usize) -> BodyView {
        let c = &self.core;
        BodyView {
            id: BodyId(c.b_id[b]),
            template: TemplateId(c.b_template[b]),
            position: c.b_x[b],
            velocity: c.b_v[b],
            omega: c.b_w[b],
            orientation: c.b_q[b],
            mass: c.b_mass[b],
            spheres: (c.b_sph[b + 1] - c.b_sph[b]) as usize,
        }
    }

    /// All bodies, in the engine's internal order (bodies are re-sorted
    /// spatially at neighbour rebuilds for cache locality; identify them by
    /// [`BodyView::id`]).
    pub fn bodies(&self) -> impl Iterator<Item = BodyView> + '_ {
        (0..self.body_count()).map(|b| self.body_view(b))
    }

    fn index_of(&self, id: BodyId) -> Option<usize> {
        match self.ws.id_index.get(id.0 as usize) {
            Some(&b) if b != u32::MAX => Some(b as usize),
            _ => None,
        }
    }

    fn rebuild_id_index(&mut self) {
        self.ws.id_index.clear();
        self.ws
            .id_index
            .resize(self.core.next_body_id as usize, u32::MAX);
        for (b, &id) in self.core.b_id.iter().enumerate() {
            self.ws.id_index[id as usize] = b as u32;
        }
    }

    /// The body with id `id`, if it still exists.
    pub fn body(&self, id: BodyId) -> Option<BodyView> {
        self.index_of(id).map(|b| self.body_view(b))
    }

    /// The spheres of body `id`.
    pub fn body_spheres(&self, id: BodyId) -> Vec<SphereView> {
        match self.index_of(id) {
            Some(b) => (self.core.b_sph[b]..self.core.b_sph[b + 1])
                .map(|s| self.sphere_view(s as usize))
                .collect(),
            None => Vec::new(),
        }
    }

    fn sphere_view(&self, s: usize) -> SphereView {
        let c = &self.core;
        SphereView {
            body: BodyId(c.b_id[c.s_body[s] as usize]),
            position: c.s_x[s],
            velocity: {
                let b = c.s_body[s] as usize;
                c.b_v[b] + c.b_w[b].cross(&(c.s_x[s] - c.b_x[b]))
            },
            radius: c.s_r[s],
        }
    }

    /// All spheres.
    pub fn spheres(&self) -> impl Iterator<Item = SphereView> + '_ {
        (0..self.sphere_count()).map(|s| self.sphere_view(s))
    }

    /// Sphere centres (same order as [`World::sphere_radii`]).
    pub fn sphere_positions(&self) -> &[Vec3] {
        &self.core.s_x
    }

    /// Sphere radii.
    pub fn sphere_radii(&self) -> &[f64] {
        &self.core.s_r
    }

    /// Sets the velocity and angular velocity of a body (e.g. to launch a test particle).
    pub fn set_body_velocity(
        &mut self,
        id: BodyId,
        velocity: Vec3,
        omega: Vec3,
    ) -> Result<(), DemError> {
        let b = self
            .index_of(id)
            .ok_or_else(|| DemError::State(format!("no body {}", id.0)))?;
        let c = &mut self.core;
        let rot = quat_to_mat(&c.b_q[b]);
        let m = c.b_moments[b];
        let wb = rot.transpose() * omega;
        c.b_l[b] = rot * Vec3::new(wb.x * m.x, wb.y * m.y, wb.z * m.z);
        c.b_v[b] = velocity;
        c.b_w[b] = mq_to_omega(&c.b_l[b], &c.b_q[b], &m);
        self.update_spheres_of(b);
        self.core.forces_valid = false;
        Ok(())
    }

    fn update_spheres_of(&mut self, b: usize) {
        let c = &mut self.core;
        let rot = quat_to_mat(&c.b_q[b]);
        for s in c.b_sph[b] as usize..c.b_sph[b + 1] as usize {
            let d = rot * c.s_local[s];
            c.s_x[s] = c.b_x[b] + d;
            c.s_v[s] = c.b_v[b] + c.b_w[b].cross(&d);
            c.s_w[s] = c.b_w[b];
        }
    }

    /// Sets gravity (takes effect from the next force computation).
    pub fn set_gravity(&mut self, g: Vec3) {
        self.core.config.gravity = g;
    }

    /// Total force and torque (about the centre of mass) on each body from the
    /// last force computation, gravity included, in body order.
    pub fn body_forces(&self) -> impl Iterator<Item = (Vec3, Vec3)> + '_ {
        self.core
            .b_f
            .iter()
            .copied()
            .zip(self.core.b_t.iter().copied())
    }

    /// Total kinetic energy, translational plus rotational (J).
    pub fn kinetic_energy(&self) -> f64 {
        let c = &self.core;
        let mut e = 0.0;
        for b in 0..c.b_id.len() {
            e += 0.5 * c.b_mass[b] * c.b_v[b].norm_squared() + 0.5 * c.b_w[b].dot(&c.b_l[b]);
        }
        e
    }

    /// Force and torque the particles exerted on wall `id` in the last step.
    pub fn wall_load(&self, id: WallId) -> Option<WallLoad> {
        self.core
            .walls
            .get(id.0 as usize)
            .filter(|w| w.alive)
            .map(|w| w.load)
    }

    /// Number of walls ever added (ids are 0..count; removed walls stay counted).
    pub fn wall_count(&self) -> usize {
        self.core.walls.len()
    }

    /// True while wall `id` exists.
    pub fn wall_alive(&self, id: WallId) -> bool {
        self.core.walls.get(id.0 as usize).is_some_and(|w| w.alive)
    }

    /// Name of wall `id`.
    pub fn wall_name(&self, id: WallId) -> Option<&str> {
        self.core
            .walls
            .get(id.0 as usize)
            .map(|w| w.wall.name.as_str())
    }

    /// Current translation of wall `id` from its initial position (m).
    pub fn wall_displacement(&self, id: WallId) -> Option<Vec3> {
        self.core.walls.get(id.0 as usize).map(|w| w.trans)
    }

    /// Current rotation of wall `id` from its initial orientation.
    pub fn wall_rotation(&self, id: WallId) -> Option<Quat> {
        self.core.walls.get(id.0 as usize).map(|w| w.rot)
    }

    /// A mesh wall's triangles in their current world position.
    pub fn wall_mesh(&self, id: WallId) -> Option<TriMesh> {
        self.core
            .walls
            .get(id.0 as usize)
            .and_then(|w| w.world_mesh())
    }

    /// A plane wall's current (point, normal).
    pub fn wall_plane(&self, id: WallId) -> Option<(Vec3, Vec3)> {
        self.core
            .walls
            .get(id.0 as usize)
            .and_then(|w| w.plane_world())
    }

    /// Ids of all live walls.
    pub fn live_walls(&self) -> Vec<WallId> {
        (0..self.core.walls.len() as u32)
            .filter(|&w| self.core.walls[w as usize].alive)
            .map(WallId)
            .collect()
    }

    // ----- timestep check -----

    /// The Rayleigh and Hertz times of the particles present or scheduled.
    pub fn timestep_report(&self) -> Result<TimestepReport, DemError> {
        let c = &self.core;
        let mut v_max: f64 = 0.0;
        for s in self.spheres() {
            v_max = v_max.max(s.velocity.norm());
        }
        for ins in &c.insertions {
            v_max = v_max.max(ins.spec.velocity.norm());
        }
        let mut v_mesh: f64 = 0.0;
        for w in c.walls.iter().filter(|w| w.alive) {
            let v = match w.wall.motion {
                WallMotion::Fixed => 0.0,
                WallMotion::Linear { velocity } => velocity.norm(),
                WallMotion::Rotate { period, .. } => {
                    2.0 * std::f64::consts::PI / period.abs() * w.extent
                }
                WallMotion::Servo(s) => s.v_max,
            };
            v_mesh = v_mesh.max(v);
        }
        let speed = (2.0 * v_max).max(v_max + v_mesh);
        let mut rayleigh = f64::INFINITY;
        let mut hertz = f64::INFINITY;
        let mut r_min = f64::INFINITY;
        for t in &c.templates {
            let m = c.materials.material(MaterialId(t.material));
            let g = m.young / (2.0 * (1.0 + m.poisson));
            let e_star = m.young / (2.0 * (1.0 - m.poisson * m.poisson));
            for &r in &t.radii {
                r_min = r_min.min(r);
                let tr = std::f64::consts::PI * r * (t.density / g).sqrt()
                    / (0.1631 * m.poisson + 0.8766);
                rayleigh = rayleigh.min(tr);
                if speed > 0.0 {
                    // m the particle's own mass, R = r/2 (contact-model.md).
                    let mass = t.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
                    let th = 2.87 * (mass * mass / (0.5 * r * e_star * e_star * speed)).powf(0.2);
                    hertz = hertz.min(th);
                }
            }
        }
        let dt = c.config.dt;
        let warn_displacement = v_max * dt > c.config.skin || v_max * dt > r_min;
        Ok(TimestepReport {
            dt,
            rayleigh,
            hertz,
            speed,
            warn_displacement,
        })
    }

    /// Runs the timestep check; errors when Δt > 0.2 t_R with both times in the message.
    pub fn check_timestep(&self) -> Result<TimestepReport, DemError> {
        let rep = self.timestep_report()?;
        if rep.rayleigh.is_finite() && rep.dt > 0.2 * rep.rayleigh {
            return Err(DemError::TimestepTooLarge {
                dt: rep.dt,
                rayleigh: rep.rayleigh,
                limit: 0.2 * rep.rayleigh,
                hertz: if rep.hertz.is_finite() {
                    format!("{:e}", rep.hertz)
                } else {
                    "inf (nothing moves)".into()
                },
            });
        }
        Ok(rep)
    }

    fn check_interactions(&self) -> Result<(), DemError> {
        let c = &self.core;
        let mut mats: Vec<u32> = c.templates.iter().map(|t| t.material).collect();
        mats.sort_unstable();
        mats.dedup();
        for (k, &a) in mats.iter().enumerate() {
            for &b in &mats[k..] {
                c.materials.require(MaterialId(a), MaterialId(b))?;
            }
            for w in c.walls.iter().filter(|w| w.alive) {
                c.materials.require(MaterialId(a), w.wall.material)?;
            }
        }
        Ok(())
    }

    // ----- the step -----

    /// Advances the world by one timestep.
    pub fn step(&mut self) -> Result<(), DemError> {
        self.steps(1)
    }

    /// Advances the world by `n` timesteps inside one entry into the thread
    /// pool: handing each step to the pool separately costs a wake-up of a
    /// worker per step (~40 µs on a VM, 2 s over the 50 000-step pour).
    fn steps(&mut self, n: u64) -> Result<(), DemError> {
        let pool = self.pool.clone();
        pool.install(|| {
            for _ in 0..n {
                if !self.core.timestep_checked {
                    self.check_interactions()?;
                    if self.core.config.check_timestep {
                        self.check_timestep()?;
                    }
                    self.core.timestep_checked = true;
                }
                self.step_inner()?;
            }
            Ok(())
        })
    }

    /// Recomputes the contact forces and wall loads of the current state
    /// without moving anything (tangential histories advance by one Δt of the
    /// current relative velocity, as at the start of a LIGGGHTS run).
    pub fn refresh_forces(&mut self) -> Result<(), DemError> {
        self.check_interactions()?;
        let pool = self.pool.clone();
        pool.install(|| {
            self.update_spheres();
            self.neighbour_stage(true);
            self.pair_pass();
            self.body_pass(false);
            self.wall_loads();
        });
        self.core.forces_valid = true;
        Ok(())
    }

    fn step_inner(&mut self) -> Result<(), DemError> {
        if !self.core.forces_valid {
            self.update_spheres();
            self.neighbour_stage(true);
            self.pair_pass();
            self.body_pass(false);
            self.wall_loads();
            self.core.forces_valid = true;
        }
        let dt = self.core.config.dt;

        // 1. First half kick and drift of the bodies; spheres follow.
        let t0 = Instant::now();
        let max_disp = self.integrate_first_half();
        self.counters.ns_integrate += t0.elapsed().as_nanos() as u64;

        // 2. Wall motion, removal; insertion.
        let t0 = Instant::now();
        self.core.time = (self.core.step + 1) as f64 * dt;
        let time = self.core.time;
        for w in self.core.walls.iter_mut().filter(|w| w.alive) {
            if let Some(tr) = w.wall.remove_at
                && time >= tr - 0.5 * dt
            {
                w.alive = false;
                w.load = WallLoad::default();
                self.core.nb_valid = false;
                continue;
            }
            w.update_pose(time, dt);
        }
        let inserted = crate::insert::run_scheduled(self);
        if inserted > 0 {
            self.core.timestep_checked = false;
        }
        self.counters.ns_walls += t0.elapsed().as_nanos() as u64;

        // 3. Neighbour maintenance (rebuild when a sphere moved more than skin/2).
        let t0 = Instant::now();
        if self.needs_rebuild(max_disp) {
            self.rebuild();
        }
        self.counters.ns_neighbour += t0.elapsed().as_nanos() as u64;

        // 4. Sphere–sphere contact forces, once per pair.
        let t0 = Instant::now();
        self.pair_pass();
        self.counters.ns_pair_forces += t0.elapsed().as_nanos() as u64;

        // 5. Per body: wall contacts of its spheres, gather, second half kick.
        let t0 = Instant::now();
        self.body_pass(true);
        self.counters.ns_body_pass += t0.elapsed().as_nanos() as u64;

        // 6. Wall loads (fixed order), servo update.
        let t0 = Instant::now();
        self.wall_loads();
        for w in self.core.walls.iter_mut().filter(|w| w.alive) {
            w.update_servo(dt);
        }
        self.core.step += 1;
        self.counters.steps += 1;
        self.counters.ns_wall_loads += t0.elapsed().as_nanos() as u64;
        if self.core.step.is_multiple_of(1000) {
            self.check_finite()?;
        }
        Ok(())
    }

    fn check_finite(&self) -> Result<(), DemError> {
        let c = &self.core;
        for b in 0..c.b_id.len() {
            let ok = c.b_x[b]
                .iter()
                .chain(c.b_v[b].iter())
                .all(|v| v.is_finite());
            if !ok {
                return Err(DemError::NonFinite {
                    step: c.step,
                    time: c.time,
                    body: c.b_id[b],
                });
            }
        }
        Ok(())
    }

    fn ensure_inv_moments(&mut self) {
        let nb = self.core.b_id.len();
        if self.ws.b_inv_mom.len() != nb || !self.ws.inv_mom_valid {
            self.ws.b_inv_mom.clear();
            self.ws
                .b_inv_mom
                .extend(self.core.b_moments.iter().map(inverse_moments));
            self.ws.inv_mom_valid = true;
        }
    }

    /// First half kick, drift and Richardson rotation of every body, then its
    /// spheres' positions and velocities (LIGGGHTS `fix multisphere`
    /// initial_integrate). Returns the largest sphere displacement since the
    /// last rebuild.
    fn integrate_first_half(&mut self) -> f64 {
        self.ensure_inv_moments();
        let c = &mut self.core;
        let dt = c.config.dt;
        let dtf = 0.5 * dt;
        let nb = c.b_id.len();
        let (px, pv, pq, pl, pw) = (
            SyncPtr::new(&mut c.b_x),
            SyncPtr::new(&mut c.b_v),
            SyncPtr::new(&mut c.b_q),
            SyncPtr::new(&mut c.b_l),
            SyncPtr::new(&mut c.b_w),
        );
        let (psx, psv, psw) = (
            SyncPtr::new(&mut c.s_x),
            SyncPtr::new(&mut c.s_v),
            SyncPtr::new(&mut c.s_w),
        );
        let (b_f, b_t, b_mass, b_mom, b_sph, s_local, x_ref) = (
            &c.b_f[..],
            &c.b_t[..],
            &c.b_mass[..],
            &self.ws.b_inv_mom[..],
            &c.b_sph[..],
            &c.s_local[..],
            &c.x_ref[..],
        );
        let d2 = (0..nb.div_ceil(BCH))
            .into_par_iter()
            .map(|k| {
                let mut d2: f64 = 0.0;
                let end = ((k + 1) * BCH).min(nb);
                for b0 in (k * BCH..end).step_by(LANES) {
                    // SAFETY (all `at` calls): chunk k owns bodies [k·BCH, (k+1)·BCH)
                    // and their spheres, a range no other chunk touches.
                    // Translation and angular-momentum half kick, one body at a time.
                    for b in b0..(b0 + LANES).min(end) {
                        let (x, v, l) = unsafe { (px.at(b), pv.at(b), pl.at(b)) };
                        *v += b_f[b] * (dtf / b_mass[b]);
                        *x += *v * dt;
                        *l += b_t[b] * dtf;
                    }
                    // Rotation of LANES bodies side by side (a short last group
                    // repeats its last body in the spare lanes, results unused).
                    let idx: [usize; LANES] = std::array::from_fn(|l| (b0 + l).min(end - 1));
                    let (qs, ls): ([Quat; LANES], [Vec3; LANES]) = unsafe {
                        (
                            std::array::from_fn(|l| *pq.at(idx[l])),
                            std::array::from_fn(|l| *pl.at(idx[l])),
                        )
                    };
                    let q: [Lanes<LANES>; 4] =
                        std::array::from_fn(|c| Lanes(std::array::from_fn(|l| qs[l][c])));
                    let lm: [Lanes<LANES>; 3] =
                        std::array::from_fn(|c| Lanes(std::array::from_fn(|l| ls[l][c])));
                    // The rotation matrix of q, recomputed rather than stored: the
                    // same arithmetic as `quat_to_mat`, so the same bits, for
                    // 32 bytes read per body instead of 72 read and written.
                    let rm = r_quat_to_mat(&q);
                    let inv: [Lanes<LANES>; 3] =
                        std::array::from_fn(|c| Lanes(std::array::from_fn(|l| b_mom[idx[l]][c])));
                    let (qn, wn, rn) = rotate_first_half::<Lanes<LANES>>(
                        &q,
                        &lm,
                        &rm,
                        &inv,
                        Lanes::splat(0.5 * dt),
                    );
                    for (l, b) in (b0..(b0 + LANES).min(end)).enumerate() {
                        let (x, v, q, w) = unsafe { (px.at(b), pv.at(b), pq.at(b), pw.at(b)) };
                        *q = std::array::from_fn(|c| qn[c].0[l]);
                        *w = Vec3::from_fn(|c, _| wn[c].0[l]);
                        let rot = Mat3::from_column_slice(&std::array::from_fn::<f64, 9, _>(|c| {
                            rn[c].0[l]
                        }));
                        for s in b_sph[b] as usize..b_sph[b + 1] as usize {
                            let d = rot * s_local[s];
                            let (sx, sv, sw) = unsafe { (psx.at(s), psv.at(s), psw.at(s)) };
                            *sx = *x + d;
                            *sv = *v + w.cross(&d);
                            *sw = *w;
                            if let Some(r) = x_ref.get(s) {
                                d2 = d2.max((*sx - r).norm_squared());
                            }
                        }
                    }
                }
                d2
            })
            .reduce(|| 0.0, f64::max);
        d2.sqrt()
    }

    /// Sphere positions and velocities from the bodies (without moving them).
    fn update_spheres(&mut self) {
        self.ensure_inv_moments();
        let c = &mut self.core;
        let (b_x, b_v, b_w, b_q) = (&c.b_x, &c.b_v, &c.b_w, &c.b_q);
        (&mut c.s_x[..], &mut c.s_v[..], &mut c.s_w[..])
            .into_par_iter()
            .zip((&c.s_body[..], &c.s_local[..]).into_par_iter())
            .with_min_len(MIN_LEN)
            .for_each(|((x, v, w), (b, local))| {
                let b = *b as usize;
                let d = quat_to_mat(&b_q[b]) * local;
                *x = b_x[b] + d;
                *v = b_v[b] + b_w[b].cross(&d);
                *w = b_w[b];
            });
    }

    fn needs_rebuild(&self, ds: f64) -> bool {
        let c = &self.core;
        if !c.nb_valid
            || c.cand_start.len() != c.s_body.len() + 1
            || c.x_ref.len() != c.s_body.len()
        {
            return true;
        }
        let mut dw: f64 = 0.0;
        for (w, (r0, t0)) in c.walls.iter().zip(&c.wall_ref) {
            if w.alive && w.is_mesh() {
                // Vertex displacement bound: |Δt| + ‖ΔR‖_F · extent.
                let d = (w.trans - t0).norm() + (w.rot_m - r0).norm() * w.extent;
                dw = dw.max(d);
            }
        }
        2.0 * ds > c.config.skin || ds + dw > c.config.skin
    }

    /// Rebuilds unless the lists are valid and nothing moved (for refresh_forces).
    fn neighbour_stage(&mut self, force: bool) {
        let t0 = Instant::now();
        let c = &self.core;
        let ds = if c.x_ref.len() == c.s_x.len() {
            c.s_x
                .iter()
                .zip(&c.x_ref)
                .map(|(x, r)| (x - r).norm_squared())
                .fold(0.0, f64::max)
                .sqrt()
        } else {
            f64::INFINITY
        };
        if force || self.needs_rebuild(ds) {
            self.rebuild();
        }
        self.counters.ns_neighbour += t0.elapsed().as_nanos() as u64;
    }

    /// Reorders bodies (and their spheres) by the cell of their centre of
    /// mass so that neighbours are close in memory. Deterministic (stable sort
    /// of the current state); pair histories are remapped, with i < j kept by
    /// swapping a pair and negating its spring (s_ji = −s_ij).
    fn sort_bodies_spatially(&mut self) {
        let c = &self.core;
        let nb = c.b_id.len();
        if nb < 2 {
            return;
        }
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for x in &c.b_x {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        let rmax = c.s_r.iter().copied().fold(0.0, f64::max);
        let mut cell = 2.0 * rmax + c.config.skin;
        let mut dims;
        loop {
            dims = [0usize; 3];
            for k in 0..3 {
                dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1);
            }
            if dims[0] * dims[1] * dims[2] <= 4 * nb + 64 {
                break;
            }
            cell *= 1.5;
        }
        let key = |x: &Vec3| {
            let ix = (((x.x - lo.x) / cell) as usize).min(dims[0] - 1);
            let iy = (((x.y - lo.y) / cell) as usize).min(dims[1] - 1);
            let iz = (((x.z - lo.z) / cell) as usize).min(dims[2] - 1);
            (iz * dims[1] + iy) * dims[0] + ix
        };
        let keys: Vec<usize> = c.b_x.par_iter().with_min_len(2048).map(key).collect();
        // Re-sorting costs a full permutation of every array: do it only once
        // the order has decayed noticeably (more than 1 in 8 neighbours out of
        // order), not at every rebuild of a flowing system.
        let descents = keys
            .par_windows(2)
            .with_min_len(2048)
            .filter(|w| w[0] > w[1])
            .count();
        if descents * 8 <= nb {
            return;
        }
        let mut order: Vec<u32> = (0..nb as u32).collect();
        order.sort_by_key(|&b| keys[b as usize]);
        let c = &mut self.core;
        // Sphere permutation in the new body order.
        let ns = c.s_body.len();
        let mut sorder: Vec<u32> = Vec::with_capacity(ns);
        let mut sph = Vec::with_capacity(nb + 1);
        sph.push(0u32);
        for &b in &order {
            let b = b as usize;
            sorder.extend(c.b_sph[b]..c.b_sph[b + 1]);
            sph.push(sorder.len() as u32);
        }
        let mut smap = vec![0u32; ns];
        for (new, &old) in sorder.iter().enumerate() {
            smap[old as usize] = new as u32;
        }
        fn perm<T: Clone>(v: &mut Vec<T>, order: &[u32]) {
            let p: Vec<T> = order.iter().map(|&k| v[k as usize].clone()).collect();
            *v = p;
        }
        perm(&mut c.b_id, &order);
        perm(&mut c.b_template, &order);
        perm(&mut c.b_x, &order);
        perm(&mut c.b_v, &order);
        perm(&mut c.b_q, &order);
        perm(&mut c.b_l, &order);
        perm(&mut c.b_w, &order);
        perm(&mut c.b_f, &order);
        perm(&mut c.b_t, &order);
        perm(&mut c.b_mass, &order);
        perm(&mut c.b_moments, &order);
        c.b_sph = sph;
        perm(&mut c.s_local, &sorder);
        perm(&mut c.s_r, &sorder);
        perm(&mut c.s_mat, &sorder);
        perm(&mut c.s_mass, &sorder);
        perm(&mut c.s_x, &sorder);
        perm(&mut c.s_v, &sorder);
        perm(&mut c.s_w, &sorder);
        perm(&mut c.wall_slots, &sorder);
        perm(&mut c.wall_n, &sorder);
        if c.x_ref.len() == ns {
            perm(&mut c.x_ref, &sorder);
        }
        // The body index of each sphere.
        for b in 0..nb {
            for s in c.b_sph[b]..c.b_sph[b + 1] {
                c.s_body[s as usize] = b as u32;
            }
        }
        // Pair histories: remap, keep i < j, re-sort for the merge in rebuild.
        let mut pairs: Vec<(u32, u32, Vec3)> = (0..c.pair_i.len())
            .map(|p| {
                let (a, b) = (smap[c.pair_i[p] as usize], smap[c.pair_j[p] as usize]);
                if a < b {
                    (a, b, c.pair_hist[p])
                } else {
                    (b, a, -c.pair_hist[p])
                }
            })
            .collect();
        pairs.sort_unstable_by_key(|&(a, b, _)| (a, b));
        c.pair_i = pairs.iter().map(|p| p.0).collect();
        c.pair_j = pairs.iter().map(|p| p.1).collect();
        c.pair_hist = pairs.iter().map(|p| p.2).collect();
        self.rebuild_id_index();
        self.ws.inv_mom_valid = false;
    }

    /// Rebuilds cell list, pair list (carrying histories) and wall candidates.
    fn rebuild(&mut self) {
        self.counters.rebuilds += 1;
        self.sort_bodies_spatially();
        let skin = self.core.config.skin;
        let ns = self.core.s_body.len();
        for w in &mut self.core.walls {
            w.ensure_bvh();
        }
        // Cell grid over the spheres' bounding box, cells one largest cutoff
        // wide so that the 27 cells around a sphere's cell hold all its
        // partners.
        let c = &self.core;
        let (lo, hi, rmax) = (0..ns)
            .into_par_iter()
            .with_min_len(4096)
            .fold(
                || {
                    (
                        Vec3::repeat(f64::INFINITY),
                        Vec3::repeat(f64::NEG_INFINITY),
                        0.0f64,
                    )
                },
                |(lo, hi, r), s| (lo.inf(&c.s_x[s]), hi.sup(&c.s_x[s]), r.max(c.s_r[s])),
            )
            .reduce(
                || {
                    (
                        Vec3::repeat(f64::INFINITY),
                        Vec3::repeat(f64::NEG_INFINITY),
                        0.0f64,
                    )
                },
                |a, b| (a.0.inf(&b.0), a.1.sup(&b.1), a.2.max(b.2)),
            );
        let mut cell = 2.0 * rmax + skin;
        let (mut dims, mut ncell);
        loop {
            dims = [0usize; 3];
            for k in 0..3 {
                dims[k] = if ns == 0 {
                    1
                } else {
                    (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1)
                };
            }
            ncell = dims[0] * dims[1] * dims[2];
            // Cap memory when particles are spread far apart (a pour's
            // falling cloud above its bed is ~6 cells per sphere; coarser
            // cells there would scan 3–4× as many candidates).
            if ncell <= 16 * ns.max(1) + 4096 {
                break;
            }
            cell *= 1.5;
        }
        let inv = 1.0 / cell;
        let ws = &mut self.ws;
        ws.s_cell.resize(ns, 0);
        ws.s_cell
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(s, sc)| {
                let x = &c.s_x[s];
                let ix = (((x.x - lo.x) * inv) as usize).min(dims[0] - 1);
                let iy = (((x.y - lo.y) * inv) as usize).min(dims[1] - 1);
                let iz = (((x.z - lo.z) * inv) as usize).min(dims[2] - 1);
                *sc = ((iz * dims[1] + iy) * dims[0] + ix) as u32;
            });
        ws.cell_start.clear();
        ws.cell_start.resize(ncell + 1, 0);
        for &sc in &ws.s_cell {
            ws.cell_start[sc as usize + 1] += 1;
        }
        for k in 0..ncell {
            ws.cell_start[k + 1] += ws.cell_start[k];
        }
        // The spheres in cell order (ascending index within a cell), with
        // what the search reads packed beside them, so that a scan of a row
        // of cells streams one contiguous block.
        ws.cell_items.resize(ns, 0);
        ws.cell_pos.resize(ns, [0.0; 4]);
        ws.cell_body.resize(ns, 0);
        {
            let mut fill = std::mem::take(&mut ws.cell_fill);
            fill.clear();
            fill.extend_from_slice(&ws.cell_start[..ncell]);
            for s in 0..ns {
                let k = &mut fill[ws.s_cell[s] as usize];
                let x = &c.s_x[s];
                ws.cell_items[*k as usize] = s as u32;
                ws.cell_pos[*k as usize] = [x.x, x.y, x.z, c.s_r[s]];
                ws.cell_body[*k as usize] = c.s_body[s];
                *k += 1;
            }
            ws.cell_fill = fill;
        }
        // Pair candidates: each unordered pair is found once, from the
        // sphere whose cell comes first (or, in one cell, whose entry comes
        // first), by scanning its own cell's later entries and the 13
        // neighbour cells that follow its cell in (z, y, x) order: half the
        // distance tests of a full 27-cell scan. The forward cells form 5
        // contiguous runs of `cell_items`.
        let (cell_start, cell_items, cell_pos, cell_body, s_cell) = (
            &ws.cell_start[..],
            &ws.cell_items[..],
            &ws.cell_pos[..],
            &ws.cell_body[..],
            &ws.s_cell[..],
        );
        const CH: usize = 512;
        let found: Vec<Vec<(u32, u32)>> = (0..ns.div_ceil(CH))
            .into_par_iter()
            .map(|chunk| {
                let mut out = Vec::new();
                let mut runs = [(0usize, 0usize); 5];
                for p in chunk * CH..((chunk + 1) * CH).min(ns) {
                    let a = cell_items[p];
                    let ci = s_cell[a as usize] as usize;
                    let ix = ci % dims[0];
                    let iy = (ci / dims[0]) % dims[1];
                    let iz = ci / (dims[0] * dims[1]);
                    let (x0, x1) = (ix.saturating_sub(1), (ix + 1).min(dims[0] - 1));
                    let run = |row: usize, xa: usize, xb: usize| {
                        (
                            cell_start[row + xa] as usize,
                            cell_start[row + xb + 1] as usize,
                        )
                    };
                    let mut nr = 0;
                    // This cell after entry p, and the next cell of the row.
                    let row = (iz * dims[1] + iy) * dims[0];
                    runs[nr] = (
                        p + 1,
                        cell_start[row + (ix + 1).min(dims[0] - 1) + 1] as usize,
                    );
                    nr += 1;
                    if iy + 1 < dims[1] {
                        runs[nr] = run(row + dims[0], x0, x1);
                        nr += 1;
                    }
                    if iz + 1 < dims[2] {
                        let plane = row + dims[0] * dims[1];
                        let (y0, y1) = (iy.saturating_sub(1), (iy + 1).min(dims[1] - 1));
                        // Rows y0..=y1 of the next plane; adjacent rows are
                        // not contiguous (x wraps), so one run per row.
                        for y in y0..=y1 {
                            runs[nr] = run(plane - iy * dims[0] + y * dims[0], x0, x1);
                            nr += 1;
                        }
                    }
                    let [xa, ya, za, ra] = cell_pos[p];
                    let (rsa, ba) = (ra + skin, cell_body[p]);
                    for &(k0, k1) in &runs[..nr] {
                        for k in k0..k1 {
                            let [x, y, z, r] = cell_pos[k];
                            let d2 =
                                (xa - x) * (xa - x) + (ya - y) * (ya - y) + (za - z) * (za - z);
                            let cut = rsa + r;
                            // `&`, not `&&`: one rarely taken branch instead
                            // of two unpredictable ones.
                            if (cell_body[k] != ba) & (d2 < cut * cut) {
                                let b = cell_items[k];
                                out.push((a.min(b), a.max(b)));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        // Into (i, j) order: a counting sort by i, then each i's few j sorted.
        let total: usize = found.iter().map(|v| v.len()).sum();
        let mut start = vec![0u32; ns + 1];
        for &(i, _) in found.iter().flatten() {
            start[i as usize + 1] += 1;
        }
        for s in 0..ns {
            start[s + 1] += start[s];
        }
        let mut new_j = vec![0u32; total];
        {
            let mut fill = start.clone();
            for &(i, j) in found.iter().flatten() {
                let f = &mut fill[i as usize];
                new_j[*f as usize] = j;
                *f += 1;
            }
        }
        // Each sphere's pairs as sphere i: fill i, sort the few j.
        let mut new_i = vec![0u32; total];
        let (iptr, jptr) = (SyncPtr::new(&mut new_i), SyncPtr::new(&mut new_j));
        (0..ns).into_par_iter().with_min_len(1024).for_each(|s| {
            let (a, b) = (start[s] as usize, start[s + 1] as usize);
            // SAFETY: sphere s alone owns [start[s], start[s + 1]) of both.
            unsafe {
                iptr.slice(a, b).fill(s as u32);
                jptr.slice(a, b).sort_unstable();
            }
        });
        // Carry the tangential histories over: both lists are sorted by
        // (i, j), so each chunk of the new list merges against the part of
        // the old list from its first key on (found by bisection).
        let mut new_h = vec![Vec3::zeros(); total];
        let (oi, oj, oh) = (&c.pair_i, &c.pair_j, &c.pair_hist);
        const MERGE_CH: usize = 4096;
        new_h
            .par_chunks_mut(MERGE_CH)
            .enumerate()
            .for_each(|(chunk, hs)| {
                let k0 = chunk * MERGE_CH;
                let first = (new_i[k0], new_j[k0]);
                let mut p = oi.partition_point(|&i| i < first.0);
                for (k, h) in (k0..).zip(hs.iter_mut()) {
                    let key = (new_i[k], new_j[k]);
                    while p < oi.len() && (oi[p], oj[p]) < key {
                        p += 1;
                    }
                    if p < oi.len() && (oi[p], oj[p]) == key {
                        *h = oh[p];
                    }
                }
            });
        // Mesh-wall candidates: triangles within r + skin of each sphere.
        let walls = &c.walls;
        let any_mesh = walls.iter().any(|w| w.alive && w.is_mesh());
        let cand_chunks: Vec<(Vec<u32>, Vec<(u32, u32)>)> = (0..ns.div_ceil(CH)
            * any_mesh as usize)
            .into_par_iter()
            .map(|chunk| {
                let mut counts = Vec::with_capacity(CH);
                let mut out = Vec::new();
                for s in chunk * CH..((chunk + 1) * CH).min(ns) {
                    let before = out.len();
                    let reach = c.s_r[s] + skin;
                    for (wi, w) in walls.iter().enumerate() {
                        if !w.alive || !w.is_mesh() {
                            continue;
                        }
                        let xl = w.rot_m.transpose() * (c.s_x[s] - w.trans);
                        let start = out.len();
                        if let Some(tm) = &w.bvh {
                            let aabb = parry3d_f64::bounding_volume::Aabb::new(
                                parry3d_f64::math::Vector::new(
                                    xl.x - reach,
                                    xl.y - reach,
                                    xl.z - reach,
                                ),
                                parry3d_f64::math::Vector::new(
                                    xl.x + reach,
                                    xl.y + reach,
                                    xl.z + reach,
                                ),
                            );
                            for t in tm.bvh().intersect_aabb(&aabb) {
                                let [a, b, cc] = &w.tris[t as usize];
                                let (p, _) = closest_point_on_triangle(&xl, a, b, cc);
                                if (p - xl).norm_squared() < reach * reach {
                                    out.push((wi as u32, t));
                                }
                            }
                        } else {
                            for (t, [a, b, cc]) in w.tris.iter().enumerate() {
                                let (p, _) = closest_point_on_triangle(&xl, a, b, cc);
                                if (p - xl).norm_squared() < reach * reach {
                                    out.push((wi as u32, t as u32));
                                }
                            }
                        }
                        out[start..].sort_unstable();
                    }
                    counts.push((out.len() - before) as u32);
                }
                (counts, out)
            })
            .collect();
        let mut cand_start = Vec::with_capacity(ns + 1);
        cand_start.push(0u32);
        if !any_mesh {
            cand_start.resize(ns + 1, 0);
        }
        let mut cand = Vec::new();
        for (counts, out) in cand_chunks {
            for n in counts {
                cand_start.push(cand_start.last().unwrap() + n);
            }
            cand.extend(out);
        }
        let c = &mut self.core;
        c.pair_i = new_i;
        c.pair_j = new_j;
        c.pair_hist = new_h;
        c.cand_start = cand_start;
        c.cand = cand;
        c.x_ref.clear();
        c.x_ref.extend_from_slice(&c.s_x);
        c.wall_ref = c.walls.iter().map(|w| (w.rot_m, w.trans)).collect();
        c.nb_valid = true;
        self.counters.neighbour_pairs = c.pair_i.len() as u64;
        self.build_gather();
    }

    /// Per-sphere pair ranges as sphere i and lists of pairs as sphere j (in
    /// pair order): each sphere sums its contributions in this fixed order,
    /// independent of thread count.
    fn build_gather(&mut self) {
        let c = &self.core;
        let ns = c.s_body.len();
        let ws = &mut self.ws;
        ws.pair_start.clear();
        ws.pair_start.resize(ns + 1, 0);
        ws.j_start.clear();
        ws.j_start.resize(ns + 1, 0);
        for p in 0..c.pair_i.len() {
            ws.pair_start[c.pair_i[p] as usize + 1] += 1;
            ws.j_start[c.pair_j[p] as usize + 1] += 1;
        }
        for s in 0..ns {
            ws.pair_start[s + 1] += ws.pair_start[s];
            ws.j_start[s + 1] += ws.j_start[s];
        }
        // Slots as `pair_pass` expects them from the last step: pairs with a
        // history (any bit set but the sign's, or NaN) as touching, the others
        // at the zero entry (`np`).
        let np = c.pair_i.len();
        c.pair_hist
            .par_iter()
            .with_min_len(4096)
            .map(|h| {
                let set = ((h.x.to_bits() | h.y.to_bits() | h.z.to_bits()) << 1) != 0;
                if set { 0 } else { np as u32 }
            })
            .collect_into_vec(&mut ws.pair_slot);
        (&c.pair_i[..], &c.pair_j[..])
            .into_par_iter()
            .with_min_len(4096)
            .map(|(&i, &j)| {
                let rs = c.s_r[i as usize] + c.s_r[j as usize];
                rs * rs
            })
            .collect_into_vec(&mut ws.pair_cut2);
        // A sphere at more than r + skin from a fixed plane cannot touch it
        // before the next rebuild: every position until then lies within
        // skin/2 of the rebuild position, as does the current one, so the
        // sphere moves less than the skin from here. The body pass then
        // checks such a sphere against the moving planes only.
        let skin = c.config.skin;
        let fixed: Vec<(Vec3, Vec3)> = c
            .walls
            .iter()
            .filter(|w| w.alive && matches!(w.wall.motion, WallMotion::Fixed))
            .filter_map(|w| w.plane_world())
            .collect();
        (&c.s_x[..], &c.s_r[..])
            .into_par_iter()
            .with_min_len(4096)
            .map(|(x, &r)| {
                fixed
                    .iter()
                    .any(|(p0, n)| !((x - p0).dot(n).abs() >= r + skin))
            })
            .collect_into_vec(&mut ws.s_near_plane);
        ws.j_pairs.resize(c.pair_i.len(), 0);
        let mut fill: Vec<u32> = ws.j_start[..ns].to_vec();
        for p in 0..c.pair_i.len() {
            let j = c.pair_j[p] as usize;
            ws.j_pairs[fill[j] as usize] = p as u32;
            fill[j] += 1;
        }
    }

    /// Sphere–sphere forces, once per listed pair, in parallel over chunks
    /// of spheres i: the i side is summed per sphere at once, the j side is
    /// left in `j_out` for the body pass.
    fn pair_pass(&mut self) {
        let dt = self.core.config.dt;
        let c = &mut self.core;
        let ns = c.s_body.len();
        let np = c.pair_i.len();
        let ws = &mut self.ws;
        ws.j_out.resize(np + 1, JOut::default());
        ws.j_out[np] = JOut::default();
        debug_assert_eq!(ws.pair_slot.len(), np, "build_gather sets the slots");
        ws.s_pair_ft.resize(ns, (Vec3::zeros(), Vec3::zeros()));
        let zero_slot = np as u32;
        let mats = &c.materials;
        let (s_x, s_v, s_w, s_r, s_mass, s_mat) = (
            &c.s_x[..],
            &c.s_v[..],
            &c.s_w[..],
            &c.s_r[..],
            &c.s_mass[..],
            &c.s_mat[..],
        );
        let (pi, pj, pair_start, cut2) = (
            &c.pair_i[..],
            &c.pair_j[..],
            &ws.pair_start[..],
            &ws.pair_cut2[..],
        );
        let (pjout, pslot, phist, pft) = (
            SyncPtr::new(&mut ws.j_out),
            SyncPtr::new(&mut ws.pair_slot),
            SyncPtr::new(&mut c.pair_hist),
            SyncPtr::new(&mut ws.s_pair_ft),
        );
        let pair_contacts: usize = (0..ns.div_ceil(PCH))
            .into_par_iter()
            .map(|k| {
                // SAFETY (all `at` calls): chunk k alone owns spheres
                // [k·PCH, (k+1)·PCH), their pairs as sphere i (a contiguous
                // range of the sorted list) and that range of `j_out`.
                let (s0, s1) = (k * PCH, ((k + 1) * PCH).min(ns));
                for s in s0..s1 {
                    *unsafe { pft.at(s) } = (Vec3::zeros(), Vec3::zeros());
                }
                let (p0, p1) = (pair_start[s0] as usize, pair_start[s1] as usize);
                let mut n = p0;
                let (slot, hist) = unsafe { (pslot.slice(p0, p1), phist.slice(p0, p1)) };
                let mut touching = [0u32; PAIR_BLOCK];
                for b0 in (p0..p1).step_by(PAIR_BLOCK) {
                    // First the overlap test of a block of pairs, without
                    // branches (¾ of the listed pairs do not touch, in no
                    // predictable pattern), then the contacts of those that do.
                    let b1 = (b0 + PAIR_BLOCK).min(p1);
                    let nt = overlap_block(
                        b0,
                        &pi[b0..b1],
                        &pj[b0..b1],
                        &cut2[b0..b1],
                        s_x,
                        &mut slot[b0 - p0..b1 - p0],
                        &mut hist[b0 - p0..b1 - p0],
                        zero_slot,
                        &mut touching,
                    );
                    // The touching pairs PAIR_LANES at a time (see `Lanes`); a short
                    // last group repeats its last pair in the spare lanes, unused.
                    for g in (0..nt).step_by(PAIR_LANES) {
                        let m = (nt - g).min(PAIR_LANES);
                        let ps: [usize; PAIR_LANES] =
                            std::array::from_fn(|l| touching[g + l.min(m - 1)] as usize);
                        let is: [usize; PAIR_LANES] = std::array::from_fn(|l| pi[ps[l]] as usize);
                        let js: [usize; PAIR_LANES] = std::array::from_fn(|l| pj[ps[l]] as usize);
                        let (xi, xj): ([Vec3; PAIR_LANES], [Vec3; PAIR_LANES]) = (
                            std::array::from_fn(|l| s_x[is[l]]),
                            std::array::from_fn(|l| s_x[js[l]]),
                        );
                        let (vi, vj): ([Vec3; PAIR_LANES], [Vec3; PAIR_LANES]) = (
                            std::array::from_fn(|l| s_v[is[l]]),
                            std::array::from_fn(|l| s_v[js[l]]),
                        );
                        let (wi, wj): ([Vec3; PAIR_LANES], [Vec3; PAIR_LANES]) = (
                            std::array::from_fn(|l| s_w[is[l]]),
                            std::array::from_fn(|l| s_w[js[l]]),
                        );
                        let d = lanes3(|l, k| xi[l][k] - xj[l][k]);
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        let input = pair_input_r(
                            d,
                            r2,
                            lanes3(|l, k| vi[l][k] - vj[l][k]),
                            lanes3(|l, k| wi[l][k]),
                            lanes3(|l, k| wj[l][k]),
                            Lanes(std::array::from_fn(|l| s_r[is[l]])),
                            Lanes(std::array::from_fn(|l| s_r[js[l]])),
                            Lanes(std::array::from_fn(|l| s_mass[is[l]])),
                            Lanes(std::array::from_fn(|l| s_mass[js[l]])),
                        );
                        let kc = CoeffsR::gather(std::array::from_fn(|l| {
                            mats.coeffs(s_mat[is[l]], s_mat[js[l]])
                        }));
                        let hs: [Vec3; PAIR_LANES] = std::array::from_fn(|l| hist[ps[l] - p0]);
                        let mut h = lanes3(|l, k| hs[l][k]);
                        let o = contact_force_r::<_, false>(&input, &kc, &mut h, Lanes::splat(dt));
                        for l in 0..m {
                            // Coincident centres have no normal; the spheres of one
                            // body never meet and insertion prevents overlap, so skip
                            // rather than divide by zero (as `pair_contact`).
                            if r2.0[l] == 0.0 {
                                // No contact, so no history (see `overlap_block`).
                                hist[ps[l] - p0] = Vec3::zeros();
                                continue;
                            }
                            let (p, i) = (ps[l], is[l]);
                            let get = |a: &[Lanes<PAIR_LANES>; 3]| {
                                Vec3::new(a[0].0[l], a[1].0[l], a[2].0[l])
                            };
                            let f = get(&o.force);
                            hist[p - p0] = get(&h);
                            slot[p - p0] = n as u32;
                            unsafe {
                                *pjout.at(n) = JOut {
                                    f,
                                    tj: get(&o.torque_j),
                                };
                                let ft = pft.at(i);
                                ft.0 += f;
                                ft.1 += get(&o.torque_i);
                            }
                            n += 1;
                        }
                    }
                }
                n - p0
            })
            .sum();
        self.counters.pair_contacts = pair_contacts as u64;
    }

    /// Per body, in parallel over chunks of bodies: the wall contacts of its
    /// spheres, the sum of its spheres' pair contributions in pair-list order
    /// (deterministic), gravity, and (with `kick`) the second half kick
    /// (LIGGGHTS `fix multisphere` final_integrate).
    fn body_pass(&mut self, kick: bool) {
        self.ensure_inv_moments();
        let dt = self.core.config.dt;
        let dtf = 0.5 * dt;
        let c = &mut self.core;
        let nb = c.b_id.len();
        let g = c.config.gravity;
        let walls = &c.walls;
        self.ws.planes.clear();
        self.ws.moving_planes.clear();
        for (w, ws) in walls.iter().enumerate() {
            if ws.alive
                && let Some((p, n)) = ws.plane_world()
            {
                self.ws.planes.push((w as u32, p, n));
                if !matches!(ws.wall.motion, WallMotion::Fixed) {
                    self.ws.moving_planes.push((w as u32, p, n));
                }
            }
        }
        let (planes, moving_planes) = (&self.ws.planes[..], &self.ws.moving_planes[..]);
        // Flags missing (lists not built since a load): check every plane.
        let near_plane = &self.ws.s_near_plane[..];
        let (pf, pt, pv, pl, pw) = (
            SyncPtr::new(&mut c.b_f),
            SyncPtr::new(&mut c.b_t),
            SyncPtr::new(&mut c.b_v),
            SyncPtr::new(&mut c.b_l),
            SyncPtr::new(&mut c.b_w),
        );
        let pslots = SyncPtr::new(&mut c.wall_slots);
        self.ws.wall_contrib.resize_with(nb.div_ceil(BCH), Vec::new);
        let pcontrib = SyncPtr::new(&mut self.ws.wall_contrib);
        let pwn = SyncPtr::new(&mut c.wall_n);
        let (j_out, pair_slot, j_pairs, j_start, s_pair_ft) = (
            &self.ws.j_out[..],
            &self.ws.pair_slot[..],
            &self.ws.j_pairs[..],
            &self.ws.j_start[..],
            &self.ws.s_pair_ft[..],
        );
        let (s_x, s_v, s_w, s_r, s_mass, s_mat) = (
            &c.s_x[..],
            &c.s_v[..],
            &c.s_w[..],
            &c.s_r[..],
            &c.s_mass[..],
            &c.s_mat[..],
        );
        let (b_sph, b_x, b_mass, b_mom, b_q) = (
            &c.b_sph[..],
            &c.b_x[..],
            &c.b_mass[..],
            &self.ws.b_inv_mom[..],
            &c.b_q[..],
        );
        let (cand_start, cand, mats) = (&c.cand_start[..], &c.cand[..], &c.materials);
        let wall_contacts: usize = (0..nb.div_ceil(BCH))
            .into_par_iter()
            .map(|k| {
                let mut nwc = 0;
                // SAFETY: chunk k alone owns entry k.
                let contrib = unsafe { pcontrib.at(k) };
                contrib.clear();
                for b in k * BCH..((k + 1) * BCH).min(nb) {
                    let mut fb = g * b_mass[b];
                    let mut tb = Vec3::zeros();
                    for s in b_sph[b] as usize..b_sph[b + 1] as usize {
                        // SAFETY: chunk k owns bodies [k·BCH, (k+1)·BCH) and their spheres.
                        let (slots, n_out) = unsafe { (pslots.at(s), pwn.at(s)) };
                        let cands = &cand[cand_start[s] as usize..cand_start[s + 1] as usize];
                        let mut fs = Vec3::zeros();
                        let mut ts = Vec3::zeros();
                        let check = if near_plane.get(s).copied().unwrap_or(true) {
                            planes
                        } else {
                            moving_planes
                        };
                        nwc += sphere_wall_forces(
                            s, s_x, s_v, s_w, s_r, s_mass, s_mat, walls, planes, check, cands,
                            mats, slots, n_out, &mut fs, &mut ts, dt,
                        );
                        if *n_out != 0 {
                            contrib.extend(slots.slot[..*n_out as usize].iter().map(|slot| {
                                (
                                    slot.wall,
                                    slot.force,
                                    s_x[s].cross(&slot.force) + slot.torque,
                                )
                            }));
                        }
                        fs += s_pair_ft[s].0;
                        ts += s_pair_ft[s].1;
                        for &p in &j_pairs[j_start[s] as usize..j_start[s + 1] as usize] {
                            let o = &j_out[pair_slot[p as usize] as usize];
                            fs -= o.f;
                            ts += o.tj;
                        }
                        fb += fs;
                        tb += (s_x[s] - b_x[b]).cross(&fs) + ts;
                    }
                    let (f, t) = unsafe { (pf.at(b), pt.at(b)) };
                    *f = fb;
                    *t = tb;
                    if kick {
                        let (v, l, w) = unsafe { (pv.at(b), pl.at(b), pw.at(b)) };
                        *v += fb * (dtf / b_mass[b]);
                        *l += tb * dtf;
                        *w = mq_to_omega_inv(l, &quat_to_mat(&b_q[b]), &b_mom[b]);
                    }
                }
                nwc
            })
            .sum();
        self.counters.wall_contacts = wall_contacts as u64;
    }

    /// Force and torque on every wall: serial sum in sphere order (deterministic).
    fn wall_loads(&mut self) {
        let c = &mut self.core;
        for w in c.walls.iter_mut() {
            w.load = WallLoad::default();
        }
        // The body pass left each contact's terms in sphere order: summing
        // them here in that order is the serial part, kept deterministic.
        for &(wall, force, torque) in self.ws.wall_contrib.iter().flatten() {
            let w = &mut c.walls[wall as usize];
            w.load.force -= force;
            w.load.torque -= torque;
            w.load.contacts += 1;
        }
    }

    // ----- running -----

    /// Steps until one of `stop` holds or `callback` (called every `every`
    /// steps, and once more at the end) returns `ControlFlow::Break`.
    pub fn run(
        &mut self,
        stop: &[StopCondition],
        every: u64,
        mut callback: impl FnMut(&World) -> ControlFlow<()>,
    ) -> Result<RunOutcome, DemError> {
        let start = self.core.step;
        let dt = self.core.config.dt;
        loop {
            let done = self.core.step - start;
            for s in stop {
                let reason = match *s {
                    StopCondition::Time(t) if self.core.time >= t - 0.5 * dt => {
                        Some(StopReason::Time)
                    }
                    StopCondition::Steps(n) if done >= n => Some(StopReason::Steps),
                    StopCondition::KineticEnergyBelow {
                        threshold,
                        check_every,
                        min_time,
                    } if done > 0
                        && self.core.time >= min_time
                        && done.is_multiple_of(check_every.max(1))
                        && self.kinetic_energy() < threshold =>
                    {
                        Some(StopReason::KineticEnergy)
                    }
                    _ => None,
                };
                if let Some(reason) = reason {
                    return Ok(RunOutcome {
                        reason,
                        steps: done,
                        time: self.core.time,
                    });
                }
            }
            // Steps until a condition or the callback could next apply, taken
            // in one go (they are checked at the end of exactly these steps).
            let mut batch = u64::MAX;
            for s in stop {
                let until = match *s {
                    StopCondition::Time(t) => {
                        // Conservative: end at or before the step that reaches t.
                        let left = ((t - 0.5 * dt - self.core.time) / dt).floor() - 1.0;
                        if left >= 1.0 {
                            left.min(u64::MAX as f64) as u64
                        } else {
                            1
                        }
                    }
                    StopCondition::Steps(n) => n.saturating_sub(done).max(1),
                    StopCondition::KineticEnergyBelow { check_every, .. } => {
                        let k = check_every.max(1);
                        k - done % k
                    }
                };
                batch = batch.min(until);
            }
            if every > 0 {
                batch = batch.min(every - done % every);
            }
            self.steps(batch.clamp(1, 100_000))?;
            if every > 0
                && (self.core.step - start).is_multiple_of(every)
                && callback(self).is_break()
            {
                return Ok(RunOutcome {
                    reason: StopReason::Callback,
                    steps: self.core.step - start,
                    time: self.core.time,
                });
            }
        }
    }

    /// Steps until simulated time `t`.
    pub fn run_until_time(&mut self, t: f64) -> Result<RunOutcome, DemError> {
        self.run(&[StopCondition::Time(t)], 0, |_| ControlFlow::Continue(()))
    }

    /// Changes the number of worker threads (results do not change).
    pub fn set_threads(&mut self, threads: usize) -> Result<(), DemError> {
        self.pool = build_pool(threads)?;
        self.core.config.threads = threads.max(1);
        Ok(())
    }

    pub(crate) fn from_core(core: Core) -> Result<World, DemError> {
        let pool = build_pool(core.config.threads)?;
        let mut w = World {
            core,
            ws: Workspace::default(),
            pool,
            counters: StepCounters::default(),
        };
        for wall in &mut w.core.walls {
            wall.ensure_bvh();
        }
        w.core.wall_n = w.core.wall_slots.iter().map(|sl| sl.n).collect();
        w.rebuild_id_index();
        w.build_gather();
        Ok(w)
    }

    /// Default orientation for `add_body`.
    pub const IDENTITY: Quat = QUAT_IDENTITY;
}

/// The overlap test of one block of listed pairs (pair indices `first..`,
/// spheres `pi`, `pj`): writes the indices of the touching pairs to
/// `touching` and returns how many; points every pair's slot at the zero
/// output and resets the history of the pairs that do not touch.
///
/// Kept out of line and free of branches on the test (¾ of the listed pairs
/// do not touch, in no predictable pattern) so that this loop over every
/// listed pair stays small; the contacts follow for the touching ones only.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn overlap_block(
    first: usize,
    pi: &[u32],
    pj: &[u32],
    cut2: &[f64],
    s_x: &[Vec3],
    slot: &mut [u32],
    hist: &mut [Vec3],
    zero_slot: u32,
    touching: &mut [u32; PAIR_BLOCK],
) -> usize {
    debug_assert!(pi.len() <= PAIR_BLOCK);
    let mut nt = 0;
    for (q, (((&i, &j), &c2), (sl, h))) in pi
        .iter()
        .zip(pj)
        .zip(cut2)
        .zip(slot.iter_mut().zip(hist.iter_mut()))
        .enumerate()
    {
        let (i, j) = (i as usize, j as usize);
        assert!(i < s_x.len() && j < s_x.len());
        // SAFETY: just checked (one branch instead of one per component load).
        let (xi, xj) = unsafe { (s_x.get_unchecked(i), s_x.get_unchecked(j)) };
        let touch = (xi - xj).norm_squared() < c2;
        touching[nt & (PAIR_BLOCK - 1)] = (first + q) as u32;
        nt += touch as usize;
        // A history can be set only if the pair touched in the last step
        // (its slot then points at a computed contact; `build_gather` marks
        // the pairs with a carried-over history the same way): reset it when
        // such a pair has separated. Testing the 4-byte slot instead of the
        // 24-byte history spares streaming every history through the cache;
        // `&`, not `&&`, so that the only branch is the rarely taken one.
        let was_touching = *sl != zero_slot;
        *sl = zero_slot;
        if was_touching & !touch {
            *h = Vec3::zeros();
        }
    }
    nt
}

/// One raw sphere–feature contact before de-duplication.
#[derive(Clone, Copy)]
struct Raw {
    wall: u32,
    tri: u32,
    point: Vec3,
    dist: f64,
    face: bool,
    normal_hint: Vec3,
}

const MAX_RAW: usize = 12;

/// Contacts of sphere `s` with all walls: planes, then mesh candidates; one
/// contact per touched surface feature set (see [`dedupe`]); histories matched
/// to the previous step's slots by wall and triangle or by normal direction.
#[allow(clippy::too_many_arguments)]
#[inline]
fn sphere_wall_forces(
    s: usize,
    s_x: &[Vec3],
    s_v: &[Vec3],
    s_w: &[Vec3],
    s_r: &[f64],
    s_mass: &[f64],
    s_mat: &[u32],
    walls: &[WallState],
    planes: &[(u32, Vec3, Vec3)],
    check_planes: &[(u32, Vec3, Vec3)],
    cands: &[(u32, u32)],
    mats: &MaterialTable,
    slots: &mut WallSlots,
    n_out: &mut u8,
    wf: &mut Vec3,
    wt: &mut Vec3,
    dt: f64,
) -> usize {
    let x = s_x[s];
    let r = s_r[s];
    // Fast path: most spheres touch no wall (`check_planes`: the planes this
    // sphere may touch, a subset of `planes`).
    if cands.is_empty()
        && check_planes
            .iter()
            .all(|(_, p0, n)| (x - p0).dot(n).abs() >= r)
    {
        if *n_out != 0 {
            slots.n = 0;
            *n_out = 0;
        }
        *wf = Vec3::zeros();
        *wt = Vec3::zeros();
        return 0;
    }
    let mut raw = [Raw {
        wall: 0,
        tri: 0,
        point: Vec3::zeros(),
        dist: 0.0,
        face: true,
        normal_hint: Vec3::zeros(),
    }; MAX_RAW];
    let mut nraw = 0;
    for &(wi, p0, n) in planes {
        let d = (x - p0).dot(&n);
        if d.abs() < r && nraw < MAX_RAW {
            raw[nraw] = Raw {
                wall: wi,
                tri: NO_TRI,
                point: x - n * d,
                dist: d.abs(),
                face: true,
                normal_hint: if d >= 0.0 { n } else { -n },
            };
            nraw += 1;
        }
    }
    let mut k = 0;
    while k < cands.len() {
        let wi = cands[k].0;
        let w = &walls[wi as usize];
        let start = nraw;
        let xl = w.rot_m.transpose() * (x - w.trans);
        while k < cands.len() && cands[k].0 == wi {
            let t = cands[k].1;
            let [a, b, c] = &w.tris[t as usize];
            let (p, f) = closest_point_on_triangle(&xl, a, b, c);
            let d2 = (p - xl).norm_squared();
            if d2 < r * r && nraw < MAX_RAW {
                let nl = (b - a).cross(&(c - a)).normalize();
                let hint = if (xl - p).dot(&nl) >= 0.0 { nl } else { -nl };
                raw[nraw] = Raw {
                    wall: wi,
                    tri: t,
                    point: p,
                    dist: d2.sqrt(),
                    face: f == Feature::Face,
                    normal_hint: hint,
                };
                nraw += 1;
            }
            k += 1;
        }
        let kept = dedupe(&mut raw[start..nraw], w);
        // Convert the kept local contacts to world coordinates.
        for c in &mut raw[start..start + kept] {
            c.point = w.rot_m * c.point + w.trans;
            c.normal_hint = w.rot_m * c.normal_hint;
        }
        nraw = start + kept;
    }
    // Match histories and compute forces.
    // Histories are read from the old slots in place; only the used new
    // slots are copied back (the slot array is large, most of it unused).
    // `n_out` mirrors `slots.n` in a packed array: reading it instead spares
    // a cache miss on the large slot record of a sphere that had no contacts.
    let old_n = *n_out as usize;
    let mut used = [false; MAX_WALL_CONTACTS];
    let mut new = [WallSlot::default(); MAX_WALL_CONTACTS];
    let mut new_n = 0usize;
    let mut ftot = Vec3::zeros();
    let mut ttot = Vec3::zeros();
    // Deepest first so that, beyond MAX_WALL_CONTACTS, the shallowest are dropped.
    let contacts = &mut raw[..nraw];
    contacts.sort_by(|a, b| {
        a.dist
            .total_cmp(&b.dist)
            .then(a.wall.cmp(&b.wall))
            .then(a.tri.cmp(&b.tri))
    });
    for c in contacts.iter().take(MAX_WALL_CONTACTS) {
        let w = &walls[c.wall as usize];
        let dvec = x - c.point;
        let n = if c.dist > 1e-12 * r {
            dvec / c.dist
        } else {
            c.normal_hint
        };
        let mut hist = Vec3::zeros();
        for (o, u) in slots.slot[..old_n].iter().zip(used.iter_mut()) {
            if !*u && o.wall == c.wall && (o.tri == c.tri || o.normal.dot(&n) > 0.95) {
                hist = o.hist;
                *u = true;
                break;
            }
        }
        let k = mats.coeffs(s_mat[s], w.wall.material.0);
        let vw = w.velocity_at(&c.point);
        let input = ContactInput {
            n,
            delta: r - c.dist,
            r: c.dist,
            ri: r,
            rj: 0.0,
            reff: r,
            meff: s_mass[s],
            vrel: s_v[s] - vw,
            wi: s_w[s],
            wj: Vec3::zeros(),
            wall: true,
        };
        let o = contact_force(&input, k, &mut hist, dt);
        ftot += o.force;
        ttot += o.torque_i;
        new[new_n] = WallSlot {
            wall: c.wall,
            tri: c.tri,
            normal: n,
            hist,
            force: o.force,
            torque: o.torque_i,
        };
        new_n += 1;
    }
    slots.slot[..new_n].copy_from_slice(&new[..new_n]);
    slots.n = new_n as u8;
    *wf = ftot;
    *wt = ttot;
    *n_out = new_n as u8;
    new_n
}

/// Keeps one contact per surface feature set of one mesh (LIGGGHTS-like):
/// face contacts first (deepest first), then an edge or vertex contact only
/// when its closest point neither coincides with a kept contact's point nor
/// lies on a kept face's triangle (in which case that face already accounts
/// for it). Returns how many were kept (moved to the front).
fn dedupe(raw: &mut [Raw], w: &WallState) -> usize {
    if raw.len() <= 1 {
        return raw.len();
    }
    raw.sort_by(|a, b| {
        b.face
            .cmp(&a.face)
            .then(a.dist.total_cmp(&b.dist))
            .then(a.tri.cmp(&b.tri))
    });
    let mut kept = 0;
    for k in 0..raw.len() {
        let c = raw[k];
        let scale = 1e-9 * (1.0 + c.point.norm());
        let mut dup = false;
        for a in &raw[..kept] {
            if (a.point - c.point).norm() <= scale * 1e3 {
                dup = true;
                break;
            }
            if a.face && !c.face {
                let [p, q, r] = &w.tris[a.tri as usize];
                let (cp, _) = closest_point_on_triangle(&c.point, p, q, r);
                if (cp - c.point).norm() <= scale * 1e3 {
                    dup = true;
                    break;
                }
            }
        }
        if !dup {
            raw[kept] = c;
            kept += 1;
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clump::ClumpTemplate;

    /// The cell search (half stencil, counting sort) lists exactly the pairs
    /// a brute-force O(n²) scan finds, sorted by (i, j): spheres of other
    /// bodies closer than r_i + r_j + skin. The clumps are scattered through
    /// a tall sparse cloud over a dense layer (as in a pour), overlapping
    /// freely, so every neighbour-cell direction and grid edge is exercised.
    #[test]
    fn pair_list_equals_brute_force() {
        let config = SimConfig {
            gravity: Vec3::zeros(),
            check_timestep: false,
            ..SimConfig::default()
        };
        let mut w = World::new(config).unwrap();
        let m = w
            .add_material(Material {
                name: "ore".into(),
                young: 1e7,
                poisson: 0.24,
            })
            .unwrap();
        w.set_interaction(
            m,
            m,
            Interaction {
                restitution: 0.6,
                friction: 0.5,
                rolling_friction: 0.1,
                cohesion_energy_density: 0.0,
            },
        )
        .unwrap();
        let t = w
            .add_template(ClumpTemplate::two_sphere(1.5e-3, 0.5e-3, 2e-3), 3609.0, m)
            .unwrap();
        // A small deterministic generator (no dependency for one test).
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..1500 {
            let dense = k < 900;
            let pos = Vec3::new(
                0.03 * uniform(),
                0.03 * uniform(),
                if dense { 0.01 } else { 0.3 } * uniform(),
            );
            let axis = Vec3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5);
            let q = crate::math::quat_from_axis_angle(&axis, 6.0 * uniform());
            w.add_body(t, pos, q, Vec3::zeros(), Vec3::zeros()).unwrap();
        }
        w.refresh_forces().unwrap();
        let c = &w.core;
        let skin = c.config.skin;
        let mut brute = Vec::new();
        for i in 0..c.s_x.len() {
            for j in i + 1..c.s_x.len() {
                let cut = c.s_r[i] + c.s_r[j] + skin;
                if c.s_body[i] != c.s_body[j] && (c.s_x[i] - c.s_x[j]).norm_squared() < cut * cut {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        let listed: Vec<(u32, u32)> = c
            .pair_i
            .iter()
            .copied()
            .zip(c.pair_j.iter().copied())
            .collect();
        assert!(brute.len() > 1000, "too few pairs to test: {}", brute.len());
        assert_eq!(listed, brute);
    }
}
