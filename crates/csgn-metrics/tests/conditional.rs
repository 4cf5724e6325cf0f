//! The conditional metrics on fixed, hand-computed inputs: accuracy on a logits matrix, pair
//! distances on points with integer distances, multimodality on a known class structure, FID per
//! class, per-segment accuracy with a blend margin, transition smoothness, and the errors.

use csgn_metrics::BootstrapConfig;
use csgn_metrics::conditional::{
    DiversityConfig, Segment, back_to_back_groups, back_to_back_labels, boundaries_of,
    conditional_replicates, diversity, draw_pairs, fid_per_class, mean_pair_distance, multimodality,
    recognition_accuracy, segment_accuracy, transition_smoothness,
};
use csgn_metrics::{LabelledSnippets, SnippetConfig, SnippetFeatures, score_conditional};
use ndarray::{Array2, Array3, array};
use proptest::prelude::*;

/// Four points whose pairwise distances are all integers: d(0,1) = 5, d(0,2) = 10, d(0,3) = 8,
/// d(1,2) = 5, d(1,3) = 5, d(2,3) = 6.
fn integer_points() -> Array2<f64> {
    array![[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [0.0, 8.0]]
}

const DISTANCES: [[f64; 4]; 4] =
    [[0.0, 5.0, 10.0, 8.0], [5.0, 0.0, 5.0, 5.0], [10.0, 5.0, 0.0, 6.0], [8.0, 5.0, 6.0, 0.0]];

fn mean_of_table(pairs: &[(usize, usize)]) -> f64 {
    pairs.iter().map(|&(a, b)| DISTANCES[a][b]).sum::<f64>() / pairs.len() as f64
}

#[test]
fn top1_and_top5_follow_the_rank_of_the_intended_label() {
    // Seven classes. Row 0: the label scores highest. Row 1: two classes above it (top-5 only).
    // Row 2: five classes above it (neither). Row 3: tied with the highest (counts as top-1).
    let logits = array![
        [4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0],
        [1.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0],
    ];
    let accuracy = recognition_accuracy(logits.view(), &[0, 2, 5, 2]).unwrap();
    assert_eq!((accuracy.top1, accuracy.top5, accuracy.n_clips), (0.5, 0.75, 4));
    // Probabilities with the same order give the same accuracy.
    let probabilities = logits.mapv(f64::exp);
    assert_eq!(recognition_accuracy(probabilities.view(), &[0, 2, 5, 2]).unwrap(), accuracy);
}

#[test]
fn mean_pair_distance_is_the_mean_of_the_hand_computed_distances() {
    let points = integer_points();
    let pairs = [(0, 1), (0, 2), (2, 3), (3, 3)];
    assert_eq!(mean_pair_distance(points.view(), &pairs).unwrap(), 21.0 / 4.0);
    let err = mean_pair_distance(points.view(), &[(0, 4)]).unwrap_err().to_string();
    assert!(err.contains("pair (0, 4) is outside the 4 feature rows"), "{err}");
}

#[test]
fn diversity_averages_the_drawn_pairs_and_states_their_count() {
    let points = integer_points();
    let config = DiversityConfig { pairs: 3, per_class_pairs: 2, seed: 9 };
    let pairs = draw_pairs(4, 3, 9, 0);
    assert_eq!(pairs.len(), 3);
    // Each index set is drawn without replacement.
    for side in [pairs.iter().map(|p| p.0).collect::<Vec<_>>(), pairs.iter().map(|p| p.1).collect()] {
        let mut sorted = side.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 3, "{side:?}");
    }
    let result = diversity(points.view(), &config).unwrap();
    assert_eq!(result.value, mean_of_table(&pairs));
    assert_eq!((result.pairs, result.requested_pairs, result.n_samples), (3, 3, 4));
    // Asking for more pairs than samples uses one pair per sample and says so.
    let all = diversity(points.view(), &DiversityConfig::default()).unwrap();
    assert_eq!((all.pairs, all.requested_pairs), (4, 200));
    assert_eq!(all.value, mean_of_table(&draw_pairs(4, 200, 0, 0)));
    // The draw is a function of the seed.
    assert_eq!(draw_pairs(50, 20, 3, 1), draw_pairs(50, 20, 3, 1));
    assert_ne!(draw_pairs(50, 20, 3, 1), draw_pairs(50, 20, 4, 1));
}

#[test]
fn multimodality_measures_within_class_spread_and_skips_singletons() {
    // Class 0: three equal vectors (no spread). Class 1: three points on a line, 5 apart.
    // Class 2: one sample, skipped. The rows of the classes are interleaved.
    let features = array![[1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [3.0, 4.0], [9.0, 9.0], [6.0, 8.0], [1.0, 1.0]];
    let labels = [0, 1, 0, 1, 2, 1, 0];
    let config = DiversityConfig { pairs: 200, per_class_pairs: 20, seed: 5 };
    let result = multimodality(features.view(), &labels, 3, &config).unwrap();
    let class_one_points = integer_points();
    let class_one = mean_pair_distance(class_one_points.view(), &draw_pairs(3, 20, 5, 2)).unwrap();
    assert_eq!(result.classes.len(), 2);
    assert_eq!((result.classes[0].class, result.classes[0].value, result.classes[0].pairs), (0, 0.0, 3));
    assert_eq!(
        (result.classes[1].class, result.classes[1].value, result.classes[1].pairs),
        (1, class_one, 3)
    );
    assert_eq!(result.value, Some(class_one / 2.0));
    assert_eq!(result.skipped_classes, vec![2]);
    assert_eq!(result.requested_pairs, 20);
}

#[test]
fn tight_far_apart_classes_have_no_multimodality_but_diversity() {
    // Ten copies of each of two vectors 100 apart: all spread is between the classes.
    let features =
        Array2::from_shape_fn((20, 2), |(i, _)| if i % 2 == 0 { 0.0 } else { 100.0 / 2f64.sqrt() });
    let labels: Vec<usize> = (0..20).map(|i| i % 2).collect();
    let config = DiversityConfig::default();
    let within = multimodality(features.view(), &labels, 2, &config).unwrap();
    assert_eq!(within.value, Some(0.0));
    let across = diversity(features.view(), &config).unwrap();
    // Every pair is 0 or 100 apart; with this seed some pairs cross the classes.
    assert!(across.value > 10.0 && across.value < 90.0, "{across:?}");
    let steps = across.value * across.pairs as f64 / 100.0;
    assert!((steps - steps.round()).abs() < 1e-9, "{across:?}");
}

proptest! {
    #[test]
    fn diversity_is_never_negative(values in proptest::collection::vec(-1e3f64..1e3, 6..60), seed in 0u64..1000) {
        let features = Array2::from_shape_vec((values.len() / 3, 3), values[..values.len() / 3 * 3].to_vec()).unwrap();
        let result = diversity(features.view(), &DiversityConfig { seed, ..DiversityConfig::default() }).unwrap();
        prop_assert!(result.value >= 0.0);
    }

    #[test]
    fn diversity_of_equal_features_is_zero(value in -1e3f64..1e3, n in 2usize..40, seed in 0u64..1000) {
        let features = Array2::from_elem((n, 4), value);
        let result = diversity(features.view(), &DiversityConfig { seed, ..DiversityConfig::default() }).unwrap();
        prop_assert_eq!(result.value, 0.0);
        prop_assert_eq!(result.pairs, n.min(200));
    }
}

#[test]
fn fid_per_class_compares_each_class_with_its_real_counterpart() {
    // Class 0: the generated features are the real ones moved by (3, 4): FID = 9 + 16 = 25.
    // Class 1: equal sets, FID 0. Class 2: one generated sample, skipped.
    let real = array![[0.0, 0.0], [2.0, 2.0], [1.0, 5.0], [4.0, 1.0], [7.0, 7.0]];
    let real_labels = [0, 0, 1, 1, 2];
    let generated = array![[3.0, 4.0], [1.0, 5.0], [5.0, 6.0], [4.0, 1.0], [7.0, 7.0]];
    let generated_labels = [0, 1, 0, 1, 2];
    let result = fid_per_class(generated.view(), &generated_labels, real.view(), &real_labels, 3, 2).unwrap();
    assert_eq!(result.classes.len(), 2);
    assert!((result.classes[0].fid - 25.0).abs() < 1e-6, "{result:?}");
    assert!(result.classes[1].fid.abs() < 1e-6, "{result:?}");
    assert_eq!((result.classes[0].generated, result.classes[0].real), (2, 2));
    assert_eq!(result.skipped.len(), 1);
    assert_eq!((result.skipped[0].class, result.skipped[0].generated, result.skipped[0].real), (2, 1, 1));
    assert!((result.mean.unwrap() - 12.5).abs() < 1e-6);
    let err =
        fid_per_class(generated.view(), &generated_labels, real.view(), &real_labels, 3, 1).unwrap_err();
    assert!(err.to_string().contains("min_samples"), "{err}");
}

/// Three segments of 40 frames, snippets of 16 frames every 8 (starts 0, 8, ..., 104).
fn script() -> (Vec<Segment>, SnippetConfig, Vec<usize>) {
    let segments = vec![
        Segment { label: 0, start: 0, end: 40 },
        Segment { label: 1, start: 40, end: 80 },
        Segment { label: 2, start: 80, end: 120 },
    ];
    let snippets = SnippetConfig { snippet_len: 16, stride: 8 };
    // Snippets 0-2 lie in segment 0 (two of three right), 3-5 straddle the first boundary, 6-7 lie
    // in segment 1 (one of two right), 8-10 straddle the second, 11-13 lie in segment 2 (all right).
    let predicted = vec![0, 0, 2, 2, 2, 2, 1, 0, 0, 0, 0, 2, 2, 2];
    (segments, snippets, predicted)
}

#[test]
fn segment_accuracy_votes_with_the_snippets_inside_each_segment() {
    let (segments, snippets, predicted) = script();
    let with_margin = segment_accuracy(&predicted, &snippets, &segments, 8, 3).unwrap();
    let counts: Vec<(usize, usize, Option<bool>)> =
        with_margin.segments.iter().map(|r| (r.snippets, r.votes, r.correct)).collect();
    assert_eq!(counts, vec![(3, 2, Some(true)), (2, 1, Some(false)), (3, 3, Some(true))]);
    assert_eq!((with_margin.correct, with_margin.scored), (2, 3));
    assert_eq!(with_margin.fraction, Some(2.0 / 3.0));
    // Without the margin the straddling snippets vote too and spoil the first segment.
    let no_margin = segment_accuracy(&predicted, &snippets, &segments, 0, 3).unwrap();
    let counts: Vec<(usize, usize, Option<bool>)> =
        no_margin.segments.iter().map(|r| (r.snippets, r.votes, r.correct)).collect();
    assert_eq!(counts, vec![(4, 2, Some(false)), (4, 1, Some(false)), (4, 3, Some(true))]);
    assert_eq!(no_margin.fraction, Some(1.0 / 3.0));
    // A margin that leaves no snippet inside the middle segment: reported, not scored.
    let wide = segment_accuracy(&predicted, &snippets, &segments, 16, 3).unwrap();
    assert_eq!(wide.segments[1].correct, None);
    assert_eq!(wide.scored, 2);
    assert_eq!(boundaries_of(&segments), vec![40, 80]);
}

#[test]
fn segment_accuracy_rejects_bad_scripts_and_predictions() {
    let (segments, snippets, predicted) = script();
    let overlapping = [segments[0], Segment { label: 1, start: 30, end: 60 }];
    let err = segment_accuracy(&predicted, &snippets, &overlapping, 0, 3).unwrap_err().to_string();
    assert!(err.contains("segment 1 starts at frame 30, before segment 0 ends at 40"), "{err}");
    let err = segment_accuracy(&predicted, &snippets, &segments, 0, 2).unwrap_err().to_string();
    assert!(err.contains("segment 2 has label 2, but there are 2 classes"), "{err}");
    let err = segment_accuracy(&[0, 7], &snippets, &segments, 0, 3).unwrap_err().to_string();
    assert!(err.contains("snippet 1 is predicted as class 7"), "{err}");
}

/// Smooth real motion: three channels of sinusoids over 40 frames and 5 joints, per clip.
fn smooth_clips() -> Vec<Array3<f32>> {
    (0..3)
        .map(|k| {
            Array3::from_shape_fn((3, 40, 5), |(c, t, v)| {
                ((t as f32 * 0.15) + (k * 7 + c * 3 + v) as f32 * 0.4).sin()
            })
        })
        .collect()
}

#[test]
fn smoothness_of_the_real_data_against_itself_is_exactly_one() {
    let clips = smooth_clips();
    let views: Vec<_> = clips.iter().map(|c| c.view()).collect();
    // A window wider than the clips covers every frame once: the same terms in the same order.
    let boundaries = vec![vec![20]; 3];
    let result = transition_smoothness(&views, &boundaries, &views, 40).unwrap();
    assert_eq!(result.ratio, 1.0);
    assert_eq!((result.boundary_terms, result.reference_terms), (3 * 38 * 5, 3 * 38 * 5));
    // A jitter of +-0.01 per frame makes the same clips jerk at the boundaries.
    let jittered: Vec<Array3<f32>> = clips
        .iter()
        .map(|c| {
            let mut j = c.clone();
            j.indexed_iter_mut().for_each(|((_, t, _), x)| *x += if t % 2 == 0 { 0.01 } else { -0.01 });
            j
        })
        .collect();
    let jittered_views: Vec<_> = jittered.iter().map(|c| c.view()).collect();
    let result = transition_smoothness(&jittered_views, &boundaries, &views, 3).unwrap();
    assert!(result.ratio > 1.5, "{result:?}");
    assert_eq!(result.boundary_terms, 3 * 7 * 5);
}

#[test]
fn smoothness_matches_a_hand_computed_window() {
    // One channel, one joint: x = 0, 0, 0, 1, 0. Accelerations at frames 1, 2, 3: 0, 1, 2.
    let sequence = Array3::from_shape_vec((1, 5, 1), vec![0.0f32, 0.0, 0.0, 1.0, 0.0]).unwrap();
    let views = [sequence.view()];
    let at_boundary = transition_smoothness(&views, &[vec![3]], &views, 0).unwrap();
    assert_eq!((at_boundary.boundary_acceleration, at_boundary.reference_acceleration), (2.0, 1.0));
    let wider = transition_smoothness(&views, &[vec![3]], &views, 1).unwrap();
    assert_eq!((wider.boundary_acceleration, wider.ratio, wider.boundary_terms), (1.5, 1.5, 2));
    let err = transition_smoothness(&views, &[vec![0]], &views, 1).unwrap_err().to_string();
    assert!(err.contains("boundary 0 of sequence 0 is not within frames 1..5"), "{err}");
    let err = transition_smoothness(&views, &[], &views, 1).unwrap_err().to_string();
    assert!(err.contains("0 boundary lists for 1 sequences"), "{err}");
}

#[test]
fn bad_labels_and_features_are_named() {
    let points = integer_points();
    let config = DiversityConfig::default();
    let err = multimodality(points.view(), &[0, 1, 0], 2, &config).unwrap_err().to_string();
    assert!(err.contains("labels: 3 labels for 4 samples"), "{err}");
    let err = multimodality(points.view(), &[0, 1, 0, 2], 2, &config).unwrap_err().to_string();
    assert!(err.contains("sample 3 has label 2, but there are 2 classes"), "{err}");
    let err = recognition_accuracy(array![[0.1, 0.9]].view(), &[2]).unwrap_err().to_string();
    assert!(err.contains("sample 0 has label 2"), "{err}");
    let mut with_nan = points.clone();
    with_nan[[2, 1]] = f64::NAN;
    let err = diversity(with_nan.view(), &config).unwrap_err().to_string();
    assert!(err.contains("features holds a non-finite value at index 5"), "{err}");
    let err = diversity(points.view(), &DiversityConfig { pairs: 0, ..config }).unwrap_err().to_string();
    assert!(err.contains("must be at least 1"), "{err}");
    let err = diversity(points.slice(ndarray::s![..1, ..]), &config).unwrap_err().to_string();
    assert!(err.contains("needs at least 2 samples, got 1"), "{err}");
}

#[test]
fn back_to_back_labels_follow_the_snippets_of_each_clip() {
    // Clips of 70, 20 and 32 frames give 2, 0 and 1 snippets of 32 frames.
    assert_eq!(back_to_back_labels(&[70, 20, 32], &[4, 1, 2], 32).unwrap(), vec![4, 4, 2]);
    assert!(
        back_to_back_labels(&[70], &[1, 2], 32).unwrap_err().to_string().contains("2 labels for 1 clips")
    );
}

#[test]
fn score_conditional_labels_every_snippet_and_renders_a_table() {
    // Two sequences of two snippets with 2-dimensional features over three classes.
    let features =
        Array3::from_shape_vec((2, 2, 2), vec![0.0f32, 0.0, 3.0, 4.0, 10.0, 10.0, 13.0, 14.0]).unwrap();
    let probabilities = Array3::from_shape_vec(
        (2, 2, 3),
        vec![0.8f32, 0.1, 0.1, 0.1, 0.8, 0.1, 0.1, 0.8, 0.1, 0.1, 0.8, 0.1],
    )
    .unwrap();
    let snippets = SnippetFeatures { features, probabilities, n_snippets: 2, classifier: "test".into() };
    let real = LabelledSnippets {
        features: array![[0.0, 1.0], [3.0, 4.0], [11.0, 10.0], [12.0, 14.0]],
        probabilities: array![[0.9, 0.05, 0.05], [0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.1, 0.8, 0.1]],
        labels: vec![0, 0, 1, 1],
    };
    let names = vec!["wave".to_string(), "squat".to_string(), "jump".to_string()];
    let config = DiversityConfig::default();
    let report = score_conditional(&snippets, &[0, 1], Some(&real), names, &config).unwrap();
    // Snippet 1 of sequence 0 is recognised as class 1: three of four right.
    assert_eq!(report.generated.accuracy.top1, 0.75);
    assert_eq!(report.real.as_ref().unwrap().accuracy.top1, 1.0);
    assert_eq!(report.generated.diversity.pairs, 4);
    let per_class = report.generated.fid_per_class.as_ref().unwrap();
    assert_eq!(per_class.classes.len(), 2);
    assert_eq!(per_class.skipped[0].class, 2);
    let markdown = report.to_markdown("csgn");
    assert!(markdown.contains("| csgn | 75.0% | 100.0% |"), "{markdown}");
    assert!(markdown.contains("| real (held-out) | 100.0% | 100.0% |"), "{markdown}");
    assert!(markdown.contains("| wave | "), "{markdown}");
    assert!(markdown.contains("jump (0 generated, 0 real)"), "{markdown}");
    assert!(markdown.contains("(2 × 2 classes)"), "{markdown}");
    let err = score_conditional(&snippets, &[0], None, Vec::new(), &config).unwrap_err().to_string();
    assert!(err.contains("labels: 1 labels for 2 sequences"), "{err}");
}

#[test]
fn bootstrap_replicates_resample_whole_sequences_and_never_pair_a_copy_with_itself() {
    // Four sequences of two snippets each; sequence g's snippets are both classified as class g % 2,
    // and sequences 0 and 1 are labelled correctly, 2 and 3 wrongly: top-1 of a resample is the share
    // of drawn sequences among 0 and 1, a multiple of 1/4.
    let features = integer_points();
    let rows = Array2::from_shape_fn((8, 2), |(r, d)| features[[r / 2, d]]);
    let scores = Array2::from_shape_fn((8, 2), |(r, k)| if k == (r / 2) % 2 { 0.9 } else { 0.1 });
    let labels = [0, 0, 1, 1, 1, 1, 0, 0];
    let groups = back_to_back_groups(&[64, 64, 64, 64], 32).unwrap();
    assert_eq!(groups, vec![0, 0, 1, 1, 2, 2, 3, 3]);
    let config = DiversityConfig { pairs: 200, per_class_pairs: 20, seed: 3 };
    let boot = BootstrapConfig { resamples: 300, level: 0.95, seed: 9 };
    let out = conditional_replicates(rows.view(), scores.view(), &labels, &groups, &config, &boot).unwrap();
    assert_eq!(out.top1.len(), 300);
    for &top1 in &out.top1 {
        assert!(
            (top1 * 4.0 - (top1 * 4.0).round()).abs() < 1e-12,
            "{top1} is not a share of whole sequences"
        );
    }
    let mean_top1 = out.top1.iter().sum::<f64>() / 300.0;
    assert!((mean_top1 - 0.5).abs() < 0.05, "the resamples centre on the point value: {mean_top1}");
    assert!(out.top5.iter().all(|&t| t == 1.0), "two classes: always in the top 5");
    // Snippets of one sequence are copies of one point: the distances between distinct rows are the
    // hand table's (0 between a sequence's own two snippets), so every diversity lies in [0, 10].
    assert!(out.diversity.iter().all(|&d| (0.0..=10.0).contains(&d)), "{:?}", out.diversity);
    // Without the copies rule a resample of one sequence drawn four times would score 0; with it, the
    // pairs left are those of distinct rows. Multimodality is NaN only when no class has two rows.
    assert!(out.multimodality.iter().all(|m| m.is_nan() || (0.0..=10.0).contains(m)));
    let same = conditional_replicates(rows.view(), scores.view(), &labels, &groups, &config, &boot).unwrap();
    assert_eq!(format!("{out:?}"), format!("{same:?}"), "a pure function of the seeds (NaN included)");
    let bad = conditional_replicates(rows.view(), scores.view(), &labels, &groups[..7], &config, &boot);
    assert!(bad.unwrap_err().to_string().contains("group indices"));
}
