//! MikuMikuDance for csgn-rs.
#![doc = "(crate docs are completed below)"]

mod bytes;
mod curve;
mod error;
mod eval;
mod export;
pub mod math;
mod mmd46;
mod name;
mod pmd;
mod vmd;

pub use curve::bezier_ease;
pub use error::MmdError;
pub use eval::{BoneState, BoundMotion, EvalOptions, ModelEvaluator, Pose};
pub use export::{BvhOptions, euler_zxy_degrees, mmd46_to_bvh, mmd46_to_vmd};
pub use mmd46::{
    MMD46_CENTRE, MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Joint, Mmd46Motion, Mmd46Rig, QUAT_CHANNELS,
    mmd46_pyramid, mmd46_skeleton,
};
pub use name::MmdName;
pub use pmd::{BoneType, PmdBone, PmdIkChain, PmdModel};
pub use vmd::{
    LINEAR_INTERPOLATION, VMD_BONE_NAME_LEN, VMD_FPS, VMD_IK_NAME_LEN, VMD_MAGIC, VMD_MODEL_NAME_LEN,
    VmdBoneKey, VmdCameraKey, VmdIkKey, VmdLightKey, VmdMorphKey, VmdMotion, VmdShadowKey,
    interpolation_bytes,
};
