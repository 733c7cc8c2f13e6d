//! A synthetic but physically plausible campaign for the report tests.
//!
//! The responses are generated from simple models with the dissertation's
//! magnitudes (φw ≈ 23.7° at μ_pw,s ≈ 0.47, ρ_b = 1833 kg/m³ at
//! ρ_p ≈ 3609 kg/m³, repose angles 36° and 21°...) plus deterministic noise;
//! the fits are computed here by least squares, so every number drawn is
//! consistent with the points drawn.

#![allow(dead_code)]

use demflow_report::*;

/// Deterministic noise in [-1, 1] (an LCG; no dependency on `rand`).
pub struct Noise(u64);

impl Noise {
    pub fn new(seed: u64) -> Self {
        Noise(
            seed.wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407),
        )
    }
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// Least-squares polynomial of `order` through `(x, y)` (normal equations,
/// fine for these small, well-scaled designs), with R².
pub fn polyfit(x: &[f64], y: &[f64], order: usize) -> PolyFit {
    let p = order + 1;
    let mut a = vec![vec![0.0; p + 1]; p];
    for (&xi, &yi) in x.iter().zip(y) {
        let pw: Vec<f64> = (0..p).map(|k| xi.powi(k as i32)).collect();
        for r in 0..p {
            for c in 0..p {
                a[r][c] += pw[r] * pw[c];
            }
            a[r][p] += pw[r] * yi;
        }
    }
    // Gauss–Jordan with partial pivoting.
    for c in 0..p {
        let piv = (c..p)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, piv);
        let pivot_row = a[c].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot_row[c];
                for (v, pv) in row.iter_mut().zip(&pivot_row).skip(c) {
                    *v -= f * pv;
                }
            }
        }
    }
    let coeffs: Vec<f64> = (0..p).map(|r| a[r][p] / a[r][r]).collect();
    let fit = PolyFit {
        order,
        coeffs,
        r2: None,
    };
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let sst: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let sse: f64 = x
        .iter()
        .zip(y)
        .map(|(&xi, &yi)| (yi - fit.eval(xi)).powi(2))
        .sum();
    PolyFit {
        r2: Some(1.0 - sse / sst),
        ..fit
    }
}

/// Root of `fit(x) = target` in `[lo, hi]` by bisection (the fits here
/// are monotonic over the design range).
pub fn solve(fit: &PolyFit, target: f64, lo: f64, hi: f64) -> f64 {
    let (mut a, mut b) = (lo, hi);
    let fa = fit.eval(a) - target;
    for _ in 0..100 {
        let m = 0.5 * (a + b);
        if (fit.eval(m) - target).signum() == fa.signum() {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

fn q(name: &str, unit: &str) -> Quantity {
    Quantity {
        name: name.into(),
        unit: unit.into(),
    }
}

fn key(s: &str) -> String {
    // A stable fake content hash, 16 hex digits.
    let mut h: u64 = 1469598103934665603;
    for b in s.bytes() {
        h = (h ^ b as u64).wrapping_mul(1099511628211);
    }
    format!("{h:016x}")
}

/// A 1-D stage from a response model.
#[allow(clippy::too_many_arguments)]
fn one_d(
    id: &str,
    name: &str,
    parameter: Quantity,
    response: Quantity,
    xs: &[f64],
    model: impl Fn(f64) -> f64,
    noise: f64,
    target: f64,
    u: f64,
    seed: u64,
) -> OneDStage {
    let mut n = Noise::new(seed);
    let ys: Vec<f64> = xs.iter().map(|&x| model(x) + noise * n.next()).collect();
    let f1 = polyfit(xs, &ys, 1);
    let f2 = polyfit(xs, &ys, 2);
    let (lo, hi) = (xs[0], xs[xs.len() - 1]);
    let chosen = if f2.r2.unwrap() - f1.r2.unwrap() > 0.01 {
        2
    } else {
        1
    };
    let fit = if chosen == 2 { &f2 } else { &f1 };
    let x = solve(fit, target, lo, hi);
    // The 95 % interval of x from the target band through the local slope.
    let slope = (fit.eval(x + 1e-6 * (hi - lo)) - fit.eval(x)) / (1e-6 * (hi - lo));
    let dx = 1.96 * u / slope.abs();
    OneDStage {
        id: id.into(),
        name: name.into(),
        parameter,
        response,
        points: xs
            .iter()
            .zip(&ys)
            .map(|(&x, &y)| DesignPoint {
                x,
                y: Some(y),
                node: Some(key(&format!("{id}/{x}"))),
                round: 0,
            })
            .collect(),
        fits: vec![f1, f2],
        chosen_order: Some(chosen),
        target: Some(Target {
            value: target,
            uncertainty: Some(u),
            uncertainty_label: Some(format!("± {u} std of replicates")),
        }),
        solution: Some(Solution1D {
            x,
            lo95: Some(x - dx),
            hi95: Some(x + dx),
        }),
        design_range: Some(Range { lo, hi }),
        warnings: Vec::new(),
        status: NodeStatus::Computed,
        rounds: Vec::new(),
        precision_target: None,
    }
}

/// The full-pipe and split-pipe response surfaces used by the pair stage.
pub const FULL_PIPE: [f64; 6] = [18.73, 22.0, 14.0, -8.0, -5.0, 3.0];
pub const SPLIT_PIPE: [f64; 6] = [10.34, 16.0, 6.0, -5.0, -2.0, 1.5];

fn surface(b: &[f64; 6], x1: f64, x2: f64) -> f64 {
    b[0] + b[1] * x1 + b[2] * x2 + b[3] * x1 * x1 + b[4] * x2 * x2 + b[5] * x1 * x2
}

/// Newton's method for both surfaces equal to their targets.
fn solve_pair(t1: f64, t2: f64) -> (f64, f64) {
    let (mut x, mut y) = (0.6, 0.6);
    for _ in 0..50 {
        let f = surface(&FULL_PIPE, x, y) - t1;
        let g = surface(&SPLIT_PIPE, x, y) - t2;
        let grad = |b: &[f64; 6]| {
            (
                b[1] + 2.0 * b[3] * x + b[5] * y,
                b[2] + 2.0 * b[4] * y + b[5] * x,
            )
        };
        let (fa, fb) = grad(&FULL_PIPE);
        let (ga, gb) = grad(&SPLIT_PIPE);
        let det = fa * gb - fb * ga;
        x -= (f * gb - fb * g) / det;
        y -= (fa * g - f * ga) / det;
    }
    (x, y)
}

fn pair() -> PairStage {
    let ccd = [
        (0.18, 0.60),
        (0.30, 0.30),
        (0.30, 0.90),
        (0.60, 0.18),
        (0.60, 0.60),
        (0.60, 1.02),
        (0.90, 0.30),
        (0.90, 0.90),
        (1.02, 0.60),
    ];
    let mut n = Noise::new(7);
    let mk = |b: &[f64; 6], n: &mut Noise| -> Vec<PairPoint> {
        ccd.iter()
            .map(|&(x1, x2)| PairPoint {
                x1,
                x2,
                y: Some(surface(b, x1, x2) + 0.4 * n.next()),
                node: Some(key(&format!("ccd/{x1}/{x2}"))),
                round: 0,
            })
            .collect()
    };
    let (sx, sy) = solve_pair(36.0, 21.0);
    // The target contours cross at the angle between the two gradients.
    let grad_angle = |b: &[f64; 6]| {
        (b[2] + 2.0 * b[4] * sy + b[5] * sx).atan2(b[1] + 2.0 * b[3] * sx + b[5] * sy)
    };
    let crossing = (grad_angle(&FULL_PIPE) - grad_angle(&SPLIT_PIPE))
        .abs()
        .to_degrees();
    PairStage {
        id: "stage2".into(),
        name: "Stage 2: particle–particle sliding and rolling friction".into(),
        x1: q("μ_pp,s", "-"),
        x2: q("μ_pp,r", "-"),
        rounds: Default::default(),
        precision_targets: [None, None],
        design_box: Some([Range { lo: 0.18, hi: 1.02 }, Range { lo: 0.18, hi: 1.02 }]),
        surfaces: vec![
            Surface {
                response: q("full-pipe angle of repose", "deg"),
                coeffs: Some(FULL_PIPE),
                r2: Some(0.987),
                r2_first_order: Some(0.912),
                target: Some(Target {
                    value: 36.0,
                    uncertainty: Some(1.0),
                    uncertainty_label: Some("±1° reading error".into()),
                }),
                points: mk(&FULL_PIPE, &mut n),
            },
            Surface {
                response: q("split-pipe angle of repose", "deg"),
                coeffs: Some(SPLIT_PIPE),
                r2: Some(0.975),
                r2_first_order: Some(0.930),
                target: Some(Target {
                    value: 21.0,
                    uncertainty: Some(1.0),
                    uncertainty_label: Some("±1° reading error".into()),
                }),
                points: mk(&SPLIT_PIPE, &mut n),
            },
        ],
        solution: Some(Point2 { x1: sx, x2: sy }),
        region95: Some(Region95::Ellipse {
            centre: Point2 { x1: sx, x2: sy },
            semi_axes: [0.16, 0.05],
            angle_deg: -40.0,
        }),
        crossing_angle_deg: Some(crossing),
        warnings: vec![format!(
            "the two target contours cross at {crossing:.0}°: the pair is poorly pinned down"
        )],
        status: NodeStatus::Computed,
    }
}

fn wall_shear() -> WallShear {
    // Ring 95 mm: A = π (0.0475 m)² = 7.088e-3 m². Loads 1.5…7.5 kg plus the
    // 0.5 kg carrier plus ~0.1 kg of sample above the shear plane.
    let area = std::f64::consts::PI * 0.0475 * 0.0475;
    let mu = 0.47f64;
    let phi = 23.7f64.to_radians();
    let mut n = Noise::new(3);
    let mut series = Vec::new();
    let mut pts = Vec::new();
    for (k, kg) in [1.5, 3.5, 5.5, 7.5].iter().enumerate() {
        let sigma = (kg + 0.6) * 9.81 / area;
        let tau_ss = 40.0 + phi.tan() * sigma;
        let disp: Vec<f64> = (0..=100).map(|i| 5.0 * i as f64 / 100.0).collect();
        let tau: Vec<f64> = disp
            .iter()
            .map(|&d| tau_ss * (1.0 - (-d / 0.6).exp()) + 0.03 * tau_ss * n.next())
            .collect();
        let win: Vec<f64> = disp
            .iter()
            .zip(&tau)
            .filter(|(d, _)| (3.0..=4.0).contains(*d))
            .map(|(_, t)| *t)
            .collect();
        let mean = win.iter().sum::<f64>() / win.len() as f64;
        series.push(ShearSeries {
            label: format!("{kg} kg"),
            normal_stress_pa: Some(sigma),
            displacement_mm: disp,
            shear_stress_pa: tau,
            mean_shear_pa: Some(mean),
        });
        pts.push(TauSigmaPoint {
            sigma_pa: sigma,
            tau_pa: mean,
            group: format!("simulated, μ_pw,s = {mu}"),
        });
        let _ = k;
    }
    let xs: Vec<f64> = pts.iter().map(|p| p.sigma_pa).collect();
    let ys: Vec<f64> = pts.iter().map(|p| p.tau_pa).collect();
    let f = polyfit(&xs, &ys, 1);
    let mut lab: Vec<TauSigmaPoint> = xs
        .iter()
        .map(|&s| TauSigmaPoint {
            sigma_pa: s * 1.01,
            tau_pa: 25.0 + 23.5f64.to_radians().tan() * s * 1.01,
            group: "lab, experiment 1".into(),
        })
        .collect();
    let lx: Vec<f64> = lab.iter().map(|p| p.sigma_pa).collect();
    let ly: Vec<f64> = lab.iter().map(|p| p.tau_pa).collect();
    let lf = polyfit(&lx, &ly, 1);
    pts.append(&mut lab);
    WallShear {
        title: format!("Jenike wall shear at μ_pw,s = {mu}"),
        series,
        window_mm: Some(Range { lo: 3.0, hi: 4.0 }),
        tau_sigma: pts,
        fits: vec![
            LineFit {
                intercept: f.coeffs[0],
                slope: f.coeffs[1],
                r2: f.r2,
                label: "simulated".into(),
            },
            LineFit {
                intercept: lf.coeffs[0],
                slope: lf.coeffs[1],
                r2: lf.r2,
                label: "lab 1".into(),
            },
        ],
    }
}

/// A heap of two-sphere clumps as seen from the side: a cone of angle
/// `angle_deg` on a pedestal, coloured by height.
pub fn heap_view(id: &str, title: &str, angle_deg: f64, n: usize, seed: u64) -> SideView {
    let mut rng = Noise::new(seed);
    let t = angle_deg.to_radians().tan();
    let base = 115.0; // pedestal radius, mm
    let h = 0.8 * base * t;
    let mut circles = Vec::with_capacity(n);
    while circles.len() < n {
        let x = base * rng.next();
        let z = h * 0.5 * (rng.next() + 1.0);
        if z < h - t * x.abs() {
            let r = if rng.next() > -0.5 { 1.5 } else { 0.5 };
            circles.push(Circle {
                x,
                z: z + r,
                r,
                value: z + r,
            });
        }
    }
    // The flanks z = h − t·|x| between 20 % and 80 % of the heap height,
    // as a repose measurement would fit them.
    let at = |z: f64| (h - z) / t;
    SideView {
        id: id.into(),
        title: title.into(),
        length_unit: "mm".into(),
        colour_by: q("height", "mm"),
        circles,
        lines: vec![
            ViewLine {
                label: format!("left flank {angle_deg:.1}°"),
                from: [-at(0.2 * h), 0.2 * h],
                to: [-at(0.8 * h), 0.8 * h],
            },
            ViewLine {
                label: format!("right flank {angle_deg:.1}°"),
                from: [at(0.8 * h), 0.8 * h],
                to: [at(0.2 * h), 0.2 * h],
            },
        ],
        // The pedestal top.
        walls: vec![vec![[-base, 0.0], [base, 0.0]]],
        node: Some(key(id)),
    }
}

fn silo_view() -> SideView {
    // A 184 mm wide bin over a wedge hopper to a 20 mm slot, half empty,
    // coloured by speed.
    let mut rng = Noise::new(11);
    let mut circles = Vec::new();
    while circles.len() < 4000 {
        let x = 92.0 * rng.next();
        let z = 130.0 + 75.0 * 0.5 * (rng.next() + 1.0) - 130.0 * 0.5 * (rng.next() + 1.0);
        let half_width = if z < 130.0 {
            10.0 + 82.0 * z / 130.0
        } else {
            92.0
        };
        let surface = 160.0 - 30.0 * (1.0 - (x / 92.0).powi(2));
        if z > 0.0 && x.abs() < half_width - 1.5 && z < surface {
            let speed = 0.6 * (-(z / 60.0)).exp() * (1.0 - (x / half_width).powi(2)).max(0.0);
            circles.push(Circle {
                x,
                z,
                r: 1.5,
                value: speed,
            });
        }
    }
    SideView {
        id: "silo-half".into(),
        title: "Silo at ½ full, dry".into(),
        length_unit: "mm".into(),
        colour_by: q("speed", "m/s"),
        circles,
        lines: Vec::new(),
        walls: vec![
            vec![[-92.0, 215.0], [-92.0, 130.0], [-10.0, 0.0]],
            vec![[92.0, 215.0], [92.0, 130.0], [10.0, 0.0]],
        ],
        node: Some(key("silo")),
    }
}

fn silo(id: &str, title: &str, m0: f64, sim_rate: f64, lab_rate: f64) -> SiloValidation {
    let time: Vec<f64> = (0..=200).map(|i| 10.0 * i as f64 / 200.0).collect();
    let mass: Vec<f64> = time
        .iter()
        .map(|&t| {
            // Start-up over the first 0.3 s, then constant rate, then empty.
            let flowing = (t - 0.3).max(0.0) + 0.15 * (t.min(0.3) / 0.3).powi(2);
            (m0 - sim_rate * flowing).max(0.0)
        })
        .collect();
    let lab_t: Vec<f64> = (0..=100).map(|i| 10.0 * i as f64 / 100.0).collect();
    let lab_m: Vec<f64> = lab_t
        .iter()
        .map(|&t| (m0 - lab_rate * (t - 0.4).max(0.0)).max(0.0))
        .collect();
    SiloValidation {
        id: id.into(),
        title: title.into(),
        simulated: Some(MassSeries {
            label: "simulated".into(),
            time_s: time,
            mass_kg: mass,
        }),
        lab: Some(MassSeries {
            label: "lab load cell".into(),
            time_s: lab_t,
            mass_kg: lab_m,
        }),
        simulated_rate_kg_s: Some(sim_rate),
        rate_window_s: Some(Range {
            lo: 1.0,
            hi: 0.8 * m0 / sim_rate,
        }),
        lab_rate_kg_s: Some(lab_rate),
    }
}

/// Every part of the report filled in.
pub fn full_report() -> ReportData {
    let s1 = one_d(
        "stage1",
        "Stage 1: particle–wall sliding friction",
        q("μ_pw,s", "-"),
        q("wall friction angle φw", "deg"),
        &[0.2, 0.4, 0.6, 0.9],
        |m| 4.6 + 50.0 * m - 20.0 * m * m,
        0.3,
        23.7,
        0.3,
        1,
    );
    let s3 = one_d(
        "stage3",
        "Stage 3: particle density",
        q("ρ_p", "kg/m³"),
        q("bulk density ρ_b", "kg/m³"),
        &[2000.0, 3000.0, 4000.0, 5000.0],
        |r| 0.505 * r + 10.0,
        6.0,
        1833.0,
        12.0,
        2,
    );
    let s4 = one_d(
        "stage4",
        "Stage 4: particle–wall adhesion energy density",
        q("ED_a", "kJ/m³"),
        q("sliding angle, moist", "deg"),
        &[0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0],
        |e| 25.0 + 0.55 * e,
        0.6,
        37.0,
        1.5,
        4,
    );
    let s5 = one_d(
        "stage5",
        "Stage 5: particle–particle cohesion energy density",
        q("ED_c", "kJ/m³"),
        q("split-pipe angle of repose, moist", "deg"),
        &[75.0, 100.0, 125.0, 150.0, 175.0, 200.0, 225.0],
        |e| 19.0 + 0.04 * e,
        0.5,
        25.0,
        1.0,
        5,
    );
    let pair = pair();
    let sol = pair.solution.unwrap();
    let param =
        |name: &str, sym: &str, unit: &str, v: f64, src: ParameterSource, det: &str| ParameterRow {
            name: name.into(),
            symbol: sym.into(),
            value: Some(v),
            unit: unit.into(),
            source: src,
            source_detail: Some(det.into()),
            node: Some(key(name)),
            ..Default::default()
        };
    let from_stage = |st: &OneDStage, name: &str, sym: &str, unit: &str| {
        let s = st.solution.unwrap();
        ParameterRow {
            name: name.into(),
            symbol: sym.into(),
            value: Some(s.x),
            unit: unit.into(),
            source: ParameterSource::Stage,
            source_detail: Some(st.name.clone()),
            r2: st.fits[st.chosen_order.unwrap() - 1].r2,
            ci95: Some([s.lo95.unwrap(), s.hi95.unwrap()]),
            design_range: st.design_range.map(|r| [r.lo, r.hi]),
            node: Some(key(name)),
        }
    };
    let parameters = vec![
        param(
            "E_particle",
            "E_p",
            "Pa",
            1e7,
            ParameterSource::Literature,
            "soft, see framework",
        ),
        param(
            "nu_particle",
            "ν_p",
            "-",
            0.24,
            ParameterSource::Literature,
            "literature",
        ),
        param(
            "e_pp",
            "e_pp",
            "-",
            0.42,
            ParameterSource::LabTest,
            "drop test, particle–particle",
        ),
        param(
            "e_pw",
            "e_pw",
            "-",
            0.55,
            ParameterSource::LabTest,
            "drop test, particle–wall",
        ),
        param(
            "mu_pw_r",
            "μ_pw,r",
            "-",
            0.12,
            ParameterSource::LabTest,
            "inclined plane, sphere",
        ),
        from_stage(&s1, "mu_pw_s", "μ_pw,s", "-"),
        ParameterRow {
            name: "mu_pp_s".into(),
            symbol: "μ_pp,s".into(),
            value: Some(sol.x1),
            unit: "-".into(),
            source: ParameterSource::Stage,
            source_detail: Some("stage 2 (CCD)".into()),
            r2: Some(0.987),
            ci95: Some([sol.x1 - 0.12, sol.x1 + 0.12]),
            design_range: Some([0.18, 1.02]),
            node: Some(key("pair")),
        },
        ParameterRow {
            name: "mu_pp_r".into(),
            symbol: "μ_pp,r".into(),
            value: Some(sol.x2),
            unit: "-".into(),
            source: ParameterSource::Stage,
            source_detail: Some("stage 2 (CCD)".into()),
            r2: Some(0.975),
            ci95: Some([sol.x2 - 0.1, sol.x2 + 0.1]),
            design_range: Some([0.18, 1.02]),
            node: Some(key("pair")),
        },
        from_stage(&s3, "rho_p", "ρ_p", "kg/m³"),
        from_stage(&s4, "ed_a", "ED_a", "kJ/m³"),
        from_stage(&s5, "ed_c", "ED_c", "kJ/m³"),
    ];
    let stage = |n: u32, name: &str, cal: &[&str], rig: &str| FrameworkStage {
        number: n,
        name: name.into(),
        calibrates: cal.iter().map(|s| s.to_string()).collect(),
        rig: rig.into(),
        status: NodeStatus::Computed,
    };
    let mut framework = FrameworkGraph::with_standard_boxes(vec![
        stage(1, "wall friction", &["μ_pw,s"], "wall_shear"),
        stage(
            2,
            "friction pair",
            &["μ_pp,s", "μ_pp,r"],
            "full_pipe + split_pipe",
        ),
        stage(3, "density", &["ρ_p"], "bulk_density"),
        stage(4, "adhesion", &["ED_a"], "inclined_plane"),
        stage(5, "cohesion", &["ED_c"], "split_pipe (moist)"),
    ]);
    framework.boxes[0].items = vec![
        "e_pp = 0.42 (drop test)".into(),
        "μ_pw,r = 0.12 (inclined plane)".into(),
    ];
    framework.boxes[1].items = vec!["E = 1e7 Pa".into(), "ν_p = 0.24, ν_w = 0.37".into()];
    framework.boxes[2].items = vec![
        "φw = 23.7°".into(),
        "AoR 36° / 21°".into(),
        "ρ_b = 1833 kg/m³".into(),
    ];
    framework.boxes[3].items = vec!["two-sphere clump, 4 mm".into()];

    let verification = vec![
        VerificationRow {
            response: "bulk density, small container".into(),
            unit: "kg/m³".into(),
            simulated: Some(1829.0),
            lab: Some(1833.0),
            lab_uncertainty: Some(12.0),
            node: Some(key("v1")),
        },
        VerificationRow {
            response: "bulk density, large container".into(),
            unit: "kg/m³".into(),
            simulated: Some(1878.0),
            lab: Some(1903.0),
            lab_uncertainty: Some(15.0),
            node: Some(key("v2")),
        },
        VerificationRow {
            response: "wall friction angle".into(),
            unit: "deg".into(),
            simulated: Some(23.9),
            lab: Some(23.7),
            lab_uncertainty: Some(0.3),
            node: Some(key("v3")),
        },
        VerificationRow {
            response: "double cell, drained angle".into(),
            unit: "deg".into(),
            simulated: Some(37.5),
            lab: Some(41.0),
            lab_uncertainty: Some(1.0),
            node: Some(key("v4")),
        },
        VerificationRow {
            response: "double cell, poured angle".into(),
            unit: "deg".into(),
            simulated: Some(29.1),
            lab: Some(28.0),
            lab_uncertainty: Some(1.0),
            node: Some(key("v5")),
        },
    ];
    let sens = |id: &str, resp: Quantity, base: f64, e: &[(&str, f64)]| SensitivitySet {
        id: id.into(),
        response: resp,
        baseline: Some(base),
        entries: e
            .iter()
            .map(|(l, d)| SensitivityEntry {
                label: (*l).into(),
                deviation_pct: Some(*d),
                node: Some(key(l)),
            })
            .collect(),
    };
    let sensitivity = vec![
        sens(
            "bulk_density",
            q("bulk density", "kg/m³"),
            1829.0,
            &[
                ("μ_pp,s = 0.1", 4.1),
                ("μ_pp,s = 1.0", -2.2),
                ("μ_pp,r = 0.1", 1.3),
                ("μ_pp,r = 1.0", -0.8),
                ("μ_pw,s = 0.1", 0.9),
                ("e_pp = 0.1", 0.4),
                ("e_pw = 1.0", -0.3),
            ],
        ),
        sens(
            "silo_rate",
            q("silo mass flow rate", "kg/s"),
            1.21,
            &[
                ("μ_pp,s = 0.1", 38.0),
                ("μ_pp,r = 0.1", 12.0),
                ("μ_pw,s = 0.1", 9.5),
                ("e_pp = 0.1", -1.5),
                ("e_pw = 0.1", -0.7),
            ],
        ),
    ];
    let validation = Validation {
        silo: vec![
            silo("dry", "Silo discharge, dry", 7.1, 1.22, 1.03),
            silo("moist", "Silo discharge, moist", 5.9, 0.97, 0.86),
        ],
        chute: vec![
            ChuteRow {
                label: "dry".into(),
                simulated_kg: Some(0.61),
                lab_kg: Some(0.83),
                lab_uncertainty_kg: Some(0.05),
                node: Some(key("chute dry")),
            },
            ChuteRow {
                label: "moist".into(),
                simulated_kg: Some(0.95),
                lab_kg: Some(1.11),
                lab_uncertainty_kg: Some(0.07),
                node: Some(key("chute moist")),
            },
            ChuteRow {
                label: "dry, μ_pp,s +10 %".into(),
                simulated_kg: Some(0.80),
                lab_kg: Some(0.83),
                lab_uncertainty_kg: Some(0.05),
                node: Some(key("chute dry+10")),
            },
        ],
        chute_series: vec![MassSeries {
            label: "dry, simulated".into(),
            time_s: (0..=100).map(|i| 12.0 * i as f64 / 100.0).collect(),
            mass_kg: (0..=100)
                .map(|i| {
                    let t = 12.0 * i as f64 / 100.0;
                    if t < 7.0 {
                        0.9 * (t / 1.0).min(1.0)
                    } else {
                        0.61 + 0.29 * (-(t - 7.0)).exp()
                    }
                })
                .collect(),
        }],
    };
    let side_views = vec![
        heap_view(
            "full_pipe",
            "Full pipe, calibrated frictions",
            36.0,
            3000,
            21,
        ),
        heap_view(
            "split_pipe",
            "Split pipe, calibrated frictions",
            21.0,
            2500,
            22,
        ),
        silo_view(),
    ];
    let mut provenance = Vec::new();
    for st in [&s1, &s3, &s4, &s5] {
        for p in &st.points {
            provenance.push(ProvenanceRow {
                node_id: format!("{}/sim/x={}", st.id, p.x),
                key: p.node.clone().unwrap(),
                engine: Some("embedded".into()),
                engine_version: Some("0.1.0".into()),
                settings: Some("preset quick (geometry ×0.5, particles ×2)".into()),
                lab_files: Vec::new(),
                wall_seconds: Some(3.2 + p.x.abs().sqrt().min(20.0)),
                status: NodeStatus::Computed,
                message: None,
            });
        }
    }
    provenance.push(ProvenanceRow {
        node_id: "lab/jenike_wall_shear".into(),
        key: key("lab/jenike"),
        lab_files: vec![LabFile {
            path: "pipelines/iron-ore/lab/jenike_wall_shear_steps.csv".into(),
            hash: "b3:9f1c2a7e5d4b3a291f0e8d7c6b5a4f3e2d1c0b9a8f7e6d5c4b3a29180f7e6d5".into(),
        }],
        wall_seconds: Some(0.01),
        status: NodeStatus::Computed,
        ..Default::default()
    });
    ReportData {
        campaign: "iron-ore-quick".into(),
        engine: Some(EngineInfo {
            name: "embedded".into(),
            version: Some("0.1.0".into()),
        }),
        generated_at: Some("2026-12-13 14:00 UTC".into()),
        run_command: Some("demflow run pipelines/iron-ore/campaign.yaml --preset quick".into()),
        parameters,
        framework: Some(framework),
        one_d: vec![s1, s3, s4, s5],
        pair: Some(pair),
        wall_shear: Some(wall_shear()),
        verification,
        sensitivity,
        validation: Some(validation),
        side_views,
        provenance,
        missing: Vec::new(),
        warnings: Vec::new(),
        tables: Vec::new(),
    }
}

/// A campaign where only stage 1 ran completely, stage 3 ran half its
/// points, and nothing after it exists.
pub fn partial_report() -> ReportData {
    let mut full = full_report();
    let mut s3 = full.one_d[1].clone();
    for p in s3.points.iter_mut().skip(2) {
        p.y = None;
    }
    s3.fits.clear();
    s3.solution = None;
    s3.chosen_order = None;
    s3.status = NodeStatus::Missing;
    let mut params = full.parameters.clone();
    for p in params
        .iter_mut()
        .filter(|p| p.source == ParameterSource::Stage)
    {
        if p.name != "mu_pw_s" {
            p.value = None;
            p.ci95 = None;
            p.r2 = None;
        }
    }
    if let Some(fw) = &mut full.framework {
        for s in fw.stages.iter_mut().skip(1) {
            s.status = NodeStatus::Missing;
        }
    }
    let mut prov = full.provenance.clone();
    for p in prov
        .iter_mut()
        .filter(|p| p.node_id.starts_with("stage3"))
        .skip(2)
    {
        p.status = NodeStatus::Missing;
        p.wall_seconds = None;
    }
    ReportData {
        campaign: full.campaign.clone(),
        engine: full.engine.clone(),
        generated_at: full.generated_at.clone(),
        run_command: full.run_command.clone(),
        parameters: params,
        framework: full.framework.clone(),
        one_d: vec![full.one_d[0].clone(), s3],
        pair: None,
        wall_shear: full.wall_shear.clone(),
        verification: Vec::new(),
        sensitivity: Vec::new(),
        validation: None,
        side_views: Vec::new(),
        provenance: prov,
        missing: vec![
            MissingStage {
                stage: "stage 2 (friction pair)".into(),
                reason: "18 of 18 simulations not in the cache".into(),
            },
            MissingStage {
                stage: "stage 3 (density)".into(),
                reason: "2 of 4 simulations not in the cache".into(),
            },
            MissingStage {
                stage: "stages 4, 5, verification, sensitivity, validation".into(),
                reason: "not run".into(),
            },
        ],
        warnings: Vec::new(),
        tables: Vec::new(),
    }
}
