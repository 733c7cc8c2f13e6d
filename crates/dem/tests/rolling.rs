//! CDT rolling friction: a sphere rolling on a flat wall decelerates at
//! a = μ_r g / (1 + I/(m R²)) = (5/7) μ_r g.
//!
//! Derivation: the rolling torque μ_r F_n R opposes ω, with F_n = m g the
//! elastic normal force at rest; with the rolling constraint the friction
//! force and the torque balance give (I/R + m R) a = −μ_r m g R. The lever
//! R − δ/2 of the tangential force differs from R by δ/(2R) ≈ 5e-4, and the
//! linear fit over 0.05 s of a uniformly decelerating motion is exact up to
//! the small vertical oscillation of the settling contact: 2 % is ample.

mod common;
use common::*;
use demflow_dem::*;

#[test]
fn cdt_rolling_deceleration_matches_analytic() {
    let r = 1.5e-3;
    let g = 9.81;
    let mu_r = 0.1;
    let (mut w, m) = world(1e-5, Vec3::new(0.0, 0.0, -g), inter(0.5, 0.5, mu_r, 0.0));
    w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
        .unwrap();
    let t = w.add_template(ClumpTemplate::sphere(r), RHO, m).unwrap();
    let mass = sphere_mass(r);
    // Start at the static overlap δ0 = (3 m g / (4 E* sqrt(R)))^(2/3).
    let d0 = (3.0 * mass * g / (4.0 * e_star() * r.sqrt())).powf(2.0 / 3.0);
    let b = w
        .add_body(
            t,
            Vec3::new(0.0, 0.0, r - d0),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    w.run_until_time(0.02).unwrap();
    let v0 = 0.1;
    let c = r - 0.5 * d0;
    w.set_body_velocity(b, Vec3::new(v0, 0.0, 0.0), Vec3::new(0.0, v0 / c, 0.0))
        .unwrap();
    let t0 = w.time();
    let (mut st, mut sv, mut stt, mut stv, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    while w.time() - t0 < 0.05 {
        w.step().unwrap();
        let tt = w.time() - t0;
        let v = w.body(b).unwrap().velocity.x;
        st += tt;
        sv += v;
        stt += tt * tt;
        stv += tt * v;
        n += 1.0;
    }
    let slope = (n * stv - st * sv) / (n * stt - st * st);
    let expect = -5.0 / 7.0 * mu_r * g;
    eprintln!("deceleration {slope} vs analytic {expect}");
    assert!(
        (slope - expect).abs() / expect.abs() < 0.02,
        "deceleration {slope} m/s², analytic {expect}"
    );
}
