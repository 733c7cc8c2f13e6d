//! Raw YAML → validated [`Campaign`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use demflow_engine_api::{MaterialState, PARAMETERS, RIGS, response_unit};
use serde_saphyr::{Location, Spanned};

use super::schema::*;
use super::yaml_pos;
use super::*;

/// Read and validate a campaign file.
pub fn load(path: &Path) -> Result<Campaign, CampaignError> {
    let io = |source| CampaignError::Io {
        path: path.display().to_string(),
        source,
    };
    // Regular files only, size-limited: a path to /dev/zero or a FIFO must
    // not hang the loader.
    let bytes = demflow_lab::read_input_file(path).map_err(|e| match e {
        demflow_lab::InputFileError::Io(e) => io(e),
        other => io(std::io::Error::other(other.to_string())),
    })?;
    let text = String::from_utf8(bytes)
        .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
    parse_str(&text, path)
}

/// Parse and validate campaign text; `path` names the file in messages and
/// anchors relative paths.
pub fn parse_str(text: &str, path: &Path) -> Result<Campaign, CampaignError> {
    let file = path.display().to_string();
    let raw: RawCampaign = serde_saphyr::from_str(text).map_err(|err| {
        let loc = err.location();
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        // The deserializer names the line, not the field: find the field.
        let field = loc.and_then(|l| yaml_pos::field_at(text, l.span().offset() as usize));
        let message = match field {
            Some(f) if !f.is_empty() => format!("`{f}`: {err}"),
            _ => err.to_string(),
        };
        // The graphical renderer panics on columns past 65 535 and would
        // print a long line whole: cut such lines ourselves.
        let report = if yaml_pos::has_long_line(text, line, 2) {
            yaml_pos::snippet(text, line, column)
        } else {
            format!(
                "{:?}",
                serde_saphyr::miette::to_miette_report(&err, text, &file)
            )
        };
        CampaignError::Yaml {
            file: file.clone(),
            line,
            column,
            message,
            report,
        }
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let dir = if dir.as_os_str().is_empty() {
        std::path::PathBuf::from(".")
    } else {
        dir
    };
    super::particle::reject_rig_particle_settings(&file, text, &raw)?;
    Validator { file }.campaign(raw, path, dir)
}

/// Check a parameter value against its physical range, the one range of
/// the parameter table (`demflow_engine_api::params::TABLE`): a value that
/// passes here is accepted by every engine. The message says what is
/// expected.
pub fn check_parameter_value(name: &str, value: f64) -> Result<(), String> {
    demflow_engine_api::params::check(name, value)
}

/// Deep-merge `over` into `base` (objects merge key by key; anything else replaces).
pub(crate) fn merge_settings(
    base: &serde_json::Value,
    over: Option<&serde_json::Value>,
) -> serde_json::Value {
    match (base, over) {
        (_, None) => base.clone(),
        (serde_json::Value::Object(b), Some(serde_json::Value::Object(o))) => {
            let mut out = b.clone();
            for (k, v) in o {
                let merged = match out.get(k) {
                    Some(existing) => merge_settings(existing, Some(v)),
                    None => v.clone(),
                };
                out.insert(k.clone(), merged);
            }
            serde_json::Value::Object(out)
        }
        (_, Some(o)) => o.clone(),
    }
}

struct Validator {
    file: String,
}

impl Validator {
    fn origin(&self, loc: Option<&Location>, field: &str) -> Origin {
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        Origin {
            field: field.to_string(),
            line,
            column,
        }
    }

    fn err(
        &self,
        loc: Option<&Location>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> CampaignError {
        let (line, column) = loc.map(|l| (l.line(), l.column())).unwrap_or((0, 0));
        CampaignError::Invalid {
            file: self.file.clone(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }

    fn campaign(
        &self,
        raw: RawCampaign,
        path: &Path,
        dir: std::path::PathBuf,
    ) -> Result<Campaign, CampaignError> {
        if raw.campaign.trim().is_empty() || raw.campaign.contains(['/', '\\']) {
            return Err(self.err(
                None,
                "campaign",
                "expected a non-empty name without slashes",
            ));
        }
        let particle = super::particle::particle_model(&self.file, &raw.particle)?;

        // Lab tests.
        let mut lab = BTreeMap::new();
        for (name, spanned) in &raw.lab {
            check_name(name)
                .map_err(|m| self.err(Some(&spanned.referenced), format!("lab.{name}"), m))?;
            let test: demflow_lab::LabTest = serde_json::from_value(spanned.value.clone())
                .map_err(|e| {
                    self.err(
                        Some(&spanned.referenced),
                        format!("lab.{name}"),
                        format!("{e}"),
                    )
                })?;
            lab.insert(
                name.clone(),
                LabEntry {
                    name: name.clone(),
                    test,
                },
            );
        }

        // Stage names first: parameters refer to them.
        let mut stage_names = Vec::new();
        for s in &raw.stages {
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

        let mut parameters = BTreeMap::new();
        for (name, spanned) in &raw.parameters {
            let loc = Some(&spanned.referenced);
            let field = format!("parameters.{name}");
            if !PARAMETERS.contains(&name.as_str()) {
                return Err(self.err(
                    loc,
                    field,
                    format!(
                        "unknown parameter; canonical names: {}",
                        PARAMETERS.join(", ")
                    ),
                ));
            }
            let p = &spanned.value;
            let source = match (&p.literature, &p.lab, &p.stage, &p.provisional) {
                (Some(v), None, None, None) => Source::Literature(*v),
                (None, Some(r), None, None) => {
                    let (test, quantity) = self.lab_ref(r, &lab, loc, &format!("{field}.lab"))?;
                    Source::Lab { test, quantity }
                }
                (None, None, Some(stage), prov) => {
                    if !stage_names.contains(stage) {
                        return Err(self.err(
                            loc,
                            format!("{field}.stage"),
                            format!(
                                "unknown stage `{stage}` (stages: {})",
                                stage_names.join(", ")
                            ),
                        ));
                    }
                    Source::Stage {
                        stage: stage.clone(),
                        provisional: *prov,
                    }
                }
                (None, None, None, Some(v)) => Source::Provisional(*v),
                _ => {
                    return Err(self.err(loc, field, "give exactly one of `literature: VALUE`, `lab: TEST.QUANTITY`, `stage: NAME` (optionally with `provisional: VALUE`), or `provisional: VALUE`"));
                }
            };
            for v in [p.literature, p.provisional].into_iter().flatten() {
                check_parameter_value(name, v).map_err(|m| self.err(loc, field.clone(), m))?;
            }
            parameters.insert(
                name.clone(),
                Parameter {
                    name: name.clone(),
                    source,
                    note: p.note.clone(),
                },
            );
        }

        for rig in raw.rigs.keys() {
            if !RIGS.contains(&rig.as_str()) {
                return Err(self.err(
                    None,
                    format!("rigs.{rig}"),
                    format!("unknown rig; canonical names: {}", RIGS.join(", ")),
                ));
            }
        }

        let mut stages = Vec::new();
        for (index, s) in raw.stages.iter().enumerate() {
            stages.push(self.stage(index, s, &raw.rigs, &lab, &parameters)?);
        }
        // Every stage-sourced parameter must be calibrated by that stage.
        for p in parameters.values() {
            if let Source::Stage { stage, .. } = &p.source {
                let s = stages
                    .iter()
                    .find(|s| &s.name == stage)
                    .expect("checked above");
                if !s.calibrates.contains(&p.name) {
                    let loc = raw.parameters.get(&p.name).map(|s| &s.referenced);
                    return Err(self.err(
                        loc,
                        format!("parameters.{}.stage", p.name),
                        format!(
                            "stage `{stage}` does not calibrate `{}` (it calibrates {})",
                            p.name,
                            s.calibrates.join(", ")
                        ),
                    ));
                }
            }
        }

        let mut names = BTreeSet::new();
        let mut verification = Vec::new();
        for c in &raw.verification {
            verification.push(self.check(c, "verification", &raw.rigs, &lab, &mut names)?);
        }
        let mut validation = Vec::new();
        let mut vnames = BTreeSet::new();
        for c in &raw.validation {
            validation.push(self.check(c, "validation", &raw.rigs, &lab, &mut vnames)?);
        }
        let mut sensitivity = Vec::new();
        let mut snames = BTreeSet::new();
        for c in &raw.sensitivity {
            let loc = Some(&c.referenced);
            let c = &c.value;
            let field = format!("sensitivity.{}", c.name);
            check_name(&c.name).map_err(|m| self.err(loc, format!("{field}.name"), m))?;
            if !snames.insert(c.name.clone()) {
                return Err(self.err(loc, field, "duplicate sensitivity name"));
            }
            self.rig_response(&c.rig, &c.response, loc, &field)?;
            if c.vary.is_empty() {
                return Err(self.err(
                    loc,
                    format!("{field}.vary"),
                    "list at least one parameter with its values",
                ));
            }
            for (p, values) in &c.vary {
                for v in values {
                    check_parameter_value(p, *v)
                        .map_err(|m| self.err(loc, format!("{field}.vary.{p}"), m))?;
                }
                if values.is_empty() {
                    return Err(self.err(
                        loc,
                        format!("{field}.vary.{p}"),
                        "give at least one value",
                    ));
                }
            }
            sensitivity.push(Sensitivity {
                origin: self.origin(loc, &field),
                name: c.name.clone(),
                rig: c.rig.clone(),
                response: c.response.clone(),
                material: c.material.unwrap_or(MaterialState::Dry),
                settings: merge_settings(
                    raw.rigs.get(&c.rig).unwrap_or(&serde_json::Value::Null),
                    c.settings.as_ref(),
                ),
                vary: c.vary.clone(),
            });
        }

        Ok(Campaign {
            name: raw.campaign,
            path: path.to_path_buf(),
            dir,
            engine: raw.engine.unwrap_or_else(|| "embedded".into()),
            seed: raw.seed.unwrap_or(10007),
            particle,
            lab,
            parameters,
            rigs: raw.rigs,
            stages,
            verification,
            sensitivity,
            validation,
            fixed_point: super::fixed_point::fixed_point(&self.file, raw.fixed_point.as_ref())?,
            coupling: super::fixed_point::coupling(&self.file, raw.coupling.as_ref())?,
        })
    }

    fn lab_ref(
        &self,
        r: &str,
        lab: &BTreeMap<String, LabEntry>,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<(String, String), CampaignError> {
        let Some((test, quantity)) = r.split_once('.') else {
            return Err(self.err(
                loc,
                field,
                format!("`{r}`: expected TEST.QUANTITY, e.g. drop_pp.e"),
            ));
        };
        if !lab.contains_key(test) {
            let known: Vec<_> = lab.keys().cloned().collect();
            return Err(self.err(
                loc,
                field,
                format!(
                    "unknown lab test `{test}` (lab tests: {})",
                    known.join(", ")
                ),
            ));
        }
        Ok((test.to_string(), quantity.to_string()))
    }

    fn target(
        &self,
        t: &RawTarget,
        lab: &BTreeMap<String, LabEntry>,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<Target, CampaignError> {
        let source = match (&t.lab, t.value) {
            (Some(r), None) => {
                let (test, quantity) = self.lab_ref(r, lab, loc, &format!("{field}.lab"))?;
                TargetSource::Lab { test, quantity }
            }
            (None, Some(v)) if v.is_finite() => TargetSource::Value(v),
            (None, Some(v)) => {
                return Err(self.err(
                    loc,
                    format!("{field}.value"),
                    format!("{v}: a target must be a finite number"),
                ));
            }
            _ => {
                return Err(self.err(
                    loc,
                    field,
                    "give exactly one of `lab: TEST.QUANTITY` or `value: NUMBER`",
                ));
            }
        };
        if let Some(u) = t.uncertainty
            && !(u.is_finite() && u >= 0.0)
        {
            return Err(self.err(
                loc,
                format!("{field}.uncertainty"),
                format!("{u}: expected a standard uncertainty >= 0"),
            ));
        }
        Ok(Target {
            source,
            uncertainty: t.uncertainty,
        })
    }

    fn rig_response(
        &self,
        rig: &str,
        response: &str,
        loc: Option<&Location>,
        field: &str,
    ) -> Result<(), CampaignError> {
        if !RIGS.contains(&rig) {
            return Err(self.err(
                loc,
                format!("{field}.rig"),
                format!("unknown rig `{rig}`; canonical names: {}", RIGS.join(", ")),
            ));
        }
        if response_unit(response).is_none() {
            let known: Vec<_> = demflow_engine_api::RESPONSES
                .iter()
                .map(|(n, _)| *n)
                .collect();
            return Err(self.err(
                loc,
                format!("{field}.response"),
                format!(
                    "unknown response `{response}`; canonical names: {}",
                    known.join(", ")
                ),
            ));
        }
        Ok(())
    }

    fn stage(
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
        };
        stage.precision = self.stage_precision(s, &stage, loc, &field)?;
        Ok(stage)
    }

    /// `precision` + `budget` of a stage: goals only on calibrated
    /// parameters, positive, and a budget that holds the initial design.
    fn stage_precision(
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

    fn check(
        &self,
        spanned: &Spanned<RawCheck>,
        section: &str,
        rigs: &BTreeMap<String, serde_json::Value>,
        lab: &BTreeMap<String, LabEntry>,
        names: &mut BTreeSet<String>,
    ) -> Result<Check, CampaignError> {
        let loc = Some(&spanned.referenced);
        let c = &spanned.value;
        let field = format!("{section}.{}", c.name);
        check_name(&c.name).map_err(|m| self.err(loc, format!("{field}.name"), m))?;
        if !names.insert(c.name.clone()) {
            return Err(self.err(loc, field, format!("duplicate {section} name")));
        }
        self.rig_response(&c.rig, &c.response, loc, &field)?;
        let target = match &c.target {
            Some(t) => Some(self.target(t, lab, loc, &format!("{field}.target"))?),
            None => None,
        };
        for (p, v) in &c.set {
            check_parameter_value(p, *v)
                .map_err(|m| self.err(loc, format!("{field}.set.{p}"), m))?;
        }
        Ok(Check {
            origin: self.origin(loc, &field),
            name: c.name.clone(),
            rig: c.rig.clone(),
            response: c.response.clone(),
            material: c.material.unwrap_or(MaterialState::Dry),
            settings: merge_settings(
                rigs.get(&c.rig).unwrap_or(&serde_json::Value::Null),
                c.settings.as_ref(),
            ),
            target,
            set: c.set.clone(),
        })
    }
}

/// Names become node-id segments: keep them to a safe alphabet.
fn check_name(name: &str) -> Result<(), String> {
    if !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        Ok(())
    } else {
        Err(format!(
            "`{name}`: names may use only letters, digits, `_` and `-`"
        ))
    }
}
