//! Acceptance tests of the angle-of-repose measurement on synthetic heaps of
//! known angle.

use demflow_measure::{HeapCentre, HeapConfig, Pedestal, Warning, repose_angle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.001; // sphere radius: 2 mm spheres

/// Random spheres filling a cone: centres uniform inside the cone of base
/// radius `base_r` and angle `angle_deg` (apex above `centre`), not below
/// z = R (resting on the pedestal at z = 0), with a hard core of 1.6 R
/// between centres (random sequential addition, nominal packing fraction
/// 0.5: loose, random, and contact-connected within the 0.25 R tolerance
/// for nearly every sphere). Returns positions; all radii are R.
fn cone(angle_deg: f64, base_r: f64, centre: [f64; 2], seed: u64) -> Vec<[f64; 3]> {
    let s = angle_deg.to_radians().tan();
    let h = base_r * s;
    let volume = std::f64::consts::PI * base_r * base_r * h / 3.0;
    let sphere = 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let target = (0.5 * volume / sphere) as usize;
    let core = 1.6 * R;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cell = core;
    let mut grid: std::collections::HashMap<[i64; 3], Vec<[f64; 3]>> = Default::default();
    let key = |p: [f64; 3]| [0, 1, 2].map(|k| (p[k] / cell).floor() as i64);
    let mut out = Vec::with_capacity(target);
    let mut attempts = 0usize;
    while out.len() < target && attempts < 40 * target {
        attempts += 1;
        let p = [
            rng.random_range(-base_r..base_r),
            rng.random_range(-base_r..base_r),
            rng.random_range(R..h),
        ];
        let rho = p[0].hypot(p[1]);
        if p[2] > h - s * rho {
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
        if clash {
            continue;
        }
        grid.entry(k).or_default().push(p);
        out.push(p);
    }
    out.iter()
        .map(|p| [p[0] + centre[0], p[1] + centre[1], p[2]])
        .collect()
}

/// Strays: five spheres resting alone on the pedestal beyond the heap,
/// three in the air above it, and a loose pair far out.
fn add_strays(pos: &mut Vec<[f64; 3]>, centre: [f64; 2], base_r: f64, h: f64) {
    for k in 0..5 {
        let a = k as f64 * 1.3;
        let r = base_r + 0.012 + 0.003 * k as f64;
        pos.push([centre[0] + r * a.cos(), centre[1] + r * a.sin(), R]);
    }
    for k in 0..3 {
        pos.push([
            centre[0] + 0.01 * k as f64,
            centre[1],
            h + 0.01 + 0.005 * k as f64,
        ]);
    }
    pos.push([centre[0] - base_r - 0.02, centre[1], R]);
    pos.push([centre[0] - base_r - 0.02 + 2.0 * R, centre[1], R]);
}

fn measure(angle: f64, seed: u64, cfg: &HeapConfig) -> demflow_measure::HeapAngle {
    let base_r = 0.05;
    let centre = [0.003, -0.002];
    let mut pos = cone(angle, base_r, centre, seed);
    add_strays(&mut pos, centre, base_r, base_r * angle.to_radians().tan());
    let radii = vec![R; pos.len()];
    repose_angle(&pos, &radii, cfg).unwrap()
}

/// FCC lattice of touching spheres filling the cone, the lattice rotated by
/// `rot` [rad] about z and shifted by `shift`: a regular, staircase surface.
fn fcc_cone(angle_deg: f64, base_r: f64, rot: f64, shift: [f64; 3]) -> Vec<[f64; 3]> {
    let s = angle_deg.to_radians().tan();
    let h = base_r * s;
    let a = 2.0 * R * 2f64.sqrt(); // cube edge for touching spheres
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let n = (base_r / a).ceil() as i64 + 2;
    let (sr, cr) = rot.sin_cos();
    let mut out = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in 0..=((h / a).ceil() as i64 + 1) {
                for b in basis {
                    let x = (i as f64 + b[0]) * a + shift[0];
                    let y = (j as f64 + b[1]) * a + shift[1];
                    let z = (k as f64 + b[2]) * a + R + shift[2];
                    let (xr, yr) = (cr * x - sr * y, sr * x + cr * y);
                    if z >= R && z <= h - s * xr.hypot(yr) {
                        out.push([xr, yr, z]);
                    }
                }
            }
        }
    }
    out
}

// Tolerances. A synthetic cone's surface is the top of its outermost
// spheres: offset upwards by about a radius (moves the line, not its slope)
// and rough at the scale of a diameter. Over 10 seeds per angle (15°–45°)
// the sector angles scattered with a standard deviation of 0.2°–0.45° and
// the 8-sector means by 0.07°–0.15° (≈ 0.35°/√8, i.e. sectors nearly
// independent), with no significant bias (mean error −0.08° at 15°, within
// ±0.03° otherwise); the largest mean error seen was 0.34° (15°, the lowest
// heap: 7 diameters, the fewest points).
// So 0.5° on the mean (the acceptance bound) is > 3 of its standard
// deviations, and 1.5° per sector is > 3 of theirs.
const MEAN_TOL: f64 = 0.5;
const SECTOR_TOL: f64 = 1.5;

#[test]
fn cones_of_known_angle_are_measured_within_half_a_degree() {
    let centre = [0.003, -0.002];
    for (k, angle) in [15.0, 25.0, 35.0, 45.0].into_iter().enumerate() {
        let m = measure(angle, 11 + k as u64, &HeapConfig::default());
        assert!(
            (m.mean_deg - angle).abs() < MEAN_TOL,
            "{angle}°: mean {}",
            m.mean_deg
        );
        assert_eq!(m.n_valid_sectors, 8, "{angle}°: {:?}", m.warnings);
        for s in &m.sectors {
            let a = s.angle_deg.unwrap();
            let f = s.fit.as_ref().unwrap();
            assert!(
                (a - angle).abs() < SECTOR_TOL,
                "{angle}°: sector {} gave {a}",
                s.index
            );
            // R² = 1 − σ²/var(z): the shallowest flank (15°) spans only
            // ~8 mm of height (var 5.3 mm²) against a roughness σ ≈ 0.7 mm.
            assert!(f.r2 > 0.8, "{angle}°: sector {} R² {}", s.index, f.r2);
            assert!(
                f.n_points >= 30,
                "{angle}°: sector {} {} points",
                s.index,
                f.n_points
            );
            assert!(f.angle_se_deg > 0.0 && f.angle_se_deg < 1.0);
            assert!(f.radius_window[0] < f.radius_window[1] && f.radius_window[1] < f.toe_radius);
        }
        assert!(
            m.std_deg > 0.0 && m.std_deg < 1.0,
            "{angle}°: std {}",
            m.std_deg
        );
        assert!(m.min_deg <= m.mean_deg && m.mean_deg <= m.max_deg);
        // The summit centroid finds the apex within a diameter.
        assert!(
            (m.centre[0] - centre[0]).hypot(m.centre[1] - centre[1]) < 2.0 * R,
            "{:?}",
            m.centre
        );
        // Height: the apex sphere's top lies within [h − 2R·…, h + R]: the
        // cone height h plus at most a radius, minus the sparse apex.
        let h = 0.05 * f64::to_radians(angle).tan();
        assert!(
            m.heap_height > h - 4.0 * R && m.heap_height < h + R,
            "{angle}°: {}",
            m.heap_height
        );
        // Extent: centres reach r = 50 mm minus where the cone is thinner than a radius.
        assert!((m.base_radius - 0.05).abs() < 4.0 * R / f64::to_radians(angle).tan() + R);
        // All ten strays rejected (plus the few interior spheres the random
        // packing left without a neighbour inside the tolerance).
        assert!(
            m.n_rejected_spheres >= 10,
            "{angle}°: {}",
            m.n_rejected_spheres
        );
        assert!(m.n_components > 10);
        // Only the 15° heap (13.4 mm, 6.7 diameters) is too low.
        let too_low = m
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::HeapTooLow { .. }));
        assert_eq!(too_low, angle < 20.0, "{angle}°: {:?}", m.warnings);
        assert_eq!(
            m.warnings.len(),
            usize::from(too_low),
            "{angle}°: {:?}",
            m.warnings
        );
    }
}

#[test]
fn lattice_cones_are_measured_within_half_a_degree() {
    // A staircase surface instead of a random one, at several lattice
    // orientations: the staircase averages out over the flank.
    for angle in [15.0, 25.0, 35.0, 45.0] {
        for t in [0.0, 0.3, 1.1] {
            let pos = fcc_cone(angle, 0.05, t, [0.0003 * t, 0.0007 * t, 0.0]);
            let radii = vec![R; pos.len()];
            let m = repose_angle(&pos, &radii, &HeapConfig::default()).unwrap();
            assert!(
                (m.mean_deg - angle).abs() < MEAN_TOL,
                "{angle}° rot {t}: {}",
                m.mean_deg
            );
            assert_eq!(
                m.n_rejected_spheres, 0,
                "touching lattice spheres are one body"
            );
        }
    }
}

#[test]
fn given_centre_and_twelve_sectors() {
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.003, -0.002]),
        sectors: 12,
        ..Default::default()
    };
    let m = measure(30.0, 3, &cfg);
    assert_eq!(m.sectors.len(), 12);
    assert_eq!(m.centre, [0.003, -0.002]);
    assert!((m.mean_deg - 30.0).abs() < MEAN_TOL, "{}", m.mean_deg);
    assert!((m.sectors[1].from_deg - 30.0).abs() < 1e-12);
    // The volume centroid of a cone is on its axis too.
    let m = measure(
        30.0,
        3,
        &HeapConfig {
            centre: HeapCentre::Centroid,
            ..Default::default()
        },
    );
    assert!(
        (m.centre[0] - 0.003).hypot(m.centre[1] + 0.002) < R,
        "{:?}",
        m.centre
    );
}

#[test]
fn a_chimney_on_the_flank_is_an_outlier_not_a_slope_change() {
    // Five touching spheres stacked on the flank of a 35° cone at r = 25 mm:
    // connected to the heap (so not a stray) but 8 mm above its surface.
    let angle: f64 = 35.0;
    let mut pos = cone(angle, 0.05, [0.0, 0.0], 7);
    // First with the axis given, so that only the outlier step is tested.
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.0, 0.0]),
        ..Default::default()
    };
    let clean = repose_angle(&pos, &vec![R; pos.len()], &cfg).unwrap();
    let s = angle.to_radians().tan();
    let rho = 0.025;
    let z_surface = 0.05 * s - s * rho;
    // The chimney stands on the highest sphere near (rho, 0), touching it.
    let foot = *pos
        .iter()
        .filter(|p| (p[0] - rho).hypot(p[1]) < 1.5 * R)
        .max_by(|a, b| a[2].total_cmp(&b[2]))
        .unwrap();
    assert!(foot[2] > z_surface - 3.0 * R);
    for k in 1..=5 {
        pos.push([foot[0], foot[1], foot[2] + 2.0 * R * k as f64]);
    }
    let m = repose_angle(&pos, &vec![R; pos.len()], &cfg).unwrap();
    assert_eq!(
        m.n_rejected_spheres, clean.n_rejected_spheres,
        "the chimney is part of the heap"
    );
    assert!(
        m.n_outliers > clean.n_outliers,
        "{} vs {}",
        m.n_outliers,
        clean.n_outliers
    );
    // Sector 0 (0°–45°) holds the chimney; its angle is unchanged within
    // the fit noise (the chimney's cell is dropped, nothing else moves).
    let (a0, a1) = (
        clean.sectors[0].angle_deg.unwrap(),
        m.sectors[0].angle_deg.unwrap(),
    );
    assert!((a0 - a1).abs() < 0.05, "{a0} vs {a1}");
    assert!((m.mean_deg - angle).abs() < MEAN_TOL);
    // With the summit detected (the default), the chimney's top reaches
    // into the summit band; the second pass without outliers keeps the
    // centre where it was without the chimney.
    let n = pos.len();
    let detected = repose_angle(&pos, &vec![R; n], &HeapConfig::default()).unwrap();
    let plain = repose_angle(&pos[..n - 5], &vec![R; n - 5], &HeapConfig::default()).unwrap();
    let shift = (detected.centre[0] - plain.centre[0]).hypot(detected.centre[1] - plain.centre[1]);
    assert!(shift < 0.2 * R, "centre moved by {shift}");
    assert!((detected.mean_deg - plain.mean_deg).abs() < 0.05);
}

/// Two-sphere clumps (radius 1.5 mm and 0.5 mm, centres 2 mm apart, the
/// iron-ore particle of box 4, `docs/campaign.md`, "The particle model"), random orientation, filling a
/// cone by random sequential addition with a 0.8 × contact hard core.
fn clump_cone(angle_deg: f64, base_r: f64, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let s = angle_deg.to_radians().tan();
    let h = base_r * s;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut pos, mut radii): (Vec<[f64; 3]>, Vec<f64>) = (Vec::new(), Vec::new());
    let cell = 0.003;
    let mut grid: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
    let key = |p: [f64; 3]| [0, 1, 2].map(|k| (p[k] / cell).floor() as i64);
    let inside = |p: [f64; 3], r: f64| p[2] >= r && p[2] <= h - s * p[0].hypot(p[1]);
    let volume = std::f64::consts::PI * base_r * base_r * h / 3.0;
    let clump_volume = 4.0 / 3.0 * std::f64::consts::PI * (0.0015f64.powi(3) + 0.0005f64.powi(3));
    let target = (0.45 * volume / clump_volume) as usize;
    let mut placed = 0;
    for _ in 0..40 * target {
        if placed == target {
            break;
        }
        let c = [
            rng.random_range(-base_r..base_r),
            rng.random_range(-base_r..base_r),
            rng.random_range(0.0015..h),
        ];
        let (th, ph) = (
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(-1.0f64..1.0).acos(),
        );
        let small = [
            c[0] + 0.002 * ph.sin() * th.cos(),
            c[1] + 0.002 * ph.sin() * th.sin(),
            c[2] + 0.002 * ph.cos(),
        ];
        let spheres = [(c, 0.0015), (small, 0.0005)];
        if !spheres.iter().all(|&(p, r)| inside(p, r)) {
            continue;
        }
        let clash = spheres.iter().any(|&(p, r)| {
            let k = key(p);
            (-1..=1).any(|a| {
                (-1..=1).any(|b| {
                    (-1..=1).any(|e| {
                        grid.get(&[k[0] + a, k[1] + b, k[2] + e]).is_some_and(|v| {
                            v.iter().any(|&j| {
                                let d2: f64 = (0..3).map(|i| (p[i] - pos[j][i]).powi(2)).sum();
                                d2 < (0.8 * (r + radii[j])).powi(2)
                            })
                        })
                    })
                })
            })
        });
        if clash {
            continue;
        }
        for (p, r) in spheres {
            grid.entry(key(p)).or_default().push(pos.len());
            pos.push(p);
            radii.push(r);
        }
        placed += 1;
    }
    (pos, radii)
}

#[test]
fn clump_heap_is_measured_within_half_a_degree() {
    // 36° (the full-pipe lab angle) over a 115 mm pedestal radius: a heap
    // of 2 × 2000-odd spheres. The particle size for the height check is the
    // 4 mm clump length; the cell defaults to D[4,3] = 2.93 mm.
    let angle = 36.0;
    let (pos, radii) = clump_cone(angle, 0.06, 5);
    let cfg = HeapConfig {
        particle_size: Some(0.004),
        ..Default::default()
    };
    let m = repose_angle(&pos, &radii, &cfg).unwrap();
    assert!((m.mean_deg - angle).abs() < MEAN_TOL, "{}", m.mean_deg);
    assert!(
        (m.cell_size - 82.0 / 28.0 * 1e-3).abs() < 1e-9,
        "{}",
        m.cell_size
    );
    assert!((m.height_in_particles - m.heap_height / 0.004).abs() < 1e-12);
    // 43.6 mm = 10.9 clump lengths: tall enough, no warning.
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn heap_at_the_pedestal_edge_and_lopsided_heap_warn() {
    // Pedestal just as wide as the heap: the toe touches its edge.
    let pos = cone(35.0, 0.05, [0.0, 0.0], 9);
    let radii = vec![R; pos.len()];
    let cfg = HeapConfig {
        pedestal: Some(Pedestal {
            centre: [0.0, 0.0],
            radius: 0.049,
        }),
        ..Default::default()
    };
    let m = repose_angle(&pos, &radii, &cfg).unwrap();
    assert!(
        m.warnings
            .iter()
            .any(|w| matches!(w, Warning::ReachesPedestalEdge { .. })),
        "{:?}",
        m.warnings
    );
    let roomy = HeapConfig {
        pedestal: Some(Pedestal {
            centre: [0.0, 0.0],
            radius: 0.115,
        }),
        ..Default::default()
    };
    assert!(
        repose_angle(&pos, &radii, &roomy)
            .unwrap()
            .warnings
            .is_empty()
    );

    // A heap steeper on the +x side (40°) than on the −x side (25°): equal
    // apex height, so a cone on each half with its own base radius.
    let (h, s_pos, s_neg) = (0.03, 40f64.to_radians().tan(), 25f64.to_radians().tan());
    let big = cone(25.0, h / s_neg, [0.0, 0.0], 4);
    let lopsided: Vec<[f64; 3]> = big
        .into_iter()
        .filter(|p| p[0] <= 0.0 || p[2] <= h - s_pos * p[0].hypot(p[1]))
        .collect();
    let radii = vec![R; lopsided.len()];
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.0, 0.0]),
        ..Default::default()
    };
    let m = repose_angle(&lopsided, &radii, &cfg).unwrap();
    assert!(
        m.warnings
            .iter()
            .any(|w| matches!(w, Warning::LargeSectorSpread { .. })),
        "{:?}",
        m.warnings
    );
    // Sectors 0, 1, 6, 7 lie in x > 0, sectors 2–5 in x < 0.
    for s in &m.sectors {
        let want = if [0, 1, 6, 7].contains(&s.index) {
            40.0
        } else {
            25.0
        };
        assert!(
            (s.angle_deg.unwrap() - want).abs() < SECTOR_TOL,
            "sector {}: {:?}",
            s.index,
            s.angle_deg
        );
    }
    assert!(m.max_deg - m.min_deg > 12.0);
}

#[test]
fn no_heap_is_an_error_that_says_so() {
    // Everything below the given base: the heap ran off the pedestal.
    let pos = vec![[0.0, 0.0, -0.05], [0.002, 0.0, -0.05]];
    let e = repose_angle(
        &pos,
        &[R, R],
        &HeapConfig {
            base_z: Some(0.0),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("the heap collapsed or the rig is mis-sized"),
        "{e}"
    );
    // A flat single layer has no flank between 20 % and 80 % of its height.
    let layer: Vec<[f64; 3]> = (0..900)
        .map(|i| [(i % 30) as f64 * 2.0 * R, (i / 30) as f64 * 2.0 * R, R])
        .collect();
    let e = repose_angle(&layer, &vec![R; 900], &HeapConfig::default()).unwrap_err();
    assert!(e.to_string().contains("no flank could be fitted"), "{e}");
    // Mismatched inputs.
    assert!(repose_angle(&pos, &[R], &HeapConfig::default()).is_err());
    let bad = HeapConfig {
        sectors: 0,
        ..Default::default()
    };
    assert!(
        repose_angle(&layer, &vec![R; 900], &bad)
            .unwrap_err()
            .to_string()
            .contains("sectors")
    );
}

#[test]
fn results_round_trip_through_json() {
    let m = measure(30.0, 1, &HeapConfig::default());
    let json = serde_json::to_string(&m).unwrap();
    let back: demflow_measure::HeapAngle = serde_json::from_str(&json).unwrap();
    assert_eq!(back.mean_deg, m.mean_deg);
    assert_eq!(back.sectors.len(), m.sectors.len());
    let cfg: HeapConfig =
        serde_json::from_str(r#"{"sectors": 12, "centre": {"given": [0.0, 0.0]}}"#).unwrap();
    assert_eq!(cfg.sectors, 12);
    assert_eq!(cfg.lo_frac, 0.2);
    // A misspelt setting is an error, not a silently ignored default.
    let e = serde_json::from_str::<HeapConfig>(r#"{"sector": 12}"#).unwrap_err();
    assert!(e.to_string().contains("unknown field"), "{e}");
}

#[test]
fn a_half_heap_reports_its_empty_sectors_and_round_trips() {
    // Only the x > 0 half of a 30° cone, axis given at the origin: the four
    // sectors in x < 0 hold at most the cut face and give no flank.
    let pos: Vec<[f64; 3]> = cone(30.0, 0.05, [0.0, 0.0], 2)
        .into_iter()
        .filter(|p| p[0] > 0.0)
        .collect();
    let cfg = HeapConfig {
        centre: HeapCentre::Given([0.0, 0.0]),
        ..Default::default()
    };
    let m = repose_angle(&pos, &vec![R; pos.len()], &cfg).unwrap();
    assert_eq!(m.n_valid_sectors, 4, "{:?}", m.warnings);
    for s in &m.sectors {
        let in_half = [0, 1, 6, 7].contains(&s.index);
        assert_eq!(s.angle_deg.is_some(), in_half, "sector {}", s.index);
        assert_eq!(s.failure.is_some(), !in_half);
    }
    let failed = m
        .warnings
        .iter()
        .filter(|w| matches!(w, Warning::FlankFailed { .. }))
        .count();
    assert_eq!(failed, 4);
    assert!((m.mean_deg - 30.0).abs() < MEAN_TOL, "{}", m.mean_deg);
    // Failed sectors carry no numbers, so the JSON has no NaN and reads back.
    let json = serde_json::to_string(&m).unwrap();
    let back: demflow_measure::HeapAngle = serde_json::from_str(&json).unwrap();
    assert_eq!(back, m);
}
