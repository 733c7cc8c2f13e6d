//! The command line's clap types: the subcommands, their flags and the
//! option groups several subcommands share. `main.rs` parses and dispatches.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

/// Declarative, reproducible DEM calibration campaigns: a build tool that
/// turns a campaign file into a content-hashed graph of lab-processing,
/// simulation and fitting nodes and runs only what changed.
#[derive(Parser, Debug)]
#[command(name = "demflow", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// Options shared by the commands that open a cache.
#[derive(clap::Args, Debug, Clone)]
pub struct CacheArgs {
    /// Cache directory.
    #[arg(long, env = "DEMFLOW_CACHE", default_value = "cache")]
    pub cache: PathBuf,
}

/// `--engine NAME[:ARG]`.
#[derive(clap::Args, Debug, Clone)]
pub struct EngineArgs {
    /// Override the campaign's engine: `embedded`, `liggghts`, `liggghts:np=N` (N MPI processes), `import:FILE.csv`.
    #[arg(long, value_name = "NAME[:ARG]")]
    pub engine: Option<String>,
}

/// Graph export formats.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum GraphFormat {
    /// Graphviz DOT.
    Dot,
    /// Mermaid flowchart.
    Mermaid,
}

/// Result export formats.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// The cached simulations as the `import` engine's CSV (one row per
    /// simulation; `--engine import:FILE` reads it back).
    Csv,
    /// Every cached simulation and computed fit, with its data and
    /// coefficients.
    Json,
}

/// Rig presets of `demflow rig`.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum Preset {
    /// Scaled-down settings that run in seconds to minutes.
    Quick,
    /// The dissertation's full-fidelity settings.
    Full,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Dry run: which nodes would run and why, with simulation counts per stage.
    Plan {
        /// Campaign file.
        campaign: PathBuf,
        /// Stage names or node ids (default: everything).
        targets: Vec<String>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// Cores `run -j` would use, for the wall-time estimate; 0 = one
        /// per CPU core (as `run`).
        #[arg(long, short = 'j', default_value_t = 0)]
        jobs: usize,
        /// Estimate for `local` or `slurm` (default: the campaign's
        /// `executor.type`); Slurm runs `max_array_size` jobs of `cpus`
        /// threads at once.
        #[arg(long)]
        executor: Option<String>,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Compute the targets and everything upstream of them.
    Run {
        /// Campaign file.
        campaign: PathBuf,
        /// Stage names or node ids (default: everything).
        targets: Vec<String>,
        /// Simulations run at once (each on one core); 0 = one per CPU core.
        #[arg(long, short = 'j', default_value_t = 0)]
        jobs: usize,
        /// After a failure, keep running everything that does not depend on it.
        #[arg(long)]
        keep_going: bool,
        /// Fail at once instead of waiting when another run holds the cache.
        #[arg(long)]
        no_wait: bool,
        /// Print the run report as JSON on stdout.
        #[arg(long)]
        json: bool,
        /// Where simulations run: `local` or `slurm` (default: the
        /// campaign's `executor.type`, else local). See docs/cluster.md.
        #[arg(long, value_name = "local|slurm")]
        executor: Option<String>,
        /// Slurm: resubmit a failed simulation up to N times.
        #[arg(long, value_name = "N", default_value_t = 0)]
        retry: u32,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Simulations of a campaign run on Slurm: finished, running, queued, failed.
    Status {
        /// Campaign file.
        campaign: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Compute one node inside a Slurm job (started by `run --executor slurm`).
    #[command(hide = true)]
    Worker {
        /// The job spec, `<cache>/jobs/<key>/spec.json`.
        #[arg(long)]
        job: PathBuf,
    },
    /// The calibrated parameter set: value ± uncertainty, unit, source, R².
    Params {
        /// Campaign file.
        campaign: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Write an HTML report of what the cache holds (runs nothing).
    Report {
        /// Campaign file.
        campaign: PathBuf,
        /// Output directory; the report is DIR/index.html.
        #[arg(long, short = 'o', value_name = "DIR")]
        output: PathBuf,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Export the cached results (runs nothing): simulations as CSV in the
    /// import engine's format, or simulations and fits as JSON.
    Export {
        /// Campaign file.
        campaign: PathBuf,
        /// Only these: node ids, id prefixes (`sim/friction`) or stage names
        /// (`verification`); default everything.
        targets: Vec<String>,
        /// Output format.
        #[arg(long, value_enum, default_value = "csv")]
        format: ExportFormat,
        /// Write to FILE instead of standard output.
        #[arg(long, short = 'o', value_name = "FILE")]
        output: Option<PathBuf>,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Export the build graph.
    Graph {
        /// Campaign file.
        campaign: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value = "dot")]
        format: GraphFormat,
        #[command(flatten)]
        engine: EngineArgs,
    },
    /// Remove cache entries that none of the given campaigns reference.
    Gc {
        /// Campaign files whose entries to keep.
        #[arg(required = true)]
        campaigns: Vec<PathBuf>,
        /// Only list what would be removed.
        #[arg(long)]
        dry_run: bool,
        #[command(flatten)]
        engine: EngineArgs,
        #[command(flatten)]
        cache: CacheArgs,
    },
    /// Cache maintenance.
    Cache {
        #[command(subcommand)]
        command: CacheCommand,
    },
    /// Benchmarks of the embedded DEM engine.
    Bench {
        #[command(subcommand)]
        bench: BenchCommand,
    },
    /// Run one rig ad hoc with default parameters and print its responses.
    Rig {
        /// Canonical rig name (optional with --rig-file, which names its rig).
        #[arg(required_unless_present = "rig_file")]
        name: Option<String>,
        /// Run the rig of this rig file (docs/rigs.md, "Rig files"), a rig
        /// outside the build.
        #[arg(long = "rig-file", value_name = "PATH")]
        rig_file: Option<PathBuf>,
        /// Parameter overrides, `name=value`.
        #[arg(long = "set", value_name = "PARAM=VALUE")]
        set: Vec<String>,
        /// Settings preset.
        #[arg(long, value_enum, default_value = "quick")]
        preset: Preset,
        /// Moist material (cohesion and adhesion active).
        #[arg(long)]
        moist: bool,
        /// Random seed.
        #[arg(long, default_value_t = 10007)]
        seed: u64,
        /// Rig setting overrides over the preset, `SETTING=VALUE` (names,
        /// units and ranges in rigs/RIG.yaml).
        #[arg(long = "setting", value_name = "SETTING=VALUE")]
        settings: Vec<String>,
        /// Keep the run's files in this new directory (`fill/`: the fill
        /// state and series; `out/`: the final state, VTK for ParaView, CSV
        /// series); by default they are deleted.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Threads (default: every core; results do not depend on it).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        particle: ParticleArgs,
        #[command(flatten)]
        engine: EngineArgs,
    },
    /// Measure a rig shortcut: one rig over a ladder of one setting's values
    /// at one parameter point, N seeds per rung: response mean ± seed
    /// scatter, bias against the lab-faithful rung and CPU cost per rung.
    Fidelity(FidelityArgs),
}

/// `demflow fidelity`: one rig over a ladder of one setting.
#[derive(clap::Args, Debug, Clone)]
pub struct FidelityArgs {
    /// Canonical rig name.
    pub rig: String,
    /// The ladder: one rig setting and its values, e.g. `lift_speed=0.005,0.01,0.03`.
    #[arg(long, value_name = "SETTING=V1,V2,...")]
    pub vary: String,
    /// Seeds per rung (the first is --seed, the others derived from it as
    /// a campaign's replicates are).
    #[arg(long, default_value_t = 3)]
    pub seeds: u32,
    /// Base seed.
    #[arg(long, default_value_t = 10007)]
    pub seed: u64,
    /// Settings preset every rung starts from.
    #[arg(long, value_enum, default_value = "quick")]
    pub preset: Preset,
    /// Other rig settings of every rung, `SETTING=VALUE` (over the preset).
    #[arg(long = "setting", value_name = "SETTING=VALUE")]
    pub settings: Vec<String>,
    /// Parameter overrides, `name=value` (the one parameter point).
    #[arg(long = "set", value_name = "PARAM=VALUE")]
    pub set: Vec<String>,
    /// Moist material.
    #[arg(long)]
    pub moist: bool,
    /// The lab-faithful rung's value (default: the setting's default in
    /// rigs/RIG.yaml, which the full preset uses).
    #[arg(long, value_name = "VALUE")]
    pub reference: Option<String>,
    /// Accept a rung within this lab uncertainty of the lab-faithful one,
    /// `RESPONSE=U` (default: within the lab-faithful rung's seed scatter).
    #[arg(long = "tolerance", value_name = "RESPONSE=U")]
    pub tolerance: Vec<String>,
    /// Where to save the ladder as JSON (default fidelity-RIG-SETTING.json).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the saved JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads per run (default: every core; CPU cost is compared across
    /// rungs run with the same count).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub particle: ParticleArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
}

/// `demflow cache ...`.
#[derive(Subcommand, Debug)]
pub enum CacheCommand {
    /// Check every entry and manifest against its recorded hashes and list
    /// corrupt, partial and orphaned objects. Exit status 0: clean (after
    /// `--repair`: clean now); 1: problems remain.
    Verify {
        /// Move every finding into the cache's quarantine/ (takes the
        /// cache lock; fails while a run holds it).
        #[arg(long)]
        repair: bool,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        cache: CacheArgs,
    },
}

/// The particle model of an ad-hoc rig run: the iron-ore clump (radius
/// 1.5 mm + 0.5 mm) coarse-grained by `--particle-scale`, or a campaign's
/// `particle:` block. Rig settings and presets never change it.
#[derive(clap::Args, Debug, Clone)]
pub struct ParticleArgs {
    /// Coarse-graining factor of the iron-ore clump (2 = every radius and
    /// centre doubled, the quick campaign's model).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1.0,
        conflicts_with = "particle_from"
    )]
    pub particle_scale: f64,
    /// Take the particle model from this campaign file's `particle:` block.
    #[arg(long, value_name = "CAMPAIGN")]
    pub particle_from: Option<PathBuf>,
}

/// `demflow bench ...`.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// The reference pour: 5 000 two-sphere clumps into a box (crates/dem/src/bench.rs).
    Pour {
        /// Worker threads (LIGGGHTS: MPI processes).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Steps to run (reference: 50 000).
        #[arg(long, default_value_t = 50_000)]
        steps: u64,
        /// Clumps to insert (reference: 5 000).
        #[arg(long, default_value_t = 5_000)]
        clumps: usize,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// Also run the same case in LIGGGHTS (binary from `DEMFLOW_LIGGGHTS`,
        /// else `liggghts` or `lmp` on PATH) and compare.
        #[arg(long)]
        compare_liggghts: bool,
    },
    /// One window of a real rig procedure in both engines
    /// (crates/rigs/src/bench.rs; docs/PERFORMANCE.md, "Rig segments").
    Rig {
        /// Rig (`full_pipe`, `split_pipe`).
        name: String,
        /// Settings preset.
        #[arg(long, value_enum, default_value = "full")]
        preset: Preset,
        /// Segment: `fill` (its first --sim-time), `dense` (--sim-time of the
        /// fill from --from on), `lift` (full_pipe: the lift from the fill at
        /// --from, scraped).
        #[arg(long)]
        phase: String,
        /// Simulated seconds timed.
        #[arg(long)]
        sim_time: f64,
        /// Simulated seconds of fill before the window (dense, lift; default 0.3).
        #[arg(long)]
        from: Option<f64>,
        /// Worker threads of the embedded engine.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Also run the segment in LIGGGHTS and print the ratio.
        #[arg(long)]
        compare_liggghts: bool,
        /// LIGGGHTS MPI processes (1: no mpirun).
        #[arg(long, default_value_t = 1)]
        liggghts_processes: usize,
        /// Random seed.
        #[arg(long, default_value_t = 10007)]
        seed: u64,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        particle: ParticleArgs,
    },
}
