//! Campaign → build-graph nodes.
//!
//! Node ids (stable, human-readable):
//!
//! | id | kind | cost | what |
//! | --- | --- | --- | --- |
//! | `lab/<test>` | `lab` | cheap | one lab test entry processed by demflow-lab |
//! | `fill/<group>/<fill>[-moist][/<point>]` | `fill` | expensive | a shared fill state (engine `fill_for`); group = stage name, or `final` for every run at the calibrated values; `/<point>` only when the fill depends on the run's design point or override |
//! | `sim/<stage>/<rig>/p<i>[.r<k>]` | `sim` | expensive | one rig run at design point i (1-based), replicate k |
//! | `fit/<stage>` | `fit` | cheap | both fit orders, the solve and its uncertainty |
//! | `round/<stage>/<k>` | `round` | cheap | round k's planner of a stage with precision targets: the points it adds, or why it stops |
//! | `sim/<stage>/<rig>/k<k>.<j>`, `fill/<stage>/<fill>/k<k>.<j>` | `sim`, `fill` | expensive, or cheap when inactive | point j of round k, at the planner's point and seed; inactive when the planner leaves it unused |
//! | `verify/<name>`, `valid/<name>` | `sim` | expensive | a rig run at the calibrated values |
//! | `sens/<name>/baseline`, `sens/<name>/<param>=<v>` | `sim` | expensive | one-at-a-time runs |
//! | `summary/verification` etc. | `summary` | cheap | response vs target / % deviation tables |
//! | `params` | `params` | cheap | the final calibrated parameter set |
//!
//! A simulation's static inputs are its rig, settings, engine name and
//! version, seed, particle model, material state and the names of its design
//! variables; its *resolved* inputs are exactly the values of the parameters
//! the engine says the rig uses (`param:<name>`), picked out of literature
//! values, lab outputs, earlier fit outputs, the design point or provisional
//! values. So a sensitivity run at `mu_pp_s = 0.1` is keyed by every other
//! calibrated value but not by the friction stage's `mu_pp_s`.

use std::collections::{BTreeMap, BTreeSet};

use demflow_core::{NodeId, NodeSpec};
use demflow_engine_api::{Engine, FillSpec, MaterialState};

use crate::campaign::{Campaign, CampaignError, Stage};

mod checks;
mod coupling;
mod fixed_point;
mod nodes;
mod params;
mod stages;
#[cfg(test)]
mod tests;

pub use coupling::CouplingRow;
pub use fixed_point::{FIXPOINT, FixedPointCheck, FixedPointPlan, FixedPointStage};

/// Where a node takes one parameter value from.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamRef {
    /// A fixed number (literature, provisional, design point, override).
    Literal(f64),
    /// `quantities[quantity].value` of a lab node's output.
    Lab {
        /// Lab node id.
        node: NodeId,
        /// Quantity name.
        quantity: String,
    },
    /// `parameters[name].value` of a fit node's output.
    Fit {
        /// Fit node id.
        node: NodeId,
        /// Parameter name.
        name: String,
    },
    /// Design variable `var` of the point a round planner chose for a slot.
    Slot {
        /// The slot.
        slot: SlotRef,
        /// Index of the design variable (the stage's `calibrates` order).
        var: usize,
    },
}

/// A slot of a sequential-design round: the `index`-th addition of the
/// round planner `planner`. The planner may leave it unused; the slot's
/// nodes are then inactive (see `docs/ARCHITECTURE.md`, "Rounds").
#[derive(Debug, Clone, PartialEq)]
pub struct SlotRef {
    /// Round planner node (`round/<stage>/<k>`).
    pub planner: NodeId,
    /// 0-based position in the planner's `additions`.
    pub index: usize,
}

impl ParamRef {
    fn dep(&self) -> Option<&NodeId> {
        match self {
            ParamRef::Literal(_) => None,
            ParamRef::Lab { node, .. } | ParamRef::Fit { node, .. } => Some(node),
            ParamRef::Slot { slot, .. } => Some(&slot.planner),
        }
    }
}

/// A reference to a target value.
#[derive(Debug, Clone, PartialEq)]
pub enum TargetRef {
    /// A literal value with its standard uncertainty.
    Literal {
        /// Value.
        value: f64,
        /// Standard uncertainty.
        uncertainty: f64,
    },
    /// A lab quantity (value and its combined uncertainty, unless overridden).
    Lab {
        /// Lab node id.
        node: NodeId,
        /// Quantity name.
        quantity: String,
        /// Uncertainty override.
        uncertainty: Option<f64>,
    },
}

/// One simulation run of a fit: where it sits in the design.
#[derive(Debug, Clone)]
pub struct FitRun {
    /// Sim node.
    pub node: NodeId,
    /// Design point values (for a slot: unused, the point comes from its planner).
    pub x: Vec<f64>,
    /// For a run of a sequential-design round: its slot.
    pub slot: Option<SlotRef>,
}

/// One compared run in a summary node.
#[derive(Debug, Clone)]
pub struct SummaryEntry {
    /// Row name (`bulk_small`, `mu_pp_s=0.1`...).
    pub name: String,
    /// Group (the verification/sensitivity/validation entry name).
    pub group: String,
    /// Sim node.
    pub node: NodeId,
    /// Response name.
    pub response: String,
    /// Target, for verification and validation.
    pub target: Option<TargetRef>,
    /// For sensitivity: the baseline node to compute % deviation against.
    pub baseline: Option<NodeId>,
}

/// What the evaluator needs to know about a node beyond its [`NodeSpec`].
#[derive(Debug, Clone)]
pub enum NodeInfo {
    /// `lab/<test>`.
    Lab {
        /// Lab entry name.
        test: String,
        /// The bytes of its files, read once: their hashes are the node's
        /// `file:` key components and the node is processed from them.
        input: std::sync::Arc<demflow_lab::LabInput>,
    },
    /// A fill state.
    Fill {
        /// The fill.
        fill: FillSpec,
        /// Parameter sources.
        params: BTreeMap<String, ParamRef>,
        /// Material state.
        material: MaterialState,
        /// Seed (for a slot: from its planner).
        seed: u64,
        /// For a fill of a round's slot: the slot.
        slot: Option<SlotRef>,
    },
    /// A simulation.
    Sim {
        /// Rig.
        rig: String,
        /// Effective settings.
        settings: serde_json::Value,
        /// Material state.
        material: MaterialState,
        /// Seed.
        seed: u64,
        /// Design-variable values of this run (import matching).
        design_point: BTreeMap<String, f64>,
        /// Parameter sources (exactly the engine's `parameters_used`, plus overrides).
        params: BTreeMap<String, ParamRef>,
        /// The fill it starts from.
        fill: Option<NodeId>,
        /// Responses the campaign reads from it.
        responses: Vec<String>,
        /// For a run of a sequential-design round: its slot (design point and
        /// seed come from the planner; inactive when the planner leaves it unused).
        slot: Option<SlotRef>,
    },
    /// `round/<stage>/<k>`: the planner of round k of a sequential design.
    Round {
        /// Stage index.
        stage: usize,
        /// Round number, 1-based.
        round: usize,
        /// Slots of this round (points it may add).
        slots: usize,
        /// Runs so far per response (initial design and earlier rounds' slots).
        runs: Vec<Vec<FitRun>>,
        /// Target per response.
        targets: Vec<TargetRef>,
    },
    /// `fit/<stage>`, and a multi-fidelity stage's `fit/<stage>/design`.
    Fit {
        /// Stage index.
        stage: usize,
        /// Runs per response index: (response index → runs). Runs of a rig
        /// serve every response of that rig.
        runs: Vec<Vec<FitRun>>,
        /// Target per response.
        targets: Vec<TargetRef>,
        /// Which fit of the stage this is.
        part: FitPart,
    },
    /// `summary/<section>`.
    Summary {
        /// Section name.
        section: String,
        /// Rows.
        entries: Vec<SummaryEntry>,
    },
    /// `fixpoint/<k>`: whether fixed-point round k runs (cheap).
    FixedPointRound {
        /// Round number, 1-based.
        round: usize,
        /// The values earlier stages used, compared with what the round
        /// before produced.
        checks: Vec<FixedPointCheck>,
    },
    /// `fixpoint`: every round's values, whether the iteration converged,
    /// and the final fits (what every run at the calibrated values uses).
    FixedPointResult {
        /// The coupled stages with their fit of each round (0 = the first calibration).
        stages: Vec<FixedPointStage>,
        /// `fixpoint/<k>` for k = 1..=max_rounds.
        planners: Vec<NodeId>,
        /// The comparison after the last possible round.
        checks: Vec<FixedPointCheck>,
    },
    /// `summary/coupling`: each stage's sensitivity to its provisional values.
    Coupling {
        /// One row per stage, rig response and provisional parameter.
        rows: Vec<CouplingRow>,
    },
    /// `params`.
    Params {
        /// Final source of every declared parameter.
        params: BTreeMap<String, ParamRef>,
    },
}

/// Which fit of a stage a fit node computes.
#[derive(Debug, Clone)]
pub enum FitPart {
    /// The stage's only fit.
    Whole,
    /// A multi-fidelity stage's fit of its cheap design
    /// (`fit/<stage>/design`): solves it and places the first correction
    /// run there (its output's `additions`, read as a slot).
    Design,
    /// The cheap design's curve corrected by the expensive runs so far:
    /// the stage's result (`fit/<stage>`), or, while runs remain,
    /// `fit/<stage>/c<k>` after k runs, which places the next one at its
    /// corrected solution.
    Corrected {
        /// The correction runs so far per response (as `runs`), each a
        /// slot of the fit before it.
        correction: Vec<Vec<FitRun>>,
        /// Whether this fit places the next correction run.
        places_next: bool,
    },
}

/// Per-stage simulation counts (Table 5.1).
#[derive(Debug, Clone, serde::Serialize)]
pub struct StageCount {
    /// Stage name.
    pub name: String,
    /// Declared simulations.
    pub simulations: usize,
    /// Recommended minimum.
    pub minimum: usize,
    /// Most simulations: the initial design plus every round (= `simulations`
    /// without precision targets).
    pub max_simulations: usize,
    /// Slots per round of a sequential design (empty without).
    pub rounds: Vec<usize>,
    /// A multi-fidelity stage's two presets and run counts.
    pub fidelity: Option<FidelityCount>,
}

/// The two fidelities of a multi-fidelity stage, as `plan` shows them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FidelityCount {
    /// Preset of the design.
    pub design: String,
    /// Simulations of the design.
    pub design_simulations: usize,
    /// Preset of the correction runs.
    pub correct: String,
    /// Correction runs (every rig at each correction point).
    pub correct_simulations: usize,
    /// Their node ids (`sim/<stage>/<rig>/c<j>`).
    pub correct_nodes: Vec<NodeId>,
}

/// The expanded campaign.
pub struct Expanded {
    /// Nodes for demflow-core.
    pub nodes: Vec<NodeSpec>,
    /// Evaluator side table.
    pub info: BTreeMap<NodeId, NodeInfo>,
    /// Per-stage counts.
    pub stages: Vec<StageCount>,
    /// Warnings (fewer simulations than the minimum, unused overrides...).
    pub warnings: Vec<String>,
    /// Nodes that run only when a planner opens their round: node →
    /// `fixpoint/<k>` (see `docs/ARCHITECTURE.md`, "Rounds").
    pub gates: BTreeMap<NodeId, NodeId>,
    /// The fixed-point iteration, when the campaign asks for one and some
    /// stage used a provisional value.
    pub fixed_point: Option<FixedPointPlan>,
}

/// The seed of replicate `r` (0-based): the campaign seed itself for the
/// first, a hash-derived one for the others (deterministic, decorrelated).
pub fn replicate_seed(base: u64, r: u32) -> u64 {
    if r == 0 {
        return base;
    }
    let mut h = blake3::Hasher::new();
    h.update(b"demflow-replicate-seed");
    h.update(&base.to_le_bytes());
    h.update(&r.to_le_bytes());
    u64::from_le_bytes(h.finalize().as_bytes()[..8].try_into().expect("8 bytes"))
}

fn fmt_value(v: f64) -> String {
    // Shortest round-trip form keeps ids readable (`mu_pp_s=0.1`).
    let s = format!("{v}");
    s.replace('+', "")
}

fn invalid(c: &Campaign, field: impl Into<String>, message: impl Into<String>) -> CampaignError {
    CampaignError::Invalid {
        file: c.path.display().to_string(),
        line: 0,
        column: 0,
        field: field.into(),
        message: message.into(),
    }
}

/// Fill group of every run at the calibrated values (verification,
/// sensitivity, validation): equal fills are one node across sections.
const FINAL_GROUP: &str = "final";

/// Where a context takes stage-calibrated values from.
#[derive(Clone, Copy)]
enum Context {
    /// Inside stage i: stages before i give fit outputs, the rest provisional
    /// values (in fixed-point round k ≥ 1: round k−1's fit outputs).
    Stage(usize),
    /// After calibration: every stage gives its fit output.
    Final,
    /// At stage i's calibrated point: stage i and the stages before it
    /// give fit outputs, later stages provisional values (coupling sweeps).
    Calibrated(usize),
}

struct Expander<'a> {
    c: &'a Campaign,
    engine: &'a dyn Engine,
    nodes: Vec<NodeSpec>,
    info: BTreeMap<NodeId, NodeInfo>,
    warnings: Vec<String>,
    /// Dedup of fill nodes within a group: (group, fill name, settings, material, seed, sources) → id.
    fills: Vec<FillEntry>,
    /// The slot whose nodes are being expanded: design variables resolve
    /// from its planner, and its fill is its own (seeded by the planner).
    slot: Option<(SlotRef, Vec<String>)>,
    /// The fixed-point round being expanded (0: the first calibration).
    round: usize,
    /// Stages re-run by the fixed-point iteration (empty without one).
    coupled: BTreeSet<usize>,
    /// Node → the fixed-point planner that opens its round.
    gates: BTreeMap<NodeId, NodeId>,
}

/// (group, fill name, settings, material, seed, parameter sources, node id).
type FillEntry = (
    String,
    String,
    serde_json::Value,
    MaterialState,
    u64,
    BTreeMap<String, ParamRef>,
    NodeId,
);

/// Expand a validated campaign with the chosen engine.
pub fn expand(c: &Campaign, engine: &dyn Engine) -> Result<Expanded, CampaignError> {
    crate::campaign::check_engine(c, engine)?;
    let mut x = Expander {
        c,
        engine,
        nodes: Vec::new(),
        info: BTreeMap::new(),
        warnings: Vec::new(),
        fills: Vec::new(),
        slot: None,
        round: 0,
        coupled: BTreeSet::new(),
        gates: BTreeMap::new(),
    };
    x.check_stage_order()?;
    x.lab_nodes()?;
    let mut counts = Vec::new();
    for stage in &c.stages {
        x.stage(stage)?;
        let count = StageCount {
            name: stage.name.clone(),
            simulations: stage.planned_simulations(),
            minimum: stage.minimum_simulations(),
            max_simulations: stage.max_simulations(),
            rounds: stage.rounds(),
            fidelity: stage.fidelity.as_ref().map(|f| FidelityCount {
                design: f.design.clone(),
                design_simulations: stage.declared_simulations(),
                correct: f.correct.clone(),
                correct_simulations: stage.correction_simulations(),
                correct_nodes: correction_ids(stage),
            }),
        };
        if count.simulations < count.minimum {
            x.warnings.push(format!(
                "stage `{}` declares {} simulations, fewer than the recommended minimum of {} (framework Table 5.1)",
                count.name, count.simulations, count.minimum
            ));
        }
        counts.push(count);
    }
    let fixed_point = match c.fixed_point {
        Some(fp) => x.fixed_point(fp)?,
        None => None,
    };
    x.checks()?;
    if let Some(cp) = c.coupling {
        x.coupling(cp)?;
    }
    x.params_node();
    Ok(Expanded {
        nodes: x.nodes,
        info: x.info,
        stages: counts,
        warnings: x.warnings,
        gates: x.gates,
        fixed_point,
    })
}

impl<'a> Expander<'a> {
    fn engine_inputs(&self, inputs: &mut BTreeMap<String, serde_json::Value>) {
        inputs.insert("engine".into(), self.engine.name().into());
        inputs.insert("engine_version".into(), self.engine.version().into());
        self.particle_input(inputs);
    }

    /// The particle model as a static key input. Every node but the lab
    /// nodes (which read only lab files) carries it, so two campaigns that
    /// differ only in the particle model share no simulation, fill, fit,
    /// summary or parameter set: calibrated values hold for one model only.
    /// The id segment of stage `s` in the round being expanded: its name,
    /// or `<name>@<k>` in fixed-point round k.
    fn instance(&self, s: &Stage) -> String {
        if self.round == 0 {
            s.name.clone()
        } else {
            format!("{}@{}", s.name, self.round)
        }
    }

    /// The fit node of stage `t` in fixed-point round `round` (stages the
    /// iteration does not re-run have only their first fit).
    fn fit_id(&self, t: usize, round: usize) -> NodeId {
        let name = &self.c.stages[t].name;
        if round > 0 && self.coupled.contains(&t) {
            format!("fit/{name}@{round}")
        } else {
            format!("fit/{name}")
        }
    }

    /// Where runs at the calibrated values take stage `t`'s values from:
    /// its fit, or the fixed-point result when the iteration re-runs it.
    fn final_fit(&self, t: usize) -> NodeId {
        if self.coupled.contains(&t) {
            FIXPOINT.to_string()
        } else {
            format!("fit/{}", self.c.stages[t].name)
        }
    }

    fn particle_input(&self, inputs: &mut BTreeMap<String, serde_json::Value>) {
        inputs.insert(
            "particle".into(),
            serde_json::to_value(&self.c.particle).expect("particle serialises"),
        );
    }
}

/// The id segment of a stage's `ri`-th distinct rig (`split_pipe`, or
/// `split_pipe.2` when the rig appears with other settings too) and the
/// responses the stage reads from it.
fn rig_segment(
    s: &Stage,
    rigs: &[(String, serde_json::Value)],
    ri: usize,
) -> (String, Vec<String>) {
    let (rig, settings) = &rigs[ri];
    let multi_settings = rigs.iter().filter(|(r, _)| r == rig).count() > 1;
    let seg = if multi_settings {
        format!("{rig}.{}", ri + 1)
    } else {
        rig.clone()
    };
    let responses = s
        .responses
        .iter()
        .filter(|r| &r.rig == rig && &r.settings == settings)
        .map(|r| r.response.clone())
        .collect();
    (seg, responses)
}

/// The correction runs' ids of a multi-fidelity stage (first calibration).
fn correction_ids(s: &Stage) -> Vec<NodeId> {
    let Some(f) = &s.fidelity else {
        return Vec::new();
    };
    let rigs: Vec<(String, serde_json::Value)> = s
        .rigs()
        .into_iter()
        .map(|(r, v)| (r.to_string(), v.clone()))
        .collect();
    (1..=f.points)
        .flat_map(|j| {
            (0..rigs.len())
                .map(|ri| format!("sim/{}/{}/c{j}", s.name, rig_segment(s, &rigs, ri).0))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Per-variable min and max of a design.
pub fn bounds(points: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let dims = points.first().map(|p| p.len()).unwrap_or(0);
    let lo = (0..dims)
        .map(|d| points.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min))
        .collect();
    let hi = (0..dims)
        .map(|d| {
            points
                .iter()
                .map(|p| p[d])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    (lo, hi)
}

fn dedup(it: impl Iterator<Item = NodeId>) -> Vec<NodeId> {
    let mut seen = BTreeSet::new();
    it.filter(|d| seen.insert(d.clone())).collect()
}

/// A campaign-relative path with forward slashes (stable across platforms).
pub fn display_rel(p: &std::path::Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

/// Node ids selected by a `run`/`plan` target: a stage name (its fit node),
/// `verification`/`sensitivity`/`validation`/`coupling` (their summary), `lab` (every
/// lab node), `params`, or a node id.
pub fn select_targets(
    c: &Campaign,
    nodes: &[NodeSpec],
    targets: &[String],
) -> Result<Vec<NodeId>, String> {
    if targets.is_empty() {
        return Ok(nodes.iter().map(|n| n.id.clone()).collect());
    }
    let mut out = Vec::new();
    for t in targets {
        if c.stage(t).is_some() {
            out.push(format!("fit/{t}"));
        } else if matches!(
            t.as_str(),
            "verification" | "sensitivity" | "validation" | "coupling"
        ) {
            let id = format!("summary/{t}");
            if !nodes.iter().any(|n| n.id == id) {
                return Err(format!("target `{t}`: the campaign declares no {t} runs"));
            }
            out.push(id);
        } else if t == "lab" {
            out.extend(
                nodes
                    .iter()
                    .filter(|n| n.kind == "lab")
                    .map(|n| n.id.clone()),
            );
        } else if nodes.iter().any(|n| &n.id == t) {
            out.push(t.clone());
        } else {
            let stages: Vec<_> = c.stages.iter().map(|s| s.name.as_str()).collect();
            return Err(format!(
                "unknown target `{t}`: expected a stage ({}), verification, sensitivity, validation, coupling, lab, params, or a node id (see `demflow graph`)",
                stages.join(", ")
            ));
        }
    }
    Ok(out)
}
