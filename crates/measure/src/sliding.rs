//! Inclined plane (rig 7): the tilt at which a resting particle starts to
//! slide.
//!
//! # Definition
//!
//! With `D(i)` the distance along the plate from the rest position (the
//! first sample, or the re-anchored position after a stall, see below):
//!
//! 1. **Detection**: the first sample `i` with `D(i) > threshold`.
//! 2. **Sustained**: from `i` the displacement must reach
//!    `confirm_factor × threshold` within `confirm_within_deg` of further
//!    tilt without falling back to `threshold` or below. A fall-back (a
//!    bounce, numerical jitter) rejects the candidate and the scan goes on;
//!    a stall (the particle crept a little and stopped) re-anchors the rest
//!    position where the confirmation window ended and the scan goes on
//!    from there. Once the plate is past the friction angle the driving
//!    acceleration g(sin θ − μ cos θ) only grows, so genuine sliding
//!    confirms within a fraction of a degree.
//! 3. **Back-track**: the onset is the last sample before `i` whose
//!    displacement from the anchor was at most `start_fraction × threshold`
//!    — where the displacement began to grow — so the reported tilt does not
//!    depend on how large the detection threshold is.
//!
//! The kinetic energy is reported at the onset and the detection, not used
//! to decide: its rest level depends on the engine's contact stiffness and
//! damping, a displacement does not.

use serde::{Deserialize, Serialize};

use crate::error::{MeasureError, check_series_finite, check_setting_positive};

/// One sample of an inclined-plane run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TiltSample {
    /// Plate tilt \[deg\].
    pub tilt_deg: f64,
    /// Particle position along the plate (either sign convention) \[m\].
    pub position: f64,
    /// Particle kinetic energy \[J\].
    pub kinetic_energy: f64,
}

/// Settings of the sliding-onset detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlidingConfig {
    /// Displacement along the plate that counts as motion \[m\]. Default
    /// 0.4 mm, a tenth of the 4 mm clump.
    pub threshold: f64,
    /// Displacement, as a multiple of `threshold`, that confirms the motion
    /// as sustained. Default 3.
    pub confirm_factor: f64,
    /// Further tilt within which the confirmation must happen \[deg\]. Default 1°.
    pub confirm_within_deg: f64,
    /// Displacement, as a fraction of `threshold`, below which the particle
    /// still counts as at rest when back-tracking to the onset. Default
    /// 0.025 (10 µm with the default threshold): above contact jitter
    /// (sub-µm for these soft contacts), small enough that the onset lags
    /// the true start by < 0.1° at 1.2°/s (see the tests).
    pub start_fraction: f64,
}

impl Default for SlidingConfig {
    fn default() -> Self {
        SlidingConfig {
            threshold: 4e-4,
            confirm_factor: 3.0,
            confirm_within_deg: 1.0,
            start_fraction: 0.025,
        }
    }
}

/// Where sliding began.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlidingOnset {
    /// Tilt at the onset: the last sample still at rest before the sustained
    /// motion \[deg\]. The sliding angle response.
    pub onset_tilt_deg: f64,
    /// Index of that sample in the series.
    pub onset_index: usize,
    /// Tilt at which the displacement first exceeded the threshold \[deg\].
    pub detected_tilt_deg: f64,
    /// Index of the detection sample.
    pub detected_index: usize,
    /// Position the displacement was measured from \[m\].
    pub rest_position: f64,
    /// Kinetic energy at the onset sample \[J\].
    pub onset_kinetic_energy: f64,
    /// Kinetic energy at the detection sample \[J\].
    pub detected_kinetic_energy: f64,
}

/// The tilt at which sustained sliding begins, or `None` if the particle
/// never slides (see the module docs for the exact definition).
pub fn sliding_onset(
    series: &[TiltSample],
    config: &SlidingConfig,
) -> Result<Option<SlidingOnset>, MeasureError> {
    const WHAT: &str = "sliding onset";
    check_setting_positive(WHAT, "threshold", config.threshold)?;
    check_setting_positive(WHAT, "confirm_within_deg", config.confirm_within_deg)?;
    if !(config.confirm_factor.is_finite() && config.confirm_factor > 1.0) {
        return Err(MeasureError::InvalidSetting {
            what: WHAT,
            name: "confirm_factor",
            value: config.confirm_factor,
            expected: "a finite multiple of the threshold > 1",
        });
    }
    if !(config.start_fraction.is_finite()
        && config.start_fraction > 0.0
        && config.start_fraction < 1.0)
    {
        return Err(MeasureError::InvalidSetting {
            what: WHAT,
            name: "start_fraction",
            value: config.start_fraction,
            expected: "a fraction of the threshold in (0, 1)",
        });
    }
    check_series_finite(
        WHAT,
        series,
        |s| [s.tilt_deg, s.position, s.kinetic_energy],
        "finite tilt [deg], position [m] and kinetic energy [J]",
    )?;
    if series.len() < 2 {
        return Err(MeasureError::TooFewPoints {
            what: WHAT,
            got: series.len(),
            need: 2,
            unit: "samples",
            hint: "record the particle during the whole tilt",
        });
    }
    let thr = config.threshold;
    let mut anchor = 0usize;
    let mut i = 1usize;
    while i < series.len() {
        let rest = series[anchor].position;
        let d = |j: usize| (series[j].position - rest).abs();
        if d(i) <= thr {
            i += 1;
            continue;
        }
        // Candidate at i: confirm, reject (fall-back) or re-anchor (stall).
        let tilt_limit = series[i].tilt_deg;
        let mut k = i;
        let outcome = loop {
            if d(k) >= config.confirm_factor * thr {
                break Some(true);
            }
            if k > i && d(k) <= thr {
                break Some(false);
            }
            if (series[k].tilt_deg - tilt_limit).abs() > config.confirm_within_deg {
                break None;
            }
            k += 1;
            if k == series.len() {
                // The record ended before the motion could be confirmed.
                return Ok(None);
            }
        };
        match outcome {
            Some(true) => {
                let start_tol = config.start_fraction * thr;
                let onset = (anchor..i)
                    .rev()
                    .find(|&j| d(j) <= start_tol)
                    .unwrap_or(anchor);
                return Ok(Some(SlidingOnset {
                    onset_tilt_deg: series[onset].tilt_deg,
                    onset_index: onset,
                    detected_tilt_deg: series[i].tilt_deg,
                    detected_index: i,
                    rest_position: rest,
                    onset_kinetic_energy: series[onset].kinetic_energy,
                    detected_kinetic_energy: series[i].kinetic_energy,
                }));
            }
            Some(false) => i = k + 1,
            None => {
                anchor = k;
                i = k + 1;
            }
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;

    /// A clump on a plate tilting at 1.2°/s, friction coefficient `mu`
    /// (static = kinetic): at rest (position jitter ±`noise`) until
    /// tan θ = μ, then sliding with a = g (sin θ − μ cos θ), integrated with
    /// a small explicit step; sampled every 10 ms (0.012° of tilt).
    fn run(mu: f64, noise: f64, max_tilt: f64) -> Vec<TiltSample> {
        let rate = 1.2; // deg/s
        let dt = 1e-4;
        let (mut x, mut v) = (0.0f64, 0.0f64);
        let mut out = Vec::new();
        let mut t = 0.0;
        let mut step = 0usize;
        while rate * t <= max_tilt {
            let th = (rate * t).to_radians();
            let a = G * (th.sin() - mu * th.cos());
            if v > 0.0 || a > 0.0 {
                v = (v + a * dt).max(0.0);
                x += v * dt;
            }
            if step.is_multiple_of(100) {
                // Deterministic jitter standing in for contact noise.
                let jitter = noise * ((step / 100) as f64 * 1.7).sin();
                out.push(TiltSample {
                    tilt_deg: rate * t,
                    position: x + jitter,
                    kinetic_energy: 0.5 * 5.29e-5 * v * v,
                });
            }
            step += 1;
            t += dt;
        }
        out
    }

    #[test]
    fn onset_matches_the_friction_angle() {
        let mu: f64 = 0.47;
        let expected = mu.atan().to_degrees(); // 25.17°
        let s = run(mu, 1e-6, 40.0);
        let r = sliding_onset(&s, &SlidingConfig::default())
            .unwrap()
            .unwrap();
        // The onset is the last sample within 10 µm of rest. Sliding from
        // tan θ* = μ, x grows like g ω (cos θ* + μ sin θ*) t³/6 = 0.038 t³ m
        // (ω = 1.2°/s in rad/s), so 10 µm takes t = 0.064 s = 0.077° of
        // tilt: the onset lies in [θ* − one sample (0.012°), θ* + 0.077°].
        assert!(r.onset_tilt_deg >= expected - 0.012, "{r:?}");
        assert!(r.onset_tilt_deg <= expected + 0.08, "{r:?}");
        assert!(r.detected_tilt_deg > r.onset_tilt_deg);
        assert!(r.detected_kinetic_energy > r.onset_kinetic_energy);
    }

    #[test]
    fn onset_does_not_depend_on_the_detection_threshold() {
        let s = run(0.6, 1e-6, 40.0);
        let small = sliding_onset(
            &s,
            &SlidingConfig {
                threshold: 2e-4,
                ..Default::default()
            },
        )
        .unwrap()
        .unwrap();
        let large = sliding_onset(
            &s,
            &SlidingConfig {
                threshold: 2e-3,
                ..Default::default()
            },
        )
        .unwrap()
        .unwrap();
        // Back-tracking uses start_fraction × threshold (5 µm vs 50 µm):
        // 0.040 t³ m (μ = 0.6) reaches them at t = 0.05 s and 0.11 s, 0.07°
        // of tilt apart; the detections (0.2 mm vs 2 mm, t = 0.17 s vs
        // 0.37 s) are 0.24° apart.
        assert!((small.onset_tilt_deg - large.onset_tilt_deg).abs() < 0.1);
        assert!(large.detected_tilt_deg - small.detected_tilt_deg > 0.2);
    }

    #[test]
    fn never_sliding_gives_none() {
        let s = run(0.9, 1e-6, 40.0); // atan 0.9 = 42°, beyond the 40° tilt
        assert_eq!(sliding_onset(&s, &SlidingConfig::default()).unwrap(), None);
    }

    #[test]
    fn a_bounce_and_a_creep_step_are_not_the_onset() {
        let mut s = run(0.47, 0.0, 40.0);
        let at = |deg: f64, s: &[TiltSample]| s.iter().position(|p| p.tilt_deg >= deg).unwrap();
        // A bounce at 10°: 0.6 mm away and back within two samples.
        let b = at(10.0, &s);
        s[b].position += 6e-4;
        // A creep step at 15°: 0.8 mm (twice the threshold, below the 1.2 mm
        // confirmation) and then at rest: everything after moves with it.
        let c = at(15.0, &s);
        for p in &mut s[c..] {
            p.position += 8e-4;
        }
        let r = sliding_onset(&s, &SlidingConfig::default())
            .unwrap()
            .unwrap();
        let expected = 0.47f64.atan().to_degrees();
        // As in onset_matches_the_friction_angle: within [−0.012°, +0.08°].
        assert!((r.onset_tilt_deg - expected).abs() < 0.08, "{r:?}");
        assert!(r.rest_position > 7e-4, "re-anchored after the creep: {r:?}");
    }

    #[test]
    fn invalid_settings_and_data_are_rejected() {
        let s = run(0.47, 0.0, 30.0);
        let bad = SlidingConfig {
            confirm_factor: 1.0,
            ..Default::default()
        };
        assert!(matches!(
            sliding_onset(&s, &bad),
            Err(MeasureError::InvalidSetting {
                name: "confirm_factor",
                ..
            })
        ));
        let mut s2 = s.clone();
        s2[3].kinetic_energy = f64::NAN;
        assert!(matches!(
            sliding_onset(&s2, &SlidingConfig::default()),
            Err(MeasureError::InvalidValue { index: 3, .. })
        ));
    }
}
