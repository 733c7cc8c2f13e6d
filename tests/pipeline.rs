//! End-to-end tests of `demflow plan` / `run` / `params` on the iron-ore
//! campaign with the import engine and synthetic results.

mod common;

use std::collections::BTreeSet;
use std::time::Instant;

use common::*;
use serde_json::Value;

fn will_run(plan: &Value) -> BTreeSet<String> {
    plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["will_run"] == true)
        .map(|n| n["id"].as_str().unwrap().to_string())
        .collect()
}


#[test]
fn plan_on_an_empty_cache_reports_table_5_1() {
    let ws = Workspace::new();
    let campaign = ws.campaign();
    let plan = json(&ws.demflow(&["plan", campaign.to_str().unwrap(), "--json"]));
    assert_eq!(plan["minimum_total"], 31);
    let stages = plan["stages"].as_array().unwrap();
    let got: Vec<(String, u64, u64, u64)> = stages
        .iter()
        .map(|s| {
            (
                s["name"].as_str().unwrap().to_string(),
                s["simulations"].as_u64().unwrap(),
                s["minimum"].as_u64().unwrap(),
                s["to_run"].as_u64().unwrap(),
            )
        })
        .collect();
    // Declared: 4 wall-friction levels, 9 CCD points × 2 rigs, 4 densities,
    // 7 ED_a and 7 ED_c levels; minimums 4, 18, 3, 3, 3 (framework Table 5.1).
    let expected = [
        ("wall_friction", 4, 4),
        ("friction", 18, 18),
        ("density", 4, 3),
        ("adhesion", 7, 3),
        ("cohesion", 7, 3),
    ];
    assert_eq!(got.len(), expected.len());
    for ((name, sims, min, to_run), (en, es, em)) in got.iter().zip(expected) {
        assert_eq!((name.as_str(), *sims, *min), (en, es, em));
        assert_eq!(*to_run, *sims, "empty cache: everything runs");
    }
    assert_eq!(plan["simulations_to_run"], plan["simulations_total"]);
    for n in plan["nodes"].as_array().unwrap() {
        for field in ["id", "kind", "stage", "will_run", "reason"] {
            assert!(n.get(field).is_some(), "node lacks {field}: {n}");
        }
    }
    // The human table names the minimum too.
    let text = ws.demflow(&["plan", campaign.to_str().unwrap()]);
    assert!(text.status.success(), "{}", stderr(&text));
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("calibration") && l.contains("40") && l.contains("31")),
        "{stdout}"
    );
}

/// Calibrated values from the synthetic functions: solve them here
/// independently (bisection on the known functions) and compare.
fn bisect(f: impl Fn(f64) -> f64, target: f64, mut lo: f64, mut hi: f64) -> f64 {
    let up = f(hi) > f(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) < target) == up {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn import_run_calibrates_five_stages_then_nothing_reruns() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let campaign = ws.campaign();
    let c = campaign.to_str().unwrap();
    let engine = format!("import:{}", import.display());
    let first = json(&ws.demflow(&[
        "run", c, "cohesion", "--engine", &engine, "--json", "--jobs", "2",
    ]));
    assert_eq!(first["success"], true);
    let ran: BTreeSet<&str> = first["ran"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for s in [
        "wall_friction",
        "friction",
        "density",
        "adhesion",
        "cohesion",
    ] {
        assert!(
            ran.contains(format!("fit/{s}").as_str()),
            "fit/{s} did not run: {ran:?}"
        );
    }
    assert_eq!(first["simulations_ran"], 40);

    let again = json(&ws.demflow(&["run", c, "cohesion", "--engine", &engine, "--json"]));
    assert_eq!(
        again["ran"].as_array().unwrap().len(),
        0,
        "second run ran {:?}",
        again["ran"]
    );

    let t = Instant::now();
    let plan = json(&ws.demflow(&["plan", c, "cohesion", "--engine", &engine, "--json"]));
    let elapsed = t.elapsed().as_secs_f64();
    assert!(will_run(&plan).is_empty(), "{:?}", will_run(&plan));
    assert_eq!(plan["simulations_to_run"], 0);
    assert!(elapsed < 1.0, "plan took {elapsed:.2} s");

    // The calibrated values agree with solving the known functions for the
    // lab targets. Tolerances: the responses carry a ±0.05° (±2 kg/m³,
    // ±0.1°) wobble; divided by the slope of each function this moves the
    // root by at most ~0.003 (μ_pw,s: slope ≈ 20°/unit), ~4 kg/m³ (ρ_p:
    // 0.52), ~200 J/m³ (ED_a: 5e-4 °/(J/m³)) and ~2000 J/m³ (ED_c: 5e-5);
    // the bounds below allow about twice that.
    let params = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));
    let p = |n: &str| {
        params["parameters"][n]["value"]
            .as_f64()
            .unwrap_or_else(|| panic!("{n}: {}", params["parameters"][n]))
    };
    let lab = |t: &str, q: &str| params["lab"][t]["quantities"][q]["value"].as_f64().unwrap();
    let mu_pw_s = bisect(
        wall_friction_angle,
        lab("wall_shear", "wall_friction_angle"),
        0.2,
        0.9,
    );
    assert!(
        (p("mu_pw_s") - mu_pw_s).abs() < 0.006,
        "{} vs {mu_pw_s}",
        p("mu_pw_s")
    );
    let rho = lab("bulk_small", "bulk_density") / 0.52;
    assert!((p("rho_p") - rho).abs() < 10.0, "{} vs {rho}", p("rho_p"));
    let ed_a = bisect(
        sliding_angle,
        lab("incline_moist", "sliding_angle"),
        0.0,
        30000.0,
    );
    assert!((p("ed_a") - ed_a).abs() < 400.0, "{} vs {ed_a}", p("ed_a"));
    let ed_c = bisect(
        moist_split_angle,
        lab("split_moist", "repose_angle"),
        75000.0,
        225000.0,
    );
    assert!((p("ed_c") - ed_c).abs() < 4000.0, "{} vs {ed_c}", p("ed_c"));
    // The pair: both known surfaces reach their targets at the solution.
    let (s, r) = (p("mu_pp_s"), p("mu_pp_r"));
    assert!(
        (full_pipe_angle(s, r) - lab("full_pipe", "repose_angle")).abs() < 0.15,
        "full pipe at ({s}, {r})"
    );
    assert!(
        (split_pipe_angle(s, r) - lab("split_dry", "repose_angle")).abs() < 0.15,
        "split pipe at ({s}, {r})"
    );
    for n in ["mu_pw_s", "mu_pp_s", "rho_p", "ed_a", "ed_c"] {
        let e = &params["parameters"][n];
        assert_eq!(e["calibrated"], true, "{n}: {e}");
        assert!(e["r2_first_order"].as_f64().is_some(), "{n} lacks R²: {e}");
        // Issue 8: value ± uncertainty and a 95 % interval around the value.
        let u = e["uncertainty"]
            .as_f64()
            .unwrap_or_else(|| panic!("{n} lacks an uncertainty: {e}"));
        assert!(u > 0.0 && u.is_finite(), "{n}: {u}");
        let (lo, hi) = (e["lo95"].as_f64().unwrap(), e["hi95"].as_f64().unwrap());
        assert!(
            lo <= e["value"].as_f64().unwrap() + 1e-9 && e["value"].as_f64().unwrap() <= hi + 1e-9,
            "{n}: [{lo}, {hi}]"
        );
    }
    // The pair's identifiability report and the warnings are in the fit output
    // and in the human table.
    let text = ws.demflow(&["params", c, "--engine", &engine]);
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("mu_pp_s") && l.contains(" ± ")),
        "{stdout}"
    );
}

#[test]
fn editing_the_moist_split_angle_reruns_only_what_uses_ed_c() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    let campaign = ws.campaign();
    let c = campaign.to_str().unwrap();
    let engine = format!("import:{}", import.display());
    let run = json(&ws.demflow(&["run", c, "--engine", &engine, "--json", "--jobs", "2"]));
    assert_eq!(run["success"], true, "{run}");
    assert!(
        will_run(&json(
            &ws.demflow(&["plan", c, "--engine", &engine, "--json"])
        ))
        .is_empty()
    );

    // Only the moist split-pipe mean: 25 → 26.
    edit(
        &ws.path("lab/iron-ore/angles_of_repose.csv"),
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,25,",
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,26,",
    );
    let plan = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    let got = will_run(&plan);
    let expected: BTreeSet<String> = [
        // Every lab node reading the edited file recomputes (its key holds
        // the file hash); all but split_moist reproduce their output, so
        // their dependants stay cached.
        "lab/full_pipe",
        "lab/split_dry",
        "lab/split_moist",
        "lab/dc_drained",
        "lab/dc_poured",
        "fit/cohesion",
        // Runs at the calibrated values that use ed_c (moist).
        "verify/split_pipe_moist",
        "valid/silo_moist",
        "valid/chute_moist",
        "summary/verification",
        "summary/validation",
        "params",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    assert_eq!(got, expected);
    let reason = plan_node(&plan, "lab/split_moist")["reason"].as_str().unwrap();
    assert!(
        reason.contains("lab/iron-ore/angles_of_repose.csv"),
        "{reason}"
    );
    let causes = plan_node(&plan, "fit/cohesion")["root_causes"].to_string();
    assert!(causes.contains("angles_of_repose.csv"), "{causes}");
    let sim_reason = plan_node(&plan, "valid/silo_moist")["reason"].as_str().unwrap();
    assert!(sim_reason.contains("ed_c"), "{sim_reason}");

    // Revert; then a YAML change of comments and key order only.
    edit(
        &ws.path("lab/iron-ore/angles_of_repose.csv"),
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,26,",
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,25,",
    );
    let yaml = std::fs::read_to_string(&campaign).unwrap();
    let yaml = yaml
        .replace("campaign: iron-ore\nengine: embedded\nseed: 10007\n", "# reordered\nseed: 10007   # same seed\nengine: embedded\ncampaign: iron-ore\n")
        .replace(
            "{kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}",
            "\n    # particle-particle drops\n    file: lab/iron-ore/drop_test_particle_particle.csv\n    kind: drop_test",
        )
        .replace("{lab: bulk_small.bulk_density}}", "{ lab: bulk_small.bulk_density } }");
    std::fs::write(&campaign, yaml).unwrap();
    let plan = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    assert!(will_run(&plan).is_empty(), "{:?}", will_run(&plan));
}

#[test]
fn lab_processing_reproduces_the_published_summaries() {
    let ws = Workspace::new();
    let campaign = ws.campaign();
    let params = json(&ws.demflow(&["params", campaign.to_str().unwrap(), "--json"]));
    let q = |t: &str, q: &str| {
        params["lab"][t]["quantities"][q]["value"]
            .as_f64()
            .unwrap_or_else(|| panic!("{t}.{q}"))
    };
    let round = |v: f64, d: i32| (v * 10f64.powi(d)).round() / 10f64.powi(d);
    assert_eq!(
        round(params["parameters"]["e_pp"]["value"].as_f64().unwrap(), 2),
        0.61
    );
    assert_eq!(
        round(params["parameters"]["e_pw"]["value"].as_f64().unwrap(), 2),
        0.56
    );
    assert_eq!(
        round(
            params["parameters"]["mu_pw_r"]["value"].as_f64().unwrap(),
            2
        ),
        0.10
    );
    assert_eq!(round(q("incline_dry", "mu_s"), 2), 0.47);
    assert_eq!(round(q("bulk_small", "bulk_density"), 0), 1833.0);
    assert_eq!(round(q("bulk_large", "bulk_density"), 0), 1908.0);
    assert_eq!(round(q("wall_shear", "wall_friction_angle"), 1), 23.7);
    let details = params["lab"]["wall_shear"].to_string();
    for published in ["23.5", "23.8"] {
        // Each experiment's angle, as published to one decimal.
        let found = params["lab"]["wall_shear"]
            .pointer("/details/experiments")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter().any(|e| {
                    e.get("wall_friction_angle_deg")
                        .or_else(|| e.get("angle_deg"))
                        .and_then(Value::as_f64)
                        .is_some_and(|v| format!("{v:.1}") == published)
                })
            })
            .unwrap_or(false);
        assert!(found, "experiment angle {published} not in {details}");
    }
    assert_eq!(
        params["parameters"]["e_pp"]["source"],
        "lab test drop_pp (e)"
    );
    assert_eq!(params["parameters"]["E_particle"]["source"], "literature");
}

/// tests/data/iron-ore-import.csv is the generator's output, committed so
/// that `demflow run pipelines/iron-ore.yaml --engine
/// import:tests/data/iron-ore-import.csv` can be tried by hand. Regenerate
/// with `DEMFLOW_BLESS=1 cargo test -p demflow --test pipeline committed`.
#[test]
fn committed_import_file_matches_the_generator() {
    let path = root().join("tests/data/iron-ore-import.csv");
    let generated = synthetic_import(true);
    if std::env::var_os("DEMFLOW_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is stale: rerun with DEMFLOW_BLESS=1",
        path.display()
    );
}
