//! `demflow fidelity`: a measured ladder on the cheapest rig (the inclined
//! plane, one clump), at a low wall friction so that the clump slides
//! early and every run is a few simulated seconds.

mod common;

use common::*;

#[test]
fn a_tilt_rate_ladder_measures_bias_and_cost_and_flags_the_cheapest_rung() {
    let ws = Workspace::new();
    let out_file = ws.path("ladder.json");
    // Tilt periods 300 s (the rig default: the lab's 1.2 °/s), 100 s, 50 s
    // at μ_pw,s = 0.2 (onset ≈ 11.3°, so 9.4 s / 3.1 s / 1.6 s of tilting).
    // Tolerance 1°: the acceptance budget of the sliding angle.
    let out = ws.demflow(&[
        "fidelity",
        "inclined_plane",
        "--vary",
        "period=300,100,50",
        "--seeds",
        "2",
        "--set",
        "mu_pw_s=0.2",
        "--setting",
        "settle_time=0.05",
        "--particle-scale",
        "2",
        "--tolerance",
        "sliding_angle=1.0",
        "--out",
        out_file.to_str().unwrap(),
        "--json",
    ]);
    let v = json(&out);
    let saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out_file).unwrap()).unwrap();
    assert_eq!(v, saved, "the printed JSON is the saved file");
    let l = &v["ladder"];
    assert_eq!(l["setting"], "period");
    assert_eq!(l["reference"], 0, "300 s is the rig default: {l}");
    let rungs = l["rungs"].as_array().unwrap();
    assert_eq!(rungs.len(), 3);
    for r in rungs {
        assert_eq!(r["seeds"], 2);
        let s = &r["responses"]["sliding_angle"];
        // A rigid clump slides at atan(μ) = 11.31°, plus the tilt-rate lag
        // (< 1° even at 7.2 °/s, tests/incline.rs).
        let mean = s["mean"].as_f64().unwrap();
        assert!((mean - 0.2f64.atan().to_degrees()).abs() < 1.0, "{r}");
        assert!(s["scatter"].is_number(), "{r}");
    }
    // Simulated time falls ×3 and ×6: the cost must fall (CPU seconds per
    // run; the ratio stays well below 1 whatever the machine's load).
    let cost = |i: usize| rungs[i]["cost_ratio"].as_f64().unwrap();
    assert_eq!(cost(0), 1.0);
    assert!(cost(1) < 0.8 && cost(2) < cost(1), "{l}");
    // Within the 1° budget and cheaper: the 50 s rung is the cheapest acceptable.
    assert_eq!(rungs[1]["within"], true, "{l}");
    assert_eq!(rungs[2]["within"], true, "{l}");
    assert_eq!(l["cheapest_within"], 2, "{l}");
    assert_eq!(v["particle"]["scale"], 2.0);

    // A ladder without the lab-faithful value is refused, naming it.
    let bad = ws.demflow(&["fidelity", "inclined_plane", "--vary", "period=100,50"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("300"), "{}", stderr(&bad));
    // So is a setting the rig does not have.
    let bad = ws.demflow(&["fidelity", "inclined_plane", "--vary", "nope=1,2"]);
    assert!(!bad.status.success());
    assert!(
        stderr(&bad).contains("no setting `nope`"),
        "{}",
        stderr(&bad)
    );
}
