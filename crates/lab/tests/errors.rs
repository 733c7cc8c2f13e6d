//! Every `LabError` variant, provoked by a small file in a temporary
//! campaign directory, with the message checked for what the user needs.

use std::path::Path;

use demflow_lab::{LabError, LabTest, process};

/// Write `files` (name, contents) into a fresh directory and process `spec`.
fn run(spec: &str, files: &[(&str, &str)]) -> LabError {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let test: LabTest = serde_json::from_str(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
    match process(&test, dir.path()) {
        Ok(r) => panic!("expected an error for {spec}, got {r:?}"),
        Err(e) => e,
    }
}

#[track_caller]
fn assert_mentions(e: &LabError, parts: &[&str]) {
    let msg = e.to_string();
    for p in parts {
        assert!(msg.contains(p), "message {msg:?} lacks {p:?}");
    }
}

const DROP: &str = r#"{"kind":"drop_test","file":"d.csv"}"#;

#[test]
fn missing_file_names_path_and_base() {
    let e = run(r#"{"kind":"drop_test","file":"lab/nope.csv"}"#, &[]);
    assert!(matches!(&e, LabError::MissingFile { path, resolved }
        if path == Path::new("lab/nope.csv") && resolved.ends_with("lab/nope.csv")));
    assert_mentions(
        &e,
        &[
            "lab/nope.csv",
            "relative to the directory of the campaign file",
        ],
    );
    // The load-cell summary is a file too.
    let e = run(
        r#"{"kind":"silo_discharge","file":"s.csv","material":"dry","loadcell_summary":"lc.csv"}"#,
        &[("s.csv", "material,test,mass_kg,flow_time_s\ndry,1,7,7\n")],
    );
    assert!(matches!(e, LabError::MissingFile { .. }), "{e}");
}

#[test]
fn unreadable_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("d.csv"), b"start_height_mm\n\xff\n").unwrap();
    let test: LabTest = serde_json::from_str(DROP).unwrap();
    let e = process(&test, dir.path()).unwrap_err();
    assert!(matches!(e, LabError::Io { .. }), "{e}");
    assert_mentions(&e, &["d.csv", "utf-8"]);
}

#[test]
fn only_regular_files_are_read() {
    // A directory, and a device that never ends (before: plan hung reading it).
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("d.csv")).unwrap();
    let test: LabTest = serde_json::from_str(DROP).unwrap();
    let e = process(&test, dir.path()).unwrap_err();
    assert!(matches!(e, LabError::Refused { .. }), "{e}");
    assert_mentions(&e, &["d.csv", "not a regular file (a directory)"]);
    let test: LabTest =
        serde_json::from_str(r#"{"kind":"drop_test","file":"/dev/zero"}"#).unwrap();
    let e = process(&test, dir.path()).unwrap_err();
    assert_mentions(&e, &["/dev/zero", "not a regular file (a character device)"]);
}

#[test]
fn duplicate_column_names_file_and_column() {
    // Before: the first `rebound_height_mm` (here the drop numbers) was read.
    let e = run(
        DROP,
        &[(
            "d.csv",
            "rebound_height_mm,start_height_mm,rebound_height_mm\n1,200,55\n",
        )],
    );
    assert!(matches!(e, LabError::DuplicateColumn { first: 1, second: 3, .. }), "{e}");
    assert_mentions(&e, &["d.csv", "`rebound_height_mm` appears twice"]);
}

#[test]
fn malformed_cell_names_line_column_text_expectation() {
    let e = run(
        DROP,
        &[(
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n1,200,55\n2,2oo,40\n",
        )],
    );
    match &e {
        LabError::MalformedRow {
            line, column, text, ..
        } => {
            assert_eq!(
                (*line, column.as_str(), text.as_str()),
                (3, "start_height_mm", "2oo")
            );
        }
        other => panic!("wrong error {other}"),
    }
    assert_mentions(
        &e,
        &["d.csv:3", "start_height_mm", "\"2oo\"", "drop height in mm"],
    );
    // Non-finite numbers are malformed too, and blank lines do not shift the count.
    let e = run(
        DROP,
        &[(
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n\n1,200,NaN\n",
        )],
    );
    assert!(matches!(e, LabError::MalformedRow { line: 3, .. }), "{e}");
}

#[test]
fn malformed_row_with_wrong_field_count() {
    let e = run(
        DROP,
        &[(
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n1,200,55\n2,200\n",
        )],
    );
    assert!(
        matches!(&e, LabError::MalformedRow { line: 3, column, .. } if column == "(row)"),
        "{e}"
    );
    assert_mentions(&e, &["3 comma-separated fields"]);
}

#[test]
fn empty_required_cell_is_malformed_but_empty_optional_min_is_not() {
    let e = run(
        DROP,
        &[("d.csv", "test,start_height_mm,rebound_height_mm\n1,200,\n")],
    );
    assert!(matches!(e, LabError::MalformedRow { line: 2, .. }), "{e}");
    // In the repose table an empty min is missing data (tested on the
    // published file in published.rs); an empty mean is not.
    let e = run(
        r#"{"kind":"repose_angle","file":"r.csv","test":"t","condition":"c"}"#,
        &[(
            "r.csv",
            "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\nt,dry,c,,1,2,3,1\n",
        )],
    );
    assert!(
        matches!(&e, LabError::MalformedRow { column, .. } if column == "mean_deg"),
        "{e}"
    );
    let e = run(
        r#"{"kind":"repose_angle","file":"r.csv","test":"t","condition":"c"}"#,
        &[(
            "r.csv",
            "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\nt,dry,c,30,1,40,three,1\n",
        )],
    );
    assert!(
        matches!(&e, LabError::MalformedRow { column, .. } if column == "replicates"),
        "{e}"
    );
}

#[test]
fn missing_column_lists_present_columns() {
    let e = run(DROP, &[("d.csv", "test,h0,rebound_height_mm\n1,200,55\n")]);
    assert!(
        matches!(&e, LabError::MissingColumn { column, .. } if column == "start_height_mm"),
        "{e}"
    );
    assert_mentions(&e, &["start_height_mm", "h0, rebound_height_mm"]);
}

#[test]
fn header_only_file() {
    let e = run(
        DROP,
        &[("d.csv", "test,start_height_mm,rebound_height_mm\n")],
    );
    assert!(matches!(e, LabError::NoData { .. }), "{e}");
}

#[test]
fn no_rows_selected_names_selector_and_values() {
    let e = run(
        r#"{"kind":"chute_remaining_mass","file":"c.csv","material":"wet"}"#,
        &[(
            "c.csv",
            "material,test,remaining_mass_kg\ndry,1,0.8\nmoist,1,1.1\ndry,2,0.9\n",
        )],
    );
    match &e {
        LabError::NoRowsSelected {
            selector, present, ..
        } => {
            assert!(selector.contains("material = \"wet\""), "{selector}");
            assert_eq!(present, &["dry", "moist"]);
        }
        other => panic!("wrong error {other}"),
    }
    let repose = "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\n\
                  full_pipe,dry,d94,36,34,40,3,1\n";
    let e = run(
        r#"{"kind":"repose_angle","file":"r.csv","test":"full_pipe","condition":"d110"}"#,
        &[("r.csv", repose)],
    );
    assert!(matches!(e, LabError::NoRowsSelected { .. }), "{e}");
    assert_mentions(&e, &["condition = \"d110\"", "full_pipe/dry/d94"]);
}

#[test]
fn ambiguous_selection_asks_for_material() {
    let repose = "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\n\
                  split,dry,d94,21,,23,3,1\nsplit,moist,d94,25,23,27,3,1\n";
    let e = run(
        r#"{"kind":"repose_angle","file":"r.csv","test":"split","condition":"d94"}"#,
        &[("r.csv", repose)],
    );
    assert!(
        matches!(&e, LabError::AmbiguousSelection { lines, .. } if lines == &[2, 3]),
        "{e}"
    );
    assert_mentions(&e, &["material"]);
    let lc = "material,min_kg_s,max_kg_s,mean_kg_s\ndry,1,1.1,1.05\ndry,1,1.2,1.1\n";
    let e = run(
        r#"{"kind":"silo_discharge","file":"s.csv","material":"dry","loadcell_summary":"lc.csv"}"#,
        &[
            ("s.csv", "material,test,mass_kg,flow_time_s\ndry,1,7,7\n"),
            ("lc.csv", lc),
        ],
    );
    assert!(matches!(e, LabError::AmbiguousSelection { .. }), "{e}");
}

#[test]
fn unphysical_values() {
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            DROP,
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n1,200,55\n2,200,210\n",
            "higher than the drop",
        ),
        (
            DROP,
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n1,0,0\n",
            "drop height must be > 0",
        ),
        (
            DROP,
            "d.csv",
            "test,start_height_mm,rebound_height_mm\n1,200,-5\n",
            "cannot be negative",
        ),
        (
            r#"{"kind":"bulk_density","file":"b.csv"}"#,
            "b.csv",
            "test,container_volume_m3,material_mass_kg\n1,6e-5,-0.11\n",
            "material_mass_kg = -0.11",
        ),
        (
            r#"{"kind":"bulk_density","file":"b.csv"}"#,
            "b.csv",
            "test,container_volume_m3,material_mass_kg\n1,-6e-5,0.11\n",
            "a volume must be > 0",
        ),
        (
            r#"{"kind":"inclined_plane","file":"i.csv"}"#,
            "i.csv",
            "test,sliding_angle_deg,rolling_angle_deg\n1,24,8\n2,90,5\n",
            "[0, 90)",
        ),
        (
            r#"{"kind":"inclined_plane_moist","file":"i.csv"}"#,
            "i.csv",
            "test,sliding_angle_deg\n1,-1\n",
            "sliding_angle_deg = -1",
        ),
        (
            r#"{"kind":"chute_remaining_mass","file":"c.csv","material":"dry"}"#,
            "c.csv",
            "material,test,remaining_mass_kg\ndry,1,-0.8\n",
            "cannot be negative",
        ),
        (
            r#"{"kind":"silo_discharge","file":"s.csv","material":"dry"}"#,
            "s.csv",
            "material,test,mass_kg,flow_time_s\ndry,1,7,0\n",
            "discharge time must be > 0",
        ),
        (
            r#"{"kind":"repose_angle","file":"r.csv","test":"t","condition":"c"}"#,
            "r.csv",
            "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\nt,dry,c,30,32,40,3,1\n",
            "min <= mean <= max",
        ),
        (
            r#"{"kind":"repose_angle","file":"r.csv","test":"t","condition":"c"}"#,
            "r.csv",
            "test,material,condition,mean_deg,min_deg,max_deg,replicates,reading_error_deg\nt,dry,c,95,,,3,1\n",
            "[0, 90)",
        ),
        (
            r#"{"kind":"wall_shear_steps","file":"w.csv"}"#,
            "w.csv",
            "experiment,normal_stress_kpa,mean_shear_stress_kpa\n1,3,2\n1,6,1\n",
            "negative wall friction angle",
        ),
        (
            r#"{"kind":"wall_shear_steps","file":"w.csv"}"#,
            "w.csv",
            "experiment,normal_stress_kpa,mean_shear_stress_kpa\n1,-3,2\n1,6,1\n",
            "normal_stress_kpa = -3",
        ),
        (
            r#"{"kind":"particle_size_distribution","file":"p.csv"}"#,
            "p.csv",
            "size_min_mm,size_max_mm,retained_mass_kg\n2.8,2.0,0.1\n",
            "size_min_mm < size_max_mm",
        ),
        (
            r#"{"kind":"particle_size_distribution","file":"p.csv"}"#,
            "p.csv",
            "size_min_mm,size_max_mm,retained_mass_kg\n2.0,2.8,0\n",
            "sum to 0",
        ),
    ];
    for (spec, name, text, needle) in cases {
        let e = run(spec, &[(name, text)]);
        assert!(matches!(e, LabError::Unphysical { .. }), "{spec}: {e}");
        assert_mentions(&e, &[needle, name]);
    }
    // The offending line is named.
    let e = run(DROP, &[("d.csv", cases[0].2)]);
    assert!(
        matches!(e, LabError::Unphysical { line: Some(3), .. }),
        "{e}"
    );
    assert_mentions(&e, &["d.csv:3"]);
}

#[test]
fn invalid_spec() {
    let d = [(
        "d.csv",
        "test,start_height_mm,rebound_height_mm\n1,200,55\n",
    )];
    let e = run(r#"{"kind":"drop_test","file":"d.csv","sem":-0.1}"#, &d);
    assert!(
        matches!(
            e,
            LabError::InvalidSpec {
                kind: "drop_test",
                ..
            }
        ),
        "{e}"
    );
    assert_mentions(&e, &["`sem` = -0.1"]);
    let series = "time_s,shear_force_n\n0,1\n";
    for (spec, needle) in [
        (
            r#"{"kind":"wall_shear_series","file":"s.csv","material_mass_kg":0.3,"steps":[{"hanger_load_kg":1.5,"start_s":0,"end_s":1}]}"#,
            "at least 2",
        ),
        (
            r#"{"kind":"wall_shear_series","file":"s.csv","material_mass_kg":0.3,"ring_area_m2":0.007,"ring_diameter_m":0.095,
                "steps":[{"hanger_load_kg":1.5,"start_s":0,"end_s":1},{"hanger_load_kg":3.5,"start_s":2,"end_s":3}]}"#,
            "not both",
        ),
        (
            r#"{"kind":"wall_shear_series","file":"s.csv","material_mass_kg":0.3,
                "steps":[{"hanger_load_kg":1.5},{"hanger_load_kg":3.5,"start_s":2,"end_s":3}]}"#,
            "step 1 selects no rows",
        ),
        (
            r#"{"kind":"wall_shear_series","file":"s.csv","material_mass_kg":0.3,
                "steps":[{"hanger_load_kg":1.5,"start_s":5,"end_s":1},{"hanger_load_kg":3.5,"start_s":2,"end_s":3}]}"#,
            "must be < end_s",
        ),
        (
            r#"{"kind":"wall_shear_series","file":"s.csv","material_mass_kg":-0.3,
                "steps":[{"hanger_load_kg":1.5,"start_s":0,"end_s":1},{"hanger_load_kg":3.5,"start_s":2,"end_s":3}]}"#,
            "material_mass_kg",
        ),
    ] {
        let e = run(spec, &[("s.csv", series)]);
        assert!(
            matches!(
                e,
                LabError::InvalidSpec {
                    kind: "wall_shear_series",
                    ..
                }
            ),
            "{e}"
        );
        assert_mentions(&e, &[needle]);
    }
}

#[test]
fn fit_failures_name_the_experiment() {
    // One load per experiment cannot define a line.
    let e = run(
        r#"{"kind":"wall_shear_steps","file":"w.csv"}"#,
        &[(
            "w.csv",
            "experiment,normal_stress_kpa,mean_shear_stress_kpa\n1,3,1\n1,6,2\n2,3,1\n",
        )],
    );
    assert!(matches!(e, LabError::Fit { .. }), "{e}");
    assert_mentions(&e, &["w.csv", "experiment 2"]);
    // Four loads at one stress: singular.
    let e = run(
        r#"{"kind":"wall_shear_steps","file":"w.csv"}"#,
        &[(
            "w.csv",
            "experiment,normal_stress_kpa,mean_shear_stress_kpa\n1,3,1\n1,3,1.1\n1,3,1.2\n",
        )],
    );
    assert!(matches!(e, LabError::Fit { .. }), "{e}");
}
