//! Runs the pour benchmark: `cargo run -p demflow-dem --release --example pour -- --threads 2 [--steps N] [--clumps N] [--skin M] [--liggghts]`.

use demflow_dem::bench::{PourBenchOptions, run_pour, run_pour_liggghts};

fn main() {
    let mut o = PourBenchOptions::default();
    let mut lig = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--dump") {
        // Bed metrics of an existing LIGGGHTS dump.
        let s =
            demflow_dem::bench::read_liggghts_dump(std::path::Path::new(&args[1])).expect("dump");
        let (h, phi) = demflow_dem::bench::bed_metrics(&s);
        println!("spheres {} bed_height {h} packing_fraction {phi}", s.len());
        return;
    }
    let mut k = 0;
    while k < args.len() {
        let v = || args[k + 1].clone();
        match args[k].as_str() {
            "--threads" => o.threads = v().parse().expect("--threads N"),
            "--steps" => o.steps = v().parse().expect("--steps N"),
            "--clumps" => o.clumps = v().parse().expect("--clumps N"),
            "--skin" => o.skin = v().parse().expect("--skin metres"),
            "--liggghts-processes" => {
                o.liggghts_processes = Some(v().parse().expect("--liggghts-processes N"))
            }
            "--liggghts" => {
                lig = true;
                k += 1;
                continue;
            }
            other => panic!("unknown argument {other}"),
        }
        k += 2;
    }
    let r = run_pour(&o).expect("pour");
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    if lig {
        let dir = std::env::temp_dir().join("demflow-pour-liggghts");
        let l = run_pour_liggghts(&o, std::path::Path::new("liggghts"), &dir).expect("liggghts");
        println!("{}", serde_json::to_string_pretty(&l).unwrap());
        println!(
            "speed ratio {:.2}, bed height ratio {:.4}",
            r.sphere_steps_per_second / l.sphere_steps_per_second,
            r.bed_height / l.bed_height
        );
    }
}
