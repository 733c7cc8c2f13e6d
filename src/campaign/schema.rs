//! The campaign file as written: serde types that mirror the YAML one to one.
//!
//! Every struct rejects unknown keys. Nothing here is validated beyond its
//! shape; [`super::validate`] turns a [`RawCampaign`] into a checked
//! [`super::Campaign`]. The schema is documented in `docs/campaign.md`.

use std::collections::BTreeMap;

use demflow_engine_api::MaterialState;
use serde::Deserialize;
use serde_saphyr::Spanned;

/// The whole campaign file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCampaign {
    /// Campaign name; also the namespace of its manifests in the cache.
    pub campaign: String,
    /// Engine spec `NAME[:ARG]`, default `embedded`.
    #[serde(default)]
    pub engine: Option<String>,
    /// Base random seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The DEM particle model (box 4).
    pub particle: RawParticle,
    /// Lab tests by name (box 1 and box 3). Kept as JSON here and converted
    /// to `demflow_lab::LabTest` during validation, so that an error inside
    /// an entry (an internally tagged enum, which serde buffers) still names
    /// the entry's line and column.
    #[serde(default)]
    pub lab: BTreeMap<String, Spanned<serde_json::Value>>,
    /// Every DEM parameter and where its value comes from.
    pub parameters: BTreeMap<String, Spanned<RawParameter>>,
    /// Rig settings by rig name (opaque; validated by the engine).
    #[serde(default)]
    pub rigs: BTreeMap<String, serde_json::Value>,
    /// Calibration stages in order.
    #[serde(default)]
    pub stages: Vec<Spanned<RawStage>>,
    /// Verification runs.
    #[serde(default)]
    pub verification: Vec<Spanned<RawCheck>>,
    /// One-at-a-time sensitivity sweeps.
    #[serde(default)]
    pub sensitivity: Vec<Spanned<RawSensitivity>>,
    /// Validation runs.
    #[serde(default)]
    pub validation: Vec<Spanned<RawCheck>>,
    /// Fixed-point iteration of the stages (`{max_rounds, tolerance}`),
    /// validated by `super::fixed_point`.
    #[serde(default)]
    pub fixed_point: Option<Spanned<RawFixedPoint>>,
    /// Stage-coupling sensitivities (`{step}`), validated with `fixed_point`.
    #[serde(default)]
    pub coupling: Option<Spanned<RawCoupling>>,
    /// Where simulations run (`type: local|slurm`) and the Slurm job
    /// settings; parsed and checked by src/slurm_exec.rs (docs/cluster.md).
    #[serde(default)]
    pub executor: Option<serde_json::Value>,
}

/// The particle model: the declared spheres and an optional
/// coarse-graining factor applied to all of them.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawParticle {
    /// Spheres of the clump.
    pub spheres: Vec<RawSphere>,
    /// Coarse-graining factor (default 1): every centre and radius × scale.
    #[serde(default)]
    pub scale: Option<f64>,
}

/// One sphere of the clump.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSphere {
    /// Centre, metres.
    pub center: [f64; 3],
    /// Radius, metres.
    pub radius: f64,
}

/// Where a parameter's value comes from. Exactly one of `literature`, `lab`,
/// `stage` (optionally with `provisional`), or `provisional` alone.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawParameter {
    /// A literal value from the literature (box 2).
    #[serde(default)]
    pub literature: Option<f64>,
    /// `TEST.QUANTITY`: a processed lab quantity (box 1).
    #[serde(default)]
    pub lab: Option<String>,
    /// The calibration stage that determines the value (box 5).
    #[serde(default)]
    pub stage: Option<String>,
    /// The value used until `stage` has run (or always, without `stage`).
    #[serde(default)]
    pub provisional: Option<f64>,
    /// Free-text note (citation); not part of any key.
    #[serde(default)]
    pub note: Option<String>,
}

/// One calibration stage.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStage {
    /// Stage name (also a `run` target).
    pub name: String,
    /// The parameters it calibrates = its design variables, in order.
    pub calibrates: Vec<String>,
    /// Material state of its simulations.
    #[serde(default)]
    pub material: Option<MaterialState>,
    /// Design points.
    pub design: RawDesign,
    /// Simulations per design point (different seeds), default 1.
    #[serde(default)]
    pub replicates: Option<u32>,
    /// Measured responses and their targets.
    pub responses: Vec<RawResponse>,
    /// Fit model.
    pub fit: RawFit,
    /// Precision goals: parameter → target standard uncertainty, a number
    /// (the parameter's unit) or a percentage of the value (`"10%"`).
    #[serde(default)]
    pub precision: Option<BTreeMap<String, RawGoal>>,
    /// Simulation budget of a stage with precision goals.
    #[serde(default)]
    pub budget: Option<RawBudget>,
    /// Multi-fidelity: the design at a cheap rig preset, a few runs at an
    /// expensive one to correct it.
    #[serde(default)]
    pub fidelity: Option<RawFidelity>,
}

/// `fidelity: {design: quick, correct: full, points: 2, scatter: 0.5}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFidelity {
    /// Rig preset of the design's simulations (the cheap fidelity).
    pub design: String,
    /// Rig preset of the correction runs (the expensive fidelity).
    pub correct: String,
    /// Correction runs, placed at and around the cheap solution.
    pub points: u32,
    /// Seed scatter of one expensive run, in the response's unit (optional).
    #[serde(default)]
    pub scatter: Option<f64>,
}

/// A precision goal as written: `5000` or `10%`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum RawGoal {
    /// Standard uncertainty in the parameter's unit.
    Absolute(f64),
    /// `"<number>%"` of the calibrated value.
    Text(String),
}

/// `fixed_point: {max_rounds: N, tolerance: T}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFixedPoint {
    /// Most re-calibration rounds after the first calibration.
    pub max_rounds: u32,
    /// Convergence tolerance in standard uncertainties (default 0.5).
    #[serde(default)]
    pub tolerance: Option<f64>,
}

/// `coupling: {step: S}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCoupling {
    /// Half-width of the sweep as a fraction of the calibrating stage's
    /// design range (default 0.1).
    #[serde(default)]
    pub step: Option<f64>,
}

/// `budget: {simulations: N, batch: B}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBudget {
    /// Most simulations the stage may run, initial design included.
    pub simulations: u32,
    /// Simulations per round (default [`super::DEFAULT_BATCH`]).
    #[serde(default)]
    pub batch: Option<u32>,
}

/// A design: exactly one of `levels`, `points`, `ccd`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDesign {
    /// 1-D list of levels.
    #[serde(default)]
    pub levels: Option<Vec<f64>>,
    /// Explicit points, one value per design variable.
    #[serde(default)]
    pub points: Option<Vec<Vec<f64>>>,
    /// Generated central composite design (two variables).
    #[serde(default)]
    pub ccd: Option<RawCcd>,
}

/// Central composite design bounds.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCcd {
    /// The −1 levels.
    pub lower: [f64; 2],
    /// The +1 levels.
    pub upper: [f64; 2],
    /// Round generated points to this many decimals.
    #[serde(default)]
    pub round: Option<u32>,
}

/// One measured response of a stage.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawResponse {
    /// Rig that measures it.
    pub rig: String,
    /// Canonical response name.
    pub response: String,
    /// Rig settings merged over `rigs.<rig>` for this stage.
    #[serde(default)]
    pub settings: Option<serde_json::Value>,
    /// The lab value the fit is solved for.
    pub target: RawTarget,
}

/// A target value: a lab quantity or a literal.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTarget {
    /// `TEST.QUANTITY`.
    #[serde(default)]
    pub lab: Option<String>,
    /// A literal target value.
    #[serde(default)]
    pub value: Option<f64>,
    /// Standard uncertainty of a literal target (default 0), or an override
    /// of the lab quantity's uncertainty.
    #[serde(default)]
    pub uncertainty: Option<f64>,
}

/// Fit model: `order: 1|2` for one design variable, `surface: 2` for two.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFit {
    /// Polynomial order used to solve (1 or 2); both are always reported.
    #[serde(default)]
    pub order: Option<usize>,
    /// Response-surface order (2) for two design variables.
    #[serde(default)]
    pub surface: Option<usize>,
}

/// A verification or validation run: one rig at the calibrated values.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCheck {
    /// Name (node id `verify/<name>` or `valid/<name>`).
    pub name: String,
    /// Rig.
    pub rig: String,
    /// Canonical response name.
    pub response: String,
    /// Material state.
    #[serde(default)]
    pub material: Option<MaterialState>,
    /// Rig settings merged over `rigs.<rig>`.
    #[serde(default)]
    pub settings: Option<serde_json::Value>,
    /// The lab value to compare with.
    #[serde(default)]
    pub target: Option<RawTarget>,
    /// Parameter overrides for this run.
    #[serde(default)]
    pub set: BTreeMap<String, f64>,
}

/// A one-at-a-time sensitivity sweep.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensitivity {
    /// Name (node ids `sens/<name>/...`).
    pub name: String,
    /// Rig.
    pub rig: String,
    /// Canonical response name.
    pub response: String,
    /// Material state.
    #[serde(default)]
    pub material: Option<MaterialState>,
    /// Rig settings merged over `rigs.<rig>`.
    #[serde(default)]
    pub settings: Option<serde_json::Value>,
    /// Parameter → values, each run with only that parameter changed.
    pub vary: BTreeMap<String, Vec<f64>>,
}
