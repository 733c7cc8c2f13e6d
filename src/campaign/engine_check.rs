//! The campaign against the chosen engine's rig schemas: every rig setting
//! (name, type, range, preset) and every requested response, checked before
//! anything runs, whichever engine computes the results.

use demflow_engine_api::{Engine, EngineError, RigSchema};
use serde_json::Value;

use super::{Campaign, CampaignError, Origin};

/// Check every settings map and response of `c` against `engine`.
///
/// The base settings `rigs.<rig>` are checked first, so a fault found in an
/// entry's merged settings lies in that entry's own `settings` and is named
/// there (`verification.bulk_large.settings.contaner`).
pub fn check_engine(c: &Campaign, engine: &dyn Engine) -> Result<(), CampaignError> {
    let file = c.path.display().to_string();
    for (rig, settings) in &c.rigs {
        let at = Origin {
            field: format!("rigs.{rig}"),
            line: 0,
            column: 0,
        };
        let schema = schema(&file, &at, engine, rig)?;
        settings_ok(&file, &at, &at.field, engine, &schema, settings)?;
    }
    let mut entries: Vec<(&Origin, &str, &str, &Value)> = Vec::new();
    for s in &c.stages {
        for r in &s.responses {
            entries.push((&r.origin, &r.rig, &r.response, &r.settings));
        }
    }
    // A multi-fidelity stage's two presets (the design's is in its
    // response's settings): a fault there is named in the `fidelity` block,
    // where the user wrote the preset.
    for s in &c.stages {
        let Some(f) = &s.fidelity else { continue };
        for (r, correct) in s.responses.iter().zip(&f.correct_settings) {
            let schema = schema(&file, &f.origin, engine, &r.rig)?;
            for (name, settings) in [("design", &r.settings), ("correct", correct)] {
                settings_ok(
                    &file,
                    &f.origin,
                    &format!("{}.{name}", f.origin.field),
                    engine,
                    &schema,
                    settings,
                )?;
            }
        }
    }
    for x in c.verification.iter().chain(&c.validation) {
        entries.push((&x.origin, &x.rig, &x.response, &x.settings));
    }
    for x in &c.sensitivity {
        entries.push((&x.origin, &x.rig, &x.response, &x.settings));
    }
    for (at, rig, response, settings) in entries {
        let schema = schema(&file, at, engine, rig)?;
        settings_ok(
            &file,
            at,
            &format!("{}.settings", at.field),
            engine,
            &schema,
            settings,
        )?;
        if !schema.produces(response) {
            return Err(invalid(
                &file,
                at,
                format!("{}.response", at.field),
                format!(
                    "rig `{rig}` does not report `{response}` (engine `{}`); it reports: {}",
                    engine.name(),
                    schema.responses.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

fn invalid(file: &str, at: &Origin, field: String, message: String) -> CampaignError {
    CampaignError::Invalid {
        file: file.to_string(),
        line: at.line,
        column: at.column,
        field,
        message,
    }
}

fn schema(
    file: &str,
    at: &Origin,
    engine: &dyn Engine,
    rig: &str,
) -> Result<RigSchema, CampaignError> {
    engine
        .rig_schema(rig)
        .map_err(|e| invalid(file, at, at.field.clone(), e.to_string()))
}

/// The schema's checks, then the engine's own (which may add some); an
/// error names `prefix.<setting>`.
fn settings_ok(
    file: &str,
    at: &Origin,
    prefix: &str,
    engine: &dyn Engine,
    schema: &RigSchema,
    settings: &Value,
) -> Result<(), CampaignError> {
    let named = |e: EngineError| match e {
        EngineError::InvalidSetting {
            rig,
            field,
            message,
        } if !field.starts_with('<') => invalid(
            file,
            at,
            format!("{prefix}.{field}"),
            format!("rig `{rig}`: {message}"),
        ),
        other => invalid(file, at, prefix.to_string(), other.to_string()),
    };
    schema.check_settings(settings).map_err(named)?;
    engine
        .validate_settings(&schema.rig, settings)
        .map_err(named)
}
