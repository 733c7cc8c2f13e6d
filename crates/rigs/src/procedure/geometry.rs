//! Walls, regions and motions of a procedure resolved to numbers: the same
//! meshes for both engines (the LIGGGHTS engine writes them as STL).

use demflow_dem::{TriMesh, Vec3};

use super::resolve::Resolved;
use super::{Motion, Problem, RegionDef, Shape, WallDef, problem};

fn v(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// The wall's mesh: its shapes merged, then rotated.
pub fn wall_mesh(w: &WallDef, res: &Resolved, at: &str) -> Result<TriMesh, Problem> {
    let mut mesh = TriMesh::default();
    for (i, s) in w.mesh.iter().enumerate() {
        let at = format!("{at}.mesh[{i}]");
        let part = match s {
            Shape::Cylinder {
                base,
                radius,
                height,
                segments,
                rings,
                closed_bottom,
            } => {
                let at = format!("{at}.cylinder");
                let rings = match rings {
                    Some(r) => res.count(r, &format!("{at}.rings"), 1)?,
                    None => 1,
                };
                demflow_dem::mesh::cylinder(
                    v(res.vec3(base, &format!("{at}.base"))?),
                    res.positive(radius, &format!("{at}.radius"))?,
                    res.positive(height, &format!("{at}.height"))?,
                    res.count(segments, &format!("{at}.segments"), 3)?,
                    rings,
                    *closed_bottom,
                )
            }
            Shape::Disc {
                center,
                radius,
                segments,
            } => {
                let at = format!("{at}.disc");
                demflow_dem::mesh::disc(
                    v(res.vec3(center, &format!("{at}.center"))?),
                    res.positive(radius, &format!("{at}.radius"))?,
                    res.count(segments, &format!("{at}.segments"), 3)?,
                )
            }
            Shape::Rectangle {
                corner,
                u,
                v: vv,
                nu,
                nv,
            } => {
                let at = format!("{at}.rectangle");
                let n = |e: &Option<super::Expr>, k: &str| match e {
                    Some(e) => res.count(e, &format!("{at}.{k}"), 1),
                    None => Ok(1),
                };
                demflow_dem::mesh::rectangle(
                    v(res.vec3(corner, &format!("{at}.corner"))?),
                    v(res.vec3(u, &format!("{at}.u"))?),
                    v(res.vec3(vv, &format!("{at}.v"))?),
                    n(nu, "nu")?,
                    n(nv, "nv")?,
                )
            }
            Shape::BoxOpenTop { min, max } => {
                let at = format!("{at}.box_open_top");
                let lo = res.vec3(min, &format!("{at}.min"))?;
                let hi = res.vec3(max, &format!("{at}.max"))?;
                if !(0..3).all(|k| lo[k] < hi[k]) {
                    return Err(problem(
                        at,
                        format!("min {lo:?} must lie below max {hi:?} on every axis"),
                    ));
                }
                demflow_dem::mesh::box_open_top(v(lo), v(hi))
            }
        };
        mesh.merge(&part);
    }
    if let Some(r) = &w.rotate {
        let axis = v(res.vec3(&r.axis, &format!("{at}.rotate.axis"))?);
        if !(axis.norm() > 0.0) {
            return Err(problem(
                format!("{at}.rotate.axis"),
                "the axis must not be zero",
            ));
        }
        mesh = mesh.rotated(
            v(res.vec3(&r.origin, &format!("{at}.rotate.origin"))?),
            axis.normalize(),
            res.num(&r.angle_deg, &format!("{at}.rotate.angle_deg"))?
                .to_radians(),
        );
    }
    mesh.validate()
        .map_err(|e| problem(format!("{at}.mesh"), e.to_string()))?;
    Ok(mesh)
}

/// A motion resolved to numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ResolvedMotion {
    /// At rest.
    Fixed,
    /// Constant velocity \[m/s\].
    Linear([f64; 3]),
    /// Rotation: origin, unit axis, period \[s\] (negative: the other way).
    Rotate {
        /// A point on the axis.
        origin: [f64; 3],
        /// Unit axis.
        axis: [f64; 3],
        /// Seconds per revolution, right-handed about the axis.
        period: f64,
    },
}

/// Resolves a motion.
pub fn motion(m: &Motion, res: &Resolved, at: &str) -> Result<ResolvedMotion, Problem> {
    Ok(match m {
        Motion::Fixed => ResolvedMotion::Fixed,
        Motion::Linear { velocity } => {
            ResolvedMotion::Linear(res.vec3(velocity, &format!("{at}.linear.velocity"))?)
        }
        Motion::Rotate { origin, axis, rpm } => {
            let a = v(res.vec3(axis, &format!("{at}.rotate.axis"))?);
            if !(a.norm() > 0.0) {
                return Err(problem(
                    format!("{at}.rotate.axis"),
                    "the axis must not be zero",
                ));
            }
            let a = a.normalize();
            let rpm = res.num(rpm, &format!("{at}.rotate.rpm"))?;
            if rpm == 0.0 {
                return Err(problem(
                    format!("{at}.rotate.rpm"),
                    "0 rpm does not rotate; use `fixed` for a wall at rest",
                ));
            }
            ResolvedMotion::Rotate {
                origin: res.vec3(origin, &format!("{at}.rotate.origin"))?,
                axis: [a.x, a.y, a.z],
                period: 60.0 / rpm,
            }
        }
    })
}

impl ResolvedMotion {
    /// The embedded engine's wall motion.
    pub fn to_dem(self) -> demflow_dem::WallMotion {
        match self {
            ResolvedMotion::Fixed => demflow_dem::WallMotion::Fixed,
            ResolvedMotion::Linear(vel) => demflow_dem::WallMotion::Linear { velocity: v(vel) },
            ResolvedMotion::Rotate {
                origin,
                axis,
                period,
            } => demflow_dem::WallMotion::Rotate {
                origin: v(origin),
                axis: v(axis),
                period,
            },
        }
    }
}

/// An insertion region resolved to numbers.
pub fn region(r: &RegionDef, res: &Resolved, at: &str) -> Result<demflow_dem::Region, Problem> {
    Ok(match r {
        RegionDef::Box { min, max } => {
            let lo = res.vec3(min, &format!("{at}.box.min"))?;
            let hi = res.vec3(max, &format!("{at}.box.max"))?;
            if !(0..3).all(|k| lo[k] < hi[k]) {
                return Err(problem(
                    format!("{at}.box"),
                    format!("min {lo:?} must lie below max {hi:?} on every axis"),
                ));
            }
            demflow_dem::Region::Box {
                min: v(lo),
                max: v(hi),
            }
        }
        RegionDef::Cylinder {
            center,
            radius,
            z_min,
            z_max,
        } => {
            let at = format!("{at}.cylinder");
            let (z0, z1) = (
                res.num(z_min, &format!("{at}.z_min"))?,
                res.num(z_max, &format!("{at}.z_max"))?,
            );
            if !(z0 < z1) {
                return Err(problem(at, format!("z_min {z0} must lie below z_max {z1}")));
            }
            demflow_dem::Region::Cylinder {
                center: v(res.vec3(center, &format!("{at}.center"))?),
                radius: res.positive(radius, &format!("{at}.radius"))?,
                z_min: z0,
                z_max: z1,
            }
        }
    })
}
