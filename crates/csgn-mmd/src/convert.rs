//! Conversion of a folder of VMD motions on one model into an mmd46 data set: one long sequence per
//! motion as `.npy` arrays, and a JSON index.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use ndarray::{Array2, Array3, ArrayD, ArrayView2, ArrayView3, IxDyn};
use serde::{Deserialize, Serialize};

use csgn_data::DataError;
use csgn_fs::write_atomic;
use csgn_graph::Skeleton;

use crate::error::MmdError;
use crate::eval::{EvalOptions, ModelEvaluator, MotionMatch};
use crate::math::Vec3;
use crate::mmd46::{
    MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Motion, Mmd46Rig, QUAT_CHANNELS, mmd46_forward_kinematics,
};
use crate::pmd::PmdModel;
use crate::vmd::{VMD_FPS, VmdMotion};

/// The name of the index file in a converted folder.
pub const INDEX_FILE: &str = "index.json";
/// The `format` field of the index.
pub const DATASET_FORMAT: &str = "csgn-mmd46";
/// The skeleton spec written next to the index (csgn-graph JSON: names, parents, centre), which a
/// training configuration can name as its skeleton.
pub const SKELETON_FILE: &str = "skeleton.json";

/// One converted motion in the index. File names are relative to the index's folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceEntry {
    /// The motion's name (its file stem).
    pub name: String,
    /// The VMD file it came from (file name only).
    pub source: String,
    /// The number of frames T (30 fps).
    pub n_frames: usize,
    /// The float32 local quaternions (x, y, z, w), stored (4, 46, T) (see [`transpose_layout`]).
    pub quaternions: String,
    /// The float32 world positions, stored (3, 46, T).
    pub positions: String,
    /// The (3, T) float32 centre trajectory.
    pub centre: String,
}

/// The JSON index of a converted folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetIndex {
    /// Always [`DATASET_FORMAT`].
    pub format: String,
    /// The format version (1).
    pub version: u32,
    /// Frames per second (30).
    pub fps: f64,
    /// The order of the quaternion channels (x, y, z, w).
    pub quaternion_channels: Vec<String>,
    /// The coordinate frame, in words.
    pub frame: String,
    /// The model's name.
    pub model: String,
    /// The mmd46 joint names (English), in array order.
    pub joints: Vec<String>,
    /// The MMD bone name of every joint.
    pub mmd_names: Vec<String>,
    /// The parent joint of every joint (null for the root).
    pub parents: Vec<Option<usize>>,
    /// The rest offset of every joint from its parent (the root's: its rest position), model units.
    pub rest_offsets: Vec<[f64; 3]>,
    /// The converted motions, sorted by name.
    pub sequences: Vec<SequenceEntry>,
}

impl DatasetIndex {
    /// Reads `index.json` from a converted folder.
    pub fn read(dir: impl AsRef<Path>) -> Result<DatasetIndex, MmdError> {
        let path = dir.as_ref().join(INDEX_FILE);
        let label = path.display().to_string();
        let file = File::open(&path).map_err(|e| MmdError::io(label.clone(), "open", e))?;
        let index: DatasetIndex = serde_json::from_reader(BufReader::new(file))
            .map_err(|source| MmdError::Json { file: label.clone(), source })?;
        if index.format != DATASET_FORMAT {
            return Err(MmdError::Invalid {
                file: label,
                section: "index",
                record: "header".to_string(),
                field: "format",
                message: format!("is `{}`, expected `{DATASET_FORMAT}`", index.format),
            });
        }
        Ok(index)
    }

    /// The skeleton of the data set: the index's joint names and parents, centred on the root (the
    /// centre joint), named `mmd46`. Fails when the index's lists do not form a tree.
    pub fn skeleton(&self) -> Result<Skeleton, MmdError> {
        let root = self.parents.iter().position(Option::is_none).unwrap_or(0);
        Ok(Skeleton::from_parents("mmd46", self.joints.clone(), self.parents.clone(), root)?)
    }

    /// Forward kinematics on the mmd46 tree with the index's rest offsets, as
    /// [`Mmd46Rig::forward_kinematics`] with the model the folder was converted from: quaternions
    /// (4, T, 46) and the centre trajectory (3, T) to positions (3, T, 46), model units. Fails when
    /// `rest_offsets` does not list the 46 joints or the arrays have other shapes.
    pub fn forward_kinematics(
        &self,
        quaternions: ArrayView3<'_, f32>,
        centre: ArrayView2<'_, f32>,
    ) -> Result<Array3<f32>, MmdError> {
        let offsets = self.checked_rest_offsets()?;
        mmd46_forward_kinematics(&offsets, quaternions, centre)
    }

    /// The rest offsets as vectors, checked to list the 46 mmd46 joints.
    fn checked_rest_offsets(&self) -> Result<Vec<Vec3>, MmdError> {
        if self.rest_offsets.len() != MMD46_JOINTS.len() {
            return Err(MmdError::Invalid {
                file: INDEX_FILE.to_string(),
                section: "index",
                record: "header".to_string(),
                field: "rest_offsets",
                message: format!("has {} entries, expected {}", self.rest_offsets.len(), MMD46_JOINTS.len()),
            });
        }
        Ok(self.rest_offsets.clone())
    }

    /// Loads sequence `entry` of the folder `dir` back into memory, as (C, T, 46) arrays.
    pub fn load(&self, dir: impl AsRef<Path>, entry: &SequenceEntry) -> Result<Mmd46Motion, MmdError> {
        let dir = dir.as_ref();
        let n_joints = MMD46_JOINTS.len();
        let quaternions = read_npy_f32(&dir.join(&entry.quaternions), &[4, n_joints, entry.n_frames])?;
        let positions = read_npy_f32(&dir.join(&entry.positions), &[3, n_joints, entry.n_frames])?;
        let centre = read_npy_f32(&dir.join(&entry.centre), &[3, entry.n_frames])?;
        let into3 = |a: ArrayD<f32>| {
            transpose_layout(a.into_dimensionality::<ndarray::Ix3>().expect("shape checked on read").view())
        };
        Ok(Mmd46Motion {
            name: entry.name.clone(),
            fps: self.fps,
            quaternions: into3(quaternions),
            positions: into3(positions),
            centre: centre.into_dimensionality::<ndarray::Ix2>().expect("shape checked on read"),
        })
    }
}

/// Swaps the last two axes: a converted folder's `(C, 46, T)` file array as the `(C, T, 46)` of every
/// array in memory (the `(C, T, V)` of the other csgn crates), and back. The result is in standard
/// (C) order.
pub fn transpose_layout(array: ArrayView3<'_, f32>) -> Array3<f32> {
    array.permuted_axes([0, 2, 1]).as_standard_layout().into_owned()
}

/// Writes a float32 `.npy` file (C order), atomically, through csgn-data's one `.npy` writer.
pub fn write_npy_f32(
    path: &Path,
    shape: &[usize],
    values: impl IntoIterator<Item = f32>,
) -> Result<(), MmdError> {
    let write = || {
        let mut writer = csgn_data::npy::NpyWriter::create(path, shape)?;
        writer.extend(values)?;
        writer.finish()
    };
    write().map_err(|e| match e {
        DataError::Io { path, op, source } => MmdError::io(path.display().to_string(), op, source),
        other => MmdError::io(
            path.display().to_string(),
            "write",
            std::io::Error::new(std::io::ErrorKind::InvalidInput, other.to_string()),
        ),
    })
}

/// Reads a float32 `.npy` file, checking its shape.
pub fn read_npy_f32(path: &Path, expected_shape: &[usize]) -> Result<ArrayD<f32>, MmdError> {
    let (shape, values) = csgn_data::npy::read_npy(path)?;
    if shape != expected_shape {
        return Err(MmdError::Shape {
            op: "read_npy_f32",
            what: "array",
            found: shape,
            expected: format!("{expected_shape:?} in {}", path.display()),
        });
    }
    Ok(ArrayD::from_shape_vec(IxDyn(&shape), values)
        .expect("read_npy returns as many values as its shape holds"))
}

/// The number of quaternion channels (x, y, z, w).
const N_QUAT: usize = QUAT_CHANNELS.len();

/// The mmd46 quaternion sequences of `path`, each `(4, T, 46)`: the `(N, 4, T, 46)` that `csgn sample`
/// writes for a model trained on MMD data, or one converted motion's `(4, 46, T)` quaternion file.
/// Every quaternion must have a finite squared length of at least 1e-8, so that it can be normalised;
/// the error names the sequence, joint and frame of the first that does not.
pub fn read_mmd46_sequences(path: &Path) -> Result<Vec<Array3<f32>>, MmdError> {
    let bad = |message: String| MmdError::Data(DataError::format(path, message));
    if !path.is_file() {
        return Err(bad("the input file does not exist".into()));
    }
    let (shape, values) = csgn_data::npy::read_npy(path)?;
    let sequences = match shape[..] {
        [N_QUAT, MMD46_N_JOINTS, t] => {
            let stored = Array3::from_shape_vec((N_QUAT, MMD46_N_JOINTS, t), values)
                .expect("read_npy returns as many values as its shape holds");
            vec![transpose_layout(stored.view())]
        }
        [n, N_QUAT, t, MMD46_N_JOINTS] => {
            let all = ndarray::Array4::from_shape_vec((n, N_QUAT, t, MMD46_N_JOINTS), values)
                .expect("read_npy returns as many values as its shape holds");
            all.outer_iter().map(|seq| seq.to_owned()).collect()
        }
        _ => {
            return Err(bad(format!(
                "shape {shape:?} is neither (N, 4, T, 46) (csgn sample) nor (4, 46, T) (csgn data convert-mmd)"
            )));
        }
    };
    for (seq_idx, seq) in sequences.iter().enumerate() {
        for frame in 0..seq.shape()[1] {
            for joint_idx in 0..MMD46_N_JOINTS {
                let norm2: f32 = (0..N_QUAT).map(|c| seq[[c, frame, joint_idx]].powi(2)).sum();
                if !norm2.is_finite() || norm2 < 1e-8 {
                    return Err(bad(format!(
                        "sequence {seq_idx}, joint {joint_idx}, frame {frame}: quaternion of squared length {norm2} cannot be normalised"
                    )));
                }
            }
        }
    }
    Ok(sequences)
}

/// The `.vmd` files (extension in any case) of `dir`, sorted by file name.
pub fn list_motions(dir: &Path) -> Result<Vec<PathBuf>, MmdError> {
    let label = dir.display().to_string();
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| MmdError::io(label.clone(), "list", e))? {
        let path = entry.map_err(|e| MmdError::io(label.clone(), "list", e))?.path();
        if path.is_file() && path.extension().is_some_and(|ext| ext.eq_ignore_ascii_case("vmd")) {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

/// How every `.vmd` file of `motions_dir` (as [`list_motions`] finds them) matches the PMD model
/// `model_path`: unmatched bone keys (which conversion drops) and a differing model name, per file.
///
/// Fails on the first unreadable model or motion, naming the file.
pub fn match_motion_folder(
    model_path: &Path,
    motions_dir: &Path,
) -> Result<Vec<(PathBuf, MotionMatch)>, MmdError> {
    let evaluator = ModelEvaluator::new(&PmdModel::read_file(model_path)?)?;
    list_motions(motions_dir)?
        .into_iter()
        .map(|path| {
            let motion = VmdMotion::read_file(&path)?;
            let matched = evaluator.match_motion(&motion);
            Ok((path, matched))
        })
        .collect()
}

/// Converts every `.vmd` file of `motions_dir` on the PMD model `model_path` into `out_dir` (created if
/// needed): per motion `<name>.quat.npy` (4, 46, T), `<name>.pos.npy` (3, 46, T) (joints before
/// frames, [`transpose_layout`] of the sampled arrays) and `<name>.centre.npy`
/// (3, T), float32, right-handed; then `index.json` ([`DatasetIndex`]) and the skeleton spec
/// [`SKELETON_FILE`] (the index's skeleton as csgn-graph JSON). `progress(done, total, name)` is
/// called before each motion and once at the end (with `done == total`).
///
/// Fails on the first unreadable model or motion, naming the file.
pub fn convert_motion_folder(
    model_path: &Path,
    motions_dir: &Path,
    out_dir: &Path,
    options: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<DatasetIndex, MmdError> {
    let model = PmdModel::read_file(model_path)?;
    let rig = Mmd46Rig::new(&model)?;
    let motions = list_motions(motions_dir)?;
    std::fs::create_dir_all(out_dir).map_err(|e| MmdError::io(out_dir.display().to_string(), "create", e))?;
    let mut sequences = Vec::with_capacity(motions.len());
    for (motion_idx, path) in motions.iter().enumerate() {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        progress(motion_idx, motions.len(), &name);
        let motion = VmdMotion::read_file(path)?;
        let sampled = rig.sample_motion(&name, &motion, options)?;
        sequences.push(write_sequence(out_dir, path, &sampled)?);
    }
    progress(motions.len(), motions.len(), "");
    let offsets = rig.rest_offsets();
    let index = DatasetIndex {
        format: DATASET_FORMAT.to_string(),
        version: 1,
        fps: VMD_FPS,
        quaternion_channels: QUAT_CHANNELS.iter().map(|c| c.to_string()).collect(),
        frame: "right-handed: MMD's native frame mirrored in z (+Y up, the model faces +Z, its left at +X)"
            .to_string(),
        model: model.name.to_text(),
        joints: MMD46_JOINTS.iter().map(|j| j.name.to_string()).collect(),
        mmd_names: MMD46_JOINTS.iter().map(|j| j.mmd_name.to_string()).collect(),
        parents: MMD46_JOINTS.iter().map(|j| j.parent).collect(),
        rest_offsets: offsets.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect(),
        sequences,
    };
    let index_path = out_dir.join(INDEX_FILE);
    let label = index_path.display().to_string();
    let text =
        serde_json::to_string_pretty(&index).map_err(|source| MmdError::Json { file: label, source })?;
    write_atomic(&index_path, text)?;
    let skeleton_path = out_dir.join(SKELETON_FILE);
    write_atomic(&skeleton_path, index.skeleton()?.to_json_string()?)?;
    Ok(index)
}

/// Writes the three arrays of one sampled motion.
fn write_sequence(out_dir: &Path, source: &Path, sampled: &Mmd46Motion) -> Result<SequenceEntry, MmdError> {
    let name = &sampled.name;
    let entry = SequenceEntry {
        name: name.clone(),
        source: source.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        n_frames: sampled.quaternions.shape()[1],
        quaternions: format!("{name}.quat.npy"),
        positions: format!("{name}.pos.npy"),
        centre: format!("{name}.centre.npy"),
    };
    let write3 = |file: &str, a: &Array3<f32>| {
        let stored = transpose_layout(a.view());
        write_npy_f32(&out_dir.join(file), stored.shape(), stored.iter().copied())
    };
    let write2 =
        |file: &str, a: &Array2<f32>| write_npy_f32(&out_dir.join(file), a.shape(), a.iter().copied());
    write3(&entry.quaternions, &sampled.quaternions)?;
    write3(&entry.positions, &sampled.positions)?;
    write2(&entry.centre, &sampled.centre)?;
    Ok(entry)
}
