//! What a campaign's nodes will cost: the engine's cost model
//! ([`Engine::estimate`]) per simulation and fill, refined by the cache's
//! own history (the CPU time recorded in the metadata of earlier runs of
//! the same rig, settings, material state, particle model and engine).
//!
//! A node's estimate is in CPU seconds on one thread; [`NodeCost::wall`]
//! gives its wall time on more threads. Lab, fit and summary nodes are
//! cheap (milliseconds to seconds) and estimated at 0.

use std::collections::{BTreeMap, HashMap};

use demflow_core::{Cache, NodeSpec};
use demflow_engine_api::{CostEstimate, Engine, FillSpec, MaterialState, ParamSet, ParticleModel};
use serde_json::{Value, json};

/// The estimate of one node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeCost {
    /// Estimated CPU seconds on one thread (the model × the history ratio).
    pub cpu_seconds: f64,
    /// The engine's model alone.
    pub model_cpu_seconds: f64,
    /// Earlier runs of the same rig and settings that refined it.
    pub history: Option<History>,
    /// Extra CPU fraction per extra thread.
    pub thread_overhead: f64,
}

impl NodeCost {
    /// Wall seconds on `threads` fully used threads.
    pub fn wall(&self, threads: usize) -> f64 {
        let t = threads.max(1) as f64;
        self.cpu_seconds * (1.0 + self.thread_overhead * (t - 1.0)) / t
    }
}

/// Recorded runs behind an estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct History {
    /// How many.
    pub runs: usize,
    /// Σ recorded CPU seconds (per thread-normalised) / Σ their model
    /// estimates: the factor applied to the model.
    pub ratio: f64,
    /// Whether the runs were of the same rig and settings (`false`: the
    /// machine factor over every recorded run, for a rig without its own).
    pub same_rig: bool,
}

/// Recorded runs (of any rig) a machine factor needs before it is applied:
/// one rig's ratio varies by ±30 % around the model (tests/cost_model.rs),
/// so a factor from fewer runs would mostly carry one rig's deviation.
pub const MACHINE_FACTOR_MIN_RUNS: usize = 3;

/// The engine's cost model plus the cache's history.
pub struct CostModel<'a> {
    engine: &'a dyn Engine,
    /// history key → (Σ recorded 1-thread CPU s, Σ model CPU s, runs).
    history: HashMap<String, (f64, f64, usize)>,
    /// The same over every recorded run: this machine's speed against the
    /// model's reference machine.
    machine: (f64, f64, usize),
    defaults: ParamSet,
}

/// Which of a node's inputs decide its cost (not its parameters, which
/// move it by design point, nor the seed or engine version).
fn history_key(kind: &str, inputs: &BTreeMap<String, Value>) -> Option<String> {
    if kind != "sim" && kind != "fill" {
        return None;
    }
    let pick = |k: &str| inputs.get(k).cloned().unwrap_or(Value::Null);
    let v = json!({
        "kind": kind, "rig": pick("rig"), "fill": pick("fill"), "settings": pick("settings"),
        "material": pick("material"), "particle": pick("particle"), "engine": pick("engine"),
    });
    demflow_core::canonical_json(&v, "").ok()
}

impl<'a> CostModel<'a> {
    /// The model without history. `defaults` fill in the parameters a
    /// node's estimate needs before their values are known (a later
    /// stage's calibrated density): the framework's provisional values.
    pub fn new(engine: &'a dyn Engine, defaults: ParamSet) -> CostModel<'a> {
        CostModel {
            engine,
            history: HashMap::new(),
            machine: (0.0, 0.0, 0),
            defaults,
        }
    }

    /// Adds the recorded cost of every simulation and fill entry in
    /// `cache` made by this engine. Entries without a cost record (made
    /// before demflow recorded costs) are skipped.
    pub fn with_history(mut self, cache: &Cache) -> CostModel<'a> {
        let Ok(keys) = cache.keys() else {
            return self;
        };
        for k in keys {
            let Ok(demflow_core::Lookup::Hit(entry)) = cache.lookup(&k) else {
                continue;
            };
            let m = &entry.meta;
            let (Some(cost), Some(hk)) = (&m.cost, history_key(&m.kind, &m.inputs)) else {
                continue;
            };
            if m.inputs.get("engine").and_then(Value::as_str) != Some(self.engine.name()) {
                continue;
            }
            let params = params_of(&m.resolved);
            let Some(est) = self.model(&m.kind, &m.inputs, &params) else {
                continue;
            };
            if !(est.cpu_seconds > 0.0 && cost.cpu_seconds > 0.0) {
                continue;
            }
            let one_thread =
                cost.cpu_seconds / (1.0 + overhead(&est) * cost.threads.saturating_sub(1) as f64);
            let h = self.history.entry(hk).or_insert((0.0, 0.0, 0));
            h.0 += one_thread;
            h.1 += est.cpu_seconds;
            h.2 += 1;
            self.machine.0 += one_thread;
            self.machine.1 += est.cpu_seconds;
            self.machine.2 += 1;
        }
        self
    }

    /// The engine's estimate for a node from its static inputs (`rig` or
    /// `fill`, `settings`, `material`, `particle`) and its parameters.
    pub fn model(
        &self,
        kind: &str,
        inputs: &BTreeMap<String, Value>,
        params: &ParamSet,
    ) -> Option<CostEstimate> {
        let state: MaterialState = serde_json::from_value(inputs.get("material")?.clone()).ok()?;
        let particle: ParticleModel =
            serde_json::from_value(inputs.get("particle")?.clone()).ok()?;
        let settings = inputs.get("settings")?;
        let mut p = self.defaults.clone();
        p.extend(params.iter().map(|(k, v)| (k.clone(), *v)));
        match kind {
            "sim" => {
                let rig = inputs.get("rig")?.as_str()?;
                self.engine.estimate(rig, settings, state, &p, &particle)
            }
            "fill" => {
                let fill = FillSpec {
                    name: inputs.get("fill")?.as_str()?.to_string(),
                    settings: settings.clone(),
                    parameters_used: Vec::new(),
                };
                self.engine.estimate_fill(&fill, state, &p, &particle)
            }
            _ => None,
        }
    }

    /// A node's estimate: the model scaled by the history of its rig and
    /// settings when there is one; `None` for cheap nodes and engines
    /// without a model.
    pub fn node(&self, spec: &NodeSpec, params: &ParamSet) -> Option<NodeCost> {
        let est = self.model(&spec.kind, &spec.inputs, params)?;
        let history = history_key(&spec.kind, &spec.inputs)
            .and_then(|k| self.history.get(&k))
            .filter(|h| h.1 > 0.0)
            .map(|h| History {
                runs: h.2,
                ratio: h.0 / h.1,
                same_rig: true,
            })
            .or_else(|| {
                let m = self.machine;
                (m.2 >= MACHINE_FACTOR_MIN_RUNS && m.1 > 0.0).then(|| History {
                    runs: m.2,
                    ratio: m.0 / m.1,
                    same_rig: false,
                })
            });
        Some(NodeCost {
            cpu_seconds: est.cpu_seconds * history.map_or(1.0, |h| h.ratio),
            model_cpu_seconds: est.cpu_seconds,
            history,
            thread_overhead: overhead(&est),
        })
    }
}

fn overhead(est: &CostEstimate) -> f64 {
    est.thread_overhead.max(0.0)
}

/// The parameter values of a simulation or fill node that are fixed
/// before anything runs (literature, provisional and design values); the
/// rest come from upstream nodes.
pub fn literal_params(info: &crate::expand::NodeInfo) -> ParamSet {
    use crate::expand::{NodeInfo, ParamRef};
    let refs = match info {
        NodeInfo::Sim { params, .. } | NodeInfo::Fill { params, .. } => params,
        _ => return ParamSet::new(),
    };
    refs.iter()
        .filter_map(|(k, r)| match r {
            ParamRef::Literal(v) => Some((k.clone(), *v)),
            _ => None,
        })
        .collect()
}

/// The `param:<name>` values of a resolved input map.
pub fn params_of(resolved: &BTreeMap<String, Value>) -> ParamSet {
    resolved
        .iter()
        .filter_map(|(k, v)| Some((k.strip_prefix("param:")?.to_string(), v.as_f64()?)))
        .collect()
}

/// `h:mm:ss` (or `m:ss`) for a duration in seconds.
pub fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    let (h, m, s) = (s / 3600, (s / 60) % 60, s % 60);
    if h > 0 {
        format!("{h}:{m:02}:{s:02}")
    } else {
        format!("{m}:{s:02}")
    }
}
