//! `parameters:`: each parameter's one source, and the stage that calibrates it.

use std::collections::BTreeMap;

use demflow_engine_api::PARAMETERS;
use serde_saphyr::Spanned;

use crate::campaign::schema::*;
use crate::campaign::*;

use super::{Validator, check_parameter_value};

impl Validator {
    /// `parameters:`: each parameter's source, its literature and
    /// provisional values in range.
    pub(super) fn parameters(
        &self,
        raw: &BTreeMap<String, Spanned<RawParameter>>,
        lab: &BTreeMap<String, LabEntry>,
        stage_names: &[String],
    ) -> Result<BTreeMap<String, Parameter>, CampaignError> {
        let mut parameters = BTreeMap::new();
        for (name, spanned) in raw {
            let loc = Some(&spanned.referenced);
            let field = format!("parameters.{name}");
            if !PARAMETERS.contains(&name.as_str()) {
                return Err(self.err(
                    loc,
                    field,
                    format!(
                        "unknown parameter; canonical names: {}",
                        PARAMETERS.join(", ")
                    ),
                ));
            }
            let p = &spanned.value;
            let source = match (&p.literature, &p.lab, &p.stage, &p.provisional) {
                (Some(v), None, None, None) => Source::Literature(*v),
                (None, Some(r), None, None) => {
                    let (test, quantity) = self.lab_ref(r, lab, loc, &format!("{field}.lab"))?;
                    Source::Lab { test, quantity }
                }
                (None, None, Some(stage), prov) => {
                    if !stage_names.contains(stage) {
                        return Err(self.err(
                            loc,
                            format!("{field}.stage"),
                            format!(
                                "unknown stage `{stage}` (stages: {})",
                                stage_names.join(", ")
                            ),
                        ));
                    }
                    Source::Stage {
                        stage: stage.clone(),
                        provisional: *prov,
                    }
                }
                (None, None, None, Some(v)) => Source::Provisional(*v),
                _ => {
                    return Err(self.err(loc, field, "give exactly one of `literature: VALUE`, `lab: TEST.QUANTITY`, `stage: NAME` (optionally with `provisional: VALUE`), or `provisional: VALUE`"));
                }
            };
            for v in [p.literature, p.provisional].into_iter().flatten() {
                check_parameter_value(name, v).map_err(|m| self.err(loc, field.clone(), m))?;
            }
            parameters.insert(
                name.clone(),
                Parameter {
                    name: name.clone(),
                    source,
                    note: p.note.clone(),
                },
            );
        }
        Ok(parameters)
    }

    /// Every stage-sourced parameter must be calibrated by that stage.
    pub(super) fn stage_sources(
        &self,
        raw: &BTreeMap<String, Spanned<RawParameter>>,
        parameters: &BTreeMap<String, Parameter>,
        stages: &[Stage],
    ) -> Result<(), CampaignError> {
        for p in parameters.values() {
            if let Source::Stage { stage, .. } = &p.source {
                let s = stages
                    .iter()
                    .find(|s| &s.name == stage)
                    .expect("checked above");
                if !s.calibrates.contains(&p.name) {
                    let loc = raw.get(&p.name).map(|s| &s.referenced);
                    return Err(self.err(
                        loc,
                        format!("parameters.{}.stage", p.name),
                        format!(
                            "stage `{stage}` does not calibrate `{}` (it calibrates {})",
                            p.name,
                            s.calibrates.join(", ")
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
