//! Bad input: every error names where and what.

mod common;

use common::*;

/// Edit the workspace campaign, run `plan`, return (success, stderr).
fn plan_after(ws: &Workspace, from: &str, to: &str) -> (bool, String) {
    edit(&ws.campaign(), from, to);
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    (out.status.success(), stderr(&out))
}

#[test]
fn malformed_yaml_names_line_and_column() {
    let ws = Workspace::new();
    let (ok, err) = plan_after(&ws, "seed: 10007\n", "seed: [10007\n");
    assert!(!ok);
    // "iron-ore.yaml:<line>:<column>:" from our own message.
    let re = err
        .lines()
        .find(|l| l.contains("iron-ore.yaml:"))
        .unwrap_or_else(|| panic!("{err}"));
    let after = re.split("iron-ore.yaml:").nth(1).unwrap();
    let mut parts = after.split(':');
    let line: u64 = parts
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{re}"));
    let column: u64 = parts
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{re}"));
    assert!(line >= 7 && column >= 1, "{re}");
}

#[test]
fn unknown_keys_are_errors() {
    let ws = Workspace::new();
    let (ok, err) = plan_after(&ws, "seed: 10007\n", "seed: 10007\ncolour: red\n");
    assert!(!ok);
    assert!(err.contains("colour"), "{err}");
    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "{kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv}",
        "{kind: drop_test, file: lab/iron-ore/drop_test_particle_particle.csv, bogus: 1}",
    );
    assert!(!ok);
    assert!(
        err.contains("lab.drop_pp") && err.contains("bogus"),
        "{err}"
    );
    let ws = Workspace::new();
    let (ok, err) = plan_after(&ws, "    fit: {order: 2}", "    fit: {order: 2, oder: 1}");
    assert!(!ok);
    assert!(err.contains("oder"), "{err}");
    // Rig settings are the engine's to check; the CLI names where they are.
    let ws = Workspace::new();
    let (ok, err) = plan_after(&ws, "  bulk_density:   {preset: full}", "  bulk_density:   {preset: full, bogus: 1}");
    assert!(!ok);
    assert!(err.contains("rigs.bulk_density") && err.contains("bogus"), "{err}");
}

#[test]
fn a_stage_cycle_is_named() {
    // Without a provisional value, wall_friction needs mu_pp_s from the
    // later friction stage, which needs mu_pw_s from wall_friction.
    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "mu_pp_s:     {stage: friction, provisional: 0.5}",
        "mu_pp_s:     {stage: friction}",
    );
    assert!(!ok);
    assert!(
        err.contains("cycle: stage wall_friction (uses mu_pp_s) -> stage friction (uses mu_pw_s) -> stage wall_friction"),
        "{err}"
    );
}

#[test]
fn missing_lab_file_is_named() {
    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "lab/iron-ore/drop_test_particle_wall.csv",
        "lab/iron-ore/drop_test_particle_wal.csv",
    );
    assert!(!ok);
    assert!(
        err.contains("lab/iron-ore/drop_test_particle_wal.csv")
            && err.contains("relative to the campaign file"),
        "{err}"
    );
}

#[test]
fn malformed_csv_row_names_file_and_line() {
    let ws = Workspace::new();
    edit(
        &ws.path("lab/iron-ore/drop_test_particle_particle.csv"),
        "\n3,200,85\n",
        "\n3,200,8x5\n",
    );
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    let err = stderr(&out);
    assert!(!out.status.success());
    // Line 4 of the file (header is line 1), the bad text and the node.
    assert!(
        err.contains("drop_test_particle_particle.csv")
            && err.contains('4')
            && err.contains("8x5")
            && err.contains("lab/drop_pp"),
        "{err}"
    );
}

#[test]
fn unphysical_values_are_rejected() {
    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "rho_p:       {stage: density, provisional: 3609}",
        "rho_p:       {stage: density, provisional: -3609}",
    );
    assert!(!ok);
    assert!(
        err.contains("parameters.rho_p") && err.contains("-3609") && err.contains("density"),
        "{err}"
    );

    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "e_pp:        {lab: drop_pp.e}",
        "e_pp:        {literature: 1.2}",
    );
    assert!(!ok);
    assert!(
        err.contains("parameters.e_pp") && err.contains("(0.05, 1]"),
        "{err}"
    );

    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "levels: [2000, 3000, 4000, 5000]",
        "levels: [-2000, 3000, 4000, 5000]",
    );
    assert!(!ok);
    assert!(
        err.contains("stages.density.design") && err.contains("-2000"),
        "{err}"
    );
}

#[test]
fn a_target_outside_the_response_range_says_widen_the_design() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    edit(
        &ws.campaign(),
        "- {rig: wall_shear, response: wall_friction_angle, target: {lab: wall_shear.wall_friction_angle}}",
        "- {rig: wall_shear, response: wall_friction_angle, target: {value: 50}}",
    );
    let out = ws.demflow(&[
        "run",
        ws.campaign().to_str().unwrap(),
        "wall_friction",
        "--engine",
        &format!("import:{}", import.display()),
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("fit/wall_friction") && err.contains("widen the design"),
        "{err}"
    );
}

#[test]
fn unknown_stage_reference_and_target_are_errors() {
    let ws = Workspace::new();
    let (ok, err) = plan_after(
        &ws,
        "ed_c:        {stage: cohesion, provisional: 0}",
        "ed_c:        {stage: cohesoin, provisional: 0}",
    );
    assert!(!ok);
    assert!(err.contains("unknown stage `cohesoin`"), "{err}");
    let ws = Workspace::new();
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap(), "cohesoin"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("unknown target `cohesoin`"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_missing_import_row_fails_that_node_naming_rig_and_point() {
    // Calibration rows only: with --keep-going every stage still calibrates,
    // and each verification/validation/sensitivity run fails on its own.
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let c = ws.campaign();
    let out = ws.demflow(&[
        "run",
        c.to_str().unwrap(),
        "--keep-going",
        "--json",
        "--engine",
        &format!("import:{}", import.display()),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ran: Vec<&str> = v["ran"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert!(
        ran.contains(&"fit/cohesion") && ran.contains(&"params"),
        "{ran:?}"
    );
    let failed = v["failed"].as_array().unwrap();
    let silo = failed
        .iter()
        .find(|f| f["id"] == "sens/silo/mu_pp_s=0.1")
        .unwrap_or_else(|| panic!("{failed:?}"));
    let msg = silo["error"].as_str().unwrap();
    // The node, the rig and the point, and the inputs it ran with.
    assert!(
        msg.contains("silo") && msg.contains("mu_pp_s=0.1") && msg.contains("results.csv"),
        "{msg}"
    );
    assert!(
        msg.contains("param:mu_pp_r"),
        "failure should list the resolved inputs: {msg}"
    );
    assert!(
        v["skipped"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s == "summary/sensitivity")
    );
    assert!(
        stderr(&out).contains("error: node sens/silo/mu_pp_s=0.1 failed"),
        "{}",
        stderr(&out)
    );
}
