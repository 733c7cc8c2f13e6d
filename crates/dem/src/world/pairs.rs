//! Sphere–sphere contact forces, once per listed pair.

use rayon::prelude::*;

use crate::contact::{CoeffsR, contact_force_r, pair_input_r};
use crate::math::{Lanes, Real, Vec3};

use super::World;
use super::state::{JOut, SyncPtr};

/// Spheres (as sphere i of their pairs) per parallel chunk in the pair pass.
const PCH: usize = 256;

/// Pairs whose overlap test runs before their contacts are computed (see `pair_pass`).
const PAIR_BLOCK: usize = 64;

/// Touching pairs computed side by side (see [`Lanes`]).
const PAIR_LANES: usize = 2;

/// Three [`Lanes`] (a vector per lane) from `f(lane, component)`.
#[inline(always)]
fn lanes3<const N: usize>(f: impl Fn(usize, usize) -> f64) -> [Lanes<N>; 3] {
    std::array::from_fn(|k| Lanes(std::array::from_fn(|l| f(l, k))))
}

impl World {
    /// Sphere–sphere forces, once per listed pair, in parallel over chunks
    /// of spheres i: the i side is summed per sphere at once, the j side is
    /// left in `j_out` for the body pass.
    pub(super) fn pair_pass(&mut self) {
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
