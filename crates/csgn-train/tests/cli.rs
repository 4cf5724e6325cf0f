//! The command modules `src/cli/train.rs` and `src/cli/generate.rs` (compiled here through `#[path]`
//! until they are wired into the `csgn` binary): a full train -> resume -> sample -> predict ->
//! complete -> interpolate round on the tiny preset.

mod common;

#[path = "../src/cli/generate.rs"]
#[allow(dead_code)]
mod generate_cmd;
#[path = "../src/cli/train.rs"]
#[allow(dead_code)]
mod train_cmd;

use anyhow::Result;
use clap::{Parser, Subcommand};
use common::{TempDir, tiny_config};

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Train(train_cmd::TrainArgs),
    Resume(train_cmd::ResumeArgs),
    Sample(generate_cmd::SampleArgs),
    Predict(generate_cmd::PredictArgs),
    Complete(generate_cmd::CompleteArgs),
    Interpolate(generate_cmd::InterpolateArgs),
}

fn run(args: &[&str]) -> Result<()> {
    let cli = Cli::try_parse_from(std::iter::once("csgn").chain(args.iter().copied()))?;
    match &cli.command {
        Command::Train(a) => train_cmd::run_train(a),
        Command::Resume(a) => train_cmd::run_resume(a),
        Command::Sample(a) => generate_cmd::run_sample(a),
        Command::Predict(a) => generate_cmd::run_predict(a),
        Command::Complete(a) => generate_cmd::run_complete(a),
        Command::Interpolate(a) => generate_cmd::run_interpolate(a),
    }
}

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
    run(&["train", "--config", cfg, "--no-progress"])?;
    let err = run(&["train", "--config", cfg, "--no-progress"]).unwrap_err();
    assert!(format!("{err:#}").contains("csgn resume"), "{err:#}");
    run(&["resume", dir, "--no-progress"])?;
    let out = |name: &str| tmp.0.join(name).to_str().unwrap().to_string();
    run(&["sample", dir, "--n", "2", "--frames", "40", "--seed", "1", "--out", &out("s.npy")])?;
    let sample = csgn_train::generate::read_sequence_npy(&tmp.0.join("s.npy"), 1)?;
    assert_eq!(sample.shape(), &[3, 40, 25]);
    run(&[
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
    ])?;
    run(&[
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
    ])?;
    run(&[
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
    ])?;
    assert!(
        run(&["complete", dir, "--synthetic-clip", "2", "--keep", "5-9", "--out", &out("x.npy")]).is_err()
    );
    assert!(run(&["sample", tmp.0.join("missing").to_str().unwrap(), "--out", &out("y.npy")]).is_err());
    Ok(())
}

#[test]
fn ranges_parse_with_clear_errors() {
    assert_eq!(generate_cmd::parse_range("16:48").unwrap(), 16..48);
    for bad in ["16", "a:4", "8:4"] {
        let err = generate_cmd::parse_range(bad).unwrap_err().to_string();
        assert!(err.contains(bad), "{err}");
    }
}
