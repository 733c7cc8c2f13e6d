//! Jenike wall shear from raw shear-force time series, on synthetic series
//! whose τ–σ line is known exactly.

use std::f64::consts::PI;

use demflow_lab::{LabError, LabResult, LabTest, process};

const G: f64 = 9.81;
const LOADS: [f64; 4] = [1.5, 3.5, 5.5, 7.5];
/// Carrier 0.5 kg + 0.3 kg of sample above the shear plane (the masses
/// implied by the published per-step table).
const DEAD_MASS: f64 = 0.8;

fn ring_area() -> f64 {
    PI * 0.095 * 0.095 / 4.0
}

/// One experiment's rows: 100 samples per load at 1 s. Samples 40..80 of
/// each load are the steady window, where the shear force is the exact line
/// value ± an alternating ripple (40 samples, so the ripple averages to 0);
/// before it the force ramps up, after it a spike of 3× — values that would
/// move the fit far off if the window were applied wrongly.
fn experiment_rows(phi_deg: f64, intercept_pa: f64, prefix: &str, with_step: bool) -> Vec<String> {
    let area = ring_area();
    let mut rows = Vec::new();
    for (k, load) in LOADS.iter().enumerate() {
        let normal = (load + DEAD_MASS) * G;
        let shear = (intercept_pa + phi_deg.to_radians().tan() * normal / area) * area;
        for s in 0..100 {
            let t = 100 * k + s;
            let ripple = if s % 2 == 0 { 0.7 } else { -0.7 };
            let f = match s {
                0..40 => shear * s as f64 / 40.0,
                40..80 => shear + ripple,
                _ => 3.0 * shear,
            };
            let step = if with_step {
                format!("{},", k + 1)
            } else {
                String::new()
            };
            rows.push(format!("{prefix}{step}{t},{f},{}", normal + ripple));
        }
    }
    rows
}

fn run_in_dir(spec: &str, csv: &str) -> Result<LabResult, LabError> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("series.csv"), csv).unwrap();
    let test: LabTest = serde_json::from_str(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
    process(&test, dir.path())
}

/// Hanger-load steps with the 40..79 s window of each load.
fn hanger_steps() -> String {
    let steps: Vec<String> = LOADS
        .iter()
        .enumerate()
        .map(|(k, h)| {
            format!(
                r#"{{"hanger_load_kg":{h},"start_s":{},"end_s":{}}}"#,
                100 * k + 40,
                100 * k + 79
            )
        })
        .collect();
    format!("[{}]", steps.join(","))
}

#[test]
fn hanger_loads_and_time_windows_recover_the_line() {
    let mut csv = vec!["time_s,shear_force_n,normal_force_n".to_owned()];
    csv.extend(experiment_rows(25.0, 150.0, "", false));
    let spec = format!(
        r#"{{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,"steps":{}}}"#,
        hanger_steps()
    );
    let r = run_in_dir(&spec, &csv.join("\n")).unwrap();
    let phi = &r.quantities["wall_friction_angle"];
    // The window means are exact line values, so only rounding remains
    // (~1e-13 relative in the SVD fit).
    assert!((phi.value - 25.0).abs() < 1e-9, "{}", phi.value);
    assert_eq!(phi.n, 1);
    assert!(
        phi.notes.iter().any(|n| n.contains("slope standard error")),
        "{:?}",
        phi.notes
    );
    assert!(
        !phi.notes.iter().any(|n| n.contains("single replicate")),
        "{:?}",
        phi.notes
    );
    let ex = &r.details["experiments"][0];
    assert!((ex["intercept_kpa"].as_f64().unwrap() - 0.150).abs() < 1e-9);
    // σ of the lightest load: (1.5 + 0.5 + 0.3)·g / A = 3.18 kPa, as published.
    let s0 = ex["normal_stress_kpa"][0].as_f64().unwrap();
    assert!((s0 - 2.3 * G / ring_area() / 1000.0).abs() < 1e-12);
    assert!((s0 - 3.18).abs() < 0.005);
    assert_eq!(ex["steps"][0]["samples"], 40);
    assert!((r.details["ring_area_m2"].as_f64().unwrap() - ring_area()).abs() < 1e-15);
}

#[test]
fn step_ids_and_measured_normal_force_per_experiment() {
    let mut csv = vec!["experiment,step,time_s,shear_force_n,normal_force_n".to_owned()];
    csv.extend(experiment_rows(25.0, 150.0, "1,", true));
    csv.extend(experiment_rows(20.0, 0.0, "2,", true));
    // No hanger loads: σ is the window mean of normal_force_n / A. The step
    // id picks the load, the times trim it to the steady window.
    let steps: Vec<String> = (0..4)
        .map(|k| {
            format!(
                r#"{{"step":"{}","start_s":{},"end_s":{}}}"#,
                k + 1,
                100 * k + 40,
                100 * k + 79
            )
        })
        .collect();
    let spec = format!(
        r#"{{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,"ring_diameter_m":0.095,"steps":[{}]}}"#,
        steps.join(",")
    );
    let r = run_in_dir(&spec, &csv.join("\n")).unwrap();
    let phi = &r.quantities["wall_friction_angle"];
    assert_eq!(phi.n, 2);
    assert!((phi.replicates[0] - 25.0).abs() < 1e-9 && (phi.replicates[1] - 20.0).abs() < 1e-9);
    assert!((phi.value - 22.5).abs() < 1e-9);
    // Two experiments: the SEM is their scatter, |25 − 20|/2.
    assert!((phi.sem - 2.5).abs() < 1e-9, "{}", phi.sem);
    assert_eq!(r.details["experiments"][1]["experiment"], "2");
    assert_eq!(
        r.details["experiments"][1]["steps"][3]["normal_stress_from"],
        "normal_force_n"
    );
}

#[test]
fn window_outside_the_series_is_an_error() {
    let mut csv = vec!["time_s,shear_force_n".to_owned()];
    csv.extend(experiment_rows(25.0, 150.0, "", false).iter().map(|r| {
        // drop the normal-force column
        r.rsplit_once(',').unwrap().0.to_owned()
    }));
    let spec = r#"{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,
        "steps":[{"hanger_load_kg":1.5,"start_s":40,"end_s":79},{"hanger_load_kg":3.5,"start_s":1000,"end_s":1100}]}"#;
    let e = run_in_dir(spec, &csv.join("\n")).unwrap_err();
    assert!(matches!(e, LabError::NoRowsSelected { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("load step 2")
            && msg.contains("[1000, 1100]")
            && msg.contains("time_s from 0 to 399"),
        "{msg}"
    );

    // Step ids without a step column, and no hanger load without a normal
    // force column, name the missing column.
    let spec = r#"{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,
        "steps":[{"hanger_load_kg":1.5,"step":"1"},{"hanger_load_kg":3.5,"step":"2"}]}"#;
    let e = run_in_dir(spec, &csv.join("\n")).unwrap_err();
    assert!(
        matches!(&e, LabError::MissingColumn { column, .. } if column == "step"),
        "{e}"
    );
    let spec = r#"{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,
        "steps":[{"start_s":40,"end_s":79},{"start_s":140,"end_s":179}]}"#;
    let e = run_in_dir(spec, &csv.join("\n")).unwrap_err();
    assert!(
        matches!(&e, LabError::MissingColumn { column, .. } if column == "normal_force_n"),
        "{e}"
    );
}

#[test]
fn negative_shear_force_is_unphysical() {
    let csv = "time_s,shear_force_n\n0,-5\n1,-5\n2,-10\n3,-10\n";
    let spec = r#"{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,
        "steps":[{"hanger_load_kg":1.5,"start_s":0,"end_s":1},{"hanger_load_kg":3.5,"start_s":2,"end_s":3}]}"#;
    let e = run_in_dir(spec, csv).unwrap_err();
    assert!(
        matches!(e, LabError::Unphysical { line: Some(2), .. }),
        "{e}"
    );
    assert!(e.to_string().contains("negative"));
}

#[test]
fn one_noisy_experiment_takes_its_sem_from_the_fit() {
    // Offsets of a few newtons on the window means (pattern +, −, −, +) put
    // the four points off the line, so the slope has a nonzero standard error.
    let offsets = [2.0, -3.0, -3.0, 2.0];
    let mut csv = vec!["time_s,shear_force_n,normal_force_n".to_owned()];
    for (i, row) in experiment_rows(25.0, 150.0, "", false)
        .into_iter()
        .enumerate()
    {
        let (k, s) = (i / 100, i % 100);
        let mut cells: Vec<String> = row.split(',').map(str::to_owned).collect();
        if (40..80).contains(&s) {
            let f: f64 = cells[1].parse().unwrap();
            cells[1] = (f + offsets[k]).to_string();
        }
        csv.push(cells.join(","));
    }
    let spec = format!(
        r#"{{"kind":"wall_shear_series","file":"series.csv","material_mass_kg":0.3,"steps":{}}}"#,
        hanger_steps()
    );
    let r = run_in_dir(&spec, &csv.join("\n")).unwrap();
    let phi = &r.quantities["wall_friction_angle"];
    let fit_se = r.details["experiments"][0]["wall_friction_angle_fit_se_deg"]
        .as_f64()
        .unwrap();
    assert!(fit_se > 0.0);
    assert_eq!(phi.sem, fit_se);
    assert_eq!(
        phi.uncertainty, fit_se,
        "no reading error: the uncertainty is the SEM"
    );
    // The symmetric offset pattern leaves the slope close to tan 25°.
    assert!((phi.value - 25.0).abs() < 1.0, "{}", phi.value);
}
