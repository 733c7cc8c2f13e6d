//! Fixed-point iteration of the stages (campaign `fixed_point:`, issue 19).
//!
//! A stage that runs before the stage calibrating one of its parameters
//! simulates with that parameter's provisional value (the *feedback*
//! values). Round k (1..=max_rounds) re-runs every *coupled* stage (those
//! that used a feedback value, and every stage that uses a value one of
//! them calibrates) with round k−1's calibrated values in place of the
//! provisional ones, stages in order, each using the values its
//! predecessors calibrated in the same round (one Gauss–Seidel step).
//!
//! The graph stays static, with the mechanism of sequential-design rounds
//! (`docs/ARCHITECTURE.md`, "Rounds"): `fixpoint/<k>` is a cheap planner
//! that compares the feedback values round k−1 used with the values it
//! calibrated; round k's nodes (`sim/<stage>@<k>/...`, `fill/<stage>@<k>/...`,
//! `fit/<stage>@<k>`, `round/<stage>@<k>/<j>`) are *gated* by it: when it
//! decides the round is not needed they resolve to `inactive` and cost
//! nothing. A round's simulations are keyed like any other (static seed
//! and design point, resolved parameter values), so a run whose inputs did
//! not move shares its cache entry with the earlier identical run. The
//! `fixpoint` node collects every round's values and the final fits; runs
//! at the calibrated values and `params` read coupled stages' values from
//! it.

use std::collections::{BTreeMap, BTreeSet};

use demflow_core::{Cost, NodeId, NodeSpec};

use super::{Expander, NodeInfo, ParamRef, dedup};
use crate::campaign::{CampaignError, FixedPoint, Source};

/// Id of the node holding the iteration's result.
pub const FIXPOINT: &str = "fixpoint";

/// Bump when the planners' or the result's computation changes.
pub const FIXED_POINT_VERSION: u32 = 1;

/// One value an earlier stage used, as a planner compares it.
#[derive(Debug, Clone)]
pub struct FixedPointCheck {
    /// Parameter name.
    pub name: String,
    /// The value the round's runs used (provisional, or an earlier fit's).
    pub used: ParamRef,
    /// The fit that calibrated it in that round.
    pub value: NodeId,
}

/// A coupled stage and its fit in every round.
#[derive(Debug, Clone)]
pub struct FixedPointStage {
    /// Stage name.
    pub name: String,
    /// The parameters it calibrates.
    pub calibrates: Vec<String>,
    /// `fit/<stage>` then `fit/<stage>@<k>` for k = 1..=max_rounds.
    pub fits: Vec<NodeId>,
}

/// What `plan` and `params` show of the iteration before it runs.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FixedPointPlan {
    /// Most rounds after the first calibration.
    pub max_rounds: usize,
    /// Tolerance in standard uncertainties.
    pub tolerance: f64,
    /// `(stage, parameter)`: a stage that used a provisional value of a
    /// parameter a later stage calibrates.
    pub feedback: Vec<(String, String)>,
    /// The stages every round re-runs, in order.
    pub stages: Vec<String>,
    /// Simulations of one round (the coupled stages' initial designs).
    pub simulations_per_round: usize,
}

impl Expander<'_> {
    /// Every parameter a stage's runs (and their fills) use.
    fn used_by_stage(&self, s: &crate::campaign::Stage) -> BTreeSet<String> {
        let mut used = BTreeSet::new();
        for (rig, settings) in s.rigs() {
            used.extend(self.engine.parameters_used(rig, s.material));
            if let Some(f) = self.engine.fill_for(rig, settings, s.material) {
                used.extend(f.parameters_used);
            }
        }
        for p in &s.calibrates {
            used.remove(p);
        }
        used
    }

    /// The stage index calibrating `p`, if a stage does.
    fn calibrating_stage(&self, p: &str) -> Option<usize> {
        match &self.c.parameters.get(p)?.source {
            Source::Stage { stage, .. } => self.c.stage(stage).map(|s| s.index),
            _ => None,
        }
    }

    /// Adds the rounds and the result node; `None` (and a warning) when no
    /// stage used a provisional value, so the iteration adds nothing.
    pub(super) fn fixed_point(
        &mut self,
        fp: FixedPoint,
    ) -> Result<Option<FixedPointPlan>, CampaignError> {
        let c = self.c;
        let mut feedback: Vec<(usize, String)> = Vec::new();
        for s in &c.stages {
            for p in self.used_by_stage(s) {
                if self.calibrating_stage(&p).is_some_and(|t| t > s.index) {
                    feedback.push((s.index, p));
                }
            }
        }
        if feedback.is_empty() {
            self.warnings.push(
                "fixed_point: no stage simulates with a provisional value of a parameter a later stage calibrates; there is nothing to iterate and no round is added".into(),
            );
            return Ok(None);
        }
        let mut coupled: BTreeSet<usize> = feedback.iter().map(|(s, _)| *s).collect();
        for s in &c.stages {
            if self
                .used_by_stage(s)
                .iter()
                .filter_map(|p| self.calibrating_stage(p))
                .any(|t| t < s.index && coupled.contains(&t))
            {
                coupled.insert(s.index);
            }
        }
        self.coupled = coupled.clone();
        let fed: BTreeSet<String> = feedback.iter().map(|(_, p)| p.clone()).collect();

        let mut planners: Vec<NodeId> = Vec::new();
        for k in 1..=fp.max_rounds {
            let checks = self.checks_after(k - 1, &fed);
            let planner = self.planner(k, fp, checks, planners.last().cloned());
            self.round = k;
            let start = self.nodes.len();
            let result = c
                .stages
                .iter()
                .filter(|s| coupled.contains(&s.index))
                .try_for_each(|s| self.stage(s));
            self.round = 0;
            result?;
            for n in &mut self.nodes[start..] {
                if !n.deps.contains(&planner) {
                    n.deps.push(planner.clone());
                }
                self.gates.insert(n.id.clone(), planner.clone());
            }
            planners.push(planner);
        }
        self.result_node(fp, &coupled, &fed, planners);
        let stages: Vec<&crate::campaign::Stage> = c
            .stages
            .iter()
            .filter(|s| coupled.contains(&s.index))
            .collect();
        Ok(Some(FixedPointPlan {
            max_rounds: fp.max_rounds,
            tolerance: fp.tolerance,
            feedback: feedback
                .iter()
                .map(|(s, p)| (c.stages[*s].name.clone(), p.clone()))
                .collect(),
            stages: stages.iter().map(|s| s.name.clone()).collect(),
            simulations_per_round: stages.iter().map(|s| s.planned_simulations()).sum(),
        }))
    }

    /// The feedback values round `r` used against what it calibrated: used
    /// = the provisional value (r = 0) or round r−1's fit.
    fn checks_after(&self, r: usize, fed: &BTreeSet<String>) -> Vec<FixedPointCheck> {
        fed.iter()
            .map(|p| {
                let t = self.calibrating_stage(p).expect("feedback is calibrated");
                let used = if r == 0 {
                    match &self.c.parameters[p].source {
                        Source::Stage {
                            provisional: Some(v),
                            ..
                        } => ParamRef::Literal(*v),
                        // check_stage_order refuses a later stage's value without one.
                        other => {
                            unreachable!("feedback `{p}` without a provisional value: {other:?}")
                        }
                    }
                } else {
                    ParamRef::Fit {
                        node: self.fit_id(t, r - 1),
                        name: p.clone(),
                    }
                };
                FixedPointCheck {
                    name: p.clone(),
                    used,
                    value: self.fit_id(t, r),
                }
            })
            .collect()
    }

    fn check_deps(checks: &[FixedPointCheck]) -> impl Iterator<Item = NodeId> + '_ {
        checks.iter().flat_map(|ch| {
            ch.used
                .dep()
                .cloned()
                .into_iter()
                .chain(std::iter::once(ch.value.clone()))
        })
    }

    fn fixed_point_inputs(&self, fp: FixedPoint) -> BTreeMap<String, serde_json::Value> {
        let mut inputs = BTreeMap::new();
        inputs.insert("tolerance".into(), fp.tolerance.into());
        inputs.insert("fixed_point_version".into(), FIXED_POINT_VERSION.into());
        self.particle_input(&mut inputs);
        inputs
    }

    /// `fixpoint/<k>`, gated by the planner before it.
    fn planner(
        &mut self,
        k: usize,
        fp: FixedPoint,
        checks: Vec<FixedPointCheck>,
        previous: Option<NodeId>,
    ) -> NodeId {
        let id = format!("{FIXPOINT}/{k}");
        let mut inputs = self.fixed_point_inputs(fp);
        inputs.insert("round".into(), k.into());
        inputs.insert(
            "checks".into(),
            serde_json::to_value(checks.iter().map(|c| &c.name).collect::<Vec<_>>())
                .expect("serialises"),
        );
        let deps = dedup(Self::check_deps(&checks).chain(previous.iter().cloned()));
        if let Some(p) = &previous {
            self.gates.insert(id.clone(), p.clone());
        }
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fixpoint".into(),
            stage: Some(format!("fixed point {k}")),
            cost: Cost::Cheap,
            deps,
            inputs,
            label: format!(
                "fixed-point round {k}: needed if {} moved by more than {}σ",
                checks
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                fp.tolerance
            ),
        });
        self.info
            .insert(id.clone(), NodeInfo::FixedPointRound { round: k, checks });
        id
    }

    fn result_node(
        &mut self,
        fp: FixedPoint,
        coupled: &BTreeSet<usize>,
        fed: &BTreeSet<String>,
        planners: Vec<NodeId>,
    ) {
        let stages: Vec<FixedPointStage> = self
            .c
            .stages
            .iter()
            .filter(|s| coupled.contains(&s.index))
            .map(|s| FixedPointStage {
                name: s.name.clone(),
                calibrates: s.calibrates.clone(),
                fits: (0..=fp.max_rounds)
                    .map(|r| self.fit_id(s.index, r))
                    .collect(),
            })
            .collect();
        let checks = self.checks_after(fp.max_rounds, fed);
        let deps = dedup(
            stages
                .iter()
                .flat_map(|s| s.fits.iter().cloned())
                .chain(planners.iter().cloned())
                .chain(Self::check_deps(&checks)),
        );
        let mut inputs = self.fixed_point_inputs(fp);
        inputs.insert("max_rounds".into(), fp.max_rounds.into());
        self.nodes.push(NodeSpec {
            id: FIXPOINT.into(),
            kind: "fixpoint".into(),
            stage: None,
            cost: Cost::Cheap,
            deps,
            inputs,
            label: format!("fixed-point result (at most {} rounds)", fp.max_rounds),
        });
        self.info.insert(
            FIXPOINT.into(),
            NodeInfo::FixedPointResult {
                stages,
                planners,
                checks,
            },
        );
    }
}
