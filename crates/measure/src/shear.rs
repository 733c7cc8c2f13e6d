//! Jenike wall shear (rig 2): steady-window stresses per normal load and the
//! wall friction angle from the τ–σ line over the loads.

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_series_finite, check_setting_positive};

/// One recorded sample of a wall shear run, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShearSample {
    /// Liner displacement since the start of shearing \[m\] (sign ignored:
    /// the window is a distance travelled).
    pub displacement: f64,
    /// Normal force on the liner \[N\] (sign ignored).
    pub normal_force: f64,
    /// Shear (horizontal) force on the liner \[N\] (sign ignored).
    pub shear_force: f64,
}

/// Displacement window over which the shear is steady, [from, to] \[m\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShearWindow {
    /// Start of the steady window \[m\].
    pub from: f64,
    /// End of the steady window \[m\].
    pub to: f64,
}

impl Default for ShearWindow {
    /// 3–4 mm of displacement, the dissertation's steady window.
    fn default() -> Self {
        ShearWindow {
            from: 0.003,
            to: 0.004,
        }
    }
}

/// Cross-section of a shear ring of internal diameter `diameter` \[m²\].
pub fn ring_area(diameter: f64) -> f64 {
    std::f64::consts::PI * diameter * diameter / 4.0
}

/// Mean stresses of one normal load over the steady window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadStress {
    /// Mean normal stress σ = mean |normal force| / ring area \[Pa\]. It
    /// exceeds the applied stress by the sample's weight, as in the lab.
    pub normal_stress: f64,
    /// Mean shear stress τ = mean |shear force| / ring area \[Pa\].
    pub shear_stress: f64,
    /// Mean |normal force| in the window \[N\].
    pub normal_force: f64,
    /// Mean |shear force| in the window \[N\].
    pub shear_force: f64,
    /// Standard deviation of the shear stress in the window \[Pa\] (how steady
    /// the "steady" shear was).
    pub shear_stress_std: f64,
    /// Samples in the window.
    pub n_samples: usize,
    /// The window used.
    pub window: ShearWindow,
}

/// Wall friction from several normal loads: τ = a + b σ, φ_w = atan(b).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WallFriction {
    /// Angle of wall friction φ_w = atan(b) \[deg\].
    pub angle_deg: f64,
    /// Slope b of the τ–σ line (the wall yield locus) [-].
    pub slope: f64,
    /// Intercept a (wall adhesion) \[Pa\].
    pub intercept: f64,
    /// R² of the τ–σ line.
    pub r2: f64,
    /// The per-load stresses the line was fitted to, in input order.
    pub loads: Vec<LoadStress>,
}

/// Mean stresses over the steady window of one load's series.
///
/// Samples are selected by displacement, so a series need not be sorted or
/// uniformly sampled; displacements and forces are taken as magnitudes
/// because the engines' sign conventions for the liner differ.
pub fn steady_stress(
    series: &[ShearSample],
    ring_area: f64,
    window: ShearWindow,
) -> Result<LoadStress, MeasureError> {
    const WHAT: &str = "wall shear steady window";
    check_setting_positive(WHAT, "ring_area", ring_area)?;
    if !(window.from.is_finite() && window.to.is_finite() && window.to > window.from) {
        return Err(MeasureError::InvalidSetting {
            what: WHAT,
            name: "window.to",
            value: window.to,
            expected: "finite and greater than window.from [m]",
        });
    }
    check_series_finite(
        WHAT,
        series,
        |s| [s.displacement, s.normal_force, s.shear_force],
        "finite displacement [m] and forces [N]",
    )?;
    let inside: Vec<&ShearSample> = series
        .iter()
        .filter(|s| s.displacement.abs() >= window.from && s.displacement.abs() <= window.to)
        .collect();
    // Two samples are the least that give a mean and a spread; fewer means
    // the run stopped before the window or recorded too rarely.
    if inside.len() < 2 {
        let reached = series
            .iter()
            .map(|s| s.displacement)
            .fold(f64::NEG_INFINITY, f64::max);
        return Err(MeasureError::TooFewPoints {
            what: WHAT,
            got: inside.len(),
            need: 2,
            unit: "samples between window.from and window.to",
            hint: if reached < window.to {
                "the run stopped before the end of the window: shear further (or lower window.to)"
            } else {
                "record samples more often during shearing"
            },
        });
    }
    let n = inside.len() as f64;
    let normal_force = inside.iter().map(|s| s.normal_force.abs()).sum::<f64>() / n;
    let shear_force = inside.iter().map(|s| s.shear_force.abs()).sum::<f64>() / n;
    let shear_stress = shear_force / ring_area;
    let var = inside
        .iter()
        .map(|s| (s.shear_force.abs() / ring_area - shear_stress).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    Ok(LoadStress {
        normal_stress: normal_force / ring_area,
        shear_stress,
        normal_force,
        shear_force,
        shear_stress_std: var.sqrt(),
        n_samples: inside.len(),
        window,
    })
}

/// Fit τ = a + b σ to per-load stresses; φ_w = atan(b).
pub fn wall_friction_from_stresses(loads: Vec<LoadStress>) -> Result<WallFriction, MeasureError> {
    const WHAT: &str = "wall friction angle";
    if loads.len() < 2 {
        return Err(MeasureError::TooFewPoints {
            what: WHAT,
            got: loads.len(),
            need: 2,
            unit: "normal loads",
            hint: "a wall yield locus needs at least two normal loads (the rig uses four)",
        });
    }
    let sigma: Vec<f64> = loads.iter().map(|l| l.normal_stress).collect();
    let tau: Vec<f64> = loads.iter().map(|l| l.shear_stress).collect();
    let fit = demflow_fit::fit_polynomial(&sigma, &tau, 1)
        .map_err(|source| MeasureError::Fit { what: WHAT, source })?;
    let slope = fit.coeffs[1];
    Ok(WallFriction {
        angle_deg: slope.atan().to_degrees(),
        slope,
        intercept: fit.coeffs[0],
        r2: fit.r2,
        loads,
    })
}

/// Wall friction angle from one recorded series per normal load: the steady
/// window means of each ([`steady_stress`]), then the τ–σ line.
pub fn wall_friction<S: AsRef<[ShearSample]>>(
    series_per_load: &[S],
    ring_area: f64,
    window: ShearWindow,
) -> Result<WallFriction, MeasureError> {
    let loads = series_per_load
        .iter()
        .map(|s| steady_stress(s.as_ref(), ring_area, window))
        .collect::<Result<Vec<_>, _>>()?;
    wall_friction_from_stresses(loads)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic shear history for one load: shear force rises over the
    /// first 2 mm (elastic build-up), then holds at μ·N + adhesion·A with a
    /// periodic stick-slip ripple of zero mean over each 0.5 mm, sampled every
    /// 0.01 mm; the normal force carries the sample weight on top of the load.
    fn history(load: f64, weight: f64, mu: f64, adhesion: f64, area: f64) -> Vec<ShearSample> {
        let n = load + weight;
        let steady = mu * n + adhesion * area;
        (0..=600)
            .map(|i| {
                // Division, not i·1e-5: 300/1e5 and 400/1e5 round to exactly the
                // literals 0.003 and 0.004, so both window ends are sampled.
                let d = i as f64 / 1e5;
                let ramp = (d / 0.002).min(1.0);
                let ripple = 0.05 * steady * (2.0 * std::f64::consts::PI * d / 0.0005).sin();
                ShearSample {
                    displacement: d,
                    normal_force: -n, // engine reports the force on the liner pointing down
                    shear_force: steady * ramp + ripple * ramp,
                }
            })
            .collect()
    }

    #[test]
    fn known_stress_history_gives_known_wall_friction_angle() {
        let area = ring_area(0.095);
        let phi_true: f64 = 23.7;
        let mu = phi_true.to_radians().tan();
        let adhesion = 150.0; // Pa
        let weight = 0.9; // N, the sample's weight above the shear plane
        let loads = [14.72, 34.34, 53.96, 73.58];
        let series: Vec<_> = loads
            .iter()
            .map(|&l| history(l, weight, mu, adhesion, area))
            .collect();
        let wf = wall_friction(&series, area, ShearWindow::default()).unwrap();
        // The window 3–4 mm spans exactly two ripple periods and the ripple
        // is zero at both ends, so its 101 samples sum to zero up to
        // rounding: the steady means are exact and so is the fitted line.
        assert!((wf.angle_deg - phi_true).abs() < 1e-6, "{}", wf.angle_deg);
        assert!(
            (wf.intercept - adhesion).abs() < 1e-4 * adhesion,
            "{}",
            wf.intercept
        );
        assert!(wf.r2 > 0.9999);
        assert_eq!(wf.loads.len(), 4);
        // σ includes the sample weight: (load + weight)/area.
        let s0 = &wf.loads[0];
        assert!((s0.normal_stress - (14.72 + weight) / area).abs() < 1e-9 * s0.normal_stress);
        assert_eq!(s0.n_samples, 101);
        assert!(s0.shear_stress_std > 0.0);
    }

    #[test]
    fn window_outside_the_run_is_an_error_that_says_so() {
        let area = ring_area(0.095);
        let short: Vec<_> = history(14.72, 0.0, 0.4, 0.0, area)
            .into_iter()
            .take(250)
            .collect();
        let e = steady_stress(&short, area, ShearWindow::default()).unwrap_err();
        assert!(
            e.to_string()
                .contains("stopped before the end of the window"),
            "{e}"
        );
        let e = steady_stress(
            &short,
            area,
            ShearWindow {
                from: 0.004,
                to: 0.003,
            },
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                MeasureError::InvalidSetting {
                    name: "window.to",
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn one_load_cannot_give_a_yield_locus() {
        let area = ring_area(0.095);
        let s = vec![history(14.72, 0.0, 0.4, 0.0, area)];
        assert!(matches!(
            wall_friction(&s, area, ShearWindow::default()),
            Err(MeasureError::TooFewPoints { need: 2, .. })
        ));
    }

    #[test]
    fn configurable_window_moves_the_average() {
        // During the ramp (< 2 mm) the shear is below steady: a window there
        // must give a lower stress than the default window.
        let area = ring_area(0.095);
        let s = history(34.34, 0.0, 0.5, 0.0, area);
        let steady = steady_stress(&s, area, ShearWindow::default()).unwrap();
        let early = steady_stress(
            &s,
            area,
            ShearWindow {
                from: 0.0005,
                to: 0.001,
            },
        )
        .unwrap();
        assert!(early.shear_stress < 0.6 * steady.shear_stress);
        assert!((steady.shear_stress - 0.5 * 34.34 / area).abs() < 1e-3 * steady.shear_stress);
        // The liner moving towards −x (negative displacements, forces of
        // either sign) gives the same stresses.
        let mirrored: Vec<ShearSample> = s
            .iter()
            .map(|p| ShearSample {
                displacement: -p.displacement,
                normal_force: p.normal_force.abs(),
                shear_force: -p.shear_force,
            })
            .collect();
        assert_eq!(
            steady_stress(&mirrored, area, ShearWindow::default()).unwrap(),
            steady
        );
    }
}
