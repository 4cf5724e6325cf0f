//! The `csgn` binary's training and generation commands: a full train -> resume -> sample -> predict ->
//! complete -> interpolate round on the tiny preset, and the errors that tell the user what to do.

mod common;

use anyhow::Result;
use common::{TempDir, csgn_fails, csgn_ok, tiny_config};

#[test]
fn every_command_runs_on_a_tiny_run() -> Result<()> {
    let tmp = TempDir::new("cli");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 2;
    config.training.checkpoint_every = 1;
    let config_path = tmp.0.join("tiny.toml");
    std::fs::write(&config_path, config.to_toml_string())?;
    let run_dir = tmp.0.join("run");
    let (cfg, dir) = (config_path.to_str().unwrap(), run_dir.to_str().unwrap());
    csgn_ok(&["train", "--config", cfg, "--no-progress"]);
    let err = csgn_fails(&["train", "--config", cfg, "--no-progress"]);
    assert!(err.contains("csgn resume"), "{err}");
    csgn_ok(&["resume", dir, "--no-progress"]);
    let out = |name: &str| tmp.0.join(name).to_str().unwrap().to_string();
    csgn_ok(&["sample", dir, "--n", "2", "--frames", "40", "--seed", "1", "--out", &out("s.npy")]);
    let sample = csgn_train::generate::read_sequence_npy(&tmp.0.join("s.npy"), 1)?;
    assert_eq!(sample.shape(), &[3, 40, 25]);
    csgn_ok(&[
        "predict",
        dir,
        "--synthetic-clip",
        "2",
        "--synthetic-frames",
        "32",
        "--frames",
        "64",
        "--k",
        "2",
        "--out",
        &out("p.npy"),
    ]);
    csgn_ok(&[
        "complete",
        dir,
        "--synthetic-clip",
        "2",
        "--keep",
        "0:16",
        "--keep",
        "48:64",
        "--k",
        "2",
        "--out",
        &out("c.npy"),
    ]);
    csgn_ok(&[
        "interpolate",
        dir,
        "--a-synthetic",
        "0",
        "--b-synthetic",
        "1",
        "--synthetic-frames",
        "32",
        "--steps",
        "3",
        "--out",
        &out("i.npy"),
    ]);
    let err =
        csgn_fails(&["complete", dir, "--synthetic-clip", "2", "--keep", "5-9", "--out", &out("x.npy")]);
    assert!(err.contains("5-9") && err.contains("START:END"), "{err}");
    let missing = tmp.0.join("missing");
    let err = csgn_fails(&["sample", missing.to_str().unwrap(), "--out", &out("y.npy")]);
    assert!(err.contains("csgn train --config"), "{err}");
    Ok(())
}

#[test]
fn training_into_a_log_prints_plain_progress_lines() -> Result<()> {
    // Standard error is a pipe here, as under nohup or CI: no bar, plain lines instead of silence.
    let tmp = TempDir::new("plainprogress");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 2;
    let config_path = tmp.0.join("tiny.toml");
    std::fs::write(&config_path, config.to_toml_string())?;
    let out = common::csgn(&["train", "--config", config_path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.lines().any(|l| l.starts_with("csgn train: 0/2 steps (0%)")), "{stderr}");
    assert!(
        stderr.lines().any(|l| l.starts_with("csgn train: 2/2 steps (100%)") && l.contains("steps/s")),
        "{stderr}"
    );
    assert!(!stderr.contains('\r') && !stderr.contains('\u{1b}'), "no terminal control codes: {stderr:?}");
    Ok(())
}
