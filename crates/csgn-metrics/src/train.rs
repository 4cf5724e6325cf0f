//! Training the ST-GCN classifier with ST-GCN's own NTU recipe (`config/st_gcn/ntu-xsub/train.yaml` in
//! github.com/yysijie/st-gcn): SGD with momentum 0.9,
//! learning rate 0.1 decayed by 0.1 at chosen epochs, weight decay 1e-4, random 32-frame crops.

use ndarray::{Array3, Array4, ArrayView3, Axis, s};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, first_non_finite};
use crate::stgcn::{StgcnClassifier, StgcnConfig, softmax_rows};

/// Labelled clips `(C, T_i, V)` of any lengths `T_i` at least one snippet long.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipDataset {
    /// A name identifying the data (used in cache keys and reports).
    pub name: String,
    /// The clips, each `(C, T_i, V)`.
    pub clips: Vec<Array3<f32>>,
    /// The class label of every clip.
    pub labels: Vec<usize>,
    /// The number of classes.
    pub n_classes: usize,
}

impl ClipDataset {
    /// A dataset after checking that labels fit, clips agree in channels and joints, and values are
    /// finite.
    pub fn new(
        name: impl Into<String>,
        clips: Vec<Array3<f32>>,
        labels: Vec<usize>,
        n_classes: usize,
    ) -> Result<ClipDataset> {
        const OP: &str = "ClipDataset::new";
        if clips.len() != labels.len() {
            return Err(MetricsError::DimensionMismatch {
                op: OP,
                what: "labels vs clips",
                expected: clips.len(),
                got: labels.len(),
            });
        }
        if let Some(first) = clips.first() {
            let (c, _, v) = first.dim();
            for (clip_idx, clip) in clips.iter().enumerate() {
                if clip.shape()[0] != c || clip.shape()[2] != v {
                    return Err(MetricsError::invalid(
                        OP,
                        "clip shape",
                        format!("clip {clip_idx} is {:?}, clip 0 is {:?}", clip.shape(), first.shape()),
                    ));
                }
                if let Some(index) = first_non_finite(clip.iter()) {
                    return Err(MetricsError::invalid(
                        OP,
                        "clip values",
                        format!("clip {clip_idx} is non-finite at flat index {index}"),
                    ));
                }
            }
        }
        if let Some((clip_idx, label)) = labels.iter().enumerate().find(|(_, l)| **l >= n_classes) {
            return Err(MetricsError::invalid(
                OP,
                "label",
                format!("clip {clip_idx} has label {label}, n_classes is {n_classes}"),
            ));
        }
        Ok(ClipDataset { name: name.into(), clips, labels, n_classes })
    }

    /// The classifier's split of long sequences `(C, T_i, V)` (paper section 6.1: the generator uses
    /// the first half of every sequence, the classifier the second): frames `T_i / 2 ..` of each,
    /// labelled `labels[i]`.
    pub fn second_halves(
        name: impl Into<String>,
        sequences: &[ArrayView3<'_, f32>],
        labels: Vec<usize>,
        n_classes: usize,
    ) -> Result<ClipDataset> {
        let clips =
            sequences.iter().map(|seq| seq.slice(s![.., seq.shape()[1] / 2.., ..]).to_owned()).collect();
        ClipDataset::new(name, clips, labels, n_classes)
    }

    /// The number of clips.
    pub fn len(&self) -> usize {
        self.clips.len()
    }

    /// Whether there are no clips.
    pub fn is_empty(&self) -> bool {
        self.clips.is_empty()
    }

    fn check_for(&self, classifier: &StgcnClassifier, op: &'static str) -> Result<()> {
        let config = classifier.config();
        if self.n_classes != config.n_classes {
            return Err(MetricsError::DimensionMismatch {
                op,
                what: "classes",
                expected: config.n_classes,
                got: self.n_classes,
            });
        }
        for (clip_idx, clip) in self.clips.iter().enumerate() {
            let (c, t, v) = clip.dim();
            if c != config.in_channels {
                return Err(MetricsError::DimensionMismatch {
                    op,
                    what: "channels",
                    expected: config.in_channels,
                    got: c,
                });
            }
            if v != classifier.n_joints() {
                return Err(MetricsError::DimensionMismatch {
                    op,
                    what: "joints",
                    expected: classifier.n_joints(),
                    got: v,
                });
            }
            if t < config.snippet_len {
                return Err(MetricsError::invalid(
                    op,
                    "clip length",
                    format!(
                        "clip {clip_idx} has {t} frames, fewer than the snippet length {}",
                        config.snippet_len
                    ),
                ));
            }
        }
        Ok(())
    }

    /// A batch of crops `(B, C, L, V)` of the clips `indices`, starting at `starts`.
    fn batch(&self, indices: &[usize], starts: &[usize], snippet_len: usize) -> Array4<f32> {
        let (c, _, v) = self.clips[indices[0]].dim();
        let mut batch = Array4::<f32>::zeros((indices.len(), c, snippet_len, v));
        for (slot, (&clip_idx, &start)) in indices.iter().zip(starts).enumerate() {
            batch.index_axis_mut(Axis(0), slot).assign(&self.clips[clip_idx].slice(s![
                ..,
                start..start + snippet_len,
                ..
            ]));
        }
        batch
    }
}

/// Settings of [`train_classifier`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The architecture.
    pub model: StgcnConfig,
    /// Epochs (passes over the training clips, one random crop per clip and epoch).
    pub epochs: usize,
    /// Clips per SGD step (64 in ST-GCN).
    pub batch_size: usize,
    /// The initial learning rate (0.1).
    pub learning_rate: f32,
    /// Epochs after which the learning rate is multiplied by `lr_decay` (ST-GCN: 10 and 50).
    pub lr_steps: Vec<usize>,
    /// The step-decay factor (0.1).
    pub lr_decay: f32,
    /// SGD momentum (0.9).
    pub momentum: f32,
    /// L2 weight decay added to every gradient (1e-4).
    pub weight_decay: f32,
    /// The seed of initialisation, shuffling, crops and dropout.
    pub seed: u64,
}

impl TrainConfig {
    /// The reference recipe for `model`: 80 epochs, batch 64, lr 0.1 decayed x0.1 after epochs 10 and
    /// 50, momentum 0.9, weight decay 1e-4.
    pub fn reference(model: StgcnConfig, seed: u64) -> TrainConfig {
        TrainConfig {
            model,
            epochs: 80,
            batch_size: 64,
            learning_rate: 0.1,
            lr_steps: vec![10, 50],
            lr_decay: 0.1,
            momentum: 0.9,
            weight_decay: 1e-4,
            seed,
        }
    }

    /// The learning rate during epoch `epoch` (0-based).
    pub fn learning_rate_at(&self, epoch: usize) -> f32 {
        let decays = self.lr_steps.iter().filter(|&&step| epoch >= step).count();
        self.learning_rate * self.lr_decay.powi(decays as i32)
    }
}

/// Top-1 and top-5 accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// Fraction of clips whose most probable class is right.
    pub top1: f64,
    /// Fraction of clips whose right class is among the 5 most probable.
    pub top5: f64,
    /// The number of clips.
    pub n_clips: usize,
}

/// What [`train_classifier`] reports after every epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// The epoch (0-based).
    pub epoch: usize,
    /// The learning rate used.
    pub learning_rate: f32,
    /// The mean training cross-entropy.
    pub loss: f64,
    /// Training accuracy on the random crops seen during the epoch (dropout on).
    pub train_top1: f64,
    /// Held-out accuracy (centre crops), when a validation set was given.
    pub validation: Option<Accuracy>,
}

/// The classifier and its training history.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The trained classifier.
    pub classifier: StgcnClassifier,
    /// One report per epoch.
    pub history: Vec<EpochReport>,
}

/// Trains a classifier for `skeleton` on `train`, reporting every epoch to `progress` (which can stop
/// training early by returning `false`). Accuracy on `validation` (centre crops) is measured after
/// every epoch when it is given.
pub fn train_classifier(
    config: &TrainConfig,
    skeleton: &csgn_graph::Skeleton,
    train: &ClipDataset,
    validation: Option<&ClipDataset>,
    mut progress: impl FnMut(&EpochReport) -> bool,
) -> Result<TrainOutcome> {
    const OP: &str = "train_classifier";
    if config.batch_size == 0 || config.epochs == 0 {
        return Err(MetricsError::invalid(OP, "batch_size and epochs", "must be at least 1"));
    }
    if train.len() < 2 {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 2, got: train.len() });
    }
    let mut classifier = StgcnClassifier::new(config.model.clone(), skeleton, config.seed)?;
    train.check_for(&classifier, OP)?;
    if let Some(validation) = validation {
        validation.check_for(&classifier, OP)?;
    }
    let snippet_len = config.model.snippet_len;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed_c1a5_5f1e_u64);
    let mut velocity = classifier.params.zeros_like();
    let mut history = Vec::new();
    let mut order: Vec<usize> = (0..train.len()).collect();
    for epoch in 0..config.epochs {
        let learning_rate = config.learning_rate_at(epoch);
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct, mut seen) = (0.0f64, 0usize, 0usize);
        // Batches of one clip would make batch normalisation degenerate; the last short batch is
        // merged into the one before.
        let mut batches: Vec<&[usize]> = order.chunks(config.batch_size).collect();
        if batches.len() > 1 && batches.last().is_some_and(|b| b.len() < 2) {
            batches.pop();
        }
        for indices in batches {
            let starts: Vec<usize> = indices
                .iter()
                .map(|&i| rng.random_range(0..=train.clips[i].shape()[1] - snippet_len))
                .collect();
            let batch = train.batch(indices, &starts, snippet_len);
            let labels: Vec<usize> = indices.iter().map(|&i| train.labels[i]).collect();
            let (logits, cache) = classifier.forward_train(batch.view(), &mut rng);
            let probabilities = softmax_rows(&logits);
            let batch_len = indices.len() as f32;
            let mut d_logits = probabilities.clone();
            for (row, &label) in labels.iter().enumerate() {
                loss_sum -= f64::from(probabilities[[row, label]].max(1e-30).ln());
                d_logits[[row, label]] -= 1.0;
                if argmax(probabilities.row(row).as_slice().expect("contiguous")) == label {
                    correct += 1;
                }
            }
            seen += indices.len();
            d_logits.mapv_inplace(|g| g / batch_len);
            if !loss_sum.is_finite() {
                return Err(MetricsError::invalid(
                    OP,
                    "loss",
                    format!("diverged at epoch {epoch}: non-finite loss"),
                ));
            }
            let grads = classifier.backward(&d_logits, &cache);
            sgd_step(&mut classifier, &grads, &mut velocity, learning_rate, config);
        }
        let validation = validation.map(|v| accuracy(&classifier, v, 256)).transpose()?;
        let report = EpochReport {
            epoch,
            learning_rate,
            loss: loss_sum / seen as f64,
            train_top1: correct as f64 / seen as f64,
            validation,
        };
        let keep_going = progress(&report);
        history.push(report);
        if !keep_going {
            break;
        }
    }
    Ok(TrainOutcome { classifier, history })
}

/// PyTorch's SGD: `g = grad + wd w`, `v = mu v + g`, `w -= lr v`. Edge importance is left at 1 when it
/// is switched off.
fn sgd_step(
    classifier: &mut StgcnClassifier,
    grads: &crate::stgcn::Params,
    velocity: &mut crate::stgcn::Params,
    learning_rate: f32,
    config: &TrainConfig,
) {
    let frozen: Vec<bool> = classifier
        .params
        .named()
        .iter()
        .map(|(name, _, _)| !config.model.edge_importance && name.ends_with(".importance"))
        .collect();
    let grad_slices: Vec<Vec<f32>> = grads.named().into_iter().map(|(_, _, g)| g.to_vec()).collect();
    for (((w, v), g), frozen) in
        classifier.params.slices_mut().into_iter().zip(velocity.slices_mut()).zip(&grad_slices).zip(frozen)
    {
        if frozen {
            continue;
        }
        for ((w, v), &g) in w.iter_mut().zip(v.iter_mut()).zip(g) {
            let g = g + config.weight_decay * *w;
            *v = config.momentum * *v + g;
            *w -= learning_rate * *v;
        }
    }
}

fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// The centre crop start of a clip of `n_frames` frames.
pub fn centre_crop_start(n_frames: usize, snippet_len: usize) -> usize {
    (n_frames - snippet_len) / 2
}

/// Top-1 and top-5 accuracy of `classifier` on the centre crops of `dataset`, in batches.
pub fn accuracy(classifier: &StgcnClassifier, dataset: &ClipDataset, batch_size: usize) -> Result<Accuracy> {
    const OP: &str = "accuracy";
    dataset.check_for(classifier, OP)?;
    if dataset.is_empty() {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    }
    let snippet_len = classifier.config().snippet_len;
    let (mut top1, mut top5) = (0usize, 0usize);
    let all: Vec<usize> = (0..dataset.len()).collect();
    for indices in all.chunks(batch_size.max(1)) {
        let starts: Vec<usize> =
            indices.iter().map(|&i| centre_crop_start(dataset.clips[i].shape()[1], snippet_len)).collect();
        let batch = dataset.batch(indices, &starts, snippet_len);
        let logits = classifier.logits_eval(batch.view());
        for (row, &clip_idx) in indices.iter().enumerate() {
            let label = dataset.labels[clip_idx];
            let row = logits.row(row);
            let better = row.iter().filter(|&&v| v > row[label]).count();
            top1 += usize::from(better == 0);
            top5 += usize::from(better < 5);
        }
    }
    let n = dataset.len() as f64;
    Ok(Accuracy { top1: top1 as f64 / n, top5: top5 as f64 / n, n_clips: dataset.len() })
}

/// Centre crops `(N, C, L, V)` of every clip of a dataset (the real snippets whose statistics FID
/// compares with).
pub fn centre_crops(clips: &[ArrayView3<'_, f32>], snippet_len: usize) -> Result<Array4<f32>> {
    const OP: &str = "centre_crops";
    let Some(first) = clips.first() else {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    };
    let (c, _, v) = first.dim();
    let mut out = Array4::<f32>::zeros((clips.len(), c, snippet_len, v));
    for (clip_idx, clip) in clips.iter().enumerate() {
        let (cc, t, vv) = clip.dim();
        if (cc, vv) != (c, v) || t < snippet_len {
            return Err(MetricsError::invalid(
                OP,
                "clip shape",
                format!("clip {clip_idx} is {:?}; need ({c}, >= {snippet_len}, {v})", clip.shape()),
            ));
        }
        let start = centre_crop_start(t, snippet_len);
        out.index_axis_mut(Axis(0), clip_idx).assign(&clip.slice(s![.., start..start + snippet_len, ..]));
    }
    Ok(out)
}
