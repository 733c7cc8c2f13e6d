//! Runs one rig ad hoc, for development:
//! `cargo run -p demflow-rigs --example rig -- NAME [setting=value ...] [--set param=value ...] [--moist] [--seed N] [--particle-scale S]`.
//! The particle model is the iron-ore clump × S (default 1; the quick
//! presets are sized for the quick campaign's S = 2).
//! Setting values are parsed as JSON when they parse, else taken as strings.

use std::collections::BTreeMap;

use demflow_engine_api::{
    Engine, FillRequest, MaterialState, ParticleModel, Progress, ProgressSink, SimRequest,
};
use demflow_rigs::EmbeddedEngine;

struct Print;
impl ProgressSink for Print {
    fn report(&self, p: Progress) {
        eprint!("\r{:>8} {:7.3}/{:7.3} s   ", p.phase, p.simulated, p.target);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rig = args.first().expect("rig name").clone();
    let mut settings = serde_json::Map::new();
    let mut params: BTreeMap<String, f64> = [
        ("E_particle", 1.0e7),
        ("E_wall", 1.0e7),
        ("nu_particle", 0.24),
        ("nu_wall", 0.37),
        ("e_pp", 0.61),
        ("e_pw", 0.56),
        ("mu_pw_s", 0.47),
        ("mu_pw_r", 0.10),
        ("mu_pp_s", 0.5),
        ("mu_pp_r", 0.5),
        ("rho_p", 3609.0),
        ("ed_a", 0.0),
        ("ed_c", 0.0),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let mut state = MaterialState::Dry;
    let mut seed = 10007;
    let mut particle = ParticleModel::iron_ore_clump();
    let mut k = 1;
    while k < args.len() {
        match args[k].as_str() {
            "--set" => {
                let (p, v) = args[k + 1].split_once('=').expect("param=value");
                params.insert(p.into(), v.parse().expect("number"));
                k += 1;
            }
            "--moist" => state = MaterialState::Moist,
            "--seed" => {
                seed = args[k + 1].parse().expect("seed");
                k += 1;
            }
            "--particle-scale" => {
                particle = particle.with_scale(args[k + 1].parse().expect("scale"));
                k += 1;
            }
            kv => {
                let (key, v) = kv.split_once('=').expect("setting=value");
                let val = serde_json::from_str(v).unwrap_or(serde_json::Value::String(v.into()));
                settings.insert(key.into(), val);
            }
        }
        k += 1;
    }
    let settings = serde_json::Value::Object(settings);
    let engine = EmbeddedEngine::new();
    engine.validate_settings(&rig, &settings).expect("settings");
    let dir = tempfile::tempdir().unwrap();
    let t = std::time::Instant::now();
    let fill_dir = engine.fill_for(&rig, &settings, state).map(|fill| {
        let fd = dir.path().join("fill");
        std::fs::create_dir_all(&fd).unwrap();
        let req = FillRequest {
            threads: 1,
            fill,
            params: params.clone(),
            material_state: state,
            particle: particle.clone(),
            seed,
            checkpoint: None,
        };
        engine.run_fill(&req, &fd, &Print).expect("fill");
        eprintln!("\nfill: {:.1} s wall", t.elapsed().as_secs_f64());
        fd
    });
    let req = SimRequest {
        threads: 1,
        rig: rig.clone(),
        settings,
        params,
        material_state: state,
        particle,
        seed,
        design_point: BTreeMap::new(),
        checkpoint: None,
    };
    let out_dir = dir.path().join("out");
    let t = std::time::Instant::now();
    let out = engine
        .run(&req, fill_dir.as_deref(), &out_dir, &Print)
        .expect("run");
    eprintln!("\nrun: {:.1} s wall", t.elapsed().as_secs_f64());
    let keep = std::env::var("KEEP").ok();
    if let Some(k) = keep {
        let _ = std::fs::remove_dir_all(&k);
        std::fs::rename(dir.path(), &k).unwrap();
        eprintln!("files in {k}");
    }
    println!(
        "{}",
        serde_json::to_string_pretty(
            &serde_json::json!({"responses": out.responses, "details": out.details})
        )
        .unwrap()
    );
}
