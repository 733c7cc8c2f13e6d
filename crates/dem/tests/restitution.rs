//! Normal impacts: measured restitution equals the input e, and the contact
//! duration at e = 1 matches Hertz theory.
//!
//! The time step is 1e-7 s, ~4000 steps per contact, so the discretisation
//! error of the velocity-Verlet integration (O(Δt²)) is far below 0.1 % and the
//! contact duration is resolved to 0.03 %; the tolerances below (1 % on e,
//! 3 % on the duration) are the acceptance limits. With the damping of
//! contact-model.md (γ_n = −2 sqrt(5/6) β sqrt(S_n m*)) the measured e differs
//! from the input by ~1e-4 relative, so a sign or factor error in the damping
//! (which moves e by tens of %) cannot pass.

mod common;
use common::*;
use demflow_dem::*;

const R: f64 = 1.5e-3;
const V0: f64 = 1.0;
const DT: f64 = 1e-7;

/// A sphere hits a plane wall at V0; returns (e measured, contact time).
fn wall_impact(e: f64) -> (f64, f64) {
    let (mut w, m) = world(DT, Vec3::zeros(), inter(e, 0.0, 0.0, 0.0));
    w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
        .unwrap();
    let t = w.add_template(ClumpTemplate::sphere(R), RHO, m).unwrap();
    let b = w
        .add_body(
            t,
            Vec3::new(0.0, 0.0, R + 1e-6),
            World::IDENTITY,
            Vec3::new(0.0, 0.0, -V0),
            Vec3::zeros(),
        )
        .unwrap();
    let (mut t_in, mut t_out) = (None, None);
    for _ in 0..200_000 {
        w.step().unwrap();
        let p = w.body(b).unwrap();
        if t_in.is_none() && p.position.z < R {
            t_in = Some(w.time());
        }
        if t_in.is_some() && p.position.z >= R {
            t_out = Some(w.time());
            break;
        }
    }
    let v = w.body(b).unwrap().velocity.z;
    (v / V0, t_out.unwrap() - t_in.unwrap())
}

/// Two spheres approach at ±V0/2; returns (e measured, contact time).
fn pair_impact(e: f64) -> (f64, f64) {
    let (mut w, m) = world(DT, Vec3::zeros(), inter(e, 0.0, 0.0, 0.0));
    let t = w.add_template(ClumpTemplate::sphere(R), RHO, m).unwrap();
    let a = w
        .add_body(
            t,
            Vec3::new(-R - 1e-6, 0.0, 0.0),
            World::IDENTITY,
            Vec3::new(V0 / 2.0, 0.0, 0.0),
            Vec3::zeros(),
        )
        .unwrap();
    let b = w
        .add_body(
            t,
            Vec3::new(R + 1e-6, 0.0, 0.0),
            World::IDENTITY,
            Vec3::new(-V0 / 2.0, 0.0, 0.0),
            Vec3::zeros(),
        )
        .unwrap();
    let (mut t_in, mut t_out) = (None, None);
    for _ in 0..200_000 {
        w.step().unwrap();
        let d = w.body(b).unwrap().position.x - w.body(a).unwrap().position.x;
        if t_in.is_none() && d < 2.0 * R {
            t_in = Some(w.time());
        }
        if t_in.is_some() && d >= 2.0 * R {
            t_out = Some(w.time());
            break;
        }
    }
    let vrel = w.body(b).unwrap().velocity.x - w.body(a).unwrap().velocity.x;
    (vrel / V0, t_out.unwrap() - t_in.unwrap())
}

/// Hertz contact duration 2.87 (m*²/(R* E*² v))^(1/5).
fn hertz_time(meff: f64, reff: f64, v: f64) -> f64 {
    2.87 * (meff * meff / (reff * e_star() * e_star() * v)).powf(0.2)
}

#[test]
fn sphere_wall_restitution_matches_input() {
    for e in [0.3, 0.61, 0.9] {
        let (em, _) = wall_impact(e);
        eprintln!("wall e={e} measured {em}");
        assert!(
            (em - e).abs() / e < 0.01,
            "wall: input e = {e}, measured {em}"
        );
    }
}

#[test]
fn sphere_sphere_restitution_matches_input() {
    for e in [0.3, 0.61, 0.9] {
        let (em, _) = pair_impact(e);
        eprintln!("pair e={e} measured {em}");
        assert!(
            (em - e).abs() / e < 0.01,
            "pair: input e = {e}, measured {em}"
        );
    }
}

#[test]
fn contact_duration_matches_hertz_at_e_one() {
    let m = sphere_mass(R);
    let (e, tw) = wall_impact(1.0);
    assert!((e - 1.0).abs() < 1e-3, "elastic wall impact gave e = {e}");
    let th = hertz_time(m, R, V0);
    assert!(
        (tw - th).abs() / th < 0.03,
        "wall contact {tw} s vs Hertz {th} s"
    );
    let (e, tp) = pair_impact(1.0);
    assert!((e - 1.0).abs() < 1e-3, "elastic pair impact gave e = {e}");
    let th = hertz_time(m / 2.0, R / 2.0, V0);
    assert!(
        (tp - th).abs() / th < 0.03,
        "pair contact {tp} s vs Hertz {th} s"
    );
}
