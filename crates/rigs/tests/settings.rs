//! Rig files, settings resolution, parameter dependencies and fill specs
//! (no simulation).

use demflow_engine_api::{Engine, EngineError, MaterialState, RIGS};
use demflow_rigs::{EmbeddedEngine, RigFile, Settings};
use serde_json::json;

#[test]
fn every_rig_file_parses_with_both_presets_and_documented_settings() {
    for rig in RIGS {
        let f = RigFile::load(rig).unwrap_or_else(|e| panic!("{rig}: {e}"));
        assert!(
            f.presets.contains_key("full") && f.presets.contains_key("quick"),
            "{rig}"
        );
        for (name, def) in &f.settings {
            assert!(
                !def.doc.trim().is_empty() && !def.unit.is_empty(),
                "{rig}.{name} lacks a doc or unit"
            );
        }
        Settings::resolve(rig, &json!({"preset": "quick"})).unwrap();
        Settings::resolve(rig, &serde_json::Value::Null).unwrap();
    }
}

#[test]
fn campaign_settings_override_the_preset_which_overrides_the_default() {
    let s = Settings::resolve("split_pipe", &json!({"preset": "quick"})).unwrap();
    assert_eq!(s.f64("scale"), 0.8);
    let s = Settings::resolve("split_pipe", &json!({"preset": "quick", "scale": 0.6})).unwrap();
    assert_eq!(s.f64("scale"), 0.6);
    let s = Settings::resolve("split_pipe", &json!({})).unwrap();
    assert_eq!((s.preset.as_str(), s.f64("scale")), ("full", 1.0));
}

#[test]
fn no_rig_setting_or_preset_can_change_the_particle_model() {
    // No rig declares a particle-model setting, so no preset can set one
    // (RigFile::load refuses a preset that sets an undeclared setting) ...
    for rig in RIGS {
        let f = RigFile::load(rig).unwrap();
        for name in f.settings.keys() {
            assert!(
                !demflow_rigs::settings::PARTICLE_MODEL_SETTINGS.contains(&name.as_str())
                    && !name.starts_with("particle"),
                "{rig} declares `{name}`"
            );
        }
    }
    // ... and a request that still sets the old `particle_scale` is told
    // where the particle model lives instead of having it ignored.
    let e = EmbeddedEngine::new();
    let err = e
        .validate_settings("split_pipe", &json!({"preset": "quick", "particle_scale": 2.0}))
        .unwrap_err();
    match &err {
        EngineError::InvalidSetting { rig, field, message } => {
            assert_eq!((rig.as_str(), field.as_str()), ("split_pipe", "particle_scale"));
            assert!(message.contains("`particle:`") && message.contains("--particle-scale"), "{message}");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn every_rig_and_preset_builds_the_campaigns_clump_and_no_other() {
    // Scene::new is the one place where the rigs (and the LIGGGHTS twin,
    // which builds the same scene for Δt and the clump's mass) turn the
    // particle model into a clump. Whatever the rig and preset, the clump's
    // mass and length are those of the model's simulated spheres.
    use demflow_engine_api::ParticleModel;
    let params = demflow_rigs::Params::from_set(
        &[("rho_p".to_string(), 3000.0)].into(),
        &[],
        MaterialState::Dry,
    )
    .unwrap();
    for model in [
        ParticleModel::iron_ore_clump(),
        ParticleModel::iron_ore_clump().with_scale(2.0),
    ] {
        let s = model.scale;
        // Disjoint spheres: exact, 4/3 π (1.5³ + 0.5³) mm³ × s³.
        let volume = 4.0 / 3.0 * std::f64::consts::PI * 3.5e-9 * s.powi(3);
        for rig in RIGS {
            for preset in ["quick", "full"] {
                let settings = Settings::resolve(rig, &json!({"preset": preset})).unwrap();
                let scene =
                    demflow_rigs::common::Scene::new(rig, &params, &model, &settings, 1).unwrap();
                // Relative 1e-12: the mass integral's rounding, far below any scale change.
                assert!(
                    (scene.clump_mass / (3000.0 * volume) - 1.0).abs() < 1e-12,
                    "{rig} {preset} ×{s}: mass {}",
                    scene.clump_mass
                );
                assert!((scene.clump_length - 4e-3 * s).abs() < 1e-15, "{rig} {preset} ×{s}");
                assert!((scene.r_max - 1.5e-3 * s).abs() < 1e-15, "{rig} {preset} ×{s}");
            }
        }
    }
}

#[test]
fn unknown_or_invalid_settings_name_the_rig_and_the_field() {
    let e = EmbeddedEngine::new();
    let err = e
        .validate_settings("full_pipe", &json!({"lift_sped": 0.01}))
        .unwrap_err();
    match &err {
        EngineError::InvalidSetting {
            rig,
            field,
            message,
        } => {
            assert_eq!((rig.as_str(), field.as_str()), ("full_pipe", "lift_sped"));
            assert!(message.contains("lift_speed"), "{message}");
        }
        other => panic!("{other}"),
    }
    let err = e
        .validate_settings("wall_shear", &json!({"dt_factor": 0.5}))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("dt_factor") && err.contains("maximum"),
        "{err}"
    );
    let err = e
        .validate_settings("bulk_density", &json!({"container": "huge"}))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("container") && err.contains("small, large"),
        "{err}"
    );
    let err = e
        .validate_settings("silo", &json!({"preset": "fast"}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown preset `fast`"), "{err}");
    let err = e
        .validate_settings("split_pipe", &json!({"fill_params": {"mu": 1.0}}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a canonical parameter"), "{err}");
    assert!(matches!(
        e.validate_settings("heap", &json!({})),
        Err(EngineError::UnknownRig { .. })
    ));
}

#[test]
fn parameter_dependencies_follow_the_physics() {
    let e = EmbeddedEngine::new();
    let ip = e.parameters_used("inclined_plane", MaterialState::Dry);
    for p in ["mu_pp_s", "mu_pp_r", "e_pp", "ed_a", "ed_c", "mu_pw_r"] {
        assert!(!ip.iter().any(|x| x == p), "inclined plane uses {p}");
    }
    assert!(ip.iter().any(|x| x == "mu_pw_s"));
    assert!(
        e.parameters_used("inclined_plane", MaterialState::Moist)
            .iter()
            .any(|x| x == "ed_a")
    );
    for rig in RIGS {
        let dry = e.parameters_used(rig, MaterialState::Dry);
        assert!(!dry.iter().any(|x| x == "ed_a" || x == "ed_c"), "{rig}");
    }
    // The lid is particle material: the wall shear depends on particle–particle friction.
    assert!(
        e.parameters_used("wall_shear", MaterialState::Dry)
            .iter()
            .any(|x| x == "mu_pp_s")
    );
}

#[test]
fn the_pipe_fill_is_shared_and_made_with_its_own_frictions() {
    let e = EmbeddedEngine::new();
    for preset in ["quick", "full"] {
        let s = json!({"preset": preset});
        let full = e.fill_for("full_pipe", &s, MaterialState::Dry).unwrap();
        let split = e.fill_for("split_pipe", &s, MaterialState::Dry).unwrap();
        assert_eq!(full, split, "full and split pipe share one fill ({preset})");
        assert_eq!(full.name, "pipe_fill");
        // Made with fill_params (the provisional frictions): independent of the CCD variables ...
        assert!(
            !full
                .parameters_used
                .iter()
                .any(|p| p == "mu_pp_s" || p == "mu_pp_r")
        );
        // ... but not of what else shapes the packing.
        for p in ["rho_p", "e_pp", "mu_pw_s", "E_particle"] {
            assert!(full.parameters_used.iter().any(|x| x == p), "{p}");
        }
        assert_eq!(
            e.fill_for("silo", &s, MaterialState::Dry),
            e.fill_for("chute", &s, MaterialState::Dry)
        );
    }
    // A setting the fill does not depend on leaves it alone; one it does, changes it.
    let base = e
        .fill_for(
            "split_pipe",
            &json!({"preset": "quick"}),
            MaterialState::Dry,
        )
        .unwrap();
    let later = e
        .fill_for(
            "split_pipe",
            &json!({"preset": "quick", "settle_time": 0.3}),
            MaterialState::Dry,
        )
        .unwrap();
    assert_eq!(base, later);
    let larger = e
        .fill_for(
            "split_pipe",
            &json!({"preset": "quick", "scale": 0.9}),
            MaterialState::Dry,
        )
        .unwrap();
    assert_ne!(base, larger);
    // fill_params: {} fills with the run's values: then the fill depends on every parameter.
    let own = e
        .fill_for(
            "split_pipe",
            &json!({"preset": "quick", "fill_params": {}}),
            MaterialState::Dry,
        )
        .unwrap();
    assert!(own.parameters_used.iter().any(|p| p == "mu_pp_s"));
    assert!(
        e.fill_for("inclined_plane", &json!({}), MaterialState::Dry)
            .is_none()
    );
    assert!(
        e.fill_for("bulk_density", &json!({}), MaterialState::Dry)
            .is_none()
    );
}

#[test]
fn the_version_is_the_crate_version_and_the_code_hash() {
    // The rig files reach the cache key through the resolved settings
    // (Engine::effective_settings, tests/keys.rs), not the version; the
    // engine, measurement and rig source code reaches it through the hash
    // build.rs computes.
    let v = EmbeddedEngine::new().version();
    let (crate_version, code) = v.split_once("+code.").expect("version+code.HASH");
    assert_eq!(crate_version, env!("CARGO_PKG_VERSION"));
    assert_eq!(code.len(), 16, "{v}");
    assert!(code.chars().all(|c| c.is_ascii_hexdigit()), "{v}");
}
