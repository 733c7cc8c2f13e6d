//! Profiling helper: times `--steps N` steps of the pour benchmark from a
//! state saved after `--warm W` steps (cached in `--cache PATH`), to measure
//! the dense settled-bed phase without rerunning the fall.
//! `cargo run -p demflow-dem --release --example pour_phase -- --threads 1 --warm 30000 --steps 3000 --cache /tmp/pour30k.json`

use std::path::PathBuf;
use std::time::Instant;

use demflow_dem::World;
use demflow_dem::WorldState;
use demflow_dem::bench::{PourBenchOptions, pour_world};

fn main() {
    let mut o = PourBenchOptions::default();
    let (mut warm, mut steps, mut cache) =
        (30_000u64, 3_000u64, PathBuf::from("/tmp/pour_warm.json"));
    let args: Vec<String> = std::env::args().skip(1).collect();
    for k in (0..args.len()).step_by(2) {
        let v = &args[k + 1];
        match args[k].as_str() {
            "--threads" => o.threads = v.parse().unwrap(),
            "--warm" => warm = v.parse().unwrap(),
            "--steps" => steps = v.parse().unwrap(),
            "--skin" => o.skin = v.parse().unwrap(),
            "--cache" => cache = PathBuf::from(v),
            other => panic!("unknown argument {other}"),
        }
    }
    let mut w = if cache.exists() {
        World::from_state(WorldState::load(&cache).unwrap()).unwrap()
    } else {
        let mut w = pour_world(&o).unwrap();
        for _ in 0..warm {
            w.step().unwrap();
        }
        w.save_state().save(&cache).unwrap();
        w
    };
    w.set_threads(o.threads).unwrap();
    w.reset_counters();
    let t = Instant::now();
    for _ in 0..steps {
        w.step().unwrap();
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "{} sphere-steps/s over {steps} steps from t = {:.3} s",
        w.sphere_count() as f64 * steps as f64 / s,
        w.time() - steps as f64 * w.config().dt
    );
    println!("{:#?}", w.counters());
    // FNV-1a over the bits of every sphere centre: equal hashes mean a code
    // change kept the trajectory bitwise (a physics-preserving refactor).
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in w.sphere_positions() {
        for v in x.iter() {
            h = (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!("state hash {h:016x}");
}
