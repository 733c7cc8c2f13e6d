//! The subcommands: load, expand, plan/run through demflow-core, print.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use demflow::campaign::{self, Campaign, CampaignError, Source};
use demflow::cost::{CostModel, NodeCost, hms, literal_params, params_of};
use demflow::engines::make_engine;
use demflow::eval::{DemflowEvaluator, describe_source};
use demflow::expand::{Expanded, NodeInfo, expand, select_targets};
use demflow_core::{Cache, Cost, Graph, Plan, PlannedNode, Reason, RunEvent, RunOptions};
use demflow_engine_api::{Engine, MaterialState, Progress, ProgressSink, SimRequest};
use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result, miette};
use serde_json::{Value, json};

use crate::{GraphFormat, Preset};
use crate::warnings::warn_corrupt;

struct Loaded {
    campaign: Campaign,
    engine: Box<dyn Engine>,
    expanded: Expanded,
    graph: Graph,
}

fn campaign_error(e: CampaignError) -> miette::Report {
    match e {
        CampaignError::Yaml {
            file,
            line,
            column,
            message,
            report,
        } => {
            miette!("{file}:{line}:{column}: invalid campaign file: {message}\n{report}")
        }
        other => miette!("{other}"),
    }
}

fn load(path: &Path, engine_override: Option<&str>) -> Result<Loaded> {
    let campaign = campaign::load(path).map_err(campaign_error)?;
    // A campaign's own engine spec is relative to the campaign file, a
    // command-line one to the current directory.
    let engine = match engine_override {
        Some(spec) => make_engine(spec, Path::new(".")),
        None => make_engine(&campaign.engine, &campaign.dir),
    }
    .map_err(|e| miette!("{e}"))?;
    engine.check_available().map_err(|e| miette!("{e}"))?;
    let expanded = expand(&campaign, engine.as_ref()).map_err(campaign_error)?;
    let graph =
        Graph::new(expanded.nodes.clone()).map_err(|e| miette!("{}: {e}", path.display()))?;
    Ok(Loaded {
        campaign,
        engine,
        expanded,
        graph,
    })
}

/// The cache of a command that writes (`run`, `gc`, `cache verify --repair`).
fn open_cache(dir: &Path) -> Result<Cache> {
    Cache::open(dir).map_err(|e| miette!("cache {}: {e}", dir.display()))
}


fn targets_of(l: &Loaded, targets: &[String]) -> Result<Vec<String>> {
    select_targets(&l.campaign, &l.expanded.nodes, targets).map_err(|e| miette!("{e}"))
}

fn do_plan(l: &Loaded, cache: &Cache, targets: &[String]) -> Result<Plan> {
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    demflow_core::plan(&l.graph, &ev, cache, targets, &l.campaign.name).map_err(|e| miette!("{e}"))
}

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
            .filter(|n| n.kind == "sim" && state(n) == SlotState::Definite && pred(n))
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
            "coupling": plan.get("summary/coupling").and_then(|n| n.output.as_ref()).map(|o| o.value["rows"].clone()),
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
                (SlotState::Pending, _) => "pending",
                (SlotState::Inactive, _) => "not needed",
                (_, true) => "will run",
                (_, false) => "cached",
            },
            est,
            match state(n) {
                SlotState::Pending => "depends on the results of earlier rounds".to_string(),
                SlotState::Inactive if l.expanded.gates.contains_key(&n.id) => {
                    "its fixed-point round is not needed".to_string()
                }
                SlotState::Inactive => "its round planner left this slot unused".to_string(),
                SlotState::Definite => reason_text(n),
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
}

fn slot_state(l: &Loaded, n: &PlannedNode) -> SlotState {
    let is_slot = matches!(
        l.expanded.info.get(&n.id),
        Some(NodeInfo::Sim { slot: Some(_), .. } | NodeInfo::Fill { slot: Some(_), .. })
    );
    if l.expanded.gates.contains_key(&n.id) {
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
                Some(v) => json!({
                    "round": k + 1,
                    "slots": n,
                    "status": if v["stopped"].as_bool() == Some(true) { "stopped" } else { "decided" },
                    "stop_reason": v["stop_reason"],
                    "sigma_before": v["sigma_before"],
                    "points": v["additions"],
                }),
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
    for r in rounds {
        let k = r["round"].as_u64().unwrap_or(0);
        match r["status"].as_str() {
            Some("pending") => println!(
                "  round {k}: up to {} point(s), decided after the runs before it",
                r["slots"]
            ),
            Some("stopped") => println!(
                "  round {k}: no points: {}",
                r["stop_reason"].as_str().unwrap_or("stopped")
            ),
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
    let Some(rows) = v.and_then(|v| v["rows"].as_array()) else {
        println!(
            "\ncoupling: the sensitivities of each stage to its provisional values are computed once their sweep runs (`sens`-like nodes couple/...) are cached"
        );
        return;
    };
    println!(
        "\ncoupling: each stage's response vs the provisional values it used (at its calibrated point)"
    );
    for r in rows {
        let f = |k: &str| r[k].as_f64().map(fmt_num).unwrap_or_else(|| "-".into());
        println!(
            "  {} {} {}: d/d{} = {} per unit; provisional {} vs calibrated {}: shift {} ({} σ of its target)",
            r["stage"].as_str().unwrap_or(""),
            r["rig"].as_str().unwrap_or(""),
            r["response"].as_str().unwrap_or(""),
            r["parameter"].as_str().unwrap_or(""),
            f("sensitivity"),
            f("provisional"),
            f("calibrated"),
            f("shift"),
            f("shift_sigmas"),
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

/// What is left of a run, for its progress display: estimated CPU seconds
/// and progress fraction of every simulation and fill not finished yet.
struct Remaining {
    left: BTreeMap<String, (f64, f64)>,
    cores: usize,
}

impl Remaining {
    /// Remaining wall seconds: the CPU seconds left spread over the cores,
    /// but no less than the longest single simulation still to finish
    /// (one simulation cannot use cores other simulations leave idle once
    /// it has started).
    fn wall_seconds(&self) -> f64 {
        let (mut total, mut longest) = (0.0f64, 0.0f64);
        for &(cpu, fraction) in self.left.values() {
            let rest = cpu * (1.0 - fraction.clamp(0.0, 1.0));
            total += rest;
            longest = longest.max(rest);
        }
        (total / self.cores.max(1) as f64).max(longest)
    }
}

/// `run` flags.
pub struct RunArgs {
    pub jobs: usize,
    pub keep_going: bool,
    pub wait: bool,
    pub json: bool,
    /// `--executor local|slurm` (None: the campaign's `executor.type`).
    pub executor: Option<String>,
    /// `--retry N` (Slurm).
    pub retry: u32,
}

pub fn run(
    path: &Path,
    targets: &[String],
    args: RunArgs,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let cache = open_cache(cache_dir)?;
    let t = targets_of(&l, targets)?;
    for w in &l.expanded.warnings {
        eprintln!("warning: {w}");
    }
    let closure_nodes = l.graph.upstream_closure(&t).map_err(|e| miette!("{e}"))?;
    let closure = closure_nodes.len();
    // Estimates before anything runs: the engine's model with the values
    // fixed in the campaign (later stages' calibrated values are not known
    // yet), refined by the cache's history. They order the work (longest
    // critical path first) and give the remaining time.
    let model =
        CostModel::new(l.engine.as_ref(), demflow::default_parameters()).with_history(&cache);
    let costs: BTreeMap<String, NodeCost> = closure_nodes
        .iter()
        .filter_map(|n| {
            let params = l
                .expanded
                .info
                .get(&n.id)
                .map(literal_params)
                .unwrap_or_default();
            Some((n.id.clone(), model.node(n, &params)?))
        })
        .collect();
    let remaining = Mutex::new(Remaining {
        left: costs
            .iter()
            .map(|(id, c)| (id.clone(), (c.cpu_seconds, 0.0)))
            .collect(),
        cores: args.jobs.max(1),
    });
    let bar = ProgressBar::new(closure as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {wide_msg}",
        )
        .expect("valid template"),
    );
    let running: Mutex<BTreeMap<String, String>> = Mutex::new(BTreeMap::new());
    let show = |bar: &ProgressBar, running: &BTreeMap<String, String>| {
        let left = remaining.lock().expect("not poisoned").wall_seconds();
        let prefix = if left > 0.0 {
            format!("~{} left; ", hms(left))
        } else {
            String::new()
        };
        let msg: Vec<String> = running
            .iter()
            .map(|(id, m)| {
                if m.is_empty() {
                    id.clone()
                } else {
                    format!("{id} ({m})")
                }
            })
            .collect();
        bar.set_message(format!("{prefix}{}", msg.join(", ")));
    };
    let done = |id: &str| {
        remaining.lock().expect("not poisoned").left.remove(id);
    };
    let observer = |e: RunEvent| match e {
        // On stderr whether or not it is a terminal (the bar hides
        // `println` when it is not).
        RunEvent::WaitingForLock { message } => bar.suspend(|| eprintln!("waiting: {message}")),
        RunEvent::Quarantined {
            id,
            corruption,
            moved_to,
        } => bar.suspend(|| {
            eprintln!(
                "warning: node {id}: {corruption}; moved to {} and computed again",
                moved_to
                    .as_deref()
                    .map_or_else(|| "(already gone)".into(), |p| p.display().to_string())
            )
        }),
        RunEvent::NodeStarted { id, .. } => {
            let mut r = running.lock().expect("not poisoned");
            r.insert(id, String::new());
            show(&bar, &r);
        }
        RunEvent::Progress { id, progress } => {
            if let Some(f) = progress.fraction
                && let Some(e) = remaining.lock().expect("not poisoned").left.get_mut(&id)
            {
                e.1 = f;
            }
            let mut r = running.lock().expect("not poisoned");
            r.insert(id, progress.message);
            show(&bar, &r);
        }
        RunEvent::NodeCached { id } => {
            done(&id);
            bar.inc(1)
        }
        RunEvent::NodeFinished { id, wall_seconds } => {
            done(&id);
            let mut r = running.lock().expect("not poisoned");
            r.remove(&id);
            show(&bar, &r);
            bar.inc(1);
            if wall_seconds > 1.0 {
                bar.println(format!("done {id} in {wall_seconds:.1} s"));
            }
        }
        RunEvent::NodeFailed { id, error } => {
            done(&id);
            let mut r = running.lock().expect("not poisoned");
            r.remove(&id);
            show(&bar, &r);
            bar.inc(1);
            bar.println(format!("FAILED {id}: {error}"));
        }
        RunEvent::NodeSkipped { id, .. } => {
            done(&id);
            bar.inc(1)
        }
    };
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    let executor = crate::slurm_exec::executor_config(path)?;
    let slurm = crate::slurm_exec::executor_kind(&executor, args.executor.as_deref())?
        == demflow_slurm::ExecutorKind::Slurm;
    let opts = RunOptions {
        // On Slurm a thread waits for each submitted simulation: one per
        // node lets a whole design go into one array job.
        jobs: if slurm {
            args.jobs.max(closure)
        } else {
            args.jobs.max(1)
        },
        estimates: costs
            .iter()
            .map(|(id, c)| (id.clone(), c.cpu_seconds))
            .collect(),
        keep_going: args.keep_going,
        namespace: l.campaign.name.clone(),
        wait_for_lock: args.wait,
    };
    let started = Instant::now();
    let report = if slurm {
        let ev = crate::slurm_exec::slurm_evaluator(ev, executor, path, engine, args.retry)?;
        demflow_core::run(&l.graph, &ev, &cache, &t, &opts, &observer)
    } else {
        demflow_core::run(&l.graph, &ev, &cache, &t, &opts, &observer)
    }
    .map_err(|e| miette!("{e}"))?;
    bar.finish_and_clear();

    // Inactive slots (a planner left them unused) ran nothing.
    let sims_ran = report
        .ran
        .iter()
        .filter(|id| l.graph.node(id).is_some_and(|n| n.kind == "sim"))
        .filter(|id| {
            report
                .outputs
                .get(*id)
                .is_none_or(|o| o.value.get(demflow::eval::INACTIVE) != Some(&Value::Bool(true)))
        })
        .count();
    if args.json {
        let out = json!({
            "ran": report.ran,
            "cached": report.cached,
            "failed": report.failed.iter().map(|(id, e)| json!({ "id": id, "error": e })).collect::<Vec<_>>(),
            "skipped": report.skipped,
            "not_started": report.not_started,
            "simulations_ran": sims_ran,
            "wall_seconds": report.wall_seconds,
            "success": report.success(),
        });
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
    }
    for (id, e) in &report.failed {
        eprintln!("error: node {id} failed: {e}");
    }
    eprintln!(
        "{}: {} ran ({sims_ran} simulations), {} cached, {} failed, {} skipped, {} not started, {:.1} s",
        if report.success() { "done" } else { "FAILED" },
        report.ran.len(),
        report.cached.len(),
        report.failed.len(),
        report.skipped.len(),
        report.not_started.len(),
        started.elapsed().as_secs_f64()
    );
    if report.success() {
        // Print the fits' answers for the selected stages.
        if !args.json {
            for s in &l.campaign.stages {
                if let Some(out) = report.outputs.get(&format!("fit/{}", s.name))
                    && let Some(ps) = out.value.get("parameters").and_then(Value::as_object)
                {
                    for (p, v) in ps {
                        eprintln!("  {:<14} {p} = {}", s.name, fmt_param(v));
                    }
                }
            }
            for section in ["verification", "sensitivity", "validation"] {
                if let Some(out) = report.outputs.get(&format!("summary/{section}")) {
                    print_summary(section, &out.value);
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    } else {
        Ok(ExitCode::from(1))
    }
}

/// A summary node's rows: value vs target (or baseline) and the % deviation.
fn print_summary(section: &str, v: &Value) {
    let Some(rows) = v.get("rows").and_then(Value::as_array) else {
        return;
    };
    eprintln!("{section}:");
    for r in rows {
        let num = |k: &str| r.get(k).and_then(Value::as_f64);
        let reference = match (num("target"), num("baseline")) {
            (Some(t), _) => format!("lab {}", fmt_num(t)),
            (None, Some(b)) => format!("baseline {}", fmt_num(b)),
            _ => String::new(),
        };
        let dev = num("deviation_percent")
            .map(|d| format!("{d:+.1} %"))
            .unwrap_or_default();
        eprintln!(
            "  {:<22} {:<24} {:<20} {:>12} {:>18} {:>9}",
            r["group"].as_str().unwrap_or(""),
            // Verification and validation rows are their own group.
            if r["name"] == r["group"] {
                ""
            } else {
                r["name"].as_str().unwrap_or("")
            },
            r["response"].as_str().unwrap_or(""),
            num("value").map(fmt_num).unwrap_or_default(),
            reference,
            dev
        );
    }
}

fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.4e}")
    } else {
        format!("{}", (v * 1e4).round() / 1e4)
    }
}

fn fmt_param(v: &Value) -> String {
    let mut s = v
        .get("value")
        .and_then(Value::as_f64)
        .map(fmt_num)
        .unwrap_or_else(|| "?".into());
    if let Some(u) = v.get("uncertainty").and_then(Value::as_f64) {
        s.push_str(&format!(" ± {}", fmt_num(u)));
    }
    if let Some(r2) = v.get("r2_first_order").and_then(Value::as_f64) {
        s.push_str(&format!("  R² 1st {r2:.4}"));
    }
    if let Some(r2) = v.get("r2_second_order").and_then(Value::as_f64) {
        s.push_str(&format!(" 2nd {r2:.4}"));
    }
    s
}

pub fn params(
    path: &Path,
    as_json: bool,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let cache = Cache::at(cache_dir);
    // Plan the params node: lab nodes are cheap and evaluated even on an
    // empty cache, fits are available once their simulations are cached.
    let mut targets = vec!["params".to_string()];
    targets.extend(l.campaign.lab.keys().map(|k| format!("lab/{k}")));
    let plan = do_plan(&l, &cache, &targets)?;
    warn_corrupt(&plan);
    let output_of = |id: &str| {
        plan.get(id)
            .and_then(|n| n.output.as_ref())
            .map(|o| &o.value)
    };

    let mut lab = serde_json::Map::new();
    for name in l.campaign.lab.keys() {
        if let Some(v) = output_of(&format!("lab/{name}")) {
            lab.insert(name.clone(), v.clone());
        }
    }
    let final_params = output_of("params")
        .and_then(|v| v.get("parameters"))
        .cloned();
    let mut params = serde_json::Map::new();
    for (name, p) in &l.campaign.parameters {
        let mut entry = match final_params.as_ref().and_then(|f| f.get(name)) {
            Some(e) => e.clone(),
            None => {
                let unit = demflow_engine_api::parameter_unit(name).unwrap_or("");
                let value = match &p.source {
                    Source::Literature(v) | Source::Provisional(v) => Some(*v),
                    Source::Lab { test, quantity } => output_of(&format!("lab/{test}"))
                        .and_then(|o| o.pointer(&format!("/quantities/{quantity}/value")))
                        .and_then(Value::as_f64),
                    Source::Stage { stage, .. } => output_of(&format!("fit/{stage}"))
                        .and_then(|o| o.pointer(&format!("/parameters/{name}/value")))
                        .and_then(Value::as_f64),
                };
                let mut e =
                    json!({ "value": value, "unit": unit, "source": describe_source(&p.source) });
                if let Source::Lab { test, quantity } = &p.source
                    && let Some(u) = output_of(&format!("lab/{test}"))
                        .and_then(|o| o.pointer(&format!("/quantities/{quantity}/uncertainty")))
                {
                    e["uncertainty"] = u.clone();
                }
                if let Source::Stage { stage, provisional } = &p.source {
                    if let Some(fp) = output_of(&format!("fit/{stage}"))
                        .and_then(|o| o.pointer(&format!("/parameters/{name}")))
                    {
                        for k in [
                            "uncertainty",
                            "lo95",
                            "hi95",
                            "r2",
                            "r2_first_order",
                            "r2_second_order",
                            "order_used",
                            "precision",
                        ] {
                            if let Some(v) = fp.get(k) {
                                e[k] = v.clone();
                            }
                        }
                    } else {
                        e["calibrated"] = json!(false);
                        e["provisional"] = json!(provisional);
                    }
                }
                e
            }
        };
        if entry.get("calibrated").is_none() {
            let calibrated = matches!(p.source, Source::Stage { .. })
                && entry.get("value").is_some_and(|v| !v.is_null());
            entry["calibrated"] = json!(calibrated);
        }
        params.insert(name.clone(), entry);
    }
    // The particle model the set is valid for (box 4), its mass at the
    // set's ρ_p (calibrated, or the value the table shows).
    let rho_p = params
        .get("rho_p")
        .and_then(|e| e.get("value"))
        .and_then(Value::as_f64);
    let particle = demflow::particle::summary(&l.campaign.particle, rho_p);
    // Simulation warnings, grouped per stage (calibration stages, then
    // verification, sensitivity and validation).
    let sim_outputs: Vec<(&str, &str, &Value)> = plan
        .nodes
        .iter()
        .filter(|n| n.kind == "sim")
        .filter_map(|n| Some((n.stage.as_deref()?, n.id.as_str(), output_of(&n.id)?)))
        .collect();
    let sim_warnings = demflow::sim_warnings::summarise(sim_outputs);
    let fixed_point = l
        .expanded
        .fixed_point
        .as_ref()
        .map(|fp| demflow::fixed_point::plan_view(fp, &plan));
    if as_json {
        let mut out = json!({ "campaign": l.campaign.name, "particle": particle, "parameters": params, "lab": lab, "simulation_warnings": sim_warnings });
        if let Some(fp) = &fixed_point {
            out["fixed_point"] = fp.clone();
        }
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "particle model: {}\nthe values below hold for this particle model only\n",
        particle.line()
    );
    println!(
        "{:<12} {:>26} {:<6} {:<36} R² (1st / 2nd order)",
        "parameter", "value", "unit", "source"
    );
    for (name, e) in &params {
        let value = match e.get("value").and_then(Value::as_f64) {
            Some(v) => {
                let mut s = fmt_num(v);
                if let Some(u) = e.get("uncertainty").and_then(Value::as_f64) {
                    s.push_str(&format!(" ± {}", fmt_num(u)));
                }
                s
            }
            None => match e.get("provisional").and_then(Value::as_f64) {
                Some(p) => format!("(provisional {})", fmt_num(p)),
                None => "(not calibrated yet)".into(),
            },
        };
        let r2 = match (
            e.get("r2_first_order").and_then(Value::as_f64),
            e.get("r2_second_order").and_then(Value::as_f64),
        ) {
            (Some(a), Some(b)) => format!("{a:.4} / {b:.4}"),
            (Some(a), None) => format!("{a:.4} / -"),
            (None, Some(b)) => format!("- / {b:.4}"),
            _ => String::new(),
        };
        println!(
            "{:<12} {:>26} {:<6} {:<36} {r2}",
            name,
            value,
            e.get("unit").and_then(Value::as_str).unwrap_or(""),
            e.get("source").and_then(Value::as_str).unwrap_or("")
        );
    }
    for (name, e) in &params {
        let Some(p) = e.get("precision") else {
            continue;
        };
        let num = |k: &str| p.get(k).and_then(Value::as_f64).map(fmt_num);
        println!(
            "precision {name}: target {}, achieved {} (lab part alone {}), {} simulations used ({} max); {}",
            num("target").unwrap_or_else(|| "-".into()),
            num("achieved").unwrap_or_else(|| "-".into()),
            num("lab_sigma").unwrap_or_else(|| "-".into()),
            p["simulations"],
            p["max_simulations"],
            p["stop_reason"].as_str().unwrap_or("")
        );
    }
    let warnings: Vec<String> = l
        .campaign
        .stages
        .iter()
        .filter_map(|s| output_of(&format!("fit/{}", s.name)).map(|o| (s, o)))
        .flat_map(|(s, o)| {
            o.get("warnings")
                .and_then(Value::as_array)
                .map(|w| {
                    w.iter()
                        .filter_map(Value::as_str)
                        .map(|w| format!("{}: {w}", s.name))
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default()
        })
        .collect();
    if let Some(fp) = &fixed_point {
        print_fixed_point_rounds(fp);
    }
    for w in warnings {
        println!("warning: {w}");
    }
    for g in &sim_warnings {
        println!("simulation warning: {}", g.line());
    }
    Ok(ExitCode::SUCCESS)
}

/// Each fixed-point round's values in `params`, and how the iteration ended.
fn print_fixed_point_rounds(fp: &Value) {
    let result = &fp["result"];
    let Some(reason) = result["stop_reason"].as_str() else {
        println!(
            "\nfixed point: not computed yet ({} rounds at most); the values above are the first calibration's",
            fp["max_rounds"]
        );
        return;
    };
    println!("\nfixed point ({}σ): {reason}", fp["tolerance"]);
    for r in result["rounds"].as_array().into_iter().flatten() {
        let values: Vec<String> = r["values"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(p, v)| {
                format!(
                    "{p} {} ± {}",
                    fmt_num(v["value"].as_f64().unwrap_or(f64::NAN)),
                    fmt_num(v["uncertainty"].as_f64().unwrap_or(f64::NAN))
                )
            })
            .collect();
        println!("  round {}: {}", r["round"], values.join(", "));
    }
}

/// `demflow report`: plan everything (cheap nodes evaluate in memory, no
/// simulation runs), map the outputs into the report and write DIR/index.html.
pub fn report(
    path: &Path,
    out_dir: &Path,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let cache = Cache::at(cache_dir);
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    let (plan, failed) = demflow::report_data::plan_all(&l.graph, &ev, &cache, &l.campaign.name)
        .map_err(|e| miette!("{e}"))?;
    warn_corrupt(&plan);
    let mut run_command = format!("demflow run {}", path.display());
    if let Some(e) = engine {
        run_command.push_str(&format!(" --engine {e}"));
    }
    run_command.push_str(&format!(" --cache {}", cache_dir.display()));
    let inputs = demflow::report_data::ReportInputs {
        campaign: &l.campaign,
        engine: l.engine.as_ref(),
        expanded: &l.expanded,
        plan: &plan,
        run_command: Some(run_command),
        generated_at: None,
        failed: &failed,
    };
    let data = demflow::report_data::collect(&inputs);
    let file = demflow_report::write_html(out_dir, &data).map_err(|e| miette!("{e}"))?;
    for m in &data.missing {
        eprintln!("not computed yet: {}: {}", m.stage, m.reason);
    }
    for w in &data.warnings {
        eprintln!("warning: {w}");
    }
    println!("{}", file.display());
    Ok(ExitCode::SUCCESS)
}

pub fn graph(path: &Path, format: GraphFormat, engine: Option<&str>) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let text = match format {
        GraphFormat::Dot => l.graph.to_dot(),
        GraphFormat::Mermaid => l.graph.to_mermaid(),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

pub fn gc(
    paths: &[PathBuf],
    dry_run: bool,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let cache = if dry_run {
        Cache::at(cache_dir)
    } else {
        open_cache(cache_dir)?
    };
    let mut live = HashSet::new();
    for p in paths {
        let l = load(p, engine)?;
        let plan = do_plan(&l, &cache, &[])?;
        live.extend(plan.live_keys());
    }
    let report = cache.gc(&live, dry_run).map_err(|e| miette!("{e}"))?;
    for e in &report.removed {
        println!(
            "{} {} {:<40} {:>10} bytes",
            if dry_run { "would remove" } else { "removed" },
            e.key.short(),
            e.node_id.as_deref().unwrap_or("?"),
            e.bytes
        );
    }
    println!(
        "{} {} entries ({} bytes); kept {}",
        if dry_run { "would remove" } else { "removed" },
        report.removed.len(),
        report.bytes,
        report.kept
    );
    Ok(ExitCode::SUCCESS)
}

/// `demflow cache verify [--repair]`: see [`demflow_core::fsck`].
pub fn cache_verify(cache_dir: &Path, repair: bool, as_json: bool) -> Result<ExitCode> {
    if !cache_dir.is_dir() {
        return Err(miette!("cache {}: no such directory", cache_dir.display()));
    }
    let (report, moved) = if repair {
        let cache = open_cache(cache_dir)?;
        let lock = cache
            .lock_exclusive(false, |_| {})
            .map_err(|e| miette!("cache verify --repair: {e}"))?;
        let (report, moved) = cache.repair(&lock).map_err(|e| miette!("{e}"))?;
        (report, Some(moved))
    } else {
        let report = Cache::at(cache_dir).verify().map_err(|e| miette!("{e}"))?;
        (report, None)
    };
    // After a repair every finding has been moved out of the way.
    let clean = report.is_clean() || moved.is_some();
    if as_json {
        let out = json!({
            "cache": cache_dir,
            "report": report,
            "repaired": moved,
            "clean": clean,
        });
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
    } else {
        for (i, f) in report.findings.iter().enumerate() {
            let mut line = format!("{:<8}  {}", f.kind.word(), f.corruption);
            if let Some(m) = &moved {
                match &m[i] {
                    Some(q) => line.push_str(&format!(" → quarantined in {}", q.display())),
                    None => line.push_str(" (gone meanwhile)"),
                }
            }
            println!("{line}");
        }
        println!(
            "{} entries and {} manifests verified{}; {} problem(s){}{}",
            report.entries_ok,
            report.manifests_ok,
            if report.legacy_manifests > 0 {
                format!(
                    " ({} format-1 manifests without a hash, rewritten by the next run)",
                    report.legacy_manifests
                )
            } else {
                String::new()
            },
            report.findings.len(),
            if moved.is_some() && !report.is_clean() {
                ", all quarantined"
            } else {
                ""
            },
            if report.in_progress > 0 {
                format!(
                    "; {} in-progress item(s) in tmp/ left alone",
                    report.in_progress
                )
            } else {
                String::new()
            }
        );
    }
    Ok(if clean {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `demflow rig`'s options beyond the parameter point.
pub struct RigRunOptions {
    /// `SETTING=VALUE` overrides over the preset.
    pub settings: Vec<String>,
    /// Keep the run's files here.
    pub out: Option<PathBuf>,
    /// Threads (default every core).
    pub threads: Option<usize>,
}

#[allow(clippy::too_many_arguments)]
pub fn rig(
    name: &str,
    set: &[String],
    preset: Preset,
    moist: bool,
    seed: u64,
    opts: &RigRunOptions,
    as_json: bool,
    particle: &crate::ParticleArgs,
    engine: Option<&str>,
) -> Result<ExitCode> {
    if !demflow_engine_api::RIGS.contains(&name) {
        return Err(miette!(
            "unknown rig `{name}`; canonical names: {}",
            demflow_engine_api::RIGS.join(", ")
        ));
    }
    let engine =
        make_engine(engine.unwrap_or("embedded"), Path::new(".")).map_err(|e| miette!("{e}"))?;
    engine.check_available().map_err(|e| miette!("{e}"))?;
    let (params, design_point) = param_overrides(set)?;
    let schema = engine.rig_schema(name).map_err(|e| miette!("{e}"))?;
    let mut settings = serde_json::Map::new();
    settings.insert(
        "preset".into(),
        json!(match preset {
            Preset::Quick => "quick",
            Preset::Full => "full",
        }),
    );
    for s in &opts.settings {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| miette!("--setting {s}: expected SETTING=VALUE"))?;
        settings.insert(k.into(), setting_value(&schema, k, v, "--setting")?);
    }
    let settings = Value::Object(settings);
    engine
        .validate_settings(name, &settings)
        .map_err(|e| miette!("{e}"))?;
    let state = if moist {
        MaterialState::Moist
    } else {
        MaterialState::Dry
    };
    check_parameters_used(engine.as_ref(), name, state, moist, &design_point)?;
    let keep = opts.out.as_deref().map(new_output_dir).transpose()?;
    // One simulation: it may use every core (results do not depend on it).
    let threads = opts
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let request = SimRequest {
        threads,
        rig: name.into(),
        settings: settings.clone(),
        params,
        material_state: state,
        particle: rig_particle(particle)?,
        seed,
        design_point,
        checkpoint: None,
    };
    let spinner = Spinner(ProgressBar::new_spinner());
    let started = Instant::now();
    let out = run_once_in(engine.as_ref(), &request, &spinner, keep.as_deref())?;
    drop(spinner);
    if as_json {
        let v = json!({ "rig": name, "engine": engine.name(), "particle": demflow::particle::summary(&request.particle, request.params.get("rho_p").copied()), "settings": request.settings, "params": request.params, "responses": out.responses, "details": out.details, "files": keep.as_ref().map(|d| json!({ "dir": d, "out": out.files, "series": out.series })), "wall_seconds": started.elapsed().as_secs_f64() });
        println!("{}", serde_json::to_string_pretty(&v).into_diagnostic()?);
    } else {
        println!(
            "rig {name} on engine {} ({:.1} s), particle model: {}",
            engine.name(),
            started.elapsed().as_secs_f64(),
            demflow::particle::summary(&request.particle, request.params.get("rho_p").copied())
                .line()
        );
        for (k, v) in &out.responses {
            println!(
                "  {k:<22} {v:>12.4} {}",
                demflow_engine_api::response_unit(k).unwrap_or("")
            );
        }
        if let Some(d) = &keep {
            println!("  files kept in {}", d.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--out DIR`: a directory that does not exist yet, or an empty one (a
/// run never writes over earlier results).
fn new_output_dir(dir: &Path) -> Result<PathBuf> {
    if dir.exists() {
        let empty = std::fs::read_dir(dir)
            .map_err(|e| miette!("--out {}: {e}", dir.display()))?
            .next()
            .is_none();
        if !empty {
            return Err(miette!(
                "--out {}: the directory exists and is not empty; name a new one (a run never writes over earlier results)",
                dir.display()
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| miette!("--out {}: {e}", dir.display()))?;
    Ok(dir.to_path_buf())
}

/// A `--set` parameter the rig's result cannot depend on is an error: the
/// run would print it among its parameters and ignore it (adhesion and
/// cohesion act on moist runs only).
pub(crate) fn check_parameters_used(
    engine: &dyn Engine,
    rig: &str,
    state: MaterialState,
    moist: bool,
    design_point: &BTreeMap<String, f64>,
) -> Result<()> {
    let used = engine.parameters_used(rig, state);
    for k in design_point.keys() {
        if !used.contains(k) {
            return Err(miette!(
                "--set {k}: rig `{rig}` does not use `{k}`{} (it uses {}); a run at a value that changes nothing would mislead",
                if !moist && matches!(k.as_str(), "ed_a" | "ed_c") {
                    " when dry: add --moist"
                } else {
                    ""
                },
                used.join(", ")
            ));
        }
    }
    Ok(())
}

/// Parse one rig setting's value by the type the rig declares for it.
pub(crate) fn setting_value(
    schema: &demflow_engine_api::RigSchema,
    name: &str,
    raw: &str,
    flag: &str,
) -> Result<Value> {
    use demflow_engine_api::SettingKind;
    let def = schema.settings.get(name).ok_or_else(|| {
        miette!(
            "{flag}: rig `{}` has no setting `{name}`; it has: {}",
            schema.rig,
            schema.setting_names()
        )
    })?;
    let v = match &def.kind {
        SettingKind::Number { .. } => json!(
            raw.parse::<f64>()
                .map_err(|_| miette!("{flag} {name}={raw}: `{raw}` is not a number"))?
        ),
        SettingKind::Bool => json!(
            raw.parse::<bool>()
                .map_err(|_| miette!("{flag} {name}={raw}: expected true or false"))?
        ),
        SettingKind::Text { .. } => json!(raw),
        SettingKind::ParameterMap => {
            return Err(miette!(
                "{flag} {name}: a parameter map cannot be set on the command line"
            ));
        }
    };
    schema
        .check_setting(name, &v)
        .map_err(|e| miette!("{flag} {name}={raw}: {e}"))?;
    Ok(v)
}

/// `demflow::default_parameters()` with the `--set PARAM=VALUE` overrides,
/// and the overrides alone (the ad-hoc run's design point).
pub(crate) fn param_overrides(
    set: &[String],
) -> Result<(demflow_engine_api::ParamSet, BTreeMap<String, f64>)> {
    let mut params = demflow::default_parameters();
    let mut design_point = BTreeMap::new();
    for s in set {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| miette!("--set {s}: expected PARAM=VALUE"))?;
        if demflow_rigs::settings::PARTICLE_MODEL_SETTINGS.contains(&k) {
            return Err(miette!(
                "--set {s}: {}",
                demflow_rigs::settings::particle_setting_error(k)
            ));
        }
        let v: f64 = v
            .parse()
            .map_err(|_| miette!("--set {s}: `{v}` is not a number"))?;
        campaign::check_parameter_value(k, v).map_err(|m| miette!("--set {k}: {m}"))?;
        params.insert(k.to_string(), v);
        design_point.insert(k.to_string(), v);
    }
    Ok((params, design_point))
}

/// Runs `request` (its fill first, when the rig has one) in a temporary
/// directory: one ad-hoc simulation, as `demflow rig` and `demflow
/// fidelity` run them.
pub(crate) fn run_once(
    engine: &dyn Engine,
    request: &SimRequest,
    progress: &dyn ProgressSink,
) -> Result<demflow_engine_api::SimOutput> {
    run_once_in(engine, request, progress, None)
}

/// [`run_once`], keeping the fill and run directories under `keep` when
/// given (`keep/fill`, `keep/out`).
pub(crate) fn run_once_in(
    engine: &dyn Engine,
    request: &SimRequest,
    progress: &dyn ProgressSink,
    keep: Option<&Path>,
) -> Result<demflow_engine_api::SimOutput> {
    let temp = tempfile::tempdir().into_diagnostic()?;
    let root = keep.unwrap_or(temp.path());
    let state = request.material_state;
    let fill_dir = match engine.fill_for(&request.rig, &request.settings, state) {
        Some(fill) => {
            let req = demflow_engine_api::FillRequest {
                threads: request.threads,
                fill,
                params: request.params.clone(),
                material_state: state,
                particle: request.particle.clone(),
                seed: request.seed,
                checkpoint: None,
            };
            let fd = root.join("fill");
            std::fs::create_dir_all(&fd).into_diagnostic()?;
            engine
                .run_fill(&req, &fd, progress)
                .map_err(|e| miette!("{e}"))?;
            Some(fd)
        }
        None => None,
    };
    let out_dir = root.join("out");
    std::fs::create_dir_all(&out_dir).into_diagnostic()?;
    engine
        .run(request, fill_dir.as_deref(), &out_dir, progress)
        .map_err(|e| miette!("{e}"))
}

/// The particle model of `demflow rig`: a campaign's, or the iron-ore clump
/// at `--particle-scale`.
pub(crate) fn rig_particle(p: &crate::ParticleArgs) -> Result<demflow_engine_api::ParticleModel> {
    if let Some(path) = &p.particle_from {
        return Ok(campaign::load(path).map_err(campaign_error)?.particle);
    }
    let s = p.particle_scale;
    let max = demflow_engine_api::ParticleModel::MAX_SCALE;
    if !(s.is_finite() && s > 0.0 && s <= max) {
        return Err(miette!(
            "--particle-scale {s}: expected a coarse-graining factor in (0, {max}] (1 = the iron-ore clump, 2 = every radius doubled)"
        ));
    }
    Ok(demflow_engine_api::ParticleModel::iron_ore_clump().with_scale(s))
}

/// The LIGGGHTS binary: `DEMFLOW_LIGGGHTS`, else `liggghts` or `lmp` on PATH.
fn find_liggghts() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DEMFLOW_LIGGGHTS") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| ["liggghts", "lmp_auto", "lmp"].map(|n| d.join(n)))
        .find(|p| p.is_file())
}

pub fn bench_pour(
    threads: usize,
    steps: u64,
    clumps: usize,
    as_json: bool,
    compare: bool,
) -> Result<ExitCode> {
    use demflow_dem::bench::{PourBenchOptions, run_pour, run_pour_liggghts};
    let opts = PourBenchOptions {
        threads: threads.max(1),
        steps,
        clumps,
        ..PourBenchOptions::default()
    };
    let liggghts = if compare {
        Some(find_liggghts().ok_or_else(|| {
            miette!("--compare-liggghts: no LIGGGHTS binary found; set DEMFLOW_LIGGGHTS=/path/to/liggghts or put `liggghts` (or `lmp`) on PATH")
        })?)
    } else {
        None
    };
    eprintln!(
        "pour benchmark: {} clumps, {} steps, {} threads (embedded engine)...",
        opts.clumps, opts.steps, opts.threads
    );
    let ours = run_pour(&opts).map_err(|e| miette!("embedded pour benchmark: {e}"))?;
    let theirs = match &liggghts {
        Some(bin) => {
            eprintln!("pour benchmark in LIGGGHTS ({})...", bin.display());
            let dir = tempfile::tempdir().into_diagnostic()?;
            Some(
                run_pour_liggghts(&opts, bin, dir.path())
                    .map_err(|e| miette!("LIGGGHTS pour benchmark: {e}"))?,
            )
        }
        None => None,
    };
    if as_json {
        let mut v = json!({ "options": opts, "embedded": ours });
        if let Some(t) = &theirs {
            v["liggghts"] = json!(t);
            v["speed_ratio"] = json!(ours.sphere_steps_per_second / t.sphere_steps_per_second);
        }
        println!("{}", serde_json::to_string_pretty(&v).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<14} {:>18} {:>10} {:>14} {:>10}",
        "engine", "sphere-steps/s", "wall s", "bed height mm", "packing"
    );
    for r in std::iter::once(&ours).chain(theirs.as_ref()) {
        println!(
            "{:<14} {:>18.3e} {:>10.2} {:>14.2} {:>10.4}",
            r.engine,
            r.sphere_steps_per_second,
            r.wall_seconds,
            r.bed_height * 1e3,
            r.packing_fraction
        );
    }
    if let Some(t) = &theirs {
        println!(
            "embedded / LIGGGHTS: speed {:.2}x, bed height {:+.1} %, packing {:+.1} %",
            ours.sphere_steps_per_second / t.sphere_steps_per_second,
            100.0 * (ours.bed_height / t.bed_height - 1.0),
            100.0 * (ours.packing_fraction / t.packing_fraction - 1.0)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `demflow bench rig`: one segment of a rig in the embedded engine and,
/// with `liggghts_processes`, in LIGGGHTS (`demflow_rigs::bench`).
#[allow(clippy::too_many_arguments)]
pub fn bench_rig(
    name: &str,
    preset: Preset,
    phase: &str,
    sim_time: f64,
    from: Option<f64>,
    threads: usize,
    liggghts_processes: Option<usize>,
    seed: u64,
    as_json: bool,
    particle: &crate::ParticleArgs,
) -> Result<ExitCode> {
    use demflow_rigs::bench::{DENSE_FROM, Phase, Segment};
    let phase = Phase::parse(phase).map_err(|m| miette!("--phase: {m}"))?;
    let from = match (phase, from) {
        (Phase::Fill, Some(f)) if f != 0.0 => {
            return Err(miette!(
                "--from {f}: the fill segment starts at 0 (use --phase dense for a later window)"
            ));
        }
        (Phase::Fill, _) => 0.0,
        (_, f) => f.unwrap_or(DENSE_FROM),
    };
    let segment = Segment {
        phase,
        from,
        sim_time,
    };
    segment.check(name).map_err(|e| miette!("{e}"))?;
    let settings =
        json!({ "preset": match preset { Preset::Quick => "quick", Preset::Full => "full" } });
    let request = SimRequest {
        threads: threads.max(1),
        rig: name.into(),
        settings,
        params: demflow::default_parameters(),
        material_state: MaterialState::Dry,
        particle: rig_particle(particle)?,
        seed,
        design_point: BTreeMap::new(),
        checkpoint: None,
    };
    let liggghts = match liggghts_processes {
        Some(np) => {
            let e = demflow_liggghts::LiggghtsEngine::new().with_np(np);
            e.check_available().map_err(|e| miette!("{e}"))?;
            Some(e)
        }
        None => None,
    };
    let dir = tempfile::tempdir().into_diagnostic()?;
    eprintln!(
        "segment `{}` of {name} (embedded engine, {threads} thread(s))...",
        phase.name()
    );
    let ours = demflow_rigs::bench::run_segment(&request, &segment)
        .map_err(|e| miette!("embedded segment: {e}"))?;
    let theirs = match &liggghts {
        Some(e) => {
            eprintln!(
                "the same segment in LIGGGHTS ({})...",
                e.launcher().binary.display()
            );
            Some(
                demflow_liggghts::rigs::run_segment(
                    e.launcher(),
                    &request,
                    &segment,
                    &dir.path().join("liggghts"),
                )
                .map_err(|e| miette!("LIGGGHTS segment: {e}"))?,
            )
        }
        None => None,
    };
    let ratio = theirs
        .as_ref()
        .map(|t| ours.sphere_steps_per_second / t.sphere_steps_per_second);
    if as_json {
        let mut v = json!({ "rig": name, "segment": segment, "embedded": ours });
        if let (Some(t), Some(r)) = (&theirs, ratio) {
            v["liggghts"] = json!(t);
            v["speed_ratio"] = json!(r);
        }
        println!("{}", serde_json::to_string_pretty(&v).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{name} segment `{}`: {sim_time} s from t = {from} s (Δt {:.3e} s)",
        phase.name(),
        ours.dt
    );
    println!(
        "{:<10} {:>8} {:>10} {:>8} {:>18} {:>10}",
        "engine", "threads", "spheres", "steps", "sphere-steps/s", "loop s"
    );
    for r in std::iter::once(&ours).chain(theirs.as_ref()) {
        println!(
            "{:<10} {:>8} {:>10} {:>8} {:>18.3e} {:>10.2}",
            r.engine, r.threads, r.spheres, r.steps, r.sphere_steps_per_second, r.loop_seconds
        );
    }
    if let Some(r) = ratio {
        println!("embedded / LIGGGHTS: speed {r:.2}x");
    }
    Ok(ExitCode::SUCCESS)
}

/// Progress of an ad-hoc rig run: a spinner with the phase and simulated
/// time (hidden when stderr is not a terminal).
pub(crate) struct Spinner(pub(crate) ProgressBar);

impl ProgressSink for Spinner {
    fn report(&self, p: Progress) {
        self.0.set_message(format!(
            "{} t = {:.3} / {:.3} s",
            p.phase, p.simulated, p.target
        ));
        self.0.tick();
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
