//! The parameter table and the framework graph (boxes 1–5).

use super::{fmt_num, parameter_symbol, response_words};
use crate::campaign::{Source, Stage};
use crate::expand::bounds;
use demflow_report::{FrameworkGraph, FrameworkStage, NodeStatus, ParameterRow, ParameterSource};
use std::collections::BTreeSet;

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn parameters(&mut self) -> Vec<ParameterRow> {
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
                    let q = self.lab_quantity(&id, quantity);
                    row.value = q.as_ref().map(|q| q.value);
                    row.source = ParameterSource::LabTest;
                    let u = q.as_ref().map(|q| q.uncertainty);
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
                    let fp = self.fit(&id).and_then(|f| f.parameters.get(name).cloned());
                    if let Some(s) = c.stage(stage) {
                        let k = s.calibrates.iter().position(|n| n == name).unwrap_or(0);
                        let (lo, hi) = bounds(&s.points);
                        if let (Some(l), Some(h)) = (lo.get(k), hi.get(k)) {
                            row.design_range = Some([*l, *h]);
                        }
                    }
                    match fp {
                        Some(fp) => {
                            row.value = Some(fp.value);
                            row.source = ParameterSource::Stage;
                            row.source_detail = Some(format!(
                                "stage {}: {stage}",
                                c.stage(stage).map(|s| s.index + 1).unwrap_or(0)
                            ));
                            row.r2 = fp.r2;
                            if let (Some(l), Some(h)) = (fp.lo95, fp.hi95) {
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

    pub(super) fn failure(&self, id: &str) -> Option<&'a str> {
        self.inp
            .failed
            .iter()
            .find(|(f, _)| f == id)
            .map(|(_, m)| m.as_str())
    }

    pub(super) fn stage_status(&self, stage: &Stage) -> NodeStatus {
        if self.value(&format!("fit/{}", stage.name)).is_some() {
            NodeStatus::Computed
        } else if self.failure(&format!("fit/{}", stage.name)).is_some() {
            NodeStatus::Failed
        } else {
            NodeStatus::Missing
        }
    }

    pub(super) fn framework(&self) -> FrameworkGraph {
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
                        .lab_quantity(&format!("lab/{test}"), quantity)
                        .map(|q| q.value);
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
            let out = self.lab(&format!("lab/{name}"));
            let primary = out.as_ref().and_then(|o| o.primary.clone());
            let item = match (&primary, &out) {
                (Some(q), Some(o)) => {
                    let m = o.quantities.get(q);
                    let v = m.map(|m| m.value);
                    let u = m.map(|m| m.uncertainty);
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
            .and_then(|o| crate::outputs::ParameterSet::from_value(o).ok())
            .and_then(|p| p.parameters.get("rho_p")?.value);
        let particle = crate::particle::summary(&c.particle, rho_p);
        g.boxes[3].items.push(particle.line());
        g.boxes[3]
            .items
            .push("every calibrated value holds for this particle model only".into());
        g
    }
}
