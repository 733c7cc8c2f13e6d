//! Contact with a triangle mesh gives one contact per touched surface, whether
//! the sphere's closest point lies inside a face, on an edge shared by two
//! triangles or on a vertex shared by six: the normal force equals that of
//! an infinite plane at the same overlap. A sphere in a concave corner of a
//! box mesh gets one contact per face it touches.

mod common;

use common::ore_world;
use demflow_dem::*;

fn load_on(wall: Wall, pos: Vec3, r: f64) -> (WallLoad, World) {
    let (mut w, m) = ore_world(
        SimConfig {
            gravity: Vec3::zeros(),
            ..SimConfig::default()
        },
        Interaction::default(),
    );
    let mut wall = wall;
    wall.material = m;
    let id = w.add_wall(wall).unwrap();
    let t = w.add_template(ClumpTemplate::sphere(r), 3609.0, m).unwrap();
    w.add_body(t, pos, World::IDENTITY, Vec3::zeros(), Vec3::zeros())
        .unwrap();
    w.refresh_forces().unwrap();
    (w.wall_load(id).unwrap(), w)
}

#[test]
fn face_edge_and_vertex_contacts_count_once() {
    let r = 1.5e-3;
    let delta = 1e-5;
    let m0 = MaterialId(0);
    let (plane, _) = load_on(
        Wall::plane("p", Vec3::zeros(), Vec3::z(), m0),
        Vec3::new(0.0, 0.0, r - delta),
        r,
    );
    // 4 × 4 cells of 10 mm: vertex (0,0) is shared by 6 triangles, x = 2.5 mm lies on an edge.
    let grid = || {
        mesh::rectangle(
            Vec3::new(-0.02, -0.02, 0.0),
            Vec3::new(0.04, 0.0, 0.0),
            Vec3::new(0.0, 0.04, 0.0),
            4,
            4,
        )
    };
    for (what, p) in [
        ("face", Vec3::new(0.003, 0.006, r - delta)),
        ("edge", Vec3::new(0.0025, 0.0, r - delta)),
        ("diagonal edge", Vec3::new(0.005, 0.005, r - delta)),
        ("vertex", Vec3::new(0.0, 0.0, r - delta)),
    ] {
        let (l, _) = load_on(Wall::mesh("m", grid(), m0), p, r);
        assert_eq!(l.contacts, 1, "{what}: {} contacts", l.contacts);
        assert!(
            (l.force - plane.force).norm() < 1e-12 * plane.force.norm(),
            "{what}: {:?} vs plane {:?}",
            l.force,
            plane.force
        );
    }
}

#[test]
fn concave_corner_gives_one_contact_per_face() {
    let r = 1.5e-3;
    let delta = 1e-5;
    let cup = mesh::box_open_top(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.02, 0.02, 0.02));
    let (l, _) = load_on(
        Wall::mesh("cup", cup, MaterialId(0)),
        Vec3::new(r - delta, r - delta, r - delta),
        r,
    );
    assert_eq!(l.contacts, 3, "corner of floor and two side walls");
    assert!((l.force.x - l.force.z).abs() < 1e-12 && (l.force.y - l.force.z).abs() < 1e-12);
}

#[test]
fn convex_edge_gives_one_contact() {
    // A sphere touching the rim of a box's side wall from above (the wall's top edge).
    let r = 1.5e-3;
    let cup = mesh::box_open_top(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.02, 0.02, 0.02));
    let (l, _) = load_on(
        Wall::mesh("cup", cup, MaterialId(0)),
        Vec3::new(0.0, 0.01, 0.02 + r - 1e-5),
        r,
    );
    assert_eq!(l.contacts, 1);
}
