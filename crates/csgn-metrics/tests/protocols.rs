//! Snippet cutting, the three protocols on hand-made features, the statistics cache and reports.

use csgn_metrics::cache::{cache_path, cached_real_stats, read_stats, write_stats};
use csgn_metrics::{
    EvalConfig, FeatureStats, MetricsError, Protocol, RandomProjection, SnippetConfig, cut_snippets,
    evaluate, frechet_distance, inception_score, real_stats, score_protocol,
};
use ndarray::{Array2, Array3, Array4, Axis, s};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn snippet_starts_follow_length_and_stride() {
    let back_to_back = SnippetConfig::default();
    assert_eq!(back_to_back.starts(100).unwrap(), vec![0, 32, 64]);
    assert_eq!(back_to_back.starts(96).unwrap(), vec![0, 32, 64]);
    assert_eq!(back_to_back.starts(32).unwrap(), vec![0]);
    let overlapping = SnippetConfig { snippet_len: 32, stride: 16 };
    assert_eq!(overlapping.starts(80).unwrap(), vec![0, 16, 32, 48]);
    assert!(back_to_back.starts(31).unwrap_err().to_string().contains("shorter than one snippet"));
    assert!(SnippetConfig { snippet_len: 32, stride: 0 }.starts(64).is_err());
}

#[test]
fn cut_snippets_copies_the_right_frames_sequence_major() {
    let sequences =
        Array4::from_shape_fn((3, 2, 70, 4), |(n, c, t, v)| (n * 100_000 + c * 10_000 + t * 10 + v) as f32);
    let config = SnippetConfig { snippet_len: 8, stride: 20 };
    let snippets = cut_snippets(sequences.view(), &config, None).unwrap();
    // Starts 0, 20, 40, 60: M = 4.
    assert_eq!(snippets.shape(), &[12, 2, 8, 4]);
    for n in 0..3 {
        for m in 0..4 {
            let expected = sequences.slice(s![n, .., 20 * m..20 * m + 8, ..]);
            assert_eq!(snippets.index_axis(Axis(0), n * 4 + m), expected);
        }
    }
    let first = cut_snippets(sequences.view(), &config, Some(1)).unwrap();
    assert_eq!(first.shape(), &[3, 2, 8, 4]);
    assert_eq!(first.index_axis(Axis(0), 2), sequences.slice(s![2, .., 0..8, ..]));
}

#[test]
fn protocol_lists_parse() {
    assert_eq!(Protocol::parse_list("short,ensemble,time").unwrap(), Protocol::ALL.to_vec());
    assert_eq!(Protocol::parse_list("time, SHORT,time").unwrap(), vec![Protocol::Short, Protocol::Time]);
    assert_eq!(Protocol::parse_list("all").unwrap(), Protocol::ALL.to_vec());
    assert!(Protocol::parse_list("short,bogus").unwrap_err().to_string().contains("bogus"));
    assert!(Protocol::parse_list("").is_err());
}

/// Random features `(N, M, D)` and probabilities `(N, M, K)`.
fn random_groups(n: usize, m: usize, d: usize, k: usize, seed: u64) -> (Array3<f64>, Array3<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let features = Array3::from_shape_fn((n, m, d), |_| rng.random::<f64>() * 2.0 - 1.0);
    let mut probabilities = Array3::from_shape_fn((n, m, k), |_| rng.random::<f64>().powi(4));
    for mut row in probabilities.lanes_mut(Axis(2)) {
        let total = row.sum();
        row.mapv_inplace(|p| p / total);
    }
    (features, probabilities)
}

#[test]
fn protocols_are_the_means_of_equations_6_to_8() {
    let (n, m, d, k) = (12, 9, 3, 5);
    let (features, probabilities) = random_groups(n, m, d, k, 1);
    let real_features = Array2::from_shape_fn((40, d), |(i, j)| ((i * 7 + j * 3) as f64 * 0.61).sin());
    let real = FeatureStats::from_features(real_features.view()).unwrap();
    let group_fid = |f: ndarray::ArrayView2<'_, f64>| {
        frechet_distance(&FeatureStats::from_features(f).unwrap(), &real).unwrap()
    };
    let group_is = |p: ndarray::ArrayView2<'_, f64>| inception_score(p, 1).unwrap().mean;

    let short = score_protocol(Protocol::Short, features.view(), probabilities.view(), &real, 1).unwrap();
    let fid_s = group_fid(features.index_axis(Axis(1), 0));
    assert!((short.fid - fid_s).abs() < 1e-12);
    assert!((short.inception - group_is(probabilities.index_axis(Axis(1), 0))).abs() < 1e-12);
    assert_eq!((short.n_groups, short.group_size, short.fid_std), (1, n, 0.0));

    let ensemble =
        score_protocol(Protocol::Ensemble, features.view(), probabilities.view(), &real, 1).unwrap();
    let fid_e: f64 = (0..m).map(|mi| group_fid(features.index_axis(Axis(1), mi))).sum::<f64>() / m as f64;
    let is_e: f64 = (0..m).map(|mi| group_is(probabilities.index_axis(Axis(1), mi))).sum::<f64>() / m as f64;
    assert!((ensemble.fid - fid_e).abs() < 1e-12 && (ensemble.inception - is_e).abs() < 1e-12);
    assert_eq!((ensemble.n_groups, ensemble.group_size), (m, n));
    assert!(ensemble.fid_std > 0.0);

    let time = score_protocol(Protocol::Time, features.view(), probabilities.view(), &real, 1).unwrap();
    let fid_t: f64 = (0..n).map(|ni| group_fid(features.index_axis(Axis(0), ni))).sum::<f64>() / n as f64;
    let is_t: f64 = (0..n).map(|ni| group_is(probabilities.index_axis(Axis(0), ni))).sum::<f64>() / n as f64;
    assert!((time.fid - fid_t).abs() < 1e-12 && (time.inception - is_t).abs() < 1e-12);
    assert_eq!((time.n_groups, time.group_size), (n, m));
}

#[test]
fn protocol_errors_name_the_mismatch() {
    let (features, probabilities) = random_groups(4, 3, 2, 3, 2);
    let real = FeatureStats::from_features(Array2::from_shape_fn((5, 3), |(i, j)| (i + j * j) as f64).view())
        .unwrap();
    let err = score_protocol(Protocol::Short, features.view(), probabilities.view(), &real, 1).unwrap_err();
    assert!(matches!(err, MetricsError::DimensionMismatch { expected: 3, got: 2, .. }), "{err}");
    // One sequence: a covariance across sequences is impossible.
    let real2 =
        FeatureStats::from_features(Array2::from_shape_fn((5, 2), |(i, j)| (i * j + i) as f64).view())
            .unwrap();
    let one = features.slice(s![0..1, .., ..]);
    let err = score_protocol(Protocol::Ensemble, one, probabilities.slice(s![0..1, .., ..]), &real2, 1)
        .unwrap_err();
    assert!(matches!(err, MetricsError::TooFewSamples { needed: 2, got: 1, .. }), "{err}");
}

#[test]
fn stats_cache_round_trips_and_is_keyed() {
    let dir = std::env::temp_dir().join(format!("csgn-metrics-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let features = Array2::from_shape_fn((30, 4), |(i, j)| ((i * 3 + j) as f64 * 0.77).cos());
    let stats = FeatureStats::from_features(features.view()).unwrap();
    let mut computed = 0;
    let (first, from_cache) = cached_real_stats(&dir, "synth/val", "abc123", || {
        computed += 1;
        Ok(stats.clone())
    })
    .unwrap();
    assert!(!from_cache && first == stats);
    let (second, from_cache) = cached_real_stats(&dir, "synth/val", "abc123", || unreachable!()).unwrap();
    assert!(from_cache);
    assert_eq!(second, stats, "bit-exact round trip");
    // Another classifier: another file, computed again.
    let (_, from_cache) = cached_real_stats(&dir, "synth/val", "def456", || {
        computed += 1;
        Ok(stats.clone())
    })
    .unwrap();
    assert!(!from_cache);
    assert_eq!(computed, 2);
    // A file read with the wrong key is reported as absent, a corrupt file as a format error.
    let path = cache_path(&dir, "synth/val", "abc123");
    assert!(read_stats(&path, "synth/train", "abc123").unwrap().is_none());
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let err = read_stats(&path, "synth/val", "abc123").unwrap_err();
    assert!(
        matches!(err, MetricsError::Format { .. }) && err.to_string().contains("real-synth_val"),
        "{err}"
    );
    write_stats(&path, "synth/val", "abc123", &stats).unwrap();
    assert_eq!(read_stats(&path, "synth/val", "abc123").unwrap().unwrap(), stats);
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn evaluate_reports_markdown_and_json_and_rejects_mismatched_shapes() {
    let model = RandomProjection::new(3, 16, 5, 6, 4, 9);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let real_snippets = Array4::from_shape_fn((60, 3, 16, 5), |_| rng.random::<f32>());
    let real = real_stats(&model, real_snippets.view(), 32).unwrap();
    let samples = Array4::from_shape_fn((10, 3, 50, 5), |_| rng.random::<f32>());
    let config = EvalConfig {
        snippets: SnippetConfig { snippet_len: 16, stride: 16 },
        batch_size: 7,
        ..EvalConfig::default()
    };
    let report = evaluate(&model, &real, samples.view(), &config).unwrap();
    assert_eq!((report.n_sequences, report.n_snippets, report.real_samples), (10, 3, 60));
    assert_eq!(report.scores.len(), 3);
    let markdown = report.to_markdown("noise");
    assert!(markdown.starts_with("| Method | FID Short | FID Ensemble | FID Time | IS Short"));
    assert!(markdown.contains("| noise |"));
    let json = report.to_json();
    let back: csgn_metrics::Report = serde_json::from_str(&json).unwrap();
    // serde_json's default float parser can be 1 ulp off, so compare with a tolerance.
    assert_eq!(
        (back.n_sequences, back.n_snippets, &back.classifier),
        (report.n_sequences, report.n_snippets, &report.classifier)
    );
    for (a, b) in back.scores.iter().zip(&report.scores) {
        assert_eq!((a.protocol, a.n_groups, a.group_size), (b.protocol, b.n_groups, b.group_size));
        for (x, y) in [
            (a.fid, b.fid),
            (a.fid_std, b.fid_std),
            (a.inception, b.inception),
            (a.inception_std, b.inception_std),
        ] {
            assert!((x - y).abs() <= 1e-14 * y.abs().max(1.0));
        }
    }
    assert!(json.contains("\"protocol\": \"ensemble\""));

    // Batch size does not change the result.
    let other =
        evaluate(&model, &real, samples.view(), &EvalConfig { batch_size: 256, ..config.clone() }).unwrap();
    for (a, b) in report.scores.iter().zip(&other.scores) {
        assert!((a.fid - b.fid).abs() < 1e-4 * a.fid.max(1.0));
    }
    // Short only.
    let short = evaluate(
        &model,
        &real,
        samples.view(),
        &EvalConfig { protocols: vec![Protocol::Short], ..config.clone() },
    )
    .unwrap();
    assert!((short.scores[0].fid - report.scores[0].fid).abs() < 1e-4 * report.scores[0].fid.max(1.0));
    assert!(short.to_markdown("x").contains("| — |"));

    let wrong_joints = Array4::<f32>::zeros((10, 3, 50, 6));
    let err = evaluate(&model, &real, wrong_joints.view(), &config).unwrap_err();
    assert!(err.to_string().contains("joints") && err.to_string().contains("expected 5, got 6"), "{err}");
    let wrong_len = EvalConfig { snippets: SnippetConfig { snippet_len: 32, stride: 32 }, ..config.clone() };
    assert!(
        evaluate(&model, &real, samples.view(), &wrong_len)
            .unwrap_err()
            .to_string()
            .contains("snippet length")
    );
    let mut with_nan = samples.clone();
    with_nan[[3, 1, 2, 0]] = f32::NAN;
    assert!(matches!(evaluate(&model, &real, with_nan.view(), &config), Err(MetricsError::NonFinite { .. })));
}

#[test]
fn second_halves_keep_the_classifier_split_of_long_sequences() {
    let a = Array3::from_shape_fn((3, 70, 4), |(c, t, v)| (c * 1000 + t * 10 + v) as f32);
    let b = Array3::from_shape_fn((3, 41, 4), |(c, t, v)| -((c * 1000 + t * 10 + v) as f32));
    let data =
        csgn_metrics::ClipDataset::second_halves("long", &[a.view(), b.view()], vec![1, 0], 2).unwrap();
    assert_eq!(data.clips[0], a.slice(s![.., 35.., ..]));
    assert_eq!(data.clips[1], b.slice(s![.., 20.., ..]));
    assert_eq!(data.labels, vec![1, 0]);
    let err = csgn_metrics::ClipDataset::second_halves("long", &[a.view()], vec![2], 2).unwrap_err();
    assert!(err.to_string().contains("label 2"), "{err}");
}
