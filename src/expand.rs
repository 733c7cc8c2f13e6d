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

use demflow_core::{Cost, NodeId, NodeSpec};
use demflow_engine_api::{Engine, FillSpec, MaterialState};

use crate::campaign::{Campaign, CampaignError, FitModel, Source, Stage, TargetSource};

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
    /// `fit/<stage>`.
    Fit {
        /// Stage index.
        stage: usize,
        /// Runs per response index: (response index → runs). Runs of a rig
        /// serve every response of that rig.
        runs: Vec<Vec<FitRun>>,
        /// Target per response.
        targets: Vec<TargetRef>,
    },
    /// `summary/<section>`.
    Summary {
        /// Section name.
        section: String,
        /// Rows.
        entries: Vec<SummaryEntry>,
    },
    /// `params`.
    Params {
        /// Final source of every declared parameter.
        params: BTreeMap<String, ParamRef>,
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
    /// Inside stage i: stages before i give fit outputs, the rest provisional values.
    Stage(usize),
    /// After calibration: every stage gives its fit output.
    Final,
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
    };
    x.check_stage_order()?;
    x.lab_nodes()?;
    let mut counts = Vec::new();
    for stage in &c.stages {
        x.stage(stage)?;
        let count = StageCount {
            name: stage.name.clone(),
            simulations: stage.declared_simulations(),
            minimum: stage.minimum_simulations(),
            max_simulations: stage.max_simulations(),
            rounds: stage.rounds(),
        };
        if count.simulations < count.minimum {
            x.warnings.push(format!(
                "stage `{}` declares {} simulations, fewer than the recommended minimum of {} (framework Table 5.1)",
                count.name, count.simulations, count.minimum
            ));
        }
        counts.push(count);
    }
    x.checks()?;
    x.params_node();
    Ok(Expanded {
        nodes: x.nodes,
        info: x.info,
        stages: counts,
        warnings: x.warnings,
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
    fn particle_input(&self, inputs: &mut BTreeMap<String, serde_json::Value>) {
        inputs.insert(
            "particle".into(),
            serde_json::to_value(&self.c.particle).expect("particle serialises"),
        );
    }

    /// Parameters a stage's rigs use that are calibrated by other stages
    /// without a provisional value: the edges of the stage dependency graph.
    fn check_stage_order(&self) -> Result<(), CampaignError> {
        let c = self.c;
        let mut edges: Vec<(usize, usize, String)> = Vec::new();
        for s in &c.stages {
            for (rig, _) in s.rigs() {
                for p in self.engine.parameters_used(rig, s.material) {
                    if s.calibrates.contains(&p) {
                        continue;
                    }
                    if let Some(param) = c.parameters.get(&p)
                        && let Source::Stage { stage, provisional } = &param.source
                    {
                        let t = c.stage(stage).expect("validated").index;
                        if t > s.index
                            && provisional.is_none()
                            && !edges.iter().any(|e| e.0 == s.index && e.1 == t)
                        {
                            edges.push((s.index, t, p.clone()));
                        }
                        if t < s.index && !edges.iter().any(|e| e.0 == s.index && e.1 == t) {
                            edges.push((s.index, t, p.clone()));
                        }
                    }
                }
            }
        }
        // A cycle among stage dependencies: name it.
        fn dfs(
            n: usize,
            edges: &[(usize, usize, String)],
            stack: &mut Vec<(usize, String)>,
            done: &mut BTreeSet<usize>,
        ) -> Option<Vec<(usize, String)>> {
            if let Some(pos) = stack.iter().position(|(s, _)| *s == n) {
                return Some(stack[pos..].to_vec());
            }
            if done.contains(&n) {
                return None;
            }
            for (a, b, p) in edges.iter().filter(|e| e.0 == n) {
                let _ = a;
                stack.push((n, p.clone()));
                if let Some(cycle) = dfs(*b, edges, stack, done) {
                    return Some(cycle);
                }
                stack.pop();
            }
            done.insert(n);
            None
        }
        let mut done = BTreeSet::new();
        for s in 0..c.stages.len() {
            if let Some(cycle) = dfs(s, &edges, &mut Vec::new(), &mut done) {
                let mut text = String::new();
                for (stage, p) in &cycle {
                    text.push_str(&format!("stage {} (uses {p}) -> ", c.stages[*stage].name));
                }
                text.push_str(&format!("stage {}", c.stages[cycle[0].0].name));
                return Err(invalid(
                    c,
                    "stages",
                    format!(
                        "cycle: {text}; give one of these parameters a `provisional` value or reorder the stages"
                    ),
                ));
            }
        }
        for (s, t, p) in &edges {
            if t > s {
                return Err(invalid(
                    c,
                    format!("stages.{}", c.stages[*s].name),
                    format!(
                        "stage `{}` simulates with `{p}`, which stage `{}` calibrates later; move `{}` earlier or give `{p}` a provisional value (`{p}: {{stage: {}, provisional: VALUE}}`)",
                        c.stages[*s].name, c.stages[*t].name, c.stages[*t].name, c.stages[*t].name
                    ),
                ));
            }
        }
        Ok(())
    }

    fn lab_nodes(&mut self) -> Result<(), CampaignError> {
        for (name, entry) in &self.c.lab {
            let mut inputs = BTreeMap::new();
            // The test definition (kind, selectors, overrides); file
            // contents enter through the `file:` components below.
            inputs.insert(
                "test".into(),
                serde_json::to_value(&entry.test).expect("lab test serialises"),
            );
            // Read once: the key hashes these bytes and the node is
            // evaluated from them (NodeInfo::Lab), so a file changed while
            // the run starts can never give a result under a key naming
            // other content.
            let input = demflow_lab::LabInput::read(&entry.test, &self.c.dir).map_err(|e| {
                let message = match &e {
                    demflow_lab::LabError::MissingFile { path, resolved } => format!(
                        "cannot read lab file {} (paths are relative to the campaign file, here {}): not found",
                        path.display(),
                        resolved.display()
                    ),
                    other => other.to_string(),
                };
                invalid(self.c, format!("lab.{name}"), message)
            })?;
            for (f, bytes) in input.files() {
                inputs.insert(
                    format!("file:{}", display_rel(f)),
                    demflow_core::key::bytes_hash(bytes).into(),
                );
            }
            let id = format!("lab/{name}");
            self.nodes.push(NodeSpec {
                id: id.clone(),
                kind: "lab".into(),
                stage: None,
                cost: Cost::Cheap,
                deps: vec![],
                inputs,
                label: format!(
                    "{} ({})",
                    entry.test.kind(),
                    entry
                        .test
                        .files()
                        .first()
                        .map(|p| display_rel(p))
                        .unwrap_or_default()
                ),
            });
            self.info.insert(
                id,
                NodeInfo::Lab {
                    test: name.clone(),
                    input: std::sync::Arc::new(input),
                },
            );
        }
        Ok(())
    }

    /// The source of parameter `p` in a context, or an error naming who needs it.
    fn param_ref(&self, p: &str, ctx: Context, who: &str) -> Result<ParamRef, CampaignError> {
        let c = self.c;
        let Some(param) = c.parameters.get(p) else {
            return Err(invalid(
                c,
                "parameters",
                format!(
                    "{who} uses parameter `{p}` (engine `{}`), which the campaign does not declare; add it under `parameters`",
                    self.engine.name()
                ),
            ));
        };
        Ok(match &param.source {
            Source::Literature(v) | Source::Provisional(v) => ParamRef::Literal(*v),
            Source::Lab { test, quantity } => ParamRef::Lab {
                node: format!("lab/{test}"),
                quantity: quantity.clone(),
            },
            Source::Stage { stage, provisional } => {
                let t = c.stage(stage).expect("validated").index;
                let calibrated = match ctx {
                    Context::Final => true,
                    Context::Stage(i) => t < i,
                };
                if calibrated {
                    ParamRef::Fit {
                        node: format!("fit/{stage}"),
                        name: p.to_string(),
                    }
                } else if let Some(v) = provisional {
                    ParamRef::Literal(*v)
                } else {
                    return Err(invalid(
                        c,
                        format!("parameters.{p}"),
                        format!(
                            "{who} needs `{p}` before stage `{stage}` calibrates it; give it a provisional value"
                        ),
                    ));
                }
            }
        })
    }

    /// Sources of every parameter a rig uses, with overrides applied.
    fn sim_params(
        &self,
        rig: &str,
        material: MaterialState,
        ctx: Context,
        overrides: &BTreeMap<String, f64>,
        who: &str,
    ) -> Result<BTreeMap<String, ParamRef>, CampaignError> {
        let mut params = BTreeMap::new();
        for p in self.engine.parameters_used(rig, material) {
            let r = match overrides.get(&p) {
                Some(v) => self.override_ref(&p, *v),
                None => self.param_ref(&p, ctx, who)?,
            };
            params.insert(p, r);
        }
        for (p, v) in overrides {
            params
                .entry(p.clone())
                .or_insert_with(|| self.override_ref(p, *v));
        }
        Ok(params)
    }

    /// A design-point value: literal, or the planner's choice inside a slot.
    fn override_ref(&self, p: &str, v: f64) -> ParamRef {
        match &self.slot {
            Some((slot, vars)) if vars.iter().any(|x| x == p) => ParamRef::Slot {
                slot: slot.clone(),
                var: vars.iter().position(|x| x == p).expect("listed"),
            },
            _ => ParamRef::Literal(v),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn fill_node(
        &mut self,
        group: &str,
        stage: Option<&str>,
        rig: &str,
        settings: &serde_json::Value,
        material: MaterialState,
        seed: u64,
        ctx: Context,
        overrides: &BTreeMap<String, f64>,
        point_label: Option<String>,
    ) -> Result<Option<NodeId>, CampaignError> {
        let Some(fill) = self.engine.fill_for(rig, settings, material) else {
            return Ok(None);
        };
        let mut params = BTreeMap::new();
        for p in &fill.parameters_used {
            let r = match overrides.get(p) {
                Some(v) => self.override_ref(p, *v),
                None => self.param_ref(p, ctx, &format!("fill `{}` of rig `{rig}`", fill.name))?,
            };
            params.insert(p.clone(), r);
        }
        let slot = self.slot.as_ref().map(|(s, _)| s.clone());
        if let Some(found) = self.fills.iter().find(|f| {
            slot.is_none()
                && f.0 == group
                && f.1 == fill.name
                && f.2 == fill.settings
                && f.3 == material
                && f.4 == seed
                && f.5 == params
        }) {
            return Ok(Some(found.6.clone()));
        }
        // A fill that does not depend on the design point is one node per
        // group; otherwise one per point.
        // A slot's fill is seeded by the planner's choice: always its own.
        let depends_on_point =
            slot.is_some() || params.iter().any(|(p, _)| overrides.contains_key(p));
        let moist = if material == MaterialState::Moist {
            "-moist"
        } else {
            ""
        };
        let mut id = format!("fill/{group}/{}{moist}", fill.name);
        if depends_on_point && let Some(pl) = &point_label {
            id.push('/');
            id.push_str(pl);
        }
        let mut n = 1;
        let base = id.clone();
        while self.info.contains_key(&id) {
            n += 1;
            id = format!("{base}.{n}");
        }
        let mut inputs = BTreeMap::new();
        inputs.insert("fill".into(), fill.name.clone().into());
        inputs.insert("settings".into(), fill.settings.clone());
        inputs.insert(
            "material".into(),
            serde_json::to_value(material).expect("serialises"),
        );
        // A slot's seed is resolved from its planner instead.
        if slot.is_none() {
            inputs.insert("seed".into(), seed.into());
        }
        self.engine_inputs(&mut inputs);
        let deps: Vec<NodeId> = dedup(
            params
                .values()
                .filter_map(|r| r.dep().cloned())
                .chain(slot.iter().map(|s| s.planner.clone())),
        );
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fill".into(),
            stage: stage.map(str::to_string),
            cost: Cost::Expensive,
            deps,
            inputs,
            label: format!("{} fill for {rig}", fill.name),
        });
        self.fills.push((
            group.into(),
            fill.name.clone(),
            fill.settings.clone(),
            material,
            seed,
            params.clone(),
            id.clone(),
        ));
        self.info.insert(
            id.clone(),
            NodeInfo::Fill {
                fill,
                params,
                material,
                seed,
                slot,
            },
        );
        Ok(Some(id))
    }

    #[allow(clippy::too_many_arguments)]
    fn sim_node(
        &mut self,
        id: NodeId,
        stage: Option<&str>,
        group: &str,
        rig: &str,
        settings: &serde_json::Value,
        material: MaterialState,
        seed: u64,
        ctx: Context,
        design_point: BTreeMap<String, f64>,
        overrides: &BTreeMap<String, f64>,
        responses: Vec<String>,
        label: String,
        point_label: Option<String>,
    ) -> Result<(), CampaignError> {
        self.engine
            .validate_settings(rig, settings)
            .map_err(|e| invalid(self.c, format!("rigs.{rig}"), format!("{e}")))?;
        let params = self.sim_params(
            rig,
            material,
            ctx,
            overrides,
            &format!("rig `{rig}` ({id})"),
        )?;
        let fill = self.fill_node(
            group,
            stage,
            rig,
            settings,
            material,
            seed,
            ctx,
            overrides,
            point_label,
        )?;
        let mut inputs = BTreeMap::new();
        let keyed_settings = self
            .engine
            .effective_settings(rig, settings)
            .map_err(|e| invalid(self.c, format!("rigs.{rig}"), format!("{e}")))?;
        inputs.insert("rig".into(), rig.into());
        inputs.insert("settings".into(), keyed_settings);
        inputs.insert(
            "material".into(),
            serde_json::to_value(material).expect("serialises"),
        );
        let slot = self.slot.as_ref().map(|(s, _)| s.clone());
        if slot.is_none() {
            inputs.insert("seed".into(), seed.into());
        }
        inputs.insert(
            "design_variables".into(),
            serde_json::to_value(design_point.keys().collect::<Vec<_>>()).expect("serialises"),
        );
        self.engine_inputs(&mut inputs);
        let mut deps: Vec<NodeId> = dedup(
            params
                .values()
                .filter_map(|r| r.dep().cloned())
                .chain(slot.iter().map(|s| s.planner.clone())),
        );
        if let Some(f) = &fill {
            deps.push(f.clone());
        }
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "sim".into(),
            stage: stage.map(str::to_string),
            cost: Cost::Expensive,
            deps,
            inputs,
            label,
        });
        self.info.insert(
            id,
            NodeInfo::Sim {
                rig: rig.into(),
                settings: settings.clone(),
                material,
                seed,
                design_point,
                params,
                fill,
                responses,
                slot,
            },
        );
        Ok(())
    }

    fn target_ref(&self, t: &crate::campaign::Target) -> TargetRef {
        match &t.source {
            TargetSource::Value(v) => TargetRef::Literal {
                value: *v,
                uncertainty: t.uncertainty.unwrap_or(0.0),
            },
            TargetSource::Lab { test, quantity } => TargetRef::Lab {
                node: format!("lab/{test}"),
                quantity: quantity.clone(),
                uncertainty: t.uncertainty,
            },
        }
    }

    fn stage(&mut self, s: &Stage) -> Result<(), CampaignError> {
        let ctx = Context::Stage(s.index);
        let rigs: Vec<(String, serde_json::Value)> = s
            .rigs()
            .into_iter()
            .map(|(r, v)| (r.to_string(), v.clone()))
            .collect();
        // runs per distinct rig
        let mut rig_runs: Vec<Vec<FitRun>> = vec![Vec::new(); rigs.len()];
        for (ri, (rig, settings)) in rigs.iter().enumerate() {
            let (rig_seg, responses) = rig_segment(s, &rigs, ri);
            for (pi, point) in s.points.iter().enumerate() {
                let design: BTreeMap<String, f64> = s
                    .calibrates
                    .iter()
                    .cloned()
                    .zip(point.iter().copied())
                    .collect();
                for r in 0..s.replicates {
                    let mut id = format!("sim/{}/{rig_seg}/p{}", s.name, pi + 1);
                    if s.replicates > 1 {
                        id.push_str(&format!(".r{}", r + 1));
                    }
                    let label = format!(
                        "{rig} at {}",
                        design
                            .iter()
                            .map(|(k, v)| format!("{k}={}", fmt_value(*v)))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    self.sim_node(
                        id.clone(),
                        Some(&s.name),
                        &s.name,
                        rig,
                        settings,
                        s.material,
                        replicate_seed(self.c.seed, r),
                        ctx,
                        design.clone(),
                        &design,
                        responses.clone(),
                        label,
                        Some(format!("p{}", pi + 1)),
                    )?;
                    rig_runs[ri].push(FitRun {
                        node: id,
                        x: point.clone(),
                        slot: None,
                    });
                }
            }
        }
        let mut planners: Vec<NodeId> = Vec::new();
        for (k, &slots) in s.rounds().iter().enumerate() {
            let planner = self.round_node(s, k + 1, slots, &rigs, &rig_runs, &planners);
            for j in 0..slots {
                let slot = SlotRef {
                    planner: planner.clone(),
                    index: j,
                };
                self.slot_sims(s, &rigs, &slot, k + 1, &mut rig_runs)?;
            }
            planners.push(planner);
        }
        let (runs, targets, mut deps) = self.stage_runs(s, &rigs, &rig_runs);
        deps.extend(planners);
        let (lo, hi) = bounds(&s.points);
        let mut inputs = self.stage_inputs(s);
        inputs.insert(
            "design_range".into(),
            serde_json::json!({ "lo": lo, "hi": hi }),
        );
        // Seed of the uncertainty Monte Carlo.
        inputs.insert("mc_seed".into(), self.c.seed.into());
        inputs.insert("fit_version".into(), crate::eval::FIT_NODE_VERSION.into());
        self.particle_input(&mut inputs);
        let id = format!("fit/{}", s.name);
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "fit".into(),
            stage: Some(s.name.clone()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!(
                "fit {} → {}",
                s.responses
                    .iter()
                    .map(|r| r.response.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                s.calibrates.join(", ")
            ),
        });
        self.info.insert(
            id,
            NodeInfo::Fit {
                stage: s.index,
                runs,
                targets,
            },
        );
        Ok(())
    }

    /// Runs per response, targets, and the nodes they read (runs, lab targets).
    fn stage_runs(
        &self,
        s: &Stage,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
    ) -> (Vec<Vec<FitRun>>, Vec<TargetRef>, Vec<NodeId>) {
        let mut runs = Vec::new();
        let mut targets = Vec::new();
        let mut deps = Vec::new();
        for resp in &s.responses {
            let ri = rigs
                .iter()
                .position(|(r, set)| *r == resp.rig && *set == resp.settings)
                .expect("listed");
            runs.push(rig_runs[ri].clone());
            let t = self.target_ref(&resp.target);
            if let TargetRef::Lab { node, .. } = &t {
                deps.push(node.clone());
            }
            targets.push(t);
        }
        for rr in rig_runs {
            deps.extend(rr.iter().map(|r| r.node.clone()));
            deps.extend(
                rr.iter()
                    .filter_map(|r| r.slot.as_ref().map(|s| s.planner.clone())),
            );
        }
        (runs, targets, deps)
    }

    /// `round/<stage>/<k>`: decides round k's points from everything before it.
    fn round_node(
        &mut self,
        s: &Stage,
        round: usize,
        slots: usize,
        rigs: &[(String, serde_json::Value)],
        rig_runs: &[Vec<FitRun>],
        planners: &[NodeId],
    ) -> NodeId {
        let (runs, targets, mut deps) = self.stage_runs(s, rigs, rig_runs);
        deps.extend(planners.iter().cloned());
        let p = s.precision.as_ref().expect("rounds only with precision");
        let (lo, hi) = bounds(&s.points);
        let mut inputs = self.stage_inputs(s);
        inputs.insert(
            "design_range".into(),
            serde_json::json!({ "lo": lo, "hi": hi }),
        );
        inputs.insert(
            "goals".into(),
            serde_json::to_value(&p.goals).expect("serialises"),
        );
        inputs.insert("round".into(), round.into());
        inputs.insert("slots".into(), slots.into());
        inputs.insert("grid".into(), crate::campaign::CANDIDATE_GRID.into());
        // Base of the replicate seeds the planner assigns.
        inputs.insert("seed".into(), self.c.seed.into());
        inputs.insert(
            "round_version".into(),
            crate::eval::ROUND_NODE_VERSION.into(),
        );
        let id = format!("round/{}/{round}", s.name);
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "round".into(),
            stage: Some(s.name.clone()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!("round {round} of {}: up to {slots} points", s.name),
        });
        self.info.insert(
            id.clone(),
            NodeInfo::Round {
                stage: s.index,
                round,
                slots,
                runs,
                targets,
            },
        );
        id
    }

    /// One slot's simulations (one per distinct rig): `sim/<stage>/<rig>/k<k>.<j>`.
    fn slot_sims(
        &mut self,
        s: &Stage,
        rigs: &[(String, serde_json::Value)],
        slot: &SlotRef,
        round: usize,
        rig_runs: &mut [Vec<FitRun>],
    ) -> Result<(), CampaignError> {
        let ctx = Context::Stage(s.index);
        // Placeholder values: every design variable resolves from the planner.
        let design: BTreeMap<String, f64> = s
            .calibrates
            .iter()
            .cloned()
            .zip(s.points[0].iter().copied())
            .collect();
        self.slot = Some((slot.clone(), s.calibrates.clone()));
        let label = format!("k{round}.{}", slot.index + 1);
        for (ri, (rig, settings)) in rigs.iter().enumerate() {
            let (rig_seg, responses) = rig_segment(s, rigs, ri);
            let id = format!("sim/{}/{rig_seg}/{label}", s.name);
            let result = self.sim_node(
                id.clone(),
                Some(&s.name),
                &s.name,
                rig,
                settings,
                s.material,
                self.c.seed,
                ctx,
                design.clone(),
                &design,
                responses,
                format!(
                    "{rig}, round {round} point {} (chosen by {})",
                    slot.index + 1,
                    slot.planner
                ),
                Some(label.clone()),
            );
            if let Err(e) = result {
                self.slot = None;
                return Err(e);
            }
            rig_runs[ri].push(FitRun {
                node: id,
                x: Vec::new(),
                slot: Some(slot.clone()),
            });
        }
        self.slot = None;
        Ok(())
    }

    /// Static inputs shared by a stage's fit and round nodes.
    fn stage_inputs(&self, s: &Stage) -> BTreeMap<String, serde_json::Value> {
        let mut inputs = BTreeMap::new();
        inputs.insert(
            "calibrates".into(),
            serde_json::to_value(&s.calibrates).expect("serialises"),
        );
        inputs.insert(
            "fit".into(),
            match s.fit {
                FitModel::Poly { order } => serde_json::json!({ "polynomial_order": order }),
                FitModel::Surface => serde_json::json!({ "surface_order": 2 }),
            },
        );
        inputs.insert(
            "responses".into(),
            serde_json::to_value(
                s.responses
                    .iter()
                    .map(|r| format!("{}/{}", r.rig, r.response))
                    .collect::<Vec<_>>(),
            )
            .expect("serialises"),
        );
        if let Some(p) = &s.precision {
            inputs.insert(
                "precision".into(),
                serde_json::json!({ "goals": p.goals, "budget": p.budget, "batch": p.batch }),
            );
        }
        inputs
    }

    fn checks(&mut self) -> Result<(), CampaignError> {
        let c = self.c;
        for (section, prefix, list) in [
            ("verification", "verify", &c.verification),
            ("validation", "valid", &c.validation),
        ] {
            if list.is_empty() {
                continue;
            }
            let mut entries = Vec::new();
            for check in list {
                let id = format!("{prefix}/{}", check.name);
                let design: BTreeMap<String, f64> = check.set.clone();
                self.sim_node(
                    id.clone(),
                    Some(section),
                    // Every run at the calibrated values shares fills.
                    FINAL_GROUP,
                    &check.rig,
                    &check.settings,
                    check.material,
                    c.seed,
                    Context::Final,
                    design,
                    &check.set,
                    vec![check.response.clone()],
                    format!("{} {} at calibrated values", check.rig, check.response),
                    Some(check.name.clone()),
                )?;
                entries.push(SummaryEntry {
                    name: check.name.clone(),
                    group: check.name.clone(),
                    node: id,
                    response: check.response.clone(),
                    target: check.target.as_ref().map(|t| self.target_ref(t)),
                    baseline: None,
                });
            }
            self.summary(section, entries);
        }
        if !c.sensitivity.is_empty() {
            let mut entries = Vec::new();
            for sens in &c.sensitivity {
                let base_id = format!("sens/{}/baseline", sens.name);
                let group = FINAL_GROUP;
                self.sim_node(
                    base_id.clone(),
                    Some("sensitivity"),
                    group,
                    &sens.rig,
                    &sens.settings,
                    sens.material,
                    c.seed,
                    Context::Final,
                    BTreeMap::new(),
                    &BTreeMap::new(),
                    vec![sens.response.clone()],
                    format!("{} {} at calibrated values", sens.rig, sens.response),
                    None,
                )?;
                let used = self.engine.parameters_used(&sens.rig, sens.material);
                for (p, values) in &sens.vary {
                    if !used.contains(p) {
                        self.warnings.push(format!(
                            "sensitivity `{}` varies `{p}`, which rig `{}` does not use on engine `{}`: those runs equal the baseline",
                            sens.name, sens.rig, self.engine.name()
                        ));
                    }
                    for v in values {
                        let name = format!("{p}={}", fmt_value(*v));
                        let id = format!("sens/{}/{name}", sens.name);
                        let over: BTreeMap<String, f64> = [(p.clone(), *v)].into();
                        self.sim_node(
                            id.clone(),
                            Some("sensitivity"),
                            group,
                            &sens.rig,
                            &sens.settings,
                            sens.material,
                            c.seed,
                            Context::Final,
                            over.clone(),
                            &over,
                            vec![sens.response.clone()],
                            format!("{} {} with {name}", sens.rig, sens.response),
                            Some(name.clone()),
                        )?;
                        entries.push(SummaryEntry {
                            name,
                            group: sens.name.clone(),
                            node: id,
                            response: sens.response.clone(),
                            target: None,
                            baseline: Some(base_id.clone()),
                        });
                    }
                }
            }
            self.summary("sensitivity", entries);
        }
        Ok(())
    }

    fn summary(&mut self, section: &str, entries: Vec<SummaryEntry>) {
        let mut deps = Vec::new();
        for e in &entries {
            deps.push(e.node.clone());
            if let Some(b) = &e.baseline {
                deps.push(b.clone());
            }
            if let Some(TargetRef::Lab { node, .. }) = &e.target {
                deps.push(node.clone());
            }
        }
        let id = format!("summary/{section}");
        let mut inputs = BTreeMap::new();
        inputs.insert("section".into(), section.into());
        self.particle_input(&mut inputs);
        inputs.insert(
            "rows".into(),
            serde_json::to_value(
                entries
                    .iter()
                    .map(|e| format!("{}/{}/{}", e.group, e.name, e.response))
                    .collect::<Vec<_>>(),
            )
            .expect("serialises"),
        );
        self.nodes.push(NodeSpec {
            id: id.clone(),
            kind: "summary".into(),
            stage: Some(section.into()),
            cost: Cost::Cheap,
            deps: dedup(deps.into_iter()),
            inputs,
            label: format!("{section} summary"),
        });
        self.info.insert(
            id,
            NodeInfo::Summary {
                section: section.into(),
                entries,
            },
        );
    }

    fn params_node(&mut self) {
        let mut params = BTreeMap::new();
        for p in self.c.parameters.values() {
            let r = match &p.source {
                Source::Literature(v) | Source::Provisional(v) => ParamRef::Literal(*v),
                Source::Lab { test, quantity } => ParamRef::Lab {
                    node: format!("lab/{test}"),
                    quantity: quantity.clone(),
                },
                Source::Stage { stage, .. } => ParamRef::Fit {
                    node: format!("fit/{stage}"),
                    name: p.name.clone(),
                },
            };
            params.insert(p.name.clone(), r);
        }
        let deps = dedup(params.values().filter_map(|r| r.dep().cloned()));
        let mut inputs = BTreeMap::new();
        inputs.insert(
            "parameters".into(),
            serde_json::to_value(params.keys().collect::<Vec<_>>()).expect("serialises"),
        );
        self.particle_input(&mut inputs);
        self.nodes.push(NodeSpec {
            id: "params".into(),
            kind: "params".into(),
            stage: None,
            cost: Cost::Cheap,
            deps,
            inputs,
            label: "calibrated parameter set".into(),
        });
        self.info
            .insert("params".into(), NodeInfo::Params { params });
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
/// `verification`/`sensitivity`/`validation` (their summary), `lab` (every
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
        } else if matches!(t.as_str(), "verification" | "sensitivity" | "validation") {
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
                "unknown target `{t}`: expected a stage ({}), verification, sensitivity, validation, lab, params, or a node id (see `demflow graph`)",
                stages.join(", ")
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use demflow_engine_api::{EngineError, ProgressSink, SimOutput, SimRequest};
    use std::path::{Path, PathBuf};

    /// An engine whose pipe rigs start from a fill that depends on density
    /// and restitution only, and whose bulk density rig ignores wall
    /// friction (so we can see keys follow `parameters_used`).
    struct FillEngine;

    impl Engine for FillEngine {
        fn name(&self) -> &str {
            "fill-test"
        }
        fn version(&self) -> String {
            "1".into()
        }
        fn validate_settings(&self, _: &str, _: &serde_json::Value) -> Result<(), EngineError> {
            Ok(())
        }
        fn rig_schema(&self, rig: &str) -> Result<demflow_engine_api::RigSchema, EngineError> {
            demflow_rigs::EmbeddedEngine::new().rig_schema(rig)
        }
        fn parameters_used(&self, rig: &str, state: MaterialState) -> Vec<String> {
            let all = demflow_engine_api::PARAMETERS
                .iter()
                .filter(|p| state == MaterialState::Moist || !matches!(**p, "ed_a" | "ed_c"))
                .map(|p| p.to_string());
            if rig == "bulk_density" {
                all.filter(|p| p != "mu_pw_s").collect()
            } else {
                all.collect()
            }
        }
        fn fill_for(
            &self,
            rig: &str,
            settings: &serde_json::Value,
            _: MaterialState,
        ) -> Option<FillSpec> {
            matches!(rig, "full_pipe" | "split_pipe").then(|| FillSpec {
                name: "pipe_fill".into(),
                settings: settings.clone(),
                parameters_used: vec!["rho_p".into(), "e_pp".into()],
            })
        }
        fn run(
            &self,
            _: &SimRequest,
            _: Option<&Path>,
            _: &Path,
            _: &dyn ProgressSink,
        ) -> Result<SimOutput, EngineError> {
            Ok(SimOutput::default())
        }
    }

    fn campaign(edit: impl Fn(String) -> String) -> Campaign {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines/iron-ore.yaml");
        let text = edit(std::fs::read_to_string(&path).unwrap());
        crate::campaign::parse_str(&text, &path).unwrap()
    }

    fn sim_params<'a>(x: &'a Expanded, id: &str) -> &'a BTreeMap<String, ParamRef> {
        match &x.info[id] {
            NodeInfo::Sim { params, .. } => params,
            other => panic!("{id}: {other:?}"),
        }
    }

    #[test]
    fn ccd_runs_share_one_fill_keyed_by_its_own_parameters() {
        let c = campaign(|t| t);
        let x = expand(&c, &FillEngine).unwrap();
        let fills: Vec<&NodeSpec> = x
            .nodes
            .iter()
            .filter(|n| n.kind == "fill" && n.stage.as_deref() == Some("friction"))
            .collect();
        // full_pipe and split_pipe have equal settings here, so all 18 runs share it.
        assert_eq!(
            fills.len(),
            1,
            "{:?}",
            fills.iter().map(|n| &n.id).collect::<Vec<_>>()
        );
        let fill = fills[0];
        assert_eq!(fill.id, "fill/friction/pipe_fill");
        match &x.info[&fill.id] {
            NodeInfo::Fill { params, .. } => {
                assert_eq!(
                    params.keys().cloned().collect::<Vec<_>>(),
                    ["e_pp", "rho_p"]
                );
                // Before the density stage: the provisional density.
                assert_eq!(params["rho_p"], ParamRef::Literal(3609.0));
            }
            other => panic!("{other:?}"),
        }
        let p3 = x
            .nodes
            .iter()
            .find(|n| n.id == "sim/friction/split_pipe/p3")
            .unwrap();
        assert!(p3.deps.contains(&fill.id));
        // Fills of the cohesion stage (moist, after density) are separate nodes.
        assert!(
            x.nodes
                .iter()
                .any(|n| n.id == "fill/cohesion/pipe_fill-moist")
        );
    }

    #[test]
    fn simulations_depend_on_exactly_the_parameters_they_use() {
        let c = campaign(|t| t);
        let x = expand(&c, &FillEngine).unwrap();
        // Stage 2 uses the calibrated wall friction and provisional density.
        let p = sim_params(&x, "sim/friction/full_pipe/p1");
        assert_eq!(
            p["mu_pw_s"],
            ParamRef::Fit {
                node: "fit/wall_friction".into(),
                name: "mu_pw_s".into()
            }
        );
        assert_eq!(p["mu_pp_s"], ParamRef::Literal(0.18));
        assert_eq!(p["rho_p"], ParamRef::Literal(3609.0));
        assert_eq!(
            p["e_pp"],
            ParamRef::Lab {
                node: "lab/drop_pp".into(),
                quantity: "e".into()
            }
        );
        assert!(!p.contains_key("ed_c"), "dry runs do not use cohesion");
        // A sensitivity run at mu_pp_s = 0.1 takes every other calibrated value...
        let s = sim_params(&x, "sens/silo/mu_pp_s=0.1");
        assert_eq!(s["mu_pp_s"], ParamRef::Literal(0.1));
        assert_eq!(
            s["mu_pp_r"],
            ParamRef::Fit {
                node: "fit/friction".into(),
                name: "mu_pp_r".into()
            }
        );
        assert_eq!(
            s["rho_p"],
            ParamRef::Fit {
                node: "fit/density".into(),
                name: "rho_p".into()
            }
        );
        let free_of_wall_friction = |id: &str| {
            let n = x.nodes.iter().find(|n| n.id == id).unwrap();
            assert!(
                !n.deps.contains(&"fit/wall_friction".to_string()),
                "{id}: {:?}",
                n.deps
            );
        };
        // ...and one varying mu_pw_s does not depend on the wall-friction stage at all.
        free_of_wall_friction("sens/silo/mu_pw_s=0.1");
        // The bulk-density rig does not use mu_pw_s on this engine: not a dependency.
        free_of_wall_friction("sim/density/bulk_density/p1");
        assert!(
            x.warnings
                .iter()
                .any(|w| w.contains("varies `mu_pw_s`") && w.contains("bulk_density")),
            "{:?}",
            x.warnings
        );
    }

    #[test]
    fn replicates_get_their_own_nodes_and_seeds() {
        let c = campaign(|t| {
            t.replacen(
                "    design: {levels: [2000, 3000, 4000, 5000]}\n",
                "    design: {levels: [2000, 3000, 4000, 5000]}\n    replicates: 2\n",
                1,
            )
        });
        let x = expand(&c, &FillEngine).unwrap();
        let seed = |id: &str| match &x.info[id] {
            NodeInfo::Sim { seed, .. } => *seed,
            other => panic!("{other:?}"),
        };
        assert_eq!(seed("sim/density/bulk_density/p2.r1"), 10007);
        assert_ne!(seed("sim/density/bulk_density/p2.r2"), 10007);
        assert_eq!(
            seed("sim/density/bulk_density/p2.r2"),
            seed("sim/density/bulk_density/p4.r2")
        );
        assert_eq!(
            x.stages
                .iter()
                .find(|s| s.name == "density")
                .unwrap()
                .simulations,
            8
        );
        match &x.info["fit/density"] {
            NodeInfo::Fit { runs, .. } => assert_eq!(runs[0].len(), 8),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn too_few_simulations_warn() {
        let c = campaign(|t| t.replace("levels: [2000, 3000, 4000, 5000]", "levels: [2000, 5000]"));
        let x = expand(&c, &FillEngine).unwrap();
        assert!(
            x.warnings.iter().any(|w| w.contains(
                "`density` declares 2 simulations, fewer than the recommended minimum of 3"
            )),
            "{:?}",
            x.warnings
        );
    }

    #[test]
    fn ccd_design_is_generated_and_rounded() {
        let c = campaign(|t| {
            let start = t.find("    design:\n      points:").unwrap();
            let end = t[start..].find("    responses:").unwrap() + start;
            format!(
                "{}    design: {{ccd: {{lower: [0.3, 0.3], upper: [0.9, 0.9], round: 2}}}}\n{}",
                &t[..start],
                &t[end..]
            )
        });
        let s = c.stage("friction").unwrap();
        assert_eq!(s.points.len(), 9);
        for v in [0.18, 0.30, 0.60, 0.90, 1.02] {
            assert!(
                s.points.iter().any(|p| p.contains(&v)),
                "{v} missing from {:?}",
                s.points
            );
        }
    }
}
