//! A stage's fit nodes (`fit/<stage>`, the correction chain's
//! `fit/<stage>/c<k>`) and round planners (`round/<stage>/<k>`); their
//! format is versioned by `FIT_NODE_VERSION` and `ROUND_NODE_VERSION`.

use std::collections::BTreeMap;

use demflow_fit::multifidelity::CorrectionModel;
use demflow_fit::sequential::{Noise, Precision};
use demflow_fit::uncertainty::{Interval1D, PairUncertainty};
use demflow_fit::{InverseSolution, PairSolution, PolyFit, Surface2};
use serde::{Deserialize, Serialize};

use serde_json::Value;

use super::{from_value, to_value};

/// What `fit/<stage>` (and each `fit/<stage>/c<k>`) computes.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FitOutput {
    /// The stage.
    pub stage: String,
    /// Multi-fidelity part: `design` (the cheap design's fit, placing the
    /// first correction point) or `corrected`; absent for a plain stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// Why a multi-fidelity design fit has no solution of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The calibrated parameters (empty when the design alone has no
    /// solution and the correction is still to come).
    #[serde(default)]
    pub parameters: BTreeMap<String, Estimate>,
    /// Per response: the fitted curve or surface and its target.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fits: Vec<ResponseFit>,
    /// The solver's record of the solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solution: Option<Solution>,
    /// A one-parameter stage: the other fit order's answer, for the
    /// side-by-side comparison.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_order: Option<OtherOrder>,
    /// The friction pair: Monte Carlo, identifiability, first-order answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<PairReport>,
    /// Plain-language warnings.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// The precision rounds' decisions, in round order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rounds: Vec<RoundSummary>,
    /// The next correction point (read by the correction slots).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub additions: Vec<Addition>,
    /// A corrected fit: the cheap design's own solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_solution: Option<Solution>,
    /// A corrected fit: each response's correction.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub corrections: Vec<CorrectionView>,
}

impl FitOutput {
    /// The JSON the cache stores.
    pub fn to_value(&self) -> Result<Value, demflow_core::NodeError> {
        to_value(self, "fit")
    }

    /// Reads a fit node's cached output; the message names what is wrong.
    pub fn from_value(v: &Value) -> Result<FitOutput, String> {
        from_value(v, "fit")
    }

    /// The value calibrated for `name`, if the fit produced one.
    pub fn value_of(&self, name: &str) -> Option<f64> {
        self.parameters.get(name).map(|e| e.value)
    }
}

/// One calibrated parameter as a fit reports it.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// The calibrated value.
    pub value: f64,
    /// The fit order solved (2 for the pair's quadratic surfaces).
    pub order_used: usize,
    /// R² of the order used (the pair: the weaker surface's).
    pub r2: Option<f64>,
    /// R² of the first-order fit.
    pub r2_first_order: Option<f64>,
    /// R² of the second-order fit.
    pub r2_second_order: Option<f64>,
    /// Standard uncertainty (lab + fit), where computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<f64>,
    /// Lower end of the 95 % interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lo95: Option<f64>,
    /// Upper end of the 95 % interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hi95: Option<f64>,
    /// One parameter: the Monte Carlo standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mc_sigma: Option<f64>,
    /// One parameter: Monte Carlo draws without a solution in the range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mc_failed: Option<usize>,
    /// One parameter: the 95 % interval was clipped at the design range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_clipped: Option<bool>,
    /// One parameter: the solution lies near the edge of the range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near_edge: Option<bool>,
    /// One parameter: the interval computation's full record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<Interval1D>,
    /// The pair: mean of the successful Monte Carlo draws.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mc_mean: Option<f64>,
    /// A stage with a precision target: how close it came.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<PrecisionEntry>,
    /// A multi-fidelity stage: the design's value and the corrections.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multifidelity: Option<MultiFidelityEntry>,
    /// A fixed-point campaign: the value in every complete round.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_point: Option<FixedPointEntry>,
}

impl Estimate {
    /// Sets the fields of a computed 1-D interval (its own warnings go to
    /// `warnings`).
    pub fn set_interval(&mut self, iv: &Interval1D, warnings: &mut Vec<String>) {
        warnings.extend(iv.warnings.iter().cloned());
        self.uncertainty = Some(iv.sigma);
        self.lo95 = Some(iv.lo95);
        self.hi95 = Some(iv.hi95);
        self.mc_sigma = Some(iv.mc_sigma);
        self.mc_failed = Some(iv.mc_failed);
        self.interval_clipped = Some(iv.clipped);
        self.near_edge = Some(iv.near_edge);
        self.interval = Some(iv.clone());
    }
}

/// A stage with a precision target: per parameter, the target, what was
/// reached, and why the stage stopped.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PrecisionEntry {
    /// Target standard uncertainty (absolute), when it could be resolved.
    pub target: Option<f64>,
    /// The target as given, when relative (a fraction of the value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_relative: Option<f64>,
    /// Simulations the stage ran.
    pub simulations: usize,
    /// The most it may run.
    pub max_simulations: usize,
    /// Its initial design's simulations.
    pub initial_simulations: usize,
    /// The standard uncertainty reached.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub achieved: Option<f64>,
    /// The lab targets' part alone: the floor no simulation lowers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lab_sigma: Option<f64>,
    /// The noise estimates, per response.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<Vec<Noise>>,
    /// Why no further round ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_reason: Option<String>,
}

/// A corrected estimate's multi-fidelity record.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MultiFidelityEntry {
    /// The design's preset.
    pub design: String,
    /// The correcting preset.
    pub correct: String,
    /// The value from the design alone.
    pub design_value: Option<f64>,
    /// Its uncertainty.
    pub design_uncertainty: Option<f64>,
    /// The design's simulations.
    pub design_simulations: usize,
    /// The correction runs.
    pub correct_points: usize,
    /// Each response's correction.
    pub corrections: Vec<CorrectionView>,
}

/// One response's multi-fidelity correction.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CorrectionView {
    /// The response.
    pub response: String,
    /// Offset or scale-and-offset.
    pub model: CorrectionModel,
    /// Scale ρ.
    pub rho: f64,
    /// Offset δ.
    pub delta: f64,
    /// Standard error of ρ.
    pub se_rho: f64,
    /// Standard error of δ.
    pub se_delta: f64,
    /// Covariance of ρ and δ.
    pub cov_rho_delta: f64,
    /// The seed scatter used.
    pub scatter: f64,
    /// Whence the scatter.
    pub scatter_from: String,
    /// The correction runs next to the design's prediction there.
    pub points: Vec<CorrectionPoint>,
    /// The pair: the lab target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// The pair: the target moved onto the design's surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_target: Option<f64>,
    /// Its uncertainty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_target_uncertainty: Option<f64>,
}

/// One correction run.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CorrectionPoint {
    /// Where it ran.
    pub x: Vec<f64>,
    /// Its response.
    pub y: f64,
    /// The design's prediction there.
    pub y_design: f64,
}

/// A fixed-point campaign's record of one calibrated value.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedPointEntry {
    /// The value in each complete round.
    pub rounds: Vec<RoundValue>,
    /// Whether the iteration converged.
    pub converged: bool,
    /// The round whose value this is.
    pub final_round: usize,
}

/// A value in one fixed-point round.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RoundValue {
    /// The round.
    pub round: usize,
    /// The value calibrated in it.
    pub value: Option<f64>,
    /// Its uncertainty.
    pub uncertainty: Option<f64>,
}

/// One response's fit.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ResponseFit {
    /// `rig/response`.
    pub response: String,
    /// The target the fit solved for.
    pub target: f64,
    /// Its standard uncertainty.
    pub target_uncertainty: f64,
    /// The noise estimate used (pure error where replicates allow).
    pub noise: Noise,
    /// One parameter: the order solved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order_used: Option<usize>,
    /// One parameter: the first-order fit, if it could be fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_order: Option<PolyFit>,
    /// One parameter: the second-order fit, if it could be fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_order: Option<PolyFit>,
    /// The pair: the quadratic surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<Surface2>,
    /// R² of the first-order fit.
    pub r2_first_order: Option<f64>,
    /// R² of the second-order fit.
    pub r2_second_order: Option<f64>,
}

/// The solver's record of a solution.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(untagged)]
pub enum Solution {
    /// A one-parameter solve.
    One(InverseSolution),
    /// The pair's solve.
    Pair(PairSolution),
    /// A corrected one-parameter solve.
    Corrected(CorrectedSolution),
}

/// A corrected one-parameter solve: the value and the target.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CorrectedSolution {
    /// The solution.
    pub x: f64,
    /// The lab target.
    pub target: f64,
}

/// The other fit order's answer.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OtherOrder {
    /// Its order.
    pub order: usize,
    /// Its solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Why it has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The friction pair's uncertainty report.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct PairReport {
    /// Monte Carlo over targets and surfaces, and identifiability.
    #[serde(flatten)]
    pub monte_carlo: PairUncertainty,
    /// The first-order planes' answer, for the order comparison.
    pub first_order_solution: Option<FirstOrderSolution>,
}

/// The first-order planes' answer to the pair.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FirstOrderSolution {
    /// The solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<[f64; 2]>,
    /// Why there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A point a planner adds (a precision round) or a correction point.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Addition {
    /// Where, in the stage's calibrated variables.
    pub x: Vec<f64>,
    /// The run's seed.
    pub seed: u64,
    /// A precision round: a replicate of an existing point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replicate: Option<bool>,
    /// A precision round: which kind of candidate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidate: Option<String>,
    /// A precision round: the σ predicted once it has run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predicted_sigma: Option<Vec<f64>>,
    /// Why this point.
    pub why: String,
}

/// What `round/<stage>/<k>` decides.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RoundDecision {
    /// The stage.
    pub stage: String,
    /// The round (1-based).
    pub round: usize,
    /// Slots the round may fill.
    pub slots: usize,
    /// Whether the rounds stop here.
    pub stopped: bool,
    /// Why.
    pub stop_reason: Option<String>,
    /// Runs before the round.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub runs_before: Option<usize>,
    /// σ per calibrated parameter before the round.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_before: Option<BTreeMap<String, f64>>,
    /// The precision of the runs so far.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<Precision>,
    /// The target σ per parameter (`None`: no target for it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Vec<Option<f64>>>,
    /// The noise estimates per response.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<Vec<Noise>>,
    /// The fit has no solution yet (the round replicates the design).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The points it adds, one per used slot.
    pub additions: Vec<Addition>,
}

impl RoundDecision {
    /// The JSON the cache stores.
    pub fn to_value(&self) -> Value {
        // Plain data (strings, finite numbers of a successful plan, maps
        // with string keys): serialising cannot fail.
        serde_json::to_value(self).expect("a round decision serialises")
    }

    /// Reads a round planner's cached output.
    pub fn from_value(v: &Value) -> Result<RoundDecision, String> {
        from_value(v, "round planner")
    }

    /// The part the fit node keeps (the report's history).
    pub fn summary(&self) -> RoundSummary {
        RoundSummary {
            round: self.round,
            stopped: self.stopped,
            stop_reason: self.stop_reason.clone(),
            runs_before: self.runs_before,
            sigma_before: self.sigma_before.clone(),
            added: self.additions.len(),
        }
    }
}

/// A round's decision as the fit keeps it.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RoundSummary {
    /// The round.
    pub round: usize,
    /// Whether the rounds stopped there.
    pub stopped: bool,
    /// Why.
    pub stop_reason: Option<String>,
    /// Runs before it.
    pub runs_before: Option<usize>,
    /// σ per parameter before it.
    pub sigma_before: Option<BTreeMap<String, f64>>,
    /// Points it added.
    pub added: usize,
}

/// The points a planner (a round planner, or a multi-fidelity fit placing
/// its next correction point) adds; none for an inactive planner.
pub fn additions_of(v: &Value) -> Result<Vec<Addition>, String> {
    /// The one field both planners' outputs share.
    #[derive(Deserialize)]
    struct Planned {
        #[serde(default)]
        additions: Vec<Addition>,
    }
    from_value::<Planned>(v, "planner").map(|p| p.additions)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_field_no_reader_knows_is_refused_with_its_name() {
        let v = json!({"stage": "s", "parameters": {}, "warnings": [], "bogus": 1});
        let e = FitOutput::from_value(&v).unwrap_err();
        assert!(e.contains("bogus"), "{e}");
        let v = json!({"stage": "s", "parameters": {"x": {"value": 1.0, "order_used": 1,
            "r2": null, "r2_first_order": null, "r2_second_order": null, "sigma": 2.0}}});
        let e = FitOutput::from_value(&v).unwrap_err();
        assert!(e.contains("sigma"), "{e}");
    }

    #[test]
    fn a_fit_output_reads_back_as_written() {
        let mut e = Estimate {
            value: 0.45,
            order_used: 2,
            r2: Some(0.9),
            r2_first_order: None,
            r2_second_order: Some(0.9),
            uncertainty: Some(0.01),
            ..Estimate::default()
        };
        e.precision = Some(PrecisionEntry {
            target: Some(0.02),
            simulations: 9,
            max_simulations: 20,
            initial_simulations: 9,
            achieved: Some(0.01),
            stop_reason: Some("target reached".into()),
            ..PrecisionEntry::default()
        });
        let out = FitOutput {
            stage: "wall_friction".into(),
            parameters: [("mu_pw_s".to_string(), e)].into(),
            warnings: vec!["w".into()],
            additions: vec![Addition {
                x: vec![0.5],
                seed: 7,
                replicate: Some(false),
                candidate: Some("grid".into()),
                predicted_sigma: Some(vec![0.01]),
                why: "why".into(),
            }],
            solution: Some(Solution::Corrected(CorrectedSolution {
                x: 0.45,
                target: 23.7,
            })),
            ..FitOutput::default()
        };
        let v = out.to_value().unwrap();
        assert_eq!(FitOutput::from_value(&v).unwrap(), out);
        // The slots read the additions of either planner's output.
        assert_eq!(additions_of(&v).unwrap(), out.additions);
        assert!(additions_of(&json!({"inactive": true})).unwrap().is_empty());
    }
}
