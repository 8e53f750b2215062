//! The conditional VAE of paper §3.3.2: an encoder `E(z | P̄, Ô)` and a decoder `D(P | Ô, z)`,
//! both on PointNet++, trained with Eq. (3).

use super::config::{CvaeConfig, Variant};
use super::data::{BatchTensors, CloudTensors};
use super::pointnet2::{Mlp, PointNet2};
use burn::prelude::*;
use rand::Rng;

/// Weight of the L1 reconstruction term in Eq. (3) (the original code's value).
pub const RECON_WEIGHT: f32 = 10.0;
/// Weight `α` of the KL term in Eq. (3) (the original code's value; `train --kl-weight`
/// overrides it).
pub const KL_WEIGHT: f32 = 0.01;

/// The CVAE network. Which parts exist depends on [`Variant`]:
/// - `PerGrasp`: `encoder_cloud` (conditioned on the grasp) and `decoder_cloud` (conditioned
///   on `z`), each followed by its head on the global feature;
/// - `SharedCloud`: one unconditioned `shared_cloud`; the heads take `[global feature, grasp]`
///   and `[global feature, z]`.
#[derive(Module, Debug)]
pub struct CvaeNet {
    encoder_cloud: Option<PointNet2>,
    decoder_cloud: Option<PointNet2>,
    shared_cloud: Option<PointNet2>,
    /// Global feature (+ grasp) → `[μ, log σ²]`.
    encoder_head: Mlp,
    /// Global feature (+ z) → 9 fingertip coordinates in units of `length_scale`.
    decoder_head: Mlp,
}

/// Forward results of one training batch.
#[derive(Debug, Clone)]
pub struct Forward {
    /// `[B, 9]` predicted fingertips, metres, network frame.
    pub prediction: Tensor<2>,
    /// `[B, latent]` posterior means.
    pub mu: Tensor<2>,
    /// `[B, latent]` posterior log-variances.
    pub logvar: Tensor<2>,
}

impl CvaeNet {
    /// A freshly initialised network; `rng` fixes every weight.
    pub fn new(config: &CvaeConfig, rng: &mut impl Rng, device: &Device) -> Self {
        let sa = &config.set_abstraction;
        let g = config.global_width();
        let eps = config.norm_epsilon;
        let l = config.latent;
        match config.variant {
            Variant::PerGrasp => Self {
                encoder_cloud: Some(PointNet2::new(sa, 9, eps, rng, device)),
                decoder_cloud: Some(PointNet2::new(sa, l, eps, rng, device)),
                shared_cloud: None,
                encoder_head: Mlp::new(g, &config.fc, 2 * l, eps, rng, device),
                decoder_head: Mlp::new(g, &config.fc, 9, eps, rng, device),
            },
            Variant::SharedCloud => Self {
                encoder_cloud: None,
                decoder_cloud: None,
                shared_cloud: Some(PointNet2::new(sa, 0, eps, rng, device)),
                encoder_head: Mlp::new(g + 9, &config.fc, 2 * l, eps, rng, device),
                decoder_head: Mlp::new(g + l, &config.fc, 9, eps, rng, device),
            },
        }
    }

    /// The global feature of each cloud of `clouds` (SharedCloud).
    fn shared_features(&self, clouds: &CloudTensors) -> Tensor<2> {
        let net = self.shared_cloud.as_ref().expect("SharedCloud network");
        net.forward(clouds.normals.clone(), &clouds.levels, None)
    }

    /// `E(z | P̄, Ô)`: `grasp` `[B, 9]` in units of `length_scale` → `(μ, log σ²)`.
    fn encode(
        &self,
        batch: &BatchTensors,
        shared: Option<&Tensor<2>>,
        grasp: Tensor<2>,
        latent: usize,
    ) -> (Tensor<2>, Tensor<2>) {
        let out = match (&self.encoder_cloud, shared) {
            (Some(net), _) => {
                let f = net.forward(
                    batch.clouds.normals.clone(),
                    &batch.clouds.levels,
                    Some(&grasp),
                );
                self.encoder_head.forward(f)
            }
            (None, Some(f)) => self
                .encoder_head
                .forward(Tensor::cat(vec![f.clone(), grasp], 1)),
            (None, None) => unreachable!("SharedCloud encode needs the shared feature"),
        };
        let mu = out.clone().narrow(1, 0, latent);
        let logvar = out.narrow(1, latent, latent);
        (mu, logvar)
    }

    /// `D(P | Ô, z)`: `z` `[B, latent]` → `[B, 9]` fingertips in units of `length_scale`.
    fn decode(&self, batch: &BatchTensors, shared: Option<&Tensor<2>>, z: Tensor<2>) -> Tensor<2> {
        match (&self.decoder_cloud, shared) {
            (Some(net), _) => {
                let f = net.forward(batch.clouds.normals.clone(), &batch.clouds.levels, Some(&z));
                self.decoder_head.forward(f)
            }
            (None, Some(f)) => self
                .decoder_head
                .forward(Tensor::cat(vec![f.clone(), z], 1)),
            (None, None) => unreachable!("SharedCloud decode needs the shared feature"),
        }
    }

    fn shared_per_grasp(&self, config: &CvaeConfig, batch: &BatchTensors) -> Option<Tensor<2>> {
        (config.variant == Variant::SharedCloud).then(|| {
            self.shared_features(&batch.clouds)
                .select(0, batch.cloud_of.clone())
        })
    }

    /// Encoder then decoder on a training batch: `z = μ + σ ε` with the batch's `ε`
    /// (`use_mean` takes `z = μ`, for validation).
    pub fn forward(&self, config: &CvaeConfig, batch: &BatchTensors, use_mean: bool) -> Forward {
        let s = config.length_scale;
        let target = batch.grasps.clone().expect("a training batch has grasps");
        let shared = self.shared_per_grasp(config, batch);
        let (mu, logvar) = self.encode(batch, shared.as_ref(), target.div_scalar(s), config.latent);
        let z = if use_mean {
            mu.clone()
        } else {
            mu.clone() + logvar.clone().mul_scalar(0.5).exp() * batch.eps.clone()
        };
        let prediction = self.decode(batch, shared.as_ref(), z).mul_scalar(s);
        Forward {
            prediction,
            mu,
            logvar,
        }
    }

    /// The decoder alone with `z = ε` (inference): `[B, 9]` fingertips, metres, network frame.
    pub fn sample(&self, config: &CvaeConfig, batch: &BatchTensors) -> Tensor<2> {
        let shared = self.shared_per_grasp(config, batch);
        self.decode(batch, shared.as_ref(), batch.eps.clone())
            .mul_scalar(config.length_scale)
    }
}

/// The two terms of Eq. (3) for a batch, and their weighted sum.
#[derive(Debug, Clone)]
pub struct Loss {
    /// `10 · L_rec + α · D_KL`, a scalar tensor `[1]`.
    pub total: Tensor<1>,
    /// `L_rec`: mean absolute coordinate error, metres.
    pub recon: Tensor<1>,
    /// `D_KL`: mean over the batch of the KL divergence to `N(0, I)`, nats.
    pub kl: Tensor<1>,
}

/// Eq. (3): `L = 10 · L_rec(P, P̄) + α · D_KL(E(z | P̄, Ô) ‖ N(0, I))`, `α = kl_weight`
/// ([`KL_WEIGHT`] in the original code).
///
/// # Math
/// `L_rec = mean |P − P̄|` over the batch and the 9 coordinates (the element-wise L1 norm,
/// averaged as the original code does); for a diagonal Gaussian posterior `N(μ, diag σ²)`,
/// `D_KL = −½ Σ_j (1 + log σ_j² − μ_j² − σ_j²)`, averaged over the batch. `L_rec` is in
/// metres, so `α` prices a nat of latent information at `α / 10` metres of mean error.
pub fn loss(forward: &Forward, target: Tensor<2>, kl_weight: f32) -> Loss {
    let recon = (forward.prediction.clone() - target).abs().mean();
    let kl = kl_divergence(forward.mu.clone(), forward.logvar.clone());
    let total = recon.clone().mul_scalar(RECON_WEIGHT) + kl.clone().mul_scalar(kl_weight);
    Loss { total, recon, kl }
}

/// `D_KL(N(μ, diag e^{logvar}) ‖ N(0, I)) = −½ Σ_j (1 + logvar_j − μ_j² − e^{logvar_j})`,
/// averaged over the batch rows. `mu`, `logvar`: `[B, latent]`. Returns `[1]`.
pub fn kl_divergence(mu: Tensor<2>, logvar: Tensor<2>) -> Tensor<1> {
    let per_row = (logvar.clone().add_scalar(1.0) - mu.powi_scalar(2) - logvar.exp())
        .sum_dim(1)
        .mul_scalar(-0.5);
    per_row.mean()
}

/// Mean distance between predicted and target fingertips, `[B, 9]` each, in the units given.
pub fn fingertip_distance_sum(prediction: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let [b, _] = prediction.dims();
    let d: Tensor<3> = (prediction - target).reshape([b, 3, 3]);
    d.powi_scalar(2).sum_dim(2).sqrt().sum()
}
