//! The training configuration: a TOML file with every hyperparameter, validated with errors that name
//! the field. A commented example is [`EXAMPLE_CONFIG`]; `csgn train --print-example-config` prints it.

use std::path::{Path, PathBuf};

use csgn_graph::Skeleton;
use serde::{Deserialize, Serialize};

use crate::data::DataSource;
use crate::error::{Result, TrainError};
use crate::model::{
    Coarsening, CriticConditioning, GeneratorVariant, ModelConfig, OutputHead, SpatialConvKind,
    TemporalUpsampling,
};

/// A commented configuration for the `tiny` preset on the synthetic dataset (a few minutes on 2 cores).
pub const EXAMPLE_CONFIG: &str = r#"# csgn training configuration. Every field is listed; paths are relative to the working directory.

[run]
name = "tiny-synthetic"        # the run folder is <out_dir>/<name>
out_dir = "runs"
seed = 1                       # every random choice (init, batches, latents) flows from this seed

[skeleton]
name = "ntu25"                 # "ntu25", "ntu25-stgcn-hands", or a JSON/TOML skeleton spec file

[model]
preset = "tiny"                # paper-ntu, paper-miku, narrow, small, tiny; the fields below override it
# variant = "csgn"             # temp-conv, st-gcn, st-sgcn, csgn-gc, csgn (Table 4)
# temporal_kernel = 3
# upsampling = "nearest"       # or "linear"
# critic_conv = "shared"       # or "varying"
# coarsening = "select"        # or "mean-pool"
# output = "coordinates"       # G's head: "coordinates" (the paper) or "bones" (forward kinematics
                               # with the data's bone lengths; exact bones, positions only) or
                               # "rest-bones" (the same around the data's mean pose)
# classes = 12                 # action-conditioned: one label per latent step (a class embedding in
                               # G, a projection critic); needs a labelled source (the synthetic
                               # ones); `csgn sample --class NAME` or `--script "wave:5s,squat:3s"`
# critic_conditioning = "projection"  # or "auxiliary": an AC-GAN classifier head in the critic;
                               # or "info": InfoGAN's categorical code of `classes` categories,
                               # drawn for G and read back by the critic, no data labels needed
# label_norm = true            # class-conditional batch norm in G (a gain and shift per label)

[data]
source = "synthetic"           # or "npy" with path = "clips.npy" holding (N, C, T, V) or the
                               # (N, C, T, V, M) of `csgn data convert-ntu` (body 0), or
                               # "synthetic-long": windows of choreographies in which the action
                               # changes (add choreography_frames = 256); a .npy may name its
                               # label file (labels = "train_label.json") for model.classes
n_clips = 512
seed = 7
noise = false
seq_len = 32                   # frames per training clip; a multiple of 16

[training]
steps = 300                    # generator steps; each has n_critic critic steps and one H step
batch_size = 16
n_critic = 5
lr = 0.0002
# critic_lr = 0.0004           # the critic's own learning rate (two time-scale rule); default: lr
# lr_halflife = 500            # halve every learning rate each 500 generator steps; default: constant
# pack = 2                     # the critic judges 2 clips at a time (PacGAN); default: 1, the paper
# critic_velocities = true     # the critic also reads joint velocities; default: false, the paper
# critic_minibatch_std = 4      # the critic sees each group of 4 inputs' feature spread; default: 0, off
# mode_seeking = 1.0           # weight of G's mode-seeking term (MSGAN); default: 0, off, the paper
# mode_seeking_window = 16     # ... comparing clips by their 16-frame means; default: 1, frames
betas = [0.5, 0.999]
gp_weight = 10.0               # WGAN-GP penalty weight
gp_target = 0.1                # the penalty pulls the critic's input-gradient norm towards this
latent_base_scale = 10.0       # GP prior: sigma_c = (c / C0) * base scale, in latent steps. The paper's
                               # 100 is for C0 = 1024 (sigma from 0.1 to 100); with the tiny preset's
                               # C0 = 16 it would leave no channel below 6 steps, so long samples barely
                               # change action; 10 spans 0.6 to 10 steps
latent_rule = "spectrum"       # Table 3: "spectrum" (uses latent_base_scale), "single", "independent"
                               # (sigma = 0), "constant" (sigma = infinity)
latent_single_scale = 1.0      # the one length scale of latent_rule = "single", in latent steps
edge_margin = 0                # latent steps generated beyond each end of a training clip and cut off,
                               # so the critic sees padding-free frames as samples are (0: the paper)
generator_ema = 0.99           # sample from an exponential moving average of G's weights: short
                               # WGAN-GP runs swing from good to bad samples step to step, the average
                               # does not; 0 samples from G itself as the paper does
inverse = "joint"              # train H with G ("joint") or after G ("after", for inverse_steps steps)
inverse_steps = 0
cycle_weight = 1.0             # L1 latent cycle |H(G(z)) - z|
data_cycle_weight = 0.0        # L1 data cycle |G(H(x)) - x| (updates H only)
# generator_cycle_weight = 1.0 # |H(G(z)) - z| in G's loss too (VEEGAN); default: 0, the paper
checkpoint_every = 100
keep_checkpoints = 3
diagnostics_every = 50
diagnostics_batch = 16
"#;

/// `[run]`: naming and seeding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Name of the run folder.
    pub name: String,
    /// Folder that holds run folders.
    pub out_dir: PathBuf,
    /// The master seed.
    pub seed: u64,
}

/// `[skeleton]`: the skeleton graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonSection {
    /// `ntu25`, `ntu25-stgcn-hands`, `mmd46` or a path to a JSON/TOML skeleton spec.
    pub name: String,
}

/// The built-in skeleton names that [`SkeletonSection::build`] and [`skeleton_by_name`] know.
pub const SKELETON_NAMES: [&str; 3] = ["ntu25", "ntu25-stgcn-hands", "mmd46"];

/// The skeleton called `name`: a built-in one ([`SKELETON_NAMES`]) or a JSON/TOML spec file. The one
/// lookup of every command that takes a skeleton name.
pub fn skeleton_by_name(name: &str) -> Result<Skeleton> {
    SkeletonSection { name: name.to_string() }.build()
}

impl SkeletonSection {
    /// Builds the skeleton.
    pub fn build(&self) -> Result<Skeleton> {
        match self.name.as_str() {
            "ntu25" => Ok(Skeleton::ntu25()),
            "ntu25-stgcn-hands" => Ok(Skeleton::ntu25_stgcn_hands()),
            "mmd46" => Ok(csgn_mmd::mmd46_skeleton()),
            path => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| TrainError::io(path, "read the skeleton spec", &e))?;
                let skeleton = if path.ends_with(".toml") {
                    Skeleton::from_toml_str(&text)
                } else {
                    Skeleton::from_json_str(&text)
                };
                Ok(skeleton?)
            }
        }
    }
}

/// `[model]`: a preset and optional overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Base preset (`tiny` if absent).
    pub preset: Option<String>,
    /// Generator variant.
    pub variant: Option<GeneratorVariant>,
    /// Latent channels `C0`.
    pub latent_channels: Option<usize>,
    /// Generator block channels.
    pub channels: Option<Vec<usize>>,
    /// Data channels per joint.
    pub out_channels: Option<usize>,
    /// Temporal kernel size.
    pub temporal_kernel: Option<usize>,
    /// Temporal upsampling.
    pub upsampling: Option<TemporalUpsampling>,
    /// LeakyReLU slope.
    pub leaky_slope: Option<f64>,
    /// Edge importance.
    pub edge_importance: Option<bool>,
    /// Critic block channels.
    pub critic_channels: Option<Vec<usize>>,
    /// Critic spatial convolution.
    pub critic_conv: Option<SpatialConvKind>,
    /// Critic coarsening.
    pub coarsening: Option<Coarsening>,
    /// Output head of G (`coordinates`, the paper's, or `bones`). Left out of the serialised
    /// configuration when unset, so that run hashes of older configurations do not change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<OutputHead>,
    /// Action conditioning: the number of action classes of the data, one label per latent step
    /// ([`crate::model::LabelEmbedding`]). Unset: unconditional, the paper. Left out of the
    /// serialised configuration when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classes: Option<usize>,
    /// How a conditional critic reads the label (`projection`, the default, or `auxiliary`). Left
    /// out of the serialised configuration when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_conditioning: Option<CriticConditioning>,
    /// Class-conditional batch norm in G. Left out of the serialised configuration when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_norm: Option<bool>,
}

impl ModelSection {
    /// The preset with the overrides applied, validated.
    pub fn resolve(&self) -> Result<ModelConfig> {
        let mut m = ModelConfig::preset(self.preset.as_deref().unwrap_or("tiny"))?;
        if let Some(v) = self.variant {
            m.variant = v;
        }
        if let Some(v) = self.latent_channels {
            m.latent_channels = v;
        }
        if let Some(v) = &self.channels {
            m.channels = v.clone();
        }
        if let Some(v) = self.out_channels {
            m.out_channels = v;
        }
        if let Some(v) = self.temporal_kernel {
            m.temporal_kernel = v;
        }
        if let Some(v) = self.upsampling {
            m.upsampling = v;
        }
        if let Some(v) = self.leaky_slope {
            m.leaky_slope = v;
        }
        if let Some(v) = self.edge_importance {
            m.edge_importance = v;
        }
        if let Some(v) = &self.critic_channels {
            m.critic_channels = v.clone();
        }
        if let Some(v) = self.critic_conv {
            m.critic_conv = v;
        }
        if let Some(v) = self.coarsening {
            m.coarsening = v;
        }
        if let Some(v) = self.output {
            m.output = v;
        }
        if let Some(v) = self.classes {
            m.classes = v;
        }
        if let Some(v) = self.critic_conditioning {
            m.critic_conditioning = v;
        }
        if let Some(v) = self.label_norm {
            m.label_norm = v;
        }
        m.validate()?;
        Ok(m)
    }
}

/// `[data]`: the training clips.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataSection {
    /// Where the clips come from.
    #[serde(flatten)]
    pub source: DataSource,
    /// Frames per clip (a multiple of the model's temporal factor, 16 for Table 1).
    pub seq_len: usize,
}

/// Which length scales the GP latent prior uses (section 3.1 and Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LatentRule {
    /// `sigma_c = (c / C0) * latent_base_scale` (the paper's choice).
    #[default]
    Spectrum,
    /// One length scale `latent_single_scale` for every channel (Table 3, *Single*).
    Single,
    /// `sigma = 0`: independent noise at every latent step (Table 3, first *Singular* row).
    Independent,
    /// `sigma = infinity`: one value per channel, constant over time (Table 3, second *Singular* row).
    Constant,
}

/// The largest `training.edge_margin` accepted, in latent steps.
pub const MAX_EDGE_MARGIN: usize = 16;

fn is_zero(value: &usize) -> bool {
    *value == 0
}

fn is_zero_f64(value: &f64) -> bool {
    *value == 0.0
}

fn is_one(value: &usize) -> bool {
    *value == 1
}

fn one() -> usize {
    1
}

/// The largest `training.pack` accepted.
pub const MAX_PACK: usize = 8;

/// The largest `training.critic_minibatch_std` group.
pub const MAX_MINIBATCH_STD: usize = 64;

/// The largest `training.mode_seeking` weight.
pub const MAX_MODE_SEEKING: f64 = 100.0;

fn default_single_scale() -> f64 {
    1.0
}

/// Reads `training.betas` as a list of exactly two numbers: serde's tuple reader would accept
/// `[0.5, 0.9, 0.1]` from TOML and drop the third value.
fn two_betas<'de, D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<(f64, f64), D::Error> {
    let values = Vec::<f64>::deserialize(deserializer)?;
    match values[..] {
        [beta1, beta2] => Ok((beta1, beta2)),
        _ => Err(serde::de::Error::custom(format!(
            "training.betas needs exactly 2 values [beta1, beta2], got {}",
            values.len()
        ))),
    }
}

/// When the inverse mapping `H` is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InverseSchedule {
    /// One `H` step after every generator step (section 4, "following the practice of Cycle-GAN").
    Joint,
    /// `inverse_steps` steps of `H` alone after the GAN steps.
    After,
}

/// `[training]`: WGAN-GP and schedule (paper section 6 defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSection {
    /// Generator steps.
    pub steps: u64,
    /// Clips per batch.
    pub batch_size: usize,
    /// Critic steps per generator step (5).
    pub n_critic: usize,
    /// Adam learning rate of G, D and H (2e-4).
    pub lr: f64,
    /// Adam learning rate of the critic D alone, when it differs from `lr` (the two time-scale update
    /// rule of Heusel et al., NeurIPS 2017); unset: `lr`. Left out of the serialised configuration
    /// when unset, so that run hashes of older configurations do not change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_lr: Option<f64>,
    /// Latent steps generated beyond each end of every training clip and cut off before the critic and
    /// H see it (0: none, the paper). Sampling generates such a margin against the zero-padded ends
    /// (`generate.rs`); training with one shows the critic the same padding-free frames that samples
    /// are made of. Costs `(T0 + 2 margin) / T0` times G's work. Left out of the serialised
    /// configuration when 0, so that run hashes of older configurations do not change.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub edge_margin: usize,
    /// Generator steps over which every learning rate (G's, D's and H's) halves:
    /// `lr_t = lr 0.5^(t / lr_halflife)` at generator step `t`, a function of the step alone so that a
    /// run extended to more steps keeps its schedule. Unset: constant rates (the paper). Left out of
    /// the serialised configuration when unset, so that run hashes of older configurations do not
    /// change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr_halflife: Option<u64>,
    /// Clips the critic judges together (PacGAN: Lin, Khetan, Fanti and Oh, "PacGAN: The power of two
    /// samples in generative adversarial networks", NeurIPS 2018): every critic input is `pack` real
    /// or `pack` generated clips stacked along the channels, so that a generator that drops actions
    /// is seen in the pack's lack of variety. 1: one clip, the paper. Left out of the serialised
    /// configuration when 1, so that run hashes of older configurations do not change.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub pack: usize,
    /// The critic also reads every joint's velocity `x_t - x_(t-1)` (0 at the first frame) as extra
    /// channels, scaled so that the training clips' velocities have the spread of their positions:
    /// motion then weighs as much as pose in the critic's first layer. `false`: positions only, the
    /// paper. Left out of the serialised configuration when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub critic_velocities: bool,
    /// Samples per minibatch-standard-deviation group of the critic (Karras et al., "Progressive
    /// Growing of GANs", ICLR 2018, section 3): before its last layer the critic appends, as one more
    /// channel, the mean standard deviation of its features over each group of this many inputs
    /// (csgn-nn's `minibatch_stddev`), so that a generator that drops actions shows in its batches'
    /// lack of variety. 0: off, the paper. At most [`MAX_MINIBATCH_STD`]. Left out of the serialised
    /// configuration when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub critic_minibatch_std: usize,
    /// Weight `lambda` of the mode-seeking term in G's loss (Mao et al., "Mode Seeking Generative
    /// Adversarial Networks for Diverse Image Synthesis", CVPR 2019, eq. 3):
    /// `L_G += lambda / (mean |G(z_a) - G(z_b)| / mean |z_a - z_b| + 1e-5)` over the batch's first half
    /// paired with its second, so that distant latents make distant clips. 0: off, the paper. At
    /// most [`MAX_MODE_SEEKING`]. Left out of the serialised configuration when 0.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub mode_seeking: f64,
    /// Frames per window of the mode-seeking term's distance: the clips are compared by their means
    /// over consecutive windows of this many frames, so that jitter faster than the window does not
    /// count as diversity. 1: frame by frame, MSGAN's form. Must divide `data.seq_len`. Left out of
    /// the serialised configuration when 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub mode_seeking_window: usize,
    /// Weight of the auxiliary classifier's cross-entropy in the critic's loss: on real clips and
    /// their labels (`model.critic_conditioning = "auxiliary"`), or on G's clips and their codes
    /// (`"info"`, InfoGAN's `Q` loss); unset: 1, the `ACGAN_SCALE` of Gulrajani et al.'s conditional
    /// CIFAR-10 WGAN-GP and InfoGAN's `lambda` for discrete codes. Left out of the serialised
    /// configuration when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aux_weight: Option<f64>,
    /// Weight of the auxiliary classifier's cross-entropy on generated clips in G's loss; unset: 0.1,
    /// their `ACGAN_SCALE_G`. Left out of the serialised configuration when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aux_generator_weight: Option<f64>,
    /// Adam betas (0.5, 0.999); exactly two values, each in `[0, 1)`.
    #[serde(deserialize_with = "two_betas")]
    pub betas: (f64, f64),
    /// Gradient-penalty weight (10).
    pub gp_weight: f64,
    /// Target of the critic's input-gradient norm (0.1).
    pub gp_target: f64,
    /// GP prior base scale `bar sigma` (100).
    pub latent_base_scale: f64,
    /// Which length-scale rule the GP prior uses (the spectrum by default).
    #[serde(default)]
    pub latent_rule: LatentRule,
    /// The one length scale of [`LatentRule::Single`], in latent steps.
    #[serde(default = "default_single_scale")]
    pub latent_single_scale: f64,
    /// Decay of the exponential moving average of G's weights that sampling uses (0: none, sample
    /// from G itself as the paper does). The decay after step `s` is `min(decay, s / (s + 2))`.
    #[serde(default)]
    pub generator_ema: f64,
    /// When `H` is trained.
    pub inverse: InverseSchedule,
    /// `H` steps after the GAN steps when `inverse = "after"`.
    pub inverse_steps: u64,
    /// Weight of the latent cycle loss `|H(G(z)) - z|_1`.
    pub cycle_weight: f64,
    /// Weight of the data cycle loss `|G(H(x)) - x|_1` (trains `H` only).
    pub data_cycle_weight: f64,
    /// Weight of the latent cycle loss `|H(G(z)) - z|_1` in G's own loss, so that G keeps its latents
    /// recoverable from its clips and cannot map distant latents to one action: the reconstructor
    /// term of VEEGAN (Srivastava et al., NeurIPS 2017) with the inverse network H as the
    /// reconstructor. G alone is updated by it (H by `cycle_weight`). 0: off, the paper (whose cycle
    /// loss trains H only). Needs `inverse = "joint"`. Left out of the serialised configuration when 0.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub generator_cycle_weight: f64,
    /// Steps between checkpoints.
    pub checkpoint_every: u64,
    /// Checkpoints kept (the oldest are deleted).
    pub keep_checkpoints: usize,
    /// Steps between sample diagnostics (0: never).
    pub diagnostics_every: u64,
    /// Samples in the fixed diagnostics batch.
    pub diagnostics_batch: usize,
}

impl TrainingSection {
    /// The auxiliary classifier's weights `(critic on real clips, G on its clips)`: `aux_weight` and
    /// `aux_generator_weight`, 1 and 0.1 where unset.
    pub fn aux_weights(&self) -> (f64, f64) {
        (self.aux_weight.unwrap_or(1.0), self.aux_generator_weight.unwrap_or(0.1))
    }

    /// The GP prior's length-scale rule of this configuration (eq. 2, Table 3).
    pub fn length_scale_rule(&self) -> csgn_gp::LengthScaleRule {
        use csgn_gp::LengthScaleRule;
        match self.latent_rule {
            LatentRule::Spectrum => LengthScaleRule::Spectrum { base_scale: self.latent_base_scale },
            LatentRule::Single => LengthScaleRule::Single(self.latent_single_scale),
            LatentRule::Independent => LengthScaleRule::Independent,
            LatentRule::Constant => LengthScaleRule::Constant,
        }
    }
}

/// The text of a configuration file, or an error naming the line and byte of its first byte that is
/// not UTF-8 (the standard library's message names neither).
pub(crate) fn utf8_config<'a>(bytes: &'a [u8], origin: &Path) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        TrainError::ConfigParse {
            path: origin.to_path_buf(),
            message: format!("line {line}: byte {at} is not UTF-8 (the file must be UTF-8 text)"),
        }
    })
}

/// A TOML error on one line: `line L: message` (the parser's own text spans several lines and
/// quotes the source), by [`csgn_fs::located_message`].
pub(crate) fn toml_message(text: &str, error: &toml::de::Error) -> String {
    csgn_fs::located_message(text, error.span().map(|span| span.start), error.message())
}

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// `[run]`.
    pub run: RunSection,
    /// `[skeleton]`.
    pub skeleton: SkeletonSection,
    /// `[model]`.
    #[serde(default)]
    pub model: ModelSection,
    /// `[data]`.
    pub data: DataSection,
    /// `[training]`.
    pub training: TrainingSection,
}

impl TrainConfig {
    /// Parses and validates TOML text; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<TrainConfig> {
        let config: TrainConfig = toml::from_str(text).map_err(|e| TrainError::ConfigParse {
            path: origin.to_path_buf(),
            message: toml_message(text, &e),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Parses and validates the bytes of a configuration file (UTF-8 TOML); `origin` names the file
    /// in errors.
    pub fn from_toml_bytes(bytes: &[u8], origin: &Path) -> Result<TrainConfig> {
        TrainConfig::from_toml_str(utf8_config(bytes, origin)?, origin)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<TrainConfig> {
        let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, "read the configuration", &e))?;
        TrainConfig::from_toml_bytes(&bytes, path)
    }

    /// The example configuration, parsed.
    pub fn example() -> TrainConfig {
        TrainConfig::from_toml_str(EXAMPLE_CONFIG, Path::new("<example>"))
            .expect("the example configuration is valid")
    }

    /// The configuration as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a configuration serialises")
    }

    /// The run folder `out_dir/name`.
    pub fn run_dir(&self) -> PathBuf {
        self.run.out_dir.join(&self.run.name)
    }

    /// Checks every field and the consistency between them.
    pub fn validate(&self) -> Result<()> {
        let model = self.model.resolve()?;
        let t = &self.training;
        let positive = |field: &str, ok: bool, what: &str| {
            if ok { Ok(()) } else { Err(TrainError::config(format!("training.{field}"), what.to_string())) }
        };
        check_run_name(&self.run.name)?;
        positive("steps", t.steps >= 1, "must be at least 1 (generator steps to train)")?;
        if self.data.seq_len > MAX_SEQ_LEN {
            return Err(TrainError::config(
                "data.seq_len",
                format!(
                    "{} frames is more than {MAX_SEQ_LEN}; training clips are short windows (the paper uses 64), \
                     and samples of any length are generated from a trained model",
                    self.data.seq_len
                ),
            ));
        }
        let factor = model.temporal_factor();
        if self.data.seq_len == 0 || !self.data.seq_len.is_multiple_of(factor) {
            return Err(TrainError::config(
                "data.seq_len",
                format!(
                    "must be a positive multiple of {factor} (the generator's temporal factor), got {}",
                    self.data.seq_len
                ),
            ));
        }
        if self.data.source.synthetic_clip_count() == Some(0) {
            return Err(TrainError::config("data.n_clips", "must be at least 1"));
        }
        if let DataSource::SyntheticLong { choreography_frames, .. } = self.data.source
            && !(self.data.seq_len..=MAX_SEQ_LEN).contains(&choreography_frames)
        {
            return Err(TrainError::config(
                "data.choreography_frames",
                format!(
                    "must be between data.seq_len = {} and {MAX_SEQ_LEN}, got {choreography_frames}",
                    self.data.seq_len
                ),
            ));
        }
        positive(
            "batch_size",
            t.batch_size >= 2,
            "must be at least 2 (batch normalisation needs two clips)",
        )?;
        positive("n_critic", t.n_critic >= 1, "must be at least 1")?;
        positive(
            "lr",
            t.lr.is_finite() && t.lr > 0.0,
            "must be finite and positive (the paper uses 0.0002)",
        )?;
        if t.edge_margin > MAX_EDGE_MARGIN {
            return Err(TrainError::config(
                "training.edge_margin",
                format!(
                    "{} latent steps is more than {MAX_EDGE_MARGIN}; a margin of 2 already covers the tiny preset's \
                     receptive field",
                    t.edge_margin
                ),
            ));
        }
        if t.critic_minibatch_std > MAX_MINIBATCH_STD {
            return Err(TrainError::config(
                "training.critic_minibatch_std",
                format!("must be at most {MAX_MINIBATCH_STD} (0: off), got {}", t.critic_minibatch_std),
            ));
        }
        positive(
            "mode_seeking",
            t.mode_seeking.is_finite() && (0.0..=MAX_MODE_SEEKING).contains(&t.mode_seeking),
            &format!("must be between 0 (off) and {MAX_MODE_SEEKING}, got {}", t.mode_seeking),
        )?;
        if t.mode_seeking_window == 0 || !self.data.seq_len.is_multiple_of(t.mode_seeking_window) {
            return Err(TrainError::config(
                "training.mode_seeking_window",
                format!(
                    "must be at least 1 and divide data.seq_len = {}, got {}",
                    self.data.seq_len, t.mode_seeking_window
                ),
            ));
        }
        if !(1..=MAX_PACK).contains(&t.pack) || !t.batch_size.is_multiple_of(t.pack) {
            return Err(TrainError::config(
                "training.pack",
                format!(
                    "must be between 1 and {MAX_PACK} and divide training.batch_size = {}, got {}",
                    t.batch_size, t.pack
                ),
            ));
        }
        if let Some(halflife) = t.lr_halflife {
            positive("lr_halflife", halflife > 0, "must be at least 1 generator step, or left out")?;
        }
        for (name, weight) in [("aux_weight", t.aux_weight), ("aux_generator_weight", t.aux_generator_weight)]
        {
            let Some(weight) = weight else { continue };
            if model.critic_conditioning.is_projection() {
                return Err(TrainError::config(
                    format!("training.{name}"),
                    "weighs the auxiliary classifier, which needs model.critic_conditioning = \"auxiliary\" \
                     or \"info\"",
                ));
            }
            positive(name, weight.is_finite() && weight >= 0.0, "must be finite and >= 0, or left out")?;
        }
        if let Some(critic_lr) = t.critic_lr {
            positive(
                "critic_lr",
                critic_lr.is_finite() && critic_lr > 0.0,
                "must be finite and positive, or left out to use training.lr",
            )?;
        }
        let beta_ok = |b: f64| (0.0..1.0).contains(&b);
        positive(
            "betas",
            beta_ok(t.betas.0) && beta_ok(t.betas.1),
            "both must be in [0, 1) (the paper uses [0.5, 0.999])",
        )?;
        positive(
            "gp_weight",
            t.gp_weight.is_finite() && t.gp_weight >= 0.0,
            "must be finite and >= 0 (the paper uses 10)",
        )?;
        positive(
            "gp_target",
            t.gp_target.is_finite() && t.gp_target > 0.0,
            "must be finite and positive (the paper uses 0.1)",
        )?;
        positive(
            "latent_base_scale",
            t.latent_base_scale.is_finite() && t.latent_base_scale > 0.0,
            "must be finite and positive (the paper uses 100)",
        )?;
        positive(
            "latent_single_scale",
            t.latent_single_scale.is_finite() && t.latent_single_scale > 0.0,
            "must be finite and positive (Table 3 uses 1, 10 and 100)",
        )?;
        positive(
            "generator_ema",
            (0.0..1.0).contains(&t.generator_ema),
            "must be in [0, 1): 0 turns the moving average off, 0.99 averages over about 100 steps",
        )?;
        positive(
            "cycle_weight",
            t.cycle_weight.is_finite() && t.cycle_weight >= 0.0,
            "must be finite and >= 0",
        )?;
        positive(
            "data_cycle_weight",
            t.data_cycle_weight.is_finite() && t.data_cycle_weight >= 0.0,
            "must be finite and >= 0",
        )?;
        positive(
            "generator_cycle_weight",
            t.generator_cycle_weight.is_finite() && t.generator_cycle_weight >= 0.0,
            "must be finite and >= 0",
        )?;
        positive(
            "generator_cycle_weight",
            t.generator_cycle_weight == 0.0 || t.inverse == InverseSchedule::Joint,
            "needs training.inverse = \"joint\": H must learn beside G to read G's latents back",
        )?;
        if model.critic_conditioning.is_latent_code() {
            positive(
                "data_cycle_weight",
                t.data_cycle_weight == 0.0,
                "must be 0 with model.critic_conditioning = \"info\": G(H(x)) needs the code of a real clip, \
                 which an InfoGAN model does not know",
            )?;
            positive(
                "pack",
                t.pack == 1,
                "must be 1 with model.critic_conditioning = \"info\": the critic reads each clip's code back",
            )?;
        }
        positive("checkpoint_every", t.checkpoint_every >= 1, "must be at least 1")?;
        positive("keep_checkpoints", t.keep_checkpoints >= 1, "must be at least 1")?;
        positive("diagnostics_batch", t.diagnostics_batch >= 2, "must be at least 2")?;
        if let Some(n_joints) = builtin_joints(&self.skeleton.name) {
            self.check_resources(&model, n_joints)?;
        }
        Ok(())
    }

    /// Refuses a configuration whose estimated memory ([`MemoryEstimate`]) exceeds
    /// [`MAX_ESTIMATED_BYTES`], naming the field that drives the estimate, before anything is
    /// allocated. [`TrainConfig::validate`] calls it for the built-in skeletons; the trainer calls it
    /// once a skeleton file is read.
    pub fn check_resources(&self, model: &ModelConfig, n_joints: usize) -> Result<()> {
        let estimate = MemoryEstimate::of(self, model, n_joints);
        if estimate.total() <= MAX_ESTIMATED_BYTES as f64 {
            return Ok(());
        }
        let (field, hint) = estimate.blame(self, model);
        Err(TrainError::config(
            field,
            format!(
                "the run would need about {} (parameters and optimizer states {}, activations of one step {}, \
                 training data {}), more than the {} GiB limit: lower `{field}` ({hint})",
                gigabytes(estimate.total()),
                gigabytes(estimate.parameters),
                gigabytes(estimate.activations),
                gigabytes(estimate.data),
                MAX_ESTIMATED_BYTES >> 30,
            ),
        ))
    }
}

/// The longest training clip accepted, in frames (`data.seq_len`).
pub const MAX_SEQ_LEN: usize = 1 << 16;

/// The most memory a configuration may need by [`MemoryEstimate`] (64 GiB).
pub const MAX_ESTIMATED_BYTES: u64 = 64 << 30;

/// The longest `run.name` accepted, in bytes: the file systems' limit on one name (`NAME_MAX`).
pub const MAX_RUN_NAME_BYTES: usize = 255;

/// Refuses a `run.name` that is not one plain folder name: empty, `.` or `..`, holding a path
/// separator (the run would be written outside `run.out_dir`), or longer than a file system allows.
pub fn check_run_name(name: &str) -> Result<()> {
    let shown = || csgn_data::error::excerpt(&name.escape_default().to_string());
    if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']) {
        return Err(TrainError::config(
            "run.name",
            format!(
                "`{}` is not a folder name: it must be non-empty, not `.` or `..`, and hold no `/` or `\\`",
                shown()
            ),
        ));
    }
    if name.len() > MAX_RUN_NAME_BYTES {
        return Err(TrainError::config(
            "run.name",
            format!("`{}` is longer than a folder name may be ({MAX_RUN_NAME_BYTES} bytes)", shown()),
        ));
    }
    Ok(())
}

/// The joint count of a built-in skeleton name, `None` for a skeleton file.
fn builtin_joints(name: &str) -> Option<usize> {
    matches!(name, "ntu25" | "ntu25-stgcn-hands").then_some(25)
}

fn gigabytes(bytes: f64) -> String {
    if bytes >= 1e9 { format!("{:.0} GB", bytes / 1e9) } else { format!("{:.2} GB", bytes / 1e9) }
}

/// An upper estimate of a run's memory, in bytes (`f64`, so that absurd sizes cannot overflow).
///
/// - `parameters`: G, D and H with every graph convolution counted as if each block ran on all
///   `V` joints with a neighbourhood of up to 8 (spatially varying) or 3 partitions (shared), times
///   five copies (value, gradient, two Adam moments, the moving average or a staged load);
/// - `activations`: one step's tensors, `batch x (T + kernel) x V` per channel of every block of G,
///   three critic passes (real, generated, interpolates) and H, times 8 for the intermediates that
///   the double backward of the gradient penalty keeps;
/// - `data`: synthetic clips twice (generated, then stacked); file sources are bounded by their
///   file size when read.
///
/// The paper's NTU model at batch 64 and 64 frames comes to about 10 GB, well under
/// [`MAX_ESTIMATED_BYTES`]; a configuration that would abort the allocator is far above it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// Bytes of parameters and their optimizer states.
    pub parameters: f64,
    /// Bytes of one training step's activations.
    pub activations: f64,
    /// Bytes of the training data held in memory.
    pub data: f64,
}

impl MemoryEstimate {
    /// The estimate of `config` with the resolved `model` on a skeleton of `n_joints` joints.
    pub fn of(config: &TrainConfig, model: &ModelConfig, n_joints: usize) -> MemoryEstimate {
        let v = n_joints.max(1) as f64;
        let k = model.temporal_kernel as f64;
        let spatial = |kind: Option<SpatialConvKind>| match kind {
            Some(SpatialConvKind::Varying) => v * v.min(8.0),
            Some(SpatialConvKind::Shared) => 3.0,
            None => 1.0,
        };
        let block_params = |c_in: f64, c_out: f64, s: f64| c_in * c_out * s + k * c_out * c_out + 4.0 * c_out;
        let widths = |channels: &[usize]| channels.iter().map(|&c| c as f64).collect::<Vec<f64>>();
        let g_channels = widths(&model.channels);
        let d_channels = widths(&model.critic_channels);
        let c0 = model.latent_channels as f64;
        let c_out = model.out_channels as f64;
        let s_g = spatial(model.variant.spatial_kind());
        let s_d = spatial(Some(model.critic_conv));
        let mut g = 0.0;
        let mut previous = c0;
        for &c in &g_channels {
            g += block_params(previous, c, s_g);
            previous = c;
        }
        // The output layer; Temp-Conv's emits every joint's coordinates as channels.
        g += block_params(previous, c_out * if s_g == 1.0 { v } else { 1.0 }, s_g);
        let mut d = 0.0;
        let mut previous = c_out;
        for &c in &d_channels {
            d += block_params(previous, c, s_d);
            previous = c;
        }
        // H ends in a latent head of C0 channels; D in a scalar one.
        let h = d + previous * c0 * k;
        let parameters = 4.0 * 5.0 * (g + d + h);
        let seq_len = config.data.seq_len as f64;
        let batch = config.training.batch_size.max(config.training.diagnostics_batch) as f64;
        let frames = seq_len + 2.0 * (config.training.edge_margin as f64) * model.temporal_factor() as f64;
        let n_blocks = g_channels.len();
        let per_block = |channels: &[f64], reverse: bool| -> f64 {
            channels
                .iter()
                .enumerate()
                .map(|(i, &c)| {
                    // Generator block i works at T / 2^(B - 1 - i); the critic's blocks mirror it.
                    let level = if reverse { i } else { n_blocks - 1 - i };
                    c * (frames / f64::powi(2.0, level as i32) + k)
                })
                .sum()
        };
        let g_act = per_block(&g_channels, false) + c_out * frames;
        let d_act = per_block(&d_channels, true) + c_out * frames;
        let activations = 4.0 * 8.0 * batch * v * (g_act + 4.0 * d_act);
        let data = match config.data.source.synthetic_clip_count() {
            Some(n_clips) => 2.0 * 4.0 * n_clips as f64 * 3.0 * seq_len * 25.0,
            None => 0.0,
        };
        MemoryEstimate { parameters, activations, data }
    }

    /// The total in bytes.
    pub fn total(&self) -> f64 {
        self.parameters + self.activations + self.data
    }

    /// The field that drives the largest part of the estimate, with its value: of each part's fields,
    /// the one furthest above the paper's value.
    fn blame(&self, config: &TrainConfig, model: &ModelConfig) -> (&'static str, String) {
        // A field with its ratio to the paper's value and the hint that names its value.
        let count = |field: &'static str, value: usize, paper: f64| {
            (field, value as f64 / paper, format!("now {value}"))
        };
        let widest = |field: &'static str, blocks: &[usize]| {
            let widest = blocks.iter().copied().max().unwrap_or(0);
            (field, widest as f64 / 512.0, format!("widest block {widest}"))
        };
        let channels = [
            widest("model.channels", &model.channels),
            widest("model.critic_channels", &model.critic_channels),
        ];
        let kernel = count("model.temporal_kernel", model.temporal_kernel, 9.0);
        let candidates: Vec<(&'static str, f64, String)> = if self.parameters
            >= self.activations.max(self.data)
        {
            let latent = count("model.latent_channels", model.latent_channels, 1024.0);
            channels.into_iter().chain([latent, kernel]).collect()
        } else if self.activations >= self.data {
            [
                count("data.seq_len", config.data.seq_len, 64.0),
                count("training.batch_size", config.training.batch_size, 64.0),
                count("training.diagnostics_batch", config.training.diagnostics_batch, 64.0),
            ]
            .into_iter()
            .chain(channels)
            .chain([kernel])
            .collect()
        } else {
            let n_clips = config.data.source.synthetic_clip_count().unwrap_or(0);
            vec![count("data.n_clips", n_clips, 40_000.0), count("data.seq_len", config.data.seq_len, 300.0)]
        };
        let (field, _, hint) = candidates
            .into_iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("every part has candidate fields");
        (field, hint)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The longest token between backticks or double quotes in `message`, in characters.
    fn longest_quoted(message: &str) -> usize {
        ['`', '"']
            .iter()
            .flat_map(|&q| message.split(q).skip(1).step_by(2).map(|t| t.chars().count()))
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn parse_errors_quote_no_long_token() {
        // Found by `cargo xtask fuzz --target config`: serde quoted these whole (100,000 characters,
        // and the 309 digits of 1e308 in an integer field).
        for (from, to) in [
            ("n_critic = 5", format!("{} = 5", "k".repeat(100_000))),
            ("n_critic = 5", format!("n_critic = \"{}\"", "x".repeat(10_000))),
            ("n_critic = 5", format!("n_critic = '{}'", "é".repeat(1000))),
            ("n_critic = 5", "n_critic = 1e308".to_string()),
            ("n_critic = 5", "n_critic = -1e308".to_string()),
        ] {
            let text = EXAMPLE_CONFIG.replace(from, &to);
            let message = TrainConfig::from_toml_str(&text, Path::new("bad.toml")).unwrap_err().to_string();
            assert!(!message.contains('\n') && message.len() < 1000, "{message}");
            assert!(longest_quoted(&message) <= 100, "{message}");
            assert!(message.split(' ').all(|w| w.chars().count() <= 100), "{message}");
            assert!(message.starts_with("bad.toml: cannot parse the TOML configuration: line "), "{message}");
        }
    }

    #[test]
    fn names_from_the_file_are_quoted_short() {
        // Found by `cargo xtask fuzz --target config`: an unknown preset of 100,000 characters was
        // quoted whole.
        for (from, to) in [
            ("preset = \"tiny\"", format!("preset = \"{}\"", "é".repeat(100_000))),
            ("name = \"tiny-synthetic\"", format!("name = \"{}/\"", "x".repeat(10_000))),
            ("name = \"tiny-synthetic\"", format!("name = \"{}\"", "x".repeat(256))),
        ] {
            let text = EXAMPLE_CONFIG.replace(from, &to);
            let message = TrainConfig::from_toml_str(&text, Path::new("bad.toml")).unwrap_err().to_string();
            assert!(!message.contains('\n') && message.len() < 400, "{message}");
            assert!(longest_quoted(&message) <= 100, "{message}");
        }
        // Found by the same campaign: values printed with every digit (`got -1000...` of 309).
        let text = EXAMPLE_CONFIG.replace("preset = \"tiny\"", "preset = \"tiny\"\nleaky_slope = -1e308");
        let message = TrainConfig::from_toml_str(&text, Path::new("bad.toml")).unwrap_err().to_string();
        assert!(message.ends_with("must be in [0, 1), got -1e308"), "{message}");
        let ok =
            EXAMPLE_CONFIG.replace("name = \"tiny-synthetic\"", &format!("name = \"{}\"", "x".repeat(255)));
        TrainConfig::from_toml_str(&ok, Path::new("ok.toml")).unwrap();
    }

    #[test]
    fn a_file_that_is_not_utf8_names_the_line_and_byte() {
        let mut bytes = EXAMPLE_CONFIG.as_bytes().to_vec();
        bytes[3] = 0xff;
        let message = TrainConfig::from_toml_bytes(&bytes, Path::new("bad.toml")).unwrap_err().to_string();
        assert_eq!(
            message,
            "bad.toml: cannot parse the TOML configuration: line 1: byte 3 is not UTF-8 (the file must be UTF-8 text)"
        );
    }
}
