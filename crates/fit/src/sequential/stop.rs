//! Why a sequential design stops (see the parent module's docs, "Stop
//! rules").

use serde::{Deserialize, Serialize};

use super::MIN_STOP_DOF;
use super::precision::Precision;
use crate::contours::ContourGeometry;

/// Why a sequential design stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Stop {
    /// Every calibrated value is at or below its goal.
    TargetReached,
    /// The lab part of variable `variable` (0-based) alone exceeds its goal:
    /// no number of simulations can reach it.
    LabLimited {
        /// Which variable.
        variable: usize,
        /// Its lab part (pair: at the most favourable |det J| the fit supports).
        lab_sigma: f64,
        /// Its goal.
        goal: f64,
    },
    /// Pair only: the two target contours are so nearly parallel that even
    /// with zero fit variance (no seed scatter) the lab part of variable
    /// `variable` stays above its goal, at the widest angle the fit supports
    /// (or the runs cannot tell the contours from parallel ones).
    Unidentifiable {
        /// Which variable.
        variable: usize,
        /// Its lab floor at the largest |det J| the fit supports.
        floor_sigma: f64,
        /// Its goal.
        goal: f64,
        /// Fitted angle between the contours at the solution (degrees).
        angle_deg: f64,
        /// Its standard error (degrees).
        angle_se_deg: f64,
        /// The angle the contours would need for the floor to meet the goal;
        /// `None`: even contours at right angles would not (the lab targets
        /// are too imprecise for the goal as well).
        critical_angle_deg: Option<f64>,
        /// The widest angle the fit supports (degrees).
        angle_hi_deg: f64,
    },
    /// The rest of the budget, spent where it helps most, is predicted not
    /// to reach the goal of variable `variable` even at the most favourable
    /// noise and gradients the fit supports.
    OutOfReach {
        /// Which variable.
        variable: usize,
        /// Its predicted σ once the remaining points have run (optimistic).
        predicted_sigma: f64,
        /// Its goal.
        goal: f64,
        /// Design points the budget still allowed.
        remaining: usize,
    },
}

pub(super) fn reached(sigma: &[f64], goal: &[f64]) -> bool {
    sigma.iter().zip(goal).all(|(s, g)| s <= g)
}

/// Rules 1 and 2 for a 1-D stage. `lab_floor[k]`: a lower bound of the lab
/// part that the data support (the lab part at the steepest slope
/// consistent with the fit), so a noisy, flat-looking initial fit does not
/// end the rounds as lab-limited.
pub(super) fn stop_1d(
    p: &Precision,
    goal: &[f64],
    noise_dof: usize,
    lab_floor: &[f64],
) -> Option<Stop> {
    if reached(&p.sigma, goal) && noise_dof >= MIN_STOP_DOF {
        return Some(Stop::TargetReached);
    }
    (0..goal.len())
        .find(|&k| lab_floor[k] >= goal[k])
        .map(|k| Stop::LabLimited {
            variable: k,
            lab_sigma: p.lab_sigma[k],
            goal: goal[k],
        })
}

/// Rules 1–3 for the pair: `geo` is the contour geometry at the solution,
/// `lab` the two lab targets' standard uncertainties.
pub(super) fn stop_pair(
    p: &Precision,
    goal: &[f64],
    noise_dof: usize,
    geo: &ContourGeometry,
    lab: [f64; 2],
) -> Option<Stop> {
    if reached(&p.sigma, goal) && noise_dof >= MIN_STOP_DOF {
        return Some(Stop::TargetReached);
    }
    let [[a, b], [c, d]] = geo.gradients;
    // N_k = Σ_i σ_t,i² adj(J)_{ki}², adj J = [[d, −b], [−c, a]].
    let n = [
        (lab[0] * d).hypot(lab[1] * b),
        (lab[0] * c).hypot(lab[1] * a),
    ];
    let det_hi = geo.det_hi();
    let norms = geo.gradient_norms[0] * geo.gradient_norms[1];
    (0..2).find_map(|k| {
        let floor = n[k] / det_hi;
        if !goal[k].is_finite() || !(floor >= goal[k]) {
            return None;
        }
        // sin θ*_k = √N_k / (|g₁||g₂| goal_k); above 1 no angle suffices.
        let sin_crit = n[k] / (norms * goal[k]);
        let critical = (sin_crit < 1.0).then(|| sin_crit.asin().to_degrees());
        // Well-separated contours and no angle would do: the lab targets
        // alone are the limit. Otherwise the geometry is (too).
        Some(if critical.is_none() && !geo.parallel_not_excluded() {
            Stop::LabLimited {
                variable: k,
                lab_sigma: floor,
                goal: goal[k],
            }
        } else {
            Stop::Unidentifiable {
                variable: k,
                floor_sigma: floor,
                goal: goal[k],
                angle_deg: geo.angle_deg,
                angle_se_deg: geo.angle_se_deg,
                critical_angle_deg: critical,
                angle_hi_deg: geo.sin_angle_hi().asin().to_degrees(),
            }
        })
    })
}
