//! What a rig accepts and produces: its settings (names, types, ranges),
//! presets and responses, as a typed schema.
//!
//! Every engine answers [`crate::Engine::rig_schema`], so the pipeline can
//! check a campaign's settings and responses before anything runs, whichever
//! engine computes them (the embedded engine and LIGGGHTS read the schema
//! from the rig definition files; the `import` engine checks its CSV header
//! and the campaign against the same schema). The checks live here once;
//! an engine's own `validate_settings` may add engine-specific ones.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::{EngineError, PARAMETERS};

/// The type of one rig setting and the values it accepts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SettingKind {
    /// A finite number, optionally bounded (inclusive).
    Number {
        /// Smallest accepted value.
        min: Option<f64>,
        /// Largest accepted value.
        max: Option<f64>,
    },
    /// A string, optionally one of a fixed list.
    Text {
        /// Accepted values (`None`: any string).
        choices: Option<Vec<String>>,
    },
    /// `true` or `false`.
    Bool,
    /// A map from canonical parameter names to finite numbers (e.g. the
    /// parameters a fill state is made with).
    ParameterMap,
}

/// One declared setting of a rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingSchema {
    /// Type and accepted values.
    pub kind: SettingKind,
    /// Unit (`-` for none), for messages.
    pub unit: String,
}

impl SettingSchema {
    /// Check one value; the error says what is expected.
    pub fn check(&self, v: &Value) -> Result<(), String> {
        match &self.kind {
            SettingKind::Number { min, max } => {
                let x = v
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("expected a number [{}], got {v}", self.unit))?;
                if let Some(lo) = min
                    && x < *lo
                {
                    return Err(format!("{x} is below the minimum {lo} [{}]", self.unit));
                }
                if let Some(hi) = max
                    && x > *hi
                {
                    return Err(format!("{x} is above the maximum {hi} [{}]", self.unit));
                }
                Ok(())
            }
            SettingKind::Text { choices } => {
                let s = v
                    .as_str()
                    .ok_or_else(|| format!("expected a string, got {v}"))?;
                if let Some(c) = choices
                    && !c.iter().any(|x| x == s)
                {
                    return Err(format!("`{s}` is not one of {}", c.join(", ")));
                }
                Ok(())
            }
            SettingKind::Bool => v
                .as_bool()
                .map(|_| ())
                .ok_or_else(|| format!("expected true or false, got {v}")),
            SettingKind::ParameterMap => {
                let m = v
                    .as_object()
                    .ok_or_else(|| format!("expected a map of parameter values, got {v}"))?;
                for (k, x) in m {
                    if !PARAMETERS.contains(&k.as_str()) {
                        return Err(format!(
                            "`{k}` is not a canonical parameter ({})",
                            PARAMETERS.join(", ")
                        ));
                    }
                    if !x.as_f64().is_some_and(f64::is_finite) {
                        return Err(format!("`{k}`: expected a number, got {x}"));
                    }
                }
                Ok(())
            }
        }
    }
}

/// What a rig accepts (settings, presets) and what it measures (responses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigSchema {
    /// Canonical rig name.
    pub rig: String,
    /// Every setting by name. `preset` is not a setting: it names one of
    /// [`RigSchema::presets`].
    pub settings: BTreeMap<String, SettingSchema>,
    /// Preset names.
    pub presets: Vec<String>,
    /// The responses a run of this rig reports (canonical names, or those a
    /// rig file declares).
    pub responses: Vec<String>,
    /// The unit of every response (a rig file declares its own).
    #[serde(default)]
    pub response_units: BTreeMap<String, String>,
}

impl RigSchema {
    fn invalid(&self, field: &str, message: impl Into<String>) -> EngineError {
        EngineError::InvalidSetting {
            rig: self.rig.clone(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// `preset, a, b, ...`: every name a settings map may use.
    pub fn setting_names(&self) -> String {
        std::iter::once("preset")
            .chain(self.settings.keys().map(String::as_str))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Check one named setting (`preset` included).
    pub fn check_setting(&self, name: &str, v: &Value) -> Result<(), EngineError> {
        if name == "preset" {
            let p = v.as_str().ok_or_else(|| {
                self.invalid("preset", format!("expected a preset name, got {v}"))
            })?;
            if !self.presets.iter().any(|x| x == p) {
                return Err(self.invalid(
                    "preset",
                    format!(
                        "unknown preset `{p}`; rig `{}` defines {}",
                        self.rig,
                        self.presets.join(", ")
                    ),
                ));
            }
            return Ok(());
        }
        let def = self.settings.get(name).ok_or_else(|| {
            self.invalid(
                name,
                format!(
                    "unknown setting; rig `{}` has: {}",
                    self.rig,
                    self.setting_names()
                ),
            )
        })?;
        def.check(v).map_err(|m| self.invalid(name, m))
    }

    /// Check a settings map (a JSON object, or null for none): every name
    /// declared, every value of its type and in its range, the preset known.
    pub fn check_settings(&self, settings: &Value) -> Result<(), EngineError> {
        match settings {
            Value::Null => Ok(()),
            Value::Object(m) => m.iter().try_for_each(|(k, v)| self.check_setting(k, v)),
            other => Err(self.invalid(
                "<settings>",
                format!("expected a map of settings, got {other}"),
            )),
        }
    }

    /// Whether a run of this rig reports `response`.
    pub fn produces(&self, response: &str) -> bool {
        self.responses.iter().any(|r| r == response)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn schema() -> RigSchema {
        let mut settings = BTreeMap::new();
        settings.insert(
            "container".into(),
            SettingSchema {
                kind: SettingKind::Text {
                    choices: Some(vec!["small".into(), "large".into()]),
                },
                unit: "-".into(),
            },
        );
        settings.insert(
            "scale".into(),
            SettingSchema {
                kind: SettingKind::Number {
                    min: Some(0.05),
                    max: Some(4.0),
                },
                unit: "-".into(),
            },
        );
        settings.insert(
            "fill_params".into(),
            SettingSchema {
                kind: SettingKind::ParameterMap,
                unit: "-".into(),
            },
        );
        RigSchema {
            rig: "bulk_density".into(),
            settings,
            presets: vec!["full".into(), "quick".into()],
            responses: vec!["bulk_density".into()],
            response_units: Default::default(),
        }
    }

    #[test]
    fn names_types_ranges_and_presets_are_checked() {
        let s = schema();
        s.check_settings(&json!({"preset": "quick", "container": "large", "scale": 1}))
            .unwrap();
        s.check_settings(&Value::Null).unwrap();
        let err = s.check_settings(&json!({"contaner": "large"})).unwrap_err();
        let EngineError::InvalidSetting { field, message, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(field, "contaner");
        assert!(
            message.contains("preset, container, fill_params, scale"),
            "{message}"
        );
        for (bad, want) in [
            (json!({"container": "huge"}), "small, large"),
            (json!({"container": 1}), "expected a string"),
            (json!({"scale": 5}), "above the maximum 4"),
            (json!({"scale": "big"}), "expected a number"),
            (json!({"preset": "fast"}), "unknown preset `fast`"),
            (
                json!({"fill_params": {"mu": 1}}),
                "not a canonical parameter",
            ),
            (json!([1]), "expected a map of settings"),
        ] {
            let err = s.check_settings(&bad).unwrap_err().to_string();
            assert!(err.contains(want), "{bad}: {err}");
        }
    }

    #[test]
    fn responses_are_declared() {
        assert!(schema().produces("bulk_density"));
        assert!(!schema().produces("mass_flow_rate"));
    }
}
