//! `demflow run`: execute the plan with a progress display, then print the fits' answers.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use demflow::cost::{CostModel, NodeCost, hms, literal_params};
use demflow::eval::DemflowEvaluator;
use demflow_core::{RunEvent, RunOptions};
use indicatif::{ProgressBar, ProgressStyle};
use miette::{IntoDiagnostic, Result, miette};
use serde_json::{Value, json};

use super::format::{fmt_num, fmt_param};
use super::loaded::{load, open_cache, targets_of};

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
                .is_none_or(|o| o.value.get(demflow::upstream::INACTIVE) != Some(&Value::Bool(true)))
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
            // The values the parameter set holds (a fixed-point result's
            // final round, else each stage's fit).
            let output_of = |id: &str| report.outputs.get(id).map(|o| &o.value);
            for s in &l.campaign.stages {
                if let Some(out) = demflow::fixed_point::final_fit(output_of, &s.name) {
                    for (p, e) in &out.parameters {
                        eprintln!("  {:<14} {p} = {}", s.name, fmt_param(e));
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
    let Ok(summary) = demflow::outputs::Summary::from_value(v) else {
        return;
    };
    eprintln!("{section}:");
    for r in &summary.rows {
        let reference = match (r.target, r.baseline) {
            (Some(t), _) => format!("lab {}", fmt_num(t)),
            (None, Some(b)) => format!("baseline {}", fmt_num(b)),
            _ => String::new(),
        };
        let dev = r
            .deviation_percent
            .map(|d| format!("{d:+.1} %"))
            .unwrap_or_default();
        eprintln!(
            "  {:<22} {:<24} {:<20} {:>12} {:>18} {:>9}",
            r.group,
            // Verification and validation rows are their own group.
            if r.name == r.group { "" } else { r.name.as_str() },
            r.response,
            r.value.map(fmt_num).unwrap_or_default(),
            reference,
            dev
        );
    }
}
