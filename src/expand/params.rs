//! Where each node takes its parameter values from: the stage order check,
//! parameter sources per context, and the final `params` node.

use std::collections::{BTreeMap, BTreeSet};

use demflow_core::{Cost, NodeSpec};
use demflow_engine_api::MaterialState;

use super::{Context, Expander, NodeInfo, ParamRef, dedup, invalid};
use crate::campaign::{CampaignError, Source};

impl Expander<'_> {
    /// Parameters a stage's rigs use that are calibrated by other stages
    /// without a provisional value: the edges of the stage dependency graph.
    pub(super) fn check_stage_order(&self) -> Result<(), CampaignError> {
        let c = self.c;
        let mut edges: Vec<(usize, usize, String)> = Vec::new();
        for s in &c.stages {
            for (rig, _) in s.rigs() {
                for p in self.engine.parameters_used(rig, s.material) {
                    if s.calibrates.contains(&p) {
                        continue;
                    }
                    if let Some(param) = c.parameters.get(&p)
                        && let Source::Stage { stage, provisional } = &param.source
                    {
                        let t = c.stage(stage).expect("validated").index;
                        if t > s.index
                            && provisional.is_none()
                            && !edges.iter().any(|e| e.0 == s.index && e.1 == t)
                        {
                            edges.push((s.index, t, p.clone()));
                        }
                        if t < s.index && !edges.iter().any(|e| e.0 == s.index && e.1 == t) {
                            edges.push((s.index, t, p.clone()));
                        }
                    }
                }
            }
        }
        // A cycle among stage dependencies: name it.
        fn dfs(
            n: usize,
            edges: &[(usize, usize, String)],
            stack: &mut Vec<(usize, String)>,
            done: &mut BTreeSet<usize>,
        ) -> Option<Vec<(usize, String)>> {
            if let Some(pos) = stack.iter().position(|(s, _)| *s == n) {
                return Some(stack[pos..].to_vec());
            }
            if done.contains(&n) {
                return None;
            }
            for (a, b, p) in edges.iter().filter(|e| e.0 == n) {
                let _ = a;
                stack.push((n, p.clone()));
                if let Some(cycle) = dfs(*b, edges, stack, done) {
                    return Some(cycle);
                }
                stack.pop();
            }
            done.insert(n);
            None
        }
        let mut done = BTreeSet::new();
        for s in 0..c.stages.len() {
            if let Some(cycle) = dfs(s, &edges, &mut Vec::new(), &mut done) {
                let mut text = String::new();
                for (stage, p) in &cycle {
                    text.push_str(&format!("stage {} (uses {p}) -> ", c.stages[*stage].name));
                }
                text.push_str(&format!("stage {}", c.stages[cycle[0].0].name));
                return Err(invalid(
                    c,
                    "stages",
                    format!(
                        "cycle: {text}; give one of these parameters a `provisional` value or reorder the stages"
                    ),
                ));
            }
        }
        for (s, t, p) in &edges {
            if t > s {
                return Err(invalid(
                    c,
                    format!("stages.{}", c.stages[*s].name),
                    format!(
                        "stage `{}` simulates with `{p}`, which stage `{}` calibrates later; move `{}` earlier or give `{p}` a provisional value (`{p}: {{stage: {}, provisional: VALUE}}`)",
                        c.stages[*s].name, c.stages[*t].name, c.stages[*t].name, c.stages[*t].name
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The source of parameter `p` in a context, or an error naming who needs it.
    pub(super) fn param_ref(
        &self,
        p: &str,
        ctx: Context,
        who: &str,
    ) -> Result<ParamRef, CampaignError> {
        let c = self.c;
        let Some(param) = c.parameters.get(p) else {
            return Err(invalid(
                c,
                "parameters",
                format!(
                    "{who} uses parameter `{p}` (engine `{}`), which the campaign does not declare; add it under `parameters`",
                    self.engine.name()
                ),
            ));
        };
        Ok(match &param.source {
            Source::Literature(v) | Source::Provisional(v) => ParamRef::Literal(*v),
            Source::Lab { test, quantity } => ParamRef::Lab {
                node: format!("lab/{test}"),
                quantity: quantity.clone(),
            },
            Source::Stage { stage, provisional } => {
                let t = c.stage(stage).expect("validated").index;
                let from = match ctx {
                    Context::Final => Some(self.final_fit(t)),
                    Context::Stage(i) if t < i => Some(self.fit_id(t, self.round)),
                    // Fixed-point round k uses round k−1's value instead of the provisional one.
                    Context::Stage(i) if t > i && self.round > 0 => {
                        Some(self.fit_id(t, self.round - 1))
                    }
                    Context::Calibrated(i) if t <= i => Some(self.fit_id(t, 0)),
                    Context::Stage(_) | Context::Calibrated(_) => None,
                };
                if let Some(node) = from {
                    ParamRef::Fit {
                        node,
                        name: p.to_string(),
                    }
                } else if let Some(v) = provisional {
                    ParamRef::Literal(*v)
                } else {
                    return Err(invalid(
                        c,
                        format!("parameters.{p}"),
                        format!(
                            "{who} needs `{p}` before stage `{stage}` calibrates it; give it a provisional value"
                        ),
                    ));
                }
            }
        })
    }

    /// Sources of every parameter a rig uses, with overrides applied.
    pub(super) fn sim_params(
        &self,
        rig: &str,
        material: MaterialState,
        ctx: Context,
        overrides: &BTreeMap<String, f64>,
        who: &str,
    ) -> Result<BTreeMap<String, ParamRef>, CampaignError> {
        let mut params = BTreeMap::new();
        for p in self.engine.parameters_used(rig, material) {
            let r = match overrides.get(&p) {
                Some(v) => self.override_ref(&p, *v),
                None => self.param_ref(&p, ctx, who)?,
            };
            params.insert(p, r);
        }
        for (p, v) in overrides {
            params
                .entry(p.clone())
                .or_insert_with(|| self.override_ref(p, *v));
        }
        Ok(params)
    }

    /// A design-point value: literal, or the planner's choice inside a slot.
    pub(super) fn override_ref(&self, p: &str, v: f64) -> ParamRef {
        match &self.slot {
            Some((slot, vars)) if vars.iter().any(|x| x == p) => ParamRef::Slot {
                slot: slot.clone(),
                var: vars.iter().position(|x| x == p).expect("listed"),
            },
            _ => ParamRef::Literal(v),
        }
    }

    pub(super) fn params_node(&mut self) {
        let mut params = BTreeMap::new();
        for p in self.c.parameters.values() {
            let r = match &p.source {
                Source::Literature(v) | Source::Provisional(v) => ParamRef::Literal(*v),
                Source::Lab { test, quantity } => ParamRef::Lab {
                    node: format!("lab/{test}"),
                    quantity: quantity.clone(),
                },
                Source::Stage { stage, .. } => ParamRef::Fit {
                    node: self.final_fit(self.c.stage(stage).expect("validated").index),
                    name: p.name.clone(),
                },
            };
            params.insert(p.name.clone(), r);
        }
        let deps = dedup(params.values().filter_map(|r| r.dep().cloned()));
        let mut inputs = BTreeMap::new();
        inputs.insert(
            "parameters".into(),
            serde_json::to_value(params.keys().collect::<Vec<_>>()).expect("serialises"),
        );
        self.particle_input(&mut inputs);
        self.nodes.push(NodeSpec {
            id: "params".into(),
            kind: "params".into(),
            stage: None,
            cost: Cost::Cheap,
            deps,
            inputs,
            label: "calibrated parameter set".into(),
        });
        self.info
            .insert("params".into(), NodeInfo::Params { params });
    }
}
