//! `stages:`: names, calibrated parameters, fit model, design, responses, precision.

use std::collections::BTreeMap;

use demflow_engine_api::{MaterialState, PARAMETERS};
use serde_saphyr::{Location, Spanned};

use crate::campaign::schema::*;
use crate::campaign::*;

use super::{Validator, check_name, check_parameter_value, merge_settings};

impl Validator {
    /// The stage names, unique and node-id safe (parameters refer to them).
    pub(super) fn stage_names(
        &self,
        raw: &[Spanned<RawStage>],
    ) -> Result<Vec<String>, CampaignError> {
        let mut stage_names = Vec::new();
        for s in raw {
            if stage_names.contains(&s.value.name) {
                return Err(self.err(
                    Some(&s.referenced),
                    format!("stages.{}", s.value.name),
                    "duplicate stage name",
                ));
            }
            check_name(&s.value.name).map_err(|m| {
                self.err(
                    Some(&s.referenced),
                    format!("stages.{}.name", s.value.name),
                    m,
                )
            })?;
            stage_names.push(s.value.name.clone());
        }

        Ok(stage_names)
    }

    pub(super) fn stage(
        &self,
        index: usize,
        spanned: &Spanned<RawStage>,
        rigs: &BTreeMap<String, serde_json::Value>,
        lab: &BTreeMap<String, LabEntry>,
        parameters: &BTreeMap<String, Parameter>,
    ) -> Result<Stage, CampaignError> {
        let loc = Some(&spanned.referenced);
        let s = &spanned.value;
        let field = format!("stages.{}", s.name);
        if s.calibrates.is_empty() || s.calibrates.len() > 2 {
            return Err(self.err(
                loc,
                format!("{field}.calibrates"),
                "a stage calibrates one parameter (polynomial fit) or two (response surface)",
            ));
        }
        for p in &s.calibrates {
            if !PARAMETERS.contains(&p.as_str()) {
                return Err(self.err(
                    loc,
                    format!("{field}.calibrates"),
                    format!(
                        "unknown parameter `{p}`; canonical names: {}",
                        PARAMETERS.join(", ")
                    ),
                ));
            }
            match parameters.get(p).map(|p| &p.source) {
                Some(Source::Stage { stage, .. }) if *stage == s.name => {}
                Some(other) => {
                    return Err(self.err(loc, format!("{field}.calibrates"), format!("`{p}` is declared with source {other:?}; declare it as `{p}: {{stage: {}}}`", s.name)));
                }
                None => {
                    return Err(self.err(
                        loc,
                        format!("{field}.calibrates"),
                        format!(
                            "`{p}` is not declared under `parameters`; add `{p}: {{stage: {}}}`",
                            s.name
                        ),
                    ));
                }
            }
        }
        let dims = s.calibrates.len();
        let fit = match (s.fit.order, s.fit.surface, dims) {
            (Some(o @ (1 | 2)), None, 1) => FitModel::Poly { order: o },
            (None, Some(2), 2) => FitModel::Surface,
            (Some(_), None, 2) | (None, Some(_), 1) => {
                return Err(self.err(
                    loc,
                    format!("{field}.fit"),
                    "one design variable takes `order: 1|2`, two take `surface: 2`",
                ));
            }
            _ => return Err(self.err(
                loc,
                format!("{field}.fit"),
                "expected `order: 1` or `order: 2` (one variable) or `surface: 2` (two variables)",
            )),
        };
        let d = &s.design;
        let points: Vec<Vec<f64>> = match (&d.levels, &d.points, &d.ccd) {
            (Some(levels), None, None) => {
                if dims != 1 {
                    return Err(self.err(
                        loc,
                        format!("{field}.design.levels"),
                        "levels need exactly one design variable; use `points` or `ccd` for two",
                    ));
                }
                levels.iter().map(|v| vec![*v]).collect()
            }
            (None, Some(points), None) => points.clone(),
            (None, None, Some(ccd)) => {
                if dims != 2 {
                    return Err(self.err(
                        loc,
                        format!("{field}.design.ccd"),
                        "a central composite design needs two design variables",
                    ));
                }
                if (0..2).any(|i| {
                    ccd.lower[i] >= ccd.upper[i]
                        || !ccd.lower[i].is_finite()
                        || !ccd.upper[i].is_finite()
                }) {
                    return Err(self.err(
                        loc,
                        format!("{field}.design.ccd"),
                        "expected lower < upper for both variables",
                    ));
                }
                demflow_fit::central_composite(ccd.lower, ccd.upper, ccd.round)
                    .into_iter()
                    .map(|p| p.to_vec())
                    .collect()
            }
            _ => {
                return Err(self.err(
                    loc,
                    format!("{field}.design"),
                    "give exactly one of `levels`, `points`, `ccd`",
                ));
            }
        };
        for (i, p) in points.iter().enumerate() {
            if p.len() != dims {
                return Err(self.err(
                    loc,
                    format!("{field}.design.points[{i}]"),
                    format!(
                        "has {} values; expected one per design variable ({})",
                        p.len(),
                        s.calibrates.join(", ")
                    ),
                ));
            }
            for (name, v) in s.calibrates.iter().zip(p) {
                check_parameter_value(name, *v)
                    .map_err(|m| self.err(loc, format!("{field}.design.points[{i}].{name}"), m))?;
            }
        }
        let mut seen: Vec<&Vec<f64>> = Vec::new();
        for p in &points {
            if seen.contains(&p) {
                return Err(self.err(
                    loc,
                    format!("{field}.design"),
                    format!("point {p:?} is listed twice; use `replicates: k` to repeat points"),
                ));
            }
            seen.push(p);
        }
        let needed = match fit {
            FitModel::Poly { order } => order + 1,
            FitModel::Surface => 6,
        };
        if points.len() < needed {
            return Err(self.err(
                loc,
                format!("{field}.design"),
                format!(
                    "{} design points cannot determine the fit ({} coefficients); add points",
                    points.len(),
                    needed
                ),
            ));
        }
        let replicates = s.replicates.unwrap_or(1);
        if replicates == 0 {
            return Err(self.err(loc, format!("{field}.replicates"), "expected at least 1"));
        }
        if s.responses.is_empty() {
            return Err(self.err(
                loc,
                format!("{field}.responses"),
                "a stage needs at least one response with a target",
            ));
        }
        if fit == FitModel::Surface && s.responses.len() != 2 {
            return Err(self.err(
                loc,
                format!("{field}.responses"),
                "a two-variable stage needs exactly two responses (two equations for two unknowns)",
            ));
        }
        if matches!(fit, FitModel::Poly { .. }) && s.responses.len() != 1 {
            return Err(self.err(
                loc,
                format!("{field}.responses"),
                "a one-variable stage is solved from exactly one response",
            ));
        }
        let mut responses = Vec::new();
        for (i, r) in s.responses.iter().enumerate() {
            let rf = format!("{field}.responses[{i}]");
            self.rig_response(&r.rig, &r.response, loc, &rf)?;
            let target = self.target(&r.target, lab, loc, &format!("{rf}.target"))?;
            let settings = merge_settings(
                rigs.get(&r.rig).unwrap_or(&serde_json::Value::Null),
                r.settings.as_ref(),
            );
            responses.push(Response {
                origin: self.origin(loc, &rf),
                rig: r.rig.clone(),
                response: r.response.clone(),
                settings,
                target,
            });
        }
        let mut stage = Stage {
            name: s.name.clone(),
            index,
            calibrates: s.calibrates.clone(),
            material: s.material.unwrap_or(MaterialState::Dry),
            points,
            replicates,
            responses,
            fit,
            precision: None,
            fidelity: None,
        };
        stage.precision = self.stage_precision(s, &stage, loc, &field)?;
        stage.fidelity = self.stage_fidelity(s, &mut stage, loc, &field)?;
        Ok(stage)
    }

    /// `fidelity` of a stage: two different presets, 1..=MAX_CORRECTION_POINTS
    /// correction points (each runs every rig of the stage). The design's
    /// response settings get `preset: <design>` here, so every later step
    /// (keys, costs, the engine check) sees the preset each run uses.
    pub(super) fn stage_fidelity(
        &self,
        s: &RawStage,
        stage: &mut Stage,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<Option<StageFidelity>, CampaignError> {
        let Some(f) = &s.fidelity else {
            return Ok(None);
        };
        let ff = format!("{field}.fidelity");
        if stage.precision.is_some() {
            return Err(self.err(
                loc,
                ff,
                "`fidelity` and `precision` cannot be combined yet: a sequential design would add cheap runs after the correction runs were placed; choose one",
            ));
        }
        for (name, v) in [("design", &f.design), ("correct", &f.correct)] {
            if v.trim().is_empty() {
                return Err(self.err(
                    loc,
                    format!("{ff}.{name}"),
                    "expected the name of a preset of the stage's rig (e.g. quick, full)",
                ));
            }
        }
        if f.design == f.correct {
            return Err(self.err(
                loc,
                format!("{ff}.correct"),
                format!(
                    "the correction runs at the design's own preset `{}`; a multi-fidelity stage needs two different presets (design: the cheap one, correct: the expensive one)",
                    f.design
                ),
            ));
        }
        let points = f.points as usize;
        if !(1..=MAX_CORRECTION_POINTS).contains(&points) {
            return Err(self.err(
                loc,
                format!("{ff}.points"),
                format!(
                    "{points}: expected 1 to {MAX_CORRECTION_POINTS} correction runs (1: an offset; 2 or more: an offset and, when the runs determine it, a scale)"
                ),
            ));
        }
        if let Some(v) = f.scatter
            && !(v.is_finite() && v > 0.0)
        {
            return Err(self.err(
                loc,
                format!("{ff}.scatter"),
                format!(
                    "{v}: expected the seed scatter of one `{}` run (a standard deviation > 0, in the response's unit)",
                    f.correct
                ),
            ));
        }
        let with_preset = |settings: &serde_json::Value, preset: &str| {
            merge_settings(settings, Some(&serde_json::json!({ "preset": preset })))
        };
        let correct_settings = stage
            .responses
            .iter()
            .map(|r| with_preset(&r.settings, &f.correct))
            .collect();
        for r in &mut stage.responses {
            r.settings = with_preset(&r.settings, &f.design);
        }
        Ok(Some(StageFidelity {
            origin: self.origin(loc, &ff),
            design: f.design.clone(),
            correct: f.correct.clone(),
            points,
            scatter: f.scatter,
            correct_settings,
        }))
    }

    /// `precision` + `budget` of a stage: goals only on calibrated
    /// parameters, positive, and a budget that holds the initial design.
    pub(super) fn stage_precision(
        &self,
        s: &RawStage,
        stage: &Stage,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<Option<StagePrecision>, CampaignError> {
        use demflow_fit::sequential::Goal;
        let (goals, budget) = match (&s.precision, &s.budget) {
            (None, None) => return Ok(None),
            (Some(_), None) => {
                return Err(self.err(
                    loc,
                    format!("{field}.budget"),
                    "a precision target needs a simulation budget: add `budget: {simulations: N}` (the most simulations the stage may run, initial design included)",
                ));
            }
            (None, Some(_)) => {
                return Err(self.err(
                    loc,
                    format!("{field}.budget"),
                    "a budget only bounds the rounds of a sequential design: add `precision: {PARAMETER: SIGMA}` or remove `budget`",
                ));
            }
            (Some(g), Some(b)) => (g, b),
        };
        let mut out = vec![None; stage.calibrates.len()];
        for (p, g) in goals {
            let Some(k) = stage.calibrates.iter().position(|c| c == p) else {
                return Err(self.err(
                    loc,
                    format!("{field}.precision.{p}"),
                    format!(
                        "stage `{}` does not calibrate `{p}` (it calibrates {}); a precision target applies to a calibrated parameter",
                        stage.name,
                        stage.calibrates.join(", ")
                    ),
                ));
            };
            let goal = match g {
                RawGoal::Absolute(v) if v.is_finite() && *v > 0.0 => Goal::Absolute(*v),
                RawGoal::Text(t) => {
                    match t.trim().strip_suffix('%').map(|n| n.trim().parse::<f64>()) {
                        Some(Ok(v)) if v.is_finite() && v > 0.0 && v < 100.0 => {
                            Goal::Relative(v / 100.0)
                        }
                        _ => {
                            return Err(self.err(
                            loc,
                            format!("{field}.precision.{p}"),
                            format!("`{t}`: expected a standard uncertainty > 0 (e.g. 5000) or a percentage of the value between 0 and 100 (e.g. 10%)"),
                        ));
                        }
                    }
                }
                RawGoal::Absolute(v) => {
                    return Err(self.err(
                        loc,
                        format!("{field}.precision.{p}"),
                        format!("{v}: expected a standard uncertainty > 0"),
                    ));
                }
            };
            out[k] = Some(goal);
        }
        if out.iter().all(Option::is_none) {
            return Err(self.err(
                loc,
                format!("{field}.precision"),
                "give a target for at least one calibrated parameter",
            ));
        }
        let declared = stage.declared_simulations();
        let budget_n = budget.simulations as usize;
        if budget_n < declared {
            return Err(self.err(
                loc,
                format!("{field}.budget.simulations"),
                format!(
                    "a budget of {budget_n} simulations is smaller than the initial design ({declared} simulations: {} points × {} rigs × {} replicates); raise the budget to at least {declared} or shrink the design",
                    stage.points.len(),
                    stage.rigs().len(),
                    stage.replicates
                ),
            ));
        }
        let batch = budget.batch.map(|b| b as usize).unwrap_or(DEFAULT_BATCH);
        if batch == 0 {
            return Err(self.err(
                loc,
                format!("{field}.budget.batch"),
                "expected at least 1 simulation per round",
            ));
        }
        Ok(Some(StagePrecision {
            goals: out,
            budget: budget_n,
            batch,
        }))
    }
}
