//! The cost model of rig files (`demflow_rigs::cost::estimate_procedure`):
//! phases, durations and clump counts read from the procedure's steps.
//! (Outside `src/`: tests decide no result and stay out of the results
//! code hash.)

use std::path::Path;

use demflow_rigs::RigFile;

#[test]
fn a_rig_file_gets_a_cost_estimate_from_its_steps() {
    let file =
        RigFile::from_path(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../rigs/drum.yaml"))
            .unwrap();
    let s = demflow_rigs::Settings::resolve_with(&file, &serde_json::json!({"preset": "quick"}))
        .unwrap();
    let params: demflow_engine_api::ParamSet = [
        ("E_particle", 1e7),
        ("nu_particle", 0.24),
        ("rho_p", 3609.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let particle = demflow_engine_api::ParticleModel::iron_ore_clump();
    let e = demflow_rigs::cost::estimate_procedure(&file, &s, &params, &particle).unwrap();
    let names: Vec<&str> = e.phases.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["fill", "settle", "spin_up", "rotate"]);
    // The drum's count: 35 % of π R² W at a packing of 0.6, in clumps of
    // the two touching spheres' volume.
    let clump = 4.0 / 3.0 * std::f64::consts::PI * (1.5e-3_f64.powi(3) + 0.5e-3_f64.powi(3));
    let n = (0.35 * 0.6 * std::f64::consts::PI * 0.05_f64.powi(2) * 0.04 / clump).ceil();
    // fill: 0.5 s of insertion at n/0.5 per second, then 0.05 s more: on
    // average n·(0.25 + 0.05)/0.55 clumps; the 64-point midpoint rule is
    // exact on the two linear pieces but for the one interval holding the
    // kink, an error below 1/64 of a segment's share: 0.5 % allows it.
    let [fill, settle, spin, rotate] = &e.phases[..] else {
        unreachable!()
    };
    assert!((fill.simulated_seconds - 0.55).abs() < 1e-12);
    let expected = 2.0 * n * 0.30 / 0.55;
    assert!(
        (fill.spheres / expected - 1.0).abs() < 0.005,
        "{} vs {expected}",
        fill.spheres
    );
    assert_eq!(fill.packing, demflow_engine_api::Packing::Loose);
    // settle: its maximum (an upper bound); then a quarter turn each at
    // 10 rpm (1.5 s) with every clump in.
    assert!((settle.simulated_seconds - 1.0).abs() < 1e-12);
    for p in [spin, rotate] {
        assert!((p.simulated_seconds - 1.5).abs() < 1e-12, "{}", p.name);
        assert!((p.spheres - 2.0 * n).abs() < 1e-9);
        assert_eq!(p.packing, demflow_engine_api::Packing::Settled);
    }
    assert!(e.cpu_seconds > 0.0);
}
