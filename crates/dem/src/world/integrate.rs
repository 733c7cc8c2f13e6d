//! Integration (LIGGGHTS `fix multisphere`): the first half kick, drift
//! and rotation of every body with its spheres following, and the body pass
//! that gathers each body's forces (its spheres' wall contacts, their pair
//! contributions in a fixed order, gravity) and gives the second half kick.

use rayon::prelude::*;

use crate::error::DemError;
use crate::math::{
    Lanes, Mat3, Quat, Real, Vec3, inverse_moments, mq_to_omega_inv, quat_to_mat, r_quat_to_mat,
    rotate_first_half,
};
use crate::wall::WallMotion;

use super::World;
use super::state::{BCH, SyncPtr};
use super::walls::sphere_wall_forces;

/// Bodies rotated side by side in the first half step (see [`Lanes`]).
const LANES: usize = 4;

/// Parallel passes split into pieces of at least this many items so that
/// the scheduling overhead stays small next to the work.
const MIN_LEN: usize = 256;

impl World {
    pub(super) fn check_finite(&self) -> Result<(), DemError> {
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

    pub(super) fn ensure_inv_moments(&mut self) {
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
    pub(super) fn integrate_first_half(&mut self) -> f64 {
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
    pub(super) fn update_spheres(&mut self) {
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

    /// Per body, in parallel over chunks of bodies: the wall contacts of its
    /// spheres, the sum of its spheres' pair contributions in pair-list order
    /// (deterministic), gravity, and (with `kick`) the second half kick
    /// (LIGGGHTS `fix multisphere` final_integrate).
    pub(super) fn body_pass(&mut self, kick: bool) {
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
}
