//! The CLI side of the Slurm executor (crates/slurm): the campaign's
//! `executor:` section, `run --executor slurm`, the hidden `worker`
//! subcommand that a Slurm task runs, and `status`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use demflow::campaign::{self, Campaign};
use demflow::engines::make_engine_with_rigs;
use demflow::eval::DemflowEvaluator;
use demflow::expand::{Expanded, expand};
use demflow_core::{Cache, Cost, Graph, ProgressEvent};
use demflow_engine_api::Engine;
use demflow_slurm::{ExecutorConfig, ExecutorKind, JobSpec, NodeState, SlurmCli, SlurmEvaluator, SlurmOptions};
use miette::{IntoDiagnostic, Result, miette};
use serde::Deserialize;
use serde_json::{Value, json};

/// Only the `executor:` key of a campaign file (the rest is ignored here;
/// the campaign loader checks it).
#[derive(Deserialize)]
struct ExecutorOnly {
    #[serde(default)]
    executor: Option<Value>,
}

/// The campaign's `executor:` section (defaults when absent), validated.
pub fn executor_config(campaign_path: &Path) -> Result<ExecutorConfig> {
    let text = std::fs::read_to_string(campaign_path).map_err(|e| miette!("{}: {e}", campaign_path.display()))?;
    let raw: ExecutorOnly =
        serde_saphyr::from_str(&text).map_err(|e| miette!("{}: invalid campaign file: {e}", campaign_path.display()))?;
    let cfg: ExecutorConfig = match raw.executor {
        None | Some(Value::Null) => ExecutorConfig::default(),
        Some(v) => serde_json::from_value(v).map_err(|e| {
            miette!(
                "{}: executor section: {e} (fields: type, partition, time, cpus, memory, ntasks, launcher, sbatch, modules, prologue, poll_interval, submit_window, max_array_size, marker_grace)",
                campaign_path.display()
            )
        })?,
    };
    cfg.validate().map_err(|e| miette!("{}: {e}", campaign_path.display()))?;
    Ok(cfg)
}

/// Which executor a run uses: `--executor`, else the campaign's `executor.type`.
pub fn executor_kind(cfg: &ExecutorConfig, flag: Option<&str>) -> Result<ExecutorKind> {
    match flag {
        Some(f) => f.parse().map_err(|e: String| miette!("--executor: {e}")),
        None => Ok(cfg.kind),
    }
}

/// Wraps the campaign's evaluator so that simulations run as Slurm jobs.
/// The jobs re-run this binary as `demflow worker --job SPEC`, loading
/// the same campaign with the same engine.
pub fn slurm_evaluator<'a>(
    inner: DemflowEvaluator<'a>,
    cfg: ExecutorConfig,
    campaign_path: &Path,
    engine_override: Option<&str>,
    retry: u32,
) -> Result<SlurmEvaluator<DemflowEvaluator<'a>>> {
    let exe = std::env::current_exe().into_diagnostic()?;
    let campaign = std::fs::canonicalize(campaign_path).map_err(|e| miette!("{}: {e}", campaign_path.display()))?;
    let opts = SlurmOptions {
        worker_command: vec![exe.display().to_string(), "worker".into(), "--job".into(), demflow_slurm::SPEC_PLACEHOLDER.into()],
        app: json!({ "campaign": campaign, "engine": engine_override }),
        workdir: None,
        retry,
        cli: SlurmCli::new(),
    };
    SlurmEvaluator::new(inner, cfg, opts).map_err(|e| miette!("{e}"))
}

struct Loaded {
    campaign: Campaign,
    engine: Box<dyn Engine>,
    expanded: Expanded,
    graph: Graph,
}

fn load(path: &Path, engine_override: Option<&str>) -> std::result::Result<Loaded, String> {
    let campaign = campaign::load(path).map_err(|e| e.to_string())?;
    // Same resolution as the driver: an override is relative to the
    // working directory (the job runs in the driver's), the campaign's own
    // spec to the campaign file.
    let rig_files: Vec<_> = campaign.rig_files.values().cloned().collect();
    let engine = match engine_override {
        Some(spec) => make_engine_with_rigs(spec, Path::new("."), &rig_files),
        None => make_engine_with_rigs(&campaign.engine, &campaign.dir, &rig_files),
    }
    .map_err(|e| e.to_string())?;
    engine.check_available().map_err(|e| e.to_string())?;
    let expanded = expand(&campaign, engine.as_ref()).map_err(|e| e.to_string())?;
    let graph = Graph::new(expanded.nodes.clone()).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Loaded { campaign, engine, expanded, graph })
}

/// `demflow worker --job SPEC`: compute one node inside a Slurm task.
/// Exit status 0 when the result is committed, 1 when the node failed
/// (the completion marker holds the error), 2 when the spec is unreadable.
pub fn worker(job: &Path) -> Result<ExitCode> {
    let spec = JobSpec::load(job).map_err(|e| miette!("{e}"))?;
    let campaign_path = spec.app.get("campaign").and_then(Value::as_str).map(PathBuf::from);
    let engine = spec.app.get("engine").and_then(Value::as_str).map(str::to_owned);
    let fail = |msg: String| -> Result<ExitCode> {
        eprintln!("demflow worker: node {} failed: {msg}", spec.node.id);
        demflow_slurm::fail_job(&spec, &msg).map_err(|e| miette!("{e}"))?;
        Ok(ExitCode::from(1))
    };
    let Some(campaign_path) = campaign_path else {
        return fail(format!("job spec {} names no campaign", job.display()));
    };
    let l = match load(&campaign_path, engine.as_deref()) {
        Ok(l) => l,
        Err(e) => return fail(format!("loading {}: {e}", campaign_path.display())),
    };
    let Some(node) = l.graph.node(&spec.node.id).cloned() else {
        return fail(format!("the campaign {} no longer has node `{}`", campaign_path.display(), spec.node.id));
    };
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    eprintln!("demflow worker: node {} (key {}), engine {} {}", node.id, spec.key.short(), l.engine.name(), l.engine.version());
    // Engines report often; the log gets a line every few seconds.
    let last = Mutex::new(Instant::now() - Duration::from_secs(60));
    let progress = |p: ProgressEvent| {
        let mut t = last.lock().expect("not poisoned");
        if t.elapsed() >= Duration::from_secs(5) {
            *t = Instant::now();
            eprintln!("progress: {}", p.message);
        }
    };
    match demflow_slurm::execute_job(&spec, &node, &ev, &progress) {
        Ok(out) => {
            eprintln!("demflow worker: committed {} ({})", node.id, out.output_hash);
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("demflow worker: {e}");
            Ok(ExitCode::from(1))
        }
    }
}

/// `demflow status CAMPAIGN`: queued, running, finished and failed
/// simulations, from the job records plus one scheduler query.
pub fn status(path: &Path, as_json: bool, engine: Option<&str>, cache_dir: &Path) -> Result<ExitCode> {
    let l = load(path, engine).map_err(|e| miette!("{e}"))?;
    let cache = Cache::at(cache_dir);
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    let plan = demflow_core::plan(&l.graph, &ev, &cache, &[], &l.campaign.name).map_err(|e| miette!("{e}"))?;
    crate::warnings::warn_corrupt(&plan);
    let nodes: Vec<(String, Option<demflow_core::Key>)> = plan
        .nodes
        .iter()
        .filter(|n| l.graph.node(&n.id).is_some_and(|s| s.cost == Cost::Expensive))
        .map(|n| (n.id.clone(), n.key.clone()))
        .collect();
    let rows = demflow_slurm::status(&cache, &nodes, &SlurmCli::new()).map_err(|e| miette!("{e}"))?;
    // How far each unfinished run that checkpointed got.
    let checkpoints: BTreeMap<String, demflow_engine_api::CheckpointProgress> = rows
        .iter()
        .filter(|r| r.state.word() != "finished")
        .filter_map(|r| {
            let dir = cache.work_area(r.key.as_ref()?).join("checkpoint");
            Some((r.id.clone(), l.engine.checkpoint_progress(&dir)?))
        })
        .collect();
    let count = |w: &str| rows.iter().filter(|r| r.state.word() == w).count();
    let words = ["finished", "running", "queued", "failed", "not submitted", "waiting"];
    if as_json {
        let counts: serde_json::Map<String, Value> = words.iter().map(|w| (w.replace(' ', "_"), json!(count(w)))).collect();
        let out = json!({ "campaign": l.campaign.name, "nodes": rows, "counts": counts, "checkpoints": checkpoints });
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
        return Ok(ExitCode::SUCCESS);
    }
    let idw = rows.iter().map(|r| r.id.len()).max().unwrap_or(4).max(4);
    println!("{:<idw$}  {:<13}  {:<12}  detail", "node", "state", "slurm task");
    for r in &rows {
        let (task, detail) = match &r.state {
            NodeState::Queued { task } | NodeState::Running { task } => (task.clone(), String::new()),
            NodeState::Failed { task, slurm_state, error, log } => {
                let mut d = slurm_state.clone();
                if let Some(e) = error {
                    d.push_str(&format!(": {e}"));
                }
                d.push_str(&format!("; log {}", log.display()));
                (task.clone(), d)
            }
            NodeState::Waiting => (String::new(), "upstream not computed yet".into()),
            _ => (String::new(), String::new()),
        };
        let detail = match checkpoints.get(&r.id) {
            Some(c) => {
                let at = match (&c.phase, c.simulated_seconds) {
                    (Some(p), Some(t)) => format!("in phase `{p}` at t = {t:.3} s"),
                    _ => "between phases".into(),
                };
                let sep = if detail.is_empty() { "" } else { "; " };
                format!("{detail}{sep}checkpoint: {} phases done, {at}", c.phases_done)
            }
            None => detail,
        };
        println!("{:<idw$}  {:<13}  {:<12}  {detail}", r.id, r.state.word(), task);
    }
    let summary: Vec<String> = words.iter().map(|w| format!("{} {w}", count(w))).collect();
    println!("{}", summary.join(", "));
    Ok(ExitCode::SUCCESS)
}
