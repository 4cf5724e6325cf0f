//! Export of mmd46 sequences: VMD motion for a model and BVH with the mmd46 hierarchy.

use std::fmt::Write as _;

use ndarray::{ArrayView2, ArrayView3};

use crate::error::MmdError;
use crate::math::Quat;
use crate::mmd46::{MMD46_CENTRE, MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Rig, check_sequence};
use crate::name::MmdName;
use crate::vmd::{LINEAR_INTERPOLATION, VMD_BONE_NAME_LEN, VMD_FPS, VmdBoneKey, VmdIkKey, VmdMotion};

/// The unit quaternion at (joint, frame) of a (4, T, 46) array in the crate's right-handed frame.
fn quat_at(quaternions: &ArrayView3<'_, f32>, joint_idx: usize, frame: usize) -> Quat {
    Quat::from_xyzw(std::array::from_fn(|c| quaternions[[c, frame, joint_idx]] as f64)).normalized()
}

/// A VMD motion for the rig's model that plays a (4, T, 46) quaternion sequence (right-handed, channels
/// x, y, z, w, relative to the mmd46 parents) and an optional (3, T) centre trajectory (world positions of
/// センター).
///
/// One key per mmd46 bone per frame (frame t at 30 fps), with linear curves and the model's own bone
/// names. Bones outside mmd46 get no keys, so they stay at rest and each joint's quaternion becomes the
/// bone's local rotation. The centre key moves the centre to the trajectory. Because the legs are given
/// by rotations, an IK key at frame 0 switches every IK chain of the model off.
pub fn mmd46_to_vmd(
    rig: &Mmd46Rig,
    quaternions: ArrayView3<'_, f32>,
    centre: Option<ArrayView2<'_, f32>>,
) -> Result<VmdMotion, MmdError> {
    check_sequence("mmd46_to_vmd", quaternions, centre)?;
    let evaluator = rig.evaluator();
    let bone_names: Vec<MmdName> =
        rig.model_bones().iter().map(|&bone| evaluator.bone_names()[bone].clone()).collect();
    for name in &bone_names {
        if name.as_bytes().len() > VMD_BONE_NAME_LEN {
            return Err(MmdError::BadName {
                name: name.to_text(),
                message: format!("is longer than the {VMD_BONE_NAME_LEN} bytes of a VMD key"),
            });
        }
    }
    let rest_centre = evaluator.rest_positions()[rig.model_bones()[MMD46_CENTRE]];
    let n_frames = quaternions.shape()[1];
    let mut bone_keys = Vec::with_capacity(n_frames * MMD46_N_JOINTS);
    for frame in 0..n_frames {
        for (joint_idx, name) in bone_names.iter().enumerate() {
            let native = quat_at(&quaternions, joint_idx, frame).mirror_z();
            let mut position = [0f32; 3];
            if joint_idx == MMD46_CENTRE
                && let Some(centre) = centre
            {
                for c in 0..3 {
                    position[c] = (centre[[c, frame]] as f64 - rest_centre[c]) as f32;
                }
                // Right-handed to native: mirror z.
                position[2] = -position[2];
            }
            bone_keys.push(VmdBoneKey {
                name: name.clone(),
                frame: frame as u32,
                position,
                rotation: native.to_xyzw().map(|v| v as f32),
                interpolation: LINEAR_INTERPOLATION,
            });
        }
    }
    let switches = (0..evaluator.n_chains())
        .map(|chain_idx| (evaluator.bone_names()[evaluator.chain_bones(chain_idx).0].clone(), false))
        .collect::<Vec<_>>();
    let ik_keys =
        if switches.is_empty() { Vec::new() } else { vec![VmdIkKey { frame: 0, show: 1, switches }] };
    Ok(VmdMotion { model_name: rig.model_name().clone(), bone_keys, ik_keys, ..VmdMotion::default() })
}

/// Options of [`mmd46_to_bvh`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhOptions {
    /// Multiplies every offset and position (1.0 keeps MMD units, about 8 cm each).
    pub scale: f64,
    /// Seconds per frame (1/30 for MMD motion).
    pub frame_time: f64,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions { scale: 1.0, frame_time: 1.0 / VMD_FPS }
    }
}

/// Euler angles (z, x, y) in degrees with R = Rz(z) Rx(x) Ry(y), the order of BVH channels
/// `Zrotation Xrotation Yrotation`.
pub fn euler_zxy_degrees(q: Quat) -> [f64; 3] {
    let m = q.to_matrix();
    let x = m[2][1].clamp(-1.0, 1.0).asin();
    let (z, y) = if m[2][1].abs() < 1.0 - 1e-12 {
        ((-m[0][1]).atan2(m[1][1]), (-m[2][0]).atan2(m[2][2]))
    } else {
        // Gimbal lock (x = +-90 degrees): put the whole remaining rotation into z.
        (m[1][0].atan2(m[0][0]), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

/// BVH text of a (4, T, 46) quaternion sequence with a (3, T) centre trajectory, on the mmd46 hierarchy
/// with the rig's rest offsets, in the crate's right-handed frame (+Y up, facing +Z).
///
/// The root `center` has a zero OFFSET and six channels whose positions are the absolute centre
/// trajectory (so readers that add the OFFSET and readers that take the channels as absolute agree); every
/// other joint has its rest offset and the channels `Zrotation Xrotation Yrotation` in degrees. Leaves
/// end in an End Site at the model's tail bone (e.g. 頭先), or half their own offset where the model has
/// none.
pub fn mmd46_to_bvh(
    rig: &Mmd46Rig,
    quaternions: ArrayView3<'_, f32>,
    centre: ArrayView2<'_, f32>,
    options: &BvhOptions,
) -> Result<String, MmdError> {
    check_sequence("mmd46_to_bvh", quaternions, Some(centre))?;
    let children: Vec<Vec<usize>> = (0..MMD46_N_JOINTS)
        .map(|j| (0..MMD46_N_JOINTS).filter(|&c| MMD46_JOINTS[c].parent == Some(j)).collect())
        .collect();
    let offsets = rig.rest_offsets();
    let mut out = String::from("HIERARCHY\n");
    let mut channel_order = Vec::with_capacity(MMD46_N_JOINTS);
    write_joint(&mut out, rig, &children, &offsets, options.scale, MMD46_CENTRE, 0, &mut channel_order);
    let n_frames = quaternions.shape()[1];
    let _ = writeln!(out, "MOTION\nFrames: {n_frames}\nFrame Time: {:.8}", options.frame_time);
    for frame in 0..n_frames {
        let mut values: Vec<f64> = Vec::with_capacity(3 + 3 * MMD46_N_JOINTS);
        for &joint_idx in &channel_order {
            if joint_idx == MMD46_CENTRE {
                values.extend((0..3).map(|c| centre[[c, frame]] as f64 * options.scale));
            }
            values.extend(euler_zxy_degrees(quat_at(&quaternions, joint_idx, frame)));
        }
        let line: Vec<String> = values.iter().map(|v| format!("{v:.6}")).collect();
        out.push_str(&line.join(" "));
        out.push('\n');
    }
    Ok(out)
}

/// Writes one joint block (and its children) of the BVH hierarchy; records the channel order.
fn write_joint(
    out: &mut String,
    rig: &Mmd46Rig,
    children: &[Vec<usize>],
    offsets: &ndarray::Array2<f64>,
    scale: f64,
    joint_idx: usize,
    depth: usize,
    channel_order: &mut Vec<usize>,
) {
    let indent = "  ".repeat(depth);
    let joint = &MMD46_JOINTS[joint_idx];
    channel_order.push(joint_idx);
    if joint_idx == MMD46_CENTRE {
        let _ = writeln!(
            out,
            "{indent}ROOT {}\n{indent}{{\n{indent}  OFFSET 0.000000 0.000000 0.000000",
            joint.name
        );
        let _ =
            writeln!(out, "{indent}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation");
    } else {
        let o = offsets.row(joint_idx);
        let _ = writeln!(
            out,
            "{indent}JOINT {}\n{indent}{{\n{indent}  OFFSET {:.6} {:.6} {:.6}",
            joint.name,
            o[0] * scale,
            o[1] * scale,
            o[2] * scale
        );
        let _ = writeln!(out, "{indent}  CHANNELS 3 Zrotation Xrotation Yrotation");
    }
    if children[joint_idx].is_empty() {
        let end = rig.end_offsets()[joint_idx].unwrap_or_else(|| {
            let o = offsets.row(joint_idx);
            [0.5 * o[0], 0.5 * o[1], 0.5 * o[2]]
        });
        let _ = writeln!(
            out,
            "{indent}  End Site\n{indent}  {{\n{indent}    OFFSET {:.6} {:.6} {:.6}\n{indent}  }}",
            end[0] * scale,
            end[1] * scale,
            end[2] * scale
        );
    }
    for &child in &children[joint_idx] {
        write_joint(out, rig, children, offsets, scale, child, depth + 1, channel_order);
    }
    let _ = writeln!(out, "{indent}}}");
}
