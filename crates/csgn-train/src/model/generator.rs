//! The generator `G` of CSGN (paper section 3.2, eq. 1, Table 1).

use csgn_graph::GraphPyramid;
use csgn_nn::Tensor;
use csgn_nn::nn::{
    BatchNorm, Buffer, Module, Parameter, TemporalUpsample, UpsampleMode, VertexMap, prefixed,
};
use ndarray::{Array2, ArrayD, IxDyn};
use rand::Rng;

use super::conditioning::LabelEmbedding;
use super::layers::StConv;
use super::{GeneratorVariant, ModelConfig, OutputHead, TemporalUpsampling};
use crate::error::{Result, TrainError};

/// What one generator block does before its `Conv_st` (Table 1's operations column).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlockPlan {
    /// Graph upsampling into pyramid level `to` (from level `to + 1`), or the broadcast of the single
    /// latent vertex to every joint (ST-GCN variants), or none.
    pub graph_up: GraphUp,
    /// Whether the block doubles `T` (Table 1's `Up_t` / `Up_st`).
    pub temporal_up: bool,
    /// The pyramid level the block's convolution works on (`None` for Temp-Conv).
    pub level: Option<usize>,
    /// Vertices after the block.
    pub n_vertices: usize,
}

/// The graph part of a block's upsampling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphUp {
    /// No graph upsampling.
    None,
    /// Pyramid upsampling from level `to + 1` into level `to` (paper section 3.2).
    Pyramid {
        /// The finer level reached.
        to: usize,
    },
    /// The single latent vertex copied to every joint at once (the no-pyramid baselines of Table 4).
    Broadcast,
}

/// The block layout of a generator for a skeleton's pyramid.
///
/// Blocks `1..B` double `T`. On a pyramid of `L` levels, block 0 goes from the single-vertex level
/// `L - 1` to level `L - 2` by an explicit graph upsampling followed by the block's graph convolution
/// (Table 1 lists no upsampling in block 0, yet its output has 5 vertices on NTU; with a
/// spatially-varying convolution each of the new vertices gets its own weights). The remaining `L - 2`
/// graph upsamplings go to the blocks `B - 1 - floor(i (B - 1) / (L - 2))`, `i = 0..L-2`: blocks 4 and 2
/// for Table 1 (`B = 5`, `L = 4`), which is exactly its `Up_st` rows.
pub fn plan_blocks(config: &ModelConfig, pyramid: &GraphPyramid) -> Result<Vec<BlockPlan>> {
    let n_blocks = config.n_blocks();
    let n_levels = pyramid.n_levels();
    let n_joints = pyramid.level(0).n_vertices();
    let temporal_up = |b: usize| b >= 1;
    match config.variant {
        GeneratorVariant::TempConv => Ok((0..n_blocks)
            .map(|b| BlockPlan {
                graph_up: GraphUp::None,
                temporal_up: temporal_up(b),
                level: None,
                n_vertices: 1,
            })
            .collect()),
        GeneratorVariant::StGcn | GeneratorVariant::StSgcn => Ok((0..n_blocks)
            .map(|b| BlockPlan {
                graph_up: if b == 0 && n_joints > 1 { GraphUp::Broadcast } else { GraphUp::None },
                temporal_up: temporal_up(b),
                level: Some(0),
                n_vertices: n_joints,
            })
            .collect()),
        GeneratorVariant::CsgnGc | GeneratorVariant::Csgn => {
            let extra_ups = n_levels.saturating_sub(2);
            if extra_ups > n_blocks.saturating_sub(1) {
                return Err(TrainError::config(
                    "model.channels",
                    format!(
                        "the skeleton's pyramid has {n_levels} levels ({:?}), which needs at least {} generator \
                         blocks; the configuration has {n_blocks}",
                        pyramid.sizes(),
                        extra_ups + 1
                    ),
                ));
            }
            let up_blocks: Vec<usize> =
                (0..extra_ups).map(|i| n_blocks - 1 - i * (n_blocks - 1) / extra_ups).collect();
            let mut level = n_levels - 1;
            let mut plans = Vec::with_capacity(n_blocks);
            for b in 0..n_blocks {
                let graph_up = if (b == 0 && n_levels >= 2) || up_blocks.contains(&b) {
                    level -= 1;
                    GraphUp::Pyramid { to: level }
                } else {
                    GraphUp::None
                };
                plans.push(BlockPlan {
                    graph_up,
                    temporal_up: temporal_up(b),
                    level: Some(level),
                    n_vertices: pyramid.level(level).n_vertices(),
                });
            }
            debug_assert_eq!(level, 0, "the plan ends at the full skeleton");
            Ok(plans)
        }
    }
}

/// One generator block: `LR(BN(Conv_st(Up_st(F_k))))` (eq. 1).
#[derive(Debug, Clone)]
struct GeneratorBlock {
    graph_up: Option<VertexMap<f32>>,
    temporal_up: Option<TemporalUpsample>,
    conv: StConv,
    bn: BatchNorm<f32>,
}

/// Standard deviation of the initial class embedding of a conditional G: that of the GP latent, so
/// that the label weighs as much as the latent from the first step.
const LABEL_EMBEDDING_STD: f64 = 1.0;

/// The CSGN generator: a latent sequence `(N, C0, T0)` to skeleton sequences `(N, C_out, T, V)` with
/// `T = T0 * 2^(B - 1)` (`T / 16` latent steps in Table 1), values in `(-1, 1)` (tanh).
///
/// ```
/// use csgn_graph::{GraphPyramid, Skeleton};
/// use csgn_nn::{Tensor, nn::Module};
/// use csgn_train::model::{Generator, ModelConfig};
/// use rand::SeedableRng;
///
/// let pyramid = GraphPyramid::build(&Skeleton::ntu25());
/// let config = ModelConfig::preset("tiny").unwrap();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
/// let generator = Generator::new(&config, &pyramid, &mut rng).unwrap();
/// let z = Tensor::<f32>::randn(&[2, 16, 2], &mut rng);
/// let x = generator.forward(&z);
/// assert_eq!(x.shape(), &[2, 3, 32, 25]);
/// assert!(generator.num_parameters() > 1000);
/// ```
#[derive(Debug, Clone)]
pub struct Generator {
    config: ModelConfig,
    plans: Vec<BlockPlan>,
    blocks: Vec<GeneratorBlock>,
    out: StConv,
    bones: Option<BoneHead>,
    labels: Option<LabelEmbedding>,
    /// Class-conditional batch norm (`model.label_norm`): per block, the embeddings of the gain and
    /// the shift added after its batch norm.
    label_norms: Vec<(LabelEmbedding, LabelEmbedding)>,
    n_joints: usize,
}

/// The parent of every joint in the breadth-first spanning tree of `edges` rooted at `root`
/// (`None` for the root): the kinematic tree of [`OutputHead::Bones`]. On a tree skeleton (NTU-25,
/// BVH, MMD) these are its bones; on a graph with cycles the edges outside the tree are not bones
/// of the head.
pub fn bone_parents(n_joints: usize, edges: &[(usize, usize)], root: usize) -> Vec<Option<usize>> {
    let mut neighbours = vec![Vec::new(); n_joints];
    for &(a, b) in edges {
        neighbours[a].push(b);
        neighbours[b].push(a);
    }
    let mut parents = vec![None; n_joints];
    let mut seen = vec![false; n_joints];
    let mut queue = std::collections::VecDeque::from([root]);
    seen[root] = true;
    while let Some(joint) = queue.pop_front() {
        for &next in &neighbours[joint] {
            if !seen[next] {
                seen[next] = true;
                parents[next] = Some(joint);
                queue.push_back(next);
            }
        }
    }
    parents
}

/// The joint whose position the kinematic head outputs directly: joint 0, the normaliser's centre
/// (SpineBase on NTU).
pub const BONE_ROOT: usize = 0;

/// Length of every bone (in network units) before [`Generator::set_bone_lengths`] is called.
const DEFAULT_BONE_LENGTH: f32 = 0.1;

/// The forward-kinematic output head ([`OutputHead::Bones`]): `p_root = tanh(y_root)` and
/// `p_j = p_parent(j) + L_j y_j / sqrt(|y_j|^2 + eps)`, computed as one fixed vertex map (every joint
/// sums the root position and the bone vectors on its path from the root).
#[derive(Debug, Clone)]
struct BoneHead {
    /// `(1, 1, 1, V)`: 1 at the root, 0 elsewhere.
    root_mask: ArrayD<f32>,
    /// `(1, 1, 1, V)`: the length `L_j` of the bone from joint `j` to its parent (0 at the root).
    lengths: Buffer<f32>,
    /// `(1, 3, 1, V)`: the rest direction `r_j` added to G's vector of every bone
    /// ([`OutputHead::RestBones`]); `None` for [`OutputHead::Bones`].
    rest: Option<Buffer<f32>>,
    /// Path sums: `M[j, k] = 1` when `k` lies on the path from the root to `j` (both included).
    chain: VertexMap<f32>,
    parents: Vec<Option<usize>>,
}

/// The factor on the initial weights of G's last layer under [`OutputHead::RestBones`], so that the
/// rest directions (of length up to 1) outweigh G's vectors at the start.
const REST_INIT_GAIN: f32 = 0.1;

/// Keeps the bone direction defined when G's vector for a joint is near zero.
const BONE_EPS: f32 = 1e-8;

impl BoneHead {
    fn new(n_joints: usize, edges: &[(usize, usize)], rest: bool) -> BoneHead {
        let parents = bone_parents(n_joints, edges, BONE_ROOT);
        let mut chain = Array2::<f32>::zeros((n_joints, n_joints));
        for joint in 0..n_joints {
            let mut k = Some(joint);
            while let Some(on_path) = k {
                chain[[joint, on_path]] = 1.0;
                k = parents[on_path];
            }
        }
        let mut root_mask = ArrayD::zeros(IxDyn(&[1, 1, 1, n_joints]));
        root_mask[[0, 0, 0, BONE_ROOT]] = 1.0;
        let lengths = ArrayD::from_shape_fn(IxDyn(&[1, 1, 1, n_joints]), |i| {
            if i[3] == BONE_ROOT { 0.0 } else { DEFAULT_BONE_LENGTH }
        });
        let rest = rest.then(|| Buffer::new(ArrayD::zeros(IxDyn(&[1, 3, 1, n_joints]))));
        BoneHead { root_mask, lengths: Buffer::new(lengths), rest, chain: VertexMap::new(chain), parents }
    }

    fn forward(&self, y: &Tensor<f32>) -> Tensor<f32> {
        let root = y.tanh().mul_constant(self.root_mask.clone());
        let y = match &self.rest {
            Some(rest) => y.add(&Tensor::from_array(rest.get())),
            None => y.clone(),
        };
        let norm = y.square().sum(&[1], true).add_scalar(BONE_EPS).sqrt();
        let bones = y.div(&norm).mul_constant(self.lengths.get());
        self.chain.forward(&root.add(&bones))
    }
}

impl Generator {
    /// Builds the generator of `config` for the skeleton of `pyramid`, initialised from `rng`.
    pub fn new<R: Rng + ?Sized>(
        config: &ModelConfig,
        pyramid: &GraphPyramid,
        rng: &mut R,
    ) -> Result<Generator> {
        config.validate()?;
        let plans = plan_blocks(config, pyramid)?;
        let n_joints = pyramid.level(0).n_vertices();
        let kind = config.variant.spatial_kind();
        let mode = match config.upsampling {
            TemporalUpsampling::Nearest => UpsampleMode::Nearest,
            TemporalUpsampling::Linear => UpsampleMode::Linear,
        };
        let mut blocks = Vec::with_capacity(plans.len());
        let mut c_in = config.latent_channels;
        for (plan, &c_out) in plans.iter().zip(&config.channels) {
            let graph_up = match plan.graph_up {
                GraphUp::None => None,
                GraphUp::Pyramid { to } => {
                    Some(VertexMap::new(csgn_graph::to_f32(&pyramid.upsample_matrix(to))))
                }
                GraphUp::Broadcast => Some(VertexMap::new(Array2::<f32>::ones((n_joints, 1)))),
            };
            let level = plan.level.map(|l| pyramid.level(l));
            let conv =
                StConv::new(kind, c_in, c_out, level, config.temporal_kernel, 1, config.edge_importance, rng);
            blocks.push(GeneratorBlock {
                graph_up,
                temporal_up: plan.temporal_up.then(|| TemporalUpsample::new(2, mode)),
                conv,
                bn: BatchNorm::new(c_out),
            });
            c_in = c_out;
        }
        let out = match config.variant {
            GeneratorVariant::TempConv => StConv::new(
                None,
                c_in,
                config.out_channels * n_joints,
                None,
                config.temporal_kernel,
                1,
                false,
                rng,
            ),
            _ => StConv::new(
                kind,
                c_in,
                config.out_channels,
                Some(pyramid.level(0)),
                config.temporal_kernel,
                1,
                config.edge_importance,
                rng,
            ),
        };
        let bones = config.output.is_kinematic().then(|| {
            BoneHead::new(n_joints, pyramid.level(0).edges(), config.output == OutputHead::RestBones)
        });
        if config.output == OutputHead::RestBones {
            for (_, weight) in out.parameters() {
                weight.set(weight.tensor().to_array().mapv(|w| w * REST_INIT_GAIN));
            }
        }
        // Drawn last, so that an unconditional generator's weights do not depend on conditioning.
        let labels = (config.classes > 0)
            .then(|| LabelEmbedding::new(config.classes, config.latent_channels, LABEL_EMBEDDING_STD, rng));
        // Zero at the start, so that a conditional batch norm begins as the plain one; drawn after
        // everything else.
        let label_norms = if config.label_norm {
            config
                .channels
                .iter()
                .map(|&c| {
                    (
                        LabelEmbedding::new(config.classes, c, 0.0, rng),
                        LabelEmbedding::new(config.classes, c, 0.0, rng),
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        Ok(Generator { config: config.clone(), plans, blocks, out, bones, labels, label_norms, n_joints })
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The block layout.
    pub fn plans(&self) -> &[BlockPlan] {
        &self.plans
    }

    /// Number of joints of the output.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// The parent of every joint in the kinematic tree of [`OutputHead::Bones`] and
    /// [`OutputHead::RestBones`] (`None` for the root);
    /// `None` altogether for the coordinate head.
    pub fn bone_parents(&self) -> Option<&[Option<usize>]> {
        self.bones.as_ref().map(|b| b.parents.as_slice())
    }

    /// Sets the bone lengths `L_j` of the kinematic head, one per joint in network units (the root's
    /// entry is ignored). Returns `false`, changing nothing, for the coordinate head.
    ///
    /// Panics naming both counts if `lengths` does not have one entry per joint.
    pub fn set_bone_lengths(&self, lengths: &[f32]) -> bool {
        let Some(head) = &self.bones else { return false };
        assert_eq!(
            lengths.len(),
            self.n_joints,
            "Generator::set_bone_lengths: {} lengths for {} joints",
            lengths.len(),
            self.n_joints
        );
        let value = ArrayD::from_shape_fn(IxDyn(&[1, 1, 1, self.n_joints]), |i| {
            if i[3] == BONE_ROOT { 0.0 } else { lengths[i[3]] }
        });
        head.lengths.set(value);
        true
    }

    /// Sets the rest directions `r_j` of [`OutputHead::RestBones`], one `[x, y, z]` per joint in network
    /// units (the root's entry is ignored). Returns `false`, changing nothing, for the other heads.
    ///
    /// Panics naming both counts if `directions` does not have one entry per joint.
    pub fn set_bone_rest_directions(&self, directions: &[[f32; 3]]) -> bool {
        let Some(rest) = self.bones.as_ref().and_then(|head| head.rest.as_ref()) else { return false };
        assert_eq!(
            directions.len(),
            self.n_joints,
            "Generator::set_bone_rest_directions: {} directions for {} joints",
            directions.len(),
            self.n_joints
        );
        rest.set(ArrayD::from_shape_fn(IxDyn(&[1, 3, 1, self.n_joints]), |i| {
            if i[3] == BONE_ROOT { 0.0 } else { directions[i[3]][i[1]] }
        }));
        true
    }

    /// Maps `z` of shape `(N, C0, T0)` to `(N, C_out, T0 * 2^(B - 1), V)` (eq. 1 block by block, then
    /// `tanh(Conv_st(.))`).
    ///
    /// Panics naming the shapes if `z` does not have `C0` channels.
    pub fn forward(&self, z: &Tensor<f32>) -> Tensor<f32> {
        assert!(
            self.labels.is_none(),
            "Generator::forward: a conditional generator needs labels (Generator::forward_labelled)"
        );
        self.forward_impl(z, None, None)
    }

    /// `G(z, y)` of a conditional generator ([`ModelConfig::classes`] > 0): the class embedding of
    /// the one-hot labels `y` `(N, K, T0)` is added to the latent `z` `(N, C0, T0)` at every step
    /// ([`LabelEmbedding`]), then as [`Generator::forward`]; with `model.label_norm`, every block's
    /// batch norm is followed by the class-conditional affine map `h (1 + gamma_y) + beta_y` (de Vries
    /// et al., NeurIPS 2017; the generator of Miyato and Koyama's projection cGAN), the labels
    /// upsampled in time with the block.
    pub fn forward_labelled(&self, z: &Tensor<f32>, labels: &Tensor<f32>) -> Tensor<f32> {
        let embedding =
            self.labels.as_ref().expect("Generator::forward_labelled: the generator is unconditional");
        assert_eq!(
            labels.shape(),
            [z.shape()[0], embedding.n_classes(), z.shape()[2]],
            "Generator::forward_labelled: labels {:?} do not fit the latent {:?}",
            labels.shape(),
            z.shape()
        );
        self.forward_impl(z, Some(&embedding.forward(labels)), Some(labels))
    }

    /// Whether the generator takes labels ([`Generator::forward_labelled`]).
    pub fn is_conditional(&self) -> bool {
        self.labels.is_some()
    }

    fn forward_impl(
        &self,
        z: &Tensor<f32>,
        label_embedding: Option<&Tensor<f32>>,
        labels: Option<&Tensor<f32>>,
    ) -> Tensor<f32> {
        let [n_batch, c0, t0]: [usize; 3] = z.shape().try_into().unwrap_or_else(|_| {
            panic!("Generator::forward: expected a latent (N, C0, T0), got {:?}", z.shape())
        });
        assert_eq!(
            c0,
            self.config.latent_channels,
            "Generator::forward: latent {:?} does not have C0 = {} channels",
            z.shape(),
            self.config.latent_channels
        );
        let slope = self.config.leaky_slope as f32;
        let z = match label_embedding {
            Some(e) => z.add(e),
            None => z.clone(),
        };
        let mut x = z.reshape(&[n_batch, c0, t0, 1]);
        // The labels `(N, K, T, 1)` at the current block's temporal resolution.
        let mut y = labels.filter(|_| !self.label_norms.is_empty()).map(|l| {
            let shape = l.shape().to_vec();
            l.reshape(&[shape[0], shape[1], shape[2], 1])
        });
        for (b, block) in self.blocks.iter().enumerate() {
            if let Some(up) = &block.temporal_up {
                x = up.forward(&x);
                y = y.map(|y| up.forward(&y));
            }
            if let Some(map) = &block.graph_up {
                x = map.forward(&x);
            }
            let mut h = block.bn.forward(&block.conv.forward(&x));
            if let (Some(y), Some((gain, shift))) = (&y, self.label_norms.get(b)) {
                let [n, k, t, _]: [usize; 4] = y.shape().try_into().expect("4-D labels");
                let flat = y.reshape(&[n, k, t]);
                let c = h.shape()[1];
                let gamma = gain.forward(&flat).reshape(&[n, c, t, 1]);
                let beta = shift.forward(&flat).reshape(&[n, c, t, 1]);
                h = h.add(&h.mul(&gamma)).add(&beta);
            }
            x = h.leaky_relu(slope);
        }
        let y = self.out.forward(&x);
        let y = match self.config.variant {
            GeneratorVariant::TempConv => {
                let [_, _, t_len, _]: [usize; 4] = y.shape().try_into().expect("4-D");
                let c = self.config.out_channels;
                y.reshape(&[n_batch, c, self.n_joints, t_len]).permute(&[0, 1, 3, 2])
            }
            _ => y,
        };
        match &self.bones {
            None => y.tanh(),
            Some(head) => head.forward(&y),
        }
    }

    /// Trainable scalars that can be nonzero (the zero padding of spatially-varying weights excluded).
    pub fn num_effective_parameters(&self) -> usize {
        let blocks: usize =
            self.blocks.iter().map(|b| b.conv.num_effective_parameters() + b.bn.num_parameters()).sum();
        blocks + self.out.num_effective_parameters()
    }
}

impl Module<f32> for Generator {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = Vec::new();
        for (b, block) in self.blocks.iter().enumerate() {
            out.extend(prefixed(&format!("blocks.{b}.conv"), block.conv.parameters()));
            out.extend(prefixed(&format!("blocks.{b}.bn"), block.bn.parameters()));
        }
        out.extend(prefixed("out", self.out.parameters()));
        if let Some(labels) = &self.labels {
            out.extend(prefixed("labels", labels.parameters()));
        }
        for (b, (gain, shift)) in self.label_norms.iter().enumerate() {
            out.extend(prefixed(&format!("label_norms.{b}.gain"), gain.parameters()));
            out.extend(prefixed(&format!("label_norms.{b}.shift"), shift.parameters()));
        }
        out
    }

    fn buffers(&self) -> Vec<(String, Buffer<f32>)> {
        let mut out = Vec::new();
        for (b, block) in self.blocks.iter().enumerate() {
            out.extend(prefixed(&format!("blocks.{b}.bn"), block.bn.buffers()));
        }
        if let Some(head) = &self.bones {
            out.push(("out.bone_lengths".to_string(), head.lengths.clone()));
            if let Some(rest) = &head.rest {
                out.push(("out.bone_rest".to_string(), rest.clone()));
            }
        }
        out
    }

    fn set_training(&mut self, training: bool) {
        for block in &mut self.blocks {
            block.bn.set_training(training);
        }
    }

    fn set_communicator(&mut self, comm: Option<&csgn_nn::Communicator>) {
        for block in &mut self.blocks {
            block.bn.set_communicator(comm);
        }
    }
}
