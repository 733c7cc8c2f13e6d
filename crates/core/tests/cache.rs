//! Cache atomicity, concurrent writers, the lock (threads and processes),
//! SIGKILL in the middle of a run, and gc.

mod common;

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Barrier, Mutex};
use std::time::{Duration, Instant};

use common::*;
use demflow_core::*;
use serde_json::json;

const CHILD_ENV: &str = "DEMFLOW_CORE_TEST_CHILD";

fn key_of(s: &str) -> Key {
    let mut m = BTreeMap::new();
    m.insert("s".to_string(), json!(s));
    node_key("k", &m, &BTreeMap::new()).unwrap()
}

fn put_text(cache: &Cache, key: &Key, text: &str) -> CachedOutput {
    let work = cache.new_work_dir().unwrap();
    std::fs::write(work.path().join("f.txt"), text).unwrap();
    put_work(cache, key, work, "n", json!({"text": text}), "f.txt").unwrap()
}

/// Seals `work` under `key` as node `node_id` of kind "k" with no inputs;
/// the output is `value` and the one file `file`.
fn put_work(
    cache: &Cache,
    key: &Key,
    work: WorkDir,
    node_id: &str,
    value: serde_json::Value,
    file: &str,
) -> Result<CachedOutput, CacheError> {
    let inputs = BTreeMap::new();
    let entry = NewEntry {
        node_id,
        kind: "k",
        inputs: &inputs,
        resolved: &inputs,
        wall_seconds: 0.0,
        cost: None,
    };
    cache.put(
        key,
        work,
        &Output {
            value,
            files: vec![file.into()],
        },
        entry,
    )
}

fn tmp_count(root: &Path) -> usize {
    std::fs::read_dir(root.join("tmp")).unwrap().count()
}

#[test]
fn put_get_and_crash_leftovers() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let k = key_of("a");
    assert!(cache.get(&k).unwrap().is_none());
    let put = put_text(&cache, &k, "hello");
    let got = cache.get(&k).unwrap().unwrap();
    assert_eq!(got, put);
    assert_eq!(std::fs::read_to_string(got.file("f.txt")).unwrap(), "hello");
    assert_eq!(
        got.dir,
        dir.path()
            .join("objects")
            .join(&k.as_str()[..2])
            .join(k.as_str())
    );
    assert_eq!(tmp_count(dir.path()), 0);

    // Simulate a run killed while building an entry: a half-written work
    // dir (files, meta.json, no output.json) and a finished-but-not-renamed one.
    let k2 = key_of("b");
    let half = dir.path().join("tmp").join("12345-1-0");
    std::fs::create_dir_all(&half).unwrap();
    std::fs::write(half.join("f.txt"), "partial").unwrap();
    std::fs::write(half.join("meta.json"), "{\"trunc").unwrap();
    // (A dead process's work dir is a plain directory: the OS released its
    // lock, and no drop guard ran.)
    let whole = dir.path().join("tmp").join("12345-2-0");
    std::fs::create_dir_all(&whole).unwrap();
    std::fs::write(whole.join("f.txt"), "x").unwrap();
    std::fs::write(whole.join("output.json"), "{}").unwrap();

    let reopened = Cache::open(dir.path()).unwrap();
    assert!(
        reopened.get(&k2).unwrap().is_none(),
        "no partial entry is visible"
    );
    assert_eq!(reopened.keys().unwrap(), vec![k.clone()]);
    assert_eq!(tmp_count(dir.path()), 2);
    let lock = reopened.lock_exclusive(false, |_| {}).unwrap();
    assert_eq!(
        tmp_count(dir.path()),
        0,
        "stale tmp dirs cleaned at the exclusive lock"
    );
    drop(lock);
    assert!(
        reopened.get(&k).unwrap().is_some(),
        "complete entries survive the cleaning"
    );
}

#[test]
fn reserved_and_escaping_file_names_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    for bad in [
        "output.json",
        "meta.json",
        "../x",
        "/etc/passwd",
        "a/../b",
        "",
    ] {
        let work = cache.new_work_dir().unwrap();
        let err = put_work(&cache, &key_of(bad), work, "n", json!(1), bad).unwrap_err();
        assert!(
            matches!(err, CacheError::BadOutputFile { .. }),
            "{bad}: {err}"
        );
    }
    assert!(cache.keys().unwrap().is_empty());
    assert_eq!(tmp_count(dir.path()), 0, "rejected work dirs are removed");
    // Nested names are fine.
    let work = cache.new_work_dir().unwrap();
    std::fs::create_dir_all(work.path().join("frames")).unwrap();
    std::fs::write(work.path().join("frames/0001.csv"), "1").unwrap();
    let o = put_work(
        &cache,
        &key_of("nested"),
        work,
        "n",
        json!(1),
        "frames/0001.csv",
    )
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(o.file("frames/0001.csv")).unwrap(),
        "1"
    );
}

#[test]
fn two_threads_putting_the_same_key() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    for round in 0..20 {
        let k = key_of(&format!("race{round}"));
        let barrier = Arc::new(Barrier::new(2));
        let results: Vec<CachedOutput> = std::thread::scope(|s| {
            let hs: Vec<_> = ["one", "two"]
                .into_iter()
                .map(|text| {
                    let (cache, k, barrier) = (&cache, &k, barrier.clone());
                    s.spawn(move || {
                        barrier.wait();
                        put_text(cache, k, text)
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        // Whoever renamed first wins; the other gets the winner's entry back.
        let on_disk = cache.get(&k).unwrap().unwrap();
        assert_eq!(results[0], on_disk, "round {round}");
        assert_eq!(results[1], on_disk, "round {round}");
        let text = std::fs::read_to_string(on_disk.file("f.txt")).unwrap();
        assert_eq!(
            on_disk.value,
            json!({ "text": text }),
            "value and files come from the same writer"
        );
    }
    assert_eq!(cache.keys().unwrap().len(), 20);
    assert_eq!(tmp_count(dir.path()), 0, "losers' work dirs are deleted");
}

#[test]
fn lock_contention_between_threads() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let held = cache.lock_exclusive(false, |_| {}).unwrap();
    let err = cache.lock_exclusive(false, |_| {}).unwrap_err();
    assert!(matches!(err, CacheError::Locked { .. }));
    assert!(
        err.to_string()
            .contains("another demflow run holds the cache"),
        "{err}"
    );

    // run refuses clearly without waiting ...
    let toy = Toy::new();
    let g = Graph::new(vec![node("a", "cat", Cost::Cheap, &[], json!(1))]).unwrap();
    let opts = RunOptions {
        namespace: "t".into(),
        wait_for_lock: false,
        ..RunOptions::default()
    };
    let err = run(&g, &toy, &cache, &[], &opts, &NoopObserver).unwrap_err();
    assert!(
        err.to_string()
            .contains("another demflow run holds the cache"),
        "{err}"
    );
    assert_eq!(toy.total_runs(), 0);

    // ... or waits, saying why, and proceeds once the holder lets go.
    let waited = Mutex::new(Vec::new());
    let opts = RunOptions {
        estimates: Default::default(),
        wait_for_lock: true,
        ..opts
    };
    std::thread::scope(|s| {
        let h = s.spawn(|| {
            run(&g, &toy, &cache, &[], &opts, &|e: RunEvent| {
                if let RunEvent::WaitingForLock { message } = e {
                    waited.lock().unwrap().push(message);
                }
            })
        });
        let t0 = Instant::now();
        while waited.lock().unwrap().is_empty() {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "waiter never reported waiting"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(toy.total_runs(), 0, "nothing runs while the lock is held");
        drop(held);
        let r = h.join().unwrap().unwrap();
        assert_eq!(ids(&r.ran), ["a"]);
    });
    assert!(waited.lock().unwrap()[0].contains("another demflow run holds the cache"));
}

/// Entry point for child processes spawned by the tests below; a no-op when
/// run as a normal test.
#[test]
fn child_process_entry() {
    let Ok(mode) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (what, root) = mode.split_once(':').unwrap();
    let root = PathBuf::from(root);
    let cache = Cache::open(&root).unwrap();
    match what {
        "hold_lock" => {
            let _lock = cache.lock_exclusive(false, |_| {}).unwrap();
            std::fs::write(root.join("holding"), "").unwrap();
            let t0 = Instant::now();
            while !root.join("release").exists() && t0.elapsed() < Duration::from_secs(30) {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        "hold_workdir" => {
            let work = cache.new_work_dir().unwrap();
            std::fs::write(work.path().join("f.txt"), "child").unwrap();
            std::fs::write(root.join("holding"), "").unwrap();
            let t0 = Instant::now();
            while !root.join("release").exists() && t0.elapsed() < Duration::from_secs(30) {
                std::thread::sleep(Duration::from_millis(10));
            }
            put_work(&cache, &key_of("child"), work, "c", json!(2), "f.txt").unwrap();
        }
        "slow_run" => {
            let toy = Toy::new();
            for i in 0..CHAIN {
                toy.set_delay(&format!("n{i}"), 150);
            }
            run_all(&chain(), &toy, &cache, 1, false);
        }
        other => panic!("unknown child mode {other}"),
    }
}

const CHAIN: usize = 8;

fn chain() -> Graph {
    let nodes = (0..CHAIN)
        .map(|i| {
            let prev = format!("n{}", i.wrapping_sub(1));
            let deps: Vec<&str> = if i == 0 { vec![] } else { vec![prev.as_str()] };
            node(&format!("n{i}"), "file", Cost::Expensive, &deps, json!(i))
        })
        .collect();
    Graph::new(nodes).unwrap()
}

fn spawn_child(mode: &str, root: &Path) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_process_entry",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, format!("{mode}:{}", root.display()))
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn lock_contention_between_processes() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("cache");
    let cache = Cache::open(&root).unwrap();
    let mut child = spawn_child("hold_lock", &root);
    wait_for("the child to take the lock", || {
        root.join("holding").exists()
    });
    assert!(matches!(
        cache.lock_exclusive(false, |_| {}),
        Err(CacheError::Locked { .. })
    ));
    let told = Mutex::new(String::new());
    std::thread::scope(|s| {
        let h = s.spawn(|| cache.lock_exclusive(true, |m| *told.lock().unwrap() = m.to_owned()));
        wait_for("the waiter to report", || !told.lock().unwrap().is_empty());
        std::fs::write(root.join("release"), "").unwrap();
        h.join().unwrap().unwrap();
    });
    assert!(
        told.into_inner()
            .unwrap()
            .contains("another demflow run holds the cache")
    );
    assert!(child.wait().unwrap().success());
}

#[test]
fn sigkill_mid_run_leaves_only_complete_entries_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("cache");
    let cache = Cache::open(&root).unwrap();
    let mut child = spawn_child("slow_run", &root);
    wait_for("three committed nodes", || {
        cache.keys().map(|k| k.len() >= 3).unwrap_or(false)
    });
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();

    let keys = cache.keys().unwrap();
    let done = keys.len();
    assert!(
        (3..CHAIN).contains(&done),
        "killed midway: {done} of {CHAIN} committed"
    );
    for k in &keys {
        let e = cache
            .get(k)
            .unwrap()
            .expect("every visible entry is complete");
        let text = std::fs::read_to_string(e.file("data.txt")).unwrap();
        assert_eq!(e.value, json!({ "out": text }));
        assert!(!e.dir.join("scratch.tmp").exists());
    }

    // The rerun reuses exactly the committed prefix of the chain.
    let toy = Toy::new();
    let r = run_all(&chain(), &toy, &cache, 2, false);
    assert!(r.success(), "{r:?}");
    assert_eq!(r.cached.len(), done);
    assert_eq!(r.ran.len(), CHAIN - done);
    for i in 0..CHAIN {
        assert_eq!(toy.runs(&format!("n{i}")), usize::from(i >= done), "n{i}");
    }
    assert_eq!(tmp_count(&root), 0);
    assert_eq!(cache.keys().unwrap().len(), CHAIN);
}

#[test]
fn gc_removes_unreferenced_entries() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g1 = Graph::new(vec![
        node("a", "file", Cost::Cheap, &[], json!(1)),
        node("b", "cat", Cost::Expensive, &["a"], json!(2)),
        node("c", "cat", Cost::Expensive, &[], json!(3)),
    ])
    .unwrap();
    let r1 = run_all(&g1, &toy, &cache, 1, false);
    let mut nodes = g1.nodes().to_vec();
    nodes[0].inputs.insert("v".into(), json!(10));
    let g2 = Graph::new(nodes).unwrap();
    run_all(&g2, &toy, &cache, 1, false);
    assert_eq!(cache.keys().unwrap().len(), 5);

    let live: HashSet<Key> = plan(&g2, &toy, &cache, &[], "t").unwrap().live_keys();
    assert_eq!(live.len(), 3);
    let dry = cache.gc(&live, true).unwrap();
    assert!(dry.dry_run);
    assert_eq!(dry.kept, 3);
    let mut gone: Vec<(&str, &Key)> = dry
        .removed
        .iter()
        .map(|e| (e.node_id.as_deref().unwrap(), &e.key))
        .collect();
    gone.sort();
    assert_eq!(
        gone,
        [("a", &r1.outputs["a"].key), ("b", &r1.outputs["b"].key)]
    );
    assert!(
        dry.removed.iter().all(|e| e.bytes > 0)
            && dry.bytes == dry.removed.iter().map(|e| e.bytes).sum::<u64>()
    );
    assert_eq!(cache.keys().unwrap().len(), 5, "dry run removes nothing");

    // Not while a run holds the lock.
    let held = cache.lock_exclusive(false, |_| {}).unwrap();
    assert!(matches!(
        cache.gc(&live, false),
        Err(CacheError::Locked { .. })
    ));
    drop(held);

    let real = cache.gc(&live, false).unwrap();
    assert!(!real.dry_run);
    assert_eq!(real.removed, dry.removed);
    let mut left = cache.keys().unwrap();
    left.sort();
    let mut want: Vec<Key> = live.into_iter().collect();
    want.sort();
    assert_eq!(left, want);
    assert!(plan(&g2, &toy, &cache, &[], "t").unwrap().is_up_to_date());
    assert_eq!(tmp_count(dir.path()), 0);
}

/// A work area (checkpoints of an evaluation that never committed) goes
/// with gc when its key is not live, and stays when it is: the next run
/// of the live campaign resumes from it.
#[test]
fn gc_removes_abandoned_work_areas_and_keeps_live_ones() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = Graph::new(vec![node("a", "file", Cost::Cheap, &[], json!(1))]).unwrap();
    let live: HashSet<Key> = plan(&g, &toy, &cache, &[], "t").unwrap().live_keys();
    let live_key = live.iter().next().unwrap().clone();
    let dead_key = Key::parse(&"ab".repeat(32)).unwrap();
    assert!(!live.contains(&dead_key));
    for k in [&live_key, &dead_key] {
        let w = cache.work_area(k);
        std::fs::create_dir_all(&w).unwrap();
        std::fs::write(w.join("checkpoint.bin"), [7u8; 100]).unwrap();
    }
    // Not a key: not the cache's, left alone.
    std::fs::create_dir_all(dir.path().join("work").join("notes")).unwrap();

    let dry = cache.gc(&live, true).unwrap();
    assert_eq!(dry.work_areas.len(), 1);
    assert_eq!(dry.work_areas[0].key, dead_key);
    assert_eq!(dry.work_areas[0].bytes, 100);
    assert_eq!(dry.bytes, 100);
    assert!(cache.work_area(&dead_key).is_dir(), "dry run removes nothing");

    let real = cache.gc(&live, false).unwrap();
    assert_eq!(real.work_areas, dry.work_areas);
    assert!(!cache.work_area(&dead_key).exists());
    assert!(cache.work_area(&live_key).join("checkpoint.bin").is_file());
    assert!(dir.path().join("work").join("notes").is_dir());
    assert_eq!(tmp_count(dir.path()), 0);
}

#[test]
fn damaged_entry_is_recomputed_and_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = Graph::new(vec![node("a", "file", Cost::Expensive, &[], json!(1))]).unwrap();
    let r = run_all(&g, &toy, &cache, 1, false);
    let entry = r.outputs["a"].dir.clone();
    std::fs::write(entry.join("output.json"), "{ not json").unwrap();
    let err = cache.get(&r.outputs["a"].key).unwrap_err();
    assert!(err.to_string().contains("output.json"), "{err}");

    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert!(
        matches!(p.get("a").unwrap().reason, Reason::Corrupt { .. }),
        "{:?}",
        p.get("a").unwrap().reason
    );
    assert_eq!(p.corrupt.len(), 1);
    assert_eq!(p.corrupt[0].node_id.as_deref(), Some("a"));
    let r2 = run_all(&g, &toy, &cache, 1, false);
    assert_eq!(ids(&r2.ran), ["a"]);
    let fixed = cache.get(&r.outputs["a"].key).unwrap().unwrap();
    assert_eq!(fixed.output_hash, r.outputs["a"].output_hash);
    assert_eq!(tmp_count(dir.path()), 0);
    // The damaged entry was moved aside, not deleted.
    assert_eq!(
        std::fs::read_dir(cache.quarantine_dir()).unwrap().count(),
        1
    );
}

/// A changed byte in an entry's data file (not its JSON) is found too: the
/// output hash covers every listed file's content. Only the damaged node
/// and nothing downstream (its recomputed output is the same) runs again.
#[test]
fn a_changed_output_file_is_never_used() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = Graph::new(vec![
        node("a", "file", Cost::Expensive, &[], json!(1)),
        node("b", "cat", Cost::Expensive, &["a"], json!(2)),
    ])
    .unwrap();
    let r = run_all(&g, &toy, &cache, 1, false);
    let data = r.outputs["a"].file("data.txt");
    let mut bytes = std::fs::read(&data).unwrap();
    bytes[0] ^= 0x01;
    std::fs::write(&data, bytes).unwrap();

    let err = cache.get(&r.outputs["a"].key).unwrap_err();
    assert!(err.to_string().contains("output hash mismatch"), "{err}");
    assert!(!cache.contains(&r.outputs["a"].key));
    let p = plan(&g, &toy, &cache, &[], "t").unwrap();
    assert!(p.get("a").unwrap().will_run);
    assert_eq!(p.get("a").unwrap().root_causes, ["corrupt:a"]);
    // plan moved nothing.
    assert!(!cache.quarantine_dir().exists());

    let events = Mutex::new(Vec::new());
    let opts = RunOptions {
        estimates: Default::default(),
        jobs: 1,
        keep_going: false,
        namespace: "t".into(),
        wait_for_lock: false,
    };
    let obs = |e: RunEvent| events.lock().unwrap().push(e);
    let r2 = run(&g, &toy, &cache, &[], &opts, &obs).unwrap();
    assert_eq!(ids(&r2.ran), ["a"]);
    assert_eq!(ids(&r2.cached), ["b"]);
    let ev = events.into_inner().unwrap();
    let q: Vec<&RunEvent> = ev
        .iter()
        .filter(|e| matches!(e, RunEvent::Quarantined { .. }))
        .collect();
    assert_eq!(q.len(), 1);
    if let RunEvent::Quarantined {
        id,
        corruption,
        moved_to,
    } = q[0]
    {
        assert_eq!(id, "a");
        assert_ne!(corruption.recorded, corruption.actual);
        let rec: serde_json::Value = serde_json::from_slice(
            &std::fs::read(moved_to.as_ref().unwrap().join("record.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(rec["node_id"], "a");
        assert_eq!(rec["recorded_hash"], json!(corruption.recorded));
    }
    assert!(cache.verify().unwrap().is_clean());
}

#[test]
fn live_work_dirs_survive_tmp_cleaning() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("cache");
    let cache = Cache::open(&root).unwrap();
    // Held in this process (a different open file than the cleaner's, so
    // the OS lock conflicts just as between processes).
    let live = cache.new_work_dir().unwrap();
    std::fs::write(live.path().join("f.txt"), "building").unwrap();
    // And one held by another, live process.
    let mut child = spawn_child("hold_workdir", &root);
    wait_for("the child's work dir", || root.join("holding").exists());
    let lock = cache.lock_exclusive(false, |_| {}).unwrap();
    assert_eq!(tmp_count(&root), 2, "both live work dirs kept");
    drop(lock);
    let o = put_work(&cache, &key_of("live"), live, "n", json!(1), "f.txt").unwrap();
    assert_eq!(
        std::fs::read_to_string(o.file("f.txt")).unwrap(),
        "building"
    );
    std::fs::write(root.join("release"), "").unwrap();
    assert!(
        child.wait().unwrap().success(),
        "the child committed its entry"
    );
    assert!(cache.get(&key_of("child")).unwrap().is_some());
    assert_eq!(tmp_count(&root), 0);
}

/// An evaluator that, like a batch worker in another process, commits the
/// entry itself and returns a placeholder.
struct SelfCommitting {
    root: PathBuf,
}

impl Evaluator for SelfCommitting {
    fn evaluate(
        &self,
        node: &NodeSpec,
        resolved: &BTreeMap<String, serde_json::Value>,
        _upstream: &BTreeMap<NodeId, &CachedOutput>,
        ctx: &EvalContext,
    ) -> Result<Output, NodeError> {
        let worker_cache = Cache::open(&self.root).map_err(|e| e.to_string())?;
        let work = worker_cache.new_work_dir().map_err(|e| e.to_string())?;
        std::fs::write(work.path().join("w.txt"), "from worker").unwrap();
        let entry = NewEntry {
            node_id: &node.id,
            kind: &node.kind,
            inputs: &node.inputs,
            resolved,
            wall_seconds: 2.5,
            cost: None,
        };
        worker_cache
            .put(
                ctx.key,
                work,
                &Output {
                    value: json!("worker"),
                    files: vec!["w.txt".into()],
                },
                entry,
            )
            .map_err(|e| e.to_string())?;
        Ok(Output::value(json!("placeholder")))
    }
}

#[test]
fn entry_committed_by_the_evaluator_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let g = Graph::new(vec![node("a", "sim", Cost::Expensive, &[], json!(1))]).unwrap();
    let ev = SelfCommitting {
        root: dir.path().to_path_buf(),
    };
    let r = run(&g, &ev, &cache, &[], &RunOptions::default(), &NoopObserver).unwrap();
    assert_eq!(ids(&r.ran), ["a"]);
    let a = &r.outputs["a"];
    assert_eq!(a.value, json!("worker"));
    assert_eq!(a.files, ["w.txt"]);
    assert_eq!(a.meta.wall_seconds, 2.5);
    assert_eq!(cache.keys().unwrap().len(), 1);
    assert_eq!(tmp_count(dir.path()), 0);
}

/// Caches written before verification (entry format 1: no `meta_hash`;
/// manifest format 1: no hash) stay usable: nothing is recomputed, and the
/// next run rewrites the legacy manifests with a hash.
#[test]
fn format_1_entries_and_manifests_are_still_read() {
    let dir = tempfile::tempdir().unwrap();
    let cache = Cache::open(dir.path()).unwrap();
    let toy = Toy::new();
    let g = Graph::new(vec![
        node("a", "file", Cost::Expensive, &[], json!(1)),
        node("b", "cat", Cost::Expensive, &["a"], json!(2)),
    ])
    .unwrap();
    let r = run_all(&g, &toy, &cache, 1, false);
    // Downgrade both entries and both manifests to format 1.
    for id in ["a", "b"] {
        let out = r.outputs[id].dir.join("output.json");
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("meta_hash").unwrap();
        std::fs::write(&out, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    }
    let mdir = dir.path().join("manifests").join("t");
    for e in std::fs::read_dir(&mdir).unwrap() {
        let p = e.unwrap().path();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        std::fs::write(&p, serde_json::to_vec_pretty(&v["manifest"]).unwrap()).unwrap();
    }
    let report = cache.verify().unwrap();
    assert!(report.is_clean(), "{:?}", report.findings);
    assert_eq!((report.entries_ok, report.legacy_manifests), (2, 2));
    assert!(plan(&g, &toy, &cache, &[], "t").unwrap().is_up_to_date());
    let again = run_all(&g, &toy, &cache, 1, false);
    assert!(again.ran.is_empty(), "{:?}", again.ran);
    let report = cache.verify().unwrap();
    assert_eq!((report.manifests_ok, report.legacy_manifests), (2, 0));
}
