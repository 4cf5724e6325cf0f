//! Regression tests of issue 20's lost-or-stuck-work reproducers: runs stopped before their first
//! checkpoint (a kill during the first write, a NaN at step 1), corrupt newest checkpoints and the
//! temporary files that kills leave.

mod common;

use std::fs;

use anyhow::Result;
use common::{TempDir, run_killed_before_its_first_checkpoint, tiny_config};
use csgn_nn::nn::Module;
use csgn_train::config::TrainConfig;
use csgn_train::error::TrainError;
use csgn_train::run_folder::{files, is_temporary_name};
use csgn_train::trainer::Trainer;

#[test]
fn a_run_without_a_checkpoint_resumes_from_step_0_and_cleans_its_temporary_files() -> Result<()> {
    let tmp = TempDir::new("nockpt");
    let (config, dir) = run_killed_before_its_first_checkpoint(&tmp.0)?;
    // A file of the user's is not ours to remove.
    fs::write(dir.join("notes.txt.bak"), b"mine")?;
    let mut trainer = Trainer::resume(&dir)?;
    let report = trainer.resume_report().expect("resumed").clone();
    assert_eq!(report.checkpoint, None);
    assert_eq!(report.removed_temporaries.len(), 2, "{report:?}");
    assert!(report.lines().iter().any(|l| l.contains("starting from step 0")), "{:?}", report.lines());
    assert!(dir.join("notes.txt.bak").exists());
    assert!(!dir.join("log.tmp").exists());
    trainer.run(false)?;
    // Resuming from step 0 gives the same numbers as an uninterrupted run.
    let mut fresh = Trainer::new(config, None, &[])?;
    fresh.run(false)?;
    let a = trainer.generator().parameter_tensors()[0].to_vec();
    let b = fresh.generator().parameter_tensors()[0].to_vec();
    assert_eq!(a, b);
    Ok(())
}

#[test]
fn train_restart_starts_over_a_run_without_a_checkpoint_only() -> Result<()> {
    let tmp = TempDir::new("restart");
    let (mut config, dir) = run_killed_before_its_first_checkpoint(&tmp.0)?;
    let err = Trainer::new(config.clone(), Some(dir.clone()), &[]).unwrap_err().to_string();
    assert!(err.contains("--restart") && err.contains("csgn resume"), "{err}");
    config.training.lr = 1e-4;
    let mut trainer = Trainer::restart(config.clone(), dir.clone(), &[])?;
    assert!(!dir.join(files::CHECKPOINTS).join(".step-00000001.npz.tmp.4242.0").exists());
    assert_eq!(TrainConfig::load(&dir.join(files::CONFIG))?.training.lr, 1e-4);
    trainer.run(false)?;
    assert_eq!(fs::read_to_string(dir.join(files::LOG))?.lines().count(), 2);
    // Now it has checkpoints: a restart would lose them and is refused.
    let err = Trainer::restart(config, dir, &[]).unwrap_err().to_string();
    assert!(err.contains("step-00000002.npz") && err.contains("csgn resume"), "{err}");
    Ok(())
}

#[test]
fn a_nan_at_step_1_gives_advice_that_works() -> Result<()> {
    let tmp = TempDir::new("nan1");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 2;
    config.training.lr = 1e12;
    config.training.gp_weight = 1e300;
    let dir = tmp.0.join("run");
    let err = Trainer::new(config, Some(dir.clone()), &[])?.run(false).unwrap_err();
    let TrainError::NonFiniteLoss { step: 1, .. } = &err else {
        panic!("expected a NaN stop at step 1: {err}")
    };
    let message = err.to_string();
    assert!(message.contains("No checkpoint was written yet"), "{message}");
    assert!(message.contains(&format!("csgn resume {}", dir.display())), "{message}");
    // Following it: lower the learning rate (and the penalty) in the run's config.toml, then resume.
    let path = dir.join(files::CONFIG);
    let mut saved = TrainConfig::load(&path)?;
    saved.training.lr = 2e-4;
    saved.training.gp_weight = 10.0;
    fs::write(&path, saved.to_toml_string())?;
    let mut trainer = Trainer::resume(&dir)?;
    assert_eq!(trainer.step(), 0);
    trainer.run(false)?;
    assert_eq!(trainer.step(), 2);
    Ok(())
}

#[test]
fn temporary_names_are_only_our_own() {
    for ours in ["log.tmp", "config.tmp", "latest.tmp", ".step-00000100.npz.tmp.123.0"] {
        assert!(is_temporary_name(ours), "{ours}");
    }
    for theirs in
        ["notes.tmp.txt", "a.b.tmp", ".tmp", "tmp", ".step.npz.tmp.x.0", "step-00000100.npz", ".x.tmp"]
    {
        assert!(!is_temporary_name(theirs), "{theirs}");
    }
}
