//! Pure-error estimation of the simulation noise from replicated design points.
//!
//! DEM results scatter with the random packing, so running a design point
//! twice gives two different responses. The pooled within-point variance
//! estimates that noise without assuming the fitted model is right; comparing
//! it with the residual variance tests the model (lack of fit).

use serde::{Deserialize, Serialize};

use crate::stats;

/// Noise estimate from replicated design points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PureError {
    /// Pooled within-point standard deviation √(SS_pe / dof).
    pub sigma: f64,
    /// Degrees of freedom Σ(n_i − 1) over the distinct points.
    pub dof: usize,
    /// Pure-error sum of squares Σ_i Σ_j (y_ij − ȳ_i)².
    pub ss: f64,
    /// Number of distinct design points.
    pub distinct_points: usize,
    /// Lack-of-fit F statistic ((SSE − SS_pe)/dof_lof) / (SS_pe/dof_pe);
    /// absent when the lack-of-fit dof is zero or the pure error is zero.
    pub lack_of_fit_f: Option<f64>,
    /// Lack-of-fit degrees of freedom (residual dof − pure-error dof).
    pub lack_of_fit_dof: usize,
    /// P-value of the lack-of-fit F test (small: the model misses a trend
    /// that the replicates resolve; consider a higher order or a narrower range).
    pub lack_of_fit_p: Option<f64>,
}

/// Pure error from groups of identical keys. `keys` are compared exactly:
/// replicated design points are the same numbers written in the campaign.
pub(crate) fn pure_error_groups<K: PartialEq>(
    keys: &[K],
    y: &[f64],
    sse: f64,
    residual_dof: usize,
) -> Option<PureError> {
    let mut groups: Vec<(usize, Vec<f64>)> = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        match groups.iter_mut().find(|(j, _)| keys[*j] == *k) {
            Some((_, ys)) => ys.push(y[i]),
            None => groups.push((i, vec![y[i]])),
        }
    }
    let dof: usize = groups.iter().map(|(_, ys)| ys.len() - 1).sum();
    if dof == 0 {
        return None;
    }
    let ss: f64 = groups
        .iter()
        .map(|(_, ys)| {
            let m = ys.iter().sum::<f64>() / ys.len() as f64;
            ys.iter().map(|v| (v - m) * (v - m)).sum::<f64>()
        })
        .sum();
    let lof_dof = residual_dof.saturating_sub(dof);
    let (f, p) = if lof_dof > 0 && ss > 0.0 {
        let f = ((sse - ss).max(0.0) / lof_dof as f64) / (ss / dof as f64);
        (Some(f), Some(stats::f_sf(f, lof_dof as f64, dof as f64)))
    } else {
        (None, None)
    };
    Some(PureError {
        sigma: (ss / dof as f64).sqrt(),
        dof,
        ss,
        distinct_points: groups.len(),
        lack_of_fit_f: f,
        lack_of_fit_dof: lof_dof,
        lack_of_fit_p: p,
    })
}

pub(crate) fn pure_error_1d(
    x: &[f64],
    y: &[f64],
    sse: f64,
    residual_dof: usize,
) -> Option<PureError> {
    pure_error_groups(x, y, sse, residual_dof)
}

/// Pure error of responses `y` at design points `x` (any dimension), given
/// the residual sum of squares and dof of a fit to them. `None` when no
/// point is repeated.
pub fn pure_error<K: PartialEq>(
    x: &[K],
    y: &[f64],
    sse: f64,
    residual_dof: usize,
) -> Option<PureError> {
    pure_error_groups(x, y, sse, residual_dof)
}
