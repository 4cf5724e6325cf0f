//! The module abstraction: named parameters and buffers, train/eval mode, initialisers.

use std::sync::{Arc, RwLock};

use ndarray::{ArrayD, IxDyn};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use crate::collective::Communicator;
use crate::tensor::{Float, Tensor};

/// A trainable tensor shared between the module that reads it in `forward` and the optimizer that
/// replaces it after a step. Cloning a `Parameter` clones the handle, not the value.
///
/// The tensor inside is a leaf that requires a gradient (unless a gradient check installed another
/// tensor with [`Parameter::set_tensor`]).
#[derive(Debug, Clone)]
pub struct Parameter<T: Float = f32> {
    inner: Arc<RwLock<Tensor<T>>>,
}

impl<T: Float> Parameter<T> {
    /// A parameter holding `value`.
    pub fn new(value: ArrayD<T>) -> Self {
        Self { inner: Arc::new(RwLock::new(Tensor::parameter(value))) }
    }

    /// The current value as a gradient-requiring leaf (cheap: shares the storage). Differentiate a loss
    /// with respect to exactly this tensor.
    pub fn tensor(&self) -> Tensor<T> {
        self.inner.read().expect("parameter lock poisoned").clone()
    }

    /// Replaces the value (an optimizer step, a checkpoint load). Panics naming both shapes if the shape
    /// changes.
    pub fn set(&self, value: ArrayD<T>) {
        let mut guard = self.inner.write().expect("parameter lock poisoned");
        assert_eq!(
            guard.shape(),
            value.shape(),
            "Parameter::set: new value of shape {:?} for a parameter of shape {:?}",
            value.shape(),
            guard.shape()
        );
        *guard = Tensor::parameter(value);
    }

    /// Installs `tensor` itself (not a copy cut from the graph) as the parameter's tensor, so that a
    /// forward pass is differentiable with respect to it: gradient checks of whole layers use this.
    /// Panics naming both shapes if the shape changes.
    pub fn set_tensor(&self, tensor: Tensor<T>) {
        let mut guard = self.inner.write().expect("parameter lock poisoned");
        assert_eq!(
            guard.shape(),
            tensor.shape(),
            "Parameter::set_tensor: new tensor of shape {:?} for a parameter of shape {:?}",
            tensor.shape(),
            guard.shape()
        );
        *guard = tensor;
    }

    /// Shape of the parameter.
    pub fn shape(&self) -> Vec<usize> {
        self.tensor().shape().to_vec()
    }

    /// Number of scalars.
    pub fn len(&self) -> usize {
        self.tensor().len()
    }

    /// Whether the parameter holds no scalar.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether two handles refer to the same parameter.
    pub fn ptr_eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.inner, &other.inner)
    }
}

/// Non-trainable state of a module that is saved with it (batch-norm running statistics). Shared like
/// [`Parameter`]; never part of the autodiff graph.
#[derive(Debug, Clone)]
pub struct Buffer<T: Float = f32> {
    inner: Arc<RwLock<ArrayD<T>>>,
}

impl<T: Float> Buffer<T> {
    /// A buffer holding `value`.
    pub fn new(value: ArrayD<T>) -> Self {
        Self { inner: Arc::new(RwLock::new(value)) }
    }

    /// A copy of the current value.
    pub fn get(&self) -> ArrayD<T> {
        self.inner.read().expect("buffer lock poisoned").clone()
    }

    /// Replaces the value. Panics naming both shapes if the shape changes.
    pub fn set(&self, value: ArrayD<T>) {
        let mut guard = self.inner.write().expect("buffer lock poisoned");
        assert_eq!(
            guard.shape(),
            value.shape(),
            "Buffer::set: new value of shape {:?} for a buffer of shape {:?}",
            value.shape(),
            guard.shape()
        );
        *guard = value;
    }

    /// Shape of the buffer.
    pub fn shape(&self) -> Vec<usize> {
        self.inner.read().expect("buffer lock poisoned").shape().to_vec()
    }
}

/// A layer or a network of layers: its named parameters (dotted names such as `block0.conv.weight`),
/// its named buffers, and a train/eval switch. Forward passes are inherent methods of each layer, since
/// their signatures differ (a recurrent cell takes a state, dropout a random generator).
pub trait Module<T: Float> {
    /// The trainable parameters with their names, in a fixed order.
    fn parameters(&self) -> Vec<(String, Parameter<T>)>;

    /// The saved non-trainable state with names (none by default).
    fn buffers(&self) -> Vec<(String, Buffer<T>)> {
        Vec::new()
    }

    /// Switches training mode (batch-norm statistics, dropout) on or off, recursively.
    fn set_training(&mut self, training: bool) {
        let _ = training;
    }

    /// Synchronises batch normalisation in training mode over the ranks of `comm` (each rank holding
    /// a consecutive slice of the batch), recursively; `None` normalises over this process's batch.
    /// Modules without batch norm ignore it.
    fn set_communicator(&mut self, comm: Option<&Communicator>) {
        let _ = comm;
    }

    /// Number of trainable scalars.
    fn num_parameters(&self) -> usize {
        self.parameters().iter().map(|(_, p)| p.len()).sum()
    }

    /// The parameter tensors in the order of [`Module::parameters`], for [`crate::grad`].
    fn parameter_tensors(&self) -> Vec<Tensor<T>> {
        self.parameters().iter().map(|(_, p)| p.tensor()).collect()
    }
}

/// Prefixes every name with `prefix.` (for containers that hold sub-modules).
pub fn prefixed<P>(prefix: &str, named: Vec<(String, P)>) -> Vec<(String, P)> {
    named.into_iter().map(|(name, p)| (format!("{prefix}.{name}"), p)).collect()
}

/// Fan-in and fan-out of a weight shape as PyTorch computes them: `(out, in, rest...)` gives
/// `fan_in = in * prod(rest)` and `fan_out = out * prod(rest)`; a vector has `fan_in = fan_out = len`.
pub fn fans(shape: &[usize]) -> (usize, usize) {
    match shape {
        [] => (1, 1),
        [n] => (*n, *n),
        [out, inp, rest @ ..] => {
            let receptive: usize = rest.iter().product();
            (inp * receptive, out * receptive)
        }
    }
}

/// Weight initialisers (as `torch.nn.init`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// Every entry is this constant.
    Constant(f64),
    /// Uniform on `[low, high)`.
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
    },
    /// Normal with mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
    },
    /// Xavier/Glorot uniform: `U(-a, a)`, `a = gain sqrt(6 / (fan_in + fan_out))`.
    XavierUniform {
        /// Gain (1 for linear or sigmoid layers).
        gain: f64,
    },
    /// Xavier/Glorot normal: `N(0, gain^2 2 / (fan_in + fan_out))`.
    XavierNormal {
        /// Gain.
        gain: f64,
    },
    /// Kaiming/He normal in fan-in mode: `N(0, gain^2 / fan_in)` (gain `sqrt(2)` for ReLU).
    KaimingNormal {
        /// Gain.
        gain: f64,
    },
    /// Kaiming/He uniform in fan-in mode: `U(-b, b)`, `b = gain sqrt(3 / fan_in)`.
    KaimingUniform {
        /// Gain.
        gain: f64,
    },
}

impl Init {
    /// An array of `shape` drawn from this initialiser, with fans from [`fans`].
    pub fn sample<T: Float, R: Rng + ?Sized>(&self, shape: &[usize], rng: &mut R) -> ArrayD<T> {
        let (fan_in, fan_out) = fans(shape);
        let (fan_in, fan_out) = (fan_in.max(1) as f64, fan_out.max(1) as f64);
        let uniform = |rng: &mut R, a: f64| -> ArrayD<T> {
            if a <= 0.0 {
                return ArrayD::zeros(IxDyn(shape));
            }
            ArrayD::from_shape_simple_fn(IxDyn(shape), || T::from_f64(rng.random_range(-a..a)))
        };
        let normal = |rng: &mut R, mean: f64, std: f64| -> ArrayD<T> {
            ArrayD::from_shape_simple_fn(IxDyn(shape), || {
                let z: f64 = StandardNormal.sample(rng);
                T::from_f64(mean + std * z)
            })
        };
        match *self {
            Init::Constant(c) => ArrayD::from_elem(IxDyn(shape), T::from_f64(c)),
            Init::Uniform { low, high } => ArrayD::from_shape_simple_fn(IxDyn(shape), || {
                T::from_f64(low + (high - low) * rng.random::<f64>())
            }),
            Init::Normal { mean, std } => normal(rng, mean, std),
            Init::XavierUniform { gain } => uniform(rng, gain * (6.0 / (fan_in + fan_out)).sqrt()),
            Init::XavierNormal { gain } => normal(rng, 0.0, gain * (2.0 / (fan_in + fan_out)).sqrt()),
            Init::KaimingNormal { gain } => normal(rng, 0.0, gain / fan_in.sqrt()),
            Init::KaimingUniform { gain } => uniform(rng, gain * (3.0 / fan_in).sqrt()),
        }
    }

    /// A [`Parameter`] of `shape` drawn from this initialiser.
    pub fn parameter<T: Float, R: Rng + ?Sized>(&self, shape: &[usize], rng: &mut R) -> Parameter<T> {
        Parameter::new(self.sample(shape, rng))
    }
}

/// PyTorch's default for linear and convolution layers: `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` (the
/// bias uses the fan-in of its weight).
pub fn default_uniform<T: Float, R: Rng + ?Sized>(
    shape: &[usize],
    fan_in: usize,
    rng: &mut R,
) -> Parameter<T> {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Init::Uniform { low: -bound, high: bound }.parameter(shape, rng)
}
