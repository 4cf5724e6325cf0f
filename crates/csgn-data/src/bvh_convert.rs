//! A folder of BVH files as training clips `(N, 3, T, V)` with their skeleton, the layout that an
//! `npy` training source reads (`csgn data convert-bvh`).
//!
//! Every file must have the same hierarchy (joint names and parents). Joint positions come from
//! [`Bvh::positions`], are multiplied by a scale (centimetres to metres by default), resampled to a
//! frame rate, turned upright and cut into consecutive clips of a fixed length.
//!
//! # Up axis
//! Most BVH files are y-up, but some exporters write z-up files (for example the AnimatedDrawings
//! captures). [`detect_up`] calls a file z-up when its joints spread further along z than along y,
//! on average over its frames: a standing, walking or dancing person is taller than deep. A z-up file
//! is turned y-up by the rotation `(x, y, z) -> (x, z, -y)` (-90 degrees about x), so that every
//! converted clip is y-up, as NTU's data and `csgn render`'s default expect.
//!
//! # Output
//! [`BvhDataset::write`] puts into a folder `data.npy` (float32 `(N, 3, T, V)`), `skeleton.json`
//! (the hierarchy as a csgn-graph skeleton spec, centred on the root) and `index.json`
//! ([`BvhIndex`], format `csgn-bvh/1`: the settings and, per file, its up axis, frame counts and
//! which clips it gave).

use std::path::{Path, PathBuf};

use ndarray::{Array3, Array4, s};
use serde::{Deserialize, Serialize};

use crate::bvh::Bvh;
use crate::error::{DataError, Result};
use crate::preprocess;

/// The `format` field of [`BvhIndex`].
pub const BVH_INDEX_FORMAT: &str = "csgn-bvh/1";
/// The clips file of a converted folder.
pub const DATA_FILE: &str = "data.npy";
/// The skeleton spec of a converted folder.
pub const SKELETON_FILE: &str = "skeleton.json";
/// The index of a converted folder.
pub const INDEX_FILE: &str = "index.json";

/// The most frames resampling may make of each frame of a file (a bound on memory: a file's
/// `Frame Time` can claim any duration).
pub const MAX_UPSAMPLING: usize = 16;

/// The vertical axis of a BVH file's world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +y is up (most BVH files, NTU).
    Y,
    /// +z is up.
    Z,
}

/// How [`convert_bvh_files`] chooses each file's up axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpChoice {
    /// [`detect_up`] per file.
    Auto,
    /// Every file is this axis up.
    Fixed(UpAxis),
}

/// The up axis of joint positions `(T, V, 3)`: [`UpAxis::Z`] when the joints spread further along z
/// than along y, averaged over frames (see the module documentation), otherwise [`UpAxis::Y`].
pub fn detect_up(positions: &Array3<f64>) -> UpAxis {
    let (mut spread_y, mut spread_z) = (0.0, 0.0);
    for frame in positions.outer_iter() {
        let extent = |c: usize| {
            let values = frame.column(c);
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            hi - lo
        };
        spread_y += extent(1);
        spread_z += extent(2);
    }
    if spread_z > spread_y { UpAxis::Z } else { UpAxis::Y }
}

/// Turns a `(3, T, V)` sequence of a z-up file y-up: `(x, y, z) -> (x, z, -y)`.
pub fn z_up_to_y_up(sequence: &mut Array3<f32>) {
    let y = sequence.slice(s![1, .., ..]).to_owned();
    let z = sequence.slice(s![2, .., ..]).to_owned();
    sequence.slice_mut(s![1, .., ..]).assign(&z);
    sequence.slice_mut(s![2, .., ..]).assign(&y.mapv(|v| -v));
}

/// Settings of [`convert_bvh_files`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvertBvhConfig {
    /// Multiplies every position (0.01: centimetres to metres).
    pub scale: f64,
    /// The frame rate of the clips; every file is resampled to it (linearly).
    pub fps: f64,
    /// Frames per clip (`T`); a file gives `floor(frames / T)` consecutive clips.
    pub clip_frames: usize,
    /// How each file's up axis is chosen.
    pub up: UpChoice,
}

impl Default for ConvertBvhConfig {
    fn default() -> Self {
        ConvertBvhConfig { scale: 0.01, fps: 30.0, clip_frames: 64, up: UpChoice::Auto }
    }
}

/// One converted file in [`BvhIndex`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BvhFileEntry {
    /// The file name.
    pub source: String,
    /// The up axis the file was read with (z-up files are turned y-up).
    pub up: UpAxis,
    /// Whether the up axis was detected (`false`: given).
    pub up_detected: bool,
    /// The file's frame count.
    pub source_frames: usize,
    /// The file's frames per second.
    pub source_fps: f64,
    /// Frames after resampling to the index's `fps`.
    pub frames: usize,
    /// The row of `data.npy` holding this file's first clip.
    pub first_clip: usize,
    /// The number of clips (0 for a file shorter than one clip).
    pub n_clips: usize,
    /// The figure's mean height in output units: the extent along the up axis, averaged over frames.
    pub height: f64,
}

/// The `index.json` of a converted folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BvhIndex {
    /// Always [`BVH_INDEX_FORMAT`].
    pub format: String,
    /// The position scale applied.
    pub scale: f64,
    /// Frames per second of the clips.
    pub fps: f64,
    /// Frames per clip.
    pub clip_frames: usize,
    /// The joint names, in array order.
    pub joints: Vec<String>,
    /// The parent of every joint (null for the root).
    pub parents: Vec<Option<usize>>,
    /// The files, in conversion order.
    pub files: Vec<BvhFileEntry>,
}

impl BvhIndex {
    /// Reads `index.json` from a converted folder.
    pub fn read(dir: impl AsRef<Path>) -> Result<BvhIndex> {
        let path = dir.as_ref().join(INDEX_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| DataError::io(&path, "read", e))?;
        let index: BvhIndex = serde_json::from_str(&text)
            .map_err(|e| DataError::format(&path, format!("not a {BVH_INDEX_FORMAT} index: {e}")))?;
        if index.format != BVH_INDEX_FORMAT {
            return Err(DataError::format(
                &path,
                format!("format `{}` is not {BVH_INDEX_FORMAT}", index.format),
            ));
        }
        Ok(index)
    }
}

/// A converted folder's contents in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhDataset {
    /// The clips, `(N, 3, T, V)`, y-up, output units.
    pub clips: Array4<f32>,
    /// The skeleton of the hierarchy, named `bvh`, centred on the root.
    pub skeleton: csgn_graph::Skeleton,
    /// What was converted, and how.
    pub index: BvhIndex,
}

impl BvhDataset {
    /// Writes `data.npy`, `skeleton.json` and `index.json` into `dir` (created if needed).
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, "create directory", e))?;
        let data = dir.join(DATA_FILE);
        let values = self.clips.as_standard_layout();
        crate::npy::write_npy(&data, self.clips.shape(), values.as_slice().expect("standard layout"))?;
        let skeleton = dir.join(SKELETON_FILE);
        csgn_fs::write_atomic(&skeleton, self.skeleton.to_json_string()?)?;
        let index = dir.join(INDEX_FILE);
        let text = serde_json::to_string_pretty(&self.index).expect("the index serialises");
        csgn_fs::write_atomic(&index, text)?;
        Ok(vec![data, skeleton, index])
    }
}

/// The `.bvh` files (extension in any case) of `dir`, sorted by name.
pub fn list_bvh_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, "list", e))? {
        let path = entry.map_err(|e| DataError::io(dir, "list", e))?.path();
        if path.is_file() && path.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

/// Converts BVH files of one hierarchy into clips (see the module documentation).
///
/// Fails on an unreadable file, a file whose hierarchy differs from the first one's (naming the
/// first differing joint), settings that are not positive and finite, or when no file is as long as
/// one clip.
pub fn convert_bvh_files(paths: &[PathBuf], config: &ConvertBvhConfig) -> Result<BvhDataset> {
    let op = "convert_bvh_files";
    if !(config.scale.is_finite() && config.scale > 0.0) {
        return Err(DataError::invalid(op, format!("scale {} is not positive", config.scale)));
    }
    if !(config.fps.is_finite() && config.fps > 0.0) {
        return Err(DataError::invalid(op, format!("fps {} is not positive", config.fps)));
    }
    if config.clip_frames == 0 {
        return Err(DataError::invalid(op, "clips of 0 frames"));
    }
    let Some(first_path) = paths.first() else {
        return Err(DataError::invalid(op, "no BVH files"));
    };
    let mut joints: Vec<String> = Vec::new();
    let mut parents: Vec<Option<usize>> = Vec::new();
    let mut skeleton = None;
    let mut sequences: Vec<Array3<f32>> = Vec::with_capacity(paths.len());
    let mut files = Vec::with_capacity(paths.len());
    for path in paths {
        let bvh = Bvh::read(path)?;
        if skeleton.is_none() {
            joints = bvh.joint_names();
            parents = bvh.parents();
            skeleton = Some(bvh.skeleton("bvh", None)?);
        } else if let Some(message) = hierarchy_difference(&joints, &parents, &bvh) {
            return Err(DataError::format(path, format!("{message} (in {})", first_path.display())));
        }
        let positions = bvh.positions();
        let (up, up_detected) = match config.up {
            UpChoice::Auto => (detect_up(&positions), true),
            UpChoice::Fixed(axis) => (axis, false),
        };
        let mut sequence = Array3::from_shape_fn((3, bvh.n_frames(), bvh.n_joints()), |(c, t, v)| {
            (positions[[t, v, c]] * config.scale) as f32
        });
        if up == UpAxis::Z {
            z_up_to_y_up(&mut sequence);
        }
        let source_fps = 1.0 / bvh.frame_time;
        if bvh.n_frames() > 1 {
            // The same duration at the target rate; a file already at that rate is kept as it is.
            let duration = (bvh.n_frames() - 1) as f64 * bvh.frame_time;
            let frames = (duration * config.fps).round() + 1.0;
            if frames > (MAX_UPSAMPLING * bvh.n_frames()) as f64 {
                return Err(DataError::format(
                    path,
                    format!(
                        "{} frames of {} s at {} fps would be {frames} frames, over {MAX_UPSAMPLING} times as many",
                        bvh.n_frames(),
                        bvh.frame_time,
                        config.fps
                    ),
                ));
            }
            let frames = frames as usize;
            if frames != bvh.n_frames() {
                sequence = preprocess::resample(sequence.view(), frames)?;
            }
        }
        let frames = sequence.shape()[1];
        let height = mean_extent(&sequence, 1);
        files.push(BvhFileEntry {
            source: path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            up,
            up_detected,
            source_frames: bvh.n_frames(),
            source_fps,
            frames,
            first_clip: 0,
            n_clips: frames / config.clip_frames,
            height,
        });
        sequences.push(sequence);
    }
    let n_clips: usize = files.iter().map(|f| f.n_clips).sum();
    if n_clips == 0 {
        let longest = files.iter().map(|f| f.frames).max().unwrap_or(0);
        return Err(DataError::invalid(
            op,
            format!(
                "no file is as long as one clip of {} frames (the longest has {longest} at {} fps)",
                config.clip_frames, config.fps
            ),
        ));
    }
    let t = config.clip_frames;
    let mut clips = Array4::zeros((n_clips, 3, t, joints.len()));
    let mut row = 0;
    for (entry, sequence) in files.iter_mut().zip(&sequences) {
        entry.first_clip = row;
        for k in 0..entry.n_clips {
            clips.slice_mut(s![row, .., .., ..]).assign(&sequence.slice(s![.., k * t..(k + 1) * t, ..]));
            row += 1;
        }
    }
    let index = BvhIndex {
        format: BVH_INDEX_FORMAT.to_string(),
        scale: config.scale,
        fps: config.fps,
        clip_frames: t,
        joints,
        parents,
        files,
    };
    Ok(BvhDataset { clips, skeleton: skeleton.expect("set by the first file"), index })
}

/// How `bvh`'s hierarchy differs from `joints` and `parents`, in words, or `None`.
fn hierarchy_difference(joints: &[String], parents: &[Option<usize>], bvh: &Bvh) -> Option<String> {
    if bvh.n_joints() != joints.len() {
        return Some(format!("{} joints where the first file has {}", bvh.n_joints(), joints.len()));
    }
    bvh.joints.iter().enumerate().find_map(|(j, joint)| {
        (joint.name != joints[j] || joint.parent != parents[j]).then(|| {
            format!(
                "joint {j} is `{}` (parent {:?}) where the first file has `{}` (parent {:?})",
                crate::error::excerpt(&joint.name),
                joint.parent,
                joints[j],
                parents[j]
            )
        })
    })
}

/// The extent of a `(3, T, V)` sequence along `axis`, averaged over frames.
fn mean_extent(sequence: &Array3<f32>, axis: usize) -> f64 {
    let n_frames = sequence.shape()[1];
    if n_frames == 0 {
        return 0.0;
    }
    let total: f64 = (0..n_frames)
        .map(|t| {
            let values = sequence.slice(s![axis, t, ..]);
            let lo = values.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            f64::from(hi - lo)
        })
        .sum();
    total / n_frames as f64
}
