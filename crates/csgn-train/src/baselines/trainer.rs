//! Training of the baselines, each with its own recipe (see [`crate::baselines::config`]), with
//! JSON-lines logs, atomic checkpoints and bitwise-exact resume.
//!
//! - ERD: teacher-forced next-frame prediction, objective `sum_t sum_d (y_t - x_{t+1})^2 / B`, inputs
//!   noised at a random half of the time steps with the scheduled standard deviation, momentum SGD
//!   with step decays and gradient-norm clipping, state detached every `tbptt` steps.
//! - acLSTM: inputs alternate `ground_truth_len` real frames and `condition_len` of the network's own
//!   previous outputs (starting with real ones); mean squared error on every output; Adam.
//! - HP-GAN: `n_critic` critic updates (WGAN loss + gradient penalty, weight decay) and `n_generator`
//!   generator updates per step; the generator loss is `-mean D + w_c max(c, floor) + w_b bone`, with
//!   `c` the mean absolute frame-to-frame change and `bone` the summed relative bone-length error
//!   against the last input frame.
//! - Two-Stage: the first `pose_fraction` of the steps train the pose WGAN-GP on single frames; the
//!   rest train the latent-shift sequence GAN with the pose generator frozen (batch norm in evaluation
//!   mode, parameters not updated).
//!
//! The gradient penalty is `lambda mean (|grad D(x_hat)| - 1)^2` at `x_hat = eps x + (1 - eps) G`;
//! per sample (one `eps` per clip, norm over the clip) or, for HP-GAN's original, per frame (one
//! `eps` for the batch, one norm per frame).
//!
//! Every log line of `log.jsonl` carries `step` and `step_time_s` like CSGN's, and the fields that
//! apply (`loss` for the regression models; `critic_loss`, `wasserstein`, `gradient_penalty`,
//! `grad_norm`, `generator_loss` for the GANs, under the same names as CSGN's log).

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use csgn_nn::nn::Module;
use csgn_nn::optim::{Optimizer, clip_grad_norm};
use csgn_nn::{Tensor, no_grad};
use ndarray::{Array3, ArrayD, Axis, IxDyn, s};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::baselines::config::{BaselineConfig, HpGanSpec, ModelSpec, PenaltyMode, TwoStageSpec};
use crate::baselines::nets::{Recurrent, detach_state};
use crate::baselines::state::{self, AnyOptimizer, Nets};
use crate::baselines::{BaselineKind, concat_time, files as baseline_files, stream_seed, to_frames};
use crate::data::{ClipPool, Normalizer};
use crate::error::{Result, TrainError};
use crate::penalty::critic_objective;
use crate::run_folder::{
    ResumeReport, clear_run_without_checkpoint, commit_checkpoint, create_run_folder, files,
    load_newest_intact, remove_stale_temporaries, resume_pool, truncate_log, unix_now_s, write_json,
};
use crate::trainer::{finite, scalar, with_run_advice};

/// What one training step measured (a line of `log.jsonl`); absent fields do not apply to the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineStepLog {
    /// The step (1-based).
    pub step: u64,
    /// `erd`, `aclstm`, `hpgan`, or Two-Stage's `pose` / `sequence` stage.
    pub stage: String,
    /// Regression models: mean squared error per predicted value (network units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    /// GANs: critic loss (WGAN + penalty), mean over the critic updates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_loss: Option<f64>,
    /// GANs: Wasserstein estimate `mean D(x) - mean D(G)`, mean over the critic updates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wasserstein: Option<f64>,
    /// GANs: gradient penalty (weighted), mean over the critic updates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gradient_penalty: Option<f64>,
    /// GANs: mean critic input-gradient norm at the interpolates; ERD: gradient norm before clipping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grad_norm: Option<f64>,
    /// GANs: generator loss (adversarial plus HP-GAN's extra terms), mean over the generator updates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator_loss: Option<f64>,
    /// HP-GAN: the floored consistency term (unweighted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consistency_loss: Option<f64>,
    /// HP-GAN: the bone-length term (unweighted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bone_loss: Option<f64>,
    /// ERD: the input-noise standard deviation of this step (network units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<f64>,
    /// The learning rate of this step (the generator's for GANs).
    pub lr: f64,
    /// Wall-clock seconds of the step.
    pub step_time_s: f64,
}

impl BaselineStepLog {
    fn new(step: u64, stage: &str, lr: f64) -> BaselineStepLog {
        BaselineStepLog {
            step,
            stage: stage.to_string(),
            loss: None,
            critic_loss: None,
            wasserstein: None,
            gradient_penalty: None,
            grad_norm: None,
            generator_loss: None,
            consistency_loss: None,
            bone_loss: None,
            noise_std: None,
            lr,
            step_time_s: 0.0,
        }
    }
}

/// Command, model, data shape, seed and versions of a baseline run (`run.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineRunInfo {
    /// Which baseline.
    pub model: BaselineKind,
    /// Channels per joint of the data.
    pub channels: usize,
    /// Joints of the data.
    pub joints: usize,
    /// Parameters per network.
    pub parameters: Vec<(String, usize)>,
    /// The command line that started the run.
    pub command: Vec<String>,
    /// The master seed.
    pub seed: u64,
    /// Version of csgn-train.
    pub csgn_version: String,
    /// Seconds since the Unix epoch when the run started.
    pub started_unix_s: u64,
}

/// Reads the `run.json` of a baseline run.
pub fn read_run_info(run_dir: &Path) -> Result<BaselineRunInfo> {
    let path = run_dir.join(files::RUN_INFO);
    let text = fs::read_to_string(&path).map_err(|e| TrainError::io(&path, "read", &e))?;
    serde_json::from_str(&text).map_err(|e| TrainError::BadData {
        op: "run.json",
        message: format!("{}: not a baseline run description: {e}", path.display()),
    })
}

/// A baseline training run.
pub struct BaselineTrainer {
    config: BaselineConfig,
    run_dir: Option<PathBuf>,
    bones: Vec<(usize, usize)>,
    pool: ClipPool,
    channels: usize,
    joints: usize,
    data_std: f64,
    nets: Nets,
    rng: ChaCha8Rng,
    step: u64,
    last_checkpoint: Option<PathBuf>,
    resume_report: Option<ResumeReport>,
}

impl std::fmt::Debug for BaselineTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BaselineTrainer")
            .field("kind", &self.config.kind())
            .field("run_dir", &self.run_dir)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

fn constant(x: Array3<f32>) -> Tensor<f32> {
    Tensor::from_array(x.into_dyn())
}

/// Frame `t` of a `(B, T, D)` array as a constant `(B, D)` tensor.
fn constant_frame(x: &Array3<f32>, t: usize) -> Tensor<f32> {
    Tensor::from_array(x.index_axis(Axis(1), t).to_owned().into_dyn())
}

fn uniform(shape: &[usize], range: f64, rng: &mut ChaCha8Rng) -> Tensor<f32> {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| ((rng.random::<f64>() * 2.0 - 1.0) * range) as f32).collect();
    Tensor::from_array(ArrayD::from_shape_vec(IxDyn(shape), values).expect("shape"))
}

fn normal(shape: &[usize], rng: &mut ChaCha8Rng) -> Tensor<f32> {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n)
        .map(|_| {
            let z: f64 = StandardNormal.sample(rng);
            z as f32
        })
        .collect();
    Tensor::from_array(ArrayD::from_shape_vec(IxDyn(shape), values).expect("shape"))
}

/// Bone lengths `(B, T, n_bones)` of frame sequences `(B, T, C V)` (with a tiny floor inside the root
/// so that the gradient is finite at zero length).
pub(crate) fn bone_lengths(x: &Tensor<f32>, channels: usize, bones: &[(usize, usize)]) -> Tensor<f32> {
    let (b, t, d) = (x.shape()[0], x.shape()[1], x.shape()[2]);
    let joints = d / channels;
    let split = x.reshape(&[b, t, channels, joints]);
    let parents: Vec<usize> = bones.iter().map(|e| e.0).collect();
    let children: Vec<usize> = bones.iter().map(|e| e.1).collect();
    let diff = split.index_select(3, &parents).sub(&split.index_select(3, &children));
    diff.sum_squares(&[2], false).add_scalar(1e-8).sqrt()
}

/// What one critic update measured.
#[derive(Debug, Clone, Copy, Default)]
struct CriticStats {
    loss: f64,
    wasserstein: f64,
    penalty: f64,
    grad_norm: f64,
}

impl CriticStats {
    fn accumulate(&mut self, other: CriticStats, n: usize) {
        let w = 1.0 / n as f64;
        self.loss += other.loss * w;
        self.wasserstein += other.wasserstein * w;
        self.penalty += other.penalty * w;
        self.grad_norm += other.grad_norm * w;
    }
}

/// One WGAN-GP critic update on `real` and `fake` `(B, T, D)`.
#[allow(clippy::too_many_arguments)]
fn critic_update(
    critic: &dyn Fn(&Tensor<f32>) -> Tensor<f32>,
    params: &[Tensor<f32>],
    opt: &mut AnyOptimizer,
    real: Array3<f32>,
    fake: Array3<f32>,
    mode: PenaltyMode,
    gp_weight: f64,
    rng: &mut ChaCha8Rng,
    step: u64,
    last: &Option<PathBuf>,
) -> Result<CriticStats> {
    let (batch, len, dim) = real.dim();
    let eps: Vec<f32> = match mode {
        PenaltyMode::PerSample => (0..batch).map(|_| rng.random::<f32>()).collect(),
        PenaltyMode::PerFrame => vec![rng.random::<f32>(); batch],
    };
    let eps = Array3::from_shape_vec((batch, 1, 1), eps).expect("eps fills its shape");
    let mixed = &real * &eps + &fake * &eps.mapv(|e| 1.0 - e);
    let x_hat = Tensor::parameter(mixed.into_dyn());
    let rows = match mode {
        PenaltyMode::PerSample => batch,
        PenaltyMode::PerFrame => batch * len,
    };
    debug_assert_eq!(x_hat.len(), batch * len * dim);
    let objective = critic_objective(
        critic,
        critic(&constant(real)),
        critic(&constant(fake)),
        &x_hat,
        rows,
        1.0,
        gp_weight as f32,
    );
    let loss_value = finite(step, "critic loss", scalar(&objective.loss), last)?;
    let grads = objective.loss.backward_wrt(params);
    opt.step(&grads);
    Ok(CriticStats {
        loss: loss_value,
        wasserstein: scalar(&objective.d_real) - scalar(&objective.d_fake),
        penalty: scalar(&objective.penalty),
        grad_norm: objective.mean_norm(),
    })
}

/// The noise standard deviation of ERD's schedule at `fraction` of training.
fn scheduled(schedule: &[(f64, f64)], fraction: f64) -> f64 {
    schedule.iter().filter(|(at, _)| *at <= fraction).map(|(_, std)| *std).next_back().unwrap_or(0.0)
}

impl BaselineTrainer {
    /// A fresh run of `config`, initialised from its seed, in the run folder `config.run_dir()`
    /// (created; it must not hold a run already), with the configuration, `run.json`, the normaliser
    /// and (at each checkpoint) the state written into it.
    pub fn new(config: BaselineConfig) -> Result<BaselineTrainer> {
        let dir = config.run_dir();
        BaselineTrainer::create(config, Some(dir), &[])
    }

    /// Like [`BaselineTrainer::new`] with the command line recorded in `run.json`.
    pub fn new_with_command(config: BaselineConfig, command: &[String]) -> Result<BaselineTrainer> {
        let dir = config.run_dir();
        BaselineTrainer::create(config, Some(dir), command)
    }

    /// A run that writes nothing (tests, benchmarks).
    pub fn in_memory(config: BaselineConfig) -> Result<BaselineTrainer> {
        BaselineTrainer::create(config, None, &[])
    }

    /// Like [`BaselineTrainer::new_with_command`] in a run folder that may hold a run that never wrote
    /// a checkpoint (its configuration, logs and temporary files are replaced); a folder with a
    /// checkpoint is refused.
    pub fn restart(config: BaselineConfig, command: &[String]) -> Result<BaselineTrainer> {
        config.validate()?;
        let dir = config.run_dir();
        clear_run_without_checkpoint(&dir, &[baseline_files::BASELINE_CONFIG])?;
        BaselineTrainer::create(config, Some(dir), command)
    }

    fn create(
        config: BaselineConfig,
        run_dir: Option<PathBuf>,
        command: &[String],
    ) -> Result<BaselineTrainer> {
        config.validate()?;
        let pool = ClipPool::load(&config.data.source, config.data.seq_len)?;
        let trainer = BaselineTrainer::build(config, run_dir, pool)?;
        if let Some(dir) = &trainer.run_dir {
            create_run_folder(
                dir,
                &[baseline_files::BASELINE_CONFIG, files::CONFIG],
                baseline_files::BASELINE_CONFIG,
                &trainer.config.to_toml_string(),
            )?;
            let info = BaselineRunInfo {
                model: trainer.config.kind(),
                channels: trainer.channels,
                joints: trainer.joints,
                parameters: trainer.parameter_counts().into_iter().map(|(n, c)| (n.to_string(), c)).collect(),
                command: command.to_vec(),
                seed: trainer.config.run.seed,
                csgn_version: env!("CARGO_PKG_VERSION").to_string(),
                started_unix_s: unix_now_s(),
            };
            write_json(&dir.join(files::RUN_INFO), &info)?;
            write_json(&dir.join(files::NORMALIZER), &trainer.pool.normalizer())?;
        }
        Ok(trainer)
    }

    /// Resumes the run in `run_dir` exactly where it stopped: from its newest checkpoint that loads
    /// (corrupt newer ones are skipped and reported), or from step 0 when it never wrote one. Stale
    /// temporary files of interrupted writes are removed first; [`BaselineTrainer::resume_report`]
    /// says what happened.
    pub fn resume(run_dir: &Path) -> Result<BaselineTrainer> {
        let config = BaselineConfig::load(&run_dir.join(baseline_files::BASELINE_CONFIG))?;
        let removed_temporaries = remove_stale_temporaries(run_dir)?;
        let pool = resume_pool(run_dir, &config.data.source, config.data.seq_len)?;
        let mut trainer = BaselineTrainer::build(config, Some(run_dir.to_path_buf()), pool)?;
        let (checkpoint, skipped) = load_newest_intact(run_dir, |path| trainer.load_checkpoint(path))?;
        if checkpoint.is_none() {
            fs::create_dir_all(run_dir.join(files::CHECKPOINTS))
                .map_err(|e| TrainError::io(run_dir, "create the checkpoints folder", &e))?;
            write_json(&run_dir.join(files::NORMALIZER), &trainer.pool.normalizer())?;
        }
        truncate_log(&run_dir.join(files::LOG), trainer.step)?;
        trainer.resume_report = Some(ResumeReport { checkpoint, skipped, removed_temporaries });
        Ok(trainer)
    }

    /// How [`BaselineTrainer::resume`] found its starting point (`None` for a fresh run).
    pub fn resume_report(&self) -> Option<&ResumeReport> {
        self.resume_report.as_ref()
    }

    fn build(config: BaselineConfig, run_dir: Option<PathBuf>, pool: ClipPool) -> Result<BaselineTrainer> {
        let skeleton = config.skeleton.build()?;
        let (_, channels, _, joints) = pool.clips().dim();
        if joints != skeleton.n_joints() {
            return Err(TrainError::BadData {
                op: "BaselineTrainer",
                message: format!("the data has {joints} joints; the skeleton has {}", skeleton.n_joints()),
            });
        }
        let data_std = mean_std(&pool);
        let mut init_rng = ChaCha8Rng::seed_from_u64(stream_seed(config.run.seed, 0));
        let nets = Nets::build(&config, channels * joints, &mut init_rng);
        let rng = ChaCha8Rng::seed_from_u64(stream_seed(config.run.seed, 1));
        Ok(BaselineTrainer {
            bones: skeleton.edges().to_vec(),
            config,
            run_dir,
            pool,
            channels,
            joints,
            data_std,
            nets,
            rng,
            step: 0,
            last_checkpoint: None,
            resume_report: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &BaselineConfig {
        &self.config
    }

    /// Which baseline.
    pub fn kind(&self) -> BaselineKind {
        self.config.kind()
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The run folder (an in-memory run has none and returns an empty path).
    pub fn run_dir(&self) -> &Path {
        self.run_dir.as_deref().unwrap_or(Path::new(""))
    }

    /// The training clips.
    pub fn pool(&self) -> &ClipPool {
        &self.pool
    }

    /// The networks and optimizers.
    pub fn nets(&self) -> &Nets {
        &self.nets
    }

    /// Parameters per network.
    pub fn parameter_counts(&self) -> Vec<(&'static str, usize)> {
        self.nets.parameter_counts()
    }

    /// The mean per-dimension standard deviation of the training frames (network units); ERD's noise
    /// schedule is in these units.
    pub fn data_std(&self) -> f64 {
        self.data_std
    }

    fn real_batch(&mut self) -> Array3<f32> {
        to_frames(self.pool.sample_batch(self.config.training.batch_size, &mut self.rng).view())
    }

    /// One training step of the model's recipe.
    pub fn train_step(&mut self) -> Result<BaselineStepLog> {
        let start = Instant::now();
        let total = self.config.training.steps.max(1);
        let fraction = self.step as f64 / total as f64;
        let step = self.step + 1;
        let mut log = match self.config.model.clone() {
            ModelSpec::Erd(spec) => {
                let batch = self.real_batch();
                let std = scheduled(&spec.noise_schedule, fraction) * self.data_std;
                let decays = spec.lr_decay_at.iter().filter(|&&at| at <= fraction).count();
                let lr = spec.lr * spec.lr_decay.powi(decays as i32);
                let (b, t, d) = batch.dim();
                let mut noisy = batch.clone();
                for bi in 0..b {
                    for ti in 0..t - 1 {
                        if self.rng.random::<f64>() < spec.noise_probability {
                            for di in 0..d {
                                let z: f64 = StandardNormal.sample(&mut self.rng);
                                noisy[[bi, ti, di]] += (z * std) as f32;
                            }
                        }
                    }
                }
                let Nets::Erd { net, opt } = &mut self.nets else { unreachable!("ERD nets") };
                let mut state = net.zero_state(b);
                let mut outputs = Vec::with_capacity(t - 1);
                for ti in 0..t - 1 {
                    if ti > 0 && ti.is_multiple_of(spec.tbptt) {
                        detach_state(&mut state);
                    }
                    outputs.push(net.step(&constant_frame(&noisy, ti), &mut state));
                }
                let target = constant(batch.slice(s![.., 1.., ..]).to_owned());
                let objective =
                    Tensor::stack(&outputs, 1).sub(&target).square().sum_all().div_scalar(b as f32);
                let value = finite(step, "ERD loss", scalar(&objective), &self.last_checkpoint)?;
                let grads = objective.backward_wrt(&net.parameter_tensors());
                let (clipped, norm) = clip_grad_norm(&grads, spec.clip_norm);
                opt.set_lr(lr);
                opt.step(&clipped);
                let mut log = BaselineStepLog::new(step, "erd", lr);
                log.loss = Some(value / ((t - 1) * d) as f64);
                log.grad_norm = Some(norm);
                log.noise_std = Some(std);
                log
            }
            ModelSpec::AcLstm(spec) => {
                let batch = self.real_batch();
                let (b, t, d) = batch.dim();
                let Nets::AcLstm { net, opt } = &mut self.nets else { unreachable!("acLSTM nets") };
                let mut state = net.zero_state(b);
                let mut outputs: Vec<Tensor<f32>> = Vec::with_capacity(t - 1);
                let period = spec.ground_truth_len + spec.condition_len;
                for ti in 0..t - 1 {
                    let input = match outputs.last() {
                        Some(previous) if ti % period >= spec.ground_truth_len => previous.clone(),
                        _ => constant_frame(&batch, ti),
                    };
                    outputs.push(net.step(&input, &mut state));
                }
                let target = constant(batch.slice(s![.., 1.., ..]).to_owned());
                let loss = Tensor::stack(&outputs, 1).sub(&target).square().mean_all();
                let value = finite(step, "acLSTM loss", scalar(&loss), &self.last_checkpoint)?;
                let grads = loss.backward_wrt(&net.parameter_tensors());
                opt.step(&grads);
                let mut log = BaselineStepLog::new(step, "aclstm", spec.lr);
                log.loss = Some(value);
                let _ = d;
                log
            }
            ModelSpec::HpGan(spec) => self.hpgan_step(&spec, step)?,
            ModelSpec::TwoStage(spec) => self.two_stage_step(&spec, step)?,
        };
        self.step = step;
        log.step_time_s = start.elapsed().as_secs_f64();
        Ok(log)
    }

    fn hpgan_step(&mut self, spec: &HpGanSpec, step: u64) -> Result<BaselineStepLog> {
        let seed_len = self.config.training.seed_len;
        let batch_size = self.config.training.batch_size;
        let mut stats = CriticStats::default();
        for _ in 0..spec.n_critic {
            let real = self.real_batch();
            let inputs = real.slice(s![.., ..seed_len, ..]).to_owned();
            let z = uniform(&[batch_size, spec.noise_dim], spec.noise_range, &mut self.rng);
            let Nets::HpGan { g, d, opt_d, .. } = &mut self.nets else { unreachable!("HP-GAN nets") };
            let predicted = no_grad(|| g.forward(&constant(inputs.clone()), &z, spec.pred_len));
            let predicted: Array3<f32> = predicted.to_array().into_dimensionality().expect("(B, P, D)");
            let fake = concat_time(&[inputs, predicted]);
            let params = d.parameter_tensors();
            let critic = |x: &Tensor<f32>| d.forward(x);
            let one = critic_update(
                &critic,
                &params,
                opt_d,
                real,
                fake,
                spec.penalty,
                spec.gp_weight,
                &mut self.rng,
                step,
                &self.last_checkpoint,
            )?;
            stats.accumulate(one, spec.n_critic);
        }
        let (mut loss_g, mut consistency, mut bone) = (0.0, 0.0, 0.0);
        for _ in 0..spec.n_generator {
            let real = self.real_batch();
            let inputs = constant(real.slice(s![.., ..seed_len, ..]).to_owned());
            let last = constant(real.slice(s![.., seed_len - 1..seed_len, ..]).to_owned());
            let z = uniform(&[batch_size, spec.noise_dim], spec.noise_range, &mut self.rng);
            let Nets::HpGan { g, d, opt_g, .. } = &mut self.nets else { unreachable!("HP-GAN nets") };
            let predicted = g.forward(&inputs, &z, spec.pred_len);
            let adversarial = d.forward(&Tensor::concat(&[inputs, predicted.clone()], 1)).mean_all().neg();
            let path = Tensor::concat(&[last.clone(), predicted.clone()], 1);
            let len = path.shape()[1];
            let change = path.slice(1, 1, len, 1).sub(&path.slice(1, 0, len - 1, 1)).abs().mean_all();
            let floor = spec.consistency_floor as f32;
            let consistency_term = change.sub_scalar(floor).relu().add_scalar(floor);
            let reference = bone_lengths(&last, self.channels, &self.bones).detach();
            let lengths = bone_lengths(&predicted, self.channels, &self.bones);
            let bone_term = lengths.sub(&reference).abs().div(&reference).sum(&[2], false).mean_all();
            let loss = adversarial
                .add(&consistency_term.mul_scalar(spec.consistency_weight as f32))
                .add(&bone_term.mul_scalar(spec.bone_weight as f32));
            let value = finite(step, "generator loss", scalar(&loss), &self.last_checkpoint)?;
            let grads = loss.backward_wrt(&g.parameter_tensors());
            opt_g.step(&grads);
            let w = 1.0 / spec.n_generator as f64;
            loss_g += value * w;
            consistency += scalar(&consistency_term) * w;
            bone += scalar(&bone_term) * w;
        }
        let mut log = BaselineStepLog::new(step, "hpgan", spec.lr_generator);
        log.critic_loss = Some(stats.loss);
        log.wasserstein = Some(stats.wasserstein);
        log.gradient_penalty = Some(stats.penalty);
        log.grad_norm = Some(stats.grad_norm);
        log.generator_loss = Some(loss_g);
        log.consistency_loss = Some(consistency);
        log.bone_loss = Some(bone);
        Ok(log)
    }

    /// The number of steps Two-Stage spends on the pose GAN.
    pub fn pose_steps(&self) -> u64 {
        match &self.config.model {
            ModelSpec::TwoStage(spec) => pose_steps(spec, self.config.training.steps),
            _ => 0,
        }
    }

    fn two_stage_step(&mut self, spec: &TwoStageSpec, step: u64) -> Result<BaselineStepLog> {
        let batch_size = self.config.training.batch_size;
        let pose_stage = self.step < pose_steps(spec, self.config.training.steps);
        let mut stats = CriticStats::default();
        let mut log;
        if pose_stage {
            if let Nets::TwoStage { pose_g, .. } = &mut self.nets {
                pose_g.set_training(true);
            }
            for _ in 0..spec.n_critic {
                let clips = self.real_batch();
                let (b, t, d) = clips.dim();
                let mut real = Array3::zeros((b, 1, d));
                for bi in 0..b {
                    let ti = self.rng.random_range(0..t);
                    real.slice_mut(s![bi, 0, ..]).assign(&clips.slice(s![bi, ti, ..]));
                }
                let z = uniform(&[b, spec.pose_noise_dim], 1.0, &mut self.rng);
                let Nets::TwoStage { pose_g, pose_d, opt_pose_d, .. } = &mut self.nets else {
                    unreachable!("Two-Stage nets")
                };
                let fake = no_grad(|| pose_g.forward(&z)).to_array().into_shape_with_order((b, 1, d));
                let fake = fake.expect("(B, 1, D)");
                let params = pose_d.parameter_tensors();
                let critic = |x: &Tensor<f32>| pose_d.forward(x);
                let one = critic_update(
                    &critic,
                    &params,
                    opt_pose_d,
                    real,
                    fake,
                    PenaltyMode::PerSample,
                    spec.gp_weight,
                    &mut self.rng,
                    step,
                    &self.last_checkpoint,
                )?;
                stats.accumulate(one, spec.n_critic);
            }
            let z = uniform(&[batch_size, spec.pose_noise_dim], 1.0, &mut self.rng);
            let Nets::TwoStage { pose_g, pose_d, opt_pose_g, .. } = &mut self.nets else {
                unreachable!("Two-Stage nets")
            };
            let fake = pose_g.forward(&z).unsqueeze(1);
            let loss = pose_d.forward(&fake).mean_all().neg();
            let value = finite(step, "pose generator loss", scalar(&loss), &self.last_checkpoint)?;
            let grads = loss.backward_wrt(&pose_g.parameter_tensors());
            opt_pose_g.step(&grads);
            log = BaselineStepLog::new(step, "pose", spec.lr);
            log.generator_loss = Some(value);
        } else {
            if let Nets::TwoStage { pose_g, .. } = &mut self.nets {
                pose_g.set_training(false);
            }
            for _ in 0..spec.n_critic {
                let real = self.real_batch();
                let (b, t, _) = real.dim();
                let z0 = uniform(&[b, spec.pose_noise_dim], 1.0, &mut self.rng);
                let noise = normal(&[b, t - 1, spec.seq_noise_dim], &mut self.rng);
                let Nets::TwoStage { pose_g, seq_g, seq_d, opt_seq_d, .. } = &mut self.nets else {
                    unreachable!("Two-Stage nets")
                };
                let fake = no_grad(|| seq_g.forward(pose_g, &z0, &noise));
                let fake: Array3<f32> = fake.to_array().into_dimensionality().expect("(B, T, D)");
                let params = seq_d.parameter_tensors();
                let critic = |x: &Tensor<f32>| seq_d.forward(x);
                let one = critic_update(
                    &critic,
                    &params,
                    opt_seq_d,
                    real,
                    fake,
                    PenaltyMode::PerSample,
                    spec.gp_weight,
                    &mut self.rng,
                    step,
                    &self.last_checkpoint,
                )?;
                stats.accumulate(one, spec.n_critic);
            }
            let t = self.config.data.seq_len;
            let z0 = uniform(&[batch_size, spec.pose_noise_dim], 1.0, &mut self.rng);
            let noise = normal(&[batch_size, t - 1, spec.seq_noise_dim], &mut self.rng);
            let Nets::TwoStage { pose_g, seq_g, seq_d, opt_seq_g, .. } = &mut self.nets else {
                unreachable!("Two-Stage nets")
            };
            let loss = seq_d.forward(&seq_g.forward(pose_g, &z0, &noise)).mean_all().neg();
            let value = finite(step, "sequence generator loss", scalar(&loss), &self.last_checkpoint)?;
            let grads = loss.backward_wrt(&seq_g.parameter_tensors());
            opt_seq_g.step(&grads);
            log = BaselineStepLog::new(step, "sequence", spec.lr);
            log.generator_loss = Some(value);
        }
        log.critic_loss = Some(stats.loss);
        log.wasserstein = Some(stats.wasserstein);
        log.gradient_penalty = Some(stats.penalty);
        log.grad_norm = Some(stats.grad_norm);
        Ok(log)
    }

    /// Writes a checkpoint into the run folder (atomically), points `checkpoints/latest` at it and
    /// prunes old ones; returns its path. Fails without a run folder.
    pub fn save_checkpoint(&mut self) -> Result<PathBuf> {
        let dir = self.run_dir.clone().ok_or_else(|| {
            TrainError::config("run", "this trainer has no run folder to write checkpoints to")
        })?;
        let keep = self.config.training.keep_checkpoints;
        let path = commit_checkpoint(&dir, self.step, keep, |path| {
            state::save(path, &self.nets, &self.rng, self.step)
        })?;
        self.last_checkpoint = Some(path.clone());
        Ok(path)
    }

    /// Restores networks, optimizers, random generator and step from a checkpoint.
    pub fn load_checkpoint(&mut self, path: &Path) -> Result<()> {
        let (step, rng) = state::load(path, &mut self.nets)?;
        self.step = step;
        self.rng = rng;
        self.last_checkpoint = Some(path.to_path_buf());
        Ok(())
    }

    /// Trains until `training.steps` are done (see [`BaselineTrainer::run_steps`]).
    pub fn run(&mut self, show_progress: bool) -> Result<()> {
        let remaining = self.config.training.steps.saturating_sub(self.step);
        self.run_steps(remaining, show_progress).map(|_| ())
    }

    /// Trains `n` more steps (at most up to `training.steps`), appending each step's log line,
    /// checkpointing every `checkpoint_every` steps and when it stops, with a progress bar and ETA
    /// when `show_progress`. A NaN or infinite loss stops training with
    /// [`TrainError::NonFiniteLoss`], leaving the last good checkpoint in place.
    pub fn run_steps(&mut self, n: u64, show_progress: bool) -> Result<Vec<BaselineStepLog>> {
        let total = self.config.training.steps;
        let stop = (self.step + n).min(total);
        crate::run_loop::run_steps(self, stop, total, show_progress)
    }

    /// The normaliser of the training data.
    pub fn normalizer(&self) -> Normalizer {
        self.pool.normalizer()
    }
}

impl crate::run_loop::StepTrainer for BaselineTrainer {
    type Log = BaselineStepLog;

    fn steps_done(&self) -> u64 {
        self.step
    }

    fn train_one(&mut self) -> Result<BaselineStepLog> {
        self.train_step().map_err(|e| {
            with_run_advice(
                e,
                self.run_dir.as_deref(),
                baseline_files::BASELINE_CONFIG,
                "the model's lr fields",
            )
        })
    }

    fn folder(&self) -> Option<&Path> {
        self.run_dir.as_deref()
    }

    fn message(log: &BaselineStepLog) -> String {
        match (log.loss, log.wasserstein, log.generator_loss) {
            (Some(loss), _, _) => format!("{} loss {loss:.5}", log.stage),
            (None, Some(w), Some(g)) => format!("{} W {w:.4}  G {g:.4}", log.stage),
            _ => log.stage.clone(),
        }
    }

    fn checkpoint_every(&self) -> u64 {
        self.config.training.checkpoint_every
    }

    fn checkpoint(&mut self) -> Result<()> {
        self.save_checkpoint().map(|_| ())
    }
}

/// Steps of the pose stage of Two-Stage out of `steps`.
fn pose_steps(spec: &TwoStageSpec, steps: u64) -> u64 {
    (steps as f64 * spec.pose_fraction).round() as u64
}

/// The mean over `(c, v)` of the standard deviation over clips and frames.
fn mean_std(pool: &ClipPool) -> f64 {
    let clips = pool.clips();
    let (n, c, t, v) = clips.dim();
    let count = (n * t) as f64;
    let mut total = 0.0;
    for ci in 0..c {
        for vi in 0..v {
            let values = clips.slice(s![.., ci, .., vi]);
            let mean = values.iter().map(|&x| f64::from(x)).sum::<f64>() / count;
            let var = values.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / count;
            total += var.sqrt();
        }
    }
    total / (c * v) as f64
}
