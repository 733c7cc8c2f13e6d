//! Inclined plane: the dry onset is atan(μ_pw,s), adhesion raises it, and a
//! re-run is bitwise identical.

mod common;

use demflow_engine_api::MaterialState;
use serde_json::json;

fn onset(mu: f64, ed_a: f64, state: MaterialState) -> f64 {
    let p = common::params(&[("mu_pw_s", mu), ("ed_a", ed_a)]);
    let a = common::run("inclined_plane", json!({"preset": "quick"}), &p, state).responses["sliding_angle"];
    eprintln!("μ_pw,s {mu}, ED_a {ed_a}, {state:?}: onset {a:.2}°");
    a
}

#[test]
fn dry_onset_is_the_friction_angle_and_adhesion_raises_it() {
    // A rigid clump on a plane slides when tan θ = μ. The quick tilt rate
    // (3.6 °/s) delays the detected onset by the time the displacement
    // needs to grow past the 10 µm start tolerance, t ≈ (6·1e-5 /
    // (g·ω(cosθ + μ sinθ)))^(1/3) ≈ 0.04 s ≈ 0.15°; the pre-slip of the
    // tangential spring (μ m g cosθ / k_t ~ 1 µm) is far below it. So
    // within 1° (the acceptance bound) with a wide margin.
    let mu: f64 = 0.47;
    let dry = onset(mu, 0.0, MaterialState::Dry);
    let expected = mu.atan().to_degrees();
    assert!(
        (dry - expected).abs() < 1.0,
        "dry onset {dry:.2}°, atan(μ) = {expected:.2}°"
    );
    // SJKR adhesion pulls the clump into the plate: the elastic normal
    // force, and with it the Coulomb limit, grows by ED·A at a fixed weight.
    // At 8 kJ/m³ (inside the stage-4 range) the adhesive pull is a sizeable
    // fraction of the clump's weight, so the onset moves by degrees, not by
    // the fraction of a degree the tilt-rate lag could explain.
    let moist = onset(mu, 8_000.0, MaterialState::Moist);
    assert!(
        moist > dry + 2.0,
        "adhesion 8 kJ/m³: {moist:.2}° vs dry {dry:.2}°"
    );
    // Dry material ignores ED_a entirely.
    assert_eq!(onset(mu, 8_000.0, MaterialState::Dry), dry);
}

#[test]
fn onset_follows_the_wall_friction() {
    let low = onset(0.3, 0.0, MaterialState::Dry);
    assert!((low - 0.3f64.atan().to_degrees()).abs() < 1.0, "{low}");
}
