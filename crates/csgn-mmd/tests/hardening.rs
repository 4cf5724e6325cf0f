//! Regressions of issue 20's bad-input campaign on the MMD side: IK chains whose iteration counts and
//! angle limits would take seconds per frame, and bone hierarchies whose checks were quadratic.

use std::time::{Duration, Instant};

use csgn_mmd::{
    EvalOptions, MAX_IK_ITERATIONS, MAX_IK_WORK, MmdError, ModelEvaluator, PmdModel, VmdMotion, bone_depths,
};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn mei_bytes() -> Vec<u8> {
    std::fs::read(format!("{DATA}/mei.pmd")).expect("vendored mei.pmd")
}

/// The offsets of the IK section's count and of each chain record.
fn ik_chain_offsets(data: &[u8]) -> (usize, Vec<usize>) {
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().unwrap()) as usize;
    let u16_at = |o: usize| u16::from_le_bytes(data[o..o + 2].try_into().unwrap()) as usize;
    let mut o = 283;
    o += 4 + u32_at(o) * 38;
    o += 4 + u32_at(o) * 2;
    o += 4 + u32_at(o) * 70;
    o += 2 + u16_at(o) * 39;
    let count_at = o;
    let mut chains = Vec::new();
    o += 2;
    for _ in 0..u16_at(count_at) {
        chains.push(o);
        o += 11 + 2 * data[o + 4] as usize;
    }
    (count_at, chains)
}

#[test]
fn ik_chains_with_65535_iterations_and_a_tiny_limit_stay_fast() {
    // Every chain of Mei set to 65,535 iterations and a 1e-30 angle limit: 101 frames took 13 s.
    let mut bytes = mei_bytes();
    let (_, chains) = ik_chain_offsets(&bytes);
    assert!(!chains.is_empty());
    for &at in &chains {
        bytes[at + 5..at + 7].copy_from_slice(&u16::MAX.to_le_bytes());
        bytes[at + 7..at + 11].copy_from_slice(&1e-30f32.to_le_bytes());
    }
    let model = PmdModel::from_bytes(&bytes, "slow-ik.pmd").unwrap();
    // The reader keeps the stored values; the evaluator caps them.
    assert!(model.ik_chains.iter().all(|c| c.iterations == u16::MAX && c.limit == 1e-30));
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let motion = VmdMotion::read_file(format!("{DATA}/mei_bye.vmd")).unwrap();
    let bound = evaluator.bind(&motion);
    let start = Instant::now();
    for frame in 0..101 {
        let pose = evaluator.pose(&bound, frame as f64, &EvalOptions::default());
        assert!(pose.world.iter().all(|t| t.translation.iter().all(|v| v.is_finite())));
    }
    let elapsed = start.elapsed();
    // 256 of the 65,535 iterations at most: well under a second even unoptimised.
    assert!(elapsed < Duration::from_secs(3), "101 frames took {elapsed:?}");
    assert_eq!(MAX_IK_ITERATIONS, 256);
}

#[test]
fn a_zero_or_negative_limit_still_moves_the_chain() {
    // A zero limit used to freeze every link; the floor of MIN_IK_STEP lets CCD make progress, so the
    // solved pose differs from the pose without IK.
    let mut bytes = mei_bytes();
    let (_, chains) = ik_chain_offsets(&bytes);
    for &at in &chains {
        bytes[at + 7..at + 11].copy_from_slice(&(-1.0f32).to_le_bytes());
    }
    let model = PmdModel::from_bytes(&bytes, "negative-limit.pmd").unwrap();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    let motion = VmdMotion::read_file(format!("{DATA}/mei_bye.vmd")).unwrap();
    let bound = evaluator.bind(&motion);
    let with_ik = evaluator.pose(&bound, 40.0, &EvalOptions::default());
    let without = evaluator.pose(&bound, 40.0, &EvalOptions { solve_ik: false, ..EvalOptions::default() });
    assert!(with_ik.world.iter().all(|t| t.translation.iter().all(|v| v.is_finite())));
    let moved = with_ik
        .world
        .iter()
        .zip(&without.world)
        .any(|(a, b)| a.translation.iter().zip(b.translation).any(|(x, y)| (x - y).abs() > 1e-9));
    assert!(moved, "the chains did not move at all");
}

/// A PMD of `n_bones` bones in one chain (each the child of the previous) and `chains` IK chains
/// from the deepest bone, each with `links` links to the bone above it.
fn chain_model(n_bones: u16, n_chains: u16, links: u8, iterations: u16) -> Vec<u8> {
    let mut out = b"Pmd".to_vec();
    out.extend_from_slice(&1.0f32.to_le_bytes());
    out.extend_from_slice(&[0u8; 276]);
    out.extend_from_slice(&[0u8; 12]); // no vertices, indices or materials
    out.extend_from_slice(&n_bones.to_le_bytes());
    for k in 0..n_bones {
        let mut name = [0u8; 20];
        let label = format!("b{k}");
        name[..label.len()].copy_from_slice(label.as_bytes());
        out.extend_from_slice(&name);
        let parent: i16 = if k == 0 { -1 } else { (k - 1) as i16 };
        out.extend_from_slice(&parent.to_le_bytes());
        out.extend_from_slice(&(-1i16).to_le_bytes());
        out.push(0);
        out.extend_from_slice(&0i16.to_le_bytes());
        for c in [0.0f32, k as f32 * 0.1, 0.0] {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out.extend_from_slice(&n_chains.to_le_bytes());
    for _ in 0..n_chains {
        out.extend_from_slice(&0i16.to_le_bytes()); // IK bone: the root
        out.extend_from_slice(&((n_bones - 1) as i16).to_le_bytes()); // effector: the deepest bone
        out.push(links);
        out.extend_from_slice(&iterations.to_le_bytes());
        out.extend_from_slice(&0.5f32.to_le_bytes());
        for _ in 0..links {
            out.extend_from_slice(&((n_bones - 2) as i16).to_le_bytes());
        }
    }
    out
}

#[test]
fn deep_hierarchies_are_checked_in_linear_time() {
    // 32,767 bones in one chain: the cycle check and the depths walked up from every bone
    // (half a billion steps).
    let bytes = chain_model(32_767, 0, 0, 0);
    let start = Instant::now();
    let model = PmdModel::from_bytes(&bytes, "deep.pmd").unwrap();
    let order = model.bone_order();
    let evaluator = ModelEvaluator::new(&model).unwrap();
    assert!(start.elapsed() < Duration::from_secs(3), "{:?}", start.elapsed());
    assert_eq!(order[..3], [0, 1, 2]);
    assert_eq!(evaluator.n_bones(), 32_767);
    assert_eq!(bone_depths(&[None, Some(0), Some(1)]), Ok(vec![0, 1, 2]));
    assert_eq!(bone_depths(&[Some(2), Some(0), Some(1), None]), Err(0));
}

#[test]
fn ik_work_over_the_bound_is_refused_with_the_chain_named() {
    // 2,000 bones deep, 200 chains of 255 links at 256 iterations: far over MAX_IK_WORK per frame.
    let bytes = chain_model(2000, 200, 255, 256);
    let model = PmdModel::from_bytes(&bytes, "heavy.pmd").unwrap();
    let error = ModelEvaluator::new(&model).unwrap_err();
    let message = error.to_string();
    assert!(matches!(error, MmdError::Invalid { section: "IK chains", .. }), "{message}");
    assert!(message.contains(&MAX_IK_WORK.to_string()) && !message.contains('\n'), "{message}");
    // A light model of the same shape is fine.
    let light = PmdModel::from_bytes(&chain_model(20, 2, 2, 40), "light.pmd").unwrap();
    assert!(ModelEvaluator::new(&light).is_ok());
}
