//! The Table 2 baselines: configuration, sizes, generation shapes and lengths, determinism, exact
//! resume and learning on the synthetic data.

mod common;

use std::path::Path;

use anyhow::Result;
use common::{TempDir, tiny_baseline};
use csgn_nn::nn::Module;
use csgn_nn::{Tensor, no_grad};
use csgn_train::TrainError;
use csgn_train::baselines::state::Nets;
use csgn_train::baselines::{
    BaselineConfig, BaselineKind, BaselineModel, BaselineStepLog, BaselineTrainer, ModelSpec, PenaltyMode,
    is_baseline_run,
};
use csgn_train::baselines::{from_frames, to_frames};
use csgn_train::config::SkeletonSection;
use csgn_train::data::DataSource;
use csgn_train::diagnostics::{DataReference, SampleDiagnostics};
use csgn_train::run_folder::files;
use ndarray::{Array2, Array3, Axis, s};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn values(nets: &Nets) -> Vec<(String, Vec<u32>)> {
    let mut out = Vec::new();
    for (prefix, module, _) in nets.parts() {
        for (name, p) in module.parameters() {
            out.push((format!("{prefix}.{name}"), p.tensor().to_vec().iter().map(|v| v.to_bits()).collect()));
        }
        for (name, b) in module.buffers() {
            out.push((format!("{prefix}.buffer.{name}"), b.get().iter().map(|v| v.to_bits()).collect()));
        }
    }
    out
}

fn count(kind: BaselineKind, preset: &str, dim: usize) -> Vec<(&'static str, usize)> {
    let config = BaselineConfig::preset(
        kind,
        preset,
        DataSource::Synthetic { n_clips: 1, seed: 0, noise: false },
        SkeletonSection { name: "ntu25".into() },
        "runs".into(),
        "x".into(),
        0,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    Nets::build(&config, dim, &mut rng).parameter_counts()
}

#[test]
fn names_parse_and_print() {
    for kind in BaselineKind::ALL {
        assert_eq!(kind.name().parse::<BaselineKind>().unwrap(), kind);
        assert_eq!(kind.to_string(), kind.name());
    }
    assert!(matches!("lstm".parse::<BaselineKind>(), Err(TrainError::InvalidConfig { .. })));
}

#[test]
fn presets_validate_and_round_trip_through_toml() {
    for kind in BaselineKind::ALL {
        for preset in ["paper", "small", "tiny"] {
            let text = BaselineConfig::example(kind, preset).unwrap();
            let parsed = BaselineConfig::from_toml_str(&text, Path::new("<example>")).unwrap();
            assert_eq!(parsed.kind(), kind);
            assert_eq!(
                parsed.to_toml_string(),
                BaselineConfig::from_toml_str(&parsed.to_toml_string(), Path::new("x"))
                    .unwrap()
                    .to_toml_string()
            );
        }
    }
    let bad = BaselineConfig::preset(
        BaselineKind::Erd,
        "huge",
        DataSource::Synthetic { n_clips: 1, seed: 0, noise: false },
        SkeletonSection { name: "ntu25".into() },
        "runs".into(),
        "x".into(),
        0,
    );
    assert!(matches!(bad, Err(TrainError::InvalidConfig { field, .. }) if field == "preset"));
}

#[test]
fn invalid_fields_are_named() {
    let tmp = TempDir::new("baseline-invalid");
    let mut config = tiny_baseline(BaselineKind::HpGan, &tmp.0, "x");
    config.data.seq_len = 31;
    let err = config.validate().unwrap_err();
    assert!(matches!(&err, TrainError::InvalidConfig { field, .. } if field == "data.seq_len"), "{err}");
    let mut config = tiny_baseline(BaselineKind::Erd, &tmp.0, "x");
    if let ModelSpec::Erd(spec) = &mut config.model {
        spec.noise_schedule.push((1.5, 0.1));
    }
    let err = config.validate().unwrap_err();
    assert!(
        matches!(&err, TrainError::InvalidConfig { field, .. } if field == "model.noise_schedule"),
        "{err}"
    );
    let text =
        BaselineConfig::example(BaselineKind::AcLstm, "tiny").unwrap().replace("layers = 3", "layerz = 3");
    let err = BaselineConfig::from_toml_str(&text, Path::new("ac.toml")).unwrap_err();
    assert!(err.to_string().contains("ac.toml") && err.to_string().contains("layerz"), "{err}");
}

/// Parameter counts at paper size on each original's frame size against the originals (docs/baselines.md), and the small
/// presets on NTU-25 positions.
#[test]
fn paper_and_small_sizes_match_the_reference() {
    let total = |c: &[(&str, usize)]| c.iter().map(|x| x.1).sum::<usize>() as f64;
    let within = |value: f64, reference: f64, tolerance: f64| (value / reference - 1.0).abs() < tolerance;
    let erd = total(&count(BaselineKind::Erd, "paper", 99));
    assert!(within(erd, 17.4e6, 0.01), "ERD paper {erd}");
    let aclstm = total(&count(BaselineKind::AcLstm, "paper", 57 * 3));
    assert!(within(aclstm, 21.9e6, 0.01), "acLSTM paper {aclstm}");
    let hpgan = count(BaselineKind::HpGan, "paper", 75)[0].1 as f64;
    assert!(within(hpgan, 20.2e6, 0.02), "HP-GAN generator paper {hpgan}");
    let erd_small = total(&count(BaselineKind::Erd, "small", 75));
    assert!(within(erd_small, 1.15e6, 0.01), "ERD small {erd_small}");
    let aclstm_small = total(&count(BaselineKind::AcLstm, "small", 75));
    assert!(within(aclstm_small, 1.41e6, 0.01), "acLSTM small {aclstm_small}");
}

fn train(kind: BaselineKind, tmp: &TempDir, name: &str, steps: usize) -> Result<BaselineModel> {
    let mut config = tiny_baseline(kind, &tmp.0, name);
    config.set_steps(steps);
    let mut trainer = BaselineTrainer::new(config)?;
    trainer.run(false)?;
    assert!(is_baseline_run(trainer.run_dir()));
    Ok(BaselineModel::load(trainer.run_dir())?)
}

#[test]
fn generation_shapes_lengths_and_seeds() -> Result<()> {
    let tmp = TempDir::new("baseline-generate");
    for kind in BaselineKind::ALL {
        let model = train(kind, &tmp, kind.name(), 2)?;
        assert_eq!(model.kind(), kind);
        assert_eq!(model.seed_len(), 10);
        let seeds = model.seed_clips(3, 5)?;
        assert_eq!(seeds.shape(), &[3, 3, 10, 25]);
        let n_frames = match model.fixed_length() {
            Some(fixed) => {
                assert_eq!(kind, BaselineKind::TwoStage);
                // The tiny preset's fixed length is the evaluation snippet (32 frames).
                assert_eq!(fixed, 32);
                let too_long = model.generate(seeds.view(), fixed + 1, 0);
                assert!(matches!(too_long, Err(TrainError::BadData { .. })));
                fixed
            }
            // Longer than the training window and not a multiple of HP-GAN's 20-frame windows.
            None => 75,
        };
        let a = model.generate(seeds.view(), n_frames, 11)?;
        assert_eq!(a.shape(), &[3, 3, n_frames, 25], "{kind}");
        assert!(a.iter().all(|x| x.is_finite()), "{kind}");
        let b = model.generate(seeds.view(), n_frames, 11)?;
        assert!(a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits()), "{kind} reproduces");
        let c = model.generate(seeds.view(), n_frames, 12)?;
        let differs = a.iter().zip(c.iter()).any(|(x, y)| x != y);
        match kind {
            // ERD and acLSTM are deterministic given the seed frames.
            BaselineKind::Erd | BaselineKind::AcLstm => assert!(!differs, "{kind} ignores the noise seed"),
            BaselineKind::HpGan | BaselineKind::TwoStage => {
                assert!(differs, "{kind} draws noise from the seed")
            }
        }
        // A batch of one gives the first row of the larger batch (noise streams are per sequence index).
        let one = model.generate(seeds.slice(ndarray::s![0..1, .., .., ..]), n_frames, 11)?;
        let row = a.slice(ndarray::s![0..1, .., .., ..]);
        assert!(one.iter().zip(row.iter()).all(|(x, y)| (x - y).abs() < 1e-4), "{kind} batch independence");
        let wrong = model.generate(seeds.slice(ndarray::s![.., .., .., ..24]), 5, 0);
        assert!(matches!(wrong, Err(TrainError::BadData { .. })), "{kind} rejects a wrong joint count");
    }
    Ok(())
}

/// Closed-loop rollouts of ERD and acLSTM continue from the seed: the first generated frame is near
/// the last seed frame once trained a little (both start from the seed's own origin).
#[test]
fn rollouts_are_in_the_seed_frame_of_reference() -> Result<()> {
    let tmp = TempDir::new("baseline-origin");
    let model = train(BaselineKind::AcLstm, &tmp, "ac", 2)?;
    let mut seeds = model.seed_clips(2, 1)?;
    let shifted_seeds = {
        let mut s = seeds.clone();
        s.slice_mut(ndarray::s![.., 0, .., ..]).mapv_inplace(|x| x + 10.0);
        s
    };
    let a = model.generate(seeds.view(), 20, 0)?;
    let b = model.generate(shifted_seeds.view(), 20, 0)?;
    // Translating the seed translates the rollout (the normaliser removes the seed's root position).
    for (x, y) in a.slice(ndarray::s![.., 0, .., ..]).iter().zip(b.slice(ndarray::s![.., 0, .., ..]).iter()) {
        assert!((y - x - 10.0).abs() < 1e-3, "{x} {y}");
    }
    seeds.fill(f32::NAN);
    assert!(model.generate(seeds.view(), 5, 0).is_err());
    Ok(())
}

fn resume_case(kind: BaselineKind, total: u64, first: u64) -> Result<()> {
    let tmp = TempDir::new(&format!("baseline-resume-{kind}"));
    let mut straight_config = tiny_baseline(kind, &tmp.0, "straight");
    straight_config.training.steps = total;
    straight_config.training.checkpoint_every = 100;
    let mut split_config = straight_config.clone();
    split_config.run.name = "split".into();
    let mut straight = BaselineTrainer::new(straight_config)?;
    let straight_logs = straight.run_steps(total, false)?;
    {
        let mut part = BaselineTrainer::new(split_config)?;
        part.run_steps(first, false)?;
        assert_eq!(part.step(), first);
    }
    let dir = tmp.0.join("split");
    let mut resumed = BaselineTrainer::resume(&dir)?;
    assert_eq!(resumed.step(), first);
    let resumed_logs = resumed.run_steps(total, false)?;
    assert_eq!(resumed.step(), total);
    let (a, b) = (values(straight.nets()), values(resumed.nets()));
    assert_eq!(a.len(), b.len());
    for ((name_a, va), (name_b, vb)) in a.iter().zip(&b) {
        assert_eq!(name_a, name_b);
        assert!(va == vb, "{kind}: {name_a} differs between the straight and the resumed run");
    }
    let key = |l: &BaselineStepLog| {
        (
            l.step,
            l.loss.map(f64::to_bits),
            l.critic_loss.map(f64::to_bits),
            l.generator_loss.map(f64::to_bits),
        )
    };
    for (x, y) in straight_logs[first as usize..].iter().zip(&resumed_logs) {
        assert_eq!(key(x), key(y), "{kind}");
    }
    let log = std::fs::read_to_string(dir.join(files::LOG))?;
    assert_eq!(log.lines().count(), total as usize);
    Ok(())
}

#[test]
fn resume_is_bitwise_exact_erd() -> Result<()> {
    resume_case(BaselineKind::Erd, 4, 2)
}

#[test]
fn resume_is_bitwise_exact_aclstm() -> Result<()> {
    resume_case(BaselineKind::AcLstm, 4, 2)
}

#[test]
fn resume_is_bitwise_exact_hpgan() -> Result<()> {
    resume_case(BaselineKind::HpGan, 4, 2)
}

/// Two-Stage's split falls inside the pose stage (pose steps 1..3, sequence steps 4..6).
#[test]
fn resume_is_bitwise_exact_two_stage() -> Result<()> {
    resume_case(BaselineKind::TwoStage, 6, 2)
}

#[test]
fn penalty_modes_both_train() -> Result<()> {
    let mut config = tiny_baseline(BaselineKind::HpGan, Path::new("unused"), "x");
    if let ModelSpec::HpGan(spec) = &mut config.model {
        spec.penalty = PenaltyMode::PerFrame;
    }
    config.set_steps(2);
    let mut trainer = BaselineTrainer::in_memory(config)?;
    let logs = trainer.run_steps(2, false)?;
    assert!(logs.iter().all(|l| l.gradient_penalty.is_some_and(f64::is_finite)));
    Ok(())
}

/// Training time per epoch at the small preset (512 synthetic clips; an epoch is `512 / batch` steps),
/// from the mean of 2 measured steps after a warm-up step. Ignored: minutes on 2 cores, and timings
/// are not assertions. `cargo test -p csgn-train --test baselines -- --ignored --nocapture`.
#[test]
#[ignore]
fn epoch_times_small_preset() -> Result<()> {
    let n_clips = 512;
    println!(
        "{:<10} {:>9} {:>6} {:>6} {:>7} {:>9} {:>9}",
        "model", "params", "batch", "window", "steps", "s/step", "s/epoch"
    );
    for kind in BaselineKind::ALL {
        let mut config = BaselineConfig::preset(
            kind,
            "small",
            DataSource::Synthetic { n_clips, seed: 7, noise: false },
            SkeletonSection { name: "ntu25".into() },
            std::env::temp_dir(),
            "unused".into(),
            1,
        )?;
        config.set_steps(100);
        if let ModelSpec::TwoStage(spec) = &mut config.model {
            // The sequence stage (the costlier per step).
            spec.pose_fraction = 0.0;
        }
        let (batch, window) = (config.training.batch_size, config.data.seq_len);
        let mut trainer = BaselineTrainer::in_memory(config)?;
        trainer.train_step()?;
        let per_step = (trainer.train_step()?.step_time_s + trainer.train_step()?.step_time_s) / 2.0;
        let steps = n_clips.div_ceil(batch);
        let params: usize = trainer.parameter_counts().iter().map(|x| x.1).sum();
        println!(
            "{:<10} {:>8.2}M {:>6} {:>6} {:>7} {:>9.3} {:>9.1}",
            kind.paper_name(),
            params as f64 / 1e6,
            batch,
            window,
            steps,
            per_step,
            per_step * steps as f64
        );
    }
    Ok(())
}

/// ERD and acLSTM learn on the synthetic data: over 40 tiny steps the mean loss of the last 5 steps
/// falls below 0.8 of the first 5 (measured ratios are printed; see the report for the values).
#[test]
fn regression_losses_fall() -> Result<()> {
    for kind in [BaselineKind::Erd, BaselineKind::AcLstm] {
        let mut config = tiny_baseline(kind, Path::new("unused"), "x");
        config.set_steps(40);
        let mut trainer = BaselineTrainer::in_memory(config)?;
        let logs = trainer.run_steps(40, false)?;
        let mean = |l: &[BaselineStepLog]| l.iter().map(|x| x.loss.unwrap()).sum::<f64>() / l.len() as f64;
        let (first, last) = (mean(&logs[..5]), mean(&logs[35..]));
        println!("{kind}: first {first:.5} last {last:.5} ratio {:.3}", last / first);
        assert!(last < 0.8 * first, "{kind}: loss {first} -> {last}");
    }
    Ok(())
}

/// What a generator's samples look like against the training clips, in network units: the
/// bone-length error (mean `|l - L| / L` against the data's mean bone lengths; 0.07 on the synthetic
/// clips themselves), the mean RMS distance of root-relative poses to the data's mean root-relative
/// pose (0.22 on the clips), and the mean joint speed over the data's (1 on the clips; 0 for single
/// poses, which do not move).
#[derive(Debug, Clone, Copy)]
struct SampleStats {
    bone_error: f64,
    pose_distance: f64,
    speed_ratio: f64,
}

/// The training clips' statistics that samples are measured against.
struct DataStats {
    bones: Vec<(usize, usize)>,
    reference: DataReference,
    mean_pose: Array2<f64>,
    channels: usize,
    joints: usize,
}

impl DataStats {
    fn of(trainer: &BaselineTrainer) -> Result<DataStats> {
        let bones = trainer.config().skeleton.build()?.edges().to_vec();
        let clips = trainer.pool().clips();
        let (n, channels, t, joints) = clips.dim();
        let mut mean_pose = Array2::zeros((channels, joints));
        for clip in clips.outer_iter() {
            for frame in clip.axis_iter(Axis(1)) {
                for c in 0..channels {
                    for v in 0..joints {
                        mean_pose[[c, v]] += f64::from(frame[[c, v]] - frame[[c, 0]]) / (n * t) as f64;
                    }
                }
            }
        }
        Ok(DataStats { reference: DataReference::of(clips, &bones), bones, mean_pose, channels, joints })
    }

    /// Statistics of frame sequences `(B, T, D)`.
    fn measure(&self, frames: Array3<f32>) -> SampleStats {
        let clips = from_frames(frames, self.channels, self.joints);
        let diagnostics = SampleDiagnostics::of(clips.view(), &self.bones, &self.reference);
        let (n, channels, t, joints) = clips.dim();
        let mut total = 0.0;
        for clip in clips.outer_iter() {
            for frame in clip.axis_iter(Axis(1)) {
                let mut squares = 0.0;
                for c in 0..channels {
                    for v in 0..joints {
                        squares +=
                            (f64::from(frame[[c, v]] - frame[[c, 0]]) - self.mean_pose[[c, v]]).powi(2);
                    }
                }
                total += (squares / joints as f64).sqrt();
            }
        }
        SampleStats {
            bone_error: diagnostics.bone_length_error,
            pose_distance: total / (n * t) as f64,
            speed_ratio: diagnostics.speed_ratio,
        }
    }
}

/// Samples evaluated on: 64 sequences, with their real clips and noise drawn from one fixed seed so that
/// every evaluation of a run sees the same inputs.
const EVAL_SAMPLES: usize = 64;

fn uniform_noise(shape: &[usize], range: f64, rng: &mut ChaCha8Rng) -> Tensor<f32> {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| ((rng.random::<f64>() * 2.0 - 1.0) * range) as f32).collect();
    Tensor::from_vec(values, shape).expect("the values fill the shape")
}

/// HP-GAN's predictions (B, pred_len, D) after the first `seed_len` frames of real clips.
fn hpgan_samples(trainer: &BaselineTrainer) -> Array3<f32> {
    let (Nets::HpGan { g, .. }, ModelSpec::HpGan(spec)) = (trainer.nets(), &trainer.config().model) else {
        panic!("an HP-GAN trainer");
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1234);
    let real = to_frames(trainer.pool().sample_batch(EVAL_SAMPLES, &mut rng).view());
    let inputs = real.slice(s![.., ..trainer.config().training.seed_len, ..]).to_owned();
    let z = uniform_noise(&[EVAL_SAMPLES, spec.noise_dim], spec.noise_range, &mut rng);
    let predicted = no_grad(|| g.forward(&Tensor::from_array(inputs.into_dyn()), &z, spec.pred_len));
    predicted.to_array().into_dimensionality().expect("(B, P, D)")
}

/// Two-Stage's single poses `(B, 1, D)` and sequences `(B, T, D)`, with the pose generator's batch
/// norm in evaluation mode as generation uses it.
fn two_stage_samples(trainer: &BaselineTrainer) -> (Array3<f32>, Array3<f32>) {
    let mut nets = trainer.nets().clone();
    let (Nets::TwoStage { pose_g, seq_g, .. }, ModelSpec::TwoStage(spec)) =
        (&mut nets, &trainer.config().model)
    else {
        panic!("a Two-Stage trainer");
    };
    pose_g.set_training(false);
    let mut rng = ChaCha8Rng::seed_from_u64(1234);
    let z = uniform_noise(&[EVAL_SAMPLES, spec.pose_noise_dim], 1.0, &mut rng);
    let poses = no_grad(|| pose_g.forward(&z));
    let dim = poses.shape()[1];
    let poses = poses.to_array().into_shape_with_order((EVAL_SAMPLES, 1, dim)).expect("(B, 1, D)");
    let t = trainer.config().data.seq_len;
    let noise = Tensor::randn(&[EVAL_SAMPLES, t - 1, spec.seq_noise_dim], &mut rng);
    let sequences = no_grad(|| seq_g.forward(pose_g, &z, &noise));
    (poses, sequences.to_array().into_dimensionality().expect("(B, T, D)"))
}

/// The mean Wasserstein estimate of each block of `block` steps: `(peak, last)`.
fn wasserstein_peak_and_last(logs: &[BaselineStepLog], block: usize) -> (f64, f64) {
    let means: Vec<f64> = logs
        .chunks(block)
        .map(|c| c.iter().map(|l| l.wasserstein.expect("a GAN step")).sum::<f64>() / c.len() as f64)
        .collect();
    let rounded: Vec<String> = means.iter().map(|w| format!("{w:.2}")).collect();
    println!("    W per {block}-step block: {}", rounded.join(" "));
    (means.iter().copied().fold(f64::NEG_INFINITY, f64::max), *means.last().expect("a block"))
}

fn show(label: &str, before: SampleStats, after: SampleStats) {
    println!(
        "    {label}: bone error {:.3} -> {:.3} ({:.2}x), pose distance {:.3} -> {:.3} ({:.2}x), speed ratio {:.2} -> {:.2}",
        before.bone_error,
        after.bone_error,
        after.bone_error / before.bone_error,
        before.pose_distance,
        after.pose_distance,
        after.pose_distance / before.pose_distance,
        before.speed_ratio,
        after.speed_ratio
    );
}

struct HpGanLearning {
    peak: f64,
    last: f64,
    before: SampleStats,
    after: SampleStats,
}

fn hpgan_learning(seed: u64) -> Result<HpGanLearning> {
    let mut config = tiny_baseline(BaselineKind::HpGan, Path::new("unused"), "x");
    config.run.seed = seed;
    config.training.batch_size = 8;
    config.set_steps(120);
    let mut trainer = BaselineTrainer::in_memory(config)?;
    let data = DataStats::of(&trainer)?;
    let before = data.measure(hpgan_samples(&trainer));
    let logs = trainer.run_steps(120, false)?;
    let after = data.measure(hpgan_samples(&trainer));
    println!("HP-GAN, seed {seed}, 120 steps:");
    let (peak, last) = wasserstein_peak_and_last(&logs, 20);
    show("predictions", before, after);
    Ok(HpGanLearning { peak, last, before, after })
}

/// HP-GAN learns on the synthetic data (tiny preset, batch 8, 120 steps of 5 critic updates and one
/// generator update). Measured with seeds 3, 4, 5, 6 (this test runs seed 3):
/// the critic's Wasserstein estimate per 20-step block peaks at 4.4 to 9.1 and the last block is at
/// -0.35 to 0.83 (at most 0.09 of the peak); against the untrained generator on the same 64 real seeds
/// and noise, the bone-length error of the 20 predicted frames falls from 2.0-2.4 to 0.45-0.79 (0.22 to
/// 0.39 times) and the distance of the poses to the data's mean pose from 0.51-0.62 to 0.13-0.19 (0.24 to
/// 0.37 times). Thresholds: a peak above 1, the last block below half the peak, both statistics
/// below 0.6 times the untrained generator's.
#[test]
fn hpgan_learns() -> Result<()> {
    let m = hpgan_learning(3)?;
    assert!(m.peak > 1.0, "HP-GAN: the critic never separated data and samples (peak W {})", m.peak);
    assert!(m.last < 0.5 * m.peak, "HP-GAN: W {} in the last block against the peak {}", m.last, m.peak);
    assert!(
        m.after.bone_error < 0.6 * m.before.bone_error,
        "HP-GAN bone error {:?} -> {:?}",
        m.before,
        m.after
    );
    assert!(
        m.after.pose_distance < 0.6 * m.before.pose_distance,
        "HP-GAN pose distance {:?} -> {:?}",
        m.before,
        m.after
    );
    Ok(())
}

struct TwoStageLearning {
    pose_peak: f64,
    pose_last: f64,
    pose_before: SampleStats,
    pose_after: SampleStats,
    seq_peak: f64,
    seq_before: SampleStats,
    seq_after: SampleStats,
}

const POSE_STEPS: usize = 400;
const SEQUENCE_STEPS: usize = 80;

fn two_stage_learning(seed: u64) -> Result<TwoStageLearning> {
    let mut config = tiny_baseline(BaselineKind::TwoStage, Path::new("unused"), "x");
    config.run.seed = seed;
    config.training.batch_size = 8;
    // Half the preset's 32-frame window, so that the sequence stage stays quick.
    config.data.seq_len = 16;
    config.set_steps(POSE_STEPS + SEQUENCE_STEPS);
    if let ModelSpec::TwoStage(spec) = &mut config.model {
        spec.pose_fraction = POSE_STEPS as f64 / (POSE_STEPS + SEQUENCE_STEPS) as f64;
    }
    let mut trainer = BaselineTrainer::in_memory(config)?;
    assert_eq!(trainer.pose_steps(), POSE_STEPS as u64);
    let data = DataStats::of(&trainer)?;
    let (poses, _) = two_stage_samples(&trainer);
    let pose_before = data.measure(poses);
    let pose_logs = trainer.run_steps(POSE_STEPS as u64, false)?;
    assert!(pose_logs.iter().all(|l| l.stage == "pose"));
    let (poses, sequences) = two_stage_samples(&trainer);
    let (pose_after, seq_before) = (data.measure(poses), data.measure(sequences));
    let seq_logs = trainer.run_steps(SEQUENCE_STEPS as u64, false)?;
    assert!(seq_logs.iter().all(|l| l.stage == "sequence"));
    let (poses, sequences) = two_stage_samples(&trainer);
    let seq_after = data.measure(sequences);
    let frozen = data.measure(poses);
    assert_eq!(
        frozen.bone_error.to_bits(),
        pose_after.bone_error.to_bits(),
        "the pose generator stays frozen"
    );
    println!("Two-Stage, seed {seed}, {POSE_STEPS} pose steps then {SEQUENCE_STEPS} sequence steps:");
    let (pose_peak, pose_last) = wasserstein_peak_and_last(&pose_logs, 40);
    show("poses", pose_before, pose_after);
    // The sequence critic's last block is printed, not asserted (see the test's documentation).
    let (seq_peak, _) = wasserstein_peak_and_last(&seq_logs, 20);
    show("sequences", seq_before, seq_after);
    Ok(TwoStageLearning { pose_peak, pose_last, pose_before, pose_after, seq_peak, seq_before, seq_after })
}

/// `|ln(speed ratio)|`: how far the samples' joint speed is from the data's, as a factor.
fn speed_error(stats: SampleStats) -> f64 {
    stats.speed_ratio.ln().abs()
}

/// Two-Stage learns in both stages on the synthetic data (tiny preset with a 16-frame window, batch 8,
/// 400 pose steps then 80 sequence steps, 5 critic updates per step). Measured with seeds 3, 4, 5 (this test runs seed 3):
///
/// - Pose GAN: the Wasserstein estimate per 40-step block peaks at 1.11 to 1.26 and ends at 0.31 to
///   0.37 (0.25 to 0.32 of the peak); against the untrained pose generator (batch norm in evaluation
///   mode, as generation uses it) on the same 64 latents, the bone-length error of single poses falls
///   from 3.0-3.3 to 1.29-1.43 (0.41 to 0.47 times) and the distance to the data's mean pose from
///   0.56-0.62 to 0.32-0.36 (0.55 to 0.62 times).
/// - Sequence GAN (pose generator frozen): against the untrained latent-shift generator on the trained
///   pose generator, the sequences' bone-length error falls from 3.7-6.1 to 1.46-1.70 (0.28 to 0.45
///   times; the untrained shifts walk the latents out of the pose generator's training range), the
///   distance to the mean pose 0.32 to 0.50 times, and the joint speed from 6.2-8.1 times the data's to
///   2.2-2.8 times (`|ln|` of the ratio 0.41 to 0.50 times). The critic separates the two (peak block
///   2.4 to 5.7), but its estimate is no sign of learning here: the frozen pose generator leaves a gap
///   the sequence generator cannot close, and as the critic learns to see it the estimate falls after
///   its peak for seeds 3 and 4 (3.06 -> 2.03, 5.70 -> 2.34) and keeps rising for seed 5 (0.76 -> 2.38
///   in 80 steps, 3.39 at 160) while that seed's samples improve as much as the others'. So only the
///   pose stage's estimate is asserted to fall.
///
/// Thresholds: pose W peak above 0.5 and last block below half of it; pose bone error below 0.6 times
/// and pose distance below 0.75 times the untrained; sequence critic peak above 1; sequence bone error
/// below 0.6 times, pose distance below 0.7 times and speed error below 0.7 times the untrained.
#[test]
fn two_stage_learns_in_both_stages() -> Result<()> {
    let m = two_stage_learning(3)?;
    assert!(m.pose_peak > 0.5, "pose critic never separated poses (peak W {})", m.pose_peak);
    assert!(
        m.pose_last < 0.5 * m.pose_peak,
        "pose W {} in the last block, peak {}",
        m.pose_last,
        m.pose_peak
    );
    let (before, after) = (m.pose_before, m.pose_after);
    assert!(after.bone_error < 0.6 * before.bone_error, "pose bone error {before:?} -> {after:?}");
    assert!(after.pose_distance < 0.75 * before.pose_distance, "pose distance {before:?} -> {after:?}");
    assert!(m.seq_peak > 1.0, "sequence critic never separated sequences (peak W {})", m.seq_peak);
    let (before, after) = (m.seq_before, m.seq_after);
    assert!(after.bone_error < 0.6 * before.bone_error, "sequence bone error {before:?} -> {after:?}");
    assert!(
        after.pose_distance < 0.7 * before.pose_distance,
        "sequence pose distance {before:?} -> {after:?}"
    );
    assert!(speed_error(after) < 0.7 * speed_error(before), "sequence speed {before:?} -> {after:?}");
    Ok(())
}
