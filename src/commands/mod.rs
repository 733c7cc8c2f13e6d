//! The subcommands: load, expand, plan/run through demflow-core, print.
//!
//! One module per subcommand; `loaded` (a campaign ready for a command),
//! `format` (numbers in text output) and `helpers` (the ad-hoc runs of
//! `rig` and `fidelity`) are shared. The functions `main` dispatches to are
//! re-exported here, so callers name them `commands::plan` etc.

mod bench;
mod cache;
mod export;
mod format;
mod graph;
mod helpers;
mod loaded;
mod params;
mod plan;
mod report;
mod rig;
mod run;

pub use bench::{bench_pour, bench_rig};
pub use cache::{cache_verify, gc};
pub use export::export;
pub use graph::graph;
pub(crate) use helpers::{
    Spinner, check_parameters_used, param_overrides, rig_particle, run_once, setting_value,
};
pub use params::params;
pub use plan::{PlanArgs, plan};
pub use report::report;
pub use rig::{RigRunOptions, rig};
pub use run::{RunArgs, run};
