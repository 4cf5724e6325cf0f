//! The toolkit's 46-joint set "mmd46" (defined here), its skeleton and pyramid, and motion sampling into
//! (4, T, 46) quaternions, (3, T, 46) world positions and the centre trajectory.

use csgn_graph::{GraphPyramid, Skeleton};
use ndarray::{Array2, Array3, ArrayView2, ArrayView3};

use crate::error::MmdError;
use crate::eval::{EvalOptions, ModelEvaluator};
use crate::math::{Quat, Vec3, add, sub};
use crate::name::MmdName;
use crate::pmd::PmdModel;
use crate::vmd::{VMD_FPS, VmdMotion};

/// The number of mmd46 joints.
pub const MMD46_N_JOINTS: usize = 46;

/// The order of the quaternion channels of every (4, T, 46) array: x, y, z, w.
pub const QUAT_CHANNELS: [&str; 4] = ["x", "y", "z", "w"];

/// One mmd46 joint: an English name for the skeleton, the MMD bone name and the parent within the set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mmd46Joint {
    /// English name, used as the [`Skeleton`] joint name.
    pub name: &'static str,
    /// The standard MMD bone name (Shift-JIS-encodable, at most 15 bytes).
    pub mmd_name: &'static str,
    /// The parent joint within mmd46; `None` for the root (the centre).
    pub parent: Option<usize>,
}

const fn joint(name: &'static str, mmd_name: &'static str, parent: Option<usize>) -> Mmd46Joint {
    Mmd46Joint { name, mmd_name, parent }
}

/// Index of the centre (root) joint.
pub const MMD46_CENTRE: usize = 0;
const UPPER_BODY2: usize = 3;
const LEFT_WRIST: usize = 14;
const RIGHT_WRIST: usize = 17;

/// The mmd46 joints: trunk (6), legs (6), arms (6), left-hand fingers (14), right-hand fingers (14).
///
/// Bones between set members are skipped (groove グルーブ, shoulder 肩, the twist bones 腕捩 and 手捩),
/// so a joint's quaternion is computed from world rotations: inverse(parent world) * own world.
pub const MMD46_JOINTS: [Mmd46Joint; MMD46_N_JOINTS] = [
    joint("center", "センター", None),
    joint("lower_body", "下半身", Some(0)),
    joint("upper_body", "上半身", Some(0)),
    joint("upper_body2", "上半身2", Some(2)),
    joint("neck", "首", Some(UPPER_BODY2)),
    joint("head", "頭", Some(4)),
    joint("left_leg", "左足", Some(1)),
    joint("left_knee", "左ひざ", Some(6)),
    joint("left_ankle", "左足首", Some(7)),
    joint("right_leg", "右足", Some(1)),
    joint("right_knee", "右ひざ", Some(9)),
    joint("right_ankle", "右足首", Some(10)),
    joint("left_arm", "左腕", Some(UPPER_BODY2)),
    joint("left_elbow", "左ひじ", Some(12)),
    joint("left_wrist", "左手首", Some(13)),
    joint("right_arm", "右腕", Some(UPPER_BODY2)),
    joint("right_elbow", "右ひじ", Some(15)),
    joint("right_wrist", "右手首", Some(16)),
    joint("left_thumb1", "左親指１", Some(LEFT_WRIST)),
    joint("left_thumb2", "左親指２", Some(18)),
    joint("left_index1", "左人指１", Some(LEFT_WRIST)),
    joint("left_index2", "左人指２", Some(20)),
    joint("left_index3", "左人指３", Some(21)),
    joint("left_middle1", "左中指１", Some(LEFT_WRIST)),
    joint("left_middle2", "左中指２", Some(23)),
    joint("left_middle3", "左中指３", Some(24)),
    joint("left_ring1", "左薬指１", Some(LEFT_WRIST)),
    joint("left_ring2", "左薬指２", Some(26)),
    joint("left_ring3", "左薬指３", Some(27)),
    joint("left_little1", "左小指１", Some(LEFT_WRIST)),
    joint("left_little2", "左小指２", Some(29)),
    joint("left_little3", "左小指３", Some(30)),
    joint("right_thumb1", "右親指１", Some(RIGHT_WRIST)),
    joint("right_thumb2", "右親指２", Some(32)),
    joint("right_index1", "右人指１", Some(RIGHT_WRIST)),
    joint("right_index2", "右人指２", Some(34)),
    joint("right_index3", "右人指３", Some(35)),
    joint("right_middle1", "右中指１", Some(RIGHT_WRIST)),
    joint("right_middle2", "右中指２", Some(37)),
    joint("right_middle3", "右中指３", Some(38)),
    joint("right_ring1", "右薬指１", Some(RIGHT_WRIST)),
    joint("right_ring2", "右薬指２", Some(40)),
    joint("right_ring3", "右薬指３", Some(41)),
    joint("right_little1", "右小指１", Some(RIGHT_WRIST)),
    joint("right_little2", "右小指２", Some(43)),
    joint("right_little3", "右小指３", Some(44)),
];

/// The mmd46 skeleton graph (English joint names, the parents above, centre joint `center`).
pub fn mmd46_skeleton() -> Skeleton {
    Skeleton::from_parents(
        "mmd46",
        MMD46_JOINTS.iter().map(|j| j.name.to_string()).collect(),
        MMD46_JOINTS.iter().map(|j| j.parent).collect(),
        MMD46_CENTRE,
    )
    .expect("the built-in mmd46 parent list is a valid tree")
}

/// The graph pyramid of [`mmd46_skeleton`] (46 -> 20 -> 4 -> 1; the paper reports 46 -> 20 -> 5 -> 1 for
/// its unpublished list).
pub fn mmd46_pyramid() -> GraphPyramid {
    GraphPyramid::build(&mmd46_skeleton())
}

/// The mmd46 joint set bound to a model: the model bone of every joint and the rest geometry.
#[derive(Clone, Debug)]
pub struct Mmd46Rig {
    model_name: MmdName,
    skeleton: Skeleton,
    model_bones: Vec<usize>,
    rest_positions: Vec<Vec3>,
    rest_offsets: Vec<Vec3>,
    end_offsets: Vec<Option<Vec3>>,
    evaluator: ModelEvaluator,
}

impl Mmd46Rig {
    /// Binds the mmd46 set to `model` by exact bone names. Fails when a joint's bone is missing.
    pub fn new(model: &PmdModel) -> Result<Mmd46Rig, MmdError> {
        let evaluator = ModelEvaluator::new(model)?;
        let mut model_bones = Vec::with_capacity(MMD46_N_JOINTS);
        for joint in &MMD46_JOINTS {
            let bone = model.bone_index(joint.mmd_name).ok_or_else(|| MmdError::MissingBone {
                model: model.name.to_text(),
                bone: joint.mmd_name.to_string(),
                purpose: "the mmd46 joint set",
            })?;
            model_bones.push(bone);
        }
        let rest_positions: Vec<Vec3> = model_bones.iter().map(|&b| evaluator.rest_positions()[b]).collect();
        let rest_offsets = MMD46_JOINTS
            .iter()
            .enumerate()
            .map(|(joint_idx, joint)| match joint.parent {
                Some(parent) => sub(rest_positions[joint_idx], rest_positions[parent]),
                None => rest_positions[joint_idx],
            })
            .collect();
        // End sites of leaves: the model's tail (child) bone, when it is a bone outside the set.
        let has_children: Vec<bool> =
            (0..MMD46_N_JOINTS).map(|j| MMD46_JOINTS.iter().any(|other| other.parent == Some(j))).collect();
        let end_offsets = (0..MMD46_N_JOINTS)
            .map(|joint_idx| {
                if has_children[joint_idx] {
                    return None;
                }
                let bone = &model.bones[model_bones[joint_idx]];
                let tail = bone.child;
                (tail > 0 && (tail as usize) < model.bones.len())
                    .then(|| sub(evaluator.rest_positions()[tail as usize], rest_positions[joint_idx]))
            })
            .collect();
        Ok(Mmd46Rig {
            model_name: model.name.clone(),
            skeleton: mmd46_skeleton(),
            model_bones,
            rest_positions,
            rest_offsets,
            end_offsets,
            evaluator,
        })
    }

    /// The model's name.
    pub fn model_name(&self) -> &MmdName {
        &self.model_name
    }

    /// The mmd46 skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The model bone index of every joint.
    pub fn model_bones(&self) -> &[usize] {
        &self.model_bones
    }

    /// The model's evaluator.
    pub fn evaluator(&self) -> &ModelEvaluator {
        &self.evaluator
    }

    /// Rest positions of the joints (46, 3), right-handed model space.
    pub fn rest_positions(&self) -> Array2<f64> {
        Array2::from_shape_fn((MMD46_N_JOINTS, 3), |(j, c)| self.rest_positions[j][c])
    }

    /// Rest offsets (46, 3): joint rest position minus its mmd46 parent's; the root's is its position.
    pub fn rest_offsets(&self) -> Array2<f64> {
        Array2::from_shape_fn((MMD46_N_JOINTS, 3), |(j, c)| self.rest_offsets[j][c])
    }

    /// For leaf joints, the offset to the model's tail bone (e.g. 頭先 for the head), used as BVH end site.
    pub fn end_offsets(&self) -> &[Option<Vec3>] {
        &self.end_offsets
    }

    /// Samples `motion` at 30 fps, frames 0 through its last bone key, with MMD's semantics and IK.
    ///
    /// Fails when the motion has more than `options.max_frames` frames.
    pub fn sample_motion(
        &self,
        name: &str,
        motion: &VmdMotion,
        options: &EvalOptions,
    ) -> Result<Mmd46Motion, MmdError> {
        let bound = self.evaluator.bind(motion);
        let n_frames = bound.n_frames();
        if n_frames > options.max_frames {
            return Err(MmdError::TooManyFrames {
                motion: name.to_string(),
                n_frames,
                last_frame: bound.last_frame(),
                max_frames: options.max_frames,
            });
        }
        let mut quaternions = Array3::<f32>::zeros((4, n_frames, MMD46_N_JOINTS));
        let mut positions = Array3::<f32>::zeros((3, n_frames, MMD46_N_JOINTS));
        let mut previous: Vec<Quat> = vec![Quat::IDENTITY; MMD46_N_JOINTS];
        for frame in 0..n_frames {
            let pose = self.evaluator.pose(&bound, frame as f64, options);
            for (joint_idx, joint) in MMD46_JOINTS.iter().enumerate() {
                let world = pose.world[self.model_bones[joint_idx]];
                let mut local = match joint.parent {
                    Some(parent) => {
                        pose.world[self.model_bones[parent]].rotation.conj().compose(world.rotation)
                    }
                    None => world.rotation,
                }
                .normalized();
                // q and -q are the same rotation: keep the sign continuous over time (w >= 0 at frame 0).
                let reference = if frame == 0 { Quat::IDENTITY } else { previous[joint_idx] };
                if local.dot(reference) < 0.0 {
                    local = local.negated();
                }
                previous[joint_idx] = local;
                for (c, v) in local.to_xyzw().into_iter().enumerate() {
                    quaternions[[c, frame, joint_idx]] = v as f32;
                }
                for c in 0..3 {
                    positions[[c, frame, joint_idx]] = world.translation[c] as f32;
                }
            }
        }
        let centre = positions.index_axis(ndarray::Axis(2), MMD46_CENTRE).to_owned();
        Ok(Mmd46Motion { name: name.to_string(), fps: VMD_FPS, quaternions, positions, centre })
    }

    /// Forward kinematics on the mmd46 tree with this model's rest offsets:
    /// [`mmd46_forward_kinematics`]. Returns (3, T, 46).
    ///
    /// This gives the model's world positions back exactly when the skipped bones (groove, shoulders,
    /// twists) are at rest; otherwise it differs by their effect.
    pub fn forward_kinematics(
        &self,
        quaternions: ArrayView3<'_, f32>,
        centre: ArrayView2<'_, f32>,
    ) -> Result<Array3<f32>, MmdError> {
        mmd46_forward_kinematics(&self.rest_offsets, quaternions, centre)
    }

    /// The centre joint held at its rest position: a (3, T) centre trajectory of `n_frames` frames, for
    /// sequences without one (generated samples).
    pub fn rest_centre(&self, n_frames: usize) -> Array2<f32> {
        let rest = self.rest_positions[MMD46_CENTRE];
        Array2::from_shape_fn((3, n_frames), |(c, _)| rest[c] as f32)
    }

    /// Positions (3, T, 46) of quaternions (4, T, 46) by [`Mmd46Rig::forward_kinematics`] with the
    /// centre at its rest position ([`Mmd46Rig::rest_centre`]): how generated mmd46 samples are drawn.
    pub fn positions_with_rest_centre(
        &self,
        quaternions: ArrayView3<'_, f32>,
    ) -> Result<Array3<f32>, MmdError> {
        let centre = self.rest_centre(quaternions.shape()[1]);
        self.forward_kinematics(quaternions, centre.view())
    }
}

/// Forward kinematics on the mmd46 tree: world rotation W_j = W_parent q_j and position
/// P_j = P_parent + W_parent offset_j, with the root at the centre trajectory. `rest_offsets` are the
/// joints' rest offsets from their parents ([`Mmd46Rig::rest_offsets`], or a converted folder's
/// [`crate::DatasetIndex::rest_offsets`]); quaternions (4, T, 46) of any strides, each normalised
/// (a zero one counts as the identity); centre (3, T). Returns (3, T, 46). Callers check that
/// `rest_offsets` has 46 entries.
pub(crate) fn mmd46_forward_kinematics(
    rest_offsets: &[Vec3],
    quaternions: ArrayView3<'_, f32>,
    centre: ArrayView2<'_, f32>,
) -> Result<Array3<f32>, MmdError> {
    assert_eq!(rest_offsets.len(), MMD46_N_JOINTS, "mmd46_forward_kinematics: rest_offsets");
    check_sequence("mmd46_forward_kinematics", quaternions, Some(centre))?;
    let n_frames = quaternions.shape()[1];
    let mut positions = Array3::<f32>::zeros((3, n_frames, MMD46_N_JOINTS));
    let mut world_rotations = vec![Quat::IDENTITY; MMD46_N_JOINTS];
    let mut world_positions = vec![[0.0f64; 3]; MMD46_N_JOINTS];
    // MMD46_JOINTS lists every parent before its children.
    for frame in 0..n_frames {
        for (joint_idx, joint) in MMD46_JOINTS.iter().enumerate() {
            let q = Quat::from_xyzw(std::array::from_fn(|c| quaternions[[c, frame, joint_idx]] as f64))
                .normalized();
            match joint.parent {
                Some(parent) => {
                    world_positions[joint_idx] =
                        add(world_positions[parent], world_rotations[parent].rotate(rest_offsets[joint_idx]));
                    world_rotations[joint_idx] = world_rotations[parent].compose(q);
                }
                None => {
                    world_positions[joint_idx] = std::array::from_fn(|c| centre[[c, frame]] as f64);
                    world_rotations[joint_idx] = q;
                }
            }
            for c in 0..3 {
                positions[[c, frame, joint_idx]] = world_positions[joint_idx][c] as f32;
            }
        }
    }
    Ok(positions)
}

/// A motion sampled on the mmd46 set, right-handed (+Y up, the model faces +Z, its left at +X).
#[derive(Clone, Debug, PartialEq)]
pub struct Mmd46Motion {
    /// The motion's name.
    pub name: String,
    /// Frames per second (30).
    pub fps: f64,
    /// Local quaternions relative to the mmd46 parent, (4, T, 46), channels [`QUAT_CHANNELS`] (x, y, z, w),
    /// signs continuous over time.
    pub quaternions: Array3<f32>,
    /// World (head) positions of the joints, (3, T, 46), model units.
    pub positions: Array3<f32>,
    /// The centre (root) trajectory, (3, T): the world position of センター.
    pub centre: Array2<f32>,
}

/// Checks a (4, T, 46) quaternion array (and a (3, T) centre trajectory) for shape and finiteness.
pub(crate) fn check_sequence(
    op: &'static str,
    quaternions: ArrayView3<'_, f32>,
    centre: Option<ArrayView2<'_, f32>>,
) -> Result<(), MmdError> {
    let shape = quaternions.shape();
    if shape[0] != 4 || shape[2] != MMD46_N_JOINTS {
        return Err(MmdError::Shape {
            op,
            what: "quaternions",
            found: shape.to_vec(),
            expected: "(4, T, 46)".to_string(),
        });
    }
    if let Some((index, _)) = quaternions.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(MmdError::NonFinite { op, what: "quaternions", index: vec![index.0, index.1, index.2] });
    }
    if let Some(centre) = centre {
        if centre.shape() != [3, shape[1]] {
            return Err(MmdError::Shape {
                op,
                what: "centre",
                found: centre.shape().to_vec(),
                expected: format!("(3, {})", shape[1]),
            });
        }
        if let Some((index, _)) = centre.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(MmdError::NonFinite { op, what: "centre", index: vec![index.0, index.1] });
        }
    }
    Ok(())
}
