//! `lab:` and the references into it: lab tests, `TEST.QUANTITY`, targets.

use std::collections::BTreeMap;

use serde_saphyr::{Location, Spanned};

use crate::campaign::schema::*;
use crate::campaign::*;

use super::{Validator, check_name};

impl Validator {
    /// `lab:`: each test's name and its processing parameters.
    pub(super) fn lab_tests(
        &self,
        raw: &BTreeMap<String, Spanned<serde_json::Value>>,
    ) -> Result<BTreeMap<String, LabEntry>, CampaignError> {
        let mut lab = BTreeMap::new();
        for (name, spanned) in raw {
            check_name(name)
                .map_err(|m| self.err(Some(&spanned.referenced), format!("lab.{name}"), m))?;
            let test: demflow_lab::LabTest = serde_json::from_value(spanned.value.clone())
                .map_err(|e| {
                    self.err(
                        Some(&spanned.referenced),
                        format!("lab.{name}"),
                        format!("{e}"),
                    )
                })?;
            lab.insert(
                name.clone(),
                LabEntry {
                    name: name.clone(),
                    test,
                },
            );
        }

        Ok(lab)
    }

    pub(super) fn lab_ref(
        &self,
        r: &str,
        lab: &BTreeMap<String, LabEntry>,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<(String, String), CampaignError> {
        let Some((test, quantity)) = r.split_once('.') else {
            return Err(self.err(
                loc,
                field,
                format!("`{r}`: expected TEST.QUANTITY, e.g. drop_pp.e"),
            ));
        };
        if !lab.contains_key(test) {
            let known: Vec<_> = lab.keys().cloned().collect();
            return Err(self.err(
                loc,
                field,
                format!(
                    "unknown lab test `{test}` (lab tests: {})",
                    known.join(", ")
                ),
            ));
        }
        Ok((test.to_string(), quantity.to_string()))
    }

    pub(super) fn target(
        &self,
        t: &RawTarget,
        lab: &BTreeMap<String, LabEntry>,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<Target, CampaignError> {
        let source = match (&t.lab, t.value) {
            (Some(r), None) => {
                let (test, quantity) = self.lab_ref(r, lab, loc, &format!("{field}.lab"))?;
                TargetSource::Lab { test, quantity }
            }
            (None, Some(v)) if v.is_finite() => TargetSource::Value(v),
            (None, Some(v)) => {
                return Err(self.err(
                    loc,
                    format!("{field}.value"),
                    format!("{v}: a target must be a finite number"),
                ));
            }
            _ => {
                return Err(self.err(
                    loc,
                    field,
                    "give exactly one of `lab: TEST.QUANTITY` or `value: NUMBER`",
                ));
            }
        };
        if let Some(u) = t.uncertainty
            && !(u.is_finite() && u >= 0.0)
        {
            return Err(self.err(
                loc,
                format!("{field}.uncertainty"),
                format!("{u}: expected a standard uncertainty >= 0"),
            ));
        }
        Ok(Target {
            source,
            uncertainty: t.uncertainty,
        })
    }
}
