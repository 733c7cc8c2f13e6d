//! Stage-coupling sensitivities (campaign `coupling:`, issue 19): for
//! every stage, how much each of its rigs' responses moves with each
//! provisional value the stage used, so a user sees which stages lean on
//! later ones before paying for a fixed-point iteration.
//!
//! For a stage, a rig and a provisional parameter p, two runs
//! `couple/<stage>/<rig>/<p>=<v>` at the stage's calibrated point (its own
//! and earlier stages' calibrated values, later stages' provisional ones)
//! with p one step either side of its provisional value (one-sided when the
//! lower value is outside p's physical range); the step is
//! `coupling.step` × the range of p in the calibrating stage's design.
//! These are ordinary one-at-a-time sensitivity runs, keyed like every
//! simulation; `summary/coupling` turns them into the derivative and the
//! shift of the response that using the provisional value caused.

use std::collections::BTreeMap;

use demflow_core::{Cost, NodeId, NodeSpec};

use super::{
    Context, Expander, NodeInfo, ParamRef, TargetRef, bounds, dedup, fmt_value, rig_segment,
};
use crate::campaign::{CampaignError, Coupling, Source};

/// One row of `summary/coupling`.
#[derive(Debug, Clone)]
pub struct CouplingRow {
    /// Stage name.
    pub stage: String,
    /// Rig id segment (`wall_shear`, `split_pipe.2`).
    pub rig: String,
    /// Response.
    pub response: String,
    /// The provisional parameter.
    pub parameter: String,
    /// Its provisional value.
    pub provisional: f64,
    /// The two runs, lower value first: (node, value of the parameter).
    pub runs: [(NodeId, f64); 2],
    /// The parameter's calibrated value (what the stage should have used).
    pub calibrated: ParamRef,
    /// The stage's target for this response.
    pub target: TargetRef,
}

impl Expander<'_> {
    pub(super) fn coupling(&mut self, cp: Coupling) -> Result<(), CampaignError> {
        let c = self.c;
        let mut rows = Vec::new();
        for s in &c.stages {
            let rigs: Vec<(String, serde_json::Value)> = s
                .rigs()
                .into_iter()
                .map(|(r, v)| (r.to_string(), v.clone()))
                .collect();
            for (ri, (rig, settings)) in rigs.iter().enumerate() {
                let (seg, responses) = rig_segment(s, &rigs, ri);
                for p in self.engine.parameters_used(rig, s.material) {
                    let Some(param) = c.parameters.get(&p) else {
                        continue;
                    };
                    let Source::Stage {
                        stage,
                        provisional: Some(prov),
                    } = &param.source
                    else {
                        continue;
                    };
                    let t = c.stage(stage).expect("validated");
                    if t.index <= s.index {
                        continue;
                    }
                    let var = t
                        .calibrates
                        .iter()
                        .position(|x| *x == p)
                        .expect("calibrates");
                    let (lo, hi) = bounds(&t.points);
                    let h = cp.step * (hi[var] - lo[var]);
                    let below = tidy(prov - h);
                    let values = if crate::campaign::check_parameter_value(&p, below).is_ok() {
                        [below, tidy(prov + h)]
                    } else {
                        [*prov, tidy(prov + h)]
                    };
                    let mut runs = Vec::new();
                    for v in values {
                        let name = format!("{p}={}", fmt_value(v));
                        let id = format!("couple/{}/{seg}/{name}", s.name);
                        let over: BTreeMap<String, f64> = [(p.clone(), v)].into();
                        self.sim_node(
                            id.clone(),
                            Some("coupling"),
                            &format!("couple-{}", s.name),
                            rig,
                            settings,
                            s.material,
                            c.seed,
                            Context::Calibrated(s.index),
                            over.clone(),
                            &over,
                            responses.clone(),
                            format!("{rig} at {}'s calibrated point with {name}", s.name),
                            Some(name),
                        )?;
                        runs.push((id, v));
                    }
                    let runs: [(NodeId, f64); 2] = runs.try_into().expect("two runs");
                    for r in s
                        .responses
                        .iter()
                        .filter(|r| &r.rig == rig && &r.settings == settings)
                    {
                        rows.push(CouplingRow {
                            stage: s.name.clone(),
                            rig: seg.clone(),
                            response: r.response.clone(),
                            parameter: p.clone(),
                            provisional: *prov,
                            runs: runs.clone(),
                            calibrated: self.param_ref(&p, Context::Final, "coupling")?,
                            target: self.target_ref(&r.target),
                        });
                    }
                }
            }
        }
        if rows.is_empty() {
            self.warnings.push(
                "coupling: no stage simulates with a provisional value of a parameter a later stage calibrates; no sweep is added".into(),
            );
            return Ok(());
        }
        let deps = dedup(rows.iter().flat_map(|r| {
            r.runs
                .iter()
                .map(|(n, _)| n.clone())
                .chain(r.calibrated.dep().cloned())
                .chain(match &r.target {
                    TargetRef::Lab { node, .. } => Some(node.clone()),
                    TargetRef::Literal { .. } => None,
                })
        }));
        let mut inputs = BTreeMap::new();
        inputs.insert("section".into(), "coupling".into());
        inputs.insert(
            "rows".into(),
            serde_json::to_value(
                rows.iter()
                    .map(|r| format!("{}/{}/{}/{}", r.stage, r.rig, r.response, r.parameter))
                    .collect::<Vec<_>>(),
            )
            .expect("serialises"),
        );
        self.particle_input(&mut inputs);
        let id = "summary/coupling".to_string();
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "summary".into(),
            stage: Some("coupling".into()),
            cost: Cost::Cheap,
            deps,
            inputs,
            label: "stage-coupling sensitivities".into(),
        });
        self.info.insert(id, NodeInfo::Coupling { rows });
        Ok(())
    }
}

/// Six significant digits: the swept values are exact decimals, so node
/// ids stay readable and the import engine's rows can name them.
fn tidy(v: f64) -> f64 {
    format!("{v:.5e}")
        .parse()
        .expect("a formatted float parses")
}
