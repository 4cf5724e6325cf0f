//! `--dataset ntu:PATH` on a folder of raw `.skeleton` files and on ST-GCN's preprocessed files made from it.
//! NTU RGB+D cannot be redistributed, so the folder is written here: synthetic NTU-25 motions (csgn-data's
//! generator, metres in the camera convention) in the documented text layout (the dataset authors'
//! `read_skeleton_file.m`, github.com/shahroudy/NTURGB-D), named so that the cross-subject split sends
//! performers 1, 2, 4, ... to the training part (the generators) and 3, 6, 7, ... to the validation part (the
//! classifier).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;
use csgn_data::ntu::XSUB_TRAIN_SUBJECTS;
use csgn_data::stgcn::{ImportConfig, import_ntu};
use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_train::data::DataSource;
use xtask::dataset::prepare;
use xtask::options::{DatasetArg, ReproduceOptions, Scale, TableId};
use xtask::plan::ScaleSettings;

/// Training-part (generator) sequences and their length in frames.
const N_TRAIN: usize = 12;
const TRAIN_FRAMES: usize = 80;
/// Validation-part (classifier) sequences and their length.
const N_VAL: usize = 16;
const VAL_FRAMES: usize = 44;

/// Validation performers of the cross-subject benchmark.
const VAL_SUBJECTS: [u16; 4] = [3, 6, 7, 10];

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xtask-ntu-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One `.skeleton` file: a body of 25 joints per frame, with the body and joint fields of the real
/// files (only x, y, z and the tracking state are read back), CRLF line ends like the originals.
fn skeleton_text(data: &ndarray::Array3<f32>, tracking: &ndarray::Array2<u8>) -> String {
    let n_frames = data.dim().1;
    let mut text = format!("{n_frames}\r\n");
    for t in 0..n_frames {
        text.push_str("1\r\n72057594037931101 0 1 1 1 1 0 0.0459797 0.0386830 2\r\n25\r\n");
        for joint in 0..25 {
            let (x, y, z) = (data[[0, t, joint]], data[[1, t, joint]], data[[2, t, joint]]);
            writeln!(
                text,
                "{x:.7} {y:.7} {z:.7} 267.2 235.3 992.5 607.7 -0.417 0.423 -0.571 -0.565 {}\r",
                tracking[[t, joint]]
            )
            .unwrap();
        }
    }
    text
}

/// Writes the raw folder; returns the labels of the validation files in name order.
fn write_raw_folder(dir: &Path) -> Vec<usize> {
    let generator = SynthGenerator::new(SynthConfig::default(), 42);
    let mut val_labels = Vec::new();
    for idx in 0..N_TRAIN + N_VAL {
        let train = idx < N_TRAIN;
        let frames = if train { TRAIN_FRAMES } else { VAL_FRAMES };
        let clip = generator.clip_with_len(idx as u64, frames);
        let performer = if train { XSUB_TRAIN_SUBJECTS[idx % 20] } else { VAL_SUBJECTS[(idx - N_TRAIN) % 4] };
        // Setup and replication vary so that every name is distinct.
        let name = format!("S001C001P{performer:03}R{:03}A{:03}.skeleton", idx + 1, clip.label + 1);
        if !train {
            val_labels.push((name.clone(), clip.label));
        }
        std::fs::write(dir.join(&name), skeleton_text(&clip.data, &clip.tracking)).unwrap();
    }
    val_labels.sort();
    val_labels.into_iter().map(|(_, label)| label).collect()
}

#[test]
fn raw_and_preprocessed_ntu_folders_split_by_subject_and_train() -> Result<()> {
    let raw = temp_dir("raw");
    let val_labels = write_raw_folder(&raw);
    let settings = ScaleSettings::of(Scale::Quick);

    let data = prepare(&DatasetArg::Ntu(raw.clone()), &settings, 1, &raw.join("prepared"))?;
    assert!(data.description.contains("raw NTU RGB+D .skeleton files"), "{}", data.description);
    assert_eq!(data.skeleton.n_joints(), 25);
    assert_eq!(data.skeleton_section.name, "ntu25");
    // Generators get the training part only, cut into windows of the scale's clip length.
    let DataSource::Npy { path, .. } = &data.generator_source else { panic!("{:?}", data.generator_source) };
    let (shape, values) = csgn_data::npy::read_npy(path)?;
    let windows_per_sequence = TRAIN_FRAMES / settings.seq_len;
    assert_eq!(shape, [N_TRAIN * windows_per_sequence, 3, settings.seq_len, 25]);
    // The validation part: every fourth sequence held out for accuracy and the real statistics, the
    // rest trains the classifier, with the file names' action labels.
    assert_eq!(data.held_out.len() + data.classifier_train.len(), N_VAL);
    assert_eq!(data.held_out.len(), N_VAL / 4);
    let expected: Vec<usize> = val_labels.iter().skip(3).step_by(4).copied().collect();
    assert_eq!(data.held_out.labels, expected);
    // Cleaning keeps the motion in metres, finite and within a few metres of the camera.
    assert!(values.iter().all(|v| v.is_finite() && v.abs() < 10.0));

    // ST-GCN's preprocessed cross-subject files made from the same folder give the same split.
    let stgcn = raw.join("stgcn");
    let config = ImportConfig { max_frames: TRAIN_FRAMES, ..ImportConfig::default() };
    import_ntu(&raw, &stgcn, &config, &mut |_, _| {})?;
    let from_stgcn = prepare(&DatasetArg::Ntu(stgcn.clone()), &settings, 1, &raw.join("prepared-stgcn"))?;
    assert!(from_stgcn.description.contains("ST-GCN's preprocessed"), "{}", from_stgcn.description);
    assert_eq!(from_stgcn.held_out.len(), data.held_out.len());
    assert_eq!(from_stgcn.classifier_train.len(), data.classifier_train.len());
    assert!(from_stgcn.key != data.key, "the two folders are different data");

    // The whole command on the raw folder: the classifier trains on the validation part and the first
    // generator steps run (a step budget stops it; the synthetic quick test covers the rest).
    let mut options = ReproduceOptions::new(Scale::Quick, raw.join("repro"));
    options.dataset = DatasetArg::Ntu(raw.clone());
    options.tables = vec![TableId::Table2];
    options.progress = false;
    options.max_steps = Some(2);
    let outcome = xtask::reproduce(&options)?;
    assert!(!outcome.complete);
    assert_eq!(outcome.trained_steps, 2);
    assert!(outcome.plan_text.contains(&format!("ntu:{}", raw.display())), "{}", outcome.plan_text);
    let classifier_records: Vec<_> = std::fs::read_dir(raw.join("repro/classifier"))?.collect();
    assert_eq!(classifier_records.len(), 1, "one classifier, trained on the NTU validation part");

    let _ = std::fs::remove_dir_all(&raw);
    Ok(())
}

#[test]
fn a_folder_without_ntu_files_is_a_clear_error() {
    let dir = temp_dir("empty");
    std::fs::write(dir.join("notes.txt"), "nothing here").unwrap();
    let settings = ScaleSettings::of(Scale::Quick);
    let err = prepare(&DatasetArg::Ntu(dir.clone()), &settings, 1, &dir.join("prepared")).unwrap_err();
    let text = format!("{err:#}");
    assert!(text.contains(&dir.display().to_string()) && text.contains(".skeleton"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
