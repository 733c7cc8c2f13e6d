//! Rigid clumps of spheres ("multisphere" bodies) and their mass properties.
//!
//! contact-model.md, "Clumps (multisphere)": mass, centre of mass and inertia
//! come from the union of the spheres. Where no two spheres overlap (touching
//! is allowed, as in the campaign's 1.5 mm + 0.5 mm clump) the union is the sum
//! of the spheres and the result is exact; otherwise a fine regular grid over
//! the bounding box integrates the union (the deterministic counterpart of
//! LIGGGHTS's Monte-Carlo integration). The body frame is the principal frame.

use nalgebra::SymmetricEigen;
use serde::{Deserialize, Serialize};

use crate::error::DemError;
use crate::math::{Mat3, Quat, Vec3, mat_to_quat};

/// Index of a clump template in the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TemplateId(pub u32);

/// One sphere of a clump template, in the template's own frame (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TemplateSphere {
    /// Centre in the template frame.
    pub center: Vec3,
    /// Radius.
    pub radius: f64,
}

/// The shape of a body: one or more rigidly joined spheres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClumpTemplate {
    /// A name for messages and output.
    pub name: String,
    /// The spheres, in any frame (the centre of mass is found automatically).
    pub spheres: Vec<TemplateSphere>,
}

impl ClumpTemplate {
    /// A single sphere of radius `radius`.
    pub fn sphere(radius: f64) -> ClumpTemplate {
        ClumpTemplate {
            name: format!("sphere r={radius}"),
            spheres: vec![TemplateSphere {
                center: Vec3::zeros(),
                radius,
            }],
        }
    }

    /// Two spheres on the x axis: `r1` at the origin and `r2` at distance `distance`.
    pub fn two_sphere(r1: f64, r2: f64, distance: f64) -> ClumpTemplate {
        ClumpTemplate {
            name: format!("clump {r1}+{r2}@{distance}"),
            spheres: vec![
                TemplateSphere {
                    center: Vec3::zeros(),
                    radius: r1,
                },
                TemplateSphere {
                    center: Vec3::new(distance, 0.0, 0.0),
                    radius: r2,
                },
            ],
        }
    }

    /// The campaign's iron-ore particle (framework.md, box 4): radius 1.5 mm at
    /// the origin and 0.5 mm at 2 mm along x, touching, 4 mm long.
    pub fn iron_ore() -> ClumpTemplate {
        let mut t = ClumpTemplate::two_sphere(1.5e-3, 0.5e-3, 2.0e-3);
        t.name = "iron-ore two-sphere clump".into();
        t
    }

    /// Checks radii and finiteness.
    pub fn validate(&self) -> Result<(), DemError> {
        if self.spheres.is_empty() {
            return Err(DemError::InvalidTemplate(format!(
                "'{}' has no spheres",
                self.name
            )));
        }
        for (k, s) in self.spheres.iter().enumerate() {
            if !(s.radius > 0.0 && s.radius.is_finite() && s.center.iter().all(|c| c.is_finite())) {
                return Err(DemError::InvalidTemplate(format!(
                    "'{}' sphere {k}: radius {} and centre must be finite, radius > 0",
                    self.name, s.radius
                )));
            }
        }
        Ok(())
    }

    /// True when no two spheres overlap (touching within 1e-9 relative counts as not overlapping).
    pub fn spheres_disjoint(&self) -> bool {
        for (a, sa) in self.spheres.iter().enumerate() {
            for sb in &self.spheres[a + 1..] {
                let d = (sa.center - sb.center).norm();
                if d < (sa.radius + sb.radius) * (1.0 - 1e-9) {
                    return false;
                }
            }
        }
        true
    }

    /// Mass properties at density `density` (kg/m³).
    pub fn mass_properties(&self, density: f64) -> Result<MassProperties, DemError> {
        self.validate()?;
        if !(density > 0.0 && density.is_finite()) {
            return Err(DemError::InvalidTemplate(format!(
                "'{}': density {density} must be > 0",
                self.name
            )));
        }
        let (volume, com, inertia_unit, exact) = if self.spheres_disjoint() {
            exact_union(&self.spheres)
        } else {
            grid_union(&self.spheres, 160)
        };
        let mass = density * volume;
        let inertia = inertia_unit * density;
        let eig = SymmetricEigen::new(inertia);
        // Order principal moments ascending so the frame is reproducible.
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let mut axes = Mat3::zeros();
        let mut moments = Vec3::zeros();
        for (col, &k) in idx.iter().enumerate() {
            moments[col] = eig.eigenvalues[k].max(0.0);
            axes.set_column(col, &eig.eigenvectors.column(k));
        }
        if axes.determinant() < 0.0 {
            let c = -axes.column(2);
            axes.set_column(2, &c);
        }
        Ok(MassProperties {
            volume,
            mass,
            com,
            inertia,
            principal_moments: moments,
            principal_axes: axes,
            exact,
        })
    }
}

/// Mass properties of a clump template.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MassProperties {
    /// Volume of the union of spheres (m³).
    pub volume: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the template frame.
    pub com: Vec3,
    /// Inertia tensor about the centre of mass, template axes (kg m²).
    pub inertia: Mat3,
    /// Principal moments, ascending.
    pub principal_moments: Vec3,
    /// Principal axes as columns (template frame); a proper rotation.
    pub principal_axes: Mat3,
    /// True when computed exactly (no overlapping spheres).
    pub exact: bool,
}

/// Exact properties of disjoint spheres: Σ (2/5 m r² 1 + parallel axis term), per unit density.
fn exact_union(spheres: &[TemplateSphere]) -> (f64, Vec3, Mat3, bool) {
    let vols: Vec<f64> = spheres
        .iter()
        .map(|s| 4.0 / 3.0 * std::f64::consts::PI * s.radius.powi(3))
        .collect();
    let volume: f64 = vols.iter().sum();
    let com = spheres
        .iter()
        .zip(&vols)
        .fold(Vec3::zeros(), |acc, (s, v)| acc + s.center * *v)
        / volume;
    let mut inertia = Mat3::zeros();
    for (s, v) in spheres.iter().zip(&vols) {
        let d = s.center - com;
        inertia += Mat3::identity() * (0.4 * v * s.radius * s.radius);
        inertia += (Mat3::identity() * d.norm_squared() - d * d.transpose()) * *v;
    }
    (volume, com, inertia, true)
}

/// Grid integration of the union: `n`³ cell midpoints over the bounding box,
/// each counted once if inside any sphere. I = (V_box/N) Σ (|d|² 1 − d⊗d)
/// about the centre of mass, as contact-model.md writes for LIGGGHTS's
/// Monte-Carlo estimate (per unit density).
fn grid_union(spheres: &[TemplateSphere], n: usize) -> (f64, Vec3, Mat3, bool) {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for s in spheres {
        lo = lo.inf(&(s.center - Vec3::repeat(s.radius)));
        hi = hi.sup(&(s.center + Vec3::repeat(s.radius)));
    }
    let h = (hi - lo) / n as f64;
    let dv = h.x * h.y * h.z;
    let mut count = 0u64;
    let mut first = Vec3::zeros();
    let mut second = Mat3::zeros();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = lo
                    + Vec3::new(
                        (i as f64 + 0.5) * h.x,
                        (j as f64 + 0.5) * h.y,
                        (k as f64 + 0.5) * h.z,
                    );
                if spheres
                    .iter()
                    .any(|s| (p - s.center).norm_squared() <= s.radius * s.radius)
                {
                    count += 1;
                    first += p;
                    second += p * p.transpose();
                }
            }
        }
    }
    let volume = count as f64 * dv;
    let com = first / count as f64;
    // Σ d⊗d about the COM = Σ p⊗p − N com⊗com.
    let dd = (second - com * com.transpose() * count as f64) * dv;
    let inertia = Mat3::identity() * dd.trace() - dd;
    (volume, com, inertia, false)
}

/// A template prepared for simulation: spheres in the principal body frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct PreparedTemplate {
    pub template: ClumpTemplate,
    pub density: f64,
    pub material: u32,
    pub props: MassProperties,
    /// Sphere centres relative to the COM in the principal (body) frame.
    pub local: Vec<Vec3>,
    /// Sphere radii.
    pub radii: Vec<f64>,
    /// Rotation from the body (principal) frame to the template frame.
    pub body_to_template: Quat,
    /// Radius of the sphere about the COM that contains the whole clump.
    pub bounding_radius: f64,
}

impl PreparedTemplate {
    pub fn new(
        template: ClumpTemplate,
        density: f64,
        material: u32,
    ) -> Result<PreparedTemplate, DemError> {
        let props = template.mass_properties(density)?;
        let axes = props.principal_axes;
        let local: Vec<Vec3> = template
            .spheres
            .iter()
            .map(|s| axes.transpose() * (s.center - props.com))
            .collect();
        let radii: Vec<f64> = template.spheres.iter().map(|s| s.radius).collect();
        let bounding_radius = local
            .iter()
            .zip(&radii)
            .map(|(c, r)| c.norm() + r)
            .fold(0.0, f64::max);
        Ok(PreparedTemplate {
            body_to_template: mat_to_quat(&axes),
            template,
            density,
            material,
            props,
            local,
            radii,
            bounding_radius,
        })
    }
}
