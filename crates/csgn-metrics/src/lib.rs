//! csgn-metrics: the paper's evaluation (section 6.1): an ST-GCN action classifier and FID/IS in the
//! short, mean-ensemble and mean-time variants (eqs. (6) to (8)).
//!
//! - [`stats`]: Fréchet distance (FID) in `f64` by the symmetric eigen form and the inception score
//!   (IS) with splits (Heusel et al., NeurIPS 2017; Salimans et al., NeurIPS 2016).
//! - [`protocol`]: cutting `(N, C, T, V)` sequences into snippets and the three protocols.
//! - [`stgcn`]: the ST-GCN classifier (Yan et al., AAAI 2018) for any skeleton, with the full 10-block
//!   configuration and small ones, built from csgn-nn's layers; batched no-grad inference.
//! - [`train`]: training with the reference recipe (csgn-nn's SGD, momentum 0.9, lr 0.1 step decay,
//!   weight decay 1e-4, random 32-frame crops) and top-1/top-5 accuracy.
//! - [`eval`]: [`evaluate`] generated sequences into a [`Report`] (Markdown like Table 2, JSON), in two
//!   halves: [`snippet_features`] (the classifier; [`snippet_features_on`] splits it over ranks) and
//!   [`score_features`] (the protocols).
//! - [`bootstrap`]: percentile bootstrap intervals of every protocol's FID and IS over the generated
//!   sequences, and the bias-corrected FID_inf of Chong and Forsyth (CVPR 2020).
//! - [`conditional`]: the metrics of action-conditioned generation (Action2Motion, ACM MM 2020;
//!   ACTOR, ICCV 2021): recognition accuracy, diversity and multimodality with their pair counts, FID
//!   per class, and for scripted sequences per-segment accuracy and transition smoothness.
//! - [`cache`]: real-data statistics cached in a file keyed by dataset and classifier;
//!   [`checkpoint`]: classifier checkpoints (`.npz`, with the configuration and training record
//!   inside) and fingerprints.
//!
//! ```
//! use csgn_metrics::stats::{FeatureStats, frechet_distance, inception_score};
//! use ndarray::array;
//!
//! let real = array![[0.0, 1.0], [1.0, 0.0], [2.0, 2.0], [1.0, 1.0]];
//! let fake = &real + 1.0;
//! let (a, b) = (FeatureStats::from_features(real.view())?, FeatureStats::from_features(fake.view())?);
//! // Same covariance, means 1 apart in each of 2 dimensions: FID = 2.
//! assert!((frechet_distance(&a, &b)? - 2.0).abs() < 1e-9);
//!
//! // Confident, evenly spread predictions over 2 classes: IS = 2.
//! let probabilities = array![[1.0, 0.0], [0.0, 1.0]];
//! assert!((inception_score(probabilities.view(), 1)?.mean - 2.0).abs() < 1e-12);
//!
//! // A (tiny, untrained) ST-GCN on the NTU skeleton: 4 sequences of 64 frames, 2 snippets each.
//! use csgn_metrics::{EvalConfig, StgcnClassifier, StgcnConfig, evaluate, real_stats};
//! let classifier = StgcnClassifier::new(StgcnConfig::tiny(12), &csgn_graph::Skeleton::ntu25(), 7)?;
//! let real_snippets = ndarray::Array4::from_shape_fn((40, 3, 32, 25), |(n, c, t, v)| {
//!     ((n * 7 + c * 3 + t + v) as f32 * 0.37).sin()
//! });
//! let real = real_stats(&classifier, real_snippets.view(), 256)?;
//! let samples = ndarray::Array4::from_shape_fn((4, 3, 64, 25), |(n, c, t, v)| {
//!     ((n * 5 + c + t * 2 + v) as f32 * 0.21).cos()
//! });
//! let report = evaluate(&classifier, &real, samples.view(), &EvalConfig::default())?;
//! assert_eq!(report.n_snippets, 2);
//! assert!(report.to_markdown("demo").contains("| demo |"));
//! # Ok::<(), csgn_metrics::MetricsError>(())
//! ```

pub mod bootstrap;
pub mod cache;
pub mod checkpoint;
pub mod conditional;
pub mod error;
pub mod eval;
pub mod protocol;
pub mod stats;
pub mod stgcn;
pub mod train;

pub use bootstrap::{
    Bootstrap, BootstrapConfig, FidInfinity, FidInfinityConfig, Interval, bootstrap, difference_interval,
    fid_infinity,
};
pub use conditional::{
    ConditionalScores, Diversity, DiversityConfig, Multimodality, PerClassFid, Segment, SegmentAccuracy,
    TransitionSmoothness, conditional_scores, diversity, fid_per_class, multimodality, recognition_accuracy,
    segment_accuracy, transition_smoothness,
};
pub use error::{MetricsError, Result};
pub use eval::{
    ConditionalReport, EvalConfig, LabelledSnippets, RandomProjection, Report, SnippetFeatures, SnippetModel,
    class_shares, classes_covered, evaluate, infer_batched, real_stats, score_conditional, score_features,
    snippet_features, snippet_features_on,
};
pub use protocol::{
    Protocol, ProtocolScores, SnippetConfig, back_to_back_snippets, cut_snippets, score_protocol,
};
pub use stats::{
    FeatureStats, FrechetReference, InceptionScore, fid_from_features, frechet_distance, inception_score,
};
pub use stgcn::{BlockSpec, Inference, StgcnClassifier, StgcnConfig};
pub use train::{
    Accuracy, ClipDataset, EpochReport, TrainConfig, TrainOutcome, TrainingRecord, accuracy, train_classifier,
};
