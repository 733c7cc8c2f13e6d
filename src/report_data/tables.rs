//! The report's plain-table sections: the fixed-point rounds and the
//! stage-coupling sensitivities (issue 19), from the plan's outputs of
//! `fixpoint` and `summary/coupling`.

use demflow_report::TableSection;
use serde_json::Value;

use super::ReportInputs;

fn output<'a>(inp: &'a ReportInputs, id: &str) -> Option<&'a Value> {
    inp.plan
        .get(id)
        .and_then(|n| n.output.as_ref())
        .map(|o| &o.value)
}

fn number(v: Option<f64>) -> String {
    match v {
        Some(x) if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) => format!("{x:.4e}"),
        Some(x) => format!("{}", (x * 1e4).round() / 1e4),
        None => "-".into(),
    }
}

/// The sections this campaign has (none without `fixed_point:`/`coupling:`).
pub fn tables(inp: &ReportInputs) -> Vec<TableSection> {
    let mut out = Vec::new();
    if let Some(fp) = &inp.expanded.fixed_point {
        out.push(fixed_point(inp, fp));
    }
    if inp.plan.get("summary/coupling").is_some() {
        out.push(coupling(output(inp, "summary/coupling")));
    }
    out
}

fn fixed_point(inp: &ReportInputs, fp: &crate::expand::FixedPointPlan) -> TableSection {
    let mut s = TableSection {
        id: "fixed-point".into(),
        title: "Fixed-point iteration of the stages".into(),
        ..Default::default()
    };
    let Some(r) = output(inp, crate::expand::FIXPOINT) else {
        s.summary = format!(
            "Not computed yet: up to {} rounds re-running {} until every provisional value moves by at most {}σ.",
            fp.max_rounds,
            fp.stages.join(", "),
            fp.tolerance
        );
        return s;
    };
    let r = match crate::outputs::FixedPointResult::from_value(r) {
        Ok(r) => r,
        Err(e) => {
            s.summary = format!("The fixed-point result cannot be read: {e}");
            return s;
        }
    };
    s.summary = r.stop_reason.clone();
    let names: Vec<String> = r
        .rounds
        .first()
        .map(|r| r.values.keys().cloned().collect())
        .unwrap_or_default();
    s.headers = std::iter::once("round".to_string())
        .chain(names.iter().cloned())
        .chain([
            "largest move of a provisional value after it".into(),
            "converged".into(),
        ])
        .collect();
    for r in &r.rounds {
        let mut row = vec![r.round.to_string()];
        if let Some(why) = &r.failed {
            // An abandoned round: no values; the reason fills the row.
            row.extend(names.iter().map(|_| "-".to_string()));
            row.push(format!("abandoned: {why}"));
            row.push("no".into());
            s.rows.push(row);
            continue;
        }
        for n in &names {
            let v = r.values.get(n);
            row.push(format!(
                "{} ± {}",
                number(v.map(|c| c.value)),
                number(v.map(|c| c.uncertainty))
            ));
        }
        let largest = r
            .moves
            .iter()
            .max_by(|a, b| a.sigmas.total_cmp(&b.sigmas))
            .map(|m| format!("{} {}σ", m.name, number(Some(m.sigmas))))
            .unwrap_or_else(|| "-".into());
        row.push(largest);
        row.push(if r.converged { "yes" } else { "no" }.into());
        s.rows.push(row);
    }
    s
}

fn coupling(v: Option<&Value>) -> TableSection {
    let mut s = TableSection {
        id: "coupling".into(),
        title: "Stage coupling: responses vs the provisional values they used".into(),
        headers: [
            "stage",
            "rig",
            "response",
            "provisional parameter",
            "∂response/∂parameter",
            "provisional",
            "calibrated",
            "response shift",
            "shift / target σ",
        ]
        .map(String::from)
        .to_vec(),
        ..Default::default()
    };
    let Some(v) = v else {
        s.summary = "Not computed yet: the sweep runs (couple/…) have not run.".into();
        return s;
    };
    let rows = match crate::outputs::CouplingSummary::from_value(v) {
        Ok(c) => c.rows,
        Err(e) => {
            s.summary = format!("The coupling summary cannot be read: {e}");
            return s;
        }
    };
    s.summary = "One-at-a-time sweeps at each stage's calibrated point: how far the provisional value of a later stage's parameter moved the stage's response (above ~1 target σ the stage leans on it as much as on its lab target).".into();
    for r in rows {
        s.rows.push(vec![
            r.stage,
            r.rig,
            r.response,
            r.parameter,
            number(r.sensitivity),
            number(Some(r.provisional)),
            number(r.calibrated),
            number(r.shift),
            number(r.shift_sigmas),
        ]);
    }
    s
}
