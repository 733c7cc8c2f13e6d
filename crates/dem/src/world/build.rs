//! Building and editing a world: materials, templates, bodies, walls,
//! insertions, removal.

use crate::clump::{ClumpTemplate, PreparedTemplate};
use crate::error::DemError;
use crate::insert::{InsertionSpec, InsertionState, Placement};
use crate::material::{Interaction, Material, MaterialId, MaterialTable};
use crate::math::{Quat, Vec3, mq_to_omega, qmul, qnormalize, quat_to_mat};
use crate::wall::{Wall, WallGeometry, WallId, WallLoad, WallMotion, WallState};

use super::state::WallSlots;
use super::{BodyId, BodyView, TemplateId, World};

impl World {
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

    pub(super) fn check_motion(&self, id: u32, m: &WallMotion) -> Result<(), DemError> {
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

    pub(super) fn wall_mut(&mut self, id: WallId) -> Result<&mut WallState, DemError> {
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
        let placed = self.insert_batch(&mut st, want);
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
    pub(super) fn compact(&mut self, keep: &[bool]) {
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

    /// Places up to `n` bodies of insertion `st` now; returns how many fit.
    pub(super) fn insert_batch(&mut self, st: &mut InsertionState, n: usize) -> usize {
        let tp = &self.core.templates[st.spec.template.0 as usize];
        let placed: Vec<Placement> =
            crate::insert::place_batch(&self.core.s_x, &self.core.s_r, tp, st, n);
        for p in &placed {
            self.push_body(
                st.spec.template.0,
                p.com,
                p.q,
                st.spec.velocity,
                Vec3::zeros(),
            );
        }
        placed.len()
    }

    /// The insertion stage: the batches of the scheduled insertions due at
    /// this step, each placed clear of everything inserted before it.
    pub(super) fn run_insertions(&mut self) {
        if self.core.insertions.iter().all(|s| s.done()) {
            return;
        }
        let mut ins = std::mem::take(&mut self.core.insertions);
        let (step, dt) = (self.core.step, self.core.config.dt);
        let mut total = 0;
        for st in ins.iter_mut() {
            let due = crate::insert::due_now(st, step, dt);
            if due > 0 {
                let placed = self.insert_batch(st, due);
                total += placed;
                crate::insert::finish_batch(st, due, placed);
            }
        }
        self.core.insertions = ins;
        if total > 0 {
            self.core.timestep_checked = false;
        }
    }
}
