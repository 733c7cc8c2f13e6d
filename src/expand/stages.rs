//! A calibration stage's nodes: its design's simulations, the rounds of a
//! sequential design (planners and slots), and its fit.

use std::collections::BTreeMap;

use demflow_core::{Cost, NodeId, NodeSpec};

use super::{
    Context, Expander, FitPart, FitRun, NodeInfo, SlotRef, TargetRef, bounds, dedup, fmt_value,
    replicate_seed, rig_segment,
};
use crate::campaign::{CampaignError, FitModel, Stage, StageFidelity, TargetSource};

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
        let mut part = FitPart::Whole;
        let mut correction_deps = Vec::new();
        if let Some(f) = &s.fidelity {
            let (correction, planners) = self.correction_chain(s, f, &rigs, &rig_runs)?;
            correction_deps.extend(planners);
            correction_deps.extend(correction.iter().flatten().map(|r| r.node.clone()));
            part = FitPart::Corrected {
                correction,
                places_next: false,
            };
        }
        let (runs, targets, mut deps) = self.stage_runs(s, &rigs, &rig_runs);
        deps.extend(planners);
        deps.extend(correction_deps);
        let inputs = self.fit_inputs(s);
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
                part,
            },
        );
        Ok(())
    }

    /// A multi-fidelity stage's correction runs `sim/<stage>/<rig>/c<j>`
    /// at the expensive preset, each placed by the fit before it: the
    /// design fit `fit/<stage>/design` places the first at the cheap
    /// solution, `fit/<stage>/c<k>` (corrected by the first k runs) the
    /// next at its corrected solution. Returns the runs and those fits.
    fn correction_chain(
        &mut self,
        s: &Stage,
        f: &StageFidelity,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
    ) -> Result<(Vec<Vec<FitRun>>, Vec<NodeId>), CampaignError> {
        let inst = self.instance(s);
        let mut planners = Vec::new();
        // Per response, as the fit reads runs.
        let mut correction: Vec<Vec<FitRun>> = vec![Vec::new(); s.responses.len()];
        for j in 0..f.points {
            let (id, part, label) = if j == 0 {
                (
                    format!("fit/{inst}/design"),
                    FitPart::Design,
                    format!(
                        "fit of the `{}` design → {}; places `{}` correction run 1",
                        f.design,
                        s.calibrates.join(", "),
                        f.correct
                    ),
                )
            } else {
                (
                    format!("fit/{inst}/c{j}"),
                    FitPart::Corrected {
                        correction: correction.clone(),
                        places_next: true,
                    },
                    format!(
                        "`{}` design corrected by {j} `{}` run(s) → {}; places correction run {}",
                        f.design,
                        f.correct,
                        s.calibrates.join(", "),
                        j + 1
                    ),
                )
            };
            let planner = self.correction_fit_node(s, rigs, rig_runs, &correction, &planners, id, part, label);
            for (ri, (rig, settings)) in rigs.iter().enumerate() {
                let run = self.correction_sim(s, f, rigs, ri, &planner, j)?;
                for (k, r) in s.responses.iter().enumerate() {
                    if r.rig == *rig && r.settings == *settings {
                        correction[k].push(run.clone());
                    }
                }
            }
            planners.push(planner);
        }
        Ok((correction, planners))
    }

    /// One fit of a correction chain (see [`Self::correction_chain`]).
    #[allow(clippy::too_many_arguments)]
    fn correction_fit_node(
        &mut self,
        s: &Stage,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
        correction: &[Vec<FitRun>],
        planners: &[NodeId],
        id: NodeId,
        part: FitPart,
        label: String,
    ) -> NodeId {
        let (runs, targets, mut deps) = self.stage_runs(s, rigs, rig_runs);
        deps.extend(planners.iter().cloned());
        deps.extend(correction.iter().flatten().map(|r| r.node.clone()));
        let mut inputs = self.fit_inputs(s);
        inputs.insert("placing".into(), (planners.len() + 1).into());
        let inst = self.instance(s);
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fit".into(),
            stage: Some(inst),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label,
        });
        self.info.insert(
            id.clone(),
            NodeInfo::Fit {
                stage: s.index,
                runs,
                targets,
                part,
            },
        );
        id
    }

    /// Rig `ri`'s run at correction point `j` (0-based),
    /// `sim/<stage>/<rig>/c<j+1>`: a slot of `planner` (its only
    /// addition), which chooses the point and seed.
    fn correction_sim(
        &mut self,
        s: &Stage,
        f: &StageFidelity,
        rigs: &[(String, serde_json::Value)],
        ri: usize,
        planner: &NodeId,
        j: usize,
    ) -> Result<FitRun, CampaignError> {
        let ctx = Context::Stage(s.index);
        let inst = self.instance(s);
        let (rig, design_settings) = &rigs[ri];
        let (rig_seg, responses) = rig_segment(s, rigs, ri);
        let settings = s
            .correct_settings_of(rig, design_settings)
            .expect("every rig of the stage has correction settings")
            .clone();
        let design = slot_placeholder(s);
        let slot = SlotRef {
            planner: planner.clone(),
            index: 0,
        };
        self.slot = Some((slot.clone(), s.calibrates.clone()));
        let label = format!("c{}", j + 1);
        let id = format!("sim/{inst}/{rig_seg}/{label}");
        let result = self.sim_node(
            id.clone(),
            Some(&inst),
            &inst,
            rig,
            &settings,
            s.material,
            self.c.seed,
            ctx,
            design.clone(),
            &design,
            responses,
            format!(
                "{rig} at preset `{}`, correction point {} of {} (placed by {planner})",
                f.correct,
                j + 1,
                f.points
            ),
            Some(label),
        );
        self.slot = None;
        result?;
        Ok(FitRun {
            node: id,
            x: Vec::new(),
            slot: Some(slot),
        })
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
            crate::node_versions::ROUND_NODE_VERSION.into(),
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
        let design = slot_placeholder(s);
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

    /// Static inputs of a stage's fit nodes: the stage's, the design
    /// range, the seed of the uncertainty Monte Carlo, the fit version and
    /// the particle model.
    fn fit_inputs(&self, s: &Stage) -> BTreeMap<String, serde_json::Value> {
        let (lo, hi) = bounds(&s.points);
        let mut inputs = self.stage_inputs(s);
        inputs.insert(
            "design_range".into(),
            serde_json::json!({ "lo": lo, "hi": hi }),
        );
        inputs.insert("mc_seed".into(), self.c.seed.into());
        inputs.insert("fit_version".into(), crate::node_versions::FIT_NODE_VERSION.into());
        self.particle_input(&mut inputs);
        inputs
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
        // What a multi-fidelity fit computes depends on all of it (the
        // stated scatter weights the correction).
        if let Some(f) = &s.fidelity {
            inputs.insert(
                "fidelity".into(),
                serde_json::json!({ "design": f.design, "correct": f.correct, "scatter": f.scatter, "points": f.points }),
            );
        }
        if let Some(p) = &s.precision {
            inputs.insert(
                "precision".into(),
                serde_json::json!({ "goals": p.goals, "budget": p.budget, "batch": p.batch }),
            );
        }
        inputs
    }
}

/// The design point a slot's nodes are built with: placeholders (the
/// first design point), since every design variable resolves from the
/// slot's planner.
fn slot_placeholder(s: &Stage) -> BTreeMap<String, f64> {
    s.calibrates
        .iter()
        .cloned()
        .zip(s.points[0].iter().copied())
        .collect()
}
