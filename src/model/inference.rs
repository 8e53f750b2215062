//! [`Proposer`]: a trained CVAE decoder that proposes fingertip positions for a cloud.

use super::config::CvaeConfig;
use super::cvae::CvaeNet;
use super::data::{standard_normal, subsample_centred, Batch, GroupedCloud};
use super::prior::LatentPrior;
use super::store::{load_model, ModelFile};
use super::{cpu_device, validate_cloud, ModelError};
use crate::math::{Point3, Vec3};
use burn::module::Module;
use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// Latent samples decoded per forward pass (bounds memory for large `n`).
const CHUNK: usize = 64;

/// A loaded model that samples `P ~ D(P | Ô, z)`, `z ~ N(0, I)` (paper §3.3.2, inference), or
/// `z` from the model's fitted prior ([`Proposer::with_fitted_prior`], [`super::prior`]) or
/// its training posteriors ([`Proposer::with_posterior_mixture`], `infer`'s default).
#[derive(Debug, Clone)]
pub struct Proposer {
    file: ModelFile,
    net: CvaeNet,
    device: Device,
    prior: LatentPrior,
    /// Draw from `prior`'s kept posteriors ([`LatentPrior::draw_mixture`]) instead of its
    /// Gaussian.
    mixture: bool,
}

impl Proposer {
    /// Loads a model folder written by `train --out DIR`, on the CPU backend.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        Self::load_on(dir, &cpu_device())
    }

    /// Loads a model folder on `device`.
    pub fn load_on(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let device = device.clone().inner();
        let (file, net) = load_model(dir, &device)?;
        Ok(Self {
            prior: LatentPrior::standard(file.cvae.latent),
            mixture: false,
            file,
            net: net.valid(),
            device,
        })
    }

    /// Wraps an in-memory network (e.g. right after training).
    pub fn from_net(file: ModelFile, net: &CvaeNet, device: &Device) -> Self {
        let device = device.clone().inner();
        Self {
            prior: LatentPrior::standard(file.cvae.latent),
            mixture: false,
            file,
            net: net.valid().to_device(&device),
            device,
        }
    }

    /// The same model drawing `z` from `prior` (e.g. [`LatentPrior::standard`], the paper's).
    ///
    /// # Panics
    /// When `prior` does not have the model's latent dimensions.
    pub fn with_prior(mut self, prior: LatentPrior) -> Self {
        assert!(
            prior.is_valid_for(self.file.cvae.latent),
            "a prior of {} dimensions for a latent of {}",
            prior.dims(),
            self.file.cvae.latent
        );
        self.prior = prior;
        self.mixture = false;
        self
    }

    /// The same model drawing `z` from the aggregate posterior itself, the mixture of the
    /// training posteriors `train` kept ([`LatentPrior::draw_mixture`]), when its config.json
    /// has them; else unchanged.
    pub fn with_posterior_mixture(self) -> Self {
        match self.file.latent_prior.clone() {
            Some(p) if !p.posteriors.is_empty() => {
                let mut s = self.with_prior(p);
                s.mixture = true;
                s
            }
            _ => self,
        }
    }

    /// The same model drawing `z` from the prior `train` fitted to its training set's
    /// aggregate posterior ([`super::prior`]), when its config.json has one; else unchanged.
    pub fn with_fitted_prior(self) -> Self {
        match self.file.latent_prior.clone() {
            Some(p) => self.with_prior(p),
            None => self,
        }
    }

    /// The prior `z` is drawn from.
    pub fn prior(&self) -> &LatentPrior {
        &self.prior
    }

    /// The model's config file contents.
    pub fn model_file(&self) -> &ModelFile {
        &self.file
    }

    /// The network's shape.
    pub fn config(&self) -> &CvaeConfig {
        &self.file.cvae
    }

    /// `n` fingertip triples (thumb, index, middle) for the cloud `points`/`normals` (world
    /// frame), in the world frame.
    ///
    /// The cloud is subsampled to the model's `num_points` and centred on the subset's
    /// centroid; the decoder's output is moved back by that centroid. Same inputs and `seed` →
    /// same output (the subset and every `z` come from one ChaCha8 stream).
    ///
    /// # Example
    /// ```
    /// use dexgrasp::math::{Point3, Vec3};
    /// use dexgrasp::model::Proposer;
    ///
    /// // The shipped model, drawing z from its training posteriors as `infer` does, and a
    /// // soup can on the table: the side of a cylinder of radius 3.4 cm and height 10 cm,
    /// // normals pointing out.
    /// let proposer = Proposer::load("data/model".as_ref())?.with_posterior_mixture();
    /// let (mut points, mut normals) = (Vec::new(), Vec::new());
    /// for i in 0..64 {
    ///     let a = std::f64::consts::TAU * i as f64 / 64.0;
    ///     for j in 0..32 {
    ///         points.push(Point3::new(0.034 * a.cos(), 0.034 * a.sin(), 0.1 * (j as f64 + 0.5) / 32.0));
    ///         normals.push(Vec3::new(a.cos(), a.sin(), 0.0));
    ///     }
    /// }
    /// let tips = proposer.sample(&points, &normals, 8, 0)?;
    /// assert_eq!(tips.len(), 8);
    /// assert_eq!(tips, proposer.sample(&points, &normals, 8, 0)?);
    /// // Every proposed fingertip lies near the can: within 3 cm of its side.
    /// for p in tips.iter().flatten() {
    ///     let off_side = (p.coords.xy().norm() - 0.034).abs();
    ///     assert!(off_side < 0.03, "{p:?}");
    /// }
    /// # Ok::<(), dexgrasp::model::ModelError>(())
    /// ```
    pub fn sample(
        &self,
        points: &[Point3],
        normals: &[Vec3],
        n: usize,
        seed: u64,
    ) -> Result<Vec<[Point3; 3]>, ModelError> {
        validate_cloud(points, normals)?;
        let cfg = self.config();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (cloud, centroid) = subsample_centred(points, normals, cfg.num_points, &mut rng);
        let grouped = GroupedCloud::new(cloud, cfg);
        let mut eps = standard_normal(n * cfg.latent, &mut rng);
        if self.mixture {
            self.prior.draw_mixture(&mut eps, &mut rng);
        } else {
            self.prior.transform(&mut eps);
        }
        let mut out = Vec::with_capacity(n);
        for eps in eps.chunks(CHUNK * cfg.latent) {
            let m = eps.len() / cfg.latent;
            let batch = Batch {
                clouds: vec![grouped.clone()],
                cloud_of: vec![0; m],
                grasps: Vec::new(),
                eps: eps.to_vec(),
            };
            let tensors = batch.to_tensors(cfg, &self.device);
            let p = self.net.sample(cfg, &tensors).into_data();
            let p = p.as_slice::<f32>().expect("f32 output");
            for row in p.chunks(9) {
                let tip = |k: usize| {
                    Point3::new(
                        row[3 * k] as f64 + centroid[0],
                        row[3 * k + 1] as f64 + centroid[1],
                        row[3 * k + 2] as f64 + centroid[2],
                    )
                };
                out.push([tip(0), tip(1), tip(2)]);
            }
        }
        Ok(out)
    }
}
