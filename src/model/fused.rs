//! Two operations of every set-abstraction level with their backward passes written out:
//! layer normalisation followed by ReLU, and the max over each group.
//!
//! burn's autodiff differentiates `layer_norm` through its decomposition (mean, subtract,
//! square, mean, add, sqrt, divide, scale, shift), then the ReLU: ten element-wise passes
//! forward, each recorded for the backward pass, which runs about twenty more; and `max_dim`
//! over the group axis runs a scalar arg-max. On the CPU backend those passes, not the matrix
//! products, took most of a training step. Here the normalisation runs in one pass per row
//! forward and one backward, and the max in one pass each way.
//!
//! # Math
//! For a row `x ∈ ℝʷ`: `μ = mean(x)`, `σ² = mean((x − μ)²)`, `r = 1/√(σ² + ε)`,
//! `x̂ = (x − μ) r`, `a = γ ⊙ x̂ + β`, `y = max(a, 0)`. Given `∂L/∂y = g`, with
//! `g' = g ⊙ [a > 0]` and `h = γ ⊙ g'`:
//!
//! `∂L/∂β = Σ_rows g'`, `∂L/∂γ = Σ_rows g' ⊙ x̂`, `∂L/∂x = r (h − mean(h) − x̂ mean(h ⊙ x̂))`.
//!
//! (The last is the Jacobian of `x ↦ x̂`, `r (I − 11ᵀ/w − x̂x̂ᵀ/w)`, which is symmetric, applied
//! to `h`.) The subgradient at `a = 0` is taken as 0, as burn's `relu` does. The backward pass
//! keeps `x`, `μ` and `r` and recomputes `x̂` per row. The group max `m_c = max_k h_{k,c}`
//! sends `∂L/∂m_c` to the first maximal `k`.
//!
//! # Where they run
//! On burn's `flex` CPU backend with f32 tensors, with or without autodiff (no gradient
//! checkpointing). Anything else (a GPU backend, other dtypes, a mix of tracked and untracked
//! inputs) takes burn's own `relu(layer_norm(x))` and `max_dim`, which compute the same
//! functions; the tests compare the two, values and gradients.
//!
//! Rows are split into fixed chunks, and the per-chunk sums of `∂L/∂γ`, `∂L/∂β` are added in
//! chunk order, so the result does not depend on the thread count.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::{Autodiff, BackendTypes, Flex, TensorMetadata};
use burn::nn::LayerNorm;
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::{DType, Shape};
use rayon::prelude::*;

/// Rows per parallel chunk (fixed, so sums are added in the same order on any thread count).
const CHUNK_ROWS: usize = 256;

/// `relu(layer_norm(x))` over the last dimension with `norm`'s `γ`, `β` and `epsilon` (which
/// must be the `epsilon` `norm` was built with; [`LayerNorm`] does not expose it): the fused
/// operation where it runs, burn's composition elsewhere.
pub fn layer_norm_relu<const D: usize>(x: Tensor<D>, norm: &LayerNorm, epsilon: f64) -> Tensor<D> {
    match fused_layer_norm_relu(x.clone(), norm, epsilon) {
        Some(y) => y,
        None => relu(norm.forward(x)),
    }
}

/// The fused `relu(layer_norm(x))`, or `None` where it does not run (see the module docs).
pub fn fused_layer_norm_relu<const D: usize>(
    x: Tensor<D>,
    norm: &LayerNorm,
    epsilon: f64,
) -> Option<Tensor<D>> {
    let gamma = norm.gamma.val();
    let beta = norm.beta.as_ref()?.val();
    let dims = x.dims();
    if x.dtype() != DType::F32 || dims[D - 1] != gamma.dims()[0] || dims[D - 1] == 0 {
        return None;
    }
    let eps = epsilon as f32;
    let tracked = (
        x.clone().try_into_primitive::<Autodiff<Flex>>(),
        gamma.clone().try_into_primitive::<Autodiff<Flex>>(),
        beta.clone().try_into_primitive::<Autodiff<Flex>>(),
    );
    if let (Ok(x), Ok(g), Ok(b)) = tracked {
        if [&x, &g, &b]
            .iter()
            .all(|t| t.primitive().dtype() == DType::F32)
        {
            return Some(Tensor::from_primitive::<Autodiff<Flex>>(forward_autodiff(
                x, g, b, eps,
            )));
        }
        return None;
    }
    let plain = (
        x.try_into_primitive::<Flex>(),
        gamma.try_into_primitive::<Flex>(),
        beta.try_into_primitive::<Flex>(),
    );
    match plain {
        (Ok(x), Ok(g), Ok(b)) if [&x, &g, &b].iter().all(|t| t.dtype() == DType::F32) => {
            Some(Tensor::from_primitive::<Flex>(forward(&x, &g, &b, eps).0))
        }
        _ => None,
    }
}

/// The backward pass of [`layer_norm_relu`] (see the module docs for the formulas).
#[derive(Debug)]
struct LayerNormReluBackward;

/// What the backward pass needs: the input `x` (alive anyway: it is the previous layer's
/// output), `μ` and `r` per row, `γ` and `β`. `x̂` is recomputed per row rather than stored,
/// which saves a write and a read of a tensor the size of `x`.
#[derive(Debug, Clone)]
struct Saved {
    input: FlexTensor,
    moments: std::sync::Arc<Vec<[f32; 2]>>,
    gamma: FlexTensor,
    beta: FlexTensor,
}

impl Backward<Flex, 3> for LayerNormReluBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Saved, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node);
        let [node_x, node_gamma, node_beta] = ops.parents;
        let s = ops.state;
        let (dx, dgamma, dbeta) = backward(&grad, &s);
        let w = s.gamma.shape().num_elements();
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, tensor(dx, grad.shape()));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, tensor(dgamma, Shape::new([w])));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, tensor(dbeta, Shape::new([w])));
        }
    }
}

type AdTensor = <Autodiff<Flex> as BackendTypes>::FloatTensorPrimitive;

fn forward_autodiff(x: AdTensor, gamma: AdTensor, beta: AdTensor, eps: f32) -> AdTensor {
    let prep = LayerNormReluBackward
        .prepare::<NoCheckpointing>([x.node(), gamma.node(), beta.node()])
        .compute_bound()
        .stateful();
    let (y, moments) = forward(x.primitive(), gamma.primitive(), beta.primitive(), eps);
    match prep {
        OpsKind::Tracked(prep) => prep.finish(
            Saved {
                input: x.into_primitive(),
                moments: std::sync::Arc::new(moments),
                gamma: gamma.into_primitive(),
                beta: beta.into_primitive(),
            },
            y,
        ),
        OpsKind::UnTracked(prep) => prep.finish(y),
    }
}

fn tensor(values: Vec<f32>, shape: Shape) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// The f32 values of `t` in row-major order (copied only when `t` is a strided view).
fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(v) => std::borrow::Cow::Borrowed(v),
        None => std::borrow::Cow::Owned(
            t.to_contiguous()
                .as_slice::<f32>()
                .expect("a contiguous f32 tensor")
                .to_vec(),
        ),
    }
}

/// `y` and `(μ, r)` for every row of `x` (last dimension = `γ`'s length).
fn forward(
    x: &FlexTensor,
    gamma: &FlexTensor,
    beta: &FlexTensor,
    eps: f32,
) -> (FlexTensor, Vec<[f32; 2]>) {
    let shape = x.shape();
    let xs = values(x);
    let g = values(gamma);
    let b = values(beta);
    let w = g.len();
    let rows = xs.len() / w;
    let mut y = vec![0.0f32; xs.len()];
    let mut moments = vec![[0.0f32; 2]; rows];
    y.par_chunks_mut(CHUNK_ROWS * w)
        .zip(moments.par_chunks_mut(CHUNK_ROWS))
        .zip(xs.par_chunks(CHUNK_ROWS * w))
        .for_each(|((y, moments), xs)| {
            for ((y, m), x) in y
                .chunks_exact_mut(w)
                .zip(moments.iter_mut())
                .zip(xs.chunks_exact(w))
            {
                let mean = sum(x) / w as f32;
                for (c, &v) in y.iter_mut().zip(x) {
                    *c = v - mean;
                }
                let r = 1.0 / (dot(y, y) / w as f32 + eps).sqrt();
                for ((y, &g), &b) in y.iter_mut().zip(&*g).zip(&*b) {
                    *y = (g * (*y * r) + b).max(0.0);
                }
                *m = [mean, r];
            }
        });
    (tensor(y, shape), moments)
}

/// `(∂L/∂x, ∂L/∂γ, ∂L/∂β)` from `∂L/∂y` (see the module docs).
fn backward(grad: &FlexTensor, s: &Saved) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let gy = values(grad);
    let xs = values(&s.input);
    let g = values(&s.gamma);
    let b = values(&s.beta);
    let w = g.len();
    let mut dx = vec![0.0f32; gy.len()];
    let partial: Vec<Vec<f32>> = dx
        .par_chunks_mut(CHUNK_ROWS * w)
        .zip(gy.par_chunks(CHUNK_ROWS * w))
        .zip(xs.par_chunks(CHUNK_ROWS * w))
        .zip(s.moments.par_chunks(CHUNK_ROWS))
        .map(|(((dx, gy), xs), moments)| {
            // [∂L/∂γ | ∂L/∂β] over this chunk's rows.
            let mut sums = vec![0.0f32; 2 * w];
            let (sum_g, sum_b) = sums.split_at_mut(w);
            let mut h = vec![0.0f32; w];
            let mut xhat = vec![0.0f32; w];
            for (((dx, gy), x), &[mean, r]) in dx
                .chunks_exact_mut(w)
                .zip(gy.chunks_exact(w))
                .zip(xs.chunks_exact(w))
                .zip(moments)
            {
                for ((((((h, n), &x), &gy), &g), &b), (sg, sb)) in h
                    .iter_mut()
                    .zip(xhat.iter_mut())
                    .zip(x)
                    .zip(gy)
                    .zip(&*g)
                    .zip(&*b)
                    .zip(sum_g.iter_mut().zip(sum_b.iter_mut()))
                {
                    *n = (x - mean) * r;
                    let gp = if g * *n + b > 0.0 { gy } else { 0.0 };
                    *sg += gp * *n;
                    *sb += gp;
                    *h = g * gp;
                }
                let mean_h = sum(&h) / w as f32;
                let mean_hx = dot(&h, &xhat) / w as f32;
                for ((dx, &h), &n) in dx.iter_mut().zip(&h).zip(&xhat) {
                    *dx = r * (h - mean_h - n * mean_hx);
                }
            }
            sums
        })
        .collect();
    let mut total = vec![0.0f32; 2 * w];
    for p in &partial {
        for (t, v) in total.iter_mut().zip(p) {
            *t += v;
        }
    }
    let dbeta = total.split_off(w);
    (dx, total, dbeta)
}

/// `g_{b,c} = max_k h_{b,k,c}` for `h` `[B, K, C]`: the max over each group of a set-abstraction
/// level, `[B, C]`. The gradient goes to the first maximal `k` of each `(b, c)` (a subgradient,
/// as burn's `max_dim` takes one); fused on flex, burn's `max_dim` elsewhere.
pub fn group_max(h: Tensor<3>) -> Tensor<2> {
    let [groups, _, width] = h.dims();
    match fused_group_max(h.clone()) {
        Some(g) => g,
        None => h.max_dim(1).reshape([groups, width]),
    }
}

/// The fused [`group_max`], or `None` where it does not run.
pub fn fused_group_max(h: Tensor<3>) -> Option<Tensor<2>> {
    let [groups, samples, width] = h.dims();
    if h.dtype() != DType::F32 || samples == 0 {
        return None;
    }
    if let Ok(t) = h.clone().try_into_primitive::<Autodiff<Flex>>() {
        if t.primitive().dtype() != DType::F32 {
            return None;
        }
        let prep = GroupMaxBackward
            .prepare::<NoCheckpointing>([t.node()])
            .compute_bound()
            .stateful();
        let (out, argmax) = max_forward(t.primitive(), groups, samples, width);
        let out = match prep {
            OpsKind::Tracked(prep) => {
                prep.finish((std::sync::Arc::new(argmax), [groups, samples, width]), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(out),
        };
        return Some(Tensor::from_primitive::<Autodiff<Flex>>(out));
    }
    match h.try_into_primitive::<Flex>() {
        Ok(t) if t.dtype() == DType::F32 => Some(Tensor::from_primitive::<Flex>(
            max_forward(&t, groups, samples, width).0,
        )),
        _ => None,
    }
}

/// The backward pass of [`group_max`]: the gradient goes to the recorded `k` of each `(b, c)`.
#[derive(Debug)]
struct GroupMaxBackward;

impl Backward<Flex, 1> for GroupMaxBackward {
    type State = (std::sync::Arc<Vec<u32>>, [usize; 3]);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node);
        let [node] = ops.parents;
        let Some(node) = node else { return };
        let (argmax, [_, samples, width]) = ops.state;
        let gy = values(&grad);
        let mut dh = vec![0.0f32; gy.len() * samples];
        dh.par_chunks_mut(CHUNK_ROWS * samples * width)
            .zip(gy.par_chunks(CHUNK_ROWS * width))
            .zip(argmax.par_chunks(CHUNK_ROWS * width))
            .for_each(|((dh, gy), argmax)| {
                for ((dh, gy), argmax) in dh
                    .chunks_exact_mut(samples * width)
                    .zip(gy.chunks_exact(width))
                    .zip(argmax.chunks_exact(width))
                {
                    for (c, (&g, &k)) in gy.iter().zip(argmax).enumerate() {
                        dh[k as usize * width + c] = g;
                    }
                }
            });
        let shape = Shape::new(ops.state.1);
        grads.register::<Flex>(node.id, tensor(dh, shape));
    }
}

/// The max over `k` of `h` `[groups, samples, width]`, and the first `k` that attains it.
fn max_forward(
    h: &FlexTensor,
    groups: usize,
    samples: usize,
    width: usize,
) -> (FlexTensor, Vec<u32>) {
    let hs = values(h);
    let mut out = vec![0.0f32; groups * width];
    let mut argmax = vec![0u32; groups * width];
    out.par_chunks_mut(CHUNK_ROWS * width)
        .zip(argmax.par_chunks_mut(CHUNK_ROWS * width))
        .zip(hs.par_chunks(CHUNK_ROWS * samples * width))
        .for_each(|((out, argmax), hs)| {
            for ((out, argmax), h) in out
                .chunks_exact_mut(width)
                .zip(argmax.chunks_exact_mut(width))
                .zip(hs.chunks_exact(samples * width))
            {
                out.copy_from_slice(&h[..width]);
                for (k, row) in h.chunks_exact(width).enumerate().skip(1) {
                    for ((o, a), &v) in out.iter_mut().zip(argmax.iter_mut()).zip(row) {
                        if v > *o {
                            *o = v;
                            *a = k as u32;
                        }
                    }
                }
            }
        });
    (tensor(out, Shape::new([groups, width])), argmax)
}

/// Lanes of the row sums: f32 additions in a fixed order the compiler can vectorise.
const LANES: usize = 8;

/// `Σ a_j`, in [`LANES`] partial sums.
fn sum(a: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let chunks = a.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for (s, v) in acc.iter_mut().zip(c) {
            *s += v;
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `Σ a_j b_j`, in [`LANES`] partial sums.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for ((s, x), y) in acc.iter_mut().zip(x).zip(y) {
            *s += x * y;
        }
    }
    acc.iter().sum::<f32>() + tail
}
