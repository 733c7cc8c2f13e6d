//! Free-surface detection from sphere data, shared by the heap (axisymmetric)
//! and the double-cell (planar) angle measurements.
//!
//! # Algorithm
//!
//! The angle of a granular slope is the slope of its free surface. Particle
//! data give spheres, not a surface, and a settled run also leaves strays: a
//! clump that bounced off and rests alone on the pedestal, one still in the
//! air, one perched on the flank. The surface is found in five steps, all
//! deterministic, so the same data always give the same angle:
//!
//! 1. **Connected body** (stray rejection by support). Two spheres touch when
//!    their centre distance is at most (r_i + r_j)(1 + `contact_gap`/2);
//!    DEM contacts overlap, so the small gap only tolerates loose synthetic
//!    or exported data. Touching spheres form components (union–find over a
//!    hash grid). A heap is one connected body; every component smaller than
//!    `min_component_fraction` of the largest is a stray and dropped (isolated
//!    clumps, small airborne or rolled-away groups). Several large components
//!    are all kept (the two bodies left either side of a double-cell gate).
//! 2. **Height map** (highest sphere top per bin). The horizontal plane is
//!    cut into square cells of size `cell_size` (default: one sphere
//!    diameter, D\[4,3\] of the spheres) — line bins along x for the planar
//!    case — and each cell keeps the sphere with the highest top z + r, at
//!    that sphere's own horizontal position. Equal-area cells matter: the
//!    top of a cell is the maximum over the spheres in it, and a maximum
//!    rises with the number of candidates, so radial bins (whose area grows
//!    with the radius) would lift the outer surface and flatten the angle.
//!    A top-of-sphere surface sits about a radius above the "true" surface
//!    everywhere, which shifts the fitted line but not its slope.
//! 3. **Isolated bins**: a cell none of whose 8 neighbours (2 in the planar
//!    case) is occupied is dropped; it cannot be part of a continuous surface.
//! 4. **Median profile outliers**, per sector (or side): the points, as
//!    (distance down the slope u, top z), are grouped into bins of
//!    `profile_bin_cells` cells along u; the medians of each bin, linearly
//!    interpolated, give the median profile; a point further from it than
//!    max(`outlier_sigmas` × 1.4826 × MAD, `outlier_floor` diameters) (MAD of
//!    the residuals) is dropped. This removes the particle perched on the
//!    flank and the rare cell that saw into a hole.
//! 5. **Flank fit**: heights are taken relative to the base (pedestal or
//!    floor) and the heap height H is the highest remaining top. A line
//!    z = a + b u is fitted to the points between `lo_frac`·H and
//!    `hi_frac`·H (default 20 %–80 %), which excludes the rounded apex and
//!    the toe. Selecting points by their height would truncate the fitted
//!    variable and bias the slope towards zero, so the height window is
//!    only used for the first fit; it is then converted into a window in u
//!    (where the line crosses the two heights) and the line refitted to the
//!    points inside it, until the selection no longer changes. The angle is
//!    atan(−b).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::error::MeasureError;

/// Settings of the surface detection (see the module docs for each step).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceConfig {
    /// Height-map cell (bin) size \[m\]; `None`: one sphere diameter (the
    /// volume-weighted mean D\[4,3\], so that a clump's small sphere does not
    /// halve it).
    pub cell_size: Option<f64>,
    /// Contact tolerance as a fraction of the pair's mean radius: spheres
    /// with centre distance ≤ (r_i + r_j)(1 + contact_gap/2) touch. Default 0.25.
    pub contact_gap: f64,
    /// Components smaller than this fraction of the largest one are strays.
    /// Default 0.05.
    pub min_component_fraction: f64,
    /// Median-profile bin width in cells. Default 3 (at least three points
    /// per bin along a planar profile, so one stray cannot set the median).
    pub profile_bin_cells: f64,
    /// Outlier threshold in robust standard deviations (1.4826 × MAD) from
    /// the median profile. Default 3.5.
    pub outlier_sigmas: f64,
    /// Smallest outlier threshold, in sphere diameters: a flank rough at the
    /// scale of a diameter is not an outlier. Default 0.5.
    pub outlier_floor: f64,
    /// Fewest surface points a flank fit accepts. Default 8.
    pub min_points: usize,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        SurfaceConfig {
            cell_size: None,
            contact_gap: 0.25,
            min_component_fraction: 0.05,
            profile_bin_cells: 3.0,
            outlier_sigmas: 3.5,
            outlier_floor: 0.5,
            min_points: 8,
        }
    }
}

impl SurfaceConfig {
    pub(crate) fn validate(&self, what: &'static str) -> Result<(), MeasureError> {
        let bad = |name: &'static str, value: f64, expected: &'static str| {
            Err(MeasureError::InvalidSetting {
                what,
                name,
                value,
                expected,
            })
        };
        if let Some(c) = self.cell_size
            && !(c.is_finite() && c > 0.0)
        {
            return bad(
                "surface.cell_size",
                c,
                "a cell size > 0 [m] (or none: one sphere diameter)",
            );
        }
        if !(self.contact_gap.is_finite() && self.contact_gap >= 0.0 && self.contact_gap < 2.0) {
            return bad(
                "surface.contact_gap",
                self.contact_gap,
                "a fraction of the radius in [0, 2)",
            );
        }
        if !(self.min_component_fraction.is_finite()
            && (0.0..=1.0).contains(&self.min_component_fraction))
        {
            return bad(
                "surface.min_component_fraction",
                self.min_component_fraction,
                "a fraction in [0, 1]",
            );
        }
        if !(self.profile_bin_cells.is_finite() && self.profile_bin_cells >= 1.0) {
            return bad(
                "surface.profile_bin_cells",
                self.profile_bin_cells,
                "at least 1 cell",
            );
        }
        if !(self.outlier_sigmas.is_finite() && self.outlier_sigmas > 0.0) {
            return bad(
                "surface.outlier_sigmas",
                self.outlier_sigmas,
                "a number of standard deviations > 0",
            );
        }
        if !(self.outlier_floor.is_finite() && self.outlier_floor >= 0.0) {
            return bad(
                "surface.outlier_floor",
                self.outlier_floor,
                "a number of diameters >= 0",
            );
        }
        if self.min_points < 3 {
            return bad(
                "surface.min_points",
                self.min_points as f64,
                "at least 3 (a line and a residual)",
            );
        }
        Ok(())
    }
}

/// Volume-weighted mean diameter D\[4,3\] = Σd⁴/Σd³ of the given spheres.
pub(crate) fn d43(radii: &[f64], idx: &[usize]) -> f64 {
    let (n4, n3) = idx.iter().fold((0.0, 0.0), |(a, b), &i| {
        let d = 2.0 * radii[i];
        (a + d.powi(4), b + d.powi(3))
    });
    n4 / n3
}

/// The spheres kept after stray rejection.
#[derive(Debug, Clone)]
pub(crate) struct Body {
    /// Indices (into the caller's arrays) of the spheres in kept components.
    pub kept: Vec<usize>,
    /// Number of connected components among the candidates.
    pub n_components: usize,
}

struct UnionFind(Vec<u32>);

impl UnionFind {
    fn find(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            // Path halving keeps the trees flat without recursion.
            let p = self.0[i as usize];
            self.0[i as usize] = self.0[p as usize];
            i = p;
        }
        i
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// Step 1: keep the spheres of the large connected components among `candidates`.
pub(crate) fn connected_body(
    pos: &[[f64; 3]],
    radii: &[f64],
    candidates: &[usize],
    cfg: &SurfaceConfig,
) -> Body {
    let m = candidates.len();
    if m == 0 {
        return Body {
            kept: Vec::new(),
            n_components: 0,
        };
    }
    let stretch = 1.0 + 0.5 * cfg.contact_gap;
    let r_max = candidates.iter().map(|&i| radii[i]).fold(0.0, f64::max);
    let cell = 2.0 * r_max * stretch;
    let key = |p: [f64; 3]| [0, 1, 2].map(|k| (p[k] / cell).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (local, &i) in candidates.iter().enumerate() {
        grid.entry(key(pos[i])).or_default().push(local as u32);
    }
    let mut uf = UnionFind((0..m as u32).collect());
    for (local, &i) in candidates.iter().enumerate() {
        let c = key(pos[i]);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cell_members) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &other in cell_members {
                        if other as usize <= local {
                            continue;
                        }
                        let j = candidates[other as usize];
                        let reach = (radii[i] + radii[j]) * stretch;
                        let d2: f64 = (0..3).map(|k| (pos[i][k] - pos[j][k]).powi(2)).sum();
                        if d2 <= reach * reach {
                            uf.union(local as u32, other);
                        }
                    }
                }
            }
        }
    }
    let roots: Vec<u32> = (0..m as u32).map(|l| uf.find(l)).collect();
    let mut size: HashMap<u32, usize> = HashMap::new();
    for &r in &roots {
        *size.entry(r).or_default() += 1;
    }
    let largest = size.values().copied().max().unwrap_or(0);
    let min_size = (cfg.min_component_fraction * largest as f64)
        .ceil()
        .max(1.0) as usize;
    let kept = candidates
        .iter()
        .zip(&roots)
        .filter(|(_, r)| size[r] >= min_size)
        .map(|(&i, _)| i)
        .collect();
    Body {
        kept,
        n_components: size.len(),
    }
}

/// One height-map cell: the sphere with the highest top in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SurfacePoint {
    /// Horizontal position of that sphere's centre \[m\].
    pub x: f64,
    /// Second horizontal coordinate (0 for planar maps) \[m\].
    pub y: f64,
    /// Its top z + r \[m\].
    pub top: f64,
}

/// Steps 2 and 3 on a square grid in x–y. Returns the surface points and
/// the number of isolated cells dropped.
pub(crate) fn height_map_2d(
    pos: &[[f64; 3]],
    radii: &[f64],
    idx: &[usize],
    cell: f64,
) -> (Vec<SurfacePoint>, usize) {
    let mut map: HashMap<(i64, i64), SurfacePoint> = HashMap::new();
    for &i in idx {
        let p = pos[i];
        let top = p[2] + radii[i];
        let k = ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
        let e = map.entry(k).or_insert(SurfacePoint {
            x: p[0],
            y: p[1],
            top,
        });
        if top > e.top {
            *e = SurfacePoint {
                x: p[0],
                y: p[1],
                top,
            };
        }
    }
    let mut keys: Vec<(i64, i64)> = map.keys().copied().collect();
    // Sorted so that the output order (and any tie-breaking downstream)
    // does not depend on the hash map's iteration order.
    keys.sort_unstable();
    let mut isolated = 0;
    let mut out = Vec::with_capacity(keys.len());
    for k in keys {
        let has_neighbour = (-1..=1)
            .flat_map(|a| (-1..=1).map(move |b| (a, b)))
            .any(|(a, b)| (a, b) != (0, 0) && map.contains_key(&(k.0 + a, k.1 + b)));
        if has_neighbour {
            out.push(map[&k]);
        } else {
            isolated += 1;
        }
    }
    (out, isolated)
}

/// Steps 2 and 3 on line bins along x (planar profiles).
pub(crate) fn height_map_1d(
    pos: &[[f64; 3]],
    radii: &[f64],
    idx: &[usize],
    cell: f64,
) -> (Vec<SurfacePoint>, usize) {
    let mut map: HashMap<i64, SurfacePoint> = HashMap::new();
    for &i in idx {
        let p = pos[i];
        let top = p[2] + radii[i];
        let e = map
            .entry((p[0] / cell).floor() as i64)
            .or_insert(SurfacePoint {
                x: p[0],
                y: 0.0,
                top,
            });
        if top > e.top {
            *e = SurfacePoint {
                x: p[0],
                y: 0.0,
                top,
            };
        }
    }
    let mut keys: Vec<i64> = map.keys().copied().collect();
    keys.sort_unstable();
    let mut isolated = 0;
    let mut out = Vec::with_capacity(keys.len());
    for k in keys {
        if map.contains_key(&(k - 1)) || map.contains_key(&(k + 1)) {
            out.push(map[&k]);
        } else {
            isolated += 1;
        }
    }
    (out, isolated)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Step 4: which points lie close enough to the median profile. `pts` are
/// (u, z) in any order; the flags are in the same order (true = keep).
pub(crate) fn outlier_mask(pts: &[(f64, f64)], bin: f64, sigmas: f64, floor: f64) -> Vec<bool> {
    let mut keep = vec![true; pts.len()];
    let mut order: Vec<usize> = (0..pts.len()).collect();
    order.sort_unstable_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
    let sorted: Vec<(f64, f64)> = order.iter().map(|&i| pts[i]).collect();
    if sorted.len() < 3 {
        return keep;
    }
    let u0 = sorted[0].0;
    // Bin medians (u, z), in u order.
    let mut profile: Vec<(f64, f64)> = Vec::new();
    let mut start = 0;
    while start < sorted.len() {
        let b = ((sorted[start].0 - u0) / bin).floor();
        let mut end = start;
        while end < sorted.len() && ((sorted[end].0 - u0) / bin).floor() == b {
            end += 1;
        }
        let mut us: Vec<f64> = sorted[start..end].iter().map(|p| p.0).collect();
        let mut zs: Vec<f64> = sorted[start..end].iter().map(|p| p.1).collect();
        profile.push((median(&mut us), median(&mut zs)));
        start = end;
    }
    if profile.len() < 2 {
        return keep;
    }
    // Linear between bin medians and linearly extrapolated beyond the end
    // ones: on a slope, holding the end value constant would make the
    // outermost points look like outliers by slope × distance.
    let interp = |u: f64| -> f64 {
        let j = profile
            .partition_point(|p| p.0 < u)
            .clamp(1, profile.len() - 1);
        let (a, b) = (profile[j - 1], profile[j]);
        if b.0 > a.0 {
            a.1 + (b.1 - a.1) * (u - a.0) / (b.0 - a.0)
        } else {
            a.1
        }
    };
    let res: Vec<f64> = sorted.iter().map(|p| p.1 - interp(p.0)).collect();
    let mut tmp = res.clone();
    let centre = median(&mut tmp);
    let mut dev: Vec<f64> = res.iter().map(|r| (r - centre).abs()).collect();
    let mad = median(&mut dev);
    let limit = (sigmas * 1.4826 * mad).max(floor);
    for (k, r) in res.iter().enumerate() {
        keep[order[k]] = (r - centre).abs() <= limit;
    }
    keep
}

/// Step 4 as a filter: the kept points (in u order) and the number dropped.
pub(crate) fn reject_outliers(
    pts: &[(f64, f64)],
    bin: f64,
    sigmas: f64,
    floor: f64,
) -> (Vec<(f64, f64)>, usize) {
    let keep = outlier_mask(pts, bin, sigmas, floor);
    let mut kept: Vec<(f64, f64)> = pts
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    kept.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let dropped = pts.len() - kept.len();
    (kept, dropped)
}

/// A straight flank z = intercept + slope·u fitted by step 5.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Flank {
    pub slope: f64,
    /// Standard error of the slope from the line fit.
    pub slope_se: f64,
    pub intercept: f64,
    pub r2: f64,
    pub n_points: usize,
    /// Window in u (distance down the slope) finally fitted.
    pub u_from: f64,
    pub u_to: f64,
    /// Where the line meets the base.
    pub toe_u: f64,
}

impl Flank {
    /// Angle of repose atan(−slope) \[deg\].
    pub fn angle_deg(&self) -> f64 {
        (-self.slope).atan().to_degrees()
    }

    /// Standard error of the angle from the slope's, d(atan b)/db = 1/(1+b²)
    /// \[deg\]. Neighbouring surface cells are not independent, so read it as
    /// a scale of the fit noise rather than an exact confidence.
    pub fn angle_se_deg(&self) -> f64 {
        (self.slope_se / (1.0 + self.slope * self.slope)).to_degrees()
    }
}

/// Step 5 on (u, z) points, u increasing down the slope. `Err` says why no
/// flank was found.
pub(crate) fn fit_flank(
    pts: &[(f64, f64)],
    base: f64,
    height: f64,
    lo: f64,
    hi: f64,
    min_points: usize,
) -> Result<Flank, String> {
    let z_lo = base + lo * height;
    let z_hi = base + hi * height;
    let line = |sel: &[usize]| -> Result<(f64, f64, f64, f64), String> {
        let u: Vec<f64> = sel.iter().map(|&i| pts[i].0).collect();
        let z: Vec<f64> = sel.iter().map(|&i| pts[i].1).collect();
        let f = demflow_fit::fit_polynomial(&u, &z, 1).map_err(|e| e.to_string())?;
        Ok((
            f.coeffs[0],
            f.coeffs[1],
            f.r2,
            f.covariance[1][1].max(0.0).sqrt(),
        ))
    };
    let too_few = |n: usize, how: &str| {
        format!(
            "only {n} surface points {how} (need {min_points}): the flank is too short for the cell size"
        )
    };
    let mut sel: Vec<usize> = (0..pts.len())
        .filter(|&i| pts[i].1 >= z_lo && pts[i].1 <= z_hi)
        .collect();
    if sel.len() < min_points {
        return Err(too_few(
            sel.len(),
            &format!(
                "between {:.0} % and {:.0} % of the heap height",
                100.0 * lo,
                100.0 * hi
            ),
        ));
    }
    // Converges in 2–3 rounds on a straight flank; the cap only guards
    // against a selection that oscillates between two sets.
    for _ in 0..20 {
        let (a, b, _, _) = line(&sel)?;
        if b >= 0.0 || b.is_nan() {
            return Err(format!(
                "the surface does not descend in the expected direction (fitted slope {b:.3})"
            ));
        }
        let (u_from, u_to) = ((z_hi - a) / b, (z_lo - a) / b);
        let next: Vec<usize> = (0..pts.len())
            .filter(|&i| pts[i].0 >= u_from && pts[i].0 <= u_to)
            .collect();
        if next.len() < min_points {
            return Err(too_few(next.len(), "inside the flank window"));
        }
        if next == sel {
            break;
        }
        sel = next;
    }
    let (a, b, r2, slope_se) = line(&sel)?;
    if b >= 0.0 || b.is_nan() {
        return Err(format!(
            "the surface does not descend in the expected direction (fitted slope {b:.3})"
        ));
    }
    let u_from = sel.iter().map(|&i| pts[i].0).fold(f64::INFINITY, f64::min);
    let u_to = sel
        .iter()
        .map(|&i| pts[i].0)
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(Flank {
        slope: b,
        slope_se,
        intercept: a,
        r2,
        n_points: sel.len(),
        u_from,
        u_to,
        toe_u: (base - a) / b,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_split_and_strays_drop() {
        // A row of 50 touching spheres and, far away, a pair and a single one.
        let mut pos: Vec<[f64; 3]> = (0..50).map(|i| [i as f64 * 0.002, 0.0, 0.0]).collect();
        pos.push([1.0, 0.0, 0.0]);
        pos.push([1.002, 0.0, 0.0]);
        pos.push([2.0, 0.0, 0.0]);
        let radii = vec![0.001; pos.len()];
        let all: Vec<usize> = (0..pos.len()).collect();
        let body = connected_body(&pos, &radii, &all, &SurfaceConfig::default());
        assert_eq!(body.n_components, 3);
        assert_eq!(body.kept, (0..50).collect::<Vec<_>>());
        // With no size cut-off everything is kept.
        let keep_all = SurfaceConfig {
            min_component_fraction: 0.0,
            ..Default::default()
        };
        assert_eq!(connected_body(&pos, &radii, &all, &keep_all).kept.len(), 53);
        // A gap of 0.3 r between neighbours exceeds the 0.25 r tolerance.
        let gapped: Vec<[f64; 3]> = (0..10).map(|i| [i as f64 * 0.0023, 0.0, 0.0]).collect();
        let b = connected_body(
            &gapped,
            &[0.001; 10],
            &(0..10).collect::<Vec<_>>(),
            &keep_all,
        );
        assert_eq!(b.n_components, 10);
    }

    #[test]
    fn height_map_keeps_the_highest_top_and_drops_isolated_cells() {
        let pos = [
            [0.0005, 0.0005, 0.0],
            [0.0007, 0.0003, 0.003],
            [0.0015, 0.0005, 0.0],
            [0.05, 0.05, 0.0],
        ];
        let radii = [0.001, 0.0005, 0.001, 0.001];
        let (pts, isolated) = height_map_2d(&pos, &radii, &[0, 1, 2, 3], 0.001);
        assert_eq!(isolated, 1);
        assert_eq!(pts.len(), 2);
        assert_eq!(
            pts[0],
            SurfacePoint {
                x: 0.0007,
                y: 0.0003,
                top: 0.0035
            }
        );
    }

    #[test]
    fn outliers_from_the_median_profile_are_dropped() {
        // A rough descending line with one point 5 mm too high.
        let mut pts: Vec<(f64, f64)> = (0..40)
            .map(|i| {
                (
                    i as f64 * 0.001,
                    0.05 - 0.7 * i as f64 * 0.001 + 1e-4 * (i as f64).sin(),
                )
            })
            .collect();
        pts[20].1 += 0.005;
        let (kept, dropped) = reject_outliers(&pts, 0.003, 3.5, 0.001);
        assert_eq!(dropped, 1);
        assert!(kept.iter().all(|p| p.0 != 0.020));
    }

    #[test]
    fn flank_window_excludes_apex_and_toe() {
        // A cone profile of slope −1 with a rounded apex (flat top above
        // 90 % of the height) and a flat skirt at the toe: the fitted slope
        // must be that of the straight flank.
        let pts: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let u = i as f64 * 0.0005;
                (u, (0.05 - u).clamp(0.004, 0.045))
            })
            .collect();
        let f = fit_flank(&pts, 0.0, 0.045, 0.2, 0.8, 8).unwrap();
        assert!((f.slope + 1.0).abs() < 1e-9, "{f:?}");
        assert!((f.angle_deg() - 45.0).abs() < 1e-6);
        assert!((f.toe_u - 0.05).abs() < 1e-9);
        // A rising "flank" is refused.
        let up: Vec<(f64, f64)> = pts.iter().map(|&(u, z)| (-u, z)).collect();
        assert!(
            fit_flank(&up, 0.0, 0.045, 0.2, 0.8, 8)
                .unwrap_err()
                .contains("does not descend")
        );
    }
}
