//! Issue 8: uncertainty of calibrated values, checked by coverage.
//!
//! Coverage tests repeat a synthetic calibration R = 1000 times with a fixed
//! seed: known true response functions, Gaussian simulation noise of known
//! σ at every design point, a lab target drawn around the true response at
//! the true parameter. A correct 95 % interval contains the true parameter
//! in a fraction p̂ of the replications with E[p̂] = 0.95 and binomial
//! sd √(0.95·0.05/R): 1.09 % at R = 400, 0.69 % at R = 1000. At 400 the band
//! 92–98 % is only ±2.75 sd, so a correct method still fails it for ~0.6 %
//! of seeds (one of our seeds gave 92.0 % for an interval whose coverage is
//! 95.0 ± 0.2 % over 8000 replications); at 1000 it is ±4.3 sd (a correct
//! method fails for ~1e-5 of seeds), while a method with true coverage 90 %
//! or 99 % still fails it almost surely. Each replication costs well under
//! a millisecond, so R = 1000 keeps every test under a second or two.

use demflow_fit::uncertainty::{
    MonteCarloOptions, PairLabels, PairOptions, ReadingErrorConvention, combine_lab_uncertainty,
    compare_orders_1d, interval_1d, order_sensitivity_warning, pair_identifiability,
    pair_monte_carlo, standard_error_of_mean,
};
use demflow_fit::{
    FitError, central_composite, fit_polynomial, fit_surface2, fit_surface2_first_order,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const REPLICATIONS: usize = 1000;

fn in_band(hits: usize) -> bool {
    let p = hits as f64 / REPLICATIONS as f64;
    (0.92..=0.98).contains(&p)
}

/// Pair Monte Carlo options with `draws` draws from `seed`, generic labels.
fn pair_opts(draws: usize, seed: u64) -> PairOptions {
    PairOptions {
        mc: MonteCarloOptions { draws, seed },
        labels: PairLabels::default(),
    }
}

#[test]
fn lab_uncertainty_combination() {
    // ±1° as a uniform half-width is 1/√3 = 0.577°; with a SEM of 0.5°:
    // √(0.25 + 1/3) = 0.7638.
    assert!(
        (combine_lab_uncertainty(0.5, 1.0, ReadingErrorConvention::default())
            - (0.25f64 + 1.0 / 3.0).sqrt())
        .abs()
            < 1e-12
    );
    assert!(
        (combine_lab_uncertainty(0.0, 1.0, ReadingErrorConvention::default()) - 1.0 / 3f64.sqrt())
            .abs()
            < 1e-12
    );
    assert!(
        (combine_lab_uncertainty(0.3, 0.0, ReadingErrorConvention::default()) - 0.3).abs() < 1e-15
    );
    let std = combine_lab_uncertainty(0.3, 0.4, ReadingErrorConvention::StandardUncertainty);
    assert!((std - 0.5).abs() < 1e-12);
    // s of [1, 2, 3] is 1 → SEM 1/√3.
    assert!((standard_error_of_mean(&[1.0, 2.0, 3.0]).unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-12);
    assert!(standard_error_of_mean(&[1.0]).is_none());
}

/// A stage-4-like design: 7 points, first-order fit, 5 residual dof.
const X7: [f64; 7] = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0];
fn true_line(x: f64) -> f64 {
    20.0 + 0.5 * x
}

#[test]
fn delta_method_and_interval_match_hand_computation() {
    // Exact line with known residual noise pattern so σ̂ is fixed: the delta
    // method is σ_x = √(σ_t² + se(x)²)/|slope| by definition.
    let y = [20.3, 22.2, 25.1, 27.6, 29.8, 32.7, 34.9];
    let fit = fit_polynomial(&X7, &y, 1).unwrap();
    let iv = interval_1d(&fit, 28.0, 0.5, 0.0, 30.0, MonteCarloOptions::default()).unwrap();
    let se = fit.prediction_se(iv.value);
    let expected = (0.25 + se * se).sqrt() / fit.coeffs[1].abs();
    assert!((iv.sigma - expected).abs() < 1e-12);
    assert!((fit.predict(iv.value) - 28.0).abs() < 1e-9);
    // The interval edges satisfy |f(x) − t| = k √(σ_t² + se(x)²).
    for edge in [iv.lo95, iv.hi95] {
        let s = fit.prediction_se(edge);
        let lhs = (fit.predict(edge) - 28.0).abs();
        assert!((lhs - iv.coverage_factor * (0.25 + s * s).sqrt()).abs() < 1e-9);
    }
    assert!(iv.lo95 < iv.value && iv.value < iv.hi95 && !iv.clipped);
    // k lies between the normal 1.96 and Student t_{0.975,5} = 2.571.
    assert!(iv.coverage_factor > 1.96 && iv.coverage_factor < 2.5706);
    // The MC check agrees with the delta method for a line (no curvature;
    // the σ draw widens it slightly: E[ν/χ²_ν] = ν/(ν−2) = 5/3 on the fit part).
    assert!(
        iv.mc_sigma > 0.9 * iv.sigma && iv.mc_sigma < 1.5 * iv.sigma,
        "{} vs {}",
        iv.mc_sigma,
        iv.sigma
    );
    assert_eq!(iv.mc_failed, 0);
    // Deterministic: same seed, same numbers.
    assert_eq!(
        iv,
        interval_1d(&fit, 28.0, 0.5, 0.0, 30.0, MonteCarloOptions::default()).unwrap()
    );
}

#[test]
fn interval_near_edge_is_clipped_and_flagged() {
    let y: Vec<f64> = X7
        .iter()
        .map(|&x| true_line(x) + if x as i32 % 10 == 0 { 0.4 } else { -0.4 })
        .collect();
    let fit = fit_polynomial(&X7, &y, 1).unwrap();
    // Target just inside the top of the response range, with σ_t = 1°
    // (2 units of x): the interval must reach past 30.
    let iv = interval_1d(
        &fit,
        fit.predict(29.0),
        1.0,
        0.0,
        30.0,
        MonteCarloOptions::default(),
    )
    .unwrap();
    assert!(iv.near_edge && iv.clipped_hi && !iv.clipped_lo && iv.hi95 == 30.0);
    assert!(iv.mc_failed > 0, "some draws must fall outside the design");
    assert!(
        iv.warnings.iter().any(|w| w.contains("widen the design")),
        "{:?}",
        iv.warnings
    );
    assert!(
        iv.warnings.iter().any(|w| w.contains("no solution inside")),
        "{:?}",
        iv.warnings
    );
}

#[test]
fn interval_refuses_a_fit_without_residual_dof() {
    let fit = fit_polynomial(&[0.0, 1.0, 2.0], &[1.0, 2.0, 5.0], 2).unwrap();
    assert!(matches!(
        interval_1d(&fit, 2.0, 0.1, 0.0, 2.0, MonteCarloOptions::default()),
        Err(FitError::NoResidualDof { .. })
    ));
    assert!(matches!(
        interval_1d(
            &fit_polynomial(&X7, &X7, 1).unwrap(),
            2.0,
            -1.0,
            0.0,
            30.0,
            MonteCarloOptions::default()
        ),
        Err(FitError::InvalidArgument { .. })
    ));
}

/// 1-D coverage for a stage with small residual dof; also a negative
/// control (an interval that ignores the fit's uncertainty) that must fall
/// well short, which shows the test can fail.
fn coverage_1d(
    x: &[f64],
    order: usize,
    truth: impl Fn(f64) -> f64,
    x_true: f64,
    sim_sigma: f64,
    lab_sigma: f64,
    seed: u64,
) -> (usize, usize, usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sim = Normal::new(0.0, sim_sigma).unwrap();
    let lab = Normal::new(0.0, lab_sigma).unwrap();
    let (lo, hi) = (x[0], x[x.len() - 1]);
    let (mut hits, mut mc_hits, mut naive_hits, mut errors) = (0, 0, 0, 0);
    for r in 0..REPLICATIONS {
        let y: Vec<f64> = x.iter().map(|&v| truth(v) + sim.sample(&mut rng)).collect();
        let target = truth(x_true) + lab.sample(&mut rng);
        let fit = fit_polynomial(x, &y, order).unwrap();
        let opts = MonteCarloOptions {
            draws: 400,
            seed: r as u64,
        };
        match interval_1d(&fit, target, lab_sigma, lo, hi, opts) {
            Ok(iv) => {
                hits += usize::from(iv.lo95 <= x_true && x_true <= iv.hi95);
                mc_hits += usize::from(iv.mc_lo95 <= x_true && x_true <= iv.mc_hi95);
                let half = 1.96 * lab_sigma / iv.solution.slope.abs();
                naive_hits += usize::from((iv.value - x_true).abs() <= half);
            }
            // Target outside the drawn fit's range: no interval, a miss.
            Err(_) => errors += 1,
        }
    }
    (hits, mc_hits, naive_hits, errors)
}

#[test]
fn coverage_1d_first_order_stage() {
    // σ_sim = 1.5 at 7 points vs σ_t = 0.5: the fit's uncertainty at the
    // solution (~0.6) exceeds the target's, so ignoring it must under-cover.
    let (hits, mc_hits, naive, errors) = coverage_1d(&X7, 1, true_line, 17.0, 1.5, 0.5, 81);
    eprintln!(
        "1-D order 1: set {hits}, MC {mc_hits}, naive {naive}, errors {errors} of {REPLICATIONS}"
    );
    assert!(
        in_band(hits),
        "consistent-set coverage {hits}/{REPLICATIONS}"
    );
    assert!(
        in_band(mc_hits),
        "Monte Carlo coverage {mc_hits}/{REPLICATIONS}"
    );
    assert!(
        (naive as f64) < 0.88 * REPLICATIONS as f64,
        "negative control covered {naive}"
    );
}

#[test]
fn coverage_1d_second_order_stage() {
    // Stage-1-like: wall friction angle vs μ_pw,s, 5 points (one more than
    // the dissertation's 4 so the quadratic keeps 2 residual dof), φ = 8 +
    // 40 μ − 18 μ², monotone on [0.2, 0.9] (φ' = 40 − 36 μ > 7).
    let x = [0.2, 0.4, 0.55, 0.7, 0.9];
    let truth = |m: f64| 8.0 + 40.0 * m - 18.0 * m * m;
    let (hits, mc_hits, _, errors) = coverage_1d(&x, 2, truth, 0.5, 0.4, 0.5, 82);
    eprintln!("1-D order 2: set {hits}, MC {mc_hits}, errors {errors} of {REPLICATIONS}");
    assert!(
        in_band(hits),
        "consistent-set coverage {hits}/{REPLICATIONS}"
    );
    assert!(
        in_band(mc_hits),
        "Monte Carlo coverage {mc_hits}/{REPLICATIONS}"
    );
}

#[test]
fn coverage_1d_dissertation_stage_1_design() {
    // The dissertation's stage 1: μ_pw,s ∈ {0.2, 0.4, 0.6, 0.9}, quadratic,
    // 1 residual dof. Wall-friction target 23.7° from two experiments
    // (23.5°, 23.8°: SEM 0.15°); simulation scatter 0.5° dominates.
    let x = [0.2, 0.4, 0.6, 0.9];
    let truth = |m: f64| 8.0 + 40.0 * m - 18.0 * m * m;
    let (hits, mc_hits, _, errors) = coverage_1d(&x, 2, truth, 0.5, 0.5, 0.15, 83);
    eprintln!("1-D stage 1 (ν = 1): set {hits}, MC {mc_hits}, errors {errors} of {REPLICATIONS}");
    assert!(
        in_band(hits),
        "consistent-set coverage {hits}/{REPLICATIONS}"
    );
    assert!(
        in_band(mc_hits),
        "Monte Carlo coverage {mc_hits}/{REPLICATIONS}"
    );
}

fn quad(b: [f64; 6], x: [f64; 2]) -> f64 {
    b[0] + b[1] * x[0] + b[2] * x[1] + b[3] * x[0] * x[0] + b[4] * x[1] * x[1] + b[5] * x[0] * x[1]
}

const LO: [f64; 2] = [0.18, 0.18];
const HI: [f64; 2] = [1.02, 1.02];

/// Published-like shallow pair: full pipe 36° and split pipe 21° at the
/// truth, "10 % on μ_pp,s moves the angle only ~2.5°" (∂φ/∂μ_pp,s ≈ 40 per
/// unit at μ ≈ 0.6). Gradients at the truth (40.5, 17.4) and (31.6, 20.4):
/// 23.3° and 32.9° from the x1 axis, contours 9.6° apart.
const SHALLOW1: [f64; 6] = [0.0, 46.0, 20.0, -5.0, -2.0, 0.0];
const SHALLOW2: [f64; 6] = [-11.7, 36.0, 23.0, -4.0, -2.0, 0.0];
/// Well-conditioned pair with the same first response and a second one of
/// similar sensitivity that depends mainly on x2: gradient (5, 37.5), 59°
/// from the first. Linearised, 1° on the targets moves x1 by
/// √(37.5² + 17.4²)/det = 0.029 here against √(20.4² + 17.4²)/det = 0.104
/// in the shallow pair (det = 1432 and 257): a ratio of ~3.6.
const WELL1: [f64; 6] = SHALLOW1;
const WELL2: [f64; 6] = [-6.0, 5.0, 44.0, 0.0, -5.0, 0.0];
const X_TRUE: [f64; 2] = [0.55, 0.65];

fn noisy_surface(
    b: [f64; 6],
    pts: &[[f64; 2]],
    sim: &Normal<f64>,
    rng: &mut ChaCha8Rng,
) -> demflow_fit::Surface2 {
    let y: Vec<f64> = pts.iter().map(|&p| quad(b, p) + sim.sample(rng)).collect();
    fit_surface2(pts, &y).unwrap()
}

#[test]
fn coverage_pair_well_conditioned() {
    // 9-point CCD per response (3 residual dof each), σ_sim = 0.4°, lab σ = 0.6°.
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let mut rng = ChaCha8Rng::seed_from_u64(2018);
    let sim = Normal::new(0.0, 0.4).unwrap();
    let lab = Normal::new(0.0, 0.6).unwrap();
    let (mut hits, mut failed_draws, mut errors) = (0, 0, 0);
    for r in 0..REPLICATIONS {
        let s1 = noisy_surface(WELL1, &pts, &sim, &mut rng);
        let s2 = noisy_surface(WELL2, &pts, &sim, &mut rng);
        let t1 = quad(WELL1, X_TRUE) + lab.sample(&mut rng);
        let t2 = quad(WELL2, X_TRUE) + lab.sample(&mut rng);
        match pair_monte_carlo(
            &s1,
            t1,
            0.6,
            &s2,
            t2,
            0.6,
            LO,
            HI,
            &pair_opts(400, r as u64),
        ) {
            Ok(u) => {
                failed_draws += u.failed_draws;
                let e = &u.region95;
                let c = u.covariance;
                let det = c[0][0] * c[1][1] - c[0][1] * c[0][1];
                let (du, dv) = (X_TRUE[0] - e.centre[0], X_TRUE[1] - e.centre[1]);
                let d2 = (c[1][1] * du * du - 2.0 * c[0][1] * du * dv + c[0][0] * dv * dv) / det;
                hits += usize::from(d2 <= e.mahalanobis_radius * e.mahalanobis_radius);
            }
            Err(_) => errors += 1,
        }
    }
    eprintln!("pair: covered {hits}, nominal-solve errors {errors}, failed draws {failed_draws}");
    assert!(in_band(hits), "pair coverage {hits}/{REPLICATIONS}");
}

#[test]
fn shallow_pair_fires_warning_and_is_less_certain() {
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    // σ_sim = 0.3°: small enough that the fitted geometry stays close to
    // the true one (the contour angle of one noisy realisation moves by a
    // few degrees), the same for both pairs.
    let sim = Normal::new(0.0, 0.3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(36);
    let (w1, w2) = (
        noisy_surface(WELL1, &pts, &sim, &mut rng),
        noisy_surface(WELL2, &pts, &sim, &mut rng),
    );
    let (h1, h2) = (
        noisy_surface(SHALLOW1, &pts, &sim, &mut rng),
        noisy_surface(SHALLOW2, &pts, &sim, &mut rng),
    );
    let labels = PairLabels {
        x: ["mu_pp_s".into(), "mu_pp_r".into()],
        responses: ["full-pipe angle".into(), "split-pipe angle".into()],
        unit: "°".into(),
    };
    let sigma = combine_lab_uncertainty(0.0, 1.0, ReadingErrorConvention::default());
    let well = pair_monte_carlo(
        &w1,
        quad(WELL1, X_TRUE),
        sigma,
        &w2,
        quad(WELL2, X_TRUE),
        sigma,
        LO,
        HI,
        &PairOptions {
            mc: MonteCarloOptions {
                draws: 2000,
                seed: 1,
            },
            labels: labels.clone(),
        },
    )
    .unwrap();
    let shallow = pair_monte_carlo(
        &h1,
        quad(SHALLOW1, X_TRUE),
        sigma,
        &h2,
        quad(SHALLOW2, X_TRUE),
        sigma,
        LO,
        HI,
        &PairOptions {
            mc: MonteCarloOptions {
                draws: 2000,
                seed: 1,
            },
            labels: labels.clone(),
        },
    )
    .unwrap();
    eprintln!(
        "well: angle {:.1}°, std {:?}; shallow: angle {:.1}°, std {:?}",
        well.identifiability.contour_angle_deg,
        well.std,
        shallow.identifiability.contour_angle_deg,
        shallow.std
    );
    assert!(well.identifiability.contour_angle_deg > 45.0);
    assert!(shallow.identifiability.contour_angle_deg < 20.0);
    // Linearised ratio 3.6 (see the constants); the fit noise adds the same
    // order of spread to both, so demand at least 2.
    assert!(
        shallow.std[0] > 2.0 * well.std[0],
        "shallow {:?} vs well {:?}",
        shallow.std,
        well.std
    );
    assert!(
        shallow
            .warnings
            .iter()
            .any(|w| w.contains("barely pin (mu_pp_s, mu_pp_r) down")
                && w.contains("full-pipe angle")),
        "{:#?}",
        shallow.warnings
    );
    assert!(
        !well.warnings.iter().any(|w| w.contains("contours cross")),
        "{:#?}",
        well.warnings
    );
    // Failed draws are counted, and the count is consistent with the total.
    assert!(shallow.failed_draws < shallow.draws);
}

#[test]
fn identifiability_of_known_planes() {
    // s1 = x1 + x2, s2 = x1 + 0.8 x2 + 0.1 x1: gradients (1, 1) and (1.1, 0.8).
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let y1: Vec<f64> = pts.iter().map(|p| p[0] + p[1]).collect();
    let y2: Vec<f64> = pts.iter().map(|p| 1.1 * p[0] + 0.8 * p[1]).collect();
    let s1 = fit_surface2_first_order(&pts, &y1).unwrap();
    let s2 = fit_surface2_first_order(&pts, &y2).unwrap();
    let id = pair_identifiability(&s1, &s2, [0.6, 0.6], 0.01, 0.01, &PairLabels::default());
    // Angle: atan2(1,1) = 45°, atan2(0.8, 1.1) = 36.03° → 8.97°.
    let expected = 45.0 - 0.8f64.atan2(1.1).to_degrees();
    assert!(
        (id.contour_angle_deg - expected).abs() < 1e-6,
        "{}",
        id.contour_angle_deg
    );
    // J⁻¹ of [[1, 1], [1.1, 0.8]]: det = −0.3 → [[−8/3, 10/3], [11/3, −10/3]].
    let s = id.sensitivities;
    assert!((s[0][0] + 0.8 / 0.3).abs() < 1e-9 && (s[0][1] - 1.0 / 0.3).abs() < 1e-9);
    assert!((s[1][0] - 1.1 / 0.3).abs() < 1e-9 && (s[1][1] + 1.0 / 0.3).abs() < 1e-9);
    assert!(
        id.warnings
            .iter()
            .any(|w| w.contains("contours cross at 9.0°")),
        "{:?}",
        id.warnings
    );
    // Normalised condition of rows at angle θ is cot(θ/2).
    let cot = 1.0 / (expected.to_radians() / 2.0).tan();
    assert!((id.normalized_condition - cot).abs() < 1e-6 * cot);
}

#[test]
fn order_sensitivity() {
    assert!(order_sensitivity_warning("mu_pw_s", 0.50, 0.47, 0.02).is_some());
    assert!(order_sensitivity_warning("mu_pw_s", 0.50, 0.49, 0.02).is_none());
    let opts = MonteCarloOptions {
        draws: 500,
        seed: 3,
    };
    // Strongly curved truth φ = 8 + 40 μ − 25 μ² with small noise: the line
    // through it misplaces the target by far more than the quadratic's σ.
    let x = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
    let wiggle = [0.05, -0.05, 0.03, -0.02, 0.0, 0.04, -0.03, -0.02];
    let curved: Vec<f64> = x
        .iter()
        .zip(&wiggle)
        .map(|(m, w)| 8.0 + 40.0 * m - 25.0 * m * m + w)
        .collect();
    let c = compare_orders_1d("mu_pw_s", &x, &curved, 20.0, 0.1, 0.2, 0.9, opts).unwrap();
    assert!(
        c.warning.as_deref().is_some_and(|w| w.contains("mu_pw_s")),
        "{:?}",
        c.warning
    );
    // A straight truth: both orders agree within the uncertainty.
    let straight: Vec<f64> = x
        .iter()
        .zip(&wiggle)
        .map(|(m, w)| 8.0 + 20.0 * m + w)
        .collect();
    let c = compare_orders_1d("mu_pw_s", &x, &straight, 18.0, 0.1, 0.2, 0.9, opts).unwrap();
    assert!(c.warning.is_none(), "{:?}", c.warning);
    assert!(c.first_interval.is_ok() && matches!(c.second_interval, Some(Ok(_))));
}

#[test]
fn pair_errors() {
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let y: Vec<f64> = pts.iter().map(|p| p[0] + p[1]).collect();
    let exact = fit_surface2(&pts[..6], &y[..6]);
    // Six points and six coefficients: no residual dof, uncertainty unknown.
    if let Ok(s) = exact {
        assert!(matches!(
            pair_monte_carlo(&s, 1.0, 0.1, &s, 1.0, 0.1, LO, HI, &pair_opts(100, 0)),
            Err(FitError::NoResidualDof { .. })
        ));
    }
}

#[test]
fn pair_monte_carlo_is_deterministic_and_reports_geometry() {
    let pts = central_composite([0.3, 0.3], [0.9, 0.9], None);
    let sim = Normal::new(0.0, 0.3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let s1 = noisy_surface(WELL1, &pts, &sim, &mut rng);
    let s2 = noisy_surface(WELL2, &pts, &sim, &mut rng);
    let (t1, t2) = (quad(WELL1, X_TRUE), quad(WELL2, X_TRUE));
    let a = pair_monte_carlo(&s1, t1, 0.5, &s2, t2, 0.5, LO, HI, &pair_opts(500, 11)).unwrap();
    let b = pair_monte_carlo(&s1, t1, 0.5, &s2, t2, 0.5, LO, HI, &pair_opts(500, 11)).unwrap();
    assert_eq!(a, b, "same seed, same result");
    let c = pair_monte_carlo(&s1, t1, 0.5, &s2, t2, 0.5, LO, HI, &pair_opts(500, 12)).unwrap();
    assert_ne!(a.mean, c.mean, "another seed draws other numbers");
    // Internal consistency of the reported statistics.
    assert!((a.std[0] - a.covariance[0][0].sqrt()).abs() < 1e-15);
    assert!((a.correlation - a.covariance[0][1] / (a.std[0] * a.std[1])).abs() < 1e-12);
    assert!(a.region95.semi_axes[0] >= a.region95.semi_axes[1]);
    assert_eq!(a.region95.centre, a.nominal.x);
    assert!(a.lo95[0] < a.nominal.x[0] && a.nominal.x[0] < a.hi95[0]);
    // The MC spread agrees in size with the linearised target-only spread
    // plus the fit's share: at least the former, and not wildly more.
    let lin = a.identifiability.linearized_std;
    assert!(
        a.std[0] > 0.9 * lin[0] && a.std[0] < 4.0 * lin[0],
        "{:?} vs {:?}",
        a.std,
        lin
    );
}

#[test]
fn lack_of_fit_from_replicates_is_warned() {
    // A parabola sampled in duplicate and fitted by a line: the replicates
    // agree to ±0.05 while the line misses by ~1, so lack of fit is plain.
    let x = [0.0, 0.0, 10.0, 10.0, 20.0, 20.0, 30.0, 30.0];
    let y: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            20.0 + 0.5 * v - 0.01 * (v - 15.0) * (v - 15.0) + if i % 2 == 0 { 0.05 } else { -0.05 }
        })
        .collect();
    let fit = fit_polynomial(&x, &y, 1).unwrap();
    let pe = fit.pure_error.as_ref().unwrap();
    assert!(pe.lack_of_fit_p.unwrap() < 0.01, "{pe:?}");
    let iv = interval_1d(&fit, 28.0, 0.3, 0.0, 30.0, MonteCarloOptions::default()).unwrap();
    assert!(
        iv.warnings.iter().any(|w| w.contains("lack of fit")),
        "{:?}",
        iv.warnings
    );
}
