//! The published summaries of the iron-ore campaign, reproduced from the
//! example lab data in pipelines/lab/iron-ore (a verbatim copy of the
//! dissertation's CSVs).

use std::path::{Path, PathBuf};

use demflow_lab::{LabResult, LabTest, Measured, combined_uncertainty, process};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/lab/iron-ore")
}

/// Parse a test spec the way the CLI would (serde, from a JSON stand-in for
/// the YAML), and process it against the example data.
fn run(spec: &str) -> LabResult {
    let test: LabTest = serde_json::from_str(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
    process(&test, &data_dir()).unwrap_or_else(|e| panic!("{spec}: {e}"))
}

fn q<'a>(r: &'a LabResult, name: &str) -> &'a Measured {
    r.quantities
        .get(name)
        .unwrap_or_else(|| panic!("no quantity {name}; have {:?}", r.quantities.keys()))
}

/// `value` rounds to `published` at `decimals` decimals. The half-unit bound
/// is widened by 1e-9 so that a value lying exactly on a rounding boundary
/// (0.825 → 0.83, stored as 0.82499999…) counts as rounding to either side,
/// as it would have in the printed table.
#[track_caller]
fn assert_rounds_to(value: f64, published: f64, decimals: i32) {
    let half = 0.5 * 10f64.powi(-decimals);
    assert!(
        (value - published).abs() <= half + 1e-9,
        "{value} does not round to the published {published} at {decimals} decimals"
    );
}

#[test]
fn restitution_coefficients() {
    let pp = run(r#"{"kind":"drop_test","file":"drop_test_particle_particle.csv"}"#);
    let e = q(&pp, "e");
    assert_rounds_to(e.value, 0.61, 2);
    assert_eq!(e.n, 27);
    assert_eq!(e.replicates.len(), 27);
    assert!(e.min >= 0.0 && e.max <= 1.0 && e.min < e.value && e.value < e.max);
    assert!((e.sem - e.std / 27f64.sqrt()).abs() < 1e-15);
    assert_eq!(pp.primary.as_deref(), Some("e"));

    let pw = run(r#"{"kind":"drop_test","file":"drop_test_particle_wall.csv"}"#);
    assert_rounds_to(q(&pw, "e").value, 0.56, 2);
    assert_eq!(q(&pw, "e").n, 43);
    // Both estimators are reported; they differ (Jensen) but round alike.
    let alt = pw.details["e_of_mean_heights"].as_f64().unwrap();
    assert!(alt > q(&pw, "e").value);
    assert_rounds_to(alt, 0.56, 2);
}

#[test]
fn inclined_plane_frictions() {
    let r = run(r#"{"kind":"inclined_plane","file":"inclined_plane_dry.csv"}"#);
    assert_rounds_to(q(&r, "mu_s").value, 0.47, 2);
    assert_rounds_to(q(&r, "mu_r").value, 0.10, 2);
    // The angles themselves: each μ replicate is tan of an angle replicate.
    let s = q(&r, "sliding_angle");
    assert_eq!(s.n, 20);
    for (mu, a) in q(&r, "mu_s").replicates.iter().zip(&s.replicates) {
        assert!((mu - a.to_radians().tan()).abs() < 1e-15);
    }
    assert_eq!((s.min, s.max), (24.0, 27.0));
    assert_eq!(
        (q(&r, "rolling_angle").min, q(&r, "rolling_angle").max),
        (4.0, 9.0)
    );
}

#[test]
fn inclined_plane_moist_target() {
    // Stage 4 solves for a sliding angle of 37°.
    let r = run(r#"{"kind":"inclined_plane_moist","file":"inclined_plane_moist.csv"}"#);
    assert_rounds_to(q(&r, "sliding_angle").value, 37.0, 0);
}

#[test]
fn bulk_densities() {
    let small = run(r#"{"kind":"bulk_density","file":"bulk_density_small_container.csv"}"#);
    assert_rounds_to(q(&small, "bulk_density").value, 1833.0, 0);
    let large = run(r#"{"kind":"bulk_density","file":"bulk_density_large_container.csv"}"#);
    assert_rounds_to(q(&large, "bulk_density").value, 1908.0, 0);
    assert_eq!(q(&large, "bulk_density").n, 6);
}

#[test]
fn wall_friction_angles() {
    let r = run(r#"{"kind":"wall_shear_steps","file":"jenike_wall_shear_steps.csv"}"#);
    let phi = q(&r, "wall_friction_angle");
    assert_rounds_to(phi.value, 23.7, 1);
    assert_eq!(phi.n, 2);
    assert_rounds_to(phi.replicates[0], 23.5, 1);
    assert_rounds_to(phi.replicates[1], 23.8, 1);
    let ex = r.details["experiments"].as_array().unwrap();
    assert_eq!(ex.len(), 2);
    assert_eq!(ex[0]["experiment"], "1");
    assert_rounds_to(ex[1]["wall_friction_angle_deg"].as_f64().unwrap(), 23.8, 1);
    // Four loads on a near-perfect line.
    assert!(ex[0]["r2"].as_f64().unwrap() > 0.99);
    // The published σ is (hanger + 0.5 kg carrier + 0.3 kg sample)·g / A of
    // the 95 mm ring, to its printed 2 decimals.
    for e in ex {
        let sigma = e["normal_stress_kpa"].as_array().unwrap();
        for (s, step) in sigma.iter().zip(e["steps"].as_array().unwrap()) {
            let from_mass = step["normal_stress_from_mass_95mm_ring_kpa"]
                .as_f64()
                .unwrap();
            assert_rounds_to(from_mass, s.as_f64().unwrap(), 2);
        }
    }
}

#[test]
fn angles_of_repose() {
    let angle = |test: &str, material: &str, condition: &str| {
        let r = run(&format!(
            r#"{{"kind":"repose_angle","file":"angles_of_repose.csv","test":"{test}","material":"{material}","condition":"{condition}"}}"#
        ));
        q(&r, "repose_angle").clone()
    };
    let full = angle("full_pipe", "dry", "pipe_diameter_94mm");
    assert_eq!(full.value, 36.0);
    // std from the range 34–40 of 3 replicates: 6/d2(3).
    assert!((full.std - 6.0 / 1.693).abs() < 1e-12);
    assert!((full.sem - full.std / 3f64.sqrt()).abs() < 1e-12);
    assert_eq!(full.reading_error, Some(1.0));
    assert_eq!(full.uncertainty, combined_uncertainty(full.sem, Some(1.0)));

    let split = angle("split_pipe", "dry", "pipe_diameter_94mm");
    assert_eq!(split.value, 21.0);
    // min is missing in the published table: noted, not an error.
    assert!(
        split.notes.iter().any(|n| n.contains("min_deg missing")),
        "{:?}",
        split.notes
    );
    assert!(split.std > 0.0);

    assert_eq!(
        angle("split_pipe", "moist_1.2pct", "pipe_diameter_94mm").value,
        25.0
    );
    assert_eq!(
        angle("double_cell_drained", "dry", "upper_depth_50mm").value,
        41.0
    );
    assert_eq!(
        angle("double_cell_poured", "dry", "upper_depth_50mm").value,
        28.0
    );
    let poured130 = angle("double_cell_poured", "dry", "upper_depth_130mm");
    // Two replicates, mean = max: both were 37°.
    assert_eq!(
        (poured130.min, poured130.max, poured130.std),
        (37.0, 37.0, 0.0)
    );
    assert!(poured130.uncertainty > 0.0, "the reading error remains");

    // Without `material`, full_pipe is unique (only dry was measured) ...
    let r = run(
        r#"{"kind":"repose_angle","file":"angles_of_repose.csv","test":"full_pipe","condition":"pipe_diameter_110mm"}"#,
    );
    assert_eq!(q(&r, "repose_angle").value, 37.0);
}

#[test]
fn silo_flow_rates() {
    let dry = run(
        r#"{"kind":"silo_discharge","file":"silo_discharge.csv","material":"dry","loadcell_summary":"silo_discharge_loadcell_summary.csv"}"#,
    );
    assert_rounds_to(q(&dry, "mass_flow_rate").value, 1.03, 2);
    assert_eq!(
        q(&dry, "mass_flow_rate"),
        q(&dry, "mass_flow_rate_loadcell")
    );
    // Weighed discharges: 7.09/6.93, 7.13/6.99, 7.1/7.0.
    let w = q(&dry, "mass_flow_rate_weighed");
    assert_eq!(w.n, 3);
    assert!((w.replicates[0] - 7.09 / 6.93).abs() < 1e-15);
    assert_rounds_to(w.value, 1.02, 2);
    assert_rounds_to(q(&dry, "mass_flow_rate_scale").value, 1.02, 2);

    let moist = run(
        r#"{"kind":"silo_discharge","file":"silo_discharge.csv","material":"moist_1.2pct","loadcell_summary":"silo_discharge_loadcell_summary.csv"}"#,
    );
    assert_rounds_to(q(&moist, "mass_flow_rate").value, 0.86, 2);
    assert_eq!(q(&moist, "mass_flow_rate_weighed").n, 2);

    // Without a load-cell summary the primary quantity is the weighed rate.
    let plain = run(r#"{"kind":"silo_discharge","file":"silo_discharge.csv","material":"dry"}"#);
    assert_eq!(
        q(&plain, "mass_flow_rate"),
        q(&plain, "mass_flow_rate_weighed")
    );
    assert!(!plain.quantities.contains_key("mass_flow_rate_loadcell"));
}

#[test]
fn chute_remaining_mass() {
    let dry = run(
        r#"{"kind":"chute_remaining_mass","file":"chute_remaining_mass.csv","material":"dry"}"#,
    );
    assert_rounds_to(q(&dry, "remaining_mass").value, 0.83, 2);
    let moist = run(
        r#"{"kind":"chute_remaining_mass","file":"chute_remaining_mass.csv","material":"moist_1.2pct"}"#,
    );
    assert_rounds_to(q(&moist, "remaining_mass").value, 1.11, 2);
}

#[test]
fn particle_size_distribution() {
    let r = run(r#"{"kind":"particle_size_distribution","file":"particle_size_distribution.csv"}"#);
    assert_eq!(r.primary, None);
    let names: Vec<&str> = r.quantities.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "retained_pct_2000_2800um",
            "retained_pct_2800_4000um",
            "retained_pct_4000_4750um"
        ]
    );
    let total: f64 = r.quantities.values().map(|m| m.value).sum();
    assert!((total - 100.0).abs() < 1e-12);
    // 0.537 kg of 1.192 kg sieved.
    assert!((q(&r, "retained_pct_4000_4750um").value - 100.0 * 0.537 / 1.192).abs() < 1e-12);
}

#[test]
fn every_copied_file_is_used() {
    // Guards against a lab file silently dropping out of the example data.
    let specs = [
        r#"{"kind":"drop_test","file":"drop_test_particle_particle.csv"}"#,
        r#"{"kind":"drop_test","file":"drop_test_particle_wall.csv"}"#,
        r#"{"kind":"inclined_plane","file":"inclined_plane_dry.csv"}"#,
        r#"{"kind":"inclined_plane_moist","file":"inclined_plane_moist.csv"}"#,
        r#"{"kind":"bulk_density","file":"bulk_density_small_container.csv"}"#,
        r#"{"kind":"bulk_density","file":"bulk_density_large_container.csv"}"#,
        r#"{"kind":"wall_shear_steps","file":"jenike_wall_shear_steps.csv"}"#,
        r#"{"kind":"repose_angle","file":"angles_of_repose.csv","test":"full_pipe","condition":"pipe_diameter_94mm"}"#,
        r#"{"kind":"silo_discharge","file":"silo_discharge.csv","material":"dry","loadcell_summary":"silo_discharge_loadcell_summary.csv"}"#,
        r#"{"kind":"chute_remaining_mass","file":"chute_remaining_mass.csv","material":"dry"}"#,
        r#"{"kind":"particle_size_distribution","file":"particle_size_distribution.csv"}"#,
    ];
    let mut used: Vec<PathBuf> = Vec::new();
    for s in specs {
        let t: LabTest = serde_json::from_str(s).unwrap();
        used.extend(t.files().into_iter().map(Path::to_path_buf));
        let r = run(s);
        // Every promised quantity is produced, and so is the primary one.
        for name in t.quantity_names() {
            assert!(r.quantities.contains_key(name), "{s}: no {name}");
        }
        if let Some(p) = t.primary_quantity() {
            assert!(
                t.quantity_names().contains(&p) && r.primary.as_deref() == Some(p),
                "{s}"
            );
        }
        // Every quantity is a finite, consistent summary.
        for (name, m) in &r.quantities {
            assert!(
                m.value.is_finite() && m.uncertainty.is_finite() && m.uncertainty >= m.sem,
                "{s} {name}"
            );
            assert!(m.min <= m.value && m.value <= m.max, "{s} {name}: {m:?}");
            assert!(
                m.replicates.is_empty() || m.replicates.len() == m.n,
                "{s} {name}"
            );
        }
    }
    for entry in std::fs::read_dir(data_dir()).unwrap() {
        let name = PathBuf::from(entry.unwrap().file_name());
        if name.extension().is_some_and(|e| e == "csv") {
            assert!(
                used.contains(&name),
                "{} is not processed by any test",
                name.display()
            );
        }
    }
}

#[test]
fn campaign_overrides_of_the_uncertainty() {
    let base = run(r#"{"kind":"inclined_plane","file":"inclined_plane_dry.csv"}"#);
    let r = run(
        r#"{"kind":"inclined_plane","file":"inclined_plane_dry.csv","reading_error":1.0,"sem":0.5}"#,
    );
    let angle = q(&r, "sliding_angle");
    assert_eq!((angle.reading_error, angle.sem), (Some(1.0), 0.5));
    assert_eq!(angle.uncertainty, combined_uncertainty(0.5, Some(1.0)));
    // Values are untouched by overrides.
    assert_eq!(angle.value, q(&base, "sliding_angle").value);
    assert_eq!(q(&r, "mu_s").value, q(&base, "mu_s").value);
    // Degrees propagate to μ with dμ/dθ = sec²θ̄ (per degree: × π/180).
    let theta = angle.value.to_radians();
    let k = std::f64::consts::PI / 180.0 / theta.cos().powi(2);
    let mu = q(&r, "mu_s");
    assert!((mu.reading_error.unwrap() - k).abs() < 1e-15);
    assert!((mu.sem - 0.5 * k).abs() < 1e-15);
    // The rolling μ at ~6° has a smaller slope than the sliding μ at ~25°.
    assert!(q(&r, "mu_r").reading_error.unwrap() < mu.reading_error.unwrap());
    assert!(!base.quantities.values().any(|m| m.reading_error.is_some()));

    // A repose override replaces the published ±1°.
    let r = run(
        r#"{"kind":"repose_angle","file":"angles_of_repose.csv","test":"full_pipe","condition":"pipe_diameter_94mm","reading_error":2.0}"#,
    );
    let m = q(&r, "repose_angle");
    assert_eq!(m.reading_error, Some(2.0));
    assert!(
        m.notes.iter().any(|n| n.contains("data said 1")),
        "{:?}",
        m.notes
    );
}
