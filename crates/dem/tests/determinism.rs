//! A run with 1 thread and with 2 threads gives bitwise-identical states, and
//! a saved state restored and continued matches the uninterrupted run bitwise.

mod common;

use common::ore_world;
use demflow_dem::*;

fn pour(threads: usize) -> World {
    let (mut w, m) = ore_world(
        SimConfig {
            threads,
            skin: 5e-4,
            ..SimConfig::default()
        },
        Interaction {
            restitution: 0.61,
            friction: 0.73,
            rolling_friction: 0.28,
            cohesion_energy_density: 0.0,
        },
    );
    let perspex = w
        .add_material(Material {
            name: "perspex".into(),
            young: 1e7,
            poisson: 0.37,
        })
        .unwrap();
    w.set_interaction(
        m,
        perspex,
        Interaction {
            restitution: 0.56,
            friction: 0.47,
            rolling_friction: 0.1,
            cohesion_energy_density: 1e4,
        },
    )
    .unwrap();
    let t = w
        .add_template(ClumpTemplate::iron_ore(), 3609.0, m)
        .unwrap();
    // A mesh cup (open box) and a plane floor below it.
    w.add_wall(Wall::mesh(
        "cup",
        mesh::box_open_top(
            Vec3::new(-0.012, -0.012, 0.0),
            Vec3::new(0.012, 0.012, 0.03),
        ),
        perspex,
    ))
    .unwrap();
    w.add_wall(Wall::plane(
        "floor",
        Vec3::new(0.0, 0.0, -0.001),
        Vec3::z(),
        perspex,
    ))
    .unwrap();
    let mut spec = InsertionSpec::all_at_once(
        t,
        Region::Box {
            min: Vec3::new(-0.011, -0.011, 0.002),
            max: Vec3::new(0.011, 0.011, 0.06),
        },
        300,
        11,
    );
    spec.velocity = Vec3::new(0.0, 0.0, -0.3);
    w.insert_now(spec).unwrap();
    w
}

#[test]
fn one_and_two_threads_are_bitwise_identical() {
    let mut a = pour(1);
    let mut b = pour(2);
    for _ in 0..8000 {
        a.step().unwrap();
        b.step().unwrap();
    }
    let c = a.counters();
    assert!(
        c.pair_contacts > 100 && c.wall_contacts > 50,
        "the test must exercise contacts: {c:?}"
    );
    let sa = a.save_state().to_bytes().unwrap();
    let sb = b.save_state().to_bytes().unwrap();
    // The states record their thread count; compare everything else.
    let strip = |s: Vec<u8>| {
        String::from_utf8(s)
            .unwrap()
            .replace("\"threads\":2", "\"threads\":1")
    };
    assert!(
        strip(sa) == strip(sb),
        "1-thread and 2-thread states differ"
    );
}

#[test]
fn restored_state_continues_bitwise() {
    let mut a = pour(2);
    for _ in 0..1500 {
        a.step().unwrap();
    }
    let saved = a.save_state().to_bytes().unwrap();
    for _ in 0..1000 {
        a.step().unwrap();
    }
    let mut b = World::from_state(WorldState::from_bytes(&saved).unwrap()).unwrap();
    for _ in 0..1000 {
        b.step().unwrap();
    }
    assert!(
        a.save_state().to_bytes().unwrap() == b.save_state().to_bytes().unwrap(),
        "restored run diverged"
    );
}
