//! Reading a world back (bodies, spheres, walls, per-contact wall forces,
//! energies) and the timestep check.

use crate::error::DemError;
use crate::material::MaterialId;
use crate::math::{Quat, Vec3, mq_to_omega, quat_to_mat};
use crate::mesh::{TriMesh, closest_point_on_triangle};
use crate::wall::{WallId, WallLoad, WallMotion};

use super::state::NO_TRI;
use super::{
    BodyId, BodyView, SimConfig, SphereView, StepCounters, TemplateId, TimestepReport, World,
};

impl World {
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

    pub(super) fn body_view(&self, b: usize) -> BodyView {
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

    pub(super) fn index_of(&self, id: BodyId) -> Option<usize> {
        match self.ws.id_index.get(id.0 as usize) {
            Some(&b) if b != u32::MAX => Some(b as usize),
            _ => None,
        }
    }

    pub(super) fn rebuild_id_index(&mut self) {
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

    pub(super) fn sphere_view(&self, s: usize) -> SphereView {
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

    pub(super) fn update_spheres_of(&mut self, b: usize) {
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

    pub(super) fn check_interactions(&self) -> Result<(), DemError> {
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
}

/// One sphere–wall contact as the last force computation applied it (see
/// [`World::wall_contacts`]). Forces are those on the sphere (the wall
/// receives the opposite), in N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallContactInfo {
    /// The body (clump) whose sphere touches the wall.
    pub body: BodyId,
    /// Index of the sphere within its body (template order).
    pub sphere: usize,
    /// The contact point on the wall surface (m): the closest point of the
    /// plane or of the mesh triangle to the sphere centre.
    pub point: Vec3,
    /// Unit normal from the wall to the sphere centre.
    pub normal: Vec3,
    /// Overlap δ = r − distance from the centre to `point` (m).
    pub overlap: f64,
    /// The normal force F_n of the contact law (Hertz spring plus damping,
    /// before cohesion): the force the Coulomb limit μ|F_n| is taken of.
    pub normal_force: f64,
    /// The cohesion force ED·A pulling the sphere onto the wall (0 without
    /// cohesion); the applied force along `normal` is
    /// `normal_force − cohesion`.
    pub cohesion: f64,
    /// The tangential (friction) force on the sphere, perpendicular to `normal`.
    pub tangential_force: Vec3,
    /// The sliding-friction coefficient μ of this sphere's material with
    /// the wall's material.
    pub friction: f64,
}

impl WallContactInfo {
    /// |F_t| / (μ |F_n|): 1 while the contact slides (the Coulomb limit),
    /// below 1 while it sticks; +∞ for a contact without friction
    /// capacity (μ F_n = 0) that carries a tangential force, 0 for one
    /// that carries none.
    pub fn coulomb_ratio(&self) -> f64 {
        let ft = self.tangential_force.norm();
        let limit = self.friction * self.normal_force.abs();
        if ft == 0.0 {
            0.0
        } else if limit == 0.0 {
            f64::INFINITY
        } else {
            ft / limit
        }
    }
}

impl World {
    /// The contacts between the particles and wall `wall` (plane or mesh)
    /// as the last force computation applied them, one per sphere and
    /// touched surface feature set, in the engine's sphere order; `None`
    /// when no live wall has that id.
    ///
    /// Read-only and outside the step: the forces are the ones each
    /// contact stored when it was computed (so they sum to minus
    /// [`World::wall_load`]'s force, in the same order); the point,
    /// overlap and cohesion are recomputed from the current sphere
    /// positions and wall pose, which are those the forces were computed
    /// at (a step moves spheres and walls before its forces, and its
    /// second half kick changes velocities only). Calling it changes
    /// nothing, so trajectories are the same whether it is called or not.
    pub fn wall_contacts(
        &self,
        wall: WallId,
    ) -> Option<impl Iterator<Item = WallContactInfo> + '_> {
        let c = &self.core;
        let wi = wall.0;
        let w = c.walls.get(wi as usize).filter(|w| w.alive)?;
        let plane = w.plane_world();
        Some((0..c.s_body.len()).flat_map(move |s| {
            let slots = &c.wall_slots[s];
            slots.slot[..slots.n as usize]
                .iter()
                .filter(move |sl| sl.wall == wi)
                .map(move |sl| {
                    let (x, r) = (c.s_x[s], c.s_r[s]);
                    // The same arithmetic as `sphere_wall_forces`, so the
                    // same point it computed the force at.
                    let (point, dist) = match plane {
                        Some((p0, n)) if sl.tri == NO_TRI => {
                            let d = (x - p0).dot(&n);
                            (x - n * d, d.abs())
                        }
                        _ => {
                            let xl = w.rot_m.transpose() * (x - w.trans);
                            let [a, b, cc] = &w.tris[sl.tri as usize];
                            let (p, _) = closest_point_on_triangle(&xl, a, b, cc);
                            ((w.rot_m * p + w.trans), (p - xl).norm())
                        }
                    };
                    let k = c.materials.coeffs(c.s_mat[s], w.wall.material.0);
                    let delta = r - dist;
                    // Cohesion as the contact law computes it for a wall
                    // (area π(2rδ − δ²)); it acts along −n only.
                    let cohesion = if k.ed > 0.0 {
                        k.ed * (std::f64::consts::PI * (2.0 * r * delta - delta * delta))
                    } else {
                        0.0
                    };
                    let f_along = sl.force.dot(&sl.normal);
                    let b = c.s_body[s] as usize;
                    WallContactInfo {
                        body: BodyId(c.b_id[b]),
                        sphere: s - c.b_sph[b] as usize,
                        point,
                        normal: sl.normal,
                        overlap: delta,
                        normal_force: f_along + cohesion,
                        cohesion,
                        tangential_force: sl.force - sl.normal * f_along,
                        friction: k.mu,
                    }
                })
        }))
    }
}
