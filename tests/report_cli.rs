//! `demflow report` at the CLI level (issue 6), on the SYNTHETIC import
//! engine (tests/common): a full run renders every plot the import engine's
//! results allow, a partial run names what is missing and still renders, and
//! (issue 8) a changed lab replicate changes the uncertainties without
//! running a simulation.

mod common;
mod report_browser;

use std::collections::BTreeSet;

use common::{Workspace, edit, json, stderr};
use serde_json::Value;

/// Figure ids in `html`, in page order.
fn figure_ids(html: &str) -> Vec<String> {
    html.match_indices("<figure class=\"plot")
        .filter_map(|(i, _)| {
            let rest = &html[i..];
            let a = rest.find("id=\"")? + 4;
            let b = rest[a..].find('"')?;
            Some(rest[a..a + b].to_string())
        })
        .collect()
}

fn report(ws: &Workspace, engine: &str, dir: &str) -> (String, String) {
    let c = ws.campaign();
    let out = ws.demflow(&["report", c.to_str().unwrap(), "--engine", engine, "-o", dir]);
    assert!(out.status.success(), "report failed: {}", stderr(&out));
    let file = ws.path(dir).join("index.html");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        std::path::Path::new(dir)
            .join("index.html")
            .display()
            .to_string(),
        "report prints the file it wrote"
    );
    (std::fs::read_to_string(&file).unwrap(), stderr(&out))
}

/// Every plot the campaign has, given results that carry responses only (the
/// import engine writes no series or particle files, so no wall-shear
/// series and no side views).
fn expected_figures() -> Vec<String> {
    let mut f: Vec<String> = ["wall_friction", "density", "adhesion", "cohesion"]
        .iter()
        .map(|s| format!("fig-oned-{s}"))
        .collect();
    f.push("fig-pair-friction-surface-1".into());
    f.push("fig-pair-friction-surface-2".into());
    f.push("fig-verification".into());
    for s in [
        "bulk_density",
        "wall_friction",
        "full_pipe",
        "split_pipe",
        "silo",
        "chute",
    ] {
        f.push(format!("fig-sensitivity-{s}"));
    }
    f.push("fig-silo-silo_dry".into());
    f.push("fig-silo-silo_moist".into());
    f.push("fig-chute".into());
    f
}

#[test]
fn report_of_a_full_import_run_has_every_plot_and_renders_offline() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let engine = format!("import:{}", import.display());
    let run = json(&ws.demflow(&["run", c, "--engine", &engine, "--json", "--jobs", "2"]));
    assert_eq!(run["success"], true, "{run}");

    let (html, err) = report(&ws, &engine, "out");
    assert_eq!(figure_ids(&html), expected_figures());
    assert!(
        html.contains("Every stage of the campaign is in the cache"),
        "{err}"
    );
    assert!(!html.contains("design point not simulated yet"));
    assert!(!err.contains("not computed yet"), "{err}");
    // The calibrated values shown are the ones `params` reports.
    let params = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));
    for p in ["mu_pw_s", "mu_pp_s", "mu_pp_r"] {
        let v = params["parameters"][p]["value"].as_f64().unwrap();
        assert!(
            html.contains(&format!("{v:.4}")),
            "{p} = {v:.4} not in the report"
        );
    }
    // Provenance names the engine and the lab files with their hashes.
    let plan = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    let key = plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "sim/wall_friction/wall_shear/p1")
        .and_then(|n| n["key"].as_str())
        .unwrap()
        .to_string();
    assert!(html.contains(&key), "sim key {key} not in the provenance");
    assert!(html.contains("lab/iron-ore/jenike_wall_shear_steps.csv"));
    // Reporting ran nothing: the cache is still complete and unchanged.
    let again = json(&ws.demflow(&["run", c, "--engine", &engine, "--json"]));
    assert_eq!(again["ran"].as_array().unwrap().len(), 0, "{again}");
    // Same cache, same bytes.
    let (html2, _) = report(&ws, &engine, "out2");
    assert_eq!(html, html2);

    // The import engine writes no discharge series: the silo figures hold
    // the rate comparison in words only.
    let (plots, silo): (Vec<String>, Vec<String>) = expected_figures()
        .into_iter()
        .partition(|f| !f.starts_with("fig-silo-"));
    assert!(html.contains("wrote no discharge series"), "{err}");
    report_browser::check_renders(&ws.path("out/index.html"), &plots, &silo);
}

#[test]
fn report_of_a_partial_run_says_which_stages_have_not_run() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let engine = format!("import:{}", import.display());

    // Nothing run yet: still a report, every stage missing.
    let (html, err) = report(&ws, &engine, "empty");
    for s in [
        "wall_friction",
        "friction",
        "density",
        "adhesion",
        "cohesion",
    ] {
        assert!(
            err.contains(&format!("({s})")),
            "stage {s} not reported missing: {err}"
        );
    }
    assert!(html.contains("design point not simulated yet"));

    // Only stage 1.
    let run = json(&ws.demflow(&["run", c, "wall_friction", "--engine", &engine, "--json"]));
    assert_eq!(run["success"], true, "{run}");
    let (html, err) = report(&ws, &engine, "out");
    let missing: BTreeSet<&str> = err
        .lines()
        .filter_map(|l| l.strip_prefix("not computed yet: "))
        .collect();
    assert!(
        !missing.iter().any(|l| l.contains("(wall_friction)")),
        "stage 1 ran but is reported missing: {missing:?}"
    );
    for s in [
        "stage 2 (friction)",
        "stage 3 (density)",
        "stage 4 (adhesion)",
        "stage 5 (cohesion)",
    ] {
        assert!(
            missing
                .iter()
                .any(|l| l.starts_with(s) && l.contains("simulations not in the cache")),
            "{s} not reported missing: {missing:?}"
        );
    }
    for s in ["verification", "sensitivity", "validation"] {
        assert!(missing.iter().any(|l| l.starts_with(s)), "{s}: {missing:?}");
    }
    // The page says so, and still draws every stage (missing points hollow).
    assert!(html.contains("stage 3 (density)"));
    assert!(html.contains("design point not simulated yet"));
    let ids = figure_ids(&html);
    for f in [
        "fig-oned-wall_friction",
        "fig-oned-density",
        "fig-pair-friction-surface-1",
    ] {
        assert!(ids.iter().any(|i| i == f), "{f} not drawn: {ids:?}");
    }
    // Stage 1's solution is there.
    let params = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));
    let v = params["parameters"]["mu_pw_s"]["value"].as_f64().unwrap();
    assert!(html.contains(&format!("{v:.4}")));

    report_browser::check_renders(
        &ws.path("out/index.html"),
        &[
            "fig-oned-wall_friction".to_string(),
            "fig-oned-density".to_string(),
        ],
        &[],
    );
}

/// Issue 8 acceptance: one changed replicate of a lab test changes the
/// uncertainties `params --json` reports, and neither `plan` nor `run` of
/// the stage it targets simulates anything: the fit node reruns from the
/// cached simulation results. (A full run would then rerun the cohesion
/// stage's simulations, which use the new ED_a value: that is the
/// sequential calibration, not a cache miss.)
#[test]
fn changing_one_lab_replicate_changes_uncertainties_without_simulating() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let engine = format!("import:{}", import.display());
    let run = json(&ws.demflow(&[
        "run", c, "adhesion", "--engine", &engine, "--json", "--jobs", "2",
    ]));
    assert_eq!(run["success"], true, "{run}");
    let before = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));

    // Replicate 3 of the moist inclined plane (the adhesion stage's target): 39° → 45°.
    edit(
        &ws.path("lab/iron-ore/inclined_plane_moist.csv"),
        "\n3,39\n",
        "\n3,45\n",
    );
    let plan = json(&ws.demflow(&["plan", c, "adhesion", "--engine", &engine, "--json"]));
    assert_eq!(plan["simulations_to_run"], 0, "{}", plan["nodes"]);
    let will: BTreeSet<&str> = plan["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["will_run"] == true)
        .map(|n| n["id"].as_str().unwrap())
        .collect();
    let expected: BTreeSet<&str> = ["lab/incline_moist", "fit/adhesion"].into_iter().collect();
    assert_eq!(will, expected);
    let rerun = json(&ws.demflow(&["run", c, "adhesion", "--engine", &engine, "--json"]));
    assert_eq!(rerun["success"], true, "{rerun}");
    assert_eq!(rerun["simulations_ran"], 0, "{rerun}");
    let after = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));

    let f = |v: &Value, p: &str| {
        v.pointer(p)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("{p}: {v}"))
    };
    let lab_u = "/lab/incline_moist/quantities/sliding_angle/uncertainty";
    assert!(
        f(&after, lab_u) > f(&before, lab_u),
        "lab uncertainty did not grow"
    );
    for k in ["uncertainty", "lo95", "hi95"] {
        let p = format!("/parameters/ed_a/{k}");
        assert_ne!(f(&before, &p), f(&after, &p), "ed_a {k} unchanged");
    }
    // A larger scatter of the replicates widens the interval: replacing 39
    // by 45 moves a value away from the mean (36.65 → 36.95), so the
    // standard uncertainty of the mean grows (0.563 → 0.694 here).
    let width = |v: &Value| f(v, "/parameters/ed_a/hi95") - f(v, "/parameters/ed_a/lo95");
    assert!(
        width(&after) > width(&before),
        "{} → {}",
        width(&before),
        width(&after)
    );
}

/// The browser check itself can fail: a page that loads an external image
/// is caught by the net log, and a missing figure by the DOM check.
#[test]
fn browser_check_catches_network_requests_and_missing_figures() {
    if report_browser::skipped() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("index.html");
    std::fs::write(
        &page,
        "<!doctype html><html><body><figure class=\"plot\" id=\"fig-a\"><svg></svg></figure>\
         <img src=\"http://192.0.2.1/x.png\"></body></html>",
    )
    .unwrap();
    let err =
        std::panic::catch_unwind(|| report_browser::check_renders(&page, &["fig-a".into()], &[]))
            .expect_err("an external image must fail the check");
    let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(
        msg.contains("network request") && msg.contains("192.0.2.1"),
        "{msg}"
    );
    std::fs::write(
        &page,
        "<!doctype html><html><body><p>no figures</p></body></html>",
    )
    .unwrap();
    let err =
        std::panic::catch_unwind(|| report_browser::check_renders(&page, &["fig-a".into()], &[]))
            .expect_err("a missing figure must fail the check");
    let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(msg.contains("fig-a missing"), "{msg}");
}

/// A fit that fails while planning (the lab target lies outside every
/// simulated response, so there is no root) does not stop the report: the
/// stage is reported as failed with the fit's error, the rest is drawn.
#[test]
fn report_names_a_failed_fit_and_draws_the_rest() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    // Wall friction angles 30° higher than the synthetic function: the lab
    // target (≈23.7°) is below every simulated point.
    let text = std::fs::read_to_string(&import).unwrap();
    let shifted: Vec<String> = text
        .lines()
        .map(|l| {
            if !l.starts_with("wall_shear,,,") {
                return l.to_string();
            }
            let mut cells: Vec<String> = l.split(',').map(str::to_string).collect();
            let v: f64 = cells[12].parse().unwrap();
            cells[12] = format!("{}", v + 30.0);
            cells.join(",")
        })
        .collect();
    std::fs::write(&import, shifted.join("\n") + "\n").unwrap();
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    let engine = format!("import:{}", import.display());
    let run = ws.demflow(&["run", c, "wall_friction", "--engine", &engine]);
    assert!(!run.status.success(), "the wall friction fit must fail");

    let (html, err) = report(&ws, &engine, "out");
    let line = err
        .lines()
        .find(|l| l.starts_with("not computed yet: stage 1 (wall_friction)"))
        .unwrap_or_else(|| panic!("stage 1 not reported: {err}"));
    assert!(line.contains("fit failed"), "{line}");
    // Stages after it use μ_pw,s, so they cannot have run.
    assert!(
        err.lines()
            .any(|l| l.starts_with("not computed yet: stage 3 (density)")
                && l.contains("depends on what failed: fit/wall_friction")),
        "{err}"
    );
    let ids = figure_ids(&html);
    assert!(ids.iter().any(|i| i == "fig-oned-density"), "{ids:?}");
    assert!(ids.iter().any(|i| i == "fig-oned-wall_friction"), "{ids:?}");
    assert!(html.contains("fit failed"));
    // Lab-measured parameters are still in the table.
    assert!(html.contains("lab test drop_pp"), "lab values missing");
}
