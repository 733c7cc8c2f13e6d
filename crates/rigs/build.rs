//! Hashes the source code whose behaviour decides a simulation's result (the
//! DEM engine, the measurements, these rigs and the parameter table) into `DEMFLOW_RESULTS_CODE_HASH`,
//! which `EmbeddedEngine::version` puts into every cache key: a build whose
//! physics, procedure or measurement code differs never answers from results
//! computed by another (the cost model `src/cost.rs` and the benchmarks
//! `src/bench.rs` excepted: they predict or time costs and decide no
//! result). The rig files are not hashed here; their resolved settings
//! (`Engine::effective_settings`) and, for a rig whose procedure is data,
//! the procedure (`Engine::rig_definition`) are keyed per simulation.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn main() {
    let here = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    // Sibling crates in the workspace; a published build without them hashes
    // only what it has, which is still a fixed value per source tree.
    let roots = [
        here.join("src"),
        here.join("../dem/src"),
        here.join("../measure/src"),
    ];
    let mut files = Vec::new();
    for r in &roots {
        println!("cargo:rerun-if-changed={}", r.display());
        rust_files(r, &mut files);
    }
    // The parameter table: its defaults are the values a rig runs with for
    // a parameter it does not read, and its ranges what the engine accepts.
    let table = here.join("../engine-api/src/params.rs");
    if table.is_file() {
        println!("cargo:rerun-if-changed={}", table.display());
        files.push(table);
    }
    // Relative names, sorted: the hash must not depend on the checkout path
    // or the directory listing order.
    // The cost model (src/cost.rs) predicts what a run costs; it decides no
    // result, so tuning it must not invalidate every cached simulation.
    // Nor do the benchmarks (src/bench.rs here and in the engine): they
    // time procedures, their outputs are no results. Nor the readers of the
    // rigs' files (dem's src/output_read.rs): the report reads with them;
    // nor the checkpoint progress reader (src/progress.rs): `plan` shows it.
    let mut named: Vec<(String, PathBuf)> = files
        .into_iter()
        .filter(|p| {
            !p.ends_with("src/cost.rs")
                && !p.ends_with("src/bench.rs")
                && !p.ends_with("src/output_read.rs")
                && !p.ends_with("src/progress.rs")
                // A `tests.rs` holds a module's unit tests (`#[cfg(test)] mod
                // tests;`): they decide no result.
                && !p.ends_with("tests.rs")
        })
        .map(|p| {
            let rel = p
                .strip_prefix(&here)
                .unwrap_or(&p)
                .to_string_lossy()
                .replace('\\', "/");
            (rel, p)
        })
        .collect();
    named.sort();
    let mut h = blake3::Hasher::new();
    for (rel, p) in &named {
        let text = std::fs::read(p).expect("readable source file");
        h.update(rel.as_bytes());
        h.update(&[0]);
        h.update(&(text.len() as u64).to_le_bytes());
        h.update(&text);
    }
    let hex = h.finalize().to_hex();
    println!("cargo:rustc-env=DEMFLOW_RESULTS_CODE_HASH={}", &hex[..16]);
}
