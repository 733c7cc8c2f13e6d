//! Silo discharge (rig 8): mass flow rate from the mass remaining vs time, and
//! the times of the flow-profile snapshots.

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_fractions};

/// Default discharge window for the flow rate: 20 %–80 % of the discharged mass.
pub const DEFAULT_FLOW_WINDOW: (f64, f64) = (0.2, 0.8);

/// Default snapshot fractions of the initial mass: full, ¾, ½, ¼, ⅛ (`docs/rigs.md`, "Silo discharge").
pub const DEFAULT_SNAPSHOT_FRACTIONS: [f64; 5] = [1.0, 0.75, 0.5, 0.25, 0.125];

/// Mass flow rate fitted to the middle of a discharge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassFlowRate {
    /// |slope| of the mass–time line \[kg/s\].
    pub rate: f64,
    /// Fitted slope dm/dt (negative for a discharge) \[kg/s\].
    pub slope: f64,
    /// Fitted intercept, mass at t = 0 \[kg\].
    pub intercept: f64,
    /// R² of the line (low values flag stick–slip or an unsteady flow).
    pub r2: f64,
    /// Start of the fitted time window \[s\].
    pub t_from: f64,
    /// End of the fitted time window \[s\].
    pub t_to: f64,
    /// Samples fitted.
    pub n_points: usize,
    /// Mass at the first sample \[kg\].
    pub initial_mass: f64,
    /// Smallest mass in the series \[kg\].
    pub final_mass: f64,
    /// Lower discharged-mass fraction of the window.
    pub lo_frac: f64,
    /// Upper discharged-mass fraction of the window.
    pub hi_frac: f64,
}

/// Time at which the remaining mass first fell to a fraction of the initial mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotTime {
    /// Fraction of the initial mass.
    pub fraction: f64,
    /// The corresponding mass \[kg\].
    pub mass: f64,
    /// Time \[s\], linearly interpolated between the bracketing samples; `None`
    /// when the silo never got that empty (e.g. an arch formed).
    pub time: Option<f64>,
}

fn check_series(what: &'static str, series: &[(f64, f64)]) -> Result<(), MeasureError> {
    for (index, &(t, m)) in series.iter().enumerate() {
        if !(t.is_finite() && m.is_finite()) {
            return Err(MeasureError::InvalidValue {
                what,
                field: "series",
                index,
                value: if t.is_finite() { m } else { t },
                expected: "finite (time [s], mass [kg])",
            });
        }
        if index > 0 && t < series[index - 1].0 {
            return Err(MeasureError::InvalidValue {
                what,
                field: "series",
                index,
                value: t,
                expected: "times in increasing order",
            });
        }
    }
    if series.len() < 2 {
        return Err(MeasureError::TooFewPoints {
            what,
            got: series.len(),
            need: 2,
            unit: "samples",
            hint: "record the mass remaining in the silo during the discharge",
        });
    }
    Ok(())
}

/// First time the series `y(t)` reaches `level` going downwards, linearly
/// interpolated; `None` if it never does.
fn first_fall_to(series: &[(f64, f64)], level: f64) -> Option<f64> {
    let i = series.iter().position(|&(_, m)| m <= level)?;
    if i == 0 {
        return Some(series[0].0);
    }
    let (t0, m0) = series[i - 1];
    let (t1, m1) = series[i];
    // m0 > level >= m1 here, so m0 > m1 and the division is safe.
    Some(t0 + (t1 - t0) * (m0 - level) / (m0 - m1))
}

/// Mass flow rate = |slope| of a line fitted to the mass remaining between
/// the times when `lo_frac` and `hi_frac` of the discharged mass had left.
///
/// `series` is (time \[s\], mass remaining \[kg\]) in time order. The discharged
/// mass is the first sample's mass minus the smallest mass. The window is
/// found in mass but applied in time, so the fit selects samples by the
/// independent variable: selecting by mass (the fitted variable) would bias
/// the slope towards zero wherever the trace is noisy (stick–slip).
pub fn mass_flow_rate(
    series: &[(f64, f64)],
    lo_frac: f64,
    hi_frac: f64,
) -> Result<MassFlowRate, MeasureError> {
    const WHAT: &str = "mass flow rate";
    check_fractions(WHAT, "lo_frac", lo_frac, "hi_frac", hi_frac)?;
    check_series(WHAT, series)?;
    let initial_mass = series[0].1;
    let final_mass = series.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let discharged = initial_mass - final_mass;
    if discharged <= 0.0 {
        return Err(MeasureError::Empty {
            what: WHAT,
            detail: format!(
                "nothing was discharged (mass {initial_mass} kg at the start, never lower): \
                 the gate did not open or the outlet blocked at once"
            ),
        });
    }
    // Both levels are reached: the minimum is at most the hi level.
    let t_from = first_fall_to(series, initial_mass - lo_frac * discharged).unwrap_or(series[0].0);
    let t_to = first_fall_to(series, initial_mass - hi_frac * discharged).unwrap_or(t_from);
    let (t, m): (Vec<f64>, Vec<f64>) = series
        .iter()
        .filter(|s| s.0 >= t_from && s.0 <= t_to)
        .copied()
        .unzip();
    // Three samples are the least for a line with a residual (R² meaningful).
    if t.len() < 3 {
        return Err(MeasureError::TooFewPoints {
            what: WHAT,
            got: t.len(),
            need: 3,
            unit: "samples in the discharge window",
            hint: "record the silo mass more often (the middle of the discharge lasts only a few samples)",
        });
    }
    let fit = demflow_fit::fit_polynomial(&t, &m, 1)
        .map_err(|source| MeasureError::Fit { what: WHAT, source })?;
    let slope = fit.coeffs[1];
    Ok(MassFlowRate {
        rate: slope.abs(),
        slope,
        intercept: fit.coeffs[0],
        r2: fit.r2,
        t_from,
        t_to,
        n_points: t.len(),
        initial_mass,
        final_mass,
        lo_frac,
        hi_frac,
    })
}

/// Times at which the remaining mass first falls to each fraction of the
/// initial mass (the first sample's mass), for flow-profile snapshots; see
/// [`DEFAULT_SNAPSHOT_FRACTIONS`].
pub fn snapshot_times(
    series: &[(f64, f64)],
    fractions: &[f64],
) -> Result<Vec<SnapshotTime>, MeasureError> {
    const WHAT: &str = "snapshot times";
    check_series(WHAT, series)?;
    let initial = series[0].1;
    fractions
        .iter()
        .enumerate()
        .map(|(index, &fraction)| {
            if !(fraction.is_finite() && (0.0..=1.0).contains(&fraction)) {
                return Err(MeasureError::InvalidValue {
                    what: WHAT,
                    field: "fractions",
                    index,
                    value: fraction,
                    expected: "a fraction of the initial mass in [0, 1]",
                });
            }
            let mass = fraction * initial;
            Ok(SnapshotTime {
                fraction,
                mass,
                time: first_fall_to(series, mass),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A discharge: 7.1 kg held for 0.5 s (gate closed), then a start-up
    /// transient, a constant rate of 1.03 kg/s, and a tail-off when the
    /// hopper empties; sampled every 10 ms.
    fn discharge() -> Vec<(f64, f64)> {
        let m0 = 7.1;
        let q = 1.03;
        (0..=1000)
            .map(|i| {
                let t = i as f64 * 0.01;
                let tau = (t - 0.5).max(0.0);
                // Start-up: the rate reaches q exponentially (time constant
                // 0.1 s), removing q·(τ − 0.1(1 − e^{-τ/0.1})).
                let out = q * (tau - 0.1 * (1.0 - (-tau / 0.1).exp()));
                // Tail: below 0.6 kg the mass leaves ever more slowly
                // (rate continuous at the joint, decaying exponentially),
                // tending to 0.02 kg left in the hopper.
                let left = m0 - out;
                let m = if left > 0.6 {
                    left
                } else {
                    0.02 + 0.58 * ((left - 0.6) / 0.58).exp()
                };
                (t, m)
            })
            .collect()
    }

    #[test]
    fn known_mass_time_curve_gives_its_slope() {
        let s = discharge();
        let r = mass_flow_rate(&s, DEFAULT_FLOW_WINDOW.0, DEFAULT_FLOW_WINDOW.1).unwrap();
        // In the 20–80 % window the curve is the straight part (the start-up
        // transient has decayed to e^{-10} by τ = 1 s, well before 20 % of the
        // discharge at τ ≈ 1.4 s; the tail starts at 92 %): slope exactly −q
        // up to the e^{-τ/0.1} remnant, < 1e-6 relative.
        assert!((r.rate - 1.03).abs() < 1e-5, "{}", r.rate);
        assert!(r.slope < 0.0);
        assert!(r.r2 > 0.999999);
        assert!((r.initial_mass - 7.1).abs() < 1e-12);
        let last = s.last().unwrap().1;
        assert!((r.final_mass - last).abs() < 1e-12);
        // Window start: 20 % of the discharged mass out at
        // τ = 0.2·(7.1 − m_final)/1.03 + 0.1 (the start-up delay).
        let t20 = 0.5 + 0.2 * (7.1 - last) / 1.03 + 0.1;
        assert!((r.t_from - t20).abs() < 1e-3, "{}", r.t_from);
        assert!(r.n_points > 300);
    }

    #[test]
    fn a_window_reaching_into_the_tail_is_flatter() {
        // Guards that the window matters: fitting up to 99 % includes the
        // slow tail and the line's slope drops below the steady rate.
        let s = discharge();
        let r = mass_flow_rate(&s, 0.2, 0.99).unwrap();
        assert!(r.rate < 1.0, "{}", r.rate);
        assert!(r.r2 < 0.9999);
    }

    #[test]
    fn snapshot_times_interpolate_the_first_crossing() {
        let s = discharge();
        let snaps = snapshot_times(&s, &DEFAULT_SNAPSHOT_FRACTIONS).unwrap();
        assert_eq!(snaps.len(), 5);
        assert_eq!(snaps[0].time, Some(0.0));
        // ½ of 7.1 kg out at τ = 3.55/1.03 + 0.1 (start-up delay), on the
        // straight part: interpolation between 10 ms samples is exact.
        let t_half = 0.5 + 3.55 / 1.03 + 0.1;
        assert!(
            (snaps[2].time.unwrap() - t_half).abs() < 1e-6,
            "{:?}",
            snaps[2]
        );
        // ⅛ = 0.8875 kg is above the 0.6 kg tail start: reached.
        assert!(snaps[4].time.is_some());
        let never = snapshot_times(&s, &[0.001]).unwrap();
        assert_eq!(never[0].time, None);
        assert!(snapshot_times(&s, &[1.5]).is_err());
    }

    #[test]
    fn bad_series_are_rejected() {
        let e = mass_flow_rate(&[(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)], 0.2, 0.8).unwrap_err();
        assert!(e.to_string().contains("nothing was discharged"), "{e}");
        let e = mass_flow_rate(&[(0.0, 1.0), (-1.0, 0.5)], 0.2, 0.8).unwrap_err();
        assert!(
            matches!(e, MeasureError::InvalidValue { index: 1, .. }),
            "{e}"
        );
        assert!(mass_flow_rate(&discharge(), 0.8, 0.2).is_err());
        let e = mass_flow_rate(&[(0.0, 1.0), (1.0, 0.0)], 0.2, 0.8).unwrap_err();
        assert!(matches!(e, MeasureError::TooFewPoints { .. }), "{e}");
    }
}
