//! Training data: fixed-length clips in `[-1, 1]`, from the synthetic NTU-25 dataset of csgn-data,
//! from a `.npy` file of shape `(N, C, T, V)`, or from a MikuMikuDance folder converted by
//! `csgn data convert-mmd` (csgn-mmd's `index.json` with one `(4, 46, T)` quaternion sequence per
//! motion).
//!
//! Normalisation uses the workspace's one normaliser, csgn-data's [`Normalizer`], with a scale fitted
//! so that every training value lies in `[-FIT_MARGIN, FIT_MARGIN]` inside the generator's tanh range:
//!
//! - positions (3 channels: the synthetic data and 3-channel `.npy` files) are centred with
//!   [`Centring::FirstFrame`] on joint 0 (SpineBase on NTU): the root sits at the origin in the first
//!   frame and its motion over the clip is kept. Denormalised samples are in data units (metres on
//!   NTU) relative to the first frame's root.
//! - rotations (the MMD quaternions, and `.npy` files with a channel count other than 3) use
//!   [`Centring::None`]: a rotation has no origin, so nothing is subtracted and only the scale
//!   applies (about 1.05 for unit quaternions). Denormalised samples are quaternion components
//!   `(x, y, z, w)`; the exporters normalise each quaternion to unit length.

use std::path::{Path, PathBuf};

pub use csgn_data::preprocess::{Centring, Normalizer};
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_graph::Skeleton;
use csgn_mmd::DatasetIndex;
use ndarray::{Array2, Array3, Array4, ArrayView3, ArrayView4, Axis, s};
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// The largest absolute normalised training value: the fitted scale maps the data into
/// `[-FIT_MARGIN, FIT_MARGIN]`, away from tanh saturation.
pub const FIT_MARGIN: f32 = 0.95;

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
    /// Windows of the long synthetic choreographies of csgn-data, in which the action changes every
    /// 2.5 to 6 seconds through a blended transition: choreography `i` of `choreography_frames` frames
    /// is cut into consecutive windows of `seq_len` frames, `n_clips` windows in all. Unlike
    /// [`DataSource::Synthetic`]'s single actions, these teach a generator transitions, which the
    /// paper's long-sequence claim is about.
    SyntheticLong {
        /// Number of training clips (windows).
        n_clips: usize,
        /// Seed of the synthetic generator.
        seed: u64,
        /// Sensor-like jitter and joint dropouts on (`true`) or exact forward kinematics (`false`).
        noise: bool,
        /// Frames of every choreography (at least `seq_len`; a remainder shorter than a window is
        /// dropped).
        choreography_frames: usize,
    },
    /// A `.npy` file of `float32` clips `(N, C, T, V)` in data units; clips longer than `seq_len` are
    /// cut into consecutive windows.
    Npy {
        /// The file.
        path: PathBuf,
        /// The action labels of its samples, for conditional training (`model.classes`): the
        /// `{part}_label.json` of `csgn data convert-ntu` (format `csgn-ntu/1`, one label per sample;
        /// NTU's classes are named `A001`, `A002`, ...) or the `PREFIX_label.json` of
        /// `csgn data synth` (format `csgn-synth/1`, with class names and, for `--long`, a label
        /// per frame). Left out of the serialised configuration when unset.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        labels: Option<PathBuf>,
    },
    /// A folder written by `csgn data convert-mmd` (csgn-mmd's `index.json`): the `(4, 46, T)`
    /// quaternions of every motion as `(4, T, 46)` training channels, each sequence cut into
    /// consecutive windows of `seq_len` frames. Its skeleton is the folder's `skeleton.json`.
    Mmd {
        /// The converted folder (the one holding `index.json`).
        path: PathBuf,
    },
}

impl DataSource {
    /// The number of clips a synthetic source generates (`None` for files).
    pub fn synthetic_clip_count(&self) -> Option<usize> {
        match self {
            DataSource::Synthetic { n_clips, .. } | DataSource::SyntheticLong { n_clips, .. } => {
                Some(*n_clips)
            }
            DataSource::Npy { .. } | DataSource::Mmd { .. } => None,
        }
    }

    /// The centring of this source's normaliser for clips with `n_channels` channels: positions
    /// (3 channels) keep the first frame's root at the origin; MMD quaternions and other channel
    /// counts are not translated (see the module documentation).
    pub fn centring(&self, n_channels: usize) -> Centring {
        match self {
            DataSource::Mmd { .. } => Centring::None,
            DataSource::Synthetic { .. } | DataSource::SyntheticLong { .. } | DataSource::Npy { .. } => {
                if n_channels == 3 {
                    Centring::FirstFrame
                } else {
                    Centring::None
                }
            }
        }
    }

    /// A short key naming the data (for caches and reports), e.g. `synthetic-512-7-clean` or
    /// `mmd:data/mei`.
    pub fn key(&self) -> String {
        match self {
            DataSource::Synthetic { n_clips, seed, noise } => {
                format!("synthetic-{n_clips}-{seed}-{}", if *noise { "noisy" } else { "clean" })
            }
            DataSource::SyntheticLong { n_clips, seed, noise, choreography_frames } => format!(
                "synthetic-long-{n_clips}-{seed}-{}-{choreography_frames}",
                if *noise { "noisy" } else { "clean" }
            ),
            DataSource::Npy { path, labels: None } => format!("npy:{}", path.display()),
            DataSource::Npy { path, labels: Some(labels) } => {
                format!("npy:{}+labels:{}", path.display(), labels.display())
            }
            DataSource::Mmd { path } => format!("mmd:{}", path.display()),
        }
    }
}

/// The clips of `source` in data units, `(N, C, seq_len, V)`, before normalisation.
pub fn raw_clips(source: &DataSource, seq_len: usize) -> Result<Array4<f32>> {
    Ok(raw_labelled_clips(source, seq_len)?.0)
}

/// [`raw_clips`] with the action label of every frame when the source has labels: the synthetic
/// clips' actions, the synthetic choreographies' current action per frame, and a `.npy` file's
/// label file ([`DataSource::Npy`]'s `labels`).
pub fn raw_labelled_clips(source: &DataSource, seq_len: usize) -> Result<(Array4<f32>, Option<FrameLabels>)> {
    let synth_classes = || SynthAction::ALL.iter().map(|a| a.name().to_string()).collect();
    match source {
        DataSource::Synthetic { n_clips, seed, noise } => {
            let clips = synthetic_clips(*n_clips, *seed, *noise, seq_len);
            check_values(clips.view(), |i| format!("synthetic clip {i} (seed {seed})"))?;
            let generator = SynthGenerator::new(synth_config(*noise), *seed);
            let labels =
                Array2::from_shape_fn((*n_clips, seq_len), |(i, _)| generator.clip_action(i as u64).label());
            Ok((clips, Some(FrameLabels { labels, classes: synth_classes() })))
        }
        DataSource::SyntheticLong { n_clips, seed, noise, choreography_frames } => {
            let (clips, labels) =
                choreography_windows(*n_clips, *seed, *noise, *choreography_frames, seq_len)?;
            check_values(clips.view(), |i| format!("synthetic choreography window {i} (seed {seed})"))?;
            Ok((clips, Some(FrameLabels { labels, classes: synth_classes() })))
        }
        DataSource::Npy { path, labels } => {
            let sequences = npy_sequences(path)?;
            let views: Vec<ArrayView3<'_, f32>> = sequences.iter().map(|sequence| sequence.view()).collect();
            let clips = windows(&views, seq_len, &path.display().to_string())?;
            let labels = match labels {
                Some(label_path) => {
                    let lengths: Vec<usize> = sequences.iter().map(|s| s.shape()[1]).collect();
                    Some(crate::labels::window_labels(label_path, &lengths, seq_len)?)
                }
                None => None,
            };
            Ok((clips, labels))
        }
        DataSource::Mmd { path } => Ok((mmd_clips(path, seq_len)?, None)),
    }
}

/// A [`TrainError::BadData`] of `op` from a lower crate's error, without repeating `op` when that
/// error already starts with it (csgn-data's `Normalizer::fit: ...`).
fn data_error(op: &'static str, error: impl std::fmt::Display) -> TrainError {
    let text = error.to_string();
    let message = text.strip_prefix(op).and_then(|rest| rest.strip_prefix(": ")).unwrap_or(&text).to_string();
    TrainError::BadData { op, message }
}

/// Refuses clips `(N, C, T, V)` holding NaN, an infinity or an absurd magnitude (csgn-data's
/// [`csgn_data::preprocess::first_bad_value`]), naming the sample by `name(index)` once.
fn check_values(clips: ArrayView4<'_, f32>, name: impl Fn(usize) -> String) -> Result<()> {
    for (index, clip) in clips.outer_iter().enumerate() {
        if let Some(bad) = csgn_data::preprocess::first_bad_value(clip) {
            return Err(TrainError::BadData { op: "data", message: format!("{} holds {bad}", name(index)) });
        }
    }
    Ok(())
}

/// Normalised training clips `(N, C, T, V)` with their normaliser and value range.
#[derive(Debug, Clone)]
pub struct ClipPool {
    clips: Array4<f32>,
    normalizer: Normalizer,
    labels: Option<FrameLabels>,
}

/// The action label of every frame of every clip, for conditional training.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLabels {
    /// Class indices `(N, T)`.
    pub labels: Array2<usize>,
    /// The class names, indexed by label.
    pub classes: Vec<String>,
}

impl ClipPool {
    /// Loads or generates the clips of `source`, `seq_len` frames each, with their frame labels when
    /// the source has them, and normalises them with a normaliser fitted on them (centring from
    /// [`DataSource::centring`]).
    pub fn load(source: &DataSource, seq_len: usize) -> Result<ClipPool> {
        let (raw, labels) = raw_labelled_clips(source, seq_len)?;
        let centring = source.centring(raw.shape()[1]);
        let pool = ClipPool::from_raw_with(raw, centring).map_err(|e| match e {
            TrainError::BadData { op, message } => {
                TrainError::BadData { op, message: format!("{}: {message}", source.key()) }
            }
            other => other,
        })?;
        pool.with_optional_labels(labels)
    }

    /// The pool with `labels` when there are any.
    pub fn with_optional_labels(self, labels: Option<FrameLabels>) -> Result<ClipPool> {
        match labels {
            Some(labels) => self.with_labels(labels),
            None => Ok(self),
        }
    }

    /// Normalises clips `(N, C, T, V)` in data units, fitting a new [`Normalizer`] on joint 0:
    /// first-frame centring for 3 channels, none otherwise.
    pub fn from_raw(raw: Array4<f32>) -> Result<ClipPool> {
        let centring = if raw.shape()[1] == 3 { Centring::FirstFrame } else { Centring::None };
        ClipPool::from_raw_with(raw, centring)
    }

    /// Normalises clips `(N, C, T, V)` in data units, fitting a new [`Normalizer`] with `centring`
    /// on joint 0 and the margin [`FIT_MARGIN`].
    pub fn from_raw_with(raw: Array4<f32>, centring: Centring) -> Result<ClipPool> {
        if raw.shape()[0] == 0 {
            return Err(TrainError::BadData { op: "ClipPool", message: "no training clips".into() });
        }
        let normalizer = Normalizer::fit(raw.outer_iter(), centring, 0, FIT_MARGIN)
            .map_err(|e| data_error("Normalizer::fit", e))?;
        ClipPool::with_normalizer(raw, normalizer)
    }

    /// Normalises clips with a given normaliser (a resumed run keeps its scale).
    pub fn with_normalizer(raw: Array4<f32>, normalizer: Normalizer) -> Result<ClipPool> {
        let mut clips = raw;
        for mut clip in clips.outer_iter_mut() {
            let (normalized, _) =
                normalizer.normalize(clip.view()).map_err(|e| data_error("Normalizer::normalize", e))?;
            clip.assign(&normalized);
        }
        Ok(ClipPool { clips, normalizer, labels: None })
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
        self.sample_labelled_batch(batch, rng).0
    }

    /// [`ClipPool::sample_batch`] with the frame labels `(batch, T)` of the clips drawn, when the pool
    /// has labels; the same random draws as `sample_batch`.
    pub fn sample_labelled_batch<R: Rng + ?Sized>(
        &self,
        batch: usize,
        rng: &mut R,
    ) -> (Array4<f32>, Option<Array2<usize>>) {
        let indices: Vec<usize> = (0..batch).map(|_| rng.random_range(0..self.len())).collect();
        let labels = self.labels.as_ref().map(|l| l.labels.select(Axis(0), &indices));
        (self.clips.select(Axis(0), &indices), labels)
    }

    /// The pool with the frame labels of its clips (`(N, T)`, one per clip and frame).
    pub fn with_labels(mut self, labels: FrameLabels) -> Result<ClipPool> {
        let expected = (self.clips.shape()[0], self.clips.shape()[2]);
        if labels.labels.dim() != expected {
            return Err(TrainError::BadData {
                op: "labels",
                message: format!(
                    "{:?} frame labels for {} clips of {} frames",
                    labels.labels.dim(),
                    expected.0,
                    expected.1
                ),
            });
        }
        if let Some(&bad) = labels.labels.iter().find(|&&l| l >= labels.classes.len()) {
            return Err(TrainError::BadData {
                op: "labels",
                message: format!("label {bad} is not below the {} classes", labels.classes.len()),
            });
        }
        self.labels = Some(labels);
        Ok(self)
    }

    /// The pool without frame labels (an unconditional model has no use for them).
    pub fn without_labels(mut self) -> ClipPool {
        self.labels = None;
        self
    }

    /// The frame labels, when the pool has them.
    pub fn labels(&self) -> Option<&FrameLabels> {
        self.labels.as_ref()
    }
}

fn synth_config(noise: bool) -> SynthConfig {
    if noise { SynthConfig::default() } else { SynthConfig::clean() }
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

/// `n_clips` windows of `seq_len` frames cut one after another from synthetic NTU-25 choreographies of
/// `choreography_frames` frames, `(N, 3, T, 25)` in metres ([`DataSource::SyntheticLong`]).
pub fn synthetic_choreography_windows(
    n_clips: usize,
    seed: u64,
    noise: bool,
    choreography_frames: usize,
    seq_len: usize,
) -> Result<Array4<f32>> {
    Ok(choreography_windows(n_clips, seed, noise, choreography_frames, seq_len)?.0)
}

/// [`synthetic_choreography_windows`] with the action label of every frame `(N, T)`.
fn choreography_windows(
    n_clips: usize,
    seed: u64,
    noise: bool,
    choreography_frames: usize,
    seq_len: usize,
) -> Result<(Array4<f32>, Array2<usize>)> {
    if seq_len == 0 || choreography_frames < seq_len {
        return Err(TrainError::config(
            "data.choreography_frames",
            format!("must be at least data.seq_len = {seq_len}, got {choreography_frames}"),
        ));
    }
    let per_choreography = choreography_frames / seq_len;
    let n_choreographies = n_clips.div_ceil(per_choreography);
    let generator = SynthGenerator::new(synth_config(noise), seed);
    let sequences: Vec<_> = (0..n_choreographies as u64)
        .into_par_iter()
        .map(|i| generator.sequence(i, per_choreography * seq_len))
        .collect();
    let n_joints = sequences.first().map_or(25, |s| s.data.dim().2);
    let mut out = Array4::zeros((n_clips, 3, seq_len, n_joints));
    let mut labels = Array2::zeros((n_clips, seq_len));
    for (slot, (mut clip, mut clip_labels)) in out.outer_iter_mut().zip(labels.outer_iter_mut()).enumerate() {
        let (sequence, window) = (slot / per_choreography, slot % per_choreography);
        let frames = window * seq_len..(window + 1) * seq_len;
        clip.assign(&sequences[sequence].data.slice(s![.., frames.clone(), ..]));
        for (slot_label, &label) in clip_labels.iter_mut().zip(&sequences[sequence].labels[frames]) {
            *slot_label = label;
        }
    }
    Ok((out, labels))
}

/// Cuts sequences `(C, T_i, V)` into consecutive windows of `seq_len` frames (a remainder shorter than
/// a window is dropped), stacked as `(N, C, seq_len, V)`. `what` names the data in errors.
fn windows(sequences: &[ArrayView3<'_, f32>], seq_len: usize, what: &str) -> Result<Array4<f32>> {
    let bad =
        |message: String| TrainError::BadData { op: "data.path", message: format!("{what}: {message}") };
    let Some(first) = sequences.first() else {
        return Err(bad("holds no sequences".into()));
    };
    if seq_len == 0 {
        return Err(bad("data.seq_len must be positive".into()));
    }
    let (n_channels, _, n_joints) = first.dim();
    let longest = sequences.iter().map(|s| s.shape()[1]).max().unwrap_or(0);
    if longest < seq_len {
        return Err(bad(format!(
            "the longest sequence has {longest} frames, fewer than data.seq_len = {seq_len}"
        )));
    }
    let n_windows: usize = sequences.iter().map(|s| s.shape()[1] / seq_len).sum();
    let mut out = Array4::zeros((n_windows, n_channels, seq_len, n_joints));
    let mut slot = 0;
    for (seq_idx, sequence) in sequences.iter().enumerate() {
        if sequence.shape()[0] != n_channels || sequence.shape()[2] != n_joints {
            return Err(bad(format!(
                "sequence {seq_idx} has shape {:?}, sequence 0 has {:?}",
                sequence.shape(),
                first.shape()
            )));
        }
        for w in 0..sequence.shape()[1] / seq_len {
            out.slice_mut(s![slot, .., .., ..]).assign(&sequence.slice(s![
                ..,
                w * seq_len..(w + 1) * seq_len,
                ..
            ]));
            slot += 1;
        }
    }
    Ok(out)
}

/// Reads clips from a float32 or float64 `.npy` file, `(N, C, T, V)` or ST-GCN's `(N, C, T, V, M)`
/// (body 0 of each sample, without its zero padding), cut into windows of `seq_len` frames.
pub fn npy_clips(path: &Path, seq_len: usize) -> Result<Array4<f32>> {
    let sequences = npy_sequences(path)?;
    let views: Vec<ArrayView3<'_, f32>> = sequences.iter().map(|sequence| sequence.view()).collect();
    windows(&views, seq_len, &path.display().to_string())
}

/// The sequences `(C, T_i, V)` of a `.npy` file of `(N, C, T, V)` clips or of ST-GCN's
/// `(N, C, T, V, M)` samples (body 0 of each, without its zero padding), every value checked.
fn npy_sequences(path: &Path) -> Result<Vec<Array3<f32>>> {
    let bad = |message: String| TrainError::BadData {
        op: "data.path",
        message: format!("{}: {message}", path.display()),
    };
    let (shape, values) = csgn_data::npy::read_npy(path).map_err(|e| data_error("data.path", e))?;
    let exact = "read_npy returns as many values as its shape holds";
    let sequences: Vec<Array3<f32>> = match shape[..] {
        [n, c, t, v] => {
            let all = Array4::from_shape_vec((n, c, t, v), values).expect(exact);
            all.outer_iter().map(|sample| sample.to_owned()).collect()
        }
        // ST-GCN's layout, as `csgn data convert-ntu` writes it: body 0 of every sample (the main
        // actor), without its zero padding.
        [n, c, t, v, m] => {
            let all = ndarray::Array5::from_shape_vec((n, c, t, v, m), values).expect(exact);
            csgn_data::stgcn::bodies_of(all.view(), 0).map_err(|e| data_error("data.path", e))?
        }
        _ => {
            return Err(bad(format!(
                "expected (N, C, T, V) or ST-GCN's (N, C, T, V, M), found shape {shape:?}"
            )));
        }
    };
    for (index, sequence) in sequences.iter().enumerate() {
        if let Some(value) = csgn_data::preprocess::first_bad_value(sequence.view()) {
            return Err(bad(format!("sample {index} holds {value}")));
        }
    }
    Ok(sequences)
}

/// The sequences of a folder converted by `csgn data convert-mmd`: its index and every motion's
/// quaternions as `(4, T_i, 46)`, in the index's order.
pub fn mmd_sequences(dir: &Path) -> Result<(DatasetIndex, Vec<Array3<f32>>)> {
    let index = DatasetIndex::read(dir).map_err(|e| data_error("data.path", e))?;
    let sequences = index
        .sequences
        .par_iter()
        .map(|entry| {
            let motion = index.load(dir, entry).map_err(|e| data_error("data.path", e))?;
            Ok(motion.quaternions)
        })
        .collect::<Result<Vec<Array3<f32>>>>()?;
    Ok((index, sequences))
}

/// The training clips of a converted MMD folder: every motion's `(4, T, 46)` quaternions cut into
/// consecutive windows of `seq_len` frames.
pub fn mmd_clips(dir: &Path, seq_len: usize) -> Result<Array4<f32>> {
    let (index, sequences) = mmd_sequences(dir)?;
    for (entry, sequence) in index.sequences.iter().zip(&sequences) {
        if let Some(bad) = csgn_data::preprocess::first_bad_value(sequence.view()) {
            return Err(TrainError::BadData {
                op: "data",
                message: format!(
                    "{}: motion `{}` ({}) holds {bad}",
                    dir.display(),
                    entry.name,
                    entry.quaternions
                ),
            });
        }
    }
    let views: Vec<ArrayView3<'_, f32>> = sequences.iter().map(|s| s.view()).collect();
    windows(&views, seq_len, &dir.display().to_string())
}

/// The skeleton of a converted MMD folder, from its index (joint names and parents, centre joint
/// `center`): the mmd46 skeleton that the folder's `skeleton.json` also holds.
pub fn mmd_skeleton(dir: &Path) -> Result<Skeleton> {
    let index = DatasetIndex::read(dir).map_err(|e| data_error("data.path", e))?;
    index.skeleton().map_err(|e| data_error("data.path", e))
}
