//! Action conditioning: one action label per latent step (a requested action, as in Action2Motion,
//! Guo et al., ACM MM 2020, and ACTOR, Petrovich et al., ICCV 2021; per step so that a script of
//! actions can follow each other in one sequence).
//!
//! - The generator adds a learned class embedding to the GP latent at every step:
//!   `z'_t = z_t + W_G y_t`, with `y_t` the one-hot label of latent step `t` and `W_G` of shape
//!   `(C0, K)`.
//! - The critic is conditioned in one of two ways ([`CriticConditioning`]):
//!   - a projection discriminator (Miyato and Koyama, "cGANs with Projection Discriminator", ICLR
//!     2018): `D(x, y) = psi(phi(x)) + sum_t <W_D y_t, mean_v phi(x)_t>`, with `phi(x)` its last
//!     feature map `(C, T', V')` and `W_D` of shape `(C, K)`;
//!   - an auxiliary classifier (AC-GAN: Odena, Olah and Shlens, ICML 2017; with WGAN-GP as in
//!     Gulrajani et al., NeurIPS 2017): the critic value stays `psi(phi(x))` and a second head gives
//!     class logits per latent step, `l_t = W_A mean_v phi(x)_t + b_A` ([`AuxiliaryClassifier`]); the
//!     critic also minimises their cross-entropy on real clips, the generator on its own;
//!   - InfoGAN's categorical code (Chen et al., NeurIPS 2016): the same head, but the labels are
//!     codes drawn uniformly for G's clips (one per clip), no data labels; critic and generator
//!     both minimise the cross-entropy of the head's reading of G's clips against their codes.
//!
//! ```
//! use csgn_train::model::{LabelEmbedding, one_hot, pool_labels};
//! use ndarray::array;
//! use rand::SeedableRng;
//!
//! // Frame labels of one clip of 8 frames, pooled to 2 latent steps of 4 frames by majority.
//! let steps = pool_labels(array![[1, 1, 1, 2, 2, 2, 2, 0]].view(), 4).unwrap();
//! assert_eq!(steps, array![[1, 2]]);
//! let y = one_hot(steps.view(), 3).unwrap();
//! assert_eq!(y.shape(), &[1, 3, 2]);
//! let embedding = LabelEmbedding::new(3, 5, 1.0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
//! assert_eq!(embedding.forward(&y).shape(), &[1, 5, 2]);
//! ```

use csgn_nn::Tensor;
use csgn_nn::nn::{Init, Module, Parameter};
use ndarray::{Array2, Array3, ArrayView2};
use rand::Rng;

use crate::error::{Result, TrainError};

/// A learned embedding of `K` classes in `C` channels, applied to one-hot labels per step:
/// `(N, K, T) -> (N, C, T)`, `e_t = W y_t` with `W` of shape `(C, K)`.
#[derive(Debug, Clone)]
pub struct LabelEmbedding {
    weight: Parameter<f32>,
}

impl LabelEmbedding {
    /// `W ~ N(0, std^2)`, shape `(channels, n_classes)`.
    pub fn new<R: Rng + ?Sized>(n_classes: usize, channels: usize, std: f64, rng: &mut R) -> LabelEmbedding {
        LabelEmbedding { weight: Init::Normal { mean: 0.0, std }.parameter(&[channels, n_classes], rng) }
    }

    /// The number of classes `K`.
    pub fn n_classes(&self) -> usize {
        self.weight.shape()[1]
    }

    /// `W y` for one-hot labels `y` of shape `(N, K, T)`: `(N, C, T)`.
    pub fn forward(&self, one_hot: &Tensor<f32>) -> Tensor<f32> {
        self.weight.tensor().matmul(one_hot)
    }
}

impl Module<f32> for LabelEmbedding {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        vec![("weight".to_string(), self.weight.clone())]
    }
}

/// The auxiliary classifier head of a conditional critic: class logits per latent step from the
/// critic's last features, `(N, C, T) -> (N, K, T)`, `l_t = W_A f_t + b_A` with `W_A` of shape
/// `(K, C)` and `b_A` of shape `(K, 1)`.
#[derive(Debug, Clone)]
pub struct AuxiliaryClassifier {
    weight: Parameter<f32>,
    bias: Parameter<f32>,
}

impl AuxiliaryClassifier {
    /// `W_A ~ N(0, std^2)` of shape `(n_classes, channels)`, `b_A = 0`.
    pub fn new<R: Rng + ?Sized>(
        n_classes: usize,
        channels: usize,
        std: f64,
        rng: &mut R,
    ) -> AuxiliaryClassifier {
        AuxiliaryClassifier {
            weight: Init::Normal { mean: 0.0, std }.parameter(&[n_classes, channels], rng),
            bias: Init::Constant(0.0).parameter(&[n_classes, 1], rng),
        }
    }

    /// The number of classes `K`.
    pub fn n_classes(&self) -> usize {
        self.weight.shape()[0]
    }

    /// The logits `W_A f + b_A` of features `f` `(N, C, T)`: `(N, K, T)`.
    pub fn forward(&self, features: &Tensor<f32>) -> Tensor<f32> {
        self.weight.tensor().matmul(features).add(&self.bias.tensor())
    }
}

impl Module<f32> for AuxiliaryClassifier {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        vec![("weight".to_string(), self.weight.clone()), ("bias".to_string(), self.bias.clone())]
    }
}

/// The mean cross-entropy of class logits per step `(N, K, T)` against the step labels `(N, T)`,
/// over all `N T` steps (csgn-nn's `cross_entropy` on the logits laid out as `(N T, K)`).
pub fn step_cross_entropy(logits: &Tensor<f32>, steps: ArrayView2<'_, usize>) -> Result<Tensor<f32>> {
    let [n, k, t]: [usize; 3] = logits.shape().try_into().unwrap_or_else(|_| {
        panic!("step_cross_entropy: expected (N, K, T) logits, got {:?}", logits.shape())
    });
    if steps.dim() != (n, t) {
        return Err(TrainError::BadData {
            op: "labels",
            message: format!("{:?} step labels do not fit logits of {n} sequences x {t} steps", steps.dim()),
        });
    }
    let targets: Vec<usize> = steps.iter().copied().collect();
    let flat = logits.permute(&[0, 2, 1]).reshape(&[n * t, k]);
    flat.cross_entropy(&targets).map_err(|e| TrainError::BadData { op: "labels", message: e.to_string() })
}

/// One-hot labels `(N, K, T)` of class indices `(N, T)`; a label of `n_classes` or more is an error
/// naming it.
pub fn one_hot(labels: ArrayView2<'_, usize>, n_classes: usize) -> Result<Tensor<f32>> {
    let (n, t) = labels.dim();
    let mut out = Array3::<f32>::zeros((n, n_classes, t));
    for ((i, step), &label) in labels.indexed_iter() {
        if label >= n_classes {
            return Err(TrainError::BadData {
                op: "labels",
                message: format!(
                    "label {label} of sequence {i}, step {step} is not below the {n_classes} classes"
                ),
            });
        }
        out[[i, label, step]] = 1.0;
    }
    Ok(Tensor::from_array(out.into_dyn()))
}

/// Frame labels `(N, T)` pooled to steps of `factor` frames `(N, T / factor)`: each step takes the
/// label most of its frames have (a tie goes to the label that comes first in the step). `T` must
/// be a multiple of `factor`.
pub fn pool_labels(frame_labels: ArrayView2<'_, usize>, factor: usize) -> Result<Array2<usize>> {
    let (n, t) = frame_labels.dim();
    if factor == 0 || !t.is_multiple_of(factor) {
        return Err(TrainError::BadData {
            op: "labels",
            message: format!("{t} frame labels do not split into latent steps of {factor} frames"),
        });
    }
    Ok(Array2::from_shape_fn((n, t / factor), |(i, step)| {
        let frames = frame_labels.slice(ndarray::s![i, step * factor..(step + 1) * factor]);
        let mut best = (0, frames[0]);
        for &candidate in frames {
            let count = frames.iter().filter(|&&l| l == candidate).count();
            if count > best.0 {
                best = (count, candidate);
            }
        }
        best.1
    }))
}
