//! Neighbour search: the displacement check, the spatial re-sort of the
//! bodies, the cell-list pair search with the tangential histories carried
//! over, the mesh-triangle candidates of each sphere, and the per-sphere
//! gather lists the pair and body passes read.

use std::time::Instant;

use rayon::prelude::*;

use crate::math::Vec3;
use crate::mesh::closest_point_on_triangle;
use crate::wall::{WallMotion, WallState};

use super::World;
use super::state::SyncPtr;

impl World {
    pub(super) fn needs_rebuild(&self, ds: f64) -> bool {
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
    pub(super) fn neighbour_stage(&mut self, force: bool) {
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
    pub(super) fn sort_bodies_spatially(&mut self) {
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

    /// Rebuilds the neighbour lists: re-sorts the bodies when their order
    /// has decayed, bins the spheres into cells, lists the pairs closer
    /// than r_i + r_j + skin with their tangential histories carried over,
    /// and lists each sphere's mesh-triangle candidates.
    pub(super) fn rebuild(&mut self) {
        self.counters.rebuilds += 1;
        self.sort_bodies_spatially();
        for w in &mut self.core.walls {
            w.ensure_bvh();
        }
        let dims = self.bin_spheres();
        let found = self.find_pairs(dims);
        let c = &self.core;
        let ns = c.s_body.len();
        let (new_i, new_j) = sort_pairs(&found, ns);
        let new_h = carry_histories(&c.pair_i, &c.pair_j, &c.pair_hist, &new_i, &new_j);
        let (cand_start, cand) = mesh_candidates(&c.s_x, &c.s_r, &c.walls, c.config.skin);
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

    /// Bins the spheres into a cell grid over their bounding box, cells one
    /// largest cutoff wide so that the 27 cells around a sphere's cell hold
    /// all its partners; fills the workspace's cell arrays and returns the
    /// grid's dimensions.
    fn bin_spheres(&mut self) -> [usize; 3] {
        let skin = self.core.config.skin;
        let ns = self.core.s_body.len();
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
        dims
    }

    /// Pair candidates: each unordered pair is found once, from the
    /// sphere whose cell comes first (or, in one cell, whose entry comes
    /// first), by scanning its own cell's later entries and the 13
    /// neighbour cells that follow its cell in (z, y, x) order: half the
    /// distance tests of a full 27-cell scan. The forward cells form 5
    /// contiguous runs of `cell_items`.
    fn find_pairs(&self, dims: [usize; 3]) -> Vec<Vec<(u32, u32)>> {
        let skin = self.core.config.skin;
        let ns = self.core.s_body.len();
        let ws = &self.ws;
        let (cell_start, cell_items, cell_pos, cell_body, s_cell) = (
            &ws.cell_start[..],
            &ws.cell_items[..],
            &ws.cell_pos[..],
            &ws.cell_body[..],
            &ws.s_cell[..],
        );
        (0..ns.div_ceil(CH))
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
            .collect()
    }
    /// Per-sphere pair ranges as sphere i and lists of pairs as sphere j (in
    /// pair order): each sphere sums its contributions in this fixed order,
    /// independent of thread count.
    pub(super) fn build_gather(&mut self) {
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
}

/// Spheres per parallel chunk in the pair and candidate searches.
const CH: usize = 512;

/// The found pairs into (i, j) order: a counting sort by i, then each i's
/// few j sorted.
fn sort_pairs(found: &[Vec<(u32, u32)>], ns: usize) -> (Vec<u32>, Vec<u32>) {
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
    (new_i, new_j)
}

/// The tangential histories of the new pair list from the old one: both
/// lists are sorted by (i, j), so each chunk of the new list merges against
/// the part of the old list from its first key on (found by bisection).
fn carry_histories(oi: &[u32], oj: &[u32], oh: &[Vec3], new_i: &[u32], new_j: &[u32]) -> Vec<Vec3> {
    let total = new_i.len();
    let mut new_h = vec![Vec3::zeros(); total];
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
    new_h
}

/// Mesh-wall candidates: per sphere, the (wall, triangle) pairs within
/// r + skin of it, sorted per wall, as ranges `cand_start[s]..cand_start[s + 1]`.
fn mesh_candidates(
    s_x: &[Vec3],
    s_r: &[f64],
    walls: &[WallState],
    skin: f64,
) -> (Vec<u32>, Vec<(u32, u32)>) {
    let ns = s_x.len();
    let any_mesh = walls.iter().any(|w| w.alive && w.is_mesh());
    let cand_chunks: Vec<(Vec<u32>, Vec<(u32, u32)>)> = (0..ns.div_ceil(CH) * any_mesh as usize)
        .into_par_iter()
        .map(|chunk| {
            let mut counts = Vec::with_capacity(CH);
            let mut out = Vec::new();
            for s in chunk * CH..((chunk + 1) * CH).min(ns) {
                let before = out.len();
                let reach = s_r[s] + skin;
                for (wi, w) in walls.iter().enumerate() {
                    if !w.alive || !w.is_mesh() {
                        continue;
                    }
                    let xl = w.rot_m.transpose() * (s_x[s] - w.trans);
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
    (cand_start, cand)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clump::ClumpTemplate;
    use crate::material::{Interaction, Material};
    use crate::world::SimConfig;

    /// The cell search (half stencil, counting sort) lists exactly the pairs
    /// a brute-force O(n²) scan finds, sorted by (i, j): spheres of other
    /// bodies closer than r_i + r_j + skin. The clumps are scattered through
    /// a tall sparse cloud over a dense layer (as in a pour), overlapping
    /// freely, so every neighbour-cell direction and grid edge is exercised.
    #[test]
    pub(super) fn pair_list_equals_brute_force() {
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
