//! Prints the LIGGGHTS input of the pour benchmark: `cargo run -p demflow-dem --example liggghts_input -- [--clumps N] [--steps N]`.

use demflow_dem::bench::{PourBenchOptions, liggghts_input};

fn main() {
    let mut o = PourBenchOptions::default();
    let args: Vec<String> = std::env::args().skip(1).collect();
    for k in (0..args.len()).step_by(2) {
        match args[k].as_str() {
            "--clumps" => o.clumps = args[k + 1].parse().expect("--clumps N"),
            "--steps" => o.steps = args[k + 1].parse().expect("--steps N"),
            "--skin" => o.skin = args[k + 1].parse().expect("--skin m"),
            other => panic!("unknown argument {other}"),
        }
    }
    print!("{}", liggghts_input(&o));
}
