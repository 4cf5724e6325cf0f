//! MikuMikuDance (MMD) for csgn-rs: the paper's MikuDance data (section 5, Table 1: 46 joints, quaternions
//! (4, T, 46)) built from MMD files users have, and generated dances given back to MMD and Blender.
//!
//! - Reading: [`PmdModel`] (header through the IK chains) and [`VmdMotion`] (every section; a file may end
//!   after any complete section). Names are Shift-JIS [`MmdName`]s matched on their stored bytes, as MMD
//!   does. Malformed or truncated files give an [`MmdError`] naming the file, section, record and field.
//! - Evaluation: [`ModelEvaluator`] samples a motion on a model with MMD's semantics (as MMDAgent's
//!   `MotionController.cpp` does): keys grouped by exact name and sorted, Bezier easing from the later
//!   key's interpolation bytes ([`bezier_ease`]), slerp, holds before and after the keys, forward
//!   kinematics with the bone-type rules (5: copy, 9: follow) and the model's IK chains by MMDAgent's
//!   cyclic coordinate descent with the knee rule.
//! - The mmd46 joint set ([`MMD46_JOINTS`], [`mmd46_skeleton`], [`mmd46_pyramid`]: 46 -> 20 -> 4 -> 1,
//!   the paper reports 46 -> 20 -> 5 -> 1 for its unpublished list) and [`Mmd46Rig::sample_motion`]:
//!   local quaternions relative to the mmd46 parent (4, T, 46) with continuous signs, world positions
//!   (3, T, 46) and the centre trajectory (3, T): `(C, T, V)` like every array of csgn-rs (a converted
//!   folder's files keep joints before frames, [`transpose_layout`]).
//! - Export: [`mmd46_to_vmd`] (one linear key per bone per frame, the model's bone names, IK switched off)
//!   and [`mmd46_to_bvh`] (the mmd46 hierarchy with the model's rest offsets).
//! - Data sets: [`convert_motion_folder`] writes one `.npy` sequence per motion and a JSON
//!   [`DatasetIndex`]; [`match_motion_folder`] reports the bone keys that match no bone of the model
//!   (conversion drops them) and motions made for another model ([`MotionMatch`]).
//!
//! Coordinates: all outputs use a right-handed frame, MMD's native left-handed frame (+Y up, the model
//! facing -Z, its left side at +X) mirrored in z: positions (x, y, -z) and quaternions (-x, -y, z, w) of
//! the native values. So +Y is up, the model faces +Z, its left side is at +X, and knees bend by positive
//! angles about X. Quaternion channels are (x, y, z, w) ([`QUAT_CHANNELS`]); units are MMD units.
//!
//! ```
//! use csgn_mmd::{
//!     EvalOptions, LINEAR_INTERPOLATION, MmdName, Mmd46Rig, PmdModel, VmdBoneKey, VmdMotion, mmd46_to_vmd,
//! };
//!
//! let model = PmdModel::read_file(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mei.pmd"))?;
//! assert_eq!((model.bones.len(), model.ik_chains.len()), (142, 4));
//!
//! // A one-second motion: the head turns by 0.5 rad about Y.
//! let turn = |frame, angle: f32| VmdBoneKey {
//!     name: MmdName::encode("頭", 15).unwrap(),
//!     frame,
//!     position: [0.0; 3],
//!     rotation: [0.0, (angle / 2.0).sin(), 0.0, (angle / 2.0).cos()],
//!     interpolation: LINEAR_INTERPOLATION,
//! };
//! let motion = VmdMotion { bone_keys: vec![turn(0, 0.0), turn(30, 0.5)], ..VmdMotion::default() };
//!
//! let rig = Mmd46Rig::new(&model)?;
//! let sampled = rig.sample_motion("turn", &motion, &EvalOptions::default())?;
//! assert_eq!(sampled.quaternions.shape(), &[4, 31, 46]); // (C, T, V)
//!
//! // Back to VMD for the same model, and read again: the same rotations.
//! let exported = mmd46_to_vmd(&rig, sampled.quaternions.view(), Some(sampled.centre.view()))?;
//! let again = VmdMotion::from_bytes(&exported.to_bytes(), "turn.vmd")?;
//! let replayed = rig.sample_motion("turn", &again, &EvalOptions::default())?;
//! let max_diff = (&replayed.quaternions - &sampled.quaternions).iter().fold(0f32, |m, v| m.max(v.abs()));
//! assert!(max_diff < 1e-6);
//! # Ok::<(), csgn_mmd::MmdError>(())
//! ```

mod bytes;
mod convert;
mod curve;
mod error;
mod eval;
mod export;
pub mod math;
mod mmd46;
mod name;
mod pmd;
mod positions;
mod vmd;

pub use convert::{
    DATASET_FORMAT, DatasetIndex, INDEX_FILE, SKELETON_FILE, SequenceEntry, convert_motion_folder,
    list_motions, match_motion_folder, read_mmd46_sequences, read_npy_f32, transpose_layout, write_npy_f32,
};
pub use curve::bezier_ease;
pub use error::MmdError;
pub use eval::{BoneState, BoundMotion, EvalOptions, MAX_IK_WORK, ModelEvaluator, MotionMatch, Pose};
pub use export::{BvhOptions, euler_zxy_degrees, mmd46_to_bvh, mmd46_to_vmd};
pub use mmd46::{
    MMD46_CENTRE, MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Joint, Mmd46Motion, Mmd46Rig, QUAT_CHANNELS,
    mmd46_pyramid, mmd46_skeleton,
};
pub use name::MmdName;
pub use pmd::{BoneType, MAX_IK_ITERATIONS, MIN_IK_STEP, PmdBone, PmdIkChain, PmdModel, bone_depths};
pub use positions::{PositionSequences, read_positions};
pub use vmd::{
    LINEAR_INTERPOLATION, VMD_BONE_NAME_LEN, VMD_FPS, VMD_IK_NAME_LEN, VMD_MAGIC, VMD_MODEL_NAME_LEN,
    VmdBoneKey, VmdCameraKey, VmdIkKey, VmdLightKey, VmdMorphKey, VmdMotion, VmdShadowKey,
    interpolation_bytes,
};
