//! Issue 15 end to end: a cohesion stage with a precision target and a
//! budget, on the import engine with seeded noise (SYNTHETIC results, see
//! tests/common/mod.rs): rounds run, a rerun on the full cache runs
//! nothing, and a new lab angle re-runs only the round points whose choice
//! changed. Plus the campaign errors.

mod common;

use std::collections::BTreeSet;

use common::*;
use serde_json::Value;

/// Budget 19 = 7 initial levels + 12 round points, batch 4: 3 rounds.
const STAGE_EDIT: (&str, &str) = (
    "    fit: {order: 1}\n\n# Each calibration",
    "    fit: {order: 1}\n    precision: {ed_c: 30000}\n    budget: {simulations: 19, batch: 4}\n\n# Each calibration",
);

fn setup() -> Workspace {
    let ws = Workspace::new();
    std::fs::write(ws.path("results.csv"), noisy_cohesion_import(false)).unwrap();
    edit(&ws.campaign(), STAGE_EDIT.0, STAGE_EDIT.1);
    ws
}

fn args<'a>(ws: &'a Workspace, cmd: &'a str, campaign: &'a str) -> Vec<&'a str> {
    let _ = ws;
    vec![
        cmd,
        campaign,
        "cohesion",
        "--engine",
        "import:results.csv",
        "--json",
    ]
}

/// (x, seed) chosen for every round slot, by slot node id.
fn choices(plan: &Value) -> Vec<(String, Value)> {
    let stage = plan["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "cohesion")
        .unwrap();
    let mut out = Vec::new();
    for r in stage["rounds"].as_array().unwrap() {
        for (j, p) in r["points"].as_array().into_iter().flatten().enumerate() {
            out.push((
                format!("sim/cohesion/split_pipe/k{}.{}", r["round"], j + 1),
                serde_json::json!([p["x"], p["seed"]]),
            ));
        }
    }
    out
}

fn expensive_will_run(plan: &Value) -> BTreeSet<String> {
    plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["will_run"] == true && n["kind"] == "sim")
        .map(|n| n["id"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn rounds_run_rerun_nothing_and_a_new_lab_angle_reruns_only_changed_choices() {
    let ws = setup();
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let plan0 = json(&ws.demflow(&args(&ws, "plan", c)));
    let st = plan0["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "cohesion")
        .unwrap()
        .clone();
    assert_eq!(st["max_simulations"], 19);
    assert_eq!(st["to_run"], 7, "the initial design will run");
    assert_eq!(st["pending"], 12, "round points depend on results");
    assert!(
        st["rounds"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["status"] == "pending")
    );

    let out = ws.demflow(&args(&ws, "run", c));
    let run1 = json(&out);
    assert_eq!(run1["success"], true, "{}", stderr(&out));

    // Full cache: nothing runs, nothing would run.
    let plan1 = json(&ws.demflow(&args(&ws, "plan", c)));
    assert!(expensive_will_run(&plan1).is_empty());
    assert_eq!(plan1["simulations_to_run"], 0);
    assert_eq!(plan1["simulations_pending"], 0);
    let rerun = json(&ws.demflow(&args(&ws, "run", c)));
    assert_eq!(rerun["ran"].as_array().unwrap().len(), 0, "{rerun}");
    let before = choices(&plan1);
    assert!(
        !before.is_empty(),
        "the target is not met by the initial design: rounds add points"
    );

    // The fit reports the precision object.
    let params = json(&ws.demflow(&["params", c, "--engine", "import:results.csv", "--json"]));
    let p = &params["parameters"]["ed_c"]["precision"];
    assert_eq!(p["target"], 30000.0);
    assert_eq!(p["simulations"], 7 + before.len() as u64);
    assert!(p["achieved"].as_f64().unwrap() > 0.0);
    assert!(p["stop_reason"].as_str().unwrap().len() > 10, "{p}");

    // New moist split-pipe angle (25 → 25.4 mean of 23.4/27.4 readings).
    edit(
        &ws.path("lab/iron-ore/angles_of_repose.csv"),
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,25,23,27",
        "split_pipe,moist_1.2pct,pipe_diameter_94mm,25.4,23.4,27.4",
    );
    let out = ws.demflow(&args(&ws, "run", c));
    let run2 = json(&out);
    assert_eq!(run2["success"], true, "{}", stderr(&out));
    let plan2 = json(&ws.demflow(&args(&ws, "plan", c)));
    let after = choices(&plan2);
    let ran: BTreeSet<String> = run2["ran"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .filter(|id| id.starts_with("sim/"))
        .collect();
    // Exactly the slots whose (point, seed) was not run before ran (a
    // choice that moved to another slot reuses that run's entry: keys do
    // not depend on the slot); no initial run.
    let changed: BTreeSet<String> = after
        .iter()
        .filter(|(_, ch)| !before.iter().any(|(_, bc)| bc == ch))
        .map(|(id, _)| id.clone())
        .collect();
    let ran_active: BTreeSet<String> = ran
        .iter()
        .filter(|id| after.iter().any(|(a, _)| a == *id))
        .cloned()
        .collect();
    assert_eq!(ran_active, changed, "ran {ran:?}");
    assert!(
        ran.iter().all(|id| id.contains("/k")),
        "no initial-design run re-ran: {ran:?}"
    );
    assert_eq!(run2["simulations_ran"], changed.len() as u64);
    let kept = after.len() - changed.len();
    eprintln!(
        "after the lab edit: {} round points, {} re-ran, {kept} kept their cached result",
        after.len(),
        changed.len()
    );
}

#[test]
fn precision_errors_name_the_field() {
    let ws = Workspace::new();
    let c = ws.campaign();
    let cs = c.to_str().unwrap();
    let cases = [
        (
            "    precision: {ed_c: 5000}\n    budget: {simulations: 5}\n",
            "budget.simulations",
            "smaller than the initial design (7 simulations",
        ),
        (
            "    precision: {mu_pp_s: 0.01}\n    budget: {simulations: 20}\n",
            "precision.mu_pp_s",
            "does not calibrate `mu_pp_s`",
        ),
        (
            "    precision: {ed_c: 5000}\n",
            "budget",
            "needs a simulation budget",
        ),
        (
            "    precision: {ed_c: 10 percent}\n    budget: {simulations: 20}\n",
            "precision.ed_c",
            "percentage",
        ),
    ];
    for (text, field, msg) in cases {
        let original = std::fs::read_to_string(&c).unwrap();
        edit(
            &c,
            STAGE_EDIT.0,
            &format!("    fit: {{order: 1}}\n{text}\n# Each calibration"),
        );
        let out = ws.demflow(&["plan", cs]);
        let err = stderr(&out);
        assert!(!out.status.success());
        assert!(err.contains(&format!("stages.cohesion.{field}")), "{err}");
        assert!(err.contains(msg), "{err}");
        std::fs::write(&c, original).unwrap();
    }
}

#[test]
fn lab_uncertainty_above_the_target_stops_with_the_reason() {
    let ws = Workspace::new();
    std::fs::write(ws.path("results.csv"), noisy_cohesion_import(false)).unwrap();
    // The lab angle's uncertainty alone is ~1 ° / 5e-5 °/(J/m³) ≈ 2e4 J/m³.
    edit(
        &ws.campaign(),
        STAGE_EDIT.0,
        "    fit: {order: 1}\n    precision: {ed_c: 1000}\n    budget: {simulations: 11}\n\n# Each calibration",
    );
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let out = ws.demflow(&args(&ws, "run", c));
    assert_eq!(json(&out)["success"], true, "{}", stderr(&out));
    // Nothing beyond the initial design ran: every slot is "not needed".
    let run = json(&out);
    let initial = run["ran"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .filter(|id| id.starts_with("sim/") && !id.contains("/k"))
        .count();
    assert_eq!(run["simulations_ran"].as_u64().unwrap(), initial as u64);
    let params = json(&ws.demflow(&["params", c, "--engine", "import:results.csv", "--json"]));
    let p = &params["parameters"]["ed_c"]["precision"];
    assert_eq!(p["simulations"], 7);
    assert!(
        p["stop_reason"]
            .as_str()
            .unwrap()
            .contains("lab uncertainty alone"),
        "{p}"
    );
}

#[test]
fn plan_states_the_cost_of_undecided_rounds_apart_as_a_bound() {
    // The embedded engine's cost model (plan runs no simulation): the
    // quick precision campaign's friction and cohesion rounds are pending
    // on an empty cache.
    let ws = Workspace::new();
    let c = ws.path("iron-ore-quick-precision.yaml");
    std::fs::copy(root().join("pipelines/iron-ore-quick-precision.yaml"), &c).unwrap();
    let plan = json(&ws.demflow(&["plan", c.to_str().unwrap(), "--json"]));
    let nodes = plan["nodes"].as_array().unwrap();
    let pending: Vec<&Value> = nodes
        .iter()
        .filter(|n| n["est_cpu_seconds_if_run"].is_number())
        .collect();
    assert!(!pending.is_empty(), "round slots are pending");
    for n in &pending {
        // A pending slot is not in the definite total...
        assert!(n["est_cpu_seconds"].is_null(), "{n}");
        assert!(
            n["id"].as_str().unwrap().contains("/k"),
            "only round slots: {n}"
        );
    }
    let sum = |f: &dyn Fn(&Value) -> bool, field: &str| -> f64 {
        nodes
            .iter()
            .filter(|n| f(n))
            .filter_map(|n| n[field].as_f64())
            .sum()
    };
    // ...and the totals are the sums of their parts (1e-9: float sums in
    // another order).
    let definite = sum(&|_| true, "est_cpu_seconds");
    let bound = sum(&|_| true, "est_cpu_seconds_if_run");
    assert!((plan["est_cpu_seconds"].as_f64().unwrap() - definite).abs() < 1e-9 * definite);
    assert!((plan["est_cpu_seconds_pending"].as_f64().unwrap() - bound).abs() < 1e-9 * bound);
    let stage = |name: &str| {
        plan["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == name)
            .unwrap()
            .clone()
    };
    for name in ["friction", "cohesion"] {
        let s = stage(name);
        let own = sum(
            &|n| n["stage"] == name && n["est_cpu_seconds_if_run"].is_number(),
            "est_cpu_seconds_if_run",
        );
        assert!(
            own > 0.0 && (s["est_cpu_seconds_pending"].as_f64().unwrap() - own).abs() < 1e-9 * own,
            "{s}"
        );
    }
    assert_eq!(stage("density")["est_cpu_seconds_pending"], 0.0);
    assert!(
        plan["est_wall_seconds_max"].as_f64().unwrap() > plan["est_wall_seconds"].as_f64().unwrap()
    );
}

/// Friction rows for a pair whose target contours are 1° apart: SYNTHETIC
/// planes with gradients of 40°/unit (full pipe at 30° from the μ_pp,s
/// axis, split pipe at 31°) through the lab targets (36°, 21°) at
/// μ = (0.6, 0.6), with seeded noise of 1° (a `noise.repose_angle`
/// column), at the campaign's CCD points.
fn parallel_friction_import() -> String {
    let plane = |base: f64, deg: f64, s: f64, r: f64| {
        let t = deg.to_radians();
        base + 40.0 * (t.cos() * (s - 0.6) + t.sin() * (r - 0.6))
    };
    let mut out = String::new();
    for line in noisy_cohesion_import(false).lines() {
        let cols: Vec<&str> = line.split(',').collect();
        // Drop the smooth friction rows (dry pipes with μ_pp values).
        if (cols[0] == "full_pipe" || cols[0] == "split_pipe") && cols.get(4) != Some(&"") {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    for [s, r] in CCD {
        for (rig, base, deg) in [("full_pipe", 36.0, 30.0), ("split_pipe", 21.0, 31.0)] {
            out.push_str(&format!(
                "{rig},,,,{s},{r},,,,,,,,{},,,,,,,1.0\n",
                plane(base, deg, s, r)
            ));
        }
    }
    out
}

/// Every round of the stage stopped with the first round's reason.
fn rounds_stopped_at_1(stage: &Value) -> bool {
    let rounds = stage["rounds"].as_array().unwrap();
    rounds.iter().all(|r| {
        r["status"] == "stopped"
            && r["points"].as_array().is_some_and(Vec::is_empty)
            && r["stop_reason"] == rounds[0]["stop_reason"]
    })
}

#[test]
fn parallel_friction_contours_stop_after_the_initial_design_as_unidentifiable() {
    let ws = Workspace::new();
    std::fs::write(ws.path("results.csv"), parallel_friction_import()).unwrap();
    // Budget 36 = the 18-run CCD + 9 points in rounds of 2 (batch 4 over 2 rigs).
    edit(
        &ws.campaign(),
        "    fit: {surface: 2}\n",
        "    fit: {surface: 2}\n    precision: {mu_pp_s: 0.1, mu_pp_r: 0.1}\n    budget: {simulations: 36, batch: 4}\n",
    );
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let run = |cmd: &str| {
        ws.demflow(&[
            cmd,
            c,
            "friction",
            "--engine",
            "import:results.csv",
            "--json",
        ])
    };
    let out = run("run");
    let r = json(&out);
    assert_eq!(r["success"], true, "{}", stderr(&out));
    let plan = json(&run("plan"));
    let stage = plan["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "friction")
        .unwrap();
    // Only the initial design ran: the first round stopped, so every round
    // slot is inactive and no simulation beyond the design's ran.
    let design_runs = r["ran"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .filter(|id| id.starts_with("sim/") && !id.contains("/k"))
        .count();
    assert_eq!(r["simulations_ran"], design_runs as u64, "{r}");
    assert!(rounds_stopped_at_1(stage), "{stage}");
    let why = stage["rounds"][0]["stop_reason"].as_str().unwrap();
    assert!(why.starts_with("unidentifiable"), "{why}");
    assert!(why.contains("third response"), "{why}");
    let params = json(&ws.demflow(&["params", c, "--engine", "import:results.csv", "--json"]));
    for name in ["mu_pp_s", "mu_pp_r"] {
        let p = &params["parameters"][name]["precision"];
        assert_eq!(p["simulations"], 18, "{p}");
        assert!(
            p["stop_reason"]
                .as_str()
                .unwrap()
                .starts_with("unidentifiable"),
            "{p}"
        );
    }
    // The pair's warnings say "unbounded" instead of printing 1/det J at
    // a det J the runs cannot tell from zero.
    let text = ws.demflow(&["params", c, "--engine", "import:results.csv"]);
    let text = String::from_utf8_lossy(&text.stdout).to_string();
    assert!(text.contains("unbounded"), "{text}");
}
