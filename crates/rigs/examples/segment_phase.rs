//! Profiling helper on a real rig: times `--steps N` steps of the pipe fill
//! (`full_pipe` / `split_pipe` settings, default the full preset) from its
//! state after `--warm W` steps (cached in `--cache PATH`), with the step
//! counters and a state hash (equal hashes: a change kept the trajectory
//! bitwise). The pour's twin is `demflow-dem`'s `examples/pour_phase.rs`.
//! `cargo run -p demflow-rigs --release --example segment_phase -- --threads 1 --scale 0.5 --warm 30000 --steps 500 --cache /tmp/pipe_s05.json`

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use demflow_dem::{World, WorldState};
use demflow_engine_api::{MaterialState, ParticleModel, SimRequest};

fn main() {
    let (mut threads, mut warm, mut steps, mut scale) = (1usize, 30_000u64, 500u64, 1.0f64);
    let mut cache = PathBuf::from("/tmp/pipe_fill_warm.json");
    let mut rig = "split_pipe".to_string();
    let args: Vec<String> = std::env::args().skip(1).collect();
    for k in (0..args.len()).step_by(2) {
        let v = &args[k + 1];
        match args[k].as_str() {
            "--threads" => threads = v.parse().unwrap(),
            "--warm" => warm = v.parse().unwrap(),
            "--steps" => steps = v.parse().unwrap(),
            "--scale" => scale = v.parse().unwrap(),
            "--cache" => cache = PathBuf::from(v),
            "--rig" => rig = v.clone(),
            other => panic!("unknown argument {other}"),
        }
    }
    let mut w = if cache.exists() {
        World::from_state(WorldState::load(&cache).unwrap()).unwrap()
    } else {
        let params: BTreeMap<String, f64> = [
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
        let request = SimRequest {
            threads,
            rig: rig.clone(),
            settings: serde_json::json!({"preset": "full", "scale": scale}),
            params,
            material_state: MaterialState::Dry,
            particle: ParticleModel::iron_ore_clump(),
            seed: 10007,
            design_point: BTreeMap::new(),
            checkpoint: None,
        };
        let mut w = demflow_rigs::bench::fill_world(&request).unwrap();
        let t = Instant::now();
        for _ in 0..warm {
            w.step().unwrap();
        }
        eprintln!(
            "warm-up: {warm} steps in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        w.set_threads(1).unwrap();
        w.save_state().save(&cache).unwrap();
        w
    };
    w.set_threads(threads).unwrap();
    w.reset_counters();
    let t = Instant::now();
    for _ in 0..steps {
        w.step().unwrap();
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "{} spheres, {} sphere-steps/s over {steps} steps from t = {:.4} s",
        w.sphere_count(),
        w.sphere_count() as f64 * steps as f64 / s,
        w.time() - steps as f64 * w.config().dt
    );
    println!("{:#?}", w.counters());
    // FNV-1a over the bits of every sphere centre (as pour_phase).
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in w.sphere_positions() {
        for v in x.iter() {
            h = (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!("state hash {h:016x}");
}
