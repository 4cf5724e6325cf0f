//! Evaluation of generated sequences: snippets through a feature model in batches, the protocols of
//! [`crate::protocol`], and a [`Report`] that renders like the paper's Table 2 and serialises to JSON.

use csgn_nn::{Collective, SingleProcess, balanced_block};
use ndarray::{Array2, Array3, ArrayView4, s};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::conditional::{
    ConditionalScores, DiversityConfig, LabelledFeatures, conditional_scores, flatten_snippets, repeat_labels,
};
use crate::error::{MetricsError, Result, first_non_finite};
use crate::protocol::{Protocol, ProtocolScores, SnippetConfig, cut_snippets, score_protocol};
use crate::stats::FeatureStats;
use crate::stgcn::{Inference, StgcnClassifier};

/// Anything that maps snippets `(N, C, L, V)` to features and class probabilities: the ST-GCN
/// classifier, or a fixed random projection for tests.
pub trait SnippetModel: Sync {
    /// Input channels `C`.
    fn in_channels(&self) -> usize;
    /// Joints `V`.
    fn n_joints(&self) -> usize;
    /// Frames per snippet `L`.
    fn snippet_len(&self) -> usize;
    /// A fingerprint of the model for cache keys.
    fn fingerprint(&self) -> String;
    /// Features `(N, D)` and probabilities `(N, K)` of a batch.
    fn infer(&self, snippets: ArrayView4<'_, f32>) -> Result<Inference>;
}

impl SnippetModel for StgcnClassifier {
    fn in_channels(&self) -> usize {
        self.config().in_channels
    }
    fn n_joints(&self) -> usize {
        StgcnClassifier::n_joints(self)
    }
    fn snippet_len(&self) -> usize {
        self.config().snippet_len
    }
    fn fingerprint(&self) -> String {
        StgcnClassifier::fingerprint(self)
    }
    fn infer(&self, snippets: ArrayView4<'_, f32>) -> Result<Inference> {
        StgcnClassifier::infer(self, snippets)
    }
}

/// A fixed random feature model: `features = tanh(W vec(x) / sqrt(C L V))` and
/// `probabilities = softmax(U features)`, with `W` and `U` standard normal from a seed. Sensitive to
/// every input value, it stands in for a trained classifier in sanity tests of the metrics.
#[derive(Debug, Clone)]
pub struct RandomProjection {
    in_channels: usize,
    n_joints: usize,
    snippet_len: usize,
    seed: u64,
    /// `(D, C L V)`.
    projection: Array2<f32>,
    /// `(K, D)`.
    head: Array2<f32>,
}

impl RandomProjection {
    /// A projection of `(C, L, V)` snippets to `feature_dim` features and `n_classes` classes.
    pub fn new(
        in_channels: usize,
        snippet_len: usize,
        n_joints: usize,
        feature_dim: usize,
        n_classes: usize,
        seed: u64,
    ) -> RandomProjection {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let input_dim = in_channels * snippet_len * n_joints;
        let mut normal = |_: (usize, usize)| -> f32 {
            let z: f64 = StandardNormal.sample(&mut rng);
            z as f32
        };
        let scale = 1.0 / (input_dim as f32).sqrt();
        let projection = Array2::from_shape_fn((feature_dim, input_dim), &mut normal) * scale;
        let head = Array2::from_shape_fn((n_classes, feature_dim), &mut normal);
        RandomProjection { in_channels, n_joints, snippet_len, seed, projection, head }
    }
}

impl SnippetModel for RandomProjection {
    fn in_channels(&self) -> usize {
        self.in_channels
    }
    fn n_joints(&self) -> usize {
        self.n_joints
    }
    fn snippet_len(&self) -> usize {
        self.snippet_len
    }
    fn fingerprint(&self) -> String {
        format!("random-projection-{}x{}-{:016x}", self.projection.nrows(), self.head.nrows(), self.seed)
    }
    fn infer(&self, snippets: ArrayView4<'_, f32>) -> Result<Inference> {
        check_snippets(self, "RandomProjection::infer", snippets)?;
        let n = snippets.shape()[0];
        let flat = snippets
            .as_standard_layout()
            .into_owned()
            .into_shape_with_order((n, self.projection.ncols()))
            .expect("standard");
        let mut features = csgn_linalg::matmul(flat.view(), self.projection.t());
        features.par_mapv_inplace(f32::tanh);
        let logits = csgn_linalg::matmul(features.view(), self.head.t());
        Ok(Inference { probabilities: crate::stgcn::softmax_rows(&logits), logits, features })
    }
}

/// Checks that snippets `(N, C, L, V)` fit a model and are finite.
fn check_snippets<M: SnippetModel + ?Sized>(
    model: &M,
    op: &'static str,
    snippets: ArrayView4<'_, f32>,
) -> Result<()> {
    let (_, c, l, v) = snippets.dim();
    for (what, expected, got) in [
        ("channels", model.in_channels(), c),
        ("frames", model.snippet_len(), l),
        ("joints", model.n_joints(), v),
    ] {
        if expected != got {
            return Err(MetricsError::DimensionMismatch { op, what, expected, got });
        }
    }
    if let Some(index) = first_non_finite(snippets.iter()) {
        return Err(MetricsError::NonFinite { op, what: "snippets", index });
    }
    Ok(())
}

/// Runs `snippets` through `model` in batches of `batch_size`: features and probabilities in `f64`.
pub fn infer_batched<M: SnippetModel + ?Sized>(
    model: &M,
    snippets: ArrayView4<'_, f32>,
    batch_size: usize,
) -> Result<(Array2<f64>, Array2<f64>)> {
    let n = snippets.shape()[0];
    let mut features: Option<Array2<f64>> = None;
    let mut probabilities: Option<Array2<f64>> = None;
    for start in (0..n).step_by(batch_size.max(1)) {
        let end = (start + batch_size.max(1)).min(n);
        let out = model.infer(snippets.slice(s![start..end, .., .., ..]))?;
        let f = features.get_or_insert_with(|| Array2::zeros((n, out.features.ncols())));
        f.slice_mut(s![start..end, ..]).assign(&out.features.mapv(f64::from));
        let p = probabilities.get_or_insert_with(|| Array2::zeros((n, out.probabilities.ncols())));
        p.slice_mut(s![start..end, ..]).assign(&out.probabilities.mapv(f64::from));
    }
    match (features, probabilities) {
        (Some(f), Some(p)) => Ok((f, p)),
        _ => Err(MetricsError::TooFewSamples { op: "infer_batched", needed: 1, got: 0 }),
    }
}

/// The real-data statistics: features of real snippets `(N, C, L, V)` through `model`.
pub fn real_stats<M: SnippetModel + ?Sized>(
    model: &M,
    snippets: ArrayView4<'_, f32>,
    batch_size: usize,
) -> Result<FeatureStats> {
    let (features, _) = infer_batched(model, snippets, batch_size)?;
    FeatureStats::from_features(features.view())
}

/// Settings of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// The protocols to compute.
    pub protocols: Vec<Protocol>,
    /// How sequences are cut into snippets.
    pub snippets: SnippetConfig,
    /// IS splits per group (1 = the whole group).
    pub is_splits: usize,
    /// Snippets per inference batch (256).
    pub batch_size: usize,
}

impl Default for EvalConfig {
    /// All three protocols, 32-frame snippets back to back, IS over whole groups, batches of 256.
    fn default() -> Self {
        EvalConfig {
            protocols: Protocol::ALL.to_vec(),
            snippets: SnippetConfig::default(),
            is_splits: 1,
            batch_size: 256,
        }
    }
}

/// The scores of one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The generated sequences `N`.
    pub n_sequences: usize,
    /// Snippets per sequence `M` (for ensemble and time).
    pub n_snippets: usize,
    /// The snippet cutting.
    pub snippets: SnippetConfig,
    /// The model fingerprint.
    pub classifier: String,
    /// The samples of the real-data statistics.
    pub real_samples: usize,
    /// The scores, in protocol order.
    pub scores: Vec<ProtocolScores>,
    /// The conditional metrics of labelled samples ([`score_conditional`]), when labels were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conditional: Option<ConditionalReport>,
    /// How scripted samples honour their script ([`crate::conditional::score_script`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub script: Option<crate::conditional::ScriptReport>,
}

impl Report {
    /// The scores of `protocol`, if computed.
    pub fn score(&self, protocol: Protocol) -> Option<&ProtocolScores> {
        self.scores.iter().find(|s| s.protocol == protocol)
    }

    /// A Markdown table like the paper's Table 2: one row `method`, FID and IS under Short, Ensemble and
    /// Time (`—` where not computed).
    pub fn to_markdown(&self, method: &str) -> String {
        let cell = |value: Option<f64>| value.map_or("—".to_string(), |v| format!("{v:.2}"));
        let mut out = String::new();
        out.push_str("| Method | FID Short | FID Ensemble | FID Time | IS Short | IS Ensemble | IS Time |\n");
        out.push_str("|---|---:|---:|---:|---:|---:|---:|\n");
        out.push_str(&format!("| {method} "));
        for protocol in Protocol::ALL {
            out.push_str(&format!("| {} ", cell(self.score(protocol).map(|s| s.fid))));
        }
        for protocol in Protocol::ALL {
            out.push_str(&format!("| {} ", cell(self.score(protocol).map(|s| s.inception))));
        }
        out.push_str("|\n");
        if let Some(conditional) = &self.conditional {
            out.push('\n');
            out.push_str(&conditional.to_markdown(method));
        }
        if let Some(script) = &self.script {
            out.push('\n');
            out.push_str(&script.to_markdown(method));
        }
        out
    }

    /// The report as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a report serialises")
    }
}

/// Labelled snippets of real data through the classifier: the reference row of a
/// [`ConditionalReport`] and the real side of its FID per class.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledSnippets {
    /// Features `(S, D)`.
    pub features: Array2<f64>,
    /// Class probabilities `(S, K)`.
    pub probabilities: Array2<f64>,
    /// The label of every snippet.
    pub labels: Vec<usize>,
}

impl LabelledSnippets {
    /// Labelled clips (`(C, T, V)` each, any lengths) cut into back-to-back snippets of the model's
    /// length ([`crate::back_to_back_snippets`]), classified in batches of `batch_size`, each snippet
    /// with its clip's label; also returns the clip of every snippet (the groups of
    /// [`crate::conditional::conditional_replicates`]).
    ///
    /// Errors: a label count other than the clips, clips shorter than a snippet, and the model's.
    pub fn of_clips<M: SnippetModel + ?Sized>(
        model: &M,
        clips: &[ndarray::ArrayView3<'_, f32>],
        labels: &[usize],
        batch_size: usize,
    ) -> Result<(LabelledSnippets, Vec<usize>)> {
        let snippet_len = model.snippet_len();
        let snippets = crate::protocol::back_to_back_snippets(clips, snippet_len)?;
        let frames: Vec<usize> = clips.iter().map(|clip| clip.shape()[1]).collect();
        let labels = crate::conditional::back_to_back_labels(&frames, labels, snippet_len)?;
        let groups = crate::conditional::back_to_back_groups(&frames, snippet_len)?;
        let (features, probabilities) = infer_batched(model, snippets.view(), batch_size)?;
        Ok((LabelledSnippets { features, probabilities, labels }, groups))
    }
}

/// The conditional metrics of a [`Report`]: the generated samples and, when given, the held-out real
/// data as the reference row, both scored by [`conditional_scores`] on snippets (every snippet of a
/// sequence carries the sequence's label).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalReport {
    /// Class names by index (empty: classes are shown by index).
    pub class_names: Vec<String>,
    /// The pair counts and seed of diversity and multimodality.
    pub config: DiversityConfig,
    /// The generated samples, with FID per class against the real snippets when those were given.
    pub generated: ConditionalScores,
    /// The real reference (no FID per class: it is the other side).
    pub real: Option<ConditionalScores>,
}

impl ConditionalReport {
    /// The name of class `class`: its entry in [`ConditionalReport::class_names`], else its index.
    pub fn class_name(&self, class: usize) -> String {
        self.class_names.get(class).cloned().unwrap_or_else(|| class.to_string())
    }

    /// Markdown: one row per scored set (`method`, then `real (held-out)`) with top-1 and top-5
    /// accuracy, diversity and multimodality with the pairs used, and the mean FID per class; then
    /// the FID of every class and the classes left out.
    pub fn to_markdown(&self, method: &str) -> String {
        let mut out = String::new();
        out.push_str("| Labelled | Top-1 | Top-5 | Diversity (pairs) | Multimodality (pairs per class) | FID per class (mean) |\n");
        out.push_str("|---|---:|---:|---:|---:|---:|\n");
        out.push_str(&conditional_row(method, &self.generated));
        if let Some(real) = &self.real {
            out.push_str(&conditional_row("real (held-out)", real));
        }
        for (name, scores) in std::iter::once((method, &self.generated))
            .chain(self.real.as_ref().map(|real| ("real (held-out)", real)))
        {
            let skipped = &scores.multimodality.skipped_classes;
            if !skipped.is_empty() {
                let names: Vec<String> = skipped.iter().map(|&c| self.class_name(c)).collect();
                out.push_str(&format!(
                    "\n{name}: multimodality leaves out classes with fewer than 2 samples: {}.\n",
                    names.join(", ")
                ));
            }
        }
        if let Some(per_class) = &self.generated.fid_per_class {
            out.push_str("\n| Class | FID | Generated | Real |\n|---|---:|---:|---:|\n");
            for class in &per_class.classes {
                out.push_str(&format!(
                    "| {} | {:.2} | {} | {} |\n",
                    self.class_name(class.class),
                    class.fid,
                    class.generated,
                    class.real
                ));
            }
            if !per_class.skipped.is_empty() {
                let names: Vec<String> = per_class
                    .skipped
                    .iter()
                    .map(|c| {
                        format!("{} ({} generated, {} real)", self.class_name(c.class), c.generated, c.real)
                    })
                    .collect();
                out.push_str(&format!(
                    "\nFID per class leaves out classes with fewer than {} samples on a side: {}.\n",
                    per_class.min_samples,
                    names.join(", ")
                ));
            }
        }
        out
    }
}

/// A distance for the conditional table: 3 decimals, or 4 significant digits in scientific notation
/// when that would hide it (feature scales differ between classifiers).
fn distance_cell(value: f64) -> String {
    if value == 0.0 || (1e-2..1e5).contains(&value.abs()) {
        format!("{value:.3}")
    } else {
        format!("{value:.3e}")
    }
}

/// One row of [`ConditionalReport::to_markdown`].
fn conditional_row(name: &str, scores: &ConditionalScores) -> String {
    let multimodality = &scores.multimodality;
    let pair_counts: Vec<usize> = multimodality.classes.iter().map(|c| c.pairs).collect();
    let per_class = match (pair_counts.iter().min(), pair_counts.iter().max()) {
        (Some(low), Some(high)) if low == high => format!("{low} × {} classes", pair_counts.len()),
        (Some(low), Some(high)) => format!("{low}–{high} × {} classes", pair_counts.len()),
        _ => "no class".to_string(),
    };
    let fid = scores
        .fid_per_class
        .as_ref()
        .and_then(|f| f.mean.map(|mean| format!("{mean:.2} ({} classes)", f.classes.len())))
        .unwrap_or_else(|| "—".to_string());
    format!(
        "| {name} | {:.1}% | {:.1}% | {} ({}) | {} ({per_class}) | {fid} |\n",
        scores.accuracy.top1 * 100.0,
        scores.accuracy.top5 * 100.0,
        distance_cell(scores.diversity.value),
        scores.diversity.pairs,
        multimodality.value.map_or("—".to_string(), distance_cell),
    )
}

/// The conditional metrics of labelled generated sequences: every classified snippet of sequence `n`
/// ([`SnippetFeatures`]; all `M`, or the first when short is the sole protocol) carries
/// `sequence_labels[n]`, and [`conditional_scores`] scores the snippet rows, with FID per class against
/// `real` when it is given; `real` is scored the same way as the reference row. `class_names` (may
/// be empty) names the classes in the Markdown.
///
/// Errors: a label count other than the sequences (`labels: 5 labels for 6 sequences`), labels not
/// below the classifier's classes, too few samples, or non-finite values.
pub fn score_conditional(
    snippets: &SnippetFeatures,
    sequence_labels: &[usize],
    real: Option<&LabelledSnippets>,
    class_names: Vec<String>,
    config: &DiversityConfig,
) -> Result<ConditionalReport> {
    const OP: &str = "score_conditional";
    let (n_sequences, used, _) = snippets.features.dim();
    if sequence_labels.len() != n_sequences {
        return Err(MetricsError::invalid(
            OP,
            "labels",
            format!("{} labels for {n_sequences} sequences", sequence_labels.len()),
        ));
    }
    let features = flatten_snippets(snippets.features.view());
    let probabilities = flatten_snippets(snippets.probabilities.view());
    let labels = repeat_labels(sequence_labels, used);
    let reference =
        real.map(|r| LabelledFeatures { features: r.features.view(), labels: r.labels.as_slice() });
    let generated = conditional_scores(features.view(), probabilities.view(), &labels, reference, config)?;
    let real = real
        .map(|r| conditional_scores(r.features.view(), r.probabilities.view(), &r.labels, None, config))
        .transpose()?;
    Ok(ConditionalReport { class_names, config: *config, generated, real })
}

/// The classifier's view of `N` generated sequences cut into `M` snippets: per-snippet features
/// `(N, M, D)` and class probabilities `(N, M, K)`, in `f32` (N M (D + K) values, what every protocol,
/// the bootstrap and FID_inf of [`crate::bootstrap`] read, so the classifier runs once per evaluation).
#[derive(Debug, Clone, PartialEq)]
pub struct SnippetFeatures {
    /// Features `(N, M, D)`.
    pub features: Array3<f32>,
    /// Class probabilities `(N, M, K)`.
    pub probabilities: Array3<f32>,
    /// Snippets per sequence that fit into the sequences (`M`; `features` holds only the first when
    /// short is the sole protocol).
    pub n_snippets: usize,
    /// The model fingerprint.
    pub classifier: String,
}

impl SnippetFeatures {
    /// The share of snippets whose most probable class is `k`, for every class: which actions a
    /// generator makes and which it drops (a mode-dropping generator can keep a fair FID and IS on
    /// the actions it makes). The shares sum to 1; an empty set gives zeros.
    pub fn class_shares(&self) -> Vec<f64> {
        class_shares(self.probabilities.view())
    }

    /// The predicted class of every snippet of every sequence, `[n][m]` (ties go to the lower class),
    /// what per-segment accuracy votes with.
    pub fn predicted_classes(&self) -> Vec<Vec<usize>> {
        self.probabilities
            .outer_iter()
            .map(|sequence| sequence.outer_iter().map(|p| predicted_class(p.iter().copied())).collect())
            .collect()
    }
}

/// The index of the largest class probability (the lower class of equal ones).
fn predicted_class(probabilities: impl Iterator<Item = f32>) -> usize {
    probabilities
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (k, p)| if p > best.1 { (k, p) } else { best })
        .0
}

/// [`SnippetFeatures::class_shares`] of class probabilities `(N, M, K)`: ties go to the lower class.
pub fn class_shares(probabilities: ndarray::ArrayView3<'_, f32>) -> Vec<f64> {
    let n_classes = probabilities.shape()[2];
    let mut counts = vec![0usize; n_classes];
    if n_classes > 0 {
        for snippet in probabilities.rows() {
            counts[predicted_class(snippet.iter().copied())] += 1;
        }
    }
    let total: usize = counts.iter().sum();
    counts.iter().map(|&c| if total == 0 { 0.0 } else { c as f64 / total as f64 }).collect()
}

/// The number of classes whose share in `shares` is at least half of a uniform share `1 / K`: the
/// actions a generator makes at a recognisable rate (real data with balanced classes has all K).
pub fn classes_covered(shares: &[f64]) -> usize {
    let fair = 1.0 / shares.len().max(1) as f64;
    shares.iter().filter(|&&s| s >= 0.5 * fair).count()
}

/// Cuts generated sequences `(N, C, T, V)` into snippets and runs them through `model` in batches
/// (the first half of [`evaluate`]). Only the first snippet of every sequence is classified when short
/// is the sole protocol of `config`.
///
/// Errors: as [`evaluate`].
pub fn snippet_features<M: SnippetModel + ?Sized>(
    model: &M,
    samples: ArrayView4<'_, f32>,
    config: &EvalConfig,
) -> Result<SnippetFeatures> {
    snippet_features_on(&SingleProcess, model, samples, config)
}

/// [`snippet_features`] split over the ranks of `comm`, every rank calling it with the same
/// arguments, and the same result on every rank. The inference batches are those of one process
/// (`config.batch_size` snippets, in the sequence order, never across a chunk of
/// `16 batch_size / M` sequences); rank `r` classifies the batches of its [`balanced_block`] of
/// them, a contiguous run of sequences, and the ranks gather the features and probabilities in
/// rank order. Every batch holds the same snippets as in one process, so every value is bitwise
/// the one-process value (a batch's values may depend on the batch's size, never on the rank).
/// A failure on any rank stops every rank before the gather ([`MetricsError::Ranks`] on the others).
///
/// Errors: as [`evaluate`].
pub fn snippet_features_on<M: SnippetModel + ?Sized>(
    comm: &dyn Collective,
    model: &M,
    samples: ArrayView4<'_, f32>,
    config: &EvalConfig,
) -> Result<SnippetFeatures> {
    const OP: &str = "snippet_features";
    let local = local_snippet_features(comm, model, samples, config);
    let failed = comm.failed_ranks(local.is_err());
    let (used, n_snippets, features, probabilities) = match local {
        Err(e) => return Err(e),
        Ok(_) if !failed.is_empty() => {
            let list: Vec<String> = failed.iter().map(ToString::to_string).collect();
            return Err(MetricsError::Ranks {
                message: format!(
                    "rank(s) {} of {} failed (their error is on their standard error); rank {} stops too",
                    list.join(", "),
                    comm.size(),
                    comm.rank()
                ),
            });
        }
        Ok(local) => local,
    };
    let rows = samples.shape()[0] * used;
    let features: Vec<f32> = comm.all_gather_varied_f32(&features).concat();
    let probabilities: Vec<f32> = comm.all_gather_varied_f32(&probabilities).concat();
    if rows == 0 {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 2, got: 0 });
    }
    let (d, k) = (features.len() / rows, probabilities.len() / rows);
    let shape = |width| (samples.shape()[0], used, width);
    Ok(SnippetFeatures {
        features: Array3::from_shape_vec(shape(d), features).expect("every rank's rows of D features"),
        probabilities: Array3::from_shape_vec(shape(k), probabilities)
            .expect("every rank's rows of K probabilities"),
        n_snippets,
        classifier: model.fingerprint(),
    })
}

/// The inference batches of one process over `n_sequences` sequences of `used` snippets: ranges of
/// flat snippet indices (sequence-major), `batch_size` long except at the end of a chunk of
/// sequences.
fn inference_batches(n_sequences: usize, used: usize, batch_size: usize) -> Vec<std::ops::Range<usize>> {
    let batch_size = batch_size.max(1);
    let chunk = (batch_size * 16 / used.max(1)).max(1);
    let mut batches = Vec::new();
    for start in (0..n_sequences).step_by(chunk) {
        let (lo, hi) = (start * used, (start + chunk).min(n_sequences) * used);
        for batch_start in (lo..hi).step_by(batch_size) {
            batches.push(batch_start..(batch_start + batch_size).min(hi));
        }
    }
    batches
}

/// This rank's part of [`snippet_features_on`]: the snippets used per sequence, the snippets that
/// fit, and the features and probabilities of this rank's batches, row after row.
fn local_snippet_features<M: SnippetModel + ?Sized>(
    comm: &dyn Collective,
    model: &M,
    samples: ArrayView4<'_, f32>,
    config: &EvalConfig,
) -> Result<(usize, usize, Vec<f32>, Vec<f32>)> {
    const OP: &str = "snippet_features";
    let (n_sequences, c, n_frames, v) = samples.dim();
    for (what, expected, got) in [
        ("channels", model.in_channels(), c),
        ("joints", model.n_joints(), v),
        ("snippet length", model.snippet_len(), config.snippets.snippet_len),
    ] {
        if expected != got {
            return Err(MetricsError::DimensionMismatch { op: OP, what, expected, got });
        }
    }
    if config.protocols.is_empty() {
        return Err(MetricsError::invalid(OP, "protocols", "no protocol chosen"));
    }
    let n_snippets = config.snippets.count(n_frames)?;
    let only_short = config.protocols.iter().all(|&p| p == Protocol::Short);
    let used = if only_short { 1 } else { n_snippets };
    // Snippets are cut and classified one batch at a time; only features and probabilities
    // (`f32`, N M (D + K) values) are kept.
    let batches = inference_batches(n_sequences, used, config.batch_size);
    let mine = balanced_block(batches.len(), comm.size(), comm.rank());
    let (mut features, mut probabilities) = (Vec::new(), Vec::new());
    for batch in &batches[mine] {
        let (first, last) = (batch.start / used, (batch.end - 1) / used);
        let snippets =
            cut_snippets(samples.slice(s![first..=last, .., .., ..]), &config.snippets, Some(used))?;
        let offset = first * used;
        let out = model.infer(snippets.slice(s![batch.start - offset..batch.end - offset, .., .., ..]))?;
        features.extend(out.features.iter().copied());
        probabilities.extend(out.probabilities.iter().copied());
    }
    Ok((used, n_snippets, features, probabilities))
}

/// Scores the protocols of `config` on snippet features against the real statistics `real` (the
/// second half of [`evaluate`]).
///
/// Errors: too few sequences or snippets for a covariance, a feature dimension other than the real
/// statistics', or non-finite values.
pub fn score_features(
    snippets: &SnippetFeatures,
    real: &FeatureStats,
    config: &EvalConfig,
) -> Result<Report> {
    let mut protocols = config.protocols.clone();
    protocols.sort();
    protocols.dedup();
    let scores = protocols
        .iter()
        .map(|&protocol| {
            score_protocol(
                protocol,
                snippets.features.view(),
                snippets.probabilities.view(),
                real,
                config.is_splits,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Report {
        n_sequences: snippets.features.shape()[0],
        n_snippets: snippets.n_snippets,
        snippets: config.snippets,
        classifier: snippets.classifier.clone(),
        real_samples: real.n_samples,
        scores,
        conditional: None,
        script: None,
    })
}

/// Evaluates generated sequences `(N, C, T, V)` with `model` against the real statistics `real`:
/// cuts every sequence into `M` snippets, runs them through the model in batches, and scores the
/// chosen protocols (paper eqs. (6) to (8)): [`snippet_features`], then [`score_features`]. Short only
/// needs the first snippets, so only those are computed when it is the sole protocol.
///
/// Errors: sequences whose channels or joints do not fit the model, a snippet length other than the
/// model's, sequences shorter than a snippet, too few sequences or snippets for a covariance, or
/// non-finite values.
pub fn evaluate<M: SnippetModel + ?Sized>(
    model: &M,
    real: &FeatureStats,
    samples: ArrayView4<'_, f32>,
    config: &EvalConfig,
) -> Result<Report> {
    score_features(&snippet_features(model, samples, config)?, real, config)
}

#[cfg(test)]
mod tests {
    #[test]
    fn class_shares_count_each_snippet_by_its_most_probable_class() {
        // Two sequences of two snippets over three classes: classes 0, 0, 2 and a tie resolved to 1.
        let p = ndarray::Array3::from_shape_vec(
            (2, 2, 3),
            vec![0.7, 0.2, 0.1, 0.5, 0.1, 0.4, 0.1, 0.2, 0.7, 0.2, 0.4, 0.4],
        )
        .unwrap();
        let shares = super::class_shares(p.view());
        assert_eq!(shares, vec![0.5, 0.25, 0.25]);
        assert_eq!(super::classes_covered(&shares), 3);
        // Half the fair share (1/6) is the threshold: 0.15 misses it, 1/6 holds.
        assert_eq!(super::classes_covered(&[0.7, 0.15, 0.15]), 1);
        assert_eq!(super::classes_covered(&[4.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0]), 3);
        assert_eq!(super::class_shares(ndarray::Array3::<f32>::zeros((0, 1, 3)).view()), vec![0.0; 3]);
    }
}
