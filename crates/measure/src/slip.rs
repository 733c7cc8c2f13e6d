//! Where a wall-shear sample fails: on the liner, or inside itself.
//!
//! A Jenike wall test measures wall friction only while the sample slides
//! on the liner as a block. If the wall is rougher than the sample is
//! strong, the lowest layer is dragged along with the liner and the sample
//! shears internally: the rig then measures the sample's strength (stage 2's
//! parameters), not the wall's (docs/rigs.md, "Wall shear: where the sample
//! fails"). Two diagnostics from the particle data tell the cases apart:
//!
//! * **Contacts at the Coulomb limit.** A contact slides when its tangential
//!   force has reached μ·F_n. Of the liner contacts in the steady window,
//!   the share with |F_t| ≥ 0.95 μ F_n (the 5 % covers the spring's
//!   oscillation about the limit while sliding) is reported by number and by
//!   normal force (the load-bearing contacts are what the shear force sums).
//! * **The velocity profile over the sample's height.** Bodies are binned
//!   by the height of their centre above the liner into layers; each layer's
//!   mean velocity along the shear direction, as a fraction of the liner's,
//!   shows where the velocity drops: at the liner (slip: the sample stands
//!   still in the ring) or in a band above it (internal shear: the bottom
//!   layer moves with the liner).
//!
//! The verdict uses the share of the velocity drop between the liner and
//! the top layer that occurs at the liner itself, `liner_slip_share = (V −
//! v_bottom) / (V − v_top)`: ≥ 2/3 slides (most of the liner's motion is
//! accommodated at the interface), ≤ 1/3 shears internally, between is
//! mixed. Thirds are the plain majority split of the drop; the contact
//! share is reported beside it, as evidence, not as a second rule.

use serde::{Deserialize, Serialize};

use crate::error::MeasureError;

/// One particle–liner contact at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinerContact {
    /// Normal force magnitude \[N\].
    pub normal_force: f64,
    /// Tangential force magnitude \[N\].
    pub tangential_force: f64,
    /// Sliding friction coefficient of the pair.
    pub friction: f64,
}

/// One body at one sample, in the ring's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySample {
    /// Height of the centre of mass above the liner surface \[m\].
    pub height: f64,
    /// Velocity along the liner's direction of motion \[m/s\].
    pub velocity: f64,
}

/// One layer of the velocity profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileLayer {
    /// Height of the layer's mid-plane above the liner \[m\].
    pub height: f64,
    /// Mean velocity along the shear direction over the liner's speed.
    pub velocity_fraction: f64,
    /// Body samples averaged.
    pub samples: usize,
}

/// How the sample failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureMode {
    /// The sample slides on the liner: the rig measures wall friction.
    SlidesOnLiner,
    /// Part of the motion at the liner, part inside the sample.
    Mixed,
    /// The sample shears above the liner: the rig measures its strength.
    ShearsInternally,
}

/// The diagnostic of one load's steady window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlipDiagnostic {
    /// Share of liner contacts at the Coulomb limit, by number.
    pub at_limit_fraction: f64,
    /// Share of the liner's normal force carried by contacts at the limit.
    pub at_limit_force_fraction: f64,
    /// Contact samples counted.
    pub contacts: usize,
    /// The velocity profile, lowest layer first.
    pub profile: Vec<ProfileLayer>,
    /// Share of the velocity drop (liner → top layer) at the liner.
    pub liner_slip_share: f64,
    /// The verdict.
    pub mode: FailureMode,
}

const WHAT: &str = "wall-shear slip diagnostic";

/// The share of |F_t| / (μ F_n) that counts as "at the limit".
pub const LIMIT_RATIO: f64 = 0.95;

/// Collects samples over a steady window (serialisable: a rig's
/// checkpoint carries it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlipAccumulator {
    liner_speed: f64,
    layer: f64,
    contacts: usize,
    at_limit: usize,
    normal_total: f64,
    normal_at_limit: f64,
    layers: Vec<(f64, usize)>,
}

impl SlipAccumulator {
    /// `liner_speed` \[m/s\] (> 0), `layer` the layer thickness \[m\] (one
    /// particle diameter: a layer of bodies).
    pub fn new(liner_speed: f64, layer: f64) -> Result<Self, MeasureError> {
        crate::error::check_setting_positive(WHAT, "liner_speed", liner_speed)?;
        crate::error::check_setting_positive(WHAT, "layer", layer)?;
        Ok(SlipAccumulator {
            liner_speed,
            layer,
            contacts: 0,
            at_limit: 0,
            normal_total: 0.0,
            normal_at_limit: 0.0,
            layers: Vec::new(),
        })
    }

    /// Add one sample's liner contacts and bodies.
    pub fn add(&mut self, contacts: &[LinerContact], bodies: &[BodySample]) {
        for c in contacts {
            if !(c.normal_force > 0.0) {
                continue;
            }
            self.contacts += 1;
            self.normal_total += c.normal_force;
            if c.tangential_force >= LIMIT_RATIO * c.friction * c.normal_force {
                self.at_limit += 1;
                self.normal_at_limit += c.normal_force;
            }
        }
        for b in bodies {
            if !(b.height >= 0.0) || !b.velocity.is_finite() {
                continue;
            }
            let k = (b.height / self.layer) as usize;
            if self.layers.len() <= k {
                self.layers.resize(k + 1, (0.0, 0));
            }
            self.layers[k].0 += b.velocity;
            self.layers[k].1 += 1;
        }
    }

    /// The diagnostic; an error when no contact or no body was sampled.
    pub fn finish(&self) -> Result<SlipDiagnostic, MeasureError> {
        if self.contacts == 0 {
            return Err(MeasureError::Empty {
                what: WHAT,
                detail: "no particle touched the liner in the steady window".into(),
            });
        }
        let profile: Vec<ProfileLayer> = self
            .layers
            .iter()
            .enumerate()
            .filter(|(_, (_, n))| *n > 0)
            .map(|(k, (sum, n))| ProfileLayer {
                height: (k as f64 + 0.5) * self.layer,
                velocity_fraction: sum / *n as f64 / self.liner_speed,
                samples: *n,
            })
            .collect();
        let (bottom, top) = match (profile.first(), profile.last()) {
            (Some(b), Some(t)) if profile.len() >= 2 => (b.velocity_fraction, t.velocity_fraction),
            _ => {
                return Err(MeasureError::TooFewPoints {
                    what: WHAT,
                    got: profile.len(),
                    need: 2,
                    unit: "occupied layers above the liner",
                    hint: "a velocity profile needs a sample at least two particle layers deep",
                });
            }
        };
        // Fractions of the liner's speed: the liner is at 1.
        let drop = 1.0 - top;
        let liner_slip_share = if drop > 1e-9 {
            ((1.0 - bottom) / drop).clamp(0.0, 1.0)
        } else {
            // The top moves with the liner: nothing slides at the liner.
            0.0
        };
        let mode = if liner_slip_share >= 2.0 / 3.0 {
            FailureMode::SlidesOnLiner
        } else if liner_slip_share <= 1.0 / 3.0 {
            FailureMode::ShearsInternally
        } else {
            FailureMode::Mixed
        };
        Ok(SlipDiagnostic {
            at_limit_fraction: self.at_limit as f64 / self.contacts as f64,
            at_limit_force_fraction: self.normal_at_limit / self.normal_total,
            contacts: self.contacts,
            profile,
            liner_slip_share,
            mode,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const V: f64 = 4.2e-3;
    const D: f64 = 4e-3;

    /// Bodies at heights 0.5 D, 1.5 D, ... with the given velocity fractions.
    fn bodies(fractions: &[f64]) -> Vec<BodySample> {
        fractions
            .iter()
            .enumerate()
            .map(|(k, f)| BodySample {
                height: (k as f64 + 0.5) * D,
                velocity: f * V,
            })
            .collect()
    }

    #[test]
    fn a_rigid_block_sliding_on_the_liner_slides() {
        // The block stands still in the ring; every liner contact slides
        // (|F_t| = μ F_n within the spring's oscillation).
        let mut a = SlipAccumulator::new(V, D).unwrap();
        let contacts: Vec<LinerContact> = (0..10)
            .map(|i| LinerContact {
                normal_force: 1.0 + i as f64,
                tangential_force: 0.6 * (1.0 + i as f64) * 0.99,
                friction: 0.6,
            })
            .collect();
        for _ in 0..5 {
            a.add(&contacts, &bodies(&[0.0, 0.0, 0.0, 0.0]));
        }
        let d = a.finish().unwrap();
        assert_eq!(d.mode, FailureMode::SlidesOnLiner);
        assert_eq!(d.liner_slip_share, 1.0);
        assert_eq!(d.at_limit_fraction, 1.0);
        assert_eq!(d.contacts, 50);
        assert_eq!(d.profile.len(), 4);
    }

    #[test]
    fn a_sample_dragged_by_the_liner_shears_internally() {
        // The bottom layers move with the liner, a band above it shears,
        // the top is held by the ring; liner contacts stick (F_t < μ F_n).
        let mut a = SlipAccumulator::new(V, D).unwrap();
        let sticking = [
            LinerContact {
                normal_force: 2.0,
                tangential_force: 0.5,
                friction: 0.9,
            },
            LinerContact {
                normal_force: 1.0,
                tangential_force: 0.88,
                friction: 0.9,
            },
        ];
        a.add(&sticking, &bodies(&[0.95, 0.9, 0.5, 0.1, 0.0]));
        let d = a.finish().unwrap();
        assert_eq!(d.mode, FailureMode::ShearsInternally);
        assert!((d.liner_slip_share - 0.05).abs() < 1e-12, "{d:?}");
        // One of two contacts at the limit (0.88 ≥ 0.95 × 0.9 = 0.855),
        // carrying a third of the normal force.
        assert_eq!(d.at_limit_fraction, 0.5);
        assert!((d.at_limit_force_fraction - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn half_the_drop_at_the_liner_is_mixed_and_degenerate_windows_are_errors() {
        let c = [LinerContact {
            normal_force: 1.0,
            tangential_force: 1.0,
            friction: 1.0,
        }];
        let mut a = SlipAccumulator::new(V, D).unwrap();
        a.add(&c, &bodies(&[0.5, 0.3, 0.0]));
        assert_eq!(a.finish().unwrap().mode, FailureMode::Mixed);

        let mut a = SlipAccumulator::new(V, D).unwrap();
        a.add(&[], &bodies(&[0.0, 0.0]));
        assert!(a.finish().is_err(), "no contacts");
        let mut a = SlipAccumulator::new(V, D).unwrap();
        a.add(&c, &bodies(&[0.0]));
        assert!(a.finish().is_err(), "one layer");
        assert!(SlipAccumulator::new(0.0, D).is_err());
    }
}
