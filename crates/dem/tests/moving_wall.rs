//! The wall's velocity at the contact point enters the tangential force: a
//! sphere at rest dropped on a belt (a plate moving at v_b) is dragged until it
//! rolls without slipping. Angular momentum about the contact line is
//! conserved (friction acts through it), m R v_c + I ω = 0, and rolling
//! without slip v_c − R ω = v_b then gives v_c = v_b / (1 + m R²/I) = (2/7) v_b.
//! The contact lever R − δ/2 instead of R changes this by ~δ/R ≈ 1e-3; 1 %.

mod common;

use common::ore_world;
use demflow_dem::*;

#[test]
fn belt_drags_sphere_to_two_sevenths_of_its_speed() {
    let r = 1.5e-3;
    let vb = 0.05;
    let (mut w, m) = ore_world(
        SimConfig::default(),
        Interaction {
            restitution: 0.5,
            friction: 0.5,
            rolling_friction: 0.0,
            cohesion_energy_density: 0.0,
        },
    );
    let belt = mesh::rectangle(
        Vec3::new(-0.05, -0.01, 0.0),
        Vec3::new(0.1, 0.0, 0.0),
        Vec3::new(0.0, 0.02, 0.0),
        10,
        2,
    );
    w.add_wall(Wall::mesh("belt", belt, m).with_motion(WallMotion::Linear {
        velocity: Vec3::new(vb, 0.0, 0.0),
    }))
    .unwrap();
    let t = w.add_template(ClumpTemplate::sphere(r), 3609.0, m).unwrap();
    let b = w
        .add_body(
            t,
            Vec3::new(0.0, 0.0, r),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    w.run_until_time(0.1).unwrap();
    let v = w.body(b).unwrap().velocity.x;
    assert!(
        (v - 2.0 / 7.0 * vb).abs() < 0.01 * 2.0 / 7.0 * vb,
        "sphere speed {v}, expected {}",
        2.0 / 7.0 * vb
    );
}

#[test]
fn rotating_plate_carries_a_resting_clump() {
    // A clump resting on a plate rotating slowly about the vertical axis
    // through the origin is carried around with it (no slip at 0.1 rad/s).
    let (mut w, m) = ore_world(
        SimConfig::default(),
        Interaction {
            restitution: 0.5,
            friction: 0.8,
            rolling_friction: 0.5,
            cohesion_energy_density: 0.0,
        },
    );
    let period = 2.0 * std::f64::consts::PI / 0.1;
    w.add_wall(
        Wall::mesh("disc", mesh::disc(Vec3::zeros(), 0.05, 32), m).with_motion(
            WallMotion::Rotate {
                origin: Vec3::zeros(),
                axis: Vec3::z(),
                period,
            },
        ),
    )
    .unwrap();
    let t = w
        .add_template(ClumpTemplate::iron_ore(), 3609.0, m)
        .unwrap();
    let b = w
        .add_body(
            t,
            Vec3::new(0.02, 0.0, 1.6e-3),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    w.run_until_time(0.5).unwrap();
    let p = w.body(b).unwrap().position;
    let angle = p.y.atan2(p.x);
    // The clump starts at rest and is accelerated within milliseconds, so after
    // 0.5 s it has turned by ≈ 0.05 rad; allow 10 % for the spin-up.
    assert!(
        (angle - 0.05).abs() < 0.005,
        "clump turned by {angle} rad, plate by 0.05 rad"
    );
}
