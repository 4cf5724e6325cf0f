//! Layers along the time axis of `(N, C, T, V)` tensors: convolution, up- and downsampling, pooling.

use ndarray::{ArrayD, IxDyn};
use rand::Rng;

use crate::kernels::ConvGeometry;
use crate::nn::functional::temporal_conv;
use crate::nn::module::{Module, Parameter, default_uniform};
use crate::tensor::{Float, Tensor};

/// Time axis of an `(N, C, T, V)` tensor.
const TIME_AXIS: usize = 2;

fn check_nctv<T: Float>(op: &str, x: &Tensor<T>) {
    assert_eq!(x.ndim(), 4, "{op}: expected an (N, C, T, V) tensor, got {:?}", x.shape());
}

/// Temporal convolution layer (ST-GCN's `(K_t, 1)` convolution, paper Section 3.2) with an optional bias,
/// on the fused primitive [`temporal_conv`].
#[derive(Debug, Clone)]
pub struct TemporalConv<T: Float = f32> {
    /// Weight `(C_out, C_in, K_t)`.
    pub weight: Parameter<T>,
    /// Bias `(C_out)`, if any.
    pub bias: Option<Parameter<T>>,
    /// Kernel size, stride, padding and dilation.
    pub geom: ConvGeometry,
}

impl<T: Float> TemporalConv<T> {
    /// A layer from `c_in` to `c_out` channels, initialised as PyTorch's `Conv2d` (uniform with bound
    /// `1/sqrt(C_in K_t)` for weight and bias).
    pub fn new<R: Rng + ?Sized>(
        c_in: usize,
        c_out: usize,
        geom: ConvGeometry,
        bias: bool,
        rng: &mut R,
    ) -> Self {
        let fan_in = c_in * geom.kernel_size;
        let weight = default_uniform(&[c_out, c_in, geom.kernel_size], fan_in, rng);
        let bias = bias.then(|| default_uniform(&[c_out], fan_in, rng));
        Self { weight, bias, geom }
    }

    /// `y = conv_t(x, w) + b` for `x` of shape `(N, C_in, T, V)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        check_nctv("TemporalConv", x);
        let y = temporal_conv(x, &self.weight.tensor(), self.geom);
        match &self.bias {
            Some(b) => {
                let c_out = b.len();
                y.add(&b.tensor().reshape(&[1, c_out, 1, 1]))
            }
            None => y,
        }
    }
}

impl<T: Float> Module<T> for TemporalConv<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        let mut out = vec![("weight".to_string(), self.weight.clone())];
        if let Some(b) = &self.bias {
            out.push(("bias".to_string(), b.clone()));
        }
        out
    }
}

/// Interpolation of [`TemporalUpsample`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpsampleMode {
    /// Each frame repeated `factor` times: `y[t] = x[floor(t / factor)]`.
    Nearest,
    /// Linear interpolation as PyTorch's `Upsample(mode="linear", align_corners=False)`: the source
    /// position of output frame `t` is `(t + 1/2) / factor - 1/2`, clamped at 0.
    Linear,
}

/// Temporal upsampling by an integer factor (`T_out = factor T`); no parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TemporalUpsample {
    /// The integer factor (2 for CSGN's generator).
    pub factor: usize,
    /// Nearest or linear.
    pub mode: UpsampleMode,
}

impl TemporalUpsample {
    /// An upsampler; panics if `factor` is zero.
    pub fn new(factor: usize, mode: UpsampleMode) -> Self {
        assert!(factor >= 1, "TemporalUpsample: factor must be at least 1");
        Self { factor, mode }
    }

    /// Upsamples `(N, C, T, V)` to `(N, C, factor T, V)` (composed from `index_select`, `mul` by
    /// constants and `add`).
    pub fn forward<T: Float>(&self, x: &Tensor<T>) -> Tensor<T> {
        check_nctv("TemporalUpsample", x);
        let t_in = x.shape()[TIME_AXIS];
        let t_out = t_in * self.factor;
        match self.mode {
            UpsampleMode::Nearest => {
                let indices: Vec<usize> = (0..t_out).map(|t| t / self.factor).collect();
                x.index_select(TIME_AXIS, &indices)
            }
            UpsampleMode::Linear => {
                let mut lower = Vec::with_capacity(t_out);
                let mut upper = Vec::with_capacity(t_out);
                let mut lambda = Vec::with_capacity(t_out);
                for t in 0..t_out {
                    let src = ((t as f64 + 0.5) / self.factor as f64 - 0.5).max(0.0);
                    let i0 = (src.floor() as usize).min(t_in - 1);
                    let i1 = (i0 + 1).min(t_in - 1);
                    lower.push(i0);
                    upper.push(i1);
                    lambda.push(src - i0 as f64);
                }
                let w1 = ArrayD::from_shape_vec(
                    IxDyn(&[1, 1, t_out, 1]),
                    lambda.iter().map(|&l| T::from_f64(l)).collect(),
                )
                .expect("weights fill their shape");
                let w0 = w1.mapv(|l| T::one() - l);
                x.index_select(TIME_AXIS, &lower)
                    .mul_constant(w0)
                    .add(&x.index_select(TIME_AXIS, &upper).mul_constant(w1))
            }
        }
    }
}

/// Temporal average pooling with a window and a stride, no padding (`T_out = (T - window) / stride + 1`);
/// with `window = 1` it is strided downsampling `y[t] = x[t stride]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TemporalAvgPool {
    /// Window length.
    pub window: usize,
    /// Stride.
    pub stride: usize,
}

impl TemporalAvgPool {
    /// A pooling layer; panics if `window` or `stride` is zero.
    pub fn new(window: usize, stride: usize) -> Self {
        assert!(window >= 1 && stride >= 1, "TemporalAvgPool: window and stride must be at least 1");
        Self { window, stride }
    }

    /// Strided downsampling `y[t] = x[t factor]`.
    pub fn downsample(factor: usize) -> Self {
        Self::new(1, factor)
    }

    /// Pools `(N, C, T, V)` along time (composed: strided `slice`s, `add`, a constant scale).
    ///
    /// Panics if `T < window`.
    pub fn forward<T: Float>(&self, x: &Tensor<T>) -> Tensor<T> {
        check_nctv("TemporalAvgPool", x);
        let t_in = x.shape()[TIME_AXIS];
        assert!(
            t_in >= self.window,
            "TemporalAvgPool: input {:?} is shorter than the window {}",
            x.shape(),
            self.window
        );
        let t_out = (t_in - self.window) / self.stride + 1;
        let span = self.stride * (t_out - 1) + 1;
        let mut acc = x.slice(TIME_AXIS, 0, span, self.stride);
        for offset in 1..self.window {
            acc = acc.add(&x.slice(TIME_AXIS, offset, offset + span, self.stride));
        }
        if self.window == 1 { acc } else { acc.mul_scalar(T::from_f64(1.0 / self.window as f64)) }
    }
}
