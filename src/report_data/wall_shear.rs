//! The wall-shear stage's τ–σ data and shear series (`shear.csv`).

use crate::expand::NodeInfo;
use demflow_dem::output_read::read_csv_columns;
use demflow_report::{LineFit, Range, ShearSeries, TauSigmaPoint, WallShear};
use serde_json::Value;
use std::collections::BTreeMap;

use super::{fmt_num, num, parameter_symbol};

use super::Collector;

impl<'a> Collector<'a> {
    /// The wall-shear run to show: the verification run at the calibrated
    /// value, else the stage run nearest the calibrated value, else any
    /// cached wall-shear run that wrote its series.
    pub(super) fn wall_shear_node(&self) -> Option<(String, String)> {
        let has_series = |id: &str| {
            self.sim(id).is_some_and(|s| s.series.contains_key("shear"))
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

    pub(super) fn sims_of_rig(&self, rig: &str) -> Vec<(String, Option<String>)> {
        self.inp
            .expanded
            .nodes
            .iter()
            .filter(|n| matches!(self.inp.expanded.info.get(&n.id), Some(NodeInfo::Sim { rig: r, .. }) if r == rig))
            .map(|n| (n.id.clone(), n.stage.clone()))
            .collect()
    }

    pub(super) fn wall_shear(&mut self) -> Option<WallShear> {
        let (id, what) = self.wall_shear_node()?;
        let out = self.output(&id)?;
        let sim = self.sim(&id)?;
        let path = out.file(sim.series.get("shear")?);
        // The measurement's details are free-form (`SimOutput::details`).
        let det = &sim.details;
        let Some(area) = num(det, "/ring_area").filter(|a| *a > 0.0) else {
            self.warnings.push(format!(
                "wall shear {id}: details.ring_area missing, shear stress not drawn"
            ));
            return None;
        };
        let rows = match read_csv_columns(
            &path,
            &["load_index", "load_N", "displacement_m", "shear_force_N"],
            &[],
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
}
