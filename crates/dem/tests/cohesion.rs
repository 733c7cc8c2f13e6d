//! SJKR adhesion: the adhesive force on a sphere pressed onto a wall equals
//! ED·A with A = π(2Rδ − δ²) (contact-model.md), and the pair cohesion force
//! equals ED·π a² with a² from the overlap.
//!
//! The sphere is at rest at a prescribed overlap; the wall load is computed
//! once with ED and once without, so the difference is the cohesive force
//! alone. The only rounding is that of a few flops: tolerance 1e-9 relative.

mod common;
use common::*;
use demflow_dem::*;

#[test]
fn wall_adhesion_equals_ed_times_area() {
    let r = 1.5e-3;
    let delta = 2e-5;
    let ed = 15_000.0;
    let force = |ed: f64| {
        let (mut w, m) = world(1e-5, Vec3::zeros(), inter(0.5, 0.5, 0.0, ed));
        let wall = w
            .add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
            .unwrap();
        let t = w.add_template(ClumpTemplate::sphere(r), RHO, m).unwrap();
        w.add_body(
            t,
            Vec3::new(0.0, 0.0, r - delta),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
        w.refresh_forces().unwrap();
        w.wall_load(wall).unwrap().force.z
    };
    let adhesion = force(ed) - force(0.0);
    let area = std::f64::consts::PI * (2.0 * r * delta - delta * delta);
    // The wall is pulled up towards the sphere by ED·A (the sphere is pulled down).
    assert!(
        (adhesion - ed * area).abs() < 1e-9 * ed * area,
        "adhesion {adhesion} N, ED·A = {}",
        ed * area
    );
}

#[test]
fn pair_cohesion_equals_ed_times_contact_area() {
    let (ri, rj) = (1.5e-3, 0.5e-3);
    let dist = ri + rj - 3e-5;
    let ed = 118_000.0;
    let force = |ed: f64| {
        let (mut w, m) = world(1e-5, Vec3::zeros(), inter(0.5, 0.5, 0.0, ed));
        let a = w.add_template(ClumpTemplate::sphere(ri), RHO, m).unwrap();
        let b = w.add_template(ClumpTemplate::sphere(rj), RHO, m).unwrap();
        w.add_body(
            a,
            Vec3::zeros(),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
        w.add_body(
            b,
            Vec3::new(dist, 0.0, 0.0),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
        w.refresh_forces().unwrap();
        w.body_forces().next().unwrap().0.x
    };
    let coh = force(ed) - force(0.0);
    let a2 =
        ((ri + rj).powi(2) - dist * dist) * (dist * dist - (ri - rj).powi(2)) / (4.0 * dist * dist);
    let expect = ed * std::f64::consts::PI * a2;
    // The first sphere (at the origin) is pulled towards +x by the cohesion.
    assert!(
        (coh - expect).abs() < 1e-9 * expect,
        "cohesion {coh} N, ED·πa² = {expect}"
    );
}
