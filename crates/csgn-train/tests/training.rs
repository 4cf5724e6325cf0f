//! WGAN-GP training: exact resume, NaN handling, configuration errors, checkpoint errors.

mod common;

use std::fs;

use anyhow::Result;
use common::{TempDir, tiny_config};
use csgn_nn::nn::Module;
use csgn_train::TrainError;
use csgn_train::config::TrainConfig;
use csgn_train::run_folder::{files, latest_checkpoint};
use csgn_train::trainer::Trainer;

fn all_values(trainer: &Trainer) -> Vec<(String, Vec<u32>)> {
    let mut out = Vec::new();
    let nets: [(&str, &dyn Module<f32>); 3] =
        [("g", trainer.generator()), ("d", trainer.critic()), ("h", trainer.inverse())];
    for (prefix, net) in nets {
        for (name, p) in net.parameters() {
            out.push((format!("{prefix}.{name}"), p.tensor().to_vec().iter().map(|v| v.to_bits()).collect()));
        }
        for (name, b) in net.buffers() {
            out.push((format!("{prefix}.buffer.{name}"), b.get().iter().map(|v| v.to_bits()).collect()));
        }
    }
    out
}

#[test]
fn resume_is_bitwise_exact() -> Result<()> {
    let tmp = TempDir::new("resume");
    let n = 3;

    // 2N steps straight.
    let mut straight_config = tiny_config(&tmp.0, "straight");
    straight_config.training.steps = 2 * n;
    straight_config.training.checkpoint_every = n;
    let mut straight = Trainer::new(straight_config.clone(), Some(tmp.0.join("straight")), &[])?;
    let straight_logs = straight.run(false)?;
    assert_eq!(straight.step(), 2 * n);

    // N steps, stop (drop everything), resume from the folder, N more.
    let mut first_config = tiny_config(&tmp.0, "split");
    first_config.training.steps = n;
    first_config.training.checkpoint_every = n;
    let dir = tmp.0.join("split");
    {
        let mut first = Trainer::new(first_config, Some(dir.clone()), &[])?;
        first.run(false)?;
        assert_eq!(first.step(), n);
    }
    // Raise the step target in the run's own configuration, as a user would.
    let config_path = dir.join(files::CONFIG);
    let mut config = TrainConfig::load(&config_path)?;
    config.training.steps = 2 * n;
    fs::write(&config_path, config.to_toml_string())?;
    let mut resumed = Trainer::resume(&dir)?;
    assert_eq!(resumed.step(), n);
    let resumed_logs = resumed.run(false)?;
    assert_eq!(resumed.step(), 2 * n);

    let (a, b) = (all_values(&straight), all_values(&resumed));
    assert_eq!(a.len(), b.len());
    for ((name_a, va), (name_b, vb)) in a.iter().zip(&b) {
        assert_eq!(name_a, name_b);
        assert!(va == vb, "{name_a} differs between the straight and the resumed run");
    }
    // The losses of the second half agree too (they are computed from the same states and batches).
    for (x, y) in straight_logs[n as usize..].iter().zip(&resumed_logs) {
        assert_eq!(x.step, y.step);
        assert_eq!(x.critic_loss.to_bits(), y.critic_loss.to_bits());
        assert_eq!(x.generator_loss.to_bits(), y.generator_loss.to_bits());
    }
    // The log of the resumed run holds each step once.
    let log = fs::read_to_string(dir.join(files::LOG))?;
    assert_eq!(log.lines().count(), 2 * n as usize);
    Ok(())
}

#[test]
fn a_non_finite_loss_stops_training_and_keeps_the_last_good_checkpoint() -> Result<()> {
    let tmp = TempDir::new("nan");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 2;
    config.training.checkpoint_every = 1;
    let dir = tmp.0.join("run");
    Trainer::new(config, Some(dir.clone()), &[])?.run(false)?;
    let good = latest_checkpoint(&dir)?;
    assert!(good.ends_with("step-00000002.npz"));

    // A penalty weight beyond f32's range makes the critic loss infinite (or NaN).
    let config_path = dir.join(files::CONFIG);
    let mut config = TrainConfig::load(&config_path)?;
    config.training.gp_weight = 1e300;
    config.training.steps = 4;
    fs::write(&config_path, config.to_toml_string())?;
    let mut trainer = Trainer::resume(&dir)?;
    let err = trainer.run(false).unwrap_err();
    match &err {
        TrainError::NonFiniteLoss { step, loss, last_good, .. } => {
            assert_eq!(*step, 3);
            assert_eq!(*loss, "critic loss");
            assert!(last_good.ends_with("step-00000002.npz"), "{last_good}");
        }
        other => panic!("expected NonFiniteLoss, got {other}"),
    }
    assert!(err.to_string().contains("csgn resume"), "{err}");
    // The good checkpoint is still the latest and still loads.
    assert_eq!(latest_checkpoint(&dir)?, good);
    trainer.load_checkpoint(&good)?;
    assert_eq!(trainer.step(), 2);
    Ok(())
}

#[test]
fn configuration_errors_name_the_field() {
    let base = TrainConfig::example().to_toml_string();
    let cases = [
        ("n_critic = 5", "n_critic = 0", "training.n_critic"),
        ("seq_len = 32", "seq_len = 40", "data.seq_len"),
        ("gp_target = 0.1", "gp_target = -1.0", "training.gp_target"),
        ("preset = \"tiny\"", "preset = \"huge\"", "model.preset"),
        ("batch_size = 16", "batch_size = 1", "training.batch_size"),
    ];
    for (from, to, field) in cases {
        assert!(base.contains(from), "the example holds `{from}`");
        let text = base.replace(from, to);
        let err = TrainConfig::from_toml_str(&text, std::path::Path::new("bad.toml")).unwrap_err();
        assert!(err.to_string().contains(field), "`{to}` gives `{err}`, which does not name {field}");
    }
    let err = TrainConfig::from_toml_str("[run]\nname = 1\n", std::path::Path::new("bad.toml")).unwrap_err();
    assert!(err.to_string().contains("bad.toml"), "{err}");
    let typo = base.replace("n_critic = 5", "n_critics = 5");
    let err = TrainConfig::from_toml_str(&typo, std::path::Path::new("typo.toml")).unwrap_err();
    assert!(err.to_string().contains("n_critics"), "{err}");
}

#[test]
fn the_run_folder_holds_config_command_and_versions() -> Result<()> {
    let tmp = TempDir::new("folder");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 1;
    let dir = tmp.0.join("run");
    let command = vec!["csgn".to_string(), "train".to_string(), "--config".to_string(), "x.toml".to_string()];
    Trainer::new(config.clone(), Some(dir.clone()), &command)?.run(false)?;
    let saved = TrainConfig::load(&dir.join(files::CONFIG))?;
    assert_eq!(saved, config);
    let info: serde_json::Value = serde_json::from_str(&fs::read_to_string(dir.join(files::RUN_INFO))?)?;
    assert_eq!(info["command"][1], "train");
    assert_eq!(info["seed"], config.run.seed);
    assert!(info["csgn_version"].is_string());
    let log: serde_json::Value =
        serde_json::from_str(fs::read_to_string(dir.join(files::LOG))?.lines().next().expect("one line"))?;
    for key in
        ["critic_loss", "wasserstein", "gradient_penalty", "generator_loss", "cycle_loss", "step_time_s"]
    {
        assert!(log.get(key).is_some(), "log lines have {key}");
    }
    // A second run into the same folder is refused with a hint.
    let err = Trainer::new(config, Some(dir), &command).unwrap_err();
    assert!(err.to_string().contains("csgn resume"), "{err}");
    Ok(())
}

#[test]
fn a_checkpoint_of_another_model_is_rejected_naming_the_array() -> Result<()> {
    let tmp = TempDir::new("mismatch");
    let mut config = tiny_config(&tmp.0, "tiny");
    config.training.steps = 1;
    Trainer::new(config.clone(), Some(tmp.0.join("tiny")), &[])?.run(false)?;
    let checkpoint = latest_checkpoint(&tmp.0.join("tiny"))?;
    let mut other = config;
    other.model.channels = Some(vec![16, 16, 12, 8, 4]);
    let mut trainer = Trainer::new(other, None, &[])?;
    let before = trainer.generator().parameter_tensors()[0].to_vec();
    let err = trainer.load_checkpoint(&checkpoint).unwrap_err().to_string();
    assert!(err.contains("step-00000001.npz") && err.contains("g.param."), "{err}");
    assert_eq!(trainer.generator().parameter_tensors()[0].to_vec(), before, "a failed load changes nothing");
    Ok(())
}
