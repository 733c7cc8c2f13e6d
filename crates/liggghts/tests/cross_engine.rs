//! Cross-engine tests: the same small rigs, the same parameters, both
//! engines (embedded and LIGGGHTS) in one test run; the responses must
//! agree within the tolerances.
//!
//! They need `/usr/bin/liggghts` (`apt-get install -y liggghts`) and fail
//! without it, unless `DEMFLOW_SKIP_LIGGGHTS=1`.

use std::path::Path;

use demflow_engine_api::{
    Engine, FillRequest, MaterialState, NoProgress, ParamSet, ParticleModel, SimOutput, SimRequest,
};
use demflow_liggghts::{INSTALL_COMMAND, LiggghtsEngine};
use demflow_rigs::EmbeddedEngine;
use serde_json::{Value, json};

/// The LIGGGHTS engine, or None when the tests are told to skip it.
fn liggghts() -> Option<LiggghtsEngine> {
    if std::env::var("DEMFLOW_SKIP_LIGGGHTS").is_ok_and(|v| v == "1") {
        return None;
    }
    let e = LiggghtsEngine::new();
    if let Err(err) = e.check_available() {
        panic!(
            "LIGGGHTS is needed for the cross-engine tests: {err}\ninstall it with `{INSTALL_COMMAND}` or set DEMFLOW_SKIP_LIGGGHTS=1"
        );
    }
    Some(e)
}

/// A calibrated-looking dry parameter set (the framework's ranges).
fn params() -> ParamSet {
    [
        ("E_particle", 1e7),
        ("E_wall", 1e7),
        ("nu_particle", 0.25),
        ("nu_wall", 0.37),
        ("e_pp", 0.61),
        ("e_pw", 0.56),
        ("mu_pw_s", 0.47),
        ("mu_pw_r", 0.1),
        ("mu_pp_s", 0.73),
        ("mu_pp_r", 0.28),
        ("rho_p", 3609.0),
        ("ed_a", 0.0),
        ("ed_c", 0.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Runs `rig` with `settings` on `engine` (its fill first, when it has one).
fn run(
    engine: &dyn Engine,
    rig: &str,
    settings: &Value,
    p: &ParamSet,
    seed: u64,
    dir: &Path,
) -> SimOutput {
    engine.validate_settings(rig, settings).unwrap();
    let state = MaterialState::Dry;
    let fill_dir = dir.join("fill");
    let fill = engine.fill_for(rig, settings, state);
    if let Some(spec) = &fill {
        let req = FillRequest {
            threads: 1,
            fill: spec.clone(),
            params: p.clone(),
            material_state: state,
            particle: particle_for(rig),
            seed,
            checkpoint: None,
        };
        std::fs::create_dir_all(&fill_dir).unwrap();
        engine
            .run_fill(&req, &fill_dir, &NoProgress)
            .unwrap_or_else(|e| panic!("{} fill of {rig}: {e}", engine.name()));
    }
    let req = SimRequest {
        threads: 1,
        rig: rig.into(),
        settings: settings.clone(),
        params: p.clone(),
        material_state: state,
        particle: particle_for(rig),
        seed,
        design_point: Default::default(),
        checkpoint: None,
    };
    let out = dir.join("run");
    engine
        .run(
            &req,
            fill.as_ref().map(|_| fill_dir.as_path()),
            &out,
            &NoProgress,
        )
        .unwrap_or_else(|e| panic!("{} run of {rig}: {e}", engine.name()))
}

/// The particle model of each tiny cross-engine rig: the quick campaign's ×2
/// clumps, which the quick presets are sized for, except in the tiny shear
/// ring, which is 10.5 mm deep: ×2 clumps (8 mm long) would fill it one
/// layer deep, a sample with no bulk at all. It keeps the full-size clumps
/// (3.75 lengths deep) the test was measured with.
fn particle_for(rig: &str) -> ParticleModel {
    let scale = if rig == "wall_shear" { 1.0 } else { 2.0 };
    ParticleModel::iron_ore_clump().with_scale(scale)
}

/// Both engines' mean of `response` over `seeds`, printed for the test log.
fn both(rig: &str, settings: Value, response: &str, seeds: &[u64]) -> Option<(f64, f64)> {
    let lg = liggghts()?;
    let tmp = tempfile::tempdir().unwrap();
    let p = params();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &seed in seeds {
        let t0 = std::time::Instant::now();
        let x = run(
            &EmbeddedEngine::new(),
            rig,
            &settings,
            &p,
            seed,
            &tmp.path().join(format!("embedded_{seed}")),
        );
        let t1 = std::time::Instant::now();
        let y = run(
            &lg,
            rig,
            &settings,
            &p,
            seed,
            &tmp.path().join(format!("liggghts_{seed}")),
        );
        let t2 = std::time::Instant::now();
        eprintln!(
            "{rig} seed {seed}: {response} embedded {:.4} ({:.1} s), liggghts {:.4} ({:.1} s)",
            x.responses[response],
            (t1 - t0).as_secs_f64(),
            y.responses[response],
            (t2 - t1).as_secs_f64(),
        );
        a.push(x.responses[response]);
        b.push(y.responses[response]);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    Some((mean(&a), mean(&b)))
}

#[test]
fn inclined_plane_dry_onset_agrees_within_one_degree() {
    let s = json!({"preset": "quick"});
    let Some((a, b)) = both("inclined_plane", s, "sliding_angle", &[1]) else {
        return;
    };
    // A rigid clump resting on a dry plate starts to slide at
    // atan(μ_pw,s) = atan(0.47) = 25.2° (the wall rolling friction of 1.0
    // keeps it from rolling); a degree covers the onset lag at 3.6 °/s and
    // the clump's two-contact geometry. LIGGGHTS is the reference here.
    let expected = 0.47f64.atan().to_degrees();
    assert!(
        (b - expected).abs() <= 1.0,
        "liggghts onset {b}°, expected ≈ {expected}°"
    );
    assert!(
        (a - b).abs() <= 1.0,
        "embedded {a}°, liggghts {b}° (expected ≈ {expected}°)"
    );
}

#[test]
fn bulk_density_agrees_within_three_percent() {
    // Tiny rig: the large container at scale 0.4 (37.6 mm across, 56 mm =
    // 7 clump lengths deep, ~400 ×2 clumps poured in 0.83 s at 8× B.1's
    // rate) instead of the one-layer quick cup. In the quick cup whether a
    // partial second layer keeps its centres of mass below the rim moved
    // single runs by ±6 % with the seed; here that top half-layer is
    // l/2 ÷ depth ≈ 7 % of the volume, so even a ±20 % change in its
    // occupancy moves the density by only ±1.4 %, under the 3 %.
    // Measured: seed 1 embedded 1797, LIGGGHTS 1814 kg/m³ (0.9 %; both
    // engines now run rigs/bulk_density.yaml, whose blade reaches above the
    // pour region: the embedded one reached above the heap and read 1804;
    // 1831 before its kill_below chunks were aligned with the sampling grid); the scale-0.5 container at B.1's rate: 1910.0 vs
    // 1906.5 (0.2 %); the 32 mm deep quick cup (seeds 1–3): embedded 1737,
    // 1719, 1691, LIGGGHTS 1748, 1739, 1734 (means 1716 vs 1740, 1.4 %,
    // 1.7 standard errors). So neither engine is off: the 4.9 % once seen
    // on the 8.5 mm one-layer cup was its seed scatter.
    let s = json!({"preset": "quick", "container": "large", "scale": 0.4, "insert_rate": 60000.0});
    let Some((a, b)) = both("bulk_density", s, "bulk_density", &[1]) else {
        return;
    };
    assert!(
        (a - b).abs() <= 0.03 * a,
        "embedded {a}, liggghts {b} kg/m³"
    );
}

#[test]
fn split_pipe_angle_agrees_within_two_degrees() {
    // Tiny rig: the quick split pipe at scale 0.45 (42 mm × 63 mm, ~500 ×2
    // clumps) with shorter fill and settle limits. Its heap is ~3 clumps
    // tall, so one run's angle scatters by ~±1° with the seed: the test
    // compares means over two seeds (fixed: both engines are
    // deterministic on one process), whose difference has a standard error
    // of about 1°, half the 2°. Measured (16 sectors): seed 1
    // embedded 14.0°, LIGGGHTS 11.8°; seed 2 15.5°, 15.5°; means 14.7° vs
    // 13.6° (with 8 sectors: 15.4/13.4° and 15.6/15.6°).
    let s = json!({"preset": "quick", "scale": 0.45, "fill_max_time": 0.4, "settle_time": 0.5});
    let Some((a, b)) = both("split_pipe", s, "repose_angle", &[1, 2]) else {
        return;
    };
    assert!((a - b).abs() <= 2.0, "embedded {a}°, liggghts {b}°");
}

#[test]
fn wall_friction_angle_agrees_within_one_and_a_half_degrees() {
    // Tiny rig: the quick shear ring at scale 0.35 (33 mm across, 10.5 mm =
    // 2.6 full-size clump lengths deep, ~480 clumps; the loads scale with
    // the area, so the stresses are the quick rig's), ring fill limited to
    // 0.3 s. The dense ring fill fails along the liner, so φ_w follows the
    // particle–wall contact (≈ atan μ_pw,s − 1° = 24.2°); the steady 3–4 mm
    // window averages ~50 samples, and the two loads' fit leaves an angle
    // uncertainty of a few tenths of a degree, well inside 1.5°.
    // Measured: seed 1 embedded 24.79°, LIGGGHTS 24.95°.
    // The preset's settle threshold is sized for ×2 clumps (8× heavier); the
    // full-size clumps here keep the 3e-11 J the test was measured with.
    let s = json!({"preset": "quick", "scale": 0.35, "ring_depth_mm": 30.0, "fill_max_time": 0.3, "fill_settle_ke_per_clump": 3.0e-11});
    let Some((a, b)) = both("wall_shear", s, "wall_friction_angle", &[1]) else {
        return;
    };
    assert!((a - b).abs() <= 1.5, "embedded {a}°, liggghts {b}°");
}
