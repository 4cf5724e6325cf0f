//! Training the ST-GCN classifier with ST-GCN's own NTU recipe (`config/st_gcn/ntu-xsub/train.yaml` in
//! github.com/yysijie/st-gcn): SGD with momentum 0.9,
//! learning rate 0.1 decayed by 0.1 at chosen epochs, weight decay 1e-4, random 32-frame crops.
//! The gradients come from csgn-nn's autodiff of the mean cross-entropy, the updates from csgn-nn's
//! [`Sgd`] (PyTorch's rule).

use csgn_nn::grad;
use csgn_nn::nn::Module;
use csgn_nn::optim::{Optimizer, Sgd, SgdConfig};
use ndarray::{Array3, Array4, ArrayView1, ArrayView3, Axis, s};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cache::Fnv1a;
use crate::error::{MetricsError, Result, first_non_finite};
use crate::stgcn::{StgcnClassifier, StgcnConfig};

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

    /// A 16-hex-digit fingerprint of the data (FNV-1a of the class count, then every clip's shape,
    /// values and label, in order; the name is left out).
    pub fn fingerprint(&self) -> String {
        let mut hash = Fnv1a::new();
        hash.write(&(self.n_classes as u64).to_le_bytes());
        for (clip, &label) in self.clips.iter().zip(&self.labels) {
            for &d in clip.shape() {
                hash.write(&(d as u64).to_le_bytes());
            }
            for &value in clip.iter() {
                hash.write(&value.to_le_bytes());
            }
            hash.write(&(label as u64).to_le_bytes());
        }
        hash.hex()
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

/// Top-1 and top-5 accuracy, of a classifier on held-out clips ([`accuracy`]) or of labelled
/// generated samples ([`crate::conditional::recognition_accuracy`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    /// Fraction of clips whose most probable class is right.
    pub top1: f64,
    /// Fraction of clips whose right class is among the 5 most probable.
    pub top5: f64,
    /// The number of clips (or samples).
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

/// What a classifier records of its training, stored in its checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    /// The recipe.
    pub recipe: TrainConfig,
    /// The training data's name ([`ClipDataset::name`]).
    pub data: String,
    /// [`ClipDataset::fingerprint`] of the training data.
    pub data_fingerprint: String,
    /// Training clips.
    pub n_clips: usize,
    /// Epochs run (fewer than the recipe's when the progress callback stopped training).
    pub epochs_run: usize,
    /// What the caller adds about the data (`csgn classifier train`: the data spec and split, which
    /// `csgn eval` rebuilds its real clips from); JSON null when nothing was added.
    #[serde(default)]
    pub source: serde_json::Value,
}

/// The classifier and its training history.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The trained classifier (in eval mode, with its [`TrainingRecord`]).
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
    // PyTorch's SGD, which ST-GCN trains with: g = grad + wd w, v = mu v + g, w -= lr v.
    let mut sgd = Sgd::new(
        classifier.parameters(),
        SgdConfig {
            lr: f64::from(config.learning_rate),
            momentum: f64::from(config.momentum),
            dampening: 0.0,
            weight_decay: f64::from(config.weight_decay),
            nesterov: false,
        },
    );
    let mut history = Vec::new();
    let mut order: Vec<usize> = (0..train.len()).collect();
    for epoch in 0..config.epochs {
        let learning_rate = config.learning_rate_at(epoch);
        sgd.set_lr(f64::from(learning_rate));
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct, mut seen) = (0.0f64, 0usize, 0usize);
        // Batches of one clip would make batch normalisation degenerate; the last short batch is
        // merged into the one before.
        let mut batches: Vec<&[usize]> = order.chunks(config.batch_size).collect();
        if batches.len() > 1 && batches.last().is_some_and(|b| b.len() < 2) {
            batches.pop();
        }
        classifier.set_training(true);
        for indices in batches {
            let starts: Vec<usize> = indices
                .iter()
                .map(|&i| rng.random_range(0..=train.clips[i].shape()[1] - snippet_len))
                .collect();
            let batch = train.batch(indices, &starts, snippet_len);
            let labels: Vec<usize> = indices.iter().map(|&i| train.labels[i]).collect();
            let (_, logits) = classifier.forward(batch.view(), Some(&mut rng));
            let loss = logits.cross_entropy(&labels).expect("the dataset checks its labels");
            loss_sum += f64::from(loss.item()) * indices.len() as f64;
            if !loss_sum.is_finite() {
                return Err(MetricsError::invalid(
                    OP,
                    "loss",
                    format!("diverged at epoch {epoch}: non-finite loss"),
                ));
            }
            let logit_values = logits.view();
            for (row, &label) in labels.iter().enumerate() {
                let row = logit_values.index_axis(Axis(0), row);
                if argmax(row.as_slice().expect("contiguous logits")) == label {
                    correct += 1;
                }
            }
            seen += indices.len();
            let parameters = classifier.parameter_tensors();
            let grads: Vec<_> = grad(&[loss], &parameters, None, false)
                .into_iter()
                .zip(&parameters)
                .map(|(g, p)| g.unwrap_or_else(|| csgn_nn::Tensor::zeros(p.shape())))
                .collect();
            sgd.step(&grads);
        }
        classifier.set_training(false);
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
    classifier.set_training_record(Some(TrainingRecord {
        recipe: config.clone(),
        data: train.name.clone(),
        data_fingerprint: train.fingerprint(),
        n_clips: train.len(),
        epochs_run: history.len(),
        source: serde_json::Value::Null,
    }));
    Ok(TrainOutcome { classifier, history })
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

/// How many classes score strictly higher than `label` in one row of class scores (logits or
/// probabilities): 0 means top-1, below 5 top-5. A tie counts in the label's favour. The ranking of
/// [`accuracy`] and of [`crate::conditional::recognition_accuracy`].
pub(crate) fn classes_ranked_above<F: PartialOrd>(scores: ArrayView1<'_, F>, label: usize) -> usize {
    scores.iter().filter(|&v| *v > scores[label]).count()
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
            let above = classes_ranked_above(logits.row(row), label);
            top1 += usize::from(above == 0);
            top5 += usize::from(above < 5);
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
