//! Hand-computed polynomial and surface fits, pure error, CCD points.
#![allow(clippy::needless_range_loop)]

use demflow_fit::{
    FitError, central_composite, fit_polynomial, fit_surface2, fit_surface2_first_order, pure_error,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn exact_line_recovers_coefficients_and_r2_one() {
    let x = [0.0, 1.0, 2.0, 3.0, 4.0];
    let y: Vec<f64> = x.iter().map(|x| 1.0 + 2.0 * x).collect();
    let f = fit_polynomial(&x, &y, 1).unwrap();
    // Exact data: only rounding error, ~1e-15 relative.
    assert!(
        close(f.coeffs[0], 1.0, 1e-12) && close(f.coeffs[1], 2.0, 1e-12),
        "{:?}",
        f.coeffs
    );
    assert!(close(f.r2, 1.0, 1e-12));
    assert!(f.residual_se < 1e-12);
    assert_eq!((f.n, f.dof, f.order), (5, 3, 1));
    assert_eq!((f.x_min, f.x_max), (0.0, 4.0));
    assert!(close(f.predict(2.5), 6.0, 1e-12));
    assert!(close(f.derivative(10.0), 2.0, 1e-12));
}

#[test]
fn three_point_quadratic_is_interpolated() {
    // (0,1), (1,2), (2,5): c0 = 1; c1 + c2 = 1; 2c1 + 4c2 = 4 → c2 = 1, c1 = 0.
    let f = fit_polynomial(&[0.0, 1.0, 2.0], &[1.0, 2.0, 5.0], 2).unwrap();
    assert!(close(f.coeffs[0], 1.0, 1e-12));
    assert!(close(f.coeffs[1], 0.0, 1e-12));
    assert!(close(f.coeffs[2], 1.0, 1e-12));
    assert_eq!(f.dof, 0);
    // No residual dof: the uncertainty is unknown (reported as 0, see docs).
    assert_eq!(f.residual_se, 0.0);
    assert!(close(f.derivative(1.5), 3.0, 1e-12));
}

#[test]
fn noisy_line_matches_hand_computation() {
    // x̄ = 1.5, ȳ = 2.75, Sxx = 5, Sxy = 5.5 → slope 1.1, intercept 1.1.
    // SST = 8.75, SSE = SST − slope²·Sxx = 8.75 − 6.05 = 2.7.
    // R² = 6.05/8.75, adj R² = 1 − (1 − R²)·3/2, σ̂² = 2.7/2 = 1.35.
    // Var(slope) = σ̂²/Sxx = 0.27, Var(c0) = σ̂²(1/4 + x̄²/Sxx) = 0.945,
    // Cov = −x̄σ̂²/Sxx = −0.405, se of the mean at x̄ = √(σ̂²/4).
    let f = fit_polynomial(&[0.0, 1.0, 2.0, 3.0], &[1.0, 3.0, 2.0, 5.0], 1).unwrap();
    let t = 1e-12;
    assert!(
        close(f.coeffs[0], 1.1, t) && close(f.coeffs[1], 1.1, t),
        "{:?}",
        f.coeffs
    );
    assert!(close(f.r2, 6.05 / 8.75, t), "{}", f.r2);
    assert!(close(f.adjusted_r2, 1.0 - (1.0 - 6.05 / 8.75) * 1.5, t));
    assert!(close(f.sse, 2.7, t));
    assert!(close(f.residual_se, 1.35f64.sqrt(), t));
    assert!(close(f.covariance[1][1], 0.27, t));
    assert!(close(f.covariance[0][0], 0.945, t));
    assert!(close(f.covariance[0][1], -0.405, t) && close(f.covariance[1][0], -0.405, t));
    assert!(close(f.prediction_se(1.5), (1.35f64 / 4.0).sqrt(), t));
    assert!(f.pure_error.is_none());
}

#[test]
fn fit_errors_name_the_problem() {
    assert!(matches!(
        fit_polynomial(&[1.0, 2.0], &[1.0, 2.0], 2),
        Err(FitError::TooFewPoints {
            n: 2,
            needed: 3,
            ..
        })
    ));
    assert!(matches!(
        fit_polynomial(&[1.0, 2.0, 3.0], &[1.0, f64::NAN, 2.0], 1),
        Err(FitError::NonFinite {
            field: "y",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        fit_polynomial(&[1.0, 2.0], &[1.0], 1),
        Err(FitError::LengthMismatch { .. })
    ));
    // Three points but only two distinct x: a quadratic is not determined.
    let e = fit_polynomial(&[1.0, 1.0, 2.0], &[1.0, 1.1, 2.0], 2).unwrap_err();
    assert!(matches!(e, FitError::SingularDesign { .. }), "{e:?}");
    assert!(e.to_string().contains("distinct x values"), "{e}");
}

#[test]
fn pure_error_from_replicates() {
    // Groups {1, 1.2}, {2, 2.4}, {2.9, 3.1}: SS_pe = 0.02 + 0.08 + 0.02 = 0.12
    // on 3 dof → σ_pe = √0.04 = 0.2.
    let x = [1.0, 1.0, 2.0, 2.0, 3.0, 3.0];
    let y = [1.0, 1.2, 2.0, 2.4, 2.9, 3.1];
    let f = fit_polynomial(&x, &y, 1).unwrap();
    let pe = f.pure_error.clone().expect("replicated points");
    assert_eq!((pe.dof, pe.distinct_points, pe.lack_of_fit_dof), (3, 3, 1));
    assert!(close(pe.ss, 0.12, 1e-12) && close(pe.sigma, 0.2, 1e-12));
    // Lack of fit: SSE − SS_pe over 1 dof, against 0.04.
    let f_stat = (f.sse - 0.12) / 0.04;
    assert!(close(pe.lack_of_fit_f.unwrap(), f_stat, 1e-9));
    let p = pe.lack_of_fit_p.unwrap();
    assert!(p > 0.0 && p < 1.0);
    // Same via the free function on 2-D keys.
    let keys: Vec<[f64; 2]> = x.iter().map(|&v| [v, 0.0]).collect();
    assert_eq!(pure_error(&keys, &y, f.sse, f.dof).unwrap().dof, 3);
}

fn quad(b: [f64; 6], x: [f64; 2]) -> f64 {
    b[0] + b[1] * x[0] + b[2] * x[1] + b[3] * x[0] * x[0] + b[4] * x[1] * x[1] + b[5] * x[0] * x[1]
}

#[test]
fn surface_on_exact_quadratic_recovers_coefficients() {
    let b = [12.0, 20.0, -7.0, -5.0, 3.0, 4.0];
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let y: Vec<f64> = pts.iter().map(|&p| quad(b, p)).collect();
    let s = fit_surface2(&pts, &y).unwrap();
    for k in 0..6 {
        assert!(
            close(s.coeffs[k], b[k], 1e-9),
            "b{k}: {} vs {}",
            s.coeffs[k],
            b[k]
        );
    }
    assert!(close(s.r2, 1.0, 1e-12));
    assert!(
        s.r2_first_order < 1.0,
        "curvature must cost the plane some R²"
    );
    assert_eq!((s.n, s.dof, s.order), (9, 3, 2));
    let x = [0.5, 0.7];
    assert!(close(s.predict(x), quad(b, x), 1e-9));
    // ∂/∂x1 = b1 + 2 b11 x1 + b12 x2, ∂/∂x2 = b2 + 2 b22 x2 + b12 x1.
    let g = s.gradient(x);
    assert!(close(g[0], 20.0 - 10.0 * 0.5 + 4.0 * 0.7, 1e-9));
    assert!(close(g[1], -7.0 + 6.0 * 0.7 + 4.0 * 0.5, 1e-9));
    let a = std::f64::consts::SQRT_2 * 0.3;
    assert!(close(s.x_min[0], 0.6 - a, 1e-12) && close(s.x_max[1], 0.6 + a, 1e-12));
}

#[test]
fn plane_r2_matches_hand_computation() {
    // Corners x1 = 0.3 (y = 1.3, 1.3) and 0.9 (y = 1.9, 1.9), centre 0.6 (y = 2.0).
    // y does not depend on x2 and the design is symmetric, so b2 = 0 and
    // b1 = Σ(x1 − 0.6)(y − ȳ)/Σ(x1 − 0.6)² = (−0.78 + 1.14)/0.36 = 1;
    // ȳ = 1.68, b0 = 1.68 − 0.6 = 1.08. Fitted 1.38 / 1.98 / 1.68, residuals
    // −0.08 (×4) and +0.32 → SSE = 4·0.0064 + 0.1024 = 0.128;
    // SST = 2·0.38² + 2·0.22² + 0.32² = 0.488 → R² = 1 − 0.128/0.488.
    let pts = [[0.3, 0.3], [0.3, 0.9], [0.9, 0.3], [0.9, 0.9], [0.6, 0.6]];
    let y = [1.3, 1.3, 1.9, 1.9, 2.0];
    let s = fit_surface2_first_order(&pts, &y).unwrap();
    assert!(close(s.r2, 1.0 - 0.128 / 0.488, 1e-12), "{}", s.r2);
    assert!(close(s.coeffs[1], 1.0, 1e-12) && close(s.coeffs[2], 0.0, 1e-12));
    assert_eq!(&s.coeffs[3..], &[0.0, 0.0, 0.0]);
    assert_eq!(s.dof, 2);
}

#[test]
fn surface_needs_a_two_dimensional_design() {
    // Points along a line cannot separate x1 from x2.
    let pts: Vec<[f64; 2]> = (0..9).map(|i| [i as f64, 2.0 * i as f64]).collect();
    let y: Vec<f64> = (0..9).map(|i| i as f64).collect();
    assert!(matches!(
        fit_surface2(&pts, &y),
        Err(FitError::SingularDesign { .. })
    ));
    assert!(matches!(
        fit_surface2(&pts[..5], &y[..5]),
        Err(FitError::TooFewPoints { needed: 6, .. })
    ));
}

#[test]
fn ccd_matches_framework_points() {
    // docs/campaign.md, "Central composite design": (0.18,0.60) (0.30,0.30) (0.30,0.90) (0.60,0.18) (0.60,0.60)
    // (0.60,1.00) (0.90,0.30) (0.90,0.90) (1.00,0.60), where 1.00 is the
    // dissertation's print of 0.6 + 0.3·√2 = 1.024 → 1.02 at 2 decimals.
    let expected = [
        [0.18, 0.60],
        [0.30, 0.30],
        [0.30, 0.90],
        [0.60, 0.18],
        [0.60, 0.60],
        [0.60, 1.02],
        [0.90, 0.30],
        [0.90, 0.90],
        [1.02, 0.60],
    ];
    let got = central_composite([0.3, 0.3], [0.9, 0.9], Some(2));
    assert_eq!(got.len(), 9);
    for (g, e) in got.iter().zip(&expected) {
        assert!(
            close(g[0], e[0], 1e-12) && close(g[1], e[1], 1e-12),
            "{g:?} vs {e:?}"
        );
    }
    let raw = central_composite([0.3, 0.3], [0.9, 0.9], None);
    assert!(close(
        raw[0][0],
        0.6 - 0.3 * std::f64::consts::SQRT_2,
        1e-15
    ));
    assert!(close(
        raw[8][0],
        0.6 + 0.3 * std::f64::consts::SQRT_2,
        1e-15
    ));
}

#[test]
fn results_round_trip_through_json() {
    let f = fit_polynomial(&[0.0, 1.0, 2.0, 3.0], &[1.0, 3.0, 2.0, 5.0], 1).unwrap();
    let s = serde_json::to_string(&f).unwrap();
    let back: demflow_fit::PolyFit = serde_json::from_str(&s).unwrap();
    // serde_json's default float parser may be 1 ulp off the printed value,
    // so compare numbers to 1e-15 relative rather than bit for bit.
    assert_eq!((back.order, back.n, back.dof), (f.order, f.n, f.dof));
    for (a, b) in back
        .coeffs
        .iter()
        .zip(&f.coeffs)
        .chain(back.covariance[0].iter().zip(&f.covariance[0]))
    {
        assert!(close(*a, *b, 1e-15 * b.abs()), "{a} vs {b}");
    }
    assert!(close(back.r2, f.r2, 1e-15));
}
