//! Script generation and failure reporting, without LIGGGHTS: a fake
//! binary stands in for it.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use demflow_engine_api::{
    Engine, FillRequest, MaterialState, NoProgress, ParticleModel, SimRequest,
};
use demflow_liggghts::LiggghtsEngine;
use demflow_liggghts::script::is_prime;

/// A fake `liggghts` that writes `log_line` to the log named by `-log` and exits with `code`.
fn fake(dir: &Path, log_line: &str, code: i32) -> PathBuf {
    let p = dir.join("fake-liggghts");
    let script = format!(
        "#!/bin/sh\nwhile [ $# -gt 0 ]; do if [ \"$1\" = -log ]; then log=$2; fi; shift; done\necho '{log_line}' > \"$log\"\necho MPI_ABORT was invoked\nexit {code}\n"
    );
    std::fs::write(&p, script).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

fn params() -> demflow_engine_api::ParamSet {
    demflow_engine_api::PARAMETERS
        .iter()
        .map(|p| (p.to_string(), 0.0))
        .chain([
            ("E_particle".to_string(), 1e7),
            ("E_wall".to_string(), 2e7),
            ("nu_particle".to_string(), 0.25),
            ("nu_wall".to_string(), 0.37),
            ("e_pp".to_string(), 0.61),
            ("e_pw".to_string(), 0.56),
            ("mu_pw_s".to_string(), 0.47),
            ("mu_pw_r".to_string(), 0.1),
            ("mu_pp_s".to_string(), 0.73),
            ("mu_pp_r".to_string(), 0.28),
            ("rho_p".to_string(), 3609.0),
        ])
        .collect()
}

/// A dry quick-preset request for `rig` with the test parameters and seed 5.
fn quick_request(rig: &str) -> SimRequest {
    SimRequest {
        threads: 1,
        rig: rig.into(),
        settings: serde_json::json!({"preset": "quick"}),
        params: params(),
        material_state: MaterialState::Dry,
        // The quick campaign's model, which the quick presets are sized for.
            particle: ParticleModel::iron_ore_clump().with_scale(2.0),
        seed: 5,
        design_point: Default::default(),
        checkpoint: None,
    }
}

#[test]
fn a_failed_run_names_the_rig_the_node_and_the_log_tail() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = fake(
        tmp.path(),
        "ERROR: Illegal fix wall/gran command (./src/fix_wall_gran.cpp:42)",
        1,
    );
    let e = LiggghtsEngine::new().with_binary(&bin);
    let req = quick_request("bulk_density");
    let node = tmp.path().join("node-abc");
    let err = e
        .run(&req, None, &node, &NoProgress)
        .unwrap_err()
        .to_string();
    assert!(err.contains("bulk_density"), "{err}");
    assert!(err.contains("node-abc"), "{err}");
    assert!(err.contains("Illegal fix wall/gran"), "{err}");
    assert!(err.contains("MPI_ABORT"), "{err}");
}

#[test]
fn generated_scripts_follow_the_liggghts_rules() {
    let tmp = tempfile::tempdir().unwrap();
    // Exits 0 without output: the script is written, the dump is missing.
    let bin = fake(tmp.path(), "done", 0);
    let e = LiggghtsEngine::new().with_binary(&bin);
    let settings = serde_json::json!({"preset": "quick"});
    let spec = e
        .fill_for("split_pipe", &settings, MaterialState::Dry)
        .expect("split_pipe has a fill");
    let req = FillRequest {
        threads: 1,
        fill: spec,
        params: params(),
        material_state: MaterialState::Dry,
        // The quick campaign's model, which the quick presets are sized for.
            particle: ParticleModel::iron_ore_clump().with_scale(2.0),
        seed: 9,
        checkpoint: None,
    };
    let dir = tmp.path().join("fill");
    let err = e.run_fill(&req, &dir, &NoProgress).unwrap_err().to_string();
    assert!(err.contains("settled.dump"), "{err}");
    let text = std::fs::read_to_string(dir.join("fill.in")).unwrap();
    for line in text.lines() {
        assert!(
            !line.trim_end().ends_with('&'),
            "one command per line: {line}"
        );
        // Every seed a prime above 10 000 (LIGGGHTS 3.8 aborts otherwise).
        let words: Vec<&str> = line.split_whitespace().collect();
        for (k, w) in words.iter().enumerate() {
            let seed = match *w {
                "seed" => words.get(k + 1),
                "particletemplate/multisphere" | "particledistribution/discrete" => {
                    words.get(k + 1)
                }
                _ => None,
            };
            if let Some(s) = seed {
                let n: u64 = s.parse().unwrap_or_else(|_| panic!("seed `{s}` in {line}"));
                assert!(n > 10_000 && is_prime(n), "seed {n} in {line}");
            }
        }
    }
    // The fill uses the fill parameters (μ_pp = 0.5 from fill_params), the
    // run's wall friction, per type pair (particle 1, wall 2).
    assert!(
        text.contains("coefficientFriction peratomtypepair 2 5e-1 4.7e-1 4.7e-1 4.7e-1"),
        "{text}"
    );
    assert!(text.contains("youngsModulus peratomtype 1e7 2e7"), "{text}");
    assert!(text.contains("pair_style gran model hertz tangential history rolling_friction cdt"));
    assert!(!text.contains("cohesion"), "dry: no cohesion");
    assert!(text.contains("fix integr all multisphere"));
    for stl in ["pedestal.stl", "pipe.stl", "sleeve.stl"] {
        let m = demflow_dem::mesh::read_stl(&dir.join(stl)).unwrap();
        assert!(!m.is_empty(), "{stl}");
    }
}

/// Runs the fill of `rig` on the fake binary (which writes no dump, so the
/// fill stops after its first invocation) and returns the script text.
fn fill_script(rig: &str, state: MaterialState) -> (String, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    let bin = fake(tmp.path(), "done", 0);
    let e = LiggghtsEngine::new().with_binary(&bin);
    let settings = serde_json::json!({"preset": "quick"});
    e.validate_settings(rig, &settings).unwrap();
    let spec = e.fill_for(rig, &settings, state).expect("has a fill");
    let mut p = params();
    if state == MaterialState::Moist {
        p.insert("ed_a".into(), 8000.0);
        p.insert("ed_c".into(), 150_000.0);
    }
    let req = FillRequest {
        threads: 1,
        fill: spec,
        params: p,
        material_state: state,
        // The quick campaign's model, which the quick presets are sized for.
            particle: ParticleModel::iron_ore_clump().with_scale(2.0),
        seed: 3,
        checkpoint: None,
    };
    let dir = tmp.path().join("fill");
    let err = e.run_fill(&req, &dir, &NoProgress).unwrap_err().to_string();
    assert!(err.contains("settled.dump"), "{err}");
    (std::fs::read_to_string(dir.join("fill.in")).unwrap(), tmp)
}

#[test]
fn the_box_fills_wall_the_container_in_and_level_from_a_dump() {
    let (dc, tmp) = fill_script("double_cell", MaterialState::Dry);
    for id in ["cad_lower_cell", "cad_upper_cell", "cad_gate"] {
        assert!(
            dc.contains(&format!("fix {id} all mesh/surface")),
            "{id}\n{dc}"
        );
    }
    // The loose column is taller than the quick upper cell: a sleeve, as
    // the embedded fill adds one.
    assert!(dc.contains("fix cad_sleeve all mesh/surface"), "{dc}");
    assert!(dc.contains("region column block"), "{dc}");
    assert!(dc.contains("write_restart settled.restart"));
    // The fill's meshes are the embedded geometry: the quick double cell is
    // scaled by 0.5 (upper 250 mm, lower 350 mm wide, 198 mm tall each).
    let lower = demflow_dem::mesh::read_stl(&tmp.path().join("fill/lower_cell.stl")).unwrap();
    let (lo, hi) = lower.bounds();
    assert!(
        (hi.x - lo.x - 0.35).abs() < 1e-9 && (hi.z - 0.198).abs() < 1e-9,
        "{lo:?} {hi:?}"
    );
    let upper = demflow_dem::mesh::read_stl(&tmp.path().join("fill/upper_cell.stl")).unwrap();
    let (lo, hi) = upper.bounds();
    assert!(
        (hi.x - lo.x - 0.25).abs() < 1e-9 && (lo.z - 0.198).abs() < 1e-9,
        "{lo:?} {hi:?}"
    );

    // The silo fill depends on the material state (dry and moist levels).
    let (dry, _t1) = fill_script("silo", MaterialState::Dry);
    let (moist, _t2) = fill_script("chute", MaterialState::Moist);
    for t in [&dry, &moist] {
        for id in ["cad_hopper", "cad_bin", "cad_gate"] {
            assert!(
                t.contains(&format!("fix {id} all mesh/surface")),
                "{id}\n{t}"
            );
        }
    }
    assert!(!dry.contains("cohesion") && moist.contains("cohesion sjkr"));
    let count = |t: &str| {
        let l = t.lines().find(|l| l.contains("insert/pack")).unwrap();
        let w: Vec<&str> = l.split_whitespace().collect();
        let k = w.iter().position(|x| *x == "particles_in_region").unwrap();
        w[k + 1].parse::<usize>().unwrap()
    };
    // 75 mm dry, 60 mm moist above the transition: fewer clumps moist.
    assert!(
        count(&dry) > count(&moist),
        "{} {}",
        count(&dry),
        count(&moist)
    );
}

/// A fill directory as `box_fill` leaves it, with one clump and a sham restart.
fn fake_fill(dir: &Path, rig: &str) {
    std::fs::create_dir_all(dir).unwrap();
    let s = demflow_rigs::Settings::resolve(rig, &serde_json::json!({"preset": "quick"})).unwrap();
    let walls = match rig {
        "double_cell" => {
            let (a, b, c) = demflow_liggghts::rigs::double_cell_meshes(&s);
            vec![("lower_cell", a), ("upper_cell", b), ("gate", c)]
        }
        _ => {
            let (a, b, c) = demflow_liggghts::rigs::silo_meshes(&s);
            vec![("hopper", a), ("bin", b), ("gate", c)]
        }
    };
    let mut list = Vec::new();
    for (name, m) in &walls {
        demflow_dem::mesh::write_stl(&dir.join(format!("{name}.stl")), m, name).unwrap();
        list.push(serde_json::json!({"id": format!("cad_{name}"), "file": format!("{name}.stl")}));
    }
    let meta = serde_json::json!({
        "walls": list, "clumps": 1, "mass": 1e-4,
        "scene": {"dt": 2e-5, "clump_length": 0.008, "r_max": 0.003},
        "box": {"lo": [-0.1, -0.1, -0.05], "hi": [0.1, 0.1, 0.3]},
    });
    std::fs::write(dir.join("fill.json"), meta.to_string()).unwrap();
    std::fs::write(dir.join("fill.restart"), "sham").unwrap();
    std::fs::write(
        dir.join("fill.dump"),
        "ITEM: TIMESTEP\n1000\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n-0.1 0.1\n-0.1 0.1\n-0.05 0.3\nITEM: ATOMS id id_multisphere type x y z vx vy vz radius mass\n1 1 1 0 0 0.1 0 0 0 0.003 1e-4\n2 1 1 0.004 0 0.1 0 0 0 0.001 1e-4\n",
    )
    .unwrap();
}

#[test]
fn the_gated_runs_open_the_gate_and_the_chute_widens_the_box() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = fake(tmp.path(), "done", 0);
    let e = LiggghtsEngine::new().with_binary(&bin);
    let script = |rig: &str, fill: &str| {
        let fill_dir = tmp.path().join(fill);
        if !fill_dir.exists() {
            fake_fill(&fill_dir, rig);
        }
        let req = quick_request(rig);
        let out = tmp.path().join(format!("run_{rig}"));
        // The fake writes no dump: the run fails reading it, after writing the script.
        let err = e
            .run(&req, Some(&fill_dir), &out, &NoProgress)
            .unwrap_err()
            .to_string();
        assert!(err.contains(".dump"), "{rig}: {err}");
        std::fs::read_to_string(out.join(format!("{rig}.in"))).unwrap()
    };
    let dc = script("double_cell", "dc_fill");
    assert!(
        dc.contains("read_restart")
            && dc.contains("cad_lower_cell")
            && dc.contains("cad_upper_cell")
    );
    assert!(!dc.contains("cad_gate"), "the gate is open:\n{dc}");
    assert!(dc.contains("label loop_drain"));
    let silo = script("silo", "silo_fill");
    assert!(
        !silo.contains("cad_gate") && !silo.contains("change_box"),
        "{silo}"
    );
    assert!(
        silo.contains("region silo block")
            && silo.contains("write_dump all custom sample_${k}.dump")
    );
    let chute = script("chute", "silo_fill");
    assert!(
        chute.contains("cad_chute") && chute.contains("change_box all"),
        "{chute}"
    );
    // LIGGGHTS refuses change_box before a run has taken up a restart's per-atom data.
    let run0 = chute.find("run 0").unwrap();
    assert!(run0 < chute.find("change_box").unwrap());
    assert!(chute.contains("jump SELF rested"));
    // The chute reaches below the fill's box: the new floor lies 0.05 m under its lowest point.
    let s =
        demflow_rigs::Settings::resolve("chute", &serde_json::json!({"preset": "quick"})).unwrap();
    let (_, _, bottom) = demflow_liggghts::rigs::chute_geometry(&s);
    assert!(
        chute.contains(&format!(
            "z final {}",
            demflow_liggghts::script::num(bottom - 0.05)
        )),
        "{chute}"
    );
}
