//! Toy evaluators and graph builders shared by the integration tests.
#![allow(dead_code)]

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use demflow_core::*;
use serde_json::{Value, json};

/// A node of kind `kind` with static input `v`.
pub fn node(id: &str, kind: &str, cost: Cost, deps: &[&str], v: Value) -> NodeSpec {
    let mut inputs = BTreeMap::new();
    inputs.insert("v".to_string(), v);
    NodeSpec {
        id: id.into(),
        kind: kind.into(),
        stage: None,
        cost,
        deps: deps.iter().map(|s| s.to_string()).collect(),
        inputs,
        label: format!("toy {id}"),
    }
}

/// Toy evaluator. Kinds:
/// * `cat`: out = deps' `out` joined by `,` then `|v`, then `#<hash>` per `file:` input;
/// * `parity`: out = (v as integer) mod 2, so different inputs can give the same output;
/// * `pick`: like `cat`, but `resolve` picks `param:x` = the single dependency's `out`
///   (like a simulation picking a parameter from a fit) instead of output hashes;
/// * `file`: like `cat`, and also writes `data.txt` with the same text.
///
/// Counts evaluations per id (run and plan separately) and the peak number
/// of concurrent evaluations.
#[derive(Default)]
pub struct Toy {
    pub run_counts: Mutex<HashMap<String, usize>>,
    pub plan_counts: Mutex<HashMap<String, usize>>,
    pub fail: Mutex<HashSet<String>>,
    pub panic_on: Mutex<HashSet<String>>,
    pub delay: Mutex<HashMap<String, Duration>>,
    pub keys: Mutex<HashMap<String, Key>>,
    pub current: AtomicUsize,
    pub peak: AtomicUsize,
}

impl Toy {
    pub fn new() -> Toy {
        Toy::default()
    }
    pub fn runs(&self, id: &str) -> usize {
        self.run_counts
            .lock()
            .unwrap()
            .get(id)
            .copied()
            .unwrap_or(0)
    }
    pub fn total_runs(&self) -> usize {
        self.run_counts.lock().unwrap().values().sum()
    }
    pub fn plans(&self, id: &str) -> usize {
        self.plan_counts
            .lock()
            .unwrap()
            .get(id)
            .copied()
            .unwrap_or(0)
    }
    pub fn set_fail(&self, id: &str, on: bool) {
        let mut f = self.fail.lock().unwrap();
        if on {
            f.insert(id.into());
        } else {
            f.remove(id);
        }
    }
    pub fn set_delay(&self, id: &str, ms: u64) {
        self.delay
            .lock()
            .unwrap()
            .insert(id.into(), Duration::from_millis(ms));
    }
}

fn text_of(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

impl Evaluator for Toy {
    fn resolve(
        &self,
        node: &NodeSpec,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
    ) -> Result<BTreeMap<String, Value>, NodeError> {
        if node.kind == "pick" {
            let dep = node.deps.first().ok_or("pick needs one dependency")?;
            let up = upstream
                .get(dep)
                .ok_or_else(|| NodeError::new(format!("no output for {dep}")))?;
            let mut r = BTreeMap::new();
            r.insert("param:x".to_string(), up.value["out"].clone());
            return Ok(r);
        }
        Ok(default_resolve(node, upstream))
    }

    fn evaluate(
        &self,
        node: &NodeSpec,
        _resolved: &BTreeMap<String, Value>,
        upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let counts = if ctx.planning {
            &self.plan_counts
        } else {
            &self.run_counts
        };
        *counts.lock().unwrap().entry(node.id.clone()).or_default() += 1;
        self.keys
            .lock()
            .unwrap()
            .insert(node.id.clone(), ctx.key.clone());
        if self.panic_on.lock().unwrap().contains(&node.id) {
            panic!("toy panic in {}", node.id);
        }
        let now = self.current.fetch_add(1, Ordering::SeqCst) + 1;
        self.peak.fetch_max(now, Ordering::SeqCst);
        let delay = self.delay.lock().unwrap().get(&node.id).copied();
        if let Some(d) = delay {
            ctx.report(Some(0.5), "sleeping");
            std::thread::sleep(d);
        }
        self.current.fetch_sub(1, Ordering::SeqCst);
        if self.fail.lock().unwrap().contains(&node.id) {
            return Err(NodeError::new(format!("toy failure in {}", node.id))
                .with_detail("because the test said so"));
        }
        let v = &node.inputs["v"];
        let out = match node.kind.as_str() {
            "parity" => json!(v.as_i64().ok_or("parity needs an integer v")? % 2),
            _ => {
                let ups: Vec<String> = node
                    .deps
                    .iter()
                    .map(|d| text_of(&upstream[d].value["out"]))
                    .collect();
                // A lab-like node's output depends on the files it reads.
                let files: String = node
                    .inputs
                    .iter()
                    .filter(|(k, _)| k.starts_with("file:"))
                    .map(|(_, h)| format!("#{}", text_of(h)))
                    .collect();
                json!(format!("{}|{}{files}", ups.join(","), text_of(v)))
            }
        };
        let mut files = Vec::new();
        if node.kind == "file" {
            std::fs::write(ctx.work_dir.join("data.txt"), text_of(&out))
                .map_err(|e| e.to_string())?;
            std::fs::write(ctx.work_dir.join("scratch.tmp"), "not listed")
                .map_err(|e| e.to_string())?;
            files.push("data.txt".to_string());
        }
        Ok(Output {
            value: json!({ "out": out }),
            files,
        })
    }
}

/// Runs with defaults (1 job, namespace `t`).
pub fn run_all(
    graph: &Graph,
    toy: &Toy,
    cache: &Cache,
    jobs: usize,
    keep_going: bool,
) -> RunReport {
    let opts = RunOptions {
        estimates: Default::default(),
        jobs,
        keep_going,
        namespace: "t".into(),
        wait_for_lock: false,
    };
    run(graph, toy, cache, &[], &opts, &NoopObserver).expect("run sets up")
}

pub fn ids(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}
