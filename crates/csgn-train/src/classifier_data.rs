//! The evaluation classifier's data (paper section 6.1): labelled clips that no generator trains on,
//! split into the classifier's training clips and held-out clips (its accuracy, and the real
//! statistics of FID). `csgn classifier train` and `csgn eval` split a [`DataSpec`] with
//! [`classifier_split`]; [`synthetic_clip_set`] is the labelled synthetic data of both and of
//! `cargo xtask reproduce`.
//!
//! ```
//! use csgn_train::classifier_data::{DataSpec, SplitSettings, classifier_split};
//!
//! let spec: DataSpec = "synthetic".parse().unwrap();
//! let settings = SplitSettings { seed: 1, clips: 8, frames: 40 };
//! let split = classifier_split(&spec, &settings, 32)?;
//! assert_eq!((split.train.len(), split.held_out.len()), (8, 24)); // at least 24 held out
//! assert_eq!(split.train.clips[0].shape(), &[3, 40, 25]);
//! # Ok::<(), csgn_train::TrainError>(())
//! ```

use std::path::{Path, PathBuf};
use std::str::FromStr;

use csgn_data::npy;
use csgn_data::ntu::Part;
use csgn_data::stgcn::StgcnDataset;
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_metrics::ClipDataset;
use ndarray::{Array3, ArrayView3, s};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// A [`TrainError::ClassifierData`].
fn invalid(message: String) -> TrainError {
    TrainError::ClassifierData { message }
}

/// A [`TrainError::Data`]: `context`, then the data error.
fn data(context: String, source: csgn_data::DataError) -> TrainError {
    TrainError::Data { context, source }
}

/// Labelled data for the classifier: `synthetic`, `synthetic-clean`, `ntu:DIR` or `npy:FILE`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum DataSpec {
    /// The embedded synthetic NTU-25 actions, with sensor-like jitter and joint dropouts.
    Synthetic,
    /// The same actions without the sensor noise: what generators trained on the synthetic sources
    /// with `noise = false` (every `cargo xtask reproduce` generator) learn from, so the right
    /// reference for their motion statistics (the jitter alone multiplies the joints' acceleration).
    SyntheticClean,
    /// An ST-GCN-style folder (`val_data.npy`, `val_label.pkl`).
    Ntu(PathBuf),
    /// `PREFIX_data.npy` with `PREFIX_label.pkl` beside it.
    Npy(PathBuf),
}

impl FromStr for DataSpec {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<DataSpec, String> {
        match text {
            "synthetic" => return Ok(DataSpec::Synthetic),
            "synthetic-clean" => return Ok(DataSpec::SyntheticClean),
            _ => {}
        }
        match text.split_once(':') {
            Some(("ntu", path)) if !path.is_empty() => Ok(DataSpec::Ntu(PathBuf::from(path))),
            Some(("npy", path)) if !path.is_empty() => Ok(DataSpec::Npy(PathBuf::from(path))),
            _ => Err(format!("`{text}` is not one of synthetic, synthetic-clean, ntu:DIR, npy:FILE")),
        }
    }
}

impl std::fmt::Display for DataSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DataSpec::Synthetic => write!(f, "synthetic"),
            DataSpec::SyntheticClean => write!(f, "synthetic-clean"),
            DataSpec::Ntu(path) => write!(f, "ntu:{}", path.display()),
            DataSpec::Npy(path) => write!(f, "npy:{}", path.display()),
        }
    }
}

/// How a [`DataSpec`] is split: its seed and, for the synthetic data, its size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitSettings {
    /// The seed of the synthetic data and of the held-out choice.
    pub seed: u64,
    /// Synthetic training clips (a quarter as many, at least 24, are held out).
    pub clips: usize,
    /// Frames per synthetic clip.
    pub frames: usize,
}

/// The classifier's training clips and held-out clips of a [`DataSpec`].
#[derive(Debug, Clone)]
pub struct ClassifierSplit {
    /// What the classifier trains on.
    pub train: ClipDataset,
    /// What its accuracy is measured on, and what the real FID statistics come from.
    pub held_out: ClipDataset,
}

/// Synthetic clip indices of the classifier (as `csgn data synth --role classifier`) and its held-out set.
const CLASSIFIER_OFFSET: u64 = 1 << 40;
const HELD_OUT_OFFSET: u64 = (1 << 40) + (1 << 39);

/// Labelled synthetic clips: clips `first_clip .. first_clip + n_clips` of the synthetic NTU-25 action
/// data of `config` and `seed`, `n_frames` frames each, labelled by their action (the classifier data
/// of `csgn classifier train`, `cargo xtask reproduce` and the tests).
pub fn synthetic_clip_set(
    name: &str,
    config: SynthConfig,
    seed: u64,
    first_clip: u64,
    n_clips: usize,
    n_frames: usize,
) -> Result<ClipDataset> {
    let (clips, labels) = SynthGenerator::new(config, seed).labelled_clips(first_clip, n_clips, n_frames);
    Ok(ClipDataset::new(name, clips, labels, SynthAction::COUNT)?)
}

/// Splits labelled clips into training and held-out sets: a seeded fifth (at least one) is held out.
fn hold_out_fifth(
    name: &str,
    clips: Vec<Array3<f32>>,
    labels: Vec<usize>,
    seed: u64,
) -> Result<ClassifierSplit> {
    if clips.len() < 3 {
        return Err(invalid(format!(
            "{name}: {} usable sequences; the classifier needs at least 3",
            clips.len()
        )));
    }
    let n_classes = labels.iter().max().map_or(0, |&l| l + 1);
    let mut order: Vec<usize> = (0..clips.len()).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6e1d_0f57));
    let n_held = (clips.len() / 5).max(1);
    let mut held = order[..n_held].to_vec();
    let mut train = order[n_held..].to_vec();
    held.sort_unstable();
    train.sort_unstable();
    let pick = |indices: &[usize]| -> (Vec<Array3<f32>>, Vec<usize>) {
        indices.iter().map(|&i| (clips[i].clone(), labels[i])).unzip()
    };
    let (train_clips, train_labels) = pick(&train);
    let (held_clips, held_labels) = pick(&held);
    Ok(ClassifierSplit {
        train: ClipDataset::new(format!("{name}/train"), train_clips, train_labels, n_classes)?,
        held_out: ClipDataset::new(format!("{name}/held-out"), held_clips, held_labels, n_classes)?,
    })
}

/// The label file beside `PREFIX_data.npy`: `PREFIX_label.pkl`.
fn label_path_of(data: &Path) -> Result<PathBuf> {
    let name = data.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let Some(prefix) = name.strip_suffix("_data.npy") else {
        return Err(invalid(format!(
            "{}: expected a file named PREFIX_data.npy with PREFIX_label.pkl beside it",
            data.display()
        )));
    };
    Ok(data.with_file_name(format!("{prefix}_label.pkl")))
}

/// Reads `PREFIX_data.npy` ((N, C, T, V) or (N, C, T, V, M), body 0) into sequences without their zero
/// padding, with the labels of `PREFIX_label.pkl`.
fn read_labelled_npy(path: &Path) -> Result<(Vec<Array3<f32>>, Vec<usize>)> {
    let labels_path = label_path_of(path)?;
    let (shape, values) =
        npy::read_npy(path).map_err(|e| data(format!("cannot read {}", path.display()), e))?;
    let (n, c, t, v, m) = match shape[..] {
        [n, c, t, v] => (n, c, t, v, 1),
        [n, c, t, v, m] => (n, c, t, v, m),
        _ => {
            return Err(invalid(format!(
                "{}: shape {shape:?} is not (N, C, T, V) or (N, C, T, V, M)",
                path.display()
            )));
        }
    };
    let all = ndarray::Array5::from_shape_vec((n, c, t, v, m), values)
        .map_err(|e| invalid(format!("{}: shape {shape:?}: {e}", path.display())))?;
    let (_, labels) = npy::read_stgcn_labels(&labels_path)
        .map_err(|e| data(format!("cannot read the labels {}", labels_path.display()), e))?;
    if labels.len() != n {
        return Err(invalid(format!(
            "{}: {} labels for the {n} sequences of {}",
            labels_path.display(),
            labels.len(),
            path.display()
        )));
    }
    let labels = labels
        .into_iter()
        .map(|l| {
            usize::try_from(l)
                .map_err(|e| invalid(format!("{}: negative label {l}: {e}", labels_path.display())))
        })
        .collect::<Result<Vec<_>>>()?;
    let sequences = (0..n)
        .map(|i| {
            let body = all.slice(s![i, .., .., .., 0]);
            let valid = csgn_data::preprocess::valid_frames(body);
            body.slice(s![.., ..valid, ..]).to_owned()
        })
        .collect();
    Ok((sequences, labels))
}

/// The classifier's training and held-out clips of `spec` (see `csgn classifier train --help`).
pub fn classifier_split(
    spec: &DataSpec,
    settings: &SplitSettings,
    snippet_len: usize,
) -> Result<ClassifierSplit> {
    match spec {
        DataSpec::Synthetic | DataSpec::SyntheticClean => {
            if settings.frames < snippet_len {
                return Err(invalid(format!(
                    "--frames {} is shorter than the classifier's {snippet_len}-frame input",
                    settings.frames
                )));
            }
            let held = (settings.clips / 4).max(24);
            let (config, name) = match spec {
                DataSpec::SyntheticClean => (SynthConfig::clean(), "synthetic-clean"),
                _ => (SynthConfig::default(), "synthetic"),
            };
            let set = |part: &str, offset, n| {
                synthetic_clip_set(
                    &format!("{name}/{part}"),
                    config.clone(),
                    settings.seed,
                    offset,
                    n,
                    settings.frames,
                )
            };
            Ok(ClassifierSplit {
                train: set("classifier", CLASSIFIER_OFFSET, settings.clips)?,
                held_out: set("held-out", HELD_OUT_OFFSET, held)?,
            })
        }
        DataSpec::Ntu(dir) => {
            let dataset = StgcnDataset::open_part(dir, Part::Val)
                .map_err(|e| data(format!("cannot open the val part of {}", dir.display()), e))?;
            let mut clips = Vec::with_capacity(dataset.len());
            let mut labels = Vec::with_capacity(dataset.len());
            for idx in 0..dataset.len() {
                let body = dataset.body(idx, 0).map_err(TrainError::DataFile)?;
                if body.shape()[1] >= snippet_len {
                    clips.push(body);
                    labels.push(dataset.labels()[idx]);
                }
            }
            hold_out_fifth(&spec.to_string(), clips, labels, settings.seed)
        }
        DataSpec::Npy(path) => {
            let (sequences, labels) = read_labelled_npy(path)?;
            let views: Vec<ArrayView3<'_, f32>> = sequences.iter().map(|s| s.view()).collect();
            let n_classes = labels.iter().max().map_or(0, |&l| l + 1);
            let halves = ClipDataset::second_halves(spec.to_string(), &views, labels, n_classes)?;
            let (clips, labels): (Vec<_>, Vec<_>) = halves
                .clips
                .into_iter()
                .zip(halves.labels)
                .filter(|(clip, _)| clip.shape()[1] >= snippet_len)
                .unzip();
            hold_out_fifth(&spec.to_string(), clips, labels, settings.seed)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{ClipDataset, DataSpec, SplitSettings, classifier_split, synthetic_clip_set};
    use csgn_data::synth::SynthConfig;
    use ndarray::s;
    use std::path::PathBuf;

    #[test]
    fn specs_parse_and_print_back() {
        for text in ["synthetic", "synthetic-clean", "ntu:data/ntu/xsub", "npy:data/synth/train_data.npy"] {
            let spec: DataSpec = text.parse().unwrap();
            assert_eq!(spec.to_string(), text);
        }
        assert_eq!("ntu:d".parse::<DataSpec>().unwrap(), DataSpec::Ntu(PathBuf::from("d")));
        let error = "npy:".parse::<DataSpec>().unwrap_err();
        assert_eq!(error, "`npy:` is not one of synthetic, synthetic-clean, ntu:DIR, npy:FILE");
    }

    #[test]
    fn the_clean_split_is_the_noisy_one_without_its_jitter() {
        let settings = SplitSettings { seed: 1, clips: 8, frames: 40 };
        let noisy = classifier_split(&DataSpec::Synthetic, &settings, 32).unwrap();
        let clean = classifier_split(&DataSpec::SyntheticClean, &settings, 32).unwrap();
        assert_eq!(noisy.held_out.labels, clean.held_out.labels, "the same clips and actions");
        assert!(clean.held_out.name.starts_with("synthetic-clean/"), "{}", clean.held_out.name);
        // Mean squared second difference of every coordinate: the jitter dominates it.
        let acceleration = |set: &ClipDataset| -> f64 {
            let (mut sum, mut n) = (0.0, 0usize);
            for clip in &set.clips {
                for t in 1..clip.shape()[1] - 1 {
                    let a = &clip.slice(s![.., t + 1, ..]) - &(2.0 * &clip.slice(s![.., t, ..]))
                        + clip.slice(s![.., t - 1, ..]);
                    sum += a.iter().map(|&v| f64::from(v * v)).sum::<f64>();
                    n += a.len();
                }
            }
            sum / n as f64
        };
        let (a_noisy, a_clean) = (acceleration(&noisy.held_out), acceleration(&clean.held_out));
        assert!(a_noisy > 2.0 * a_clean, "noisy {a_noisy} against clean {a_clean}");
    }

    #[test]
    fn npy_data_holds_out_a_seeded_fifth_of_the_second_halves() {
        let dir = std::env::temp_dir().join(format!("csgn-train-classifier-data-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Ten labelled sequences of 70 frames: second halves of 35 frames.
        let set = synthetic_clip_set("s", SynthConfig::default(), 3, 0, 10, 70).unwrap();
        let views: Vec<_> = set.clips.iter().map(|c| c.view()).collect();
        let stacked = ndarray::stack(ndarray::Axis(0), &views).unwrap();
        let data = dir.join("seq_data.npy");
        csgn_data::npy::write_array(&data, &stacked).unwrap();
        let labels: Vec<i64> = set.labels.iter().map(|&l| l as i64).collect();
        let names: Vec<String> = (0..10).map(|i| format!("s{i}")).collect();
        csgn_data::npy::write_stgcn_labels(dir.join("seq_label.pkl"), &names, &labels).unwrap();
        let settings = SplitSettings { seed: 5, clips: 0, frames: 0 };
        let split = classifier_split(&DataSpec::Npy(data.clone()), &settings, 32).unwrap();
        assert_eq!((split.train.len(), split.held_out.len()), (8, 2));
        assert!(split.train.clips.iter().chain(&split.held_out.clips).all(|c| c.shape() == [3, 35, 25]));
        // The same seed gives the same split; every sequence is in exactly one part.
        let again = classifier_split(&DataSpec::Npy(data.clone()), &settings, 32).unwrap();
        assert_eq!(again.held_out.clips, split.held_out.clips);
        let second_halves: Vec<_> =
            set.clips.iter().map(|c| c.slice(ndarray::s![.., 35.., ..]).to_owned()).collect();
        for clip in split.train.clips.iter().chain(&split.held_out.clips) {
            assert_eq!(second_halves.iter().filter(|h| *h == clip).count(), 1);
        }
        // Too short for the snippet: nothing usable, an error naming the data.
        let error = classifier_split(&DataSpec::Npy(data), &settings, 40).unwrap_err().to_string();
        assert!(error.contains("0 usable sequences; the classifier needs at least 3"), "{error}");
        let error = classifier_split(&DataSpec::Npy(dir.join("x.npy")), &settings, 32).unwrap_err();
        assert!(error.to_string().contains("expected a file named PREFIX_data.npy"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
