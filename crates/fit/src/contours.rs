//! How far apart two target contours are at a point, and how well the fit
//! knows it.
//!
//! Two responses pin a pair of unknowns through the Jacobian J whose rows
//! are the gradients g₁, g₂ of the fitted surfaces. Its determinant is
//! det J = g₁ × g₂ = |g₁||g₂| sin θ, with θ the angle between the target
//! contours; every linearised uncertainty of the pair carries 1/det J
//! (J⁻¹ = adj J / det J). The gradients are linear in the surface
//! coefficients, g = D c with D = ∂φ/∂x, so their covariance is D Cov Dᵀ
//! (the two surfaces are fitted to independent runs: independent), and the
//! delta method gives the standard errors of det J and of θ. Both serve one
//! question: can the fit rule out parallel contours, and how large could
//! det J be at most given what the runs show?

use serde::{Deserialize, Serialize};

use crate::stats;
use crate::surface::Surface2;

/// Contour geometry of two surfaces at a point (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContourGeometry {
    /// `gradients[i]` = ∇s_i at the point (the Jacobian's rows).
    pub gradients: [[f64; 2]; 2],
    /// |∇s_i|.
    pub gradient_norms: [f64; 2],
    /// det J = g₁ × g₂ (signed).
    pub det: f64,
    /// Its standard error.
    pub det_se: f64,
    /// Angle between the contours, folded into [0°, 90°].
    pub angle_deg: f64,
    /// Its standard error (∞ when a gradient vanishes).
    pub angle_se_deg: f64,
    /// Student-t factor t_{0.975, ν} of the surfaces' noise dof (the
    /// smaller of the two; ∞ without dof).
    pub t975: f64,
}

impl ContourGeometry {
    /// The largest |det J| the fit supports (one-sided 97.5 %):
    /// |det J| + t·se(det J).
    pub fn det_hi(&self) -> f64 {
        self.det.abs() + self.t975 * self.det_se
    }

    /// The largest sin θ the fit supports: det_hi / (|g₁||g₂|), at most 1.
    pub fn sin_angle_hi(&self) -> f64 {
        let n = self.gradient_norms[0] * self.gradient_norms[1];
        if n > 0.0 {
            (self.det_hi() / n).min(1.0)
        } else {
            1.0
        }
    }

    /// The angle's 95 % interval reaches 0°: the runs cannot tell the
    /// contours from parallel ones, so linearised sensitivities (1/det J)
    /// have no bound the data support.
    pub fn parallel_not_excluded(&self) -> bool {
        !(self.angle_deg > self.t975 * self.angle_se_deg)
    }
}

/// Covariance of the gradient of `s` at `x`: D Cov Dᵀ.
fn gradient_cov(s: &Surface2, x: [f64; 2]) -> [[f64; 2]; 2] {
    // ∂φ/∂x₁ and ∂φ/∂x₂ of φ = [1, x₁, x₂, x₁², x₂², x₁x₂].
    let d = [
        [0.0, 1.0, 0.0, 2.0 * x[0], 0.0, x[1]],
        [0.0, 0.0, 1.0, 0.0, 2.0 * x[1], x[0]],
    ];
    let mut out = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            out[a][b] = (0..6)
                .map(|i| {
                    (0..6)
                        .map(|j| d[a][i] * s.covariance[i][j] * d[b][j])
                        .sum::<f64>()
                })
                .sum();
        }
    }
    out
}

fn quad2(m: &[[f64; 2]; 2], v: [f64; 2]) -> f64 {
    v[0] * (m[0][0] * v[0] + m[0][1] * v[1]) + v[1] * (m[1][0] * v[0] + m[1][1] * v[1])
}

/// The contour geometry of `s1`, `s2` at `x`. The surfaces' covariances
/// must carry the noise estimate to use (`sequential::with_noise_surface`).
pub fn contour_geometry(s1: &Surface2, s2: &Surface2, x: [f64; 2]) -> ContourGeometry {
    let g = [s1.gradient(x), s2.gradient(x)];
    let c = [gradient_cov(s1, x), gradient_cov(s2, x)];
    let n = [g[0][0].hypot(g[0][1]), g[1][0].hypot(g[1][1])];
    let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
    // ∂det/∂g₁ = (g₂y, −g₂x), ∂det/∂g₂ = (−g₁y, g₁x).
    let det_var = quad2(&c[0], [g[1][1], -g[1][0]]) + quad2(&c[1], [-g[0][1], g[0][0]]);
    let (angle, angle_se) = if n[0] > 0.0 && n[1] > 0.0 {
        let cos = ((g[0][0] * g[1][0] + g[0][1] * g[1][1]) / (n[0] * n[1]))
            .abs()
            .min(1.0);
        // Direction α = atan2(g_y, g_x) of each gradient: ∂α/∂g = (−g_y, g_x)/|g|².
        let var = (0..2)
            .map(|i| quad2(&c[i], [-g[i][1] / (n[i] * n[i]), g[i][0] / (n[i] * n[i])]))
            .sum::<f64>();
        (cos.acos().to_degrees(), var.max(0.0).sqrt().to_degrees())
    } else {
        (0.0, f64::INFINITY)
    };
    let dof = s1.dof.min(s2.dof);
    ContourGeometry {
        gradients: g,
        gradient_norms: n,
        det,
        det_se: det_var.max(0.0).sqrt(),
        angle_deg: angle,
        angle_se_deg: angle_se,
        t975: if dof == 0 {
            f64::INFINITY
        } else {
            stats::t_quantile(0.975, dof as f64)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane_data(theta_deg: f64, noise: &[f64]) -> Vec<Surface2> {
        let pts: Vec<[f64; 2]> = crate::central_composite([0.0, 0.0], [1.0, 1.0], None);
        let t = theta_deg.to_radians();
        [(1.0, 0.0), (t.cos(), t.sin())]
            .iter()
            .map(|(a, b)| {
                let y: Vec<f64> = pts
                    .iter()
                    .enumerate()
                    .map(|(i, p)| 10.0 * (a * p[0] + b * p[1]) + noise[i % noise.len()])
                    .collect();
                crate::fit_surface2(&pts, &y).unwrap()
            })
            .collect()
    }

    #[test]
    fn angle_and_det_of_planes() {
        // Exact planes 30° apart, tiny residuals: angle 30°, det = 100 sin 30°.
        let s = plane_data(30.0, &[1e-6, -1e-6, 2e-6]);
        let g = contour_geometry(&s[0], &s[1], [0.5, 0.5]);
        assert!((g.angle_deg - 30.0).abs() < 1e-3, "{g:?}");
        assert!((g.det - 50.0).abs() < 1e-3, "{g:?}");
        assert!(!g.parallel_not_excluded());
        assert!(g.sin_angle_hi() >= 0.5 - 1e-9);
    }

    #[test]
    fn noisy_near_parallel_contours_are_not_told_from_parallel() {
        // 1° apart with unit noise on 10-per-unit slopes: the gradients'
        // directions are uncertain by several degrees.
        let s = plane_data(1.0, &[1.0, -0.7, 0.3, -1.2, 0.9]);
        let g = contour_geometry(&s[0], &s[1], [0.5, 0.5]);
        assert!(g.angle_se_deg > 1.0, "{g:?}");
        assert!(g.parallel_not_excluded(), "{g:?}");
    }
}
