//! `demflow plan`: what would run, why, and what it would cost.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;
use std::process::ExitCode;

use demflow::cost::{CostModel, NodeCost, hms, literal_params, params_of};
use demflow::expand::{FitPart, NodeInfo};
use demflow_core::{Cache, Cost, Plan, PlannedNode, Reason};
use miette::{IntoDiagnostic, Result};
use demflow_engine_api::CheckpointProgress;
use serde_json::{Value, json};

use super::format::fmt_num;
use super::loaded::{Loaded, do_plan, load, targets_of};
use crate::warnings::warn_corrupt;

/// Root causes in words: `file:x` → "lab file x changed", `param:p` → "p changed".
fn cause_text(cause: &str) -> String {
    if let Some(id) = cause.strip_prefix("corrupt:") {
        format!("{id} cache entry corrupt")
    } else if let Some(f) = cause.strip_prefix("file:") {
        format!("lab file {f} changed")
    } else if let Some(id) = cause.strip_prefix("new:") {
        format!("{id} never ran")
    } else if let Some(id) = cause.strip_prefix("missing:") {
        format!("{id} missing from cache")
    } else if let Some(p) = cause.strip_prefix("param:") {
        format!("parameter {p} changed")
    } else {
        format!("{cause} changed")
    }
}

/// Why a node's fixed-point round was abandoned (the failing fit's error,
/// which names that fit first), once computed.
fn round_failure(n: &PlannedNode) -> Option<&str> {
    n.output.as_ref()?.value.get(demflow::upstream::ROUND_FAILED)?.as_str()
}

fn reason_text(n: &PlannedNode) -> String {
    let mut s = n.reason.describe();
    if let Reason::InputsChanged { changed, .. } = &n.reason {
        // Name the parameter in words for simulations: "parameter ed_c changed 150000 → 162000".
        let parts: Vec<String> = changed
            .iter()
            .map(|c| {
                let d = c.describe();
                if let Some(id) = c.name.strip_prefix("upstream:") {
                    // Output hashes say nothing to a reader; the id does.
                    format!("output of {id} changed")
                } else if let Some(rest) = d.strip_prefix("param:") {
                    format!("parameter {rest}")
                } else if let Some(rest) = d.strip_prefix("file ") {
                    format!("lab file {rest}")
                } else {
                    d
                }
            })
            .collect();
        if !parts.is_empty() {
            s = parts.join("; ");
            if let Reason::InputsChanged {
                upstream_changed, ..
            } = &n.reason
                && !upstream_changed.is_empty()
            {
                s.push_str(&format!(
                    "; upstream output changed: {}",
                    upstream_changed.join(", ")
                ));
            }
        }
    }
    let direct = matches!(&n.reason, Reason::InputsChanged { changed, .. } if changed.iter().any(|c| c.name.starts_with("file:")));
    let new = matches!(n.reason, Reason::New);
    if n.will_run && !direct && !new && !n.root_causes.is_empty() {
        let causes: Vec<String> = n
            .root_causes
            .iter()
            .filter(|c| !c.starts_with("new:"))
            .map(|c| cause_text(c))
            .collect();
        if !causes.is_empty() {
            let shown: Vec<String> = causes.iter().take(3).cloned().collect();
            let more = if causes.len() > 3 {
                format!(" (+{} more)", causes.len() - 3)
            } else {
                String::new()
            };
            s.push_str(&format!(" ← {}{more}", shown.join(", ")));
        }
    }
    if n.output_unchanged {
        s.push_str(" (output unchanged: downstream stays cached)");
    }
    s
}

/// `plan` flags.
pub struct PlanArgs {
    pub json: bool,
    /// Cores of the local executor (`run -j`).
    pub jobs: usize,
    /// `--executor local|slurm` (None: the campaign's `executor.type`).
    pub executor: Option<String>,
}

/// The cost estimate of every node that will run and has one (simulations
/// and fills), from the engine's model and the cache's history.
fn node_costs(l: &Loaded, cache: &Cache, plan: &Plan) -> BTreeMap<String, NodeCost> {
    let model =
        CostModel::new(l.engine.as_ref(), demflow::default_parameters()).with_history(cache);
    plan.nodes
        .iter()
        // Expensive only: a sequential-design slot its planner left unused
        // is cheap and computes nothing.
        .filter(|n| n.will_run && n.cost == demflow_core::Cost::Expensive)
        .filter_map(|n| {
            let spec = l.graph.node(&n.id)?;
            let mut params = l
                .expanded
                .info
                .get(&n.id)
                .map(literal_params)
                .unwrap_or_default();
            if let Some(r) = &n.resolved {
                params.extend(params_of(r));
            }
            Some((n.id.clone(), model.node(spec, &params)?))
        })
        .collect()
}

/// How the run would go: executor name, concurrent jobs, threads per job
/// (None: the local rule) and the estimated wall seconds of the nodes that
/// will run.
struct WallEstimate {
    executor: &'static str,
    jobs: usize,
    cpus_per_job: Option<usize>,
    wall_seconds: f64,
}

fn wall_estimate(
    l: &Loaded,
    plan: &Plan,
    costs: &BTreeMap<String, NodeCost>,
    jobs: usize,
    slurm: Option<&demflow_slurm::ExecutorConfig>,
) -> WallEstimate {
    let nodes: Vec<&demflow_core::NodeSpec> = plan
        .nodes
        .iter()
        .filter(|n| n.will_run)
        .filter_map(|n| l.graph.node(&n.id))
        .collect();
    let cpu: Vec<f64> = nodes
        .iter()
        .map(|n| costs.get(&n.id).map_or(0.0, |c| c.cpu_seconds))
        .collect();
    let wall_of =
        |i: usize, threads: usize| costs.get(&nodes[i].id).map_or(0.0, |c| c.wall(threads));
    let (executor, jobs, cpus_per_job) = match slurm {
        Some(cfg) => (
            "slurm",
            cfg.max_array_size,
            Some(cfg.cpus.unwrap_or(1) as usize),
        ),
        None => ("local", jobs.max(1), None),
    };
    let model = demflow_core::WallModel {
        jobs,
        fixed_threads: cpus_per_job,
        wall_of: &wall_of,
    };
    WallEstimate {
        executor,
        jobs,
        cpus_per_job,
        wall_seconds: demflow_core::estimate_wall(&nodes, &cpu, &model),
    }
}

pub fn plan(
    path: &Path,
    targets: &[String],
    args: PlanArgs,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let as_json = args.json;
    let l = load(path, engine)?;
    // Planning writes nothing, not even the skeleton of a new cache.
    let cache = Cache::at(cache_dir);
    let t = targets_of(&l, targets)?;
    let plan = do_plan(&l, &cache, &t)?;
    warn_corrupt(&plan);
    let all_costs = node_costs(&l, &cache, &plan);
    // Unfinished runs that left checkpoints: how far each got.
    let checkpoints: BTreeMap<String, CheckpointProgress> = plan
        .nodes
        .iter()
        .filter(|n| n.will_run && matches!(n.kind.as_str(), "sim" | "fill"))
        .filter_map(|n| {
            let dir = cache.work_area(n.key.as_ref()?).join("checkpoint");
            Some((n.id.clone(), l.engine.checkpoint_progress(&dir)?))
        })
        .collect();
    // Slots of sequential-design rounds still waiting for their planner
    // may or may not run: their cost is stated apart, as an upper bound.
    let pending_ids: HashSet<&str> = plan
        .nodes
        .iter()
        .filter(|n| slot_state(&l, n) == SlotState::Pending)
        .map(|n| n.id.as_str())
        .collect();
    let (pending_costs, costs): (BTreeMap<String, NodeCost>, BTreeMap<String, NodeCost>) =
        all_costs
            .clone()
            .into_iter()
            .partition(|(id, _)| pending_ids.contains(id.as_str()));
    let executor = crate::slurm_exec::executor_config(path)?;
    let slurm = crate::slurm_exec::executor_kind(&executor, args.executor.as_deref())?
        == demflow_slurm::ExecutorKind::Slurm;
    let wall = wall_estimate(&l, &plan, &costs, args.jobs, slurm.then_some(&executor));
    let wall_max = (!pending_costs.is_empty())
        .then(|| wall_estimate(&l, &plan, &all_costs, args.jobs, slurm.then_some(&executor)));
    // CPU seconds of one stage's nodes in `of`. An empty f64 sum is −0.0
    // (IEEE), which prints as "-0.00": hence the + 0.0.
    let stage_sum = |stage: &str, of: &BTreeMap<String, NodeCost>| -> f64 {
        plan.nodes
            .iter()
            .filter(|n| n.stage.as_deref() == Some(stage))
            .filter_map(|n| of.get(&n.id))
            .map(|c| c.cpu_seconds)
            .sum::<f64>()
            + 0.0
    };
    let est_pending_of = |stage: &str| stage_sum(stage, &pending_costs);
    let est_of = |stage: &str| stage_sum(stage, &costs);
    let est_pending_total: f64 = pending_costs.values().map(|c| c.cpu_seconds).sum::<f64>() + 0.0;
    let est_total: f64 = costs.values().map(|c| c.cpu_seconds).sum::<f64>() + 0.0;
    let with_history = costs
        .values()
        .filter(|c| c.history.is_some_and(|h| h.same_rig))
        .count();
    let machine_factor = costs
        .values()
        .find_map(|c| c.history.filter(|h| !h.same_rig));

    let state = |n: &PlannedNode| slot_state(&l, n);
    // Definite simulations: not a slot still waiting for its planner, not
    // an inactive slot.
    let sims = |pred: &dyn Fn(&PlannedNode) -> bool| {
        plan.nodes
            .iter()
            .filter(|n| {
                n.kind == "sim"
                    && matches!(state(n), SlotState::Definite | SlotState::Placed)
                    && pred(n)
            })
            .count()
    };
    let pending = |pred: &dyn Fn(&PlannedNode) -> bool| {
        plan.nodes
            .iter()
            .filter(|n| n.kind == "sim" && state(n) == SlotState::Pending && pred(n))
            .count()
    };
    let stages: Vec<Value> = l
        .expanded
        .stages
        .iter()
        .map(|s| {
            let in_stage = |n: &PlannedNode| n.stage.as_deref() == Some(s.name.as_str());
            json!({
                "name": s.name,
                "simulations": s.simulations,
                "minimum": s.minimum,
                "max_simulations": s.max_simulations,
                "to_run": sims(&|n| in_stage(n) && n.will_run),
                "pending": pending(&in_stage),
                "in_plan": sims(&in_stage),
                "rounds": rounds_of(&plan, &s.name, &s.rounds),
                "est_cpu_seconds": est_of(&s.name),
                // Upper bound: every pending round slot run.
                "est_cpu_seconds_pending": est_pending_of(&s.name),
                "fidelity": s.fidelity.as_ref().map(|f| {
                    let part = |correct: bool| -> f64 {
                        plan.nodes
                            .iter()
                            .filter(|n| in_stage(n) && is_correction(&l, &n.id) == correct)
                            .filter_map(|n| costs.get(&n.id))
                            .map(|c| c.cpu_seconds)
                            .sum::<f64>()
                            + 0.0
                    };
                    let correct = part(true);
                    json!({
                        "design": f.design,
                        "design_simulations": f.design_simulations,
                        "est_cpu_seconds_design": part(false),
                        "correct": f.correct,
                        "correct_simulations": f.correct_simulations,
                        "est_cpu_seconds_correct": correct,
                        // What the design alone would cost at the expensive
                        // preset: the correction runs' mean cost per run
                        // (the same rigs and settings; the points differ).
                        "est_cpu_seconds_design_at_correct": correct / f.correct_simulations.max(1) as f64 * f.design_simulations as f64,
                    })
                }),
            })
        })
        .collect();
    let sections: Vec<Value> = ["verification", "sensitivity", "validation", "coupling"]
        .iter()
        .filter(|sec| l.expanded.nodes.iter().any(|n| n.stage.as_deref() == Some(**sec)))
        .map(|sec| {
            let total = l.expanded.nodes.iter().filter(|n| n.kind == "sim" && n.stage.as_deref() == Some(*sec)).count();
            json!({ "name": sec, "simulations": total, "to_run": sims(&|n| n.stage.as_deref() == Some(*sec) && n.will_run), "est_cpu_seconds": est_of(sec) })
        })
        .collect();
    let minimum_total: usize = l.expanded.stages.iter().map(|s| s.minimum).sum();
    let calibration_total: usize = l.expanded.stages.iter().map(|s| s.simulations).sum();
    let simulations_total = l.expanded.nodes.iter().filter(|n| n.kind == "sim").count();
    let simulations_to_run = sims(&|n| n.will_run);
    let simulations_pending = pending(&|_| true);

    if as_json {
        let nodes: Vec<Value> = plan
            .nodes
            .iter()
            .map(|n| {
                json!({
                    "id": n.id,
                    "kind": n.kind,
                    "stage": n.stage,
                    "will_run": n.will_run,
                    "reason": reason_text(n),
                    "reason_detail": n.reason,
                    "root_causes": n.root_causes,
                    "key": n.key.as_ref().map(|k| k.as_str().to_string()),
                    "label": n.label,
                    // 0 when cached; null for a node without a cost model
                    // (lab, fit and summary nodes take seconds at most).
                    "est_cpu_seconds": if n.will_run { costs.get(&n.id).map(|c| c.cpu_seconds) } else { Some(0.0) },
                    "est_cpu_seconds_if_run": pending_costs.get(&n.id).map(|c| c.cpu_seconds),
                    "est_model_cpu_seconds": costs.get(&n.id).map(|c| c.model_cpu_seconds),
                    "est_history_runs": costs.get(&n.id).and_then(|c| c.history).filter(|h| h.same_rig).map(|h| h.runs),
                    "est_machine_factor": costs.get(&n.id).and_then(|c| c.history).filter(|h| !h.same_rig).map(|h| h.ratio),
                    "checkpoint": checkpoints.get(&n.id),
                })
            })
            .collect();
        let out = json!({
            "campaign": l.campaign.name,
            "engine": format!("{} {}", l.engine.name(), l.engine.version()),
            "nodes": nodes,
            "stages": stages,
            "sections": sections,
            "calibration_total": calibration_total,
            "simulations_total": simulations_total,
            "simulations_to_run": simulations_to_run,
            "simulations_pending": simulations_pending,
            "minimum_total": minimum_total,
            "est_cpu_seconds": est_total,
            "est_wall_seconds": wall.wall_seconds,
            "est_cpu_seconds_pending": est_pending_total,
            "est_wall_seconds_max": wall_max.as_ref().map_or(wall.wall_seconds, |w| w.wall_seconds),
            "est_executor": wall.executor,
            "est_jobs": wall.jobs,
            "est_cpus_per_job": wall.cpus_per_job,
            "est_nodes_with_history": with_history,
            "warnings": l.expanded.warnings,
            "fixed_point": l.expanded.fixed_point.as_ref().map(|fp| demflow::fixed_point::plan_view(fp, &plan)),
            "coupling": plan
                .get("summary/coupling")
                .and_then(|n| n.output.as_ref())
                .and_then(|o| demflow::outputs::CouplingSummary::from_value(&o.value).ok())
                .map(|c| c.rows),
        });
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }

    for w in &l.expanded.warnings {
        eprintln!("warning: {w}");
    }
    let idw = plan
        .nodes
        .iter()
        .map(|n| n.id.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let stw = plan
        .nodes
        .iter()
        .map(|n| n.stage.as_deref().unwrap_or("-").len())
        .max()
        .unwrap_or(5)
        .max(5);
    println!(
        "{:<idw$}  {:<8}  {:<stw$}  {:<9}  {:>9}  reason",
        "node", "kind", "stage", "status", "est CPU"
    );
    for n in &plan.nodes {
        let (c, bound) = match (costs.get(&n.id), pending_costs.get(&n.id)) {
            (Some(c), _) => (Some(c), ""),
            (None, Some(c)) => (Some(c), "≤"),
            _ => (None, ""),
        };
        let est = c.map_or_else(String::new, |c| {
            format!(
                "{bound}{}{}",
                hms(c.cpu_seconds),
                match c.history {
                    Some(h) if h.same_rig => "*",
                    Some(_) => "~",
                    None => "",
                }
            )
        });
        println!(
            "{:<idw$}  {:<8}  {:<stw$}  {:<9}  {:>9}  {}",
            n.id,
            n.kind,
            n.stage.as_deref().unwrap_or("-"),
            match (state(n), n.will_run) {
                (SlotState::Placed, _) => "will run",
                (SlotState::Pending, _) => "pending",
                (SlotState::Inactive, _) if round_failure(n).is_some() => "abandoned",
                (SlotState::Inactive, _) => "not needed",
                (_, true) => "will run",
                (_, false) => "cached",
            },
            est,
            match state(n) {
                SlotState::Placed => "new; its point is placed once the design is fitted".to_string(),
                SlotState::Pending => "depends on the results of earlier rounds".to_string(),
                // The fit that had no solution carries the error itself; the
                // round's other nodes only follow it.
                SlotState::Inactive if round_failure(n).is_some() => {
                    if round_failure(n).is_some_and(|r| r.starts_with(&format!("`{}`", n.id))) {
                        "no solution: its fixed-point round is abandoned".to_string()
                    } else {
                        "its fixed-point round was abandoned (see the round below)".to_string()
                    }
                }
                SlotState::Inactive if l.expanded.gates.contains_key(&n.id) => {
                    "its fixed-point round is not needed".to_string()
                }
                SlotState::Inactive => "its round planner left this slot unused".to_string(),
                SlotState::Definite => match checkpoints.get(&n.id) {
                    Some(c) => format!("{}; {}", reason_text(n), checkpoint_text(c)),
                    None => reason_text(n),
                },
            }
        );
    }
    println!();
    println!(
        "{:<16} {:>11} {:>8} {:>7} {:>9}",
        "stage", "simulations", "minimum", "to run", "CPU-h"
    );
    for s in &stages {
        let warn = if s["simulations"].as_u64() < s["minimum"].as_u64() {
            "  (below minimum)"
        } else {
            ""
        };
        let n = |k: &str| s[k].as_u64().unwrap_or(0);
        println!(
            "{:<16} {:>11} {:>8} {:>7} {:>9.2}{warn}",
            s["name"].as_str().unwrap_or(""),
            n("simulations"),
            n("minimum"),
            n("to_run"),
            s["est_cpu_seconds"].as_f64().unwrap_or(0.0) / 3600.0
        );
    }
    println!(
        "{:<16} {:>11} {:>8}",
        "calibration", calibration_total, minimum_total
    );
    for s in &sections {
        let n = |k: &str| s[k].as_u64().unwrap_or(0);
        println!(
            "{:<16} {:>11} {:>8} {:>7} {:>9.2}",
            s["name"].as_str().unwrap_or(""),
            n("simulations"),
            "-",
            n("to_run"),
            s["est_cpu_seconds"].as_f64().unwrap_or(0.0) / 3600.0
        );
    }
    for s in &stages {
        print_fidelity(s);
        print_rounds(s);
    }
    if let Some(fp) = &l.expanded.fixed_point {
        print_fixed_point(&demflow::fixed_point::plan_view(fp, &plan));
    }
    if let Some(n) = plan.get("summary/coupling") {
        print_coupling(n.output.as_ref().map(|o| &o.value));
    }
    let will = plan.nodes.iter().filter(|n| n.will_run).count();
    let pending_text = if simulations_pending > 0 {
        format!(", up to {simulations_pending} more depending on results")
    } else {
        String::new()
    };
    println!(
        "total: {} nodes, {will} will run ({simulations_to_run} of {simulations_total} simulations{pending_text}); engine {} {}",
        plan.nodes.len(),
        l.engine.name(),
        l.engine.version()
    );
    if !costs.is_empty() {
        let how = match wall.cpus_per_job {
            Some(c) => format!("slurm, {} jobs of {c} CPU(s) at once", wall.jobs),
            None => format!("local, -j {}", wall.jobs),
        };
        println!(
            "estimated cost: {:.2} CPU-h, wall {} ({how}); {} of {} estimates refined by recorded runs of the same rig and settings (*){}",
            est_total / 3600.0,
            hms(wall.wall_seconds),
            with_history,
            costs.len(),
            machine_factor.map_or(String::new(), |h| format!(
                ", the others scaled by this machine's speed, ×{:.2} the model's from {} recorded runs (~)",
                h.ratio, h.runs
            ))
        );
        if let Some(w) = &wall_max {
            println!(
                "  plus at most {:.2} CPU-h (wall {} in all) if every sequential-design round runs to its budget (≤)",
                est_pending_total / 3600.0,
                hms(w.wall_seconds)
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Where a simulation node stands with respect to sequential-design rounds.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum SlotState {
    /// An ordinary simulation, or a slot whose planner chose its point.
    Definite,
    /// A slot whose planner has not decided yet (it waits on earlier runs).
    Pending,
    /// A slot its planner left unused.
    Inactive,
    /// A multi-fidelity correction run: it will run, at a point its design
    /// fit places once the design's runs are cached.
    Placed,
}

fn slot_state(l: &Loaded, n: &PlannedNode) -> SlotState {
    let slot = match l.expanded.info.get(&n.id) {
        Some(NodeInfo::Sim { slot: Some(s), .. } | NodeInfo::Fill { slot: Some(s), .. }) => {
            Some(s)
        }
        _ => None,
    };
    let is_slot = slot.is_some();
    // A multi-fidelity correction run always runs; only its point waits
    // for the design fit.
    if is_correction(l, &n.id) && n.key.is_none() && !l.expanded.gates.contains_key(&n.id) {
        SlotState::Placed
    } else if l.expanded.gates.contains_key(&n.id) {
        // A node of a fixed-point round: decided by its planner.
        if n.key.is_none() {
            SlotState::Pending
        } else if demflow::fixed_point::planned_inactive(n) {
            SlotState::Inactive
        } else {
            SlotState::Definite
        }
    } else if !is_slot {
        SlotState::Definite
    } else if n.key.is_none() {
        SlotState::Pending
    } else if n.cost == Cost::Cheap {
        SlotState::Inactive
    } else {
        SlotState::Definite
    }
}

/// A multi-fidelity stage's two fidelities, runs and estimated costs.
fn print_fidelity(s: &Value) {
    let f = &s["fidelity"];
    if f.is_null() {
        return;
    }
    let h = |k: &str| f[k].as_f64().unwrap_or(0.0) / 3600.0;
    println!(
        "multi-fidelity {}: {} design runs at `{}` ({:.2} CPU-h) + {} correction runs at `{}` ({:.2} CPU-h; one point after another, each placed at the latest solution); the design alone at `{}` ≈ {:.2} CPU-h",
        s["name"].as_str().unwrap_or(""),
        f["design_simulations"],
        f["design"].as_str().unwrap_or(""),
        h("est_cpu_seconds_design"),
        f["correct_simulations"],
        f["correct"].as_str().unwrap_or(""),
        h("est_cpu_seconds_correct"),
        f["correct"].as_str().unwrap_or(""),
        h("est_cpu_seconds_design_at_correct"),
    );
}

/// A multi-fidelity stage's correction run or its fill: a slot whose
/// planner is a fit of the correction chain.
fn is_correction(l: &Loaded, id: &str) -> bool {
    match l.expanded.info.get(id) {
        Some(NodeInfo::Sim { slot: Some(s), .. } | NodeInfo::Fill { slot: Some(s), .. }) => {
            matches!(
                l.expanded.info.get(&s.planner),
                Some(NodeInfo::Fit {
                    part: FitPart::Design
                        | FitPart::Corrected {
                            places_next: true,
                            ..
                        },
                    ..
                })
            )
        }
        _ => false,
    }
}

/// `stages[].rounds` of `plan --json`: per round, whether it is decided,
/// its stop reason, and each point it added with the reason.
fn rounds_of(plan: &demflow_core::Plan, stage: &str, slots: &[usize]) -> Vec<Value> {
    slots
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let id = format!("round/{stage}/{}", k + 1);
            let out = plan.get(&id).and_then(|p| p.output.as_ref()).map(|o| &o.value);
            match out {
                None => json!({ "round": k + 1, "slots": n, "status": "pending" }),
                Some(v) => match demflow::outputs::RoundDecision::from_value(v) {
                    Ok(d) => json!({
                        "round": k + 1,
                        "slots": n,
                        "status": if d.stopped { "stopped" } else { "decided" },
                        "stop_reason": d.stop_reason,
                        "sigma_before": d.sigma_before,
                        "points": d.additions,
                    }),
                    // An inactive planner (its round is not reached).
                    Err(_) if v.get(demflow::upstream::INACTIVE).is_some() => {
                        json!({ "round": k + 1, "slots": n, "status": "not reached" })
                    }
                    Err(e) => json!({ "round": k + 1, "slots": n, "status": "unreadable", "stop_reason": e }),
                },
            }
        })
        .collect()
}

fn print_rounds(s: &Value) {
    let Some(rounds) = s["rounds"].as_array().filter(|r| !r.is_empty()) else {
        return;
    };
    let name = s["name"].as_str().unwrap_or("");
    let n = |k: &str| s[k].as_u64().unwrap_or(0);
    let pending_h = s["est_cpu_seconds_pending"].as_f64().unwrap_or(0.0) / 3600.0;
    println!(
        "\nstage {name}: initial design {} simulations; up to {} more in {} rounds, depending on results (at most {} in all){}",
        n("simulations"),
        n("max_simulations") - n("simulations"),
        rounds.len(),
        n("max_simulations"),
        if pending_h > 0.0 {
            format!("; the rounds still to decide cost at most {pending_h:.2} CPU-h")
        } else {
            String::new()
        }
    );
    let mut i = 0;
    while i < rounds.len() {
        let r = &rounds[i];
        let k = r["round"].as_u64().unwrap_or(0);
        i += 1;
        match r["status"].as_str() {
            Some("pending") => println!(
                "  round {k}: up to {} point(s), decided after the runs before it",
                r["slots"]
            ),
            Some("stopped") => {
                // The rounds after a stop stop for the same reason: one line.
                let reason = r["stop_reason"].as_str().unwrap_or("stopped");
                let mut last = k;
                while let Some(next) = rounds.get(i).filter(|n| {
                    n["status"] == "stopped" && n["stop_reason"].as_str() == Some(reason)
                }) {
                    last = next["round"].as_u64().unwrap_or(last);
                    i += 1;
                }
                let which = if last > k {
                    format!("rounds {k}–{last}")
                } else {
                    format!("round {k}")
                };
                println!("  {which}: no points: {reason}");
            }
            _ => {
                let pts = r["points"].as_array().cloned().unwrap_or_default();
                println!("  round {k}: {} points", pts.len());
                for p in pts {
                    println!("    - {}", p["why"].as_str().unwrap_or(""));
                }
            }
        }
    }
}

/// The stage-coupling sensitivities in `plan`'s text output.
fn print_coupling(v: Option<&Value>) {
    let Some(summary) = v.and_then(|v| demflow::outputs::CouplingSummary::from_value(v).ok()) else {
        println!(
            "\ncoupling: the sensitivities of each stage to its provisional values are computed once their sweep runs (`sens`-like nodes couple/...) are cached"
        );
        return;
    };
    println!(
        "\ncoupling: each stage's response vs the provisional values it used (at its calibrated point)"
    );
    let f = |x: Option<f64>| x.map(fmt_num).unwrap_or_else(|| "-".into());
    for r in &summary.rows {
        println!(
            "  {} {} {}: d/d{} = {} per unit; provisional {} vs calibrated {}: shift {} ({} σ of its target)",
            r.stage,
            r.rig,
            r.response,
            r.parameter,
            f(r.sensitivity),
            f(Some(r.provisional)),
            f(r.calibrated),
            f(r.shift),
            f(r.shift_sigmas),
        );
    }
}

/// The fixed-point rounds in `plan`'s text output.
fn print_fixed_point(v: &Value) {
    let n = |k: &str| v[k].as_u64().unwrap_or(0);
    println!(
        "\nfixed point: up to {} rounds re-running {} ({} simulations each), until every provisional value moves by at most {}σ",
        n("max_rounds"),
        v["stages"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
            .collect::<Vec<_>>()
            .join(", "),
        n("simulations_per_round"),
        v["tolerance"]
    );
    for r in v["rounds"].as_array().into_iter().flatten() {
        println!(
            "  round {}: {} ({} of {} simulations to run, {} pending): {}",
            r["round"],
            r["status"].as_str().unwrap_or(""),
            r["to_run"],
            r["simulations"],
            r["pending"],
            r["reason"].as_str().unwrap_or("")
        );
    }
    if let Some(reason) = v["result"]["stop_reason"].as_str() {
        println!("  result: {reason}");
    }
}

/// A checkpointed run's progress, as `plan` says it.
fn checkpoint_text(c: &CheckpointProgress) -> String {
    let at = match (&c.phase, c.simulated_seconds) {
        (Some(p), Some(t)) => format!("in phase `{p}` at t = {t:.3} s"),
        _ => "between phases".to_string(),
    };
    let age = c
        .written_unix
        .and_then(|w| {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .ok()?
                .as_secs();
            Some(format!(", written {} ago", hms(now.saturating_sub(w) as f64)))
        })
        .unwrap_or_default();
    format!(
        "resumes from its checkpoint ({} phases done, {at}{age})",
        c.phases_done
    )
}
