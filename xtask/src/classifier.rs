//! The evaluation classifier (paper section 6.1): an ST-GCN trained on clips no generator sees,
//! cached by the hash of its training configuration and data, and the real-data statistics of FID,
//! cached by csgn-metrics under the data key and the classifier's fingerprint.

use std::fs;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use csgn_metrics::cache::cached_real_stats;
use csgn_metrics::train::{TrainConfig as ClassifierConfig, accuracy, centre_crops};
use csgn_metrics::{Accuracy, FeatureStats, StgcnClassifier, StgcnConfig, real_stats, train_classifier};
use csgn_train::diagnostics::DataReference;
use serde::{Deserialize, Serialize};

use crate::dataset::{EvalSpace, PreparedData};
use crate::plan::{ScaleSettings, config_hash};
use crate::progress::Progress;
use crate::runs::write_atomic;

/// What is recorded next to a cached classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifierInfo {
    /// The training configuration.
    pub config: ClassifierConfig,
    /// Clips it was trained on.
    pub n_train: usize,
    /// Held-out accuracy (centre crops).
    pub held_out: Accuracy,
    /// Seconds of training.
    pub train_seconds: f64,
    /// The fingerprint of its weights.
    pub fingerprint: String,
}

/// A trained classifier with its record and the real statistics.
#[derive(Debug)]
pub struct Evaluator {
    /// The classifier.
    pub classifier: StgcnClassifier,
    /// Its record.
    pub info: ClassifierInfo,
    /// The real-data statistics (held-out clips, centre crops).
    pub real: FeatureStats,
    /// Bone lengths, joint speed and value range of the same held-out crops in data units, each crop
    /// centred on its first frame's root joint, which the sample diagnostics of every evaluated row are
    /// measured against.
    pub reference: DataReference,
    /// The skeleton's bones `(parent, child)`, for the diagnostics.
    pub bones: Vec<(usize, usize)>,
    /// Why FID and IS cannot be computed with this classifier, if they cannot: its features do not vary
    /// over the held-out real clips (a classifier trained on too little data, with every feature unit
    /// dead), so every FID would be 0 and every IS 1 whatever is scored.
    pub degenerate: Option<String>,
    /// Whether the classifier came from the cache.
    pub cached: bool,
    /// How generated clips become the positions it classifies ([`PreparedData::space`]).
    pub space: EvalSpace,
}

/// The classifier counts as degenerate when the total feature variance on the real clips is at most this
/// fraction of the features' mean square (measured 2026-12-12: 0.47 for the synthetic default's
/// classifier, 6e-7 for one trained on three BVH files, whose FIDs all came out near 1e-6).
pub const DEGENERATE_SPREAD: f64 = 1e-4;

/// Why FID and IS cannot be computed from `real` (the classifier's statistics of the held-out real
/// clips), if they cannot: see [`Evaluator::degenerate`] and [`DEGENERATE_SPREAD`].
pub fn degeneracy(real: &FeatureStats, n_train: usize) -> Option<String> {
    let spread: f64 = real.sigma.diag().sum();
    let mean_square = real.mu.dot(&real.mu) + spread;
    (spread <= DEGENERATE_SPREAD * mean_square).then(|| {
        format!(
            "the evaluation classifier's features are nearly constant on the {} held-out real clips (total \
             variance {spread:.1e} against a mean square of {mean_square:.1e}), so FID and IS would not measure \
             anything; the data is too small for the classifier ({n_train} training clips)",
            real.n_samples
        )
    })
}

/// The classifier's training configuration at `settings`.
pub fn classifier_config(settings: &ScaleSettings, n_classes: usize, seed: u64) -> Result<ClassifierConfig> {
    let model = StgcnConfig::by_name(&settings.classifier, n_classes)?;
    let mut config = ClassifierConfig::reference(model, seed);
    config.epochs = settings.classifier_epochs;
    if settings.classifier_epochs < 80 {
        config.batch_size = 16;
        config.lr_steps = vec![settings.classifier_epochs * 3 / 4];
    }
    Ok(config)
}

/// What identifies the evaluation classifier of a reproduction: its training configuration and the
/// hash of that configuration with its data (the cache folder `classifier/<hash>`).
#[derive(Debug, Clone, PartialEq)]
pub struct ClassifierSpec {
    /// The training configuration.
    pub config: ClassifierConfig,
    /// The cache key of the configuration and the data.
    pub hash: String,
}

/// The seed the classifier trains with under master seed `seed`.
pub fn classifier_seed(seed: u64) -> u64 {
    seed.wrapping_add(300)
}

/// The classifier of `data` at `settings` under master seed `seed` (one per reproduction, whatever the
/// number of repeats of the generators).
pub fn spec(data: &PreparedData, settings: &ScaleSettings, seed: u64) -> Result<ClassifierSpec> {
    let config = classifier_config(settings, data.classifier_train.n_classes, classifier_seed(seed))?;
    // The checkpoint format is part of the key, so a cache of an earlier format is retrained, not read.
    let hash = config_hash(&(
        csgn_metrics::checkpoint::FORMAT,
        &config,
        &data.classifier_train.name,
        data.classifier_train.len(),
        &data.key,
    ));
    Ok(ClassifierSpec { config, hash })
}

/// Trains (or loads) the classifier `spec` for `data` and computes (or loads) the real statistics.
pub fn prepare(
    data: &PreparedData,
    spec: &ClassifierSpec,
    out: &Path,
    estimate_seconds: f64,
    progress: &Progress,
) -> Result<Evaluator> {
    let config = spec.config.clone();
    let dir = out.join("classifier").join(&spec.hash);
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let (weights, record) = (dir.join("classifier.npz"), dir.join("classifier.json"));
    let (classifier, info, cached) = if weights.exists()
        && let Ok(text) = fs::read_to_string(&record)
        && let Ok(info) = serde_json::from_str::<ClassifierInfo>(&text)
    {
        progress.skip(estimate_seconds);
        progress.println("[reproduce] evaluation classifier: trained already, loaded");
        (StgcnClassifier::load(&weights)?, info, true)
    } else {
        progress.start_phase("evaluation classifier: training", config.epochs as u64);
        let started = Instant::now();
        let per_epoch = estimate_seconds / config.epochs.max(1) as f64;
        let outcome = train_classifier(&config, &data.skeleton, &data.classifier_train, None, |epoch| {
            progress.set_message(format!("loss {:.4}  train top-1 {:.3}", epoch.loss, epoch.train_top1));
            progress.advance(1, per_epoch);
            true
        })?;
        let train_seconds = started.elapsed().as_secs_f64();
        let held_out = accuracy(&outcome.classifier, &data.held_out, 256)?;
        let info = ClassifierInfo {
            config: config.clone(),
            n_train: data.classifier_train.len(),
            held_out,
            train_seconds,
            fingerprint: outcome.classifier.fingerprint(),
        };
        let mut classifier = outcome.classifier;
        if let Some(training) = classifier.training_mut() {
            // `csgn eval` cannot rebuild this data split; it needs --real with this file.
            training.source =
                serde_json::json!({ "trained_by": "cargo xtask reproduce", "data_key": data.key });
        }
        classifier.save(&weights)?;
        write_atomic(&record, &serde_json::to_string_pretty(&info)?)?;
        (classifier, info, false)
    };
    progress.println(&format!(
        "[reproduce] evaluation classifier: held-out top-1 {:.1}%, top-5 {:.1}% on {} clips",
        info.held_out.top1 * 100.0,
        info.held_out.top5 * 100.0,
        info.held_out.n_clips
    ));
    let cache_dir = out.join("cache");
    fs::create_dir_all(&cache_dir).with_context(|| format!("cannot create {}", cache_dir.display()))?;
    let statistics = data.statistics_clips.as_ref().unwrap_or(&data.held_out.clips);
    let views: Vec<_> = statistics.iter().map(|c| c.view()).collect();
    let crops = centre_crops(&views, crate::plan::SNIPPET_LEN)?;
    let (real, _) = cached_real_stats(&cache_dir, &data.key, &classifier.fingerprint(), || {
        real_stats(&classifier, crops.view(), 256)
    })?;
    let reference = DataReference::of(crate::runs::root_centred(crops).view(), data.skeleton.edges());
    let degenerate = degeneracy(&real, data.classifier_train.len());
    if let Some(why) = &degenerate {
        progress.println(&format!("[reproduce] warning: {why}; FID and IS cells are left empty"));
    }
    Ok(Evaluator {
        classifier,
        info,
        real,
        reference,
        bones: data.skeleton.edges().to_vec(),
        degenerate,
        cached,
        space: data.space.clone(),
    })
}

#[cfg(test)]
mod tests {
    use csgn_metrics::FeatureStats;
    use ndarray::{Array1, Array2};

    fn stats(mu: f64, variance: f64) -> FeatureStats {
        FeatureStats { mu: Array1::from_elem(4, mu), sigma: Array2::eye(4) * variance, n_samples: 3 }
    }

    #[test]
    fn nearly_constant_features_are_degenerate() {
        // Three BVH files: variance 1.4e-7 against a mean square of 0.23.
        let why = super::degeneracy(&stats(0.24, 3.5e-8), 10).expect("degenerate");
        assert!(why.contains("3 held-out real clips") && why.contains("10 training clips"), "{why}");
        // The synthetic default: variance 11.7 against 13.3.
        assert!(super::degeneracy(&stats(1.8, 2.9), 450).is_none());
        // Features that vary around zero mean are not degenerate however small.
        assert!(super::degeneracy(&stats(0.0, 1e-9), 450).is_none());
    }
}
