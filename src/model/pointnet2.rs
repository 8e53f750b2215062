//! PointNet++ set abstraction (Qi et al. 2017) as burn modules.
//!
//! A level takes `N` points with features `f_j` and picks `S` centroids `c_i` (FPS) and `K`
//! neighbours `j ∈ B(i)` each (ball query), both precomputed by [`super::sampling`]. Its output
//! for centroid `i` is
//!
//! `g_i = max_{j ∈ B(i)} MLP([ (x_j − c_i)/r , f_j , u ])`
//!
//! where `r` is the level's radius and `u` an optional per-cloud conditioning vector (the
//! grasp in the CVAE encoder, the latent in its decoder, as the original code appends them to
//! every point). The global level has one centroid at the origin and every point as neighbour.
//!
//! # Restructuring (exact)
//! The first MLP layer is linear, `W [Δx, f, u] + b = W_x Δx + W_f f_j + W_u u + b`, so the
//! `W_f f_j` term is computed once per point and then gathered (`select`) for every group it
//! belongs to, and `W_u u` once per cloud; the concatenated `S·K` row input is never built.
//! The gathers run inside autodiff, the index tables outside it.
//!
//! # Deviation
//! Layer normalisation replaces the original batch normalisation: it needs no running
//! statistics, so training and inference compute the same function and one grasp's output does
//! not depend on the others in its batch.

use super::config::SetAbstractionConfig;
use super::fused::{group_max, layer_norm_relu};
use burn::module::Param;
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::prelude::*;
use rand::Rng;

/// A fully connected layer with PyTorch's default initialisation, `U(−1/√d_in, 1/√d_in)` for
/// weights and bias, drawn from `rng` (so a seed fixes the whole network).
pub fn dense(d_in: usize, d_out: usize, bias: bool, rng: &mut impl Rng, device: &Device) -> Linear {
    dense_block(d_in, d_out, d_in, bias, rng, device)
}

/// The `d_in` input columns of a layer whose full fan-in is `fan_in`, initialised as that layer.
fn dense_block(
    d_in: usize,
    d_out: usize,
    fan_in: usize,
    bias: bool,
    rng: &mut impl Rng,
    device: &Device,
) -> Linear {
    let k = 1.0 / (fan_in as f32).sqrt();
    let mut draw = |n: usize| {
        (0..n)
            .map(|_| rng.random_range(-k..k))
            .collect::<Vec<f32>>()
    };
    let weight = Param::from_tensor(Tensor::from_data(
        TensorData::new(draw(d_in * d_out), [d_in, d_out]),
        device,
    ));
    let bias = bias.then(|| {
        Param::from_tensor(Tensor::from_data(
            TensorData::new(draw(d_out), [d_out]),
            device,
        ))
    });
    Linear { weight, bias }
}

fn norm(width: usize, epsilon: f64, device: &Device) -> LayerNorm {
    LayerNormConfig::new(width)
        .with_epsilon(epsilon)
        .init(device)
}

/// One level's precomputed grouping for a batch of `clouds` clouds, as tensors.
#[derive(Debug, Clone)]
pub struct LevelTensors {
    /// Row indices into the previous level's `[clouds·N, C]` feature matrix, `[clouds·S·K]`;
    /// `None` for the global level (every point, in order).
    pub neighbours: Option<Tensor<1, Int>>,
    /// Scaled offsets `(x_j − c_i)/r`, `[clouds·S·K, 3]`.
    pub offsets: Tensor<2>,
    /// Centroids per cloud `S`.
    pub centroids: usize,
    /// Neighbours per centroid `K`.
    pub samples: usize,
}

/// One set-abstraction level: a shared MLP over each group, then a max over the group.
#[derive(Module, Debug)]
pub struct SetAbstraction {
    /// First layer, the point-feature part `W_f` (with the bias).
    feature_in: Linear,
    /// First layer, the offset part `W_x`.
    offset_in: Linear,
    /// First layer, the conditioning part `W_u` (levels that take one).
    cond_in: Option<Linear>,
    /// The remaining layers.
    layers: Vec<Linear>,
    /// One normalisation per layer, first included.
    norms: Vec<LayerNorm>,
    /// The normalisations' `ε` (a constant, not saved with the weights).
    epsilon: f64,
}

impl SetAbstraction {
    /// A level with `d_feature` input features per point and `d_cond` conditioning inputs.
    pub fn new(
        config: &SetAbstractionConfig,
        d_feature: usize,
        d_cond: usize,
        epsilon: f64,
        rng: &mut impl Rng,
        device: &Device,
    ) -> Self {
        // Blocks of one linear map on the concatenation [Δx, f, u], initialised with its fan-in.
        let fan_in = 3 + d_feature + d_cond;
        let w0 = config.mlp[0];
        let feature_in = dense_block(d_feature, w0, fan_in, true, rng, device);
        let offset_in = dense_block(3, w0, fan_in, false, rng, device);
        let cond_in = (d_cond > 0).then(|| dense_block(d_cond, w0, fan_in, false, rng, device));
        let layers = config
            .mlp
            .windows(2)
            .map(|w| dense(w[0], w[1], true, rng, device))
            .collect();
        let norms = config
            .mlp
            .iter()
            .map(|&w| norm(w, epsilon, device))
            .collect();
        Self {
            feature_in,
            offset_in,
            cond_in,
            layers,
            norms,
            epsilon,
        }
    }

    /// `features`: `[clouds·N, C_in]`; `cond`: `[clouds, d_cond]`. Returns `[clouds·S, C_out]`.
    pub fn forward(
        &self,
        features: Tensor<2>,
        level: &LevelTensors,
        cond: Option<&Tensor<2>>,
    ) -> Tensor<2> {
        let projected = self.feature_in.forward(features);
        let gathered = match &level.neighbours {
            Some(idx) => projected.select(0, idx.clone()),
            None => projected,
        };
        let h = gathered + self.offset_in.forward(level.offsets.clone());
        let [rows, w0] = h.dims();
        let group = level.centroids * level.samples;
        let clouds = rows / group;
        let mut h: Tensor<3> = h.reshape([clouds, group, w0]);
        if let (Some(lin), Some(u)) = (&self.cond_in, cond) {
            h = h + lin.forward(u.clone()).unsqueeze_dim(1);
        }
        let mut h = layer_norm_relu(h, &self.norms[0], self.epsilon);
        for (lin, ln) in self.layers.iter().zip(&self.norms[1..]) {
            h = layer_norm_relu(lin.forward(h), ln, self.epsilon);
        }
        let w = h.dims()[2];
        group_max(h.reshape([clouds * level.centroids, level.samples, w]))
    }
}

/// A stack of set-abstraction levels ending in the global one: cloud → global feature.
#[derive(Module, Debug)]
pub struct PointNet2 {
    levels: Vec<SetAbstraction>,
}

impl PointNet2 {
    /// Input features per point are the 3 normal components; `d_cond` conditioning inputs enter
    /// the first level.
    pub fn new(
        config: &[SetAbstractionConfig],
        d_cond: usize,
        epsilon: f64,
        rng: &mut impl Rng,
        device: &Device,
    ) -> Self {
        let mut d_feature = 3;
        let mut levels = Vec::with_capacity(config.len());
        for (i, sa) in config.iter().enumerate() {
            levels.push(SetAbstraction::new(
                sa,
                d_feature,
                if i == 0 { d_cond } else { 0 },
                epsilon,
                rng,
                device,
            ));
            d_feature = *sa.mlp.last().expect("validated config");
        }
        Self { levels }
    }

    /// `normals`: `[clouds·N, 3]`, `levels`: one grouping per level, `cond`: `[clouds, d_cond]`.
    /// Returns the global feature `[clouds, C]`.
    pub fn forward(
        &self,
        normals: Tensor<2>,
        levels: &[LevelTensors],
        cond: Option<&Tensor<2>>,
    ) -> Tensor<2> {
        let mut f = normals;
        for (i, (sa, level)) in self.levels.iter().zip(levels).enumerate() {
            f = sa.forward(f, level, if i == 0 { cond } else { None });
        }
        f
    }
}

/// Fully connected layers with normalisation and ReLU, then a linear output layer.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    norms: Vec<LayerNorm>,
    out: Linear,
    /// The normalisations' `ε` (a constant, not saved with the weights).
    epsilon: f64,
}

impl Mlp {
    /// `d_in → hidden[0] → … → hidden[last] → d_out`.
    pub fn new(
        d_in: usize,
        hidden: &[usize],
        d_out: usize,
        epsilon: f64,
        rng: &mut impl Rng,
        device: &Device,
    ) -> Self {
        let mut widths = vec![d_in];
        widths.extend_from_slice(hidden);
        let layers = widths
            .windows(2)
            .map(|w| dense(w[0], w[1], true, rng, device))
            .collect();
        let norms = hidden.iter().map(|&w| norm(w, epsilon, device)).collect();
        let out = dense(*widths.last().expect("d_in"), d_out, true, rng, device);
        Self {
            layers,
            norms,
            out,
            epsilon,
        }
    }

    /// `[B, d_in] → [B, d_out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut h = x;
        for (lin, ln) in self.layers.iter().zip(&self.norms) {
            h = layer_norm_relu(lin.forward(h), ln, self.epsilon);
        }
        self.out.forward(h)
    }
}
