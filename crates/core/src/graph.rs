//! Node specifications and the validated dependency graph.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap, HashMap};
use std::fmt::Write as _;

use petgraph::Direction;
use petgraph::graph::{DiGraph, NodeIndex};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A stable, human-readable node id, e.g. `sim/friction/split_pipe/p3`.
pub type NodeId = String;

/// How expensive a node is to evaluate; decides what `plan` may compute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cost {
    /// Cheap nodes (lab processing, fits) are evaluated during `plan` (in a
    /// scratch directory, never committed) so that downstream keys are exact.
    Cheap,
    /// Expensive nodes (simulations) are only ever evaluated by `run`.
    Expensive,
}

/// One node of a build graph, as the caller declares it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeSpec {
    /// Unique id.
    pub id: NodeId,
    /// Node kind (`lab`, `sim`, `fill`, `fit`, ...); part of the key.
    pub kind: String,
    /// Optional grouping for reports and counts; not part of the key.
    pub stage: Option<String>,
    /// Whether `plan` may evaluate the node.
    pub cost: Cost,
    /// Ids of the nodes whose outputs this node reads.
    pub deps: Vec<NodeId>,
    /// Static, key-determining inputs as named components. Key order and
    /// number formatting are irrelevant (see [`crate::key`]). A component
    /// named `file:<display path>` holds a file's content hash; change
    /// reasons then name the file.
    pub inputs: BTreeMap<String, Value>,
    /// Short human description for tables; not part of the key.
    pub label: String,
}

/// Errors in the structure of a graph or in target selection.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GraphError {
    /// Two nodes share an id.
    #[error("duplicate node id `{id}`")]
    DuplicateId {
        /// The repeated id.
        id: NodeId,
    },
    /// A node depends on an id that is not in the graph.
    #[error("node `{node}` depends on unknown node `{dep}`")]
    UnknownDependency {
        /// The node declaring the dependency.
        node: NodeId,
        /// The missing dependency.
        dep: NodeId,
    },
    /// The dependencies form a cycle; `cycle` lists it as `a -> b -> c -> a`
    /// where `x -> y` means "x depends on y".
    #[error("dependency cycle: {}", cycle.join(" -> "))]
    Cycle {
        /// The ids along the cycle, first id repeated at the end.
        cycle: Vec<NodeId>,
    },
    /// A requested target is not a node of the graph.
    #[error("unknown target `{id}`")]
    UnknownTarget {
        /// The requested id.
        id: NodeId,
    },
}

/// A validated DAG of [`NodeSpec`]s (no duplicate ids, every dependency
/// known, no cycle). Edges point from a dependency to its dependent.
#[derive(Clone, Debug)]
pub struct Graph {
    nodes: Vec<NodeSpec>,
    index: HashMap<NodeId, usize>,
    graph: DiGraph<usize, ()>,
    /// Topological order as indices into `nodes`; ties broken by declaration
    /// order so that every listing is deterministic.
    topo: Vec<usize>,
}

impl Graph {
    /// Validates `nodes` and builds the graph. Duplicate entries in one
    /// node's `deps` are merged.
    pub fn new(mut nodes: Vec<NodeSpec>) -> Result<Graph, GraphError> {
        let mut index = HashMap::with_capacity(nodes.len());
        for (i, n) in nodes.iter().enumerate() {
            if index.insert(n.id.clone(), i).is_some() {
                return Err(GraphError::DuplicateId { id: n.id.clone() });
            }
        }
        for n in &mut nodes {
            let mut seen = BTreeSet::new();
            n.deps.retain(|d| seen.insert(d.clone()));
        }
        let mut graph = DiGraph::with_capacity(nodes.len(), 0);
        for i in 0..nodes.len() {
            graph.add_node(i);
        }
        for (i, n) in nodes.iter().enumerate() {
            for d in &n.deps {
                let Some(&j) = index.get(d) else {
                    return Err(GraphError::UnknownDependency {
                        node: n.id.clone(),
                        dep: d.clone(),
                    });
                };
                graph.add_edge(NodeIndex::new(j), NodeIndex::new(i), ());
            }
        }
        let topo = kahn(&nodes, &index).map_err(|rest| GraphError::Cycle {
            cycle: find_cycle(&nodes, &index, &rest),
        })?;
        Ok(Graph {
            nodes,
            index,
            graph,
            topo,
        })
    }

    /// All nodes in declaration order.
    pub fn nodes(&self) -> &[NodeSpec] {
        &self.nodes
    }

    /// The node with this id.
    pub fn node(&self, id: &str) -> Option<&NodeSpec> {
        self.index.get(id).map(|&i| &self.nodes[i])
    }

    /// Whether the graph has a node with this id.
    pub fn contains(&self, id: &str) -> bool {
        self.index.contains_key(id)
    }

    /// The underlying petgraph (node weights are indices into [`Graph::nodes`]).
    pub fn petgraph(&self) -> &DiGraph<usize, ()> {
        &self.graph
    }

    /// Ids of the nodes that depend directly on `id` (declaration order).
    pub fn dependents(&self, id: &str) -> Vec<&NodeId> {
        let Some(&i) = self.index.get(id) else {
            return Vec::new();
        };
        let mut out: Vec<usize> = self
            .graph
            .neighbors_directed(NodeIndex::new(i), Direction::Outgoing)
            .map(|n| n.index())
            .collect();
        out.sort_unstable();
        out.into_iter().map(|j| &self.nodes[j].id).collect()
    }

    /// Every node, dependencies before dependents; ties in declaration order.
    pub fn topo_order(&self) -> Vec<&NodeSpec> {
        self.topo.iter().map(|&i| &self.nodes[i]).collect()
    }

    /// The targets plus everything they transitively depend on, in
    /// topological order. An empty `targets` selects the whole graph.
    pub fn upstream_closure(&self, targets: &[NodeId]) -> Result<Vec<&NodeSpec>, GraphError> {
        if targets.is_empty() {
            return Ok(self.topo_order());
        }
        let mut keep = vec![false; self.nodes.len()];
        let mut stack = Vec::new();
        for t in targets {
            let &i = self
                .index
                .get(t)
                .ok_or_else(|| GraphError::UnknownTarget { id: t.clone() })?;
            stack.push(i);
        }
        while let Some(i) = stack.pop() {
            if std::mem::replace(&mut keep[i], true) {
                continue;
            }
            for d in &self.nodes[i].deps {
                stack.push(self.index[d]);
            }
        }
        Ok(self
            .topo
            .iter()
            .filter(|&&i| keep[i])
            .map(|&i| &self.nodes[i])
            .collect())
    }

    /// Graphviz DOT: cheap nodes as ellipses, expensive ones as boxes,
    /// clustered by stage; edges point from dependency to dependent.
    pub fn to_dot(&self) -> String {
        let mut s =
            String::from("digraph demflow {\n  rankdir=LR;\n  node [fontname=\"Helvetica\"];\n");
        let mut by_stage: BTreeMap<Option<&str>, Vec<usize>> = BTreeMap::new();
        for &i in &self.topo {
            by_stage
                .entry(self.nodes[i].stage.as_deref())
                .or_default()
                .push(i);
        }
        for (ci, (stage, members)) in by_stage.iter().enumerate() {
            let indent = if stage.is_some() { "    " } else { "  " };
            if let Some(st) = stage {
                let _ = writeln!(
                    s,
                    "  subgraph cluster_{ci} {{\n    label={};",
                    dot_quote(st)
                );
            }
            for &i in members {
                let n = &self.nodes[i];
                let shape = match n.cost {
                    Cost::Cheap => "ellipse",
                    Cost::Expensive => "box",
                };
                let label = if n.label.is_empty() {
                    n.id.clone()
                } else {
                    format!("{}\n{}", n.id, n.label)
                };
                let _ = writeln!(
                    s,
                    "{indent}{} [label={}, shape={shape}];",
                    dot_quote(&n.id),
                    dot_quote(&label)
                );
            }
            if stage.is_some() {
                s.push_str("  }\n");
            }
        }
        for &i in &self.topo {
            for d in &self.nodes[i].deps {
                let _ = writeln!(s, "  {} -> {};", dot_quote(d), dot_quote(&self.nodes[i].id));
            }
        }
        s.push_str("}\n");
        s
    }

    /// Mermaid flowchart (`flowchart LR`), nodes named `n<index>` with the
    /// id and label as text; cheap nodes rounded, expensive ones square.
    pub fn to_mermaid(&self) -> String {
        let mut s = String::from("flowchart LR\n");
        for &i in &self.topo {
            let n = &self.nodes[i];
            let text = if n.label.is_empty() {
                n.id.clone()
            } else {
                format!("{}<br/>{}", n.id, n.label)
            };
            let text = mermaid_escape(&text);
            match n.cost {
                Cost::Cheap => {
                    let _ = writeln!(s, "  n{i}(\"{text}\")");
                }
                Cost::Expensive => {
                    let _ = writeln!(s, "  n{i}[\"{text}\"]");
                }
            }
        }
        for &i in &self.topo {
            for d in &self.nodes[i].deps {
                let _ = writeln!(s, "  n{} --> n{i}", self.index[d]);
            }
        }
        s
    }
}

fn dot_quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn mermaid_escape(s: &str) -> String {
    // Mermaid has no backslash escapes inside quoted labels; it uses HTML
    // entities instead.
    s.replace('"', "#quot;").replace('\n', "<br/>")
}

/// Kahn's algorithm with a min-heap on declaration index. On a cycle returns
/// the indices that could not be ordered.
fn kahn(nodes: &[NodeSpec], index: &HashMap<NodeId, usize>) -> Result<Vec<usize>, Vec<usize>> {
    let mut indeg: Vec<usize> = nodes.iter().map(|n| n.deps.len()).collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        for d in &n.deps {
            dependents[index[d]].push(i);
        }
    }
    let mut heap: BinaryHeap<Reverse<usize>> = (0..nodes.len())
        .filter(|&i| indeg[i] == 0)
        .map(Reverse)
        .collect();
    let mut order = Vec::with_capacity(nodes.len());
    while let Some(Reverse(i)) = heap.pop() {
        order.push(i);
        for &j in &dependents[i] {
            indeg[j] -= 1;
            if indeg[j] == 0 {
                heap.push(Reverse(j));
            }
        }
    }
    if order.len() == nodes.len() {
        Ok(order)
    } else {
        Err((0..nodes.len()).filter(|&i| indeg[i] > 0).collect())
    }
}

/// Finds one cycle among `rest` (nodes Kahn could not order), following
/// dependency edges, and returns its ids starting at the lowest-declared
/// member with the first id repeated at the end.
fn find_cycle(nodes: &[NodeSpec], index: &HashMap<NodeId, usize>, rest: &[usize]) -> Vec<NodeId> {
    let in_rest: BTreeSet<usize> = rest.iter().copied().collect();
    // Every node left over has a dependency that is also left over (else its
    // in-degree would have reached zero), so walking "first leftover dep"
    // from any leftover node must revisit a node: that loop is a cycle.
    let mut pos: HashMap<usize, usize> = HashMap::new();
    let mut path = Vec::new();
    let mut cur = rest[0];
    loop {
        if let Some(&p) = pos.get(&cur) {
            let mut cycle: Vec<usize> = path[p..].to_vec();
            let min_at = cycle
                .iter()
                .enumerate()
                .min_by_key(|(_, v)| **v)
                .map(|(i, _)| i)
                .unwrap_or(0);
            cycle.rotate_left(min_at);
            let mut ids: Vec<NodeId> = cycle.iter().map(|&i| nodes[i].id.clone()).collect();
            ids.push(ids[0].clone());
            return ids;
        }
        pos.insert(cur, path.len());
        path.push(cur);
        cur = nodes[cur]
            .deps
            .iter()
            .map(|d| index[d])
            .find(|j| in_rest.contains(j))
            .expect("a node left over by Kahn has a left-over dependency");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(id: &str, deps: &[&str]) -> NodeSpec {
        NodeSpec {
            id: id.into(),
            kind: "t".into(),
            stage: None,
            cost: Cost::Cheap,
            deps: deps.iter().map(|s| s.to_string()).collect(),
            inputs: BTreeMap::new(),
            label: String::new(),
        }
    }

    #[test]
    fn cycle_is_named() {
        let err = Graph::new(vec![
            n("x", &[]),
            n("a", &["b", "x"]),
            n("b", &["c"]),
            n("c", &["a"]),
            n("d", &["a"]),
        ])
        .unwrap_err();
        assert_eq!(err.to_string(), "dependency cycle: a -> b -> c -> a");
        let err = Graph::new(vec![n("s", &["s"])]).unwrap_err();
        assert_eq!(err.to_string(), "dependency cycle: s -> s");
    }

    #[test]
    fn duplicate_and_unknown() {
        let err = Graph::new(vec![n("a", &[]), n("a", &[])]).unwrap_err();
        assert_eq!(err, GraphError::DuplicateId { id: "a".into() });
        let err = Graph::new(vec![n("a", &["zz"])]).unwrap_err();
        assert!(
            err.to_string().contains("`a`") && err.to_string().contains("`zz`"),
            "{err}"
        );
    }

    #[test]
    fn topo_and_closure() {
        let g = Graph::new(vec![
            n("d", &["b", "c"]),
            n("b", &["a"]),
            n("c", &["a"]),
            n("a", &[]),
            n("e", &[]),
        ])
        .unwrap();
        let ids: Vec<&str> = g.topo_order().iter().map(|n| n.id.as_str()).collect();
        assert_eq!(ids, ["a", "b", "c", "d", "e"]);
        let ids: Vec<&str> = g
            .upstream_closure(&["b".into()])
            .unwrap()
            .iter()
            .map(|n| n.id.as_str())
            .collect();
        assert_eq!(ids, ["a", "b"]);
        assert!(matches!(
            g.upstream_closure(&["q".into()]),
            Err(GraphError::UnknownTarget { .. })
        ));
        assert_eq!(g.dependents("a"), vec!["b", "c"]);
        let dot = g.to_dot();
        assert!(dot.contains("\"a\" -> \"b\";"), "{dot}");
        let mm = g.to_mermaid();
        assert!(
            mm.starts_with("flowchart LR") && mm.contains("n3 --> n1"),
            "{mm}"
        );
    }
}
