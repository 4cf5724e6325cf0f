//! The loading abstraction: determinism, permutations, batch shapes, crops, short clips, splits.

use std::collections::HashSet;
use std::path::Path;

use csgn_data::loader::{
    Batch, Loader, LoaderConfig, LongClips, MotionSource, Role, Sample, ShortClips, SplitRule, StgcnSource,
    Subset, SynthClips, SynthSequences,
};
use csgn_data::ntu::{BodyOrder, Part};
use csgn_data::preprocess::{Centring, Normalizer, PadMode};
use csgn_data::stgcn::{self, ImportConfig, StgcnDataset};
use csgn_data::synth::{SynthConfig, SynthGenerator};
use ndarray::{Array3, s};

fn synth(n: usize) -> SynthClips {
    SynthClips::new(SynthGenerator::new(SynthConfig::default(), 3), n, Role::Generator)
}

fn collect<S: MotionSource>(loader: &Loader<S>, epoch: u64) -> Vec<Batch> {
    loader.epoch(epoch).collect::<Result<Vec<_>, _>>().unwrap()
}

#[test]
fn epochs_are_seeded_permutations_in_batches() {
    let config = LoaderConfig { batch_size: 8, n_frames: 40, seed: 9, ..LoaderConfig::default() };
    let loader = Loader::new(synth(30), config.clone()).unwrap();
    let a = collect(&loader, 0);
    assert_eq!(a.len(), 4);
    assert_eq!(loader.n_batches(), 4);
    assert_eq!(a.iter().map(|b| b.data.shape()[0]).collect::<Vec<_>>(), [8, 8, 8, 6]);
    assert_eq!(a[0].data.shape(), &[8, 3, 40, 25]);
    let seen: Vec<usize> = a.iter().flat_map(|b| b.indices.clone()).collect();
    assert_eq!(seen.iter().copied().collect::<HashSet<_>>().len(), 30);
    assert_ne!(seen, (0..30).collect::<Vec<_>>(), "not shuffled");
    // Same seed and epoch: same batches, also from a fresh loader and a single thread.
    assert_eq!(a, collect(&Loader::new(synth(30), config.clone()).unwrap(), 0));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    assert_eq!(a, pool.install(|| collect(&loader, 0)));
    // Another epoch or seed: another order.
    let b = collect(&loader, 1);
    assert_ne!(a[0].indices, b[0].indices);
    let other = Loader::new(synth(30), LoaderConfig { seed: 10, ..config.clone() }).unwrap();
    assert_ne!(a[0].indices, collect(&other, 0)[0].indices);
    // drop_last and no shuffling.
    let plain = Loader::new(synth(30), LoaderConfig { shuffle: false, drop_last: true, ..config }).unwrap();
    let batches = collect(&plain, 0);
    assert_eq!(batches.len(), 3);
    assert_eq!(batches[0].indices, (0..8).collect::<Vec<_>>());
    assert_eq!(batches[0].labels[3], Some(3));
}

fn ramp_samples() -> Vec<Sample> {
    [10usize, 50, 100]
        .iter()
        .enumerate()
        .map(|(i, &len)| Sample {
            data: Array3::from_shape_fn((3, len, 2), |(c, t, v)| (1 + c * 1000 + t * 2 + v) as f32),
            label: Some(i),
            frame_labels: None,
            name: format!("ramp-{i}"),
        })
        .collect()
}

#[test]
fn random_crops_are_windows_of_the_sample_and_short_clips_follow_the_rule() {
    let base = LoaderConfig { batch_size: 3, n_frames: 20, shuffle: false, ..LoaderConfig::default() };
    let loader = Loader::new(ramp_samples(), base.clone()).unwrap();
    let mut starts = HashSet::new();
    for epoch in 0..8 {
        let batch = collect(&loader, epoch).remove(0);
        // Sample 0 is short: edge padding repeats its last frame.
        assert_eq!(batch.data[[0, 0, 19, 1]], batch.data[[0, 0, 9, 1]]);
        for k in 1..3 {
            let first = batch.data[[k, 0, 0, 0]];
            let start = ((first - 1.0) / 2.0) as usize;
            starts.insert((k, start));
            for t in 0..20 {
                assert_eq!(batch.data[[k, 1, t, 1]], (1 + 1000 + (start + t) * 2 + 1) as f32);
            }
        }
    }
    assert!(starts.len() > 6, "crops do not vary: {starts:?}");
    let skip = Loader::new(ramp_samples(), LoaderConfig { short: ShortClips::Skip, ..base.clone() }).unwrap();
    let batches = collect(&skip, 0);
    assert_eq!(batches.len(), 1);
    assert_eq!(batches[0].indices, [1, 2]);
    let resample = Loader::new(
        ramp_samples(),
        LoaderConfig { short: ShortClips::Resample, long: LongClips::CentreCrop, ..base.clone() },
    )
    .unwrap();
    let batch = collect(&resample, 0).remove(0);
    assert_eq!(batch.data[[0, 0, 19, 0]], 19.0);
    assert_eq!(batch.data[[2, 0, 0, 0]], (1 + 40 * 2) as f32);
    let zero =
        Loader::new(ramp_samples(), LoaderConfig { short: ShortClips::Pad(PadMode::Zero), ..base }).unwrap();
    assert_eq!(collect(&zero, 0)[0].data[[0, 2, 15, 0]], 0.0);
    assert!(Loader::new(ramp_samples(), LoaderConfig { batch_size: 0, ..LoaderConfig::default() }).is_err());
}

#[test]
fn normalised_batches_lie_in_the_unit_box() {
    let source = synth(16);
    let samples: Vec<Array3<f32>> = (0..16).map(|i| source.get(i).unwrap().data).collect();
    let normalizer =
        Normalizer::fit(samples.iter().map(|s| s.view()), Centring::FirstFrame, 0, 0.95).unwrap();
    let loader =
        Loader::new(source, LoaderConfig { batch_size: 16, n_frames: 64, ..LoaderConfig::default() })
            .unwrap()
            .with_normalizer(normalizer);
    let batch = collect(&loader, 0).remove(0);
    assert!(batch.data.iter().all(|v| v.abs() <= 1.0));
    assert!(batch.data.iter().any(|v| v.abs() > 0.3));
}

#[test]
fn generator_and_classifier_never_share_data() {
    let generator = SynthGenerator::new(SynthConfig::default(), 5);
    let for_generator = SynthClips::new(generator.clone(), 20, Role::Generator).with_frames(30);
    let for_classifier = SynthClips::new(generator.clone(), 20, Role::Classifier).with_frames(30);
    let names_g: HashSet<String> = (0..20).map(|i| for_generator.name(i).unwrap()).collect();
    let names_c: HashSet<String> = (0..20).map(|i| for_classifier.name(i).unwrap()).collect();
    assert!(names_g.is_disjoint(&names_c));
    assert_ne!(for_generator.get(0).unwrap().data, for_classifier.get(0).unwrap().data);
    assert_eq!(for_classifier.get(7).unwrap().data.shape(), &[3, 30, 25]);

    // Long sequences: two halves of the same sequence.
    let first = SynthSequences::new(generator.clone(), 2, 600, Role::Generator).get(1).unwrap();
    let second = SynthSequences::new(generator.clone(), 2, 600, Role::Classifier).get(1).unwrap();
    let whole = generator.sequence(1, 600);
    assert_eq!(first.data, whole.data.slice(s![.., ..300, ..]));
    assert_eq!(second.data, whole.data.slice(s![.., 300.., ..]));
    assert_eq!(second.frame_labels.as_deref(), Some(&whole.labels[300..]));

    // Seeded split: disjoint, complete, close to the fraction.
    let rule = SplitRule::Seeded { classifier_fraction: 0.25, seed: 1 };
    let all = synth(400);
    let g = Subset::split(&all, rule, Role::Generator).unwrap();
    let c = Subset::split(&all, rule, Role::Classifier).unwrap();
    assert_eq!(g.len() + c.len(), 400);
    assert!(g.indices().iter().all(|i| !c.indices().contains(i)));
    assert!((70..130).contains(&c.len()), "{} for the classifier", c.len());
    assert!(SplitRule::NtuCrossSubject.role_of(0, "not-an-ntu-name").is_err());
}

#[test]
fn stgcn_files_load_by_cross_subject_rule_and_crop_per_frame_labels() {
    let out = std::env::temp_dir().join(format!("csgn-data-loader-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = ImportConfig { max_frames: 48, body_order: BodyOrder::Motion, ..ImportConfig::default() };
    let ntu_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ntu");
    stgcn::import_ntu(&ntu_dir, &out, &config, &mut |_, _| {}).unwrap();
    // The cross-view training file holds cameras 2 and 3: one of them is a cross-subject
    // training performer (P002), the other not (P003).
    let source = StgcnSource::new(StgcnDataset::open_part(out.join("xview"), Part::Train).unwrap(), 0);
    assert_eq!(source.len(), 2);
    let g = Subset::split(&source, SplitRule::NtuCrossSubject, Role::Generator).unwrap();
    let c = Subset::split(&source, SplitRule::NtuCrossSubject, Role::Classifier).unwrap();
    assert_eq!(g.name(0).unwrap(), "S001C002P002R001A023");
    assert_eq!(c.name(0).unwrap(), "S002C003P003R002A060");
    let sample = g.get(0).unwrap();
    assert_eq!(sample.data.shape(), &[3, 30, 25]);
    assert_eq!(sample.label, Some(22));
    let loader =
        Loader::new(&source, LoaderConfig { batch_size: 2, n_frames: 32, ..LoaderConfig::default() })
            .unwrap();
    let batch = collect(&loader, 0).remove(0);
    assert_eq!(batch.data.shape(), &[2, 3, 32, 25]);
    std::fs::remove_dir_all(&out).unwrap();

    // A crop of a long sequence takes the label of its middle frame.
    let labels: Vec<usize> = (0..100).map(|t| t / 50).collect();
    let seq = vec![Sample {
        data: Array3::zeros((3, 100, 2)),
        label: None,
        frame_labels: Some(labels),
        name: "s".into(),
    }];
    let loader =
        Loader::new(seq, LoaderConfig { batch_size: 1, n_frames: 20, ..LoaderConfig::default() }).unwrap();
    for epoch in 0..10 {
        let label = collect(&loader, epoch)[0].labels[0];
        assert!(label == Some(0) || label == Some(1));
    }
    let centre = Loader::new(
        vec![Sample {
            data: Array3::zeros((3, 100, 2)),
            label: None,
            frame_labels: Some((0..100).collect()),
            name: "s".into(),
        }],
        LoaderConfig { batch_size: 1, n_frames: 20, long: LongClips::CentreCrop, ..LoaderConfig::default() },
    )
    .unwrap();
    assert_eq!(collect(&centre, 0)[0].labels[0], Some(50));
}

#[test]
fn bvh_files_feed_the_loader() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let paths = vec![dir.join("cmu_jumping_jacks.bvh"), dir.join("fair1_dab.bvh")];
    let samples = csgn_data::loader::samples_from_bvh_files(&paths[..1], 0.01).unwrap();
    assert_eq!(samples[0].data.shape(), &[3, 125, 31]);
    let loader =
        Loader::new(samples, LoaderConfig { batch_size: 1, n_frames: 64, ..LoaderConfig::default() })
            .unwrap();
    assert_eq!(collect(&loader, 0)[0].data.shape(), &[1, 3, 64, 31]);
    // Different skeletons cannot share a batch: the loader says so instead of panicking.
    let mixed = csgn_data::loader::samples_from_bvh_files(&paths, 0.01).unwrap();
    let loader =
        Loader::new(mixed, LoaderConfig { batch_size: 2, n_frames: 64, ..LoaderConfig::default() }).unwrap();
    assert!(loader.epoch(0).next().unwrap().is_err());
    assert!(csgn_data::loader::samples_from_bvh_files(&[dir.join("missing.bvh")], 1.0).is_err());
}

#[test]
fn read_samples_takes_body_0_of_the_stgcn_layout_without_its_padding() {
    let dir = std::env::temp_dir().join(format!("csgn-data-read-samples-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Two samples (N, C, T, V, M) = (2, 3, 10, 25, 2): 8 and 6 frames of motion in body 0, then zeros.
    let (n, c, t, v, m) = (2, 3, 10, 25, 2);
    let mut data = ndarray::Array5::<f32>::zeros((n, c, t, v, m));
    for (sample, frames) in [(0, 8), (1, 6)] {
        for f in 0..frames {
            data.slice_mut(s![sample, .., f, .., 0]).fill(1.0 + f as f32);
        }
    }
    let five = dir.join("five.npy");
    csgn_data::npy::write_array(&five, &data).unwrap();
    let (samples, note) = stgcn::read_samples(&five, 4).unwrap();
    assert_eq!(samples.shape(), &[2, 3, 6, 25], "cut to the shortest body of at least 4 frames");
    assert_eq!(samples[[0, 0, 5, 0]], 6.0);
    assert!(note.unwrap().contains("body 0 of 2 samples"));
    let (samples, note) = stgcn::read_samples(&five, 7).unwrap();
    assert_eq!(samples.shape(), &[1, 3, 8, 25], "the 6-frame sample is left out");
    assert!(note.unwrap().contains("1 samples shorter than 7 frames left out"));
    let message = stgcn::read_samples(&five, 9).unwrap_err().to_string();
    assert!(message.contains("five.npy") && message.contains("9 frames"), "{message}");
    let four = dir.join("four.npy");
    csgn_data::npy::write_array(&four, &ndarray::Array4::<f32>::ones((2, 3, 5, 25))).unwrap();
    let (samples, note) = stgcn::read_samples(&four, 1).unwrap();
    assert_eq!((samples.shape(), note), (&[2, 3, 5, 25][..], None));
    let message = stgcn::read_samples(&dir.join("none.npy"), 1).unwrap_err().to_string();
    assert!(message.contains("none.npy") && message.contains("does not exist"), "{message}");
    std::fs::remove_dir_all(&dir).unwrap();
}
