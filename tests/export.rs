//! Issue 18, `demflow export`: the cached results as CSV (the import
//! engine's format) and JSON, and the round trip export → `--engine
//! import:` that must give the same parameter set, bit for bit.
//!
//! On SYNTHETIC results (tests/common/mod.rs, known functions, not DEM
//! results): the iron-ore campaign with every verification, sensitivity and
//! validation row; and a cohesion stage with a precision target on results
//! with seeded noise, whose rounds add replicates (same point, other seeds,
//! other responses), which only the `seed` column tells apart.

mod common;

use common::*;
use serde_json::Value;

/// `(value, uncertainty)` of every parameter of `params --json`, as JSON
/// numbers (compared exactly: the round trip must reproduce every bit).
fn parameter_set(params: &Value) -> Vec<(String, Value, Value)> {
    params["parameters"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v["value"].clone(), v["uncertainty"].clone()))
        .collect()
}

/// Runs `targets` of the campaign (all when empty) on `engine` with the
/// workspace cache, exports CSV and JSON, runs the same targets from the
/// exported CSV on a fresh cache and returns (params before, params after,
/// the JSON export).
fn round_trip(ws: &Workspace, engine: &str, targets: &[&str]) -> (Value, Value, Value) {
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let mut run = vec!["run", c];
    run.extend(targets);
    run.extend(["--engine", engine, "--json"]);
    let run = ws.demflow(&run);
    assert_eq!(json(&run)["success"], true, "{}", stderr(&run));
    let before = json(&ws.demflow(&["params", c, "--engine", engine, "--json"]));

    let export = ["export", c, "--engine", engine, "-o", "exported.csv"];
    let out = ws.demflow(&export);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = ws.demflow(&["export", c, "--format", "json", "--engine", engine]);
    assert!(out.status.success(), "{}", stderr(&out));
    let exported: Value = serde_json::from_slice(&out.stdout).unwrap();

    let fresh = ws.path("fresh-cache");
    let fresh = fresh.to_str().unwrap();
    let again = "import:exported.csv";
    let mut run = vec!["run", c];
    run.extend(targets);
    run.extend(["--engine", again, "--cache", fresh, "--json"]);
    let run = ws.demflow(&run);
    assert_eq!(json(&run)["success"], true, "{}", stderr(&run));
    let after = json(&ws.demflow(&["params", c, "--engine", again, "--cache", fresh, "--json"]));
    (before, after, exported)
}

#[test]
fn export_then_import_gives_the_same_parameter_set_bit_for_bit() {
    let ws = Workspace::new();
    ws.write_import("results.csv", true);
    let (before, after, exported) = round_trip(&ws, "import:results.csv", &[]);
    let set = parameter_set(&before);
    assert!(
        set.iter().filter(|(_, _, u)| u.is_number()).count() >= 6,
        "{set:?}"
    );
    assert_eq!(set, parameter_set(&after));

    // The JSON holds every simulation once (shared keys merged) with its
    // parameters and responses, and every fit with its data.
    let sims = exported["simulations"].as_array().unwrap();
    let keys: std::collections::BTreeSet<&str> =
        sims.iter().map(|s| s["key"].as_str().unwrap()).collect();
    assert_eq!(keys.len(), sims.len());
    let csv = std::fs::read_to_string(ws.path("exported.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        sims.len() + 1,
        "one row per simulation"
    );
    let wall = sims
        .iter()
        .find(|s| s["node"] == "sim/wall_friction/wall_shear/p1")
        .unwrap();
    assert_eq!(wall["rig"], "wall_shear");
    assert!(wall["design"]["mu_pw_s"].is_number());
    assert!(wall["parameters"]["mu_pp_s"].is_number(), "{wall}");
    assert!(wall["responses"]["wall_friction_angle"].is_number());
    let fit = exported["fits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["node"] == "fit/friction")
        .unwrap();
    assert_eq!(fit["calibrates"], serde_json::json!(["mu_pp_s", "mu_pp_r"]));
    assert_eq!(
        fit["data"]["full_pipe/repose_angle"]
            .as_array()
            .unwrap()
            .len(),
        9
    );
    assert!(fit["parameters"]["mu_pp_s"]["value"].is_number());

    // A target restricts the export; an unknown one is an error that teaches.
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let out = ws.demflow(&[
        "export",
        c,
        "sim/friction",
        "--engine",
        "import:results.csv",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let rows = String::from_utf8(out.stdout).unwrap();
    assert_eq!(rows.lines().count(), 18 + 1, "{rows}");
    let out = ws.demflow(&[
        "export",
        c,
        "sim/nonesuch",
        "--engine",
        "import:results.csv",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no node or stage `sim/nonesuch`"),
        "{}",
        stderr(&out)
    );
}

/// Replicates of a precision round share rig, material and design point;
/// the export gives them their seeds, and the import engine matches them
/// by seed, so the rounds and the fit come back identical.
#[test]
fn replicates_round_trip_through_their_seed_column() {
    let ws = Workspace::new();
    std::fs::write(ws.path("results.csv"), noisy_cohesion_import(false)).unwrap();
    edit(
        &ws.campaign(),
        "    fit: {order: 1}\n\n# Each calibration",
        "    fit: {order: 1}\n    precision: {ed_c: 30000}\n    budget: {simulations: 19, batch: 4}\n\n# Each calibration",
    );
    let (before, after, exported) = round_trip(&ws, "import:results.csv", &["cohesion"]);
    assert_eq!(parameter_set(&before), parameter_set(&after));
    assert!(
        before["parameters"]["ed_c"]["value"].is_number(),
        "{before}"
    );
    let ed_c = &after["parameters"]["ed_c"]["precision"];
    assert_eq!(ed_c, &before["parameters"]["ed_c"]["precision"]);
    // The test means something only if the rounds replicated a point.
    let cohesion: Vec<&Value> = exported["simulations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["stage"] == "cohesion")
        .collect();
    let points: std::collections::BTreeSet<String> = cohesion
        .iter()
        .map(|s| s["design"]["ed_c"].to_string())
        .collect();
    assert!(
        points.len() < cohesion.len(),
        "no replicate among {cohesion:?}"
    );
    let csv = std::fs::read_to_string(ws.path("exported.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let seed = header.iter().position(|h| *h == "seed").unwrap();
    let stage = header.iter().position(|h| *h == "info.stage").unwrap();
    let seeded = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[stage] == "cohesion" && !r[seed].is_empty())
        .count();
    assert!(seeded >= 2, "replicates carry their seeds:\n{csv}");
}
