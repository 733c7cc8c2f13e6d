//! One range per parameter: campaign validation, the embedded rigs and the
//! DEM engine's material set-up accept and refuse exactly the same values
//! (`demflow_engine_api::params::TABLE`), so a value valid in the campaign
//! is never refused by the engine after upstream work.

use std::path::Path;

use demflow::campaign;
use demflow_dem::{Interaction, Material, MaterialTable};
use demflow_engine_api::{MaterialState, ParamSet, params};
use demflow_rigs::Params;

const CAMPAIGN: &str = include_str!("../pipelines/iron-ore-quick.yaml");

/// The quick campaign with one parameter's source replaced by a literal.
fn campaign_with(name: &str, value: f64) -> Result<campaign::Campaign, String> {
    let line = CAMPAIGN
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{name}:")))
        .expect("the quick campaign sets every parameter");
    let text = CAMPAIGN.replace(line, &format!("  {name}: {{literature: {value:?}}}"));
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/iron-ore-quick.yaml");
    campaign::parse_str(&text, &path).map_err(|e| e.to_string())
}

/// The embedded rigs' answer: every parameter at its default but `name`.
fn rigs_accept(name: &str, value: f64) -> bool {
    let mut set: ParamSet = params::defaults();
    set.insert(name.into(), value);
    let used = params::used_in(MaterialState::Moist);
    Params::from_set(&set, &used, MaterialState::Moist).is_ok()
}

/// The DEM engine's answer, for the parameters that reach a material or a
/// material pair unchanged (ρ_p is a template density, checked by the rigs).
fn engine_accepts(name: &str, value: f64) -> Option<bool> {
    let mut table = MaterialTable::default();
    let material = |young, poisson| Material {
        name: "m".into(),
        young,
        poisson,
    };
    let mut it = Interaction::default();
    match name {
        "E_particle" | "E_wall" => return Some(table.add(material(value, 0.24)).is_ok()),
        "nu_particle" | "nu_wall" => return Some(table.add(material(1e7, value)).is_ok()),
        "e_pp" | "e_pw" => it.restitution = value,
        "mu_pp_s" | "mu_pw_s" => it.friction = value,
        "mu_pp_r" | "mu_pw_r" => it.rolling_friction = value,
        "ed_a" | "ed_c" => it.cohesion_energy_density = value,
        _ => return None,
    }
    let a = table.add(material(1e7, 0.24)).unwrap();
    Some(table.set_interaction(a, a, it).is_ok())
}

#[test]
fn nu_0_49_runs_and_e_0_04_is_refused_everywhere() {
    assert!(campaign_with("nu_particle", 0.49).is_ok());
    assert!(rigs_accept("nu_particle", 0.49));
    assert_eq!(engine_accepts("nu_particle", 0.49), Some(true));

    let err = campaign_with("e_pp", 0.04).unwrap_err();
    assert!(
        err.contains("parameters.e_pp") && err.contains("(0.05, 1]"),
        "{err}"
    );
    assert!(!rigs_accept("e_pp", 0.04));
    assert_eq!(engine_accepts("e_pp", 0.04), Some(false));
}

/// Each range's ends and a step beyond them: all three layers agree on
/// every one. Steps are relative (1e-9 of the bound, or 1e-9 absolute at
/// 0), far above f64 resolution so that `lo − step` really lies outside.
#[test]
fn every_layer_agrees_at_every_range_end() {
    for p in params::TABLE {
        let r = p.range;
        let step = |x: f64| if x == 0.0 { 1e-9 } else { x.abs() * 1e-9 };
        let mut probes = vec![r.lo, r.lo - step(r.lo), r.lo + step(r.lo), p.default];
        if r.hi.is_finite() {
            probes.extend([r.hi, r.hi - step(r.hi), r.hi + step(r.hi)]);
        } else {
            probes.push(1e300);
        }
        for v in probes {
            let expected = r.contains(v);
            assert_eq!(
                campaign::check_parameter_value(p.name, v).is_ok(),
                expected,
                "{} = {v}",
                p.name
            );
            assert_eq!(rigs_accept(p.name, v), expected, "rigs: {} = {v}", p.name);
            if let Some(engine) = engine_accepts(p.name, v) {
                assert_eq!(engine, expected, "engine: {} = {v}", p.name);
            }
        }
    }
    // The full campaign check (literal sources) uses the same function.
    assert!(campaign_with("E_particle", 4.0e6).is_err());
    assert!(campaign_with("E_particle", 5.0e6).is_ok());
}

#[test]
fn dry_runs_read_no_cohesion() {
    let mut set = params::defaults();
    set.insert("ed_c".into(), 5e4);
    set.insert("ed_a".into(), 1e4);
    let dry = Params::from_set(
        &set,
        &params::used_in(MaterialState::Dry),
        MaterialState::Dry,
    )
    .unwrap();
    assert_eq!((dry.ed_a, dry.ed_c), (params::DRY_VALUE, params::DRY_VALUE));
    let moist = Params::from_set(
        &set,
        &params::used_in(MaterialState::Moist),
        MaterialState::Moist,
    )
    .unwrap();
    assert_eq!((moist.ed_a, moist.ed_c), (1e4, 5e4));
    assert_eq!(demflow::default_parameters(), params::defaults());
}
