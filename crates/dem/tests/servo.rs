//! A servo lid (mesh plate, LIGGGHTS default gains) on a settled bed holds its
//! target force within 2 %.
//!
//! Near equilibrium the lid speed is v = −v_max kp (F − F_t)/F_t, so the force
//! error relaxes with τ = F_t/(K v_max kp), K the bed stiffness (~5e3 N/m for
//! this bed of soft spheres, τ ≈ 2 ms): after 0.1 s the mean force over the
//! last 50 ms is limited only by the bed's small vibrations.

mod common;
use common::*;
use demflow_dem::*;

#[test]
fn servo_lid_holds_target_force() {
    let r = 1e-3;
    let half = 6e-3;
    let (mut w, m) = world(1e-5, Vec3::new(0.0, 0.0, -9.81), inter(0.5, 0.5, 0.1, 0.0));
    for (name, p, n) in [
        ("x-", Vec3::new(-half, 0.0, 0.0), Vec3::x()),
        ("x+", Vec3::new(half, 0.0, 0.0), -Vec3::x()),
        ("y-", Vec3::new(0.0, -half, 0.0), Vec3::y()),
        ("y+", Vec3::new(0.0, half, 0.0), -Vec3::y()),
        ("floor", Vec3::zeros(), Vec3::z()),
    ] {
        w.add_wall(Wall::plane(name, p, n, m)).unwrap();
    }
    let t = w.add_template(ClumpTemplate::sphere(r), RHO, m).unwrap();
    let region = Region::Box {
        min: Vec3::new(-half, -half, 0.0),
        max: Vec3::new(half, half, 0.02),
    };
    w.insert_now(InsertionSpec::all_at_once(t, region, 60, 7))
        .unwrap();
    w.run_until_time(0.25).unwrap();
    let top = w
        .spheres()
        .map(|s| s.position.z + s.radius)
        .fold(0.0, f64::max);
    assert!(top < 0.012, "bed not settled: top at {top} m");
    let target = 0.5;
    let lid = mesh::plate(
        Vec3::new(0.0, 0.0, top + 2e-4),
        2.0 * half - 1e-4,
        2.0 * half - 1e-4,
    );
    let servo = ServoSpec::new(Vec3::z(), -target, 5.0);
    let lid = w
        .add_wall(Wall::mesh("lid", lid, m).with_motion(WallMotion::Servo(servo)))
        .unwrap();
    w.run_until_time(0.30).unwrap();
    let (mut sum, mut n) = (0.0, 0.0);
    while w.time() < 0.35 {
        w.step().unwrap();
        sum += w.wall_load(lid).unwrap().force.z;
        n += 1.0;
    }
    let mean = sum / n;
    eprintln!("servo mean force {mean} N, target {target} N");
    assert!(
        (mean - target).abs() / target < 0.02,
        "servo lid force {mean} N, target {target} N"
    );
}
