//! The data of a reproduction, split so that the generators and the evaluation classifier never share
//! a clip (paper section 6.1): the generators' training clips, the classifier's training clips, and
//! held-out clips for the classifier's accuracy and the real-data statistics of FID.
//!
//! The classifier, the real statistics, the calibration rows, the sample diagnostics and the figures
//! all work on joint positions; [`EvalSpace`] maps the generators' channels to them (the identity for
//! positions, forward kinematics for MikuMikuDance quaternions).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use csgn_data::loader::{MotionSource, StgcnSource, samples_from_bvh_files};
use csgn_data::ntu::{Benchmark, NtuSkeleton, Part, list_skeleton_files};
use csgn_data::preprocess::{CleanConfig, clean_sequence};
use csgn_data::stgcn::StgcnDataset;
use csgn_data::synth::{SynthAction, SynthConfig};
use csgn_graph::Skeleton;
use csgn_metrics::ClipDataset;
use csgn_mmd::{DatasetIndex, MMD46_N_JOINTS};
use csgn_train::classifier_data::synthetic_clip_set;
use csgn_train::config::SkeletonSection;
use csgn_train::data::DataSource;
use csgn_train::generate::write_npy;
use ndarray::{Array2, Array3, Array4, ArrayView3, Axis, s, stack};

use crate::options::DatasetArg;
use crate::plan::{CHOREOGRAPHY_FRAMES, ScaleSettings, config_hash};

/// Frames of every synthetic classifier clip (random 32-frame crops are taken in training).
pub const CLASSIFIER_CLIP_FRAMES: usize = 44;

/// BVH positions are multiplied by this (centimetres to metres).
pub const BVH_SCALE: f64 = 0.01;

/// Metres per MikuMikuDance model unit (the usual 8 cm, the default import scale of Blender's
/// mmd_tools), so that the calibration rows' jitter and the diagnostics are in metres.
pub const MMD_METRES_PER_UNIT: f32 = 0.08;

/// How clips in the generators' channels become the joint positions `(3, T, V)` that the evaluation
/// classifier, the real statistics, the calibration rows, the sample diagnostics and the figures see.
#[derive(Debug, Clone)]
pub enum EvalSpace {
    /// The generators train on positions: nothing to do.
    Positions,
    /// The generators train on mmd46 quaternions `(4, T, 46)` as the paper does on MikuDance (preset
    /// paper-miku's 4 output channels); positions are csgn-mmd's forward kinematics with the converted
    /// folder's rest offsets, the root joint held at the origin (a generator has no root-translation
    /// channel, so real clips drop theirs too), times [`MMD_METRES_PER_UNIT`].
    Mmd46(Box<DatasetIndex>),
}

impl EvalSpace {
    /// Channels of the generators' clips: 3 or 4.
    pub fn generator_channels(&self) -> usize {
        match self {
            EvalSpace::Positions => 3,
            EvalSpace::Mmd46(_) => 4,
        }
    }

    /// One sequence `(C, T, V)` in the generators' channels as positions `(3, T, V)`.
    pub fn sequence(&self, sequence: ArrayView3<'_, f32>) -> Result<Array3<f32>> {
        match self {
            EvalSpace::Positions => Ok(sequence.to_owned()),
            EvalSpace::Mmd46(index) => {
                let (c, t, v) = sequence.dim();
                if c != 4 || v != MMD46_N_JOINTS {
                    bail!(
                        "mmd46 forward kinematics: a sequence has shape ({c}, {t}, {v}), expected (4, T, 46)"
                    );
                }
                let centre = Array2::<f32>::zeros((3, t));
                let positions = index.forward_kinematics(sequence, centre.view())?;
                Ok(positions.mapv(|p| p * MMD_METRES_PER_UNIT))
            }
        }
    }

    /// Clips `(N, C, T, V)` in the generators' channels as positions `(N, 3, T, V)`.
    pub fn clips(&self, clips: Array4<f32>) -> Result<Array4<f32>> {
        if matches!(self, EvalSpace::Positions) {
            return Ok(clips);
        }
        let sequences =
            clips.outer_iter().map(|clip| self.sequence(clip)).collect::<Result<Vec<Array3<f32>>>>()?;
        let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
        Ok(stack(Axis(0), &views)?)
    }
}

/// The prepared data.
#[derive(Debug, Clone)]
pub struct PreparedData {
    /// A key naming the data and its split (cache keys of the real statistics).
    pub key: String,
    /// One line for the report.
    pub description: String,
    /// The skeleton.
    pub skeleton: Skeleton,
    /// The skeleton as csgn-train's configuration names it.
    pub skeleton_section: SkeletonSection,
    /// The generators' training clips.
    pub generator_source: DataSource,
    /// The classifier's training clips (never seen by a generator).
    pub classifier_train: ClipDataset,
    /// The held-out clips: classifier accuracy, and the real statistics unless
    /// `statistics_clips` is set.
    pub held_out: ClipDataset,
    /// Real clips whose centre snippets give the real statistics of FID, where they are not the
    /// held-out clips (the synthetic choreographies).
    pub statistics_clips: Option<Vec<Array3<f32>>>,
    /// Notes on how the data differs from the paper's.
    pub notes: Vec<String>,
    /// Where the calibration rows' long real sequences come from ([`crate::calibration`]).
    pub calibration: CalibrationSource,
    /// How the generators' clips become positions (the classifier's clips and the held-out clips are
    /// positions already).
    pub space: EvalSpace,
    /// What the report says under its first table about the data (small real sets), if anything.
    pub table_note: Option<String>,
}

/// Where the calibration rows' held-out real long sequences come from.
#[derive(Debug, Clone)]
pub enum CalibrationSource {
    /// csgn-data's long synthetic choreographies from this seed (a split of its own).
    Synthetic {
        /// The generator seed.
        seed: u64,
    },
    /// The held-out sequences of a dataset (their longest are used).
    HeldOut(Vec<Array3<f32>>),
}

/// Prepares the data of `dataset` for `settings`, writing `.npy` files of real data into `data_dir`.
pub fn prepare(
    dataset: &DatasetArg,
    settings: &ScaleSettings,
    seed: u64,
    data_dir: &Path,
) -> Result<PreparedData> {
    match dataset {
        DatasetArg::Synthetic => Ok(synthetic(settings, seed)?),
        DatasetArg::Ntu(path) => ntu(path, settings, seed, data_dir),
        DatasetArg::Bvh(dir) => bvh(dir, settings, seed, data_dir),
        DatasetArg::Mmd(dir) => mmd(dir, settings, seed, data_dir),
    }
}

/// Labelled synthetic clips for the classifier and the real statistics. They are clean (no sensor
/// jitter or dropouts) like the generators' training clips, so that generators, classifier and real
/// statistics see one distribution and the speed diagnostics compare like with like (the default
/// jitter of 4 mm per coordinate and frame alone moves a joint about 9 mm per frame, half the clean
/// motion's mean of about 17 mm).
fn synthetic_clips(name: &str, seed: u64, n_clips: usize) -> Result<ClipDataset> {
    Ok(synthetic_clip_set(name, SynthConfig::clean(), seed, 0, n_clips, CLASSIFIER_CLIP_FRAMES)?)
}

fn synthetic(settings: &ScaleSettings, seed: u64) -> Result<PreparedData> {
    // Three synthetic datasets from three derived seeds: the generators', the classifier's and the
    // held-out clips.
    let (generator_seed, classifier_seed, held_out_seed) =
        (seed.wrapping_add(7), seed.wrapping_add(100), seed.wrapping_add(200));
    let classifier_train =
        synthetic_clips("synth-classifier-train", classifier_seed, settings.classifier_clips)?;
    let held_out = synthetic_clips("synth-held-out", held_out_seed, settings.real_clips)?;
    let long = settings.long_choreographies;
    let (generator_source, statistics_clips) = if long {
        let source = DataSource::SyntheticLong {
            n_clips: settings.generator_clips,
            seed: generator_seed,
            noise: false,
            choreography_frames: CHOREOGRAPHY_FRAMES,
        };
        // The real statistics: as many held-out choreography windows as held-out clips, from the
        // held-out seed, so that no generator window is among them.
        let windows = csgn_train::data::synthetic_choreography_windows(
            settings.real_clips,
            held_out_seed,
            false,
            CHOREOGRAPHY_FRAMES,
            CLASSIFIER_CLIP_FRAMES,
        )?;
        (source, Some(windows.outer_iter().map(|w| w.to_owned()).collect()))
    } else {
        (
            DataSource::Synthetic { n_clips: settings.generator_clips, seed: generator_seed, noise: false },
            None,
        )
    };
    let generator_data = if long {
        format!(
            "{} generator windows of {} frames cut from choreographies of {CHOREOGRAPHY_FRAMES} frames in which \
             the action changes every 2.5 to 6 s (seed {generator_seed}; the real statistics come from held-out \
             choreographies too)",
            settings.generator_clips, settings.seq_len
        )
    } else {
        format!(
            "{} generator clips of {} frames (seed {generator_seed})",
            settings.generator_clips, settings.seq_len
        )
    };
    Ok(PreparedData {
        key: format!("synthetic-s{seed}-n{}{}", settings.real_clips, if long { "-long" } else { "" }),
        description: format!(
            "the embedded synthetic NTU-25 action data of csgn-data ({} actions): {generator_data}, {} \
             classifier clips and {} held-out clips of {CLASSIFIER_CLIP_FRAMES} frames (seeds {classifier_seed} \
             and {held_out_seed})",
            SynthAction::COUNT,
            settings.classifier_clips,
            settings.real_clips
        ),
        skeleton: Skeleton::ntu25(),
        skeleton_section: SkeletonSection { name: "ntu25".into() },
        generator_source,
        classifier_train,
        held_out,
        statistics_clips,
        notes: {
            let mut notes = vec![
                "Synthetic NTU-25 actions (procedural motion, no sensor noise) stand in for NTU-RGB+D: the \
                 numbers are comparable between rows of a table, not with the paper's values."
                    .to_string(),
            ];
            if long {
                notes.push(
                    "Every generator trains on windows of long choreographies in which the action changes every \
                     2.5 to 6 s through a 0.5 s blend, the real statistics come from held-out choreographies and \
                     the calibration rows are choreographies too: a generator that freezes or repeats one action \
                     over a long sequence is not doing what the data does, which the ensemble and time columns \
                     measure (the paper's long-sequence claim). The paper trains on NTU-RGB+D's single-action \
                     clips."
                        .to_string(),
                );
            }
            notes
        },
        calibration: CalibrationSource::Synthetic {
            seed: seed.wrapping_add(crate::calibration::SEQUENCE_SEED_OFFSET),
        },
        space: EvalSpace::Positions,
        table_note: None,
    })
}

/// Labelled sequences of one role.
struct Labelled {
    sequences: Vec<Array3<f32>>,
    labels: Vec<usize>,
}

/// Cuts sequences into consecutive windows of `seq_len` frames, at most `max_clips` in all.
fn windows(sequences: &[Array3<f32>], seq_len: usize, max_clips: usize) -> Vec<Array3<f32>> {
    let mut out = Vec::new();
    'outer: for seq in sequences {
        let mut start = 0;
        while start + seq_len <= seq.dim().1 {
            out.push(seq.slice(s![.., start..start + seq_len, ..]).to_owned());
            if out.len() >= max_clips {
                break 'outer;
            }
            start += seq_len;
        }
    }
    out
}

/// Writes the generator's windows to `data_dir/<key>-generator.npy` and builds the rest.
#[allow(clippy::too_many_arguments)]
fn from_sequences(
    key: String,
    description: String,
    skeleton: Skeleton,
    skeleton_section: SkeletonSection,
    generator: Labelled,
    classifier: Labelled,
    n_classes: usize,
    settings: &ScaleSettings,
    data_dir: &Path,
    notes: Vec<String>,
    space: EvalSpace,
) -> Result<PreparedData> {
    let clips = windows(&generator.sequences, settings.seq_len, settings.generator_clips);
    if clips.len() < settings.batch_size {
        bail!(
            "only {} generator clips of {} frames in the data; the scale needs at least {}",
            clips.len(),
            settings.seq_len,
            settings.batch_size
        );
    }
    let views: Vec<_> = clips.iter().map(|c| c.view()).collect();
    let stacked: Array4<f32> = stack(Axis(0), &views)?;
    std::fs::create_dir_all(data_dir).with_context(|| format!("cannot create {}", data_dir.display()))?;
    let path = data_dir.join(format!("{key}-generator.npy"));
    write_npy(&path, &stacked)?;
    // Every fourth classifier sequence is held out (accuracy and real statistics).
    let (mut train, mut train_labels, mut held, mut held_labels) = (vec![], vec![], vec![], vec![]);
    for (idx, (seq, label)) in classifier.sequences.into_iter().zip(classifier.labels).enumerate() {
        if seq.dim().1 < crate::plan::SNIPPET_LEN {
            continue;
        }
        if idx % 4 == 3 {
            held.push(seq);
            held_labels.push(label);
        } else {
            train.push(seq);
            train_labels.push(label);
        }
    }
    if held.len() < 2 || train.is_empty() {
        bail!(
            "too few classifier sequences of at least 32 frames ({} held out, {} for training)",
            held.len(),
            train.len()
        );
    }
    Ok(PreparedData {
        key: key.clone(),
        description,
        skeleton,
        skeleton_section,
        generator_source: DataSource::Npy { path, labels: None },
        classifier_train: ClipDataset::new(format!("{key}-classifier"), train, train_labels, n_classes)?,
        calibration: CalibrationSource::HeldOut(held.clone()),
        held_out: ClipDataset::new(format!("{key}-held-out"), held, held_labels, n_classes)?,
        notes,
        space,
        table_note: None,
        statistics_clips: None,
    })
}

fn ntu(path: &Path, settings: &ScaleSettings, seed: u64, data_dir: &Path) -> Result<PreparedData> {
    let clean = CleanConfig::default();
    let (mut generator, mut classifier) =
        (Labelled { sequences: vec![], labels: vec![] }, Labelled { sequences: vec![], labels: vec![] });
    let stgcn_dir =
        [path.to_path_buf(), path.join("xsub")].into_iter().find(|d| d.join("train_data.npy").exists());
    let origin = if let Some(dir) = stgcn_dir {
        for (part, target) in [(Part::Train, &mut generator), (Part::Val, &mut classifier)] {
            let dataset = StgcnDataset::open_part(&dir, part)
                .with_context(|| format!("cannot open ST-GCN files in {}", dir.display()))?;
            let source = StgcnSource::new(dataset, 0).with_cleaning(clean);
            for idx in 0..source.len() {
                let sample = source.get(idx)?;
                target.sequences.push(sample.data);
                target.labels.push(sample.label.unwrap_or(0));
            }
        }
        format!("ST-GCN's preprocessed cross-subject files in {}", dir.display())
    } else {
        let files = list_skeleton_files(path, true)
            .with_context(|| format!("{} holds neither ST-GCN files nor .skeleton files", path.display()))?;
        if files.is_empty() {
            bail!("{} holds neither ST-GCN files (train_data.npy) nor .skeleton files", path.display());
        }
        for (file, name) in &files {
            let skeleton = NtuSkeleton::read(file)?;
            let Some(body) = skeleton.main_body() else { continue };
            let mut data = body.data;
            clean_sequence(&mut data, Some(&body.tracking), &clean)?;
            let target = match name.part(Benchmark::CrossSubject) {
                Part::Train => &mut generator,
                Part::Val => &mut classifier,
            };
            target.sequences.push(data);
            target.labels.push(name.label());
        }
        format!("{} raw NTU RGB+D .skeleton files in {}", files.len(), path.display())
    };
    let n_classes = generator.labels.iter().chain(&classifier.labels).max().map_or(1, |m| m + 1);
    let key = format!("ntu-{}", config_hash(&(path, settings.seq_len, settings.generator_clips, seed)));
    let description = format!(
        "NTU RGB+D, {origin}: the cross-subject training part trains the generators ({} sequences), its \
         validation part the classifier ({} sequences); cleaned with outlier removal, Savitzky-Golay and \
         median filters as the paper",
        generator.sequences.len(),
        classifier.sequences.len()
    );
    from_sequences(
        key,
        description,
        Skeleton::ntu25(),
        SkeletonSection { name: "ntu25".into() },
        generator,
        classifier,
        n_classes,
        settings,
        data_dir,
        vec![],
        EvalSpace::Positions,
    )
}

fn bvh(dir: &Path, settings: &ScaleSettings, seed: u64, data_dir: &Path) -> Result<PreparedData> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")))
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!("{} holds no .bvh files", dir.display());
    }
    // Files must share one hierarchy; the hierarchy most files share is kept.
    let mut groups: Vec<(Vec<String>, Vec<PathBuf>, csgn_data::bvh::Bvh)> = Vec::new();
    for path in &paths {
        let bvh = csgn_data::bvh::Bvh::read(path)?;
        let names = bvh.joint_names();
        match groups.iter_mut().find(|g| g.0 == names) {
            Some(group) => group.1.push(path.clone()),
            None => groups.push((names, vec![path.clone()], bvh)),
        }
    }
    groups.sort_by_key(|g| std::cmp::Reverse(g.1.len()));
    let (_, kept, first) = groups.remove(0);
    let mut notes: Vec<String> = groups
        .iter()
        .flat_map(|g| g.1.iter())
        .map(|p| format!("{} was left out: its hierarchy differs from the one most files share", p.display()))
        .collect();
    if kept.len() < 2 {
        bail!(
            "bvh:{}: the classifier needs at least two files with one hierarchy (one class per file); the \
             largest group sharing a hierarchy has {} file(s)",
            dir.display(),
            kept.len()
        );
    }
    let skeleton = first.skeleton("bvh", None)?;
    let samples = samples_from_bvh_files(&kept, BVH_SCALE)?;
    let sequences: Vec<Array3<f32>> = samples.into_iter().map(|s| s.data).collect();
    let (generator, classifier) = split_halves(&sequences, &EvalSpace::Positions)?;
    let spec_path = data_dir.join("bvh-skeleton.json");
    std::fs::create_dir_all(data_dir).with_context(|| format!("cannot create {}", data_dir.display()))?;
    crate::runs::write_atomic(&spec_path, &skeleton.to_json_string()?)?;
    let key = format!("bvh-{}", config_hash(&(dir, settings.seq_len, settings.generator_clips, seed)));
    let description = format!(
        "{} BVH files in {} ({} joints, positions x {BVH_SCALE}): first halves train the generators, \
         second halves the classifier (the paper's MikuDance rule), one class per file",
        kept.len(),
        dir.display(),
        skeleton.n_joints()
    );
    notes.push("BVH motions stand in for MikuDance; the paper's MikuDance columns are shown.".into());
    let n_classes = kept.len();
    from_sequences(
        key,
        description,
        skeleton,
        SkeletonSection { name: spec_path.display().to_string() },
        generator,
        classifier,
        n_classes,
        settings,
        data_dir,
        notes,
        EvalSpace::Positions,
    )
}

/// The paper's MikuDance protocol (section 6.1) on long sequences, one piece each: the first half of
/// piece `i` trains the generators (in its own channels), the second half, as positions through
/// `space`, the classifier with label `i`, cut into 64-frame clips so that each class has several (a
/// half shorter than 64 frames is one clip).
fn split_halves(sequences: &[Array3<f32>], space: &EvalSpace) -> Result<(Labelled, Labelled)> {
    let (mut generator, mut classifier) =
        (Labelled { sequences: vec![], labels: vec![] }, Labelled { sequences: vec![], labels: vec![] });
    for (label, sequence) in sequences.iter().enumerate() {
        let half = sequence.dim().1 / 2;
        generator.sequences.push(sequence.slice(s![.., ..half, ..]).to_owned());
        generator.labels.push(label);
        let second = space.sequence(sequence.slice(s![.., half.., ..]))?;
        let mut pieces = windows(std::slice::from_ref(&second), 2 * crate::plan::SNIPPET_LEN, usize::MAX);
        if pieces.is_empty() {
            pieces.push(second);
        }
        for piece in pieces {
            classifier.sequences.push(piece);
            classifier.labels.push(label);
        }
    }
    Ok((generator, classifier))
}

fn mmd(dir: &Path, settings: &ScaleSettings, seed: u64, data_dir: &Path) -> Result<PreparedData> {
    let (index, all) =
        csgn_train::data::mmd_sequences(dir).with_context(|| format!("mmd:{}", dir.display()))?;
    // A piece is a class: both halves need a 32-frame snippet.
    let min_frames = 2 * crate::plan::SNIPPET_LEN;
    let mut notes = Vec::new();
    let (mut names, mut sequences) = (Vec::new(), Vec::new());
    for (entry, sequence) in index.sequences.iter().zip(all) {
        if sequence.dim().1 < min_frames {
            notes.push(format!(
                "{} was left out: {} frames, fewer than the {min_frames} that two halves of one 32-frame snippet need",
                entry.name, entry.n_frames
            ));
            continue;
        }
        names.push(entry.name.clone());
        sequences.push(sequence);
    }
    if sequences.len() < 2 {
        bail!(
            "mmd:{}: the classifier needs at least two pieces of {min_frames} frames or more (one class per \
             piece); {} has {}",
            dir.display(),
            dir.join(csgn_mmd::INDEX_FILE).display(),
            sequences.len()
        );
    }
    let skeleton = index.skeleton().with_context(|| format!("mmd:{}", dir.display()))?;
    let skeleton_path = dir.join(csgn_mmd::SKELETON_FILE);
    if !skeleton_path.is_file() {
        bail!("mmd:{}: {} not found (convert-mmd writes it)", dir.display(), skeleton_path.display());
    }
    let frames: Vec<usize> = sequences.iter().map(|s| s.dim().1).collect();
    let total: usize = frames.iter().sum();
    let space = EvalSpace::Mmd46(Box::new(index.clone()));
    let (generator, classifier) = split_halves(&sequences, &space)?;
    let n_classes = sequences.len();
    let size = format!(
        "{n_classes} pieces of {} to {} frames, {total} frames ({:.0} s at {} fps) in all",
        frames.iter().min().expect("two pieces"),
        frames.iter().max().expect("two pieces"),
        total as f64 / index.fps,
        index.fps
    );
    let description = format!(
        "the MikuMikuDance motions of model `{}` converted by `csgn data convert-mmd` in {} ({size}; mmd46, \
         46 joints): first halves train the generators on the joints' quaternions, second halves the \
         classifier on forward-kinematics positions, one class per piece (the paper's MikuDance protocol, \
         section 6.1)",
        index.model,
        dir.display()
    );
    notes.push(format!(
        "Generators train on the 4 quaternion channels (x, y, z, w) of the 46 joints, as the paper's MikuDance \
         model; the classifier, the real statistics, the diagnostics and the figures see positions from \
         csgn-mmd's forward kinematics with the folder's rest offsets, the root at the origin (generators \
         have no root-translation channel, so the real clips drop it too), {MMD_METRES_PER_UNIT} m per model \
         unit. Bone lengths are exact by construction. Pieces: {}.",
        names.join(", ")
    ));
    let key = format!("mmd-{}", config_hash(&(dir, settings.seq_len, settings.generator_clips, seed)));
    let mut data = from_sequences(
        key,
        description,
        skeleton,
        SkeletonSection { name: skeleton_path.display().to_string() },
        generator,
        classifier,
        n_classes,
        settings,
        data_dir,
        notes,
        space,
    )?;
    data.table_note = Some(format!(
        "Data: {size}, far less than the paper's MikuDance dances. The set is small: the classifier tells \
         {n_classes} pieces apart from {} training clips and the real statistics rest on {} held-out clips, \
         so FID and IS are noisy (see the intervals) and only differences between rows of this table mean \
         anything; the paper's MikuDance columns are shown for orientation only.",
        data.classifier_train.len(),
        data.held_out.len()
    ));
    Ok(data)
}
