//! Runs at the calibrated values: verification, validation and sensitivity
//! simulations and their summary nodes.

use std::collections::BTreeMap;

use demflow_core::{Cost, NodeSpec};

use super::{Context, Expander, FINAL_GROUP, NodeInfo, SummaryEntry, TargetRef, dedup, fmt_value};
use crate::campaign::CampaignError;

impl Expander<'_> {
    pub(super) fn checks(&mut self) -> Result<(), CampaignError> {
        let c = self.c;
        for (section, prefix, list) in [
            ("verification", "verify", &c.verification),
            ("validation", "valid", &c.validation),
        ] {
            if list.is_empty() {
                continue;
            }
            let mut entries = Vec::new();
            for check in list {
                let id = format!("{prefix}/{}", check.name);
                let design: BTreeMap<String, f64> = check.set.clone();
                self.sim_node(
                    id.clone(),
                    Some(section),
                    // Every run at the calibrated values shares fills.
                    FINAL_GROUP,
                    &check.rig,
                    &check.settings,
                    check.material,
                    c.seed,
                    Context::Final,
                    design,
                    &check.set,
                    vec![check.response.clone()],
                    format!("{} {} at calibrated values", check.rig, check.response),
                    Some(check.name.clone()),
                )?;
                entries.push(SummaryEntry {
                    name: check.name.clone(),
                    group: check.name.clone(),
                    node: id,
                    response: check.response.clone(),
                    target: check.target.as_ref().map(|t| self.target_ref(t)),
                    baseline: None,
                });
            }
            self.summary(section, entries);
        }
        if !c.sensitivity.is_empty() {
            let mut entries = Vec::new();
            for sens in &c.sensitivity {
                let base_id = format!("sens/{}/baseline", sens.name);
                let group = FINAL_GROUP;
                self.sim_node(
                    base_id.clone(),
                    Some("sensitivity"),
                    group,
                    &sens.rig,
                    &sens.settings,
                    sens.material,
                    c.seed,
                    Context::Final,
                    BTreeMap::new(),
                    &BTreeMap::new(),
                    vec![sens.response.clone()],
                    format!("{} {} at calibrated values", sens.rig, sens.response),
                    None,
                )?;
                let used = self.engine.parameters_used(&sens.rig, sens.material);
                for (p, values) in &sens.vary {
                    if !used.contains(p) {
                        self.warnings.push(format!(
                            "sensitivity `{}` varies `{p}`, which rig `{}` does not use on engine `{}`: those runs equal the baseline",
                            sens.name, sens.rig, self.engine.name()
                        ));
                    }
                    for v in values {
                        let name = format!("{p}={}", fmt_value(*v));
                        let id = format!("sens/{}/{name}", sens.name);
                        let over: BTreeMap<String, f64> = [(p.clone(), *v)].into();
                        self.sim_node(
                            id.clone(),
                            Some("sensitivity"),
                            group,
                            &sens.rig,
                            &sens.settings,
                            sens.material,
                            c.seed,
                            Context::Final,
                            over.clone(),
                            &over,
                            vec![sens.response.clone()],
                            format!("{} {} with {name}", sens.rig, sens.response),
                            Some(name.clone()),
                        )?;
                        entries.push(SummaryEntry {
                            name,
                            group: sens.name.clone(),
                            node: id,
                            response: sens.response.clone(),
                            target: None,
                            baseline: Some(base_id.clone()),
                        });
                    }
                }
            }
            self.summary("sensitivity", entries);
        }
        Ok(())
    }

    pub(super) fn summary(&mut self, section: &str, entries: Vec<SummaryEntry>) {
        let mut deps = Vec::new();
        for e in &entries {
            deps.push(e.node.clone());
            if let Some(b) = &e.baseline {
                deps.push(b.clone());
            }
            if let Some(TargetRef::Lab { node, .. }) = &e.target {
                deps.push(node.clone());
            }
        }
        let id = format!("summary/{section}");
        let mut inputs = BTreeMap::new();
        inputs.insert("section".into(), section.into());
        self.particle_input(&mut inputs);
        inputs.insert(
            "rows".into(),
            serde_json::to_value(
                entries
                    .iter()
                    .map(|e| format!("{}/{}/{}", e.group, e.name, e.response))
                    .collect::<Vec<_>>(),
            )
            .expect("serialises"),
        );
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "summary".into(),
            stage: Some(section.into()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!("{section} summary"),
        });
        self.info.insert(
            id,
            NodeInfo::Summary {
                section: section.into(),
                entries,
            },
        );
    }
}
