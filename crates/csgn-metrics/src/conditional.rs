//! The metrics of action-conditioned motion generation, computed from a recognition model's outputs:
//! recognition accuracy, diversity and multimodality (Guo et al., "Action2Motion", ACM MM 2020,
//! section 5; also Petrovich et al., "ACTOR", ICCV 2021), FID per class, and for scripted sequences
//! (one action after another) per-segment accuracy and the transition smoothness.
//!
//! Every function is pure: features and class scores in, numbers out. Rows are samples; a label is a
//! class index below the number of classes `K` (the columns of the class scores).
//!
//! - [`recognition_accuracy`]: top-1 and top-5 of class scores against the intended labels.
//! - [`diversity`] and [`multimodality`]: mean feature distances of random pairs across all samples
//!   and within each class, with the pair counts actually used ([`DiversityConfig`], [`draw_pairs`]).
//! - [`fid_per_class`]: the Fréchet distance of each class's generated features to its real ones.
//! - [`segment_accuracy`]: whether each segment of a script shows its action.
//! - [`transition_smoothness`]: joint acceleration at segment boundaries against the real data's.
//! - [`conditional_scores`]: accuracy, diversity, multimodality and FID per class in one record.
//!
//! ```
//! use csgn_metrics::conditional::{DiversityConfig, diversity, multimodality, recognition_accuracy};
//! use ndarray::array;
//!
//! // Two classes; the scores rank the intended class first for three of the four samples.
//! let scores = array![[0.9, 0.1], [0.2, 0.8], [0.6, 0.4], [0.7, 0.3]];
//! let labels = [0, 1, 1, 0];
//! let accuracy = recognition_accuracy(scores.view(), &labels)?;
//! assert_eq!((accuracy.top1, accuracy.top5), (0.75, 1.0));
//!
//! // Each class's features are equal, the classes are 5 apart: no multimodality, some diversity.
//! let features = array![[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [0.0, 0.0]];
//! let config = DiversityConfig::default();
//! let within = multimodality(features.view(), &labels, 2, &config)?;
//! assert_eq!(within.value, Some(0.0));
//! let across = diversity(features.view(), &config)?;
//! assert_eq!(across.pairs, 4); // fewer samples than the 200 requested pairs
//! assert!(across.value > 0.0 && across.value <= 5.0);
//! # Ok::<(), csgn_metrics::MetricsError>(())
//! ```

use ndarray::{Array2, ArrayView1, ArrayView2, ArrayView3, Axis};
use rand::seq::index::sample;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, first_non_finite};
use crate::protocol::SnippetConfig;
use crate::stats::{FeatureStats, frechet_distance};
use crate::train::{Accuracy, classes_ranked_above};

/// Checks that there is one label per row and that every label is below `n_classes`.
fn check_labels(op: &'static str, labels: &[usize], n_rows: usize, n_classes: usize) -> Result<()> {
    if labels.len() != n_rows {
        return Err(MetricsError::invalid(
            op,
            "labels",
            format!("{} labels for {n_rows} samples", labels.len()),
        ));
    }
    if let Some((row, label)) = labels.iter().enumerate().find(|&(_, &label)| label >= n_classes) {
        return Err(MetricsError::invalid(
            op,
            "labels",
            format!("sample {row} has label {label}, but there are {n_classes} classes"),
        ));
    }
    Ok(())
}

/// Checks that a matrix holds only finite values.
fn check_finite(op: &'static str, what: &'static str, values: ArrayView2<'_, f64>) -> Result<()> {
    match first_non_finite(values.iter()) {
        Some(index) => Err(MetricsError::NonFinite { op, what, index }),
        None => Ok(()),
    }
}

/// Recognition accuracy of labelled samples: the fraction whose intended label scores highest
/// (top-1) and among the five highest (top-5) in `scores` (`(N, K)` class probabilities or logits;
/// either gives the same ranks). A label tied with other classes counts as ranked above them, as in
/// [`crate::train::accuracy`], which ranks by the same rule. Action2Motion's "accuracy" (section 5)
/// is the top-1 figure.
///
/// Errors: no samples, a label count other than `N`, a label not below `K`, or non-finite scores.
pub fn recognition_accuracy(scores: ArrayView2<'_, f64>, labels: &[usize]) -> Result<Accuracy> {
    const OP: &str = "recognition_accuracy";
    let (n_samples, n_classes) = scores.dim();
    if n_samples == 0 {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    }
    check_labels(OP, labels, n_samples, n_classes)?;
    check_finite(OP, "scores", scores)?;
    let (mut top1, mut top5) = (0usize, 0usize);
    for (row, &label) in scores.rows().into_iter().zip(labels) {
        let above = classes_ranked_above(row, label);
        top1 += usize::from(above == 0);
        top5 += usize::from(above < 5);
    }
    let n = n_samples as f64;
    Ok(Accuracy { top1: top1 as f64 / n, top5: top5 as f64 / n, n_clips: n_samples })
}

/// How many random pairs [`diversity`] and [`multimodality`] draw, and from which seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiversityConfig {
    /// Pairs drawn from all samples, `S_d` (Action2Motion: 200).
    pub pairs: usize,
    /// Pairs drawn within each class, `S_l` (Action2Motion: 20).
    pub per_class_pairs: usize,
    /// The seed of every draw ([`draw_pairs`]).
    pub seed: u64,
}

impl Default for DiversityConfig {
    /// Action2Motion's counts: 200 pairs overall, 20 per class; seed 0.
    fn default() -> Self {
        DiversityConfig { pairs: 200, per_class_pairs: 20, seed: 0 }
    }
}

impl DiversityConfig {
    /// Checks that both pair counts are at least 1.
    pub fn validate(&self) -> Result<()> {
        if self.pairs == 0 || self.per_class_pairs == 0 {
            return Err(MetricsError::invalid(
                "DiversityConfig::validate",
                "pairs and per_class_pairs",
                format!("must be at least 1, got {} and {}", self.pairs, self.per_class_pairs),
            ));
        }
        Ok(())
    }
}

/// The random pairs of [`diversity`] (stream 0) and [`multimodality`] (stream `c + 1` for class `c`):
/// two index sets of `min(pairs, n)` indices below `n`, each drawn uniformly *without* replacement
/// and independently of the other (Floyd's or a shuffle, as `rand::seq::index::sample` chooses), from
/// a ChaCha8 stream of `seed`; pair `i` is the `i`-th index of each set. The two sets are independent,
/// so a pair may repeat an index (distance 0), and each pair is uniform over all `n^2` index pairs,
/// exactly as with the independent draws with replacement (`np.random.randint`) of the Action2Motion
/// code that ACTOR evaluates with: the expected value is the same, and no index is used twice within
/// one set.
pub fn draw_pairs(n: usize, pairs: usize, seed: u64, stream: u64) -> Vec<(usize, usize)> {
    let count = pairs.min(n);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    let first = sample(&mut rng, n, count).into_vec();
    let second = sample(&mut rng, n, count).into_vec();
    first.into_iter().zip(second).collect()
}

/// The Euclidean distance `||a - b||_2`.
fn distance(a: ArrayView1<'_, f64>, b: ArrayView1<'_, f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// The mean distance `(1/S) sum_i ||v_{a_i} - v_{b_i}||_2` of the rows of `features` over the index
/// pairs `(a_i, b_i)`: the core of [`diversity`] and [`multimodality`].
///
/// Errors: no pairs, an index outside the rows, or non-finite features.
pub fn mean_pair_distance(features: ArrayView2<'_, f64>, pairs: &[(usize, usize)]) -> Result<f64> {
    const OP: &str = "mean_pair_distance";
    if pairs.is_empty() {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    }
    let n_rows = features.nrows();
    if let Some(&(a, b)) = pairs.iter().find(|&&(a, b)| a.max(b) >= n_rows) {
        return Err(MetricsError::invalid(
            OP,
            "pairs",
            format!("pair ({a}, {b}) is outside the {n_rows} feature rows"),
        ));
    }
    check_finite(OP, "features", features)?;
    let total: f64 = pairs.iter().map(|&(a, b)| distance(features.row(a), features.row(b))).sum();
    Ok(total / pairs.len() as f64)
}

/// Diversity of a feature set and the pairs it was measured on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Diversity {
    /// `(1/S_d) sum_i ||v_i - v'_i||_2`.
    pub value: f64,
    /// The pairs used, `S_d`: the requested count, or the sample count when that is smaller.
    pub pairs: usize,
    /// The pairs requested ([`DiversityConfig::pairs`]).
    pub requested_pairs: usize,
    /// The samples drawn from.
    pub n_samples: usize,
}

/// Diversity (Action2Motion, section 5): `(1/S_d) sum_{i=1..S_d} ||v_i - v'_i||_2`, where `v` and `v'`
/// are two random subsets of `S_d` feature vectors (rows of `features`) drawn from all samples as
/// [`draw_pairs`] describes (stream 0). `S_d` is [`DiversityConfig::pairs`], or the number of samples
/// when that is smaller (each subset is drawn without replacement); [`Diversity::pairs`] says which.
///
/// Errors: fewer than 2 samples, non-finite features, or an invalid configuration.
pub fn diversity(features: ArrayView2<'_, f64>, config: &DiversityConfig) -> Result<Diversity> {
    const OP: &str = "diversity";
    config.validate()?;
    let n_samples = features.nrows();
    if n_samples < 2 {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 2, got: n_samples });
    }
    check_finite(OP, "features", features)?;
    let pairs = draw_pairs(n_samples, config.pairs, config.seed, 0);
    let value = mean_pair_distance(features, &pairs)?;
    Ok(Diversity { value, pairs: pairs.len(), requested_pairs: config.pairs, n_samples })
}

/// The within-class distance of one class in [`Multimodality`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassMultimodality {
    /// The class.
    pub class: usize,
    /// `(1/S_l) sum_i ||v_{c,i} - v'_{c,i}||_2` of this class.
    pub value: f64,
    /// The pairs used, `S_l`: the requested count, or the class's sample count when that is smaller.
    pub pairs: usize,
    /// The class's samples.
    pub n_samples: usize,
}

/// Multimodality of a labelled feature set, per class and overall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Multimodality {
    /// The mean over the measured classes of their within-class distance; `None` when no class has
    /// 2 samples.
    pub value: Option<f64>,
    /// Every class with at least 2 samples, in class order.
    pub classes: Vec<ClassMultimodality>,
    /// The classes left out because they have fewer than 2 samples.
    pub skipped_classes: Vec<usize>,
    /// The pairs requested per class ([`DiversityConfig::per_class_pairs`]).
    pub requested_pairs: usize,
}

/// Multimodality (Action2Motion, section 5): `(1/(C S_l)) sum_c sum_{i=1..S_l} ||v_{c,i} - v'_{c,i}||_2`,
/// where `v_c` and `v'_c` are two random subsets of `S_l` feature vectors drawn within class `c` as
/// [`draw_pairs`] describes (stream `c + 1`, over the class's rows in order). `S_l` is
/// [`DiversityConfig::per_class_pairs`], or the class's sample count when that is smaller, so the
/// result is the mean over classes of each class's mean pair distance (the formula when every class
/// has `S_l` samples). Classes with fewer than 2 samples are skipped and listed; `C` counts the
/// others.
///
/// Errors: a label count other than the rows, a label not below `n_classes`, non-finite features, or
/// an invalid configuration.
pub fn multimodality(
    features: ArrayView2<'_, f64>,
    labels: &[usize],
    n_classes: usize,
    config: &DiversityConfig,
) -> Result<Multimodality> {
    const OP: &str = "multimodality";
    config.validate()?;
    check_labels(OP, labels, features.nrows(), n_classes)?;
    check_finite(OP, "features", features)?;
    let mut classes = Vec::new();
    let mut skipped_classes = Vec::new();
    for (class, rows) in rows_by_class(labels, n_classes).into_iter().enumerate() {
        if rows.len() < 2 {
            skipped_classes.push(class);
            continue;
        }
        let members = features.select(Axis(0), &rows);
        let pairs = draw_pairs(rows.len(), config.per_class_pairs, config.seed, class as u64 + 1);
        let value = mean_pair_distance(members.view(), &pairs)?;
        classes.push(ClassMultimodality { class, value, pairs: pairs.len(), n_samples: rows.len() });
    }
    let value =
        (!classes.is_empty()).then(|| classes.iter().map(|c| c.value).sum::<f64>() / classes.len() as f64);
    Ok(Multimodality { value, classes, skipped_classes, requested_pairs: config.per_class_pairs })
}

/// The rows of each class `0..n_classes`, in row order (labels already checked).
fn rows_by_class(labels: &[usize], n_classes: usize) -> Vec<Vec<usize>> {
    let mut rows = vec![Vec::new(); n_classes];
    for (row, &label) in labels.iter().enumerate() {
        rows[label].push(row);
    }
    rows
}

/// The FID of one class in [`PerClassFid`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassFid {
    /// The class.
    pub class: usize,
    /// The Fréchet distance of the class's generated features to its real features.
    pub fid: f64,
    /// Generated samples of the class.
    pub generated: usize,
    /// Real samples of the class.
    pub real: usize,
}

/// A class [`fid_per_class`] could not score, with its sample counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedClass {
    /// The class.
    pub class: usize,
    /// Generated samples of the class.
    pub generated: usize,
    /// Real samples of the class.
    pub real: usize,
}

/// FID per class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerClassFid {
    /// Every class with enough samples on both sides, in class order.
    pub classes: Vec<ClassFid>,
    /// The classes with fewer than `min_samples` generated or real samples.
    pub skipped: Vec<SkippedClass>,
    /// The mean FID over the scored classes; `None` when none was scored.
    pub mean: Option<f64>,
    /// The samples a class needs on each side.
    pub min_samples: usize,
}

/// FID per class: for every class `c`, the Fréchet distance
/// `||mu_g - mu_r||^2 + Tr(S_g + S_r - 2 (S_g S_r)^(1/2))` of the generated features labelled `c` to
/// the real features labelled `c` ([`FeatureStats`], [`frechet_distance`]; Heusel et al., NeurIPS
/// 2017; per class as in the conditional comparisons of ACTOR). A class with fewer than `min_samples`
/// (at least 2, what a covariance needs) on either side is skipped and listed in
/// [`PerClassFid::skipped`].
///
/// Errors: `min_samples < 2`, label counts other than the rows, a label not below `n_classes`,
/// feature dimensions that differ, or non-finite features.
pub fn fid_per_class(
    generated: ArrayView2<'_, f64>,
    generated_labels: &[usize],
    real: ArrayView2<'_, f64>,
    real_labels: &[usize],
    n_classes: usize,
    min_samples: usize,
) -> Result<PerClassFid> {
    const OP: &str = "fid_per_class";
    if min_samples < 2 {
        return Err(MetricsError::invalid(
            OP,
            "min_samples",
            format!("must be at least 2, got {min_samples}"),
        ));
    }
    if generated.ncols() != real.ncols() {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "feature dimension of generated vs real",
            expected: real.ncols(),
            got: generated.ncols(),
        });
    }
    check_labels(OP, generated_labels, generated.nrows(), n_classes)?;
    check_labels(OP, real_labels, real.nrows(), n_classes)?;
    check_finite(OP, "generated features", generated)?;
    check_finite(OP, "real features", real)?;
    let generated_rows = rows_by_class(generated_labels, n_classes);
    let real_rows = rows_by_class(real_labels, n_classes);
    let mut classes = Vec::new();
    let mut skipped = Vec::new();
    for (class, (g_rows, r_rows)) in generated_rows.iter().zip(&real_rows).enumerate() {
        let (n_generated, n_real) = (g_rows.len(), r_rows.len());
        if n_generated < min_samples || n_real < min_samples {
            skipped.push(SkippedClass { class, generated: n_generated, real: n_real });
            continue;
        }
        let g_stats = FeatureStats::from_features(generated.select(Axis(0), g_rows).view())?;
        let r_stats = FeatureStats::from_features(real.select(Axis(0), r_rows).view())?;
        let fid = frechet_distance(&g_stats, &r_stats)?;
        classes.push(ClassFid { class, fid, generated: n_generated, real: n_real });
    }
    let mean =
        (!classes.is_empty()).then(|| classes.iter().map(|c| c.fid).sum::<f64>() / classes.len() as f64);
    Ok(PerClassFid { classes, skipped, mean, min_samples })
}

/// Accuracy, diversity, multimodality and FID per class of one labelled set of samples: a row of the
/// conditional table (generated samples, or the real reference).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalScores {
    /// The samples (feature rows) scored.
    pub n_samples: usize,
    /// [`recognition_accuracy`] of the class scores.
    pub accuracy: Accuracy,
    /// [`diversity`] of the features.
    pub diversity: Diversity,
    /// [`multimodality`] of the features.
    pub multimodality: Multimodality,
    /// [`fid_per_class`] against the real reference (at least 2 samples per class); `None` for the
    /// reference itself.
    pub fid_per_class: Option<PerClassFid>,
}

/// The real reference of [`conditional_scores`]: features `(N_r, D)` and their labels.
#[derive(Debug, Clone, Copy)]
pub struct LabelledFeatures<'a> {
    /// Features, one row per sample.
    pub features: ArrayView2<'a, f64>,
    /// The label of every row.
    pub labels: &'a [usize],
}

/// [`recognition_accuracy`] of `scores` (`(N, K)`), [`diversity`] and [`multimodality`] of `features`
/// (`(N, D)`) for the intended `labels`, and [`fid_per_class`] (at least 2 samples per class) against
/// `reference` when it is given. `K` is the number of classes.
///
/// Errors: those of the four functions, and row counts of `scores` and `features` that differ.
pub fn conditional_scores(
    features: ArrayView2<'_, f64>,
    scores: ArrayView2<'_, f64>,
    labels: &[usize],
    reference: Option<LabelledFeatures<'_>>,
    config: &DiversityConfig,
) -> Result<ConditionalScores> {
    const OP: &str = "conditional_scores";
    if features.nrows() != scores.nrows() {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "rows of features vs class scores",
            expected: scores.nrows(),
            got: features.nrows(),
        });
    }
    let n_classes = scores.ncols();
    let accuracy = recognition_accuracy(scores, labels)?;
    let diversity = diversity(features, config)?;
    let multimodality = multimodality(features, labels, n_classes, config)?;
    let fid_per_class = reference
        .map(|real| fid_per_class(features, labels, real.features, real.labels, n_classes, 2))
        .transpose()?;
    Ok(ConditionalScores { n_samples: features.nrows(), accuracy, diversity, multimodality, fid_per_class })
}

/// One segment of a script: action `label` over frames `start..end` (end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    /// The intended class.
    pub label: usize,
    /// The first frame.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
}

/// How one segment fared in [`segment_accuracy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmentResult {
    /// The segment.
    pub segment: Segment,
    /// Snippets wholly inside the segment, blend margins excluded.
    pub snippets: usize,
    /// Of those, the snippets predicted as the segment's label.
    pub votes: usize,
    /// Whether more than half of those snippets predict the label; `None` when no snippet lies
    /// inside.
    pub correct: Option<bool>,
}

/// Per-segment accuracy of a scripted sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentAccuracy {
    /// Every segment, in script order.
    pub segments: Vec<SegmentResult>,
    /// Segments with at least one snippet inside.
    pub scored: usize,
    /// Segments judged correct.
    pub correct: usize,
    /// `correct / scored`; `None` when no segment was scored.
    pub fraction: Option<f64>,
    /// The blend margin used, in frames.
    pub blend_margin: usize,
}

/// Per-segment accuracy: does each segment of a script show its action? Snippet `i` covers frames
/// `i * stride .. i * stride + snippet_len` of `snippets` ([`SnippetConfig`]) and `predicted[i]` is
/// its predicted class. A snippet belongs to a segment when it lies wholly inside the segment after
/// `blend_margin` frames are removed at each edge the segment shares with a neighbour (a transition;
/// the start of the first and the end of the last segment keep their frames). A segment is correct
/// when a strict majority (more than half) of its snippets predict its label; a segment no snippet
/// fits in is reported but not scored.
///
/// Errors: a zero snippet length or stride, segments that are empty, out of order or overlapping, or
/// a label or prediction not below `n_classes`.
pub fn segment_accuracy(
    predicted: &[usize],
    snippets: &SnippetConfig,
    segments: &[Segment],
    blend_margin: usize,
    n_classes: usize,
) -> Result<SegmentAccuracy> {
    const OP: &str = "segment_accuracy";
    if snippets.snippet_len == 0 || snippets.stride == 0 {
        return Err(MetricsError::invalid(
            OP,
            "snippets",
            "the snippet length and stride must be at least 1",
        ));
    }
    check_segments(OP, segments, n_classes)?;
    if let Some((i, p)) = predicted.iter().enumerate().find(|&(_, &p)| p >= n_classes) {
        return Err(MetricsError::invalid(
            OP,
            "predicted",
            format!("snippet {i} is predicted as class {p}, but there are {n_classes} classes"),
        ));
    }
    let results: Vec<SegmentResult> = segments
        .iter()
        .enumerate()
        .map(|(idx, &segment)| {
            let shares_start = idx > 0 && segments[idx - 1].end == segment.start;
            let shares_end = segments.get(idx + 1).is_some_and(|next| next.start == segment.end);
            let first = segment.start + if shares_start { blend_margin } else { 0 };
            let last = segment.end.saturating_sub(if shares_end { blend_margin } else { 0 });
            let inside: Vec<usize> = predicted
                .iter()
                .enumerate()
                .filter(|(i, _)| {
                    let start = i * snippets.stride;
                    start >= first && start + snippets.snippet_len <= last
                })
                .map(|(_, &p)| p)
                .collect();
            let votes = inside.iter().filter(|&&p| p == segment.label).count();
            let correct = (!inside.is_empty()).then_some(2 * votes > inside.len());
            SegmentResult { segment, snippets: inside.len(), votes, correct }
        })
        .collect();
    let scored = results.iter().filter(|r| r.correct.is_some()).count();
    let correct = results.iter().filter(|r| r.correct == Some(true)).count();
    let fraction = (scored > 0).then(|| correct as f64 / scored as f64);
    Ok(SegmentAccuracy { segments: results, scored, correct, fraction, blend_margin })
}

/// Checks that segments are non-empty, in order, not overlapping, and labelled below `n_classes`.
fn check_segments(op: &'static str, segments: &[Segment], n_classes: usize) -> Result<()> {
    for (idx, segment) in segments.iter().enumerate() {
        if segment.start >= segment.end {
            return Err(MetricsError::invalid(
                op,
                "segments",
                format!("segment {idx} covers frames {}..{}, which is empty", segment.start, segment.end),
            ));
        }
        if segment.label >= n_classes {
            return Err(MetricsError::invalid(
                op,
                "segments",
                format!("segment {idx} has label {}, but there are {n_classes} classes", segment.label),
            ));
        }
        if idx > 0 && segments[idx - 1].end > segment.start {
            return Err(MetricsError::invalid(
                op,
                "segments",
                format!(
                    "segment {idx} starts at frame {}, before segment {} ends at {}",
                    segment.start,
                    idx - 1,
                    segments[idx - 1].end
                ),
            ));
        }
    }
    Ok(())
}

/// The frames at which `segments` change action: the start of every segment after the first.
pub fn boundaries_of(segments: &[Segment]) -> Vec<usize> {
    segments.iter().skip(1).map(|s| s.start).collect()
}

/// Joint acceleration at segment boundaries against the real data's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransitionSmoothness {
    /// The mean acceleration magnitude over the boundary windows of the generated sequences.
    pub boundary_acceleration: f64,
    /// The mean acceleration magnitude over every frame of the real sequences.
    pub reference_acceleration: f64,
    /// `boundary_acceleration / reference_acceleration`: 1 moves as the data does, above 1 jerks.
    pub ratio: f64,
    /// The (frame, joint) terms averaged at the boundaries.
    pub boundary_terms: usize,
    /// The (frame, joint) terms averaged over the real data.
    pub reference_terms: usize,
    /// The window half-width `k` in frames.
    pub half_window: usize,
}

/// The sum of the acceleration magnitudes `a_{t,v}` of `sequence` (`(C, T, V)`) over `frames` (each
/// in `1..T-1`, ascending) and all joints, and the number of terms.
fn acceleration_sum(sequence: ArrayView3<'_, f32>, frames: impl Iterator<Item = usize>) -> (f64, usize) {
    let (n_channels, _, n_joints) = sequence.dim();
    let (mut sum, mut terms) = (0.0f64, 0usize);
    for t in frames {
        for v in 0..n_joints {
            let squared: f64 = (0..n_channels)
                .map(|c| {
                    let at = |f: usize| f64::from(sequence[[c, f, v]]);
                    let second_difference = at(t + 1) - 2.0 * at(t) + at(t - 1);
                    second_difference * second_difference
                })
                .sum();
            sum += squared.sqrt();
            terms += 1;
        }
    }
    (sum, terms)
}

/// The frames `t` in `1..T-1` within `half_window` of any of `boundaries`, ascending, each once.
fn window_frames(n_frames: usize, boundaries: &[usize], half_window: usize) -> Vec<usize> {
    (1..n_frames.saturating_sub(1))
        .filter(|&t| boundaries.iter().any(|&b| t.abs_diff(b) <= half_window))
        .collect()
}

/// Checks that sequences `(C, T, V)` share `(C, V)` and are finite.
fn check_sequences(
    op: &'static str,
    what: &'static str,
    sequences: &[ArrayView3<'_, f32>],
    channels_joints: (usize, usize),
) -> Result<()> {
    for (idx, sequence) in sequences.iter().enumerate() {
        let (c, _, v) = sequence.dim();
        if (c, v) != channels_joints {
            return Err(MetricsError::invalid(
                op,
                what,
                format!(
                    "sequence {idx} has {c} channels and {v} joints, expected {} and {}",
                    channels_joints.0, channels_joints.1
                ),
            ));
        }
        if let Some(index) = first_non_finite(sequence.iter()) {
            return Err(MetricsError::NonFinite { op, what, index });
        }
    }
    Ok(())
}

/// Transition smoothness: the mean joint acceleration magnitude near segment boundaries of generated
/// sequences, against the same quantity over every frame of the real sequences (the ratio).
///
/// With `x_{c,t,v}` a sequence `(C, T, V)`, the acceleration magnitude of joint `v` at frame `t` is
/// the norm over channels of the second difference,
/// `a_{t,v} = ( sum_c (x_{c,t+1,v} - 2 x_{c,t,v} + x_{c,t-1,v})^2 )^(1/2)`, for `t = 1 .. T-2`.
/// `boundary_acceleration` is the mean of `a_{t,v}` over all joints and the frames within
/// `half_window` (`k`) of a boundary of the same sequence (`|t - b| <= k`; a frame near two boundaries
/// counts once), over all generated sequences; `reference_acceleration` is the mean of `a_{t,v}` over
/// all joints and frames of all real sequences; the ratio divides the two. `boundaries[i]` lists the
/// boundaries of `generated[i]` (first frames of new segments, [`boundaries_of`]); positions are in
/// frames, so the ratio is in the data's units per frame squared on both sides.
///
/// Errors: a boundary count other than the sequences, a boundary outside `1..T`, sequences of other
/// channels or joints than the first real one, non-finite values, no frame to average on either side,
/// or real data without motion (zero acceleration).
pub fn transition_smoothness(
    generated: &[ArrayView3<'_, f32>],
    boundaries: &[Vec<usize>],
    real: &[ArrayView3<'_, f32>],
    half_window: usize,
) -> Result<TransitionSmoothness> {
    const OP: &str = "transition_smoothness";
    let Some(first_real) = real.first() else {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    };
    if boundaries.len() != generated.len() {
        return Err(MetricsError::invalid(
            OP,
            "boundaries",
            format!("{} boundary lists for {} sequences", boundaries.len(), generated.len()),
        ));
    }
    let (c, _, v) = first_real.dim();
    check_sequences(OP, "real sequences", real, (c, v))?;
    check_sequences(OP, "generated sequences", generated, (c, v))?;
    let (mut boundary_sum, mut boundary_terms) = (0.0, 0);
    for (idx, (sequence, cuts)) in generated.iter().zip(boundaries).enumerate() {
        let n_frames = sequence.shape()[1];
        if let Some(&b) = cuts.iter().find(|&&b| b == 0 || b >= n_frames) {
            return Err(MetricsError::invalid(
                OP,
                "boundaries",
                format!("boundary {b} of sequence {idx} is not within frames 1..{n_frames}"),
            ));
        }
        let (sum, terms) =
            acceleration_sum(*sequence, window_frames(n_frames, cuts, half_window).into_iter());
        boundary_sum += sum;
        boundary_terms += terms;
    }
    let (mut reference_sum, mut reference_terms) = (0.0, 0);
    for sequence in real {
        let n_frames = sequence.shape()[1];
        let (sum, terms) = acceleration_sum(*sequence, 1..n_frames.saturating_sub(1));
        reference_sum += sum;
        reference_terms += terms;
    }
    for (what, terms) in [("generated boundary windows", boundary_terms), ("real sequences", reference_terms)]
    {
        if terms == 0 {
            return Err(MetricsError::invalid(OP, what, "no frame with a second difference to average"));
        }
    }
    let boundary_acceleration = boundary_sum / boundary_terms as f64;
    let reference_acceleration = reference_sum / reference_terms as f64;
    if reference_acceleration <= 0.0 {
        return Err(MetricsError::invalid(
            OP,
            "real sequences",
            "no motion: the acceleration is 0 everywhere",
        ));
    }
    Ok(TransitionSmoothness {
        boundary_acceleration,
        reference_acceleration,
        ratio: boundary_acceleration / reference_acceleration,
        boundary_terms,
        reference_terms,
        half_window,
    })
}

/// The labels of back-to-back snippets cut from labelled clips: clip `i` of `n_frames[i]` frames
/// gives `floor(n_frames[i] / snippet_len)` snippets labelled `labels[i]`, in clip order, as
/// [`crate::back_to_back_snippets`] cuts them (the real reference rows of `csgn eval --labels`).
///
/// Errors: a zero snippet length or a label count other than the clips.
pub fn back_to_back_labels(n_frames: &[usize], labels: &[usize], snippet_len: usize) -> Result<Vec<usize>> {
    const OP: &str = "back_to_back_labels";
    if snippet_len == 0 {
        return Err(MetricsError::invalid(OP, "snippet_len", "must be at least 1"));
    }
    if n_frames.len() != labels.len() {
        return Err(MetricsError::invalid(
            OP,
            "labels",
            format!("{} labels for {} clips", labels.len(), n_frames.len()),
        ));
    }
    Ok(n_frames
        .iter()
        .zip(labels)
        .flat_map(|(&frames, &label)| std::iter::repeat_n(label, frames / snippet_len))
        .collect())
}

/// Repeats every row label `times` times: the labels of `M` snippets per labelled sequence, in the
/// sequence-major order of [`crate::protocol::cut_snippets`].
pub fn repeat_labels(labels: &[usize], times: usize) -> Vec<usize> {
    labels.iter().flat_map(|&label| std::iter::repeat_n(label, times)).collect()
}

/// Rows `(N M, D)` of per-sequence snippet values `(N, M, D)` in `f64`, sequence-major.
pub fn flatten_snippets(values: ArrayView3<'_, f32>) -> Array2<f64> {
    let (n, m, d) = values.dim();
    let rows: Vec<f64> = values.iter().map(|&x| f64::from(x)).collect();
    Array2::from_shape_vec((n * m, d), rows).expect("N M D values")
}

/// How scripted sequences honour their script: [`segment_accuracy`] pooled over the sequences and
/// [`transition_smoothness`] at their boundaries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptReport {
    /// The script's segments (every sequence follows the same script).
    pub segments: Vec<Segment>,
    /// Each sequence's per-segment result.
    pub sequences: Vec<SegmentAccuracy>,
    /// Segments scored over all sequences.
    pub scored: usize,
    /// Segments judged correct over all sequences.
    pub correct: usize,
    /// `correct / scored`; `None` when no segment was scored.
    pub fraction: Option<f64>,
    /// Joint acceleration at the boundaries against the real data's.
    pub smoothness: TransitionSmoothness,
}

/// How [`score_script`] judges a script.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScriptScoring {
    /// The snippets the predictions were made on.
    pub snippets: SnippetConfig,
    /// Frames left out at each shared boundary ([`segment_accuracy`]).
    pub blend_margin: usize,
    /// The classifier's classes.
    pub n_classes: usize,
    /// The boundary window half-width `k` of [`transition_smoothness`], in frames.
    pub half_window: usize,
}

/// [`ScriptReport`] of scripted sequences (`(C, T, V)` each, data units) all following `segments`:
/// `predicted` holds each sequence's snippet classes as `scoring.snippets` cuts them, and `real`
/// are real sequences for the acceleration reference.
pub fn score_script(
    sequences: &[ArrayView3<'_, f32>],
    predicted: &[Vec<usize>],
    segments: &[Segment],
    real: &[ArrayView3<'_, f32>],
    scoring: &ScriptScoring,
) -> Result<ScriptReport> {
    let ScriptScoring { snippets, blend_margin, n_classes, half_window } = *scoring;
    if sequences.len() != predicted.len() {
        return Err(MetricsError::invalid(
            "score_script",
            "predicted",
            format!("predictions for {} sequences, {} sequences", predicted.len(), sequences.len()),
        ));
    }
    let results = predicted
        .iter()
        .map(|p| segment_accuracy(p, &snippets, segments, blend_margin, n_classes))
        .collect::<Result<Vec<_>>>()?;
    let scored: usize = results.iter().map(|r| r.scored).sum();
    let correct: usize = results.iter().map(|r| r.correct).sum();
    let boundaries = vec![boundaries_of(segments); sequences.len()];
    let smoothness = transition_smoothness(sequences, &boundaries, real, half_window)?;
    Ok(ScriptReport {
        segments: segments.to_vec(),
        sequences: results,
        scored,
        correct,
        fraction: (scored > 0).then(|| correct as f64 / scored as f64),
        smoothness,
    })
}

impl ScriptReport {
    /// One Markdown table row set: per-segment accuracy and the smoothness ratio.
    pub fn to_markdown(&self, method: &str) -> String {
        let fraction = self.fraction.map_or("—".to_string(), |f| format!("{:.1}%", 100.0 * f));
        format!(
            "| Scripted | Segments correct | Per-segment accuracy | Boundary / real acceleration |\n\
             |---|---:|---:|---:|\n\
             | {method} | {} of {} | {fraction} | {:.2} ({:.4} / {:.4}, ±{} frames) |\n",
            self.correct,
            self.scored,
            self.smoothness.ratio,
            self.smoothness.boundary_acceleration,
            self.smoothness.reference_acceleration,
            self.smoothness.half_window
        )
    }
}

/// Bootstrap replicates of the conditional scores of one labelled set ([`conditional_replicates`]):
/// replicate `b` of every score comes from the same resample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalReplicates {
    /// Top-1 recognition accuracy.
    pub top1: Vec<f64>,
    /// Top-5 recognition accuracy.
    pub top5: Vec<f64>,
    /// Diversity.
    pub diversity: Vec<f64>,
    /// Multimodality (`NaN` in a replicate where no class has 2 samples).
    pub multimodality: Vec<f64>,
}

/// Percentile-bootstrap replicates of [`recognition_accuracy`], [`diversity`] and [`multimodality`]:
/// replicate `b` draws `n_groups` groups with replacement (a group is a sequence, whose snippets are
/// the rows `r` with `groups[r]` equal to it, so snippets of one sequence stay together, as the FID
/// bootstrap of [`crate::bootstrap`] resamples sequences), from a ChaCha8 stream of
/// `bootstrap.seed`, and scores the rows of the drawn groups. The pairs of diversity and
/// multimodality are drawn as [`draw_pairs`] does with seed `config.seed + b + 1`, leaving out a
/// pair of two copies of one row (which would count a resampled duplicate as a distance of 0 and
/// bias both scores down).
///
/// Errors: no resample, a group index not below `n_groups`, row counts that differ, and the errors
/// of the three scores.
pub fn conditional_replicates(
    features: ArrayView2<'_, f64>,
    scores: ArrayView2<'_, f64>,
    labels: &[usize],
    groups: &[usize],
    config: &DiversityConfig,
    bootstrap: &crate::bootstrap::BootstrapConfig,
) -> Result<ConditionalReplicates> {
    const OP: &str = "conditional_replicates";
    if bootstrap.resamples == 0 {
        return Err(MetricsError::invalid(OP, "resamples", "must be at least 1"));
    }
    let n_rows = features.nrows();
    if scores.nrows() != n_rows || groups.len() != n_rows {
        return Err(MetricsError::invalid(
            OP,
            "rows",
            format!(
                "{n_rows} feature rows, {} score rows and {} group indices",
                scores.nrows(),
                groups.len()
            ),
        ));
    }
    check_labels(OP, labels, n_rows, scores.ncols())?;
    let n_groups = groups.iter().max().map_or(0, |&g| g + 1);
    let mut members = vec![Vec::new(); n_groups];
    for (row, &group) in groups.iter().enumerate() {
        members[group].push(row);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    let mut out = ConditionalReplicates {
        top1: Vec::new(),
        top5: Vec::new(),
        diversity: Vec::new(),
        multimodality: Vec::new(),
    };
    for b in 0..bootstrap.resamples {
        let rows: Vec<usize> =
            (0..n_groups).flat_map(|_| members[rng.random_range(0..n_groups)].iter().copied()).collect();
        let drawn_scores = scores.select(Axis(0), &rows);
        let drawn_labels: Vec<usize> = rows.iter().map(|&r| labels[r]).collect();
        let seed = config.seed.wrapping_add(b as u64 + 1);
        let accuracy = recognition_accuracy(drawn_scores.view(), &drawn_labels)?;
        out.top1.push(accuracy.top1);
        out.top5.push(accuracy.top5);
        out.diversity.push(distinct_pair_mean(features, &rows, config.pairs, seed, 0).unwrap_or(f64::NAN));
        let by_class = rows_by_class(&drawn_labels, scores.ncols());
        let within: Vec<f64> = by_class
            .iter()
            .enumerate()
            .filter_map(|(class, members)| {
                let originals: Vec<usize> = members.iter().map(|&i| rows[i]).collect();
                distinct_pair_mean(features, &originals, config.per_class_pairs, seed, class as u64 + 1)
            })
            .collect();
        out.multimodality.push(if within.is_empty() {
            f64::NAN
        } else {
            within.iter().sum::<f64>() / within.len() as f64
        });
    }
    Ok(out)
}

/// The mean distance of the pairs [`draw_pairs`] draws over `rows` (indices into `features`, with
/// repeats from a resample), leaving out the pairs of one original row with itself (a resample's
/// copies of a sample are not two samples); `None` when no pair is left.
fn distinct_pair_mean(
    features: ArrayView2<'_, f64>,
    rows: &[usize],
    pairs: usize,
    seed: u64,
    stream: u64,
) -> Option<f64> {
    let drawn = draw_pairs(rows.len(), pairs, seed, stream);
    let distances: Vec<f64> = drawn
        .iter()
        .filter(|&&(a, b)| rows[a] != rows[b])
        .map(|&(a, b)| distance(features.row(rows[a]), features.row(rows[b])))
        .collect();
    (!distances.is_empty()).then(|| distances.iter().sum::<f64>() / distances.len() as f64)
}

/// The group of every snippet of back-to-back snippets cut from clips of `n_frames` frames (clip `i`
/// gives `floor(n_frames[i] / snippet_len)` snippets of group `i`), for [`conditional_replicates`].
///
/// Errors: a zero snippet length.
pub fn back_to_back_groups(n_frames: &[usize], snippet_len: usize) -> Result<Vec<usize>> {
    let clips: Vec<usize> = (0..n_frames.len()).collect();
    back_to_back_labels(n_frames, &clips, snippet_len)
}
