//! The worker without a scheduler: commit, marker, key check, upstream files.

use std::collections::BTreeMap;

use demflow_core::{
    Cache, CachedOutput, Cost, EvalContext, Evaluator, NodeError, NodeId, NodeSpec, Output,
    node_key,
};
use demflow_slurm::{JobSpec, execute_job, fail_job, records::RECORD_FORMAT};
use serde_json::{Value, json};

/// Writes `x` into `x.txt`; fails for `x = 13`.
struct Writer;

impl Evaluator for Writer {
    fn evaluate(
        &self,
        node: &NodeSpec,
        _resolved: &BTreeMap<String, Value>,
        _upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let x = node.inputs["x"].as_f64().unwrap();
        if x == 13.0 {
            return Err(NodeError::new("13 is unphysical"));
        }
        std::fs::create_dir_all(ctx.work_dir.join("sub")).unwrap();
        std::fs::write(ctx.work_dir.join("sub/x.txt"), x.to_string()).unwrap();
        Ok(Output {
            value: json!({ "x": x }),
            files: vec!["sub/x.txt".into()],
        })
    }
}

fn spec(cache: &Cache, x: f64) -> JobSpec {
    let node = NodeSpec {
        id: format!("n{x}"),
        kind: "w".into(),
        stage: None,
        cost: Cost::Expensive,
        deps: vec![],
        inputs: BTreeMap::from([("x".to_string(), json!(x))]),
        label: String::new(),
    };
    let key = node_key(&node.kind, &node.inputs, &BTreeMap::new()).unwrap();
    JobSpec {
        format: RECORD_FORMAT,
        node,
        key,
        resolved: BTreeMap::new(),
        upstream: BTreeMap::new(),
        cache_dir: cache.root().to_path_buf(),
        app: Value::Null,
    }
}

#[test]
fn success_commits_then_marks_and_a_second_run_reuses_the_entry() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = Cache::open(tmp.path()).unwrap();
    let s = spec(&cache, 2.0);
    s.job_dir().write_spec(&s).unwrap();
    let reloaded = JobSpec::load(&s.job_dir().spec_path()).unwrap();
    assert_eq!(reloaded, s);
    let out = execute_job(&s, &s.node, &Writer, &|_| {}).unwrap();
    assert_eq!(out.value, json!({ "x": 2.0 }));
    let hit = cache.get(&s.key).unwrap().unwrap();
    assert_eq!(std::fs::read_to_string(hit.file("sub/x.txt")).unwrap(), "2");
    let m = s.job_dir().marker().unwrap().unwrap();
    assert!(m.success && m.error.is_none());
    assert_eq!(m.output_hash.as_deref(), Some(hit.output_hash.as_str()));
    // No work dir is left behind in the job dir, nothing in tmp/.
    let leftovers: Vec<_> = std::fs::read_dir(s.job_dir().path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("work-"))
        .collect();
    assert!(leftovers.is_empty());
    assert_eq!(
        std::fs::read_dir(tmp.path().join("tmp")).unwrap().count(),
        0
    );
    // A duplicate worker finds the entry and does not evaluate again.
    let again = execute_job(&s, &s.node, &Writer, &|_| {}).unwrap();
    assert_eq!(again.output_hash, hit.output_hash);
}

#[test]
fn failure_and_changed_campaign_write_failure_markers() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = Cache::open(tmp.path()).unwrap();
    let s = spec(&cache, 13.0);
    let e = execute_job(&s, &s.node, &Writer, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("13 is unphysical") && e.contains("n13"), "{e}");
    let m = s.job_dir().marker().unwrap().unwrap();
    assert!(!m.success);
    assert_eq!(m.exit_status, 1);
    assert!(m.error.unwrap().contains("13 is unphysical"));
    assert!(!cache.contains(&s.key));

    // The campaign changed: the node now has another key.
    let s = spec(&cache, 3.0);
    let mut now = s.node.clone();
    now.inputs.insert("x".into(), json!(4.0));
    let e = execute_job(&s, &now, &Writer, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("changed since submission"), "{e}");
    assert!(!cache.contains(&s.key));

    fail_job(&s, "campaign does not load").unwrap();
    assert_eq!(
        s.job_dir().marker().unwrap().unwrap().error.as_deref(),
        Some("campaign does not load")
    );
}
