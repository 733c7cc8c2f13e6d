//! The `demflow` command line. The only code in the workspace that prints.

mod cli;
mod commands;
mod fidelity_cmd;
mod slurm_exec;
mod warnings;

use std::process::ExitCode;

use clap::Parser;

use cli::{BenchCommand, CacheCommand, Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Long messages (cycles, paths) must stay greppable on one line.
    let _ = miette::set_hook(Box::new(|_| {
        Box::new(miette::MietteHandlerOpts::new().wrap_lines(false).build())
    }));
    let result = match cli.command {
        Command::Plan {
            campaign,
            targets,
            json,
            jobs,
            executor,
            engine,
            cache,
        } => commands::plan(
            &campaign,
            &targets,
            commands::PlanArgs {
                json,
                jobs: if jobs == 0 {
                    std::thread::available_parallelism().map_or(1, |n| n.get())
                } else {
                    jobs
                },
                executor,
            },
            engine.engine.as_deref(),
            &cache.cache,
        ),
        Command::Run {
            campaign,
            targets,
            jobs,
            keep_going,
            no_wait,
            json,
            executor,
            retry,
            engine,
            cache,
        } => commands::run(
            &campaign,
            &targets,
            commands::RunArgs {
                jobs: if jobs == 0 {
                    std::thread::available_parallelism().map_or(1, |n| n.get())
                } else {
                    jobs
                },
                keep_going,
                wait: !no_wait,
                json,
                executor,
                retry,
            },
            engine.engine.as_deref(),
            &cache.cache,
        ),
        Command::Status {
            campaign,
            json,
            engine,
            cache,
        } => slurm_exec::status(&campaign, json, engine.engine.as_deref(), &cache.cache),
        Command::Worker { job } => slurm_exec::worker(&job),
        Command::Params {
            campaign,
            json,
            engine,
            cache,
        } => commands::params(&campaign, json, engine.engine.as_deref(), &cache.cache),
        Command::Report {
            campaign,
            output,
            engine,
            cache,
        } => commands::report(&campaign, &output, engine.engine.as_deref(), &cache.cache),
        Command::Export {
            campaign,
            targets,
            format,
            output,
            engine,
            cache,
        } => commands::export(
            &campaign,
            &targets,
            format,
            output.as_deref(),
            engine.engine.as_deref(),
            &cache.cache,
        ),
        Command::Graph {
            campaign,
            format,
            engine,
        } => commands::graph(&campaign, format, engine.engine.as_deref()),
        Command::Gc {
            campaigns,
            dry_run,
            engine,
            cache,
        } => commands::gc(&campaigns, dry_run, engine.engine.as_deref(), &cache.cache),
        Command::Cache {
            command:
                CacheCommand::Verify {
                    repair,
                    json,
                    cache,
                },
        } => commands::cache_verify(&cache.cache, repair, json),
        Command::Bench {
            bench:
                BenchCommand::Pour {
                    threads,
                    steps,
                    clumps,
                    json,
                    compare_liggghts,
                },
        } => commands::bench_pour(threads, steps, clumps, json, compare_liggghts),
        Command::Bench {
            bench:
                BenchCommand::Rig {
                    name,
                    preset,
                    phase,
                    sim_time,
                    from,
                    threads,
                    compare_liggghts,
                    liggghts_processes,
                    seed,
                    json,
                    particle,
                },
        } => commands::bench_rig(
            &name,
            preset,
            &phase,
            sim_time,
            from,
            threads,
            compare_liggghts.then_some(liggghts_processes),
            seed,
            json,
            &particle,
        ),
        Command::Rig {
            name,
            rig_file,
            set,
            preset,
            moist,
            seed,
            settings,
            out,
            threads,
            json,
            particle,
            engine,
        } => commands::rig(
            name.as_deref(),
            rig_file.as_deref(),
            &set,
            preset,
            moist,
            seed,
            &commands::RigRunOptions {
                settings,
                out,
                threads,
            },
            json,
            &particle,
            engine.engine.as_deref(),
        ),
        Command::Fidelity(args) => fidelity_cmd::fidelity(&args),
    };
    match result {
        Ok(code) => code,
        Err(report) => {
            eprintln!("{report:?}");
            ExitCode::from(2)
        }
    }
}
