//! Joint positions `(3, T, V)` from any sequence file the viewers draw, with mmd46 quaternions turned
//! into positions by forward kinematics.

use std::path::Path;

use ndarray::{Array3, Array4, Array5, s};

use csgn_data::{DataError, npy, stgcn};
use csgn_graph::Skeleton;

use crate::convert::transpose_layout;
use crate::error::MmdError;
use crate::mmd46::{MMD46_N_JOINTS, Mmd46Rig, mmd46_skeleton};
use crate::pmd::PmdModel;

/// The sequences [`read_positions`] read, and a note on a file whose layout was adapted.
#[derive(Debug, Clone)]
pub struct PositionSequences {
    /// Joint positions `(3, T, V)`, one per sequence.
    pub sequences: Vec<Array3<f32>>,
    /// Set when the file was `(N, C, T, V, M)`: what was drawn of it.
    pub note: Option<String>,
}

/// Reads the positions `(3, T, V)` of up to `n` sequences of `path` for `skeleton`.
///
/// `path` is a float32 or float64 `.npy` of shape `(N, C, T, V)`, one `(C, T, V)` sequence, ST-GCN's
/// `(N, C, T, V, M)` (body 0 of each sample, without its zero padding), or a converted mmd46 motion's
/// `(C, 46, T)`. C = 3 is positions; C = 4 is mmd46 local quaternions, which need the mmd46 skeleton
/// and the model file `model`, bound once into `rig` and reused for later files.
pub fn read_positions(
    path: &Path,
    n: usize,
    skeleton: &Skeleton,
    model: Option<&Path>,
    rig: &mut Option<Mmd46Rig>,
) -> Result<PositionSequences, MmdError> {
    let bad = |message: String| MmdError::Data(DataError::format(path, message));
    if !path.is_file() {
        return Err(bad("the input file does not exist".into()));
    }
    let (shape, values) = npy::read_npy(path)?;
    let n_joints = skeleton.n_joints();
    let exact = "read_npy returns as many values as its shape holds";
    let mut note = None;
    let sequences: Vec<(usize, Array3<f32>)> = match shape[..] {
        // (4, 46, T) and (3, 46, T) from `csgn data convert-mmd`: joints before frames.
        [c @ (3 | 4), MMD46_N_JOINTS, t] if n_joints == MMD46_N_JOINTS && t != MMD46_N_JOINTS => {
            let stored = Array3::from_shape_vec((c, MMD46_N_JOINTS, t), values).expect(exact);
            vec![(c, transpose_layout(stored.view()))]
        }
        [c, t, v] => vec![(c, Array3::from_shape_vec((c, t, v), values).expect(exact))],
        [n_file, c, t, v] => {
            let all = Array4::from_shape_vec((n_file, c, t, v), values).expect(exact);
            all.outer_iter().take(n).map(|seq| (c, seq.to_owned())).collect()
        }
        // ST-GCN's layout, as `csgn data convert-ntu` writes it: the first body slot (the main actor
        // unless the body order came from a file), without the zero padding.
        [n_file, c, t, v, m] => {
            note = Some(format!(
                "{} is (N, C, T, V, M) = {shape:?}: drawing body 0 of each sample, zero padding removed",
                path.display()
            ));
            let all = Array5::from_shape_vec((n_file, c, t, v, m), values).expect(exact);
            let bodies = stgcn::bodies_of(all.slice(s![..n.min(n_file), .., .., .., ..]), 0)?;
            bodies.into_iter().map(|seq| (c, seq)).collect()
        }
        _ => {
            return Err(bad(format!(
                "shape {shape:?} is neither (N, C, T, V), (N, C, T, V, M) nor (C, T, V)"
            )));
        }
    };
    let mut out = Vec::with_capacity(sequences.len());
    for (seq_idx, (channels, seq)) in sequences.into_iter().enumerate() {
        let (n_frames, v) = (seq.shape()[1], seq.shape()[2]);
        if v != n_joints {
            return Err(bad(format!(
                "sequence {seq_idx} has V = {v} joints, skeleton {} has {n_joints}",
                skeleton.name()
            )));
        }
        if n_frames == 0 {
            return Err(bad(format!("sequence {seq_idx} has no frames")));
        }
        match channels {
            3 => out.push(seq),
            4 => {
                if n_joints != MMD46_N_JOINTS || skeleton.name() != mmd46_skeleton().name() {
                    return Err(bad("C = 4 (mmd46 quaternions) needs --skeleton mmd46".into()));
                }
                let rig = match rig {
                    Some(rig) => rig,
                    None => {
                        let Some(model) = model else {
                            return Err(bad(
                                "C = 4 holds mmd46 quaternions; give the model with --model M.pmd (e.g. mei.pmd)".into(),
                            ));
                        };
                        let bound = Mmd46Rig::new(&PmdModel::read_file(model)?).map_err(|e| {
                            MmdError::Data(DataError::format(model, format!("binding the mmd46 joints: {e}")))
                        })?;
                        rig.insert(bound)
                    }
                };
                let positions = rig
                    .positions_with_rest_centre(seq.view())
                    .map_err(|e| bad(format!("sequence {seq_idx}: forward kinematics: {e}")))?;
                out.push(positions);
            }
            c => {
                return Err(bad(format!(
                    "C = {c} channels; expected 3 (positions) or 4 (mmd46 quaternions)"
                )));
            }
        }
    }
    Ok(PositionSequences { sequences: out, note })
}
