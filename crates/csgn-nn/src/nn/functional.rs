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

use ndarray::{Ix3, Ix4, Ix5};

use crate::autograd::BackwardOp;
use crate::kernels::ConvGeometry;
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

struct TemporalConvOp {
    geom: ConvGeometry,
}

impl<T: Float> BackwardOp<T> for TemporalConvOp {
    fn name(&self) -> &'static str {
        "temporal_conv"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (x, w) = (&inputs[0], &inputs[1]);
        let gx = needs_grad[0].then(|| temporal_conv_transpose(grad_output, w, self.geom, x.shape()[2]));
        let gw = needs_grad[1].then(|| temporal_conv_weight_grad(x, grad_output, self.geom));
        vec![gx, gw]
    }
}

struct TemporalConvTransposeOp {
    geom: ConvGeometry,
}

impl<T: Float> BackwardOp<T> for TemporalConvTransposeOp {
    fn name(&self) -> &'static str {
        "temporal_conv_transpose"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (gy, w) = (&inputs[0], &inputs[1]);
        let g_gy = needs_grad[0].then(|| temporal_conv(grad_output, w, self.geom));
        let g_w = needs_grad[1].then(|| temporal_conv_weight_grad(grad_output, gy, self.geom));
        vec![g_gy, g_w]
    }
}

struct TemporalConvWeightGradOp {
    geom: ConvGeometry,
}

impl<T: Float> BackwardOp<T> for TemporalConvWeightGradOp {
    fn name(&self) -> &'static str {
        "temporal_conv_weight_grad"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (x, gy) = (&inputs[0], &inputs[1]);
        let g_x = needs_grad[0].then(|| temporal_conv_transpose(gy, grad_output, self.geom, x.shape()[2]));
        let g_gy = needs_grad[1].then(|| temporal_conv(x, grad_output, self.geom));
        vec![g_x, g_gy]
    }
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

struct GraphAggregateOp;

impl<T: Float> BackwardOp<T> for GraphAggregateOp {
    fn name(&self) -> &'static str {
        "graph_aggregate"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (h, a) = (&inputs[0], &inputs[1]);
        let g_h = needs_grad[0].then(|| graph_aggregate_transpose(grad_output, a));
        let g_a = needs_grad[1].then(|| graph_aggregate_weight_grad(h, grad_output));
        vec![g_h, g_a]
    }
}

struct GraphAggregateTransposeOp;

impl<T: Float> BackwardOp<T> for GraphAggregateTransposeOp {
    fn name(&self) -> &'static str {
        "graph_aggregate_transpose"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (gy, a) = (&inputs[0], &inputs[1]);
        let g_gy = needs_grad[0].then(|| graph_aggregate(grad_output, a));
        let g_a = needs_grad[1].then(|| graph_aggregate_weight_grad(grad_output, gy));
        vec![g_gy, g_a]
    }
}

struct GraphAggregateWeightGradOp;

impl<T: Float> BackwardOp<T> for GraphAggregateWeightGradOp {
    fn name(&self) -> &'static str {
        "graph_aggregate_weight_grad"
    }

    fn backward_needed(
        &self,
        inputs: &[Tensor<T>],
        _output: &Tensor<T>,
        grad_output: &Tensor<T>,
        needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        let (h, gy) = (&inputs[0], &inputs[1]);
        let g_h = needs_grad[0].then(|| graph_aggregate_transpose(gy, grad_output));
        let g_gy = needs_grad[1].then(|| graph_aggregate(h, grad_output));
        vec![g_h, g_gy]
    }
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
