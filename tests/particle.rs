//! The particle model belongs to the campaign (box 4): it keys every node
//! but the lab nodes, `params` states it, and the old per-rig
//! `particle_scale` is refused with a message that says where the model
//! lives now.

mod common;

use common::*;

fn ids(v: &serde_json::Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap().to_string())
        .collect()
}

#[test]
fn campaigns_that_differ_only_in_the_particle_model_share_nothing() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    let engine = format!("import:{}", import.display());
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    // The whole campaign on the declared clump, then ×2 on the same cache
    // (same campaign name and every other input: only the model differs).
    let first = json(&ws.demflow(&["run", c, "--engine", &engine, "--json"]));
    assert_eq!(first["success"], true, "{first}");
    let plan_a = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    edit(&ws.campaign(), "particle:\n", "particle:\n  scale: 2.0\n");
    let plan = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    let nodes = plan["nodes"].as_array().unwrap();
    assert!(nodes.len() > 50, "{plan}");
    for n in nodes {
        let id = n["id"].as_str().unwrap();
        // Lab nodes read only lab files: the model cannot change them.
        let expected = !id.starts_with("lab/");
        assert_eq!(n["will_run"], expected, "{id}: {n}");
    }
    let second = json(&ws.demflow(&["run", c, "--engine", &engine, "--json"]));
    assert_eq!(second["success"], true, "{second}");
    let ran = ids(&second["ran"]);
    assert!(ran.iter().any(|id| id == "params"), "{second}");
    assert!(ran.iter().all(|id| !id.starts_with("lab/")), "{second}");
    // Every node's key, once everything is computed: the two campaigns share
    // exactly the lab nodes' keys (lab nodes read lab files only).
    let plan_b = json(&ws.demflow(&["plan", c, "--engine", &engine, "--json"]));
    let keys = |plan: &serde_json::Value| -> Vec<(String, String)> {
        plan["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| {
                let key = n["key"].as_str().unwrap_or_else(|| panic!("no key: {n}"));
                (n["id"].as_str().unwrap().to_string(), key.to_string())
            })
            .collect()
    };
    let (a, b) = (keys(&plan_a), keys(&plan_b));
    for (id, key) in &b {
        let shared: Vec<&String> = a.iter().filter(|(_, k)| k == key).map(|(i, _)| i).collect();
        if id.starts_with("lab/") {
            assert_eq!(shared, vec![id], "{id}");
        } else {
            assert!(shared.is_empty(), "{id} shares its key with {shared:?}");
        }
    }
}

#[test]
fn params_states_the_particle_model_the_set_is_valid_for() {
    let ws = Workspace::new();
    let import = ws.write_import("results.csv", true);
    let engine = format!("import:{}", import.display());
    edit(&ws.campaign(), "particle:\n", "particle:\n  scale: 2.0\n");
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    assert!(ws.demflow(&["run", c, "--engine", &engine]).status.success());
    let v = json(&ws.demflow(&["params", c, "--engine", &engine, "--json"]));
    let p = &v["particle"];
    assert_eq!(p["scale"], 2.0, "{v}");
    // The simulated spheres: the declared 1.5 + 0.5 mm, doubled.
    assert_eq!(p["spheres"][0]["radius"], 3.0e-3, "{p}");
    assert_eq!(p["spheres"][1]["radius"], 1.0e-3, "{p}");
    assert_eq!(p["spheres"][1]["center"][0], 4.0e-3, "{p}");
    assert_eq!(p["declared_radii"][0], 1.5e-3, "{p}");
    // Mass = calibrated ρ_p × the exact union volume 8 × 4/3 π (1.5³ + 0.5³) mm³
    // (relative 1e-12: floating-point rounding of the two products).
    let rho = v["parameters"]["rho_p"]["value"].as_f64().unwrap();
    assert_eq!(p["rho_p"].as_f64(), Some(rho));
    let volume = 8.0 * 4.0 / 3.0 * std::f64::consts::PI * 3.5e-9;
    let mass = p["mass_kg"].as_f64().unwrap();
    assert!((mass / (rho * volume) - 1.0).abs() < 1e-12, "{p}");
    assert_eq!(p["hash"].as_str().unwrap().len(), 64, "{p}");
    let text = String::from_utf8_lossy(
        &ws.demflow(&["params", c, "--engine", &engine]).stdout,
    )
    .to_string();
    assert!(
        text.contains("radii 3 + 1 mm (declared 1.5 + 0.5 mm × 2")
            && text.contains(&p["hash"].as_str().unwrap()[..12])
            && text.contains("hold for this particle model only"),
        "{text}"
    );
}

#[test]
fn a_per_rig_particle_scale_is_an_error_that_says_what_to_do() {
    let ws = Workspace::new();
    let c = ws.campaign();
    let c = c.to_str().unwrap();
    // The base settings of one rig ...
    edit(
        &ws.campaign(),
        "  split_pipe:     {preset: full}",
        "  split_pipe:     {preset: full, particle_scale: 2.0}",
    );
    let text = std::fs::read_to_string(ws.campaign()).unwrap();
    let line = 1 + text
        .lines()
        .position(|l| l.contains("particle_scale"))
        .unwrap();
    let out = ws.demflow(&["plan", c]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("rigs.split_pipe.particle_scale")
            && err.contains(&format!(":{line}:"))
            && err.contains("`particle:`")
            && err.contains("--particle-scale"),
        "{err}"
    );
    // ... and `demflow rig --set` both refuse it, naming the replacement.
    let out = ws.demflow(&["rig", "split_pipe", "--set", "particle_scale=2"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("--particle-scale") && err.contains("not a rig setting"), "{err}");
    // A bad coarse-graining factor names the field.
    let ws = Workspace::new();
    edit(&ws.campaign(), "particle:\n", "particle:\n  scale: 0\n");
    let out = ws.demflow(&["plan", ws.campaign().to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("particle.scale"), "{}", stderr(&out));
}
