//! Training data: fixed-length clips in `[-1, 1]`, from the synthetic NTU-25 dataset of csgn-data or
//! from a `.npy` file of shape `(N, C, T, V)`.
//!
//! Normalisation (see [`Normalizer`]): every clip is translated so that its root joint (joint 0,
//! SpineBase on NTU) sits at the origin in its first frame (root motion over the clip is kept), then
//! divided by one global scale, fitted as 1.05 times the largest absolute coordinate over the training
//! clips, so that every training value lies in `[-1, 1]`, the range of the generator's tanh.
//! Denormalised samples are therefore in data units (metres on NTU) relative to the first frame's root.

use std::path::{Path, PathBuf};

use csgn_data::synth::{SynthConfig, SynthGenerator};
use ndarray::{Array3, Array4, ArrayView3, ArrayView4, Axis, s};
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// The margin of the fitted scale over the largest absolute coordinate.
pub const SCALE_MARGIN: f32 = 1.05;

/// Where the training clips come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DataSource {
    /// The synthetic NTU-25 dataset of csgn-data, generated from a seed.
    Synthetic {
        /// Number of training clips.
        n_clips: usize,
        /// Seed of the synthetic generator.
        seed: u64,
        /// Sensor-like jitter and joint dropouts on (`true`) or exact forward kinematics (`false`).
        noise: bool,
    },
    /// A `.npy` file of `float32` clips `(N, C, T, V)` in data units; clips longer than `seq_len` are
    /// cut into consecutive windows.
    Npy {
        /// The file.
        path: PathBuf,
    },
}

/// The global translation and scale between data units and the network's `[-1, 1]` (see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// The root joint whose first-frame position is moved to the origin.
    pub root_joint: usize,
    /// Data units per network unit.
    pub scale: f32,
}

impl Normalizer {
    /// Fits the scale on clips `(N, C, T, V)` in data units.
    pub fn fit(clips: ArrayView4<'_, f32>, root_joint: usize) -> Result<Normalizer> {
        let mut largest = 0.0f32;
        for clip in clips.outer_iter() {
            let root = clip.slice(s![.., 0, root_joint]).to_owned();
            for ((c, _, _), &v) in clip.indexed_iter() {
                if !v.is_finite() {
                    return Err(TrainError::BadData {
                        op: "Normalizer::fit",
                        message: "a clip holds NaN or Inf".into(),
                    });
                }
                largest = largest.max((v - root[c]).abs());
            }
        }
        if largest == 0.0 {
            return Err(TrainError::BadData {
                op: "Normalizer::fit",
                message: "every clip is all zeros".into(),
            });
        }
        Ok(Normalizer { root_joint, scale: largest * SCALE_MARGIN })
    }

    /// One clip `(C, T, V)` from data units into network units.
    pub fn normalize(&self, clip: ArrayView3<'_, f32>) -> Array3<f32> {
        let root = clip.slice(s![.., 0, self.root_joint]).to_owned();
        let mut out = clip.to_owned();
        for (c, mut channel) in out.outer_iter_mut().enumerate() {
            channel.mapv_inplace(|v| (v - root[c]) / self.scale);
        }
        out
    }

    /// Any `(…)` array from network units into data units (relative to the first frame's root).
    pub fn denormalize_in_place<D: ndarray::Dimension>(&self, x: &mut ndarray::Array<f32, D>) {
        x.mapv_inplace(|v| v * self.scale);
    }
}

/// Normalised training clips `(N, C, T, V)` with their normaliser and value range.
#[derive(Debug, Clone)]
pub struct ClipPool {
    clips: Array4<f32>,
    normalizer: Normalizer,
}

impl ClipPool {
    /// Loads or generates the clips of `source`, `seq_len` frames each, and normalises them.
    pub fn load(source: &DataSource, seq_len: usize) -> Result<ClipPool> {
        let raw = match source {
            DataSource::Synthetic { n_clips, seed, noise } => {
                synthetic_clips(*n_clips, *seed, *noise, seq_len)
            }
            DataSource::Npy { path } => npy_clips(path, seq_len)?,
        };
        ClipPool::from_raw(raw)
    }

    /// Normalises clips `(N, C, T, V)` in data units, fitting a new [`Normalizer`] (root joint 0).
    pub fn from_raw(raw: Array4<f32>) -> Result<ClipPool> {
        if raw.shape()[0] == 0 {
            return Err(TrainError::BadData { op: "ClipPool", message: "no training clips".into() });
        }
        let normalizer = Normalizer::fit(raw.view(), 0)?;
        Ok(ClipPool::with_normalizer(raw, normalizer))
    }

    /// Normalises clips with a given normaliser (a resumed run keeps its scale).
    pub fn with_normalizer(raw: Array4<f32>, normalizer: Normalizer) -> ClipPool {
        let mut clips = raw;
        for mut clip in clips.outer_iter_mut() {
            let normalized = normalizer.normalize(clip.view());
            clip.assign(&normalized);
        }
        ClipPool { clips, normalizer }
    }

    /// The clips `(N, C, T, V)` in network units.
    pub fn clips(&self) -> ArrayView4<'_, f32> {
        self.clips.view()
    }

    /// Number of clips.
    pub fn len(&self) -> usize {
        self.clips.shape()[0]
    }

    /// Whether the pool is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The normaliser.
    pub fn normalizer(&self) -> Normalizer {
        self.normalizer
    }

    /// A batch of `batch` clips drawn uniformly with replacement.
    pub fn sample_batch<R: Rng + ?Sized>(&self, batch: usize, rng: &mut R) -> Array4<f32> {
        let indices: Vec<usize> = (0..batch).map(|_| rng.random_range(0..self.len())).collect();
        self.clips.select(Axis(0), &indices)
    }
}

/// `n_clips` synthetic NTU-25 clips of `seq_len` frames, `(N, 3, T, 25)` in metres.
pub fn synthetic_clips(n_clips: usize, seed: u64, noise: bool, seq_len: usize) -> Array4<f32> {
    let config = if noise { SynthConfig::default() } else { SynthConfig::clean() };
    let generator = SynthGenerator::new(config, seed);
    let clips: Vec<Array3<f32>> =
        (0..n_clips as u64).into_par_iter().map(|i| generator.clip_with_len(i, seq_len).data).collect();
    let views: Vec<ArrayView3<'_, f32>> = clips.iter().map(|c| c.view()).collect();
    ndarray::stack(Axis(0), &views).expect("synthetic clips share one shape")
}

/// Reads `(N, C, T, V)` `float32` clips from a `.npy` file, cut into windows of `seq_len` frames.
pub fn npy_clips(path: &Path, seq_len: usize) -> Result<Array4<f32>> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, "read", &e))?;
    let bad = |message: String| TrainError::BadData {
        op: "data.path",
        message: format!("{}: {message}", path.display()),
    };
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(format!("not a .npy file: {e}")))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    if shape.len() != 4 {
        return Err(bad(format!("expected 4 axes (N, C, T, V), found shape {shape:?}")));
    }
    let values: Vec<f32> = npy.into_vec().map_err(|e| bad(format!("expected float32 values: {e}")))?;
    let all = Array4::from_shape_vec((shape[0], shape[1], shape[2], shape[3]), values)
        .map_err(|e| bad(format!("bad shape: {e}")))?;
    if shape[2] < seq_len {
        return Err(bad(format!("clips have {} frames, fewer than data.seq_len = {seq_len}", shape[2])));
    }
    let windows = shape[2] / seq_len;
    let mut out = Array4::zeros((shape[0] * windows, shape[1], seq_len, shape[3]));
    for n in 0..shape[0] {
        for w in 0..windows {
            out.slice_mut(s![n * windows + w, .., .., ..]).assign(&all.slice(s![
                n,
                ..,
                w * seq_len..(w + 1) * seq_len,
                ..
            ]));
        }
    }
    Ok(out)
}
