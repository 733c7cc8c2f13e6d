//! Verification, sensitivity and the silo/chute validation (`discharge.csv`).

use crate::expand::NodeInfo;
use demflow_dem::output_read::read_csv_columns;
use demflow_report::{
    ChuteRow, MassSeries, Range, SensitivityEntry, SensitivitySet, SiloValidation, Validation,
    VerificationRow,
};

use super::{num, parameter_symbol, response_quantity, response_words};

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn verification(&self) -> Vec<VerificationRow> {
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

    pub(super) fn sensitivity(&self) -> Vec<SensitivitySet> {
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

    pub(super) fn validation(&mut self) -> Option<Validation> {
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
            let discharge = self
                .sim(&e.node)
                .and_then(|s| s.series.get("discharge").cloned());
            let series = out.zip(discharge).and_then(|(o, file)| {
                match read_csv_columns(
                    &o.file(&file),
                    &["time_s", "silo_mass_kg", "chute_mass_kg"],
                    &["chute_mass_kg"],
                ) {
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
}
