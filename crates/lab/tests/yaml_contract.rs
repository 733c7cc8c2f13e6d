//! The `LabTest` contract as the CLI sees it: parsed from campaign YAML with
//! serde-saphyr (internally tagged enums buffer their content, so unknown-key
//! rejection and integer-to-float conversion depend on the parser).

use std::collections::BTreeMap;
use std::path::Path;

use demflow_lab::LabTest;

#[test]
fn lab_section_of_a_campaign() {
    let yaml = r#"
drop_pp: {kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}
plane:
  kind: inclined_plane
  file: lab/iron-ore/inclined_plane_dry.csv
  reading_error: 1        # degrees, an integer in YAML
split_moist:
  kind: repose_angle
  file: lab/iron-ore/angles_of_repose.csv
  test: split_pipe
  condition: pipe_diameter_94mm
  material: moist_1.2pct
silo_dry:
  kind: silo_discharge
  file: lab/iron-ore/silo_discharge.csv
  material: dry
  loadcell_summary: lab/iron-ore/silo_discharge_loadcell_summary.csv
series:
  kind: wall_shear_series
  file: shear.csv
  material_mass_kg: 0.3
  steps:
    - {hanger_load_kg: 1.5, start_s: 40, end_s: 79}
    - {hanger_load_kg: 3.5, step: 2}
"#;
    let lab: BTreeMap<String, LabTest> = serde_saphyr::from_str(yaml).unwrap();
    assert_eq!(lab["drop_pp"].kind(), "drop_test");
    assert_eq!(lab["plane"].overrides().reading_error, Some(1.0));
    assert_eq!(
        lab["silo_dry"].files(),
        vec![
            Path::new("lab/iron-ore/silo_discharge.csv"),
            Path::new("lab/iron-ore/silo_discharge_loadcell_summary.csv")
        ]
    );
    let LabTest::ReposeAngle { material, .. } = &lab["split_moist"] else {
        panic!("wrong variant")
    };
    assert_eq!(material.as_deref(), Some("moist_1.2pct"));
    let LabTest::WallShearSeries {
        steps,
        carrier_mass_kg,
        ..
    } = &lab["series"]
    else {
        panic!("wrong variant")
    };
    assert_eq!(
        (steps[0].start_s, steps[1].step.as_deref()),
        (Some(40.0), Some("2"))
    );
    assert_eq!(*carrier_mass_kg, 0.5);
}

#[test]
fn unknown_keys_are_rejected_in_yaml() {
    for yaml in [
        "kind: drop_test\nfile: a.csv\nreading_eror: 1\n",
        "kind: chute_remaining_mass\nfile: a.csv\nmaterial: dry\ncondition: x\n",
        "kind: wall_shear_series\nfile: a.csv\nmaterial_mass_kg: 0.3\nsteps:\n  - {hanger_load: 1.5, start_s: 0, end_s: 1}\n",
    ] {
        let err = serde_saphyr::from_str::<LabTest>(yaml)
            .expect_err(yaml)
            .to_string();
        assert!(err.contains("unknown field"), "{yaml}: {err}");
    }
    let err = serde_saphyr::from_str::<LabTest>("kind: drop\nfile: a.csv\n").unwrap_err();
    assert!(err.to_string().contains("unknown variant"), "{err}");
}
