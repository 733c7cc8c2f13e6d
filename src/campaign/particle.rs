//! The campaign's particle model (box 4): validation of the `particle:`
//! block, and the refusal of per-rig particle settings.
//!
//! The particle model is declared once and every rig of the campaign
//! simulates it (calibrated values hold only for the model that was
//! simulated). A rig setting that would change it, such as the old
//! `particle_scale`, is an error naming where it is and what to write
//! instead, never silently ignored.

use demflow_engine_api::{ParticleModel, TemplateSphere};
use demflow_rigs::settings::{PARTICLE_MODEL_SETTINGS, particle_setting_error};
use serde_saphyr::Location;

use super::CampaignError;
use super::schema::{RawCampaign, RawParticle};

/// The validated particle model of `raw`; errors name `file` and the field.
pub(super) fn particle_model(file: &str, raw: &RawParticle) -> Result<ParticleModel, CampaignError> {
    let err = |field: String, message: String| CampaignError::Invalid {
        file: file.to_string(),
        line: 0,
        column: 0,
        field,
        message,
    };
    if raw.spheres.is_empty() {
        return Err(err(
            "particle.spheres".into(),
            "a clump needs at least one sphere".into(),
        ));
    }
    let scale = raw.scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0 && scale <= ParticleModel::MAX_SCALE) {
        return Err(err(
            "particle.scale".into(),
            format!(
                "{scale}: expected a coarse-graining factor in (0, {}] (1 = the declared spheres, 2 = every centre and radius doubled)",
                ParticleModel::MAX_SCALE
            ),
        ));
    }
    let mut spheres = Vec::new();
    for (i, s) in raw.spheres.iter().enumerate() {
        if !(s.radius.is_finite() && s.radius > 0.0 && s.radius * scale < 1.0) {
            return Err(err(
                format!("particle.spheres[{i}].radius"),
                format!(
                    "{} m (× scale {scale}): expected a simulated radius in (0, 1) m",
                    s.radius
                ),
            ));
        }
        if s.center.iter().any(|c| !c.is_finite()) {
            return Err(err(
                format!("particle.spheres[{i}].center"),
                "expected finite coordinates in metres".into(),
            ));
        }
        spheres.push(TemplateSphere {
            center: s.center,
            radius: s.radius,
        });
    }
    Ok(ParticleModel { spheres, scale })
}

/// Refuses a particle-model setting (`particle_scale`) anywhere a campaign
/// gives rig settings: `rigs.<rig>`, a stage response's, a verification,
/// validation or sensitivity entry's `settings`. `text` is the campaign
/// file's text, searched for the line of the offending key.
pub(super) fn reject_rig_particle_settings(
    file: &str,
    text: &str,
    raw: &RawCampaign,
) -> Result<(), CampaignError> {
    let mut places: Vec<(String, Option<&Location>, &serde_json::Value)> = Vec::new();
    for (rig, v) in &raw.rigs {
        places.push((format!("rigs.{rig}"), None, v));
    }
    for s in &raw.stages {
        for (i, r) in s.value.responses.iter().enumerate() {
            if let Some(v) = &r.settings {
                places.push((
                    format!("stages.{}.responses[{i}].settings", s.value.name),
                    Some(&s.referenced),
                    v,
                ));
            }
        }
    }
    for (section, list) in [
        ("verification", &raw.verification),
        ("validation", &raw.validation),
    ] {
        for c in list {
            if let Some(v) = &c.value.settings {
                places.push((
                    format!("{section}.{}.settings", c.value.name),
                    Some(&c.referenced),
                    v,
                ));
            }
        }
    }
    for c in &raw.sensitivity {
        if let Some(v) = &c.value.settings {
            places.push((
                format!("sensitivity.{}.settings", c.value.name),
                Some(&c.referenced),
                v,
            ));
        }
    }
    for (field, loc, v) in places {
        let Some(map) = v.as_object() else { continue };
        for name in PARTICLE_MODEL_SETTINGS {
            if map.contains_key(*name) {
                // The entry's own line where serde kept one, else the first
                // line that spells the key (the `rigs:` map has no spans).
                let (line, column) = match loc {
                    Some(l) => (l.line(), l.column()),
                    None => text
                        .lines()
                        .position(|l| l.contains(name))
                        .map_or((0, 0), |i| (i as u64 + 1, 1)),
                };
                return Err(CampaignError::Invalid {
                    file: file.to_string(),
                    line,
                    column,
                    field: format!("{field}.{name}"),
                    message: particle_setting_error(name),
                });
            }
        }
    }
    Ok(())
}
