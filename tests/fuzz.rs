//! Bounded fuzzing of every input parser: the campaign loader (YAML →
//! validated campaign → expansion into nodes), every lab-test parser and
//! the import engine's results file. Every input must give `Ok` or a
//! diagnostic: never a panic, never a hang.
//!
//! Inputs mix random bytes with mutations of the real files in `pipelines/`
//! (bytes flipped, structural tokens inserted, ranges deleted, duplicated or
//! repeated, truncation), so most inputs get past the tokenizer and deep
//! into validation. The seed is fixed, so a run is reproducible.
//!
//! Longer by hand (case count per target, and another seed):
//!
//!     DEMFLOW_FUZZ_CASES=200000 DEMFLOW_FUZZ_SEED=7 cargo test --release --test fuzz
//!
//! A hang is caught by a watchdog: no progress for [`HANG_SECONDS`] prints
//! the input and aborts the test binary.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, LazyLock, Mutex};
use std::time::Duration;

use proptest::collection::vec;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

/// Seconds one input may take before the watchdog calls it a hang (the
/// slowest valid input, a whole campaign expanded, takes milliseconds).
const HANG_SECONDS: u64 = 20;

/// Cases per target: `DEMFLOW_FUZZ_CASES`, else `default`.
fn cases(default: u32) -> u32 {
    match std::env::var("DEMFLOW_FUZZ_CASES") {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("DEMFLOW_FUZZ_CASES=`{v}`: expected a whole number")),
        Err(_) => default,
    }
}

fn runner(default_cases: u32) -> TestRunner {
    let seed = match std::env::var("DEMFLOW_FUZZ_SEED") {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("DEMFLOW_FUZZ_SEED=`{v}`: expected a whole number")),
        Err(_) => 16,
    };
    TestRunner::new(Config {
        cases: cases(default_cases),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        // A panic found is shrunk to a small input, within bounds.
        max_shrink_iters: 2000,
        ..Config::default()
    })
}

/// Aborts the process with the current input printed when a case makes no
/// progress for [`HANG_SECONDS`].
struct Watchdog {
    done: Arc<AtomicU64>,
    current: Arc<Mutex<Vec<u8>>>,
}

impl Watchdog {
    fn new(name: &'static str) -> Watchdog {
        let done = Arc::new(AtomicU64::new(0));
        let current = Arc::new(Mutex::new(Vec::new()));
        let (d, c) = (done.clone(), current.clone());
        std::thread::spawn(move || {
            let mut last = u64::MAX - 1;
            loop {
                std::thread::sleep(Duration::from_secs(HANG_SECONDS));
                let now = d.load(Ordering::SeqCst);
                if now == u64::MAX {
                    return;
                }
                if now == last {
                    let input = c.lock().map(|b| b.clone()).unwrap_or_default();
                    eprintln!(
                        "{name}: no progress for {HANG_SECONDS} s (a hang) on input:\n{}",
                        String::from_utf8_lossy(&input)
                    );
                    std::process::abort();
                }
                last = now;
            }
        });
        Watchdog { done, current }
    }

    fn start(&self, input: &[u8]) {
        if let Ok(mut c) = self.current.lock() {
            c.clear();
            c.extend_from_slice(input);
        }
    }

    fn finish(&self) {
        self.done.fetch_add(1, Ordering::SeqCst);
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.done.store(u64::MAX, Ordering::SeqCst);
    }
}

/// One mutation of a seed file; positions are taken modulo the length.
#[derive(Debug, Clone)]
enum Op {
    Flip(usize, u8),
    Token(usize, usize),
    Repeat(usize, usize, u16),
    Delete(usize, usize),
    Duplicate(usize, usize, usize),
    Truncate(usize),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Op::Flip(p, b)),
        4 => (any::<usize>(), any::<usize>()).prop_map(|(p, t)| Op::Token(p, t)),
        1 => (any::<usize>(), any::<usize>(), 1u16..2000).prop_map(|(p, t, n)| Op::Repeat(p, t, n)),
        2 => (any::<usize>(), 0usize..80).prop_map(|(p, n)| Op::Delete(p, n)),
        1 => (any::<usize>(), 0usize..400, any::<usize>()).prop_map(|(p, n, q)| Op::Duplicate(p, n, q)),
        1 => any::<usize>().prop_map(Op::Truncate),
    ]
}

fn mutate(seed: &[u8], ops: &[Op], tokens: &[&[u8]]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for op in ops {
        let at = |p: usize, b: &Vec<u8>| p % (b.len() + 1);
        match op {
            Op::Flip(p, x) if !b.is_empty() => {
                let i = p % b.len();
                b[i] ^= x | 1;
            }
            Op::Flip(..) => {}
            Op::Token(p, t) => {
                let i = at(*p, &b);
                let tok = tokens[t % tokens.len()];
                b.splice(i..i, tok.iter().copied());
            }
            Op::Repeat(p, t, n) => {
                let i = at(*p, &b);
                let tok = tokens[t % tokens.len()].repeat(*n as usize);
                b.splice(i..i, tok);
            }
            Op::Delete(p, n) => {
                let i = at(*p, &b);
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Op::Duplicate(p, n, q) => {
                let i = at(*p, &b);
                let j = (i + n).min(b.len());
                let piece = b[i..j].to_vec();
                let k = at(*q, &b);
                b.splice(k..k, piece);
            }
            Op::Truncate(p) => {
                let i = at(*p, &b);
                b.truncate(i);
            }
        }
    }
    b
}

/// Random bytes (1 in 5) or a mutated seed file.
fn input(
    seeds: &'static [Vec<u8>],
    tokens: &'static [&'static [u8]],
) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        1 => vec(any::<u8>(), 0..512),
        4 => (0..seeds.len(), vec(op(), 1..4))
            .prop_map(move |(i, ops)| mutate(&seeds[i], &ops, tokens)),
    ]
}

/// Runs `check` on every generated input under the watchdog; a panic
/// inside fails the case (proptest catches it and shrinks the input).
fn fuzz(
    name: &'static str,
    default_cases: u32,
    strategy: impl Strategy<Value = Vec<u8>>,
    check: impl Fn(&[u8]),
) {
    let dog = Watchdog::new(name);
    let result = runner(default_cases).run(&strategy, |bytes| {
        dog.start(&bytes);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&bytes)));
        dog.finish();
        r.map_err(|p| {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            TestCaseError::fail(format!("panicked: {msg}"))
        })
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}

fn pipelines() -> PathBuf {
    common::root().join("pipelines")
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const YAML_TOKENS: &[&[u8]] = &[
    b": ",
    b"- ",
    b"\n",
    b"\n  ",
    b"\n    - ",
    b"[",
    b"]",
    b"{",
    b"}",
    b",",
    b"&a ",
    b"*a",
    b"<<: *a\n",
    b"!!str ",
    b"!!binary ",
    b"? ",
    b"|\n",
    b">-\n",
    b"'",
    b"\"",
    b"\\u",
    b"\t",
    b"~",
    b"null",
    b".nan",
    b".inf",
    b"-.inf",
    b"1e400",
    b"-1",
    b"0",
    b"0x1F",
    b"1_000",
    b"18446744073709551616",
    b"-9223372036854775809",
    b"4294967295",
    b"---\n",
    b"...\n",
    b"%YAML 1.2\n",
    b"\xef\xbb\xbf",
    b"\xff",
    b"#",
    b" # c\n",
    b"stages",
    b"levels",
    b"points",
    b"ccd: {lower: [0.3, 0.3], upper: [0.9, 0.9], round: 99}",
    b"round: 4294967295",
    b"replicates: 0",
    b"replicates: 4294967295",
    b"settings: {container: large}",
    b"preset",
    b"file: ",
    b"/dev/zero",
    b"../../../../etc/passwd",
    b"kind: ",
    b"wall_shear_series",
    b"steps: [{step: 1}, {start_s: 1, end_s: 0}]",
    b"set: {rho_p: 0}",
    b"vary: {}",
    b"material: moist",
    b"calibrates: [mu_pp_s, mu_pp_s]",
    b"fit: {surface: 2}",
    b"fit: {order: 3}",
    b"target: {value: 1e308}",
    b"uncertainty: -1",
    b"provisional: ",
    b"stage: ",
    b"literature: ",
    b"lab: drop_pp.",
    b"spheres: []",
    b"radius: 0",
    b"center: [0, 0]",
];

const CSV_TOKENS: &[&[u8]] = &[
    b",",
    b"\n",
    b"\r\n",
    b"\r",
    b"\"",
    b"\"\"",
    b" ",
    b"#",
    b"nan",
    b"NaN",
    b"inf",
    b"-inf",
    b"1e309",
    b"-1e309",
    b"1e-320",
    b"-0",
    b"0",
    b"-1",
    b"1",
    b"90",
    b"89.9999999",
    b"-90",
    b"1e15",
    b"18446744073709551616",
    b"-18446744073709551617",
    b"",
    b"\xff",
    b"\xef\xbb\xbf",
    b"\0",
    b"dry",
    b"moist_1.2pct",
    b"full_pipe",
    b"split_pipe",
    b"pipe_diameter_94mm",
    b"experiment",
    b"step",
    b"time_s",
    b"shear_force_n",
    b"normal_force_n",
    b"replicates",
    b"mean_deg",
    b"min_deg",
    b"max_deg",
    b"material",
    b"mass_kg",
    b"flow_time_s",
    b"size_min_mm",
    b"size_max_mm",
    b"retained_mass_kg",
    b"rig",
    b"settings.container",
    b"settings.fill_params.mu_pp_s",
    b"settings.preset",
    b"large",
    b"bulk_density",
    b"silo",
    b"mu_pp_s",
    b"repose_angle",
    b"true",
];

// ---------------------------------------------------------------- campaign

static CAMPAIGNS: LazyLock<Vec<Vec<u8>>> = LazyLock::new(|| {
    let mut v = vec![
        read(&pipelines().join("iron-ore.yaml")),
        read(&pipelines().join("iron-ore-quick.yaml")),
    ];
    // A flow-style (JSON-like) seed: long lines, other tokenizer paths.
    let text = String::from_utf8(v[0].clone()).unwrap();
    let flow: String = text
        .lines()
        .filter(|l| l.trim_start().starts_with("- {"))
        .map(|l| l.trim_start().trim_start_matches("- "))
        .collect::<Vec<_>>()
        .join(", ");
    v.push(format!("campaign: flow\nparticle: {{spheres: [{{center: [0, 0, 0], radius: 1e-3}}]}}\nparameters: {{}}\nverification: [{flow}]\n").into_bytes());
    v
});

#[test]
fn the_campaign_loader_never_panics() {
    // Lab files next to the campaign, so that valid inputs get expanded.
    let ws = common::Workspace::new();
    let path = ws.campaign();
    let engine = demflow_rigs::EmbeddedEngine::new();
    // How deep the inputs get: text, validated campaign, expanded graph.
    let depth = [(); 3].map(|_| std::sync::atomic::AtomicUsize::new(0));
    fuzz("campaign", 2000, input(&CAMPAIGNS, YAML_TOKENS), |bytes| {
        // The loader rejects non-UTF-8 files before parsing; repair the
        // bytes so that every input reaches the parser.
        let text = String::from_utf8_lossy(bytes);
        depth[0].fetch_add(1, Ordering::Relaxed);
        let Ok(c) = demflow::campaign::parse_str(&text, &path) else {
            return;
        };
        depth[1].fetch_add(1, Ordering::Relaxed);
        if let Ok(x) = demflow::expand::expand(&c, &engine) {
            depth[2].fetch_add(1, Ordering::Relaxed);
            let _ = demflow_core::Graph::new(x.nodes);
        }
    });
    let [t, v, x] = depth.map(|d| d.into_inner());
    eprintln!("campaign fuzz: {t} inputs, {v} valid campaigns, {x} expanded");
    // The mutations must reach validation and expansion, not only the
    // tokenizer (the fixed seed makes these counts reproducible).
    assert!(v > 0 && x > 0, "{t} inputs, {v} valid, {x} expanded");
}

// ---------------------------------------------------------------- lab files

/// Every lab kind with a spec and the seed files it is fuzzed from.
fn lab_cases() -> Vec<(String, Vec<Vec<u8>>)> {
    let lab = pipelines().join("lab/iron-ore");
    let f = |name: &str| read(&lab.join(name));
    let series = {
        // A raw wall-shear series in the format crates/lab documents.
        let mut s = String::from("experiment,step,time_s,shear_force_n,normal_force_n\n");
        for step in 1..=3 {
            for k in 0..20 {
                let t = (step * 100 + k) as f64 * 0.5;
                s.push_str(&format!(
                    "1,{step},{t},{},{}\n",
                    10.0 * step as f64 + 0.1 * k as f64,
                    20.0 * step as f64
                ));
            }
        }
        s.into_bytes()
    };
    vec![
        (r#"{"kind":"drop_test","file":"a.csv"}"#.into(), vec![f("drop_test_particle_particle.csv"), f("drop_test_particle_wall.csv")]),
        (r#"{"kind":"inclined_plane","file":"a.csv","reading_error":0.5}"#.into(), vec![f("inclined_plane_dry.csv")]),
        (r#"{"kind":"inclined_plane_moist","file":"a.csv"}"#.into(), vec![f("inclined_plane_moist.csv")]),
        (r#"{"kind":"bulk_density","file":"a.csv","sem":1}"#.into(), vec![f("bulk_density_small_container.csv"), f("bulk_density_large_container.csv")]),
        (r#"{"kind":"wall_shear_steps","file":"a.csv"}"#.into(), vec![f("jenike_wall_shear_steps.csv")]),
        (r#"{"kind":"wall_shear_series","file":"a.csv","material_mass_kg":0.3,
            "steps":[{"step":1,"start_s":50,"end_s":60},{"step":2,"hanger_load_kg":1.5,"start_s":100,"end_s":110},{"step":"3"}]}"#.into(), vec![series]),
        (r#"{"kind":"repose_angle","file":"a.csv","test":"split_pipe","condition":"pipe_diameter_94mm","material":"dry"}"#.into(), vec![f("angles_of_repose.csv")]),
        (r#"{"kind":"repose_angle","file":"a.csv","test":"double_cell_drained","condition":"upper_depth_50mm"}"#.into(), vec![f("angles_of_repose.csv")]),
        (r#"{"kind":"silo_discharge","file":"a.csv","material":"dry","loadcell_summary":"b.csv"}"#.into(), vec![f("silo_discharge.csv")]),
        (r#"{"kind":"chute_remaining_mass","file":"a.csv","material":"dry"}"#.into(), vec![f("chute_remaining_mass.csv")]),
        (r#"{"kind":"particle_size_distribution","file":"a.csv"}"#.into(), vec![f("particle_size_distribution.csv")]),
    ]
}

#[test]
fn every_lab_parser_never_panics() {
    let dir = Path::new("/lab");
    let summary = read(&pipelines().join("lab/iron-ore/silo_discharge_loadcell_summary.csv"));
    // The specs themselves vary too: override and window values at the edges.
    let odd = [0.0, -1.0, f64::NAN, f64::INFINITY, 1e308, 5e-324];
    for (spec, seeds) in lab_cases() {
        let test: demflow_lab::LabTest = serde_json::from_str(&spec).unwrap();
        // 'static seeds for the strategy: leaked once per kind (a test binary).
        let seeds: &'static [Vec<u8>] = Box::leak(seeds.into_boxed_slice());
        let name: &'static str = Box::leak(test.kind().to_string().into_boxed_str());
        let summary = summary.clone();
        let ok = std::sync::atomic::AtomicUsize::new(0);
        fuzz(name, 600, input(seeds, CSV_TOKENS), |bytes| {
            let n = bytes.len();
            let mut t = test.clone();
            // Every 7th input, an odd override value.
            if n % 7 == 3 {
                let mut v = serde_json::to_value(&t).unwrap();
                v["sem"] = serde_json::json!(odd[n % odd.len()]);
                if let Ok(x) = serde_json::from_value(v) {
                    t = x;
                }
            }
            let mut files = vec![(PathBuf::from("a.csv"), bytes.to_vec())];
            // The silo's load-cell summary: the real one, or this input too.
            let second = if n % 2 == 0 {
                summary.clone()
            } else {
                bytes.to_vec()
            };
            files.push((PathBuf::from("b.csv"), second));
            let input = demflow_lab::LabInput::from_bytes(dir, files);
            if let Ok(r) = demflow_lab::process_input(&t, &input) {
                ok.fetch_add(1, Ordering::Relaxed);
                // Every quantity produced serialises (the cache stores it).
                serde_json::to_value(&r).unwrap();
            }
        });
        eprintln!("lab fuzz {name}: {} inputs gave a result", ok.into_inner());
    }
}

// ---------------------------------------------------------------- import file

static IMPORTS: LazyLock<Vec<Vec<u8>>> =
    LazyLock::new(|| vec![common::synthetic_import(true).into_bytes()]);

#[test]
fn the_import_file_parser_never_panics() {
    use demflow_engine_api::{Engine, MaterialState, NoProgress, ParticleModel, SimRequest};
    let schemas = demflow::engines::rig_schemas(&demflow_rigs::EmbeddedEngine::new()).unwrap();
    let requests: Vec<SimRequest> = [
        (
            "bulk_density",
            serde_json::json!({"container": "large"}),
            vec![],
        ),
        (
            "wall_shear",
            serde_json::json!({"preset": "full"}),
            vec![("mu_pw_s", 0.4)],
        ),
        (
            "split_pipe",
            serde_json::json!(null),
            vec![("mu_pp_s", 0.3), ("mu_pp_r", 0.9)],
        ),
    ]
    .into_iter()
    .map(|(rig, settings, point)| SimRequest {
        threads: 1,
        rig: rig.into(),
        settings,
        params: Default::default(),
        material_state: MaterialState::Dry,
        particle: ParticleModel::iron_ore_clump(),
        seed: 1,
        design_point: point.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        checkpoint: None,
    })
    .collect();
    let parsed = std::sync::atomic::AtomicUsize::new(0);
    fuzz("import", 1500, input(&IMPORTS, CSV_TOKENS), |bytes| {
        let Ok(e) =
            demflow::engines::ImportEngine::from_bytes(bytes, Path::new("r.csv"), schemas.clone())
        else {
            return;
        };
        parsed.fetch_add(1, Ordering::Relaxed);
        for r in &requests {
            let _ = e.validate_settings(&r.rig, &r.settings);
            let _ = e.run(r, None, Path::new("/nonexistent"), &NoProgress);
        }
    });
    eprintln!("import fuzz: {} files parsed", parsed.into_inner());
}
