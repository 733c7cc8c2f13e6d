//! The lab-test entries of a campaign file, as serde types.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::measured::Overrides;

/// Internal diameter of the Jenike shear ring in the dissertation (`docs/rigs.md`, "Jenike wall shear tester").
pub const DEFAULT_RING_DIAMETER_M: f64 = 0.095;
/// Mass of the Jenike lid/carrier that sits on the sample (`docs/rigs.md`, "Jenike wall shear tester").
pub const DEFAULT_CARRIER_MASS_KG: f64 = 0.5;
/// Standard gravity, m/s².
pub const DEFAULT_GRAVITY: f64 = 9.81;

fn default_carrier() -> f64 {
    DEFAULT_CARRIER_MASS_KG
}
fn default_gravity() -> f64 {
    DEFAULT_GRAVITY
}

/// One lab test of a campaign: which processing to run on which file.
///
/// Tagged by `kind` (snake_case variant name); unknown keys are rejected.
/// Paths are relative to the directory of the campaign file (the `base_dir`
/// of [`crate::process`]). `sem` and `reading_error` optionally override the
/// standard error of the mean and the reading error; their unit per kind is
/// listed in the crate docs.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LabTest {
    /// Drop test: columns `start_height_mm`, `rebound_height_mm`.
    DropTest {
        /// CSV file.
        file: PathBuf,
        /// SEM override (unit of e).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override (unit of e).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Dry inclined plane: columns `sliding_angle_deg`, `rolling_angle_deg`.
    InclinedPlane {
        /// CSV file.
        file: PathBuf,
        /// SEM override, degrees of angle (propagated to μ).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, degrees of angle (propagated to μ).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Moist inclined plane: column `sliding_angle_deg`.
    InclinedPlaneMoist {
        /// CSV file.
        file: PathBuf,
        /// SEM override, degrees.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, degrees.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Bulk density: columns `container_volume_m3`, `material_mass_kg`.
    BulkDensity {
        /// CSV file.
        file: PathBuf,
        /// SEM override, kg/m³.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, kg/m³.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Jenike wall shear from per-step means: columns `experiment`,
    /// `normal_stress_kpa`, `mean_shear_stress_kpa`.
    WallShearSteps {
        /// CSV file.
        file: PathBuf,
        /// SEM override, degrees of φ_w.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, degrees of φ_w.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Jenike wall shear from raw time series: columns `time_s`,
    /// `shear_force_n`, optionally `normal_force_n`, `step`, `experiment`.
    WallShearSeries {
        /// CSV file.
        file: PathBuf,
        /// The load steps, each with its averaging window (at least two).
        steps: Vec<ShearStep>,
        /// Mass of the sample above the shear plane, kg.
        material_mass_kg: f64,
        /// Mass of the lid/carrier, kg (default 0.5).
        #[serde(default = "default_carrier")]
        carrier_mass_kg: f64,
        /// Cross-section of the ring, m² (default: a 95 mm internal diameter).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        ring_area_m2: Option<f64>,
        /// Internal ring diameter, m, alternative to `ring_area_m2`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        ring_diameter_m: Option<f64>,
        /// Gravitational acceleration, m/s² (default 9.81).
        #[serde(default = "default_gravity")]
        gravity: f64,
        /// SEM override, degrees of φ_w.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, degrees of φ_w.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Angles of repose: one row of `test,material,condition,mean_deg,
    /// min_deg,max_deg,replicates,reading_error_deg`.
    ReposeAngle {
        /// CSV file.
        file: PathBuf,
        /// Value of the `test` column (e.g. `split_pipe`).
        test: String,
        /// Value of the `condition` column (e.g. `pipe_diameter_94mm`).
        condition: String,
        /// Value of the `material` column; needed when several materials share test + condition.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
        /// SEM override, degrees.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, degrees (replaces `reading_error_deg`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Silo discharge: columns `material,test,mass_kg,flow_time_s`
    /// (optionally `scale_flow_rate_kg_s`), plus an optional load-cell summary
    /// (`material,min_kg_s,max_kg_s,mean_kg_s`).
    SiloDischarge {
        /// CSV file with one row per discharge.
        file: PathBuf,
        /// Value of the `material` column.
        material: String,
        /// Load-cell summary CSV; when given, `mass_flow_rate` is its mean.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        loadcell_summary: Option<PathBuf>,
        /// SEM override, kg/s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, kg/s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Chute: columns `material,test,remaining_mass_kg`.
    ChuteRemainingMass {
        /// CSV file.
        file: PathBuf,
        /// Value of the `material` column.
        material: String,
        /// SEM override, kg.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, kg.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
    /// Sieve analysis: columns `size_min_mm,size_max_mm,retained_mass_kg`.
    ParticleSizeDistribution {
        /// CSV file.
        file: PathBuf,
        /// SEM override, percentage points.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sem: Option<f64>,
        /// Reading-error override, percentage points.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading_error: Option<f64>,
    },
}

/// One load step of a raw wall-shear series: how the normal stress is known
/// and which rows are averaged.
///
/// Rows are selected by `step` (matched against the file's `step` column)
/// and/or the time window `start_s ≤ time_s ≤ end_s`; at least one selector
/// is required. The normal stress is `(hanger_load_kg + carrier + material)·g
/// / area` when `hanger_load_kg` is given, else the window mean of the
/// `normal_force_n` column divided by the area.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShearStep {
    /// Hanger load, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hanger_load_kg: Option<f64>,
    /// Start of the steady averaging window, s (inclusive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// End of the steady averaging window, s (inclusive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// Load-step id in the file's `step` column (a YAML/JSON integer is
    /// accepted and compared as its decimal text).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "step_id"
    )]
    pub step: Option<String>,
}

/// Accept a step id written as a string or as an integer (`step: 2` in
/// YAML), since the CSV cell is compared as text either way.
fn step_id<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    struct V;
    impl serde::de::Visitor<'_> for V {
        type Value = Option<String>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a load-step id (string or integer)")
        }
        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
            Ok(Some(v.to_owned()))
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
            Ok(Some(v.to_string()))
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
            Ok(Some(v.to_string()))
        }
    }
    d.deserialize_any(V)
}

impl LabTest {
    /// The `kind` tag as written in the campaign.
    pub fn kind(&self) -> &'static str {
        match self {
            LabTest::DropTest { .. } => "drop_test",
            LabTest::InclinedPlane { .. } => "inclined_plane",
            LabTest::InclinedPlaneMoist { .. } => "inclined_plane_moist",
            LabTest::BulkDensity { .. } => "bulk_density",
            LabTest::WallShearSteps { .. } => "wall_shear_steps",
            LabTest::WallShearSeries { .. } => "wall_shear_series",
            LabTest::ReposeAngle { .. } => "repose_angle",
            LabTest::SiloDischarge { .. } => "silo_discharge",
            LabTest::ChuteRemainingMass { .. } => "chute_remaining_mass",
            LabTest::ParticleSizeDistribution { .. } => "particle_size_distribution",
        }
    }

    /// Every file the test reads, as written in the campaign (relative to
    /// the campaign directory); the CLI hashes them for cache keys.
    pub fn files(&self) -> Vec<&Path> {
        match self {
            LabTest::DropTest { file, .. }
            | LabTest::InclinedPlane { file, .. }
            | LabTest::InclinedPlaneMoist { file, .. }
            | LabTest::BulkDensity { file, .. }
            | LabTest::WallShearSteps { file, .. }
            | LabTest::WallShearSeries { file, .. }
            | LabTest::ReposeAngle { file, .. }
            | LabTest::ChuteRemainingMass { file, .. }
            | LabTest::ParticleSizeDistribution { file, .. } => vec![file.as_path()],
            LabTest::SiloDischarge {
                file,
                loadcell_summary,
                ..
            } => {
                let mut v = vec![file.as_path()];
                if let Some(l) = loadcell_summary {
                    v.push(l.as_path());
                }
                v
            }
        }
    }

    /// The campaign's uncertainty overrides for this test.
    pub fn overrides(&self) -> Overrides {
        let (sem, reading_error) = match self {
            LabTest::DropTest {
                sem, reading_error, ..
            }
            | LabTest::InclinedPlane {
                sem, reading_error, ..
            }
            | LabTest::InclinedPlaneMoist {
                sem, reading_error, ..
            }
            | LabTest::BulkDensity {
                sem, reading_error, ..
            }
            | LabTest::WallShearSteps {
                sem, reading_error, ..
            }
            | LabTest::WallShearSeries {
                sem, reading_error, ..
            }
            | LabTest::ReposeAngle {
                sem, reading_error, ..
            }
            | LabTest::SiloDischarge {
                sem, reading_error, ..
            }
            | LabTest::ChuteRemainingMass {
                sem, reading_error, ..
            }
            | LabTest::ParticleSizeDistribution {
                sem, reading_error, ..
            } => (*sem, *reading_error),
        };
        Overrides { sem, reading_error }
    }

    /// Names of the quantities [`crate::process`] will return, known from
    /// the spec alone so that a campaign's `test.quantity` references can be
    /// checked before any file is read. Empty for the size distribution,
    /// whose quantity names come from the sieve sizes in the file.
    pub fn quantity_names(&self) -> Vec<&'static str> {
        match self {
            LabTest::DropTest { .. } => vec!["e"],
            LabTest::InclinedPlane { .. } => vec!["mu_s", "mu_r", "sliding_angle", "rolling_angle"],
            LabTest::InclinedPlaneMoist { .. } => vec!["sliding_angle"],
            LabTest::BulkDensity { .. } => vec!["bulk_density"],
            LabTest::WallShearSteps { .. } | LabTest::WallShearSeries { .. } => {
                vec!["wall_friction_angle"]
            }
            LabTest::ReposeAngle { .. } => vec!["repose_angle"],
            // `mass_flow_rate_scale` exists only when the file has the
            // scale's column, so it is not promised here.
            LabTest::SiloDischarge {
                loadcell_summary, ..
            } => {
                let mut v = vec!["mass_flow_rate", "mass_flow_rate_weighed"];
                if loadcell_summary.is_some() {
                    v.push("mass_flow_rate_loadcell");
                }
                v
            }
            LabTest::ChuteRemainingMass { .. } => vec!["remaining_mass"],
            LabTest::ParticleSizeDistribution { .. } => Vec::new(),
        }
    }

    /// The quantity a calibration stage or validation normally targets, and
    /// the one `LabResult::primary` names (`None` for the size distribution,
    /// which has one quantity per fraction).
    pub fn primary_quantity(&self) -> Option<&'static str> {
        Some(match self {
            LabTest::DropTest { .. } => "e",
            LabTest::InclinedPlane { .. } => "mu_r",
            LabTest::InclinedPlaneMoist { .. } => "sliding_angle",
            LabTest::BulkDensity { .. } => "bulk_density",
            LabTest::WallShearSteps { .. } | LabTest::WallShearSeries { .. } => {
                "wall_friction_angle"
            }
            LabTest::ReposeAngle { .. } => "repose_angle",
            LabTest::SiloDischarge { .. } => "mass_flow_rate",
            LabTest::ChuteRemainingMass { .. } => "remaining_mass",
            LabTest::ParticleSizeDistribution { .. } => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<LabTest, serde_json::Error> {
        serde_json::from_str(s)
    }

    #[test]
    fn parses_every_kind() {
        let cases = [
            r#"{"kind":"drop_test","file":"a.csv"}"#,
            r#"{"kind":"inclined_plane","file":"a.csv","reading_error":1.0}"#,
            r#"{"kind":"inclined_plane_moist","file":"a.csv"}"#,
            r#"{"kind":"bulk_density","file":"a.csv","sem":2.0}"#,
            r#"{"kind":"wall_shear_steps","file":"a.csv"}"#,
            r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0.3,
                "steps":[{"hanger_load_kg":1.5,"start_s":10,"end_s":20},{"step":"2"}]}"#,
            r#"{"kind":"repose_angle","file":"a.csv","test":"full_pipe","condition":"c"}"#,
            r#"{"kind":"silo_discharge","file":"a.csv","material":"dry","loadcell_summary":"b.csv"}"#,
            r#"{"kind":"chute_remaining_mass","file":"a.csv","material":"dry"}"#,
            r#"{"kind":"particle_size_distribution","file":"a.csv"}"#,
        ];
        for c in cases {
            let t = parse(c).unwrap_or_else(|e| panic!("{c}: {e}"));
            // The kind tag we report is the one that was parsed.
            assert!(c.contains(&format!("\"{}\"", t.kind())), "{c}");
            // Serialising and parsing again is the identity.
            let back = parse(&serde_json::to_string(&t).unwrap()).unwrap();
            assert_eq!(t, back);
        }
    }

    #[test]
    fn unknown_keys_are_rejected() {
        // A typo in an override, a key of another kind, and a typo inside a step.
        for bad in [
            r#"{"kind":"drop_test","file":"a.csv","reading_eror":1.0}"#,
            r#"{"kind":"drop_test","file":"a.csv","material":"dry"}"#,
            r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0.3,
                "steps":[{"hanger_load":1.5,"start_s":10,"end_s":20}]}"#,
        ] {
            let err = parse(bad).expect_err(bad).to_string();
            assert!(err.contains("unknown field"), "{bad}: {err}");
        }
    }

    #[test]
    fn unknown_kind_and_missing_fields_are_rejected() {
        let err = parse(r#"{"kind":"drop_tests","file":"a.csv"}"#).unwrap_err();
        assert!(err.to_string().contains("unknown variant"), "{err}");
        let err =
            parse(r#"{"kind":"repose_angle","file":"a.csv","test":"full_pipe"}"#).unwrap_err();
        assert!(err.to_string().contains("condition"), "{err}");
        let err = parse(r#"{"file":"a.csv"}"#).unwrap_err();
        assert!(err.to_string().contains("kind"), "{err}");
    }

    #[test]
    fn integers_where_numbers_or_ids_are_expected() {
        // YAML users write `sem: 1` and `step: 2`.
        let t = parse(
            r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0,"sem":1,
                "steps":[{"step":2,"start_s":10,"end_s":20},{"step":"3b"}]}"#,
        )
        .unwrap();
        assert_eq!(t.overrides().sem, Some(1.0));
        let LabTest::WallShearSeries { steps, .. } = &t else {
            panic!("wrong variant")
        };
        assert_eq!(steps[0].step.as_deref(), Some("2"));
        assert_eq!(steps[1].step.as_deref(), Some("3b"));
        assert_eq!(steps[1].start_s, None);
        let err = parse(
            r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0,"steps":[{"step":[1]}]}"#,
        )
        .unwrap_err();
        assert!(err.to_string().contains("load-step id"), "{err}");
    }

    #[test]
    fn series_defaults() {
        let t = parse(
            r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0.3,"steps":[]}"#,
        )
        .unwrap();
        let LabTest::WallShearSeries {
            carrier_mass_kg,
            gravity,
            ring_area_m2,
            ..
        } = t
        else {
            panic!("wrong variant")
        };
        assert_eq!((carrier_mass_kg, gravity, ring_area_m2), (0.5, 9.81, None));
    }

    #[test]
    fn files_lists_every_input() {
        let t = parse(r#"{"kind":"silo_discharge","file":"a.csv","material":"dry","loadcell_summary":"b.csv"}"#)
            .unwrap();
        assert_eq!(t.files(), vec![Path::new("a.csv"), Path::new("b.csv")]);
        let t = parse(r#"{"kind":"silo_discharge","file":"a.csv","material":"dry"}"#).unwrap();
        assert_eq!(t.files(), vec![Path::new("a.csv")]);
        let t = parse(r#"{"kind":"drop_test","file":"x/y.csv","sem":0.1}"#).unwrap();
        assert_eq!(t.files(), vec![Path::new("x/y.csv")]);
        assert_eq!(t.overrides().sem, Some(0.1));
    }
}
