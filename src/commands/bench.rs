//! `demflow bench pour` and `demflow bench rig`: the engines' speed on one workload.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use demflow_engine_api::{Engine, MaterialState, SimRequest};
use miette::{IntoDiagnostic, Result, miette};
use serde_json::json;

use super::helpers::rig_particle;
use crate::cli::Preset;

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
    particle: &crate::cli::ParticleArgs,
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
