//! Rig files outside the build (issue #17): a rig written as data in a
//! temporary directory, unknown to the build, with a response name of its
//! own, runs in a campaign on both engines; its cache key follows what the
//! file does, not how it is written; `demflow rig --rig-file` runs it ad hoc.
//!
//! The rig is a tiny "box pour" (60 ×1.5-scaled clumps poured into an
//! open box, settled, the bulk density of a central cylinder measured),
//! sized so that each simulation takes about a second: the values mean
//! nothing as physics, which does not matter here.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

const RIG: &str = r#"
# A tiny pour into a box: a rig only this test knows.
rig: box_pour
description: pour clumps into an open box, settle, measure the bulk density of a central cylinder
responses: [box_density]
settings:
  side_mm: {default: 24.0, unit: mm, min: 5.0, doc: "box side"}
  clumps: {default: 60, unit: "-", min: 1, doc: "clumps poured"}
  settle_time: {default: 0.15, unit: s, min: 0.0, doc: "settling time after the pour"}
  dt_factor: {default: 0.19, unit: "-", min: 0.001, max: 0.19, doc: "timestep / Rayleigh time"}
  dt: {default: 0.0, unit: s, min: 0.0, doc: "fixed timestep (0: dt_factor)"}
presets:
  full: {}
  quick: {}
procedure:
  derived:
    half: "0.5 * side_mm * 1e-3"
  domain:
    min: ["-half - clump_length", "-half - clump_length", "-clump_length"]
    max: ["half + clump_length", "half + clump_length", "4 * half + 4 * clump_length"]
  walls:
    - name: box
      mesh:
        - box_open_top: {min: ["-half", "-half", 0], max: [half, half, "2 * half"]}
  steps:
    - insert:
        region: {box: {min: ["-half + clump_length", "-half + clump_length", "half"], max: ["half - clump_length", "half - clump_length", "4 * half"]}}
        count: clumps
        rate: "clumps / 0.05"
        stream: 1
    - run: {phase: pour, time: 0.1}
    - run: {phase: settle, time: settle_time}
  measure:
    box_density:
      unit: kg/m3
      doc: "mass of the clumps whose centre lies in the central cylinder / its volume"
      method:
        bulk_density: {centre: [0, 0], radius: "half - clump_length", z_min: 0, z_max: "half"}
"#;

const CAMPAIGN: &str = r#"
campaign: rig-file
engine: ENGINE
seed: 10007
particle:
  scale: 1.5
  spheres:
    - {center: [0.0, 0.0, 0.0], radius: 1.5e-3}
    - {center: [2.0e-3, 0.0, 0.0], radius: 0.5e-3}
lab: {}
parameters:
  E_particle:  {literature: 1.0e7}
  E_wall:      {literature: 1.0e7}
  nu_particle: {literature: 0.24}
  nu_wall:     {literature: 0.37}
  e_pp:        {literature: 0.61}
  e_pw:        {literature: 0.56}
  mu_pw_s:     {literature: 0.45}
  mu_pw_r:     {literature: 0.1}
  mu_pp_s:     {literature: 0.5}
  mu_pp_r:     {literature: 0.5}
  rho_p:       {stage: density}
  ed_a:        {literature: 0}
  ed_c:        {literature: 0}
rigs:
  box_pour: {file: rigs/box_pour.yaml, preset: quick}
stages:
  - name: density
    calibrates: [rho_p]
    material: dry
    design: {levels: [2000, 5000]}
    responses:
      - {rig: box_pour, response: box_density, target: {value: 1500, uncertainty: 50}}
    fit: {order: 1}
"#;

fn write_workspace(dir: &Path, engine: &str) -> std::path::PathBuf {
    std::fs::create_dir_all(dir.join("rigs")).unwrap();
    std::fs::write(dir.join("rigs/box_pour.yaml"), RIG).unwrap();
    let c = dir.join("campaign.yaml");
    std::fs::write(&c, CAMPAIGN.replace("ENGINE", engine)).unwrap();
    c
}

fn demflow(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env("DEMFLOW_CACHE", dir.join("cache"))
        .output()
        .unwrap()
}

fn ok(out: &std::process::Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs the campaign on `engine`; returns the calibrated ρ_p and the two
/// design runs' responses.
fn campaign_on(engine: &str) -> (f64, Vec<f64>) {
    let ws = tempfile::tempdir().unwrap();
    let c = write_workspace(ws.path(), engine);
    let c = c.to_str().unwrap();
    ok(&demflow(ws.path(), &["run", c, "-j", "2"]), "run");
    let out = demflow(ws.path(), &["params", c, "--json"]);
    ok(&out, "params");
    let v = json(&out);
    let rho = v["parameters"]["rho_p"]["value"].as_f64().unwrap();
    let exported = demflow(ws.path(), &["export", c, "--format", "json"]);
    ok(&exported, "export");
    let e = json(&exported);
    let responses: Vec<f64> = e["simulations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["responses"]["box_density"].as_f64().unwrap())
        .collect();
    (rho, responses)
}

#[test]
fn a_rig_file_unknown_to_the_build_runs_in_a_campaign_on_the_embedded_engine() {
    let (rho, responses) = campaign_on("embedded");
    assert_eq!(responses.len(), 2, "{responses:?}");
    // A bed's bulk density lies between nothing and the solid density; the
    // design's two densities (2000, 5000) scale it, so the solution for a
    // 1500 kg/m³ target is a particle density that gives it.
    assert!(
        responses.iter().all(|r| *r > 100.0 && *r < 5000.0),
        "{responses:?}"
    );
    assert!(rho.is_finite() && rho > 0.0, "{rho}");
}

#[test]
fn the_same_rig_file_runs_in_a_campaign_on_liggghts() {
    if std::env::var("DEMFLOW_SKIP_LIGGGHTS").is_ok_and(|v| v == "1") {
        return;
    }
    let (rho, responses) = campaign_on("liggghts");
    assert_eq!(responses.len(), 2, "{responses:?}");
    assert!(
        responses.iter().all(|r| *r > 100.0 && *r < 5000.0),
        "{responses:?}"
    );
    assert!(rho.is_finite() && rho > 0.0, "{rho}");
}

#[test]
fn the_key_covers_what_the_rig_file_does_not_how_it_is_written() {
    let ws = tempfile::tempdir().unwrap();
    let c = write_workspace(ws.path(), "embedded");
    let c = c.to_str().unwrap();
    let plan = |ws: &Path| {
        let out = demflow(ws, &["plan", c, "--json"]);
        ok(&out, "plan");
        json(&out)
    };
    let key = |p: &serde_json::Value| plan_node(p, "sim/density/box_pour/p1")["key"].clone();
    let before = key(&plan(ws.path()));
    // Comments, spacing and the order of the derived quantities change nothing.
    let rig = ws.path().join("rigs/box_pour.yaml");
    edit(
        &rig,
        "# A tiny pour into a box: a rig only this test knows.",
        "# reworded",
    );
    edit(
        &rig,
        "half: \"0.5 * side_mm * 1e-3\"",
        "half: \"0.5*side_mm*1e-3\"   # the half side",
    );
    assert_eq!(key(&plan(ws.path())), before, "formatting changed the key");
    // A change to the procedure is a new key.
    edit(
        &rig,
        "run: {phase: pour, time: 0.1}",
        "run: {phase: pour, time: 0.12}",
    );
    assert_ne!(key(&plan(ws.path())), before, "a longer pour kept the key");
}

#[test]
fn campaign_errors_name_the_rig_file_and_what_is_wrong() {
    let ws = tempfile::tempdir().unwrap();
    let c = write_workspace(ws.path(), "embedded");
    let cs = c.to_str().unwrap();
    // The campaign's name for the rig must be the file's.
    edit(&c, "  box_pour: {file:", "  box_fill: {file:");
    let out = demflow(ws.path(), &["plan", cs]);
    let e = stderr(&out);
    assert!(
        !out.status.success() && e.contains("rigs.box_fill.file") && e.contains("box_pour"),
        "{e}"
    );
    edit(&c, "  box_fill: {file:", "  box_pour: {file:");
    // A response the file does not measure.
    edit(&c, "response: box_density", "response: bulk_density");
    let out = demflow(ws.path(), &["plan", cs]);
    let e = stderr(&out);
    assert!(
        !out.status.success() && e.contains("measures box_density"),
        "{e}"
    );
    edit(&c, "response: bulk_density", "response: box_density");
    // A broken rig file: the file, the field, what is expected.
    edit(
        &ws.path().join("rigs/box_pour.yaml"),
        "count: clumps",
        "count: clump",
    );
    let out = demflow(ws.path(), &["plan", cs]);
    let e = stderr(&out);
    assert!(
        !out.status.success()
            && e.contains("box_pour.yaml")
            && e.contains("procedure.steps[0].insert.count")
            && e.contains("clump"),
        "{e}"
    );
}

#[test]
fn demflow_rig_runs_a_rig_file_ad_hoc_with_its_own_unit() {
    let ws = tempfile::tempdir().unwrap();
    write_workspace(ws.path(), "embedded");
    let out = demflow(
        ws.path(),
        &[
            "rig",
            "--rig-file",
            "rigs/box_pour.yaml",
            "--particle-scale",
            "1.5",
            "--threads",
            "1",
        ],
    );
    ok(&out, "rig --rig-file");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("box_density") && text.contains("kg/m3"),
        "{text}"
    );
    // A built-in name in a rig file is refused: the build's rig would be ambiguous.
    edit(
        &ws.path().join("rigs/box_pour.yaml"),
        "rig: box_pour",
        "rig: bulk_density",
    );
    let out = demflow(ws.path(), &["rig", "--rig-file", "rigs/box_pour.yaml"]);
    let e = stderr(&out);
    assert!(!out.status.success() && e.contains("built-in rig"), "{e}");
}
