//! `demflow report`: collect what the cache holds into a
//! [`demflow_report::ReportData`], without running anything.
//!
//! The caller plans the whole graph (cheap nodes such as lab processing and
//! fits are evaluated in memory when their inputs are cached; simulations
//! never run) and hands the [`Plan`] to [`collect`]. Every node that has an
//! output is mapped into the report; every stage or section whose results
//! are not (all) there is listed in [`ReportData::missing`] and drawn with
//! its planned design points hollow.
//!
//! Files are read from the cache entries the simulations wrote: the wall
//! shear rig's `shear.csv`, the silo and chute rigs' `discharge.csv` and the
//! final particle snapshot `particles_final.vtk`, with the readers of
//! `demflow_dem::output` (next to the writers). A file that cannot be read
//! does not fail the report: it becomes a warning naming the file and what
//! was expected, and the part that needed it is left out.
//!
//! One [`Collector`] gathers the sections, one file each: `parameters`
//! (the parameter table, the framework graph), `stages` (one-parameter
//! curves, the friction pair, precision rounds), `wall_shear`, `checks`
//! (verification, sensitivity, validation), `views` (side views) and
//! `provenance` (provenance, what is missing); `tables` holds the plain
//! tables (fixed-point rounds, stage coupling).

use std::collections::{BTreeMap, BTreeSet};

use demflow_core::{
    Cache, CachedOutput, CoreError, Evaluator, Graph, NodeId, NodeSpec, Plan, PlannedNode,
};
use demflow_report::{EngineInfo, Quantity, ReportData, Target};
use serde::Deserialize;
use serde_json::Value;

use crate::campaign::{FitModel, Stage};
use crate::expand::{FitRun, NodeInfo, SummaryEntry, TargetRef};

mod checks;
mod inputs;
mod parameters;
mod provenance;
mod stages;
mod tables;
mod views;
mod wall_shear;

pub use inputs::ReportInputs;
pub use views::repose_lines;

/// Plans every node of `graph` for the report. demflow-core's plan fails as
/// a whole when a cheap node's in-memory evaluation fails (a fit whose
/// target lies outside the simulated responses, say); here that node is
/// recorded and planning repeats without it and its dependents, so the
/// report still shows everything else and names the failure.
pub fn plan_all<E: Evaluator + ?Sized>(
    graph: &Graph,
    evaluator: &E,
    cache: &Cache,
    namespace: &str,
) -> Result<(Plan, Vec<(NodeId, String)>), CoreError> {
    let mut excluded: BTreeSet<NodeId> = BTreeSet::new();
    let mut failed = Vec::new();
    loop {
        let targets: Vec<NodeId> = graph
            .nodes()
            .iter()
            .map(|n| n.id.clone())
            .filter(|id| !excluded.contains(id))
            .collect();
        match demflow_core::plan(graph, evaluator, cache, &targets, namespace) {
            Ok(p) => return Ok((p, failed)),
            // Each round excludes at least the failing node, so this ends.
            Err(CoreError::Node { id, message }) if !excluded.contains(&id) => {
                let mut stack = vec![id.clone()];
                while let Some(x) = stack.pop() {
                    if excluded.insert(x.clone()) {
                        stack.extend(graph.dependents(&x).into_iter().cloned());
                    }
                }
                failed.push((id, message));
            }
            Err(e) => return Err(e),
        }
    }
}

/// Builds the report data from the plan's outputs. Never runs a node and
/// never fails: unreadable files become warnings in the report.
pub fn collect(inp: &ReportInputs) -> ReportData {
    let mut c = Collector::new(inp);
    let mut data = ReportData {
        campaign: inp.campaign.name.clone(),
        engine: Some(EngineInfo {
            name: inp.engine.name().to_string(),
            version: Some(inp.engine.version()),
        }),
        generated_at: inp.generated_at.clone(),
        run_command: inp.run_command.clone(),
        ..Default::default()
    };
    data.parameters = c.parameters();
    data.framework = Some(c.framework());
    for s in &inp.campaign.stages {
        match s.fit {
            FitModel::Poly { .. } => data.one_d.push(c.one_d(s)),
            FitModel::Surface => {
                // The report draws one pair; a second surface stage (none in
                // the dissertation) is listed as a warning, not dropped silently.
                if data.pair.is_none() {
                    data.pair = Some(c.pair(s));
                } else {
                    c.warnings.push(format!(
                        "stage {}: only the first two-variable stage is drawn",
                        s.name
                    ));
                }
            }
        }
    }
    data.wall_shear = c.wall_shear();
    data.verification = c.verification();
    data.sensitivity = c.sensitivity();
    data.validation = c.validation();
    data.side_views = c.side_views();
    data.provenance = c.provenance();
    data.missing = c.missing();
    data.tables = tables::tables(inp);
    data.warnings = std::mem::take(&mut c.warnings);
    let mut unreadable = c.unreadable.take();
    unreadable.dedup();
    data.warnings.extend(unreadable);
    data.warnings.extend(inp.expanded.warnings.iter().cloned());
    data
}

/// Printed symbol of a canonical parameter name (the parameter table's;
/// an unknown name prints as itself).
pub fn parameter_symbol(name: &str) -> String {
    demflow_engine_api::params::info(name)
        .map_or(name, |p| p.symbol)
        .to_string()
}

/// A response name in words (`wall_friction_angle` → `wall friction angle`).
/// A lab target as the figures draw it (no error bar without an uncertainty).
fn lab_target(value: f64, u: f64) -> Target {
    Target {
        value,
        uncertainty: (u > 0.0).then_some(u),
        uncertainty_label: (u > 0.0).then(|| "± standard uncertainty of the lab value".into()),
    }
}

/// A stage figure's title suffix when it draws a fixed-point round's fit.
fn round_suffix(round: usize) -> String {
    if round > 0 {
        format!(", fixed-point round {round} (the values the set holds)")
    } else {
        String::new()
    }
}

fn response_words(name: &str) -> String {
    name.replace('_', " ")
}

fn response_quantity(rig: &str, response: &str) -> Quantity {
    Quantity {
        name: format!("{} ({})", response_words(response), rig.replace('_', " ")),
        unit: demflow_engine_api::response_unit(response)
            .unwrap_or("")
            .to_string(),
    }
}

fn parameter_quantity(name: &str) -> Quantity {
    Quantity {
        name: parameter_symbol(name),
        unit: demflow_engine_api::parameter_unit(name)
            .unwrap_or("")
            .to_string(),
    }
}

fn num(v: &Value, pointer: &str) -> Option<f64> {
    v.pointer(pointer).and_then(Value::as_f64)
}

struct Collector<'a> {
    inp: &'a ReportInputs<'a>,
    specs: BTreeMap<&'a str, &'a NodeSpec>,
    warnings: Vec<String>,
    /// Outputs that could not be read through their type (said in the
    /// report rather than drawn wrong).
    unreadable: std::cell::RefCell<Vec<String>>,
}

impl<'a> Collector<'a> {
    fn new(inp: &'a ReportInputs<'a>) -> Self {
        let specs = inp
            .expanded
            .nodes
            .iter()
            .map(|n| (n.id.as_str(), n))
            .collect();
        Collector {
            inp,
            specs,
            warnings: Vec::new(),
            unreadable: Default::default(),
        }
    }

    fn planned(&self, id: &str) -> Option<&'a PlannedNode> {
        self.inp.plan.get(id)
    }

    fn output(&self, id: &str) -> Option<&'a CachedOutput> {
        self.planned(id).and_then(|n| n.output.as_ref())
    }

    fn value(&self, id: &str) -> Option<&'a Value> {
        self.output(id).map(|o| &o.value)
    }

    /// A fit node's output, read through its type (`None`: not computed,
    /// inactive, or, said as a report warning, not in the fit's form).
    fn fit(&self, id: &str) -> Option<crate::outputs::FitOutput> {
        let v = self.value(id)?;
        if v.get(crate::upstream::INACTIVE).is_some() {
            return None;
        }
        crate::outputs::FitOutput::from_value(v)
            .map_err(|e| self.note(format!("`{id}`: {e}")))
            .ok()
    }

    fn note(&self, message: String) {
        self.unreadable.borrow_mut().push(message);
    }

    /// A lab quantity as the lab node computed it.
    fn lab_quantity(&self, node: &str, quantity: &str) -> Option<demflow_lab::Measured> {
        self.lab(node)?.quantities.get(quantity).cloned()
    }

    /// The key of a node's output, for provenance look-ups.
    fn key(&self, id: &str) -> Option<String> {
        self.planned(id)
            .and_then(|n| n.key.as_ref())
            .map(|k| k.as_str().to_string())
    }

    fn response(&self, id: &str, response: &str) -> Option<f64> {
        self.sim(id)?.responses.get(response).copied()
    }

    /// A simulation node's output, read through its type.
    fn sim(&self, id: &str) -> Option<demflow_engine_api::SimOutput> {
        let v = self.value(id)?;
        if v.get(crate::upstream::INACTIVE).is_some() {
            return None;
        }
        demflow_engine_api::SimOutput::deserialize(v)
            .map_err(|e| self.note(format!("`{id}`: simulation output not in the expected form: {e}")))
            .ok()
    }

    /// A lab node's output, read through its type.
    fn lab(&self, node: &str) -> Option<demflow_lab::LabResult> {
        demflow_lab::LabResult::deserialize(self.value(node)?)
            .map_err(|e| self.note(format!("`{node}`: {e}")))
            .ok()
    }

    /// Value and standard uncertainty of a target (lab targets come from
    /// the lab node, which the plan evaluates even on an empty cache).
    fn target(&self, t: &TargetRef) -> Option<(f64, f64)> {
        match t {
            TargetRef::Literal { value, uncertainty } => Some((*value, *uncertainty)),
            TargetRef::Lab {
                node,
                quantity,
                uncertainty,
            } => {
                let q = self.lab_quantity(node, quantity)?;
                Some((q.value, uncertainty.unwrap_or(q.uncertainty)))
            }
        }
    }

    fn target_of(&self, t: &TargetRef) -> Option<Target> {
        self.target(t).map(|(value, u)| lab_target(value, u))
    }

    /// The fit node whose values the parameter set holds for `stage`: in a
    /// fixed-point campaign the final complete round's (`fit/<stage>@k`),
    /// else `fit/<stage>`; with the round (0: the first calibration).
    fn stage_fit_id(&self, stage: &Stage) -> (String, usize) {
        let own = (format!("fit/{}", stage.name), 0);
        let Some(NodeInfo::FixedPointResult { stages, .. }) =
            self.inp.expanded.info.get(crate::expand::FIXPOINT)
        else {
            return own;
        };
        let Some(k) = self
            .value(crate::expand::FIXPOINT)
            .and_then(|v| crate::outputs::FixedPointResult::from_value(v).ok())
            .map(|r| r.final_round)
        else {
            return own;
        };
        stages
            .iter()
            .find(|f| f.name == stage.name)
            .and_then(|f| f.fits.get(k))
            .map_or(own, |id| (id.clone(), k))
    }

    /// The runs and targets of fit node `fit_id`.
    fn fit_info(&self, fit_id: &str) -> Option<(&'a Vec<Vec<FitRun>>, &'a Vec<TargetRef>)> {
        match self.inp.expanded.info.get(fit_id) {
            Some(NodeInfo::Fit { runs, targets, .. }) => Some((runs, targets)),
            _ => None,
        }
    }

    fn summary_entries(&self, section: &str) -> &'a [SummaryEntry] {
        match self.inp.expanded.info.get(&format!("summary/{section}")) {
            Some(NodeInfo::Summary { entries, .. }) => entries,
            _ => &[],
        }
    }
}


fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{}", (v * 1e4).round() / 1e4)
    }
}
