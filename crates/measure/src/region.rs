//! Regions of interest and the masses inside them: bulk density (rig 1) and
//! the mass left on the chute (rig 9).
//!
//! Both responses count a clump as inside when its centre of mass is inside,
//! as the dissertation did: a clump straddling the rim counts wholly or not at
//! all, so the result is a mass of whole clumps, not a sum of sphere volumes.

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_len, check_points, check_positive, check_setting_positive};

/// A vertical (axis ∥ z) cylinder, e.g. the bulk-density cup's inside.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// Axis position in the horizontal plane, (x, y) \[m\].
    pub centre: [f64; 2],
    /// Inner radius \[m\].
    pub radius: f64,
    /// Lower end (the cup floor) \[m\].
    pub z_min: f64,
    /// Upper end (the rim) \[m\].
    pub z_max: f64,
}

impl Cylinder {
    /// Enclosed volume π r² (z_max − z_min) \[m³\].
    pub fn volume(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius * (self.z_max - self.z_min)
    }

    /// Whether `p` lies inside or on the boundary.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let dx = p[0] - self.centre[0];
        let dy = p[1] - self.centre[1];
        dx * dx + dy * dy <= self.radius * self.radius && p[2] >= self.z_min && p[2] <= self.z_max
    }

    fn validate(&self, what: &'static str) -> Result<(), MeasureError> {
        if !(self.centre[0].is_finite() && self.centre[1].is_finite()) {
            return Err(MeasureError::InvalidSetting {
                what,
                name: "container.centre",
                value: if self.centre[0].is_finite() {
                    self.centre[1]
                } else {
                    self.centre[0]
                },
                expected: "finite (x, y) [m]",
            });
        }
        check_setting_positive(what, "container.radius", self.radius)?;
        if !(self.z_min.is_finite() && self.z_max.is_finite() && self.z_max > self.z_min) {
            return Err(MeasureError::InvalidSetting {
                what,
                name: "container.z_max",
                value: self.z_max,
                expected: "finite and above container.z_min",
            });
        }
        Ok(())
    }
}

/// A box of any orientation, e.g. around an inclined chute.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrientedBox {
    /// Box centre \[m\].
    pub centre: [f64; 3],
    /// The box's three local axes, orthonormal, in world coordinates.
    pub axes: [[f64; 3]; 3],
    /// Half lengths along each local axis \[m\].
    pub half_extents: [f64; 3],
}

impl OrientedBox {
    /// An axis-aligned box from its corners.
    pub fn aligned(min: [f64; 3], max: [f64; 3]) -> Self {
        OrientedBox {
            centre: [0, 1, 2].map(|k| 0.5 * (min[k] + max[k])),
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            half_extents: [0, 1, 2].map(|k| 0.5 * (max[k] - min[k])),
        }
    }

    /// A box tilted about the world y axis by `angle_deg`: its first axis
    /// runs along a chute inclined at `angle_deg` to the horizontal
    /// (descending towards +x for a positive angle), its third axis is the
    /// chute normal. `half_extents` are (along, across, normal).
    pub fn inclined_about_y(centre: [f64; 3], half_extents: [f64; 3], angle_deg: f64) -> Self {
        let (s, c) = angle_deg.to_radians().sin_cos();
        OrientedBox {
            centre,
            axes: [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]],
            half_extents,
        }
    }

    /// Whether `p` lies inside or on the boundary.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let d = [0, 1, 2].map(|k| p[k] - self.centre[k]);
        (0..3).all(|a| {
            let along: f64 = (0..3).map(|k| d[k] * self.axes[a][k]).sum();
            along.abs() <= self.half_extents[a]
        })
    }

    /// Enclosed volume \[m³\].
    pub fn volume(&self) -> f64 {
        8.0 * self.half_extents.iter().product::<f64>()
    }

    fn validate(&self, what: &'static str) -> Result<(), MeasureError> {
        for (name, v) in [
            ("region.half_extents[0]", self.half_extents[0]),
            ("region.half_extents[1]", self.half_extents[1]),
            ("region.half_extents[2]", self.half_extents[2]),
        ] {
            check_setting_positive(what, name, v)?;
        }
        if let Some(&value) = self.centre.iter().find(|v| !v.is_finite()) {
            return Err(MeasureError::InvalidSetting {
                what,
                name: "region.centre",
                value,
                expected: "finite coordinates [m]",
            });
        }
        // A non-orthonormal frame would make `contains` test a skewed,
        // rescaled box, silently changing the measured mass.
        for a in 0..3 {
            for b in a..3 {
                let dot: f64 = (0..3).map(|k| self.axes[a][k] * self.axes[b][k]).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                if !dot.is_finite() || (dot - want).abs() > 1e-9 {
                    return Err(MeasureError::InvalidSetting {
                        what,
                        name: "region.axes",
                        value: dot,
                        expected: "three orthonormal axes (axes[a]·axes[b] = 1 if a = b, else 0)",
                    });
                }
            }
        }
        Ok(())
    }
}

/// Mass of the clumps whose centre of mass lies in a region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionMass {
    /// Total mass of the clumps inside \[kg\].
    pub mass: f64,
    /// Number of clumps inside.
    pub count: usize,
    /// Number of clumps given (inside or not).
    pub total_count: usize,
}

/// Bulk density of the material in a container (rig 1's response).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BulkDensity {
    /// mass / volume \[kg/m³\].
    pub value: f64,
    /// Number of clumps whose centre of mass lies in the container.
    pub count: usize,
    /// Their total mass \[kg\].
    pub mass: f64,
    /// Container volume \[m³\].
    pub volume: f64,
}

fn sum_inside(
    what: &'static str,
    coms: &[[f64; 3]],
    masses: &[f64],
    inside: impl Fn([f64; 3]) -> bool,
) -> Result<RegionMass, MeasureError> {
    check_len(what, "coms", coms.len(), "masses", masses.len())?;
    check_points(what, "coms", coms)?;
    check_positive(what, "masses", masses, "a finite clump mass > 0 [kg]")?;
    let (mut mass, mut count) = (0.0, 0usize);
    for (&p, &m) in coms.iter().zip(masses) {
        if inside(p) {
            mass += m;
            count += 1;
        }
    }
    Ok(RegionMass {
        mass,
        count,
        total_count: coms.len(),
    })
}

/// Bulk density = (mass of the clumps whose centre of mass lies inside
/// `container`) / container volume.
///
/// Errors when no clump is inside: an empty cup means the fill failed or the
/// container is placed wrongly, and a density of 0 would be fitted as data.
pub fn bulk_density(
    coms: &[[f64; 3]],
    masses: &[f64],
    container: &Cylinder,
) -> Result<BulkDensity, MeasureError> {
    const WHAT: &str = "bulk density";
    container.validate(WHAT)?;
    let inside = sum_inside(WHAT, coms, masses, |p| container.contains(p))?;
    if inside.count == 0 {
        return Err(MeasureError::Empty {
            what: WHAT,
            detail: format!(
                "none of the {} clumps has its centre of mass inside the container \
                 (r = {} m, z in [{}, {}] m): the fill failed or the container is mis-placed",
                coms.len(),
                container.radius,
                container.z_min,
                container.z_max
            ),
        });
    }
    let volume = container.volume();
    Ok(BulkDensity {
        value: inside.mass / volume,
        count: inside.count,
        mass: inside.mass,
        volume,
    })
}

/// Mass of the clumps whose centre of mass lies in `region` (e.g. the mass
/// remaining on the chute). An empty region is a valid answer (0 kg): a chute
/// can run clean.
pub fn mass_in_region(
    coms: &[[f64; 3]],
    masses: &[f64],
    region: &OrientedBox,
) -> Result<RegionMass, MeasureError> {
    const WHAT: &str = "mass in region";
    region.validate(WHAT)?;
    sum_inside(WHAT, coms, masses, |p| region.contains(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default small cup: 95 mm diameter x 8.49 mm, whose volume is the
    /// measured 6.01715e-5 m³ to 0.1 % (`docs/rigs.md`, "Bulk density cup").
    fn cup() -> Cylinder {
        Cylinder {
            centre: [0.0, 0.0],
            radius: 0.0475,
            z_min: -0.00849,
            z_max: 0.0,
        }
    }

    #[test]
    fn cup_volume_matches_measured_volume() {
        assert!((cup().volume() / 6.01715e-5 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn bulk_density_counts_only_clumps_inside() {
        // A lattice of clumps filling a box larger than the cup: the count
        // inside must be the lattice points inside the cylinder, and the
        // density the counted mass over the cylinder volume.
        let c = cup();
        let h = 0.002;
        let m = 5.29e-5;
        let mut coms = Vec::new();
        for i in -30..=30 {
            for j in -30..=30 {
                for k in -8..=3 {
                    coms.push([i as f64 * h, j as f64 * h, k as f64 * h + 0.0005]);
                }
            }
        }
        let masses = vec![m; coms.len()];
        let bd = bulk_density(&coms, &masses, &c).unwrap();
        let expected = coms
            .iter()
            .filter(|p| p[0].hypot(p[1]) <= 0.0475 && p[2] >= -0.00849 && p[2] <= 0.0);
        let n = expected.count();
        assert_eq!(bd.count, n);
        assert!(n > 0 && n < coms.len());
        assert!((bd.mass - n as f64 * m).abs() < 1e-15 * n as f64);
        assert!((bd.value - n as f64 * m / c.volume()).abs() < 1e-9 * bd.value);
        // A lattice of spacing h holds one clump per h³, so the density is
        // m/h³ up to the boundary: 4 layers (z = -7.5 … -1.5 mm) stand for the
        // 8.49 mm depth (-5.8 %) and the rim circle cuts lattice cells (a few
        // %): within 10 %.
        let ideal = m / (h * h * h);
        assert!(
            (bd.value / ideal - 1.0).abs() < 0.10,
            "{} vs {}",
            bd.value,
            ideal
        );
    }

    #[test]
    fn bulk_density_of_an_empty_cup_is_an_error() {
        let e = bulk_density(&[[1.0, 0.0, 0.0]], &[1.0], &cup()).unwrap_err();
        assert!(e.to_string().contains("fill failed"), "{e}");
    }

    #[test]
    fn bad_inputs_are_rejected_with_their_index() {
        let e = bulk_density(&[[0.0; 3], [0.0; 3]], &[1.0], &cup()).unwrap_err();
        assert!(matches!(
            e,
            MeasureError::LengthMismatch {
                left: 2,
                right: 1,
                ..
            }
        ));
        let e = bulk_density(&[[0.0; 3], [f64::NAN, 0.0, 0.0]], &[1.0, 1.0], &cup()).unwrap_err();
        assert!(
            matches!(e, MeasureError::InvalidValue { index: 1, .. }),
            "{e}"
        );
        let e = bulk_density(&[[0.0; 3]], &[-1.0], &cup()).unwrap_err();
        assert!(
            matches!(
                e,
                MeasureError::InvalidValue {
                    field: "masses",
                    ..
                }
            ),
            "{e}"
        );
        let mut bad = cup();
        bad.z_max = bad.z_min;
        assert!(bulk_density(&[[0.0; 3]], &[1.0], &bad).is_err());
    }

    #[test]
    fn inclined_box_selects_clumps_on_the_chute() {
        // Chute at 37°, 300 mm long, 120 mm wide, 20 mm deep region above it.
        let b = OrientedBox::inclined_about_y([0.0, 0.0, 0.0], [0.15, 0.06, 0.01], 37.0);
        let (s, c) = 37f64.to_radians().sin_cos();
        // Points along the chute axis (descending to +x) are inside ...
        let on = |t: f64, n: f64| [t * c + n * s, 0.0, -t * s + n * c];
        let coms = vec![
            on(0.1, 0.005),
            on(-0.14, 0.0),
            on(0.16, 0.0),
            on(0.0, 0.012),
            [0.1, 0.0, 0.0],
        ];
        let masses = vec![1.0, 2.0, 4.0, 8.0, 16.0];
        let r = mass_in_region(&coms, &masses, &b).unwrap();
        // ... except beyond the ends (0.16 > 0.15), above the depth (0.012 >
        // 0.01), and a point 0.1 m along x at the chute's top level, which is
        // 60 mm above the inclined chute surface.
        assert_eq!(r.count, 2);
        assert_eq!(r.mass, 3.0);
        assert_eq!(r.total_count, 5);
        assert!((b.volume() - 0.3 * 0.12 * 0.02).abs() < 1e-15);
    }

    #[test]
    fn skewed_box_axes_are_rejected() {
        let mut b = OrientedBox::aligned([0.0; 3], [1.0; 3]);
        b.axes[1] = [1.0, 0.0, 0.0];
        let e = mass_in_region(&[[0.5; 3]], &[1.0], &b).unwrap_err();
        assert!(e.to_string().contains("orthonormal"), "{e}");
        let r = mass_in_region(
            &[[0.5; 3]],
            &[1.0],
            &OrientedBox::aligned([0.0; 3], [1.0; 3]),
        )
        .unwrap();
        assert_eq!(r.count, 1);
    }
}
