//! Tests of the synthetic NTU-25 dataset: determinism, kinematic consistency, plausible ranges,
//! separable classes and continuous long sequences.

use csgn_data::ntu25::{self, joint};
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use ndarray::{Array3, s};

fn position(data: &Array3<f32>, t: usize, v: usize) -> [f64; 3] {
    [data[[0, t, v]] as f64, data[[1, t, v]] as f64, data[[2, t, v]] as f64]
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn same_seed_same_numbers_other_seed_other_numbers() {
    let a = SynthGenerator::new(SynthConfig::default(), 11);
    let b = SynthGenerator::new(SynthConfig::default(), 11);
    let c = SynthGenerator::new(SynthConfig::default(), 12);
    assert_eq!(a.clip(5), b.clip(5));
    assert_eq!(a.sequence(2, 500), b.sequence(2, 500));
    assert_ne!(a.clip_with_len(5, 100).data, c.clip_with_len(5, 100).data);
    assert_ne!(a.clip_with_len(5, 100).data, a.clip_with_len(6 + 12, 100).data);
    // Random access: generating other clips first does not change clip 5.
    let _ = a.clip(4);
    assert_eq!(a.clip(5), b.clip(5));
}

#[test]
fn clip_lengths_and_labels_follow_the_config() {
    let generator = SynthGenerator::new(SynthConfig::default(), 3);
    for index in 0..30u64 {
        let clip = generator.clip(index);
        let n_frames = clip.data.shape()[1];
        assert!((64..=300).contains(&n_frames), "clip {index} has {n_frames} frames");
        assert_eq!(clip.data.shape(), &[3, n_frames, 25]);
        assert_eq!(clip.tracking.shape(), &[n_frames, 25]);
        assert_eq!(clip.label, (index % SynthAction::COUNT as u64) as usize);
        assert_eq!(SynthAction::from_label(clip.label), Some(clip.action));
    }
}

#[test]
fn bone_lengths_are_constant_over_time_without_noise() {
    let generator = SynthGenerator::new(SynthConfig::clean(), 5);
    for action in SynthAction::ALL {
        let clip = generator.clip_of(action, 9, 150);
        for (child, parent) in ntu25::bones() {
            let first = distance(position(&clip.data, 0, child), position(&clip.data, 0, parent));
            assert!(first > 0.02 && first < 0.6, "{action:?}: bone {child}-{parent} is {first} m");
            for t in 1..150 {
                let len = distance(position(&clip.data, t, child), position(&clip.data, t, parent));
                assert!(
                    (len - first).abs() < 2e-5,
                    "{action:?}: bone {child}-{parent} frame {t}: {len} vs {first}"
                );
            }
        }
        assert!(clip.tracking.iter().all(|&s| s == 2));
    }
}

#[test]
fn positions_are_plausible_for_a_kinect_subject() {
    let generator = SynthGenerator::new(SynthConfig::clean(), 8);
    for index in 0..24u64 {
        let clip = generator.clip_with_len(index, 120);
        assert!(clip.data.iter().all(|v| v.is_finite()));
        for t in (0..120).step_by(7) {
            let root = position(&clip.data, t, joint::SPINE_BASE);
            assert!(root[2] > 2.0 && root[2] < 4.5, "depth {root:?}");
            assert!(root[0].abs() < 1.5, "lateral {root:?}");
            // Everything stays within 1.3 m of the spine base.
            for v in 0..25 {
                assert!(distance(position(&clip.data, t, v), root) < 1.3);
            }
        }
        // Stature at rest-like frames: head above the ankles by 1.2 to 1.9 m at some frame.
        let max_height = (0..120)
            .map(|t| {
                let ankle = position(&clip.data, t, joint::L_ANKLE)[1]
                    .min(position(&clip.data, t, joint::R_ANKLE)[1]);
                position(&clip.data, t, joint::HEAD)[1] - ankle
            })
            .fold(f64::MIN, f64::max);
        assert!((1.2..1.9).contains(&max_height), "clip {index}: head above ankle {max_height}");
    }
}

#[test]
fn dropouts_mark_joints_inferred_and_can_be_switched_off() {
    let config = SynthConfig { noise_std: 0.0, dropout_rate: 0.5, ..SynthConfig::default() };
    let noisy = SynthGenerator::new(config, 2).clip_with_len(0, 300);
    let clean = SynthGenerator::new(SynthConfig::clean(), 2).clip_with_len(0, 300);
    let inferred = noisy.tracking.iter().filter(|&&s| s == 1).count();
    assert!(inferred > 20, "only {inferred} inferred joints");
    for t in 0..300 {
        for v in 0..25 {
            let d = distance(position(&noisy.data, t, v), position(&clean.data, t, v));
            if noisy.tracking[[t, v]] == 1 {
                assert!(d > 0.04 && d < 0.26, "dropout displacement {d}");
            } else {
                assert!(d < 1e-6);
            }
        }
    }
}

/// View-invariant motion features of a clip: per joint, the mean speed and the spread of the height
/// relative to the spine base, plus the mean relative height and the spread of the root height.
fn features(data: &Array3<f32>) -> Vec<f64> {
    let n_frames = data.shape()[1];
    let mut out = Vec::new();
    for v in 0..25 {
        let mut speed = 0.0;
        for t in 1..n_frames {
            speed += distance(position(data, t, v), position(data, t - 1, v));
        }
        out.push(speed / (n_frames - 1) as f64 * 30.0);
        let rel: Vec<f64> = (0..n_frames).map(|t| data[[1, t, v]] as f64 - data[[1, t, 0]] as f64).collect();
        let mean = rel.iter().sum::<f64>() / n_frames as f64;
        let var = rel.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n_frames as f64;
        out.push(mean);
        out.push(var.sqrt());
        // Horizontal distance from the spine base (arms stretched sideways or forward).
        let horizontal = (0..n_frames)
            .map(|t| {
                let dx = data[[0, t, v]] as f64 - data[[0, t, 0]] as f64;
                let dz = data[[2, t, v]] as f64 - data[[2, t, 0]] as f64;
                (dx * dx + dz * dz).sqrt()
            })
            .sum::<f64>();
        out.push(horizontal / n_frames as f64);
    }
    let root: Vec<f64> = data.slice(s![1, .., 0]).iter().map(|&y| y as f64).collect();
    let mean = root.iter().sum::<f64>() / n_frames as f64;
    out.push((root.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n_frames as f64).sqrt());
    out
}

#[test]
fn a_nearest_centroid_classifier_separates_the_classes_on_held_out_clips() {
    // Default settings: noise, dropouts, random speed, amplitude, body, viewpoint and phase.
    let generator = SynthGenerator::new(SynthConfig::default(), 2024);
    let n_classes = SynthAction::COUNT;
    let (n_train, n_test) = (15, 8);
    let train: Vec<(usize, Vec<f64>)> = (0..(n_train * n_classes) as u64)
        .map(|i| {
            let clip = generator.clip_with_len(i, 120);
            (clip.label, features(&clip.data))
        })
        .collect();
    let n_features = train[0].1.len();
    // Standardise with the training statistics.
    let mut mean = vec![0.0; n_features];
    let mut std = vec![0.0; n_features];
    for (_, f) in &train {
        for k in 0..n_features {
            mean[k] += f[k] / train.len() as f64;
        }
    }
    for (_, f) in &train {
        for k in 0..n_features {
            std[k] += (f[k] - mean[k]).powi(2) / train.len() as f64;
        }
    }
    let standardise = |f: &[f64]| -> Vec<f64> {
        (0..n_features).map(|k| (f[k] - mean[k]) / (std[k].sqrt() + 1e-9)).collect()
    };
    let mut centroids = vec![vec![0.0; n_features]; n_classes];
    for (label, f) in &train {
        for (k, z) in standardise(f).into_iter().enumerate() {
            centroids[*label][k] += z / n_train as f64;
        }
    }
    let mut correct = 0;
    let total = n_test * n_classes;
    let mut confusion = vec![vec![0usize; n_classes]; n_classes];
    for i in 0..total as u64 {
        // Held out: indices far from the training range.
        let clip = generator.clip_with_len(1_000_000 + i, 120);
        let z = standardise(&features(&clip.data));
        let predicted = (0..n_classes)
            .min_by(|&a, &b| {
                let da: f64 = z.iter().zip(&centroids[a]).map(|(x, c)| (x - c).powi(2)).sum();
                let db: f64 = z.iter().zip(&centroids[b]).map(|(x, c)| (x - c).powi(2)).sum();
                da.total_cmp(&db)
            })
            .unwrap();
        confusion[clip.label][predicted] += 1;
        if predicted == clip.label {
            correct += 1;
        }
    }
    let accuracy = correct as f64 / total as f64;
    eprintln!("nearest-centroid accuracy on held-out clips: {accuracy:.3}");
    assert!(accuracy >= 0.85, "nearest-centroid accuracy {accuracy}, confusion {confusion:?}");
}

#[test]
fn long_sequences_flow_between_actions_without_jumps() {
    let generator = SynthGenerator::new(SynthConfig::clean(), 77);
    let n_frames = 3000;
    let seq = generator.sequence(0, n_frames);
    assert_eq!(seq.data.shape(), &[3, n_frames, 25]);
    assert_eq!(seq.labels.len(), n_frames);
    assert!(seq.boundaries.len() >= 12, "{} segments in 100 s", seq.boundaries.len() + 1);
    let mut distinct: Vec<usize> = seq.labels.clone();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() >= 6, "only {} distinct actions", distinct.len());
    // The labels change exactly at the boundaries, and each boundary changes the action.
    for t in 1..n_frames {
        let is_boundary = seq.boundaries.contains(&t);
        assert_eq!(seq.labels[t] != seq.labels[t - 1], is_boundary, "frame {t}");
    }
    // Per-frame joint displacement: bounded everywhere, and transitions are no rougher than motion.
    let step = |t: usize| {
        (0..25)
            .map(|v| distance(position(&seq.data, t, v), position(&seq.data, t - 1, v)))
            .fold(0.0, f64::max)
    };
    let near_boundary = |t: usize| seq.boundaries.iter().any(|&b| t + 10 >= b && t <= b + 10);
    let mut max_inside: f64 = 0.0;
    let mut max_transition: f64 = 0.0;
    for t in 1..n_frames {
        let d = step(t);
        if near_boundary(t) {
            max_transition = max_transition.max(d);
        } else {
            max_inside = max_inside.max(d);
        }
    }
    assert!(max_inside < 0.25, "largest step inside segments {max_inside} m per frame");
    assert!(max_transition < 0.25, "largest step at transitions {max_transition} m per frame");
    assert!(max_transition <= 1.25 * max_inside, "transition {max_transition} vs inside {max_inside}");
}

#[test]
fn sequences_keep_bone_lengths_and_are_deterministic_per_index() {
    let generator = SynthGenerator::new(SynthConfig::clean(), 5);
    let seq = generator.sequence(3, 1200);
    for (child, parent) in ntu25::bones() {
        let first = distance(position(&seq.data, 0, child), position(&seq.data, 0, parent));
        for t in (1..1200).step_by(13) {
            let len = distance(position(&seq.data, t, child), position(&seq.data, t, parent));
            assert!((len - first).abs() < 2e-5);
        }
    }
    assert_ne!(seq.data, generator.sequence(4, 1200).data);
}

#[test]
fn ntu_tables_agree_with_the_skeleton_of_csgn_graph() {
    let skeleton = csgn_graph::Skeleton::ntu25();
    assert_eq!(skeleton.n_joints(), ntu25::N_JOINTS);
    assert_eq!(skeleton.parents().unwrap(), &ntu25::PARENTS[..]);
    assert_eq!(skeleton.centre(), ntu25::CENTRE);
    let names: Vec<&str> = skeleton.joint_names().iter().map(String::as_str).collect();
    assert_eq!(names.len(), ntu25::JOINT_NAMES.len());
}
