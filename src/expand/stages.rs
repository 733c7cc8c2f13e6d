//! A calibration stage's nodes: its design's simulations, the rounds of a
//! sequential design (planners and slots), and its fit.

use std::collections::BTreeMap;

use demflow_core::{Cost, NodeId, NodeSpec};

use super::{
    Context, Expander, FitRun, NodeInfo, SlotRef, TargetRef, bounds, dedup, fmt_value,
    replicate_seed, rig_segment,
};
use crate::campaign::{CampaignError, FitModel, Stage, TargetSource};

impl Expander<'_> {
    pub(super) fn target_ref(&self, t: &crate::campaign::Target) -> TargetRef {
        match &t.source {
            TargetSource::Value(v) => TargetRef::Literal {
                value: *v,
                uncertainty: t.uncertainty.unwrap_or(0.0),
            },
            TargetSource::Lab { test, quantity } => TargetRef::Lab {
                node: format!("lab/{test}"),
                quantity: quantity.clone(),
                uncertainty: t.uncertainty,
            },
        }
    }

    pub(super) fn stage(&mut self, s: &Stage) -> Result<(), CampaignError> {
        let ctx = Context::Stage(s.index);
        let inst = self.instance(s);
        let rigs: Vec<(String, serde_json::Value)> = s
            .rigs()
            .into_iter()
            .map(|(r, v)| (r.to_string(), v.clone()))
            .collect();
        // runs per distinct rig
        let mut rig_runs: Vec<Vec<FitRun>> = vec![Vec::new(); rigs.len()];
        for (ri, (rig, settings)) in rigs.iter().enumerate() {
            let (rig_seg, responses) = rig_segment(s, &rigs, ri);
            for (pi, point) in s.points.iter().enumerate() {
                let design: BTreeMap<String, f64> = s
                    .calibrates
                    .iter()
                    .cloned()
                    .zip(point.iter().copied())
                    .collect();
                for r in 0..s.replicates {
                    let mut id = format!("sim/{inst}/{rig_seg}/p{}", pi + 1);
                    if s.replicates > 1 {
                        id.push_str(&format!(".r{}", r + 1));
                    }
                    let label = format!(
                        "{rig} at {}",
                        design
                            .iter()
                            .map(|(k, v)| format!("{k}={}", fmt_value(*v)))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    self.sim_node(
                        id.clone(),
                        Some(&inst),
                        &inst,
                        rig,
                        settings,
                        s.material,
                        replicate_seed(self.c.seed, r),
                        ctx,
                        design.clone(),
                        &design,
                        responses.clone(),
                        label,
                        Some(format!("p{}", pi + 1)),
                    )?;
                    rig_runs[ri].push(FitRun {
                        node: id,
                        x: point.clone(),
                        slot: None,
                    });
                }
            }
        }
        let mut planners: Vec<NodeId> = Vec::new();
        for (k, &slots) in s.rounds().iter().enumerate() {
            let planner = self.round_node(s, k + 1, slots, &rigs, &rig_runs, &planners);
            for j in 0..slots {
                let slot = SlotRef {
                    planner: planner.clone(),
                    index: j,
                };
                self.slot_sims(s, &rigs, &slot, k + 1, &mut rig_runs)?;
            }
            planners.push(planner);
        }
        let (runs, targets, mut deps) = self.stage_runs(s, &rigs, &rig_runs);
        deps.extend(planners);
        let (lo, hi) = bounds(&s.points);
        let mut inputs = self.stage_inputs(s);
        inputs.insert(
            "design_range".into(),
            serde_json::json!({ "lo": lo, "hi": hi }),
        );
        // Seed of the uncertainty Monte Carlo.
        inputs.insert("mc_seed".into(), self.c.seed.into());
        inputs.insert("fit_version".into(), crate::eval::FIT_NODE_VERSION.into());
        self.particle_input(&mut inputs);
        let id = format!("fit/{inst}");
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fit".into(),
            stage: Some(inst.clone()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!(
                "fit {} → {}",
                s.responses
                    .iter()
                    .map(|r| r.response.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                s.calibrates.join(", ")
            ),
        });
        self.info.insert(
            id,
            NodeInfo::Fit {
                stage: s.index,
                runs,
                targets,
            },
        );
        Ok(())
    }

    /// Runs per response, targets, and the nodes they read (runs, lab targets).
    pub(super) fn stage_runs(
        &self,
        s: &Stage,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
    ) -> (Vec<Vec<FitRun>>, Vec<TargetRef>, Vec<NodeId>) {
        let mut runs = Vec::new();
        let mut targets = Vec::new();
        let mut deps = Vec::new();
        for resp in &s.responses {
            let ri = rigs
                .iter()
                .position(|(r, set)| *r == resp.rig && *set == resp.settings)
                .expect("listed");
            runs.push(rig_runs[ri].clone());
            let t = self.target_ref(&resp.target);
            if let TargetRef::Lab { node, .. } = &t {
                deps.push(node.clone());
            }
            targets.push(t);
        }
        for rr in rig_runs {
            deps.extend(rr.iter().map(|r| r.node.clone()));
            deps.extend(
                rr.iter()
                    .filter_map(|r| r.slot.as_ref().map(|s| s.planner.clone())),
            );
        }
        (runs, targets, deps)
    }

    /// `round/<stage>/<k>`: decides round k's points from everything before it.
    pub(super) fn round_node(
        &mut self,
        s: &Stage,
        round: usize,
        slots: usize,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
        planners: &[NodeId],
    ) -> NodeId {
        let (runs, targets, mut deps) = self.stage_runs(s, rigs, rig_runs);
        deps.extend(planners.iter().cloned());
        let p = s.precision.as_ref().expect("rounds only with precision");
        let (lo, hi) = bounds(&s.points);
        let mut inputs = self.stage_inputs(s);
        inputs.insert(
            "design_range".into(),
            serde_json::json!({ "lo": lo, "hi": hi }),
        );
        inputs.insert(
            "goals".into(),
            serde_json::to_value(&p.goals).expect("serialises"),
        );
        inputs.insert("round".into(), round.into());
        inputs.insert("slots".into(), slots.into());
        inputs.insert("grid".into(), crate::campaign::CANDIDATE_GRID.into());
        // Base of the replicate seeds the planner assigns.
        inputs.insert("seed".into(), self.c.seed.into());
        inputs.insert(
            "round_version".into(),
            crate::eval::ROUND_NODE_VERSION.into(),
        );
        let inst = self.instance(s);
        let id = format!("round/{inst}/{round}");
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "round".into(),
            stage: Some(inst.clone()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!("round {round} of {inst}: up to {slots} points"),
        });
        self.info.insert(
            id.clone(),
            NodeInfo::Round {
                stage: s.index,
                round,
                slots,
                runs,
                targets,
            },
        );
        id
    }

    /// One slot's simulations (one per distinct rig): `sim/<stage>/<rig>/k<k>.<j>`.
    pub(super) fn slot_sims(
        &mut self,
        s: &Stage,
        rigs: &[(String, serde_json::Value)],
        slot: &SlotRef,
        round: usize,
        rig_runs: &mut [Vec<FitRun>],
    ) -> Result<(), CampaignError> {
        let ctx = Context::Stage(s.index);
        let inst = self.instance(s);
        // Placeholder values: every design variable resolves from the planner.
        let design: BTreeMap<String, f64> = s
            .calibrates
            .iter()
            .cloned()
            .zip(s.points[0].iter().copied())
            .collect();
        self.slot = Some((slot.clone(), s.calibrates.clone()));
        let label = format!("k{round}.{}", slot.index + 1);
        for (ri, (rig, settings)) in rigs.iter().enumerate() {
            let (rig_seg, responses) = rig_segment(s, rigs, ri);
            let id = format!("sim/{inst}/{rig_seg}/{label}");
            let result = self.sim_node(
                id.clone(),
                Some(&inst),
                &inst,
                rig,
                settings,
                s.material,
                self.c.seed,
                ctx,
                design.clone(),
                &design,
                responses,
                format!(
                    "{rig}, round {round} point {} (chosen by {})",
                    slot.index + 1,
                    slot.planner
                ),
                Some(label.clone()),
            );
            if let Err(e) = result {
                self.slot = None;
                return Err(e);
            }
            rig_runs[ri].push(FitRun {
                node: id,
                x: Vec::new(),
                slot: Some(slot.clone()),
            });
        }
        self.slot = None;
        Ok(())
    }

    /// Static inputs shared by a stage's fit and round nodes.
    pub(super) fn stage_inputs(&self, s: &Stage) -> BTreeMap<String, serde_json::Value> {
        let mut inputs = BTreeMap::new();
        inputs.insert(
            "calibrates".into(),
            serde_json::to_value(&s.calibrates).expect("serialises"),
        );
        inputs.insert(
            "fit".into(),
            match s.fit {
                FitModel::Poly { order } => serde_json::json!({ "polynomial_order": order }),
                FitModel::Surface => serde_json::json!({ "surface_order": 2 }),
            },
        );
        inputs.insert(
            "responses".into(),
            serde_json::to_value(
                s.responses
                    .iter()
                    .map(|r| format!("{}/{}", r.rig, r.response))
                    .collect::<Vec<_>>(),
            )
            .expect("serialises"),
        );
        if let Some(p) = &s.precision {
            inputs.insert(
                "precision".into(),
                serde_json::json!({ "goals": p.goals, "budget": p.budget, "batch": p.batch }),
            );
        }
        inputs
    }
}
