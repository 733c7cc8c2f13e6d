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

#[test]
fn a_failed_run_names_the_rig_the_node_and_the_log_tail() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = fake(
        tmp.path(),
        "ERROR: Illegal fix wall/gran command (./src/fix_wall_gran.cpp:42)",
        1,
    );
    let e = LiggghtsEngine::new().with_binary(&bin);
    let req = SimRequest {
        rig: "bulk_density".into(),
        settings: serde_json::json!({"preset": "quick"}),
        params: params(),
        material_state: MaterialState::Dry,
        particle: ParticleModel::iron_ore_clump(),
        seed: 5,
        design_point: Default::default(),
    };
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
        fill: spec,
        params: params(),
        material_state: MaterialState::Dry,
        particle: ParticleModel::iron_ore_clump(),
        seed: 9,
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
