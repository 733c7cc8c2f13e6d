//! Tiny double cell, silo and chute: they run, record their series and
//! files, and give physically bounded responses.

// Each test binary uses a part of the shared helpers.
#[allow(dead_code)]
mod common;
mod csv;

use demflow_engine_api::MaterialState;
use serde_json::json;

#[test]
fn double_cell_gives_drained_and_poured_angles() {
    let s = json!({"preset": "quick", "scale": 0.3, "fill_height_mm": 150.0, "depth_mm": 100.0, "gate_width_mm": 150.0, "settle_time": 1.0});
    let p = common::params(&[]);
    let dir = tempfile::tempdir().unwrap();
    let fill = common::fill("double_cell", &s, &p, MaterialState::Dry, dir.path());
    let out = common::run_from(
        "double_cell",
        &s,
        &p,
        MaterialState::Dry,
        fill.as_deref(),
        dir.path(),
        "run",
    );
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
    // The time series: every clump is in one of the two chambers (nothing
    // leaves the closed lower cell), so the two tracked masses add up to
    // the total at every sample, and the upper cell drains into the lower.
    // (This slab, 3.75 clumps deep, creeps on for seconds: no rest check.)
    let ts = csv::Series::read(
        &dir.path()
            .join("out-double_cell-run")
            .join(&out.series["time_series"]),
    );
    for r in 0..ts.rows.len() {
        let (u, l, m) = (
            ts.num(r, "upper_cell_mass_kg"),
            ts.num(r, "lower_cell_mass_kg"),
            ts.num(r, "mass_kg"),
        );
        assert!((u + l - m).abs() < 1e-9 * m, "row {r}: {u} + {l} ≠ {m}");
    }
    let (up, low) = (
        ts.column("upper_cell_mass_kg"),
        ts.column("lower_cell_mass_kg"),
    );
    let end = ts.last();
    assert!(
        low[0] == 0.0 && low[end] > 0.2 * up[0] && up[end] < up[0],
        "upper {} → {} kg, lower {} → {} kg",
        up[0],
        up[end],
        low[0],
        low[end]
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
    // The run ends once the silo is empty and nothing still falls from
    // the outlet (clumps in the air are removed below the kill plane), or
    // with what hangs up in it at rest: never with a stream in flight.
    let retained = silo.details["retained_in_silo_kg"].as_f64().unwrap();
    assert!(
        silo.details["drained_at"].is_number() && retained <= 0.02 * initial,
        "drained at {}, {retained} kg of {initial} kg retained",
        silo.details["drained_at"]
    );
    let left =
        silo.details["clumps"].as_f64().unwrap() * silo.details["clump_mass"].as_f64().unwrap();
    assert!(
        (left - retained).abs() <= 1e-9 * initial,
        "only retained clumps are left: {left} kg vs {retained} kg"
    );
    // The series starts with the full silo at the gate opening and records
    // its mass every `sample_every` (0.005 s in the quick preset).
    let ts = csv::Series::read(
        &dir.path()
            .join("out-silo-silo")
            .join(&silo.series["discharge"]),
    );
    assert_eq!(ts.num(0, "time_s"), 0.0);
    assert!((ts.num(0, "silo_mass_kg") - initial).abs() < 1e-12);
    let t = ts.column("time_s");
    let dt = silo.details["dt"].as_f64().unwrap();
    for w in t.windows(2) {
        assert!(w[1] - w[0] <= 0.005 + dt, "gap {} → {}", w[0], w[1]);
    }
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
    // The series' last chute mass is the response (same region, same state).
    let ts = csv::Series::read(
        &dir.path()
            .join("out-chute-chute")
            .join(&chute.series["discharge"]),
    );
    let on_chute = ts.num(ts.last(), "chute_mass_kg");
    assert!(
        (on_chute - left).abs() < 1e-12,
        "series {on_chute} kg, response {left} kg"
    );
}
