//! The calibration stages: one-parameter curves and the friction pair, with their precision rounds.

use super::{num, parameter_quantity, parameter_symbol, response_quantity, string_list};
use crate::campaign::Stage;
use crate::expand::{FitRun, NodeInfo, bounds};
use demflow_report::{
    DesignPoint, OneDStage, PairPoint, PairStage, Point2, PolyFit, Range, Region95, RoundStep,
    Solution1D, Surface, Target,
};
use serde_json::Value;

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn one_d(&self, s: &Stage) -> OneDStage {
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
                let Some((x, round)) = self.design_point(r) else {
                    continue;
                };
                st.points.push(DesignPoint {
                    x: x.first().copied().unwrap_or(f64::NAN),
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

    pub(super) fn pair(&self, s: &Stage) -> PairStage {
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
                let Some((x, round)) = self.design_point(r) else {
                    continue;
                };
                surf.points.push(PairPoint {
                    x1: x.first().copied().unwrap_or(f64::NAN),
                    x2: x.get(1).copied().unwrap_or(f64::NAN),
                    y: self.response(&r.node, &resp.response),
                    node: self.key(&r.node),
                    round,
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
        for (i, name) in s.calibrates.iter().take(2).enumerate() {
            st.rounds[i] = round_steps(fit, name);
            st.precision_targets[i] = fit
                .pointer(&format!("/parameters/{name}/precision/target"))
                .and_then(Value::as_f64);
        }
        st
    }

    /// A run's design point and the sequential-design round that added it
    /// (0: the initial design). A round's point is where its planner put
    /// it; an unused or undecided slot is no point (`None`).
    fn design_point(&self, r: &FitRun) -> Option<(Vec<f64>, usize)> {
        let Some(slot) = &r.slot else {
            return Some((r.x.clone(), 0));
        };
        let x: Vec<f64> = self
            .value(&slot.planner)?
            .pointer(&format!("/additions/{}/x", slot.index))?
            .as_array()?
            .iter()
            .filter_map(Value::as_f64)
            .collect();
        let round = match self.inp.expanded.info.get(&slot.planner) {
            Some(NodeInfo::Round { round, .. }) => *round,
            _ => 0,
        };
        Some((x, round))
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
