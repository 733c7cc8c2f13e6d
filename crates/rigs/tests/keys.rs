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
