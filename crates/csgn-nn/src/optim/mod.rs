//! Optimizers (Adam, SGD), learning-rate schedules and gradient clipping, with PyTorch's update rules.
//!
//! An optimizer owns the [`Parameter`] handles of a module and, given one gradient per parameter (in
//! the same order, e.g. from [`crate::grad`] on [`crate::nn::Module::parameter_tensors`]), replaces
//! their values. Updates run on raw arrays outside the autodiff graph, elementwise (parallel for large
//! parameters, and bitwise deterministic since no reduction is involved).

use ndarray::{ArrayD, IxDyn, Zip};

use crate::io::{NpzArray, NpzBundle, NpzElement, NpzError};
use crate::nn::Parameter;
use crate::tensor::{Float, Tensor};

/// Elementwise updates on arrays at least this long run on rayon.
const PARALLEL_LEN: usize = 1 << 15;

/// What every optimizer offers: a step, a learning rate, and its state as named arrays for checkpoints.
pub trait Optimizer<T: Float + NpzElement> {
    /// One update of every parameter from `grads` (one per parameter, same order and shapes).
    ///
    /// Panics naming the parameter and both shapes if a gradient does not fit.
    fn step(&mut self, grads: &[Tensor<T>]);

    /// The current learning rate.
    fn lr(&self) -> f64;

    /// Sets the learning rate (a schedule calls this once per epoch).
    fn set_lr(&mut self, lr: f64);

    /// The optimizer's state (moments, step count) as named arrays.
    fn state(&self) -> Vec<(String, NpzArray)>;

    /// Restores the state written by [`Optimizer::state`], taking the arrays named `prefix` + name from
    /// `bundle`; fails naming the array if one is missing, has the wrong shape or dtype, or holds a
    /// non-finite value, and then leaves the optimizer unchanged.
    fn load_state(&mut self, bundle: &mut NpzBundle, prefix: &str) -> Result<(), NpzError>;
}

fn check_grads<T: Float>(op: &str, params: &[(String, Parameter<T>)], grads: &[Tensor<T>]) {
    assert_eq!(grads.len(), params.len(), "{op}: {} gradients for {} parameters", grads.len(), params.len());
    for ((name, p), g) in params.iter().zip(grads) {
        let shape = p.shape();
        assert_eq!(
            shape,
            g.shape(),
            "{op}: gradient of shape {:?} for parameter '{name}' of shape {shape:?}",
            g.shape()
        );
    }
}

fn zeros_like<T: Float>(params: &[(String, Parameter<T>)]) -> Vec<ArrayD<T>> {
    params.iter().map(|(_, p)| ArrayD::zeros(IxDyn(&p.shape()))).collect()
}

/// Applies `f(param, grad, state_a, state_b)` elementwise, in parallel for large arrays.
fn update4<T: Float>(
    p: &mut ArrayD<T>,
    g: &ndarray::ArrayViewD<'_, T>,
    a: &mut ArrayD<T>,
    b: &mut ArrayD<T>,
    f: impl Fn(&mut T, T, &mut T, &mut T) + Sync + Send,
) {
    let zip = Zip::from(p).and(g).and(a).and(b);
    if g.len() >= PARALLEL_LEN {
        zip.par_for_each(|p, &g, a, b| f(p, g, a, b));
    } else {
        zip.for_each(|p, &g, a, b| f(p, g, a, b));
    }
}

/// Applies `f(param, grad, state)` elementwise, in parallel for large arrays.
fn update3<T: Float>(
    p: &mut ArrayD<T>,
    g: &ndarray::ArrayViewD<'_, T>,
    a: &mut ArrayD<T>,
    f: impl Fn(&mut T, T, &mut T) + Sync + Send,
) {
    let zip = Zip::from(p).and(g).and(a);
    if g.len() >= PARALLEL_LEN {
        zip.par_for_each(|p, &g, a| f(p, g, a));
    } else {
        zip.for_each(|p, &g, a| f(p, g, a));
    }
}

/// Settings of [`Adam`]; the defaults are PyTorch's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate (1e-3).
    pub lr: f64,
    /// Decay rates of the first and second moments ((0.9, 0.999); CSGN uses (0.5, 0.999)).
    pub betas: (f64, f64),
    /// Added to the root of the second moment (1e-8).
    pub eps: f64,
    /// Weight decay (0).
    pub weight_decay: f64,
    /// `false`: L2 decay added to the gradient (PyTorch's `Adam`); `true`: decoupled decay
    /// `p <- p (1 - lr wd)` (PyTorch's `AdamW`).
    pub decoupled_weight_decay: bool,
    /// Divide the moments by `1 - beta^t` (true, as PyTorch).
    pub bias_correction: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            betas: (0.9, 0.999),
            eps: 1e-8,
            weight_decay: 0.0,
            decoupled_weight_decay: false,
            bias_correction: true,
        }
    }
}

/// Adam (Kingma and Ba 2015) as `torch.optim.Adam` / `AdamW`: with `g` the gradient (plus `wd p` for L2
/// decay), `m <- b1 m + (1 - b1) g`, `v <- b2 v + (1 - b2) g^2`,
/// `p <- p - lr (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.
#[derive(Debug, Clone)]
pub struct Adam<T: Float = f32> {
    params: Vec<(String, Parameter<T>)>,
    /// The settings (the learning rate changes through [`Optimizer::set_lr`]).
    pub config: AdamConfig,
    step_count: u64,
    m: Vec<ArrayD<T>>,
    v: Vec<ArrayD<T>>,
}

impl<T: Float> Adam<T> {
    /// An optimizer over `params` (names are used for the state arrays).
    pub fn new(params: Vec<(String, Parameter<T>)>, config: AdamConfig) -> Self {
        let m = zeros_like(&params);
        let v = zeros_like(&params);
        Self { params, config, step_count: 0, m, v }
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }
}

impl<T: Float + NpzElement> Optimizer<T> for Adam<T> {
    fn step(&mut self, grads: &[Tensor<T>]) {
        check_grads("Adam::step", &self.params, grads);
        self.step_count += 1;
        let c = self.config;
        let t = self.step_count as i32;
        let (bc1, bc2) =
            if c.bias_correction { (1.0 - c.betas.0.powi(t), 1.0 - c.betas.1.powi(t)) } else { (1.0, 1.0) };
        let step_size = T::from_f64(c.lr / bc1);
        let inv_sqrt_bc2 = T::from_f64(1.0 / bc2.sqrt());
        let (b1, b2) = (T::from_f64(c.betas.0), T::from_f64(c.betas.1));
        let (one_b1, one_b2) = (T::from_f64(1.0 - c.betas.0), T::from_f64(1.0 - c.betas.1));
        let eps = T::from_f64(c.eps);
        let wd = T::from_f64(c.weight_decay);
        let decay_factor = T::from_f64(1.0 - c.lr * c.weight_decay);
        let (l2, decoupled) = (
            c.weight_decay != 0.0 && !c.decoupled_weight_decay,
            c.weight_decay != 0.0 && c.decoupled_weight_decay,
        );
        for (i, ((_, param), g)) in self.params.iter().zip(grads).enumerate() {
            let mut p = param.tensor().to_array();
            let g = g.view();
            update4(&mut p, &g, &mut self.m[i], &mut self.v[i], |p, g, m, v| {
                let g = if l2 { g + wd * *p } else { g };
                if decoupled {
                    *p *= decay_factor;
                }
                *m = b1 * *m + one_b1 * g;
                *v = b2 * *v + one_b2 * g * g;
                *p -= step_size * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
            });
            param.set(p);
        }
    }

    fn lr(&self) -> f64 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    fn state(&self) -> Vec<(String, NpzArray)> {
        let mut out =
            vec![("step".to_string(), NpzArray::I64(ArrayD::from_elem(IxDyn(&[1]), self.step_count as i64)))];
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("m.{name}"), T::wrap(self.m[i].clone())));
            out.push((format!("v.{name}"), T::wrap(self.v[i].clone())));
        }
        out
    }

    fn load_state(&mut self, bundle: &mut NpzBundle, prefix: &str) -> Result<(), NpzError> {
        let step = bundle.take::<i64>(&format!("{prefix}step"), &[1])?;
        let mut m = Vec::with_capacity(self.params.len());
        let mut v = Vec::with_capacity(self.params.len());
        for (name, p) in &self.params {
            let shape = p.shape();
            m.push(bundle.take_finite::<T>(&format!("{prefix}m.{name}"), &shape)?);
            v.push(bundle.take_finite::<T>(&format!("{prefix}v.{name}"), &shape)?);
        }
        // Nothing changes unless every array was valid.
        (self.m, self.v, self.step_count) = (m, v, step[[0]].max(0) as u64);
        Ok(())
    }
}

/// Settings of [`Sgd`]; the defaults are PyTorch's (except the learning rate, which PyTorch requires).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SgdConfig {
    /// Learning rate.
    pub lr: f64,
    /// Momentum `mu` (0: plain SGD).
    pub momentum: f64,
    /// Dampening of the momentum (0).
    pub dampening: f64,
    /// L2 weight decay added to the gradient (0).
    pub weight_decay: f64,
    /// Nesterov momentum (needs `momentum > 0` and `dampening = 0`).
    pub nesterov: bool,
}

impl Default for SgdConfig {
    fn default() -> Self {
        Self { lr: 0.01, momentum: 0.0, dampening: 0.0, weight_decay: 0.0, nesterov: false }
    }
}

/// SGD as `torch.optim.SGD`: `g <- g + wd p`; with momentum, `b <- g` on the first step and
/// `b <- mu b + (1 - dampening) g` after; `g <- g + mu b` (Nesterov) or `g <- b`; `p <- p - lr g`.
#[derive(Debug, Clone)]
pub struct Sgd<T: Float = f32> {
    params: Vec<(String, Parameter<T>)>,
    /// The settings.
    pub config: SgdConfig,
    step_count: u64,
    momentum_buffers: Vec<ArrayD<T>>,
}

impl<T: Float> Sgd<T> {
    /// An optimizer over `params`.
    pub fn new(params: Vec<(String, Parameter<T>)>, config: SgdConfig) -> Self {
        let momentum_buffers = zeros_like(&params);
        Self { params, config, step_count: 0, momentum_buffers }
    }
}

impl<T: Float + NpzElement> Optimizer<T> for Sgd<T> {
    fn step(&mut self, grads: &[Tensor<T>]) {
        check_grads("Sgd::step", &self.params, grads);
        let c = self.config;
        let first = self.step_count == 0;
        self.step_count += 1;
        let (lr, mu, damp, wd) = (
            T::from_f64(c.lr),
            T::from_f64(c.momentum),
            T::from_f64(1.0 - c.dampening),
            T::from_f64(c.weight_decay),
        );
        let use_momentum = c.momentum != 0.0;
        let nesterov = c.nesterov;
        for (i, ((_, param), g)) in self.params.iter().zip(grads).enumerate() {
            let mut p = param.tensor().to_array();
            let g = g.view();
            update3(&mut p, &g, &mut self.momentum_buffers[i], |p, g, b| {
                let mut g = g + wd * *p;
                if use_momentum {
                    *b = if first { g } else { mu * *b + damp * g };
                    g = if nesterov { g + mu * *b } else { *b };
                }
                *p -= lr * g;
            });
            param.set(p);
        }
    }

    fn lr(&self) -> f64 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    fn state(&self) -> Vec<(String, NpzArray)> {
        let mut out =
            vec![("step".to_string(), NpzArray::I64(ArrayD::from_elem(IxDyn(&[1]), self.step_count as i64)))];
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("momentum.{name}"), T::wrap(self.momentum_buffers[i].clone())));
        }
        out
    }

    fn load_state(&mut self, bundle: &mut NpzBundle, prefix: &str) -> Result<(), NpzError> {
        let step = bundle.take::<i64>(&format!("{prefix}step"), &[1])?;
        let buffers = self
            .params
            .iter()
            .map(|(name, p)| bundle.take_finite::<T>(&format!("{prefix}momentum.{name}"), &p.shape()))
            .collect::<Result<Vec<_>, _>>()?;
        (self.momentum_buffers, self.step_count) = (buffers, step[[0]].max(0) as u64);
        Ok(())
    }
}

/// Learning-rate schedules by epoch (PyTorch's `StepLR` and `MultiStepLR`).
#[derive(Debug, Clone, PartialEq)]
pub enum LrSchedule {
    /// The base rate throughout.
    Constant,
    /// `base gamma^(floor(epoch / step_size))`.
    Step {
        /// Epochs between decays.
        step_size: usize,
        /// Decay factor.
        gamma: f64,
    },
    /// `base gamma^(number of milestones <= epoch)` (ST-GCN: milestones 10 and 50, gamma 0.1).
    MultiStep {
        /// Epochs at which the rate decays.
        milestones: Vec<usize>,
        /// Decay factor.
        gamma: f64,
    },
}

impl LrSchedule {
    /// The learning rate for `epoch` (0-based) from the base rate.
    pub fn lr_at(&self, base_lr: f64, epoch: usize) -> f64 {
        match self {
            LrSchedule::Constant => base_lr,
            LrSchedule::Step { step_size, gamma } => {
                base_lr * gamma.powi((epoch / (*step_size).max(1)) as i32)
            }
            LrSchedule::MultiStep { milestones, gamma } => {
                base_lr * gamma.powi(milestones.iter().filter(|&&m| m <= epoch).count() as i32)
            }
        }
    }

    /// Sets the optimizer's rate for `epoch`.
    pub fn apply<T: Float + NpzElement>(&self, optimizer: &mut dyn Optimizer<T>, base_lr: f64, epoch: usize) {
        optimizer.set_lr(self.lr_at(base_lr, epoch));
    }
}

/// Scales `grads` so that their global Euclidean norm is at most `max_norm`, as
/// `torch.nn.utils.clip_grad_norm_`: with `N` the norm of all gradients together, every gradient is
/// multiplied by `min(1, max_norm / (N + 1e-6))`. Returns the clipped gradients (constants) and `N`.
///
/// The norm is accumulated in `f64` in a fixed order.
pub fn clip_grad_norm<T: Float>(grads: &[Tensor<T>], max_norm: f64) -> (Vec<Tensor<T>>, f64) {
    let total: f64 = grads
        .iter()
        .map(|g| g.view().iter().map(|&x| x.as_f64() * x.as_f64()).sum::<f64>())
        .sum::<f64>()
        .sqrt();
    let coef = (max_norm / (total + 1e-6)).min(1.0);
    let scale = T::from_f64(coef);
    let clipped = grads.iter().map(|g| Tensor::from_array(g.view().mapv(|x| x * scale))).collect();
    (clipped, total)
}
