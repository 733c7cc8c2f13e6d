//! The calibration stages: one-parameter curves and the friction pair, with their precision rounds.

use super::{lab_target, parameter_quantity, parameter_symbol, response_quantity, round_suffix};
use crate::outputs::FitOutput;
use crate::campaign::Stage;
use crate::expand::{FitRun, NodeInfo, bounds};
use demflow_report::{
    DesignPoint, OneDStage, PairPoint, PairStage, Point2, PolyFit, Range, Region95, RoundStep,
    Solution1D, Surface,
};

use super::Collector;

impl<'a> Collector<'a> {
    pub(super) fn one_d(&self, s: &Stage) -> OneDStage {
        let name = &s.calibrates[0];
        let resp = &s.responses[0];
        let (fit_id, round) = self.stage_fit_id(s);
        let mut st = OneDStage {
            id: s.name.clone(),
            name: format!(
                "Stage {}: {} ({}){}",
                s.index + 1,
                s.name.replace('_', " "),
                parameter_symbol(name),
                round_suffix(round)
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
        if let Some((runs, targets)) = self.fit_info(&fit_id) {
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
        let Some(fit) = self.fit(&fit_id) else {
            if let Some(m) = self.failure(&fit_id) {
                st.warnings.push(format!("fit failed: {m}"));
            }
            return st;
        };
        if let Some(f) = fit.fits.first() {
            for p in [&f.first_order, &f.second_order].into_iter().flatten() {
                st.fits.push(PolyFit {
                    order: p.order,
                    coeffs: p.coeffs.clone(),
                    r2: Some(p.r2),
                });
            }
            st.chosen_order = f.order_used;
            // The fit's own target is the one it solved for.
            st.target = Some(lab_target(f.target, f.target_uncertainty));
        }
        if let Some(p) = fit.parameters.get(name) {
            st.solution = Some(Solution1D {
                x: p.value,
                lo95: p.lo95,
                hi95: p.hi95,
            });
        }
        st.rounds = round_steps(&fit, name);
        st.precision_target = precision_target(&fit, name);
        st.warnings = fit.warnings;
        st
    }

    pub(super) fn pair(&self, s: &Stage) -> PairStage {
        let (fit_id, round) = self.stage_fit_id(s);
        let mut st = PairStage {
            id: s.name.clone(),
            name: format!(
                "Stage {}: {} ({}, {}){}",
                s.index + 1,
                s.name.replace('_', " "),
                parameter_symbol(&s.calibrates[0]),
                parameter_symbol(&s.calibrates[1]),
                round_suffix(round)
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
        let fit = self.fit(&fit_id);
        let (runs, targets) = match self.fit_info(&fit_id) {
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
            if let Some(f) = fit.as_ref().and_then(|f| f.fits.get(k)) {
                surf.coeffs = f
                    .surface
                    .as_ref()
                    .and_then(|s| <[f64; 6]>::try_from(s.coeffs.clone()).ok());
                surf.r2 = f.r2_second_order;
                surf.r2_first_order = f.r2_first_order;
            }
            st.surfaces.push(surf);
        }
        let Some(fit) = fit else {
            if let Some(m) = self.failure(&fit_id) {
                st.warnings.push(format!("fit failed: {m}"));
            }
            return st;
        };
        if let [a, b] = s.calibrates.as_slice()
            && let (Some(a), Some(b)) = (fit.value_of(a), fit.value_of(b))
        {
            st.solution = Some(Point2 { x1: a, x2: b });
        }
        let mut warnings = fit.warnings.clone();
        if let Some(u) = &fit.uncertainty {
            let e = &u.monte_carlo.region95;
            st.region95 = Some(Region95::Ellipse {
                centre: Point2 {
                    x1: e.centre[0],
                    x2: e.centre[1],
                },
                semi_axes: e.semi_axes,
                angle_deg: e.angle_deg,
            });
            let id = &u.monte_carlo.identifiability;
            st.crossing_angle_deg = Some(id.contour_angle_deg);
            for w in &id.warnings {
                if !warnings.contains(w) {
                    warnings.push(w.clone());
                }
            }
        }
        st.warnings = warnings;
        for (i, name) in s.calibrates.iter().take(2).enumerate() {
            st.rounds[i] = round_steps(&fit, name);
            st.precision_targets[i] = precision_target(&fit, name);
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
        let x = crate::outputs::additions_of(self.value(&slot.planner)?)
            .map_err(|e| self.note(format!("`{}`: {e}", slot.planner)))
            .ok()?
            .into_iter()
            .nth(slot.index)?
            .x;
        let round = match self.inp.expanded.info.get(&slot.planner) {
            Some(NodeInfo::Round { round, .. }) => *round,
            _ => 0,
        };
        Some((x, round))
    }
}

/// σ of `name` before each round that added points, and after the last
/// (from the fit output's `rounds` and `precision`).
fn round_steps(fit: &FitOutput, name: &str) -> Vec<RoundStep> {
    if fit.rounds.is_empty() {
        return Vec::new();
    }
    let mut out: Vec<RoundStep> = fit
        .rounds
        .iter()
        .filter(|r| r.added > 0)
        .map(|r| RoundStep {
            round: r.round,
            simulations: r.runs_before.unwrap_or(0),
            sigma: r.sigma_before.as_ref().and_then(|s| s.get(name).copied()),
            added: r.added,
            stop_reason: None,
        })
        .collect();
    let p = fit.parameters.get(name).and_then(|e| e.precision.as_ref());
    out.push(RoundStep {
        round: out.last().map(|r| r.round + 1).unwrap_or(1),
        simulations: p.map_or(0, |p| p.simulations),
        sigma: p.and_then(|p| p.achieved),
        added: 0,
        stop_reason: p.and_then(|p| p.stop_reason.clone()),
    });
    out
}

/// The precision target of `name`, when the stage has one.
fn precision_target(fit: &FitOutput, name: &str) -> Option<f64> {
    fit.parameters.get(name)?.precision.as_ref()?.target
}
