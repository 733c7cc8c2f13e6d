//! `World::wall_contacts`: the per-contact forces between the particles and
//! one wall, on a block resting on a plane or a mesh plate under gravity
//! tilted by θ (the tangential push): with tan θ above the wall friction μ
//! the block slides and every contact is at the Coulomb limit, below it the
//! block sticks and no contact is.

mod common;

use common::{POISSON, RHO, YOUNG, inter};
use demflow_dem::*;

const R: f64 = 2e-3;
const G: f64 = 9.81;
/// Particle–wall sliding friction (the particle–particle value differs, so
/// a query that read the wrong pair's μ fails).
const MU_PW: f64 = 0.3;

/// A flat block of four spheres (2 × 2, 6 mm apart) settled on the wall,
/// then pushed along +x by gravity tilted to tan θ = `tan_theta`; returns
/// the world and the wall after `push` seconds of push.
fn pushed_block(mesh: bool, tan_theta: f64, ed: f64, push: f64) -> (World, WallId) {
    let mut w = World::new(SimConfig {
        dt: 1e-5,
        gravity: Vec3::new(0.0, 0.0, -G),
        ..SimConfig::default()
    })
    .unwrap();
    let ore = w
        .add_material(Material {
            name: "ore".into(),
            young: YOUNG,
            poisson: POISSON,
        })
        .unwrap();
    let liner = w
        .add_material(Material {
            name: "liner".into(),
            young: YOUNG,
            poisson: POISSON,
        })
        .unwrap();
    w.set_interaction(ore, ore, inter(0.5, 0.8, 0.0, 0.0))
        .unwrap();
    w.set_interaction(ore, liner, inter(0.5, MU_PW, 0.0, ed))
        .unwrap();
    let block = ClumpTemplate {
        name: "block".into(),
        spheres: [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
            .iter()
            .map(|&(x, y)| TemplateSphere {
                center: Vec3::new(3e-3 * x, 3e-3 * y, 0.0),
                radius: R,
            })
            .collect(),
    };
    let t = w.add_template(block, RHO, ore).unwrap();
    let wall = if mesh {
        w.add_wall(Wall::mesh(
            "plate",
            demflow_dem::mesh::plate(Vec3::zeros(), 0.2, 0.2),
            liner,
        ))
        .unwrap()
    } else {
        w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), liner))
            .unwrap()
    };
    w.add_body(
        t,
        Vec3::new(0.0, 0.0, R + 1e-4),
        World::IDENTITY,
        Vec3::zeros(),
        Vec3::zeros(),
    )
    .unwrap();
    w.run_until_time(0.05).unwrap();
    let theta = tan_theta.atan();
    w.set_gravity(Vec3::new(G * theta.sin(), 0.0, -G * theta.cos()));
    w.run_until_time(0.05 + push).unwrap();
    (w, wall)
}

/// The contacts reproduce the wall's load: same count, and their forces
/// sum to minus its force. The query decomposes each stored force into
/// normal and tangential parts, so the sum differs from the load's by
/// rounding only (~1e-16 relative per contact); 1e-9 of the load is far
/// above that and far below a missing or doubled contact (a quarter).
fn check_load(w: &World, wall: WallId) -> Vec<WallContactInfo> {
    let cs: Vec<WallContactInfo> = w.wall_contacts(wall).unwrap().collect();
    let load = w.wall_load(wall).unwrap();
    assert_eq!(cs.len(), 4, "one contact per sphere of the block");
    assert_eq!(load.contacts as usize, cs.len());
    let mut f = Vec3::zeros();
    for c in &cs {
        f -= c.normal * (c.normal_force - c.cohesion) + c.tangential_force;
        assert!(
            c.tangential_force.dot(&c.normal).abs() <= 1e-12 * c.tangential_force.norm(),
            "tangential force not in the tangent plane"
        );
        assert!(c.normal.z > 0.999, "normal {:?} not the wall's", c.normal);
        assert!(c.point.z.abs() < 1e-12, "contact point off the wall");
        let centre = c.point + c.normal * (R - c.overlap);
        let body = w.body(c.body).unwrap();
        let sphere = w.body_spheres(c.body)[c.sphere];
        assert!(
            (centre - sphere.position).norm() < 1e-12,
            "point + normal × (r − δ) is not the sphere centre"
        );
        assert!(c.overlap > 0.0 && body.spheres == 4);
        assert_eq!(c.friction, MU_PW, "μ of the particle–wall pair");
    }
    assert!(
        (f - load.force).norm() <= 1e-9 * load.force.norm(),
        "contacts sum to {f:?}, wall load {:?}",
        load.force
    );
    cs
}

#[test]
fn sliding_block_is_at_the_coulomb_limit() {
    for mesh in [false, true] {
        // tan θ = 2 μ: the block accelerates at g (sin θ − μ cos θ).
        // Cohesion pulls it onto the wall without adding to the friction
        // limit, so the limit is μ F_n of the law's F_n, not of the
        // applied normal force: with F_n − ED·A in place of F_n the ratio
        // would be ~1/(1 − ED·A/F_n) > 1.
        let (w, wall) = pushed_block(mesh, 2.0 * MU_PW, 1e4, 0.02);
        let cs = check_load(&w, wall);
        for c in &cs {
            assert!(c.cohesion > 0.05 * c.normal_force, "cohesion not seen");
            // The law scales the spring to exactly μ|F_n| when sliding;
            // 1e-9 is rounding of the rescale and of the decomposition.
            assert!(
                (c.coulomb_ratio() - 1.0).abs() < 1e-9,
                "mesh {mesh}: sliding contact at {} of the limit",
                c.coulomb_ratio()
            );
        }
        let v = w.bodies().next().unwrap().velocity;
        assert!(v.x > 0.0, "the block does not slide: v = {v:?}");
    }
}

#[test]
fn sticking_block_is_below_the_coulomb_limit() {
    for mesh in [false, true] {
        // tan θ = μ / 2: the contacts carry half their capacity on average
        // (Σ F_t / Σ F_n = tan θ); the tilt shifts normal force from the
        // back pair of spheres to the front pair by F_t·r / (2 × 3 mm), a
        // third, so each contact stays near ½, far below 0.95.
        let (w, wall) = pushed_block(mesh, 0.5 * MU_PW, 0.0, 0.05);
        let cs = check_load(&w, wall);
        let (mut ft, mut fn_) = (Vec3::zeros(), 0.0);
        for c in &cs {
            assert_eq!(c.cohesion, 0.0);
            assert!(
                c.coulomb_ratio() < 0.8,
                "mesh {mesh}: sticking contact at {} of the limit",
                c.coulomb_ratio()
            );
            ft += c.tangential_force;
            fn_ += c.normal_force;
        }
        // At rest the friction balances the push: Σ F_t / Σ F_n = −tan θ
        // along x (the remaining oscillation of the spring is damped to
        // well under 5 % in 0.05 s).
        assert!(
            (ft.x / fn_ + 0.5 * MU_PW).abs() < 0.05 * 0.5 * MU_PW,
            "mesh {mesh}: friction {ft:?} does not balance the push (F_n sum {fn_})"
        );
        let v = w.bodies().next().unwrap().velocity;
        assert!(v.norm() < 1e-3, "the block moves: v = {v:?}");
    }
}

#[test]
fn unknown_or_removed_wall_has_no_contacts() {
    let (mut w, wall) = pushed_block(false, 0.0, 0.0, 0.0);
    assert!(w.wall_contacts(WallId(7)).is_none());
    w.remove_wall(wall).unwrap();
    assert!(w.wall_contacts(wall).is_none());
}
