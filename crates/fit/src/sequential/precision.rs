//! Delta-method precision of calibrated values (see the parent module's
//! docs, "Precision").

use serde::{Deserialize, Serialize};

use crate::error::FitError;
use crate::inverse::solve_inverse;
use crate::pair::{PairSolution, solve_pair};
use crate::poly::{PolyFit, quad_form};
use crate::stats;
use crate::surface::{Surface2, basis2};

/// Delta-method precision of calibrated values (one entry per variable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Precision {
    /// Calibrated values.
    pub value: Vec<f64>,
    /// Standard uncertainties (lab + fit).
    pub sigma: Vec<f64>,
    /// The lab targets' part alone: the floor no simulation lowers.
    pub lab_sigma: Vec<f64>,
    /// The fit's part alone.
    pub fit_sigma: Vec<f64>,
    /// 95 % interval ends: value ∓ k·sigma with k from
    /// [`stats::predictive_coverage_factor`] (lab part known, fit part
    /// estimated with the noise dof).
    pub lo95: Vec<f64>,
    /// Upper ends.
    pub hi95: Vec<f64>,
    /// Coverage factors k.
    pub coverage_factor: Vec<f64>,
    /// Leverage h(x₀) of the fitted mean at the solution.
    pub leverage: f64,
}

fn interval(value: f64, var_lab: f64, var_fit: f64, dof: usize) -> (f64, f64, f64) {
    let k = stats::predictive_coverage_factor(var_lab, var_fit, dof as f64, 0.95);
    let s = (var_lab + var_fit).sqrt();
    (value - k * s, value + k * s, k)
}

/// Precision of a 1-D solve. `fit` must carry the noise estimate to use
/// (see [`with_noise`]); errors are those of [`solve_inverse`], plus
/// [`FitError::NoResidualDof`] when the noise has no dof and
/// [`FitError::FlatAtSolution`] when the slope vanishes.
pub fn precision_1d(
    fit: &PolyFit,
    target: f64,
    target_sigma: f64,
    lo: f64,
    hi: f64,
) -> Result<Precision, FitError> {
    if fit.dof == 0 {
        return Err(FitError::NoResidualDof {
            what: "precision",
            n: fit.n,
            p: fit.order + 1,
        });
    }
    let sol = solve_inverse(fit, target, lo, hi)?;
    if sol.slope == 0.0 {
        return Err(FitError::FlatAtSolution { x: sol.x });
    }
    let h = fit.leverage(sol.x);
    let s2 = fit.residual_se * fit.residual_se;
    let var_lab = (target_sigma / sol.slope).powi(2);
    let var_fit = s2 * h / (sol.slope * sol.slope);
    let (lo95, hi95, k) = interval(sol.x, var_lab, var_fit, fit.dof);
    Ok(Precision {
        value: vec![sol.x],
        sigma: vec![(var_lab + var_fit).sqrt()],
        lab_sigma: vec![var_lab.sqrt()],
        fit_sigma: vec![var_fit.sqrt()],
        lo95: vec![lo95],
        hi95: vec![hi95],
        coverage_factor: vec![k],
        leverage: h,
    })
}

/// J⁻¹ D J⁻ᵀ for diagonal D.
pub(super) fn propagate(j: &[[f64; 2]; 2], d: [f64; 2]) -> Option<[[f64; 2]; 2]> {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = [
        [j[1][1] / det, -j[0][1] / det],
        [-j[1][0] / det, j[0][0] / det],
    ];
    let mut c = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            c[a][b] = (0..2).map(|i| inv[a][i] * d[i] * inv[b][i]).sum();
        }
    }
    Some(c)
}

/// Precision of the pair solve (linearised at the solution; see the module
/// docs). The surfaces must carry their noise estimates and be fitted to
/// the same design points. Also returns the solution and the linearised
/// covariance.
pub fn precision_pair(
    s: [&Surface2; 2],
    targets: [(f64, f64); 2],
    lo: [f64; 2],
    hi: [f64; 2],
) -> Result<(Precision, PairSolution, [[f64; 2]; 2]), FitError> {
    for si in s {
        if si.dof == 0 {
            return Err(FitError::NoResidualDof {
                what: "precision",
                n: si.n,
                p: 6,
            });
        }
    }
    let sol = solve_pair(s[0], targets[0].0, s[1], targets[1].0, lo, hi)?;
    let h = quad_form(&s[0].xtx_inv, &basis2(sol.x)).max(0.0);
    let lab = [targets[0].1.powi(2), targets[1].1.powi(2)];
    let fit = [s[0].residual_se.powi(2) * h, s[1].residual_se.powi(2) * h];
    let flat = FitError::FlatAtSolution { x: sol.x[0] };
    let c_lab = propagate(&sol.jacobian, lab).ok_or(flat.clone())?;
    let c_fit = propagate(&sol.jacobian, fit).ok_or(flat)?;
    let dof = s[0].dof.min(s[1].dof);
    let mut p = Precision {
        value: sol.x.to_vec(),
        sigma: Vec::new(),
        lab_sigma: Vec::new(),
        fit_sigma: Vec::new(),
        lo95: Vec::new(),
        hi95: Vec::new(),
        coverage_factor: Vec::new(),
        leverage: h,
    };
    let mut cov = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            cov[a][b] = c_lab[a][b] + c_fit[a][b];
        }
    }
    for k in 0..2 {
        let (l, u, cf) = interval(sol.x[k], c_lab[k][k], c_fit[k][k], dof);
        p.sigma.push(cov[k][k].max(0.0).sqrt());
        p.lab_sigma.push(c_lab[k][k].max(0.0).sqrt());
        p.fit_sigma.push(c_fit[k][k].max(0.0).sqrt());
        p.lo95.push(l);
        p.hi95.push(u);
        p.coverage_factor.push(cf);
    }
    Ok((p, sol, cov))
}
