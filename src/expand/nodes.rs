//! Node builders shared by stages and checks: lab, fill and simulation nodes.

use std::collections::BTreeMap;

use demflow_core::{Cost, NodeId, NodeSpec};
use demflow_engine_api::MaterialState;

use super::{Context, Expander, NodeInfo, dedup, display_rel, invalid};
use crate::campaign::CampaignError;

impl Expander<'_> {
    pub(super) fn lab_nodes(&mut self) -> Result<(), CampaignError> {
        for (name, entry) in &self.c.lab {
            let mut inputs = BTreeMap::new();
            // The test definition (kind, selectors, overrides); file
            // contents enter through the `file:` components below.
            inputs.insert(
                "test".into(),
                serde_json::to_value(&entry.test).expect("lab test serialises"),
            );
            // Read once: the key hashes these bytes and the node is
            // evaluated from them (NodeInfo::Lab), so a file changed while
            // the run starts can never give a result under a key naming
            // other content.
            let input = demflow_lab::LabInput::read(&entry.test, &self.c.dir).map_err(|e| {
                let message = match &e {
                    demflow_lab::LabError::MissingFile { path, resolved } => format!(
                        "cannot read lab file {} (paths are relative to the campaign file, here {}): not found",
                        path.display(),
                        resolved.display()
                    ),
                    other => other.to_string(),
                };
                invalid(self.c, format!("lab.{name}"), message)
            })?;
            for (f, bytes) in input.files() {
                inputs.insert(
                    format!("file:{}", display_rel(f)),
                    demflow_core::key::bytes_hash(bytes).into(),
                );
            }
            let id = format!("lab/{name}");
            self.nodes.push(NodeSpec {
                id: id.clone(),
                kind: "lab".into(),
                stage: None,
                cost: Cost::Cheap,
                deps: vec![],
                inputs,
                label: format!(
                    "{} ({})",
                    entry.test.kind(),
                    entry
                        .test
                        .files()
                        .first()
                        .map(|p| display_rel(p))
                        .unwrap_or_default()
                ),
            });
            self.info.insert(
                id,
                NodeInfo::Lab {
                    test: name.clone(),
                    input: std::sync::Arc::new(input),
                },
            );
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn fill_node(
        &mut self,
        group: &str,
        stage: Option<&str>,
        rig: &str,
        settings: &serde_json::Value,
        material: MaterialState,
        seed: u64,
        ctx: Context,
        overrides: &BTreeMap<String, f64>,
        point_label: Option<String>,
    ) -> Result<Option<NodeId>, CampaignError> {
        let Some(fill) = self.engine.fill_for(rig, settings, material) else {
            return Ok(None);
        };
        let mut params = BTreeMap::new();
        for p in &fill.parameters_used {
            let r = match overrides.get(p) {
                Some(v) => self.override_ref(p, *v),
                None => self.param_ref(p, ctx, &format!("fill `{}` of rig `{rig}`", fill.name))?,
            };
            params.insert(p.clone(), r);
        }
        let slot = self.slot.as_ref().map(|(s, _)| s.clone());
        if let Some(found) = self.fills.iter().find(|f| {
            slot.is_none()
                && f.0 == group
                && f.1 == fill.name
                && f.2 == fill.settings
                && f.3 == material
                && f.4 == seed
                && f.5 == params
        }) {
            return Ok(Some(found.6.clone()));
        }
        // A fill that does not depend on the design point is one node per
        // group; otherwise one per point.
        // A slot's fill is seeded by the planner's choice: always its own.
        let depends_on_point =
            slot.is_some() || params.iter().any(|(p, _)| overrides.contains_key(p));
        let moist = if material == MaterialState::Moist {
            "-moist"
        } else {
            ""
        };
        let mut id = format!("fill/{group}/{}{moist}", fill.name);
        if depends_on_point && let Some(pl) = &point_label {
            id.push('/');
            id.push_str(pl);
        }
        let mut n = 1;
        let base = id.clone();
        while self.info.contains_key(&id) {
            n += 1;
            id = format!("{base}.{n}");
        }
        let mut inputs = BTreeMap::new();
        inputs.insert("fill".into(), fill.name.clone().into());
        inputs.insert("settings".into(), fill.settings.clone());
        inputs.insert(
            "material".into(),
            serde_json::to_value(material).expect("serialises"),
        );
        // A slot's seed is resolved from its planner instead.
        if slot.is_none() {
            inputs.insert("seed".into(), seed.into());
        }
        self.engine_inputs(&mut inputs);
        let deps: Vec<NodeId> = dedup(
            params
                .values()
                .filter_map(|r| r.dep().cloned())
                .chain(slot.iter().map(|s| s.planner.clone())),
        );
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fill".into(),
            stage: stage.map(str::to_string),
            cost: Cost::Expensive,
            deps,
            inputs,
            label: format!("{} fill for {rig}", fill.name),
        });
        self.fills.push((
            group.into(),
            fill.name.clone(),
            fill.settings.clone(),
            material,
            seed,
            params.clone(),
            id.clone(),
        ));
        self.info.insert(
            id.clone(),
            NodeInfo::Fill {
                fill,
                params,
                material,
                seed,
                slot,
            },
        );
        Ok(Some(id))
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn sim_node(
        &mut self,
        id: NodeId,
        stage: Option<&str>,
        group: &str,
        rig: &str,
        settings: &serde_json::Value,
        material: MaterialState,
        seed: u64,
        ctx: Context,
        design_point: BTreeMap<String, f64>,
        overrides: &BTreeMap<String, f64>,
        responses: Vec<String>,
        label: String,
        point_label: Option<String>,
    ) -> Result<(), CampaignError> {
        self.engine
            .validate_settings(rig, settings)
            .map_err(|e| invalid(self.c, format!("rigs.{rig}"), format!("{e}")))?;
        let params = self.sim_params(
            rig,
            material,
            ctx,
            overrides,
            &format!("rig `{rig}` ({id})"),
        )?;
        let fill = self.fill_node(
            group,
            stage,
            rig,
            settings,
            material,
            seed,
            ctx,
            overrides,
            point_label,
        )?;
        let mut inputs = BTreeMap::new();
        let keyed_settings = self
            .engine
            .effective_settings(rig, settings)
            .map_err(|e| invalid(self.c, format!("rigs.{rig}"), format!("{e}")))?;
        inputs.insert("rig".into(), rig.into());
        inputs.insert("settings".into(), keyed_settings);
        // A rig whose procedure is data: the procedure is in the key too.
        if let Some(definition) = self.engine.rig_definition(rig) {
            inputs.insert("rig_definition".into(), definition);
        }
        inputs.insert(
            "material".into(),
            serde_json::to_value(material).expect("serialises"),
        );
        let slot = self.slot.as_ref().map(|(s, _)| s.clone());
        if slot.is_none() {
            inputs.insert("seed".into(), seed.into());
        }
        inputs.insert(
            "design_variables".into(),
            serde_json::to_value(design_point.keys().collect::<Vec<_>>()).expect("serialises"),
        );
        self.engine_inputs(&mut inputs);
        let mut deps: Vec<NodeId> = dedup(
            params
                .values()
                .filter_map(|r| r.dep().cloned())
                .chain(slot.iter().map(|s| s.planner.clone())),
        );
        if let Some(f) = &fill {
            deps.push(f.clone());
        }
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "sim".into(),
            stage: stage.map(str::to_string),
            cost: Cost::Expensive,
            deps,
            inputs,
            label,
        });
        self.info.insert(
            id,
            NodeInfo::Sim {
                rig: rig.into(),
                settings: settings.clone(),
                material,
                seed,
                design_point,
                params,
                fill,
                responses,
                slot,
            },
        );
        Ok(())
    }
}
