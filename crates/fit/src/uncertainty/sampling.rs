//! The Monte Carlo machinery the 1-D and pair procedures share: options,
//! coefficient sampling with σ² drawn from its posterior, percentiles.

use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared, Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::FitError;

/// Monte Carlo settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MonteCarloOptions {
    /// Number of draws.
    pub draws: usize,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
}

impl Default for MonteCarloOptions {
    /// 4000 draws: the standard deviation is then estimated to ~1.1 %
    /// (relative sd of a sample sd ≈ 1/√(2N)), and the 2.5 % / 97.5 %
    /// percentiles from ~100 draws in each tail. Seed 8, after the issue.
    fn default() -> Self {
        MonteCarloOptions {
            draws: 4000,
            seed: 8,
        }
    }
}

pub(super) fn check_sigma(what: &'static str, field: &'static str, v: f64) -> Result<(), FitError> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(FitError::InvalidArgument {
            what,
            field,
            value: v,
            expected: "a finite standard uncertainty >= 0",
        });
    }
    Ok(())
}

/// Lower Cholesky factor of a symmetric positive semi-definite matrix.
/// Pivots that are (numerically) zero get a zero column: such directions
/// carry no variance (e.g. the absent quadratic terms of a plane).
pub(crate) fn cholesky_psd(m: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = m.len();
    let max_diag = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
    let tiny = 1e-13 * max_diag;
    let mut l = vec![vec![0.0; n]; n];
    for j in 0..n {
        let d = m[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d <= tiny {
            continue;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        for i in j + 1..n {
            let s = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = s / ljj;
        }
    }
    l
}

/// Draws coefficient vectors from the posterior of a linear fit: σ² from
/// σ̂²ν/χ²_ν, then b ~ N(b̂, σ²(XᵀX)⁻¹).
pub(super) struct CoeffSampler {
    mean: Vec<f64>,
    chol: Vec<Vec<f64>>,
    sigma_hat: f64,
    chi2: ChiSquared<f64>,
    dof: f64,
}

impl CoeffSampler {
    pub(super) fn new(mean: &[f64], xtx_inv: &[Vec<f64>], sigma_hat: f64, dof: usize) -> Self {
        CoeffSampler {
            mean: mean.to_vec(),
            chol: cholesky_psd(xtx_inv),
            sigma_hat,
            chi2: ChiSquared::new(dof as f64).expect("dof > 0 checked by the caller"),
            dof: dof as f64,
        }
    }

    pub(super) fn draw(&self, rng: &mut ChaCha8Rng, out: &mut [f64]) {
        let std_normal = Normal::new(0.0, 1.0).expect("unit normal");
        let sigma = self.sigma_hat * (self.dof / self.chi2.sample(rng)).sqrt();
        let z: Vec<f64> = (0..self.mean.len())
            .map(|_| std_normal.sample(rng))
            .collect();
        for (i, o) in out.iter_mut().enumerate() {
            let lz: f64 = (0..=i).map(|k| self.chol[i][k] * z[k]).sum();
            *o = self.mean[i] + sigma * lz;
        }
    }
}

pub(super) fn percentile(sorted: &[f64], p: f64) -> f64 {
    // Linear interpolation between order statistics (type 7).
    let h = (sorted.len() - 1) as f64 * p;
    let i = h.floor() as usize;
    let f = h - i as f64;
    if i + 1 < sorted.len() {
        sorted[i] + f * (sorted[i + 1] - sorted[i])
    } else {
        sorted[i]
    }
}

pub(super) fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reproduces_matrix_and_skips_null_directions() {
        // [[4, 2, 0], [2, 5, 0], [0, 0, 0]]: L = [[2, 0, 0], [1, 2, 0], [0, 0, 0]].
        let m = vec![
            vec![4.0, 2.0, 0.0],
            vec![2.0, 5.0, 0.0],
            vec![0.0, 0.0, 0.0],
        ];
        let l = cholesky_psd(&m);
        assert_eq!(
            l,
            vec![
                vec![2.0, 0.0, 0.0],
                vec![1.0, 2.0, 0.0],
                vec![0.0, 0.0, 0.0]
            ]
        );
    }
}
