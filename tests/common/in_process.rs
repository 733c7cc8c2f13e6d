//! Helpers of the in-process tests on SYNTHETIC engines (known response
//! functions plus seeded noise, not DEM results): the real validation,
//! expansion, evaluator, executor and cache run; only the engine is
//! synthetic.

use std::path::Path;

use demflow::campaign;
use demflow::eval::DemflowEvaluator;
use demflow::expand::expand;
use demflow_core::{Cache, Graph, NoopObserver, RunOptions, RunReport};
use demflow_engine_api::Engine;

/// A standard normal from a hash of `parts` (Box–Muller).
pub fn normal(domain: &str, parts: &[u64], text: &str) -> f64 {
    let mut h = blake3::Hasher::new();
    h.update(domain.as_bytes());
    for p in parts {
        h.update(&p.to_le_bytes());
    }
    h.update(text.as_bytes());
    let b = h.finalize();
    let u = |i: usize| {
        let v = u64::from_le_bytes(b.as_bytes()[8 * i..8 * i + 8].try_into().unwrap());
        ((v >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    };
    (-2.0 * u(0).ln()).sqrt() * (2.0 * std::f64::consts::PI * u(1)).cos()
}

/// A cache on a RAM disk where there is one: replication studies commit
/// thousands of entries, each fsynced.
pub fn scratch() -> tempfile::TempDir {
    match Path::new("/dev/shm").is_dir() {
        true => tempfile::tempdir_in("/dev/shm").unwrap_or_else(|_| tempfile::tempdir().unwrap()),
        false => tempfile::tempdir().unwrap(),
    }
}

/// Runs campaign `text` (written as `dir/campaign.yaml`) to its parameter
/// set on `engine`, one job at a time, with the cache in `dir/cache`;
/// panics unless every node succeeded.
pub fn run_campaign(dir: &Path, text: &str, engine: &dyn Engine) -> RunReport {
    let path = dir.join("campaign.yaml");
    let c = campaign::parse_str(text, &path).unwrap();
    let x = expand(&c, engine).unwrap();
    let graph = Graph::new(x.nodes.clone()).unwrap();
    let cache = Cache::open(dir.join("cache")).unwrap();
    let ev = DemflowEvaluator::new(&c, engine, &x);
    let opts = RunOptions {
        estimates: Default::default(),
        jobs: 1,
        keep_going: false,
        namespace: c.name.clone(),
        wait_for_lock: true,
    };
    let report = demflow_core::run(
        &graph,
        &ev,
        &cache,
        &["params".to_string()],
        &opts,
        &NoopObserver,
    )
    .unwrap();
    assert!(report.success(), "{:?}", report.failed);
    report
}
