//! The time series every rig writes through `common::TimeSeries`: its
//! columns, its sampling, and that its numbers agree with the response
//! and with a force balance.

// Each test binary uses a part of the shared helpers.
#[allow(dead_code)]
mod common;
mod csv;

use demflow_engine_api::MaterialState;
use serde_json::json;

#[test]
fn bulk_density_series_tracks_the_cup_and_balances_its_weight() {
    // A 38 mm × 13 mm cup of ×2 clumps: ~60 clumps, seconds.
    let s = json!({"preset": "quick", "scale": 0.4, "settle_time": 0.15, "final_settle_time": 0.3, "blade_speed": 0.6});
    let dir = tempfile::tempdir().unwrap();
    let out = common::run_from(
        "bulk_density",
        &s,
        &common::params(&[]),
        MaterialState::Dry,
        None,
        dir.path(),
        "series",
    );
    let file = out.series.get("time_series").expect("a time_series entry");
    let ts = csv::Series::read(&dir.path().join("out-bulk_density-series").join(file));
    for c in [
        "time_s",
        "phase",
        "clumps",
        "mass_kg",
        "kinetic_energy_J",
        "cup_mass_kg",
    ] {
        ts.col(c);
    }
    // Every phase of the procedure is in the record, in order.
    let phases: Vec<&str> = (0..ts.rows.len()).map(|r| ts.text(r, "phase")).collect();
    let mut order = phases.clone();
    order.dedup();
    assert_eq!(order, ["pour", "settle", "scrape", "final_settle"]);
    // Time increases, and no gap exceeds the 0.01 s interval by more than
    // a step (callbacks come every round(0.01/dt) steps, chunk ends between).
    let dt = out.details["dt"].as_f64().unwrap();
    let t = ts.column("time_s");
    for w in t.windows(2) {
        assert!(w[1] > w[0], "time goes {} → {}", w[0], w[1]);
        assert!(w[1] - w[0] <= 0.01 + dt, "gap {} → {}", w[0], w[1]);
    }
    // The blade's force columns are empty except while it exists.
    for (r, p) in phases.iter().enumerate() {
        let fx = ts.text(r, "wall_blade_fx_N");
        assert_eq!(fx.is_empty(), *p != "scrape", "{p}: blade fx `{fx}`");
    }
    // The last sample is the final state: its cup mass is the response's
    // (same criterion, centre of mass inside the cup) …
    let last = ts.last();
    let bd = &out.details["measurements"]["bulk_density"];
    let cup_mass = ts.num(last, "cup_mass_kg");
    assert!(
        (cup_mass - bd["mass"].as_f64().unwrap()).abs() < 1e-12,
        "series {cup_mass} kg vs response {} kg",
        bd["mass"]
    );
    // … and, the pile (nearly) at rest, the cup carries the weight of
    // every clump left: Σ F_wall = M g − Σ m a. A quasi-static pile's
    // residual Σ m a is far below 1 % of its weight (measured on the quick
    // cup: 0.04 %); the mean kinetic energy per clump below 1e-7 J (a
    // 0.42 g clump at 2 cm/s, here one clump still spinning on the floor)
    // makes sure it is quasi-static.
    let ke = ts.num(last, "kinetic_energy_J");
    let n = ts.num(last, "clumps");
    assert!(ke < 1e-7 * n, "KE {ke} J for {n} clumps");
    let m = ts.num(last, "mass_kg");
    let fz = ts.num(last, "wall_cup_fz_N");
    assert!(
        (fz + m * 9.81).abs() < 0.01 * m * 9.81,
        "cup fz {fz} N, weight {} N",
        m * 9.81
    );
}
