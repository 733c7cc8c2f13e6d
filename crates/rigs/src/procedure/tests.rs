//! Rig files: loading checks, the drum's measurement on synthetic beds, and
//! a small drum run on the embedded engine.

use super::measure::{ParticleView, measure};
use super::resolve::Resolved;
use crate::settings::RigFile;

const DRUM: &str = include_str!("../../../../rigs/drum.yaml");

fn drum() -> RigFile {
    RigFile::parse(DRUM, "rigs/drum.yaml").unwrap()
}

/// The drum file with `from` replaced by `to` (a broken variant).
fn broken(from: &str, to: &str) -> String {
    assert!(DRUM.contains(from), "the drum file contains `{from}`");
    let e = RigFile::parse(&DRUM.replacen(from, to, 1), "tmp/drum.yaml").unwrap_err();
    e.to_string()
}

#[test]
fn the_drum_file_loads_and_declares_its_response_with_a_unit() {
    let f = drum();
    assert_eq!(f.rig, "drum");
    let schema = f.schema().unwrap();
    assert_eq!(schema.responses, ["dynamic_angle"]);
    assert_eq!(schema.response_units["dynamic_angle"], "deg");
    assert!(schema.presets.contains(&"quick".to_string()));
}

#[test]
fn mistakes_in_a_rig_file_are_named_by_file_and_field_when_it_loads() {
    // An expression reading a name that does not exist.
    let e = broken("rate: \"count / fill_time\"", "rate: \"count / fill_tme\"");
    assert!(
        e.contains("tmp/drum.yaml")
            && e.contains("procedure.steps[0].insert.rate")
            && e.contains("fill_tme"),
        "{e}"
    );
    // An expression that does not parse.
    let e = broken("\"60 / rpm\"", "\"60 / / rpm\"");
    assert!(e.contains("tmp/drum.yaml") && e.contains("expected"), "{e}");
    // A motion of a wall that is not there.
    let e = broken("motion: {wall: drum,", "motion: {wall: drun,");
    assert!(
        e.contains("procedure.steps[3].motion.wall") && e.contains("drun"),
        "{e}"
    );
    // Sampling a measurement the rig does not define.
    let e = broken("sample: [dynamic_angle]", "sample: [static_angle]");
    assert!(
        e.contains("procedure.steps[5].run.sample") && e.contains("static_angle"),
        "{e}"
    );
    // Responses and measurements must match.
    let e = broken(
        "responses: [dynamic_angle]",
        "responses: [dynamic_angle, flow]",
    );
    assert!(e.contains("responses") && e.contains("flow"), "{e}");
    // Sampling while settling is refused (both engines: one definition).
    let e = broken(
        "time: \"measure_revolutions * revolution\"",
        "time: \"measure_revolutions * revolution\"\n        settle: {ke_per_clump: 0, min_time: 0}",
    );
    assert!(e.contains("samples or settles"), "{e}");
    // An unknown step or field is a parse error naming it.
    let e = broken("- motion:", "- spin:");
    assert!(e.contains("tmp/drum.yaml") && e.contains("spin"), "{e}");
    // A canonical response keeps its canonical unit.
    let text = DRUM.replace("[dynamic_angle]", "[repose_angle]").replace(
        "    dynamic_angle:\n      unit: deg",
        "    repose_angle:\n      unit: rad",
    );
    let e = RigFile::parse(&text, "tmp/drum.yaml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("canonical response in deg"), "{e}");
}

/// The drum's default settings and the iron-ore clump's quantities.
fn drum_scope(file: &RigFile) -> Resolved {
    let s = crate::Settings::resolve_with(file, &serde_json::json!({})).unwrap();
    let quantities = [
        ("clump_length", 4.0e-3),
        ("clump_volume", 1.466e-8),
        ("clump_mass", 5.3e-5),
        ("r_max", 1.5e-3),
        ("r_min", 0.5e-3),
        ("dt", 7.7e-6),
    ];
    Resolved::new(file.procedure.as_ref().unwrap(), &s.values, &quantities).unwrap()
}

/// A bed in the drum (radius 50 mm, axis y, slab |y| ≤ 12 mm) whose free
/// surface is the line through the axis falling at `angle_deg` towards +x,
/// made rough: touching 0.5 mm spheres in 1 mm columns, 6 mm deep, inside
/// the drum, each column sunk below the line by a uniform random depth in
/// [0, r] (a seeded sequence, the same every run).
fn synthetic_bed(angle_deg: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let (r, h, big_r) = (0.5e-3, 1.0e-3, 50e-3 - 0.5e-3);
    let slope = -angle_deg.to_radians().tan();
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut pos = Vec::new();
    for i in -50..=50 {
        let x = i as f64 * h;
        for j in -12..=12 {
            let y = j as f64 * h;
            let top = slope * x - r * uniform();
            for k in 0..=6 {
                let z = top - r - k as f64 * h;
                if x * x + z * z <= big_r * big_r {
                    pos.push([x, y, z]);
                }
            }
        }
    }
    let radii = vec![r; pos.len()];
    (pos, radii)
}

#[test]
fn the_drum_measures_the_angle_of_a_synthetic_free_surface() {
    let file = drum();
    let res = drum_scope(&file);
    let def = &file.procedure.as_ref().unwrap().measure["dynamic_angle"];
    for angle in [25.0, 35.0, 45.0] {
        let (positions, radii) = synthetic_bed(angle);
        let view = ParticleView {
            positions: &positions,
            radii: &radii,
            coms: &positions,
            masses: &radii,
        };
        let m = measure("dynamic_angle", def, &res, &view).unwrap();
        // Each bin's surface is the highest of its 25 columns' tops, each
        // sunk by U(0, r): the maximum lies within ~r/25 of the line, with
        // a spread of about r/26 ≈ 0.02 mm. A least-squares slope over the
        // flank's ~50 bins along 50 mm then scatters by
        // 0.02 mm·√12 / (50 mm·√50) ≈ 2e-4 rad ≈ 0.01°; the bound allows
        // ten times that, and a wrong window or base (a curved end, the
        // wrong flank direction) costs degrees.
        assert!(
            (m.value - angle).abs() < 0.1,
            "{angle}°: measured {} ({})",
            m.value,
            m.details
        );
    }
}
