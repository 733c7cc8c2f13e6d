//! The stage-2 acceptance directions of the two pipe rigs, one friction at a
//! time: the full pipe's angle rises with μ_pp,s alone and with μ_pp,r
//! alone, and at those frictional points the full pipe's heap is steeper than
//! the split pipe's (tests/bulk.rs covers the split pipe's two directions).
//!
//! Tiny rigs (pipe scale 0.45 at particle scale 2: ~400 clumps, heaps two to
//! four particles tall) so the test takes seconds; both rigs start from one
//! shared fill, as in the pipeline.

// Not every helper is used here.
#[allow(dead_code)]
mod common;

use demflow_engine_api::MaterialState;
use serde_json::json;

const DRY: MaterialState = MaterialState::Dry;

#[test]
fn full_pipe_angle_rises_with_each_friction_and_stays_above_the_split_pipe() {
    // The fill settings must agree for the two rigs to share the fill; the
    // full pipe is lifted at 50 mm/s (the tiny heap is ~25 mm tall: 0.5 s)
    // and both settle for at most 0.5 s.
    let split_s = json!({"preset": "quick", "scale": 0.45, "settle_time": 0.5});
    let full_s = json!({"preset": "quick", "scale": 0.45, "settle_time": 0.5, "lift_speed": 0.05});
    let dir = tempfile::tempdir().unwrap();
    let fill = common::fill("full_pipe", &full_s, &common::params(&[]), DRY, dir.path());
    let angle = |rig: &str, mus: f64, mur: f64| {
        let p = common::params(&[("mu_pp_s", mus), ("mu_pp_r", mur)]);
        let s = if rig == "full_pipe" {
            &full_s
        } else {
            &split_s
        };
        common::run_from(
            rig,
            s,
            &p,
            DRY,
            fill.as_deref(),
            dir.path(),
            &format!("{mus}-{mur}"),
        )
        .responses["repose_angle"]
    };
    let full_low = angle("full_pipe", 0.1, 0.1);
    let full_s_only = angle("full_pipe", 0.9, 0.1);
    let full_r_only = angle("full_pipe", 0.1, 0.9);
    eprintln!("full pipe: {full_low:.2}° / {full_s_only:.2}° / {full_r_only:.2}°");
    // 0.1 → 0.9 in one friction moves the angle by many degrees (the
    // dissertation's ~2.5° per 10 % of μ_pp,s near its centre, i.e. ≫ 2°
    // over a ninefold change); the mean over 8 sectors of these tiny heaps
    // scatters by ~1–1.5° (sector spread 3–4°, /√8), so 2° separates a
    // response from noise only because the change is large.
    assert!(
        full_s_only > full_low + 2.0,
        "full pipe, μ_pp,s 0.1 → 0.9 at μ_pp,r 0.1: {full_low:.1}° → {full_s_only:.1}°"
    );
    assert!(
        full_r_only > full_low + 2.0,
        "full pipe, μ_pp,r 0.1 → 0.9 at μ_pp,s 0.1: {full_low:.1}° → {full_r_only:.1}°"
    );
    // The split pipe's column collapses dynamically and spreads further, so
    // its heap is flatter at the same frictions (lab: 21° against 36°).
    // Measured (2026-12-13): full 8.1° / 19.1° / 13.8° at (0.1, 0.1) /
    // (0.9, 0.1) / (0.1, 0.9), split 7.1° / 13.2° / 10.9°. At (0.1, 0.1)
    // the 1° gap is within the tiny heaps' ~1.5° scatter, so only the two
    // frictional points, 3–6° apart, are compared.
    for (mus, mur, full) in [(0.9, 0.1, full_s_only), (0.1, 0.9, full_r_only)] {
        let split = angle("split_pipe", mus, mur);
        eprintln!("({mus}, {mur}): split pipe {split:.2}°");
        assert!(
            full > split,
            "at ({mus}, {mur}): full pipe {full:.1}° vs split pipe {split:.1}°"
        );
    }
}
