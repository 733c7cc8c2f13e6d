//! Triangle meshes for walls: generators, STL input/output and the
//! closest-point query used by the wall contacts.
//!
//! All generated meshes are in metres. Triangles are two-sided (a sphere may
//! touch either face), as LIGGGHTS's mesh walls are, so orientation only
//! matters for the normals written to STL.

use std::collections::HashMap;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::DemError;
use crate::math::{Vec3, quat_from_axis_angle, quat_to_mat};

/// A triangle mesh: shared vertices and index triples.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriMesh {
    /// Vertex positions (m).
    pub vertices: Vec<Vec3>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True when the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The corners of triangle `t`.
    pub fn triangle(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Checks indices, finiteness and degenerate (zero-area) triangles.
    pub fn validate(&self) -> Result<(), DemError> {
        if self.triangles.is_empty() {
            return Err(DemError::InvalidMesh("mesh has no triangles".into()));
        }
        for (k, v) in self.vertices.iter().enumerate() {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(DemError::InvalidMesh(format!("vertex {k} is not finite")));
            }
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if tri.iter().any(|&i| i as usize >= self.vertices.len()) {
                return Err(DemError::InvalidMesh(format!(
                    "triangle {t} refers to vertex {:?} but the mesh has {} vertices",
                    tri,
                    self.vertices.len()
                )));
            }
            let [a, b, c] = self.triangle(t);
            let area2 = (b - a).cross(&(c - a)).norm();
            let scale = (b - a).norm().max((c - a).norm()).max(1e-300);
            if area2 <= 1e-12 * scale * scale {
                return Err(DemError::InvalidMesh(format!(
                    "triangle {t} is degenerate (zero area)"
                )));
            }
        }
        Ok(())
    }

    /// Appends the triangles of `other`.
    pub fn merge(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
    }

    /// Returns the mesh translated by `d`.
    pub fn translated(mut self, d: Vec3) -> TriMesh {
        for v in &mut self.vertices {
            *v += d;
        }
        self
    }

    /// Returns the mesh scaled by `s` about the origin (e.g. 0.001 for an STL in mm).
    pub fn scaled(mut self, s: f64) -> TriMesh {
        for v in &mut self.vertices {
            *v *= s;
        }
        self
    }

    /// Returns the mesh rotated by `angle` (rad) about `axis` through `origin`.
    pub fn rotated(mut self, origin: Vec3, axis: Vec3, angle: f64) -> TriMesh {
        let r = quat_to_mat(&quat_from_axis_angle(&axis, angle));
        for v in &mut self.vertices {
            *v = origin + r * (*v - origin);
        }
        self
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    fn push_quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
        let o = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&[a, b, c, d]);
        self.triangles.push([o, o + 1, o + 2]);
        self.triangles.push([o, o + 2, o + 3]);
    }
}

/// A parallelogram from `corner` spanned by `u` and `v`, split into `nu` × `nv` cells of two triangles.
pub fn rectangle(corner: Vec3, u: Vec3, v: Vec3, nu: usize, nv: usize) -> TriMesh {
    let (nu, nv) = (nu.max(1), nv.max(1));
    let mut m = TriMesh::default();
    for i in 0..=nu {
        for j in 0..=nv {
            m.vertices
                .push(corner + u * (i as f64 / nu as f64) + v * (j as f64 / nv as f64));
        }
    }
    let idx = |i: usize, j: usize| (i * (nv + 1) + j) as u32;
    for i in 0..nu {
        for j in 0..nv {
            m.triangles
                .push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            m.triangles
                .push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    m
}

/// A horizontal plate of `size_x` × `size_y` centred at `center` (normal +z).
pub fn plate(center: Vec3, size_x: f64, size_y: f64) -> TriMesh {
    rectangle(
        center - Vec3::new(size_x / 2.0, size_y / 2.0, 0.0),
        Vec3::new(size_x, 0.0, 0.0),
        Vec3::new(0.0, size_y, 0.0),
        1,
        1,
    )
}

/// A horizontal disc of radius `radius` centred at `center`, as a fan of `segments` triangles.
pub fn disc(center: Vec3, radius: f64, segments: usize) -> TriMesh {
    let n = segments.max(3);
    let mut m = TriMesh {
        vertices: vec![center],
        triangles: Vec::new(),
    };
    for k in 0..n {
        let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        m.vertices
            .push(center + Vec3::new(radius * a.cos(), radius * a.sin(), 0.0));
    }
    for k in 0..n {
        m.triangles
            .push([0, 1 + k as u32, 1 + ((k + 1) % n) as u32]);
    }
    m
}

/// A vertical cylindrical shell (axis z) of `radius`, from `bottom_center.z` to
/// `bottom_center.z + height`, with `segments` facets around and `rings`
/// along the height; with `closed_bottom` a disc closes the bottom.
///
/// The facets are chords, so the polygon's inscribed radius is
/// `radius·cos(π/segments)`; use enough segments (≥ 64 for a pipe of 50
/// particle radii) that the difference is below a particle size.
pub fn cylinder(
    bottom_center: Vec3,
    radius: f64,
    height: f64,
    segments: usize,
    rings: usize,
    closed_bottom: bool,
) -> TriMesh {
    let n = segments.max(3);
    let nr = rings.max(1);
    let mut m = TriMesh::default();
    for j in 0..=nr {
        let z = bottom_center.z + height * j as f64 / nr as f64;
        for k in 0..n {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            m.vertices.push(Vec3::new(
                bottom_center.x + radius * a.cos(),
                bottom_center.y + radius * a.sin(),
                z,
            ));
        }
    }
    for j in 0..nr {
        for k in 0..n {
            let a = (j * n + k) as u32;
            let b = (j * n + (k + 1) % n) as u32;
            let c = ((j + 1) * n + (k + 1) % n) as u32;
            let d = ((j + 1) * n + k) as u32;
            m.triangles.push([a, b, c]);
            m.triangles.push([a, c, d]);
        }
    }
    if closed_bottom {
        m.merge(&disc(bottom_center, radius, n));
    }
    m
}

/// An open-top box with floor at `min.z` and side walls up to `max.z`.
pub fn box_open_top(min: Vec3, max: Vec3) -> TriMesh {
    let mut m = TriMesh::default();
    let (x0, y0, z0, x1, y1, z1) = (min.x, min.y, min.z, max.x, max.y, max.z);
    m.push_quad(
        Vec3::new(x0, y0, z0),
        Vec3::new(x1, y0, z0),
        Vec3::new(x1, y1, z0),
        Vec3::new(x0, y1, z0),
    );
    m.push_quad(
        Vec3::new(x0, y0, z0),
        Vec3::new(x0, y1, z0),
        Vec3::new(x0, y1, z1),
        Vec3::new(x0, y0, z1),
    );
    m.push_quad(
        Vec3::new(x1, y0, z0),
        Vec3::new(x1, y0, z1),
        Vec3::new(x1, y1, z1),
        Vec3::new(x1, y1, z0),
    );
    m.push_quad(
        Vec3::new(x0, y0, z0),
        Vec3::new(x0, y0, z1),
        Vec3::new(x1, y0, z1),
        Vec3::new(x1, y0, z0),
    );
    m.push_quad(
        Vec3::new(x0, y1, z0),
        Vec3::new(x1, y1, z0),
        Vec3::new(x1, y1, z1),
        Vec3::new(x0, y1, z1),
    );
    m
}

/// A vertical rectangular shell (four side walls, open top and bottom) of
/// section `size_x` × `size_y` centred on `bottom_center`, `height` tall.
pub fn rect_tube(bottom_center: Vec3, size_x: f64, size_y: f64, height: f64) -> TriMesh {
    let min = bottom_center - Vec3::new(size_x / 2.0, size_y / 2.0, 0.0);
    let max = bottom_center + Vec3::new(size_x / 2.0, size_y / 2.0, height);
    let mut b = box_open_top(min, max);
    b.triangles.drain(0..2);
    b
}

/// A wedge hopper (inverted truncated triangular prism): width `width_x`
/// constant along x, converging along y from `top_y` at `bottom_z + height`
/// to a slot `slot_y` wide at `bottom_z`, centred on x = y = 0. The slot is
/// left open (close it with a separate gate wall).
pub fn hopper_wedge(width_x: f64, top_y: f64, slot_y: f64, height: f64, bottom_z: f64) -> TriMesh {
    let (hx, ht, hs) = (width_x / 2.0, top_y / 2.0, slot_y / 2.0);
    let zt = bottom_z + height;
    let mut m = TriMesh::default();
    // Inclined walls at ±y.
    m.push_quad(
        Vec3::new(-hx, -hs, bottom_z),
        Vec3::new(hx, -hs, bottom_z),
        Vec3::new(hx, -ht, zt),
        Vec3::new(-hx, -ht, zt),
    );
    m.push_quad(
        Vec3::new(-hx, hs, bottom_z),
        Vec3::new(-hx, ht, zt),
        Vec3::new(hx, ht, zt),
        Vec3::new(hx, hs, bottom_z),
    );
    // Trapezoidal end walls at ±x.
    for sx in [-hx, hx] {
        m.push_quad(
            Vec3::new(sx, -hs, bottom_z),
            Vec3::new(sx, hs, bottom_z),
            Vec3::new(sx, ht, zt),
            Vec3::new(sx, -ht, zt),
        );
    }
    m
}

/// A ledge: a rectangle standing on a surface, from `base` along `along` (its
/// length) and protruding `protrusion` along the unit surface normal `normal`.
pub fn ledge(base: Vec3, along: Vec3, normal: Vec3, protrusion: f64) -> TriMesh {
    rectangle(base, along, normal.normalize() * protrusion, 1, 1)
}

/// Where on a triangle the closest point lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    /// Inside the face.
    Face,
    /// On an edge (not a vertex).
    Edge,
    /// On a vertex.
    Vertex,
}

/// The closest point of triangle `a b c` to `p` and the feature it lies on
/// (Ericson, *Real-Time Collision Detection*, 5.1.5).
#[inline]
pub fn closest_point_on_triangle(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> (Vec3, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (*a, Feature::Vertex);
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (*b, Feature::Vertex);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, Feature::Edge);
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (*c, Feature::Vertex);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, Feature::Edge);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Edge);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, Feature::Face)
}

/// Writes `mesh` as ASCII STL named `name`.
pub fn write_stl(path: &Path, mesh: &TriMesh, name: &str) -> Result<(), DemError> {
    let f = std::fs::File::create(path).map_err(|e| DemError::io(path, e))?;
    let mut w = BufWriter::new(f);
    let io = |e| DemError::io(path, e);
    writeln!(w, "solid {name}").map_err(io)?;
    for t in 0..mesh.len() {
        let [a, b, c] = mesh.triangle(t);
        let n = (b - a).cross(&(c - a)).normalize();
        writeln!(w, "  facet normal {:e} {:e} {:e}", n.x, n.y, n.z).map_err(io)?;
        writeln!(w, "    outer loop").map_err(io)?;
        for v in [a, b, c] {
            writeln!(w, "      vertex {:e} {:e} {:e}", v.x, v.y, v.z).map_err(io)?;
        }
        writeln!(w, "    endloop").map_err(io)?;
        writeln!(w, "  endfacet").map_err(io)?;
    }
    writeln!(w, "endsolid {name}").map_err(io)?;
    w.flush().map_err(io)
}

/// Reads an ASCII or binary STL; coincident vertices are merged.
pub fn read_stl(path: &Path) -> Result<TriMesh, DemError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| DemError::io(path, e))?;
    let fmt = |message: String| DemError::Format {
        path: path.to_path_buf(),
        message,
    };
    let mut corners: Vec<Vec3> = Vec::new();
    let binary = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        bytes.len() == 84 + 50 * n
    };
    if binary {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        for t in 0..n {
            let base = 84 + 50 * t + 12;
            for v in 0..3 {
                let mut c = [0.0f64; 3];
                for (k, ck) in c.iter_mut().enumerate() {
                    let o = base + 12 * v + 4 * k;
                    *ck = f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]])
                        as f64;
                }
                corners.push(Vec3::new(c[0], c[1], c[2]));
            }
        }
    } else {
        let text = std::str::from_utf8(&bytes)
            .map_err(|_| fmt("neither binary STL (size mismatch) nor UTF-8 ASCII STL".into()))?;
        for (lineno, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            if it.next() == Some("vertex") {
                let mut c = [0.0f64; 3];
                for ck in &mut c {
                    let tok = it.next().ok_or_else(|| {
                        fmt(format!("line {}: vertex needs 3 coordinates", lineno + 1))
                    })?;
                    *ck = tok.parse().map_err(|_| {
                        fmt(format!("line {}: '{tok}' is not a number", lineno + 1))
                    })?;
                }
                corners.push(Vec3::new(c[0], c[1], c[2]));
            }
        }
        if !corners.len().is_multiple_of(3) {
            return Err(fmt(format!(
                "{} vertices is not a multiple of 3",
                corners.len()
            )));
        }
    }
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut mesh = TriMesh::default();
    for tri in corners.chunks(3) {
        let mut t = [0u32; 3];
        for (k, v) in tri.iter().enumerate() {
            let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
            t[k] = *index.entry(key).or_insert_with(|| {
                mesh.vertices.push(*v);
                (mesh.vertices.len() - 1) as u32
            });
        }
        mesh.triangles.push(t);
    }
    if mesh.is_empty() {
        return Err(fmt("no facets found".into()));
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_features() {
        let (a, b, c) = (
            Vec3::zeros(),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        let (p, f) = closest_point_on_triangle(&Vec3::new(0.2, 0.2, 1.0), &a, &b, &c);
        assert_eq!(f, Feature::Face);
        assert!((p - Vec3::new(0.2, 0.2, 0.0)).norm() < 1e-15);
        let (p, f) = closest_point_on_triangle(&Vec3::new(0.5, -1.0, 1.0), &a, &b, &c);
        assert_eq!(f, Feature::Edge);
        assert!((p - Vec3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
        let (_, f) = closest_point_on_triangle(&Vec3::new(-1.0, -1.0, 0.0), &a, &b, &c);
        assert_eq!(f, Feature::Vertex);
    }

    #[test]
    fn stl_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let m = cylinder(Vec3::zeros(), 0.047, 0.14, 32, 2, true);
        let p = dir.path().join("c.stl");
        write_stl(&p, &m, "pipe").unwrap();
        let r = read_stl(&p).unwrap();
        assert_eq!(r.len(), m.len());
        // The disc's rim duplicates the lowest ring: welding merges them.
        assert!(r.vertices.len() < m.vertices.len());
        for t in 0..m.len() {
            for (x, y) in m.triangle(t).iter().zip(r.triangle(t).iter()) {
                assert!((x - y).norm() < 1e-12);
            }
        }
    }
}
