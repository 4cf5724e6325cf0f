//! The Table 2 baselines: configuration, sizes, generation shapes and lengths, determinism, exact
//! resume and learning on the synthetic data.

mod common;

use std::path::Path;

use anyhow::Result;
use common::TempDir;
use csgn_train::TrainError;
use csgn_train::baselines::state::Nets;
use csgn_train::baselines::{
    BaselineConfig, BaselineKind, BaselineModel, BaselineStepLog, BaselineTrainer, ModelSpec, PenaltyMode,
    is_baseline_run,
};
use csgn_train::config::SkeletonSection;
use csgn_train::data::DataSource;
use csgn_train::trainer::files;
use rand::SeedableRng;

fn tiny(kind: BaselineKind, parent: &Path, name: &str) -> BaselineConfig {
    let mut config = BaselineConfig::preset(
        kind,
        "tiny",
        DataSource::Synthetic { n_clips: 32, seed: 7, noise: false },
        SkeletonSection { name: "ntu25".into() },
        parent.to_path_buf(),
        name.to_string(),
        3,
    )
    .expect("the tiny preset is valid");
    config.training.batch_size = 4;
    config
}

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
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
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
    let mut config = tiny(BaselineKind::HpGan, &tmp.0, "x");
    config.data.seq_len = 31;
    let err = config.validate().unwrap_err();
    assert!(matches!(&err, TrainError::InvalidConfig { field, .. } if field == "data.seq_len"), "{err}");
    let mut config = tiny(BaselineKind::Erd, &tmp.0, "x");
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

/// Parameter counts at paper size on each original's frame size against BASELINES.md, and the small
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
    let mut config = tiny(kind, &tmp.0, name);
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
                assert_eq!(fixed, 16);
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
    let mut straight_config = tiny(kind, &tmp.0, "straight");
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
    let mut config = tiny(BaselineKind::HpGan, Path::new("unused"), "x");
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
        let mut config = tiny(kind, Path::new("unused"), "x");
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
