//! The ST-GCN classifier on the synthetic NTU-25 dataset: a tiny one trains to >= 90 % top-1 on
//! held-out clips; checkpoints round-trip; the FID sanity checks hold with its features.

use std::sync::OnceLock;

use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_graph::Skeleton;
use csgn_metrics::train::centre_crops;
use csgn_metrics::{
    ClipDataset, EvalConfig, Protocol, StgcnClassifier, StgcnConfig, TrainConfig, accuracy, evaluate,
    frechet_distance, real_stats, train_classifier,
};
use ndarray::Array4;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const CLIP_FRAMES: usize = 44;

fn dataset(name: &str, seed: u64, n_clips: usize) -> ClipDataset {
    let (clips, labels) =
        SynthGenerator::new(SynthConfig::default(), seed).labelled_clips(0, n_clips, CLIP_FRAMES);
    ClipDataset::new(name, clips, labels, SynthAction::COUNT).unwrap()
}

fn train_config() -> TrainConfig {
    TrainConfig {
        epochs: 8,
        batch_size: 16,
        lr_steps: vec![6],
        ..TrainConfig::reference(StgcnConfig::tiny(SynthAction::COUNT), 1)
    }
}

struct Trained {
    classifier: StgcnClassifier,
    held_out: ClipDataset,
    final_validation: f64,
}

/// Trains the tiny classifier once for all tests of this file.
fn trained() -> &'static Trained {
    static TRAINED: OnceLock<Trained> = OnceLock::new();
    TRAINED.get_or_init(|| {
        let train = dataset("synth-train", 100, 600);
        let held_out = dataset("synth-heldout", 200, 240);
        let mut epochs_seen = 0;
        let outcome =
            train_classifier(&train_config(), &Skeleton::ntu25(), &train, Some(&held_out), |report| {
                epochs_seen += 1;
                eprintln!(
                    "epoch {} lr {:.4} loss {:.4} train top-1 {:.3} held-out {:?}",
                    report.epoch, report.learning_rate, report.loss, report.train_top1, report.validation
                );
                true
            })
            .unwrap();
        assert_eq!(epochs_seen, train_config().epochs);
        let final_validation = outcome.history.last().unwrap().validation.unwrap().top1;
        Trained { classifier: outcome.classifier, held_out, final_validation }
    })
}

#[test]
fn tiny_classifier_reaches_90_percent_on_held_out_clips() {
    let trained = trained();
    let acc = accuracy(&trained.classifier, &trained.held_out, 128).unwrap();
    eprintln!("held-out accuracy: {acc:?}");
    assert_eq!(acc.top1, trained.final_validation);
    assert!(acc.top1 >= 0.90, "top-1 {:.3}", acc.top1);
    assert!(acc.top5 >= acc.top1 && acc.top5 >= 0.98, "top-5 {:.3}", acc.top5);
}

#[test]
fn checkpoints_round_trip_and_fingerprints_track_weights() {
    let classifier = &trained().classifier;
    let dir = std::env::temp_dir().join(format!("csgn-metrics-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tiny.npz");
    classifier.save(&path).unwrap();
    let loaded = StgcnClassifier::load(&path).unwrap();
    assert_eq!(loaded.fingerprint(), classifier.fingerprint());
    assert_eq!(loaded.config(), classifier.config());
    let record = loaded.training().expect("a trained classifier records its training");
    assert_eq!(record, classifier.training().unwrap());
    assert_eq!((record.n_clips, record.epochs_run, record.data.as_str()), (600, 8, "synth-train"));
    assert_eq!(record.data_fingerprint, dataset("synth-train", 100, 600).fingerprint());
    assert_ne!(record.data_fingerprint, dataset("synth-train", 101, 600).fingerprint());
    let x = centre_crops(&trained().held_out.clips.iter().map(|c| c.view()).collect::<Vec<_>>(), 32).unwrap();
    assert_eq!(loaded.infer(x.view()).unwrap(), classifier.infer(x.view()).unwrap());
    let fresh = StgcnClassifier::new(StgcnConfig::tiny(SynthAction::COUNT), &Skeleton::ntu25(), 1).unwrap();
    assert_ne!(fresh.fingerprint(), classifier.fingerprint());
    // Truncated and foreign files are one-line errors naming the file.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 8]).unwrap();
    let err = StgcnClassifier::load(&path).unwrap_err();
    assert!(err.to_string().contains("tiny.npz") && !err.to_string().contains('\n'), "{err}");
    std::fs::write(&path, b"not a checkpoint at all").unwrap();
    let err = StgcnClassifier::load(&path).unwrap_err().to_string();
    assert!(err.contains("tiny.npz") && err.contains("zip"), "{err}");
    // A checkpoint of another network is refused naming the array.
    fresh.save(&path).unwrap();
    let mut bundle = csgn_nn::io::NpzBundle::load(&path).unwrap();
    bundle.take_any("param.fc.bias").unwrap();
    bundle.save(&path).unwrap();
    let err = StgcnClassifier::load(&path).unwrap_err().to_string();
    assert!(err.contains("tiny.npz") && err.contains("param.fc.bias") && err.contains("missing"), "{err}");
    // A configuration far larger than the file is refused before anything is allocated.
    fresh.save(&path).unwrap();
    let mut bundle = csgn_nn::io::NpzBundle::load(&path).unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(&bundle.take_text("classifier.json").unwrap()).unwrap();
    meta["config"]["blocks"][0]["out_channels"] = serde_json::json!(1u64 << 40);
    bundle.insert_text("classifier.json", &meta.to_string()).unwrap();
    bundle.save(&path).unwrap();
    let err = StgcnClassifier::load(&path).unwrap_err().to_string();
    assert!(err.contains("tiny.npz") && err.contains("needs") && err.contains("far more than"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn inputs_that_do_not_fit_the_classifier_are_clear_errors() {
    let classifier = &trained().classifier;
    let wrong_joints = Array4::<f32>::zeros((2, 3, 32, 20));
    let err = classifier.infer(wrong_joints.view()).unwrap_err();
    assert_eq!(err.to_string(), "StgcnClassifier::infer: dimension mismatch in joints: expected 25, got 20");
    let wrong_frames = Array4::<f32>::zeros((2, 3, 16, 25));
    assert!(
        classifier
            .infer(wrong_frames.view())
            .unwrap_err()
            .to_string()
            .contains("frames: expected 32, got 16")
    );
    classifier.check_skeleton(&Skeleton::ntu25()).unwrap();
    let err = classifier.check_skeleton(&Skeleton::ntu25_stgcn_hands()).unwrap_err();
    assert!(err.to_string().contains("other bones"), "{err}");
    let names = (0..4).map(|i| format!("j{i}")).collect();
    let chain = Skeleton::from_parents("chain4", names, vec![None, Some(0), Some(1), Some(2)], 1).unwrap();
    let err = classifier.check_skeleton(&chain).unwrap_err();
    assert!(err.to_string().contains("25 joints, got \"chain4\" with 4"), "{err}");
    let generator = SynthGenerator::new(SynthConfig::default(), 5);
    let short =
        ClipDataset::new("short", vec![generator.clip_with_len(0, 20).data], vec![0], SynthAction::COUNT)
            .unwrap();
    assert!(
        accuracy(classifier, &short, 8).unwrap_err().to_string().contains("fewer than the snippet length 32")
    );
}

#[test]
fn fid_sanity_checks_hold_with_the_trained_classifier() {
    let trained = trained();
    let classifier = &trained.classifier;
    let clips: Vec<_> = trained.held_out.clips.iter().map(|c| c.view()).collect();
    let real = centre_crops(&clips, 32).unwrap();
    let reference = real_stats(classifier, real.view(), 256).unwrap();
    let generator = SynthGenerator::new(SynthConfig::default(), 300);
    let other: Array4<f32> = {
        let data: Vec<_> = (0..240u64).map(|i| generator.clip_with_len(i, 32).data).collect();
        let views: Vec<_> = data.iter().map(|d| d.view()).collect();
        centre_crops(&views, 32).unwrap()
    };
    let fid_of = |snippets: &Array4<f32>| {
        frechet_distance(&real_stats(classifier, snippets.view(), 256).unwrap(), &reference).unwrap()
    };

    // Real vs real is far below real vs noise, and FID grows with added noise.
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let base_noise = Array4::from_shape_fn(other.raw_dim(), |_| {
        let z: f64 = StandardNormal.sample(&mut rng);
        z as f32
    });
    let levels = [0.0f32, 0.03, 0.1, 0.3];
    let fids: Vec<f64> = levels.iter().map(|&sigma| fid_of(&(&other + &(&base_noise * sigma)))).collect();
    eprintln!("FID vs noise level {levels:?}: {fids:?}");
    for pair in fids.windows(2) {
        assert!(pair[1] > pair[0], "FID not increasing with noise: {fids:?}");
    }
    assert!(fids[0] * 10.0 < fids[fids.len() - 1], "{fids:?}");

    // A generator looping one real snippet: mean-time FID far worse than mean-ensemble FID.
    let (n_sequences, n_snippets) = (48, 8);
    let looping =
        Array4::from_shape_fn((n_sequences, 3, 32 * n_snippets, 25), |(n, c, t, v)| other[[n, c, t % 32, v]]);
    let config = EvalConfig { protocols: vec![Protocol::Ensemble, Protocol::Time], ..EvalConfig::default() };
    let report = evaluate(classifier, &reference, looping.view(), &config).unwrap();
    let (fid_e, fid_t) =
        (report.score(Protocol::Ensemble).unwrap().fid, report.score(Protocol::Time).unwrap().fid);
    eprintln!("{}", report.to_markdown("looping"));
    assert!(fid_t > 3.0 * fid_e, "looping: ensemble {fid_e}, time {fid_t}");
}
