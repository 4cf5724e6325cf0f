//! Shared helpers of the csgn-train integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh, empty folder under the system temporary directory, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("csgn-train-test-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create a temporary folder");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The tiny preset on a small clean synthetic set: quick steps for tests.
pub fn tiny_config(out_dir: &std::path::Path, name: &str) -> TrainConfig {
    let mut config = TrainConfig::example();
    config.run.out_dir = out_dir.to_path_buf();
    config.run.name = name.to_string();
    config.data.source = DataSource::Synthetic { n_clips: 64, seed: 7, noise: false };
    config.data.seq_len = 32;
    config.training.batch_size = 8;
    config.training.n_critic = 2;
    config.training.diagnostics_every = 0;
    config
}

/// Runs the `csgn` binary with `args`.
pub fn csgn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_csgn")).args(args).output().expect("the csgn binary runs")
}

/// Runs `csgn` and returns its standard output; panics with both outputs unless it succeeds.
pub fn csgn_ok(args: &[&str]) -> String {
    let out = csgn(args);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "csgn {args:?} failed:\n{stdout}\n{stderr}");
    stdout.into_owned()
}

/// Runs `csgn` and returns its standard error; panics unless it fails.
pub fn csgn_fails(args: &[&str]) -> String {
    let out = csgn(args);
    assert!(!out.status.success(), "csgn {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}
