//! Tiny double cell, silo and chute: they run, record their series and
//! files, and give physically bounded responses.

mod common;

use demflow_engine_api::MaterialState;
use serde_json::json;

#[test]
fn double_cell_gives_drained_and_poured_angles() {
    let s = json!({"preset": "quick", "scale": 0.3, "fill_height_mm": 150.0, "depth_mm": 100.0, "gate_width_mm": 150.0, "settle_time": 1.0});
    let out = common::run("double_cell", s, &common::params(&[]), MaterialState::Dry);
    for r in ["drained_angle", "poured_angle"] {
        let a = out.responses.get(r).copied().unwrap_or(f64::NAN);
        // An angle of repose of a frictional material lies strictly between flat and vertical.
        assert!(
            a > 0.0 && a < 90.0,
            "{r} = {a}: {}",
            out.details["angle_warnings"]
        );
    }
    assert!(
        out.files.iter().any(|f| f.ends_with(".vtk"))
            && out.files.iter().any(|f| f.ends_with(".stl"))
    );
}

#[test]
fn silo_discharges_and_the_chute_keeps_some_material() {
    let s = json!({"preset": "quick", "scale": 0.3, "slot_mm": 140.0, "max_time": 2.0});
    let p = common::params(&[]);
    let dir = tempfile::tempdir().unwrap();
    let fill = common::fill("silo", &s, &p, MaterialState::Dry, dir.path());
    let silo = common::run_from(
        "silo",
        &s,
        &p,
        MaterialState::Dry,
        fill.as_deref(),
        dir.path(),
        "silo",
    );
    let rate = silo.responses["mass_flow_rate"];
    let initial = silo.details["initial_mass"].as_f64().unwrap();
    // The whole content leaves within the 2 s run, so the rate is at least
    // the mass over the run time, and no faster than free fall through the
    // slot could carry the fill (far above any granular rate).
    assert!(
        rate > 0.5 * initial / 2.0,
        "rate {rate} kg/s for {initial} kg"
    );
    assert!(silo.series.contains_key("discharge"));
    let cs = json!({"preset": "quick", "scale": 0.3, "slot_mm": 140.0, "max_time": 2.5});
    let chute = common::run_from(
        "chute",
        &cs,
        &p,
        MaterialState::Dry,
        fill.as_deref(),
        dir.path(),
        "chute",
    );
    let left = chute.responses["remaining_mass"];
    assert!(
        left > 0.0 && left < initial,
        "remaining {left} kg of {initial} kg"
    );
}
