//! Drained and poured angles of a synthetic double cell of known angles.

use demflow_measure::{
    Descends, DoubleCellLayout, PlanarConfig, PlanarFlank, PlanarRegion, Warning,
    double_cell_angles, planar_flank_angle,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.001;
const DEPTH: f64 = 0.02; // slab depth in y: 10 diameters

/// Random spheres (hard core 1.6 R, nominal packing 0.5) with centres
/// between `floor + R` and `floor + surface(x)`, x in [x0, x1], y in [0, DEPTH].
fn fill(
    x0: f64,
    x1: f64,
    floor: f64,
    surface: impl Fn(f64) -> f64,
    rng: &mut ChaCha8Rng,
    out: &mut Vec<[f64; 3]>,
) {
    let zs: Vec<f64> = (0..1000)
        .map(|i| surface(x0 + (x1 - x0) * (i as f64 + 0.5) / 1000.0).max(0.0))
        .collect();
    let zmax = zs.iter().copied().fold(0.0, f64::max);
    // Volume below the surface (midpoint rule), so the target count is
    // reachable and the loop stops when it is.
    let volume = zs.iter().sum::<f64>() * (x1 - x0) / 1000.0 * DEPTH;
    let target = (0.5 * volume / (4.0 / 3.0 * std::f64::consts::PI * R.powi(3))) as usize;
    let core = 1.6 * R;
    let key = |p: [f64; 3]| [0, 1, 2].map(|k| (p[k] / core).floor() as i64);
    let mut grid: std::collections::HashMap<[i64; 3], Vec<[f64; 3]>> = Default::default();
    let mut placed = 0;
    for _ in 0..60 * target {
        if placed == target {
            break;
        }
        let p = [
            rng.random_range(x0..x1),
            rng.random_range(R..DEPTH - R),
            floor + rng.random_range(R..zmax.max(2.0 * R)),
        ];
        if p[2] > floor + surface(p[0]) {
            continue;
        }
        let k = key(p);
        let clash = (-1..=1).any(|a| {
            (-1..=1).any(|b| {
                (-1..=1).any(|c| {
                    grid.get(&[k[0] + a, k[1] + b, k[2] + c]).is_some_and(|v| {
                        v.iter().any(|q| {
                            (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>() < core * core
                        })
                    })
                })
            })
        });
        if !clash {
            grid.entry(k).or_default().push(p);
            out.push(p);
            placed += 1;
        }
    }
}

struct Angles {
    drained: [f64; 2],
    poured: [f64; 2],
}

fn layout() -> DoubleCellLayout {
    DoubleCellLayout {
        gate_x: 0.0,
        gate_width: 0.05,
        upper: PlanarRegion {
            x_min: -0.15,
            x_max: 0.15,
            z_min: 0.4,
            z_max: 0.796,
            y_range: None,
        },
        upper_floor_z: 0.4,
        lower: PlanarRegion {
            x_min: -0.35,
            x_max: 0.35,
            z_min: 0.0,
            z_max: 0.396,
            y_range: None,
        },
        lower_floor_z: 0.0,
    }
}

/// A drained upper cell (50 mm fill, slopes falling to the gate edges at
/// ±25 mm) and a poured heap 60 mm high with its summit at x = 5 mm.
fn cell(a: &Angles, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pos = Vec::new();
    let [dl, dr] = a.drained.map(|d: f64| d.to_radians().tan());
    fill(
        -0.15,
        -0.025,
        0.4,
        |x| (dl * (-0.025 - x)).min(0.05),
        &mut rng,
        &mut pos,
    );
    fill(
        0.025,
        0.15,
        0.4,
        |x| (dr * (x - 0.025)).min(0.05),
        &mut rng,
        &mut pos,
    );
    let [pl, pr] = a.poured.map(|d: f64| d.to_radians().tan());
    let peak = 0.005;
    let h = 0.06;
    fill(
        -0.35,
        0.35,
        0.0,
        |x| {
            if x < peak {
                h - pl * (peak - x)
            } else {
                h - pr * (x - peak)
            }
        },
        &mut rng,
        &mut pos,
    );
    pos
}

// Tolerance: over 6 seeds the drained sides (17–20 surface bins each)
// scattered by 0.14° (largest error 0.24°) and the poured sides (31–34
// bins) by 0.07°, without bias; 0.5° is > 3.5 standard deviations of the
// drained sides and the same acceptance bound as for the heap.
const TOL: f64 = 0.5;

fn known() -> Angles {
    Angles {
        drained: [41.0, 38.0],
        poured: [28.0, 30.0],
    }
}

#[test]
fn drained_and_poured_angles_of_a_known_cell_each_side() {
    let a = known();
    let mut pos = cell(&a, 3);
    // Strays: two spheres alone on the lower floor far out, one falling
    // through the gate, one above the upper material.
    pos.extend([
        [0.3, 0.01, R],
        [-0.32, 0.01, R],
        [0.0, 0.01, 0.3],
        [-0.1, 0.01, 0.5],
    ]);
    let radii = vec![R; pos.len()];
    let m = double_cell_angles(&pos, &radii, &layout(), &PlanarConfig::default()).unwrap();
    let side = |s: &Option<demflow_measure::PlanarAngle>| s.as_ref().unwrap().clone();
    let (dl, dr, pl, pr) = (
        side(&m.drained_left),
        side(&m.drained_right),
        side(&m.poured_left),
        side(&m.poured_right),
    );
    assert!((dl.angle_deg - 41.0).abs() < TOL, "{}", dl.angle_deg);
    assert!((dr.angle_deg - 38.0).abs() < TOL, "{}", dr.angle_deg);
    assert!((pl.angle_deg - 28.0).abs() < TOL, "{}", pl.angle_deg);
    assert!((pr.angle_deg - 30.0).abs() < TOL, "{}", pr.angle_deg);
    // Slope signs follow the geometry: the left drained side falls towards
    // +x (the gate), the left poured flank towards −x.
    assert!(dl.slope < 0.0 && dr.slope > 0.0 && pl.slope > 0.0 && pr.slope < 0.0);
    assert!((m.drained_mean_deg - 39.5).abs() < TOL);
    assert!((m.poured_mean_deg - 29.0).abs() < TOL);
    assert!((m.drained_difference_deg.unwrap() - 3.0).abs() < 2.0 * TOL);
    // The summit is found within a few bins of x = 5 mm.
    assert!(
        (m.poured_peak_x - 0.005).abs() < 0.004,
        "{}",
        m.poured_peak_x
    );
    // The drained flanks meet the floor near the gate edges (±25 mm), within
    // the radius offset of a top-of-sphere surface (R/tan 38° < 1.3 mm) and
    // the fit noise.
    assert!((dl.toe_x + 0.025).abs() < 0.004, "{}", dl.toe_x);
    assert!((dr.toe_x - 0.025).abs() < 0.004, "{}", dr.toe_x);
    // Heights: the 50 mm fill and the 60 mm heap, plus up to a radius.
    assert!((dl.height - 0.05).abs() < 2.0 * R, "{}", dl.height);
    assert!((pl.height - 0.06).abs() < 2.0 * R, "{}", pl.height);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
    // The strays changed nothing: the same cell without them gives the same angles.
    let clean = cell(&a, 3);
    let c = double_cell_angles(
        &clean,
        &vec![R; clean.len()],
        &layout(),
        &PlanarConfig::default(),
    )
    .unwrap();
    assert_eq!(c.drained_mean_deg, m.drained_mean_deg);
    assert_eq!(c.poured_mean_deg, m.poured_mean_deg);
}

#[test]
fn single_flank_with_a_slab_and_the_wrong_direction() {
    let pos = cell(&known(), 4);
    let radii = vec![R; pos.len()];
    let region = PlanarRegion {
        y_range: Some([0.004, 0.016]),
        ..layout().lower
    };
    let right = PlanarFlank {
        x_from: 0.005,
        x_to: 0.35,
        descends: Descends::TowardsPlusX,
    };
    let a =
        planar_flank_angle(&pos, &radii, &region, 0.0, &right, &PlanarConfig::default()).unwrap();
    // A thinner slab (6 diameters instead of 10) still gives the angle:
    // its bins take the maximum over fewer candidates, which lowers the
    // top-of-sphere surface by the same amount in every bin (a shift, not
    // a slope change) and adds little scatter.
    assert!((a.angle_deg - 30.0).abs() < TOL, "{}", a.angle_deg);
    let wrong = PlanarFlank {
        descends: Descends::TowardsMinusX,
        ..right
    };
    let e = planar_flank_angle(&pos, &radii, &region, 0.0, &wrong, &PlanarConfig::default())
        .unwrap_err();
    assert!(e.to_string().contains("does not descend"), "{e}");
}

#[test]
fn a_heap_cut_by_the_walls_warns_and_an_empty_upper_cell_is_an_error() {
    let pos = cell(&known(), 5);
    let radii = vec![R; pos.len()];
    // Lower walls at ±60 mm: the 60 mm heap's flanks (base half-widths
    // 113 mm and 104 mm) are cut at ~30 mm height.
    let mut narrow = layout();
    narrow.lower.x_min = -0.06;
    narrow.lower.x_max = 0.06;
    let inside: Vec<[f64; 3]> = pos
        .iter()
        .copied()
        .filter(|p| p[2] > 0.396 || (p[0] >= -0.06 && p[0] <= 0.06))
        .collect();
    let m = double_cell_angles(
        &inside,
        &vec![R; inside.len()],
        &narrow,
        &PlanarConfig::default(),
    )
    .unwrap();
    let cut = m
        .warnings
        .iter()
        .filter(|w| matches!(w, Warning::ReachesBoundary { .. }))
        .count();
    assert_eq!(cut, 2, "{:?}", m.warnings);

    // Only the lower heap: the upper cell is empty.
    let lower: Vec<[f64; 3]> = pos.iter().copied().filter(|p| p[2] < 0.396).collect();
    let e = double_cell_angles(
        &lower,
        &vec![R; lower.len()],
        &layout(),
        &PlanarConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("cell emptied"), "{e}");
    // Invalid geometry.
    let mut bad = layout();
    bad.upper.x_max = bad.upper.x_min;
    assert!(double_cell_angles(&pos, &radii, &bad, &PlanarConfig::default()).is_err());
}
