//! The summary nodes' outputs: `summary/verification`,
//! `summary/sensitivity`, `summary/validation` (value against a lab
//! target or a baseline run) and `summary/coupling` (each stage response's
//! sensitivity to the provisional values it used).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::from_value;

/// A verification, sensitivity or validation summary.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// `verification`, `sensitivity` or `validation`.
    pub section: String,
    /// One row per check.
    pub rows: Vec<SummaryRow>,
}

impl Summary {
    /// Reads a summary node's cached output.
    pub fn from_value(v: &Value) -> Result<Summary, String> {
        from_value(v, "summary")
    }
}

/// One check: the simulated value next to its lab target or baseline run.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SummaryRow {
    /// The check's group (a validation rig, a sensitivity parameter).
    pub group: String,
    /// The check's name within its group.
    pub name: String,
    /// The simulation node.
    pub node: String,
    /// The response compared.
    pub response: String,
    /// The simulated value (`None`: not a finite number).
    pub value: Option<f64>,
    /// A sensitivity row: the baseline run's value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<f64>,
    /// Deviation from the target (or the baseline), %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviation_percent: Option<f64>,
    /// The lab target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// Its standard uncertainty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_uncertainty: Option<f64>,
}

/// `summary/coupling`.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CouplingSummary {
    /// Always `coupling`.
    pub section: String,
    /// One row per (stage response, provisional parameter).
    pub rows: Vec<CouplingRow>,
}

impl CouplingSummary {
    /// Reads the coupling node's cached output.
    pub fn from_value(v: &Value) -> Result<CouplingSummary, String> {
        from_value(v, "coupling summary")
    }
}

/// A stage response's sensitivity to one provisional value it used.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CouplingRow {
    /// The stage.
    pub stage: String,
    /// Its rig.
    pub rig: String,
    /// The response.
    pub response: String,
    /// The provisional parameter.
    pub parameter: String,
    /// The two values of the one-at-a-time sweep.
    pub values: [f64; 2],
    /// The responses there.
    pub responses: [f64; 2],
    /// The sweep's two simulation nodes.
    pub runs: [String; 2],
    /// Finite-difference ∂response/∂parameter (`None`: not finite).
    pub sensitivity: Option<f64>,
    /// The provisional value the stage used.
    pub provisional: f64,
    /// The value calibrated for it (`None`: not computed).
    pub calibrated: Option<f64>,
    /// S·(calibrated − provisional): the response shift it caused.
    pub shift: Option<f64>,
    /// The stage target's standard uncertainty.
    pub target_uncertainty: Option<f64>,
    /// |shift| in units of the target's uncertainty.
    pub shift_sigmas: Option<f64>,
}

/// A finite number, or `None` (JSON has no NaN or infinity).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_summary_row_reads_back_and_an_unknown_field_is_refused() {
        let row = SummaryRow {
            group: "silo".into(),
            name: "silo".into(),
            node: "validate/silo".into(),
            response: "mass_flow_rate".into(),
            value: Some(1.2),
            target: Some(1.0),
            target_uncertainty: Some(0.05),
            deviation_percent: Some(20.0),
            baseline: None,
        };
        let s = Summary {
            section: "validation".into(),
            rows: vec![row],
        };
        let v = serde_json::to_value(&s).unwrap();
        assert_eq!(Summary::from_value(&v).unwrap(), s);
        let mut bad = v.clone();
        bad["rows"][0]["deviation"] = json!(20.0);
        let e = Summary::from_value(&bad).unwrap_err();
        assert!(e.contains("deviation"), "{e}");
        // NaN (no JSON number) is written as null and read as None.
        assert_eq!(finite(f64::NAN), None);
    }
}
