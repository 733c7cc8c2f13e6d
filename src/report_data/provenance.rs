//! Where each result came from, and what the cache still lacks.

use demflow_report::{LabFile, MissingStage, NodeStatus, ProvenanceRow};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn provenance(&self) -> Vec<ProvenanceRow> {
        let failed = self.inp.failed.iter().map(|(id, m)| ProvenanceRow {
            node_id: id.clone(),
            status: NodeStatus::Failed,
            message: Some(m.clone()),
            ..Default::default()
        });
        self.inp
            .plan
            .nodes
            .iter()
            .map(|n| {
                let spec = self.specs.get(n.id.as_str());
                let inputs = spec.map(|s| &s.inputs);
                let s = |k: &str| {
                    inputs
                        .and_then(|i| i.get(k))
                        .and_then(Value::as_str)
                        .map(str::to_string)
                };
                let mut lab_files: Vec<LabFile> = Vec::new();
                let mut add_files = |inputs: &BTreeMap<String, Value>| {
                    for (k, v) in inputs {
                        if let Some(p) = k.strip_prefix("file:")
                            && !lab_files.iter().any(|f| f.path == p)
                        {
                            lab_files.push(LabFile {
                                path: p.to_string(),
                                hash: v.as_str().unwrap_or("").to_string(),
                            });
                        }
                    }
                };
                if let Some(spec) = spec {
                    add_files(&spec.inputs);
                    for d in &spec.deps {
                        if let Some(ds) = self.specs.get(d.as_str())
                            && ds.kind == "lab"
                        {
                            add_files(&ds.inputs);
                        }
                    }
                }
                let settings = inputs.and_then(|i| i.get("settings")).map(|v| {
                    let mut t = match v {
                        Value::Object(m) if m.is_empty() => "defaults".to_string(),
                        other => other.to_string(),
                    };
                    if let Some(m) = inputs
                        .and_then(|i| i.get("material"))
                        .and_then(Value::as_str)
                    {
                        t.push_str(&format!(", {m}"));
                    }
                    t
                });
                let (status, message) = match &n.output {
                    Some(_) if !n.will_run => (NodeStatus::Computed, None),
                    Some(_) => (
                        NodeStatus::Computed,
                        Some(
                            "evaluated for this report from cached inputs; not in the cache yet"
                                .to_string(),
                        ),
                    ),
                    None => (NodeStatus::Missing, Some(n.reason.describe())),
                };
                ProvenanceRow {
                    node_id: n.id.clone(),
                    key: n
                        .key
                        .as_ref()
                        .map(|k| k.as_str().to_string())
                        .unwrap_or_default(),
                    engine: s("engine"),
                    engine_version: s("engine_version"),
                    settings,
                    lab_files,
                    wall_seconds: n
                        .output
                        .as_ref()
                        .filter(|_| !n.will_run)
                        .map(|o| o.meta.wall_seconds),
                    status,
                    message,
                }
            })
            .chain(failed)
            .collect()
    }

    pub(super) fn missing(&self) -> Vec<MissingStage> {
        let mut out = Vec::new();
        for s in &self.inp.campaign.stages {
            if self.value(&format!("fit/{}", s.name)).is_some() {
                continue;
            }
            let sims: BTreeSet<&str> = self
                .fit_info(&self.stage_fit_id(s).0)
                .map(|(runs, _)| runs.iter().flatten().map(|r| r.node.as_str()).collect())
                .unwrap_or_default();
            let missing = sims.iter().filter(|id| self.value(id).is_none()).count();
            // Nodes downstream of a failure are left out of the plan.
            let unplanned = sims.iter().any(|id| self.planned(id).is_none())
                || self.planned(&format!("fit/{}", s.name)).is_none();
            let reason = if let Some(m) = self.failure(&format!("fit/{}", s.name)) {
                format!("fit failed: {m}")
            } else if unplanned && !self.inp.failed.is_empty() {
                let ids: Vec<&str> = self.inp.failed.iter().map(|(id, _)| id.as_str()).collect();
                format!("depends on what failed: {}", ids.join(", "))
            } else if missing > 0 {
                format!("{missing} of {} simulations not in the cache", sims.len())
            } else {
                // Simulations are there but the fit could not be evaluated
                // (an upstream stage or lab value is missing, or it failed).
                let why = self
                    .planned(&format!("fit/{}", s.name))
                    .map(|n| n.reason.describe())
                    .unwrap_or_else(|| "not planned".into());
                format!("fit not computed: {why}")
            };
            out.push(MissingStage {
                stage: format!("stage {} ({})", s.index + 1, s.name),
                reason,
            });
        }
        for section in ["verification", "sensitivity", "validation"] {
            let entries = self.summary_entries(section);
            if entries.is_empty() {
                continue;
            }
            let sims: BTreeSet<&str> = entries
                .iter()
                .flat_map(|e| std::iter::once(e.node.as_str()).chain(e.baseline.as_deref()))
                .collect();
            let missing = sims.iter().filter(|id| self.value(id).is_none()).count();
            if missing > 0 {
                out.push(MissingStage {
                    stage: section.to_string(),
                    reason: format!("{missing} of {} simulations not in the cache", sims.len()),
                });
            }
        }
        out
    }
}
