//! `verification:`, `validation:` and `sensitivity:`, and the rig/response pair they all name.

use std::collections::{BTreeMap, BTreeSet};

use demflow_engine_api::{MaterialState, RIGS, response_unit};
use serde_saphyr::{Location, Spanned};

use crate::campaign::schema::*;
use crate::campaign::*;

use super::{Validator, check_name, check_parameter_value, merge_settings};

impl Validator {
    pub(super) fn check(
        &self,
        spanned: &Spanned<RawCheck>,
        section: &str,
        rigs: &BTreeMap<String, serde_json::Value>,
        lab: &BTreeMap<String, LabEntry>,
        names: &mut BTreeSet<String>,
    ) -> Result<Check, CampaignError> {
        let loc = Some(&spanned.referenced);
        let c = &spanned.value;
        let field = format!("{section}.{}", c.name);
        check_name(&c.name).map_err(|m| self.err(loc, format!("{field}.name"), m))?;
        if !names.insert(c.name.clone()) {
            return Err(self.err(loc, field, format!("duplicate {section} name")));
        }
        self.rig_response(&c.rig, &c.response, loc, &field)?;
        let target = match &c.target {
            Some(t) => Some(self.target(t, lab, loc, &format!("{field}.target"))?),
            None => None,
        };
        for (p, v) in &c.set {
            check_parameter_value(p, *v)
                .map_err(|m| self.err(loc, format!("{field}.set.{p}"), m))?;
        }
        Ok(Check {
            origin: self.origin(loc, &field),
            name: c.name.clone(),
            rig: c.rig.clone(),
            response: c.response.clone(),
            material: c.material.unwrap_or(MaterialState::Dry),
            settings: merge_settings(
                rigs.get(&c.rig).unwrap_or(&serde_json::Value::Null),
                c.settings.as_ref(),
            ),
            target,
            set: c.set.clone(),
        })
    }

    /// `sensitivity:`: each sweep's rig, response and values.
    pub(super) fn sensitivity(
        &self,
        raw: &[Spanned<RawSensitivity>],
        rigs: &BTreeMap<String, serde_json::Value>,
    ) -> Result<Vec<Sensitivity>, CampaignError> {
        let mut sensitivity = Vec::new();
        let mut snames = BTreeSet::new();
        for c in raw {
            let loc = Some(&c.referenced);
            let c = &c.value;
            let field = format!("sensitivity.{}", c.name);
            check_name(&c.name).map_err(|m| self.err(loc, format!("{field}.name"), m))?;
            if !snames.insert(c.name.clone()) {
                return Err(self.err(loc, field, "duplicate sensitivity name"));
            }
            self.rig_response(&c.rig, &c.response, loc, &field)?;
            if c.vary.is_empty() {
                return Err(self.err(
                    loc,
                    format!("{field}.vary"),
                    "list at least one parameter with its values",
                ));
            }
            for (p, values) in &c.vary {
                for v in values {
                    check_parameter_value(p, *v)
                        .map_err(|m| self.err(loc, format!("{field}.vary.{p}"), m))?;
                }
                if values.is_empty() {
                    return Err(self.err(
                        loc,
                        format!("{field}.vary.{p}"),
                        "give at least one value",
                    ));
                }
            }
            sensitivity.push(Sensitivity {
                origin: self.origin(loc, &field),
                name: c.name.clone(),
                rig: c.rig.clone(),
                response: c.response.clone(),
                material: c.material.unwrap_or(MaterialState::Dry),
                settings: merge_settings(
                    rigs.get(&c.rig).unwrap_or(&serde_json::Value::Null),
                    c.settings.as_ref(),
                ),
                vary: c.vary.clone(),
            });
        }
        Ok(sensitivity)
    }

    pub(super) fn rig_response(
        &self,
        rig: &str,
        response: &str,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<(), CampaignError> {
        if let Some(file) = self.rig_files.get(rig) {
            if !file.responses.iter().any(|r| r == response) {
                return Err(self.err(
                    loc,
                    format!("{field}.response"),
                    format!(
                        "rig `{rig}` ({}) measures {}, not `{response}`",
                        file.origin,
                        file.responses.join(", ")
                    ),
                ));
            }
            return Ok(());
        }
        if !RIGS.contains(&rig) {
            return Err(self.err(
                loc,
                format!("{field}.rig"),
                format!(
                    "unknown rig `{rig}`; canonical names: {} (or a rig file: `rigs: {{{rig}: {{file: PATH}}}}`)",
                    RIGS.join(", ")
                ),
            ));
        }
        if response_unit(response).is_none() {
            let known: Vec<_> = demflow_engine_api::RESPONSES
                .iter()
                .map(|(n, _)| *n)
                .collect();
            return Err(self.err(
                loc,
                format!("{field}.response"),
                format!(
                    "unknown response `{response}`; canonical names: {}",
                    known.join(", ")
                ),
            ));
        }
        Ok(())
    }
}
