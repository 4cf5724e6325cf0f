//! Fused temporal-convolution primitives on `(N, C, T, V)` tensors and their composed twin.
//!
//! [`temporal_conv`] is registered with the engine as a primitive whose backward rule calls two more
//! primitives, [`temporal_conv_transpose`] (the input gradient) and [`temporal_conv_weight_grad`] (the
//! weight gradient). All three are bilinear, and the rule of each is written with the other two:
//!
//! | primitive | value | rule for its first input | rule for its second input |
//! |---|---|---|---|
//! | `conv(x, w)` | `y` | `conv_transpose(g, w)` | `weight_grad(x, g)` |
//! | `conv_transpose(gy, w)` | `gx` | `conv(g, w)` | `weight_grad(g, gy)` |
//! | `weight_grad(x, gy)` | `gw` | `conv_transpose(gy, g)` | `conv(x, g)` |
//!
//! so derivatives of every order stay inside this closed set, and each is a fast kernel from
//! [`crate::kernels::temporal_conv`].
//!
//! The graph aggregation of ST-GCN's graph convolution, [`graph_aggregate`], is a second closed set of
//! the same kind, with [`graph_aggregate_transpose`] and [`graph_aggregate_weight_grad`] (kernels in
//! [`crate::kernels::graph_agg`]):
//!
//! | primitive | value | rule for its first input | rule for its second input |
//! |---|---|---|---|
//! | `agg(h, a)` | `y` | `agg_transpose(g, a)` | `agg_weight_grad(h, g)` |
//! | `agg_transpose(gy, a)` | `gh` | `agg(g, a)` | `agg_weight_grad(g, gy)` |
//! | `agg_weight_grad(h, gy)` | `ga` | `agg_transpose(gy, g)` | `agg(h, g)` |

use std::sync::Arc;

use ndarray::{Ix2, Ix3, Ix4, Ix5};

use crate::autograd::rules;
use crate::collective::Communicator;
use crate::kernels::ConvGeometry;
use crate::kernels::batch_norm::{self as bn_kernels, BatchStats};
use crate::kernels::graph_agg;
use crate::kernels::temporal_conv as kernels;
use crate::tensor::{Float, Tensor};

fn as4<'a, T: Float>(op: &str, t: &'a Tensor<T>) -> ndarray::ArrayView4<'a, T> {
    t.view()
        .into_dimensionality::<Ix4>()
        .unwrap_or_else(|_| panic!("{op}: expected an (N, C, T, V) tensor, got {:?}", t.shape()))
}

fn as3<'a, T: Float>(op: &str, t: &'a Tensor<T>) -> ndarray::ArrayView3<'a, T> {
    t.view()
        .into_dimensionality::<Ix3>()
        .unwrap_or_else(|_| panic!("{op}: expected a (C_out, C_in, K_t) weight, got {:?}", t.shape()))
}

rules! {
    /// The temporal-convolution primitives.
    const TEMPORAL_CONV_RULES;
    /// `conv(x, w)`; rule: `(conv_transpose(g, w), weight_grad(x, g))`.
    TemporalConvOp { geom: ConvGeometry } = "temporal_conv", |op, c| {
        let (x, w, g) = (c.input(0), c.input(1), c.g());
        let gx = c.grad(0, || temporal_conv_transpose(g, w, op.geom, x.shape()[2]));
        let gw = c.grad(1, || temporal_conv_weight_grad(x, g, op.geom));
        vec![gx, gw]
    };
    /// `conv_transpose(gy, w)`; rule: `(conv(g, w), weight_grad(g, gy))`.
    TemporalConvTransposeOp { geom: ConvGeometry } = "temporal_conv_transpose", |op, c| {
        let (gy, w, g) = (c.input(0), c.input(1), c.g());
        let g_gy = c.grad(0, || temporal_conv(g, w, op.geom));
        let g_w = c.grad(1, || temporal_conv_weight_grad(g, gy, op.geom));
        vec![g_gy, g_w]
    };
    /// `weight_grad(x, gy)`; rule: `(conv_transpose(gy, g), conv(x, g))`.
    TemporalConvWeightGradOp { geom: ConvGeometry } = "temporal_conv_weight_grad", |op, c| {
        let (x, gy, g) = (c.input(0), c.input(1), c.g());
        let g_x = c.grad(0, || temporal_conv_transpose(gy, g, op.geom, x.shape()[2]));
        let g_gy = c.grad(1, || temporal_conv(x, g, op.geom));
        vec![g_x, g_gy]
    };
}

/// Temporal convolution (fused primitive): `x` is `(N, C_in, T, V)`, `w` is `(C_out, C_in, K_t)`, the
/// result `(N, C_out, T_out, V)` with `y[n, o, t, v] = sum_{c, k} w[o, c, k] x[n, c, t s - p + k d, v]`
/// (ST-GCN's temporal convolution, paper Section 3.2). No bias: add one with broadcasting.
///
/// Panics naming both shapes if the weight does not fit the input, or if the input is too short.
pub fn temporal_conv<T: Float>(x: &Tensor<T>, w: &Tensor<T>, geom: ConvGeometry) -> Tensor<T> {
    let value = kernels::temporal_conv_forward(as4("temporal_conv", x), as3("temporal_conv", w), &geom);
    Tensor::from_op(value.into_dyn(), TemporalConvOp { geom }, vec![x.clone(), w.clone()])
}

/// The adjoint of [`temporal_conv`] in its input (fused primitive; a transposed convolution): maps an
/// output-shaped `gy` (`(N, C_out, T_out, V)`) to an input-shaped `(N, C_in, t_in, V)` tensor.
///
/// Panics naming the shapes if `gy` does not have the output length of `t_in` or the weight does not fit.
pub fn temporal_conv_transpose<T: Float>(
    gy: &Tensor<T>,
    w: &Tensor<T>,
    geom: ConvGeometry,
    t_in: usize,
) -> Tensor<T> {
    let value = kernels::temporal_conv_input_grad(
        as4("temporal_conv_transpose", gy),
        as3("temporal_conv_transpose", w),
        &geom,
        t_in,
    );
    Tensor::from_op(value.into_dyn(), TemporalConvTransposeOp { geom }, vec![gy.clone(), w.clone()])
}

/// The adjoint of [`temporal_conv`] in its weight (fused primitive): `gw[o, c, k] =
/// sum_{n, t, v} gy[n, o, t, v] x[n, c, t s - p + k d, v]`, shape `(C_out, C_in, K_t)`.
///
/// Panics naming both shapes if they do not fit.
pub fn temporal_conv_weight_grad<T: Float>(x: &Tensor<T>, gy: &Tensor<T>, geom: ConvGeometry) -> Tensor<T> {
    let value = kernels::temporal_conv_weight_grad(
        as4("temporal_conv_weight_grad", x),
        as4("temporal_conv_weight_grad", gy),
        &geom,
    );
    Tensor::from_op(value.into_dyn(), TemporalConvWeightGradOp { geom }, vec![x.clone(), gy.clone()])
}

/// [`temporal_conv`] composed from engine primitives (zero `pad` along time, `index_select` im2col,
/// batched `matmul`): the slower baseline the fused primitive is benchmarked against, and a second,
/// independent implementation for the tests.
pub fn temporal_conv_composed<T: Float>(x: &Tensor<T>, w: &Tensor<T>, geom: ConvGeometry) -> Tensor<T> {
    let [n_batch, c_in, t_in, n_vertices] = x.shape().try_into().unwrap_or_else(|_| {
        panic!("temporal_conv_composed: expected an (N, C, T, V) tensor, got {:?}", x.shape())
    });
    let [c_out, w_in, k_t] = w.shape().try_into().unwrap_or_else(|_| {
        panic!("temporal_conv_composed: expected a (C_out, C_in, K_t) weight, got {:?}", w.shape())
    });
    assert!(
        w_in == c_in && k_t == geom.kernel_size,
        "temporal_conv_composed: weight {:?} does not fit input {:?}",
        w.shape(),
        x.shape()
    );
    let t_out = geom.output_len(t_in).unwrap_or_else(|| {
        panic!("temporal_conv_composed: input {:?} is shorter than the kernel {geom:?}", x.shape())
    });
    let padded = x.pad(2, geom.padding, geom.padding);
    let indices: Vec<usize> =
        (0..k_t).flat_map(|k| (0..t_out).map(move |t| t * geom.stride + k * geom.dilation)).collect();
    let cols = padded.index_select(2, &indices).reshape(&[n_batch, c_in * k_t, t_out * n_vertices]);
    w.reshape(&[c_out, c_in * k_t]).matmul(&cols).reshape(&[n_batch, c_out, t_out, n_vertices])
}

fn as5<'a, T: Float>(op: &str, t: &'a Tensor<T>) -> ndarray::ArrayView5<'a, T> {
    t.view()
        .into_dimensionality::<Ix5>()
        .unwrap_or_else(|_| panic!("{op}: expected an (N, K, C, T, V) tensor, got {:?}", t.shape()))
}

rules! {
    /// The graph-aggregation primitives.
    const GRAPH_AGGREGATE_RULES;
    /// `agg(h, a)`; rule: `(agg_transpose(g, a), agg_weight_grad(h, g))`.
    GraphAggregateOp = "graph_aggregate", |_, c| {
        let (h, a, g) = (c.input(0), c.input(1), c.g());
        let g_h = c.grad(0, || graph_aggregate_transpose(g, a));
        let g_a = c.grad(1, || graph_aggregate_weight_grad(h, g));
        vec![g_h, g_a]
    };
    /// `agg_transpose(gy, a)`; rule: `(agg(g, a), agg_weight_grad(g, gy))`.
    GraphAggregateTransposeOp = "graph_aggregate_transpose", |_, c| {
        let (gy, a, g) = (c.input(0), c.input(1), c.g());
        let g_gy = c.grad(0, || graph_aggregate(g, a));
        let g_a = c.grad(1, || graph_aggregate_weight_grad(g, gy));
        vec![g_gy, g_a]
    };
    /// `agg_weight_grad(h, gy)`; rule: `(agg_transpose(gy, g), agg(h, g))`.
    GraphAggregateWeightGradOp = "graph_aggregate_weight_grad", |_, c| {
        let (h, gy, g) = (c.input(0), c.input(1), c.g());
        let g_h = c.grad(0, || graph_aggregate_transpose(gy, g));
        let g_gy = c.grad(1, || graph_aggregate(h, g));
        vec![g_h, g_gy]
    };
}

/// Graph aggregation (fused primitive; the vertex contraction of ST-GCN's graph convolution, paper
/// Section 3.2): `h` is `(N, K, C, T, V)` (the `K` channel groups of the 1x1 convolution), `a` is the
/// effective partition `(K, V, W)` (indexed `[k, v_in, w_out]`), the result `(N, C, T, W)` with
/// `y[n, c, t, w] = sum_k sum_v h[n, k, c, t, v] a[k, v, w]`.
///
/// Panics naming the shapes if they do not fit.
pub fn graph_aggregate<T: Float>(h: &Tensor<T>, a: &Tensor<T>) -> Tensor<T> {
    let value = graph_agg::graph_aggregate(as5("graph_aggregate", h), as3("graph_aggregate", a));
    Tensor::from_op(value.into_dyn(), GraphAggregateOp, vec![h.clone(), a.clone()])
}

/// The adjoint of [`graph_aggregate`] in `h` (fused primitive): `gh[n, k, c, t, v] =
/// sum_w gy[n, c, t, w] a[k, v, w]` for `gy` of shape `(N, C, T, W)`, giving `(N, K, C, T, V)`.
///
/// Panics naming the shapes if they do not fit.
pub fn graph_aggregate_transpose<T: Float>(gy: &Tensor<T>, a: &Tensor<T>) -> Tensor<T> {
    let value = graph_agg::graph_aggregate_transpose(
        as4("graph_aggregate_transpose", gy),
        as3("graph_aggregate_transpose", a),
    );
    Tensor::from_op(value.into_dyn(), GraphAggregateTransposeOp, vec![gy.clone(), a.clone()])
}

/// The adjoint of [`graph_aggregate`] in `a` (fused primitive): `ga[k, v, w] =
/// sum_{n, c, t} h[n, k, c, t, v] gy[n, c, t, w]`, shape `(K, V, W)`.
///
/// Panics naming the shapes if they do not fit.
pub fn graph_aggregate_weight_grad<T: Float>(h: &Tensor<T>, gy: &Tensor<T>) -> Tensor<T> {
    let value = graph_agg::graph_aggregate_weight_grad(
        as5("graph_aggregate_weight_grad", h),
        as4("graph_aggregate_weight_grad", gy),
    );
    Tensor::from_op(value.into_dyn(), GraphAggregateWeightGradOp, vec![h.clone(), gy.clone()])
}

/// The per-channel values of a `(C)` tensor, panicking with the op's name and both shapes otherwise.
fn channel_values<T: Float>(op: &str, what: &str, t: &Tensor<T>, x: &Tensor<T>) -> Vec<T> {
    let fits = x.ndim() >= 2 && t.ndim() == 1 && t.shape()[0] == x.shape()[1];
    assert!(
        fits,
        "{op}: {what} {:?} does not have one entry per channel of input {:?}",
        t.shape(),
        x.shape()
    );
    t.to_vec()
}

fn check_same_shape<T: Float>(op: &str, x: &Tensor<T>, g: &Tensor<T>) {
    assert_eq!(
        x.shape(),
        g.shape(),
        "{op}: input {:?} and gradient {:?} differ in shape",
        x.shape(),
        g.shape()
    );
}

/// Row `row` of a `(2, C)` tensor as a `(C)` tensor (composed: `slice`, `reshape`).
fn sums_row<T: Float>(sums: &Tensor<T>, row: usize) -> Tensor<T> {
    let n_channels = sums.shape()[1];
    sums.slice(0, row, row + 1, 1).reshape(&[n_channels])
}

/// The shape `(1, C, 1, ...)` that broadcasts per-channel values against `x`.
fn channel_shape<T: Float>(x: &Tensor<T>) -> Vec<usize> {
    let mut shape = vec![1; x.ndim()];
    shape[1] = x.shape()[1];
    shape
}

/// Every axis of `x` but the channel axis 1.
fn non_channel_axes<T: Float>(x: &Tensor<T>) -> Vec<usize> {
    (0..x.ndim()).filter(|&a| a != 1).collect()
}

rules! {
    /// The batch-normalisation primitives.
    const BATCH_NORM_RULES;
    /// `bn(x, gamma, beta)`; rule: `(bn_input_grad(x, gamma, g), sum g xhat, sum g)`, the sums being
    /// the rows of `bn_param_grad(x, g)`.
    ///
    /// Synchronised over the ranks of `sync` (a data-parallel batch), the parameter sums stay this
    /// rank's (the trainer sums parameter gradients over the ranks) while the input gradient takes
    /// the whole batch's sums.
    BatchNormOp<T> { stats: Arc<BatchStats<T>>, eps: f64, sync: RankSync } = "batch_norm", |op, c| {
        let (x, gamma, g) = (c.input(0), c.input(1), c.g());
        // The sums serve the parameter gradients and, in one process, save the input gradient a pass.
        let sums = param_grad_with(x, g, &op.stats, op.eps, &op.sync);
        let local = op.sync.is_none().then_some(&sums);
        let g_x = c.grad(0, || input_grad_with(x, gamma, g, &op.stats, op.eps, &op.sync, local));
        let g_gamma = c.grad(1, || sums_row(&sums, 1));
        let g_beta = c.grad(2, || sums_row(&sums, 0));
        vec![g_x, g_gamma, g_beta]
    };
    /// `bn_param_grad(x, gy)`; rule, with the rows `(w_beta, w_gamma)` of `g`:
    /// `(bn_input_grad(x, w_gamma, gy), bn(x, w_gamma, w_beta))`. Synchronised, each rank's
    /// `w_gamma` weighs its own samples: `bn_input_grad(x, 1, w_gamma gy)` over the whole batch.
    BatchNormParamGradOp<T> { stats: Arc<BatchStats<T>>, eps: f64, sync: RankSync } = "batch_norm_param_grad", |op, c| {
        let (x, gy) = (c.input(0), c.input(1));
        let (w_beta, w_gamma) = (sums_row(c.g(), 0), sums_row(c.g(), 1));
        let g_x = c.grad(0, || match &op.sync {
            None => input_grad_with(x, &w_gamma, gy, &op.stats, op.eps, &None, None),
            Some(_) => {
                let weighted = gy.mul(&w_gamma.reshape(&channel_shape(x)));
                let ones = Tensor::ones(&[x.shape()[1]]);
                input_grad_with(x, &ones, &weighted, &op.stats, op.eps, &op.sync, None)
            }
        });
        let g_gy = c.grad(1, || batch_norm_with(x, &w_gamma, &w_beta, &op.stats, op.eps, &op.sync));
        vec![g_x, g_gy]
    };
    /// `bn_input_grad(x, gamma, g)` differentiated along `u` (the output gradient): with
    /// `S = <u, gx>`, `a_u = mean(u xhat)`, `a_g = mean(g xhat)` and
    /// `q = mean(u g) - mean(u) mean(g) - a_u a_g` per channel:
    /// `dS/dg = gx(x, gamma, u)`, `dS/dgamma = M r q` and
    /// `dS/dx = -gamma r^2 (xhat (q - 2 a_u a_g) + a_g (u - mean(u)) + a_u (g - mean(g)))`,
    /// composed from the closed set and elementwise ops, so every order stays differentiable.
    /// Synchronised over ranks, only `dS/dg` is available: the composed `x` and `gamma` terms take
    /// means of this rank's samples alone, so asking for them panics (no trainer does: the critic,
    /// whose double backward the gradient penalty takes, has no batch norm).
    BatchNormInputGradOp<T> { stats: Arc<BatchStats<T>>, eps: f64, sync: RankSync } = "batch_norm_input_grad", |op, c| {
        let (x, gamma, g, u) = (c.input(0), c.input(1), c.input(2), c.g());
        let g_g = c.grad(2, || input_grad_with(x, gamma, u, &op.stats, op.eps, &op.sync, None));
        if !c.needs(0) && !c.needs(1) {
            return vec![None, None, g_g];
        }
        assert!(
            op.sync.is_none(),
            "batch_norm_input_grad: second derivatives of batch norm synchronised over ranks with respect \
             to its input or scale are not available"
        );
        let axes = non_channel_axes(x);
        let shape = channel_shape(x);
        let inv_count = T::one() / T::from_f64(op.stats.count.max(1) as f64);
        let sums_u = param_grad_with(x, u, &op.stats, op.eps, &None);
        let sums_g = param_grad_with(x, g, &op.stats, op.eps, &None);
        let mean_u = sums_row(&sums_u, 0).mul_scalar(inv_count);
        let mean_g = sums_row(&sums_g, 0).mul_scalar(inv_count);
        let a_u = sums_row(&sums_u, 1).mul_scalar(inv_count);
        let a_g = sums_row(&sums_g, 1).mul_scalar(inv_count);
        let a_ug = a_u.mul(&a_g);
        let q = u.mul(g).mean(&axes, false).sub(&mean_u.mul(&mean_g)).sub(&a_ug);
        // r = (var + eps)^(-1/2) as a differentiable function of x.
        let centred = x.sub(&x.mean(&axes, true));
        let r = centred.square().mean(&axes, false).add_scalar(T::from_f64(op.eps)).pow(T::from_f64(-0.5));
        let g_gamma = c.grad(1, || r.mul(&q).mul_scalar(T::from_f64(op.stats.count as f64)));
        let g_x = c.grad(0, || {
            let n_channels = x.shape()[1];
            let ones = Tensor::ones(&[n_channels]);
            let zeros = Tensor::zeros(&[n_channels]);
            let xhat = batch_norm_with(x, &ones, &zeros, &op.stats, op.eps, &None);
            let coef = q.sub(&a_ug.mul_scalar(T::from_f64(2.0)));
            let term = xhat
                .mul(&coef.reshape(&shape))
                .add(&u.sub(&mean_u.reshape(&shape)).mul(&a_g.reshape(&shape)))
                .add(&g.sub(&mean_g.reshape(&shape)).mul(&a_u.reshape(&shape)));
            term.mul(&gamma.mul(&r).mul(&r).neg().reshape(&shape))
        });
        vec![g_x, g_gamma, g_g]
    };
    /// `channel_affine(x, scale, shift)`; rule: `(channel_affine(g, scale, 0), sum g x, sum g)`, the
    /// sums over every axis but 1.
    ChannelAffineOp = "channel_affine", |_, c| {
        let (x, scale, g) = (c.input(0), c.input(1), c.g());
        let axes = non_channel_axes(x);
        let g_x = c.grad(0, || channel_affine(g, scale, &scale.zeros_like()));
        let g_scale = c.grad(1, || g.mul(x).sum(&axes, false));
        let g_shift = c.grad(2, || g.sum(&axes, false));
        vec![g_x, g_scale, g_shift]
    };
}

/// The ranks a batch norm is synchronised over (`None`: one process, the batch is all here).
type RankSync = Option<Communicator>;

/// The whole-batch gather of `sync`'s ranks for the kernels (this rank's rows alone without one).
fn gather_of(sync: &RankSync) -> impl Fn(&[f64]) -> Vec<f64> + '_ {
    move |local: &[f64]| match sync {
        Some(comm) => comm.all_gather_f64(local),
        None => local.to_vec(),
    }
}

fn batch_norm_with<T: Float>(
    x: &Tensor<T>,
    gamma: &Tensor<T>,
    beta: &Tensor<T>,
    stats: &Arc<BatchStats<T>>,
    eps: f64,
    sync: &RankSync,
) -> Tensor<T> {
    let gamma_values = channel_values("batch_norm", "gamma", gamma, x);
    let beta_values = channel_values("batch_norm", "beta", beta, x);
    let value = bn_kernels::batch_norm_forward(x.view(), &gamma_values, &beta_values, stats);
    Tensor::from_op(
        value,
        BatchNormOp { stats: Arc::clone(stats), eps, sync: sync.clone() },
        vec![x.clone(), gamma.clone(), beta.clone()],
    )
}

/// This rank's parameter sums `(sum g, sum g xhat)` (the whole batch's in one process).
fn param_grad_with<T: Float>(
    x: &Tensor<T>,
    g: &Tensor<T>,
    stats: &Arc<BatchStats<T>>,
    eps: f64,
    sync: &RankSync,
) -> Tensor<T> {
    check_same_shape("batch_norm_param_grad", x, g);
    let value = bn_kernels::batch_norm_param_sums(x.view(), g.view(), stats);
    Tensor::from_op(
        value.into_dyn(),
        BatchNormParamGradOp { stats: Arc::clone(stats), eps, sync: sync.clone() },
        vec![x.clone(), g.clone()],
    )
}

/// The input gradient with the whole batch's means of `g` and `g xhat`: from `sums` when given (one
/// process), else from this rank's rows gathered with every other rank's.
fn input_grad_with<T: Float>(
    x: &Tensor<T>,
    gamma: &Tensor<T>,
    g: &Tensor<T>,
    stats: &Arc<BatchStats<T>>,
    eps: f64,
    sync: &RankSync,
    sums: Option<&Tensor<T>>,
) -> Tensor<T> {
    check_same_shape("batch_norm_input_grad", x, g);
    let gamma_values = channel_values("batch_norm_input_grad", "gamma", gamma, x);
    let gathered = sync
        .as_ref()
        .map(|_| bn_kernels::batch_norm_param_sums_gathered(x.view(), g.view(), stats, &gather_of(sync)));
    let sums_value = match (&gathered, sums) {
        (Some(whole), _) => Some(whole.view()),
        (None, Some(s)) => Some(s.view().into_dimensionality::<Ix2>().expect("sums are (2, C)")),
        (None, None) => None,
    };
    let value = bn_kernels::batch_norm_input_grad(x.view(), &gamma_values, g.view(), stats, sums_value);
    Tensor::from_op(
        value,
        BatchNormInputGradOp { stats: Arc::clone(stats), eps, sync: sync.clone() },
        vec![x.clone(), gamma.clone(), g.clone()],
    )
}

/// Training-mode batch normalisation (fused primitive; the `BN` of the paper's Table 1): for `x` of
/// shape `(N, C, ...)` and per-channel `gamma`, `beta` (`(C)`),
/// `y = gamma (x - mu_c) / sqrt(var_c + eps) + beta` with the batch mean `mu_c` and biased variance
/// `var_c` of channel `c` over every other axis. Returns `y` and the statistics (for running averages).
///
/// Its closed set of rules (`xhat = (x - mu) r`, `r = 1 / sqrt(var + eps)`):
///
/// | primitive | value | rules |
/// |---|---|---|
/// | `bn(x, gamma, beta)` | `y` | `x`: `bn_input_grad(x, gamma, g)`; `gamma`, `beta`: rows of `bn_param_grad(x, g)` |
/// | `bn_param_grad(x, g)` | `(sum g, sum g xhat)` | `x`: `bn_input_grad(x, w_gamma, g)`; `g`: `bn(x, w_gamma, w_beta)` |
/// | `bn_input_grad(x, gamma, g)` | `gamma r (g - mean g - xhat mean(g xhat))` | `g`: `bn_input_grad(x, gamma, u)`; `x`, `gamma`: composed (see the rule) |
///
/// Panics naming the shapes if `gamma` or `beta` does not have one entry per channel of `x`.
pub fn batch_norm_with_stats<T: Float>(
    x: &Tensor<T>,
    gamma: &Tensor<T>,
    beta: &Tensor<T>,
    eps: f64,
) -> (Tensor<T>, BatchStats<T>) {
    batch_norm_synced(x, gamma, beta, eps, None)
}

/// [`batch_norm_with_stats`] of a batch split over the ranks of `sync` (synchronised batch norm):
/// `x` is this rank's consecutive slice of the batch, rank 0's first, and every rank calls it (and
/// later its backward pass) in the same order. The statistics, `count` and the input gradient's means
/// are the whole batch's, bitwise those of one process holding it all; the parameter gradients are
/// this rank's sums, to be summed over the ranks with the other parameter gradients. With `None`
/// (or one rank) it is [`batch_norm_with_stats`] itself.
///
/// Panics (in the backward pass) when second derivatives with respect to `x` or `gamma` are asked
/// of a synchronised batch norm.
pub fn batch_norm_synced<T: Float>(
    x: &Tensor<T>,
    gamma: &Tensor<T>,
    beta: &Tensor<T>,
    eps: f64,
    sync: Option<&Communicator>,
) -> (Tensor<T>, BatchStats<T>) {
    assert!(x.ndim() >= 2, "batch_norm: expected an (N, C, ...) input, got {:?}", x.shape());
    let sync: RankSync = sync.filter(|c| c.is_parallel()).cloned();
    let stats = Arc::new(bn_kernels::batch_stats_gathered(x.view(), eps, &gather_of(&sync)));
    let y = batch_norm_with(x, gamma, beta, &stats, eps, &sync);
    (y, (*stats).clone())
}

/// [`batch_norm_with_stats`] without the statistics.
pub fn batch_norm<T: Float>(x: &Tensor<T>, gamma: &Tensor<T>, beta: &Tensor<T>, eps: f64) -> Tensor<T> {
    assert!(x.ndim() >= 2, "batch_norm: expected an (N, C, ...) input, got {:?}", x.shape());
    let stats = Arc::new(bn_kernels::batch_stats(x.view(), eps));
    batch_norm_with(x, gamma, beta, &stats, eps, &None)
}

/// The parameter gradients of [`batch_norm`] for an output gradient `g` (fused primitive): a `(2, C)`
/// tensor, row 0 `sum g` (for `beta`), row 1 `sum g xhat` (for `gamma`), sums over every axis but 1.
///
/// Panics naming the shapes if `x` and `g` differ in shape.
pub fn batch_norm_param_grad<T: Float>(x: &Tensor<T>, g: &Tensor<T>, eps: f64) -> Tensor<T> {
    assert!(x.ndim() >= 2, "batch_norm_param_grad: expected an (N, C, ...) input, got {:?}", x.shape());
    let stats = Arc::new(bn_kernels::batch_stats(x.view(), eps));
    param_grad_with(x, g, &stats, eps, &None)
}

/// The input gradient of [`batch_norm`] for an output gradient `g` (fused primitive):
/// `gamma r (g - mean(g) - xhat mean(g xhat))` per channel.
///
/// Panics naming the shapes if they do not fit.
pub fn batch_norm_input_grad<T: Float>(
    x: &Tensor<T>,
    gamma: &Tensor<T>,
    g: &Tensor<T>,
    eps: f64,
) -> Tensor<T> {
    assert!(x.ndim() >= 2, "batch_norm_input_grad: expected an (N, C, ...) input, got {:?}", x.shape());
    let stats = Arc::new(bn_kernels::batch_stats(x.view(), eps));
    input_grad_with(x, gamma, g, &stats, eps, &None, None)
}

/// One affine map per channel (fused primitive; batch normalisation in eval mode): for `x` of shape
/// `(N, C, ...)` and `(C)` tensors `scale`, `shift`, `y[n, c, ...] = scale[c] x[n, c, ...] + shift[c]`
/// in one pass. Rules: `x`: `channel_affine(g, scale, 0)`; `scale`: `sum(g x)`; `shift`: `sum(g)`
/// (sums over every axis but 1).
///
/// Panics naming the shapes if `scale` or `shift` does not have one entry per channel of `x`.
pub fn channel_affine<T: Float>(x: &Tensor<T>, scale: &Tensor<T>, shift: &Tensor<T>) -> Tensor<T> {
    assert!(x.ndim() >= 2, "channel_affine: expected an (N, C, ...) input, got {:?}", x.shape());
    let scale_values = channel_values("channel_affine", "scale", scale, x);
    let shift_values = channel_values("channel_affine", "shift", shift, x);
    let value = bn_kernels::channel_affine(x.view(), &scale_values, &shift_values);
    Tensor::from_op(value, ChannelAffineOp, vec![x.clone(), scale.clone(), shift.clone()])
}

/// The minibatch standard deviation of Karras et al. ("Progressive Growing of GANs", ICLR 2018,
/// section 3), composed: the batch of `x` `(N, C, ...)` is split into `N / g` groups of `g` samples,
/// sample `n` in group `n mod (N / g)`, where `g` is the largest divisor of `N` not above `group`;
/// for each group `s = mean_{c, ...} sqrt(var_group(x) + 1e-8)` (the population variance over the
/// group's samples, per feature), and `s` is appended to every sample of the group as one more
/// channel: the output is `(N, C + 1, ...)`. A critic that reads it can see how varied a batch is,
/// which counters dropped modes. With `g = 1` the appended channel is `sqrt(1e-8)`.
///
/// Panics if `x` has fewer than two axes or `group` is 0.
pub fn minibatch_stddev<T: Float>(x: &Tensor<T>, group: usize) -> Tensor<T> {
    assert!(
        x.ndim() >= 2 && group > 0,
        "minibatch_stddev: expected an (N, C, ...) input and a group, got {:?}",
        x.shape()
    );
    let shape = x.shape().to_vec();
    let n = shape[0];
    let g = (1..=group.min(n)).rev().find(|g| n.is_multiple_of(*g)).unwrap_or(1);
    let mut grouped = vec![g, n / g];
    grouped.extend_from_slice(&shape[1..]);
    let y = x.reshape(&grouped);
    let centred = y.sub(&y.mean(&[0], true));
    let sd = centred.square().mean(&[0], true).add_scalar(T::from_f64(1e-8)).sqrt();
    let feature_axes: Vec<usize> = (2..grouped.len()).collect();
    let s = sd.mean(&feature_axes, true);
    let mut channel = grouped.clone();
    channel[2] = 1;
    let mut out_shape = shape.clone();
    out_shape[1] = 1;
    let s = s.broadcast_to(&channel).reshape(&out_shape);
    Tensor::concat(&[x.clone(), s], 1)
}
