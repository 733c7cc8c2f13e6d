//! The fixed-point nodes' computations (`fixpoint/<k>` planners and the
//! `fixpoint` result; the graph is built in `src/expand/fixed_point.rs`),
//! and the stage-coupling summary (`src/expand/coupling.rs`).
//!
//! A planner's output: `{round, run, converged, moves[{name, used, value,
//! sigma, sigmas, moved}], reason}`; `run` opens its round's gate. The
//! result: `{converged, rounds_run, final_round, failed_round, max_rounds,
//! tolerance, stop_reason, rounds[{round, values{p: {value, uncertainty}},
//! moves, failed?}], parameters{p: the final fit's entry + fixed_point},
//! fits{stage: final fit output}}`. A round one of whose fits has no
//! solution is abandoned (`failed`: why): the iteration stops there, not
//! converged, and `final_round` (the last complete round) gives the values.

use std::collections::BTreeMap;

use demflow_core::{CachedOutput, NodeError, NodeId};
use demflow_fit::fixed_point::{Decision, decide};
use serde_json::{Value, json};

use crate::outputs::{
    Calibrated, CouplingRow as CouplingOutputRow, CouplingSummary, finite, FitOutput, FixedPointDecision, FixedPointEntry, FixedPointResult, FixedPointRound,
    RoundValue,
};
use crate::upstream::{INACTIVE, ROUND_FAILED, param_value, upstream_value};
use crate::numbers::short;
use crate::expand::{CouplingRow, FIXPOINT, FixedPointCheck, FixedPointStage};

fn typed(fit: &Value, node: &str) -> Result<FitOutput, NodeError> {
    FitOutput::from_value(fit).map_err(|e| NodeError::new(format!("`{node}`: {e}")))
}

fn is_inactive(v: &Value) -> bool {
    v.get(INACTIVE) == Some(&Value::Bool(true))
}

/// Whether a gate (a fixed-point planner's output) opens its round.
/// An inactive planner (of a round after one that did not run) or an
/// unreadable one opens nothing.
pub fn gate_open(planner: &Value) -> bool {
    FixedPointDecision::from_value(planner).is_ok_and(|d| d.run)
}

/// `(value, uncertainty)` of `p` in a fit output.
fn calibrated(fit: &Value, node: &str, p: &str) -> Result<(f64, f64), NodeError> {
    let fit = typed(fit, node)?;
    let e = fit
        .parameters
        .get(p)
        .ok_or_else(|| NodeError::new(format!("`{node}` did not calibrate `{p}`")))?;
    match e.uncertainty {
        Some(u) => Ok((e.value, u)),
        None => Err(NodeError::new(format!(
            "`{node}`: `{p}` has no value with a standard uncertainty; the fixed-point tolerance is measured in it"
        ))),
    }
}

/// The resolved components of a planner: per check, the value used and
/// the value and uncertainty calibrated.
pub fn resolve_checks(
    checks: &[FixedPointCheck],
    upstream: &BTreeMap<NodeId, &CachedOutput>,
    out: &mut BTreeMap<String, Value>,
) -> Result<(), NodeError> {
    for ch in checks {
        let used = param_value(&ch.used, &ch.name, upstream)?;
        let (v, u) = calibrated(upstream_value(upstream, &ch.value)?, &ch.value, &ch.name)?;
        out.insert(
            format!("check:{}", ch.name),
            json!({ "used": used, "value": v, "uncertainty": u }),
        );
    }
    Ok(())
}

fn decision(resolved: &BTreeMap<String, Value>, tolerance: f64) -> Result<Decision, NodeError> {
    let values: Vec<(String, f64, f64, f64)> = resolved
        .iter()
        .filter_map(|(k, v)| {
            let name = k.strip_prefix("check:")?;
            let f = |key: &str| v[key].as_f64().unwrap_or(f64::NAN);
            Some((name.to_string(), f("used"), f("value"), f("uncertainty")))
        })
        .collect();
    decide(&values, tolerance).map_err(NodeError::new)
}

fn describe_moves(d: &Decision) -> String {
    d.moves
        .iter()
        .map(|m| {
            format!(
                "{} {} → {} ± {} ({:.2}σ)",
                m.name,
                short(m.used),
                short(m.value),
                short(m.sigma),
                m.sigmas
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// `fixpoint/<k>`: run round k unless every value round k−1 used is within
/// `tolerance` σ of what it calibrated.
pub fn evaluate_round(
    round: usize,
    resolved: &BTreeMap<String, Value>,
    tolerance: f64,
) -> Result<Value, NodeError> {
    let d = decision(resolved, tolerance)?;
    let before = if round == 1 {
        "the first calibration".to_string()
    } else {
        format!("round {}", round - 1)
    };
    let reason = if d.converged {
        format!(
            "not needed: every value {before} used is within {tolerance}σ of what it calibrated ({})",
            describe_moves(&d)
        )
    } else {
        format!(
            "runs: {before} used values more than {tolerance}σ from what it calibrated ({})",
            describe_moves(&d)
        )
    };
    let decision = FixedPointDecision {
        round,
        run: !d.converged,
        converged: d.converged,
        moves: d.moves,
        reason,
    };
    serde_json::to_value(decision)
        .map_err(|e| NodeError::new(format!("internal: fixed-point planner: {e}")))
}

/// `fixpoint`: every round's values, the final fits and whether the
/// iteration converged (the comparison after the last round that ran).
pub fn evaluate_result(
    stages: &[FixedPointStage],
    planners: &[NodeId],
    checks: &[FixedPointCheck],
    tolerance: f64,
    upstream: &BTreeMap<NodeId, &CachedOutput>,
) -> Result<Value, NodeError> {
    let max_rounds = planners.len();
    // Round r ran when its planner opened it (round 0 always runs).
    let mut rounds_run = 0;
    for (k, p) in planners.iter().enumerate() {
        if gate_open(upstream_value(upstream, p)?) {
            rounds_run = k + 1;
        }
    }
    let mut rounds = Vec::new();
    // A round one of whose fits had no solution (`ROUND_FAILED`): it is
    // listed with its reason, and the values are the round's before it.
    let mut failed: Option<(usize, String)> = None;
    for r in 0..=rounds_run {
        if let Some(reason) = stages
            .iter()
            .find_map(|s| upstream_value(upstream, &s.fits[r]).ok()?.get(ROUND_FAILED))
        {
            let reason = reason.as_str().unwrap_or("no reason given").to_string();
            rounds.push(FixedPointRound {
                round: r,
                values: BTreeMap::new(),
                converged: false,
                moves: Vec::new(),
                failed: Some(reason.clone()),
            });
            failed = Some((r, reason));
            break;
        }
        let mut values = BTreeMap::new();
        for s in stages {
            let fit = upstream_value(upstream, &s.fits[r])?;
            if is_inactive(fit) {
                return Err(NodeError::new(format!(
                    "internal: `{}` inactive in a round that ran",
                    s.fits[r]
                )));
            }
            for p in &s.calibrates {
                let (value, uncertainty) = calibrated(fit, &s.fits[r], p)?;
                values.insert(p.clone(), Calibrated { value, uncertainty });
            }
        }
        // The comparison after round r: planner r+1, or for the last
        // possible round this node's own.
        let (converged, moves) = match planners.get(r) {
            Some(p) => {
                let d = FixedPointDecision::from_value(upstream_value(upstream, p)?)
                    .map_err(|e| NodeError::new(format!("`{p}`: {e}")))?;
                (d.converged, d.moves)
            }
            None => {
                let mut resolved = BTreeMap::new();
                resolve_checks(checks, upstream, &mut resolved)?;
                let d = decision(&resolved, tolerance)?;
                (d.converged, d.moves)
            }
        };
        rounds.push(FixedPointRound {
            round: r,
            values,
            converged,
            moves,
            failed: None,
        });
    }
    // The last round whose every fit has a solution: its values stand.
    let complete = match &failed {
        // Round 0 is never gated: its failures stop the campaign instead.
        Some((r, _)) => r.checked_sub(1).ok_or_else(|| {
            NodeError::new("internal: the first calibration marked as a failed round")
        })?,
        None => rounds_run,
    };
    let last = &rounds[complete];
    let converged = failed.is_none() && last.converged;
    let stop_reason = if let Some((r, reason)) = &failed {
        format!(
            "not converged: round {r} could not be completed ({reason}); the values are round {complete}'s, which used values more than {tolerance}σ from what it calibrated"
        )
    } else if converged && rounds_run == 0 {
        format!(
            "converged without re-running: every provisional value is within {tolerance}σ of its calibrated value"
        )
    } else if converged {
        format!(
            "converged after round {rounds_run}: every value it used is within {tolerance}σ of what it calibrated"
        )
    } else {
        // Not converged means the last round ran after an earlier one.
        let prev = &rounds[rounds.len().saturating_sub(2)];
        let values: Vec<String> = last
            .values
            .iter()
            .map(|(p, v)| format!("{p} {} → {}", value_text(prev.values.get(p)), value_text(Some(v))))
            .collect();
        format!(
            "not converged in {max_rounds} rounds (rounds {} → {rounds_run}: {})",
            rounds_run - 1,
            values.join(", ")
        )
    };
    let mut parameters = BTreeMap::new();
    let mut fits = BTreeMap::new();
    for s in stages {
        let mut fit = typed(upstream_value(upstream, &s.fits[complete])?, &s.fits[complete])?;
        for p in &s.calibrates {
            let history = rounds[..=complete]
                .iter()
                .map(|r| RoundValue {
                    round: r.round,
                    value: r.values.get(p).map(|c| c.value),
                    uncertainty: r.values.get(p).map(|c| c.uncertainty),
                })
                .collect();
            if let Some(e) = fit.parameters.get_mut(p) {
                e.fixed_point = Some(FixedPointEntry {
                    rounds: history,
                    converged,
                    final_round: complete,
                });
                parameters.insert(p.clone(), e.clone());
            }
        }
        if !converged {
            fit.warnings.push(format!("fixed point {stop_reason}"));
        }
        fits.insert(s.name.clone(), fit);
    }
    FixedPointResult {
        converged,
        rounds_run,
        final_round: complete,
        failed_round: failed.as_ref().map(|(r, _)| *r),
        max_rounds,
        tolerance,
        stop_reason,
        rounds,
        parameters,
        fits,
    }
    .to_value()
}

fn value_text(v: Option<&Calibrated>) -> String {
    match v {
        Some(c) => format!("{} ± {}", short(c.value), short(c.uncertainty)),
        None => "-".into(),
    }
}

/// The fit whose values the parameter set holds for `stage`: inside a
/// computed fixed-point result its final complete round's, else the
/// stage's own `fit/<stage>` (its warnings and quality go with its values).
/// `None` when neither is computed (or, for a failed or inactive fit,
/// holds no fit).
pub fn final_fit<'v>(
    output_of: impl Fn(&str) -> Option<&'v Value>,
    stage: &str,
) -> Option<FitOutput> {
    match output_of(FIXPOINT).and_then(|r| FixedPointResult::from_value(r).ok()) {
        Some(mut r) => r.fits.remove(stage),
        None => output_of(&format!("fit/{stage}")).and_then(|v| FitOutput::from_value(v).ok()),
    }
}

/// The fit output a parameter's entry in `params` comes from: the stage's
/// own fit, or inside the fixed-point result the final round's.
pub fn stage_fit(node: &str, output: &Value, stage: &str) -> Result<FitOutput, NodeError> {
    if node == FIXPOINT {
        FixedPointResult::from_value(output)
            .map_err(|e| NodeError::new(format!("`{node}`: {e}")))?
            .fits
            .remove(stage)
            .ok_or_else(|| NodeError::new(format!("`{node}` holds no final fit of stage `{stage}`")))
    } else {
        typed(output, node)
    }
}

/// Whether a planned node is an inactive slot or a node of a round that
/// did not run (its output is `{"inactive": true}`).
pub fn planned_inactive(n: &demflow_core::PlannedNode) -> bool {
    n.output.as_ref().is_some_and(|o| is_inactive(&o.value))
}

/// `fixed_point` of `plan --json` (and, with the result, of `params
/// --json`): the rounds that may run, each with its status (`pending`:
/// decided after the runs before it; `runs`; `not needed`; `failed`: a
/// fit of the round had no solution; `not run: a round before it
/// failed`), the values
/// it compared, its simulations, and the result once computed.
pub fn plan_view(fp: &crate::expand::FixedPointPlan, plan: &demflow_core::Plan) -> Value {
    let mut rounds = Vec::new();
    for k in 1..=fp.max_rounds {
        let planner = plan.get(&format!("{FIXPOINT}/{k}"));
        let decided = planner.and_then(|n| n.output.as_ref()).map(|o| &o.value);
        let suffix = format!("@{k}");
        // The reason a fit of this round had no solution, once computed.
        let failure = plan
            .nodes
            .iter()
            .filter(|n| n.stage.as_deref().is_some_and(|s| s.ends_with(&suffix)))
            .find_map(|n| n.output.as_ref()?.value.get(ROUND_FAILED).cloned());
        // Once a round is abandoned no later round runs, whatever its
        // planner (inactive, so "not needed" by its own output) says.
        let after_failure = rounds.iter().any(|r: &Value| {
            r["status"] == "failed" || r["status"] == "not run: a round before it failed"
        });
        let status = match decided {
            _ if after_failure => "not run: a round before it failed",
            None => "pending",
            Some(v) if v.get(ROUND_FAILED).is_some() => "not run: a round before it failed",
            Some(v) if gate_open(v) && failure.is_some() => "failed",
            Some(v) if gate_open(v) => "runs",
            Some(_) => "not needed",
        };
        // A round after an abandoned one inherits that round's failure
        // (its nodes are inactive with the reason): it names the round
        // instead of repeating the error, which the abandoned round shows.
        let reason = if status == "not run: a round before it failed" {
            let first = rounds
                .iter()
                .find(|r| r["status"] == "failed")
                .and_then(|r| r["round"].as_u64());
            Some(json!(match first {
                Some(f) => format!("round {f} was abandoned (its reason is on its line)"),
                None => "an earlier round was abandoned".to_string(),
            }))
        } else {
            failure.or_else(|| decided.and_then(|v| v.get(ROUND_FAILED).or(v.get("reason")).cloned()))
        };
        let sims: Vec<&demflow_core::PlannedNode> = plan
            .nodes
            .iter()
            .filter(|n| n.kind == "sim" && n.stage.as_deref().is_some_and(|s| s.ends_with(&suffix)))
            .collect();
        let definite = |n: &&&demflow_core::PlannedNode| n.key.is_some() && !planned_inactive(n);
        rounds.push(json!({
            "round": k,
            "status": status,
            "reason": reason
                .unwrap_or_else(|| json!(if k == 1 { "decided once the first calibration is computed" } else { "decided after the round before it" })),
            "moves": decided.and_then(|v| v.get("moves")).cloned(),
            "simulations": sims.len(),
            "to_run": sims.iter().filter(definite).filter(|n| n.will_run).count(),
            "pending": sims.iter().filter(|n| n.key.is_none()).count(),
        }));
    }
    let result = plan
        .get(FIXPOINT)
        .and_then(|n| n.output.as_ref())
        .map(|o| match FixedPointResult::from_value(&o.value) {
            Ok(r) => serde_json::to_value(r.summary()).unwrap_or(Value::Null),
            Err(e) => json!({ "error": e }),
        });
    json!({
        "max_rounds": fp.max_rounds,
        "tolerance": fp.tolerance,
        "stages": fp.stages,
        "feedback": fp.feedback.iter().map(|(s, p)| json!({ "stage": s, "parameter": p })).collect::<Vec<_>>(),
        "simulations_per_round": fp.simulations_per_round,
        "rounds": rounds,
        "result": result,
    })
}

/// `summary/coupling`: per row the finite-difference sensitivity
/// ∂response/∂p, and the response shift the provisional value caused,
/// S·(calibrated − provisional), also in units of the target's standard
/// uncertainty (above ~1 the stage's result leans on the provisional value
/// as much as on its lab target: a fixed-point iteration is worth its cost).
pub fn evaluate_coupling(
    rows: &[CouplingRow],
    resolved: &BTreeMap<String, Value>,
) -> Result<Value, NodeError> {
    let mut out = Vec::new();
    for r in rows {
        let key = format!("row:{}/{}/{}/{}", r.stage, r.rig, r.response, r.parameter);
        let v = resolved
            .get(&key)
            .ok_or_else(|| NodeError::new(format!("internal: `{key}` not resolved")))?;
        let y: Vec<f64> = v["responses"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_f64)
            .collect();
        let (x0, x1) = (r.runs[0].1, r.runs[1].1);
        let (Some(&y0), Some(&y1)) = (y.first(), y.get(1)) else {
            return Err(NodeError::new(format!(
                "internal: `{key}` lacks its two responses"
            )));
        };
        let sensitivity = (y1 - y0) / (x1 - x0);
        let calibrated = v["calibrated"].as_f64().unwrap_or(f64::NAN);
        let shift = sensitivity * (calibrated - r.provisional);
        let tu = v["target_uncertainty"].as_f64().unwrap_or(f64::NAN);
        out.push(CouplingOutputRow {
            stage: r.stage.clone(),
            rig: r.rig.clone(),
            response: r.response.clone(),
            parameter: r.parameter.clone(),
            values: [x0, x1],
            responses: [y0, y1],
            runs: [r.runs[0].0.clone(), r.runs[1].0.clone()],
            sensitivity: finite(sensitivity),
            provisional: r.provisional,
            calibrated: finite(calibrated),
            shift: finite(shift),
            target_uncertainty: finite(tu),
            shift_sigmas: if tu > 0.0 { finite(shift.abs() / tu) } else { None },
        });
    }
    crate::outputs::to_value(
        &CouplingSummary {
            section: "coupling".into(),
            rows: out,
        },
        "coupling summary",
    )
}
