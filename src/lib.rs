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
pub mod cost;
pub mod engines;
pub mod eval;
pub mod expand;
pub mod fidelity;
pub mod fitnode;
pub mod fixed_point;
pub mod particle;
pub mod report_data;
pub mod report_tables;
pub mod sim_warnings;
pub mod uncertainty;

/// Default parameter values for ad-hoc `demflow rig` runs: the iron-ore
/// campaign's literature values (framework.md parameter table), its
/// published lab values (e_pp 0.61, e_pw 0.56, μ_pw,r 0.10) and the
/// framework's provisional values for what calibration determines
/// (frictions 0.5, ρ_p 3609 kg/m³, no cohesion or adhesion).
pub fn default_parameters() -> demflow_engine_api::ParamSet {
    [
        ("E_particle", 1.0e7),
        ("E_wall", 1.0e7),
        ("nu_particle", 0.24),
        ("nu_wall", 0.37),
        ("e_pp", 0.61),
        ("e_pw", 0.56),
        ("mu_pw_s", 0.5),
        ("mu_pw_r", 0.10),
        ("mu_pp_s", 0.5),
        ("mu_pp_r", 0.5),
        ("rho_p", 3609.0),
        ("ed_a", 0.0),
        ("ed_c", 0.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}
