//! With e = 1 and no friction a sphere bouncing on a floor conserves its
//! energy: drift below 0.5 % over 50 bounces.
//!
//! Energy is compared at the top of the first and of the 50th bounce, where
//! there is no elastic energy stored. Velocity Verlet is symplectic: the
//! energy error stays bounded at O((Δt/t_c)²) per contact (t_c ≈ 50 Δt here,
//! i.e. ~1e-3 relative), with no secular growth; 0.5 % is the limit.

mod common;
use common::*;
use demflow_dem::*;

#[test]
fn elastic_bounces_conserve_energy() {
    let r = 1.5e-3;
    let g = 9.81;
    let (mut w, m) = world(1e-5, Vec3::new(0.0, 0.0, -g), inter(1.0, 0.0, 0.0, 0.0));
    w.add_wall(Wall::plane("floor", Vec3::zeros(), Vec3::z(), m))
        .unwrap();
    let t = w.add_template(ClumpTemplate::sphere(r), RHO, m).unwrap();
    let h = 5e-3;
    let b = w
        .add_body(
            t,
            Vec3::new(0.0, 0.0, r + h),
            World::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .unwrap();
    let mass = sphere_mass(r);
    let energy = |w: &World| {
        let p = w.body(b).unwrap();
        0.5 * mass * p.velocity.norm_squared() + mass * g * (p.position.z - r)
    };
    let e0 = energy(&w);
    let mut bounces = 0;
    let mut in_contact = false;
    let mut prev_vz = 0.0;
    let mut apex_energy = Vec::new();
    while bounces < 50 {
        w.step().unwrap();
        let p = w.body(b).unwrap();
        let c = p.position.z < r;
        if c && !in_contact {
            bounces += 1;
        }
        in_contact = c;
        if prev_vz > 0.0 && p.velocity.z <= 0.0 {
            apex_energy.push(energy(&w));
        }
        prev_vz = p.velocity.z;
        assert!(
            w.time() < 10.0,
            "sphere stopped bouncing after {bounces} bounces"
        );
    }
    let last = *apex_energy.last().unwrap();
    let drift = (last - e0).abs() / e0;
    eprintln!("energy drift {drift:e} over {} apexes", apex_energy.len());
    assert!(apex_energy.len() >= 49, "only {} apexes", apex_energy.len());
    assert!(
        drift < 0.005,
        "energy drift {drift} after 50 bounces (E0 = {e0}, E = {last})"
    );
}
