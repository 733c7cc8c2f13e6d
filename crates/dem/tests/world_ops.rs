//! Insertion, removal, moving and removed walls, and output files.

mod common;

use common::ore_world;
use demflow_dem::*;

fn base(threads: usize) -> (World, MaterialId, TemplateId) {
    let (mut w, m) = ore_world(
        SimConfig {
            threads,
            ..SimConfig::default()
        },
        Interaction {
            restitution: 0.5,
            friction: 0.5,
            rolling_friction: 0.1,
            cohesion_energy_density: 0.0,
        },
    );
    let t = w
        .add_template(ClumpTemplate::iron_ore(), 3609.0, m)
        .unwrap();
    (w, m, t)
}

#[test]
fn insertion_is_random_non_overlapping_and_seeded() {
    let region = Region::Cylinder {
        center: Vec3::zeros(),
        radius: 0.02,
        z_min: 0.0,
        z_max: 0.03,
    };
    let place = |seed| {
        let (mut w, _, t) = base(1);
        w.insert_now(InsertionSpec::all_at_once(t, region, 200, seed))
            .unwrap();
        w.spheres()
            .map(|s| (s.position, s.radius))
            .collect::<Vec<_>>()
    };
    let a = place(5);
    assert_eq!(a.len(), 400);
    assert_eq!(a, place(5), "same seed, same positions");
    assert_ne!(a, place(6), "another seed, other positions");
    for (k, (x, r)) in a.iter().enumerate() {
        assert!(
            region.contains_sphere(x, *r),
            "sphere {k} outside the region"
        );
        // Spheres of different clumps do not overlap (k, k^1 are the same clump).
        for (l, (y, q)) in a.iter().enumerate().skip(k + 1) {
            if l / 2 != k / 2 {
                assert!(
                    (x - y).norm() >= r + q - 1e-15,
                    "spheres {k} and {l} overlap"
                );
            }
        }
    }
}

#[test]
fn insertion_at_a_rate_inserts_in_batches() {
    let (mut w, _, t) = base(1);
    // 2000 bodies/s every 100 steps of 1e-5 s: 2 per batch, 20 after 0.01 s.
    let mut spec = InsertionSpec::all_at_once(
        t,
        Region::Box {
            min: Vec3::new(-0.02, -0.02, 0.0),
            max: Vec3::new(0.02, 0.02, 0.04),
        },
        30,
        3,
    );
    spec.rate = Some(2000.0);
    spec.insert_every = 100;
    spec.velocity = Vec3::new(0.0, 0.0, -0.1);
    w.add_insertion(spec).unwrap();
    w.run_until_time(0.00995).unwrap();
    assert_eq!(w.body_count(), 20);
    w.run_until_time(0.03).unwrap();
    assert_eq!(w.body_count(), 30, "stops at the requested count");
}

#[test]
fn removing_bodies_keeps_ids_and_contacts_consistent() {
    let (mut w, m, t) = base(2);
    w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
        .unwrap();
    w.insert_now(InsertionSpec::all_at_once(
        t,
        Region::Box {
            min: Vec3::new(-0.01, -0.01, 0.0),
            max: Vec3::new(0.01, 0.01, 0.03),
        },
        150,
        9,
    ))
    .unwrap();
    w.run_until_time(0.05).unwrap();
    let ids: Vec<BodyId> = w.bodies().map(|b| b.id).collect();
    let removed = w.remove_bodies_where(|b| b.position.x < 0.0);
    assert!(removed > 20 && removed < 130, "removed {removed}");
    assert_eq!(w.body_count(), 150 - removed);
    for id in ids {
        if let Some(b) = w.body(id) {
            assert!(b.position.x >= 0.0);
            assert_eq!(b.id, id);
            assert_eq!(w.body_spheres(id).len(), 2);
        }
    }
    w.run_until_time(0.08).unwrap();
    assert!(
        w.bodies()
            .all(|b| b.position.z > -0.001 && b.position.iter().all(|c| c.is_finite()))
    );
}

#[test]
fn moving_walls_follow_their_motion_and_removal() {
    let (mut w, m, _) = base(1);
    let lin = w
        .add_wall(
            Wall::mesh(
                "blade",
                mesh::plate(Vec3::new(0.0, 0.0, 0.1), 0.01, 0.01),
                m,
            )
            .with_motion(WallMotion::Linear {
                velocity: Vec3::new(0.0, -0.16, 0.0),
            }),
        )
        .unwrap();
    let rot = w
        .add_wall(
            Wall::mesh("plate", mesh::plate(Vec3::zeros(), 0.02, 0.02), m).with_motion(
                WallMotion::Rotate {
                    origin: Vec3::zeros(),
                    axis: Vec3::y(),
                    period: 300.0,
                },
            ),
        )
        .unwrap();
    let gate = w
        .add_wall(Wall::plane("gate", Vec3::new(0.0, 0.0, -0.1), Vec3::z(), m).removed_at(0.005))
        .unwrap();
    w.run_until_time(0.01).unwrap();
    let d = w.wall_displacement(lin).unwrap();
    assert!(
        (d.y + 0.16 * 0.01).abs() < 1e-12 && d.x == 0.0,
        "blade moved {d:?}"
    );
    let q = w.wall_rotation(rot).unwrap();
    let angle = 2.0 * q[2].atan2(q[0]);
    assert!(
        (angle - 2.0 * std::f64::consts::PI / 300.0 * 0.01).abs() < 1e-12,
        "plate turned {angle}"
    );
    assert!(!w.wall_alive(gate));
    assert!(w.remove_wall(gate).is_err());
    w.remove_wall(lin).unwrap();
    assert!(w.wall_load(lin).is_none());
}

#[test]
fn output_files_are_written() {
    let (mut w, m, t) = base(1);
    let cup = w
        .add_wall(Wall::mesh(
            "cup",
            mesh::cylinder(Vec3::zeros(), 0.02, 0.03, 48, 1, true),
            m,
        ))
        .unwrap();
    w.insert_now(InsertionSpec::all_at_once(
        t,
        Region::Cylinder {
            center: Vec3::zeros(),
            radius: 0.015,
            z_min: 0.002,
            z_max: 0.02,
        },
        40,
        1,
    ))
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::new(dir.path(), Some(100), Some(100), Some(10), vec![cup]).unwrap();
    w.run(&[StopCondition::Steps(200)], 10, |w| {
        rec.record(w).unwrap();
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    rec.finish().unwrap();
    let vtk = std::fs::read_to_string(dir.path().join("particles_000000200.vtk")).unwrap();
    assert!(vtk.starts_with("# vtk DataFile Version 3.0") && vtk.contains("POINTS 80 double"));
    let stl = mesh::read_stl(&dir.path().join("mesh_000000200_cup.stl")).unwrap();
    assert_eq!(stl.len(), 48 * 2 + 48);
    let csv = std::fs::read_to_string(dir.path().join("scalars.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 20);
    assert!(csv.starts_with("step,time,kinetic_energy,cup_fx,cup_fy,cup_fz"));
    // State save/load through a file round-trips exactly.
    let p = dir.path().join("state.json");
    w.save_state().save(&p).unwrap();
    let back = World::from_state(WorldState::load(&p).unwrap()).unwrap();
    assert!(back.save_state().to_bytes().unwrap() == w.save_state().to_bytes().unwrap());
}

#[test]
fn kinetic_energy_stop_condition() {
    let (mut w, m, t) = base(1);
    w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
        .unwrap();
    w.add_body(
        t,
        Vec3::new(0.0, 0.0, 0.003),
        World::IDENTITY,
        Vec3::zeros(),
        Vec3::zeros(),
    )
    .unwrap();
    let out = w
        .run(
            &[
                StopCondition::KineticEnergyBelow {
                    threshold: 1e-12,
                    check_every: 100,
                    min_time: 0.01,
                },
                StopCondition::Time(2.0),
            ],
            0,
            |_| std::ops::ControlFlow::Continue(()),
        )
        .unwrap();
    assert_eq!(out.reason, StopReason::KineticEnergy, "{out:?}");
    assert!(w.kinetic_energy() < 1e-12);
}
