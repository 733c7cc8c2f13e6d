//! A timestep above 0.2 × the Rayleigh time is refused with both the Rayleigh
//! and the Hertz time in the message.

mod common;

use common::ore_world;
use demflow_dem::*;

fn world(dt: f64) -> World {
    let (mut w, m) = ore_world(
        SimConfig {
            dt,
            ..SimConfig::default()
        },
        Interaction::default(),
    );
    let t = w
        .add_template(ClumpTemplate::iron_ore(), 3609.0, m)
        .unwrap();
    w.add_body(
        t,
        Vec3::zeros(),
        World::IDENTITY,
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::zeros(),
    )
    .unwrap();
    w
}

#[test]
fn rayleigh_time_of_the_campaign_particle() {
    // t_R = π r sqrt(ρ/G)/(0.1631ν + 0.8766) with the 0.5 mm sphere, G = E/(2(1+ν)).
    let g: f64 = 1e7 / (2.0 * 1.24);
    let tr = std::f64::consts::PI * 0.5e-3 * (3609.0f64 / g).sqrt() / (0.1631 * 0.24 + 0.8766);
    let rep = world(1e-5).check_timestep().unwrap();
    assert!((rep.rayleigh - tr).abs() < 1e-12 * tr);
    assert!(rep.hertz.is_finite() && rep.hertz > 0.0);
}

#[test]
fn timestep_above_limit_is_refused_with_both_times() {
    let mut w = world(2e-5);
    let err = w.step().unwrap_err();
    let rep = w.timestep_report().unwrap();
    let msg = err.to_string();
    assert!(matches!(err, DemError::TimestepTooLarge { .. }), "{msg}");
    assert!(
        msg.contains(&format!("{:e}", rep.rayleigh)),
        "no Rayleigh time in: {msg}"
    );
    assert!(
        msg.contains(&format!("{:e}", rep.hertz)),
        "no Hertz time in: {msg}"
    );
}
