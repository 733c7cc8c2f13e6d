//! Mass properties of the campaign's clump (framework.md, box 4): 1.5 mm and
//! 0.5 mm spheres with centres 2 mm apart, touching, at 3609 kg/m³.
//!
//! Analytic: V = 4/3 π (r1³ + r2³), COM on the axis at d V2/V, and about the
//! COM I_axis = Σ 2/5 m_k r_k², I_perp = Σ (2/5 m_k r_k² + m_k x_k²). The
//! spheres do not overlap, so the engine's result must be exact to rounding.

mod common;

use common::ore_world;
use demflow_dem::*;

#[test]
fn iron_ore_clump_mass_and_inertia_are_analytic() {
    let rho = 3609.0;
    let p = ClumpTemplate::iron_ore().mass_properties(rho).unwrap();
    let pi = std::f64::consts::PI;
    let (r1, r2, d) = (1.5e-3f64, 0.5e-3f64, 2e-3);
    let (m1, m2) = (
        rho * 4.0 / 3.0 * pi * r1.powi(3),
        rho * 4.0 / 3.0 * pi * r2.powi(3),
    );
    let m = m1 + m2;
    let xc = d * m2 / m;
    let i_axis = 0.4 * m1 * r1 * r1 + 0.4 * m2 * r2 * r2;
    let i_perp = i_axis + m1 * xc * xc + m2 * (d - xc).powi(2);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(p.exact);
    assert!(rel(p.mass, m) < 1e-12, "mass {} vs {m}", p.mass);
    // framework.md: one clump weighs 5.29e-5 kg.
    assert!((p.mass - 5.29e-5).abs() < 0.005e-5, "mass {} kg", p.mass);
    assert!(rel(p.com.x, xc) < 1e-12 && p.com.y.abs() < 1e-18 && p.com.z.abs() < 1e-18);
    assert!(
        rel(p.principal_moments.x, i_axis) < 1e-9,
        "{} vs {i_axis}",
        p.principal_moments.x
    );
    assert!(rel(p.principal_moments.y, i_perp) < 1e-9 && rel(p.principal_moments.z, i_perp) < 1e-9);
    // The smallest moment belongs to the clump axis (x).
    assert!(p.principal_axes.column(0).x.abs() > 1.0 - 1e-9);
}

#[test]
fn overlapping_spheres_use_grid_integration() {
    // Two equal spheres overlapping by half a radius: the union's volume is
    // 2 V_sphere − V_lens with V_lens = π (4r + d)(2r − d)² / 12. A 160³ grid
    // over the bounding box resolves it to ~0.1 %; allow 0.5 %.
    let r = 1e-3;
    let d = 1.5e-3;
    let t = ClumpTemplate::two_sphere(r, r, d);
    let p = t.mass_properties(1000.0).unwrap();
    assert!(!p.exact);
    let pi = std::f64::consts::PI;
    let v = 2.0 * 4.0 / 3.0 * pi * r.powi(3) - pi * (4.0 * r + d) * (2.0 * r - d).powi(2) / 12.0;
    assert!(
        (p.volume - v).abs() / v < 5e-3,
        "volume {} vs {v}",
        p.volume
    );
    assert!((p.com.x - d / 2.0).abs() < 1e-3 * d, "com {}", p.com.x);
}

#[test]
fn clump_spheres_ignore_each_other_and_carry_clump_mass() {
    // A clump at rest in zero gravity stays at rest: its own two spheres touch
    // but must not push each other apart.
    let (mut w, m) = ore_world(
        SimConfig {
            gravity: Vec3::zeros(),
            ..SimConfig::default()
        },
        Interaction::default(),
    );
    let t = w
        .add_template(ClumpTemplate::two_sphere(1e-3, 1e-3, 1.5e-3), 3609.0, m)
        .unwrap();
    let b = w
        .add_body(
            t,
            Vec3::zeros(),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    for _ in 0..100 {
        w.step().unwrap();
    }
    assert_eq!(w.body(b).unwrap().velocity, Vec3::zeros());
}
