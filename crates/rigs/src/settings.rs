//! Rig definition files (`rigs/<rig>.yaml`) and the resolution of a
//! request's settings against them.
//!
//! A rig file declares every setting of a rig with its default (the
//! dissertation's value, or a documented choice where the dissertation is
//! silent), its unit and a comment, plus named presets (`full`: the
//! dissertation's values; `quick`: scaled for a fast end-to-end campaign).
//! A request's settings are resolved as *defaults ← preset ← explicit
//! settings*: campaign settings override preset values. Unknown settings
//! are errors that name the rig and the field.
//!
//! The files are embedded at compile time, so the binary works from any
//! directory, and their content is hashed into the engine version: editing
//! a default or a preset invalidates every cached result of the rig.

use std::collections::BTreeMap;

use demflow_engine_api::EngineError;
use serde::Deserialize;
use serde_json::Value;

/// The embedded rig files, by canonical rig name.
pub const RIG_FILES: [(&str, &str); 8] = [
    (
        "bulk_density",
        include_str!("../../../rigs/bulk_density.yaml"),
    ),
    ("wall_shear", include_str!("../../../rigs/wall_shear.yaml")),
    ("full_pipe", include_str!("../../../rigs/full_pipe.yaml")),
    ("split_pipe", include_str!("../../../rigs/split_pipe.yaml")),
    (
        "double_cell",
        include_str!("../../../rigs/double_cell.yaml"),
    ),
    (
        "inclined_plane",
        include_str!("../../../rigs/inclined_plane.yaml"),
    ),
    ("silo", include_str!("../../../rigs/silo.yaml")),
    ("chute", include_str!("../../../rigs/chute.yaml")),
];

/// One declared setting of a rig.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettingDef {
    /// Default value (its JSON type is the setting's type: number, string,
    /// boolean or a map of parameter values).
    pub default: Value,
    /// Unit (`-` for none).
    pub unit: String,
    /// What the setting does and where its default comes from.
    pub doc: String,
    /// Smallest accepted value (numbers).
    #[serde(default)]
    pub min: Option<f64>,
    /// Largest accepted value (numbers).
    #[serde(default)]
    pub max: Option<f64>,
    /// Accepted values (strings).
    #[serde(default)]
    pub choices: Option<Vec<String>>,
}

/// A parsed rig file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// Canonical rig name (must match the file name).
    pub rig: String,
    /// What the rig is the twin of.
    pub description: String,
    /// Every setting.
    pub settings: BTreeMap<String, SettingDef>,
    /// Named presets: setting name → value.
    pub presets: BTreeMap<String, BTreeMap<String, Value>>,
}

fn invalid(rig: &str, field: &str, message: impl Into<String>) -> EngineError {
    EngineError::InvalidSetting {
        rig: rig.into(),
        field: field.into(),
        message: message.into(),
    }
}

impl RigFile {
    /// Parses and checks the embedded file of `rig`.
    pub fn load(rig: &str) -> Result<RigFile, EngineError> {
        let (_, text) =
            RIG_FILES
                .iter()
                .find(|(r, _)| *r == rig)
                .ok_or_else(|| EngineError::UnknownRig {
                    engine: "embedded".into(),
                    rig: rig.into(),
                    known: demflow_engine_api::RIGS.join(", "),
                })?;
        let file: RigFile = serde_saphyr::from_str(text).map_err(|e| {
            invalid(
                rig,
                "<rig file>",
                format!("rigs/{rig}.yaml does not parse: {e}"),
            )
        })?;
        if file.rig != rig {
            return Err(invalid(
                rig,
                "rig",
                format!("rigs/{rig}.yaml declares rig `{}`", file.rig),
            ));
        }
        for (name, def) in &file.settings {
            check_value(rig, name, def, &def.default).map_err(|e| {
                invalid(
                    rig,
                    name,
                    format!("rigs/{rig}.yaml: the default is invalid: {e}"),
                )
            })?;
        }
        for preset in ["full", "quick"] {
            if !file.presets.contains_key(preset) {
                return Err(invalid(
                    rig,
                    "presets",
                    format!("rigs/{rig}.yaml lacks the `{preset}` preset"),
                ));
            }
        }
        for (pname, values) in &file.presets {
            for (k, v) in values {
                let def = file.settings.get(k).ok_or_else(|| {
                    invalid(
                        rig,
                        k,
                        format!("rigs/{rig}.yaml preset `{pname}` sets an undeclared setting"),
                    )
                })?;
                check_value(rig, k, def, v).map_err(|e| {
                    invalid(rig, k, format!("rigs/{rig}.yaml preset `{pname}`: {e}"))
                })?;
            }
        }
        Ok(file)
    }
}

/// Checks one value against its declaration; the error text says what is expected.
fn check_value(_rig: &str, _name: &str, def: &SettingDef, v: &Value) -> Result<(), String> {
    match &def.default {
        Value::Number(_) => {
            let x = v
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("expected a number [{}], got {v}", def.unit))?;
            if let Some(lo) = def.min
                && x < lo
            {
                return Err(format!("{x} is below the minimum {lo} [{}]", def.unit));
            }
            if let Some(hi) = def.max
                && x > hi
            {
                return Err(format!("{x} is above the maximum {hi} [{}]", def.unit));
            }
            Ok(())
        }
        Value::String(_) => {
            let s = v
                .as_str()
                .ok_or_else(|| format!("expected a string, got {v}"))?;
            if let Some(c) = &def.choices
                && !c.iter().any(|x| x == s)
            {
                return Err(format!("`{s}` is not one of {}", c.join(", ")));
            }
            Ok(())
        }
        Value::Bool(_) => v
            .as_bool()
            .map(|_| ())
            .ok_or_else(|| format!("expected true or false, got {v}")),
        Value::Object(_) => {
            let m = v
                .as_object()
                .ok_or_else(|| format!("expected a map of parameter values, got {v}"))?;
            for (k, x) in m {
                if !demflow_engine_api::PARAMETERS.contains(&k.as_str()) {
                    return Err(format!(
                        "`{k}` is not a canonical parameter ({})",
                        demflow_engine_api::PARAMETERS.join(", ")
                    ));
                }
                if !x.as_f64().is_some_and(f64::is_finite) {
                    return Err(format!("`{k}`: expected a number, got {x}"));
                }
            }
            Ok(())
        }
        other => Err(format!("rig files may not declare a {other} default")),
    }
}

/// A rig's settings after resolution: every declared setting has a value.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Canonical rig name.
    pub rig: String,
    /// Preset applied (`full` when none was named).
    pub preset: String,
    /// Every setting's value.
    pub values: BTreeMap<String, Value>,
}

impl Settings {
    /// Resolves `request` (a JSON object or null) for `rig`: defaults, then
    /// the named preset (`preset` key, default `full`), then every other key.
    pub fn resolve(rig: &str, request: &Value) -> Result<Settings, EngineError> {
        let file = RigFile::load(rig)?;
        let empty = serde_json::Map::new();
        let obj = match request {
            Value::Null => &empty,
            Value::Object(m) => m,
            other => {
                return Err(invalid(
                    rig,
                    "<settings>",
                    format!("expected a map of settings, got {other}"),
                ));
            }
        };
        let preset = match obj.get("preset") {
            None => "full".to_string(),
            Some(Value::String(p)) => p.clone(),
            Some(other) => {
                return Err(invalid(
                    rig,
                    "preset",
                    format!("expected a preset name, got {other}"),
                ));
            }
        };
        let preset_values = file.presets.get(&preset).ok_or_else(|| {
            invalid(
                rig,
                "preset",
                format!(
                    "unknown preset `{preset}`; rigs/{rig}.yaml defines {}",
                    file.presets.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        let mut values: BTreeMap<String, Value> = file
            .settings
            .iter()
            .map(|(k, d)| (k.clone(), d.default.clone()))
            .collect();
        for (k, v) in preset_values {
            values.insert(k.clone(), v.clone());
        }
        for (k, v) in obj {
            if k == "preset" {
                continue;
            }
            let def = file.settings.get(k).ok_or_else(|| {
                invalid(
                    rig,
                    k,
                    format!(
                        "unknown setting; rig `{rig}` has: preset, {}",
                        file.settings.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                )
            })?;
            check_value(rig, k, def, v).map_err(|m| invalid(rig, k, m))?;
            values.insert(k.clone(), v.clone());
        }
        Ok(Settings {
            rig: rig.into(),
            preset,
            values,
        })
    }

    /// A number setting.
    pub fn f64(&self, name: &str) -> f64 {
        self.values
            .get(name)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("rig `{}` has no number setting `{name}`", self.rig))
    }

    /// A string setting.
    pub fn str(&self, name: &str) -> &str {
        self.values
            .get(name)
            .and_then(Value::as_str)
            .unwrap_or_else(|| panic!("rig `{}` has no string setting `{name}`", self.rig))
    }

    /// A parameter-map setting (e.g. `fill_params`).
    pub fn params(&self, name: &str) -> BTreeMap<String, f64> {
        self.values
            .get(name)
            .and_then(Value::as_object)
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| v.as_f64().map(|x| (k.clone(), x)))
                    .collect()
            })
            .unwrap_or_else(|| panic!("rig `{}` has no parameter-map setting `{name}`", self.rig))
    }

    /// The settings as a JSON object (for details and fill keys).
    pub fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        m.insert("preset".into(), Value::String(self.preset.clone()));
        for (k, v) in &self.values {
            m.insert(k.clone(), v.clone());
        }
        Value::Object(m)
    }

    /// The subset of settings named in `keys`, as a JSON object.
    pub fn subset(&self, keys: &[&str]) -> Value {
        let mut m = serde_json::Map::new();
        for k in keys {
            if let Some(v) = self.values.get(*k) {
                m.insert((*k).to_string(), v.clone());
            }
        }
        Value::Object(m)
    }
}

/// A hash of every embedded rig file (part of the engine version).
pub fn rig_files_hash() -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (name, text) in RIG_FILES {
        for b in name.bytes().chain([0u8]).chain(text.bytes()).chain([0u8]) {
            // FNV-1a: stable across Rust versions, unlike DefaultHasher.
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}
