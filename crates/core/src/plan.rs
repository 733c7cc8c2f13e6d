//! Dry run: which nodes would run, with their keys and the reasons why.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::fmt::Write as _;

use serde::Serialize;
use serde_json::Value;

use crate::CoreError;
use crate::cache::{self, Cache, CachedOutput, EntryMeta, Manifest};
use crate::eval::{CostRecorder, EvalContext, Evaluator, ProgressEvent};
use crate::graph::{Cost, Graph, NodeId, NodeSpec};
use crate::key::{self, Key};
use crate::verify::{Corruption, Lookup, ManifestRead};

/// Which part of a node's key a changed component belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Section {
    /// A static input from [`NodeSpec::inputs`].
    Input,
    /// A component derived from upstream outputs by [`Evaluator::resolve`].
    Resolved,
}

/// One key component that differs from the node's manifest.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChangedInput {
    /// Component name (e.g. `file:lab/iron-ore/split_pipe.csv`, `param:ed_c`).
    pub name: String,
    /// Static or resolved.
    pub section: Section,
    /// Previous value (`None`: the component is new).
    pub before: Option<Value>,
    /// Current value (`None`: the component was removed).
    pub after: Option<Value>,
}

impl ChangedInput {
    /// E.g. "file lab/x.csv changed", "param:ed_c changed 150000 → 162000",
    /// "param:ed_a added (= 5)", "output of fit/cohesion changed" (for the
    /// default `upstream:<id>` components).
    pub fn describe(&self) -> String {
        if let Some(path) = self.name.strip_prefix("file:") {
            return match (&self.before, &self.after) {
                (Some(_), Some(_)) => format!("file {path} changed"),
                (None, _) => format!("file {path} added"),
                (_, None) => format!("file {path} no longer read"),
            };
        }
        if let Some(id) = self.name.strip_prefix("upstream:") {
            // The value is an output hash: saying which hash is noise.
            return match (&self.before, &self.after) {
                (Some(_), Some(_)) => format!("output of {id} changed"),
                (None, _) => format!("now depends on {id}"),
                (_, None) => format!("no longer depends on {id}"),
            };
        }
        match (&self.before, &self.after) {
            (Some(b), Some(a)) => format!(
                "{} changed {} → {}",
                self.name,
                short_value(b),
                short_value(a)
            ),
            (None, Some(a)) => format!("{} added (= {})", self.name, short_value(a)),
            (Some(b), None) => format!("{} removed (was {})", self.name, short_value(b)),
            (None, None) => format!("{} changed", self.name),
        }
    }
}

/// Compact display of a component value: canonical JSON, long values cut.
pub fn short_value(v: &Value) -> String {
    let s = match v {
        Value::String(s) => s.clone(),
        other => key::canonical_json(other, "").unwrap_or_else(|_| other.to_string()),
    };
    const MAX: usize = 60;
    if s.chars().count() > MAX {
        let cut: String = s.chars().take(MAX - 1).collect();
        format!("{cut}…")
    } else {
        s
    }
}

/// Why a node is cached or will run.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Reason {
    /// An entry with the node's exact key exists.
    Cached,
    /// No manifest for this node id in this namespace: it never ran here.
    New,
    /// Key components differ from the manifest.
    InputsChanged {
        /// The differing components, static inputs first, by name.
        changed: Vec<ChangedInput>,
        /// Dependencies whose output hash differs from the one recorded.
        upstream_changed: Vec<NodeId>,
    },
    /// A dependency will run and its output is not known yet (an expensive
    /// node, or downstream of one), so this node's key is unknown.
    UpstreamWillRun {
        /// Those dependencies.
        upstream: Vec<NodeId>,
        /// Static input changes against the manifest found meanwhile.
        changed: Vec<ChangedInput>,
    },
    /// The node kind differs from the manifest's.
    KindChanged {
        /// Previous kind.
        before: String,
        /// Current kind.
        after: String,
    },
    /// Same key as the last run, but the entry is gone (removed by gc or by
    /// hand).
    Missing,
    /// An entry with the node's key exists but does not match its recorded
    /// hashes (see [`crate::verify`]); it is not used, and `run` quarantines
    /// it and computes the node again.
    Corrupt {
        /// What is wrong with it.
        problem: String,
        /// The hash its writer recorded, for a mismatch.
        recorded: Option<String>,
        /// The hash of what is on disk, for a mismatch.
        actual: Option<String>,
    },
}

impl Reason {
    /// One line for tables.
    pub fn describe(&self) -> String {
        match self {
            Reason::Cached => "cached".into(),
            Reason::New => "new (never ran)".into(),
            Reason::InputsChanged {
                changed,
                upstream_changed,
            } => {
                let mut parts: Vec<String> = changed.iter().map(ChangedInput::describe).collect();
                if !upstream_changed.is_empty() {
                    parts.push(format!(
                        "upstream output changed: {}",
                        upstream_changed.join(", ")
                    ));
                }
                if parts.is_empty() {
                    "inputs changed".into()
                } else {
                    parts.join("; ")
                }
            }
            Reason::UpstreamWillRun { upstream, changed } => {
                let mut s = format!("upstream will run: {}", upstream.join(", "));
                for c in changed {
                    let _ = write!(s, "; {}", c.describe());
                }
                s
            }
            Reason::KindChanged { before, after } => {
                format!("node kind changed {before} → {after}")
            }
            Reason::Missing => "result missing from the cache (removed since the last run)".into(),
            Reason::Corrupt { problem, .. } => format!("cache entry corrupt ({problem})"),
        }
    }
}

/// One node of a [`Plan`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlannedNode {
    /// Node id.
    pub id: NodeId,
    /// Node kind.
    pub kind: String,
    /// Node stage.
    pub stage: Option<String>,
    /// Node label.
    pub label: String,
    /// Node cost: [`Evaluator::cost`] of the resolved node when its inputs
    /// are known, else the declared cost.
    pub cost: Cost,
    /// Whether `run` would evaluate it.
    pub will_run: bool,
    /// Its key, when all of its upstream outputs are known.
    pub key: Option<Key>,
    /// Key of the last result recorded in the manifest, if any.
    pub previous_key: Option<Key>,
    /// Why it is cached or will run.
    pub reason: Reason,
    /// The files / components that ultimately cause it to run, propagated
    /// from upstream: component names such as `file:lab/x.csv` or
    /// `param:ed_c`, `new:<id>` for a node that never ran, `missing:<id>`,
    /// `corrupt:<id>` and `kind:<id>`. Empty for cached nodes.
    pub root_causes: Vec<String>,
    /// For a cheap node evaluated during planning: its output equals the
    /// output recorded in its manifest, so downstream is unaffected (it still
    /// runs, to commit the result under the new key).
    pub output_unchanged: bool,
    /// Resolved inputs, when all upstream outputs are known.
    pub resolved: Option<BTreeMap<String, Value>>,
    /// The output, for cached nodes and cheap nodes evaluated during
    /// planning (their `dir` is a scratch directory that lives as long as
    /// the [`Plan`]). Not serialised (outputs can be large).
    #[serde(skip)]
    pub output: Option<CachedOutput>,
}

/// The result of [`plan`]: the upstream closure of the targets in
/// topological order.
#[derive(Debug)]
pub struct Plan {
    /// Planned nodes, dependencies first.
    pub nodes: Vec<PlannedNode>,
    /// Damaged entries and manifests met while planning (none of their data
    /// was used; `plan` moves nothing, `run` quarantines them).
    pub corrupt: Vec<Corruption>,
    // Scratch directories of cheap evaluations, kept alive for `output.dir`.
    _scratch: Vec<tempfile::TempDir>,
}

impl Plan {
    /// The planned node with this id.
    pub fn get(&self, id: &str) -> Option<&PlannedNode> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Nodes that will run.
    pub fn will_run(&self) -> impl Iterator<Item = &PlannedNode> {
        self.nodes.iter().filter(|n| n.will_run)
    }

    /// Whether nothing would run.
    pub fn is_up_to_date(&self) -> bool {
        self.nodes.iter().all(|n| !n.will_run)
    }

    /// Keys this plan references, for [`Cache::gc`]: every known key, and
    /// for nodes whose key is not known yet the previous key (its upstream
    /// may reproduce the same output, making that entry valid again).
    pub fn live_keys(&self) -> HashSet<Key> {
        self.nodes
            .iter()
            .filter_map(|n| n.key.clone().or_else(|| n.previous_key.clone()))
            .collect()
    }
}

fn diff(
    before: Option<&BTreeMap<String, Value>>,
    after: &BTreeMap<String, Value>,
    section: Section,
) -> Vec<ChangedInput> {
    let empty = BTreeMap::new();
    let before = before.unwrap_or(&empty);
    let names: BTreeSet<&String> = before.keys().chain(after.keys()).collect();
    let canon = |v: &Value| key::canonical_json(v, "").ok();
    names
        .into_iter()
        .filter_map(|name| {
            let b = before.get(name);
            let a = after.get(name);
            let same = match (b, a) {
                (Some(b), Some(a)) => canon(b) == canon(a),
                (None, None) => true,
                _ => false,
            };
            (!same).then(|| ChangedInput {
                name: name.clone(),
                section,
                before: b.cloned(),
                after: a.cloned(),
            })
        })
        .collect()
}

fn push_unique(into: &mut Vec<String>, items: impl IntoIterator<Item = String>) {
    for i in items {
        if !into.contains(&i) {
            into.push(i);
        }
    }
}

/// One-line summary of a node's inputs for error messages.
pub(crate) fn inputs_summary(
    node: &NodeSpec,
    resolved: Option<&BTreeMap<String, Value>>,
) -> String {
    let mut s = String::new();
    let mut list = |label: &str, m: &BTreeMap<String, Value>| {
        if m.is_empty() {
            return;
        }
        let _ = write!(s, "\n  {label}: ");
        let items: Vec<String> = m
            .iter()
            .map(|(k, v)| format!("{k}={}", short_value(v)))
            .collect();
        s.push_str(&items.join(", "));
    };
    list("inputs", &node.inputs);
    if let Some(r) = resolved {
        list("resolved", r);
    }
    s
}

/// Plans the upstream closure of `targets` (empty: the whole graph): see
/// the crate docs for the walk. Reads the cache and the manifests of
/// `namespace`; writes nothing into the cache and takes no lock.
pub fn plan<E: Evaluator + ?Sized>(
    graph: &Graph,
    evaluator: &E,
    cache: &Cache,
    targets: &[NodeId],
    namespace: &str,
) -> Result<Plan, CoreError> {
    let closure = graph.upstream_closure(targets)?;
    let mut out: Vec<PlannedNode> = Vec::with_capacity(closure.len());
    let mut pos: HashMap<&str, usize> = HashMap::new();
    let mut scratch = Vec::new();
    let no_progress = |_: ProgressEvent| {};
    let jobs_dir = cache.jobs_dir();
    let mut corrupt = Vec::new();

    for node in closure {
        let manifest = match cache.read_manifest(namespace, &node.id)? {
            ManifestRead::Corrupt(c) => {
                corrupt.push(*c);
                None
            }
            read => read.usable().cloned(),
        };
        let previous_key = manifest.as_ref().map(|m| m.key.clone());
        let static_changes = match &manifest {
            Some(m) => diff(Some(&m.inputs), &node.inputs, Section::Input),
            None => Vec::new(),
        };
        let dep_nodes: Vec<&PlannedNode> =
            node.deps.iter().map(|d| &out[pos[d.as_str()]]).collect();
        let unknown: Vec<&PlannedNode> = dep_nodes
            .iter()
            .copied()
            .filter(|d| d.output.is_none())
            .collect();
        let mut planned = PlannedNode {
            id: node.id.clone(),
            kind: node.kind.clone(),
            stage: node.stage.clone(),
            label: node.label.clone(),
            cost: node.cost,
            will_run: true,
            key: None,
            previous_key,
            reason: Reason::New,
            root_causes: Vec::new(),
            output_unchanged: false,
            resolved: None,
            output: None,
        };

        if !unknown.is_empty() {
            if manifest.is_none() {
                planned.root_causes.push(format!("new:{}", node.id));
            } else {
                for d in &unknown {
                    push_unique(&mut planned.root_causes, d.root_causes.iter().cloned());
                }
                push_unique(
                    &mut planned.root_causes,
                    static_changes.iter().map(|c| c.name.clone()),
                );
                planned.reason = Reason::UpstreamWillRun {
                    upstream: unknown.iter().map(|d| d.id.clone()).collect(),
                    changed: static_changes,
                };
            }
        } else {
            let upstream: BTreeMap<NodeId, &CachedOutput> = dep_nodes
                .iter()
                .map(|d| {
                    (
                        d.id.clone(),
                        d.output.as_ref().expect("known dependency has an output"),
                    )
                })
                .collect();
            let resolved = evaluator
                .resolve(node, &upstream)
                .map_err(|e| CoreError::Node {
                    id: node.id.clone(),
                    message: format!("{e}{}", inputs_summary(node, None)),
                })?;
            planned.cost = evaluator.cost(node, &resolved);
            let key = key::node_key(&node.kind, &node.inputs, &resolved).map_err(|source| {
                CoreError::Key {
                    id: node.id.clone(),
                    source,
                }
            })?;
            let damaged = match cache.lookup_node(&key, &node.id)? {
                Lookup::Hit(hit) => {
                    planned.will_run = false;
                    planned.reason = Reason::Cached;
                    planned.output = Some(hit);
                    None
                }
                Lookup::Absent => None,
                Lookup::Corrupt(c) => Some(c),
            };
            if planned.will_run {
                let upstream_hashes: BTreeMap<&str, &str> = dep_nodes
                    .iter()
                    .map(|d| {
                        (
                            d.id.as_str(),
                            d.output.as_ref().unwrap().output_hash.as_str(),
                        )
                    })
                    .collect();
                explain(
                    &mut planned,
                    node,
                    manifest.as_ref(),
                    &key,
                    &resolved,
                    static_changes,
                    &upstream_hashes,
                    &dep_nodes,
                );
                if let Some(c) = damaged {
                    planned.reason = Reason::Corrupt {
                        problem: c.problem.clone(),
                        recorded: c.recorded.clone(),
                        actual: c.actual.clone(),
                    };
                    planned.root_causes = vec![format!("corrupt:{}", node.id)];
                    corrupt.push(*c);
                }
                if planned.cost == Cost::Cheap {
                    let cost = CostRecorder::default();
                    let dir = tempfile::Builder::new()
                        .prefix("demflow-plan-")
                        .tempdir()
                        .map_err(|source| {
                            CoreError::Cache(cache::CacheError::Io {
                                path: std::env::temp_dir(),
                                source,
                            })
                        })?;
                    let ctx = EvalContext {
                        node_id: &node.id,
                        work_dir: dir.path(),
                        progress: &no_progress,
                        planning: true,
                        key: &key,
                        jobs_dir: &jobs_dir,
                        work_area: None,
                        threads: 1,
                        cost: &cost,
                    };
                    let output = evaluator
                        .evaluate(node, &resolved, &upstream, &ctx)
                        .map_err(|e| CoreError::Node {
                            id: node.id.clone(),
                            message: format!("{e}{}", inputs_summary(node, Some(&resolved))),
                        })?;
                    let (files, output_hash) =
                        cache::seal_dir(dir.path(), &output).map_err(|e| CoreError::Node {
                            id: node.id.clone(),
                            message: e.to_string(),
                        })?;
                    planned.output_unchanged = manifest
                        .as_ref()
                        .is_some_and(|m| m.output_hash == output_hash);
                    planned.output = Some(CachedOutput {
                        key: key.clone(),
                        value: output.value,
                        files,
                        dir: dir.path().to_path_buf(),
                        output_hash: output_hash.clone(),
                        meta: EntryMeta {
                            format: cache::ENTRY_FORMAT,
                            key: key.clone(),
                            node_id: node.id.clone(),
                            kind: node.kind.clone(),
                            inputs: node.inputs.clone(),
                            resolved: resolved.clone(),
                            created_unix: cache::now_unix(),
                            wall_seconds: 0.0,
                            output_hash,
                            cost: None,
                        },
                    });
                    scratch.push(dir);
                }
            }
            planned.key = Some(key);
            planned.resolved = Some(resolved);
        }
        pos.insert(node.id.as_str(), out.len());
        out.push(planned);
    }
    Ok(Plan {
        nodes: out,
        corrupt,
        _scratch: scratch,
    })
}

/// Fills `reason` and `root_causes` of a node that is not cached but whose
/// key is known.
#[allow(clippy::too_many_arguments)]
fn explain(
    planned: &mut PlannedNode,
    node: &NodeSpec,
    manifest: Option<&Manifest>,
    key: &Key,
    resolved: &BTreeMap<String, Value>,
    static_changes: Vec<ChangedInput>,
    upstream_hashes: &BTreeMap<&str, &str>,
    deps: &[&PlannedNode],
) {
    let Some(m) = manifest else {
        planned.reason = Reason::New;
        planned.root_causes = vec![format!("new:{}", node.id)];
        return;
    };
    if m.kind != node.kind {
        planned.reason = Reason::KindChanged {
            before: m.kind.clone(),
            after: node.kind.clone(),
        };
        planned.root_causes = vec![format!("kind:{}", node.id)];
        return;
    }
    if &m.key == key {
        planned.reason = Reason::Missing;
        planned.root_causes = vec![format!("missing:{}", node.id)];
        return;
    }
    let upstream_changed: Vec<NodeId> = deps
        .iter()
        .filter(|d| {
            m.upstream.get(d.id.as_str()).map(String::as_str)
                != upstream_hashes.get(d.id.as_str()).copied()
        })
        .map(|d| d.id.clone())
        .collect();
    let mut causes = Vec::new();
    push_unique(&mut causes, static_changes.iter().map(|c| c.name.clone()));
    for d in deps.iter().filter(|d| upstream_changed.contains(&d.id)) {
        push_unique(&mut causes, d.root_causes.iter().cloned());
    }
    let mut changed = static_changes;
    changed.extend(diff(Some(&m.resolved), resolved, Section::Resolved));
    if causes.is_empty() {
        push_unique(&mut causes, changed.iter().map(|c| c.name.clone()));
    }
    planned.root_causes = causes;
    planned.reason = Reason::InputsChanged {
        changed,
        upstream_changed,
    };
}
