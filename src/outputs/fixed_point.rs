//! The fixed-point nodes' outputs: each planner's decision
//! (`fixpoint/<k>`) and the result (`fixpoint`).

use std::collections::BTreeMap;

use demflow_fit::fixed_point::Move;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{Estimate, FitOutput, from_value, to_value};

/// A calibrated value with its standard uncertainty.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Calibrated {
    /// The value.
    pub value: f64,
    /// Its standard uncertainty.
    pub uncertainty: f64,
}

/// What `fixpoint/<k>` decides: whether round k runs.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedPointDecision {
    /// The round it opens.
    pub round: usize,
    /// Whether the round runs (its gate opens).
    pub run: bool,
    /// Whether every value the round before used was within tolerance.
    pub converged: bool,
    /// The moves of the provisional values, in σ of the calibrated ones.
    pub moves: Vec<Move>,
    /// Why, in words.
    pub reason: String,
}

impl FixedPointDecision {
    /// Reads a planner's cached output.
    pub fn from_value(v: &Value) -> Result<FixedPointDecision, String> {
        from_value(v, "fixed-point planner")
    }
}

/// What `fixpoint` computes: every round's values, the final fits and
/// whether the iteration converged.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedPointResult {
    /// Whether it converged.
    pub converged: bool,
    /// Rounds after the first calibration that ran.
    pub rounds_run: usize,
    /// The last complete round: its values stand.
    pub final_round: usize,
    /// The round abandoned because a fit had no solution.
    pub failed_round: Option<usize>,
    /// The round budget.
    pub max_rounds: usize,
    /// The tolerance, in σ.
    pub tolerance: f64,
    /// How it ended, in words.
    pub stop_reason: String,
    /// Each round (0: the first calibration).
    pub rounds: Vec<FixedPointRound>,
    /// The final values, each with its `fixed_point` history (left out of
    /// the summary `plan` and `params` show, [`FixedPointResult::summary`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, Estimate>,
    /// The final round's fit per stage (left out of the summary too).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fits: BTreeMap<String, FitOutput>,
}

impl FixedPointResult {
    /// The JSON the cache stores.
    pub fn to_value(&self) -> Result<Value, demflow_core::NodeError> {
        to_value(self, "fixed-point result")
    }

    /// Reads the result's cached output.
    pub fn from_value(v: &Value) -> Result<FixedPointResult, String> {
        from_value(v, "fixed-point result")
    }

    /// The result without its fits and parameters (which `params` shows
    /// as the parameter set itself).
    pub fn summary(mut self) -> FixedPointResult {
        self.fits.clear();
        self.parameters.clear();
        self
    }
}

/// One round of the fixed-point iteration.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedPointRound {
    /// The round.
    pub round: usize,
    /// The values it calibrated (none for an abandoned round).
    pub values: BTreeMap<String, Calibrated>,
    /// Whether the comparison after it converged.
    pub converged: bool,
    /// The moves of the comparison after it.
    #[serde(default)]
    pub moves: Vec<Move>,
    /// An abandoned round: why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
}
