//! A two-sphere clump on an inclined plate stays at rest below atan(μ_pw,s)
//! and slides above it: the onset lies within ±0.5° of atan(μ).
//!
//! The plate is a triangle mesh; the incline is produced by turning gravity
//! slowly (over 0.2 s) to the test angle, which is equivalent to tilting the
//! plate and avoids an impulsive start. Rolling friction 1.0 keeps the clump
//! from rolling, as in the printed LIGGGHTS inclined-plane file. Just above
//! the friction angle the sliding acceleration is g(sinθ − μcosθ) ≈ 0.09 m/s²,
//! so the clump moves ~0.4 mm in the 0.1 s hold; at rest it moves only by
//! the elastic creep of its tangential springs (≪ 0.05 mm).

mod common;
use common::*;
use demflow_dem::*;

fn slide_distance(mu: f64, angle_deg: f64) -> f64 {
    let g = 9.81;
    let (mut w, m) = world(1e-5, Vec3::new(0.0, 0.0, -g), inter(0.5, mu, 1.0, 0.0));
    w.add_wall(Wall::mesh(
        "plate",
        mesh::rectangle(
            Vec3::new(-0.02, -0.02, 0.0),
            Vec3::new(0.04, 0.0, 0.0),
            Vec3::new(0.0, 0.04, 0.0),
            4,
            4,
        ),
        m,
    ))
    .unwrap();
    let t = w.add_template(ClumpTemplate::iron_ore(), RHO, m).unwrap();
    let b = w
        .add_body(
            t,
            Vec3::new(0.0, 0.0, 2e-3),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    // Settle flat.
    w.run_until_time(0.1).unwrap();
    let ramp = 0.2;
    let theta = angle_deg.to_radians();
    let t0 = w.time();
    let mut x_hold = None;
    loop {
        let s = ((w.time() - t0) / ramp).min(1.0);
        let a = theta * s;
        // Gravity tilted about y: the down-slope direction is +x.
        let cfg_g = Vec3::new(g * a.sin(), 0.0, -g * a.cos());
        w.set_gravity(cfg_g);
        w.step().unwrap();
        if s >= 1.0 && x_hold.is_none() {
            x_hold = Some(w.body(b).unwrap().position.x);
        }
        if w.time() - t0 > ramp + 0.1 {
            break;
        }
    }
    w.body(b).unwrap().position.x - x_hold.unwrap()
}

#[test]
fn clump_rests_below_and_slides_above_friction_angle() {
    let mu: f64 = 0.5;
    let phi = mu.atan().to_degrees();
    let below = slide_distance(mu, phi - 0.5);
    let above = slide_distance(mu, phi + 0.5);
    eprintln!("atan μ = {phi:.3}°: moved {below:e} m at −0.5°, {above:e} m at +0.5°");
    assert!(
        below.abs() < 5e-5,
        "at {:.2}° (below atan μ = {phi:.2}°) the clump moved {below} m",
        phi - 0.5
    );
    assert!(
        above > 2e-4,
        "at {:.2}° (above atan μ = {phi:.2}°) the clump moved only {above} m",
        phi + 0.5
    );
}
