//! The TOML configuration of a baseline run ([`BaselineConfig`]): the shared `[run]`, `[skeleton]` and
//! `[data]` sections of CSGN's configuration, a `[model]` table tagged by `kind` with the network sizes
//! and the model's own recipe, and a `[training]` table with the schedule. Presets `paper`, `small`
//! and `tiny` follow `docs/baselines.md` (the four papers and their public code).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::baselines::BaselineKind;
use crate::config::{DataSection, RunSection, SkeletonSection};
use crate::data::DataSource;
use crate::error::{Result, TrainError};

/// The preset names every baseline offers.
pub const PRESETS: [&str; 3] = ["paper", "small", "tiny"];

/// ERD (Fragkiadaki et al. 2015): sizes and recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErdSpec {
    /// Encoder widths: FC + ReLU, then FC (linear); paper `[500, 500]`.
    pub encoder: Vec<usize>,
    /// Units of each of the two LSTM layers; paper 1000.
    pub lstm_units: usize,
    /// Decoder hidden widths (FC + ReLU each), before the linear output; paper `[500, 100]`.
    pub decoder: Vec<usize>,
    /// LSTM weights are uniform in `+-lstm_init` with zero biases; paper 0.05.
    pub lstm_init: f64,
    /// SGD learning rate; paper 1e-3.
    pub lr: f64,
    /// SGD momentum; paper 0.99.
    pub momentum: f64,
    /// Fractions of `training.steps` at which the learning rate is multiplied by `lr_decay`.
    pub lr_decay_at: Vec<f64>,
    /// Learning-rate decay factor; paper 0.1.
    pub lr_decay: f64,
    /// Gradient-norm clipping threshold; paper 25.
    pub clip_norm: f64,
    /// Truncated backpropagation: the recurrent state is detached every this many steps; paper 100.
    pub tbptt: usize,
    /// Noise injection schedule `[fraction of steps, std]`: from that fraction on, inputs get Gaussian
    /// noise of that standard deviation, in units of the data's mean per-dimension standard deviation
    /// (ERD normalises its inputs to unit variance).
    pub noise_schedule: Vec<(f64, f64)>,
    /// Probability that a time step of a training window gets noise; paper 0.5 (a random half).
    pub noise_probability: f64,
}

/// acLSTM (Zhou, Li et al. 2018): sizes and recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcLstmSpec {
    /// Stacked LSTM layers; paper 3.
    pub layers: usize,
    /// Units per layer; paper 1024.
    pub lstm_units: usize,
    /// Ground-truth frames per auto-conditioning block; paper 5.
    pub ground_truth_len: usize,
    /// Self-fed frames per auto-conditioning block; paper 5.
    pub condition_len: usize,
    /// Adam learning rate; paper 1e-4.
    pub lr: f64,
    /// Adam betas.
    pub betas: (f64, f64),
}

/// How the WGAN-GP penalty measures the critic's input gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PenaltyMode {
    /// One interpolation weight per clip, gradient norm over the whole clip (Gulrajani et al.).
    PerSample,
    /// HP-GAN's original: one interpolation weight for the whole batch, gradient norm per frame.
    PerFrame,
}

/// HP-GAN (Barsoum et al. 2018): sizes and recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HpGanSpec {
    /// Per-frame input embedding width; paper 128.
    pub embedding: usize,
    /// GRU units of the encoder and the decoder layers; paper 1024.
    pub gru_units: usize,
    /// GRU layers of the encoder and of the decoder; paper 2.
    pub gru_layers: usize,
    /// Noise dimension; paper 128.
    pub noise_dim: usize,
    /// The noise is uniform in `+-noise_range`; paper 0.1.
    pub noise_range: f64,
    /// Predicted frames per window; paper 20 (the seed is `training.seed_len` = 10 frames).
    pub pred_len: usize,
    /// Critic per-frame embedding width; paper 128.
    pub critic_embedding: usize,
    /// Critic hidden widths (FC + ReLU each), then FC 1; paper `[512, 512, 512]`.
    pub critic_hidden: Vec<usize>,
    /// Critic updates per minibatch; paper 9.
    pub n_critic: usize,
    /// Generator updates per minibatch; paper 2.
    pub n_generator: usize,
    /// Adam learning rate of the generator; paper 5e-5.
    pub lr_generator: f64,
    /// Adam learning rate of the critic; paper 5e-5.
    pub lr_critic: f64,
    /// Adam betas.
    pub betas: (f64, f64),
    /// Gradient-penalty weight; paper 10.
    pub gp_weight: f64,
    /// Per-sample (default) or the original per-frame penalty.
    pub penalty: PenaltyMode,
    /// L2 weight decay of the critic; paper 0.001.
    pub critic_weight_decay: f64,
    /// Weight of the consistency loss; paper 0.001.
    pub consistency_weight: f64,
    /// Floor of the consistency loss; paper 1e-4.
    pub consistency_floor: f64,
    /// Weight of the bone-length loss; paper 0.01.
    pub bone_weight: f64,
}

/// Two-Stage GAN (Cai et al. 2018), stage 1: sizes and recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwoStageSpec {
    /// Pose latent dimension (uniform in `[-1, 1]`); 12.
    pub pose_noise_dim: usize,
    /// Pose generator hidden width (FC + batch norm + ReLU); 1024.
    pub pose_hidden: usize,
    /// Pose critic hidden width (FC + ReLU); 1024.
    pub pose_critic_hidden: usize,
    /// Units of the latent-shift LSTM; 256.
    pub seq_units: usize,
    /// Per-step Gaussian noise dimension of the latent-shift LSTM; 64.
    pub seq_noise_dim: usize,
    /// Units of each direction of the sequence critic's bidirectional LSTM; 256.
    pub critic_units: usize,
    /// Hidden width of the sequence critic's FC layer; 1024.
    pub critic_hidden: usize,
    /// Critic updates per generator update (both stages); 5.
    pub n_critic: usize,
    /// Adam learning rate (both stages); 1e-3.
    pub lr: f64,
    /// Adam betas; (0.5, 0.9).
    pub betas: (f64, f64),
    /// Gradient-penalty weight; 10.
    pub gp_weight: f64,
    /// Fraction of `training.steps` spent on the pose GAN; the rest trains the sequence GAN.
    pub pose_fraction: f64,
}

/// `[model]`: which baseline, its sizes and its recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind")]
pub enum ModelSpec {
    /// ERD.
    #[serde(rename = "erd")]
    Erd(ErdSpec),
    /// acLSTM.
    #[serde(rename = "aclstm")]
    AcLstm(AcLstmSpec),
    /// HP-GAN.
    #[serde(rename = "hpgan")]
    HpGan(HpGanSpec),
    /// Two-Stage GAN.
    #[serde(rename = "two-stage")]
    TwoStage(TwoStageSpec),
}

impl ModelSpec {
    /// Which baseline this is.
    pub fn kind(&self) -> BaselineKind {
        match self {
            ModelSpec::Erd(_) => BaselineKind::Erd,
            ModelSpec::AcLstm(_) => BaselineKind::AcLstm,
            ModelSpec::HpGan(_) => BaselineKind::HpGan,
            ModelSpec::TwoStage(_) => BaselineKind::TwoStage,
        }
    }
}

/// `[training]`: the schedule shared by every baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineTraining {
    /// Optimisation steps (one step is one minibatch; see each model's recipe).
    pub steps: u64,
    /// Clips per batch.
    pub batch_size: usize,
    /// Seed frames given to the model at generation (HP-GAN's input length); 10.
    pub seed_len: usize,
    /// Steps between checkpoints.
    pub checkpoint_every: u64,
    /// Checkpoints kept (the oldest are deleted).
    pub keep_checkpoints: usize,
}

/// The whole configuration of a baseline run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineConfig {
    /// `[run]`: name, folder, master seed.
    pub run: RunSection,
    /// `[skeleton]`: the skeleton (its edges give HP-GAN's bone loss).
    pub skeleton: SkeletonSection,
    /// `[data]`: the training clips; `seq_len` is the training window.
    pub data: DataSection,
    /// `[model]`: the baseline, its sizes and its recipe.
    pub model: ModelSpec,
    /// `[training]`: the schedule.
    pub training: BaselineTraining,
}

fn erd_spec(preset: &str) -> ErdSpec {
    let (encoder, lstm_units, decoder) = match preset {
        "paper" => (vec![500, 500], 1000, vec![500, 100]),
        "small" => (vec![128, 128], 256, vec![128, 32]),
        _ => (vec![32, 32], 48, vec![32, 16]),
    };
    ErdSpec {
        encoder,
        lstm_units,
        decoder,
        lstm_init: 0.05,
        lr: 1e-3,
        momentum: 0.99,
        lr_decay_at: vec![0.1, 0.3],
        lr_decay: 0.1,
        clip_norm: 25.0,
        tbptt: 100,
        noise_schedule: vec![
            (0.017, 0.01),
            (0.033, 0.05),
            (0.067, 0.1),
            (0.087, 0.2),
            (0.13, 0.3),
            (0.17, 0.5),
            (0.22, 0.7),
        ],
        noise_probability: 0.5,
    }
}

fn aclstm_spec(preset: &str) -> AcLstmSpec {
    let (lstm_units, lr) = match preset {
        "paper" => (1024, 1e-4),
        "small" => (256, 1e-4),
        _ => (48, 1e-3),
    };
    AcLstmSpec { layers: 3, lstm_units, ground_truth_len: 5, condition_len: 5, lr, betas: (0.9, 0.999) }
}

fn hpgan_spec(preset: &str) -> HpGanSpec {
    let paper = preset == "paper";
    let (embedding, gru_units, noise_dim, critic_embedding, critic_hidden) = match preset {
        "paper" => (128, 1024, 128, 128, vec![512, 512, 512]),
        "small" => (64, 256, 64, 64, vec![256, 256, 256]),
        _ => (16, 32, 16, 16, vec![32, 32, 32]),
    };
    HpGanSpec {
        embedding,
        gru_units,
        gru_layers: 2,
        noise_dim,
        noise_range: 0.1,
        pred_len: 20,
        critic_embedding,
        critic_hidden,
        n_critic: if paper { 9 } else { 5 },
        n_generator: if paper { 2 } else { 1 },
        lr_generator: if paper { 5e-5 } else { 2e-4 },
        lr_critic: if paper { 5e-5 } else { 2e-4 },
        betas: (0.5, 0.999),
        gp_weight: 10.0,
        penalty: PenaltyMode::PerSample,
        critic_weight_decay: 0.001,
        consistency_weight: 0.001,
        consistency_floor: 1e-4,
        bone_weight: 0.01,
    }
}

fn two_stage_spec(preset: &str) -> TwoStageSpec {
    let (pose_hidden, seq_units, seq_noise_dim, critic_units, critic_hidden) = match preset {
        "paper" => (1024, 256, 64, 256, 1024),
        "small" => (256, 128, 32, 64, 256),
        _ => (32, 16, 8, 16, 32),
    };
    TwoStageSpec {
        pose_noise_dim: 12,
        pose_hidden,
        pose_critic_hidden: pose_hidden,
        seq_units,
        seq_noise_dim,
        critic_units,
        critic_hidden,
        n_critic: 5,
        lr: 1e-3,
        betas: (0.5, 0.9),
        gp_weight: 10.0,
        pose_fraction: 0.5,
    }
}

/// The training window of each baseline at each preset.
fn preset_seq_len(kind: BaselineKind, preset: &str) -> usize {
    match (kind, preset) {
        (BaselineKind::Erd, "paper") => 150,
        (BaselineKind::AcLstm, "paper") => 100,
        (BaselineKind::Erd | BaselineKind::AcLstm, "small") => 64,
        (BaselineKind::Erd | BaselineKind::AcLstm, _) => 32,
        (BaselineKind::HpGan, _) => 30,
        (BaselineKind::TwoStage, "paper") => 50,
        // Small and tiny: the evaluation snippet length (32 frames), the one length Two-Stage produces
        // and the Short protocol scores.
        (BaselineKind::TwoStage, _) => 32,
    }
}

fn positive_finite(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrainError::config(field, format!("must be finite and positive, got {value:?}")))
    }
}

fn non_negative_finite(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(TrainError::config(field, format!("must be finite and >= 0, got {value:?}")))
    }
}

fn at_least(field: &str, value: usize, min: usize) -> Result<()> {
    if value >= min {
        Ok(())
    } else {
        Err(TrainError::config(field, format!("must be at least {min}, got {value}")))
    }
}

fn betas_ok(field: &str, betas: (f64, f64)) -> Result<()> {
    let ok = |b: f64| (0.0..1.0).contains(&b);
    if ok(betas.0) && ok(betas.1) {
        Ok(())
    } else {
        Err(TrainError::config(field, format!("both must be in [0, 1), got {betas:?}")))
    }
}

fn widths(field: &str, values: &[usize], len: usize) -> Result<()> {
    if values.len() != len || values.contains(&0) {
        return Err(TrainError::config(field, format!("must list {len} positive widths, got {values:?}")));
    }
    Ok(())
}

impl BaselineConfig {
    /// The `preset` (`paper`, `small` or `tiny`) of `kind` on `data` and `skeleton`, with the run
    /// folder `run_dir_parent/name` and master `seed`. Schedules: 1000 steps (change with
    /// [`BaselineConfig::set_steps`]), batch 100 (ERD), 32 (acLSTM) or 16 (HP-GAN, Two-Stage) at paper
    /// size, 32 / 16 at small size and 8 at tiny size.
    pub fn preset(
        kind: BaselineKind,
        preset: &str,
        data: DataSource,
        skeleton: SkeletonSection,
        run_dir_parent: PathBuf,
        name: String,
        seed: u64,
    ) -> Result<BaselineConfig> {
        if !PRESETS.contains(&preset) {
            return Err(TrainError::config(
                "preset",
                format!(
                    "unknown preset `{}`; choose one of {}",
                    csgn_data::error::excerpt(preset),
                    PRESETS.join(", ")
                ),
            ));
        }
        let model = match kind {
            BaselineKind::Erd => ModelSpec::Erd(erd_spec(preset)),
            BaselineKind::AcLstm => ModelSpec::AcLstm(aclstm_spec(preset)),
            BaselineKind::HpGan => ModelSpec::HpGan(hpgan_spec(preset)),
            BaselineKind::TwoStage => ModelSpec::TwoStage(two_stage_spec(preset)),
        };
        let batch_size = match (kind, preset) {
            (_, "tiny") => 8,
            (BaselineKind::Erd, "paper") => 100,
            (BaselineKind::Erd | BaselineKind::AcLstm, _) => 32,
            _ => 16,
        };
        let config = BaselineConfig {
            run: RunSection { name, out_dir: run_dir_parent, seed },
            skeleton,
            data: DataSection { source: data, seq_len: preset_seq_len(kind, preset) },
            model,
            training: BaselineTraining {
                steps: 1000,
                batch_size,
                seed_len: 10,
                checkpoint_every: 100,
                keep_checkpoints: 3,
            },
        };
        config.validate()?;
        Ok(config)
    }

    /// Sets the number of training steps (schedules are fractions of it, so set it before training).
    pub fn set_steps(&mut self, steps: usize) {
        self.training.steps = steps as u64;
    }

    /// Which baseline.
    pub fn kind(&self) -> BaselineKind {
        self.model.kind()
    }

    /// The small preset of `kind` on 512 clean synthetic NTU-25 clips, as a commented TOML text (what
    /// `csgn train --model KIND --print-example-config` prints).
    pub fn example(kind: BaselineKind, preset: &str) -> Result<String> {
        let config = BaselineConfig::preset(
            kind,
            preset,
            DataSource::Synthetic { n_clips: 512, seed: 7, noise: false },
            SkeletonSection { name: "ntu25".into() },
            PathBuf::from("runs"),
            format!("{kind}-{preset}"),
            1,
        )?;
        Ok(format!(
            "# csgn baseline configuration: {kind}, preset `{preset}` (sizes from docs/baselines.md).\n\
             # Train with `csgn train --model {kind} --config FILE`. [run], [skeleton] and [data] are as in\n\
             # CSGN's configuration (data.seq_len is the training window); [model] holds the sizes and the\n\
             # model's own recipe; schedule fractions are fractions of training.steps.\n\n{}",
            config.to_toml_string()
        ))
    }

    /// Parses and validates TOML text; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<BaselineConfig> {
        let config: BaselineConfig = toml::from_str(text).map_err(|e| TrainError::ConfigParse {
            path: origin.to_path_buf(),
            message: crate::config::toml_message(text, &e),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Parses and validates the bytes of a configuration file (UTF-8 TOML); `origin` names the file
    /// in errors.
    pub fn from_toml_bytes(bytes: &[u8], origin: &Path) -> Result<BaselineConfig> {
        BaselineConfig::from_toml_str(crate::config::utf8_config(bytes, origin)?, origin)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<BaselineConfig> {
        let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, "read the configuration", &e))?;
        BaselineConfig::from_toml_bytes(&bytes, path)
    }

    /// The configuration as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a baseline configuration serialises")
    }

    /// The run folder `out_dir/name`.
    pub fn run_dir(&self) -> PathBuf {
        self.run.out_dir.join(&self.run.name)
    }

    /// The window length the trainer cuts from the data: `data.seq_len`.
    pub fn seq_len(&self) -> usize {
        self.data.seq_len
    }

    /// Checks every field and the consistency between them; errors name the field.
    pub fn validate(&self) -> Result<()> {
        crate::config::check_run_name(&self.run.name)?;
        if self.data.source.synthetic_clip_count() == Some(0) {
            return Err(TrainError::config("data.n_clips", "must be at least 1"));
        }
        let t = &self.training;
        if t.steps == 0 {
            return Err(TrainError::config(
                "training.steps",
                "must be at least 1 (optimisation steps to train)",
            ));
        }
        at_least("training.batch_size", t.batch_size, 2)?;
        at_least("training.seed_len", t.seed_len, 1)?;
        if t.checkpoint_every == 0 {
            return Err(TrainError::config("training.checkpoint_every", "must be at least 1"));
        }
        at_least("training.keep_checkpoints", t.keep_checkpoints, 1)?;
        let seq_len = self.data.seq_len;
        match &self.model {
            ModelSpec::Erd(m) => {
                widths("model.encoder", &m.encoder, 2)?;
                widths("model.decoder", &m.decoder, 2)?;
                at_least("model.lstm_units", m.lstm_units, 1)?;
                positive_finite("model.lstm_init", m.lstm_init)?;
                positive_finite("model.lr", m.lr)?;
                if !(0.0..1.0).contains(&m.momentum) {
                    return Err(TrainError::config("model.momentum", "must be in [0, 1)"));
                }
                positive_finite("model.lr_decay", m.lr_decay)?;
                positive_finite("model.clip_norm", m.clip_norm)?;
                at_least("model.tbptt", m.tbptt, 1)?;
                for &(fraction, std) in &m.noise_schedule {
                    if !(0.0..=1.0).contains(&fraction) || !std.is_finite() || std < 0.0 {
                        return Err(TrainError::config(
                            "model.noise_schedule",
                            format!("entries are [fraction in 0..1, std >= 0], got [{fraction:?}, {std:?}]"),
                        ));
                    }
                }
                if !(0.0..=1.0).contains(&m.noise_probability) {
                    return Err(TrainError::config("model.noise_probability", "must be in [0, 1]"));
                }
                at_least("data.seq_len", seq_len, 2)?;
            }
            ModelSpec::AcLstm(m) => {
                at_least("model.layers", m.layers, 1)?;
                at_least("model.lstm_units", m.lstm_units, 1)?;
                at_least("model.ground_truth_len", m.ground_truth_len, 1)?;
                positive_finite("model.lr", m.lr)?;
                betas_ok("model.betas", m.betas)?;
                at_least("data.seq_len", seq_len, 2)?;
            }
            ModelSpec::HpGan(m) => {
                for (field, value) in [
                    ("model.embedding", m.embedding),
                    ("model.gru_units", m.gru_units),
                    ("model.gru_layers", m.gru_layers),
                    ("model.noise_dim", m.noise_dim),
                    ("model.pred_len", m.pred_len),
                    ("model.critic_embedding", m.critic_embedding),
                    ("model.n_critic", m.n_critic),
                    ("model.n_generator", m.n_generator),
                ] {
                    at_least(field, value, 1)?;
                }
                if m.critic_hidden.is_empty() || m.critic_hidden.contains(&0) {
                    return Err(TrainError::config("model.critic_hidden", "must list positive widths"));
                }
                positive_finite("model.noise_range", m.noise_range)?;
                positive_finite("model.lr_generator", m.lr_generator)?;
                positive_finite("model.lr_critic", m.lr_critic)?;
                betas_ok("model.betas", m.betas)?;
                for (field, value) in [
                    ("model.gp_weight", m.gp_weight),
                    ("model.critic_weight_decay", m.critic_weight_decay),
                    ("model.consistency_weight", m.consistency_weight),
                    ("model.consistency_floor", m.consistency_floor),
                    ("model.bone_weight", m.bone_weight),
                ] {
                    non_negative_finite(field, value)?;
                }
                if seq_len != t.seed_len + m.pred_len {
                    return Err(TrainError::config(
                        "data.seq_len",
                        format!(
                            "HP-GAN trains on windows of training.seed_len + model.pred_len = {} frames, got {seq_len}",
                            t.seed_len + m.pred_len
                        ),
                    ));
                }
            }
            ModelSpec::TwoStage(m) => {
                for (field, value) in [
                    ("model.pose_noise_dim", m.pose_noise_dim),
                    ("model.pose_hidden", m.pose_hidden),
                    ("model.pose_critic_hidden", m.pose_critic_hidden),
                    ("model.seq_units", m.seq_units),
                    ("model.seq_noise_dim", m.seq_noise_dim),
                    ("model.critic_units", m.critic_units),
                    ("model.critic_hidden", m.critic_hidden),
                    ("model.n_critic", m.n_critic),
                ] {
                    at_least(field, value, 1)?;
                }
                positive_finite("model.lr", m.lr)?;
                betas_ok("model.betas", m.betas)?;
                non_negative_finite("model.gp_weight", m.gp_weight)?;
                if !(0.0..=1.0).contains(&m.pose_fraction) {
                    return Err(TrainError::config("model.pose_fraction", "must be in [0, 1]"));
                }
                at_least("data.seq_len", seq_len, 2)?;
            }
        }
        Ok(())
    }
}
