//! Shared helpers of the csgn-train integration tests (csgn-cli's tests include this module too).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::bail;
use csgn_nn::io::{NpzArray, NpzBundle};
use csgn_train::baselines::{BaselineConfig, BaselineKind};
use csgn_train::config::{SkeletonSection, TrainConfig};
use csgn_train::data::DataSource;
use csgn_train::run_folder::files;
use csgn_train::trainer::Trainer;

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
pub fn tiny_config(out_dir: &Path, name: &str) -> TrainConfig {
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

/// The tiny preset of baseline `kind` on 32 clean synthetic clips, batches of 4.
pub fn tiny_baseline(kind: BaselineKind, parent: &Path, name: &str) -> BaselineConfig {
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

/// A run folder as a kill during the first checkpoint write leaves it: configuration, records and
/// the checkpoint's temporary file, no checkpoint (plus a log rewrite's temporary file).
pub fn run_killed_before_its_first_checkpoint(root: &Path) -> anyhow::Result<(TrainConfig, PathBuf)> {
    let mut config = tiny_config(root, "run");
    config.training.steps = 2;
    config.training.checkpoint_every = 1;
    let dir = root.join("run");
    Trainer::new(config.clone(), Some(dir.clone()), &[])?;
    std::fs::write(
        dir.join(files::CHECKPOINTS).join(".step-00000001.npz.tmp.4242.0"),
        b"PK\x03\x04 partial",
    )?;
    std::fs::write(dir.join("log.tmp"), b"{\"step\": 1")?;
    Ok((config, dir))
}

/// The largest absolute difference between the float arrays of two checkpoints, and where; every
/// integer array (step, random-generator state, texts) must be equal.
pub fn checkpoint_difference(a: &Path, b: &Path) -> anyhow::Result<(f64, String)> {
    let (x, y) = (NpzBundle::load(a)?, NpzBundle::load(b)?);
    let names: Vec<&str> = x.names().collect();
    if names != y.names().collect::<Vec<_>>() {
        bail!("{} and {} hold different arrays", a.display(), b.display());
    }
    let mut worst = (0.0f64, String::new());
    for name in names {
        let difference = match (x.get(name), y.get(name)) {
            (Some(NpzArray::F32(u)), Some(NpzArray::F32(v))) if u.shape() == v.shape() => {
                u.iter().zip(v).map(|(p, q)| f64::from((p - q).abs())).fold(0.0, f64::max)
            }
            (Some(NpzArray::F64(u)), Some(NpzArray::F64(v))) if u.shape() == v.shape() => {
                u.iter().zip(v).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max)
            }
            (Some(NpzArray::I64(u)), Some(NpzArray::I64(v))) if u == v => 0.0,
            _ => bail!("{name} differs in type, shape or (integers) value"),
        };
        // A NaN difference counts as the worst.
        if difference.is_nan() || difference > worst.0 {
            worst = (difference, name.to_string());
        }
    }
    Ok(worst)
}
