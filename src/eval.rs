//! The evaluator: computes demflow's nodes for demflow-core.
//!
//! `resolve` turns a node's upstream outputs into the exact numbers it uses
//! (so keys depend on values, not on how they were produced); `evaluate`
//! runs lab processing, engines and fits.

use std::collections::BTreeMap;
use std::path::Path;

use demflow_core::{
    CachedOutput, Cost, EvalContext, Evaluator, NodeError, NodeId, NodeSpec, Output,
};
use demflow_engine_api::{
    CheckpointSpec, Engine, FillRequest, Progress, ProgressSink, SimOutput, SimRequest, SimStats,
};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::campaign::{Campaign, Source};
use crate::upstream::{
    INACTIVE, ROUND_FAILED, lab_quantity, param_value, slot_choice, upstream_value,
};
use crate::expand::{Expanded, FitPart, FitRun, NodeInfo, ParamRef, SlotRef, TargetRef};
use crate::outputs::{ParamEntry, ParameterSet, RoundDecision, Summary, SummaryRow, finite};

/// demflow's [`Evaluator`].
pub struct DemflowEvaluator<'a> {
    /// The campaign.
    pub campaign: &'a Campaign,
    /// The engine.
    pub engine: &'a dyn Engine,
    /// Node side table.
    pub info: &'a BTreeMap<NodeId, NodeInfo>,
    /// Gated nodes → the fixed-point planner that opens their round.
    pub gates: &'a BTreeMap<NodeId, NodeId>,
}

impl<'a> DemflowEvaluator<'a> {
    /// An evaluator over an expanded campaign.
    pub fn new(campaign: &'a Campaign, engine: &'a dyn Engine, expanded: &'a Expanded) -> Self {
        DemflowEvaluator {
            campaign,
            engine,
            info: &expanded.info,
            gates: &expanded.gates,
        }
    }
}

fn is_inactive(resolved: &BTreeMap<String, Value>) -> bool {
    resolved.get(INACTIVE) == Some(&Value::Bool(true))
}

/// An inactive slot's only key component (and its whole output).
fn inactive() -> BTreeMap<String, Value> {
    BTreeMap::from([(INACTIVE.to_string(), Value::Bool(true))])
}

/// A node of a failed fixed-point round: inactive, with the reason (its key
/// component and its whole output).
fn round_failed(reason: Value) -> BTreeMap<String, Value> {
    let mut m = inactive();
    m.insert(ROUND_FAILED.to_string(), reason);
    m
}

/// The reason of the first direct upstream that failed its round.
fn failed_upstream(
    node: &NodeSpec,
    upstream: &BTreeMap<NodeId, &CachedOutput>,
) -> Option<Value> {
    node.deps
        .iter()
        .find_map(|d| upstream.get(d)?.value.get(ROUND_FAILED).cloned())
}

/// Resolved components of a slot node: `None` when inactive, else the seed.
fn slot_seed(
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    slot: &SlotRef,
) -> Result<Option<u64>, NodeError> {
    Ok(slot_choice(upstream, slot)?.map(|a| a.seed))
}

/// `data:<rig>/<response>` and `target:<rig>/<response>` of a fit or round
/// node: every active run with its design point (from its planner for a
/// slot); inactive slots are skipped.
fn stage_data(
    stage: &crate::campaign::Stage,
    runs: &[Vec<FitRun>],
    targets: &[TargetRef],
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    out: &mut BTreeMap<String, Value>,
) -> Result<(), NodeError> {
    for (i, (rs, t)) in runs.iter().zip(targets).enumerate() {
        let resp = &stage.responses[i];
        let mut data = Vec::new();
        for FitRun { node, x, slot } in rs {
            let x = match slot {
                None => json!(x),
                Some(s) => match slot_choice(upstream, s)? {
                    None => continue,
                    Some(a) => json!(a.x),
                },
            };
            data.push(json!({ "x": x, "y": response_of(upstream, node, &resp.response)? }));
        }
        let (tv, tu) = target_value(t, upstream)?;
        out.insert(
            format!("data:{}/{}", resp.rig, resp.response),
            Value::Array(data),
        );
        out.insert(
            format!("target:{}/{}", resp.rig, resp.response),
            json!({ "value": tv, "uncertainty": tu }),
        );
    }
    Ok(())
}

/// `correction:<rig>/<response>` of a multi-fidelity stage's fit: each
/// response's correction runs with the points their planners chose.
fn correction_data(
    stage: &crate::campaign::Stage,
    runs: &[Vec<FitRun>],
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    out: &mut BTreeMap<String, Value>,
) -> Result<(), NodeError> {
    for (resp, rs) in stage.responses.iter().zip(runs) {
        let mut data = Vec::new();
        for FitRun { node, slot, .. } in rs {
            let Some(s) = slot else { continue };
            let Some(a) = slot_choice(upstream, s)? else {
                return Err(NodeError::new(format!(
                    "internal: `{}` placed no correction point",
                    s.planner
                )));
            };
            data.push(json!({ "x": a.x, "y": response_of(upstream, node, &resp.response)? }));
        }
        out.insert(
            format!("correction:{}/{}", resp.rig, resp.response),
            Value::Array(data),
        );
    }
    Ok(())
}

/// `(value, combined uncertainty)` of a lab quantity.
fn target_value(
    t: &TargetRef,
    upstream: &BTreeMap<NodeId, &CachedOutput>,
) -> Result<(f64, f64), NodeError> {
    match t {
        TargetRef::Literal { value, uncertainty } => Ok((*value, *uncertainty)),
        TargetRef::Lab {
            node,
            quantity,
            uncertainty,
        } => {
            let (v, u) = lab_quantity(upstream_value(upstream, node)?, node, quantity)?;
            Ok((v, uncertainty.unwrap_or(u)))
        }
    }
}

fn response_of(
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    node: &str,
    response: &str,
) -> Result<f64, NodeError> {
    let sim = demflow_engine_api::SimOutput::deserialize(upstream_value(upstream, node)?)
        .map_err(|e| {
            NodeError::new(format!("`{node}`: simulation output not in the expected form: {e}"))
        })?;
    sim.responses.get(response).copied().ok_or_else(|| {
        let got: Vec<&str> = sim.responses.keys().map(String::as_str).collect();
        NodeError::new(format!(
            "`{node}` did not report response `{response}` (it reported: {})",
            got.join(", ")
        ))
    })
}

struct Sink<'c, 'd>(&'c EvalContext<'d>);

impl ProgressSink for Sink<'_, '_> {
    fn report(&self, p: Progress) {
        let fraction = if p.target > 0.0 {
            Some((p.simulated / p.target).clamp(0.0, 1.0))
        } else {
            None
        };
        self.0
            .report(fraction, format!("{} t={:.3}s", p.phase, p.simulated));
    }
}

/// The environment variable that sets the wall-clock seconds between a
/// long simulation's checkpoints (default
/// [`CheckpointSpec::DEFAULT_EVERY_SECONDS`]).
pub const CHECKPOINT_EVERY_ENV: &str = "DEMFLOW_CHECKPOINT_EVERY";
/// The environment variable that adds a checkpoint every N steps (tests).
pub const CHECKPOINT_STEPS_ENV: &str = "DEMFLOW_CHECKPOINT_EVERY_STEPS";

/// Checkpointing of a simulation or fill node into its persistent work area
/// (`None` while planning, which never runs simulations).
fn checkpoint_spec(ctx: &EvalContext) -> Result<Option<CheckpointSpec>, NodeError> {
    let Some(area) = ctx.work_area else {
        return Ok(None);
    };
    let read = |name: &str| -> Result<Option<f64>, NodeError> {
        match std::env::var(name) {
            Err(_) => Ok(None),
            Ok(v) => match v.trim().parse::<f64>() {
                Ok(x) if x > 0.0 && x.is_finite() => Ok(Some(x)),
                _ => Err(NodeError::new(format!(
                    "environment variable {name}={v:?}: expected a number > 0"
                ))),
            },
        }
    };
    let steps = read(CHECKPOINT_STEPS_ENV)?;
    if steps.is_some_and(|n| n.fract() != 0.0) {
        return Err(NodeError::new(format!(
            "environment variable {CHECKPOINT_STEPS_ENV}: expected a whole number of steps"
        )));
    }
    Ok(Some(CheckpointSpec {
        dir: area.join("checkpoint"),
        every_seconds: read(CHECKPOINT_EVERY_ENV)?.unwrap_or(CheckpointSpec::DEFAULT_EVERY_SECONDS),
        every_steps: steps.map(|n| n as u64),
    }))
}

fn params_of(resolved: &BTreeMap<String, Value>) -> BTreeMap<String, f64> {
    resolved
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix("param:")
                .and_then(|p| v.as_f64().map(|v| (p.to_string(), v)))
        })
        .collect()
}

impl Evaluator for DemflowEvaluator<'_> {
    fn resolve(
        &self,
        node: &NodeSpec,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
    ) -> Result<BTreeMap<String, Value>, NodeError> {
        let info = self
            .info
            .get(&node.id)
            .ok_or_else(|| NodeError::new(format!("internal: unknown node `{}`", node.id)))?;
        // A node of a fixed-point round its planner did not open: nothing to do.
        if let Some(g) = self.gates.get(&node.id)
            && !crate::fixed_point::gate_open(upstream_value(upstream, g)?)
        {
            return Ok(inactive());
        }
        // A node of a round one of whose fits had no solution: the round is
        // abandoned (the planner after it and the result see why).
        if self.gates.contains_key(&node.id)
            && let Some(reason) = failed_upstream(node, upstream)
        {
            return Ok(round_failed(reason));
        }
        let mut out = BTreeMap::new();
        match info {
            NodeInfo::Lab { .. } => {}
            NodeInfo::FixedPointRound { checks, .. } => {
                crate::fixed_point::resolve_checks(checks, upstream, &mut out)?;
            }
            NodeInfo::Coupling { rows } => {
                for r in rows {
                    let y = r
                        .runs
                        .iter()
                        .map(|(n, _)| response_of(upstream, n, &r.response))
                        .collect::<Result<Vec<_>, _>>()?;
                    let (_, tu) = target_value(&r.target, upstream)?;
                    out.insert(
                        format!("row:{}/{}/{}/{}", r.stage, r.rig, r.response, r.parameter),
                        json!({
                            "responses": y,
                            "calibrated": param_value(&r.calibrated, &r.parameter, upstream)?,
                            "target_uncertainty": tu,
                        }),
                    );
                }
            }
            NodeInfo::FixedPointResult { .. } => {
                for d in &node.deps {
                    let o = upstream
                        .get(d)
                        .ok_or_else(|| NodeError::new(format!("internal: `{d}` missing")))?;
                    out.insert(format!("upstream:{d}"), json!(o.output_hash));
                }
            }
            NodeInfo::Fill { params, slot, .. } => {
                if let Some(s) = slot {
                    match slot_seed(upstream, s)? {
                        None => return Ok(inactive()),
                        Some(seed) => out.insert("seed".into(), json!(seed)),
                    };
                }
                for (p, r) in params {
                    out.insert(format!("param:{p}"), json!(param_value(r, p, upstream)?));
                }
            }
            NodeInfo::Sim {
                params, fill, slot, ..
            } => {
                if let Some(s) = slot {
                    match slot_seed(upstream, s)? {
                        None => return Ok(inactive()),
                        Some(seed) => out.insert("seed".into(), json!(seed)),
                    };
                }
                for (p, r) in params {
                    out.insert(format!("param:{p}"), json!(param_value(r, p, upstream)?));
                }
                if let Some(f) = fill {
                    let o = upstream
                        .get(f)
                        .ok_or_else(|| NodeError::new(format!("internal: fill `{f}` missing")))?;
                    out.insert(format!("upstream:{f}"), json!(o.output_hash));
                }
            }
            NodeInfo::Fit {
                runs,
                targets,
                stage,
                part,
            } => {
                let s = &self.campaign.stages[*stage];
                stage_data(s, runs, targets, upstream, &mut out)?;
                if let FitPart::Corrected { correction, .. } = part {
                    correction_data(s, correction, upstream, &mut out)?;
                }
                // Each round's decision (the report draws the history).
                for d in node.deps.iter().filter(|d| d.starts_with("round/")) {
                    let decision = RoundDecision::from_value(upstream_value(upstream, d)?)
                        .map_err(|e| NodeError::new(format!("`{d}`: {e}")))?;
                    let summary = serde_json::to_value(decision.summary())
                        .map_err(|e| NodeError::new(format!("internal: `{d}`: {e}")))?;
                    out.insert(format!("round:{d}"), summary);
                }
            }
            NodeInfo::Round {
                runs,
                targets,
                stage,
                ..
            } => {
                let s = &self.campaign.stages[*stage];
                stage_data(s, runs, targets, upstream, &mut out)?;
            }
            NodeInfo::Summary { entries, .. } => {
                for e in entries {
                    let key = format!("row:{}/{}", e.group, e.name);
                    let y = response_of(upstream, &e.node, &e.response)?;
                    let mut row = json!({ "value": y });
                    if let Some(b) = &e.baseline {
                        row["baseline"] = json!(response_of(upstream, b, &e.response)?);
                    }
                    if let Some(t) = &e.target {
                        let (tv, tu) = target_value(t, upstream)?;
                        row["target"] = json!(tv);
                        row["target_uncertainty"] = json!(tu);
                    }
                    out.insert(key, row);
                }
            }
            NodeInfo::Params { .. } => {
                for d in &node.deps {
                    let o = upstream
                        .get(d)
                        .ok_or_else(|| NodeError::new(format!("internal: `{d}` missing")))?;
                    out.insert(format!("upstream:{d}"), json!(o.output_hash));
                }
            }
        }
        Ok(out)
    }

    fn cost(&self, node: &NodeSpec, resolved: &BTreeMap<String, Value>) -> Cost {
        if is_inactive(resolved) {
            Cost::Cheap
        } else {
            node.cost
        }
    }

    fn evaluate(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let info = self
            .info
            .get(&node.id)
            .ok_or_else(|| NodeError::new(format!("internal: unknown node `{}`", node.id)))?;
        if is_inactive(resolved) {
            // A slot its planner left unused, or a node of a round that did
            // not run or failed: nothing to compute; the output says which.
            return Ok(Output::value(json!(resolved)));
        }
        match info {
            NodeInfo::Lab { test, input } => {
                // From the bytes whose hashes are this node's key, never a
                // second read of the files.
                let entry = &self.campaign.lab[test];
                let result = demflow_lab::process_input(&entry.test, input)
                    .map_err(|e| NodeError::new(e.to_string()))?;
                Ok(Output::value(
                    serde_json::to_value(result).map_err(|e| NodeError::new(e.to_string()))?,
                ))
            }
            NodeInfo::Fill {
                fill,
                material,
                seed,
                ..
            } => {
                let request = FillRequest {
                    threads: ctx.threads,
                    fill: fill.clone(),
                    params: params_of(resolved),
                    material_state: *material,
                    particle: self.campaign.particle.clone(),
                    seed: resolved_seed(resolved, *seed),
                    checkpoint: checkpoint_spec(ctx)?,
                };
                let stats = self
                    .engine
                    .run_fill(&request, ctx.work_dir, &Sink(ctx))
                    .map_err(|e| NodeError::new(e.to_string()))?;
                record_stats(ctx, &stats);
                let files = list_files(ctx.work_dir)
                    .map_err(|e| NodeError::new(format!("listing fill files: {e}")))?;
                Ok(Output {
                    value: json!({ "fill": fill.name }),
                    files,
                })
            }
            NodeInfo::Sim {
                rig,
                settings,
                material,
                seed,
                design_point,
                fill,
                slot,
                ..
            } => {
                let mut params = params_of(resolved);
                // A slot's design point is the planner's choice.
                let design_point: BTreeMap<String, f64> = match slot {
                    None => design_point.clone(),
                    Some(_) => design_point
                        .keys()
                        .map(|k| (k.clone(), params.get(k).copied().unwrap_or(f64::NAN)))
                        .collect(),
                };
                // Dry runs keep the framework's cohesion-free values so an
                // engine can read them; they are not part of the key
                // because a dry result cannot depend on them.
                for p in &demflow_engine_api::params::TABLE {
                    if !p.used_in(*material) {
                        params
                            .entry(p.name.into())
                            .or_insert(demflow_engine_api::params::DRY_VALUE);
                    }
                }
                let request = SimRequest {
                    threads: ctx.threads,
                    rig: rig.clone(),
                    settings: settings.clone(),
                    params,
                    material_state: *material,
                    particle: self.campaign.particle.clone(),
                    seed: resolved_seed(resolved, *seed),
                    design_point,
                    checkpoint: checkpoint_spec(ctx)?,
                };
                let fill_dir = fill
                    .as_ref()
                    .and_then(|f| upstream.get(f))
                    .map(|o| o.dir.as_path());
                let out: SimOutput = self
                    .engine
                    .run(&request, fill_dir, ctx.work_dir, &Sink(ctx))
                    .map_err(|e| NodeError::new(e.to_string()))?;
                record_stats(ctx, &out.stats);
                let mut files: Vec<String> = out.files.clone();
                files.extend(out.series.values().cloned());
                files.sort();
                files.dedup();
                let value =
                    serde_json::to_value(&out).map_err(|e| NodeError::new(e.to_string()))?;
                Ok(Output { value, files })
            }
            NodeInfo::Fit { stage, part, .. } => {
                let s = &self.campaign.stages[*stage];
                match crate::fitnode::evaluate(s, resolved, self.campaign.seed, part) {
                    Ok(v) => Ok(Output::value(v.to_value()?)),
                    // In a fixed-point round (gated) a fit without a solution
                    // ends the iteration rather than the campaign: the round
                    // is abandoned and the last complete round's values
                    // stand, with this reason. A pure function of its
                    // resolved data, so the outcome is as cacheable as a
                    // solution; the first calibration's failures stay errors.
                    Err(e) if self.gates.contains_key(&node.id) => {
                        let mut reason = format!("`{}`: {}", node.id, e.message);
                        for d in &e.details {
                            reason.push_str("; ");
                            reason.push_str(d);
                        }
                        Ok(Output::value(json!(round_failed(json!(reason)))))
                    }
                    Err(e) => Err(e),
                }
            }
            NodeInfo::Round {
                stage,
                round,
                slots,
                ..
            } => {
                let s = &self.campaign.stages[*stage];
                Ok(Output::value(
                    crate::fitnode::plan_round(s, resolved, *round, *slots, self.campaign.seed)
                        .to_value(),
                ))
            }
            NodeInfo::FixedPointRound { round, .. } => {
                crate::fixed_point::evaluate_round(*round, resolved, self.fixed_point_tolerance()?)
                    .map(Output::value)
            }
            NodeInfo::FixedPointResult {
                stages,
                planners,
                checks,
            } => crate::fixed_point::evaluate_result(
                stages,
                planners,
                checks,
                self.fixed_point_tolerance()?,
                upstream,
            )
            .map(Output::value),
            NodeInfo::Coupling { rows } => {
                crate::fixed_point::evaluate_coupling(rows, resolved).map(Output::value)
            }
            NodeInfo::Summary { section, entries } => {
                let mut rows = Vec::new();
                for e in entries {
                    let row = &resolved[&format!("row:{}/{}", e.group, e.name)];
                    let y = row["value"].as_f64().unwrap_or(f64::NAN);
                    let mut r = SummaryRow {
                        group: e.group.clone(),
                        name: e.name.clone(),
                        node: e.node.clone(),
                        response: e.response.clone(),
                        value: finite(y),
                        ..SummaryRow::default()
                    };
                    if let Some(b) = row.get("baseline").and_then(Value::as_f64) {
                        r.baseline = Some(b);
                        if b != 0.0 {
                            r.deviation_percent = finite(100.0 * (y - b) / b);
                        }
                    }
                    if let Some(t) = row.get("target").and_then(Value::as_f64) {
                        r.target = Some(t);
                        r.target_uncertainty = row["target_uncertainty"].as_f64();
                        if t != 0.0 {
                            r.deviation_percent = finite(100.0 * (y - t) / t);
                        }
                    }
                    rows.push(r);
                }
                let summary = Summary {
                    section: section.clone(),
                    rows,
                };
                Ok(Output::value(crate::outputs::to_value(&summary, "summary")?))
            }
            NodeInfo::Params { params } => {
                let mut out = BTreeMap::new();
                for (name, r) in params {
                    let value = param_value(r, name, upstream)?;
                    let mut entry = ParamEntry {
                        value: Some(value),
                        unit: demflow_engine_api::parameter_unit(name).unwrap_or("").into(),
                        ..ParamEntry::default()
                    };
                    match (&self.campaign.parameters[name].source, r) {
                        (Source::Literature(_), _) => entry.source = "literature".into(),
                        (Source::Provisional(_), _) => entry.source = "provisional".into(),
                        (Source::Lab { test, quantity }, ParamRef::Lab { node, .. }) => {
                            entry.source = format!("lab test {test} ({quantity})");
                            if let Ok((_, u)) =
                                lab_quantity(upstream_value(upstream, node)?, node, quantity)
                            {
                                entry.uncertainty = Some(u);
                            }
                        }
                        (Source::Stage { stage, .. }, ParamRef::Fit { node, .. }) => {
                            entry.source = format!("stage {stage}");
                            let fit = crate::fixed_point::stage_fit(
                                node,
                                upstream_value(upstream, node)?,
                                stage,
                            )?;
                            if let Some(p) = fit.parameters.get(name) {
                                entry.set_stage_fields(p);
                            }
                            entry.warnings = Some(fit.warnings);
                        }
                        _ => {}
                    }
                    out.insert(name.clone(), entry);
                }
                // The set is valid for this particle model only (box 4).
                let rho_p = out.get("rho_p").and_then(|e| e.value);
                let set = ParameterSet {
                    campaign: self.campaign.name.clone(),
                    particle: crate::particle::summary(&self.campaign.particle, rho_p),
                    parameters: out,
                };
                Ok(Output::value(crate::outputs::to_value(&set, "parameter set")?))
            }
        }
    }
}

impl DemflowEvaluator<'_> {
    fn fixed_point_tolerance(&self) -> Result<f64, NodeError> {
        self.campaign
            .fixed_point
            .map(|f| f.tolerance)
            .ok_or_else(|| NodeError::new("internal: fixed-point node without `fixed_point`"))
    }
}

/// A slot's seed is resolved from its planner; other nodes keep their own.
fn resolved_seed(resolved: &BTreeMap<String, Value>, own: u64) -> u64 {
    resolved.get("seed").and_then(Value::as_u64).unwrap_or(own)
}

/// Puts a simulation's counts into its cache entry's cost record (the
/// engine's CPU time in child processes, e.g. LIGGGHTS, included).
fn record_stats(ctx: &EvalContext, stats: &SimStats) {
    if let Some(cpu) = stats.child_cpu_seconds {
        ctx.cost.add_child_cpu_seconds(cpu);
    }
    if let Ok(Value::Object(m)) = serde_json::to_value(stats) {
        for (k, v) in m {
            if k != "child_cpu_seconds" {
                ctx.cost.metric(&k, v);
            }
        }
    }
    ctx.cost.metric("spheres_mean", json!(stats.spheres_mean()));
}

fn list_files(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut out = Vec::new();
    fn walk(base: &Path, dir: &Path, out: &mut Vec<String>) -> std::io::Result<()> {
        for e in std::fs::read_dir(dir)? {
            let e = e?;
            let p = e.path();
            if e.file_type()?.is_dir() {
                walk(base, &p, out)?;
            } else {
                out.push(
                    p.strip_prefix(base)
                        .expect("inside")
                        .to_string_lossy()
                        .replace('\\', "/"),
                );
            }
        }
        Ok(())
    }
    walk(dir, dir, &mut out)?;
    out.sort();
    Ok(out)
}

/// Used by `params` when a campaign stage's fit is not computed yet.
pub fn describe_source(s: &Source) -> String {
    match s {
        Source::Literature(_) => "literature".into(),
        Source::Provisional(_) => "provisional".into(),
        Source::Lab { test, quantity } => format!("lab test {test} ({quantity})"),
        Source::Stage { stage, .. } => format!("stage {stage}"),
    }
}
