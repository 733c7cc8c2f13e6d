//! What the cache key sees of a rig's settings (`Engine::effective_settings`).

use demflow_engine_api::Engine;
use demflow_rigs::EmbeddedEngine;
use serde_json::json;

#[test]
fn a_preset_and_its_values_spelled_out_are_one_key() {
    let e = EmbeddedEngine::new();
    let quick = e
        .effective_settings("split_pipe", &json!({"preset": "quick"}))
        .unwrap();
    // The preset's values written out by hand, on the full preset.
    let spelled = e.effective_settings("split_pipe", &quick).unwrap();
    assert_eq!(quick, spelled);
    let full = e.effective_settings("split_pipe", &json!({})).unwrap();
    assert_ne!(quick, full, "the quick preset changes settings");
    assert!(
        quick.get("preset").is_none(),
        "the preset name is not keyed"
    );
}

#[test]
fn every_default_is_keyed_so_a_changed_default_changes_only_its_rig() {
    let e = EmbeddedEngine::new();
    let s = e
        .effective_settings("inclined_plane", &json!(null))
        .unwrap();
    let m = s.as_object().unwrap();
    assert!(m.len() > 3, "resolved defaults, not the empty request: {s}");
    // The version no longer carries a hash of all rig files.
    assert!(!e.version().contains("rigs."), "{}", e.version());
}

#[test]
fn an_unknown_rig_is_an_error() {
    let e = EmbeddedEngine::new();
    assert!(e.effective_settings("no_such_rig", &json!({})).is_err());
}

#[test]
fn a_rig_whose_procedure_is_data_keys_its_procedure_and_a_code_rig_does_not() {
    let e = EmbeddedEngine::new();
    // bulk_density's procedure lives in rigs/bulk_density.yaml, which the
    // version's code hash does not cover: the key must.
    let d = e.rig_definition("bulk_density").expect("a definition");
    assert!(
        d["procedure"]["steps"]
            .as_array()
            .is_some_and(|s| !s.is_empty()),
        "{d}"
    );
    // Canonical expressions: fully parenthesised, whatever the file's spacing.
    let text = d.to_string();
    assert!(text.contains("(pour_time + 0.02)"), "{text}");
    // Settings stay settings: the procedure is not among them.
    let s = e.effective_settings("bulk_density", &json!({})).unwrap();
    assert!(
        s.get("rig_file").is_none() && s.get("procedure").is_none(),
        "{s}"
    );
    // A rig whose procedure is Rust code has none (the code hash keys it).
    assert!(e.rig_definition("split_pipe").is_none());
}
