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

use demflow_engine_api::{EngineError, RigSchema, SettingKind, SettingSchema};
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
#[derive(Debug, Clone, PartialEq, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// Canonical rig name (must match the file name).
    pub rig: String,
    /// What the rig is the twin of.
    pub description: String,
    /// The canonical responses a run of this rig reports.
    pub responses: Vec<String>,
    /// Every setting.
    pub settings: BTreeMap<String, SettingDef>,
    /// Named presets: setting name → value.
    pub presets: BTreeMap<String, BTreeMap<String, Value>>,
    /// The procedure as data (`docs/rigs.md`, "Rig files"); the built-in
    /// rigs without one run their Rust module.
    #[serde(default)]
    pub procedure: Option<crate::procedure::Procedure>,
    /// Where the file came from (`rigs/<rig>.yaml` or its path), for messages.
    #[serde(skip)]
    pub origin: String,
}

/// Settings every procedure rig declares: the scene's time step reads them.
pub const PROCEDURE_REQUIRED_SETTINGS: &[&str] = &["dt", "dt_factor"];

/// Names that would make a rig setting change the particle model. No rig
/// declares them: the particle model is the campaign's (box 4), one for
/// every rig; a request that still sets one gets [`particle_setting_error`].
pub const PARTICLE_MODEL_SETTINGS: &[&str] = &["particle_scale"];

/// What to do instead of setting the particle model per rig.
pub fn particle_setting_error(name: &str) -> String {
    format!(
        "`{name}` is not a rig setting: the particle model belongs to the campaign and every rig simulates the same one. Declare the model once in the campaign's `particle:` block, e.g. `particle: {{scale: 2.0, spheres: [...]}}` for ×2 coarse-grained clumps (docs/campaign.md), or run one rig with `demflow rig RIG --particle-scale 2.0`"
    )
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
        let file = RigFile::parse(text, &format!("rigs/{rig}.yaml"))?;
        if file.rig != rig {
            return Err(invalid(
                rig,
                "rig",
                format!("rigs/{rig}.yaml declares rig `{}`", file.rig),
            ));
        }
        Ok(file)
    }

    /// Reads and checks a rig file outside the build (`--rig-file`, a
    /// campaign's `rigs: {NAME: {file: PATH}}`).
    pub fn from_path(path: &std::path::Path) -> Result<RigFile, EngineError> {
        let text = std::fs::read_to_string(path).map_err(|source| EngineError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let file = RigFile::parse(&text, &path.display().to_string())?;
        if file.procedure.is_none() {
            return Err(invalid(
                &file.rig,
                "procedure",
                format!(
                    "{}: a rig file outside the build needs a `procedure:` section (docs/rigs.md, \"Rig files\")",
                    file.origin
                ),
            ));
        }
        if demflow_engine_api::RIGS.contains(&file.rig.as_str()) {
            return Err(invalid(
                &file.rig,
                "rig",
                format!(
                    "{}: `{}` is a built-in rig's name; give the file's rig another name",
                    file.origin, file.rig
                ),
            ));
        }
        Ok(file)
    }

    /// Parses and checks a rig file's text; `origin` names it in messages.
    pub fn parse(text: &str, origin: &str) -> Result<RigFile, EngineError> {
        let name_guess = std::path::Path::new(origin)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or(origin)
            .to_string();
        let mut file: RigFile = serde_saphyr::from_str(text).map_err(|e| {
            invalid(
                &name_guess,
                "<rig file>",
                format!("{origin} does not parse: {e}"),
            )
        })?;
        file.origin = origin.to_string();
        let rig = file.rig.clone();
        let rig = rig.as_str();
        if rig.is_empty() || !rig.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(invalid(
                rig,
                "rig",
                format!("{origin}: `{rig}`: a rig name is letters, digits and _"),
            ));
        }
        if file.responses.is_empty() {
            return Err(invalid(
                rig,
                "responses",
                format!("{origin} declares no responses"),
            ));
        }
        if let Some(p) = &file.procedure {
            let declared: Vec<&String> = p.measure.keys().collect();
            let listed: Vec<&String> = {
                let mut l: Vec<&String> = file.responses.iter().collect();
                l.sort();
                l
            };
            if declared != listed {
                return Err(invalid(
                    rig,
                    "responses",
                    format!(
                        "{origin}: `responses` lists {listed:?} but `procedure.measure` measures {declared:?}; they must be the same"
                    ),
                ));
            }
            for (name, m) in &p.measure {
                if let Some(unit) = demflow_engine_api::response_unit(name)
                    && unit != m.unit
                {
                    return Err(invalid(
                        rig,
                        &format!("procedure.measure.{name}.unit"),
                        format!(
                            "{origin}: `{name}` is a canonical response in {unit}, not {}",
                            m.unit
                        ),
                    ));
                }
            }
            for k in PROCEDURE_REQUIRED_SETTINGS {
                if !file.settings.contains_key(*k) {
                    return Err(invalid(
                        rig,
                        &format!("settings.{k}"),
                        format!(
                            "{origin}: a procedure rig declares `dt_factor` (time step as a fraction of the Rayleigh time) and `dt` (a fixed time step; 0 = dt_factor); `{k}` is missing"
                        ),
                    ));
                }
            }
            let names: Vec<&str> = file.settings.keys().map(String::as_str).collect();
            p.check(&names)
                .map_err(|pr| invalid(rig, &pr.field, format!("{origin}: {}", pr.message)))?;
        }
        for r in &file.responses {
            if demflow_engine_api::response_unit(r).is_none() && file.procedure.is_none() {
                return Err(invalid(
                    rig,
                    "responses",
                    format!(
                        "{origin} declares `{r}`, which is not a canonical response; a rig file declares its own responses in `procedure.measure` with their units"
                    ),
                ));
            }
        }
        for (name, def) in &file.settings {
            if PARTICLE_MODEL_SETTINGS.contains(&name.as_str()) {
                return Err(invalid(
                    rig,
                    name,
                    format!(
                        "{origin} declares a particle-model setting; {}",
                        particle_setting_error(name)
                    ),
                ));
            }
            def.schema()
                .map_err(|e| invalid(rig, name, format!("{origin}: {e}")))?
                .check(&def.default)
                .map_err(|e| {
                    invalid(rig, name, format!("{origin}: the default is invalid: {e}"))
                })?;
        }
        for preset in ["full", "quick"] {
            if !file.presets.contains_key(preset) {
                return Err(invalid(
                    rig,
                    "presets",
                    format!("{origin} lacks the `{preset}` preset"),
                ));
            }
        }
        for (pname, values) in &file.presets {
            for (k, v) in values {
                let def = file.settings.get(k).ok_or_else(|| {
                    invalid(
                        rig,
                        k,
                        format!("{origin} preset `{pname}` sets an undeclared setting"),
                    )
                })?;
                def.schema()
                    .and_then(|d| d.check(v))
                    .map_err(|e| invalid(rig, k, format!("{origin} preset `{pname}`: {e}")))?;
            }
        }
        Ok(file)
    }

    /// The rig's schema (settings, presets, responses) for the engine API.
    pub fn schema(&self) -> Result<RigSchema, EngineError> {
        let mut settings = BTreeMap::new();
        for (name, def) in &self.settings {
            let s = def
                .schema()
                .map_err(|e| invalid(&self.rig, name, format!("{}: {e}", self.origin)))?;
            settings.insert(name.clone(), s);
        }
        Ok(RigSchema {
            rig: self.rig.clone(),
            settings,
            presets: self.presets.keys().cloned().collect(),
            responses: self.responses.clone(),
            response_units: self
                .responses
                .iter()
                .filter_map(|r| Some((r.clone(), self.response_unit(r)?)))
                .collect(),
        })
    }

    /// The unit of a response of this rig: the procedure's declaration,
    /// else the canonical one.
    pub fn response_unit(&self, response: &str) -> Option<String> {
        self.procedure
            .as_ref()
            .and_then(|p| p.measure.get(response))
            .map(|m| m.unit.clone())
            .or_else(|| demflow_engine_api::response_unit(response).map(str::to_string))
    }
}

impl SettingDef {
    /// The declaration as a typed schema: the type is the default's JSON
    /// type; `min`/`max` apply to numbers, `choices` to strings.
    pub fn schema(&self) -> Result<SettingSchema, String> {
        let kind = match &self.default {
            Value::Number(_) => SettingKind::Number {
                min: self.min,
                max: self.max,
            },
            Value::String(_) => SettingKind::Text {
                choices: self.choices.clone(),
            },
            Value::Bool(_) => SettingKind::Bool,
            Value::Object(_) => SettingKind::ParameterMap,
            other => return Err(format!("rig files may not declare a {other} default")),
        };
        let misplaced = match kind {
            SettingKind::Number { .. } => self.choices.is_some(),
            SettingKind::Text { .. } => self.min.is_some() || self.max.is_some(),
            _ => self.choices.is_some() || self.min.is_some() || self.max.is_some(),
        };
        if misplaced {
            return Err(
                "`min`/`max` apply only to numbers and `choices` only to strings".to_string(),
            );
        }
        Ok(SettingSchema {
            kind,
            unit: self.unit.clone(),
        })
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
        Settings::resolve_with(&RigFile::load(rig)?, request)
    }

    /// The same against a rig file already loaded.
    pub fn resolve_with(file: &RigFile, request: &Value) -> Result<Settings, EngineError> {
        let rig = file.rig.as_str();
        // The particle model is the campaign's: say so before the schema
        // calls the old setting merely unknown.
        if let Some(k) = request.as_object().and_then(|m| {
            m.keys()
                .find(|k| PARTICLE_MODEL_SETTINGS.contains(&k.as_str()))
        }) {
            return Err(invalid(rig, k, particle_setting_error(k)));
        }
        // One check for every engine: the schema's (names, types, ranges, preset).
        file.schema()?.check_settings(request)?;
        let empty = serde_json::Map::new();
        let obj = request.as_object().unwrap_or(&empty);
        let preset = obj
            .get("preset")
            .and_then(Value::as_str)
            .unwrap_or("full")
            .to_string();
        let preset_values = &file.presets[&preset];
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
