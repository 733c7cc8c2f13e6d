//! The `params` node's output: the calibrated parameter set, each value
//! with its source, and the particle model it holds for. `params --json`
//! prints these entries (with `calibrated` added).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{Estimate, FixedPointEntry, MultiFidelityEntry, PrecisionEntry, from_value};
use crate::particle::ParticleSummary;

/// What the `params` node computes.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParameterSet {
    /// The campaign.
    pub campaign: String,
    /// The particle model the set holds for (box 4).
    pub particle: ParticleSummary,
    /// Every parameter of the campaign.
    pub parameters: BTreeMap<String, ParamEntry>,
}

impl ParameterSet {
    /// Reads the node's cached output.
    pub fn from_value(v: &Value) -> Result<ParameterSet, String> {
        from_value(v, "parameter set")
    }
}

/// One parameter of the set.
#[derive(Serialize, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParamEntry {
    /// The value (`None`: a stage that has not run, without a provisional value).
    pub value: Option<f64>,
    /// Its unit (the parameter table's).
    pub unit: String,
    /// Where it comes from, in words (`literature`, `lab test …`, `stage …`).
    pub source: String,
    /// Standard uncertainty (a lab value's or a stage's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<f64>,
    /// A stage's 95 % interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lo95: Option<f64>,
    /// See `lo95`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hi95: Option<f64>,
    /// A stage's R² of the order used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r2: Option<f64>,
    /// R² of the first-order fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r2_first_order: Option<f64>,
    /// R² of the second-order fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r2_second_order: Option<f64>,
    /// The fit order solved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub order_used: Option<usize>,
    /// A stage with a precision target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<PrecisionEntry>,
    /// A fixed-point campaign's rounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_point: Option<FixedPointEntry>,
    /// A multi-fidelity stage's design value and corrections.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multifidelity: Option<MultiFidelityEntry>,
    /// The stage fit's warnings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warnings: Option<Vec<String>>,
    /// `params`: whether a stage calibrated it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated: Option<bool>,
    /// `params`, a stage not yet run: the provisional value the campaign
    /// gives it, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provisional: Option<f64>,
}

impl ParamEntry {
    /// Takes a stage estimate's quality fields (its value is set apart:
    /// the set may hold the fixed-point result's final value).
    pub fn set_stage_fields(&mut self, e: &Estimate) {
        self.uncertainty = e.uncertainty;
        self.lo95 = e.lo95;
        self.hi95 = e.hi95;
        self.r2 = e.r2;
        self.r2_first_order = e.r2_first_order;
        self.r2_second_order = e.r2_second_order;
        self.order_used = Some(e.order_used);
        self.precision = e.precision.clone();
        self.fixed_point = e.fixed_point.clone();
        self.multifidelity = e.multifidelity.clone();
    }
}
