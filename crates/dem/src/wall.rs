//! Walls: infinite planes and triangle meshes, fixed or moving.
//!
//! A wall is defined in its own (local) frame and placed in the world by a
//! rigid pose that its [`WallMotion`] updates each step (contact-model.md,
//! "Moving meshes" and "Servo wall"). The engine reports the force and torque
//! the particles exert on every wall after each step.

use serde::{Deserialize, Serialize};

use crate::material::MaterialId;
use crate::math::{
    Mat3, QUAT_IDENTITY, Quat, Vec3, qmul, qnormalize, quat_from_axis_angle, quat_to_mat,
};
use crate::mesh::TriMesh;

/// Index of a wall in the world (stable; removed walls keep their id).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct WallId(pub u32);

/// The shape of a wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallGeometry {
    /// An infinite plane through `point` with unit `normal`; both sides repel
    /// (a sphere touching it from either side is pushed away).
    Plane {
        /// A point on the plane.
        point: Vec3,
        /// Its normal (normalised on creation).
        normal: Vec3,
    },
    /// A triangle mesh (two-sided).
    Mesh(TriMesh),
}

/// PID servo holding a force along an axis (LIGGGHTS `mesh/surface/stress/servo`
/// with `ctrlPV force`; contact-model.md, "Servo wall").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServoSpec {
    /// Unit axis along which the force is measured and the wall moves.
    pub axis: Vec3,
    /// LIGGGHTS's `target_val`: the set point is sp = −target, compared with the
    /// process value pv = (force on the wall)·axis. A lid above a bed with
    /// axis +z pushing down with 14.175 N uses target = −14.175.
    pub target: f64,
    /// Maximum speed (m/s); must be below skin/(2Δt).
    pub v_max: f64,
    /// Proportional gain (LIGGGHTS default 0.01).
    pub kp: f64,
    /// Integral gain (default 0).
    pub ki: f64,
    /// Derivative gain (default 0).
    pub kd: f64,
}

impl ServoSpec {
    /// A servo with LIGGGHTS's default gains kp = 0.01, ki = kd = 0.
    pub fn new(axis: Vec3, target: f64, v_max: f64) -> ServoSpec {
        ServoSpec {
            axis: axis.normalize(),
            target,
            v_max,
            kp: 0.01,
            ki: 0.0,
            kd: 0.0,
        }
    }
}

/// How a wall moves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallMotion {
    /// At rest.
    Fixed,
    /// Constant translation: x += v Δt, node velocity v.
    Linear {
        /// Velocity (m/s).
        velocity: Vec3,
    },
    /// Rotation about `axis` through `origin` with ω = 2π/period (a negative
    /// period turns the other way, as in LIGGGHTS); node velocity ω × (x − origin).
    Rotate {
        /// A point on the axis.
        origin: Vec3,
        /// The axis direction.
        axis: Vec3,
        /// Period in seconds.
        period: f64,
    },
    /// Force-controlled translation.
    Servo(ServoSpec),
}

/// A wall to add to a world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    /// A name for output and messages.
    pub name: String,
    /// Its shape in its initial position.
    pub geometry: WallGeometry,
    /// Its material (interactions come from the material pair table).
    pub material: MaterialId,
    /// Its motion from the start.
    pub motion: WallMotion,
    /// Simulated time at which the wall is removed, if any.
    pub remove_at: Option<f64>,
}

impl Wall {
    /// A fixed infinite plane.
    pub fn plane(name: &str, point: Vec3, normal: Vec3, material: MaterialId) -> Wall {
        Wall {
            name: name.into(),
            geometry: WallGeometry::Plane {
                point,
                normal: normal.normalize(),
            },
            material,
            motion: WallMotion::Fixed,
            remove_at: None,
        }
    }

    /// A fixed triangle-mesh wall.
    pub fn mesh(name: &str, mesh: TriMesh, material: MaterialId) -> Wall {
        Wall {
            name: name.into(),
            geometry: WallGeometry::Mesh(mesh),
            material,
            motion: WallMotion::Fixed,
            remove_at: None,
        }
    }

    /// Sets the motion.
    pub fn with_motion(mut self, motion: WallMotion) -> Wall {
        self.motion = motion;
        self
    }

    /// Removes the wall at simulated time `t`.
    pub fn removed_at(mut self, t: f64) -> Wall {
        self.remove_at = Some(t);
        self
    }
}

/// Force and torque the particles exert on a wall during the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WallLoad {
    /// Total force on the wall (N).
    pub force: Vec3,
    /// Total torque on the wall about the world origin (N m).
    pub torque: Vec3,
    /// Number of sphere contacts.
    pub contacts: u32,
}

impl WallLoad {
    /// The torque about point `p` instead of the origin.
    pub fn torque_about(&self, p: &Vec3) -> Vec3 {
        self.torque - p.cross(&self.force)
    }
}

/// Runtime state of one wall.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct WallState {
    pub wall: Wall,
    pub alive: bool,
    /// Mesh triangles (local frame) as corner triples, for fast queries.
    pub tris: Vec<[Vec3; 3]>,
    /// parry's mesh and BVH over `tris`, rebuilt after loading a state.
    #[serde(skip)]
    pub bvh: Option<parry3d_f64::shape::TriMesh>,
    /// Pose of the local frame at the start of the current motion.
    pub base_rot: Quat,
    pub base_trans: Vec3,
    pub motion_start: f64,
    /// Current pose: world = rot · local + trans.
    pub rot: Quat,
    pub rot_m: Mat3,
    pub trans: Vec3,
    /// Velocity field: v(x) = lin + ang × (x − origin).
    pub lin: Vec3,
    pub ang: Vec3,
    pub origin: Vec3,
    /// Servo controller state: current velocity, integral, previous error.
    pub servo_v: Vec3,
    pub servo_i: f64,
    pub servo_e: f64,
    /// Load of the last step.
    pub load: WallLoad,
    /// Largest distance from the local origin of any vertex (for rotation displacement bounds).
    pub extent: f64,
}

impl WallState {
    pub fn new(wall: Wall, time: f64) -> WallState {
        let tris = match &wall.geometry {
            WallGeometry::Mesh(m) => (0..m.len()).map(|t| m.triangle(t)).collect(),
            WallGeometry::Plane { .. } => Vec::new(),
        };
        let extent = match &wall.geometry {
            WallGeometry::Mesh(m) => m.vertices.iter().map(|v| v.norm()).fold(0.0, f64::max),
            WallGeometry::Plane { point, .. } => point.norm(),
        };
        let mut w = WallState {
            wall,
            alive: true,
            tris,
            bvh: None,
            base_rot: QUAT_IDENTITY,
            base_trans: Vec3::zeros(),
            motion_start: time,
            rot: QUAT_IDENTITY,
            rot_m: Mat3::identity(),
            trans: Vec3::zeros(),
            lin: Vec3::zeros(),
            ang: Vec3::zeros(),
            origin: Vec3::zeros(),
            servo_v: Vec3::zeros(),
            servo_i: 0.0,
            servo_e: 0.0,
            load: WallLoad::default(),
            extent,
        };
        w.ensure_bvh();
        w.update_pose(time, 0.0);
        w
    }

    pub fn is_mesh(&self) -> bool {
        matches!(self.wall.geometry, WallGeometry::Mesh(_))
    }

    /// Builds parry's BVH over the local triangles if missing.
    pub fn ensure_bvh(&mut self) {
        if self.bvh.is_some() {
            return;
        }
        if let WallGeometry::Mesh(m) = &self.wall.geometry {
            let verts = m
                .vertices
                .iter()
                .map(|v| parry3d_f64::math::Vector::new(v.x, v.y, v.z))
                .collect();
            self.bvh = parry3d_f64::shape::TriMesh::new(verts, m.triangles.clone()).ok();
        }
    }

    /// Changes the motion from time `time` on, keeping the current pose.
    pub fn set_motion(&mut self, motion: WallMotion, time: f64) {
        self.base_rot = self.rot;
        self.base_trans = self.trans;
        self.motion_start = time;
        self.wall.motion = motion;
        self.servo_v = Vec3::zeros();
        self.servo_i = 0.0;
        self.servo_e = 0.0;
        self.update_pose(time, 0.0);
    }

    /// Sets the pose for simulated time `time` (servo: advances by `dt` with the current velocity).
    pub fn update_pose(&mut self, time: f64, dt: f64) {
        match self.wall.motion {
            WallMotion::Fixed => {
                self.rot = self.base_rot;
                self.trans = self.base_trans;
                self.lin = Vec3::zeros();
                self.ang = Vec3::zeros();
            }
            WallMotion::Linear { velocity } => {
                self.rot = self.base_rot;
                self.trans = self.base_trans + velocity * (time - self.motion_start);
                self.lin = velocity;
                self.ang = Vec3::zeros();
            }
            WallMotion::Rotate {
                origin,
                axis,
                period,
            } => {
                let omega = 2.0 * std::f64::consts::PI / period;
                let a = axis.normalize();
                let q = quat_from_axis_angle(&a, omega * (time - self.motion_start));
                let mut r = qmul(&q, &self.base_rot);
                qnormalize(&mut r);
                self.rot = r;
                self.trans = origin + quat_to_mat(&q) * (self.base_trans - origin);
                self.lin = Vec3::zeros();
                self.ang = a * omega;
                self.origin = origin;
            }
            WallMotion::Servo(_) => {
                // The mesh moves by Δt·v_old in the first half step (contact-model.md).
                self.rot = self.base_rot;
                self.trans += self.servo_v * dt;
                self.lin = self.servo_v;
                self.ang = Vec3::zeros();
            }
        }
        self.rot_m = quat_to_mat(&self.rot);
    }

    /// Servo controller update from this step's force (end of step).
    pub fn update_servo(&mut self, dt: f64) {
        if let WallMotion::Servo(s) = self.wall.motion {
            let pv = self.load.force.dot(&s.axis);
            let sp = -s.target;
            let e = sp - pv;
            self.servo_i += e * dt;
            let d = (e - self.servo_e) / dt;
            self.servo_e = e;
            let mut v = -s.v_max * (s.kp * e + s.ki * self.servo_i + s.kd * d) / sp.abs();
            v = v.clamp(-s.v_max, s.v_max);
            self.servo_v = s.axis * v;
        }
    }

    /// Velocity of the wall at world point `x`.
    #[inline]
    pub fn velocity_at(&self, x: &Vec3) -> Vec3 {
        self.lin + self.ang.cross(&(x - self.origin))
    }

    /// World-frame plane (point, normal) of a plane wall.
    #[inline]
    pub fn plane_world(&self) -> Option<(Vec3, Vec3)> {
        match &self.wall.geometry {
            WallGeometry::Plane { point, normal } => {
                Some((self.rot_m * point + self.trans, self.rot_m * normal))
            }
            WallGeometry::Mesh(_) => None,
        }
    }

    /// The mesh in its current world position (for STL output).
    pub fn world_mesh(&self) -> Option<TriMesh> {
        match &self.wall.geometry {
            WallGeometry::Mesh(m) => Some(TriMesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|v| self.rot_m * v + self.trans)
                    .collect(),
                triangles: m.triangles.clone(),
            }),
            WallGeometry::Plane { .. } => None,
        }
    }
}
