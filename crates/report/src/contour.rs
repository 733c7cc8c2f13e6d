//! Iso-lines of a function sampled on a regular grid (marching squares).

use std::collections::BTreeMap;

/// A scalar field sampled at the nodes of a regular grid.
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    /// x of the first and last column of nodes.
    pub x: (f64, f64),
    /// y of the first and last row of nodes.
    pub y: (f64, f64),
    /// Number of cells along x (nodes: `nx + 1`).
    pub nx: usize,
    /// Number of cells along y (nodes: `ny + 1`).
    pub ny: usize,
    /// Node values, row-major: `values[j * (nx + 1) + i]` at `(x_i, y_j)`.
    pub values: Vec<f64>,
}

impl Grid {
    /// Samples `f` on `nx × ny` cells over `[x0, x1] × [y0, y1]`.
    pub fn sample(
        x: (f64, f64),
        y: (f64, f64),
        nx: usize,
        ny: usize,
        f: impl Fn(f64, f64) -> f64,
    ) -> Self {
        let mut values = Vec::with_capacity((nx + 1) * (ny + 1));
        for j in 0..=ny {
            for i in 0..=nx {
                values.push(f(Self::coord(x, nx, i), Self::coord(y, ny, j)));
            }
        }
        Grid {
            x,
            y,
            nx,
            ny,
            values,
        }
    }

    fn coord(r: (f64, f64), n: usize, i: usize) -> f64 {
        r.0 + (r.1 - r.0) * i as f64 / n as f64
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        self.values[j * (self.nx + 1) + i]
    }

    /// Smallest and largest finite node value.
    pub fn min_max(&self) -> Option<(f64, f64)> {
        let mut it = self.values.iter().copied().filter(|v| v.is_finite());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
    }

    /// The iso-line `f = level` as polylines in grid coordinates.
    ///
    /// Each crossing point lies on one grid edge, so segments of
    /// neighbouring cells are joined by the edge they share (exact integer
    /// keys, no floating-point matching). Saddle cells are resolved by the
    /// mean of their four corners, the usual marching-squares convention.
    pub fn iso_line(&self, level: f64) -> Vec<Vec<(f64, f64)>> {
        // Edge key: (0 = horizontal edge from node (i,j) to (i+1,j),
        //            1 = vertical edge from node (i,j) to (i,j+1), i, j).
        type Edge = (u8, usize, usize);
        let above = |v: f64| v >= level;
        let mut segs: Vec<(Edge, Edge)> = Vec::new();
        for j in 0..self.ny {
            for i in 0..self.nx {
                let v00 = self.at(i, j);
                let v10 = self.at(i + 1, j);
                let v11 = self.at(i + 1, j + 1);
                let v01 = self.at(i, j + 1);
                if ![v00, v10, v11, v01].iter().all(|v| v.is_finite()) {
                    continue;
                }
                let bottom = (0u8, i, j);
                let top = (0u8, i, j + 1);
                let left = (1u8, i, j);
                let right = (1u8, i + 1, j);
                let mut crossed = Vec::with_capacity(4);
                if above(v00) != above(v10) {
                    crossed.push(bottom);
                }
                if above(v10) != above(v11) {
                    crossed.push(right);
                }
                if above(v11) != above(v01) {
                    crossed.push(top);
                }
                if above(v01) != above(v00) {
                    crossed.push(left);
                }
                match crossed.len() {
                    2 => segs.push((crossed[0], crossed[1])),
                    4 => {
                        let centre = 0.25 * (v00 + v10 + v11 + v01);
                        if above(centre) == above(v00) {
                            // v00 and v11 connect through the centre: the
                            // lines cut off the v10 and v01 corners.
                            segs.push((bottom, right));
                            segs.push((top, left));
                        } else {
                            segs.push((bottom, left));
                            segs.push((top, right));
                        }
                    }
                    _ => {}
                }
            }
        }

        let point = |e: Edge| -> (f64, f64) {
            let (dir, i, j) = e;
            let (va, vb, (xa, ya), (xb, yb)) = if dir == 0 {
                (self.at(i, j), self.at(i + 1, j), (i, j), (i + 1, j))
            } else {
                (self.at(i, j), self.at(i, j + 1), (i, j), (i, j + 1))
            };
            let t = if vb != va {
                (level - va) / (vb - va)
            } else {
                0.5
            };
            let gx = xa as f64 + t * (xb as f64 - xa as f64);
            let gy = ya as f64 + t * (yb as f64 - ya as f64);
            (
                self.x.0 + (self.x.1 - self.x.0) * gx / self.nx as f64,
                self.y.0 + (self.y.1 - self.y.0) * gy / self.ny as f64,
            )
        };

        let mut by_edge: BTreeMap<Edge, Vec<usize>> = BTreeMap::new();
        for (k, (a, b)) in segs.iter().enumerate() {
            by_edge.entry(*a).or_default().push(k);
            by_edge.entry(*b).or_default().push(k);
        }
        let mut used = vec![false; segs.len()];
        let mut lines = Vec::new();
        for start in 0..segs.len() {
            if used[start] {
                continue;
            }
            used[start] = true;
            let mut chain = std::collections::VecDeque::from([segs[start].0, segs[start].1]);
            // Extend at the back, then at the front.
            for front in [false, true] {
                loop {
                    let end = if front {
                        chain[0]
                    } else {
                        chain[chain.len() - 1]
                    };
                    let next = by_edge[&end].iter().copied().find(|&k| !used[k]);
                    let Some(k) = next else { break };
                    used[k] = true;
                    let (a, b) = segs[k];
                    let other = if a == end { b } else { a };
                    if front {
                        chain.push_front(other);
                    } else {
                        chain.push_back(other);
                    }
                }
            }
            lines.push(chain.into_iter().map(point).collect());
        }
        lines
    }
}

/// Round, evenly spaced levels covering `[lo, hi]`, about `n` of them.
pub(crate) fn nice_levels(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo || n == 0 {
        return Vec::new();
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last)
        .map(|k| k as f64 * step)
        // Levels exactly on the extremes produce degenerate contours.
        .filter(|v| *v > lo && *v < hi)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_iso_line_is_one_closed_loop_on_the_circle() {
        // f = x² + y² on [-1,1]²; the level 0.25 is the circle r = 0.5.
        let g = Grid::sample((-1.0, 1.0), (-1.0, 1.0), 40, 40, |x, y| x * x + y * y);
        let lines = g.iso_line(0.25);
        assert_eq!(lines.len(), 1, "one connected loop");
        let l = &lines[0];
        assert!(l.len() > 40);
        assert_eq!(l.first(), l.last(), "closed: ends at its start");
        // Linear interpolation of a quadratic between nodes 0.05 apart
        // errs by at most h²/8 · f'' / |f'| = 0.0025/8 · 2 / 1 ≈ 6e-4 in r.
        for (x, y) in l {
            let r = (x * x + y * y).sqrt();
            assert!((r - 0.5).abs() < 1e-3, "point at r = {r}");
        }
    }

    #[test]
    fn straight_iso_line_of_a_plane_crosses_the_box_once() {
        // f = x + 2y; the level 0 is y = -x/2, open at both ends.
        let g = Grid::sample((-1.0, 1.0), (-1.0, 1.0), 10, 10, |x, y| x + 2.0 * y);
        let lines = g.iso_line(0.0);
        assert_eq!(lines.len(), 1);
        let l = &lines[0];
        assert_ne!(l.first(), l.last());
        for (x, y) in l {
            assert!(
                (x + 2.0 * y).abs() < 1e-12,
                "linear field is interpolated exactly"
            );
        }
    }

    #[test]
    fn level_outside_the_field_has_no_line() {
        let g = Grid::sample((0.0, 1.0), (0.0, 1.0), 5, 5, |x, y| x + y);
        assert!(g.iso_line(3.0).is_empty());
    }

    #[test]
    fn saddle_gives_two_separate_branches() {
        // f = x·y, level 0.1: two hyperbola branches in opposite quadrants.
        let g = Grid::sample((-1.0, 1.0), (-1.0, 1.0), 21, 21, |x, y| x * y);
        assert_eq!(g.iso_line(0.1).len(), 2);
    }

    #[test]
    fn nice_levels_are_round_and_inside() {
        assert_eq!(nice_levels(0.3, 9.7, 5), vec![2.0, 4.0, 6.0, 8.0]);
        assert_eq!(
            nice_levels(20.0, 40.0, 8),
            vec![22.5, 25.0, 27.5, 30.0, 32.5, 35.0, 37.5]
        );
        assert!(nice_levels(1.0, 1.0, 5).is_empty());
    }
}
