//! Issue #16, the cache half: a damaged cache object is never used (verify
//! on read), `demflow cache verify` finds and quarantines damage, deleting
//! the lock file does not let a second run in, and `plan` writes nothing.
//!
//! Set-up as in the issue: a temp copy of `pipelines/`, the import engine
//! on `tests/data/iron-ore-import.csv`, a temp cache.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;

fn engine() -> String {
    format!(
        "import:{}",
        root().join("tests/data/iron-ore-import.csv").display()
    )
}

struct Setup {
    ws: Workspace,
    campaign: String,
    engine: String,
}

impl Setup {
    /// A fully run campaign.
    fn ran() -> Setup {
        let ws = Workspace::new();
        let campaign = ws.campaign().to_str().unwrap().to_owned();
        let s = Setup {
            ws,
            campaign,
            engine: engine(),
        };
        let r = s.cmd(&["run", "--json"]);
        assert!(r.status.success(), "{}", stderr(&r));
        s
    }

    /// `demflow <sub> CAMPAIGN --engine ... <rest>`.
    fn cmd(&self, args: &[&str]) -> Output {
        let mut a = vec![args[0], &self.campaign, "--engine", &self.engine];
        a.extend(&args[1..]);
        self.ws.demflow(&a)
    }

    fn plan(&self) -> Value {
        json(&self.cmd(&["plan", "--json"]))
    }

    fn params(&self) -> Output {
        let o = self.cmd(&["params", "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        o
    }

    fn entry_of(&self, plan: &Value, id: &str) -> PathBuf {
        let key = plan_node(plan, id)["key"].as_str().unwrap().to_owned();
        self.ws.cache().join("objects").join(&key[..2]).join(&key)
    }

    fn verify(&self, repair: bool) -> (Output, Value) {
        let mut a = vec!["cache", "verify", "--json"];
        if repair {
            a.push("--repair");
        }
        let o = self.ws.demflow(&a);
        let v = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}{}", stdout(&o), stderr(&o)));
        (o, v)
    }
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn strs(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_owned())
        .collect()
}

/// Changes one digit of the number at `pointer` in an entry's output.json
/// value, keeping it valid JSON: what a disk error or a hand edit does to a
/// result.
fn change_a_digit(output_json: &Path, pointer: &str) -> (f64, f64) {
    let mut v: Value = serde_json::from_slice(&std::fs::read(output_json).unwrap()).unwrap();
    let n = v["value"]
        .pointer_mut(pointer)
        .unwrap_or_else(|| panic!("no {pointer} in {}", output_json.display()));
    let before = n.as_f64().unwrap();
    let text = before.to_string();
    // Change the first non-zero digit: 0.6273 → 0.7273.
    let i = text.find(|c: char| c.is_ascii_digit() && c != '0').unwrap();
    let d = text.as_bytes()[i] - b'0';
    let mut changed = text.clone();
    changed.replace_range(i..i + 1, &(((d + 1) % 10).to_string()));
    let after: f64 = changed.parse().unwrap();
    *n = serde_json::json!(after);
    std::fs::write(output_json, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    (before, after)
}

fn quarantine_records(cache: &Path) -> Vec<Value> {
    let Ok(rd) = std::fs::read_dir(cache.join("quarantine")) else {
        return Vec::new();
    };
    rd.map(|e| {
        let p = e.unwrap().path().join("record.json");
        serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
    })
    .collect()
}

/// A corrupt simulation output, fit output and manifest: each is reported
/// (naming the node), never used, and `run` recomputes exactly the damaged
/// node; the parameters are then those of the undamaged cache.
#[test]
fn corrupt_objects_are_never_used_and_exactly_they_are_recomputed() {
    let s = Setup::ran();
    let good = s.params().stdout;
    let good_v: Value = serde_json::from_slice(&good).unwrap();
    let plan = s.plan();

    // (node, number changed in its output, the parameter it determines)
    for (id, pointer, param) in [
        (
            "sim/wall_friction/wall_shear/p2",
            "/responses/wall_friction_angle",
            "mu_pw_s",
        ),
        ("fit/density", "/parameters/rho_p/value", "rho_p"),
    ] {
        let entry = s.entry_of(&plan, id);
        let (before, after) = change_a_digit(&entry.join("output.json"), pointer);
        assert_ne!(before, after);

        // params neither prints nor uses the damaged value, and says why.
        let p = s.params();
        assert!(
            stderr(&p).contains(id) && stderr(&p).contains("corrupt"),
            "{id}: no warning naming the node: {}",
            stderr(&p)
        );
        let text = stdout(&p);
        assert!(
            !text.contains(&after.to_string()),
            "{id}: the damaged value {after} reached params: {text}"
        );
        // The parameter it determines is either the true one or not known
        // (its fit waits for the recomputation), never a value derived from
        // the damaged number.
        let shown: Value = serde_json::from_str(&text).unwrap();
        let value = &shown["parameters"][param]["value"];
        assert!(
            value.is_null() || *value == good_v["parameters"][param]["value"],
            "{id}: params shows {param} = {value}, true {}",
            good_v["parameters"][param]["value"]
        );

        // plan: will run, because the entry is corrupt; writes nothing.
        let pl = s.plan();
        let n = plan_node(&pl, id);
        assert_eq!(n["will_run"], true, "{id}: {n}");
        assert!(
            n["reason"]
                .as_str()
                .unwrap()
                .contains("cache entry corrupt"),
            "{id}: {}",
            n["reason"]
        );
        assert!(entry.join("output.json").is_file(), "plan moved the entry");

        // run: quarantines and recomputes exactly this node; its output is
        // the original one, so nothing downstream changes.
        let r = s.cmd(&["run", "--json"]);
        assert!(r.status.success(), "{}", stderr(&r));
        let rv: Value = serde_json::from_slice(&r.stdout).unwrap();
        assert_eq!(strs(&rv["ran"]), [id], "{id}: run recomputed other nodes");
        assert!(stderr(&r).contains(id), "{}", stderr(&r));
        let recs = quarantine_records(&s.ws.cache());
        let rec = recs
            .iter()
            .find(|r| r["node_id"] == id)
            .unwrap_or_else(|| panic!("{id}: no quarantine record in {recs:?}"));
        assert!(rec["recorded_hash"].is_string() && rec["actual_hash"].is_string());
        assert_ne!(rec["recorded_hash"], rec["actual_hash"]);
        assert_eq!(
            s.params().stdout,
            good,
            "{id}: params differ after the rerun"
        );
    }

    // A manifest: digit changed in its recorded output hash.
    let id = "fit/wall_friction";
    let mdir = s.ws.cache().join("manifests").join("iron-ore");
    let mpath = std::fs::read_dir(&mdir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let v: Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
            v["manifest"]["node_id"] == id
        })
        .expect("manifest of fit/wall_friction (format 2)");
    let text = std::fs::read_to_string(&mpath).unwrap();
    let at = text.find("\"updated_unix\": ").unwrap() + "\"updated_unix\": ".len();
    let mut damaged = text.clone();
    let d = damaged.as_bytes()[at];
    damaged.replace_range(at..at + 1, if d == b'1' { "2" } else { "1" });
    std::fs::write(&mpath, damaged).unwrap();
    let pl = s.cmd(&["plan"]);
    assert!(
        stderr(&pl).contains("manifest of node fit/wall_friction is corrupt"),
        "{}",
        stderr(&pl)
    );
    let r = s.cmd(&["run", "--json"]);
    let rv: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(
        strs(&rv["ran"]),
        Vec::<String>::new(),
        "a manifest is no result"
    );
    assert!(stderr(&r).contains(id), "{}", stderr(&r));
    assert!(
        quarantine_records(&s.ws.cache())
            .iter()
            .any(|r| r["node_id"] == id && r["object"]["type"] == "manifest")
    );
    // Rewritten, verified again.
    let (o, v) = s.verify(false);
    assert!(o.status.success(), "{v}");
    assert_eq!(s.params().stdout, good);
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files_under(&p, out);
        } else {
            out.push(p);
        }
    }
}

/// One flipped bit in each of 50 random entries (seeded): `cache verify`
/// names every one of them; `--repair` and `run` give back a cache whose
/// `params` are byte-identical to the original's.
#[test]
fn cache_verify_finds_fifty_flipped_bytes_and_repair_plus_run_restores() {
    let s = Setup::ran();
    let good = s.params().stdout;
    let (o, v) = s.verify(false);
    assert!(o.status.success(), "fresh cache not clean: {v}");
    let total = v["report"]["entries_ok"].as_u64().unwrap() as usize;
    assert!(total > 50, "only {total} entries");

    let objects = s.ws.cache().join("objects");
    let mut entries: Vec<PathBuf> = Vec::new();
    for shard in std::fs::read_dir(&objects).unwrap() {
        for e in std::fs::read_dir(shard.unwrap().path()).unwrap() {
            entries.push(e.unwrap().path());
        }
    }
    entries.sort();
    let mut rng = Lcg(16);
    let mut damaged = BTreeSet::new();
    while damaged.len() < 50 {
        let entry = entries[rng.below(entries.len())].clone();
        if damaged.contains(&entry) {
            continue;
        }
        let mut files = Vec::new();
        files_under(&entry, &mut files);
        files.sort();
        let f = &files[rng.below(files.len())];
        let mut bytes = std::fs::read(f).unwrap();
        let at = rng.below(bytes.len());
        bytes[at] ^= 1 << rng.below(8);
        std::fs::write(f, bytes).unwrap();
        damaged.insert(entry);
    }

    let (o, v) = s.verify(false);
    assert_eq!(o.status.code(), Some(1), "{v}");
    let found: BTreeSet<PathBuf> = v["report"]["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f["corruption"]["path"].as_str().unwrap()))
        .collect();
    assert_eq!(
        found, damaged,
        "verify must name exactly the damaged entries"
    );
    assert_eq!(
        v["report"]["entries_ok"].as_u64().unwrap() as usize,
        total - 50
    );

    let (o, v) = s.verify(true);
    assert!(o.status.success(), "{v}");
    assert_eq!(quarantine_records(&s.ws.cache()).len(), 50);
    let (o, v) = s.verify(false);
    assert!(o.status.success(), "not clean after --repair: {v}");

    let r = s.cmd(&["run", "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(s.params().stdout, good);
    let (o, v) = s.verify(false);
    assert!(o.status.success(), "{v}");
    assert_eq!(v["report"]["entries_ok"].as_u64().unwrap() as usize, total);
}

/// `cache verify` also reports partial entries and orphans, and its exit
/// status says whether the cache is clean.
#[test]
fn cache_verify_reports_partial_and_orphaned_objects() {
    let s = Setup::ran();
    let plan = s.plan();
    let entry = s.entry_of(&plan, "sim/density/bulk_density/p1");
    std::fs::remove_file(entry.join("output.json")).unwrap();
    let stray = s.ws.cache().join("objects").join("zz");
    std::fs::create_dir_all(&stray).unwrap();
    let extra = s.entry_of(&plan, "fit/density").join("notes.txt");
    std::fs::write(&extra, "hand-written").unwrap();
    let (o, v) = s.verify(false);
    assert_eq!(o.status.code(), Some(1));
    let kinds: BTreeSet<(String, String)> = v["report"]["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["kind"].as_str().unwrap().to_owned(),
                f["corruption"]["path"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    let want: BTreeSet<(String, String)> = [
        ("partial", entry.display().to_string()),
        ("orphaned", stray.display().to_string()),
        ("orphaned", extra.display().to_string()),
    ]
    .into_iter()
    .map(|(a, b)| (a.to_owned(), b))
    .collect();
    assert_eq!(kinds, want);
    let (o, _) = s.verify(true);
    assert!(o.status.success());
    let (o, v) = s.verify(false);
    assert!(o.status.success(), "{v}");
}

/// Deleting `cache/lock` during a run used to let a second run start at
/// once and compute the same simulations alongside the first. Now the
/// second run waits (saying so on stderr, not a terminal here) or, with
/// `--no-wait`, refuses; it then computes nothing twice.
#[test]
fn deleting_the_lock_file_mid_run_does_not_let_a_second_run_in() {
    let ws = Workspace::new();
    let campaign = ws.campaign();
    let c = campaign.to_str().unwrap();
    let engine = engine();
    let mut first = ws.spawn_env(
        &["run", c, "cohesion", "--engine", &engine, "--jobs", "2"],
        &[("DEMFLOW_IMPORT_DELAY_MS", "100")],
    );
    let t = Instant::now();
    while scan_objects(&ws.cache()).0 < 2 {
        assert!(t.elapsed() < Duration::from_secs(60), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::fs::remove_file(ws.cache().join("lock")).unwrap();

    let refused = ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--no-wait"]);
    assert!(!refused.status.success(), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("another demflow run holds"),
        "{}",
        stderr(&refused)
    );

    let second = ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--json"]);
    let first_ok = first.wait().unwrap().success();
    assert!(first_ok);
    assert!(
        stderr(&second).contains("waiting: another demflow run holds the cache"),
        "the wait message must reach a non-terminal stderr: {}",
        stderr(&second)
    );
    let v: Value = serde_json::from_slice(&second.stdout).unwrap();
    assert_eq!(v["success"], true);
    assert_eq!(v["simulations_ran"], 0, "a simulation was computed twice");
}

/// `plan` (and `params`) on a cache path that does not exist create nothing.
#[test]
fn planning_on_a_new_cache_path_writes_nothing() {
    let ws = Workspace::new();
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let engine = engine();
    let fresh = ws.path("new-cache");
    let f = fresh.to_str().unwrap();
    for sub in ["plan", "params"] {
        let o = ws.demflow(&[sub, c, "--engine", &engine, "--cache", f]);
        assert!(o.status.success(), "{sub}: {}", stderr(&o));
        assert!(!fresh.exists(), "{sub} created {}", fresh.display());
    }
}
