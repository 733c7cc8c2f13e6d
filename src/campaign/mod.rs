//! Campaign files: parsing (YAML → [`schema`]) and validation (→ [`Campaign`]).
//!
//! **Invariant:** only this module knows YAML. Everything downstream works on
//! the validated [`Campaign`], whose values are checked against physical
//! ranges and whose names are canonical.

mod engine_check;
mod fixed_point;
mod particle;
pub mod schema;
mod validate;
mod yaml_pos;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use demflow_engine_api::{MaterialState, ParticleModel};

pub use engine_check::check_engine;
pub use validate::{check_parameter_value, load, parse_str};

/// A validated campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Campaign name (cache manifest namespace).
    pub name: String,
    /// The campaign file as given.
    pub path: PathBuf,
    /// Directory all relative paths are resolved against.
    pub dir: PathBuf,
    /// Engine spec `NAME[:ARG]` from the file (the CLI may override it).
    pub engine: String,
    /// Base seed.
    pub seed: u64,
    /// DEM particle model.
    pub particle: ParticleModel,
    /// Lab tests by name.
    pub lab: BTreeMap<String, LabEntry>,
    /// Parameters by canonical name.
    pub parameters: BTreeMap<String, Parameter>,
    /// Base rig settings by rig name (a rig file's `file` key taken out).
    pub rigs: BTreeMap<String, serde_json::Value>,
    /// Rig files outside the build (`rigs: {NAME: {file: PATH}}`), loaded
    /// and checked, by rig name: the engines run them besides the built-in rigs.
    pub rig_files: BTreeMap<String, demflow_rigs::RigFile>,
    /// Stages in order.
    pub stages: Vec<Stage>,
    /// Verification runs.
    pub verification: Vec<Check>,
    /// Sensitivity sweeps.
    pub sensitivity: Vec<Sensitivity>,
    /// Validation runs.
    pub validation: Vec<Check>,
    /// Fixed-point iteration of the stages, when the campaign asks for it.
    pub fixed_point: Option<FixedPoint>,
    /// Stage-coupling sensitivity sweeps, when the campaign asks for them.
    pub coupling: Option<Coupling>,
}

/// `coupling:`: for every stage, the sensitivity of its responses to each
/// provisional value it used, from a one-at-a-time sweep (`docs/campaign.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coupling {
    /// Sweep half-width as a fraction of the calibrating stage's design range.
    pub step: f64,
}

/// `fixed_point:`: re-run the stages that used provisional values with the
/// calibrated ones until those values stop moving (`docs/campaign.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedPoint {
    /// Most re-calibration rounds after the first calibration (≥ 1).
    pub max_rounds: usize,
    /// Convergence tolerance, in standard uncertainties of each value.
    pub tolerance: f64,
}

/// A lab test entry.
#[derive(Debug, Clone)]
pub struct LabEntry {
    /// Entry name (`lab/<name>` node).
    pub name: String,
    /// The test as `demflow-lab` understands it (paths relative to the campaign).
    pub test: demflow_lab::LabTest,
}

/// Where a parameter's value comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A literal value from the literature.
    Literature(f64),
    /// A processed lab quantity.
    Lab {
        /// Lab entry name.
        test: String,
        /// Quantity name in its result.
        quantity: String,
    },
    /// Calibrated by a stage; `provisional` is used by nodes that run before it.
    Stage {
        /// Stage name.
        stage: String,
        /// Value used until the stage has run.
        provisional: Option<f64>,
    },
    /// A fixed provisional value with no stage (never calibrated).
    Provisional(f64),
}

/// A declared parameter.
#[derive(Debug, Clone)]
pub struct Parameter {
    /// Canonical name.
    pub name: String,
    /// Value source.
    pub source: Source,
    /// Free-text note.
    pub note: Option<String>,
}

/// The fit model of a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitModel {
    /// Polynomial in one variable; `order` is the one solved (1 and 2 are both reported).
    Poly {
        /// 1 or 2.
        order: usize,
    },
    /// Second-order response surface in two variables.
    Surface,
}

/// A reference to a target value.
#[derive(Debug, Clone, PartialEq)]
pub enum TargetSource {
    /// A lab quantity.
    Lab {
        /// Lab entry name.
        test: String,
        /// Quantity name.
        quantity: String,
    },
    /// A literal.
    Value(f64),
}

/// A target with an optional uncertainty override.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Where the value comes from.
    pub source: TargetSource,
    /// Standard uncertainty override.
    pub uncertainty: Option<f64>,
}

/// Where an entry was written, for errors found after validation (the
/// engine's checks of settings and responses).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Origin {
    /// Dotted path of the entry, e.g. `stages.friction.responses[1]`.
    pub field: String,
    /// 1-based line of the enclosing entry (0 when unknown).
    pub line: u64,
    /// 1-based column.
    pub column: u64,
}

/// One response of a stage.
#[derive(Debug, Clone)]
pub struct Response {
    /// Where it was written.
    pub origin: Origin,
    /// Rig name.
    pub rig: String,
    /// Response name.
    pub response: String,
    /// Effective rig settings (campaign `rigs.<rig>` merged with the stage's overrides).
    pub settings: serde_json::Value,
    /// Lab target.
    pub target: Target,
}

/// A validated calibration stage.
#[derive(Debug, Clone)]
pub struct Stage {
    /// Name.
    pub name: String,
    /// Position in the campaign (0-based).
    pub index: usize,
    /// Design variables (the calibrated parameters).
    pub calibrates: Vec<String>,
    /// Material state.
    pub material: MaterialState,
    /// Design points, one value per design variable.
    pub points: Vec<Vec<f64>>,
    /// Simulations per point.
    pub replicates: u32,
    /// Responses.
    pub responses: Vec<Response>,
    /// Fit model.
    pub fit: FitModel,
    /// Precision goals and budget (a sequential design), if any.
    pub precision: Option<StagePrecision>,
    /// Multi-fidelity correction of the design, if any.
    pub fidelity: Option<StageFidelity>,
}

/// Most correction runs of a multi-fidelity stage: a handful is the point
/// (each is a full-cost run); more belongs in the design at that fidelity.
pub const MAX_CORRECTION_POINTS: usize = 5;

/// A multi-fidelity stage (`fidelity:`): the design runs at the cheap rig
/// preset `design` (the responses' settings carry it), then every rig runs
/// at `points` correction points at the expensive preset `correct`, each
/// placed at the current estimate of the solution; per response they fit
/// the correction `y_correct ≈ ρ·y_design + δ`
/// (`demflow_fit::multifidelity`), and the stage solves the corrected
/// curve (or, for a pair, the corrected surfaces).
#[derive(Debug, Clone, PartialEq)]
pub struct StageFidelity {
    /// Where it was written (`stages.<name>.fidelity`).
    pub origin: Origin,
    /// Preset of the design's runs.
    pub design: String,
    /// Preset of the correction runs.
    pub correct: String,
    /// Correction points (each runs every rig of the stage).
    pub points: usize,
    /// Seed scatter of one expensive run (the response's unit), when stated.
    pub scatter: Option<f64>,
    /// Each response's settings with `preset: <correct>` (in `responses`
    /// order; the responses' own settings carry `preset: <design>`).
    pub correct_settings: Vec<serde_json::Value>,
}

/// Simulations per round of a sequential design when the stage does not
/// say (`budget.batch`): what a small workstation runs at once. A campaign
/// setting, not `-j`, so the rounds (and results) do not depend on how
/// many simulations the machine happens to run in parallel.
pub const DEFAULT_BATCH: usize = 4;

/// Candidate-grid steps per design variable of a sequential design
/// (`demflow_fit::sequential::SequentialOptions::grid`): new points lie on
/// a 1/20 of the design range grid.
pub const CANDIDATE_GRID: usize = 20;

/// A stage's precision goals and budget.
#[derive(Debug, Clone, PartialEq)]
pub struct StagePrecision {
    /// Goal per calibrated parameter (in `calibrates` order; `None`: none).
    pub goals: Vec<Option<demflow_fit::sequential::Goal>>,
    /// Most simulations of the stage, initial design included.
    pub budget: usize,
    /// Simulations per round.
    pub batch: usize,
}

impl StagePrecision {
    /// Design points per round: the batch over the simulations per point
    /// (one per distinct rig), at least 1.
    pub fn points_per_round(&self, rigs: usize) -> usize {
        (self.batch / rigs.max(1)).max(1)
    }
}

impl Stage {
    /// Design points the rounds may add: the budget left after the initial
    /// design, in whole points (one simulation per distinct rig each).
    pub fn extra_points(&self) -> usize {
        match &self.precision {
            Some(p) => (p.budget - self.declared_simulations()) / self.rigs().len().max(1),
            None => 0,
        }
    }

    /// Slots per round (the last round may be smaller); empty without precision.
    pub fn rounds(&self) -> Vec<usize> {
        let Some(p) = &self.precision else {
            return Vec::new();
        };
        let per = p.points_per_round(self.rigs().len());
        let mut left = self.extra_points();
        let mut out = Vec::new();
        while left > 0 {
            out.push(per.min(left));
            left -= per.min(left);
        }
        out
    }

    /// Most simulations the stage can run: the initial design plus every round.
    pub fn max_simulations(&self) -> usize {
        self.declared_simulations()
            + self.extra_points() * self.rigs().len()
            + self.correction_simulations()
    }

    /// The design's and the correction's simulations (without the rounds
    /// a sequential design may add).
    pub fn planned_simulations(&self) -> usize {
        self.declared_simulations() + self.correction_simulations()
    }

    /// Correction runs of a multi-fidelity stage: every rig at each
    /// correction point (0 without).
    pub fn correction_simulations(&self) -> usize {
        self.fidelity
            .as_ref()
            .map_or(0, |f| f.points * self.rigs().len())
    }

    /// The correction runs' settings of the rig the stage runs with
    /// (design) settings `settings` (`rigs()`): its responses' `correct`
    /// preset settings.
    pub fn correct_settings_of(
        &self,
        rig: &str,
        settings: &serde_json::Value,
    ) -> Option<&serde_json::Value> {
        let f = self.fidelity.as_ref()?;
        self.responses
            .iter()
            .position(|r| r.rig == rig && r.settings == *settings)
            .and_then(|i| f.correct_settings.get(i))
    }

    /// The distinct rigs of this stage with their settings, in first-use order.
    pub fn rigs(&self) -> Vec<(&str, &serde_json::Value)> {
        let mut out: Vec<(&str, &serde_json::Value)> = Vec::new();
        for r in &self.responses {
            if !out.iter().any(|(n, s)| *n == r.rig && **s == r.settings) {
                out.push((&r.rig, &r.settings));
            }
        }
        out
    }

    /// Framework Table 5.1 minimum number of simulations for this stage.
    pub fn minimum_simulations(&self) -> usize {
        match self.fit {
            // A first-order fit needs 2 points, one more detects a bad point.
            FitModel::Poly { order } => order + 2,
            // A 2-variable second-order CCD needs 9 points per response.
            FitModel::Surface => 9 * self.responses.len(),
        }
    }

    /// Declared simulations: points × distinct rigs × replicates.
    pub fn declared_simulations(&self) -> usize {
        self.points.len() * self.rigs().len() * self.replicates as usize
    }
}

/// A verification or validation run.
#[derive(Debug, Clone)]
pub struct Check {
    /// Where it was written.
    pub origin: Origin,
    /// Name.
    pub name: String,
    /// Rig.
    pub rig: String,
    /// Response.
    pub response: String,
    /// Material state.
    pub material: MaterialState,
    /// Effective rig settings.
    pub settings: serde_json::Value,
    /// Lab value to compare with.
    pub target: Option<Target>,
    /// Parameter overrides.
    pub set: BTreeMap<String, f64>,
}

/// A one-at-a-time sensitivity sweep.
#[derive(Debug, Clone)]
pub struct Sensitivity {
    /// Where it was written.
    pub origin: Origin,
    /// Name.
    pub name: String,
    /// Rig.
    pub rig: String,
    /// Response.
    pub response: String,
    /// Material state.
    pub material: MaterialState,
    /// Effective rig settings.
    pub settings: serde_json::Value,
    /// Parameter → values.
    pub vary: BTreeMap<String, Vec<f64>>,
}

/// Why a campaign file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The file could not be read.
    #[error("cannot read campaign file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The YAML is malformed or does not match the schema.
    #[error("{file}:{line}:{column}: {message}")]
    Yaml {
        /// The file.
        file: String,
        /// 1-based line (0 when unknown).
        line: u64,
        /// 1-based column (0 when unknown).
        column: u64,
        /// The parser's message.
        message: String,
        /// Pretty report (source snippet), rendered by the CLI.
        report: String,
    },
    /// A value or reference is invalid.
    #[error("{}: {field}: {message}", location(file, *line, *column))]
    Invalid {
        /// The file.
        file: String,
        /// 1-based line of the enclosing entry (0 when unknown).
        line: u64,
        /// 1-based column.
        column: u64,
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong and what is expected.
        message: String,
    },
}

/// `file:line:column`, or just `file` when the position is unknown.
fn location(file: &str, line: u64, column: u64) -> String {
    if line == 0 {
        file.to_string()
    } else {
        format!("{file}:{line}:{column}")
    }
}

impl Campaign {
    /// Absolute (or cwd-relative) path of a campaign-relative path.
    pub fn resolve_path(&self, rel: &Path) -> PathBuf {
        self.dir.join(rel)
    }

    /// The stage with this name.
    pub fn stage(&self, name: &str) -> Option<&Stage> {
        self.stages.iter().find(|s| s.name == name)
    }
}
