//! Action labels of a `.npy` training file for conditional training, from the label files this
//! workspace writes beside its data: `csgn data convert-ntu`'s `{part}_label.json` (format
//! `csgn-ntu/1`: one label per sample; NTU RGB+D names its actions `A001` to `A120`, so the classes
//! here are those names, 60 or 120 of them as the labels need) and `csgn data synth`'s
//! `PREFIX_label.json` (format `csgn-synth/1`: class names, a label per sample and, for long
//! choreographies, per frame).
//!
//! ```
//! use csgn_train::labels::ntu_class_names;
//! assert_eq!(ntu_class_names(&[0, 59])[..2], ["A001", "A002"]);
//! assert_eq!(ntu_class_names(&[0, 59]).len(), 60);
//! assert_eq!(ntu_class_names(&[61]).len(), 120);
//! ```

use std::path::Path;

use csgn_data::stgcn::LabelFile;
use csgn_data::synth::SynthLabelFile;
use ndarray::Array2;

use crate::data::FrameLabels;
use crate::error::{Result, TrainError};

/// NTU RGB+D's action names `A001`, `A002`, ...: 60 (NTU RGB+D) when every label is below 60, else
/// 120 (NTU RGB+D 120).
pub fn ntu_class_names(labels: &[usize]) -> Vec<String> {
    let n = if labels.iter().all(|&l| l < 60) { 60 } else { 120 };
    (1..=n).map(|a| format!("A{a:03}")).collect()
}

fn label_error(path: &Path, message: String) -> TrainError {
    TrainError::BadData { op: "data.labels", message: format!("{}: {message}", path.display()) }
}

/// The label of every frame of each sample: `(per-sample frame labels, class names)`; a sample
/// without per-frame labels has its one label at every frame.
fn read_sample_labels(path: &Path, lengths: &[usize]) -> Result<(Vec<Vec<usize>>, Vec<String>)> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, "read the label file", &e))?;
    let format = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v.get("format").and_then(|f| f.as_str()).map(str::to_string))
        .unwrap_or_default();
    let (labels, frame_labels, classes) = match format.as_str() {
        "csgn-ntu/1" => {
            let file = LabelFile::read(path).map_err(|e| label_error(path, e.to_string()))?;
            let classes = ntu_class_names(&file.labels);
            (file.labels, Vec::new(), classes)
        }
        SynthLabelFile::FORMAT => {
            let file = SynthLabelFile::read(path).map_err(|e| label_error(path, e.to_string()))?;
            (file.labels, file.frame_labels, file.classes)
        }
        _ => {
            return Err(label_error(
                path,
                "is neither a csgn-ntu/1 nor a csgn-synth/1 label file (csgn data convert-ntu and csgn data synth \
                 write them)"
                    .into(),
            ));
        }
    };
    if labels.len() != lengths.len() {
        return Err(label_error(path, format!("{} labels for {} samples", labels.len(), lengths.len())));
    }
    if let Some((i, &bad)) = labels.iter().enumerate().find(|&(_, &l)| l >= classes.len()) {
        return Err(label_error(
            path,
            format!("sample {i} has label {bad}, not below the {} classes", classes.len()),
        ));
    }
    let per_frame = lengths
        .iter()
        .enumerate()
        .map(|(i, &len)| match frame_labels.get(i) {
            Some(frames) if frames.len() < len => Err(label_error(
                path,
                format!("sample {i} has {} frame labels for {len} frames", frames.len()),
            )),
            Some(frames) => Ok(frames[..len].to_vec()),
            None => Ok(vec![labels[i]; len]),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((per_frame, classes))
}

/// The frame labels `(N, seq_len)` of the training windows that [`crate::data::raw_clips`] cuts from
/// samples of `lengths` frames (consecutive windows of `seq_len` frames, a remainder dropped), read
/// from the label file `path`.
pub fn window_labels(path: &Path, lengths: &[usize], seq_len: usize) -> Result<FrameLabels> {
    let (per_frame, classes) = read_sample_labels(path, lengths)?;
    let n_windows: usize = lengths.iter().map(|len| len / seq_len.max(1)).sum();
    let mut labels = Array2::zeros((n_windows, seq_len));
    let mut slot = 0;
    for frames in &per_frame {
        for window in frames.chunks_exact(seq_len.max(1)) {
            labels.row_mut(slot).iter_mut().zip(window).for_each(|(out, &label)| *out = label);
            slot += 1;
        }
    }
    Ok(FrameLabels { labels, classes })
}
