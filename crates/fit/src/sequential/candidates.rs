//! The candidate points a round chooses from (see the parent module's
//! docs, "Criterion for the next batch").

use crate::poly::basis;
use crate::surface::basis2;

/// χ²₂ 95 % quantile: radius² of the linearised 95 % region of the pair.
const CHI2_2_95: f64 = 5.991464547107979;

/// The grid value nearest `v`: lo + i·(hi − lo)/grid, with the ends exact.
pub(super) fn snap(v: f64, lo: f64, hi: f64, grid: usize) -> f64 {
    let step = (hi - lo) / grid as f64;
    let i = ((v - lo) / step).round().clamp(0.0, grid as f64);
    if i == grid as f64 { hi } else { lo + i * step }
}

/// Equal design points, relative to the design range.
pub(super) fn same_point(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .zip(lo.iter().zip(hi))
        .all(|((x, y), (l, h))| (x - y).abs() <= 1e-9 * (h - l))
}

/// A point a round may add, with its basis row.
pub(super) struct Candidate {
    pub x: Vec<f64>,
    pub phi: Vec<f64>,
    pub replicate: bool,
    pub kind: String,
}

/// Distinct design points in first-seen order.
pub(super) fn distinct(points: &[Vec<f64>], lo: &[f64], hi: &[f64]) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::new();
    for p in points {
        if !out.iter().any(|q| same_point(p, q, lo, hi)) {
            out.push(p.clone());
        }
    }
    out
}

/// Candidates and the existing points they replicate, within one design box.
pub(super) struct CandidateSet<'a> {
    pub list: Vec<Candidate>,
    existing: &'a [Vec<f64>],
    lo: &'a [f64],
    hi: &'a [f64],
}

impl<'a> CandidateSet<'a> {
    /// Starts with a replicate of every existing point.
    pub fn new(
        existing: &'a [Vec<f64>],
        lo: &'a [f64],
        hi: &'a [f64],
        phi: &dyn Fn(&[f64]) -> Vec<f64>,
    ) -> Self {
        let mut s = CandidateSet {
            list: Vec::new(),
            existing,
            lo,
            hi,
        };
        for e in existing {
            s.push(e.clone(), phi(e), "");
        }
        s
    }

    /// Adds `x` unless already a candidate; an existing point becomes a
    /// replicate whatever `kind` says.
    pub fn push(&mut self, x: Vec<f64>, phi: Vec<f64>, kind: &str) {
        let (lo, hi) = (self.lo, self.hi);
        if self.list.iter().any(|c| same_point(&c.x, &x, lo, hi)) {
            return;
        }
        let replicate = self.existing.iter().any(|e| same_point(e, &x, lo, hi));
        self.list.push(Candidate {
            x,
            phi,
            replicate,
            kind: if replicate {
                "replicate".into()
            } else {
                kind.into()
            },
        });
    }
}

/// 1-D candidates: replicates, the grid point nearest the solution `x0`,
/// and the whole grid.
pub(super) fn line_candidates(
    existing: &[Vec<f64>],
    x0: f64,
    lo: f64,
    hi: f64,
    order: usize,
    grid: usize,
) -> Vec<Candidate> {
    let (lo_v, hi_v) = ([lo], [hi]);
    let phi = |v: &[f64]| basis(v[0], order);
    let mut s = CandidateSet::new(existing, &lo_v, &hi_v, &phi);
    let at = snap(x0, lo, hi, grid);
    s.push(vec![at], basis(at, order), "at_solution");
    for i in 0..=grid {
        let v = snap(lo + (hi - lo) * i as f64 / grid as f64, lo, hi, grid);
        s.push(vec![v], basis(v, order), "grid");
    }
    s.list
}

/// Pair candidates: replicates, the grid point nearest the solution `x0`,
/// and the grid points where the directions along and across each target
/// contour (gradients `jac`) and the axes of the linearised 95 % region
/// (covariance `cov`) leave that region.
pub(super) fn pair_candidates(
    existing: &[Vec<f64>],
    x0: [f64; 2],
    jac: [[f64; 2]; 2],
    cov: [[f64; 2]; 2],
    lo: [f64; 2],
    hi: [f64; 2],
    grid: usize,
) -> Vec<Candidate> {
    let (lo_v, hi_v) = (lo.to_vec(), hi.to_vec());
    let snap2 =
        |v: [f64; 2]| -> Vec<f64> { (0..2).map(|k| snap(v[k], lo[k], hi[k], grid)).collect() };
    let phi = |v: &[f64]| basis2([v[0], v[1]]).to_vec();
    let mut s = CandidateSet::new(existing, &lo_v, &hi_v, &phi);
    let at = snap2(x0);
    s.push(at.clone(), phi(&at), "at_solution");
    // Where a direction d from x0 leaves the linearised 95 % region:
    // x0 + r d with r² dᵀ Cov⁻¹ d = χ²₂(0.95).
    let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
    let mut dirs: Vec<([f64; 2], String)> = Vec::new();
    for i in 0..2 {
        let g = jac[i];
        let n = g[0].hypot(g[1]);
        if n > 0.0 {
            dirs.push(([-g[1] / n, g[0] / n], format!("along_contour_{}", i + 1)));
            dirs.push(([g[0] / n, g[1] / n], format!("across_contour_{}", i + 1)));
        }
    }
    // Axes of the region (eigenvectors of Cov).
    let tr = cov[0][0] + cov[1][1];
    let disc = ((cov[0][0] - cov[1][1]).powi(2) + 4.0 * cov[0][1] * cov[0][1]).sqrt();
    for (k, lambda) in [0.5 * (tr + disc), 0.5 * (tr - disc)]
        .into_iter()
        .enumerate()
    {
        let v = if cov[0][1].abs() > 0.0 {
            [lambda - cov[1][1], cov[0][1]]
        } else if (cov[0][0] - lambda).abs() <= (cov[1][1] - lambda).abs() {
            [1.0, 0.0]
        } else {
            [0.0, 1.0]
        };
        let n = v[0].hypot(v[1]);
        if n > 0.0 {
            dirs.push(([v[0] / n, v[1] / n], format!("region_axis_{}", k + 1)));
        }
    }
    if det > 0.0 {
        let inv = [
            [cov[1][1] / det, -cov[0][1] / det],
            [-cov[1][0] / det, cov[0][0] / det],
        ];
        for (d, kind) in &dirs {
            let q = d[0] * (inv[0][0] * d[0] + inv[0][1] * d[1])
                + d[1] * (inv[1][0] * d[0] + inv[1][1] * d[1]);
            if q <= 0.0 {
                continue;
            }
            let r = (CHI2_2_95 / q).sqrt();
            for sign in [1.0, -1.0] {
                let v = snap2([x0[0] + sign * r * d[0], x0[1] + sign * r * d[1]]);
                s.push(v.clone(), phi(&v), kind);
            }
        }
    }
    s.list
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snap_hits_grid_and_ends() {
        assert_eq!(snap(0.0, 0.0, 80000.0, 20), 0.0);
        assert_eq!(snap(80000.0, 0.0, 80000.0, 20), 80000.0);
        assert_eq!(snap(41000.0, 0.0, 80000.0, 20), 40000.0);
        assert_eq!(snap(-5.0, 0.0, 80000.0, 20), 0.0);
    }
}
