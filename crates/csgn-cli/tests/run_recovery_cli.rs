//! The lost-or-stuck-work reproducers of issue 20 on the command line: `csgn resume` of a run killed
//! before its first checkpoint, and `csgn sample` of a run whose checkpoints are all corrupt.

mod common;

use std::fs;

use anyhow::Result;
use common::{TempDir, csgn, csgn_ok, run_killed_before_its_first_checkpoint, tiny_config};
use csgn_train::generate::Model;
use csgn_train::run_folder::{files, latest_checkpoint};
use csgn_train::trainer::Trainer;

#[test]
fn resume_and_sample_fall_back_to_the_newest_intact_checkpoint() -> Result<()> {
    let tmp = TempDir::new("corrupt");
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 3;
    config.training.checkpoint_every = 1;
    let dir = tmp.0.join("run");
    Trainer::new(config, Some(dir.clone()), &[])?.run(false)?;
    let newest = latest_checkpoint(&dir)?;
    assert!(newest.ends_with("step-00000003.npz"));
    // Flip bytes in the middle of the newest checkpoint (its zip checksum then fails).
    let mut bytes = fs::read(&newest)?;
    let middle = bytes.len() / 2;
    for b in &mut bytes[middle..middle + 64] {
        *b ^= 0x5a;
    }
    fs::write(&newest, &bytes)?;
    let trainer = Trainer::resume(&dir)?;
    assert_eq!(trainer.step(), 2);
    let report = trainer.resume_report().expect("resumed");
    assert_eq!(report.skipped.len(), 1);
    assert_eq!(report.skipped[0].0, newest);
    assert!(report.lines()[0].contains("step-00000003.npz"), "{:?}", report.lines());
    let model = Model::load(&dir, None)?;
    assert_eq!(model.skipped_checkpoints().len(), 1);
    // With every checkpoint corrupt, both say so, and neither says "train it first".
    for entry in fs::read_dir(dir.join(files::CHECKPOINTS))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "npz") {
            fs::write(&path, b"not a zip")?;
        }
    }
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("none of its 3 checkpoint(s) can be loaded") && err.contains("corrupt"), "{err}");
    let out = tmp.0.join("s.npy");
    let cli = csgn(&[
        "sample",
        dir.to_str().unwrap(),
        "--n",
        "1",
        "--frames",
        "32",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&cli.stderr);
    assert!(!cli.status.success());
    assert!(stderr.contains("corrupt") && !stderr.contains("train it first"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    Ok(())
}

#[test]
fn resume_on_the_command_line_reports_the_start_from_step_0() -> Result<()> {
    let tmp = TempDir::new("clistep0");
    let (_, dir) = run_killed_before_its_first_checkpoint(&tmp.0)?;
    let out = csgn(&["resume", dir.to_str().unwrap(), "--no-progress"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("starting from step 0") && stderr.contains("removed 2 temporary file(s)"),
        "{stderr}"
    );
    let sample = tmp.0.join("s.npy");
    csgn_ok(&[
        "sample",
        dir.to_str().unwrap(),
        "--n",
        "1",
        "--frames",
        "32",
        "--out",
        sample.to_str().unwrap(),
    ]);
    Ok(())
}
