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
//! final particle snapshot `particles_final.vtk` (crates/rigs). A file that
//! cannot be read does not fail the report: it becomes a warning naming the
//! file and what was expected, and the part that needed it is left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use demflow_core::{
    Cache, CachedOutput, CoreError, Evaluator, Graph, NodeId, NodeSpec, Plan, PlannedNode,
};
use demflow_engine_api::Engine;
use demflow_report::{
    ChuteRow, Circle, DesignPoint, EngineInfo, FrameworkGraph, FrameworkStage, LabFile, LineFit,
    MassSeries, MissingStage, NodeStatus, OneDStage, PairPoint, PairStage, ParameterRow,
    ParameterSource, Point2, PolyFit, ProvenanceRow, Quantity, Range, Region95, ReportData,
    RoundStep, SensitivityEntry, SensitivitySet, ShearSeries, SideView, SiloValidation, Solution1D,
    Surface, Target, TauSigmaPoint, Validation, VerificationRow, ViewLine, WallShear,
};
use serde_json::Value;

use crate::campaign::{Campaign, FitModel, Source, Stage};
use crate::expand::{Expanded, FitRun, NodeInfo, SummaryEntry, TargetRef, bounds};

/// What [`collect`] needs besides the plan.
pub struct ReportInputs<'a> {
    /// The loaded campaign.
    pub campaign: &'a Campaign,
    /// The engine whose results are shown (`--engine`, else the campaign's).
    pub engine: &'a dyn Engine,
    /// The expanded campaign (node side table).
    pub expanded: &'a Expanded,
    /// A plan of every node (see [`crate::expand::select_targets`] with no
    /// targets); its outputs are what the report shows.
    pub plan: &'a Plan,
    /// The command that computes what is missing, printed in the report.
    pub run_command: Option<String>,
    /// The generation time as it should be printed (passed in so the same
    /// cache renders the same bytes).
    pub generated_at: Option<String>,
    /// Cheap nodes whose evaluation failed while planning, with the error
    /// (see [`plan_all`]); shown as failed.
    pub failed: &'a [(NodeId, String)],
}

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

/// A file of a cache entry that could not be read or parsed.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// I/O error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The content is not what the rig writes.
    #[error("{file}: line {line}: {message}")]
    Format {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong and what is expected.
        message: String,
    },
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
    data.tables = crate::report_tables::tables(inp);
    data.warnings = std::mem::take(&mut c.warnings);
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

    /// The key of a node's output, for provenance look-ups.
    fn key(&self, id: &str) -> Option<String> {
        self.planned(id)
            .and_then(|n| n.key.as_ref())
            .map(|k| k.as_str().to_string())
    }

    fn response(&self, id: &str, response: &str) -> Option<f64> {
        self.value(id)
            .and_then(|v| num(v, &format!("/responses/{response}")))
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
                let q = self
                    .value(node)?
                    .pointer(&format!("/quantities/{quantity}"))?;
                let v = q.get("value").and_then(Value::as_f64)?;
                let u = q.get("uncertainty").and_then(Value::as_f64).unwrap_or(0.0);
                Some((v, uncertainty.unwrap_or(u)))
            }
        }
    }

    fn target_of(&self, t: &TargetRef) -> Option<Target> {
        self.target(t).map(|(value, u)| Target {
            value,
            uncertainty: (u > 0.0).then_some(u),
            uncertainty_label: (u > 0.0).then(|| "± standard uncertainty of the lab value".into()),
        })
    }

    fn fit_info(&self, stage: &Stage) -> Option<(&'a Vec<Vec<FitRun>>, &'a Vec<TargetRef>)> {
        match self.inp.expanded.info.get(&format!("fit/{}", stage.name)) {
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

    // ---- parameters and framework ----

    fn parameters(&mut self) -> Vec<ParameterRow> {
        let c = self.inp.campaign;
        let mut rows = Vec::new();
        for (name, p) in &c.parameters {
            let mut row = ParameterRow {
                name: name.clone(),
                symbol: parameter_symbol(name),
                unit: demflow_engine_api::parameter_unit(name)
                    .unwrap_or("")
                    .to_string(),
                ..Default::default()
            };
            match &p.source {
                Source::Literature(v) => {
                    row.value = Some(*v);
                    row.source = ParameterSource::Literature;
                    row.source_detail = Some(p.note.clone().unwrap_or_else(|| "literature".into()));
                }
                Source::Provisional(v) => {
                    row.value = Some(*v);
                    row.source = ParameterSource::Provisional;
                    row.source_detail = Some("provisional (no stage calibrates it)".into());
                }
                Source::Lab { test, quantity } => {
                    let id = format!("lab/{test}");
                    let q = self
                        .value(&id)
                        .and_then(|v| v.pointer(&format!("/quantities/{quantity}")));
                    row.value = q.and_then(|q| q.get("value")).and_then(Value::as_f64);
                    row.source = ParameterSource::LabTest;
                    let u = q.and_then(|q| q.get("uncertainty")).and_then(Value::as_f64);
                    row.source_detail = Some(match u {
                        Some(u) => {
                            format!("lab test {test} ({quantity}), standard uncertainty {u:.3}")
                        }
                        None => format!("lab test {test} ({quantity})"),
                    });
                    row.node = self.key(&id);
                }
                Source::Stage { stage, provisional } => {
                    let id = format!("fit/{stage}");
                    let fp = self
                        .value(&id)
                        .and_then(|v| v.pointer(&format!("/parameters/{name}")));
                    if let Some(s) = c.stage(stage) {
                        let k = s.calibrates.iter().position(|n| n == name).unwrap_or(0);
                        let (lo, hi) = bounds(&s.points);
                        if let (Some(l), Some(h)) = (lo.get(k), hi.get(k)) {
                            row.design_range = Some([*l, *h]);
                        }
                    }
                    match fp {
                        Some(fp) => {
                            row.value = fp.get("value").and_then(Value::as_f64);
                            row.source = ParameterSource::Stage;
                            row.source_detail = Some(format!(
                                "stage {}: {stage}",
                                c.stage(stage).map(|s| s.index + 1).unwrap_or(0)
                            ));
                            row.r2 = fp.get("r2").and_then(Value::as_f64);
                            if let (Some(l), Some(h)) = (
                                fp.get("lo95").and_then(Value::as_f64),
                                fp.get("hi95").and_then(Value::as_f64),
                            ) {
                                row.ci95 = Some([l, h]);
                            }
                            row.node = self.key(&id);
                        }
                        None => match provisional {
                            Some(v) => {
                                row.value = Some(*v);
                                row.source = ParameterSource::Provisional;
                                row.source_detail =
                                    Some(format!("provisional until stage {stage} has run"));
                            }
                            None => {
                                row.source = ParameterSource::Unknown;
                                row.source_detail = Some(format!("stage {stage} has not run"));
                            }
                        },
                    }
                }
            }
            rows.push(row);
        }
        rows
    }

    fn failure(&self, id: &str) -> Option<&'a str> {
        self.inp
            .failed
            .iter()
            .find(|(f, _)| f == id)
            .map(|(_, m)| m.as_str())
    }

    fn stage_status(&self, stage: &Stage) -> NodeStatus {
        if self.value(&format!("fit/{}", stage.name)).is_some() {
            NodeStatus::Computed
        } else if self.failure(&format!("fit/{}", stage.name)).is_some() {
            NodeStatus::Failed
        } else {
            NodeStatus::Missing
        }
    }

    fn framework(&self) -> FrameworkGraph {
        let c = self.inp.campaign;
        let stages = c
            .stages
            .iter()
            .map(|s| FrameworkStage {
                number: s.index as u32 + 1,
                name: s.name.replace('_', " "),
                calibrates: s.calibrates.iter().map(|p| parameter_symbol(p)).collect(),
                rig: s
                    .rigs()
                    .iter()
                    .map(|(r, _)| r.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                status: self.stage_status(s),
            })
            .collect();
        let mut g = FrameworkGraph::with_standard_boxes(stages);
        let fmt = |v: Option<f64>| v.map(fmt_num).unwrap_or_else(|| "?".into());
        let mut direct_tests = BTreeSet::new();
        for (name, p) in &c.parameters {
            let unit = demflow_engine_api::parameter_unit(name).unwrap_or("");
            match &p.source {
                Source::Lab { test, quantity } => {
                    direct_tests.insert(test.clone());
                    let v = self
                        .value(&format!("lab/{test}"))
                        .and_then(|o| num(o, &format!("/quantities/{quantity}/value")));
                    g.boxes[0].items.push(format!(
                        "{} = {} {unit} (lab test {test})",
                        parameter_symbol(name),
                        fmt(v)
                    ));
                }
                Source::Literature(v) => g.boxes[1].items.push(format!(
                    "{} = {} {unit}",
                    parameter_symbol(name),
                    fmt_num(*v)
                )),
                _ => {}
            }
        }
        for (name, entry) in &c.lab {
            if direct_tests.contains(name) {
                continue;
            }
            let out = self.value(&format!("lab/{name}"));
            let primary = out
                .and_then(|o| o.get("primary"))
                .and_then(Value::as_str)
                .map(str::to_string);
            let item = match (&primary, out) {
                (Some(q), Some(o)) => {
                    let v = num(o, &format!("/quantities/{q}/value"));
                    let u = num(o, &format!("/quantities/{q}/uncertainty"));
                    let unit = demflow_engine_api::response_unit(q).unwrap_or("");
                    match u {
                        Some(u) => format!(
                            "{name}: {} = {} ± {} {unit}",
                            response_words(q),
                            fmt(v),
                            fmt_num(u)
                        ),
                        None => format!("{name}: {} = {} {unit}", response_words(q), fmt(v)),
                    }
                }
                _ => format!("{name} ({})", entry.test.kind()),
            };
            g.boxes[2].items.push(item);
        }
        // The model every rig simulated; the mass at the calibrated ρ_p
        // once the params node is computed.
        let rho_p = self
            .value("params")
            .and_then(|o| num(o, "/parameters/rho_p/value"));
        let particle = crate::particle::summary(&c.particle, rho_p);
        g.boxes[3].items.push(particle.line());
        g.boxes[3]
            .items
            .push("every calibrated value holds for this particle model only".into());
        g
    }

    // ---- calibration stages ----

    fn one_d(&self, s: &Stage) -> OneDStage {
        let name = &s.calibrates[0];
        let resp = &s.responses[0];
        let mut st = OneDStage {
            id: s.name.clone(),
            name: format!(
                "Stage {}: {} ({})",
                s.index + 1,
                s.name.replace('_', " "),
                parameter_symbol(name)
            ),
            parameter: parameter_quantity(name),
            response: response_quantity(&resp.rig, &resp.response),
            status: self.stage_status(s),
            ..Default::default()
        };
        let (lo, hi) = bounds(&s.points);
        if let (Some(l), Some(h)) = (lo.first(), hi.first()) {
            st.design_range = Some(Range { lo: *l, hi: *h });
        }
        if let Some((runs, targets)) = self.fit_info(s) {
            for r in runs.first().into_iter().flatten() {
                // A round's point: where its planner put it; an unused or
                // undecided slot is not a point.
                let (x, round) = match &r.slot {
                    None => (r.x.first().copied().unwrap_or(f64::NAN), 0),
                    Some(slot) => {
                        let Some(x) = self
                            .value(&slot.planner)
                            .and_then(|v| v.pointer(&format!("/additions/{}/x/0", slot.index)))
                            .and_then(Value::as_f64)
                        else {
                            continue;
                        };
                        let round = match self.inp.expanded.info.get(&slot.planner) {
                            Some(NodeInfo::Round { round, .. }) => *round,
                            _ => 0,
                        };
                        (x, round)
                    }
                };
                st.points.push(DesignPoint {
                    x,
                    y: self.response(&r.node, &resp.response),
                    node: self.key(&r.node),
                    round,
                });
            }
            st.target = targets.first().and_then(|t| self.target_of(t));
        }
        let Some(fit) = self.value(&format!("fit/{}", s.name)) else {
            if let Some(m) = self.failure(&format!("fit/{}", s.name)) {
                st.warnings.push(format!("fit failed: {m}"));
            }
            return st;
        };
        if let Some(f) = fit.pointer("/fits/0") {
            for k in ["first_order", "second_order"] {
                if let Some(p) = f.get(k).filter(|p| !p.is_null()) {
                    st.fits.push(PolyFit {
                        order: p.get("order").and_then(Value::as_u64).unwrap_or(0) as usize,
                        coeffs: p
                            .get("coeffs")
                            .and_then(Value::as_array)
                            .map(|a| a.iter().filter_map(Value::as_f64).collect())
                            .unwrap_or_default(),
                        r2: p.get("r2").and_then(Value::as_f64),
                    });
                }
            }
            st.chosen_order = f
                .get("order_used")
                .and_then(Value::as_u64)
                .map(|o| o as usize);
            // The fit's own target is the one it solved for.
            if let Some(t) = f.get("target").and_then(Value::as_f64) {
                let u = f
                    .get("target_uncertainty")
                    .and_then(Value::as_f64)
                    .unwrap_or(0.0);
                st.target = Some(Target {
                    value: t,
                    uncertainty: (u > 0.0).then_some(u),
                    uncertainty_label: (u > 0.0)
                        .then(|| "± standard uncertainty of the lab value".into()),
                });
            }
        }
        if let Some(p) = fit.pointer(&format!("/parameters/{name}"))
            && let Some(x) = p.get("value").and_then(Value::as_f64)
        {
            st.solution = Some(Solution1D {
                x,
                lo95: p.get("lo95").and_then(Value::as_f64),
                hi95: p.get("hi95").and_then(Value::as_f64),
            });
        }
        st.warnings = string_list(fit.get("warnings"));
        st.rounds = round_steps(fit, name);
        st.precision_target = fit
            .pointer(&format!("/parameters/{name}/precision/target"))
            .and_then(Value::as_f64);
        st
    }

    fn pair(&self, s: &Stage) -> PairStage {
        let mut st = PairStage {
            id: s.name.clone(),
            name: format!(
                "Stage {}: {} ({}, {})",
                s.index + 1,
                s.name.replace('_', " "),
                parameter_symbol(&s.calibrates[0]),
                parameter_symbol(&s.calibrates[1])
            ),
            x1: parameter_quantity(&s.calibrates[0]),
            x2: parameter_quantity(&s.calibrates[1]),
            status: self.stage_status(s),
            ..Default::default()
        };
        let (lo, hi) = bounds(&s.points);
        if lo.len() >= 2 {
            st.design_box = Some([
                Range {
                    lo: lo[0],
                    hi: hi[0],
                },
                Range {
                    lo: lo[1],
                    hi: hi[1],
                },
            ]);
        }
        let fit = self.value(&format!("fit/{}", s.name));
        let (runs, targets) = match self.fit_info(s) {
            Some((r, t)) => (r.as_slice(), t.as_slice()),
            None => (&[][..], &[][..]),
        };
        for (k, resp) in s.responses.iter().enumerate() {
            let mut surf = Surface {
                response: response_quantity(&resp.rig, &resp.response),
                target: targets.get(k).and_then(|t| self.target_of(t)),
                ..Default::default()
            };
            for r in runs.get(k).into_iter().flatten() {
                let x = match &r.slot {
                    None => r.x.clone(),
                    Some(slot) => match self
                        .value(&slot.planner)
                        .and_then(|v| v.pointer(&format!("/additions/{}/x", slot.index)))
                        .and_then(Value::as_array)
                    {
                        Some(a) => a.iter().filter_map(Value::as_f64).collect(),
                        None => continue,
                    },
                };
                surf.points.push(PairPoint {
                    x1: x.first().copied().unwrap_or(f64::NAN),
                    x2: x.get(1).copied().unwrap_or(f64::NAN),
                    y: self.response(&r.node, &resp.response),
                    node: self.key(&r.node),
                });
            }
            if let Some(f) = fit.and_then(|f| f.pointer(&format!("/fits/{k}"))) {
                surf.coeffs = f
                    .pointer("/surface/coeffs")
                    .and_then(Value::as_array)
                    .and_then(|a| {
                        let v: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                        <[f64; 6]>::try_from(v).ok()
                    });
                surf.r2 = f.get("r2_second_order").and_then(Value::as_f64);
                surf.r2_first_order = f.get("r2_first_order").and_then(Value::as_f64);
            }
            st.surfaces.push(surf);
        }
        let Some(fit) = fit else {
            if let Some(m) = self.failure(&format!("fit/{}", s.name)) {
                st.warnings.push(format!("fit failed: {m}"));
            }
            return st;
        };
        if let (Some(a), Some(b)) = (num(fit, "/solution/x/0"), num(fit, "/solution/x/1")) {
            st.solution = Some(Point2 { x1: a, x2: b });
        }
        if let Some(e) = fit.pointer("/uncertainty/region95")
            && let (Some(c1), Some(c2), Some(a), Some(b), Some(ang)) = (
                num(e, "/centre/0"),
                num(e, "/centre/1"),
                num(e, "/semi_axes/0"),
                num(e, "/semi_axes/1"),
                num(e, "/angle_deg"),
            )
        {
            st.region95 = Some(Region95::Ellipse {
                centre: Point2 { x1: c1, x2: c2 },
                semi_axes: [a, b],
                angle_deg: ang,
            });
        }
        st.crossing_angle_deg = num(fit, "/uncertainty/identifiability/contour_angle_deg");
        let mut warnings = string_list(fit.get("warnings"));
        for w in string_list(fit.pointer("/uncertainty/identifiability/warnings")) {
            if !warnings.contains(&w) {
                warnings.push(w);
            }
        }
        st.warnings = warnings;
        st
    }

    // ---- wall shear ----

    /// The wall-shear run to show: the verification run at the calibrated
    /// value, else the stage run nearest the calibrated value, else any
    /// cached wall-shear run that wrote its series.
    fn wall_shear_node(&self) -> Option<(String, String)> {
        let has_series = |id: &str| {
            self.value(id)
                .and_then(|v| v.pointer("/series/shear"))
                .is_some()
        };
        let sims = self.sims_of_rig("wall_shear");
        for (id, stage) in &sims {
            if stage.as_deref() == Some("verification") && has_series(id) {
                return Some((id.clone(), "at the calibrated value (verification)".into()));
            }
        }
        // Nearest stage run to the calibrated μ_pw,s.
        let solved = self
            .inp
            .campaign
            .stages
            .iter()
            .find(|s| s.responses.iter().any(|r| r.rig == "wall_shear"))
            .and_then(|s| {
                let p = &s.calibrates[0];
                self.value(&format!("fit/{}", s.name))
                    .and_then(|f| num(f, &format!("/parameters/{p}/value")))
                    .map(|v| (p.clone(), v))
            });
        let mut best: Option<(f64, String, String)> = None;
        for (id, _) in &sims {
            if !has_series(id) {
                continue;
            }
            let Some(NodeInfo::Sim { design_point, .. }) = self.inp.expanded.info.get(id) else {
                continue;
            };
            let (dist, what) = match &solved {
                Some((p, v)) => match design_point.get(p) {
                    Some(x) => (
                        (x - v).abs(),
                        format!("design point {} = {}", parameter_symbol(p), fmt_num(*x)),
                    ),
                    None => (f64::INFINITY, id.clone()),
                },
                None => (f64::INFINITY, id.clone()),
            };
            if best.as_ref().is_none_or(|b| dist < b.0) {
                best = Some((dist, id.clone(), what));
            }
        }
        best.map(|(_, id, what)| (id, what))
    }

    fn sims_of_rig(&self, rig: &str) -> Vec<(String, Option<String>)> {
        self.inp
            .expanded
            .nodes
            .iter()
            .filter(|n| matches!(self.inp.expanded.info.get(&n.id), Some(NodeInfo::Sim { rig: r, .. }) if r == rig))
            .map(|n| (n.id.clone(), n.stage.clone()))
            .collect()
    }

    fn wall_shear(&mut self) -> Option<WallShear> {
        let (id, what) = self.wall_shear_node()?;
        let out = self.output(&id)?;
        let file = out.value.pointer("/series/shear").and_then(Value::as_str)?;
        let path = out.file(file);
        let det = &out.value["details"];
        let Some(area) = num(det, "/ring_area").filter(|a| *a > 0.0) else {
            self.warnings.push(format!(
                "wall shear {id}: details.ring_area missing, shear stress not drawn"
            ));
            return None;
        };
        let rows = match read_csv_columns(
            &path,
            &["load_index", "load_N", "displacement_m", "shear_force_N"],
        ) {
            Ok(r) => r,
            Err(e) => {
                self.warnings.push(format!("wall shear {id}: {e}"));
                return None;
            }
        };
        let mut ws = WallShear {
            title: format!("{id}, {what}"),
            ..Default::default()
        };
        let loads = det
            .pointer("/wall_friction/loads")
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default();
        let mut by_load: BTreeMap<i64, (f64, Vec<f64>, Vec<f64>)> = BTreeMap::new();
        for r in &rows {
            let e = by_load
                .entry(r[0].round() as i64)
                .or_insert((r[1], Vec::new(), Vec::new()));
            e.1.push(r[2] * 1e3);
            e.2.push(r[3] / area);
        }
        for (k, (load, d, tau)) in by_load {
            let l = usize::try_from(k - 1).ok().and_then(|i| loads.get(i));
            let sigma = l.and_then(|l| num(l, "/normal_stress"));
            let mean = l.and_then(|l| num(l, "/shear_stress"));
            if ws.window_mm.is_none()
                && let Some(l) = l
                && let (Some(a), Some(b)) = (num(l, "/window/from"), num(l, "/window/to"))
            {
                ws.window_mm = Some(Range {
                    lo: a * 1e3,
                    hi: b * 1e3,
                });
            }
            ws.series.push(ShearSeries {
                label: format!("{} N", fmt_num(load)),
                normal_stress_pa: sigma,
                displacement_mm: d,
                shear_stress_pa: tau,
                mean_shear_pa: mean,
            });
            if let (Some(s), Some(t)) = (sigma, mean) {
                ws.tau_sigma.push(TauSigmaPoint {
                    sigma_pa: s,
                    tau_pa: t,
                    group: "simulated".into(),
                });
            }
        }
        if let (Some(i), Some(sl)) = (
            num(det, "/wall_friction/intercept"),
            num(det, "/wall_friction/slope"),
        ) {
            ws.fits.push(LineFit {
                intercept: i,
                slope: sl,
                r2: num(det, "/wall_friction/r2"),
                // The renderer appends the line's equation and angle.
                label: "simulated".into(),
            });
        }
        // The lab's experiments, in kPa in the lab output.
        let lab_tests: Vec<&String> = self
            .inp
            .campaign
            .lab
            .iter()
            .filter(|(_, e)| e.test.kind().starts_with("wall_shear"))
            .map(|(n, _)| n)
            .collect();
        for t in lab_tests {
            let Some(exps) = self
                .value(&format!("lab/{t}"))
                .and_then(|v| v.pointer("/details/experiments"))
                .and_then(Value::as_array)
            else {
                continue;
            };
            for ex in exps {
                let name = match ex.get("experiment") {
                    Some(Value::String(s)) => s.clone(),
                    Some(v) => v.to_string(),
                    None => "?".into(),
                };
                let group = format!("lab experiment {name}");
                let sig = ex.get("normal_stress_kpa").and_then(Value::as_array);
                let tau = ex.get("shear_stress_kpa").and_then(Value::as_array);
                if let (Some(sig), Some(tau)) = (sig, tau) {
                    for (s, t) in sig.iter().zip(tau) {
                        if let (Some(s), Some(t)) = (s.as_f64(), t.as_f64()) {
                            ws.tau_sigma.push(TauSigmaPoint {
                                sigma_pa: s * 1e3,
                                tau_pa: t * 1e3,
                                group: group.clone(),
                            });
                        }
                    }
                }
                if let (Some(a), Some(b)) = (num(ex, "/intercept_kpa"), num(ex, "/slope")) {
                    ws.fits.push(LineFit {
                        intercept: a * 1e3,
                        slope: b,
                        r2: num(ex, "/r2"),
                        label: group.clone(),
                    });
                }
            }
        }
        Some(ws)
    }

    // ---- verification, sensitivity, validation ----

    fn verification(&self) -> Vec<VerificationRow> {
        self.summary_entries("verification")
            .iter()
            .map(|e| {
                let t = e.target.as_ref().and_then(|t| self.target(t));
                VerificationRow {
                    response: format!(
                        "{}: {}",
                        e.group.replace('_', " "),
                        response_words(&e.response)
                    ),
                    unit: demflow_engine_api::response_unit(&e.response)
                        .unwrap_or("")
                        .to_string(),
                    simulated: self.response(&e.node, &e.response),
                    lab: t.map(|t| t.0),
                    lab_uncertainty: t.map(|t| t.1).filter(|u| *u > 0.0),
                    node: self.key(&e.node),
                }
            })
            .collect()
    }

    fn sensitivity(&self) -> Vec<SensitivitySet> {
        let mut sets: Vec<SensitivitySet> = Vec::new();
        for e in self.summary_entries("sensitivity") {
            let baseline = e
                .baseline
                .as_ref()
                .and_then(|b| self.response(b, &e.response));
            let set = match sets.iter_mut().position(|s| s.id == e.group) {
                Some(i) => &mut sets[i],
                None => {
                    let rig = match self.inp.expanded.info.get(&e.node) {
                        Some(NodeInfo::Sim { rig, .. }) => rig.clone(),
                        _ => String::new(),
                    };
                    sets.push(SensitivitySet {
                        id: e.group.clone(),
                        response: response_quantity(&rig, &e.response),
                        baseline,
                        entries: Vec::new(),
                    });
                    sets.last_mut().expect("just pushed")
                }
            };
            let y = self.response(&e.node, &e.response);
            let deviation = match (y, baseline) {
                (Some(y), Some(b)) if b != 0.0 => Some(100.0 * (y - b) / b),
                _ => None,
            };
            let label = match e.name.split_once('=') {
                Some((p, v)) => format!("{} = {v}", parameter_symbol(p)),
                None => e.name.clone(),
            };
            set.entries.push(SensitivityEntry {
                label,
                deviation_pct: deviation,
                node: self.key(&e.node),
            });
        }
        sets
    }

    fn validation(&mut self) -> Option<Validation> {
        let entries = self.summary_entries("validation");
        if entries.is_empty() {
            return None;
        }
        let mut v = Validation::default();
        for e in entries {
            let rig = match self.inp.expanded.info.get(&e.node) {
                Some(NodeInfo::Sim { rig, .. }) => rig.as_str(),
                _ => "",
            };
            let t = e.target.as_ref().and_then(|t| self.target(t));
            let out = self.output(&e.node);
            let series = out.and_then(|o| {
                let file = o
                    .value
                    .pointer("/series/discharge")
                    .and_then(Value::as_str)?;
                match read_csv_columns(&o.file(file), &["time_s", "silo_mass_kg", "chute_mass_kg"])
                {
                    Ok(rows) => Some(rows),
                    Err(err) => {
                        self.warnings.push(format!("validation {}: {err}", e.node));
                        None
                    }
                }
            });
            let series_of = |col: usize, label: String| {
                series.as_ref().map(|rows| MassSeries {
                    label,
                    time_s: rows.iter().map(|r| r[0]).collect(),
                    mass_kg: rows.iter().map(|r| r[col]).collect(),
                })
            };
            if rig == "chute" {
                v.chute.push(ChuteRow {
                    label: e.group.replace('_', " "),
                    simulated_kg: self.response(&e.node, &e.response),
                    lab_kg: t.map(|t| t.0),
                    lab_uncertainty_kg: t.map(|t| t.1).filter(|u| *u > 0.0),
                    node: self.key(&e.node),
                });
                if let Some(s) = series_of(2, format!("{} (simulated)", e.group.replace('_', " ")))
                {
                    v.chute_series.push(s);
                }
            } else {
                let det = out.map(|o| &o.value["details"]);
                let window = det.and_then(|d| {
                    Some(Range {
                        lo: num(d, "/discharge/mass_flow_rate/t_from")?,
                        hi: num(d, "/discharge/mass_flow_rate/t_to")?,
                    })
                });
                if out.is_some() && series.is_none() {
                    self.warnings.push(format!(
                        "{}: the engine wrote no discharge series; only the flow rates are compared",
                        e.node
                    ));
                }
                v.silo.push(SiloValidation {
                    id: e.group.clone(),
                    title: format!("Silo discharge, {}", e.group.replace('_', " ")),
                    simulated: series_of(1, "simulated mass in the silo".into()),
                    lab: None,
                    simulated_rate_kg_s: self.response(&e.node, &e.response),
                    rate_window_s: window,
                    lab_rate_kg_s: t.map(|t| t.0),
                });
            }
        }
        Some(v)
    }

    // ---- side views ----

    fn side_views(&mut self) -> Vec<SideView> {
        let mut views = Vec::new();
        for rig in ["full_pipe", "split_pipe", "double_cell", "silo", "chute"] {
            // Runs at the calibrated values first (verification, then
            // validation), else the first stage run that wrote a snapshot.
            let mut sims = self.sims_of_rig(rig);
            let rank = |s: &Option<String>| match s.as_deref() {
                Some("verification") => 0,
                Some("validation") => 1,
                Some("sensitivity") => 3,
                _ => 2,
            };
            sims.sort_by_key(|(_, s)| rank(s));
            let Some((id, stage)) = sims.into_iter().find(|(id, _)| {
                self.value(id).is_some_and(|v| {
                    v.get("files")
                        .and_then(Value::as_array)
                        .is_some_and(|f| f.iter().any(|f| f == "particles_final.vtk"))
                })
            }) else {
                continue;
            };
            let out = self.output(&id).expect("found above");
            let path = out.file("particles_final.vtk");
            let (pos, radii) = match read_vtk_spheres(&path) {
                Ok(p) => p,
                Err(e) => {
                    self.warnings.push(format!("side view {id}: {e}"));
                    continue;
                }
            };
            let circles = demflow_measure::side_view(&pos, &radii, demflow_measure::ViewAxis::Y)
                .into_iter()
                .map(|(x, z, r)| Circle {
                    x: x * 1e3,
                    z: z * 1e3,
                    r: r * 1e3,
                    value: z * 1e3,
                })
                .collect();
            let when = match stage.as_deref() {
                Some("verification") | Some("validation") => "calibrated values".to_string(),
                Some(s) => format!("stage {s}"),
                None => String::new(),
            };
            views.push(SideView {
                id: id.replace('/', "-"),
                title: format!("{} ({id}, {when})", rig.replace('_', " ")),
                length_unit: "mm".into(),
                colour_by: Quantity {
                    name: "height".into(),
                    unit: "mm".into(),
                },
                circles,
                lines: repose_lines(&out.value["details"]),
                walls: Vec::new(),
                node: self.key(&id),
            });
        }
        views
    }

    // ---- provenance and missing ----

    fn provenance(&self) -> Vec<ProvenanceRow> {
        let failed = self.inp.failed.iter().map(|(id, m)| ProvenanceRow {
            node_id: id.clone(),
            status: NodeStatus::Failed,
            message: Some(m.clone()),
            ..Default::default()
        });
        self.inp
            .plan
            .nodes
            .iter()
            .map(|n| {
                let spec = self.specs.get(n.id.as_str());
                let inputs = spec.map(|s| &s.inputs);
                let s = |k: &str| {
                    inputs
                        .and_then(|i| i.get(k))
                        .and_then(Value::as_str)
                        .map(str::to_string)
                };
                let mut lab_files: Vec<LabFile> = Vec::new();
                let mut add_files = |inputs: &BTreeMap<String, Value>| {
                    for (k, v) in inputs {
                        if let Some(p) = k.strip_prefix("file:")
                            && !lab_files.iter().any(|f| f.path == p)
                        {
                            lab_files.push(LabFile {
                                path: p.to_string(),
                                hash: v.as_str().unwrap_or("").to_string(),
                            });
                        }
                    }
                };
                if let Some(spec) = spec {
                    add_files(&spec.inputs);
                    for d in &spec.deps {
                        if let Some(ds) = self.specs.get(d.as_str())
                            && ds.kind == "lab"
                        {
                            add_files(&ds.inputs);
                        }
                    }
                }
                let settings = inputs.and_then(|i| i.get("settings")).map(|v| {
                    let mut t = match v {
                        Value::Object(m) if m.is_empty() => "defaults".to_string(),
                        other => other.to_string(),
                    };
                    if let Some(m) = inputs
                        .and_then(|i| i.get("material"))
                        .and_then(Value::as_str)
                    {
                        t.push_str(&format!(", {m}"));
                    }
                    t
                });
                let (status, message) = match &n.output {
                    Some(_) if !n.will_run => (NodeStatus::Computed, None),
                    Some(_) => (
                        NodeStatus::Computed,
                        Some(
                            "evaluated for this report from cached inputs; not in the cache yet"
                                .to_string(),
                        ),
                    ),
                    None => (NodeStatus::Missing, Some(n.reason.describe())),
                };
                ProvenanceRow {
                    node_id: n.id.clone(),
                    key: n
                        .key
                        .as_ref()
                        .map(|k| k.as_str().to_string())
                        .unwrap_or_default(),
                    engine: s("engine"),
                    engine_version: s("engine_version"),
                    settings,
                    lab_files,
                    wall_seconds: n
                        .output
                        .as_ref()
                        .filter(|_| !n.will_run)
                        .map(|o| o.meta.wall_seconds),
                    status,
                    message,
                }
            })
            .chain(failed)
            .collect()
    }

    fn missing(&self) -> Vec<MissingStage> {
        let mut out = Vec::new();
        for s in &self.inp.campaign.stages {
            if self.value(&format!("fit/{}", s.name)).is_some() {
                continue;
            }
            let sims: BTreeSet<&str> = self
                .fit_info(s)
                .map(|(runs, _)| runs.iter().flatten().map(|r| r.node.as_str()).collect())
                .unwrap_or_default();
            let missing = sims.iter().filter(|id| self.value(id).is_none()).count();
            // Nodes downstream of a failure are left out of the plan.
            let unplanned = sims.iter().any(|id| self.planned(id).is_none())
                || self.planned(&format!("fit/{}", s.name)).is_none();
            let reason = if let Some(m) = self.failure(&format!("fit/{}", s.name)) {
                format!("fit failed: {m}")
            } else if unplanned && !self.inp.failed.is_empty() {
                let ids: Vec<&str> = self.inp.failed.iter().map(|(id, _)| id.as_str()).collect();
                format!("depends on what failed: {}", ids.join(", "))
            } else if missing > 0 {
                format!("{missing} of {} simulations not in the cache", sims.len())
            } else {
                // Simulations are there but the fit could not be evaluated
                // (an upstream stage or lab value is missing, or it failed).
                let why = self
                    .planned(&format!("fit/{}", s.name))
                    .map(|n| n.reason.describe())
                    .unwrap_or_else(|| "not planned".into());
                format!("fit not computed: {why}")
            };
            out.push(MissingStage {
                stage: format!("stage {} ({})", s.index + 1, s.name),
                reason,
            });
        }
        for section in ["verification", "sensitivity", "validation"] {
            let entries = self.summary_entries(section);
            if entries.is_empty() {
                continue;
            }
            let sims: BTreeSet<&str> = entries
                .iter()
                .flat_map(|e| std::iter::once(e.node.as_str()).chain(e.baseline.as_deref()))
                .collect();
            let missing = sims.iter().filter(|id| self.value(id).is_none()).count();
            if missing > 0 {
                out.push(MissingStage {
                    stage: section.to_string(),
                    reason: format!("{missing} of {} simulations not in the cache", sims.len()),
                });
            }
        }
        out
    }
}

/// σ of `name` before each round that added points, and after the last
/// (from the fit output's `rounds` and `precision`).
fn round_steps(fit: &Value, name: &str) -> Vec<RoundStep> {
    let Some(rounds) = fit.get("rounds").and_then(Value::as_array) else {
        return Vec::new();
    };
    let mut out: Vec<RoundStep> = rounds
        .iter()
        .filter(|r| r["added"].as_u64().unwrap_or(0) > 0)
        .map(|r| RoundStep {
            round: r["round"].as_u64().unwrap_or(0) as usize,
            simulations: r["runs_before"].as_u64().unwrap_or(0) as usize,
            sigma: r
                .pointer(&format!("/sigma_before/{name}"))
                .and_then(Value::as_f64),
            added: r["added"].as_u64().unwrap_or(0) as usize,
            stop_reason: None,
        })
        .collect();
    let p = fit.pointer(&format!("/parameters/{name}/precision"));
    out.push(RoundStep {
        round: out.last().map(|r| r.round + 1).unwrap_or(1),
        simulations: p.and_then(|p| p["simulations"].as_u64()).unwrap_or(0) as usize,
        sigma: p.and_then(|p| p["achieved"].as_f64()),
        added: 0,
        stop_reason: p
            .and_then(|p| p["stop_reason"].as_str())
            .map(str::to_string),
    });
    out
}

fn string_list(v: Option<&Value>) -> Vec<String> {
    v.and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .map(|w| match w {
                    Value::String(s) => s.clone(),
                    other => other.to_string(),
                })
                .collect()
        })
        .unwrap_or_default()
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

/// Fitted repose lines of a rig's measurement details, in mm on the x–z
/// side view: for a heap (full and split pipe) the sectors facing −x and +x,
/// for the double cell every planar flank found.
pub fn repose_lines(details: &Value) -> Vec<ViewLine> {
    let mut lines = Vec::new();
    if let Some(heap) = details.get("heap") {
        let cx = num(heap, "/centre/0").unwrap_or(0.0);
        let sectors: Vec<&Value> = heap
            .get("sectors")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .filter(|s| s.get("fit").is_some_and(|f| !f.is_null()))
            .collect();
        // Per side of the view (+x is 0°, −x is 180° around the heap axis),
        // the fitted sector whose middle lies nearest that direction, if
        // within 90° of it (first wins a tie).
        for (side, dir) in [(1.0, 0.0), (-1.0, 180.0)] {
            let dist = |s: &Value| {
                let mid = 0.5
                    * (num(s, "/from_deg").unwrap_or(f64::NAN)
                        + num(s, "/to_deg").unwrap_or(f64::NAN));
                let d = (mid - dir).rem_euclid(360.0);
                d.min(360.0 - d)
            };
            let Some(s) = sectors
                .iter()
                .filter(|s| dist(s) < 90.0)
                .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            else {
                continue;
            };
            let f = &s["fit"];
            let (Some(slope), Some(b), Some(r0), Some(r1)) = (
                num(f, "/slope"),
                num(f, "/intercept"),
                num(f, "/radius_window/0"),
                num(f, "/radius_window/1"),
            ) else {
                continue;
            };
            let z = |r: f64| (b + slope * r) * 1e3;
            lines.push(ViewLine {
                label: format!(
                    "{} flank {}°",
                    if side > 0.0 { "right" } else { "left" },
                    num(s, "/angle_deg")
                        .map(|a| format!("{a:.1}"))
                        .unwrap_or_else(|| "?".into())
                ),
                from: [(cx + side * r0) * 1e3, z(r0)],
                to: [(cx + side * r1) * 1e3, z(r1)],
            });
        }
    }
    if let Some(angles) = details.get("angles") {
        for k in [
            "drained_left",
            "drained_right",
            "poured_left",
            "poured_right",
        ] {
            let Some(a) = angles.get(k).filter(|a| !a.is_null()) else {
                continue;
            };
            let (Some(slope), Some(toe), Some(base), Some(x0), Some(x1)) = (
                num(a, "/slope"),
                num(a, "/toe_x"),
                num(a, "/base_z"),
                num(a, "/x_window/0"),
                num(a, "/x_window/1"),
            ) else {
                continue;
            };
            let z = |x: f64| (base + slope * (x - toe)) * 1e3;
            lines.push(ViewLine {
                label: format!(
                    "{} {}°",
                    k.replace('_', " "),
                    num(a, "/angle_deg")
                        .map(|a| format!("{a:.1}"))
                        .unwrap_or_else(|| "?".into())
                ),
                from: [x0 * 1e3, z(x0)],
                to: [x1 * 1e3, z(x1)],
            });
        }
    }
    lines
}

/// Reads the named columns of a numeric CSV with a header line (as the
/// rigs write them); one row per data line, values in the order asked for.
/// A missing column is an error; a missing trailing column value too.
pub fn read_csv_columns(path: &Path, columns: &[&str]) -> Result<Vec<Vec<f64>>, FileError> {
    let text = std::fs::read_to_string(path).map_err(|source| FileError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = lines
        .next()
        .map(|(_, l)| l.split(',').map(str::trim).collect())
        .unwrap_or_default();
    let mut idx = Vec::new();
    for c in columns {
        match header.iter().position(|h| h == c) {
            Some(i) => idx.push(Some(i)),
            // Optional columns: the silo rig writes no chute mass column
            // when it has no chute; the caller reads NaN there.
            None if *c == "chute_mass_kg" => idx.push(None),
            None => {
                return Err(FileError::Format {
                    file: path.to_path_buf(),
                    line: 1,
                    message: format!(
                        "no column `{c}` in the header (expected {}; found {})",
                        columns.join(", "),
                        header.join(", ")
                    ),
                });
            }
        }
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let mut row = Vec::with_capacity(idx.len());
        for (c, ix) in columns.iter().zip(&idx) {
            let Some(ix) = ix else {
                row.push(f64::NAN);
                continue;
            };
            let v = cells
                .get(*ix)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| FileError::Format {
                    file: path.to_path_buf(),
                    line: i + 1,
                    message: format!("column `{c}`: expected a number"),
                })?;
            row.push(v);
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Reads sphere centres (m) and radii (m) from a legacy-VTK particle file
/// as demflow-dem writes it (`POINTS n double`, then `SCALARS radius`).
pub fn read_vtk_spheres(path: &Path) -> Result<(Vec<[f64; 3]>, Vec<f64>), FileError> {
    let text = std::fs::read_to_string(path).map_err(|source| FileError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let fmt = |line: usize, message: String| FileError::Format {
        file: path.to_path_buf(),
        line,
        message,
    };
    let lines: Vec<&str> = text.lines().collect();
    let count = |l: &str, what: &str, i: usize| -> Result<usize, FileError> {
        l.split_whitespace()
            .nth(1)
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| fmt(i + 1, format!("expected `{what} <count> ...`")))
    };
    let p = lines
        .iter()
        .position(|l| l.starts_with("POINTS"))
        .ok_or_else(|| {
            fmt(
                1,
                "no POINTS section (expected a demflow-dem particle file)".into(),
            )
        })?;
    let n = count(lines[p], "POINTS", p)?;
    let mut pos = Vec::with_capacity(n);
    for i in p + 1..p + 1 + n {
        let l = lines.get(i).ok_or_else(|| {
            fmt(
                i + 1,
                format!("file ends after {} of {n} points", pos.len()),
            )
        })?;
        let v: Vec<f64> = l
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        if v.len() != 3 {
            return Err(fmt(i + 1, "expected three coordinates x y z".into()));
        }
        pos.push([v[0], v[1], v[2]]);
    }
    let r = lines
        .iter()
        .position(|l| l.starts_with("SCALARS radius"))
        .ok_or_else(|| fmt(p + 1, "no `SCALARS radius` section".into()))?;
    // `SCALARS radius double 1`, then `LOOKUP_TABLE default`, then values.
    let start = r
        + 1
        + usize::from(
            lines
                .get(r + 1)
                .is_some_and(|l| l.starts_with("LOOKUP_TABLE")),
        );
    let mut radii = Vec::with_capacity(n);
    for i in start..start + n {
        let v = lines
            .get(i)
            .and_then(|l| l.trim().parse::<f64>().ok())
            .ok_or_else(|| fmt(i + 1, format!("expected radius {} of {n}", radii.len() + 1)))?;
        radii.push(v);
    }
    Ok((pos, radii))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn vtk_reader_reads_what_demflow_dem_writes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("particles_final.vtk");
        std::fs::write(
            &p,
            "# vtk DataFile Version 3.0\ndemflow-dem particles t=1e0\nASCII\nDATASET POLYDATA\n\
             POINTS 2 double\n1e-3 2e-3 3e-3\n-4e-3 0e0 5e-3\nVERTICES 2 4\n1 0\n1 1\n\
             POINT_DATA 2\nSCALARS radius double 1\nLOOKUP_TABLE default\n1.5e-3\n5e-4\n\
             SCALARS body_id double 1\nLOOKUP_TABLE default\n0\n0\n",
        )
        .unwrap();
        let (pos, r) = read_vtk_spheres(&p).unwrap();
        assert_eq!(pos, vec![[1e-3, 2e-3, 3e-3], [-4e-3, 0.0, 5e-3]]);
        assert_eq!(r, vec![1.5e-3, 5e-4]);
        // A truncated file names the line.
        std::fs::write(&p, "POINTS 3 double\n0 0 0\n").unwrap();
        let e = read_vtk_spheres(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("1 of 3 points"), "{e}");
    }

    #[test]
    fn csv_reader_picks_columns_and_names_bad_cells() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shear.csv");
        std::fs::write(
            &p,
            "load_index,load_N,time_s,displacement_m\n1e0,2e1,0e0,1e-3\n2,40,1,x\n",
        )
        .unwrap();
        let e = read_csv_columns(&p, &["load_index", "displacement_m"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3") && e.contains("displacement_m"), "{e}");
        std::fs::write(
            &p,
            "load_index,load_N,time_s,displacement_m\n1e0,2e1,0e0,1e-3\n",
        )
        .unwrap();
        let rows = read_csv_columns(&p, &["displacement_m", "load_N"]).unwrap();
        assert_eq!(rows, vec![vec![1e-3, 20.0]]);
        let e = read_csv_columns(&p, &["shear_force_N"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column `shear_force_N`"), "{e}");
    }

    #[test]
    fn heap_sectors_facing_the_view_become_flank_lines() {
        // Heap centred at x = 10 mm; 4 sectors; the 0°–90° sector faces +x,
        // 180°–270° faces −x. Flank z = 0.05 − 1.0·r (45°) on r ∈ [0.01, 0.04].
        let fit = json!({"slope": -1.0, "intercept": 0.05, "radius_window": [0.01, 0.04]});
        let d = json!({"heap": {"centre": [0.01, 0.0], "sectors": [
            {"from_deg": 0.0, "to_deg": 90.0, "angle_deg": 45.0, "fit": fit},
            {"from_deg": 90.0, "to_deg": 180.0, "angle_deg": 44.0, "fit": fit},
            {"from_deg": 180.0, "to_deg": 270.0, "angle_deg": 46.0, "fit": fit},
            {"from_deg": 270.0, "to_deg": 360.0, "angle_deg": 47.0, "fit": null}
        ]}});
        let l = repose_lines(&d);
        assert_eq!(l.len(), 2, "{l:?}");
        let right = &l[0];
        assert!(right.label.starts_with("right") && right.label.contains("45.0°"));
        assert!((right.from[0] - 20.0).abs() < 1e-9 && (right.from[1] - 40.0).abs() < 1e-9);
        assert!((right.to[0] - 50.0).abs() < 1e-9 && (right.to[1] - 10.0).abs() < 1e-9);
        let left = &l[1];
        assert!(
            left.label.starts_with("left") && left.label.contains("44"),
            "{left:?}"
        );
        assert!((left.from[0] - 0.0).abs() < 1e-9 && (left.to[0] + 30.0).abs() < 1e-9);
        // Double-cell flank through its toe (x 0.1 m, base 0.02 m).
        let d = json!({"angles": {"poured_right": {"slope": -0.5, "toe_x": 0.1, "base_z": 0.02,
            "x_window": [0.06, 0.08], "angle_deg": 26.6}}});
        let l = repose_lines(&d);
        assert_eq!(l.len(), 1);
        assert!(
            (l[0].from[1] - 40.0).abs() < 1e-9 && (l[0].to[1] - 30.0).abs() < 1e-9,
            "{l:?}"
        );
    }
}
