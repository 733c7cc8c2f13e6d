//! The smaller commands: graph, gc, rig, bench.

mod common;

use common::*;

#[test]
fn graph_exports_dot_and_mermaid() {
    let ws = Workspace::new();
    let c = ws.campaign();
    let dot = ws.demflow(&["graph", c.to_str().unwrap(), "--format", "dot"]);
    assert!(dot.status.success(), "{}", stderr(&dot));
    let dot = String::from_utf8_lossy(&dot.stdout);
    assert!(
        dot.starts_with("digraph")
            && dot.contains("fit/cohesion")
            && dot.contains("sim/cohesion/split_pipe/p1"),
        "{dot}"
    );
    let mm = ws.demflow(&["graph", c.to_str().unwrap(), "--format", "mermaid"]);
    assert!(mm.status.success());
    let mm = String::from_utf8_lossy(&mm.stdout);
    assert!(mm.contains("flowchart") || mm.contains("graph"), "{mm}");
}

#[test]
fn gc_removes_only_entries_no_campaign_references() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let engine = format!("import:{}", import.display());
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    assert_eq!(
        json(&ws.demflow(&["run", c, "density", "--engine", &engine, "--json"]))["success"],
        true
    );
    // A changed lab file leaves the old bulk_small entry (and the density
    // fit for the old target) unreferenced.
    edit(
        &ws.path("lab/iron-ore/bulk_density_small_container.csv"),
        "\n1,6.01715e-5,0.1099\n",
        "\n1,6.01715e-5,0.1100\n",
    );
    assert_eq!(
        json(&ws.demflow(&["run", c, "density", "--engine", &engine, "--json"]))["success"],
        true
    );
    let dry = ws.demflow(&["gc", c, "--engine", &engine, "--dry-run"]);
    assert!(dry.status.success(), "{}", stderr(&dry));
    let listing = String::from_utf8_lossy(&dry.stdout).to_string();
    assert!(
        listing.contains("would remove") && listing.contains("lab/bulk_small"),
        "{listing}"
    );
    let gc = ws.demflow(&["gc", c, "--engine", &engine]);
    assert!(gc.status.success());
    let again = ws.demflow(&["gc", c, "--engine", &engine, "--dry-run"]);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("would remove 0 entries"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
    // Everything the campaign needs is still there.
    let rerun = json(&ws.demflow(&["run", c, "density", "--engine", &engine, "--json"]));
    assert_eq!(rerun["ran"].as_array().unwrap().len(), 0, "{rerun}");
}

#[test]
fn rig_runs_one_simulation_through_the_engine() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", false);
    let out = ws.demflow(&[
        "rig",
        "split_pipe",
        "--moist",
        "--set",
        "ed_c=100000",
        "--json",
        "--engine",
        &format!("import:{}", import.display()),
    ]);
    let v = json(&out);
    let expected = moist_split_angle(100000.0);
    // The synthetic row carries a wobble of at most 0.1°.
    assert!(
        (v["responses"]["repose_angle"].as_f64().unwrap() - expected).abs() <= 0.1,
        "{v}"
    );
    assert_eq!(v["params"]["ed_c"], 100000.0);
    let bad = ws.demflow(&["rig", "split_pipe", "--set", "e_pp=1.5"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("(0.05, 1]"), "{}", stderr(&bad));
}

#[test]
fn bench_pour_reports_throughput_and_bed() {
    let ws = Workspace::new();
    let v = json(&ws.demflow(&[
        "bench",
        "pour",
        "--steps",
        "20",
        "--clumps",
        "50",
        "--threads",
        "1",
        "--json",
    ]));
    assert!(
        v["embedded"]["sphere_steps_per_second"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert_eq!(v["embedded"]["steps"], 20);
}

#[test]
fn rig_takes_settings_keeps_files_on_request_and_refuses_what_it_would_ignore() {
    let ws = Workspace::new();
    let out_dir = ws.path("run1");
    // The cheapest real run: one ×2 clump on a plate tilting at 7.2 °/s.
    let run = |extra: &[&str]| {
        let mut a = vec![
            "rig",
            "inclined_plane",
            "--particle-scale",
            "2",
            "--set",
            "mu_pw_s=0.3",
            "--setting",
            "settle_time=0.05",
            "--json",
        ];
        a.extend_from_slice(extra);
        ws.demflow(&a)
    };
    let fast = json(&run(&[
        "--setting",
        "period=50",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert_eq!(fast["settings"]["period"], 50.0, "{fast}");
    assert_eq!(fast["settings"]["settle_time"], 0.05, "{fast}");
    let files: Vec<&str> = fast["files"]["out"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(!files.is_empty(), "{fast}");
    for f in &files {
        assert!(out_dir.join("out").join(f).is_file(), "{f} kept");
    }
    // The setting reaches the run: a rigid clump slides at atan(0.3) =
    // 16.7° plus a lag that grows with the tilt rate (tests/incline.rs).
    let slow = json(&run(&["--setting", "period=300"]));
    let angle = |v: &serde_json::Value| v["responses"]["sliding_angle"].as_f64().unwrap();
    assert!(
        angle(&fast) > angle(&slow),
        "{} vs {}",
        angle(&fast),
        angle(&slow)
    );
    assert!(slow["files"].is_null());

    // Never over earlier results.
    let again = run(&["--out", out_dir.to_str().unwrap()]);
    assert!(!again.status.success());
    assert!(
        stderr(&again).contains("exists and is not empty"),
        "{}",
        stderr(&again)
    );
    // A setting the rig does not have, a value out of its range, a
    // parameter a dry run does not use: errors that say what to do.
    let bad = run(&["--setting", "nope=1"]);
    assert!(
        stderr(&bad).contains("has no setting `nope`"),
        "{}",
        stderr(&bad)
    );
    let bad = run(&["--setting", "period=0.1"]);
    assert!(
        stderr(&bad).contains("below the minimum"),
        "{}",
        stderr(&bad)
    );
    let bad = run(&["--set", "ed_a=15000"]);
    assert!(!bad.status.success());
    assert!(
        stderr(&bad).contains("when dry: add --moist"),
        "{}",
        stderr(&bad)
    );
}

/// `bench rig` runs the same window of the pipe fill in both engines and
/// reports each one's throughput and the ratio (quick preset and ×2 clumps
/// so that it costs seconds; LIGGGHTS skipped with DEMFLOW_SKIP_LIGGGHTS=1,
/// as in the cross-engine tests).
#[test]
fn bench_rig_times_one_segment_in_both_engines() {
    let ws = Workspace::new();
    let skip = std::env::var("DEMFLOW_SKIP_LIGGGHTS").is_ok_and(|v| v == "1");
    let mut args = vec![
        "bench",
        "rig",
        "full_pipe",
        "--preset",
        "quick",
        "--particle-scale",
        "2",
        "--phase",
        "lift",
        "--from",
        "0.002",
        "--sim-time",
        "0.001",
        "--threads",
        "1",
        "--json",
    ];
    if !skip {
        args.push("--compare-liggghts");
    }
    let v = json(&ws.demflow(&args));
    let ours = &v["embedded"];
    // Δt of the quick preset's ×2 clumps is ~2.9e-5 s (0.19 × Rayleigh):
    // 0.001 s is a few dozen steps, the same count in both engines.
    let steps = ours["steps"].as_u64().unwrap();
    assert!(steps >= 10, "{v}");
    assert!(
        ours["sphere_steps_per_second"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert!(ours["start_time"].as_f64().unwrap() > 0.0, "{v}");
    if !skip {
        let theirs = &v["liggghts"];
        assert_eq!(theirs["steps"].as_u64(), Some(steps), "{v}");
        assert!(v["speed_ratio"].as_f64().unwrap() > 0.0, "{v}");
        // Same procedure, seed rules and scrape: the clump counts agree to
        // the insertion's randomness (LIGGGHTS places its own column); a
        // fifth is far beyond that and far below a wrong segment (none, or
        // the unscraped overfill).
        let (a, b) = (
            ours["spheres"].as_f64().unwrap(),
            theirs["spheres"].as_f64().unwrap(),
        );
        assert!((a / b - 1.0).abs() < 0.2, "spheres {a} vs {b}");
    }
    let bad = ws.demflow(&[
        "bench",
        "rig",
        "wall_shear",
        "--phase",
        "fill",
        "--sim-time",
        "0.01",
    ]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("full_pipe"), "{}", stderr(&bad));
}
