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
//! The whole forward and backward pass is written here on channel-major activations (see
//! `kernels`), first-order only: a classifier needs neither higher derivatives nor a general autodiff
//! graph, and the fused kernels make batched inference fast.

use csgn_graph::{HopCompat, PartitionStrategy, Skeleton};
use ndarray::{Array1, Array2, Array3, ArrayView4, Axis};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, first_non_finite};
use crate::kernels::{self, Geometry, TemporalPlan};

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

/// Scale and shift of a batch normalisation.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BnParams {
    pub gamma: Array1<f32>,
    pub beta: Array1<f32>,
}

/// Running statistics of a batch normalisation.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BnStats {
    pub mean: Array1<f32>,
    pub var: Array1<f32>,
}

impl BnStats {
    fn new(channels: usize) -> BnStats {
        BnStats { mean: Array1::zeros(channels), var: Array1::ones(channels) }
    }

    /// Eval-mode scale and shift of `y = gamma (x - mean) / sqrt(var + eps) + beta`.
    fn affine(&self, bn: &BnParams) -> (Vec<f32>, Vec<f32>) {
        let scale: Vec<f32> =
            bn.gamma.iter().zip(self.var.iter()).map(|(&g, &v)| g / (v + BN_EPS).sqrt()).collect();
        let shift =
            bn.beta.iter().zip(self.mean.iter()).zip(&scale).map(|((&b, &m), &a)| b - a * m).collect();
        (scale, shift)
    }

    fn update(&mut self, batch_mean: &Array1<f32>, batch_var: &Array1<f32>, n: usize) {
        let unbiased = if n > 1 { n as f32 / (n - 1) as f32 } else { 1.0 };
        self.mean.zip_mut_with(batch_mean, |r, &m| *r = (1.0 - BN_MOMENTUM) * *r + BN_MOMENTUM * m);
        self.var.zip_mut_with(batch_var, |r, &v| *r = (1.0 - BN_MOMENTUM) * *r + BN_MOMENTUM * v * unbiased);
    }
}

/// The residual branch of a block.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Residual {
    /// No residual (the first block).
    None,
    /// `x` itself.
    Identity,
    /// A strided 1x1 convolution `(C_out, C_in)` then BN.
    Conv { weight: Array2<f32>, bn: BnParams },
}

/// The learnable parameters of one block.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BlockParams {
    /// `W_g`, `(K C_out, C_in)`.
    pub gcn_weight: Array2<f32>,
    /// `b_g`, `(K C_out)`.
    pub gcn_bias: Array1<f32>,
    /// `M_k`, `(K, V, V)`.
    pub importance: Array3<f32>,
    pub bn1: BnParams,
    /// Temporal weight `(K_t, C_out, C_out)`.
    pub tcn_weight: Array3<f32>,
    pub bn2: BnParams,
    pub residual: Residual,
}

/// All learnable parameters; gradients use the same type.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Params {
    pub data_bn: BnParams,
    pub blocks: Vec<BlockParams>,
    /// `(n_classes, D)`.
    pub fc_weight: Array2<f32>,
    pub fc_bias: Array1<f32>,
}

impl Params {
    /// Every parameter with a stable name, in a fixed order (checkpoints and the optimizer use it).
    pub fn named(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out: Vec<(String, Vec<usize>, &[f32])> = Vec::new();
        fn push<'a, D: ndarray::Dimension>(
            out: &mut Vec<(String, Vec<usize>, &'a [f32])>,
            name: String,
            a: &'a ndarray::Array<f32, D>,
        ) {
            out.push((name, a.shape().to_vec(), a.as_slice().expect("parameters are contiguous")));
        }
        push(&mut out, "data_bn.gamma".into(), &self.data_bn.gamma);
        push(&mut out, "data_bn.beta".into(), &self.data_bn.beta);
        for (i, b) in self.blocks.iter().enumerate() {
            push(&mut out, format!("block{i}.gcn.weight"), &b.gcn_weight);
            push(&mut out, format!("block{i}.gcn.bias"), &b.gcn_bias);
            push(&mut out, format!("block{i}.importance"), &b.importance);
            push(&mut out, format!("block{i}.bn1.gamma"), &b.bn1.gamma);
            push(&mut out, format!("block{i}.bn1.beta"), &b.bn1.beta);
            push(&mut out, format!("block{i}.tcn.weight"), &b.tcn_weight);
            push(&mut out, format!("block{i}.bn2.gamma"), &b.bn2.gamma);
            push(&mut out, format!("block{i}.bn2.beta"), &b.bn2.beta);
            if let Residual::Conv { weight, bn } = &b.residual {
                push(&mut out, format!("block{i}.residual.weight"), weight);
                push(&mut out, format!("block{i}.residual.bn.gamma"), &bn.gamma);
                push(&mut out, format!("block{i}.residual.bn.beta"), &bn.beta);
            }
        }
        push(&mut out, "fc.weight".into(), &self.fc_weight);
        push(&mut out, "fc.bias".into(), &self.fc_bias);
        out
    }

    /// Mutable slices of every parameter, in the order of [`Params::named`].
    pub fn slices_mut(&mut self) -> Vec<&mut [f32]> {
        let mut out: Vec<&mut [f32]> = Vec::new();
        fn push<'a, D: ndarray::Dimension>(out: &mut Vec<&'a mut [f32]>, a: &'a mut ndarray::Array<f32, D>) {
            out.push(a.as_slice_mut().expect("parameters are contiguous"));
        }
        push(&mut out, &mut self.data_bn.gamma);
        push(&mut out, &mut self.data_bn.beta);
        for b in &mut self.blocks {
            push(&mut out, &mut b.gcn_weight);
            push(&mut out, &mut b.gcn_bias);
            push(&mut out, &mut b.importance);
            push(&mut out, &mut b.bn1.gamma);
            push(&mut out, &mut b.bn1.beta);
            push(&mut out, &mut b.tcn_weight);
            push(&mut out, &mut b.bn2.gamma);
            push(&mut out, &mut b.bn2.beta);
            if let Residual::Conv { weight, bn } = &mut b.residual {
                push(&mut out, weight);
                push(&mut out, &mut bn.gamma);
                push(&mut out, &mut bn.beta);
            }
        }
        push(&mut out, &mut self.fc_weight);
        push(&mut out, &mut self.fc_bias);
        out
    }

    /// A copy with every value set to zero.
    pub fn zeros_like(&self) -> Params {
        let mut zeros = self.clone();
        for slice in zeros.slices_mut() {
            slice.fill(0.0);
        }
        zeros
    }
}

/// Running statistics of every batch normalisation.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Buffers {
    pub data_bn: BnStats,
    /// `(bn1, bn2, residual bn)` per block.
    pub blocks: Vec<(BnStats, BnStats, Option<BnStats>)>,
}

impl Buffers {
    /// Every statistic in a fixed order, with its name.
    fn all(&self) -> Vec<(String, &BnStats)> {
        let mut all = vec![("data_bn".to_string(), &self.data_bn)];
        for (i, (bn1, bn2, res)) in self.blocks.iter().enumerate() {
            all.push((format!("block{i}.bn1"), bn1));
            all.push((format!("block{i}.bn2"), bn2));
            if let Some(res) = res {
                all.push((format!("block{i}.residual.bn"), res));
            }
        }
        all
    }

    /// Every running statistic with a stable name, in a fixed order.
    pub fn named(&self) -> Vec<(String, &[f32])> {
        let mut out = Vec::new();
        for (name, stats) in self.all() {
            out.push((format!("{name}.running_mean"), stats.mean.as_slice().expect("contiguous")));
            out.push((format!("{name}.running_var"), stats.var.as_slice().expect("contiguous")));
        }
        out
    }

    /// Mutable slices in the order of [`Buffers::named`].
    pub fn slices_mut(&mut self) -> Vec<&mut [f32]> {
        let mut all: Vec<&mut BnStats> = vec![&mut self.data_bn];
        for (bn1, bn2, res) in &mut self.blocks {
            all.push(bn1);
            all.push(bn2);
            if let Some(res) = res {
                all.push(res);
            }
        }
        let mut out: Vec<&mut [f32]> = Vec::new();
        for stats in all {
            out.push(stats.mean.as_slice_mut().expect("contiguous"));
            out.push(stats.var.as_slice_mut().expect("contiguous"));
        }
        out
    }

    fn get_mut(&mut self, id: StatsId) -> &mut BnStats {
        match id {
            StatsId::Data => &mut self.data_bn,
            StatsId::Bn1(i) => &mut self.blocks[i].0,
            StatsId::Bn2(i) => &mut self.blocks[i].1,
            StatsId::Residual(i) => self.blocks[i].2.as_mut().expect("residual statistics"),
        }
    }
}

/// Which batch normalisation a batch moment belongs to.
#[derive(Debug, Clone, Copy)]
enum StatsId {
    Data,
    Bn1(usize),
    Bn2(usize),
    Residual(usize),
}

/// What a forward pass returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Inference {
    /// Pooled features `(N, D)`, the FID feature.
    pub features: Array2<f32>,
    /// Class probabilities `(N, n_classes)` (softmax of the logits).
    pub probabilities: Array2<f32>,
}

/// An ST-GCN classifier: configuration, skeleton graph, parameters and running statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct StgcnClassifier {
    pub(crate) config: StgcnConfig,
    pub(crate) skeleton_name: String,
    /// The spatial partition `A_k`, `[k, v_in, w_out]`.
    pub(crate) partition: Array3<f32>,
    /// The skeleton's centre joint (the reference of [`StgcnConfig::centre_input`]).
    pub(crate) centre_joint: usize,
    pub(crate) params: Params,
    pub(crate) buffers: Buffers,
}

/// Per-block values kept by a training forward pass for the backward pass.
struct BlockCache {
    geometry_in: Geometry,
    x: Array2<f32>,
    a_eff: Array3<f32>,
    z: Array2<f32>,
    xhat1: Array2<f32>,
    inv_std1: Array1<f32>,
    y1: Array2<f32>,
    plan: TemporalPlan,
    phases: Vec<Array2<f32>>,
    xhat2: Array2<f32>,
    inv_std2: Array1<f32>,
    dropout_mask: Option<Array2<f32>>,
    residual: Option<(Array2<f32>, Array2<f32>, Array1<f32>)>,
    out: Array2<f32>,
}

/// Values kept by a training forward pass.
pub(crate) struct ForwardCache {
    input_geometry: Geometry,
    data_xhat: Array2<f32>,
    blocks: Vec<BlockCache>,
    last_geometry: Geometry,
    features: Array2<f32>,
    /// Batch means and biased variances with their sample counts, for the running statistics.
    moments: Vec<(StatsId, Array1<f32>, Array1<f32>, usize)>,
}

fn normal_array<R: Rng + ?Sized>(shape: &[usize], mean: f32, std: f32, rng: &mut R) -> ndarray::ArrayD<f32> {
    ndarray::ArrayD::from_shape_simple_fn(shape.to_vec(), || {
        let z: f64 = StandardNormal.sample(rng);
        mean + std * z as f32
    })
}

fn new_bn<R: Rng + ?Sized>(channels: usize, rng: &mut R) -> BnParams {
    BnParams {
        gamma: normal_array(&[channels], 1.0, 0.02, rng).into_dimensionality().expect("1-d"),
        beta: Array1::zeros(channels),
    }
}

/// What a training-mode batch normalisation computes.
struct BnTrain {
    y: Array2<f32>,
    xhat: Array2<f32>,
    inv_std: Array1<f32>,
    mean: Array1<f32>,
    var: Array1<f32>,
}

/// Training-mode batch normalisation per row.
fn bn_train(x: &Array2<f32>, bn: &BnParams) -> BnTrain {
    let (mean, var) = kernels::row_moments(x.view());
    let inv_std: Array1<f32> = var.mapv(|v| 1.0 / (v + BN_EPS).sqrt());
    let mut xhat = x.clone();
    let shift: Vec<f32> = mean.iter().zip(inv_std.iter()).map(|(&m, &s)| -m * s).collect();
    kernels::affine_rows(&mut xhat, inv_std.as_slice().expect("contiguous"), &shift, false);
    let mut y = xhat.clone();
    kernels::affine_rows(
        &mut y,
        bn.gamma.as_slice().expect("contiguous"),
        bn.beta.as_slice().expect("contiguous"),
        false,
    );
    BnTrain { y, xhat, inv_std, mean, var }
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

    /// A freshly initialised classifier on a given partition tensor `[k, v_in, w_out]`.
    pub(crate) fn with_partition(
        config: StgcnConfig,
        skeleton_name: String,
        partition: Array3<f32>,
        centre_joint: usize,
        seed: u64,
    ) -> Result<StgcnClassifier> {
        config.validate()?;
        if centre_joint >= partition.shape()[1] {
            return Err(MetricsError::invalid(
                "StgcnClassifier::new",
                "centre joint",
                format!("{centre_joint} is not one of the {} joints", partition.shape()[1]),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (n_subsets, n_joints, _) = partition.dim();
        let mut in_channels = config.in_channels;
        let mut blocks = Vec::new();
        let mut block_buffers = Vec::new();
        for spec in &config.blocks {
            let c_out = spec.out_channels;
            let residual = if !spec.residual {
                Residual::None
            } else if in_channels == c_out && spec.stride == 1 {
                Residual::Identity
            } else {
                Residual::Conv {
                    weight: normal_array(&[c_out, in_channels], 0.0, 0.02, &mut rng)
                        .into_dimensionality()
                        .expect("2-d"),
                    bn: new_bn(c_out, &mut rng),
                }
            };
            let residual_stats = matches!(residual, Residual::Conv { .. }).then(|| BnStats::new(c_out));
            blocks.push(BlockParams {
                gcn_weight: normal_array(&[n_subsets * c_out, in_channels], 0.0, 0.02, &mut rng)
                    .into_dimensionality()
                    .expect("2-d"),
                gcn_bias: Array1::zeros(n_subsets * c_out),
                importance: Array3::ones((n_subsets, n_joints, n_joints)),
                bn1: new_bn(c_out, &mut rng),
                tcn_weight: normal_array(&[config.temporal_kernel, c_out, c_out], 0.0, 0.02, &mut rng)
                    .into_dimensionality()
                    .expect("3-d"),
                bn2: new_bn(c_out, &mut rng),
                residual,
            });
            block_buffers.push((BnStats::new(c_out), BnStats::new(c_out), residual_stats));
            in_channels = c_out;
        }
        let data_channels = n_joints * config.in_channels;
        let params = Params {
            data_bn: new_bn(data_channels, &mut rng),
            blocks,
            fc_weight: normal_array(&[config.n_classes, in_channels], 0.0, 0.02, &mut rng)
                .into_dimensionality()
                .expect("2-d"),
            fc_bias: Array1::zeros(config.n_classes),
        };
        let buffers = Buffers { data_bn: BnStats::new(data_channels), blocks: block_buffers };
        Ok(StgcnClassifier { config, skeleton_name, partition, centre_joint, params, buffers })
    }

    /// The configuration.
    pub fn config(&self) -> &StgcnConfig {
        &self.config
    }

    /// The name of the skeleton the classifier was built for.
    pub fn skeleton_name(&self) -> &str {
        &self.skeleton_name
    }

    /// The number of joints `V`.
    pub fn n_joints(&self) -> usize {
        self.partition.shape()[1]
    }

    /// The number of learnable parameters.
    pub fn n_parameters(&self) -> usize {
        self.params.named().iter().map(|(_, _, v)| v.len()).sum()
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

    /// Edge-importance-weighted partition `A_k * M_k` of block `block_idx`.
    fn effective_partition(&self, block_idx: usize) -> Array3<f32> {
        &self.partition * &self.params.blocks[block_idx].importance
    }

    /// The input `(N, C, T, V)` as channel-major `(C, N T V)`.
    fn channel_major(x: ArrayView4<'_, f32>) -> Array2<f32> {
        let (n, c, t, v) = x.dim();
        let permuted = x.permuted_axes([1, 0, 2, 3]);
        let contiguous = permuted.as_standard_layout().into_owned();
        contiguous.into_shape_with_order((c, n * t * v)).expect("standard layout")
    }

    /// Data BN over the `V C` channels: per (c, v), statistics over samples and frames.
    /// Returns the per-(c, v) scale and shift applied, as a channel-major `(C, V)` pair.
    fn data_bn_apply(x: &mut Array2<f32>, geometry: Geometry, scale: &Array2<f32>, shift: &Array2<f32>) {
        let v = geometry.n_joints;
        x.axis_iter_mut(Axis(0)).into_par_iter().enumerate().for_each(|(c, mut row)| {
            let row = row.as_slice_mut().expect("contiguous");
            for chunk in row.chunks_mut(v) {
                for (j, value) in chunk.iter_mut().enumerate() {
                    *value = scale[[c, j]] * *value + shift[[c, j]];
                }
            }
        });
    }

    /// Subtracts, per sample and channel, the mean over frames of joint `joint` from every value.
    fn centre_on_joint(x: &mut Array2<f32>, geometry: Geometry, joint: usize) {
        let per_sample = geometry.n_frames * geometry.n_joints;
        x.axis_iter_mut(Axis(0)).into_par_iter().for_each(|mut row| {
            let row = row.as_slice_mut().expect("contiguous");
            for sample in row.chunks_mut(per_sample) {
                let mean =
                    sample.iter().skip(joint).step_by(geometry.n_joints).map(|&v| f64::from(v)).sum::<f64>()
                        / geometry.n_frames as f64;
                let mean = mean as f32;
                sample.iter_mut().for_each(|v| *v -= mean);
            }
        });
    }

    /// Per-(c, v) mean and biased variance of a channel-major input.
    fn data_moments(x: &Array2<f32>, geometry: Geometry) -> (Array2<f32>, Array2<f32>) {
        let v = geometry.n_joints;
        let count = (geometry.n_samples * geometry.n_frames) as f64;
        let rows: Vec<(Vec<f32>, Vec<f32>)> = x
            .axis_iter(Axis(0))
            .into_par_iter()
            .map(|row| {
                let row = row.to_slice().expect("contiguous");
                let mut sum = vec![0.0f64; v];
                for chunk in row.chunks(v) {
                    for (s, &value) in sum.iter_mut().zip(chunk) {
                        *s += f64::from(value);
                    }
                }
                let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
                let mut var = vec![0.0f64; v];
                for chunk in row.chunks(v) {
                    for ((s, &value), &m) in var.iter_mut().zip(chunk).zip(&mean) {
                        *s += (f64::from(value) - m).powi(2);
                    }
                }
                (mean.iter().map(|&m| m as f32).collect(), var.iter().map(|s| (s / count) as f32).collect())
            })
            .collect();
        let c = rows.len();
        let mean = Array2::from_shape_fn((c, v), |(ci, j)| rows[ci].0[j]);
        let var = Array2::from_shape_fn((c, v), |(ci, j)| rows[ci].1[j]);
        (mean, var)
    }

    /// `data_bn` parameters as `(C, V)` arrays (parameter index `v * C + c`).
    fn data_bn_cv(&self, values: &Array1<f32>) -> Array2<f32> {
        let c = self.config.in_channels;
        Array2::from_shape_fn((c, self.n_joints()), |(ci, j)| values[j * c + ci])
    }

    /// The forward pass: features and logits. In training mode (`rng` given) batch statistics are used
    /// (and returned in the cache for [`StgcnClassifier::forward_train`] to fold into the running
    /// statistics), dropout is applied, and the values the backward pass needs are kept. Eval mode
    /// reads the model only.
    fn forward_impl(
        &self,
        x: ArrayView4<'_, f32>,
        mut rng: Option<&mut ChaCha8Rng>,
    ) -> (Array2<f32>, Array2<f32>, Option<ForwardCache>) {
        let train = rng.is_some();
        let mut moments = Vec::new();
        let (n, _, t, v) = x.dim();
        let input_geometry = Geometry { n_samples: n, n_frames: t, n_joints: v };
        let mut h = Self::channel_major(x);
        if self.config.centre_input {
            Self::centre_on_joint(&mut h, input_geometry, self.centre_joint);
        }

        // Input BN over the V * C channels.
        let gamma = self.data_bn_cv(&self.params.data_bn.gamma);
        let beta = self.data_bn_cv(&self.params.data_bn.beta);
        let data_xhat = if train {
            let (mean, var) = Self::data_moments(&h, input_geometry);
            let inv_std = var.mapv(|s| 1.0 / (s + BN_EPS).sqrt());
            let shift = -&mean * &inv_std;
            Self::data_bn_apply(&mut h, input_geometry, &inv_std, &shift);
            let xhat = h.clone();
            Self::data_bn_apply(&mut h, input_geometry, &gamma, &beta);
            // Running statistics, flattened in parameter order v * C + c.
            let c = self.config.in_channels;
            let flat = |a: &Array2<f32>| Array1::from_shape_fn(a.len(), |i| a[[i % c, i / c]]);
            moments.push((StatsId::Data, flat(&mean), flat(&var), n * t));
            xhat
        } else {
            let mean = self.data_bn_cv(&self.buffers.data_bn.mean);
            let var = self.data_bn_cv(&self.buffers.data_bn.var);
            let scale = Array2::from_shape_fn(gamma.raw_dim(), |ij| gamma[ij] / (var[ij] + BN_EPS).sqrt());
            let shift = Array2::from_shape_fn(gamma.raw_dim(), |ij| beta[ij] - scale[ij] * mean[ij]);
            Self::data_bn_apply(&mut h, input_geometry, &scale, &shift);
            Array2::zeros((0, 0))
        };

        let mut geometry = input_geometry;
        let mut block_caches = Vec::new();
        for block_idx in 0..self.params.blocks.len() {
            let spec = self.config.blocks[block_idx];
            let a_eff = self.effective_partition(block_idx);
            let block = &self.params.blocks[block_idx];
            let c_out = spec.out_channels;

            // Graph convolution.
            let mut z = csgn_linalg::matmul(block.gcn_weight.view(), h.view());
            kernels::add_row_bias(&mut z, block.gcn_bias.view());
            let y = kernels::graph_aggregate(z.view(), a_eff.view(), c_out);

            // BN, ReLU.
            let (y1, xhat1, inv_std1) = if train {
                let BnTrain { y: mut y1, xhat: xhat1, inv_std: inv_std1, mean, var } =
                    bn_train(&y, &block.bn1);
                y1.mapv_inplace(|value| value.max(0.0));
                moments.push((StatsId::Bn1(block_idx), mean, var, geometry.columns()));
                (y1, xhat1, inv_std1)
            } else {
                let (scale, shift) = self.buffers.blocks[block_idx].0.affine(&block.bn1);
                let mut y1 = y;
                kernels::affine_rows(&mut y1, &scale, &shift, true);
                (y1, Array2::zeros((0, 0)), Array1::zeros(0))
            };

            // Temporal convolution, BN, dropout.
            let plan = TemporalPlan::new(self.config.temporal_kernel, spec.stride, geometry);
            let phases = plan.phases(y1.view());
            let y2 = plan.forward(&phases, block.tcn_weight.view());
            let out_geometry = plan.output();
            let (mut y3, xhat2, inv_std2) = if train {
                let BnTrain { y: y3, xhat: xhat2, inv_std: inv_std2, mean, var } = bn_train(&y2, &block.bn2);
                moments.push((StatsId::Bn2(block_idx), mean, var, out_geometry.columns()));
                (y3, xhat2, inv_std2)
            } else {
                let (scale, shift) = self.buffers.blocks[block_idx].1.affine(&block.bn2);
                let mut y3 = y2;
                kernels::affine_rows(&mut y3, &scale, &shift, false);
                (y3, Array2::zeros((0, 0)), Array1::zeros(0))
            };
            let dropout_mask = match rng.as_deref_mut() {
                Some(rng) if self.config.dropout > 0.0 => {
                    let keep = 1.0 - self.config.dropout;
                    let mask = Array2::from_shape_simple_fn(y3.raw_dim(), || {
                        if rng.random::<f32>() < keep { 1.0 / keep } else { 0.0 }
                    });
                    y3 *= &mask;
                    Some(mask)
                }
                _ => None,
            };

            // Residual, ReLU.
            let mut residual_cache = None;
            match &block.residual {
                Residual::None => {}
                Residual::Identity => y3 += &h,
                Residual::Conv { weight, bn } => {
                    let x_sub =
                        kernels::subsample_frames(h.view(), geometry, spec.stride, out_geometry.n_frames);
                    let r = csgn_linalg::matmul(weight.view(), x_sub.view());
                    if train {
                        let BnTrain { y: r_out, xhat: xhat_r, inv_std: inv_std_r, mean, var } =
                            bn_train(&r, bn);
                        moments.push((StatsId::Residual(block_idx), mean, var, out_geometry.columns()));
                        y3 += &r_out;
                        residual_cache = Some((x_sub, xhat_r, inv_std_r));
                    } else {
                        let stats = self.buffers.blocks[block_idx].2.as_ref().expect("residual statistics");
                        let (scale, shift) = stats.affine(bn);
                        let mut r_out = r;
                        kernels::affine_rows(&mut r_out, &scale, &shift, false);
                        y3 += &r_out;
                    }
                }
            }
            y3.par_mapv_inplace(|value| value.max(0.0));

            if train {
                block_caches.push(BlockCache {
                    geometry_in: geometry,
                    x: h,
                    a_eff,
                    z,
                    xhat1,
                    inv_std1,
                    y1,
                    plan,
                    phases,
                    xhat2,
                    inv_std2,
                    dropout_mask,
                    residual: residual_cache,
                    out: y3.clone(),
                });
            }
            h = y3;
            geometry = out_geometry;
        }

        let features = kernels::global_average_pool(h.view(), geometry);
        let mut logits = csgn_linalg::matmul(features.view(), self.params.fc_weight.t());
        logits += &self.params.fc_bias.view().insert_axis(Axis(0));
        let cache = train.then(|| ForwardCache {
            input_geometry,
            data_xhat,
            blocks: block_caches,
            last_geometry: geometry,
            features: features.clone(),
            moments,
        });
        (features, logits, cache)
    }

    /// Training forward pass: logits and the cache for [`StgcnClassifier::backward`]. Updates the BN
    /// running statistics.
    pub(crate) fn forward_train(
        &mut self,
        x: ArrayView4<'_, f32>,
        rng: &mut ChaCha8Rng,
    ) -> (Array2<f32>, ForwardCache) {
        let (_, logits, cache) = self.forward_impl(x, Some(rng));
        let cache = cache.expect("training forward keeps a cache");
        for (id, mean, var, count) in &cache.moments {
            self.buffers.get_mut(*id).update(mean, var, *count);
        }
        (logits, cache)
    }

    /// Backward pass from the logit gradient `(N, n_classes)`: the parameter gradients.
    pub(crate) fn backward(&self, d_logits: &Array2<f32>, cache: &ForwardCache) -> Params {
        let mut grads = self.params.zeros_like();
        grads.fc_weight = csgn_linalg::matmul(d_logits.t(), cache.features.view());
        grads.fc_bias = d_logits.sum_axis(Axis(0));
        let d_features = csgn_linalg::matmul(d_logits.view(), self.params.fc_weight.view());
        let mut dh = kernels::global_average_pool_backward(d_features.view(), cache.last_geometry);

        for block_idx in (0..self.params.blocks.len()).rev() {
            let bc = &cache.blocks[block_idx];
            let block = &self.params.blocks[block_idx];
            let spec = self.config.blocks[block_idx];
            let g = &mut grads.blocks[block_idx];
            // ReLU after the residual sum.
            dh.zip_mut_with(&bc.out, |d, &o| {
                if o <= 0.0 {
                    *d = 0.0;
                }
            });
            // Residual branch.
            let mut dx_residual: Option<Array2<f32>> = None;
            match &block.residual {
                Residual::None => {}
                Residual::Identity => dx_residual = Some(dh.clone()),
                Residual::Conv { weight, bn } => {
                    let (x_sub, xhat_r, inv_std_r) = bc.residual.as_ref().expect("residual cache");
                    let (dr, dgamma, dbeta) = kernels::batch_norm_backward(
                        dh.view(),
                        xhat_r.view(),
                        bn.gamma.view(),
                        inv_std_r.view(),
                    );
                    if let Residual::Conv { weight: gw, bn: gbn } = &mut g.residual {
                        *gw = csgn_linalg::matmul(dr.view(), x_sub.t());
                        gbn.gamma = dgamma;
                        gbn.beta = dbeta;
                    }
                    let dx_sub = csgn_linalg::matmul(weight.t(), dr.view());
                    dx_residual = Some(kernels::subsample_frames_backward(
                        dx_sub.view(),
                        bc.geometry_in,
                        spec.stride,
                        bc.plan.t_out,
                    ));
                }
            }
            // Dropout, BN2.
            if let Some(mask) = &bc.dropout_mask {
                dh *= mask;
            }
            let (dy2, dgamma2, dbeta2) = kernels::batch_norm_backward(
                dh.view(),
                bc.xhat2.view(),
                block.bn2.gamma.view(),
                bc.inv_std2.view(),
            );
            g.bn2.gamma = dgamma2;
            g.bn2.beta = dbeta2;
            // Temporal convolution.
            let (dw, dy1) = bc.plan.backward(dy2.view(), &bc.phases, block.tcn_weight.view(), true);
            g.tcn_weight = dw;
            let mut dy1 = dy1.expect("input gradient requested");
            // ReLU, BN1.
            dy1.zip_mut_with(&bc.y1, |d, &o| {
                if o <= 0.0 {
                    *d = 0.0;
                }
            });
            let (dy, dgamma1, dbeta1) = kernels::batch_norm_backward(
                dy1.view(),
                bc.xhat1.view(),
                block.bn1.gamma.view(),
                bc.inv_std1.view(),
            );
            g.bn1.gamma = dgamma1;
            g.bn1.beta = dbeta1;
            // Graph aggregation and the 1x1 convolution.
            let (dz, da_eff) = kernels::graph_aggregate_backward(dy.view(), bc.z.view(), bc.a_eff.view());
            if self.config.edge_importance {
                g.importance = &da_eff * &self.partition;
            }
            g.gcn_weight = csgn_linalg::matmul(dz.view(), bc.x.t());
            g.gcn_bias = kernels::row_sums(dz.view());
            let mut dx = csgn_linalg::matmul(block.gcn_weight.t(), dz.view());
            if let Some(extra) = dx_residual {
                dx += &extra;
            }
            dh = dx;
        }

        // Input BN over V * C channels.
        let geometry = cache.input_geometry;
        let c = self.config.in_channels;
        let v = geometry.n_joints;
        let mut d_gamma = Array1::<f32>::zeros(v * c);
        let mut d_beta = Array1::<f32>::zeros(v * c);
        for ci in 0..c {
            let dy_row = dh.row(ci);
            let xhat_row = cache.data_xhat.row(ci);
            let (dy_row, xhat_row) =
                (dy_row.to_slice().expect("contiguous"), xhat_row.to_slice().expect("contiguous"));
            let mut sum_dy = vec![0.0f64; v];
            let mut sum_dy_xhat = vec![0.0f64; v];
            for (dy_chunk, xhat_chunk) in dy_row.chunks(v).zip(xhat_row.chunks(v)) {
                for j in 0..v {
                    sum_dy[j] += f64::from(dy_chunk[j]);
                    sum_dy_xhat[j] += f64::from(dy_chunk[j]) * f64::from(xhat_chunk[j]);
                }
            }
            for j in 0..v {
                d_beta[j * c + ci] = sum_dy[j] as f32;
                d_gamma[j * c + ci] = sum_dy_xhat[j] as f32;
            }
        }
        grads.data_bn.gamma = d_gamma;
        grads.data_bn.beta = d_beta;
        grads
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
                probabilities: Array2::zeros((0, self.config.n_classes)),
            });
        }
        let (features, logits, _) = self.forward_impl(snippets, None);
        Ok(Inference { features, probabilities: softmax_rows(&logits) })
    }

    /// The logits of a batch in eval mode (no input checks).
    pub(crate) fn logits_eval(&self, snippets: ArrayView4<'_, f32>) -> Array2<f32> {
        self.forward_impl(snippets, None).1
    }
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

    /// A 6-joint tree (a spine with two arms) so that finite differences stay cheap.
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

    /// `sum(logits * weights)` in training mode with a fixed dropout seed.
    fn loss(model: &StgcnClassifier, x: &Array4<f32>, weights: &Array2<f32>) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let (_, logits, _) = model.forward_impl(x.view(), Some(&mut rng));
        logits.iter().zip(weights.iter()).map(|(&l, &w)| f64::from(l) * f64::from(w)).sum()
    }

    #[test]
    fn backward_matches_central_differences_for_every_parameter() {
        let skeleton = small_skeleton();
        let mut model = StgcnClassifier::new(small_config(), &skeleton, 3).unwrap();
        // Move the parameters away from their special initial values (zero biases, unit importance).
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for slice in model.params.slices_mut() {
            for value in slice.iter_mut() {
                *value += 0.3 * rng.random::<f32>() - 0.15;
            }
        }
        let x = Array4::from_shape_fn((5, 3, 12, 6), |_| rng.random::<f32>() * 2.0 - 1.0);
        let weights = Array2::from_shape_fn((5, 4), |_| rng.random::<f32>() * 2.0 - 1.0);
        let mut fwd_rng = ChaCha8Rng::seed_from_u64(99);
        let (_, _, cache) = model.forward_impl(x.view(), Some(&mut fwd_rng));
        let grads = model.backward(&weights, &cache.unwrap());
        let grad_named = grads.named();
        let names: Vec<String> = model.params.named().iter().map(|(n, _, _)| n.clone()).collect();
        assert!(names.iter().any(|n| n.contains("residual.weight")), "the config has a conv residual");
        let mut failures = Vec::new();
        for (tensor_idx, name) in names.iter().enumerate() {
            // ReLU kinks make the loss non-smooth at small scales: a finite difference that crosses one
            // has not converged. Directions where two step sizes disagree are skipped (up to 5 tries);
            // a wrong gradient disagrees in every direction.
            let mut verdict = None;
            for _attempt in 0..5 {
                // A random direction on this tensor only.
                let len = grad_named[tensor_idx].2.len();
                let direction: Vec<f32> = (0..len).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
                let analytic: f64 = grad_named[tensor_idx]
                    .2
                    .iter()
                    .zip(&direction)
                    .map(|(&g, &d)| f64::from(g) * f64::from(d))
                    .sum();
                let difference = |eps: f32| {
                    let shifted = |sign: f32| {
                        let mut m = model.clone();
                        let slice = m.params.slices_mut().swap_remove(tensor_idx);
                        for (value, &d) in slice.iter_mut().zip(&direction) {
                            *value += sign * eps * d;
                        }
                        loss(&m, &x, &weights)
                    };
                    (shifted(1.0) - shifted(-1.0)) / (2.0 * f64::from(eps))
                };
                let (coarse, fine) = (difference(1e-4), difference(3e-5));
                if (coarse - fine).abs() > 0.02 * fine.abs() + 2e-3 {
                    continue;
                }
                verdict = Some((analytic - fine).abs() <= 0.05 * analytic.abs() + 5e-3);
                if verdict == Some(false) {
                    failures.push(format!("{name}: analytic {analytic}, numeric {fine}"));
                }
                break;
            }
            if verdict.is_none() {
                failures.push(format!("{name}: no direction with a converged finite difference"));
            }
        }
        assert!(failures.is_empty(), "gradient mismatch: {failures:?}");
    }

    #[test]
    fn eval_mode_is_deterministic_and_batch_independent() {
        let skeleton = small_skeleton();
        let mut model = StgcnClassifier::new(small_config(), &skeleton, 11).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x = Array4::from_shape_fn((6, 3, 12, 6), |_| rng.random::<f32>());
        // A few training passes give the running statistics non-trivial values.
        for _ in 0..3 {
            let _ = model.forward_train(x.view(), &mut rng);
        }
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
    }
}
