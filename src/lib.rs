//! demflow: declarative, reproducible DEM calibration campaigns.
//!
//! This crate is the application: it reads a campaign file ([`campaign`]),
//! expands it into a build graph ([`expand`]), computes the nodes
//! ([`eval`], [`fitnode`]) on an engine ([`engines`]) and drives
//! `demflow-core`'s planner and executor. The `demflow` binary (src/main.rs)
//! is the only place that prints.
//!
//! **Architecture invariant:** only this crate knows YAML and campaigns;
//! the engine knows nothing about pipelines, the core nothing about DEM,
//! and fits are pure functions of numbers.

pub mod campaign;
mod correction;
pub mod cost;
pub mod engines;
pub mod eval;
pub mod expand;
pub mod export;
pub mod fidelity;
mod fitdata;
pub mod outputs;
pub mod fitnode;
pub mod fixed_point;
pub mod node_versions;
mod numbers;
pub mod particle;
pub mod report_data;
pub mod sim_warnings;
pub mod uncertainty;
pub mod upstream;

/// Default parameter values for ad-hoc `demflow rig` runs: every
/// parameter's default in the parameter table
/// (`demflow_engine_api::params::TABLE`, printed in `docs/campaign.md`,
/// "The parameter table").
pub fn default_parameters() -> demflow_engine_api::ParamSet {
    demflow_engine_api::params::defaults()
}
