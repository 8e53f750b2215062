//! The latent prior a [`super::Proposer`] draws `z` from: the paper's `N(0, I)`, or the
//! Gaussian fitted to the training set's aggregate posterior.
//!
//! # Math
//! Training pulls each posterior `E(z | P̄ᵢ, Ôᵢ) = N(μᵢ, diag σᵢ²)` towards `N(0, I)` with
//! weight α (Eq. 3). With α small the posteriors spread and shrink, and their union, the
//! aggregate posterior `q(z) = (1/N) Σᵢ N(μᵢ, diag σᵢ²)` the decoder was trained on, no longer
//! looks like `N(0, I)`: prior draws then land where the decoder saw no training `z`. The
//! Gaussian with `q`'s mean and covariance,
//!
//! ```text
//!   m = (1/N) Σᵢ μᵢ,    S = (1/N) Σᵢ (μᵢ μᵢᵀ + diag σᵢ²) − m mᵀ,
//! ```
//!
//! is drawn as `z = m + L ε`, `ε ~ N(0, I)`, `L Lᵀ = S` (Cholesky). For a posterior that
//! matches the prior (`q = N(0, I)`) it is the paper's sampling.

use super::config::CvaeConfig;
use super::cvae::CvaeNet;
use super::data::{validation_batches, Batch, TrainData};
use super::training::TrainConfig;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// Training grasps the aggregate posterior is fitted on (a seeded subset; the fit's
/// moments settle to a few per cent well before).
pub const PRIOR_GRASPS: usize = 4096;

/// `z = mean + scale · ε`: the fitted Gaussian of the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatentPrior {
    /// `m`, one entry per latent dimension.
    pub mean: Vec<f64>,
    /// `L`, lower triangular, row by row (`scale[i][j]`, `j ≤ i`).
    pub scale: Vec<Vec<f64>>,
    /// Training grasps it was fitted on.
    pub grasps: usize,
    /// The aggregate posterior itself, `q(z) = (1/N) Σᵢ N(μᵢ, diag σᵢ²)` over the fitted
    /// grasps, which [`LatentPrior::draw_mixture`] draws from; empty in models fitted
    /// before it was kept.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub posteriors: Vec<Posterior>,
}

/// One training grasp's posterior `N(μ, diag σ²)`, a component of the aggregate posterior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Posterior {
    /// `μ`.
    pub mu: Vec<f32>,
    /// `σ`.
    pub sigma: Vec<f32>,
}

impl LatentPrior {
    /// The paper's `N(0, I)` in `latent` dimensions.
    pub fn standard(latent: usize) -> Self {
        Self {
            mean: vec![0.0; latent],
            scale: (0..latent)
                .map(|i| (0..=i).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
                .collect(),
            grasps: 0,
            posteriors: Vec::new(),
        }
    }

    /// The moment-matched Gaussian of posteriors given as `(μᵢ, log σᵢ²)` rows; `None` when
    /// there are none, a value is not finite, or the covariance is not positive definite.
    pub fn fit(mu: &[Vec<f64>], logvar: &[Vec<f64>]) -> Option<Self> {
        let n = mu.len();
        let d = mu.first()?.len();
        if logvar.len() != n || mu.iter().chain(logvar).any(|r| r.len() != d) {
            return None;
        }
        let mut mean = vec![0.0; d];
        let mut second = nalgebra::DMatrix::<f64>::zeros(d, d);
        for (m, lv) in mu.iter().zip(logvar) {
            for i in 0..d {
                mean[i] += m[i] / n as f64;
                second[(i, i)] += lv[i].exp() / n as f64;
                for j in 0..d {
                    second[(i, j)] += m[i] * m[j] / n as f64;
                }
            }
        }
        let m = nalgebra::DVector::from_vec(mean.clone());
        let cov = second - &m * m.transpose();
        if !cov.iter().all(|v| v.is_finite()) {
            return None;
        }
        let l = cov.cholesky()?.l();
        Some(Self {
            mean,
            scale: (0..d)
                .map(|i| (0..=i).map(|j| l[(i, j)]).collect())
                .collect(),
            grasps: n,
            posteriors: mu
                .iter()
                .zip(logvar)
                .map(|(m, lv)| Posterior {
                    mu: m.iter().map(|&v| v as f32).collect(),
                    sigma: lv.iter().map(|&v| (0.5 * v).exp() as f32).collect(),
                })
                .collect(),
        })
    }

    /// Latent dimensions.
    pub fn dims(&self) -> usize {
        self.mean.len()
    }

    /// Turns standard normal draws (rows of [`LatentPrior::dims`] values) into draws of this
    /// prior, in place.
    pub fn transform(&self, eps: &mut [f32]) {
        let d = self.dims();
        for row in eps.chunks_mut(d) {
            let e: Vec<f64> = row.iter().map(|&v| v as f64).collect();
            for (i, z) in row.iter_mut().enumerate() {
                let lz: f64 = (0..=i).map(|j| self.scale[i][j] * e[j]).sum();
                *z = (self.mean[i] + lz) as f32;
            }
        }
    }

    /// Turns standard normal draws (rows of [`LatentPrior::dims`] values) into draws of the
    /// aggregate posterior, in place: row k becomes `μᵢ + σᵢ ⊙ εₖ` for a component `i` drawn
    /// uniformly from `rng`. Leaves them alone when no posteriors were kept.
    pub fn draw_mixture(&self, eps: &mut [f32], rng: &mut impl rand::Rng) {
        if self.posteriors.is_empty() {
            return;
        }
        for row in eps.chunks_mut(self.dims()) {
            let c = &self.posteriors[rng.random_range(0..self.posteriors.len())];
            for ((z, m), s) in row.iter_mut().zip(&c.mu).zip(&c.sigma) {
                *z = m + s * *z;
            }
        }
    }

    /// Whether this is a usable prior for `latent` dimensions: the right size, finite, `L`
    /// lower triangular with a positive diagonal.
    pub fn is_valid_for(&self, latent: usize) -> bool {
        self.dims() == latent
            && self.scale.len() == latent
            && self.mean.iter().all(|v| v.is_finite())
            && self.scale.iter().enumerate().all(|(i, row)| {
                row.len() == i + 1 && row.iter().all(|v| v.is_finite()) && row[i] > 0.0
            })
            && self.posteriors.iter().all(|c| {
                c.mu.len() == latent
                    && c.sigma.len() == latent
                    && c.mu.iter().all(|v| v.is_finite())
                    && c.sigma.iter().all(|v| v.is_finite() && *v >= 0.0)
            })
    }
}

/// The encoder's `(μ, log σ²)` for every grasp of `batches` (inputs as validation sees them),
/// then [`LatentPrior::fit`].
pub fn fit_aggregate_posterior(
    net: &CvaeNet,
    cfg: &CvaeConfig,
    batches: &[Batch],
    device: &Device,
) -> Option<LatentPrior> {
    let device = device.clone().inner();
    let net = net.valid().to_device(&device);
    let (mut mu, mut logvar) = (Vec::new(), Vec::new());
    let rows = |t: Tensor<2>| -> Vec<Vec<f64>> {
        let data = t.into_data();
        let v = data.as_slice::<f32>().expect("f32 posterior");
        v.chunks(cfg.latent)
            .map(|r| r.iter().map(|&x| x as f64).collect())
            .collect()
    };
    for b in batches {
        let fwd = net.forward(cfg, &b.to_tensors(cfg, &device), true);
        mu.extend(rows(fwd.mu));
        logvar.extend(rows(fwd.logvar));
    }
    LatentPrior::fit(&mu, &logvar)
}

/// [`fit_aggregate_posterior`] on [`PRIOR_GRASPS`] of the training grasps `train` (drawn as
/// the held-out grasps are, under the run's seed); `None` (with a warning) when the fit fails.
pub fn fit_on(
    net: &CvaeNet,
    data: &TrainData,
    train: &[usize],
    config: &TrainConfig,
    device: &Device,
) -> Option<LatentPrior> {
    let subset = TrainConfig {
        val_max: PRIOR_GRASPS,
        ..config.clone()
    };
    let batches = validation_batches(data, train, &subset);
    let prior = fit_aggregate_posterior(net, &config.cvae, &batches, device);
    if prior.is_none() {
        tracing::warn!(
            "the aggregate posterior could not be fitted; infer will draw z from N(0, I)"
        );
    }
    prior
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Real;
    use rand::SeedableRng;

    /// Two posteriors N((±1, 0, 0), diag 0.25): m = 0, S = diag(1.25, 0.25, 0.25).
    #[test]
    fn the_fit_is_the_aggregate_posteriors_mean_and_covariance() {
        let mu = vec![vec![1.0, 0.0, 0.0], vec![-1.0, 0.0, 0.0]];
        let lv = vec![vec![(0.25f64).ln(); 3]; 2];
        let p = LatentPrior::fit(&mu, &lv).unwrap();
        assert_eq!(p.grasps, 2);
        assert!(p.mean.iter().all(|m| m.abs() < 1e-12));
        let want: [&[Real]; 3] = [&[1.25f64.sqrt()], &[0.0, 0.5], &[0.0, 0.0, 0.5]];
        for (row, w) in p.scale.iter().zip(want) {
            assert_eq!(row.len(), w.len());
            assert!(
                row.iter().zip(w).all(|(a, b)| (a - b).abs() < 1e-12),
                "{row:?}"
            );
        }
        // Correlated means: L Lᵀ reproduces S = mean(μμᵀ) − mmᵀ + mean(σ²).
        let mu = vec![vec![0.0, 0.0], vec![2.0, 1.0], vec![1.0, 2.0]];
        let lv = vec![vec![0.0, -1.0]; 3];
        let p = LatentPrior::fit(&mu, &lv).unwrap();
        assert!((p.mean[0] - 1.0).abs() < 1e-12 && (p.mean[1] - 1.0).abs() < 1e-12);
        let s = [
            [2.0 / 3.0 + 1.0, 1.0 / 3.0],
            [1.0 / 3.0, 2.0 / 3.0 + (-1.0f64).exp()],
        ];
        let l = &p.scale;
        let llt = [
            [l[0][0] * l[0][0], l[1][0] * l[0][0]],
            [l[1][0] * l[0][0], l[1][0] * l[1][0] + l[1][1] * l[1][1]],
        ];
        for i in 0..2 {
            for j in 0..2 {
                assert!((llt[i][j] - s[i][j]).abs() < 1e-12, "{llt:?} vs {s:?}");
            }
        }
    }

    /// Two kept posteriors N((±1, 0), diag(0.1², 0.2²)): every mixture draw lies near one of
    /// them, each taken about half the time, with its σ; without posteriors the draws stay.
    #[test]
    fn mixture_draws_come_from_the_kept_posteriors() {
        let mu = vec![vec![1.0, 0.0], vec![-1.0, 0.0]];
        let lv = vec![vec![2.0 * 0.1f64.ln(), 2.0 * 0.2f64.ln()]; 2];
        let p = LatentPrior::fit(&mu, &lv).unwrap();
        assert_eq!(p.posteriors.len(), 2);
        assert!((p.posteriors[1].sigma[1] - 0.2).abs() < 1e-6);
        assert!(p.is_valid_for(2));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut z = super::super::data::standard_normal(2 * 20_000, &mut rng);
        p.draw_mixture(&mut z, &mut rng);
        let (mut plus, mut spread) = (0usize, [0.0f64; 2]);
        for row in z.chunks(2) {
            let centre = if row[0] > 0.0 { 1.0 } else { -1.0 };
            plus += usize::from(centre > 0.0);
            spread[0] += (row[0] as Real - centre).powi(2);
            spread[1] += (row[1] as Real).powi(2);
        }
        let n = (z.len() / 2) as Real;
        assert!((plus as Real / n - 0.5).abs() < 0.02, "{plus}");
        assert!(((spread[0] / n).sqrt() - 0.1).abs() < 0.005, "{spread:?}");
        assert!(((spread[1] / n).sqrt() - 0.2).abs() < 0.01, "{spread:?}");
        let mut same = vec![0.5f32; 6];
        LatentPrior::standard(2).draw_mixture(&mut same, &mut rng);
        assert_eq!(same, vec![0.5f32; 6]);
        let mut bad = p.clone();
        bad.posteriors[0].sigma[0] = f32::NAN;
        assert!(!bad.is_valid_for(2));
    }

    #[test]
    fn a_fit_without_a_covariance_is_refused() {
        assert!(LatentPrior::fit(&[], &[]).is_none());
        let nan = vec![vec![Real::NAN, 0.0]];
        assert!(LatentPrior::fit(&nan, &[vec![0.0, 0.0]]).is_none());
        // One point mass: zero covariance, no Cholesky factor.
        let lv = vec![vec![Real::NEG_INFINITY, Real::NEG_INFINITY]];
        assert!(LatentPrior::fit(&[vec![1.0, 2.0]], &lv).is_none());
        assert!(LatentPrior::fit(&[vec![1.0, 2.0]], &[vec![0.0]]).is_none());
    }

    /// N(0, I) leaves the draws' bits alone (old models sample as before); a fitted prior's
    /// draws have its mean and covariance.
    #[test]
    fn draws_have_the_priors_moments() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let eps = super::super::data::standard_normal(3 * 40_000, &mut rng);
        let mut same = eps.clone();
        LatentPrior::standard(3).transform(&mut same);
        assert_eq!(same, eps);
        let p = LatentPrior {
            mean: vec![0.5, -1.0, 2.0],
            scale: vec![vec![0.3], vec![0.1, 2.0], vec![-0.2, 0.4, 0.05]],
            grasps: 1,
            posteriors: Vec::new(),
        };
        assert!(p.is_valid_for(3) && !p.is_valid_for(2));
        let mut z = eps;
        p.transform(&mut z);
        let n = (z.len() / 3) as Real;
        let col = |k: usize| z.iter().skip(k).step_by(3).map(|&v| v as Real);
        let mean: Vec<Real> = (0..3).map(|k| col(k).sum::<Real>() / n).collect();
        for k in 0..3 {
            assert!((mean[k] - p.mean[k]).abs() < 0.03, "{mean:?}");
        }
        let l = |i: usize, j: usize| if j <= i { p.scale[i][j] } else { 0.0 };
        for i in 0..3 {
            for j in 0..3 {
                let want: Real = (0..3).map(|k| l(i, k) * l(j, k)).sum();
                let got = col(i)
                    .zip(col(j))
                    .map(|(a, b)| (a - mean[i]) * (b - mean[j]))
                    .sum::<Real>()
                    / n;
                assert!(
                    (got - want).abs() < 0.05 * (1.0 + want.abs()),
                    "{i}{j}: {got} vs {want}"
                );
            }
        }
    }
}
