//! Wall stages: wall motion and removal, the contacts of one sphere with
//! every wall (planes and mesh triangles, one contact per touched feature
//! set, histories matched to the previous step's), and the wall loads and
//! servo update.

use crate::contact::{ContactInput, contact_force};
use crate::material::MaterialTable;
use crate::math::Vec3;
use crate::mesh::{Feature, closest_point_on_triangle};
use crate::wall::{WallLoad, WallState};

use super::World;
use super::state::{MAX_WALL_CONTACTS, NO_TRI, WallSlot, WallSlots};

impl World {
    /// Moves every live wall to its pose at the (already advanced) clock
    /// and removes those whose removal time has come.
    pub(super) fn move_walls(&mut self) {
        let (time, dt) = (self.core.time, self.core.config.dt);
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
    }

    /// Servo walls adjust their speed to the load just summed.
    pub(super) fn update_servos(&mut self) {
        let dt = self.core.config.dt;
        for w in self.core.walls.iter_mut().filter(|w| w.alive) {
            w.update_servo(dt);
        }
    }

    pub(super) fn wall_loads(&mut self) {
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
pub(super) fn sphere_wall_forces(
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
