//! Distribution functions needed for intervals and tests: normal, Student-t,
//! F and χ². Implemented here (≈150 lines) rather than adding a statistics
//! dependency for five functions.

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9; relative error < 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    #[allow(clippy::excessive_precision)] // published Lanczos coefficients, kept verbatim
    const C: [f64; 9] = [
        0.999_999_999_999_809_93,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_13,
        -176.615_029_162_140_59,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_571_6e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection keeps the series in its accurate range.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction for the incomplete beta (Numerical Recipes `betacf`).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// Regularized incomplete beta I_x(a, b).
pub fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    // Use the symmetry relation where the continued fraction converges fast.
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Student-t CDF with `nu` degrees of freedom.
pub fn t_cdf(t: f64, nu: f64) -> f64 {
    let tail = 0.5 * inc_beta(0.5 * nu, 0.5, nu / (nu + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// Student-t quantile: the t with P(T ≤ t) = p, by bisection on the CDF
/// (monotone, so bisection is robust; 200 halvings reach f64 resolution).
pub fn t_quantile(p: f64, nu: f64) -> f64 {
    if !nu.is_finite() || nu > 1e7 {
        return normal_quantile(p);
    }
    let (mut lo, mut hi) = (-1e3_f64, 1e3_f64);
    // Widen for very small dof (ν = 1 has quantile 12.7 at 97.5 %, 636 at 99.95 %).
    while t_cdf(hi, nu) < p && hi < 1e12 {
        lo = hi;
        hi *= 10.0;
    }
    while t_cdf(lo, nu) > p && lo > -1e12 {
        hi = lo;
        lo *= 10.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, nu) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * mid.abs().max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Survival function P(F > f) of the F(d1, d2) distribution.
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    inc_beta(0.5 * d2, 0.5 * d1, d2 / (d2 + d1 * f))
}

/// Quantile of F(2, d2): closed form, since P(F ≤ f) = 1 − (1 + 2f/d2)^(−d2/2).
pub fn f2_quantile(p: f64, d2: f64) -> f64 {
    0.5 * d2 * ((1.0 - p).powf(-2.0 / d2) - 1.0)
}

/// Quantile of χ² with 2 dof: −2 ln(1 − p).
pub fn chi2_2_quantile(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// Standard normal quantile (Acklam's rational approximation refined by
/// one Halley step with [`erfc`]; absolute error ~1e-12).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let plow = 0.024_25;
    let x = if p < plow {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - plow {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    // One Halley step on Φ(x) − p removes the ~1e-9 error of the rational fit.
    let e = 0.5 * erfc(-x / std::f64::consts::SQRT_2) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// Complementary error function: Taylor series of erf below 3 (terms
/// peak near 1e3, so ~13 significant digits survive the cancellation), and
/// the Laplace continued fraction above (which converges fast there).
pub fn erfc(x: f64) -> f64 {
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < 3.0 {
        // erf(x) = 2/√π Σ (−1)ⁿ x^(2n+1) / (n! (2n+1))
        let x2 = x * x;
        let mut term = x;
        let mut sum = x;
        for n in 1..200 {
            term *= -x2 / n as f64;
            let t = term / (2 * n + 1) as f64;
            sum += t;
            if t.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        return 1.0 - sum * 2.0 / std::f64::consts::PI.sqrt();
    }
    // erfc(x) = e^(−x²)/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …)))), evaluated bottom-up.
    let mut f = x;
    for k in (1..=60).rev() {
        f = x + (k as f64 * 0.5) / f;
    }
    (-x * x).exp() / (std::f64::consts::PI.sqrt() * f)
}

/// Coverage factor k of a difference D whose variance is `var_known` (known
/// exactly) plus `var_fit` (estimated with `nu` degrees of freedom), such
/// that |D| ≤ k·√(var_known + var_fit) holds with probability `p`, where the
/// estimated part is integrated over its posterior: the true fit variance
/// is var_fit·ν/W with W ~ χ²_ν (the same model the Monte Carlo draws from).
///
/// Why not Welch–Satterthwaite: with ν = 1 or 2 (a quadratic through 4 or 5
/// points) its effective-dof t quantile under-covers by up to 9 points when
/// the fit variance dominates; integrating over σ² reaches nominal coverage
/// (see the coverage tests). With `var_fit = 0` this is the normal quantile;
/// with `var_known = 0` it is exactly the Student-t quantile t_{(1+p)/2, ν}.
pub fn predictive_coverage_factor(var_known: f64, var_fit: f64, nu: f64, p: f64) -> f64 {
    let total = var_known + var_fit;
    if var_fit <= 0.0 || total <= 0.0 {
        return normal_quantile(0.5 + 0.5 * p);
    }
    // Trapezoid rule in u = ln W, where the integrand f_W(w)·w is smooth,
    // decays like w^(ν/2) as w → 0 and like e^(−w/2) as w → ∞. The grid
    // covers w from 1e-30 (where w^(ν/2) ≤ 1e-15 for ν ≥ 1) to far past the
    // bulk (ν + 60 + 20√ν); the trapezoid rule on a smooth, decaying
    // integrand converges geometrically, so 800 nodes give ~1e-12.
    let half = 0.5 * nu;
    let ln_norm = -half * 2f64.ln() - ln_gamma(half);
    let (u_lo, u_hi) = (1e-30f64.ln(), (nu + 60.0 + 20.0 * nu.sqrt()).ln());
    let m = 800;
    let du = (u_hi - u_lo) / m as f64;
    let mut weights = Vec::with_capacity(m + 1);
    let mut scale = Vec::with_capacity(m + 1);
    for i in 0..=m {
        let u = u_lo + du * i as f64;
        let w = u.exp();
        // f_W(w)·w = exp(ln_norm + (ν/2) ln w − w/2)
        let trap = if i == 0 || i == m { 0.5 } else { 1.0 };
        weights.push(trap * (ln_norm + half * u - 0.5 * w).exp());
        // √(true variance of D) for this W.
        scale.push((var_known + var_fit * nu / w).sqrt());
    }
    let norm: f64 = weights.iter().sum();
    let prob = |a: f64| {
        weights
            .iter()
            .zip(&scale)
            .map(|(wt, sd)| wt * (1.0 - erfc(a / (sd * std::f64::consts::SQRT_2))))
            .sum::<f64>()
            / norm
    };
    // P(|D| ≤ a) rises monotonically in a: bisect, bracketing by doubling.
    let sd0 = total.sqrt();
    let (mut lo, mut hi) = (0.0, 2.0 * sd0);
    while prob(hi) < p {
        lo = hi;
        hi *= 2.0;
        if hi > 1e12 * sd0 {
            break;
        }
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if prob(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi) / sd0
}

/// Regularized lower incomplete gamma P(a, x) for a > 0, x ≥ 0: the series
/// below x = a + 1, the continued fraction (modified Lentz) above it, each
/// where it converges fast (Numerical Recipes `gammp`); 1e-15 relative.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_front = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut del, mut sum) = (a, 1.0 / a, 1.0 / a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_front).exp().min(1.0)
    } else {
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (h.ln() + ln_front).exp()).max(0.0)
    }
}

/// χ² CDF with `nu` degrees of freedom: P(ν/2, x/2).
pub fn chi2_cdf(x: f64, nu: f64) -> f64 {
    gamma_p(0.5 * nu, 0.5 * x)
}

/// χ² quantile with `nu` degrees of freedom, by bisection on the monotone
/// CDF (bracket doubled from ν until it holds p; 200 halvings reach f64
/// resolution).
pub fn chi2_quantile(p: f64, nu: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, nu.max(1.0));
    while chi2_cdf(hi, nu) < p && hi < 1e12 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, nu) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * mid.max(1e-300) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Standard normal CDF.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Classic two-sided 95 % table values t_{0.975, ν}.
        for (nu, t) in [
            (1.0, 12.7062),
            (3.0, 3.18245),
            (6.0, 2.44691),
            (30.0, 2.04227),
        ] {
            let q = t_quantile(0.975, nu);
            assert!((q - t).abs() < 1e-4, "ν={nu}: {q} vs {t}");
        }
    }

    #[test]
    fn normal_quantile_matches_table() {
        assert!((normal_quantile(0.975) - 1.959_963_985).abs() < 1e-7);
        assert!((normal_quantile(0.5)).abs() < 1e-9);
        assert!((normal_quantile(0.001) + 3.090_232_306).abs() < 1e-6);
    }

    #[test]
    fn predictive_factor_limits() {
        // Fit variance only: exactly Student t.
        for nu in [1.0, 2.0, 5.0] {
            let k = predictive_coverage_factor(0.0, 1.0, nu, 0.95);
            let t = t_quantile(0.975, nu);
            assert!((k - t).abs() < 1e-6 * t, "ν={nu}: {k} vs {t}");
        }
        // Known variance only: normal.
        assert!((predictive_coverage_factor(1.0, 0.0, 3.0, 0.95) - 1.959_964).abs() < 1e-5);
        // Mixed: between the two.
        let k = predictive_coverage_factor(1.0, 1.0, 3.0, 0.95);
        assert!(k > 1.96 && k < t_quantile(0.975, 3.0));
    }

    #[test]
    fn chi2_matches_tables() {
        // χ²_{0.975, ν} and χ²_{0.025, ν} table values; ν = 2 has the closed form.
        for (p, nu, q) in [
            (0.975, 1.0, 5.02389),
            (0.975, 3.0, 9.34840),
            (0.975, 10.0, 20.4832),
            (0.025, 3.0, 0.215795),
            (0.025, 10.0, 3.24697),
        ] {
            let got = chi2_quantile(p, nu);
            assert!((got - q).abs() < 1e-4 * q, "p={p} ν={nu}: {got} vs {q}");
        }
        assert!((chi2_quantile(0.95, 2.0) - chi2_2_quantile(0.95)).abs() < 1e-10);
    }

    #[test]
    fn f_distribution_matches_tables() {
        // F_{0.95}(2, 3) = 9.5521 (table); closed form and incomplete beta agree.
        let q = f2_quantile(0.95, 3.0);
        assert!((q - 9.5521).abs() < 1e-3, "{q}");
        assert!((f_sf(q, 2.0, 3.0) - 0.05).abs() < 1e-9);
        // F_{0.95}(3, 10) = 3.7083 (table).
        assert!((f_sf(3.7083, 3.0, 10.0) - 0.05).abs() < 1e-4);
    }
}
