//! WGAN-GP training of G and D with the inverse mapping H (paper sections 3.3, 4 and 6), with atomic
//! checkpoints, exact resume, JSON-lines logs and sample diagnostics.
//!
//! One training step is `n_critic` critic updates, one generator update and (with
//! `inverse = "joint"`) one update of H:
//!
//! - critic: `L_D = mean D(G(z)) - mean D(x) + lambda mean_i (|grad_x D(x_hat_i)| - gamma)^2` with
//!   `x_hat = eps x + (1 - eps) G(z)`, `eps ~ U(0, 1)` per clip (Gulrajani et al. 2017), `lambda = 10`
//!   and `gamma = 0.1` (section 6: "we let the gradient norm regress to 0.1");
//! - generator: `L_G = -mean D(G(z))`, plus the mode-seeking term of `training.mode_seeking`
//!   (`mode_seeking.rs`) and `w_g mean |H(G(z)) - z|` (`training.generator_cycle_weight`) when set;
//! - inverse: `L_H = w_z mean |H(G(z)) - z| + w_x mean |G(H(x)) - x|` (the Cycle-GAN cycle losses of
//!   section 4; only H is updated by it).
//!
//! The latents `z` are drawn from the GP prior of eq. (2) with the spectrum `sigma_c = (c / C0) 100`.
//! The Wasserstein estimate logged is `mean D(x) - mean D(G(z))` averaged over the critic updates.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use csgn_gp::{GpPrior, GpSampler};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::io::NpzBundle;
use csgn_nn::nn::Module;
use csgn_nn::optim::{Adam, AdamConfig, Optimizer};
use csgn_nn::{Communicator, Tensor, no_grad};
use ndarray::{Array2, Array3, Array4, ArrayD, IxDyn};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, NetState};
use crate::config::{InverseSchedule, TrainConfig};
use crate::data::ClipPool;
use crate::diagnostics::{DataReference, SampleDiagnostics};
use crate::error::{Result, TrainError};
use crate::mode_seeking::mode_seeking_loss;
use crate::model::{Encoder, EncoderHead, Generator, ModelConfig, OutputHead};
use crate::parallel::DataParallel;
use crate::penalty::critic_objective;
use crate::run_folder::{
    ResumeReport, append_line, clear_run_without_checkpoint, commit_checkpoint, create_run_folder, files,
    load_newest_intact, remove_stale_temporaries, resume_pool, run_config, truncate_log, unix_now_s,
    write_json,
};

/// What one training step measured (a line of `log.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepLog {
    /// The step (1-based: the number of generator updates done).
    pub step: u64,
    /// Critic loss `L_D`, mean over the critic updates.
    pub critic_loss: f64,
    /// Wasserstein estimate `mean D(x) - mean D(G(z))`, mean over the critic updates.
    pub wasserstein: f64,
    /// Gradient penalty (weighted), mean over the critic updates.
    pub gradient_penalty: f64,
    /// Mean input-gradient norm of the critic at the interpolates.
    pub grad_norm: f64,
    /// Generator loss `L_G`.
    pub generator_loss: f64,
    /// Inverse-mapping cycle loss `L_H` (`null` when H is not trained in this step).
    pub cycle_loss: Option<f64>,
    /// Wall-clock seconds of the step.
    pub step_time_s: f64,
    /// CPU seconds of the step, every thread of the process (`None` where the platform does not
    /// tell; absent in logs written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_time_s: Option<f64>,
    /// An auxiliary-classifier critic's cross-entropy on the real clips, mean over the critic updates
    /// (absent for other critics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_class_loss: Option<f64>,
    /// The auxiliary classifier's cross-entropy on G's clips in G's update (absent for other critics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator_class_loss: Option<f64>,
}

/// Diagnostics of the fixed latent batch at a step (a line of `diagnostics.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticsLog {
    /// The step.
    pub step: u64,
    /// The diagnostics, in normalised units.
    pub diagnostics: SampleDiagnostics,
}

/// Command, seed and versions of a run (`run.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The command line that started (or last resumed) the run.
    pub command: Vec<String>,
    /// The master seed.
    pub seed: u64,
    /// Version of csgn-train.
    pub csgn_version: String,
    /// Rust version the crate requires.
    pub rust_version: String,
    /// Seconds since the Unix epoch when the run started.
    pub started_unix_s: u64,
}

/// A training run: the networks, their optimizers, the data and the random generator.
pub struct Trainer {
    config: TrainConfig,
    model: ModelConfig,
    run_dir: Option<PathBuf>,
    skeleton: Skeleton,
    pyramid: GraphPyramid,
    pool: ClipPool,
    /// The names of a conditional model's labels: the data's action classes, or `code-1` to
    /// `code-K` for an InfoGAN code; empty for an unconditional model.
    class_names: Vec<String>,
    reference: DataReference,
    generator: Generator,
    /// The exponential moving average of G's weights (`training.generator_ema > 0`).
    generator_ema: Option<Generator>,
    critic: Encoder,
    inverse: Encoder,
    opt_g: Adam<f32>,
    opt_d: Adam<f32>,
    opt_h: Adam<f32>,
    sampler: GpSampler,
    rng: ChaCha8Rng,
    step: u64,
    inverse_step: u64,
    last_checkpoint: Option<PathBuf>,
    resume_report: Option<ResumeReport>,
    /// The factor of the critic's velocity channels (`training.critic_velocities`): the training
    /// clips' position spread over their velocity spread; 1 without velocity channels.
    velocity_scale: f32,
    /// The ranks of a data-parallel run ([`crate::parallel`]); `None` on one process.
    parallel: Option<DataParallel>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("run_dir", &self.run_dir)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

/// The standard deviation of the values of `clips` `(N, C, T, V)` over that of their frame-to-frame
/// differences: the factor that gives the critic's velocity channels the positions' spread.
fn position_over_velocity_spread(clips: ndarray::ArrayView4<'_, f32>) -> Result<f32> {
    let std = |values: &mut dyn Iterator<Item = f64>| {
        let (mut n, mut sum, mut sum_sq) = (0.0f64, 0.0f64, 0.0f64);
        for v in values {
            n += 1.0;
            sum += v;
            sum_sq += v * v;
        }
        let mean = sum / n.max(1.0);
        (sum_sq / n.max(1.0) - mean * mean).max(0.0).sqrt()
    };
    let n_frames = clips.shape()[2];
    let positions = std(&mut clips.iter().map(|&v| f64::from(v)));
    let later = clips.slice(ndarray::s![.., .., 1.., ..]);
    let earlier = clips.slice(ndarray::s![.., .., ..n_frames.saturating_sub(1), ..]);
    let velocities = std(&mut later.iter().zip(earlier.iter()).map(|(&a, &b)| f64::from(a - b)));
    if n_frames < 2 || velocities.is_nan() || velocities <= 0.0 {
        return Err(TrainError::BadData {
            op: "training.critic_velocities",
            message:
                "the training clips do not move (no frame-to-frame change), so there is no velocity to scale"
                    .into(),
        });
    }
    Ok((positions / velocities) as f32)
}

/// Copies every parameter and buffer of `from` into `to` (same architecture).
fn copy_weights(to: &Generator, from: &Generator) {
    for ((_, target), (_, source)) in to.parameters().iter().zip(from.parameters()) {
        target.set(source.tensor().to_array());
    }
    for ((_, target), (_, source)) in to.buffers().iter().zip(from.buffers()) {
        target.set(source.get());
    }
}

/// The moving average's decay after generator step `step`: `min(decay, step / (step + 2))`, so that
/// early on the average spans about the latest half of training instead of remembering the
/// initialisation (measured: with a plain 0.99 the average still lost to the untrained generator after
/// 100 tiny steps).
fn ema_decay(decay: f64, step: u64) -> f32 {
    decay.min(step as f64 / (step as f64 + 2.0)) as f32
}

/// One step of the moving average `theta_ema <- d theta_ema + (1 - d) theta` over G's parameters; the
/// batch-norm running statistics are copied, since they already are moving averages.
fn update_moving_average(ema: &Generator, generator: &Generator, decay: f32) {
    for ((_, average), (_, live)) in ema.parameters().iter().zip(generator.parameters()) {
        let mut value = average.tensor().to_array();
        let live = live.tensor().to_array();
        value.zip_mut_with(&live, |a, &x| *a = decay * *a + (1.0 - decay) * x);
        average.set(value);
    }
    for ((_, target), (_, source)) in ema.buffers().iter().zip(generator.buffers()) {
        target.set(source.get());
    }
}

/// Gives a generator with a kinematic head ([`crate::model::OutputHead::is_kinematic`]) the mean bone
/// lengths of `clips` `(N, C, T, V)` (network units), and under
/// [`crate::model::OutputHead::RestBones`] their mean bone directions; does nothing for the coordinate
/// head.
pub fn set_data_bone_lengths(generator: &Generator, clips: ndarray::ArrayView4<'_, f32>) {
    let Some(parents) = generator.bone_parents() else { return };
    let bones: Vec<(usize, usize)> =
        parents.iter().enumerate().filter_map(|(j, p)| p.map(|p| (p, j))).collect();
    let means = crate::diagnostics::bone_mean_lengths(clips, &bones);
    let mut lengths = vec![0.0f32; parents.len()];
    for (&(_, joint), &mean) in bones.iter().zip(&means) {
        lengths[joint] = mean as f32;
    }
    generator.set_bone_lengths(&lengths);
    if generator.config().output == OutputHead::RestBones {
        let mut directions = vec![[0.0f32; 3]; parents.len()];
        for (&(_, joint), mean) in bones.iter().zip(crate::diagnostics::bone_mean_directions(clips, &bones)) {
            directions[joint] = mean.map(|v| v as f32);
        }
        generator.set_bone_rest_directions(&directions);
    }
}

/// The seed of one of the independent random streams derived from the master seed.
pub(crate) fn stream_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn adam(module: &dyn Module<f32>, config: &TrainConfig, lr: f64) -> Adam<f32> {
    let t = &config.training;
    Adam::new(module.parameters(), AdamConfig { lr, betas: t.betas, ..AdamConfig::default() })
}

pub(crate) fn finite(step: u64, loss: &'static str, value: f64, last: &Option<PathBuf>) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(TrainError::NonFiniteLoss {
            step,
            loss,
            value,
            last_good: last
                .as_ref()
                .map_or_else(|| "not written yet".to_string(), |p| p.display().to_string()),
            advice: "Lower the learning rate and train again.".to_string(),
        })
    }
}

/// Gives a [`TrainError::NonFiniteLoss`] advice that works for the run folder `run_dir` (whose
/// configuration file is `config_name`, with the learning rate `lr_field`): lower the learning rate
/// there, then `csgn resume`, which
/// continues from the last good checkpoint or, without one, starts again from step 0. Other errors
/// pass unchanged.
pub(crate) fn with_run_advice(
    error: TrainError,
    run_dir: Option<&Path>,
    config_name: &str,
    lr_field: &str,
) -> TrainError {
    match (error, run_dir) {
        (TrainError::NonFiniteLoss { step, loss, value, last_good, .. }, Some(dir)) => {
            let config = dir.join(config_name);
            let from = if last_good == "not written yet" {
                "No checkpoint was written yet; lower the learning rate in {config} ({lr}), then \
                 `csgn resume {dir}` starts the run again from step 0."
            } else {
                "The last good checkpoint is {last}; lower the learning rate in {config} ({lr}), \
                 then `csgn resume {dir}` continues from it."
            };
            let advice = from
                .replace("{config}", &config.display().to_string())
                .replace("{dir}", &dir.display().to_string())
                .replace("{last}", &last_good)
                .replace("{lr}", lr_field);
            TrainError::NonFiniteLoss { step, loss, value, last_good, advice }
        }
        (other, _) => other,
    }
}

pub(crate) fn scalar(t: &Tensor<f32>) -> f64 {
    f64::from(t.item())
}

/// The pool of a conditional model of `classes` classes: its data must have frame labels of as many
/// classes (else a configuration error naming `model.classes`).
fn check_frame_labels(config: &TrainConfig, classes: usize, pool: ClipPool) -> Result<ClipPool> {
    if config.training.pack != 1 {
        return Err(TrainError::config(
            "model.classes",
            "a conditional model needs training.pack = 1 (packed critic inputs would mix labels)",
        ));
    }
    let Some(labels) = pool.labels() else {
        return Err(TrainError::config(
            "model.classes",
            format!(
                "the data source {} has no action labels; conditioning needs the synthetic or \
                 synthetic-long source, or data.labels beside a .npy file",
                config.data.source.key()
            ),
        ));
    };
    if labels.classes.len() != classes {
        return Err(TrainError::config(
            "model.classes",
            format!("the data has {} action classes, the model {classes}", labels.classes.len()),
        ));
    }
    Ok(pool)
}

/// The names of the `k` categories of an InfoGAN code: `code-1` to `code-k`.
pub fn code_names(k: usize) -> Vec<String> {
    (1..=k).map(|i| format!("code-{i}")).collect()
}

/// The labels of a conditional model's diagnostic sequences: sequence `i` of `n` is of class
/// `i mod classes` at each of its `steps` latent steps.
pub fn diagnostic_step_labels(n: usize, steps: usize, classes: usize) -> Array2<usize> {
    Array2::from_shape_fn((n, steps), |(i, _)| i % classes.max(1))
}

/// `G(z)`, or `G(z, y)` for a conditional generator with the latent-step labels `steps` `(B, T0)`,
/// padded by `margin` steps at each end to cover the latent's edge margin.
fn generate_with(
    generator: &Generator,
    z: &Tensor<f32>,
    steps: Option<&Array2<usize>>,
    margin: usize,
    classes: usize,
) -> Tensor<f32> {
    match steps {
        Some(steps) => {
            let padded = pad_step_labels(steps, margin);
            let y = crate::model::one_hot(padded.view(), classes).expect("labels are checked");
            generator.forward_labelled(z, &y)
        }
        None => generator.forward(z),
    }
}

/// Latent-step labels `(B, T0)` with `margin` more steps at each end, repeating the first and last.
fn pad_step_labels(steps: &Array2<usize>, margin: usize) -> Array2<usize> {
    let (b, t) = steps.dim();
    Array2::from_shape_fn((b, t + 2 * margin), |(i, j)| steps[[i, j.saturating_sub(margin).min(t - 1)]])
}

impl Trainer {
    /// A fresh run of `config`, initialised from its seed. With `run_dir = Some(dir)` the run folder
    /// is created (it must not hold a run already) and the configuration, command, normaliser and
    /// data statistics are written into it; with `None` nothing is written (tests, benchmarks).
    pub fn new(config: TrainConfig, run_dir: Option<PathBuf>, command: &[String]) -> Result<Trainer> {
        Trainer::start(config, run_dir, command, false, None)
    }

    /// [`Trainer::new`] as one rank of the data-parallel run over the ranks of `comm`
    /// ([`crate::parallel`]): every rank calls it with the same arguments; rank 0 alone writes the run
    /// folder. A group of one rank is [`Trainer::new`].
    pub fn new_on(
        config: TrainConfig,
        run_dir: Option<PathBuf>,
        command: &[String],
        comm: Communicator,
    ) -> Result<Trainer> {
        Trainer::start(config, run_dir, command, false, DataParallel::new(comm))
    }

    /// [`Trainer::restart`] as one rank of the data-parallel run over the ranks of `comm`.
    pub fn restart_on(
        config: TrainConfig,
        run_dir: PathBuf,
        command: &[String],
        comm: Communicator,
    ) -> Result<Trainer> {
        Trainer::start(config, Some(run_dir), command, true, DataParallel::new(comm))
    }

    /// A fresh run of `config` in `run_dir`, which may already hold a run that never wrote a
    /// checkpoint (stopped by a kill during its first write, or by a NaN at step 1): its
    /// configuration, logs and temporary files are replaced. A folder with a checkpoint is refused;
    /// `csgn resume` continues it.
    pub fn restart(config: TrainConfig, run_dir: PathBuf, command: &[String]) -> Result<Trainer> {
        Trainer::start(config, Some(run_dir), command, true, None)
    }

    fn start(
        config: TrainConfig,
        run_dir: Option<PathBuf>,
        command: &[String],
        restart: bool,
        parallel: Option<DataParallel>,
    ) -> Result<Trainer> {
        let Some(ranks) = parallel else {
            return Trainer::start_here(config, run_dir, command, restart, None);
        };
        // Every rank learns whether any failed, so that none waits for a rank that stopped.
        let started = ranks
            .check_config(&config)
            .and_then(|()| Trainer::start_here(config, run_dir, command, restart, Some(ranks.clone())));
        ranks.agree(started)
    }

    fn start_here(
        config: TrainConfig,
        run_dir: Option<PathBuf>,
        command: &[String],
        restart: bool,
        parallel: Option<DataParallel>,
    ) -> Result<Trainer> {
        config.validate()?;
        preflight(&config)?;
        let writer = parallel.as_ref().is_none_or(DataParallel::is_writer);
        if let (true, true, Some(dir)) = (writer, restart, &run_dir) {
            clear_run_without_checkpoint(dir, &[files::CONFIG])?;
        }
        let pool = ClipPool::load(&config.data.source, config.data.seq_len)?;
        let trainer = Trainer::build(config, run_dir, pool, parallel)?;
        if let Some(dir) = trainer.writes_to() {
            create_run_folder(dir, &[files::CONFIG], files::CONFIG, &trainer.config.to_toml_string())?;
            let info = RunInfo {
                command: command.to_vec(),
                seed: trainer.config.run.seed,
                csgn_version: env!("CARGO_PKG_VERSION").to_string(),
                rust_version: env!("CARGO_PKG_RUST_VERSION").to_string(),
                started_unix_s: unix_now_s(),
            };
            write_json(&dir.join(files::RUN_INFO), &info)?;
            write_json(&dir.join(files::NORMALIZER), &trainer.pool.normalizer())?;
            write_json(&dir.join(files::DATA_REFERENCE), &trainer.reference)?;
        }
        Ok(trainer)
    }

    /// Resumes the run in `run_dir` exactly where it stopped: from its newest checkpoint that loads
    /// (a corrupt newer one is skipped and reported), or from step 0 when it never wrote one (the
    /// same numbers as a fresh start with its seed). Stale temporary files of interrupted writes are
    /// removed first. [`Trainer::resume_report`] says which of these happened.
    pub fn resume(run_dir: &Path) -> Result<Trainer> {
        Trainer::resume_here(run_dir, None)
    }

    /// [`Trainer::resume`] as one rank of the data-parallel run over the ranks of `comm`: rank 0
    /// resumes first (removing temporaries, truncating the logs), then the others load the same
    /// checkpoint without writing. The checkpoint may come from a run on any number of ranks.
    pub fn resume_on(run_dir: &Path, comm: Communicator) -> Result<Trainer> {
        let Some(ranks) = DataParallel::new(comm) else { return Trainer::resume(run_dir) };
        let first =
            if ranks.is_writer() { Some(Trainer::resume_here(run_dir, Some(ranks.clone()))) } else { None };
        let first = ranks.agree(first.transpose())?;
        let trainer = match first {
            Some(trainer) => Ok(trainer),
            None => Trainer::resume_here(run_dir, Some(ranks.clone())),
        };
        let trainer = ranks.agree(trainer)?;
        ranks.check_same_step(trainer.step)?;
        Ok(trainer)
    }

    fn resume_here(run_dir: &Path, parallel: Option<DataParallel>) -> Result<Trainer> {
        let writer = parallel.as_ref().is_none_or(DataParallel::is_writer);
        let config = run_config(run_dir)?;
        if let Some(ranks) = &parallel {
            ranks.check_config(&config)?;
        }
        let removed_temporaries = if writer { remove_stale_temporaries(run_dir)? } else { Vec::new() };
        preflight(&config)?;
        let pool = resume_pool(run_dir, &config.data.source, config.data.seq_len)?;
        let mut trainer = Trainer::build(config, Some(run_dir.to_path_buf()), pool, parallel)?;
        let (checkpoint, skipped) = load_newest_intact(run_dir, |path| trainer.load_checkpoint(path))?;
        if !writer {
            return Ok(trainer);
        }
        if checkpoint.is_none() {
            fs::create_dir_all(run_dir.join(files::CHECKPOINTS))
                .map_err(|e| TrainError::io(run_dir, "create the checkpoints folder", &e))?;
            write_json(&run_dir.join(files::NORMALIZER), &trainer.pool.normalizer())?;
            write_json(&run_dir.join(files::DATA_REFERENCE), &trainer.reference)?;
        }
        truncate_log(&run_dir.join(files::LOG), trainer.step)?;
        truncate_log(&run_dir.join(files::DIAGNOSTICS), trainer.step)?;
        trainer.resume_report = Some(ResumeReport { checkpoint, skipped, removed_temporaries });
        Ok(trainer)
    }

    /// How [`Trainer::resume`] found its starting point (`None` for a fresh run).
    pub fn resume_report(&self) -> Option<&ResumeReport> {
        self.resume_report.as_ref()
    }

    fn build(
        config: TrainConfig,
        run_dir: Option<PathBuf>,
        pool: ClipPool,
        parallel: Option<DataParallel>,
    ) -> Result<Trainer> {
        let model = config.model.resolve()?;
        // Only a model conditioned on actions keeps the data's labels: everything downstream takes
        // labels in the pool to mean conditioning. An InfoGAN model draws its codes instead.
        let pool = if model.classes > 0 && !model.critic_conditioning.is_latent_code() {
            check_frame_labels(&config, model.classes, pool)?
        } else {
            pool.without_labels()
        };
        let class_names = match pool.labels() {
            Some(labels) => labels.classes.clone(),
            None if model.classes > 0 => code_names(model.classes),
            None => Vec::new(),
        };
        let skeleton = config.skeleton.build()?;
        let pyramid = GraphPyramid::build(&skeleton);
        let clips = pool.clips();
        if clips.shape()[1] != model.out_channels || clips.shape()[3] != skeleton.n_joints() {
            return Err(TrainError::BadData {
                op: "Trainer",
                message: format!(
                    "the data has {} channels and {} joints; the model wants {} channels and the skeleton has {} joints",
                    clips.shape()[1],
                    clips.shape()[3],
                    model.out_channels,
                    skeleton.n_joints()
                ),
            });
        }
        let reference = DataReference::of(clips, skeleton.edges());
        let velocity_scale =
            if config.training.critic_velocities { position_over_velocity_spread(clips)? } else { 1.0 };
        let seed = config.run.seed;
        let mut init_rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, 0));
        let mut generator = Generator::new(&model, &pyramid, &mut init_rng)?;
        generator.set_communicator(parallel.as_ref().map(DataParallel::communicator));
        set_data_bone_lengths(&generator, clips);
        // With `training.pack = m` the critic reads m clips stacked along the channels, each with its
        // velocities beside its positions under `training.critic_velocities`.
        let per_clip = if config.training.critic_velocities { 2 } else { 1 };
        let critic_model = ModelConfig {
            out_channels: model.out_channels * per_clip * config.training.pack,
            output: OutputHead::Coordinates,
            ..model.clone()
        };
        let critic = Encoder::new(
            &critic_model,
            &pyramid,
            EncoderHead::Critic {
                seq_len: config.data.seq_len,
                minibatch_group: config.training.critic_minibatch_std,
            },
            &mut init_rng,
        )?;
        let inverse = Encoder::new(&model, &pyramid, EncoderHead::Inverse, &mut init_rng)?;
        let (lr, critic_lr) = (config.training.lr, config.training.critic_lr.unwrap_or(config.training.lr));
        let (opt_g, opt_d, opt_h) =
            (adam(&generator, &config, lr), adam(&critic, &config, critic_lr), adam(&inverse, &config, lr));
        let prior = GpPrior::new(model.latent_channels, config.training.length_scale_rule())?;
        let generator_ema = if config.training.generator_ema > 0.0 {
            let ema = Generator::new(&model, &pyramid, &mut ChaCha8Rng::seed_from_u64(stream_seed(seed, 4)))?;
            copy_weights(&ema, &generator);
            Some(ema)
        } else {
            None
        };
        let rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, 1));
        Ok(Trainer {
            config,
            model,
            run_dir,
            skeleton,
            pyramid,
            pool,
            class_names,
            reference,
            generator,
            generator_ema,
            critic,
            inverse,
            opt_g,
            opt_d,
            opt_h,
            sampler: GpSampler::new(prior),
            rng,
            step: 0,
            inverse_step: 0,
            last_checkpoint: None,
            resume_report: None,
            velocity_scale,
            parallel,
        })
    }

    /// The action classes of a conditional model, or the categories of an InfoGAN code, by label
    /// (empty for an unconditional model).
    pub fn class_names(&self) -> &[String] {
        &self.class_names
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Generator steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The generator.
    pub fn generator(&self) -> &Generator {
        &self.generator
    }

    /// The generator that sampling uses: the moving average of G's weights when the run keeps one
    /// (`training.generator_ema > 0`), G itself otherwise.
    pub fn sampling_generator(&self) -> &Generator {
        self.generator_ema.as_ref().unwrap_or(&self.generator)
    }

    /// The critic.
    pub fn critic(&self) -> &Encoder {
        &self.critic
    }

    /// The inverse mapping.
    pub fn inverse(&self) -> &Encoder {
        &self.inverse
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The graph pyramid.
    pub fn pyramid(&self) -> &GraphPyramid {
        &self.pyramid
    }

    /// The training clips.
    pub fn pool(&self) -> &ClipPool {
        &self.pool
    }

    /// The GP latent sampler.
    pub fn sampler(&self) -> &GpSampler {
        &self.sampler
    }

    /// Statistics of the training data.
    pub fn reference(&self) -> &DataReference {
        &self.reference
    }

    /// The run folder, if the run writes one.
    pub fn run_dir(&self) -> Option<&Path> {
        self.run_dir.as_deref()
    }

    fn latent_len(&self) -> usize {
        self.config.data.seq_len / self.model.temporal_factor()
    }

    /// Latent steps of a training draw: the clip's `T0` and `training.edge_margin` beyond each end.
    fn drawn_latent_len(&self) -> usize {
        self.latent_len() + 2 * self.config.training.edge_margin
    }

    /// A batch of GP latents `(B, C0, T0 + 2 margin)`, seeded from the training generator.
    fn latent_batch(&mut self, batch: usize) -> Result<Tensor<f32>> {
        let seed = self.rng.random::<u64>();
        let z = self.sampler.sample_f32_batch(batch, self.drawn_latent_len(), seed)?;
        Ok(Tensor::from_array(z.into_dyn()))
    }

    /// The training clips of `G(z)`: its middle `seq_len` frames, cut out of the margin
    /// (`training.edge_margin` latent steps beyond each end); all of it without a margin.
    fn clip_of(&self, generated: Tensor<f32>) -> Tensor<f32> {
        let margin = self.config.training.edge_margin * self.model.temporal_factor();
        if margin == 0 {
            return generated;
        }
        generated.slice(2, margin, margin + self.config.data.seq_len, 1)
    }

    /// The latent steps of `z` that the clip of [`Trainer::clip_of`] shows: the middle `T0`.
    fn clip_latent(&self, z: &Tensor<f32>) -> Tensor<f32> {
        let margin = self.config.training.edge_margin;
        if margin == 0 {
            return z.clone();
        }
        z.slice(2, margin, margin + self.latent_len(), 1)
    }

    /// A real batch and, for a conditional model (whose pool alone keeps labels), the labels of its
    /// latent steps `(B, T0)`.
    fn real_labelled_batch(&mut self, batch: usize) -> (Tensor<f32>, Option<Array2<usize>>) {
        let (clips, frame_labels) = self.pool.sample_labelled_batch(batch, &mut self.rng);
        let steps = frame_labels.map(|labels| {
            crate::model::pool_labels(labels.view(), self.model.temporal_factor())
                .expect("training clips are a whole number of latent steps")
        });
        (Tensor::from_array(clips.into_dyn()), steps)
    }

    /// Labels for generated clips of a conditional model: the latent-step labels of `batch` real
    /// clips drawn at random, so that generated label sequences (transitions included) follow the
    /// data's; for an InfoGAN model, one code per clip drawn uniformly and held over its steps;
    /// `None` for an unconditional model (which draws nothing).
    fn fake_step_labels(&mut self, batch: usize) -> Option<Array2<usize>> {
        if !self.generator.is_conditional() {
            return None;
        }
        if self.model.critic_conditioning.is_latent_code() {
            let codes: Vec<usize> =
                (0..batch).map(|_| self.rng.random_range(0..self.model.classes)).collect();
            return Some(Array2::from_shape_fn((batch, self.latent_len()), |(i, _)| codes[i]));
        }
        self.real_labelled_batch(batch).1
    }

    /// `G(z)`, or `G(z, y)` with the latent-step labels `steps` `(B, T0)` (padded over the edge margin).
    fn generate(&self, generator: &Generator, z: &Tensor<f32>, steps: Option<&Array2<usize>>) -> Tensor<f32> {
        generate_with(generator, z, steps, self.config.training.edge_margin, self.model.classes)
    }

    /// `D(x)`, or `D(x, y)` with the latent-step labels `steps` `(B, T0)`.
    fn critic_value(&self, x: &Tensor<f32>, steps: Option<&Array2<usize>>) -> Tensor<f32> {
        match steps {
            Some(steps) if self.critic.takes_labels() => {
                let y = crate::model::one_hot(steps.view(), self.model.classes).expect("labels are checked");
                self.critic.forward_labelled(x, &y)
            }
            _ => self.critic.forward(x),
        }
    }

    /// The critic's inputs from clips `(B, C, T, V)`: under `training.critic_velocities` each clip's
    /// scaled velocities `s (x_t - x_(t-1))` (0 at `t = 0`) beside its positions, `(B, 2C, T, V)`; then,
    /// with `training.pack = m`, each `m` consecutive clips stacked along the channels,
    /// `(B / m, m C', T, V)` (PacGAN). The clips themselves without either.
    fn critic_input(&self, clips: &Tensor<f32>) -> Tensor<f32> {
        let t = &self.config.training;
        let x = if t.critic_velocities {
            let n_frames = clips.shape()[2];
            let velocity = clips
                .slice(2, 1, n_frames, 1)
                .sub(&clips.slice(2, 0, n_frames - 1, 1))
                .pad(2, 1, 0)
                .mul_scalar(self.velocity_scale);
            Tensor::concat(&[clips.clone(), velocity], 1)
        } else {
            clips.clone()
        };
        if t.pack == 1 {
            return x;
        }
        let shape = x.shape().to_vec();
        x.reshape(&[shape[0] / t.pack, shape[1] * t.pack, shape[2], shape[3]])
    }

    /// The auxiliary classifier's cross-entropy on clips `(B, C, T, V)` with latent-step labels
    /// `steps`, and the critic's value on them; `None` for other critics.
    fn class_loss(
        &self,
        clips: &Tensor<f32>,
        steps: Option<&Array2<usize>>,
    ) -> Option<(Tensor<f32>, Tensor<f32>)> {
        let steps = steps.filter(|_| self.critic.has_classifier())?;
        let (value, logits) = self.critic.forward_with_logits(&self.critic_input(clips));
        let loss = crate::model::step_cross_entropy(&logits, steps.view()).expect("labels are checked");
        Some((value, loss))
    }

    /// One critic update; returns `(L_D, W estimate, penalty, mean gradient norm, class loss)`, the
    /// last for an auxiliary-classifier critic only.
    fn critic_step(&mut self) -> Result<(f64, f64, f64, f64, Option<f64>)> {
        let t = &self.config.training;
        let (batch, gp_weight, gp_target) = (t.batch_size, t.gp_weight as f32, t.gp_target as f32);
        // A conditional critic judges real clips and generated ones with the same labels; an InfoGAN
        // critic judges real clips without a label and learns to read G's codes back.
        let (real, steps) = self.real_labelled_batch(batch);
        let z = self.latent_batch(batch)?;
        let codes =
            if self.model.critic_conditioning.is_latent_code() { self.fake_step_labels(batch) } else { None };
        // A data-parallel rank keeps its slice of what the one-rank run draws.
        let (real, steps, z, codes) = match &self.parallel {
            Some(ranks) => {
                (ranks.slice(&real), ranks.slice_steps(steps), ranks.slice(&z), ranks.slice_steps(codes))
            }
            None => (real, steps, z, codes),
        };
        let (local, first) = (real.shape()[0], self.parallel.as_ref().map_or(0, |r| r.rows(batch).start));
        let fake_labels = codes.as_ref().or(steps.as_ref());
        let fake = no_grad(|| self.clip_of(self.generate(&self.generator, &z, fake_labels)));
        // One critic input per pack of `training.pack` clips: the penalty's interpolation weight and
        // gradient norm are per pack, and the gradient is taken with respect to the clips.
        let pack = self.config.training.pack;
        let groups = local / pack;
        let eps: Vec<f32> = (0..batch / pack).map(|_| self.rng.random::<f32>()).collect();
        let eps: Vec<f32> = (0..local).map(|i| eps[(first + i) / pack]).collect();
        let eps = ArrayD::from_shape_vec(IxDyn(&[local, 1, 1, 1]), eps).expect("eps fills its shape");
        let one_minus = eps.mapv(|e| 1.0 - e);
        let mixed = no_grad(|| real.mul_constant(eps).add(&fake.mul_constant(one_minus)));
        let x_hat = Tensor::parameter(mixed.to_array());
        let critic = |x: &Tensor<f32>| self.critic_value(&self.critic_input(x), steps.as_ref());
        // An auxiliary classifier learns the labels of real clips (AC-GAN's critic term), or the codes
        // of G's clips (InfoGAN's Q term), from the same pass over them that gives the critic's values.
        let (real_values, real_class_loss) = match self.class_loss(&real, steps.as_ref()) {
            Some((values, loss)) => (values, Some(loss)),
            None => (critic(&real), None),
        };
        let (fake_values, code_loss) = match self.class_loss(&fake, codes.as_ref()) {
            Some((values, loss)) => (values, Some(loss)),
            None => (critic(&fake), None),
        };
        let class_loss = real_class_loss.or(code_loss);
        let objective =
            critic_objective(&critic, real_values, fake_values, &x_hat, groups, gp_target, gp_weight);
        let step = self.step + 1;
        let loss = match &class_loss {
            Some(ce) => objective.loss.add(&ce.mul_scalar(self.config.training.aux_weights().0 as f32)),
            None => objective.loss.clone(),
        };
        let mut values = [
            scalar(&loss),
            scalar(&objective.d_real) - scalar(&objective.d_fake),
            scalar(&objective.penalty),
            objective.mean_norm(),
            class_loss.as_ref().map_or(0.0, scalar),
        ];
        self.mean_values(&mut values);
        let loss_value = finite(step, "critic loss", values[0], &self.last_checkpoint)?;
        let grads = self.mean_gradients(loss.backward_wrt(&self.critic.parameter_tensors()));
        self.opt_d.step(&grads);
        Ok((loss_value, values[1], values[2], values[3], class_loss.map(|_| values[4])))
    }

    /// The whole batch's value of losses that are means over this rank's slice: their mean over the
    /// ranks (unchanged on one process).
    fn mean_values(&self, values: &mut [f64]) {
        if let Some(ranks) = &self.parallel {
            ranks.mean_values(values);
        }
    }

    /// The whole batch's gradients from this rank's ([`DataParallel::mean_gradients`]; unchanged on one
    /// process).
    fn mean_gradients(&self, grads: Vec<Tensor<f32>>) -> Vec<Tensor<f32>> {
        match &self.parallel {
            Some(ranks) => ranks.mean_gradients(grads),
            None => grads,
        }
    }

    /// This rank's slice of a latent batch and its labels (all of them on one process).
    fn local_latents(
        &self,
        z: Tensor<f32>,
        steps: Option<Array2<usize>>,
    ) -> (Tensor<f32>, Option<Array2<usize>>) {
        match &self.parallel {
            Some(ranks) => (ranks.slice(&z), ranks.slice_steps(steps)),
            None => (z, steps),
        }
    }

    /// The run folder when this process writes it: always on one process, on rank 0 of a
    /// data-parallel run.
    fn writes_to(&self) -> Option<&Path> {
        self.run_dir.as_deref().filter(|_| self.parallel.as_ref().is_none_or(DataParallel::is_writer))
    }

    /// The latent cycle loss `mean |H(G(z)) - z|` of the clips `fake = G(z)`, over the latent steps the
    /// clips show: H's loss, and G's too under `training.generator_cycle_weight`.
    fn latent_cycle(&self, fake: &Tensor<f32>, z: &Tensor<f32>) -> Tensor<f32> {
        self.inverse.forward(fake).sub(&self.clip_latent(z)).abs().mean_all()
    }

    /// One update of H from the cycle losses on `(z, G(z))` and a real batch; returns `L_H`.
    fn inverse_update(&mut self, z: &Tensor<f32>, fake: &Tensor<f32>) -> Result<f64> {
        let t = &self.config.training;
        let (w_z, w_x) = (t.cycle_weight as f32, t.data_cycle_weight as f32);
        let mut loss = self.latent_cycle(fake, z).mul_scalar(w_z);
        if w_x > 0.0 {
            let (real, steps) = self.real_labelled_batch(self.config.training.batch_size);
            let (real, steps) = self.local_latents(real, steps);
            let z_real = self.inverse.forward(&real);
            // H recovers the clip's own latent steps: no edge margin to pad the labels over.
            let rebuilt = generate_with(&self.generator, &z_real, steps.as_ref(), 0, self.model.classes);
            loss = loss.add(&rebuilt.sub(&real).abs().mean_all().mul_scalar(w_x));
        }
        let mut value = [scalar(&loss)];
        self.mean_values(&mut value);
        let value = finite(self.step.max(1), "cycle loss", value[0], &self.last_checkpoint)?;
        let grads = self.mean_gradients(loss.backward_wrt(&self.inverse.parameter_tensors()));
        self.opt_h.step(&grads);
        Ok(value)
    }

    /// The learning rates of G's, D's and H's optimizers as the last step used them.
    pub fn learning_rates(&self) -> [f64; 3] {
        [self.opt_g.lr(), self.opt_d.lr(), self.opt_h.lr()]
    }

    /// Sets the three optimizers' learning rates for the coming generator step (`training.lr_halflife`);
    /// leaves them at their constant rates without a schedule.
    fn apply_lr_schedule(&mut self) {
        let t = &self.config.training;
        let Some(halflife) = t.lr_halflife else { return };
        let factor = 0.5f64.powf(self.step as f64 / halflife as f64);
        self.opt_g.set_lr(t.lr * factor);
        self.opt_d.set_lr(t.critic_lr.unwrap_or(t.lr) * factor);
        self.opt_h.set_lr(t.lr * factor);
    }

    /// One training step: `n_critic` critic updates, one generator update, and one H update when H is
    /// trained jointly.
    pub fn train_step(&mut self) -> Result<StepLog> {
        let start = Instant::now();
        let cpu_start = csgn_nn::process_cpu_seconds();
        self.apply_lr_schedule();
        let n_critic = self.config.training.n_critic;
        let (mut loss_d, mut w, mut gp, mut norm) = (0.0, 0.0, 0.0, 0.0);
        let mut critic_class_loss: Option<f64> = None;
        for _ in 0..n_critic {
            let (l, wi, g, n, ce) = self.critic_step()?;
            loss_d += l / n_critic as f64;
            w += wi / n_critic as f64;
            gp += g / n_critic as f64;
            norm += n / n_critic as f64;
            if let Some(ce) = ce {
                *critic_class_loss.get_or_insert(0.0) += ce / n_critic as f64;
            }
        }
        let batch = self.config.training.batch_size;
        let z = self.latent_batch(batch)?;
        let steps = self.fake_step_labels(batch);
        let (z, steps) = self.local_latents(z, steps);
        let fake = self.clip_of(self.generate(&self.generator, &z, steps.as_ref()));
        // With an auxiliary classifier, G is also rewarded for clips it classifies as their labels.
        let (loss_g, generator_class_loss) = match self.class_loss(&fake, steps.as_ref()) {
            Some((value, ce)) => {
                let weight = self.config.training.aux_weights().1 as f32;
                (value.mean_all().neg().add(&ce.mul_scalar(weight)), Some(ce))
            }
            None => (self.critic_value(&self.critic_input(&fake), steps.as_ref()).mean_all().neg(), None),
        };
        // The mode-seeking term rewards G for keeping distant latents' clips apart.
        let (weight, window) = (self.config.training.mode_seeking, self.config.training.mode_seeking_window);
        let term = (weight > 0.0).then(|| mode_seeking_loss(&fake, &self.clip_latent(&z), weight, window));
        let loss_g = match term {
            Some(Some(term)) => loss_g.add(&term),
            _ => loss_g,
        };
        // With a generator cycle weight G also keeps its latents readable by H (VEEGAN's reconstructor).
        let cycle_weight = self.config.training.generator_cycle_weight;
        let loss_g = if cycle_weight > 0.0 {
            loss_g.add(&self.latent_cycle(&fake, &z).mul_scalar(cycle_weight as f32))
        } else {
            loss_g
        };
        let mut value = [scalar(&loss_g), generator_class_loss.as_ref().map_or(0.0, scalar)];
        self.mean_values(&mut value);
        let generator_class_loss = generator_class_loss.map(|_| value[1]);
        let loss_g_value = finite(self.step + 1, "generator loss", value[0], &self.last_checkpoint)?;
        let grads = self.mean_gradients(loss_g.backward_wrt(&self.generator.parameter_tensors()));
        self.opt_g.step(&grads);
        if let Some(ema) = &self.generator_ema {
            let decay = ema_decay(self.config.training.generator_ema, self.step + 1);
            update_moving_average(ema, &self.generator, decay);
        }
        let cycle = if self.config.training.inverse == InverseSchedule::Joint {
            Some(self.inverse_update(&z, &fake.detach())?)
        } else {
            None
        };
        self.step += 1;
        Ok(StepLog {
            step: self.step,
            critic_loss: loss_d,
            wasserstein: w,
            gradient_penalty: gp,
            grad_norm: norm,
            generator_loss: loss_g_value,
            cycle_loss: cycle,
            step_time_s: start.elapsed().as_secs_f64(),
            cpu_time_s: cpu_start.zip(csgn_nn::process_cpu_seconds()).map(|(a, b)| b - a),
            critic_class_loss,
            generator_class_loss,
        })
    }

    /// One update of H alone (the `inverse = "after"` phase); returns `L_H`.
    pub fn inverse_step(&mut self) -> Result<f64> {
        let batch = self.config.training.batch_size;
        let z = self.latent_batch(batch)?;
        let steps = self.fake_step_labels(batch);
        let (z, steps) = self.local_latents(z, steps);
        let fake = no_grad(|| self.clip_of(self.generate(&self.generator, &z, steps.as_ref())));
        self.inverse_step += 1;
        self.inverse_update(&z, &fake)
    }

    /// Generates `batch` sequences from the fixed diagnostics latents (seeded from the run seed, not
    /// from the training stream), with batch normalisation in evaluation mode, `(N, C, T, V)` in
    /// network units.
    pub fn diagnostic_samples(&mut self) -> Result<Array4<f32>> {
        let n = self.config.training.diagnostics_batch;
        let z = self.sampler.sample_f32_batch(
            n,
            self.drawn_latent_len(),
            stream_seed(self.config.run.seed, 2),
        )?;
        let samples = self.generate_eval(z);
        let margin = self.config.training.edge_margin * self.model.temporal_factor();
        Ok(samples.slice_move(ndarray::s![.., .., margin..margin + self.config.data.seq_len, ..]))
    }

    /// `G(z)` with batch normalisation in evaluation mode (running statistics), no gradient.
    /// The moving average of G's weights is used when the run keeps one. A conditional model makes
    /// sequence `i` of class `i mod K` throughout ([`diagnostic_step_labels`]).
    pub fn generate_eval(&mut self, z: Array3<f32>) -> Array4<f32> {
        let steps = self.generator.is_conditional().then(|| {
            let drawn = z.shape()[2];
            diagnostic_step_labels(
                z.shape()[0],
                drawn - 2 * self.config.training.edge_margin,
                self.model.classes,
            )
        });
        self.generate_eval_labelled(z, steps.as_ref())
    }

    /// [`Trainer::generate_eval`] with the labels of the clip's latent steps `(N, T0)` (without the
    /// edge margin) for a conditional model.
    pub fn generate_eval_labelled(&mut self, z: Array3<f32>, steps: Option<&Array2<usize>>) -> Array4<f32> {
        let (margin, classes) = (self.config.training.edge_margin, self.model.classes);
        let generator = self.generator_ema.as_mut().unwrap_or(&mut self.generator);
        generator.set_training(false);
        let out =
            no_grad(|| generate_with(generator, &Tensor::from_array(z.into_dyn()), steps, margin, classes));
        generator.set_training(true);
        out.to_array().into_dimensionality().expect("the generator returns (N, C, T, V)")
    }

    /// Diagnostics of the fixed latent batch.
    pub fn diagnostics(&mut self) -> Result<SampleDiagnostics> {
        let samples = self.diagnostic_samples()?;
        Ok(SampleDiagnostics::of(samples.view(), self.skeleton.edges(), &self.reference))
    }

    /// Mean critic value on a fixed real batch minus that on the fixed diagnostics samples (generated in
    /// evaluation mode): a Wasserstein estimate that does not depend on the training stream.
    pub fn eval_wasserstein(&mut self, n_real: usize) -> Result<f64> {
        let samples = self.diagnostic_samples()?;
        Ok(self.eval_wasserstein_of(samples, n_real))
    }

    /// Mean critic value on a fixed real batch of `n_real` clips minus that on `samples` `(N, C, T, V)`
    /// (network units): this critic's Wasserstein estimate for any set of samples.
    pub fn eval_wasserstein_of(&self, samples: Array4<f32>, n_real: usize) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(self.config.run.seed, 3));
        let (real, real_labels) = self.pool.sample_labelled_batch(n_real, &mut rng);
        let factor = self.model.temporal_factor();
        let real_steps = real_labels.map(|l| {
            crate::model::pool_labels(l.view(), factor).expect("training clips are whole latent steps")
        });
        let sample_steps = self.generator.is_conditional().then(|| {
            diagnostic_step_labels(samples.shape()[0], samples.shape()[2] / factor, self.model.classes)
        });
        // Whole packs only (`training.pack`).
        let pack = self.config.training.pack;
        let d = |x: Array4<f32>, steps: Option<Array2<usize>>| {
            let whole = x.shape()[0] / pack * pack;
            let x = Tensor::from_array(x.slice_move(ndarray::s![..whole, .., .., ..]).into_dyn());
            let steps = steps.map(|s| s.slice_move(ndarray::s![..whole, ..]));
            no_grad(|| scalar(&self.critic_value(&self.critic_input(&x), steps.as_ref()).mean_all()))
        };
        d(real, real_steps) - d(samples, sample_steps)
    }

    /// Writes a checkpoint of the current state into the run folder (atomically) and prunes old ones;
    /// returns its path. Fails without a run folder. In a data-parallel run only rank 0 calls it
    /// (the state is the same on every rank).
    pub fn save_checkpoint(&mut self) -> Result<PathBuf> {
        let dir = self.run_dir.clone().ok_or_else(|| {
            TrainError::config("run", "this trainer has no run folder to write checkpoints to")
        })?;
        let keep = self.config.training.keep_checkpoints;
        let path = commit_checkpoint(&dir, self.step, keep, |path| self.save_checkpoint_to(path))?;
        self.last_checkpoint = Some(path.clone());
        Ok(path)
    }

    /// Writes a checkpoint of the current state to `path` (atomically).
    pub fn save_checkpoint_to(&self, path: &Path) -> Result<()> {
        let nets = [
            NetState { prefix: "g", module: &self.generator, optimizer: &self.opt_g },
            NetState { prefix: "d", module: &self.critic, optimizer: &self.opt_d },
            NetState { prefix: "h", module: &self.inverse, optimizer: &self.opt_h },
        ];
        let plain: Vec<checkpoint::PlainNet<'_>> =
            self.generator_ema.iter().map(|g| (checkpoint::G_EMA, g as &dyn Module<f32>)).collect();
        checkpoint::save_with(path, &nets, &plain, self.class_names(), &self.rng, self.step)
    }

    /// Restores networks, optimizers, random generator and step from a checkpoint.
    pub fn load_checkpoint(&mut self, path: &Path) -> Result<()> {
        self.restore_checkpoint(NpzBundle::load(path)?, path)
    }

    /// [`Trainer::load_checkpoint`] from the arrays of the checkpoint `path`, already read.
    pub fn restore_checkpoint(&mut self, bundle: NpzBundle, path: &Path) -> Result<()> {
        let plain: Vec<checkpoint::PlainNet<'_>> =
            self.generator_ema.iter().map(|g| (checkpoint::G_EMA, g as &dyn Module<f32>)).collect();
        let classes = self.class_names().to_vec();
        let restored = checkpoint::restore_with(
            bundle,
            &mut [
                ("g", &self.generator, &mut self.opt_g),
                ("d", &self.critic, &mut self.opt_d),
                ("h", &self.inverse, &mut self.opt_h),
            ],
            &plain,
            &classes,
        )?;
        self.step = restored.step;
        self.rng = restored.rng;
        self.last_checkpoint = Some(path.to_path_buf());
        Ok(())
    }

    /// Trains until `training.steps` generator steps are done (then the H phase if
    /// `inverse = "after"`), logging every step, checkpointing every `checkpoint_every` steps and at the
    /// end, and printing a progress bar with ETA when `progress` is true. A NaN or infinite loss stops
    /// training with [`TrainError::NonFiniteLoss`], leaving the last good checkpoint in place.
    pub fn run(&mut self, progress: bool) -> Result<Vec<StepLog>> {
        let logs = self.run_until(self.config.training.steps, progress)?;
        if self.config.training.inverse == InverseSchedule::After {
            for _ in self.inverse_step..self.config.training.inverse_steps {
                self.inverse_step()
                    .map_err(|e| with_run_advice(e, self.run_dir.as_deref(), files::CONFIG, "training.lr"))?;
            }
            if self.writes_to().is_some() {
                self.save_checkpoint()?;
            }
        }
        Ok(logs)
    }

    /// Trains generator steps until `target` (at most `training.steps`) are done, logging, writing
    /// diagnostics and checkpointing as [`Trainer::run`] does, with a checkpoint at `target` too; the
    /// `inverse = "after"` phase is left to [`Trainer::run`]. Learning-curve studies call it once per
    /// milestone.
    pub fn run_until(&mut self, target: u64, progress: bool) -> Result<Vec<StepLog>> {
        let total = self.config.training.steps.min(target);
        crate::run_loop::run_steps(self, total, total, progress)
    }
}

impl crate::run_loop::StepTrainer for Trainer {
    type Log = StepLog;

    fn steps_done(&self) -> u64 {
        self.step
    }

    fn train_one(&mut self) -> Result<StepLog> {
        self.train_step()
            .map_err(|e| with_run_advice(e, self.run_dir.as_deref(), files::CONFIG, "training.lr"))
    }

    fn folder(&self) -> Option<&Path> {
        self.writes_to()
    }

    fn message(log: &StepLog) -> String {
        format!("W {:.4}  GP {:.4}  G {:.4}", log.wasserstein, log.gradient_penalty, log.generator_loss)
    }

    fn after_step(&mut self) -> Result<()> {
        let every = self.config.training.diagnostics_every;
        if every == 0 || !self.step.is_multiple_of(every) || self.writes_to().is_none() {
            return Ok(());
        }
        let line = DiagnosticsLog { step: self.step, diagnostics: self.diagnostics()? };
        let path = self.run_dir.as_ref().expect("checked").join(files::DIAGNOSTICS);
        append_line(&path, &serde_json::to_string(&line).expect("serialises"))
    }

    fn checkpoint_every(&self) -> u64 {
        self.config.training.checkpoint_every
    }

    fn checkpoint(&mut self) -> Result<()> {
        self.save_checkpoint().map(|_| ())
    }
}

/// Checks the configuration's memory estimate on its skeleton (a skeleton file is read here)
/// before any data or network is allocated.
pub(crate) fn preflight(config: &TrainConfig) -> Result<Skeleton> {
    let skeleton = config.skeleton.build()?;
    config.check_resources(&config.model.resolve()?, skeleton.n_joints())?;
    Ok(skeleton)
}
