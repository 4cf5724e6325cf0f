//! The critic `D` (eq. 3) and the inverse mapping `H` (section 4): skeleton sequences down the pyramid.

use csgn_graph::{DownsampleMode, GraphPyramid, to_f32};
use csgn_nn::Tensor;
use csgn_nn::nn::{Linear, Module, Parameter, VertexMap, minibatch_stddev, prefixed};
use rand::Rng;

use super::conditioning::{AuxiliaryClassifier, LabelEmbedding};
use super::generator::{GraphUp, plan_blocks};
use super::layers::StConv;
use super::{Coarsening, CriticConditioning, GeneratorVariant, ModelConfig};
use crate::error::{Result, TrainError};

/// What an [`Encoder`] ends in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderHead {
    /// The WGAN critic: a fully connected layer from the last block's `(C, T / 16)` features to a
    /// scalar. The features are flattened, so the critic takes sequences of exactly `seq_len` frames.
    Critic {
        /// The training sequence length `T`.
        seq_len: usize,
        /// Inputs per minibatch-standard-deviation group (csgn-nn's `minibatch_stddev`, appended
        /// before the fully connected layer; `training.critic_minibatch_std`); 0: none, the paper.
        minibatch_group: usize,
    },
    /// The inverse mapping `H`: the last block outputs the latent `(C0, T / 16)` directly (no
    /// activation), for any `T` that is a multiple of 16.
    Inverse,
}

/// One block of eq. (3): `F_{k+1} = h(Coar_st(Conv_st(F_k)))`, with the temporal part of the
/// coarsening folded into the temporal convolution's stride.
#[derive(Debug, Clone)]
struct EncoderBlock {
    conv: StConv,
    coarsen: Option<VertexMap<f32>>,
    activation: bool,
}

/// How a conditional critic reads labels ([`CriticConditioning`]).
#[derive(Debug, Clone)]
enum LabelHead {
    Projection(LabelEmbedding),
    Auxiliary(AuxiliaryClassifier),
}

/// The critic or the inverse mapping: an input `Conv_st` at full resolution, then one block per
/// generator block in reverse order, each undoing that block's upsampling (graph coarsening along the
/// pyramid where the generator refined the graph, temporal stride 2 where it doubled `T`), then the
/// head. No batch normalisation (WGAN-GP penalises per-sample gradients). Both follow the pyramid
/// whatever the generator variant.
///
/// ```
/// use csgn_graph::{GraphPyramid, Skeleton};
/// use csgn_nn::Tensor;
/// use csgn_train::model::{Encoder, EncoderHead, ModelConfig};
/// use rand::SeedableRng;
///
/// let pyramid = GraphPyramid::build(&Skeleton::ntu25());
/// let config = ModelConfig::preset("tiny").unwrap();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
/// let critic = Encoder::new(&config, &pyramid, EncoderHead::Critic { seq_len: 32, minibatch_group: 0 }, &mut rng).unwrap();
/// let inverse = Encoder::new(&config, &pyramid, EncoderHead::Inverse, &mut rng).unwrap();
/// let x = Tensor::<f32>::randn(&[2, 3, 32, 25], &mut rng);
/// assert_eq!(critic.forward(&x).shape(), &[2]);
/// assert_eq!(inverse.forward(&x).shape(), &[2, 16, 2]);
/// ```
#[derive(Debug, Clone)]
pub struct Encoder {
    head: EncoderHead,
    input: StConv,
    blocks: Vec<EncoderBlock>,
    fc: Option<Linear<f32>>,
    labels: Option<LabelHead>,
    slope: f32,
    factor: usize,
    in_channels: usize,
}

impl Encoder {
    /// Builds a critic or an inverse mapping for `config` on the skeleton of `pyramid`.
    pub fn new<R: Rng + ?Sized>(
        config: &ModelConfig,
        pyramid: &GraphPyramid,
        head: EncoderHead,
        rng: &mut R,
    ) -> Result<Encoder> {
        config.validate()?;
        let factor = config.temporal_factor();
        if let EncoderHead::Critic { seq_len, .. } = head
            && (seq_len == 0 || !seq_len.is_multiple_of(factor))
        {
            return Err(TrainError::config(
                "data.seq_len",
                format!(
                    "the critic needs a sequence length that is a positive multiple of {factor}, got {seq_len}"
                ),
            ));
        }
        let plans = plan_blocks(&config.with_variant(GeneratorVariant::Csgn), pyramid)?;
        let kind = Some(config.critic_conv);
        let mode = match config.coarsening {
            Coarsening::Select => DownsampleMode::Select,
            Coarsening::MeanPool => DownsampleMode::MeanPool,
        };
        let k_t = config.temporal_kernel;
        let widths = &config.critic_channels;
        let input = StConv::new(
            kind,
            config.out_channels,
            widths[0],
            Some(pyramid.level(0)),
            k_t,
            1,
            config.edge_importance,
            rng,
        );
        let n_blocks = plans.len();
        let mut blocks = Vec::with_capacity(n_blocks);
        for (j, plan) in plans.iter().rev().enumerate() {
            let last = j + 1 == n_blocks;
            let c_in = widths[j];
            let c_out = match (last, head) {
                (true, EncoderHead::Inverse) => config.latent_channels,
                (true, EncoderHead::Critic { .. }) => widths[j],
                (false, _) => widths[j + 1],
            };
            let level = plan.level.map(|l| pyramid.level(l));
            let stride = if plan.temporal_up { 2 } else { 1 };
            let conv = StConv::new(kind, c_in, c_out, level, k_t, stride, config.edge_importance, rng);
            let coarsen = match plan.graph_up {
                GraphUp::Pyramid { to } => Some(VertexMap::new(to_f32(&pyramid.downsample_matrix(to, mode)))),
                GraphUp::None | GraphUp::Broadcast => None,
            };
            blocks.push(EncoderBlock { conv, coarsen, activation: !(last && head == EncoderHead::Inverse) });
        }
        let fc = match head {
            EncoderHead::Critic { seq_len, minibatch_group } => {
                let features = widths[n_blocks - 1] + usize::from(minibatch_group > 0);
                Some(Linear::new(features * (seq_len / factor), 1, true, rng))
            }
            EncoderHead::Inverse => None,
        };
        // The label head of a conditional critic is drawn last, so that an unconditional critic's
        // weights do not depend on conditioning.
        let labels = match head {
            EncoderHead::Critic { seq_len, .. } if config.classes > 0 => {
                let (channels, steps) = (widths[n_blocks - 1], seq_len / factor);
                Some(match config.critic_conditioning {
                    CriticConditioning::Projection => {
                        let std = 1.0 / ((channels * steps) as f64).sqrt();
                        LabelHead::Projection(LabelEmbedding::new(config.classes, channels, std, rng))
                    }
                    CriticConditioning::Auxiliary | CriticConditioning::Info => {
                        let std = 1.0 / (channels as f64).sqrt();
                        LabelHead::Auxiliary(AuxiliaryClassifier::new(config.classes, channels, std, rng))
                    }
                })
            }
            _ => None,
        };
        Ok(Encoder {
            head,
            input,
            blocks,
            fc,
            labels,
            slope: config.leaky_slope as f32,
            factor,
            in_channels: config.out_channels,
        })
    }

    /// The head.
    pub fn head(&self) -> EncoderHead {
        self.head
    }

    /// `(N, C_out, T, V)` to critic values `(N)` or latents `(N, C0, T / 16)`. An
    /// auxiliary-classifier critic's value ignores labels, so this is its value too.
    ///
    /// Panics naming the shapes if `x` does not fit (wrong channels, or a length the critic's head or
    /// the temporal factor does not accept), and for a projection critic, which needs labels.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        assert!(
            !self.takes_labels(),
            "Encoder::forward: a projection critic needs labels (Encoder::forward_labelled)"
        );
        self.forward_impl(x, None).0
    }

    /// The value `D(x, y)` of a projection critic ([`ModelConfig::classes`] > 0, the projection
    /// discriminator of Miyato and Koyama, ICLR 2018): the unconditional value plus
    /// `sum_t <W_D y_t, mean_v phi(x)_t>`, with `phi(x)` the last block's features `(C, T / 16, V')`
    /// and `y` the one-hot labels `(N, K, T / 16)` of the latent steps.
    pub fn forward_labelled(&self, x: &Tensor<f32>, labels: &Tensor<f32>) -> Tensor<f32> {
        assert!(self.takes_labels(), "Encoder::forward_labelled: the critic has no projection");
        self.forward_impl(x, Some(labels)).0
    }

    /// The value `D(x)` and the class logits per latent step `(N, K, T / 16)` of an
    /// auxiliary-classifier critic, from one pass: `l_t = W_A mean_v phi(x)_t + b_A`.
    pub fn forward_with_logits(&self, x: &Tensor<f32>) -> (Tensor<f32>, Tensor<f32>) {
        assert!(
            matches!(self.labels, Some(LabelHead::Auxiliary(_))),
            "Encoder::forward_with_logits: the critic has no auxiliary classifier"
        );
        let (value, logits) = self.forward_impl(x, None);
        (value, logits.expect("an auxiliary critic gives logits"))
    }

    /// Whether the critic is conditional, by projection or by an auxiliary classifier.
    pub fn is_conditional(&self) -> bool {
        self.labels.is_some()
    }

    /// Whether the critic's value takes labels (a projection critic, [`Encoder::forward_labelled`]).
    pub fn takes_labels(&self) -> bool {
        matches!(self.labels, Some(LabelHead::Projection(_)))
    }

    /// Whether the critic has an auxiliary classifier ([`Encoder::forward_with_logits`]).
    pub fn has_classifier(&self) -> bool {
        matches!(self.labels, Some(LabelHead::Auxiliary(_)))
    }

    /// The value (or latent) and, for an auxiliary-classifier critic, its class logits.
    fn forward_impl(
        &self,
        x: &Tensor<f32>,
        labels: Option<&Tensor<f32>>,
    ) -> (Tensor<f32>, Option<Tensor<f32>>) {
        let [n_batch, c, t_len, _]: [usize; 4] = x.shape().try_into().unwrap_or_else(|_| {
            panic!("Encoder::forward: expected an (N, C, T, V) tensor, got {:?}", x.shape())
        });
        assert!(
            c == self.in_channels && t_len.is_multiple_of(self.factor),
            "Encoder::forward: input {:?} needs {} channels and a length that is a multiple of {}",
            x.shape(),
            self.in_channels,
            self.factor
        );
        let mut h = self.input.forward(x).leaky_relu(self.slope);
        for block in &self.blocks {
            h = block.conv.forward(&h);
            if let Some(map) = &block.coarsen {
                h = map.forward(&h);
            }
            if block.activation {
                h = h.leaky_relu(self.slope);
            }
        }
        match (&self.fc, self.head) {
            (Some(fc), EncoderHead::Critic { seq_len, minibatch_group }) => {
                assert_eq!(
                    t_len,
                    seq_len,
                    "Encoder::forward: the critic takes {seq_len} frames, got {:?}",
                    x.shape()
                );
                let (projected, logits) = match (&self.labels, labels) {
                    (Some(LabelHead::Projection(projection)), Some(labels)) => {
                        let features = h.mean(&[3], false);
                        assert_eq!(
                            labels.shape(),
                            [n_batch, projection.n_classes(), features.shape()[2]],
                            "Encoder::forward_labelled: labels {:?} do not fit the critic's features {:?}",
                            labels.shape(),
                            features.shape()
                        );
                        (Some(projection.forward(labels).mul(&features).sum(&[1, 2], false)), None)
                    }
                    (Some(LabelHead::Auxiliary(classifier)), _) => {
                        (None, Some(classifier.forward(&h.mean(&[3], false))))
                    }
                    _ => (None, None),
                };
                if minibatch_group > 0 {
                    h = minibatch_stddev(&h, minibatch_group);
                }
                let flat: usize = h.shape()[1..].iter().product();
                let value = fc.forward(&h.reshape(&[n_batch, flat])).reshape(&[n_batch]);
                match projected {
                    Some(p) => (value.add(&p), logits),
                    None => (value, logits),
                }
            }
            _ => {
                let [_, c0, t0, v]: [usize; 4] = h.shape().try_into().expect("4-D");
                debug_assert_eq!(v, 1, "the inverse mapping ends at the single-vertex level");
                (h.reshape(&[n_batch, c0, t0 * v]), None)
            }
        }
    }
}

impl Module<f32> for Encoder {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("input", self.input.parameters());
        for (b, block) in self.blocks.iter().enumerate() {
            out.extend(prefixed(&format!("blocks.{b}.conv"), block.conv.parameters()));
        }
        if let Some(fc) = &self.fc {
            out.extend(prefixed("fc", fc.parameters()));
        }
        match &self.labels {
            Some(LabelHead::Projection(projection)) => {
                out.extend(prefixed("projection", projection.parameters()))
            }
            Some(LabelHead::Auxiliary(classifier)) => {
                out.extend(prefixed("auxiliary", classifier.parameters()))
            }
            None => {}
        }
        out
    }
}
