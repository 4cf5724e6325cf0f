//! The four baselines of the paper's Table 2, trained and sampled next to CSGN with the same data
//! loading, normaliser, checkpoint format, JSON-lines logs and `.npy` output:
//!
//! - [`BaselineKind::Erd`]: ERD (Fragkiadaki et al., ICCV 2015), an encoder-recurrent-decoder trained
//!   by teacher forcing with scheduled input-noise injection and momentum SGD with gradient clipping;
//! - [`BaselineKind::AcLstm`]: acLSTM (Zhou, Li et al., ICLR 2018), three stacked LSTMs trained with
//!   5/5 auto-conditioning;
//! - [`BaselineKind::HpGan`]: HP-GAN (Barsoum et al., CVPRW 2018), a sequence-to-sequence WGAN-GP
//!   predicting 20 frames from 10 with consistency and bone losses;
//! - [`BaselineKind::TwoStage`]: the skeleton stage of Two-Stage GAN (Cai et al., ECCV 2018), a pose
//!   WGAN-GP and then a latent-shift sequence GAN, at a fixed length.
//!
//! Every baseline works on any positional skeleton (C = 3 or any C, any V) through frames flattened to
//! `D = C V` values, in the network units of [`crate::data::Normalizer`] (root at the origin in the
//! first frame, one global scale). [`BaselineConfig`] is the TOML configuration with `paper`, `small`
//! and `tiny` presets; [`BaselineTrainer`] trains with atomic checkpoints and bitwise-exact resume;
//! [`BaselineModel`] loads a run and generates: ERD and acLSTM in closed loop and HP-GAN by chaining
//! windows, to any length, Two-Stage at its fixed length.
//!
//! ```
//! use csgn_train::baselines::{BaselineConfig, BaselineKind, BaselineModel, BaselineTrainer};
//! use csgn_train::config::SkeletonSection;
//! use csgn_train::data::DataSource;
//!
//! let parent = std::env::temp_dir().join(format!("csgn-baseline-doctest-{}", std::process::id()));
//! let _ = std::fs::remove_dir_all(&parent);
//! let data = DataSource::Synthetic { n_clips: 8, seed: 7, noise: false };
//! let skeleton = SkeletonSection { name: "ntu25".into() };
//! let mut config =
//!     BaselineConfig::preset(BaselineKind::AcLstm, "tiny", data, skeleton, parent.clone(), "ac".into(), 1)
//!         .unwrap();
//! config.set_steps(2);
//! let mut trainer = BaselineTrainer::new(config).unwrap();
//! trainer.run(false).unwrap();
//! let model = BaselineModel::load(trainer.run_dir()).unwrap();
//! let seeds = model.seed_clips(2, 0).unwrap(); // (2, 3, 10, 25), data units
//! let rollout = model.generate(seeds.view(), 50, 0).unwrap();
//! assert_eq!(rollout.shape(), &[2, 3, 50, 25]);
//! std::fs::remove_dir_all(&parent).unwrap();
//! ```

pub mod config;
pub mod model;
pub mod nets;
pub mod state;
pub mod trainer;

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use ndarray::{Array3, Array4, ArrayView4, Axis};
use serde::{Deserialize, Serialize};

pub use config::{BaselineConfig, ModelSpec, PenaltyMode};
pub use model::BaselineModel;
pub use trainer::{BaselineStepLog, BaselineTrainer};

use crate::error::{Result, TrainError};

/// The four baselines of Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BaselineKind {
    /// ERD (encoder-recurrent-decoder).
    #[serde(rename = "erd")]
    Erd,
    /// acLSTM (auto-conditioned LSTM).
    #[serde(rename = "aclstm")]
    AcLstm,
    /// HP-GAN (sequence-to-sequence WGAN-GP).
    #[serde(rename = "hpgan")]
    HpGan,
    /// Two-Stage GAN (pose GAN, then a latent-shift sequence GAN).
    #[serde(rename = "two-stage")]
    TwoStage,
}

impl BaselineKind {
    /// All four, in the order of Table 2.
    pub const ALL: [BaselineKind; 4] =
        [BaselineKind::Erd, BaselineKind::AcLstm, BaselineKind::HpGan, BaselineKind::TwoStage];

    /// The command-line name: `erd`, `aclstm`, `hpgan`, `two-stage`.
    pub fn name(self) -> &'static str {
        match self {
            BaselineKind::Erd => "erd",
            BaselineKind::AcLstm => "aclstm",
            BaselineKind::HpGan => "hpgan",
            BaselineKind::TwoStage => "two-stage",
        }
    }

    /// The name in the paper's tables.
    pub fn paper_name(self) -> &'static str {
        match self {
            BaselineKind::Erd => "ERD",
            BaselineKind::AcLstm => "acLSTM",
            BaselineKind::HpGan => "HP-GAN",
            BaselineKind::TwoStage => "Two-Stage",
        }
    }
}

impl fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BaselineKind {
    type Err = TrainError;

    fn from_str(s: &str) -> Result<BaselineKind> {
        BaselineKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            TrainError::config(
                "model",
                format!(
                    "unknown baseline `{}`; choose erd, aclstm, hpgan or two-stage",
                    csgn_data::error::excerpt(s)
                ),
            )
        })
    }
}

/// File names inside a baseline run folder (the log, checkpoint and normaliser names are CSGN's,
/// [`crate::run_folder::files`]).
pub mod files {
    /// The resolved baseline configuration; its presence marks a baseline run.
    pub const BASELINE_CONFIG: &str = "baseline.toml";
}

/// Whether `run_dir` holds a baseline run (rather than a CSGN run).
pub fn is_baseline_run(run_dir: &Path) -> bool {
    run_dir.join(files::BASELINE_CONFIG).is_file()
}

/// Clips `(B, C, T, V)` as frame sequences `(B, T, D)` with `D = C V` (value `c V + v`).
pub fn to_frames(x: ArrayView4<'_, f32>) -> Array3<f32> {
    let (b, c, t, v) = x.dim();
    let permuted = x.permuted_axes([0, 2, 1, 3]);
    let standard = permuted.as_standard_layout().into_owned();
    standard.into_shape_with_order((b, t, c * v)).expect("contiguous frames")
}

/// Frame sequences `(B, T, C V)` back to clips `(B, C, T, V)`.
pub fn from_frames(x: Array3<f32>, channels: usize, joints: usize) -> Array4<f32> {
    let (b, t, d) = x.dim();
    assert_eq!(d, channels * joints, "from_frames: {d} values per frame for {channels} x {joints}");
    let standard = x.as_standard_layout().into_owned();
    let split = standard.into_shape_with_order((b, t, channels, joints)).expect("contiguous frames");
    split.permuted_axes([0, 2, 1, 3]).as_standard_layout().into_owned()
}

/// Stacks frame sequences `(B, T, D)` along time.
pub(crate) fn concat_time(parts: &[Array3<f32>]) -> Array3<f32> {
    let views: Vec<_> = parts.iter().map(|p| p.view()).collect();
    ndarray::concatenate(Axis(1), &views).expect("frame sequences share batch and frame size")
}

// The stream seeds are CSGN's own (`trainer.rs`), shared so that baseline runs derive their random
// streams the same way.
pub(crate) use crate::trainer::stream_seed;
