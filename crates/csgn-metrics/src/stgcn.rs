//! The ST-GCN action classifier (Yan et al., AAAI 2018; github.com/yysijie/st-gcn, `net/st_gcn.py`) used
//! for FID and IS, for any skeleton.
//!
//! Architecture: input batch normalisation over the `V * C` channels (channel `v * C + c`, as ST-GCN's
//! `data_bn`); a stack of ST-GCN blocks; global average pooling over frames and joints (the feature
//! vector for FID); a linear layer to the class logits; softmax (the probabilities for IS).
//!
//! One block (ST-GCN's `st_gcn` module, `net/st_gcn.py`), with `A_k` the spatial partition
//! (`[k, v_in, w_out]`, column-normalised `A D^-1`) and `M_k` the learnable edge importance
//! (initialised to 1):
//! 1. `z = W_g x + b_g` (1x1 convolution to `K * C_out` channels);
//! 2. `y = sum_k z_k (A_k * M_k)` (contraction over the input joint);
//! 3. BN, ReLU, temporal convolution (kernel 9, padding 4, stride `s`), BN, dropout;
//! 4. plus the residual (none in the first block, identity when shapes agree, else a strided 1x1
//!    convolution + BN), then ReLU.
//!
//! The temporal and residual convolutions have no bias: a bias right before batch normalisation is
//! cancelled by it. Weights are initialised as in ST-GCN's training code: convolutions and the final
//! layer `N(0, 0.02)` with zero bias, BN scales `N(1, 0.02)` with zero shift.
//!
//! The network is a [`csgn_nn::nn::Module`] built from csgn-nn's layers ([`GraphConv`], [`BatchNorm`],
//! [`TemporalConv`], [`Linear`]): training differentiates it with csgn-nn's autodiff, inference runs
//! the same layers in eval mode under [`csgn_nn::no_grad`].

use csgn_graph::{HopCompat, PartitionStrategy, Skeleton};
use csgn_nn::kernels::ConvGeometry;
use csgn_nn::nn::{BatchNorm, Buffer, GraphConv, Linear, Module, Parameter, TemporalConv, prefixed};
use csgn_nn::{Tensor, no_grad};
use ndarray::{Array2, Array3, ArrayD, ArrayView4, Ix2, IxDyn};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, first_non_finite};
use crate::train::TrainingRecord;

/// Batch-normalisation epsilon (PyTorch's default).
pub const BN_EPS: f32 = 1e-5;
/// Running-statistics momentum of batch normalisation (PyTorch's default).
pub const BN_MOMENTUM: f32 = 0.1;

/// One ST-GCN block: output channels, temporal stride and whether it has a residual connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockSpec {
    /// Output channels `C_out`.
    pub out_channels: usize,
    /// Temporal stride `s` of the block's temporal convolution.
    pub stride: usize,
    /// Whether the block adds a residual (ST-GCN's first block has none).
    pub residual: bool,
}

/// The architecture of a classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StgcnConfig {
    /// A name for reports (`"full"`, `"tiny"`, ...).
    pub name: String,
    /// Input channels `C` (3 for xyz positions).
    pub in_channels: usize,
    /// The number of action classes.
    pub n_classes: usize,
    /// Frames of one input snippet (32 in the paper).
    pub snippet_len: usize,
    /// The blocks, input to output.
    pub blocks: Vec<BlockSpec>,
    /// The temporal kernel size (9 in ST-GCN; odd).
    pub temporal_kernel: usize,
    /// Dropout probability after the second BN of every block (0.5 for ST-GCN on NTU).
    pub dropout: f32,
    /// Whether the edge-importance weights `M_k` are learned.
    pub edge_importance: bool,
    /// Hop-distance convention of the spatial partition.
    pub hop_compat: HopCompat,
    /// Whether every snippet is translated so that the skeleton's centre joint has zero mean over the
    /// snippet's frames (per sample and channel) before the input BN. Makes the classifier invariant
    /// to where the subject stands; applied identically to real and generated data.
    pub centre_input: bool,
}

impl StgcnConfig {
    /// The full ST-GCN configuration (the `Model` of ST-GCN's `net/st_gcn.py`): 64, 64, 64, 64,
    /// 128 (stride 2), 128, 128, 256 (stride 2), 256, 256, the first without residual; dropout 0.5;
    /// 32-frame input.
    pub fn full(n_classes: usize) -> StgcnConfig {
        let widths =
            [(64, 1), (64, 1), (64, 1), (64, 1), (128, 2), (128, 1), (128, 1), (256, 2), (256, 1), (256, 1)];
        StgcnConfig {
            name: "full".into(),
            in_channels: 3,
            n_classes,
            snippet_len: 32,
            blocks: widths
                .iter()
                .enumerate()
                .map(|(i, &(out_channels, stride))| BlockSpec { out_channels, stride, residual: i > 0 })
                .collect(),
            temporal_kernel: 9,
            dropout: 0.5,
            edge_importance: true,
            hop_compat: HopCompat::TrueDistance,
            centre_input: true,
        }
    }

    /// A small configuration for a 2-core machine: 16, 32 (stride 2), 32 (stride 2), the first without
    /// residual; dropout 0.1.
    pub fn tiny(n_classes: usize) -> StgcnConfig {
        StgcnConfig {
            name: "tiny".into(),
            blocks: vec![
                BlockSpec { out_channels: 16, stride: 1, residual: false },
                BlockSpec { out_channels: 32, stride: 2, residual: true },
                BlockSpec { out_channels: 32, stride: 2, residual: true },
            ],
            dropout: 0.1,
            ..StgcnConfig::full(n_classes)
        }
    }

    /// A middle configuration: 32, 32, 64 (stride 2), 64, 128 (stride 2), 128; dropout 0.3.
    pub fn small(n_classes: usize) -> StgcnConfig {
        let widths = [(32, 1), (32, 1), (64, 2), (64, 1), (128, 2), (128, 1)];
        StgcnConfig {
            name: "small".into(),
            blocks: widths
                .iter()
                .enumerate()
                .map(|(i, &(out_channels, stride))| BlockSpec { out_channels, stride, residual: i > 0 })
                .collect(),
            dropout: 0.3,
            ..StgcnConfig::full(n_classes)
        }
    }

    /// A configuration by name: `full`, `small` or `tiny`.
    pub fn by_name(name: &str, n_classes: usize) -> Result<StgcnConfig> {
        match name {
            "full" => Ok(StgcnConfig::full(n_classes)),
            "small" => Ok(StgcnConfig::small(n_classes)),
            "tiny" => Ok(StgcnConfig::tiny(n_classes)),
            other => Err(MetricsError::invalid(
                "StgcnConfig::by_name",
                "configuration",
                format!("unknown {other:?} (expected full, small or tiny)"),
            )),
        }
    }

    /// The feature dimension (width of the last block).
    pub fn feature_dim(&self) -> usize {
        self.blocks.last().map_or(self.in_channels, |b| b.out_channels)
    }

    /// The number of values (parameters and running statistics) of a classifier of this
    /// configuration on a partition of `n_subsets` subsets of `n_joints` joints, or `None` if it does
    /// not fit in a `u64` (a checkpoint reader compares it with the file before building anything).
    pub fn tensor_values(&self, n_subsets: usize, n_joints: usize) -> Option<u64> {
        let (k, v) = (n_subsets as u64, n_joints as u64);
        let mul = |a: u64, b: u64| a.checked_mul(b);
        let importance = if self.edge_importance { mul(mul(k, v)?, v)? } else { 0 };
        let mut total = mul(4, mul(v, self.in_channels as u64)?)?;
        let mut c_in = self.in_channels as u64;
        for block in &self.blocks {
            let c_out = block.out_channels as u64;
            let gcn = mul(mul(k, c_out)?, c_in.checked_add(1)?)?;
            let tcn = mul(mul(self.temporal_kernel as u64, c_out)?, c_out)?;
            let residual = if block.residual && (c_in != c_out || block.stride != 1) {
                mul(c_out, c_in.checked_add(4)?)?
            } else {
                0
            };
            let block_total = [gcn, importance, tcn, residual, mul(8, c_out)?]
                .into_iter()
                .try_fold(0u64, |acc, x| acc.checked_add(x))?;
            total = total.checked_add(block_total)?;
            c_in = c_out;
        }
        total.checked_add(mul(self.n_classes as u64, c_in.checked_add(1)?)?)
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<()> {
        const OP: &str = "StgcnConfig::validate";
        if self.blocks.is_empty() {
            return Err(MetricsError::invalid(OP, "blocks", "at least one block is needed"));
        }
        if self.temporal_kernel.is_multiple_of(2) {
            return Err(MetricsError::invalid(
                OP,
                "temporal_kernel",
                format!("{} is not odd", self.temporal_kernel),
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(MetricsError::invalid(OP, "dropout", format!("{} is not in [0, 1)", self.dropout)));
        }
        if self.in_channels == 0 || self.n_classes < 2 || self.snippet_len == 0 {
            return Err(MetricsError::invalid(
                OP,
                "sizes",
                format!(
                    "in_channels {}, n_classes {} (at least 2), snippet_len {}",
                    self.in_channels, self.n_classes, self.snippet_len
                ),
            ));
        }
        if let Some(block) = self.blocks.iter().find(|b| b.out_channels == 0 || b.stride == 0) {
            return Err(MetricsError::invalid(
                OP,
                "blocks",
                format!("{block:?} has zero channels or stride"),
            ));
        }
        Ok(())
    }
}

/// What a forward pass returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Inference {
    /// Pooled features `(N, D)`, the FID feature.
    pub features: Array2<f32>,
    /// Class logits `(N, n_classes)`.
    pub logits: Array2<f32>,
    /// Class probabilities `(N, n_classes)` (softmax of the logits).
    pub probabilities: Array2<f32>,
}

/// An array of `shape` drawn from `N(mean, std^2)` (ST-GCN's initialisation).
fn normal_array<R: Rng + ?Sized>(shape: &[usize], mean: f32, std: f32, rng: &mut R) -> ArrayD<f32> {
    ArrayD::from_shape_simple_fn(IxDyn(shape), || {
        let z: f64 = StandardNormal.sample(rng);
        mean + std * z as f32
    })
}

/// A batch normalisation over `channels` with its scale drawn from `N(1, 0.02^2)`, in eval mode.
fn new_bn<R: Rng + ?Sized>(channels: usize, rng: &mut R) -> BatchNorm<f32> {
    let mut bn = BatchNorm::new(channels);
    bn.weight.set(normal_array(&[channels], 1.0, 0.02, rng));
    bn.momentum = f64::from(BN_MOMENTUM);
    bn.eps = f64::from(BN_EPS);
    bn.set_training(false);
    bn
}

/// The residual branch of a block.
#[derive(Debug)]
enum Residual {
    /// No residual (the first block).
    None,
    /// `x` itself.
    Identity,
    /// A strided 1x1 convolution `(C_out, C_in, 1)` then BN.
    Conv { conv: TemporalConv<f32>, bn: BatchNorm<f32> },
}

/// One ST-GCN block (see the module documentation).
#[derive(Debug)]
struct Block {
    gcn: GraphConv<f32>,
    bn1: BatchNorm<f32>,
    tcn: TemporalConv<f32>,
    bn2: BatchNorm<f32>,
    residual: Residual,
}

impl Block {
    /// `(N, C_in, T, V)` to `(N, C_out, T_out, V)`; dropout with probability `dropout` when `rng` is
    /// given (training).
    fn forward(&self, x: &Tensor<f32>, dropout: f32, rng: Option<&mut ChaCha8Rng>) -> Tensor<f32> {
        let y = self.bn1.forward(&self.gcn.forward(x)).relu();
        let mut y = self.bn2.forward(&self.tcn.forward(&y));
        if let Some(rng) = rng {
            y = y.dropout(f64::from(dropout), true, rng).expect("the configuration checks the dropout");
        }
        let y = match &self.residual {
            Residual::None => y,
            Residual::Identity => y.add(x),
            Residual::Conv { conv, bn } => y.add(&bn.forward(&conv.forward(x))),
        };
        y.relu()
    }
}

impl Module<f32> for Block {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("gcn", self.gcn.parameters());
        out.extend(prefixed("bn1", self.bn1.parameters()));
        out.extend(prefixed("tcn", self.tcn.parameters()));
        out.extend(prefixed("bn2", self.bn2.parameters()));
        if let Residual::Conv { conv, bn } = &self.residual {
            out.extend(prefixed("residual.conv", conv.parameters()));
            out.extend(prefixed("residual.bn", bn.parameters()));
        }
        out
    }

    fn buffers(&self) -> Vec<(String, Buffer<f32>)> {
        let mut out = prefixed("bn1", self.bn1.buffers());
        out.extend(prefixed("bn2", self.bn2.buffers()));
        if let Residual::Conv { bn, .. } = &self.residual {
            out.extend(prefixed("residual.bn", bn.buffers()));
        }
        out
    }

    fn set_training(&mut self, training: bool) {
        self.bn1.set_training(training);
        self.bn2.set_training(training);
        if let Residual::Conv { bn, .. } = &mut self.residual {
            bn.set_training(training);
        }
    }
}

/// An ST-GCN classifier: configuration, skeleton graph, the network (a csgn-nn [`Module`] whose
/// parameters are named `data_bn.weight`, `blocks.0.gcn.weight`, ..., `fc.bias`) and, for a trained
/// one, what it was trained on.
///
/// A classifier is in eval mode except inside [`crate::train_classifier`]; cloning copies the values.
#[derive(Debug)]
pub struct StgcnClassifier {
    config: StgcnConfig,
    skeleton_name: String,
    /// The spatial partition `A_k`, `[k, v_in, w_out]`.
    partition: Array3<f32>,
    /// The skeleton's centre joint (the reference of [`StgcnConfig::centre_input`]).
    centre_joint: usize,
    data_bn: BatchNorm<f32>,
    blocks: Vec<Block>,
    fc: Linear<f32>,
    training: Option<TrainingRecord>,
}

impl Clone for StgcnClassifier {
    /// A classifier with copies of every parameter and running statistic (csgn-nn's parameter handles
    /// would otherwise be shared).
    fn clone(&self) -> Self {
        let copy = StgcnClassifier::with_partition(
            self.config.clone(),
            self.skeleton_name.clone(),
            self.partition.clone(),
            self.centre_joint,
            0,
        )
        .expect("the original was built from the same configuration");
        for ((_, to), (_, from)) in copy.parameters().iter().zip(self.parameters()) {
            to.set(from.tensor().to_array());
        }
        for ((_, to), (_, from)) in copy.buffers().iter().zip(self.buffers()) {
            to.set(from.get());
        }
        StgcnClassifier { training: self.training.clone(), ..copy }
    }
}

impl Module<f32> for StgcnClassifier {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("data_bn", self.data_bn.parameters());
        for (i, block) in self.blocks.iter().enumerate() {
            out.extend(prefixed(&format!("blocks.{i}"), block.parameters()));
        }
        out.extend(prefixed("fc", self.fc.parameters()));
        out
    }

    fn buffers(&self) -> Vec<(String, Buffer<f32>)> {
        let mut out = prefixed("data_bn", self.data_bn.buffers());
        for (i, block) in self.blocks.iter().enumerate() {
            out.extend(prefixed(&format!("blocks.{i}"), block.buffers()));
        }
        out
    }

    fn set_training(&mut self, training: bool) {
        self.data_bn.set_training(training);
        for block in &mut self.blocks {
            block.set_training(training);
        }
    }
}

impl StgcnClassifier {
    /// A freshly initialised classifier for `skeleton` (its spatial partition, as ST-GCN's
    /// `net/utils/graph.py`), with weights drawn from `seed`.
    pub fn new(config: StgcnConfig, skeleton: &Skeleton, seed: u64) -> Result<StgcnClassifier> {
        let partition =
            csgn_graph::to_f32(&skeleton.partition(PartitionStrategy::Spatial, config.hop_compat));
        StgcnClassifier::with_partition(
            config,
            skeleton.name().to_string(),
            partition,
            skeleton.centre(),
            seed,
        )
    }

    /// A freshly initialised classifier on a given partition tensor `[k, v_in, w_out]`, in eval mode.
    ///
    /// The draws from `seed` come in the order of the hand-written engine this replaced (per block:
    /// the residual convolution and its BN scale, the graph convolution, BN 1, the temporal
    /// convolution as `(K_t, C_out, C_in)`, BN 2; then the input BN and the head), so a seed gives the
    /// same initial weights as before.
    pub(crate) fn with_partition(
        config: StgcnConfig,
        skeleton_name: String,
        partition: Array3<f32>,
        centre_joint: usize,
        seed: u64,
    ) -> Result<StgcnClassifier> {
        const OP: &str = "StgcnClassifier::new";
        config.validate()?;
        let (n_subsets, n_joints, n_out) = partition.dim();
        if n_subsets == 0 || n_joints == 0 || n_joints != n_out {
            return Err(MetricsError::invalid(
                OP,
                "partition",
                format!("shape {:?} is not (K, V, V) with K, V >= 1", partition.shape()),
            ));
        }
        if centre_joint >= n_joints {
            return Err(MetricsError::invalid(
                OP,
                "centre joint",
                format!("{centre_joint} is not one of the {n_joints} joints"),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // The layers' own initialisers draw from here; every value they draw is replaced.
        let mut scratch = ChaCha8Rng::seed_from_u64(0);
        let k_t = config.temporal_kernel;
        let mut in_channels = config.in_channels;
        let mut blocks = Vec::with_capacity(config.blocks.len());
        for spec in &config.blocks {
            let (c_in, c_out) = (in_channels, spec.out_channels);
            let residual = if !spec.residual {
                Residual::None
            } else if c_in == c_out && spec.stride == 1 {
                Residual::Identity
            } else {
                let conv = TemporalConv::new(
                    c_in,
                    c_out,
                    ConvGeometry::new(1, spec.stride, 0, 1),
                    false,
                    &mut scratch,
                );
                conv.weight.set(normal_array(&[c_out, c_in, 1], 0.0, 0.02, &mut rng));
                Residual::Conv { conv, bn: new_bn(c_out, &mut rng) }
            };
            let gcn =
                GraphConv::new(c_in, c_out, partition.clone(), true, config.edge_importance, &mut scratch);
            gcn.weight.set(normal_array(&[n_subsets * c_out, c_in], 0.0, 0.02, &mut rng));
            if let Some(bias) = &gcn.bias {
                bias.set(ArrayD::zeros(IxDyn(&[n_subsets * c_out])));
            }
            let bn1 = new_bn(c_out, &mut rng);
            let geometry = ConvGeometry::new(k_t, spec.stride, (k_t - 1) / 2, 1);
            let tcn = TemporalConv::new(c_out, c_out, geometry, false, &mut scratch);
            let taps_first = normal_array(&[k_t, c_out, c_out], 0.0, 0.02, &mut rng);
            tcn.weight.set(taps_first.permuted_axes(IxDyn(&[1, 2, 0])).as_standard_layout().into_owned());
            let bn2 = new_bn(c_out, &mut rng);
            blocks.push(Block { gcn, bn1, tcn, bn2, residual });
            in_channels = c_out;
        }
        let data_bn = new_bn(n_joints * config.in_channels, &mut rng);
        let fc = Linear::new(in_channels, config.n_classes, true, &mut scratch);
        fc.weight.set(normal_array(&[config.n_classes, in_channels], 0.0, 0.02, &mut rng));
        if let Some(bias) = &fc.bias {
            bias.set(ArrayD::zeros(IxDyn(&[config.n_classes])));
        }
        Ok(StgcnClassifier {
            config,
            skeleton_name,
            partition,
            centre_joint,
            data_bn,
            blocks,
            fc,
            training: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &StgcnConfig {
        &self.config
    }

    /// The name of the skeleton the classifier was built for.
    pub fn skeleton_name(&self) -> &str {
        &self.skeleton_name
    }

    /// The spatial partition `A_k`, `[k, v_in, w_out]`.
    pub fn partition(&self) -> &Array3<f32> {
        &self.partition
    }

    /// The skeleton's centre joint (the reference of [`StgcnConfig::centre_input`]).
    pub fn centre_joint(&self) -> usize {
        self.centre_joint
    }

    /// What the classifier was trained on, if it was trained by [`crate::train_classifier`].
    pub fn training(&self) -> Option<&TrainingRecord> {
        self.training.as_ref()
    }

    /// The training record, to add what the caller knows of the data ([`TrainingRecord::source`]).
    pub fn training_mut(&mut self) -> Option<&mut TrainingRecord> {
        self.training.as_mut()
    }

    /// Replaces the training record (checkpoint loading and training set it).
    pub(crate) fn set_training_record(&mut self, record: Option<TrainingRecord>) {
        self.training = record;
    }

    /// The number of joints `V`.
    pub fn n_joints(&self) -> usize {
        self.partition.shape()[1]
    }

    /// The number of learnable parameters.
    pub fn n_parameters(&self) -> usize {
        self.num_parameters()
    }

    /// Checks that `skeleton` is the one the classifier was built for: same joint count and the same
    /// spatial partition (so a skeleton with the same joint count but other bones is rejected too).
    pub fn check_skeleton(&self, skeleton: &Skeleton) -> Result<()> {
        const OP: &str = "StgcnClassifier::check_skeleton";
        if skeleton.n_joints() != self.n_joints() {
            return Err(MetricsError::invalid(
                OP,
                "skeleton",
                format!(
                    "the classifier was built for {:?} with {} joints, got {:?} with {}",
                    self.skeleton_name,
                    self.n_joints(),
                    skeleton.name(),
                    skeleton.n_joints()
                ),
            ));
        }
        let partition =
            csgn_graph::to_f32(&skeleton.partition(PartitionStrategy::Spatial, self.config.hop_compat));
        let same = partition.shape() == self.partition.shape()
            && partition.iter().zip(self.partition.iter()).all(|(a, b)| (a - b).abs() <= 1e-6);
        if !same || skeleton.centre() != self.centre_joint {
            return Err(MetricsError::invalid(
                OP,
                "skeleton",
                format!(
                    "{:?} has {} joints like the classifier's {:?}, but other bones or centre",
                    skeleton.name(),
                    skeleton.n_joints(),
                    self.skeleton_name
                ),
            ));
        }
        Ok(())
    }

    /// Checks that a batch `(N, C, T, V)` fits the classifier.
    pub fn check_input(&self, op: &'static str, shape: &[usize]) -> Result<()> {
        let expected = [self.config.in_channels, self.config.snippet_len, self.n_joints()];
        let names = ["channels", "frames", "joints"];
        if shape.len() != 4 {
            return Err(MetricsError::invalid(
                op,
                "input",
                format!("expected (N, C, T, V), got shape {shape:?}"),
            ));
        }
        for ((&want, &got), what) in expected.iter().zip(&shape[1..]).zip(names) {
            if want != got {
                return Err(MetricsError::DimensionMismatch { op, what, expected: want, got });
            }
        }
        Ok(())
    }

    /// The input `(N, C, T, V)` as a tensor, each `(sample, channel)` translated so that joint
    /// `centre_joint` has zero mean over the frames when [`StgcnConfig::centre_input`] is set (the mean
    /// accumulated in `f64`).
    fn input_tensor(&self, x: ArrayView4<'_, f32>) -> Tensor<f32> {
        let (_, _, t, v) = x.dim();
        let mut input = x.as_standard_layout().into_owned();
        if self.config.centre_input {
            let joint = self.centre_joint;
            let values = input.as_slice_mut().expect("standard layout");
            values.par_chunks_mut(t * v).for_each(|sample| {
                let mean =
                    sample.iter().skip(joint).step_by(v).map(|&x| f64::from(x)).sum::<f64>() / t as f64;
                let mean = mean as f32;
                sample.iter_mut().for_each(|x| *x -= mean);
            });
        }
        Tensor::from_array(input.into_dyn())
    }

    /// The forward pass of a batch `(N, C, T, V)`: pooled features `(N, D)` and logits `(N, K)`.
    /// Batch normalisation follows the modules' mode; dropout is applied when `rng` is given.
    pub(crate) fn forward(
        &self,
        x: ArrayView4<'_, f32>,
        mut rng: Option<&mut ChaCha8Rng>,
    ) -> (Tensor<f32>, Tensor<f32>) {
        let (n, c, t, v) = x.dim();
        // Input BN over the V * C channels `v * C + c` of `(N, V C, T)`, as ST-GCN's `data_bn`.
        let h = self.input_tensor(x).permute(&[0, 3, 1, 2]).reshape(&[n, v * c, t]);
        let mut h = self.data_bn.forward(&h).reshape(&[n, v, c, t]).permute(&[0, 2, 3, 1]);
        for block in &self.blocks {
            h = block.forward(&h, self.config.dropout, rng.as_deref_mut());
        }
        let features = h.mean(&[2, 3], false);
        let logits = self.fc.forward(&features);
        (features, logits)
    }

    /// No-grad inference on a batch `(N, C, T, V)`: pooled features and class probabilities.
    ///
    /// Errors: a batch that does not fit the classifier, or non-finite input.
    pub fn infer(&self, snippets: ArrayView4<'_, f32>) -> Result<Inference> {
        const OP: &str = "StgcnClassifier::infer";
        self.check_input(OP, snippets.shape())?;
        if let Some(index) = first_non_finite(snippets.iter()) {
            return Err(MetricsError::NonFinite { op: OP, what: "snippets", index });
        }
        if snippets.shape()[0] == 0 {
            return Ok(Inference {
                features: Array2::zeros((0, self.config.feature_dim())),
                logits: Array2::zeros((0, self.config.n_classes)),
                probabilities: Array2::zeros((0, self.config.n_classes)),
            });
        }
        let (features, logits) = no_grad(|| self.forward(snippets, None));
        let logits = matrix(&logits);
        Ok(Inference { features: matrix(&features), probabilities: softmax_rows(&logits), logits })
    }

    /// The logits of a batch in eval mode (no input checks).
    pub(crate) fn logits_eval(&self, snippets: ArrayView4<'_, f32>) -> Array2<f32> {
        matrix(&no_grad(|| self.forward(snippets, None)).1)
    }
}

/// A 2-D tensor's value as a matrix.
fn matrix(t: &Tensor<f32>) -> Array2<f32> {
    t.to_array().into_dimensionality::<Ix2>().expect("a 2-D tensor")
}

/// Row-wise softmax of logits.
pub(crate) fn softmax_rows(logits: &Array2<f32>) -> Array2<f32> {
    let mut out = logits.clone();
    for mut row in out.rows_mut() {
        let max = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        row.mapv_inplace(|v| (v - max).exp());
        let total: f32 = row.sum();
        row.mapv_inplace(|v| v / total);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array4;
    use rand::RngExt;

    /// A 6-joint tree (a spine with two arms).
    fn small_skeleton() -> Skeleton {
        let names = (0..6).map(|i| format!("j{i}")).collect();
        Skeleton::from_parents("six", names, vec![None, Some(0), Some(1), Some(1), Some(2), Some(3)], 1)
            .unwrap()
    }

    fn small_config() -> StgcnConfig {
        StgcnConfig {
            name: "check".into(),
            snippet_len: 12,
            n_classes: 4,
            temporal_kernel: 5,
            dropout: 0.25,
            blocks: vec![
                BlockSpec { out_channels: 4, stride: 1, residual: false },
                BlockSpec { out_channels: 6, stride: 2, residual: true },
                BlockSpec { out_channels: 6, stride: 1, residual: true },
                BlockSpec { out_channels: 5, stride: 3, residual: true },
            ],
            ..StgcnConfig::tiny(4)
        }
    }

    #[test]
    fn eval_mode_is_deterministic_and_batch_independent() {
        let skeleton = small_skeleton();
        let mut model = StgcnClassifier::new(small_config(), &skeleton, 11).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x = Array4::from_shape_fn((6, 3, 12, 6), |_| rng.random::<f32>());
        // A few training passes give the running statistics non-trivial values.
        model.set_training(true);
        for _ in 0..3 {
            let _ = model.forward(x.view(), Some(&mut rng));
        }
        model.set_training(false);
        let all = model.infer(x.view()).unwrap();
        let first_two = model.infer(x.slice(ndarray::s![0..2, .., .., ..])).unwrap();
        for (a, b) in all.features.slice(ndarray::s![0..2, ..]).iter().zip(first_two.features.iter()) {
            assert!((a - b).abs() <= 1e-5 * a.abs().max(1.0), "{a} vs {b}");
        }
        assert_eq!(all, model.infer(x.view()).unwrap());
        for row in all.probabilities.rows() {
            assert!((row.sum() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn clones_copy_values_and_seeds_repeat() {
        let skeleton = small_skeleton();
        let model = StgcnClassifier::new(small_config(), &skeleton, 3).unwrap();
        let copy = model.clone();
        let again = StgcnClassifier::new(small_config(), &skeleton, 3).unwrap();
        assert_eq!(model.fingerprint(), again.fingerprint());
        assert_eq!(model.fingerprint(), copy.fingerprint());
        let (_, weight) = &copy.parameters()[0];
        weight.set(weight.tensor().to_array().mapv(|w| w + 1.0));
        assert_ne!(model.fingerprint(), copy.fingerprint(), "a clone shares no parameter");
        let names: Vec<String> = model.parameters().into_iter().map(|(n, _)| n).collect();
        assert_eq!(
            names[..4],
            ["data_bn.weight", "data_bn.bias", "blocks.0.gcn.weight", "blocks.0.gcn.bias"]
        );
        assert!(names.contains(&"blocks.1.residual.conv.weight".to_string()));
        assert!(names.contains(&"blocks.0.gcn.edge_importance".to_string()));
    }

    #[test]
    fn full_config_matches_the_stgcn_layout() {
        let config = StgcnConfig::full(60);
        let widths: Vec<(usize, usize)> = config.blocks.iter().map(|b| (b.out_channels, b.stride)).collect();
        assert_eq!(
            widths,
            vec![
                (64, 1),
                (64, 1),
                (64, 1),
                (64, 1),
                (128, 2),
                (128, 1),
                (128, 1),
                (256, 2),
                (256, 1),
                (256, 1)
            ]
        );
        assert!(!config.blocks[0].residual && config.blocks[1..].iter().all(|b| b.residual));
        assert_eq!(config.feature_dim(), 256);
        let model = StgcnClassifier::new(config, &Skeleton::ntu25(), 0).unwrap();
        // Parameters of ST-GCN (without the temporal biases, which BN cancels): ~3.1 M for 60 classes.
        let n = model.n_parameters();
        assert!((3_000_000..3_200_000).contains(&n), "{n} parameters");
        let buffers: usize = model.buffers().iter().map(|(_, b)| b.shape().iter().product::<usize>()).sum();
        assert_eq!(model.config().tensor_values(3, 25), Some((n + buffers) as u64));
    }
}
