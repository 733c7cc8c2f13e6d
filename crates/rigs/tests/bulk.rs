//! Tiny versions of the granular rigs: the direction of every response,
//! and a deterministic re-run.
//!
//! The rigs are shrunk far below the quick presets (a few hundred clumps,
//! heaps two to four particles tall), so the tests check only what survives
//! that: the sign of a response's change over a wide parameter range, and
//! bounds derived from the physics. Rigs that share a fill reuse it, as the
//! pipeline does.

mod common;

use demflow_engine_api::MaterialState;
use serde_json::json;

const DRY: MaterialState = MaterialState::Dry;

#[test]
fn bulk_density_scales_with_particle_density_and_reruns_identically() {
    let s = json!({"preset": "quick", "scale": 0.6, "settle_time": 0.15, "final_settle_time": 0.1, "blade_speed": 0.6});
    let a = common::run(
        "bulk_density",
        s.clone(),
        &common::params(&[("rho_p", 2000.0)]),
        DRY,
    )
    .responses["bulk_density"];
    let b = common::run(
        "bulk_density",
        s.clone(),
        &common::params(&[("rho_p", 5000.0)]),
        DRY,
    )
    .responses["bulk_density"];
    // ρ_b = φ ρ_p: the packing φ of a poured, scraped cup lies well inside
    // (0.2, 0.7) whatever the density, and the denser particles pack
    // (nearly) the same, so ρ_b grows by about 5000/2000.
    assert!(a > 0.2 * 2000.0 && a < 0.7 * 2000.0, "{a}");
    assert!(b > 1.8 * a && b < 3.2 * a, "{a} → {b}");
    let again = common::run(
        "bulk_density",
        s,
        &common::params(&[("rho_p", 2000.0)]),
        DRY,
    )
    .responses["bulk_density"];
    assert_eq!(
        a.to_bits(),
        again.to_bits(),
        "a re-run must be bitwise identical"
    );
}

#[test]
fn wall_friction_angle_grows_with_wall_friction_and_stays_below_its_atan() {
    // A 66.5 mm × 28 mm ring of ×2 clumps (~650, 3.5 clump lengths deep).
    let s = json!({"preset": "quick", "scale": 0.7, "shear_speed": 0.05});
    let dir = tempfile::tempdir().unwrap();
    let p = common::params(&[]);
    // One ring fill serves both (fill_params fixes μ_pw,s), as in stage 1.
    let fill = common::fill("wall_shear", &s, &p, DRY, dir.path());
    let run = |mu: f64| {
        let p = common::params(&[("mu_pw_s", mu)]);
        common::run_from(
            "wall_shear",
            &s,
            &p,
            DRY,
            fill.as_deref(),
            dir.path(),
            &format!("{mu}"),
        )
    };
    let (low, high) = (run(0.2), run(0.6));
    let phi = |o: &demflow_engine_api::SimOutput| o.responses["wall_friction_angle"];
    let (lo, hi) = (phi(&low), phi(&high));
    // The slip diagnostic (issue 19), per load. At μ_pw,s = 0.2, far below
    // the sample's internal friction, the sample slides on the liner as a
    // block: nearly all the motion is at the liner (measured 0.99–1.0 on
    // the quick ring) and nearly every liner contact slides.
    let slips = low.details["slip"].as_array().expect("details.slip");
    assert_eq!(slips.len(), 2, "one per load");
    for sl in slips {
        assert_eq!(sl["mode"], "slides_on_liner", "{sl}");
        assert!(sl["liner_slip_share"].as_f64().unwrap() > 0.9, "{sl}");
        assert!(sl["at_limit_fraction"].as_f64().unwrap() > 0.9, "{sl}");
    }
    // A rougher liner drags the bottom layer more: less of the motion at
    // the liner than at 0.2, load by load.
    for (a, b) in slips.iter().zip(high.details["slip"].as_array().unwrap()) {
        assert!(
            b["liner_slip_share"].as_f64().unwrap() < a["liner_slip_share"].as_f64().unwrap(),
            "{a} vs {b}"
        );
    }
    assert!(hi > lo + 2.0, "φ_w(0.2) = {lo:.2}°, φ_w(0.6) = {hi:.2}°");
    // The liner's shear force is a sum of tangential contact forces, each at
    // most μ_pw,s times its normal force: τ ≤ μ σ, so φ_w ≤ atan(μ). 0.5°
    // covers the fit's noise (the acceptance bound).
    for (mu, phi) in [(0.2f64, lo), (0.6, hi)] {
        assert!(
            phi <= mu.atan().to_degrees() + 0.5,
            "μ = {mu}: φ_w = {phi:.2}°"
        );
    }
}

#[test]
fn repose_angles_grow_with_friction_and_the_full_pipe_is_steeper() {
    // The fill settings (scale, ...) must agree for the two rigs
    // to share the fill; the procedures differ.
    let split_s = json!({"preset": "quick", "scale": 0.45, "settle_time": 0.5});
    let full_s = json!({"preset": "quick", "scale": 0.45, "settle_time": 0.5, "lift_speed": 0.05});
    let dir = tempfile::tempdir().unwrap();
    // The shared fill (made with the provisional frictions of fill_params).
    let fill = common::fill(
        "split_pipe",
        &split_s,
        &common::params(&[]),
        DRY,
        dir.path(),
    );
    let angle = |rig: &str, mus: f64, mur: f64| {
        let p = common::params(&[("mu_pp_s", mus), ("mu_pp_r", mur)]);
        let s = if rig == "full_pipe" {
            &full_s
        } else {
            &split_s
        };
        let out = common::run_from(
            rig,
            s,
            &p,
            DRY,
            fill.as_deref(),
            dir.path(),
            &format!("{mus}-{mur}"),
        );
        out.responses["repose_angle"]
    };
    let split_low = angle("split_pipe", 0.1, 0.1);
    let split_s = angle("split_pipe", 0.9, 0.1);
    let split_r = angle("split_pipe", 0.1, 0.9);
    let full_low = angle("full_pipe", 0.1, 0.1);
    let full_high = angle("full_pipe", 0.9, 0.9);
    let split_high = angle("split_pipe", 0.9, 0.9);
    // Over 0.1 → 0.9 the angles move by many degrees (dissertation: ~2.5°
    // per 10 % of μ_pp,s near the centre); 2° is far above the few-degree
    // scatter of these tiny heaps only where the change is large.
    assert!(
        split_s > split_low + 2.0,
        "split: μ_s 0.1 → 0.9: {split_low:.1}° → {split_s:.1}°"
    );
    assert!(
        split_r > split_low + 2.0,
        "split: μ_r 0.1 → 0.9: {split_low:.1}° → {split_r:.1}°"
    );
    assert!(
        full_high > full_low + 2.0,
        "full: {full_low:.1}° → {full_high:.1}°"
    );
    assert!(
        full_high > split_high,
        "full {full_high:.1}° vs split {split_high:.1}° at (0.9, 0.9)"
    );
}
