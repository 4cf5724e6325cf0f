//! VMD and BVH export of mmd46 sequences, read back.

use csgn_mmd::math::Quat;
use csgn_mmd::{
    BvhOptions, EvalOptions, LINEAR_INTERPOLATION, MMD46_JOINTS, MMD46_N_JOINTS, Mmd46Rig, PmdModel,
    VmdMotion, euler_zxy_degrees, mmd46_to_bvh, mmd46_to_vmd,
};
use ndarray::{Array2, Array3};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn rig() -> Mmd46Rig {
    Mmd46Rig::new(&PmdModel::read_file(format!("{DATA}/mei.pmd")).unwrap()).unwrap()
}

/// A deterministic, non-trivial (4, T, 46) sequence of unit quaternions and a centre trajectory.
fn generated(n_frames: usize) -> (Array3<f32>, Array2<f32>) {
    let mut q = Array3::<f32>::zeros((4, n_frames, MMD46_N_JOINTS));
    for j in 0..MMD46_N_JOINTS {
        for t in 0..n_frames {
            let phase = 0.1 * t as f64 + 0.37 * j as f64;
            let axis = [phase.sin(), (1.7 * phase).cos(), 0.4 + 0.3 * (0.5 * phase).sin()];
            let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            let angle = 0.8 * (0.2 * t as f64 + j as f64).sin();
            let v = Quat::from_axis_angle(axis.map(|a| a / n), angle).to_xyzw();
            for c in 0..4 {
                q[[c, t, j]] = v[c] as f32;
            }
        }
    }
    let centre =
        Array2::from_shape_fn((3, n_frames), |(c, t)| [0.1 * t as f32, 8.6 + 0.05 * t as f32, -0.2][c]);
    (q, centre)
}

fn assert_same_rotations(a: &Array3<f32>, b: &Array3<f32>, tolerance: f32) {
    assert_eq!(a.shape(), b.shape());
    for j in 0..a.shape()[2] {
        for t in 0..a.shape()[1] {
            let d: f32 = (0..4).map(|c| a[[c, t, j]] * b[[c, t, j]]).sum();
            assert!(
                1.0 - d.abs() < tolerance,
                "joint {} frame {t}: |dot| = {}",
                MMD46_JOINTS[j].name,
                d.abs()
            );
        }
    }
}

#[test]
fn vmd_export_reads_back_to_the_same_rotations() {
    let rig = rig();
    let (quaternions, centre) = generated(12);
    let motion = mmd46_to_vmd(&rig, quaternions.view(), Some(centre.view())).unwrap();
    assert_eq!(motion.bone_keys.len(), 46 * 12);
    assert_eq!(motion.model_name.to_text(), "Mei");
    assert!(motion.bone_keys.iter().all(|k| k.interpolation == LINEAR_INTERPOLATION));
    let names: Vec<String> = motion.bone_keys[..46].iter().map(|k| k.name.to_text()).collect();
    assert_eq!(names, MMD46_JOINTS.iter().map(|j| j.mmd_name.to_string()).collect::<Vec<_>>());
    // The IK chains are switched off so that the legs play as given.
    assert_eq!(motion.ik_keys.len(), 1);
    assert!(motion.ik_keys[0].switches.iter().all(|(_, on)| !on));
    assert_eq!(motion.ik_keys[0].switches.len(), 4);

    let path = std::env::temp_dir().join(format!("csgn-mmd-export-{}.vmd", std::process::id()));
    motion.write_file(&path).unwrap();
    let read_back = VmdMotion::read_file(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let sampled = rig.sample_motion("back", &read_back, &EvalOptions::default()).unwrap();
    assert_same_rotations(&sampled.quaternions, &quaternions, 1e-6);
    let centre_error = (&sampled.centre - &centre).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(centre_error < 1e-5, "centre error {centre_error}");
}

#[test]
fn real_motion_exported_as_vmd_replays_the_same_pose() {
    let rig = rig();
    let original = VmdMotion::read_file(format!("{DATA}/mei_bye.vmd")).unwrap();
    let sampled = rig.sample_motion("bye", &original, &EvalOptions::default()).unwrap();
    let exported = mmd46_to_vmd(&rig, sampled.quaternions.view(), Some(sampled.centre.view())).unwrap();
    let again = rig
        .sample_motion(
            "bye again",
            &VmdMotion::from_bytes(&exported.to_bytes(), "x.vmd").unwrap(),
            &EvalOptions::default(),
        )
        .unwrap();
    assert_same_rotations(&again.quaternions, &sampled.quaternions, 1e-6);
    let position_error = (&again.positions - &sampled.positions).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(position_error < 1e-4, "position error {position_error}");
}

#[test]
fn export_rejects_wrong_shapes_and_non_finite_values() {
    let rig = rig();
    let (mut quaternions, centre) = generated(3);
    assert!(mmd46_to_vmd(&rig, Array3::<f32>::zeros((4, 3, 25)).view(), None).is_err());
    assert!(mmd46_to_vmd(&rig, quaternions.view(), Some(Array2::<f32>::zeros((3, 2)).view())).is_err());
    quaternions[[1, 2, 5]] = f32::NAN;
    let err = mmd46_to_bvh(&rig, quaternions.view(), centre.view(), &BvhOptions::default()).unwrap_err();
    assert!(err.to_string().contains("[1, 2, 5]"), "{err}");
}

#[test]
fn euler_zxy_rebuilds_the_rotation() {
    let (quaternions, _) = generated(20);
    for j in 0..MMD46_N_JOINTS {
        for t in 0..20 {
            let q = Quat::from_xyzw(std::array::from_fn(|c| quaternions[[c, t, j]] as f64)).normalized();
            let [z, x, y] = euler_zxy_degrees(q).map(f64::to_radians);
            let rebuilt = Quat::from_axis_angle([0.0, 0.0, 1.0], z)
                .compose(Quat::from_axis_angle([1.0, 0.0, 0.0], x))
                .compose(Quat::from_axis_angle([0.0, 1.0, 0.0], y));
            assert!(1.0 - rebuilt.dot(q).abs() < 1e-12);
        }
    }
}

/// A parsed BVH joint.
struct BvhJoint {
    name: String,
    parent: Option<usize>,
    offset: [f64; 3],
    channels: Vec<String>,
}

/// A minimal BVH reader: hierarchy (ROOT/JOINT/End Site, OFFSET, CHANNELS), then MOTION.
fn parse_bvh(text: &str) -> (Vec<BvhJoint>, usize, f64, Vec<Vec<f64>>) {
    let mut tokens = text.split_whitespace().peekable();
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    assert_eq!(tokens.next(), Some("HIERARCHY"));
    let mut pending: Option<(String, bool)> = None;
    loop {
        let token = tokens.next().expect("unexpected end of hierarchy");
        match token {
            "ROOT" | "JOINT" => pending = Some((tokens.next().unwrap().to_string(), true)),
            "End" => {
                assert_eq!(tokens.next(), Some("Site"));
                pending = Some((String::new(), false));
            }
            "{" => {
                let (name, is_joint) = pending.take().expect("brace without a joint");
                if is_joint {
                    let parent = stack.iter().rev().flatten().next().copied();
                    joints.push(BvhJoint { name, parent, offset: [0.0; 3], channels: Vec::new() });
                    stack.push(Some(joints.len() - 1));
                } else {
                    stack.push(None);
                }
            }
            "}" => {
                stack.pop();
            }
            "OFFSET" => {
                let offset = [0, 1, 2].map(|_| tokens.next().unwrap().parse::<f64>().unwrap());
                if let Some(Some(j)) = stack.last() {
                    joints[*j].offset = offset;
                }
            }
            "CHANNELS" => {
                let n: usize = tokens.next().unwrap().parse().unwrap();
                let j = stack.last().unwrap().unwrap();
                joints[j].channels = (0..n).map(|_| tokens.next().unwrap().to_string()).collect();
            }
            "MOTION" => break,
            other => panic!("unexpected token {other}"),
        }
    }
    assert_eq!(tokens.next(), Some("Frames:"));
    let n_frames: usize = tokens.next().unwrap().parse().unwrap();
    assert_eq!((tokens.next(), tokens.next()), (Some("Frame"), Some("Time:")));
    let frame_time: f64 = tokens.next().unwrap().parse().unwrap();
    let n_channels: usize = joints.iter().map(|j| j.channels.len()).sum();
    let frames = (0..n_frames)
        .map(|_| (0..n_channels).map(|_| tokens.next().unwrap().parse().unwrap()).collect())
        .collect();
    assert!(tokens.next().is_none(), "trailing tokens");
    (joints, n_frames, frame_time, frames)
}

#[test]
fn bvh_export_has_the_mmd46_hierarchy_and_replays_the_positions() {
    let rig = rig();
    let (quaternions, centre) = generated(9);
    let text = mmd46_to_bvh(&rig, quaternions.view(), centre.view(), &BvhOptions::default()).unwrap();
    let (joints, n_frames, frame_time, frames) = parse_bvh(&text);
    assert_eq!((joints.len(), n_frames), (46, 9));
    assert!((frame_time - 1.0 / 30.0).abs() < 1e-8);
    let index_of = |name: &str| joints.iter().position(|j| j.name == name).unwrap();
    let offsets = rig.rest_offsets();
    for (joint_idx, joint) in MMD46_JOINTS.iter().enumerate() {
        let parsed = &joints[index_of(joint.name)];
        assert_eq!(
            parsed.parent.map(|p| joints[p].name.as_str()),
            joint.parent.map(|p| MMD46_JOINTS[p].name)
        );
        if joint_idx != 0 {
            for c in 0..3 {
                assert!((parsed.offset[c] - offsets[[joint_idx, c]]).abs() < 1e-5);
            }
            assert_eq!(parsed.channels, ["Zrotation", "Xrotation", "Yrotation"]);
        }
    }
    assert_eq!(joints[0].channels.len(), 6);
    // Forward kinematics of the parsed file against the mmd46 forward kinematics.
    let expected = rig.forward_kinematics(quaternions.view(), centre.view()).unwrap();
    for (t, values) in frames.iter().enumerate() {
        let mut cursor = 0;
        let mut world: Vec<(Quat, [f64; 3])> = Vec::with_capacity(joints.len());
        for joint in &joints {
            let mut position = joint.offset;
            let mut rotation = Quat::IDENTITY;
            for channel in &joint.channels {
                let v = values[cursor];
                cursor += 1;
                match channel.as_str() {
                    "Xposition" => position[0] += v,
                    "Yposition" => position[1] += v,
                    "Zposition" => position[2] += v,
                    axis => {
                        let axis = match axis {
                            "Xrotation" => [1.0, 0.0, 0.0],
                            "Yrotation" => [0.0, 1.0, 0.0],
                            _ => [0.0, 0.0, 1.0],
                        };
                        rotation = rotation.compose(Quat::from_axis_angle(axis, v.to_radians()));
                    }
                }
            }
            world.push(match joint.parent {
                Some(p) => {
                    let (parent_rotation, parent_position) = world[p];
                    let r = parent_rotation.rotate(position);
                    (parent_rotation.compose(rotation), [0, 1, 2].map(|c| parent_position[c] + r[c]))
                }
                None => (rotation, position),
            });
        }
        for (joint_idx, joint) in MMD46_JOINTS.iter().enumerate() {
            let p = world[index_of(joint.name)].1;
            for c in 0..3 {
                let e = (p[c] - expected[[c, t, joint_idx]] as f64).abs();
                assert!(e < 1e-3, "{} frame {t}: {e}", joint.name);
            }
        }
    }
}

/// Imports the exported BVH with Blender's own importer (Debian package `blender`, run headless, through
/// csgn-data's `tests/fixtures/blender_pose_heads.py`) and checks the armature's bone count and every
/// joint's position (the pose-bone heads mapped back to the BVH axes) at several frames, the last one
/// included, against csgn-data's forward kinematics of the same file, within 1e-3 file units. Blender is optional
/// on developer machines: when it is absent the test says so on stderr (a SKIPPED line) and checks
/// nothing else, unless `CSGN_REQUIRE_BLENDER=1` is set (CI sets it), in which case a missing Blender
/// fails the test.
#[test]
fn blender_imports_the_exported_bvh() {
    let blender = std::env::var("BLENDER").unwrap_or_else(|_| "blender".to_string());
    if std::process::Command::new(&blender).arg("--version").output().is_err() {
        assert!(
            std::env::var("CSGN_REQUIRE_BLENDER").as_deref() != Ok("1"),
            "CSGN_REQUIRE_BLENDER=1 but `{blender}` is not installed (apt-get install blender)"
        );
        eprintln!(
            "SKIPPED blender_imports_the_exported_bvh: `{blender}` is not installed (apt-get install blender)"
        );
        return;
    }
    let rig = rig();
    let (quaternions, centre) = generated(15);
    let text = mmd46_to_bvh(&rig, quaternions.view(), centre.view(), &BvhOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("csgn-mmd-blender-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bvh = dir.join("dance.bvh");
    let heads = dir.join("heads.json");
    std::fs::write(&bvh, &text).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../csgn-data/tests/fixtures/blender_pose_heads.py");
    let frames = [0usize, 4, 9, 14];
    let output = std::process::Command::new(&blender)
        .args(["-b", "--factory-startup", "--python", script, "--"])
        .arg(&bvh)
        .arg(&heads)
        .args(frames.map(|f| f.to_string()))
        .output()
        .expect("blender runs");
    let written = std::fs::read_to_string(&heads);
    std::fs::remove_dir_all(&dir).unwrap();
    let written = written.unwrap_or_else(|_| {
        panic!(
            "no result from blender: {}\n{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        )
    });
    let value: serde_json::Value = serde_json::from_str(&written).unwrap();
    let bones = value["bones"].as_object().unwrap();
    assert_eq!(bones.len(), 46, "bones");
    let parsed = csgn_data::bvh::Bvh::parse(&text, std::path::Path::new("dance.bvh")).unwrap();
    assert_eq!(parsed.n_frames(), 15);
    let positions = parsed.positions();
    for (joint_idx, joint) in parsed.joints.iter().enumerate() {
        let track: Vec<[f64; 3]> = serde_json::from_value(bones[&joint.name].clone()).unwrap();
        assert_eq!(track.len(), frames.len(), "{}", joint.name);
        for (k, &t) in frames.iter().enumerate() {
            for c in 0..3 {
                let error = (track[k][c] - positions[[t, joint_idx, c]]).abs();
                assert!(
                    error < 1e-3,
                    "{} frame {t} axis {c}: Blender {} csgn-data {}",
                    joint.name,
                    track[k][c],
                    positions[[t, joint_idx, c]]
                );
            }
        }
    }
}
