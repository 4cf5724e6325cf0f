//! Linear layers, normalisation and recurrent cells (PyTorch's formulas, gate orders and defaults).

use ndarray::{ArrayD, IxDyn};
use rand::Rng;

use crate::autograd::no_grad;
use crate::collective::Communicator;
use crate::nn::functional::{batch_norm_synced, channel_affine};
use crate::nn::module::{Buffer, Init, Module, Parameter, default_uniform};
use crate::tensor::{Float, Tensor};

/// `y = x W^T + b` over the last axis of `x` (PyTorch's `Linear`).
#[derive(Debug, Clone)]
pub struct Linear<T: Float = f32> {
    /// Weight `(out, in)`.
    pub weight: Parameter<T>,
    /// Bias `(out)`, if any.
    pub bias: Option<Parameter<T>>,
}

impl<T: Float> Linear<T> {
    /// A layer from `n_in` to `n_out` features, uniform with bound `1/sqrt(n_in)` as PyTorch.
    pub fn new<R: Rng + ?Sized>(n_in: usize, n_out: usize, bias: bool, rng: &mut R) -> Self {
        Self {
            weight: default_uniform(&[n_out, n_in], n_in, rng),
            bias: bias.then(|| default_uniform(&[n_out], n_in, rng)),
        }
    }

    /// Applies the layer to `x` of shape `(..., in)`, giving `(..., out)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let weight = self.weight.tensor();
        let (n_out, n_in) = (weight.shape()[0], weight.shape()[1]);
        assert!(
            x.ndim() >= 1 && x.shape()[x.ndim() - 1] == n_in,
            "Linear: input {:?} does not fit weight {:?}",
            x.shape(),
            weight.shape()
        );
        let lead: Vec<usize> = x.shape()[..x.ndim() - 1].to_vec();
        let rows: usize = lead.iter().product();
        let mut y = x.reshape(&[rows, n_in]).matmul(&weight.transpose_last());
        if let Some(b) = &self.bias {
            y = y.add(&b.tensor());
        }
        let mut out_shape = lead;
        out_shape.push(n_out);
        y.reshape(&out_shape)
    }
}

impl<T: Float> Module<T> for Linear<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        let mut out = vec![("weight".to_string(), self.weight.clone())];
        if let Some(b) = &self.bias {
            out.push(("bias".to_string(), b.clone()));
        }
        out
    }
}

/// Batch normalisation per channel (axis 1) over every other axis: for `(N, C, T, V)` the statistics
/// run over `(N, T, V)` (PyTorch's `BatchNorm2d`); `(N, C)` and `(N, C, L)` work too.
///
/// Training mode normalises with the batch mean and biased variance and updates the running
/// statistics with `running = (1 - momentum) running + momentum batch` (the running variance takes the
/// unbiased batch variance); eval mode normalises with the running statistics. Training mode runs on
/// the fused primitive [`crate::nn::functional::batch_norm`] (one pass forward, two backward), eval
/// mode on [`crate::nn::functional::channel_affine`] (one pass).
#[derive(Debug, Clone)]
pub struct BatchNorm<T: Float = f32> {
    /// Scale `gamma` `(C)`, initialised to 1.
    pub weight: Parameter<T>,
    /// Shift `beta` `(C)`, initialised to 0.
    pub bias: Parameter<T>,
    /// Running mean `(C)`.
    pub running_mean: Buffer<T>,
    /// Running variance `(C)`.
    pub running_var: Buffer<T>,
    /// Weight of the newest batch in the running statistics (0.1 by default).
    pub momentum: f64,
    /// Added to the variance (1e-5 by default).
    pub eps: f64,
    training: bool,
    /// The ranks whose batch slices are normalised together (synchronised batch norm); `None`: this
    /// process's batch alone.
    sync: Option<Communicator>,
}

impl<T: Float> BatchNorm<T> {
    /// Batch normalisation over `n_channels` channels, in training mode.
    pub fn new(n_channels: usize) -> Self {
        Self {
            weight: Parameter::new(ArrayD::from_elem(IxDyn(&[n_channels]), T::one())),
            bias: Parameter::new(ArrayD::zeros(IxDyn(&[n_channels]))),
            running_mean: Buffer::new(ArrayD::zeros(IxDyn(&[n_channels]))),
            running_var: Buffer::new(ArrayD::from_elem(IxDyn(&[n_channels]), T::one())),
            momentum: 0.1,
            eps: 1e-5,
            training: true,
            sync: None,
        }
    }

    /// Whether the layer is in training mode.
    pub fn is_training(&self) -> bool {
        self.training
    }

    /// Normalises `x` of shape `(N, C, ...)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let n_channels = self.weight.len();
        assert!(
            x.ndim() >= 2 && x.shape()[1] == n_channels,
            "BatchNorm: input {:?} does not have {n_channels} channels",
            x.shape()
        );
        if self.training {
            // The fused primitive normalises and applies the affine map in one pass.
            // Synchronised, the statistics (and so the running ones) are the whole batch's on every rank.
            let (y, stats) = batch_norm_synced(
                x,
                &self.weight.tensor(),
                &self.bias.tensor(),
                self.eps,
                self.sync.as_ref(),
            );
            no_grad(|| {
                let count = stats.count;
                let m = T::from_f64(self.momentum);
                let unbias = T::from_f64(count as f64 / (count.max(2) - 1) as f64);
                let batch_mean =
                    ArrayD::from_shape_vec(IxDyn(&[n_channels]), stats.mean).expect("one mean per channel");
                let batch_var = ArrayD::from_shape_vec(IxDyn(&[n_channels]), stats.var)
                    .expect("one variance per channel");
                let rm = self.running_mean.get() * (T::one() - m) + batch_mean * m;
                let rv = self.running_var.get() * (T::one() - m) + batch_var * (m * unbias);
                self.running_mean.set(rm);
                self.running_var.set(rv);
            });
            return y;
        }
        // Eval mode: `y = a x + b` per channel with `a = gamma / sqrt(var + eps)` and
        // `b = beta - a mean`, one pass (differentiable in x, gamma and beta).
        let eps = T::from_f64(self.eps);
        let std = Tensor::from_array(self.running_var.get().mapv(|v| (v + eps).sqrt()));
        let scale = self.weight.tensor().div(&std);
        let shift = self.bias.tensor().sub(&scale.mul(&Tensor::from_array(self.running_mean.get())));
        channel_affine(x, &scale, &shift)
    }
}

impl<T: Float> Module<T> for BatchNorm<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        vec![("weight".to_string(), self.weight.clone()), ("bias".to_string(), self.bias.clone())]
    }

    fn buffers(&self) -> Vec<(String, Buffer<T>)> {
        vec![
            ("running_mean".to_string(), self.running_mean.clone()),
            ("running_var".to_string(), self.running_var.clone()),
        ]
    }

    fn set_training(&mut self, training: bool) {
        self.training = training;
    }

    fn set_communicator(&mut self, comm: Option<&Communicator>) {
        self.sync = comm.cloned();
    }
}

/// Layer normalisation over the trailing axes `normalized_shape`, with an elementwise affine map
/// (PyTorch's `LayerNorm`; biased variance, `eps = 1e-5`).
#[derive(Debug, Clone)]
pub struct LayerNorm<T: Float = f32> {
    /// Scale, shape `normalized_shape`, initialised to 1.
    pub weight: Parameter<T>,
    /// Shift, shape `normalized_shape`, initialised to 0.
    pub bias: Parameter<T>,
    /// Added to the variance.
    pub eps: f64,
}

impl<T: Float> LayerNorm<T> {
    /// Layer normalisation over trailing axes of shape `normalized_shape`.
    pub fn new(normalized_shape: &[usize]) -> Self {
        Self {
            weight: Parameter::new(ArrayD::from_elem(IxDyn(normalized_shape), T::one())),
            bias: Parameter::new(ArrayD::zeros(IxDyn(normalized_shape))),
            eps: 1e-5,
        }
    }

    /// Normalises `x` over its trailing axes.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let shape = self.weight.shape();
        let nd = shape.len();
        assert!(
            x.ndim() >= nd && x.shape()[x.ndim() - nd..] == shape[..],
            "LayerNorm: input {:?} does not end in the normalised shape {shape:?}",
            x.shape()
        );
        let axes: Vec<usize> = (x.ndim() - nd..x.ndim()).collect();
        let mean = x.mean(&axes, true);
        let centred = x.sub(&mean);
        let var = centred.square().mean(&axes, true);
        centred
            .div(&var.add_scalar(T::from_f64(self.eps)).sqrt())
            .mul(&self.weight.tensor())
            .add(&self.bias.tensor())
    }
}

impl<T: Float> Module<T> for LayerNorm<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        vec![("weight".to_string(), self.weight.clone()), ("bias".to_string(), self.bias.clone())]
    }
}

/// Weights and biases of a recurrent cell with `gates` gate blocks, PyTorch's layout and initialiser
/// (every entry uniform with bound `1/sqrt(hidden)`).
#[derive(Debug, Clone)]
struct GateWeights<T: Float> {
    weight_ih: Parameter<T>,
    weight_hh: Parameter<T>,
    bias_ih: Parameter<T>,
    bias_hh: Parameter<T>,
    hidden: usize,
}

impl<T: Float> GateWeights<T> {
    fn new<R: Rng + ?Sized>(gates: usize, n_in: usize, hidden: usize, rng: &mut R) -> Self {
        let bound = 1.0 / (hidden.max(1) as f64).sqrt();
        let init = Init::Uniform { low: -bound, high: bound };
        Self {
            weight_ih: init.parameter(&[gates * hidden, n_in], rng),
            weight_hh: init.parameter(&[gates * hidden, hidden], rng),
            bias_ih: init.parameter(&[gates * hidden], rng),
            bias_hh: init.parameter(&[gates * hidden], rng),
            hidden,
        }
    }

    /// `(x W_ih^T + b_ih, h W_hh^T + b_hh)`.
    fn project(&self, op: &str, x: &Tensor<T>, h: &Tensor<T>) -> (Tensor<T>, Tensor<T>) {
        let w_ih = self.weight_ih.tensor();
        assert!(
            x.ndim() == 2 && x.shape()[1] == w_ih.shape()[1] && h.shape() == [x.shape()[0], self.hidden],
            "{op}: input {:?} and state {:?} do not fit weight_ih {:?} with hidden size {}",
            x.shape(),
            h.shape(),
            w_ih.shape(),
            self.hidden
        );
        let gi = x.matmul(&w_ih.transpose_last()).add(&self.bias_ih.tensor());
        let gh = h.matmul(&self.weight_hh.tensor().transpose_last()).add(&self.bias_hh.tensor());
        (gi, gh)
    }

    fn gate(&self, g: &Tensor<T>, index: usize) -> Tensor<T> {
        g.slice(1, index * self.hidden, (index + 1) * self.hidden, 1)
    }

    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        vec![
            ("weight_ih".to_string(), self.weight_ih.clone()),
            ("weight_hh".to_string(), self.weight_hh.clone()),
            ("bias_ih".to_string(), self.bias_ih.clone()),
            ("bias_hh".to_string(), self.bias_hh.clone()),
        ]
    }
}

/// LSTM cell (PyTorch's `LSTMCell`, gate order i, f, g, o):
/// `c' = f c + i g`, `h' = o tanh(c')` with `i, f, o = sigmoid(.)`, `g = tanh(.)` of
/// `x W_ih^T + b_ih + h W_hh^T + b_hh`.
#[derive(Debug, Clone)]
pub struct LstmCell<T: Float = f32> {
    weights: GateWeights<T>,
}

impl<T: Float> LstmCell<T> {
    /// A cell from `n_in` inputs to `hidden` units.
    pub fn new<R: Rng + ?Sized>(n_in: usize, hidden: usize, rng: &mut R) -> Self {
        Self { weights: GateWeights::new(4, n_in, hidden, rng) }
    }

    /// One step: `x` `(B, in)`, state `(h, c)` each `(B, hidden)`; returns `(h', c')`.
    pub fn forward(&self, x: &Tensor<T>, state: (&Tensor<T>, &Tensor<T>)) -> (Tensor<T>, Tensor<T>) {
        let (h, c) = state;
        let (gi, gh) = self.weights.project("LstmCell", x, h);
        let gates = gi.add(&gh);
        let i = self.weights.gate(&gates, 0).sigmoid();
        let f = self.weights.gate(&gates, 1).sigmoid();
        let g = self.weights.gate(&gates, 2).tanh();
        let o = self.weights.gate(&gates, 3).sigmoid();
        let c_next = f.mul(c).add(&i.mul(&g));
        let h_next = o.mul(&c_next.tanh());
        (h_next, c_next)
    }
}

impl<T: Float> Module<T> for LstmCell<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        self.weights.parameters()
    }
}

/// GRU cell (PyTorch's `GRUCell`, gate order r, z, n): `r = sigmoid(x_r + h_r)`, `z = sigmoid(x_z + h_z)`,
/// `n = tanh(x_n + r h_n)`, `h' = (1 - z) n + z h`, where `x_* = x W_i*^T + b_i*` and
/// `h_* = h W_h*^T + b_h*`.
#[derive(Debug, Clone)]
pub struct GruCell<T: Float = f32> {
    weights: GateWeights<T>,
}

impl<T: Float> GruCell<T> {
    /// A cell from `n_in` inputs to `hidden` units.
    pub fn new<R: Rng + ?Sized>(n_in: usize, hidden: usize, rng: &mut R) -> Self {
        Self { weights: GateWeights::new(3, n_in, hidden, rng) }
    }

    /// One step: `x` `(B, in)`, `h` `(B, hidden)`; returns `h'`.
    pub fn forward(&self, x: &Tensor<T>, h: &Tensor<T>) -> Tensor<T> {
        let (gi, gh) = self.weights.project("GruCell", x, h);
        let w = &self.weights;
        let r = w.gate(&gi, 0).add(&w.gate(&gh, 0)).sigmoid();
        let z = w.gate(&gi, 1).add(&w.gate(&gh, 1)).sigmoid();
        let n = w.gate(&gi, 2).add(&r.mul(&w.gate(&gh, 2))).tanh();
        z.rsub_scalar(T::one()).mul(&n).add(&z.mul(h))
    }
}

impl<T: Float> Module<T> for GruCell<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        self.weights.parameters()
    }
}
