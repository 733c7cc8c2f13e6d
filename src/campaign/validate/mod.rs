//! Raw YAML → validated [`Campaign`].
//!
//! `mod.rs` loads the file and runs the [`Validator`] over the sections in
//! file order; each section's checks are in a file of their own (`lab`,
//! `parameters`, `stages`, `checks`), the particle model in
//! `campaign/particle.rs`.

use std::collections::BTreeSet;
use std::path::Path;

use demflow_engine_api::RIGS;
use serde_saphyr::Location;

use super::schema::*;
use super::yaml_pos;
use super::*;

mod checks;
mod lab;
mod parameters;
mod stages;

/// Read and validate a campaign file.
pub fn load(path: &Path) -> Result<Campaign, CampaignError> {
    let io = |source| CampaignError::Io {
        path: path.display().to_string(),
        source,
    };
    // Regular files only, size-limited: a path to /dev/zero or a FIFO must
    // not hang the loader.
    let bytes = demflow_lab::read_input_file(path).map_err(|e| match e {
        demflow_lab::InputFileError::Io(e) => io(e),
        other => io(std::io::Error::other(other.to_string())),
    })?;
    let text = String::from_utf8(bytes)
        .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
    parse_str(&text, path)
}

/// Parse and validate campaign text; `path` names the file in messages and
/// anchors relative paths.
pub fn parse_str(text: &str, path: &Path) -> Result<Campaign, CampaignError> {
    let file = path.display().to_string();
    let raw: RawCampaign = serde_saphyr::from_str(text).map_err(|err| {
        let loc = err.location();
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        // The deserializer names the line, not the field: find the field.
        let field = loc.and_then(|l| yaml_pos::field_at(text, l.span().offset() as usize));
        let message = match field {
            Some(f) if !f.is_empty() => format!("`{f}`: {err}"),
            _ => err.to_string(),
        };
        // The graphical renderer panics on columns past 65 535 and would
        // print a long line whole: cut such lines ourselves.
        let report = if yaml_pos::has_long_line(text, line, 2) {
            yaml_pos::snippet(text, line, column)
        } else {
            format!(
                "{:?}",
                serde_saphyr::miette::to_miette_report(&err, text, &file)
            )
        };
        CampaignError::Yaml {
            file: file.clone(),
            line,
            column,
            message,
            report,
        }
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let dir = if dir.as_os_str().is_empty() {
        std::path::PathBuf::from(".")
    } else {
        dir
    };
    super::particle::reject_rig_particle_settings(&file, text, &raw)?;
    Validator {
        file,
        rig_files: BTreeMap::new(),
    }
    .campaign(raw, path, dir)
}

/// Check a parameter value against its physical range, the one range of
/// the parameter table (`demflow_engine_api::params::TABLE`): a value that
/// passes here is accepted by every engine. The message says what is
/// expected.
pub fn check_parameter_value(name: &str, value: f64) -> Result<(), String> {
    demflow_engine_api::params::check(name, value)
}

/// Deep-merge `over` into `base` (objects merge key by key; anything else replaces).
pub(crate) fn merge_settings(
    base: &serde_json::Value,
    over: Option<&serde_json::Value>,
) -> serde_json::Value {
    match (base, over) {
        (_, None) => base.clone(),
        (serde_json::Value::Object(b), Some(serde_json::Value::Object(o))) => {
            let mut out = b.clone();
            for (k, v) in o {
                let merged = match out.get(k) {
                    Some(existing) => merge_settings(existing, Some(v)),
                    None => v.clone(),
                };
                out.insert(k.clone(), merged);
            }
            serde_json::Value::Object(out)
        }
        (_, Some(o)) => o.clone(),
    }
}

pub(super) struct Validator {
    pub(super) file: String,
    /// The campaign's rig files (`rigs: {NAME: {file: PATH}}`), by rig name.
    pub(super) rig_files: BTreeMap<String, demflow_rigs::RigFile>,
}

impl Validator {
    pub(super) fn origin(&self, loc: Option<&Location>, field: &str) -> Origin {
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        Origin {
            field: field.to_string(),
            line,
            column,
        }
    }

    pub(super) fn err(
        &self,
        loc: Option<&Location>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> CampaignError {
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        CampaignError::Invalid {
            file: self.file.clone(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }

    pub(super) fn campaign(
        &mut self,
        mut raw: RawCampaign,
        path: &Path,
        dir: std::path::PathBuf,
    ) -> Result<Campaign, CampaignError> {
        if raw.campaign.trim().is_empty() || raw.campaign.contains(['/', '\\']) {
            return Err(self.err(
                None,
                "campaign",
                "expected a non-empty name without slashes",
            ));
        }
        let particle = super::particle::particle_model(&self.file, &raw.particle)?;

        let lab = self.lab_tests(&raw.lab)?;

        let stage_names = self.stage_names(&raw.stages)?;

        let parameters = self.parameters(&raw.parameters, &lab, &stage_names)?;

        self.rig_files = self.rig_files(&mut raw.rigs, &dir)?;
        for rig in raw.rigs.keys() {
            if !RIGS.contains(&rig.as_str()) && !self.rig_files.contains_key(rig) {
                return Err(self.err(
                    None,
                    format!("rigs.{rig}"),
                    format!(
                        "unknown rig; canonical names: {} (or a rig file: `rigs: {{{rig}: {{file: PATH}}}}`)",
                        RIGS.join(", ")
                    ),
                ));
            }
        }

        let mut stages = Vec::new();
        for (index, s) in raw.stages.iter().enumerate() {
            stages.push(self.stage(index, s, &raw.rigs, &lab, &parameters)?);
        }
        self.stage_sources(&raw.parameters, &parameters, &stages)?;

        let mut names = BTreeSet::new();
        let mut verification = Vec::new();
        for c in &raw.verification {
            verification.push(self.check(c, "verification", &raw.rigs, &lab, &mut names)?);
        }
        let mut validation = Vec::new();
        let mut vnames = BTreeSet::new();
        for c in &raw.validation {
            validation.push(self.check(c, "validation", &raw.rigs, &lab, &mut vnames)?);
        }
        let sensitivity = self.sensitivity(&raw.sensitivity, &raw.rigs)?;

        Ok(Campaign {
            name: raw.campaign,
            path: path.to_path_buf(),
            dir,
            engine: raw.engine.unwrap_or_else(|| "embedded".into()),
            seed: raw.seed.unwrap_or(10007),
            particle,
            lab,
            parameters,
            rigs: raw.rigs,
            stages,
            verification,
            sensitivity,
            validation,
            rig_files: std::mem::take(&mut self.rig_files),
            fixed_point: super::fixed_point::fixed_point(&self.file, raw.fixed_point.as_ref())?,
            coupling: super::fixed_point::coupling(&self.file, raw.coupling.as_ref())?,
        })
    }
}

impl Validator {
    /// Loads the rig files `rigs.NAME.file` names (relative to the campaign's
    /// directory) and takes `file` out of those settings: the file defines
    /// the rig; the other keys are its settings, as for a built-in rig.
    fn rig_files(
        &self,
        rigs: &mut BTreeMap<String, serde_json::Value>,
        dir: &Path,
    ) -> Result<BTreeMap<String, demflow_rigs::RigFile>, CampaignError> {
        let mut files = BTreeMap::new();
        for (name, settings) in rigs.iter_mut() {
            let Some(obj) = settings.as_object_mut() else {
                continue;
            };
            let Some(file) = obj.remove("file") else {
                continue;
            };
            let field = format!("rigs.{name}.file");
            let rel = file.as_str().ok_or_else(|| {
                self.err(
                    None,
                    &field,
                    "expected the path of a rig file (relative to the campaign)",
                )
            })?;
            let path = dir.join(rel);
            let rig = demflow_rigs::RigFile::from_path(&path)
                .map_err(|e| self.err(None, &field, e.to_string()))?;
            if rig.rig != *name {
                return Err(self.err(
                    None,
                    &field,
                    format!(
                        "{} defines rig `{}`; name it so here (`rigs: {{{}: {{file: {rel}}}}}`)",
                        path.display(),
                        rig.rig,
                        rig.rig
                    ),
                ));
            }
            files.insert(name.clone(), rig);
        }
        Ok(files)
    }
}

/// Names become node-id segments: keep them to a safe alphabet.
pub(super) fn check_name(name: &str) -> Result<(), String> {
    if !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        Ok(())
    } else {
        Err(format!(
            "`{name}`: names may use only letters, digits, `_` and `-`"
        ))
    }
}
