//! The three networks of CSGN: the generator `G` (paper section 3.2, Table 1), the critic `D` (eq. 3)
//! and the inverse mapping `H` (section 4), for any skeleton through its graph pyramid.
//!
//! - [`ModelConfig`]: every architectural choice, with the presets `paper-ntu`, `paper-miku`, `narrow`,
//!   `small` and `tiny` ([`ModelConfig::preset`]) and the six generator variants of Table 4
//!   ([`GeneratorVariant`], [`table4_variants`]).
//! - [`Generator`]: latent `(N, C0, T/16)` to `(N, C_out, T, V)`.
//! - [`Encoder`]: the critic (scalar head) and the inverse mapping (latent head) share its blocks.
//!
//! # Parameter counts against Table 4
//!
//! [`table4_variants`] builds the six variants on the `paper-ntu` preset; `tests/models.rs` pins our
//! counts and `csgn params` prints them. "Effective" leaves out the zero padding that
//! [`csgn_nn::nn::SpatiallyVaryingGraphConv`] stores to make every neighbourhood as long as the
//! longest one; it is the count to compare:
//!
//! | variant | ours, stored | ours, effective | paper (NTU) |
//! |---|---|---|---|
//! | Temp-Conv | 6.31M | 6.31M | 27.2M |
//! | ST-GCN | 5.26M | 5.26M | 20.1M |
//! | ST-SGCN | 90.48M | 54.16M | 26.2M |
//! | CSGN-GC | 5.25M | 5.25M | 9.4M |
//! | CSGN | 22.06M | 14.41M | 14.8M |
//! | CSGN-Narrow | 8.80M | 5.57M | 5.7M |
//!
//! Our `Conv_st` is one spatial graph convolution `C_in -> C_out` followed by one temporal convolution
//! `C_out -> C_out` (kernel 9, as ST-GCN) with biases, plus ST-GCN's learnable edge importance in the
//! shared-weight convolution. With that layout CSGN and CSGN-Narrow (block channels halved, latent
//! `C0 = 1024` kept) land within 3 % of the paper, which suggests the same layout. The paper does not
//! describe the baselines' layers, and ours differ: our Temp-Conv uses CSGN's channel schedule (the
//! paper's is evidently about four times wider), our ST-GCN and CSGN-GC share weights whatever the
//! vertex count, so they have the same size (the paper's ST-GCN has 10.7M more, perhaps a learned
//! 1-to-25 vertex expansion), and our ST-SGCN gives every one of the 25 joints its own weights from
//! block 0 on (54M; the paper's 26.2M implies a lighter first block).

mod conditioning;
mod encoder;
mod generator;
mod layers;

use serde::{Deserialize, Serialize};

pub use conditioning::{AuxiliaryClassifier, LabelEmbedding, one_hot, pool_labels, step_cross_entropy};
pub use encoder::{Encoder, EncoderHead};
pub use generator::{BlockPlan, Generator, GraphUp, bone_parents, plan_blocks};
pub use layers::{SpatialConv, SpatialConvKind, StConv};

use crate::error::{Result, TrainError};

/// The generator designs compared in Table 4 of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeneratorVariant {
    /// 1D temporal convolutions only; the last layer outputs `C_out V` channels (the concatenated joint
    /// coordinates), so the spatial dimension is fully connected.
    TempConv,
    /// Shared-weight graph convolution (K-subset partition) at full resolution from the start: block 0
    /// copies the latent vector to every joint; no pyramid.
    StGcn,
    /// As [`GeneratorVariant::StGcn`] with spatially-varying graph convolution.
    StSgcn,
    /// Gradual graph upsampling along the pyramid with shared-weight graph convolution.
    CsgnGc,
    /// Gradual graph upsampling along the pyramid with spatially-varying graph convolution: the paper's
    /// model (CSGN-Narrow is this with half the channels).
    Csgn,
}

impl GeneratorVariant {
    /// All five architectures (CSGN-Narrow is [`GeneratorVariant::Csgn`] with halved channels).
    pub const ALL: [GeneratorVariant; 5] = [
        GeneratorVariant::TempConv,
        GeneratorVariant::StGcn,
        GeneratorVariant::StSgcn,
        GeneratorVariant::CsgnGc,
        GeneratorVariant::Csgn,
    ];

    /// Whether the variant follows the graph pyramid (Table 4's "UP" column).
    pub fn uses_pyramid(self) -> bool {
        matches!(self, GeneratorVariant::CsgnGc | GeneratorVariant::Csgn)
    }

    /// The spatial convolution of the variant (Table 4's "GC" and "SV" columns); `None` for Temp-Conv.
    pub fn spatial_kind(self) -> Option<SpatialConvKind> {
        match self {
            GeneratorVariant::TempConv => None,
            GeneratorVariant::StGcn | GeneratorVariant::CsgnGc => Some(SpatialConvKind::Shared),
            GeneratorVariant::StSgcn | GeneratorVariant::Csgn => Some(SpatialConvKind::Varying),
        }
    }

    /// The paper's name of the variant.
    pub fn paper_name(self) -> &'static str {
        match self {
            GeneratorVariant::TempConv => "Temp-Conv",
            GeneratorVariant::StGcn => "ST-GCN",
            GeneratorVariant::StSgcn => "ST-SGCN",
            GeneratorVariant::CsgnGc => "CSGN-GC",
            GeneratorVariant::Csgn => "CSGN",
        }
    }
}

/// Temporal upsampling of the generator (Table 1's `Up_t`, doubling `T`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TemporalUpsampling {
    /// Each frame repeated twice (the default).
    #[default]
    Nearest,
    /// Linear interpolation (PyTorch's `align_corners = False`).
    Linear,
}

/// Graph coarsening of the critic and the inverse mapping (eq. 3's `Coar_st`, along the pyramid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Coarsening {
    /// Keep the surviving vertices (the paper's coarsening).
    #[default]
    Select,
    /// Each survivor takes the mean of itself and the removed vertices next to it.
    MeanPool,
}

/// How the generator's last layer becomes joint positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OutputHead {
    /// `tanh(Conv_st(.))` gives every joint's coordinates (eq. 1 and Table 1 of the paper).
    #[default]
    Coordinates,
    /// Forward kinematics: the root joint's position is `tanh(y_root)` and every other joint is its
    /// parent's position plus `L_j y_j / |y_j|`, with `L_j` the training data's mean length of the bone
    /// to its parent (a generator buffer set from the data). Bone lengths are then exact by
    /// construction; G learns the bone directions and the root trajectory. Positions only
    /// (`out_channels = 3`). Not in the paper (BENCHMARKS.md, csgn-train, Learning curves, says why).
    Bones,
    /// [`OutputHead::Bones`] around the data's rest pose: every bone's direction is that of
    /// `y_j + r_j`, with `r_j` the training data's mean unit direction of the bone (a second buffer set
    /// from the data) and G's last layer initialised 10 times smaller, so that the untrained G outputs
    /// the data's mean pose and learns departures from it. Not in the paper.
    RestBones,
}

impl OutputHead {
    /// Whether joint positions come from forward kinematics over the data's bone lengths.
    pub fn is_kinematic(self) -> bool {
        matches!(self, OutputHead::Bones | OutputHead::RestBones)
    }
}

/// Every architectural choice of G, D and H.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Generator design (Table 4).
    pub variant: GeneratorVariant,
    /// Latent channels `C0` (1024 in Table 1).
    pub latent_channels: usize,
    /// Output channels of the generator blocks 0, 1, ... (Table 1: 512, 256, 128, 64, 32). There are
    /// `channels.len()` blocks; blocks 1.. double `T`, so `T0 = T / 2^(blocks - 1)`.
    pub channels: Vec<usize>,
    /// Data channels per joint (3 for xyz, 4 for quaternions).
    pub out_channels: usize,
    /// Temporal kernel size of every `Conv_st` (odd).
    pub temporal_kernel: usize,
    /// Temporal upsampling of the generator.
    #[serde(default)]
    pub upsampling: TemporalUpsampling,
    /// Negative slope of the LeakyReLUs.
    pub leaky_slope: f64,
    /// Learnable edge importance (ST-GCN) in shared-weight graph convolutions.
    pub edge_importance: bool,
    /// Output channels of the critic / inverse blocks, input side first (default: the generator's
    /// channels reversed). One entry per generator block.
    pub critic_channels: Vec<usize>,
    /// Spatial convolution of the critic and the inverse mapping.
    pub critic_conv: SpatialConvKind,
    /// Graph coarsening of the critic and the inverse mapping.
    #[serde(default)]
    pub coarsening: Coarsening,
    /// How G's last layer becomes joint positions.
    #[serde(default)]
    pub output: OutputHead,
    /// Action classes `K` of a conditional model: G adds a class embedding to the latent at every
    /// step and the critic projects its features on the label ([`LabelEmbedding`]); 0: an
    /// unconditional model, the paper. Left out of the serialised configuration when 0, so that run
    /// hashes of older configurations do not change.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub classes: usize,
    /// How a conditional critic reads the label: a projection (the default), an auxiliary
    /// classifier, or InfoGAN's code reader (then `classes` counts the code's categories). Left out of the serialised configuration when it is the projection, so that run
    /// hashes of older configurations do not change.
    #[serde(default, skip_serializing_if = "CriticConditioning::is_projection")]
    pub critic_conditioning: CriticConditioning,
    /// Class-conditional batch norm in G (a conditional model only): every block's batch norm is
    /// followed by a gain and shift embedded from the label of each time step
    /// ([`Generator::forward_labelled`]). Left out of the serialised configuration when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub label_norm: bool,
}

fn is_zero(value: &usize) -> bool {
    *value == 0
}

/// How a conditional critic uses the action label ([`ModelConfig::classes`] > 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticConditioning {
    /// A projection discriminator (Miyato and Koyama, ICLR 2018): the label's embedding is projected
    /// on the critic's last features and added to its value ([`LabelEmbedding`]).
    #[default]
    Projection,
    /// An auxiliary classifier (AC-GAN, Odena et al., ICML 2017): the critic's value ignores the
    /// label; a second head classifies every latent step, trained on real clips, and the generator
    /// is rewarded for clips it classifies as their label ([`AuxiliaryClassifier`]).
    Auxiliary,
    /// InfoGAN's categorical code (Chen et al., NeurIPS 2016), learnt without labels: G's label is a
    /// code of `K` categories drawn uniformly for each generated clip, not a data label; the critic's
    /// auxiliary head (InfoGAN's `Q`, sharing the critic's layers) learns to read the code back from
    /// G's clips, and G is rewarded when it can (their lower bound on the mutual information between
    /// code and clip). The data's labels are not used, so any data source works.
    Info,
}

impl CriticConditioning {
    /// Whether this is the default, the projection.
    pub fn is_projection(&self) -> bool {
        *self == CriticConditioning::Projection
    }

    /// Whether the labels are InfoGAN codes drawn for G, not the data's action labels.
    pub fn is_latent_code(&self) -> bool {
        *self == CriticConditioning::Info
    }
}

/// The most action classes a conditional model takes.
pub const MAX_CLASSES: usize = 10_000;

/// The names accepted by [`ModelConfig::preset`].
pub const PRESET_NAMES: [&str; 5] = ["paper-ntu", "paper-miku", "narrow", "small", "tiny"];

impl ModelConfig {
    /// A named preset:
    /// - `paper-ntu`: Table 1 exactly (1024 latent, 512, 256, 128, 64, 32, 3 out), CSGN variant,
    ///   temporal kernel 9;
    /// - `paper-miku`: the same with 4 output channels (quaternions);
    /// - `narrow`: `paper-ntu` with half the channels (CSGN-Narrow);
    /// - `small`: 64 latent, 64, 48, 32, 24, 16, temporal kernel 5 (403 451 parameters in G on NTU-25);
    /// - `tiny`: 16 latent, 16, 16, 12, 8, 8, temporal kernel 3 (42 857 parameters in G on NTU-25; tests, CI),
    ///   with a critic of 16, 16, 24, 32, 32 channels: twice the mirror of G's widths, because the mirrored
    ///   8-channel critic was too weak to tell samples from data (its Wasserstein estimate fell to about
    ///   0.01 and samples did not beat the untrained generator; measured in session 2, see
    ///   BENCHMARKS.md, csgn-train).
    pub fn preset(name: &str) -> Result<ModelConfig> {
        let paper = |out_channels| ModelConfig {
            variant: GeneratorVariant::Csgn,
            latent_channels: 1024,
            channels: vec![512, 256, 128, 64, 32],
            out_channels,
            temporal_kernel: 9,
            upsampling: TemporalUpsampling::Nearest,
            leaky_slope: 0.2,
            edge_importance: true,
            critic_channels: vec![32, 64, 128, 256, 512],
            critic_conv: SpatialConvKind::Shared,
            coarsening: Coarsening::Select,
            output: OutputHead::Coordinates,
            classes: 0,
            critic_conditioning: CriticConditioning::Projection,
            label_norm: false,
        };
        Ok(match name {
            "paper-ntu" => paper(3),
            "paper-miku" => paper(4),
            "narrow" => paper(3).halved(),
            "small" => ModelConfig {
                latent_channels: 64,
                channels: vec![64, 48, 32, 24, 16],
                temporal_kernel: 5,
                critic_channels: vec![16, 24, 32, 48, 64],
                ..paper(3)
            },
            "tiny" => ModelConfig {
                latent_channels: 16,
                channels: vec![16, 16, 12, 8, 8],
                temporal_kernel: 3,
                critic_channels: vec![16, 16, 24, 32, 32],
                ..paper(3)
            },
            other => {
                return Err(TrainError::config(
                    "model.preset",
                    format!(
                        "unknown preset `{}`; choose one of {}",
                        csgn_data::error::excerpt(other),
                        PRESET_NAMES.join(", ")
                    ),
                ));
            }
        })
    }

    /// This configuration with the channel counts of every block halved, as CSGN-Narrow. The latent
    /// width `C0` is kept: the paper's Narrow count (5.7M of 14.8M, a ratio of 0.39) lies between the
    /// ratio of halving every block (about 0.3 here) and of halving the latent too (0.25).
    pub fn halved(&self) -> ModelConfig {
        let half = |c: usize| (c / 2).max(1);
        ModelConfig {
            channels: self.channels.iter().map(|&c| half(c)).collect(),
            critic_channels: self.critic_channels.iter().map(|&c| half(c)).collect(),
            ..self.clone()
        }
    }

    /// This configuration with another generator variant.
    pub fn with_variant(&self, variant: GeneratorVariant) -> ModelConfig {
        ModelConfig { variant, ..self.clone() }
    }

    /// Number of generator blocks.
    pub fn n_blocks(&self) -> usize {
        self.channels.len()
    }

    /// The temporal factor between data and latent: `T = T0 * 2^(blocks - 1)` (16 in Table 1).
    pub fn temporal_factor(&self) -> usize {
        1 << (self.n_blocks().saturating_sub(1))
    }

    /// Checks the configuration on its own (the pyramid is checked when networks are built).
    pub fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("model.{name}");
        if self.latent_channels == 0 {
            return Err(TrainError::config(field("latent_channels"), "must be at least 1"));
        }
        if self.classes == 1 || self.classes > MAX_CLASSES {
            return Err(TrainError::config(
                field("classes"),
                format!("must be 0 (unconditional) or 2 to {MAX_CLASSES}, got {}", self.classes),
            ));
        }
        if self.classes == 0 && self.label_norm {
            return Err(TrainError::config(
                field("label_norm"),
                "class-conditional batch norm needs a conditional model (model.classes of 2 or more)",
            ));
        }
        if self.classes == 0 && !self.critic_conditioning.is_projection() {
            return Err(TrainError::config(
                field("critic_conditioning"),
                "an auxiliary-classifier or InfoGAN critic needs model.classes of 2 or more (the action \
                 classes, or the categories of the InfoGAN code)",
            ));
        }
        if self.channels.is_empty() || self.channels.len() > 8 {
            return Err(TrainError::config(
                field("channels"),
                format!("needs 1 to 8 blocks (Table 1 has 5), got {}", self.channels.len()),
            ));
        }
        if self.channels.contains(&0) {
            return Err(TrainError::config(field("channels"), "every block needs at least 1 channel"));
        }
        if self.critic_channels.len() != self.channels.len() {
            return Err(TrainError::config(
                field("critic_channels"),
                format!(
                    "needs one entry per generator block ({}), got {}",
                    self.channels.len(),
                    self.critic_channels.len()
                ),
            ));
        }
        if self.critic_channels.contains(&0) {
            return Err(TrainError::config(field("critic_channels"), "every block needs at least 1 channel"));
        }
        if self.out_channels == 0 {
            return Err(TrainError::config(field("out_channels"), "must be at least 1 (3 for xyz)"));
        }
        if self.temporal_kernel == 0 || self.temporal_kernel.is_multiple_of(2) {
            return Err(TrainError::config(
                field("temporal_kernel"),
                format!("must be odd (so that padding keeps T), got {}", self.temporal_kernel),
            ));
        }
        if self.output.is_kinematic() && self.out_channels != 3 {
            return Err(TrainError::config(
                field("output"),
                format!(
                    "\"bones\" and \"rest-bones\" build joint positions and need out_channels = 3, got {}; use \"coordinates\"",
                    self.out_channels
                ),
            ));
        }
        if !(self.leaky_slope.is_finite() && (0.0..1.0).contains(&self.leaky_slope)) {
            return Err(TrainError::config(
                field("leaky_slope"),
                format!("must be in [0, 1), got {:?}", self.leaky_slope),
            ));
        }
        Ok(())
    }
}

/// One row of Table 4: a variant, its configuration, and the paper's NTU parameter count.
#[derive(Debug, Clone)]
pub struct Table4Row {
    /// The paper's name (`CSGN-Narrow` included).
    pub name: &'static str,
    /// The configuration (variant of `paper-ntu`, or `narrow`).
    pub config: ModelConfig,
    /// The paper's NTU parameter count (CSGN paper, Table 4).
    pub paper_params: f64,
}

/// The six generator variants of Table 4 on the `paper-ntu` preset, with the paper's parameter counts.
pub fn table4_variants() -> Vec<Table4Row> {
    let base = ModelConfig::preset("paper-ntu").expect("paper-ntu is a preset");
    let row =
        |name, variant, paper_params| Table4Row { name, config: base.with_variant(variant), paper_params };
    vec![
        row("Temp-Conv", GeneratorVariant::TempConv, 27.2e6),
        row("ST-GCN", GeneratorVariant::StGcn, 20.1e6),
        row("ST-SGCN", GeneratorVariant::StSgcn, 26.2e6),
        row("CSGN-GC", GeneratorVariant::CsgnGc, 9.4e6),
        row("CSGN", GeneratorVariant::Csgn, 14.8e6),
        Table4Row {
            name: "CSGN-Narrow",
            config: ModelConfig::preset("narrow").expect("narrow is a preset"),
            paper_params: 5.7e6,
        },
    ]
}
