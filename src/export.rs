//! `demflow export`: a campaign's cached results as records people analyse
//! (pandas, a spreadsheet, another campaign), without running anything.
//!
//! [`collect`] reads a plan of every node (as the report does): each cached
//! simulation becomes a [`SimulationRecord`] (rig, material, settings, seed,
//! design variables, every parameter value it ran with, responses, cost),
//! each computed fit a [`FitRecord`] (its data, targets, parameters and
//! coefficients). [`write_csv`] writes the simulations in the `import`
//! engine's format (`src/engines.rs`): a campaign run with `--engine
//! import:FILE` on the exported file gets back exactly the responses it
//! exported, so the same campaign reproduces its parameter set bit for bit.
//!
//! Rules that keep the round trip exact:
//! - numbers are written in Rust's shortest round-trip form;
//! - a simulation that several nodes share (one key) is one row;
//! - every setting leaf, `preset` included, gets a `settings.<path>`
//!   column, so rows of one rig at two presets or containers stay apart;
//! - rows of one rig, material, settings and design point that differ
//!   (replicates, seeds of a precision round) carry a `seed` column value,
//!   which the import engine then matches; every other row leaves it empty
//!   and answers any seed, so the file also serves another campaign;
//! - what the import engine does not match on goes into `info.*` columns,
//!   which it ignores: node, stage, key, CPU seconds, the seed of unique
//!   rows, and the values of the parameters that are not design variables.
//!
//! Two rows the import engine could not tell apart (equal on everything it
//! matches, with different responses: the rounds of a fixed-point
//! iteration, which differ only in non-design parameters) are written and
//! reported as a warning.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;

use demflow_core::{NodeId, Plan};
use demflow_engine_api::{MaterialState, PARAMETERS, RESPONSES, SimOutput};
use serde::Serialize;
use serde_json::Value;

use crate::campaign::Campaign;
use crate::expand::{Expanded, NodeInfo};

/// One cached simulation.
#[derive(Debug, Clone, Serialize)]
pub struct SimulationRecord {
    /// The node that produced it (the first, when several share the key).
    pub node: NodeId,
    /// Other nodes with the same key (the same simulation).
    pub also: Vec<NodeId>,
    /// The stage instance (`friction`, `friction@1`, `verification`, …).
    pub stage: Option<String>,
    /// Canonical rig name.
    pub rig: String,
    /// Dry or moist.
    pub material: &'static str,
    /// The rig settings the campaign gave (the preset included).
    pub settings: Value,
    /// The seed it ran with.
    pub seed: u64,
    /// The stage's design variables at this run.
    pub design: BTreeMap<String, f64>,
    /// Every parameter value it ran with (design variables included).
    pub parameters: BTreeMap<String, f64>,
    /// What it measured.
    pub responses: BTreeMap<String, f64>,
    /// CPU seconds the run took (entries written before cost records
    /// existed have none).
    pub cpu_seconds: Option<f64>,
    /// Its cache key.
    pub key: String,
}

/// One computed fit.
#[derive(Debug, Clone, Serialize)]
pub struct FitRecord {
    /// The fit node.
    pub node: NodeId,
    /// The stage instance.
    pub stage: Option<String>,
    /// What it calibrates.
    pub calibrates: Vec<String>,
    /// Its data per response (`<rig>/<response>` → `[{x, y}]`), exactly as
    /// the fit read them.
    pub data: BTreeMap<String, Value>,
    /// Its lab targets per response (`{value, uncertainty}`).
    pub targets: BTreeMap<String, Value>,
    /// The fit's parameters (value, uncertainty, interval, R², …).
    pub parameters: BTreeMap<String, crate::outputs::Estimate>,
    /// The fitted models per response (coefficients, R², order).
    pub fits: Vec<crate::outputs::ResponseFit>,
}

/// What [`collect`] found.
#[derive(Debug, Clone, Serialize)]
pub struct Export {
    /// The campaign's name.
    pub campaign: String,
    /// Cached simulations, in graph order.
    pub simulations: Vec<SimulationRecord>,
    /// Computed fits, in graph order.
    pub fits: Vec<FitRecord>,
    /// Every settings leaf any simulation of the campaign gives (cached or
    /// not): the import engine wants a column for each one the campaign
    /// uses, even where no exported row fills it in.
    #[serde(skip)]
    pub setting_paths: BTreeSet<String>,
}

fn material_text(m: MaterialState) -> &'static str {
    match m {
        MaterialState::Dry => "dry",
        MaterialState::Moist => "moist",
    }
}

/// Whether `node` is selected by `targets` (none: everything): a target
/// names the node, a prefix of its id ending at a `/`, or its stage.
fn selected(targets: &[String], node: &str, stage: Option<&str>) -> bool {
    targets.is_empty()
        || targets.iter().any(|t| {
            node == t
                || node
                    .strip_prefix(t.as_str())
                    .is_some_and(|rest| rest.starts_with('/') || t.ends_with('/'))
                || stage == Some(t.as_str())
        })
}

/// The records of every cached simulation and computed fit in `plan` (a
/// plan of every node, see `report_data::plan_all`), restricted to
/// `targets` when given. Errors name the node whose cached output is not
/// what the evaluator writes.
pub fn collect(
    campaign: &Campaign,
    expanded: &Expanded,
    plan: &Plan,
    targets: &[String],
) -> Result<Export, String> {
    let mut simulations: Vec<SimulationRecord> = Vec::new();
    let mut by_key: BTreeMap<String, usize> = BTreeMap::new();
    let mut fits = Vec::new();
    for n in &plan.nodes {
        let (Some(out), Some(info)) = (n.output.as_ref(), expanded.info.get(&n.id)) else {
            continue;
        };
        if out.value.get(crate::upstream::INACTIVE).is_some()
            || !selected(targets, &n.id, n.stage.as_deref())
        {
            continue;
        }
        let resolved = n.resolved.as_ref();
        match info {
            NodeInfo::Sim {
                rig,
                settings,
                material,
                seed,
                design_point,
                ..
            } => {
                let key = out.key.as_str().to_string();
                if let Some(&i) = by_key.get(&key) {
                    simulations[i].also.push(n.id.clone());
                    continue;
                }
                let sim: SimOutput = serde_json::from_value(out.value.clone()).map_err(|e| {
                    format!("`{}`: the cached output is not a simulation's: {e}", n.id)
                })?;
                let parameters: BTreeMap<String, f64> = resolved
                    .into_iter()
                    .flatten()
                    .filter_map(|(k, v)| Some((k.strip_prefix("param:")?.to_string(), v.as_f64()?)))
                    .collect();
                // A slot's design point is its planner's choice, which the
                // run resolved into its parameters.
                let design = design_point
                    .iter()
                    .map(|(k, v)| (k.clone(), parameters.get(k).copied().unwrap_or(*v)))
                    .collect();
                let seed = resolved
                    .and_then(|r| r.get("seed"))
                    .and_then(Value::as_u64)
                    .unwrap_or(*seed);
                by_key.insert(key.clone(), simulations.len());
                simulations.push(SimulationRecord {
                    node: n.id.clone(),
                    also: Vec::new(),
                    stage: n.stage.clone(),
                    rig: rig.clone(),
                    material: material_text(*material),
                    settings: settings.clone(),
                    seed,
                    design,
                    parameters,
                    responses: sim.responses,
                    cpu_seconds: out.meta.cost.as_ref().map(|c| c.cpu_seconds),
                    key,
                });
            }
            NodeInfo::Fit { stage, .. } => {
                let fit = crate::outputs::FitOutput::from_value(&out.value)
                    .map_err(|e| format!("`{}`: {e}", n.id))?;
                let part = |prefix: &str| -> BTreeMap<String, Value> {
                    resolved
                        .into_iter()
                        .flatten()
                        .filter_map(|(k, v)| Some((k.strip_prefix(prefix)?.to_string(), v.clone())))
                        .collect()
                };
                fits.push(FitRecord {
                    node: n.id.clone(),
                    stage: n.stage.clone(),
                    calibrates: campaign.stages[*stage].calibrates.clone(),
                    data: part("data:"),
                    targets: part("target:"),
                    parameters: fit.parameters,
                    fits: fit.fits,
                });
            }
            _ => {}
        }
    }
    let mut setting_paths = BTreeSet::new();
    for info in expanded.info.values() {
        if let NodeInfo::Sim { settings, .. } = info {
            let mut leaves = BTreeMap::new();
            setting_leaves(settings, "", &mut leaves);
            setting_paths.extend(leaves.into_keys());
        }
    }
    Ok(Export {
        campaign: campaign.name.clone(),
        simulations,
        fits,
        setting_paths,
    })
}

/// Every `settings` leaf as `(dotted path, text)`, the text as the import
/// engine compares it (strings as they are, other values in JSON form).
fn setting_leaves(v: &Value, prefix: &str, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                setting_leaves(x, &p, out);
            }
        }
        Value::Null => {}
        Value::String(s) if !prefix.is_empty() => {
            out.insert(prefix.to_string(), s.clone());
        }
        other if !prefix.is_empty() => {
            out.insert(prefix.to_string(), other.to_string());
        }
        _ => {}
    }
}

/// What the import engine matches a row on, seed aside.
fn match_identity(s: &SimulationRecord) -> String {
    let mut leaves = BTreeMap::new();
    setting_leaves(&s.settings, "", &mut leaves);
    format!("{}|{}|{:?}|{:?}", s.rig, s.material, leaves, s.design)
}

/// Writes the simulations as an import-engine CSV (see the module docs);
/// returns warnings about rows the import engine could not tell apart.
pub fn write_csv(export: &Export, w: impl Write) -> Result<Vec<String>, String> {
    let sims = &export.simulations;
    // Which match identities hold rows that differ: those need the seed.
    let mut groups: BTreeMap<String, Vec<&SimulationRecord>> = BTreeMap::new();
    for s in sims {
        groups.entry(match_identity(s)).or_default().push(s);
    }
    let mut warnings = Vec::new();
    let mut needs_seed: BTreeSet<String> = BTreeSet::new();
    for (id, rows) in &groups {
        if rows.iter().any(|r| r.responses != rows[0].responses) {
            needs_seed.insert(id.clone());
            let mut seen: BTreeMap<u64, &SimulationRecord> = BTreeMap::new();
            for r in rows {
                if let Some(other) = seen.insert(r.seed, r)
                    && other.responses != r.responses
                {
                    warnings.push(format!(
                        "`{}` and `{}` ran rig {} at the same design point, settings, material and seed {} with different non-design parameters; the import engine matches neither (it does not match on them)",
                        other.node, r.node, r.rig, r.seed
                    ));
                }
            }
        }
    }
    let used_params: BTreeSet<&str> = sims
        .iter()
        .flat_map(|s| s.parameters.keys().map(String::as_str))
        .collect();
    let design_params: Vec<&str> = PARAMETERS
        .iter()
        .copied()
        .filter(|p| sims.iter().any(|s| s.design.contains_key(*p)))
        .collect();
    let info_params: Vec<&str> = PARAMETERS
        .iter()
        .copied()
        .filter(|p| used_params.contains(p))
        .collect();
    let responses: Vec<&str> = RESPONSES
        .iter()
        .map(|(r, _)| *r)
        .filter(|r| sims.iter().any(|s| s.responses.contains_key(*r)))
        .collect();
    if let Some(s) = sims
        .iter()
        .find(|s| s.responses.keys().any(|r| !responses.contains(&r.as_str())))
    {
        return Err(format!(
            "`{}` has a response that is not canonical, which the import format cannot hold: {:?}",
            s.node,
            s.responses.keys().collect::<Vec<_>>()
        ));
    }
    let mut leaves_of = Vec::new();
    let mut setting_cols = export.setting_paths.clone();
    for s in sims {
        let mut l = BTreeMap::new();
        setting_leaves(&s.settings, "", &mut l);
        setting_cols.extend(l.keys().cloned());
        leaves_of.push(l);
    }
    let mut out = csv::Writer::from_writer(w);
    let mut header: Vec<String> = vec!["rig".into(), "material".into(), "seed".into()];
    header.extend(design_params.iter().map(|p| p.to_string()));
    header.extend(responses.iter().map(|r| r.to_string()));
    header.extend(setting_cols.iter().map(|p| format!("settings.{p}")));
    header.extend(
        [
            "info.node",
            "info.stage",
            "info.seed",
            "info.cpu_seconds",
            "info.key",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    header.extend(info_params.iter().map(|p| format!("info.param.{p}")));
    let err = |e: csv::Error| format!("writing the CSV: {e}");
    out.write_record(&header).map_err(err)?;
    let num = |v: Option<f64>| v.map(|v| format!("{v:?}")).unwrap_or_default();
    for (s, leaves) in sims.iter().zip(&leaves_of) {
        let seeded = needs_seed.contains(&match_identity(s));
        let mut row: Vec<String> = vec![
            s.rig.clone(),
            s.material.to_string(),
            if seeded {
                s.seed.to_string()
            } else {
                String::new()
            },
        ];
        row.extend(design_params.iter().map(|p| num(s.design.get(*p).copied())));
        row.extend(responses.iter().map(|r| num(s.responses.get(*r).copied())));
        row.extend(
            setting_cols
                .iter()
                .map(|p| leaves.get(p).cloned().unwrap_or_default()),
        );
        let mut nodes = vec![s.node.clone()];
        nodes.extend(s.also.iter().cloned());
        row.extend([
            nodes.join(" "),
            s.stage.clone().unwrap_or_default(),
            s.seed.to_string(),
            num(s.cpu_seconds),
            s.key.clone(),
        ]);
        row.extend(
            info_params
                .iter()
                .map(|p| num(s.parameters.get(*p).copied())),
        );
        out.write_record(&row).map_err(err)?;
    }
    out.flush().map_err(|e| format!("writing the CSV: {e}"))?;
    Ok(warnings)
}
