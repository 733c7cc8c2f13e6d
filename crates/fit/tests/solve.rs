//! Inverse solves of 1-D fits and the two-surface pair solve.

use demflow_fit::{
    FitError, central_composite, fit_polynomial, fit_surface2, solve_inverse, solve_pair,
};

fn line() -> demflow_fit::PolyFit {
    let x = [0.0, 1.0, 2.0, 3.0, 4.0];
    let y: Vec<f64> = x.iter().map(|x| 1.0 + 2.0 * x).collect();
    fit_polynomial(&x, &y, 1).unwrap()
}

fn parabola() -> demflow_fit::PolyFit {
    // y = (x − 2)² sampled on 0..5.
    let x = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let y: Vec<f64> = x.iter().map(|x| (x - 2.0) * (x - 2.0)).collect();
    fit_polynomial(&x, &y, 2).unwrap()
}

#[test]
fn linear_inverse_inside_range() {
    let s = solve_inverse(&line(), 5.0, 0.0, 4.0).unwrap();
    assert!((s.x - 2.0).abs() < 1e-12, "{}", s.x);
    assert!((s.slope - 2.0).abs() < 1e-12);
    assert!(s.monotone && !s.near_edge);
    assert!((s.response_min - 1.0).abs() < 1e-12 && (s.response_max - 9.0).abs() < 1e-12);
    // 0.2 from the end of a width-4 range is within 10 % of it.
    assert!(solve_inverse(&line(), 8.6, 0.0, 4.0).unwrap().near_edge);
}

#[test]
fn target_outside_range_is_an_error_that_says_widen() {
    let e = solve_inverse(&line(), 10.0, 0.0, 4.0).unwrap_err();
    match &e {
        FitError::TargetOutsideRange {
            target,
            response_min,
            response_max,
            lo,
            hi,
        } => {
            assert_eq!((*target, *lo, *hi), (10.0, 0.0, 4.0));
            assert!((response_min - 1.0).abs() < 1e-12 && (response_max - 9.0).abs() < 1e-12);
        }
        other => panic!("expected TargetOutsideRange, got {other:?}"),
    }
    assert!(e.to_string().contains("widen the design"), "{e}");
    // A sub-range narrows the reachable responses: 8 is beyond f(3) = 7.
    assert!(matches!(
        solve_inverse(&line(), 8.0, 0.0, 3.0),
        Err(FitError::TargetOutsideRange { .. })
    ));
}

#[test]
fn never_solves_beyond_the_design() {
    assert!(matches!(
        solve_inverse(&line(), 5.0, -1.0, 4.0),
        Err(FitError::RangeBeyondDesign { .. })
    ));
    assert!(matches!(
        solve_inverse(&line(), 5.0, 3.0, 1.0),
        Err(FitError::InvalidRange { .. })
    ));
}

#[test]
fn quadratic_root_choice() {
    let p = parabola();
    // Target 6: roots 2 ± √6 = −0.449 (outside) and 4.449 (inside) → the inside one.
    let s = solve_inverse(&p, 6.0, 0.0, 5.0).unwrap();
    assert!((s.x - (2.0 + 6f64.sqrt())).abs() < 1e-9, "{}", s.x);
    assert!(!s.monotone);
    // Target 1: roots 1 and 3, both inside → refuse, naming both and the turning point.
    match solve_inverse(&p, 1.0, 0.0, 5.0) {
        Err(FitError::TwoRoots {
            x1,
            x2,
            turning_point,
            ..
        }) => {
            assert!((x1 - 1.0).abs() < 1e-9 && (x2 - 3.0).abs() < 1e-9);
            assert!((turning_point - 2.0).abs() < 1e-9);
        }
        other => panic!("expected TwoRoots, got {other:?}"),
    }
    // On one side of the turning point the same target has one root.
    let s = solve_inverse(&p, 1.0, 2.5, 5.0).unwrap();
    assert!((s.x - 3.0).abs() < 1e-9 && s.monotone);
    // Below the minimum of the parabola: unreachable.
    assert!(matches!(
        solve_inverse(&p, -0.5, 0.0, 5.0),
        Err(FitError::TargetOutsideRange { .. })
    ));
}

#[test]
fn monotone_quadratic_inverse() {
    let x = [0.0, 1.0, 2.0, 3.0, 4.0];
    let f = |x: f64| 1.0 + x + 0.1 * x * x;
    let y: Vec<f64> = x.iter().map(|&x| f(x)).collect();
    let fit = fit_polynomial(&x, &y, 2).unwrap();
    let s = solve_inverse(&fit, f(2.5), 0.0, 4.0).unwrap();
    assert!((s.x - 2.5).abs() < 1e-9 && s.monotone);
}

fn surface(b: [f64; 6]) -> demflow_fit::Surface2 {
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let y: Vec<f64> = pts
        .iter()
        .map(|x| {
            b[0] + b[1] * x[0]
                + b[2] * x[1]
                + b[3] * x[0] * x[0]
                + b[4] * x[1] * x[1]
                + b[5] * x[0] * x[1]
        })
        .collect();
    fit_surface2(&pts, &y).unwrap()
}

const LO: [f64; 2] = [0.18, 0.18];
const HI: [f64; 2] = [1.02, 1.02];

#[test]
fn pair_of_planes_meets_at_known_point() {
    // x1 + x2 = 1.2 and x1 − x2 = −0.2 → (0.5, 0.7).
    let s1 = surface([0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    let s2 = surface([0.0, 1.0, -1.0, 0.0, 0.0, 0.0]);
    let p = solve_pair(&s1, 1.2, &s2, -0.2, LO, HI).unwrap();
    assert!(p.converged && !p.on_boundary);
    assert!(
        (p.x[0] - 0.5).abs() < 1e-9 && (p.x[1] - 0.7).abs() < 1e-9,
        "{:?}",
        p.x
    );
    // J = [[1, 1], [1, −1]]: orthogonal rows of equal length → condition 1.
    assert!(
        (p.jacobian_condition - 1.0).abs() < 1e-9,
        "{}",
        p.jacobian_condition
    );
    assert!(p.residual < 1e-9);
}

#[test]
fn pair_of_curved_surfaces_meets_at_known_point() {
    // s1 = x1² + x2, s2 = x1 − x2², targets taken at (0.4, 0.8). The
    // Jacobian determinant −4 x1 x2 − 1 never vanishes for x > 0, so the
    // intersection in the box is unique.
    let s1 = surface([0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    let s2 = surface([0.0, 1.0, 0.0, 0.0, -1.0, 0.0]);
    let x = [0.4, 0.8];
    let (t1, t2) = (x[0] * x[0] + x[1], x[0] - x[1] * x[1]);
    let p = solve_pair(&s1, t1, &s2, t2, LO, HI).unwrap();
    assert!(
        (p.x[0] - 0.4).abs() < 1e-8 && (p.x[1] - 0.8).abs() < 1e-8,
        "{:?}",
        p.x
    );
    assert!(p.iterations < 50);
}

#[test]
fn pair_outside_the_box_is_an_error() {
    // x1 + x2 = 2.5 needs x1 + x2 > 2.04, the most the box offers.
    let s1 = surface([0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    let s2 = surface([0.0, 1.0, -1.0, 0.0, 0.0, 0.0]);
    let e = solve_pair(&s1, 2.5, &s2, 0.0, LO, HI).unwrap_err();
    assert!(matches!(e, FitError::PairNotReachable { .. }), "{e:?}");
    assert!(e.to_string().contains("widen the design"), "{e}");
}

#[test]
fn pair_box_must_lie_inside_the_design() {
    let s1 = surface([0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    let s2 = surface([0.0, 1.0, -1.0, 0.0, 0.0, 0.0]);
    let e = solve_pair(&s1, 1.2, &s2, -0.2, [0.1, 0.18], HI).unwrap_err();
    assert!(
        matches!(e, FitError::BoxBeyondDesign { variable: 1, .. }),
        "{e:?}"
    );
}

#[test]
fn pair_retries_other_starts_when_the_centre_stalls() {
    // s1 = (x1 − 0.6)² + x2 has a fold at x1 = 0.6, the centre: there
    // ∂s1/∂x1 = 0 and, with s2 = x2, the Gauss–Newton step cannot tell which
    // side of the fold to go. Targets from (0.9, 0.5): the solutions are
    // x1 = 0.6 ± 0.3, both inside; the solve must find one of them exactly.
    let s1 = surface([0.36, -1.2, 1.0, 1.0, 0.0, 0.0]);
    let s2 = surface([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let p = solve_pair(&s1, 0.09 + 0.5, &s2, 0.5, LO, HI).unwrap();
    assert!(
        ((p.x[0] - 0.6).abs() - 0.3).abs() < 1e-8 && (p.x[1] - 0.5).abs() < 1e-8,
        "{:?}",
        p.x
    );
}

/// A surface fitted to `f` on the CCD of `surface` with a fixed ±`noise`
/// pattern added, so that the fit has a nonzero residual standard error.
fn noisy_surface(f: impl Fn([f64; 2]) -> f64, noise: f64) -> demflow_fit::Surface2 {
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let pattern = [1.0, -1.0, -1.0, 1.0, 0.5, -0.5, 0.5, -0.5, 0.0];
    let y: Vec<f64> = pts
        .iter()
        .zip(pattern)
        .map(|(&x, p)| f(x) + noise * p)
        .collect();
    fit_surface2(&pts, &y).unwrap()
}

/// The pair solve on a circle (s1 = |x − c|², target 0.04: radius 0.2
/// about c = (0.6, 0.6)) and the line s2 = x1 with target 0.8 + `gap`: for
/// gap > 0 (beyond the fits' own shifts) the contours do not cross, and the
/// least-squares point lies just outside the circle's rightmost point.
fn circle_and_line(gap: f64) -> Result<demflow_fit::PairSolution, FitError> {
    let s1 = noisy_surface(|x| (x[0] - 0.6).powi(2) + (x[1] - 0.6).powi(2), 0.002);
    let s2 = noisy_surface(|x| x[0], 0.002);
    solve_pair(&s1, 0.04, &s2, 0.8 + gap, LO, HI)
}

#[test]
fn pair_accepts_a_compromise_only_within_the_fits_noise() {
    // Contours that cross: an exact solution, no compromise.
    let exact = circle_and_line(-0.05).unwrap();
    assert!(exact.converged && exact.compromise.is_none(), "{exact:?}");

    // A small gap: the miss at the least-squares point is a fraction of
    // the fits' standard errors (~1e-3 here), so the point is accepted and
    // flagged, with both misses in the warning.
    let p = circle_and_line(0.004).unwrap();
    let c = p.compromise.as_ref().expect("a flagged compromise");
    assert!(!p.converged && !p.on_boundary, "{p:?}");
    assert!(c.chi2 <= demflow_fit::CHI2_2DOF_95 && c.chi2 > 0.0, "{c:?}");
    assert!(
        (p.x[0] - 0.8).abs() < 0.01 && (p.x[1] - 0.6).abs() < 0.01,
        "{:?}",
        p.x
    );
    // Both misses are nonzero and of the sign the geometry gives: the
    // point lies outside the circle (s1 > t1) and left of the line (s2 < t2).
    assert!(c.misses[0] > 0.0 && c.misses[1] < 0.0, "{c:?}");
    assert!((p.residual - c.misses[0].hypot(c.misses[1])).abs() < 1e-12);
    for m in c.misses {
        assert!(c.warning.contains(&format!("{m:+.3}")), "{}", c.warning);
    }
    // It is a stationary point of the residual: Jᵀ r ≈ 0 relative to |J| |r|.
    let j = p.jacobian;
    let g = [
        j[0][0] * c.misses[0] + j[1][0] * c.misses[1],
        j[0][1] * c.misses[0] + j[1][1] * c.misses[1],
    ];
    let jn = (j[0][0].powi(2) + j[0][1].powi(2) + j[1][0].powi(2) + j[1][1].powi(2)).sqrt();
    assert!(
        g[0].hypot(g[1]) < 1e-6 * jn * p.residual,
        "{g:?} {jn} {p:?}"
    );
    // Jᵀ r = 0 with r ≠ 0 makes J singular: the contours touch there, as
    // the warning says.
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    assert!(det.abs() < 1e-5 * jn * jn, "det J = {det}");
    assert!(c.warning.contains("touch"), "{}", c.warning);

    // A gap of 0.1 misses by far more than the noise: still an error.
    let e = circle_and_line(0.1).unwrap_err();
    assert!(matches!(e, FitError::PairNotConverged { .. }), "{e:?}");
}

#[test]
fn pair_monte_carlo_carries_the_compromise_warning() {
    let s1 = noisy_surface(|x| (x[0] - 0.6).powi(2) + (x[1] - 0.6).powi(2), 0.002);
    let s2 = noisy_surface(|x| x[0], 0.002);
    let opts = demflow_fit::uncertainty::PairOptions {
        mc: demflow_fit::uncertainty::MonteCarloOptions {
            draws: 400,
            seed: 7,
        },
        labels: Default::default(),
    };
    let u = demflow_fit::uncertainty::pair_monte_carlo(
        &s1, 0.04, 0.001, &s2, 0.804, 0.001, LO, HI, &opts,
    )
    .unwrap();
    let c = u.nominal.compromise.as_ref().expect("nominal compromise");
    assert!(
        u.warnings.iter().any(|w| w.contains("compromise")
            && w.contains(&format!("{:+.3}", c.misses[0]))
            && w.contains(&format!("{:+.3}", c.misses[1]))),
        "{:?}",
        u.warnings
    );
    // The draws scatter about the compromise (each is solved or accepted
    // the same way), so most of them succeed and the spread is finite.
    assert!(
        u.failed_draws < u.draws / 2,
        "{} of {}",
        u.failed_draws,
        u.draws
    );
    assert!(
        u.std.iter().all(|s| s.is_finite() && *s > 0.0),
        "{:?}",
        u.std
    );
}
