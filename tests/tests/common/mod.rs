//! Shared helpers of the cross-crate tests: temporary folders, the repository's committed data, tiny
//! training configurations, and runs of the `csgn` program as a process.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;

/// The `csgn` program (csgn-cli's entry point, built by this package).
pub const CSGN: &str = env!("CARGO_BIN_EXE_csgn-under-test");

/// A committed file or folder of the repository, by its path from the repository root.
pub fn repo(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(relative)
}

#[path = "../../../crates/csgn-train/tests/common/mod.rs"]
mod train;

/// csgn-train's temporary folder of its tests, removed when dropped.
pub use train::TempDir;

impl TempDir {
    /// A path inside the folder, as the `&str` a command line takes.
    pub fn path(&self, name: &str) -> String {
        self.0.join(name).to_str().expect("a UTF-8 temporary path").to_string()
    }
}

/// Runs `csgn` with `args`.
pub fn csgn(args: &[&str]) -> Output {
    Command::new(CSGN).args(args).output().expect("the csgn program runs")
}

/// Runs `csgn` and returns its standard output and error; panics with both unless it succeeds.
pub fn ok(args: &[&str]) -> (String, String) {
    let out = csgn(args);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "csgn {args:?} failed:\n{stdout}\n{stderr}");
    (stdout, stderr)
}

/// Runs `csgn`, which must fail with exit status 1 and exactly one `error:` line on
/// standard error; returns that line.
pub fn fails(args: &[&str]) -> String {
    let out = csgn(args);
    let stderr = text(&out.stderr);
    assert!(!out.status.success(), "csgn {args:?} should fail; it printed\n{}", text(&out.stdout));
    assert_eq!(out.status.code(), Some(1), "csgn {args:?}: exit status");
    let errors: Vec<&str> = stderr.lines().filter(|line| line.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "csgn {args:?}: one error line expected:\n{stderr}");
    assert!(!stderr.contains("panicked"), "csgn {args:?} panicked:\n{stderr}");
    errors[0].to_string()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The tiny preset trained for `steps` generator steps (one critic step each, checkpoints every step,
/// no diagnostics) on `source`, with clips of `seq_len` frames in batches of `batch_size`, into
/// `<out_dir>/<name>`.
pub fn tiny_config(
    out_dir: &Path,
    name: &str,
    source: DataSource,
    seq_len: usize,
    batch_size: usize,
    steps: u64,
) -> TrainConfig {
    let mut config = TrainConfig::example();
    config.run.out_dir = out_dir.to_path_buf();
    config.run.name = name.to_string();
    config.data.source = source;
    config.data.seq_len = seq_len;
    config.training.steps = steps;
    config.training.batch_size = batch_size;
    config.training.n_critic = 1;
    config.training.checkpoint_every = 1;
    config.training.diagnostics_every = 0;
    config
}

/// Writes `config` as `<dir>/<file>` and returns the path as a command-line argument.
pub fn write_config(dir: &TempDir, file: &str, config: &TrainConfig) -> String {
    let path = dir.path(file);
    std::fs::write(&path, config.to_toml_string()).expect("write the configuration");
    path
}

/// The shape of a float32 or float64 `.npy` file.
pub fn npy_shape(path: &str) -> Vec<usize> {
    csgn_data::npy::read_npy(path).expect("a readable .npy file").0
}

/// The first bytes of a file.
pub fn head(path: &str, n: usize) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    bytes[..n.min(bytes.len())].to_vec()
}
