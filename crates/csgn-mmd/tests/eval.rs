//! Motion evaluation: rest pose, key reproduction, easing, bone-type rules, leg IK, mmd46 sampling.

use csgn_mmd::math::{Quat, norm, sub};
use csgn_mmd::{
    BoneState, EvalOptions, LINEAR_INTERPOLATION, MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Rig, MmdName,
    ModelEvaluator, PmdModel, VmdBoneKey, VmdIkKey, VmdMotion, bezier_ease, interpolation_bytes,
    mmd46_pyramid,
};
use ndarray::Axis;
use proptest::prelude::*;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn mei() -> PmdModel {
    PmdModel::read_file(format!("{DATA}/mei.pmd")).unwrap()
}

fn motion(file: &str) -> VmdMotion {
    VmdMotion::read_file(format!("{DATA}/{file}")).unwrap()
}

fn key(
    name: &str,
    frame: u32,
    position: [f32; 3],
    rotation: [f32; 4],
    interpolation: [u8; 64],
) -> VmdBoneKey {
    VmdBoneKey { name: MmdName::encode(name, 15).unwrap(), frame, position, rotation, interpolation }
}

/// The native (x, y, z, w) quaternion of `angle` about the unit `axis`.
fn axis_angle(axis: [f64; 3], angle: f64) -> [f32; 4] {
    Quat::from_axis_angle(axis, angle).to_xyzw().map(|v| v as f32)
}

fn synthetic(keys: Vec<VmdBoneKey>) -> VmdMotion {
    VmdMotion { model_name: MmdName::encode("Mei", 20).unwrap(), bone_keys: keys, ..VmdMotion::default() }
}

#[test]
fn rest_pose_forward_kinematics_reproduces_the_model_bone_positions() {
    let model = mei();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let world = evaluator.forward_kinematics(&BoneState::rest(model.bones.len()));
    for (bone, transform) in model.bones.iter().zip(&world) {
        let expected = [bone.position[0] as f64, bone.position[1] as f64, -bone.position[2] as f64];
        assert!(
            norm(sub(transform.translation, expected)) < 1e-5,
            "{}: {:?}",
            bone.name,
            transform.translation
        );
        assert_eq!(transform.rotation, Quat::IDENTITY);
    }
    // With IK: at rest every goal is on its effector, so the solver changes nothing.
    let pose = evaluator.pose(&evaluator.bind(&VmdMotion::default()), 0.0, &EvalOptions::default());
    for (a, b) in pose.world.iter().zip(&world) {
        assert!(norm(sub(a.translation, b.translation)) < 1e-9);
    }
    // The mmd46 sampling of an empty motion: one frame, identity quaternions, rest positions.
    let rig = Mmd46Rig::new(&model).unwrap();
    let sampled = rig.sample_motion("rest", &VmdMotion::default(), &EvalOptions::default()).unwrap();
    assert_eq!(sampled.quaternions.shape(), &[4, 1, 46]);
    let rest = rig.rest_positions();
    for j in 0..MMD46_N_JOINTS {
        assert_eq!(sampled.quaternions[[3, 0, j]], 1.0);
        for c in 0..3 {
            assert!((sampled.positions[[c, 0, j]] as f64 - rest[[j, c]]).abs() < 1e-5);
        }
    }
}

#[test]
fn values_at_key_frames_reproduce_the_keys() {
    let model = mei();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    for file in ["mei_greeting.vmd", "mei_bye.vmd"] {
        let motion = motion(file);
        let bound = evaluator.bind(&motion);
        assert!(bound.n_matched_keys() > 300, "{file}");
        let mut n_checked = 0;
        for key in &motion.bone_keys {
            let Some(bone_idx) = model.bone_index_by_name(&key.name) else { continue };
            let state = evaluator.sample(&bound, key.frame as f64);
            let expected = Quat::from_xyzw(key.rotation.map(f64::from)).normalized().mirror_z();
            assert_eq!(state.rotations[bone_idx], expected, "{file}: {} at {}", key.name, key.frame);
            let p = key.position.map(f64::from);
            assert_eq!(state.translations[bone_idx], [p[0], p[1], -p[2]]);
            n_checked += 1;
        }
        assert_eq!(n_checked, bound.n_matched_keys());
    }
}

#[test]
fn linear_curves_interpolate_linearly_and_steep_curves_do_not() {
    let model = mei();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let bone = model.bone_index("上半身").unwrap();
    let angle = 1.2;
    let steep = interpolation_bytes([[127, 0, 127, 0]; 4]);
    for (curve, is_linear) in [(LINEAR_INTERPOLATION, true), (steep, false)] {
        let motion = synthetic(vec![
            key("上半身", 30, [3.0, 0.0, 0.0], axis_angle([0.0, 1.0, 0.0], angle), curve),
            key("上半身", 0, [0.0; 3], [0.0, 0.0, 0.0, 1.0], LINEAR_INTERPOLATION),
        ]);
        let bound = evaluator.bind(&motion);
        let mut max_deviation: f64 = 0.0;
        for frame in 0..=30 {
            let state = evaluator.sample(&bound, frame as f64);
            let w = frame as f64 / 30.0;
            let x = state.translations[bone][0];
            let q = state.rotations[bone];
            // Native +Y rotation mirrors to -Y in the right-handed frame.
            let sampled_angle = 2.0 * (-q.y).atan2(q.w);
            max_deviation =
                max_deviation.max((x - 3.0 * w).abs()).max((sampled_angle - angle * w).abs() / angle);
        }
        if is_linear {
            assert!(max_deviation < 1e-6, "linear curve deviates by {max_deviation}");
        } else {
            assert!(max_deviation > 0.2, "steep curve deviates by only {max_deviation}");
        }
        // Hold before the first and after the last key.
        assert_eq!(evaluator.sample(&bound, 45.0).translations[bone], [3.0, 0.0, 0.0]);
    }
    assert_eq!(bezier_ease(0.3, [20, 20, 107, 107]), 0.3);
    assert!((bezier_ease(0.0, [127, 0, 127, 0])).abs() < 1e-12);
    assert!((bezier_ease(1.0, [127, 0, 127, 0]) - 1.0).abs() < 1e-12);
    // A curve symmetric about (0.5, 0.5) passes through it.
    assert!((bezier_ease(0.5, [100, 10, 27, 117]) - 0.5).abs() < 1e-9);
    let mut previous = 0.0;
    for i in 0..=100 {
        let eased = bezier_ease(i as f64 / 100.0, [90, 5, 30, 120]);
        assert!(eased >= previous - 1e-12);
        previous = eased;
    }
}

#[test]
fn bone_type_rules_copy_and_follow_rotations() {
    let model = mei();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let eyes = axis_angle([0.0, 1.0, 0.0], 0.4);
    let twist = axis_angle([0.6, -0.8, 0.0], 0.8);
    let motion = synthetic(vec![
        key("両目", 0, [0.0; 3], eyes, LINEAR_INTERPOLATION),
        key("右腕捩", 0, [0.0; 3], twist, LINEAR_INTERPOLATION),
    ]);
    let pose = evaluator.pose(&evaluator.bind(&motion), 0.0, &EvalOptions::default());
    let world_rot = |name: &str| pose.world[model.bone_index(name).unwrap()].rotation;
    let close = |a: Quat, b: Quat| 1.0 - a.dot(b).abs() < 1e-12;
    assert!(close(world_rot("左目"), world_rot("両目")));
    assert!(close(world_rot("右目"), world_rot("両目")));
    let arm = world_rot("右腕");
    let twist_q = Quat::from_xyzw(twist.map(f64::from)).mirror_z();
    for (name, fraction) in [("右腕捩1", 0.25), ("右腕捩2", 0.5), ("右腕捩3", 0.75)] {
        let expected = arm.compose(Quat::IDENTITY.slerp(twist_q, fraction));
        assert!(close(world_rot(name), expected), "{name}");
    }
}

fn ik_motion(goal_offset: [f32; 3]) -> VmdMotion {
    synthetic(vec![key("左足ＩＫ", 0, goal_offset, [0.0, 0.0, 0.0, 1.0], LINEAR_INTERPOLATION)])
}

#[test]
fn leg_ik_reaches_reachable_goals_and_knees_bend_about_x_within_limits() {
    let model = mei();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let ankle = model.bone_index("左足首").unwrap();
    let knee = model.bone_index("左ひざ").unwrap();
    let ik = model.bone_index("左足ＩＫ").unwrap();
    // Native offsets of the foot IK handle: up, and forward (native -Z) or back or sideways. (From a straight
    // leg, CCD with MMDAgent's rules converges slowly for goals nearly along the leg, e.g. 1 unit straight
    // up ends 0.13 away after 40 iterations; real motions keep the knees bent.)
    for goal in [
        [0.0, 2.0, 0.0],
        [0.0, 3.0, -1.0],
        [0.3, 2.0, 0.5],
        [-0.5, 4.0, -2.0],
        [0.0, 2.5, 1.0],
        [0.0, 1.0, -1.0],
    ] {
        let pose = evaluator.pose(&evaluator.bind(&ik_motion(goal)), 0.0, &EvalOptions::default());
        let distance = norm(sub(pose.world[ankle].translation, pose.world[ik].translation));
        assert!(distance < 0.01, "goal {goal:?}: effector {distance} from the goal");
        let q = pose.state.rotations[knee];
        assert!(q.y.abs() < 1e-9 && q.z.abs() < 1e-9, "goal {goal:?}: knee {q:?} is not an X rotation");
        let knee_angle = 2.0 * q.x.atan2(q.w);
        assert!((0.002 - 1e-9..=std::f64::consts::PI).contains(&knee_angle), "knee angle {knee_angle}");
        // With only the leg chain solved, the ankle (its effector) keeps its motion rotation, the identity.
        let leg_only = evaluator.pose_state(
            evaluator.sample(&evaluator.bind(&ik_motion(goal)), 0.0),
            &[true, false, false, false],
            std::f64::consts::PI,
        );
        assert_eq!(leg_only.state.rotations[ankle], Quat::IDENTITY);
        assert!(norm(sub(leg_only.world[ankle].translation, leg_only.world[ik].translation)) < 0.01);
    }
    // A goal far out of reach is not met (and does not break anything).
    let pose = evaluator.pose(&evaluator.bind(&ik_motion([0.0, -30.0, 0.0])), 0.0, &EvalOptions::default());
    assert!(norm(sub(pose.world[ankle].translation, pose.world[ik].translation)) > 1.0);
    // IK switched off by the motion: the leg stays at rest although the handle moved.
    let mut off = ik_motion([0.0, 2.0, 0.0]);
    off.ik_keys.push(VmdIkKey {
        frame: 0,
        show: 1,
        switches: vec![(MmdName::encode("左足ＩＫ", 20).unwrap(), false)],
    });
    let pose = evaluator.pose(&evaluator.bind(&off), 0.0, &EvalOptions::default());
    assert_eq!(pose.state.rotations[knee], Quat::IDENTITY);
}

#[test]
fn real_motions_give_continuous_quaternions_and_pure_x_knees() {
    let model = mei();
    let rig = Mmd46Rig::new(&model).unwrap();
    let knees = [7usize, 10];
    for file in ["mei_greeting.vmd", "mei_idle_boredom.vmd", "mei_bye.vmd"] {
        let sampled = rig.sample_motion(file, &motion(file), &EvalOptions::default()).unwrap();
        let n_frames = sampled.quaternions.shape()[1];
        assert_eq!(n_frames, motion(file).last_bone_frame() as usize + 1);
        for j in 0..MMD46_N_JOINTS {
            for t in 0..n_frames {
                let q = sampled.quaternions.index_axis(Axis(2), j).index_axis(Axis(1), t).to_vec();
                let n: f32 = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                assert!((n - 1.0).abs() < 1e-5);
                if t > 0 {
                    let p = sampled.quaternions.index_axis(Axis(2), j).index_axis(Axis(1), t - 1).to_vec();
                    let d: f32 = q.iter().zip(&p).map(|(a, b)| a * b).sum();
                    assert!(d >= 0.0, "{file}: joint {j} flips sign at frame {t}");
                }
            }
        }
        // The IK solver changes each knee only about its X axis (pre-multiplied onto the key rotation), and
        // keeps its total X angle within [0.002, pi] once it touched it.
        let evaluator = rig.evaluator();
        let bound = evaluator.bind(&motion(file));
        for &joint in &knees {
            let bone = rig.model_bones()[joint];
            for t in 0..n_frames {
                let keyed = evaluator.sample(&bound, t as f64).rotations[bone];
                let solved = evaluator.pose(&bound, t as f64, &EvalOptions::default()).state.rotations[bone];
                let delta = solved.compose(keyed.conj());
                assert!(delta.y.abs() < 1e-9 && delta.z.abs() < 1e-9, "{file}: knee at {t}: delta {delta:?}");
                if delta.x.abs() > 1e-12 {
                    let total = solved.euler_zyx_x();
                    assert!(
                        (0.002 - 1e-6..=std::f64::consts::PI).contains(&total),
                        "{file}: knee angle {total}"
                    );
                }
            }
        }
        // The centre trajectory is the centre joint's world position.
        assert_eq!(sampled.centre, sampled.positions.index_axis(Axis(2), 0));
    }
}

#[test]
fn mmd46_forward_kinematics_gives_the_world_positions_back() {
    let model = mei();
    let rig = Mmd46Rig::new(&model).unwrap();
    // Keys on mmd46 bones only (no skipped bone moves), centre translated, IK off: exact round trip.
    let mut keys = Vec::new();
    for (j, joint) in MMD46_JOINTS.iter().enumerate() {
        for frame in [0u32, 7, 15] {
            let axis = [(j as f64 * 0.7 + frame as f64).sin(), (j as f64 * 1.3).cos(), 0.5];
            let n = norm(axis);
            let angle = 0.3 + 0.05 * (j as f64) + 0.02 * frame as f64;
            let position = if j == 0 { [0.1 * frame as f32, 0.5, -0.2] } else { [0.0; 3] };
            keys.push(key(
                joint.mmd_name,
                frame,
                position,
                axis_angle(axis.map(|v| v / n), angle),
                LINEAR_INTERPOLATION,
            ));
        }
    }
    let options = EvalOptions { solve_ik: false, ..EvalOptions::default() };
    let sampled = rig.sample_motion("synthetic", &synthetic(keys), &options).unwrap();
    let rebuilt = rig.forward_kinematics(sampled.quaternions.view(), sampled.centre.view()).unwrap();
    let max_error = (&rebuilt - &sampled.positions).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(max_error < 1e-4, "round trip error {max_error}");
    // Mei's motions keep the skipped bones (groove, shoulders, twists) at rest, so the round trip holds on
    // real motion with IK too.
    for file in ["mei_greeting.vmd", "mei_bye.vmd", "mei_idle_boredom.vmd"] {
        let sampled = rig.sample_motion(file, &motion(file), &EvalOptions::default()).unwrap();
        let rebuilt = rig.forward_kinematics(sampled.quaternions.view(), sampled.centre.view()).unwrap();
        let max_error = (&rebuilt - &sampled.positions).iter().fold(0f32, |m, v| m.max(v.abs()));
        assert!(max_error < 1e-4, "{file}: {max_error}");
    }
    // A rotated shoulder (skipped by mmd46) moves the arm in a way the 46-joint tree cannot express.
    let shoulder =
        synthetic(vec![key("左肩", 0, [0.0; 3], axis_angle([0.0, 0.0, 1.0], 0.5), LINEAR_INTERPOLATION)]);
    let sampled = rig.sample_motion("shoulder", &shoulder, &options).unwrap();
    let rebuilt = rig.forward_kinematics(sampled.quaternions.view(), sampled.centre.view()).unwrap();
    let max_error = (&rebuilt - &sampled.positions).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(max_error > 0.1, "a rotated shoulder changes the arm by {max_error}");
    let bad = ndarray::Array3::<f32>::zeros((4, 3, 45));
    assert!(rig.forward_kinematics(bad.view(), sampled.centre.view()).is_err());
}

#[test]
fn mmd46_skeleton_and_pyramid() {
    let pyramid = mmd46_pyramid();
    // The paper reports 46 -> 20 -> 5 -> 1 for its unpublished list; this joint set gives 46 -> 20 -> 4 -> 1.
    assert_eq!(pyramid.sizes(), vec![46, 20, 4, 1]);
    let rig = Mmd46Rig::new(&mei()).unwrap();
    assert_eq!(rig.skeleton().n_joints(), 46);
    let offsets = rig.rest_offsets();
    // The left knee sits about 4.6 units below the left leg joint.
    assert!((offsets[[7, 1]] + 4.622).abs() < 1e-3);
    // Exact names: a key named like a bone but one byte short matches nothing.
    let evaluator = rig.evaluator();
    let bound = evaluator.bind(&synthetic(vec![key(
        "センタ",
        0,
        [1.0; 3],
        [0.0, 0.0, 0.0, 1.0],
        LINEAR_INTERPOLATION,
    )]));
    assert_eq!((bound.n_matched_keys(), bound.n_unmatched_keys()), (0, 1));
}

#[test]
fn a_corrupt_frame_number_is_an_error_not_a_huge_allocation() {
    let rig = Mmd46Rig::new(&mei()).unwrap();
    let motion = synthetic(vec![key("頭", u32::MAX, [0.0; 3], [0.0, 0.0, 0.0, 1.0], LINEAR_INTERPOLATION)]);
    let err = rig.sample_motion("corrupt", &motion, &EvalOptions::default()).unwrap_err();
    assert!(err.to_string().contains("corrupt") && err.to_string().contains("4294967295"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Goals reachable by construction: the ankle position of a bent leg posed by forward kinematics. The
    /// solver starts from the straight rest leg and must bring the ankle within 0.01 of the goal, bending
    /// the knee only about X. MMDAgent's CCD from a straight leg converges slowly for mild bends (a 0.4 rad
    /// bend ends 0.024 away after Mei's 40 iterations and within 0.01 after 80), so this property runs the
    /// chain with 400 iterations; the fixed cases above use Mei's 40.
    #[test]
    fn leg_ik_reaches_goals_made_by_forward_kinematics(
        knee_bend in 0.4f64..1.6,
        thigh_pitch in -0.8f64..0.3,
        thigh_roll in -0.3f64..0.3,
    ) {
        let mut model = mei();
        model.ik_chains[0].iterations = 400;
        let evaluator = ModelEvaluator::new(&model).unwrap();
        let (leg, knee, ankle, ik) = ["左足", "左ひざ", "左足首", "左足ＩＫ"].map(|n| model.bone_index(n).unwrap()).into();
        let mut posed = BoneState::rest(model.bones.len());
        posed.rotations[leg] = Quat::from_axis_angle([1.0, 0.0, 0.0], thigh_pitch)
            .compose(Quat::from_axis_angle([0.0, 0.0, 1.0], thigh_roll));
        posed.rotations[knee] = Quat::from_axis_angle([1.0, 0.0, 0.0], knee_bend);
        let goal = evaluator.forward_kinematics(&posed)[ankle].translation;
        let rest_ik = evaluator.rest_positions()[ik];
        let mut state = BoneState::rest(model.bones.len());
        state.translations[ik] = sub(goal, rest_ik);
        let pose = evaluator.pose_state(state, &[true, false, false, false], std::f64::consts::PI);
        let distance = norm(sub(pose.world[ankle].translation, goal));
        prop_assert!(distance < 0.01, "goal {:?}: effector {} away", goal, distance);
        let q = pose.state.rotations[knee];
        prop_assert!(q.y.abs() < 1e-9 && q.z.abs() < 1e-9);
        let angle = 2.0 * q.x.atan2(q.w);
        prop_assert!((0.002 - 1e-9..=std::f64::consts::PI).contains(&angle));
    }
}

/// Positions from an independent Python implementation of the sampling and forward kinematics (no IK)
/// in MMD's native frame, mirrored afterwards (`tests/fixtures/make_reference.py`, scipy's Slerp).
#[test]
fn sampling_and_forward_kinematics_match_an_independent_reference() {
    #[derive(serde::Deserialize)]
    struct Reference {
        motion: String,
        frames: Vec<usize>,
        positions: Vec<Vec<[f64; 3]>>,
    }
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/bye_fk_reference.json"))
            .unwrap();
    let reference: Reference = serde_json::from_str(&text).unwrap();
    let rig = Mmd46Rig::new(&mei()).unwrap();
    let options = EvalOptions { solve_ik: false, ..EvalOptions::default() };
    let sampled = rig.sample_motion("bye", &motion(&reference.motion), &options).unwrap();
    let mut max_error: f64 = 0.0;
    for (frame, positions) in reference.frames.iter().zip(&reference.positions) {
        for (j, p) in positions.iter().enumerate() {
            for c in 0..3 {
                max_error = max_error.max((sampled.positions[[c, *frame, j]] as f64 - p[c]).abs());
            }
        }
    }
    assert!(max_error < 1e-4, "max difference from the reference: {max_error}");
}
