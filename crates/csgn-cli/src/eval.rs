//! `csgn classifier train` and `csgn eval`: the ST-GCN evaluation classifier and the paper's FID / IS
//! in the short, mean-ensemble and mean-time protocols (section 6.1, equations 6 to 8).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use csgn_data::synth::SynthAction;
use csgn_graph::Skeleton;
use csgn_metrics::cache::cached_real_stats;
use csgn_metrics::conditional::{ScriptScoring, Segment, score_script};
use csgn_metrics::train::{TrainConfig as ClassifierConfig, accuracy};
use csgn_metrics::{
    Accuracy, DiversityConfig, EvalConfig, LabelledSnippets, Protocol, SnippetConfig, StgcnClassifier,
    StgcnConfig, real_stats, score_conditional, score_features, snippet_features_on, train_classifier,
};
use csgn_train::classifier_data::{DataSpec, SplitSettings, classifier_split};
use csgn_train::progress::Progress;
use csgn_train::script::ScriptRecord;
use serde::{Deserialize, Serialize};

use crate::ranks::{self, Ranks};

/// The long help of `csgn classifier train`.
const CLASSIFIER_TRAIN_HELP: &str = "Train the ST-GCN action classifier that the metrics use (paper section \
6.1): the spatial partition, edge importance, dropout and 32-frame input of ST-GCN, trained with its \
recipe (SGD with momentum 0.9, weight decay 1e-4, random 32-frame crops, the learning rate divided by \
10 at the --lr-steps epochs).\n\n\
It trains on the data the generator does not use, and reports top-1 and top-5 accuracy on held-out \
clips:\n\n  \
synthetic  the embedded synthetic NTU-25 actions: the classifier's own clips (disjoint from the \
generator's), and another disjoint set held out\n  \
synthetic-clean  the same without the sensor jitter (what generators trained with noise = false learn \
from; the reference for their motion statistics, such as --script's boundary acceleration)\n  \
ntu:DIR    an ST-GCN-style folder (e.g. data/ntu/xsub from `csgn data convert-ntu`): its val part, as \
the paper does for NTU; a seeded fifth of it is held out\n  \
npy:FILE   PREFIX_data.npy with PREFIX_label.pkl beside it (as `csgn data synth` writes): the second \
half of every sequence (the generator uses the first); a seeded fifth of the sequences is held out\n\n\
Writes the checkpoint CK (a NumPy .npz file, written atomically: the weights, the configuration, \
and the data, split, seed and held-out accuracy, which `csgn eval` reads to find the real data) and \
CK.json (the same record, for reading).\n\n\
Examples:\n\n  csgn classifier train --data synthetic --preset tiny --out runs/classifier.npz\n  \
csgn classifier train --data ntu:data/ntu/xsub --preset full --epochs 80 --lr-steps 10,50 --batch-size 64 --out ntu.npz";

/// The long help of `csgn eval`.
pub const EVAL_HELP: &str = "Score generated sequences with the paper's FID and IS (section 6.1): every \
sequence of SAMPLES (float32 or float64 (N, C, T, V), as `csgn sample` writes; an (N, C, T, V, M) file \
of `csgn data convert-ntu` gives body 0 of each sample, zero padding removed, cut to a common length) \
is cut into M snippets of the \
classifier's 32 frames; the short protocol scores the first snippet of each sequence, mean-ensemble \
(eq. 7) averages over snippet positions the scores across sequences, and mean-time (eq. 8) averages \
over sequences the scores across one sequence's snippets. FID is computed in f64 against the real \
statistics, which come from the held-out real clips the classifier's accuracy was measured on, cut \
into back-to-back snippets (the data and split recorded in the classifier file; --real for a \
classifier that records none, such as the one `cargo xtask reproduce` trains); they are computed \
once and cached next to the classifier (keyed by the data and the classifier's fingerprint).\n\n\
Prints a Markdown table like the paper's Table 2 and, with --json, writes the full report (FID and IS \
with their standard deviations over groups).\n\n\
With --labels FILE (the intended action of every sequence, in order: a .npy of integers, or a text \
file with one class index or class name per line; names are those the classifier records, such as \
the synthetic actions), the report adds the metrics of action-conditioned generation (Action2Motion, \
ACM MM 2020, section 5): recognition accuracy (top-1 and top-5), diversity (200 random pairs over all \
samples) and multimodality (20 pairs within each class), with the pair counts used, and FID per class; \
the same numbers for the held-out real snippets form the reference row. Every classified snippet \
carries its sequence's label.\n\n\
With --script FILE (the <out>.script.json of `csgn sample --script`, which every sequence follows), the \
report adds per-segment accuracy (a segment is correct when most snippets wholly inside it, away from \
--blend-margin frames of each shared boundary, show its action) and the mean joint acceleration within \
--boundary-window frames of the boundaries against the held-out real clips' (1: as smooth as the data).\n\n\
Under `mpirun -np K` (a csgn built with the `mpi` feature) the ranks share the inference batches of \
--batch-size snippets in sequence order and rank 0 alone scores, prints and writes the report and the \
cache: the same numbers as one process.\n\n\
Examples:\n\n  csgn eval --classifier runs/classifier.npz --samples samples.npy\n  \
csgn eval --classifier runs/classifier.npz --samples samples.npy --labels labels.txt\n  \
csgn eval --classifier runs/classifier.npz --samples scripted.npy --script scripted.script.json --snippet-stride 8\n  \
csgn eval --classifier ntu.npz --samples long.npy --protocol ensemble,time --snippet-stride 16 --json report.json";

/// The `csgn classifier` subcommands.
#[derive(Debug, Subcommand)]
pub enum ClassifierCommand {
    /// Train the ST-GCN evaluation classifier on the data the generator does not use.
    #[command(long_about = CLASSIFIER_TRAIN_HELP)]
    Train(ClassifierTrainArgs),
}

/// Runs one `csgn classifier` subcommand.
pub fn run_classifier(command: &ClassifierCommand) -> Result<()> {
    match command {
        ClassifierCommand::Train(args) => run_classifier_train(args),
    }
}

/// The skeleton named on the command line (`--skeleton`): a built-in name or a spec file.
pub fn skeleton_by_name(name: &str) -> Result<Skeleton> {
    csgn_train::config::skeleton_by_name(name).with_context(|| {
        format!(
            "--skeleton {name}: not {} or a readable spec file",
            csgn_train::config::SKELETON_NAMES.join(", ")
        )
    })
}

/// What `csgn classifier train` records of its data, inside the checkpoint (the
/// [`csgn_metrics::TrainingRecord::source`]) and next to it (`CK.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifierInfo {
    /// The checkpoint format ([`csgn_metrics::checkpoint::FORMAT`]).
    pub format: String,
    /// The data spec (`synthetic`, `ntu:DIR`, `npy:FILE`).
    pub data: String,
    /// How it was split.
    pub split: SplitSettings,
    /// The skeleton name given.
    pub skeleton: String,
    /// The configuration preset.
    pub preset: String,
    /// Classes.
    pub n_classes: usize,
    /// Training clips.
    pub train_clips: usize,
    /// Accuracy on the held-out clips (centre crops).
    pub held_out: Accuracy,
    /// The classifier's fingerprint.
    pub fingerprint: String,
    /// Class names by label, where the data names its classes (the synthetic actions); empty
    /// otherwise. `csgn eval --labels` accepts them in place of indices.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub class_names: Vec<String>,
}

/// The class names of `spec`'s labels, where known: the synthetic actions (by label).
fn class_names_of(spec: &DataSpec) -> Vec<String> {
    match spec {
        DataSpec::Synthetic | DataSpec::SyntheticClean => {
            SynthAction::ALL.iter().map(|action| action.name().to_string()).collect()
        }
        DataSpec::Ntu(_) | DataSpec::Npy(_) => Vec::new(),
    }
}

/// The sidecar file of a checkpoint: `CK.json`.
pub fn info_path(checkpoint: &Path) -> PathBuf {
    let mut name = checkpoint.as_os_str().to_owned();
    name.push(".json");
    PathBuf::from(name)
}

/// Arguments of `csgn classifier train`.
#[derive(Debug, Args)]
pub struct ClassifierTrainArgs {
    /// Labelled data: synthetic, synthetic-clean, ntu:DIR (ST-GCN-style folder, val part) or npy:FILE
    /// (PREFIX_data.npy).
    #[arg(long, value_name = "SPEC", default_value = "synthetic")]
    pub data: DataSpec,
    /// The classifier configuration: tiny, small or full (ST-GCN's 10 blocks).
    #[arg(long, default_value = "tiny")]
    pub preset: String,
    /// The skeleton: ntu25, ntu25-stgcn-hands, mmd46 or a JSON/TOML skeleton spec file.
    #[arg(long, default_value = "ntu25")]
    pub skeleton: String,
    /// Where to write the checkpoint (and CK.json beside it).
    #[arg(long, value_name = "CK")]
    pub out: PathBuf,
    /// Epochs (passes over the training clips, one random crop per clip and epoch).
    #[arg(long, default_value_t = 8)]
    pub epochs: usize,
    /// Clips per SGD step.
    #[arg(long, default_value_t = 16)]
    pub batch_size: usize,
    /// The initial learning rate.
    #[arg(long, default_value_t = 0.1)]
    pub lr: f32,
    /// Epochs after which the learning rate is divided by 10 (default: three quarters of --epochs).
    #[arg(long, value_delimiter = ',')]
    pub lr_steps: Option<Vec<usize>>,
    /// The seed of initialisation, crops, the synthetic data and the held-out choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Synthetic training clips (synthetic data only).
    #[arg(long, default_value_t = 600)]
    pub clips: usize,
    /// Frames per synthetic clip (synthetic data only).
    #[arg(long, default_value_t = 44)]
    pub frames: usize,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

fn epoch_bar(total: u64, hidden: bool) -> Progress {
    Progress::new("csgn classifier train", "epochs", total, !hidden)
}

fn run_classifier_train(args: &ClassifierTrainArgs) -> Result<()> {
    let skeleton = skeleton_by_name(&args.skeleton)?;
    let settings = SplitSettings { seed: args.seed, clips: args.clips, frames: args.frames };
    // The configuration's input length decides which clips are long enough.
    let probe = StgcnConfig::by_name(&args.preset, 1)?;
    let split = classifier_split(&args.data, &settings, probe.snippet_len)?;
    let mut model = StgcnConfig::by_name(&args.preset, split.train.n_classes)?;
    model.in_channels = split.train.clips.first().map_or(model.in_channels, |c| c.shape()[0]);
    let lr_steps = args.lr_steps.clone().unwrap_or_else(|| vec![args.epochs * 3 / 4]);
    let config = ClassifierConfig {
        epochs: args.epochs,
        batch_size: args.batch_size,
        learning_rate: args.lr,
        lr_steps,
        ..ClassifierConfig::reference(model, args.seed)
    };
    eprintln!(
        "csgn classifier train: {} ({} configuration, {} classes) on {} clips of {}, {} held out",
        skeleton.name(),
        args.preset,
        split.train.n_classes,
        split.train.len(),
        args.data,
        split.held_out.len()
    );
    let bar = epoch_bar(args.epochs as u64, args.no_progress);
    let outcome = train_classifier(&config, &skeleton, &split.train, None, |epoch| {
        bar.set_message(format!("loss {:.3}, train top-1 {:.3}", epoch.loss, epoch.train_top1));
        bar.inc(1);
        true
    })
    .with_context(|| format!("training the classifier on {}", args.data))?;
    bar.finish_and_clear();
    let mut classifier = outcome.classifier;
    let held = accuracy(&classifier, &split.held_out, 256)?;
    println!(
        "held-out top-1 {:.1}%, top-5 {:.1}% on {} clips",
        held.top1 * 100.0,
        held.top5 * 100.0,
        held.n_clips
    );
    let info = ClassifierInfo {
        format: csgn_metrics::checkpoint::FORMAT.to_string(),
        data: args.data.to_string(),
        split: settings,
        skeleton: args.skeleton.clone(),
        preset: args.preset.clone(),
        n_classes: split.train.n_classes,
        train_clips: split.train.len(),
        held_out: held,
        fingerprint: classifier.fingerprint(),
        class_names: class_names_of(&args.data),
    };
    if let Some(record) = classifier.training_mut() {
        record.source = serde_json::to_value(&info)?;
    }
    classifier.save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    let info_file = info_path(&args.out);
    csgn_fs::write_atomic(&info_file, serde_json::to_string_pretty(&info)?)?;
    println!("wrote {} and {}", args.out.display(), info_file.display());
    Ok(())
}

/// Arguments of `csgn eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The classifier checkpoint (from `csgn classifier train`, or `cargo xtask reproduce`'s
    /// `classifier/HASH/classifier.npz` with --real).
    #[arg(long, value_name = "CK")]
    pub classifier: PathBuf,
    /// The generated sequences: float32 (N, C, T, V) in data units.
    #[arg(long, value_name = "FILE.npy")]
    pub samples: PathBuf,
    /// The protocols, comma-separated: short, ensemble, time.
    #[arg(long, default_value = "short,ensemble,time")]
    pub protocol: String,
    /// The real data (synthetic, synthetic-clean, ntu:DIR, npy:FILE); default: the data in CK.json.
    #[arg(long, value_name = "REAL")]
    pub real: Option<DataSpec>,
    /// Frames between snippet starts (default: the snippet length, back to back).
    #[arg(long, value_name = "S")]
    pub snippet_stride: Option<usize>,
    /// Snippets per inference batch (memory and speed); under `mpirun -np K` the ranks share the
    /// batches, so K ranks need at least K batches to all work.
    #[arg(long, value_name = "B", default_value_t = 256, value_parser = clap::value_parser!(u64).range(1..))]
    pub batch_size: u64,
    /// Also check that the samples' skeleton (ntu25, mmd46 or a spec file) is the classifier's.
    #[arg(long)]
    pub skeleton: Option<String>,
    /// Write the report as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// The method name in the table's row.
    #[arg(long, default_value = "samples")]
    pub name: String,
    /// Where the real statistics are cached (default: the classifier's folder).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// The intended class of every sequence: a .npy of integers, or a text file with one class index
    /// or name per line; adds accuracy, diversity, multimodality and FID per class.
    #[arg(long, value_name = "FILE")]
    pub labels: Option<PathBuf>,
    /// The script every sequence follows: the `<out>.script.json` that `csgn sample --script` wrote.
    /// Adds per-segment accuracy (does each segment's snippets show its action?) and the joint
    /// acceleration at the boundaries against the real data's. Use a small --snippet-stride (8) so
    /// that short segments hold whole snippets.
    #[arg(long, value_name = "FILE", conflicts_with = "labels")]
    pub script: Option<PathBuf>,
    /// Frames left out of each segment at a boundary it shares (the blended transition), for
    /// --script.
    #[arg(long, value_name = "FRAMES", default_value_t = 16)]
    pub blend_margin: usize,
    /// Half-width in frames of the window around each boundary where --script measures the joint
    /// acceleration.
    #[arg(long, value_name = "FRAMES", default_value_t = 8)]
    pub boundary_window: usize,
}

/// Runs `csgn eval`. Under `mpirun -np K` (feature `mpi`) every rank classifies the snippets of a
/// block of the sequences and rank 0 scores, prints and writes the report (and the real statistics'
/// cache), the same report as one process.
pub fn run_eval(args: &EvalArgs) -> Result<()> {
    let ranks = Ranks::start()?;
    let comm = ranks.communicator();
    let setup = ranks::agree(comm.as_ref(), eval_setup(args, ranks.is_leader()))?;
    let EvalSetup { classifier, samples, eval_config, leader } = setup;
    let evaluating = || format!("evaluating {}", args.samples.display());
    let features = snippet_features_on(comm.as_ref(), &classifier, samples.view(), &eval_config)
        .with_context(evaluating)?;
    let Some(LeaderSetup { real, labels, script_segments, real_spec, settings }) = leader else {
        return Ok(());
    };
    if ranks.size() > 1 {
        eprintln!("csgn eval: the snippets were classified on {} MPI ranks", ranks.size());
    }
    let (config, shape, snippets) =
        (classifier.config().clone(), samples.shape().to_vec(), eval_config.snippets);
    let mut report = score_features(&features, &real, &eval_config).with_context(evaluating)?;
    if let (Some(labels_path), Some((labels, class_names))) = (&args.labels, labels) {
        let reference = real_labelled_snippets(&classifier, &real_spec, &settings)
            .with_context(|| format!("labelled real snippets of {real_spec}"))?;
        eprintln!(
            "csgn eval: labelled metrics over {} snippets of {} sequences against {} labelled real snippets",
            features.features.shape()[0] * features.features.shape()[1],
            shape[0],
            reference.labels.len()
        );
        let conditional =
            score_conditional(&features, &labels, Some(&reference), class_names, &DiversityConfig::default())
                .with_context(|| {
                    format!("scoring {} with the labels {}", args.samples.display(), labels_path.display())
                })?;
        report.conditional = Some(conditional);
    }
    if let (Some(script_path), Some(segments)) = (&args.script, script_segments) {
        let predicted = features.predicted_classes();
        let split = classifier_split(&real_spec, &settings, config.snippet_len)?;
        let real_clips: Vec<_> = split.held_out.clips.iter().map(|clip| clip.view()).collect();
        let sequences: Vec<_> = samples.outer_iter().collect();
        let scoring = ScriptScoring {
            snippets,
            blend_margin: args.blend_margin,
            n_classes: config.n_classes,
            half_window: args.boundary_window,
        };
        let scored =
            score_script(&sequences, &predicted, &segments, &real_clips, &scoring).with_context(|| {
                format!("scoring {} with the script {}", args.samples.display(), script_path.display())
            })?;
        report.script = Some(scored);
    }
    println!("{}", report.to_markdown(&args.name));
    println!(
        "N = {} sequences, M = {} snippets of {} frames (stride {}); FID lower is better, IS higher.",
        report.n_sequences, report.n_snippets, snippets.snippet_len, snippets.stride
    );
    if let Some(path) = &args.json {
        csgn_fs::write_atomic(path, report.to_json())?;
        eprintln!("csgn eval: wrote {}", path.display());
    }
    Ok(())
}

/// What every rank of `csgn eval` reads: the classifier, the samples and the configuration, and on
/// rank 0 (`leader`) what only it needs for scoring.
struct EvalSetup {
    classifier: StgcnClassifier,
    samples: ndarray::Array4<f32>,
    eval_config: EvalConfig,
    leader: Option<LeaderSetup>,
}

/// What rank 0 of `csgn eval` reads before the snippets are classified: the real statistics (cached),
/// the labels and the script's segments, the real data and its split.
struct LeaderSetup {
    real: csgn_metrics::FeatureStats,
    labels: Option<(Vec<usize>, Vec<String>)>,
    script_segments: Option<Vec<Segment>>,
    real_spec: DataSpec,
    settings: SplitSettings,
}

/// Loads and checks what `csgn eval` scores (every rank), and on the `leader` its labels, script
/// and the real statistics (computed and cached by the leader alone).
fn eval_setup(args: &EvalArgs, leader: bool) -> Result<EvalSetup> {
    let classifier = StgcnClassifier::load(&args.classifier)
        .with_context(|| format!("cannot load the classifier {}", args.classifier.display()))?;
    let config = classifier.config().clone();
    let (samples, note) = csgn_data::stgcn::read_samples(&args.samples, config.snippet_len)?;
    if let Some(note) = note.filter(|_| leader) {
        eprintln!("csgn eval: {note}");
    }
    let shape = samples.shape().to_vec();
    let wants = format!(
        "(N, {}, T >= {}, {}) for skeleton {}",
        config.in_channels,
        config.snippet_len,
        classifier.n_joints(),
        classifier.skeleton_name()
    );
    if shape[1] != config.in_channels || shape[3] != classifier.n_joints() {
        bail!(
            "{}: samples have shape (N, C, T, V) = {shape:?}, but the classifier {} wants {wants}",
            args.samples.display(),
            args.classifier.display()
        );
    }
    if shape[2] < config.snippet_len {
        bail!(
            "{}: samples have {} frames (shape {shape:?}), shorter than one {}-frame snippet of the classifier {} ({wants})",
            args.samples.display(),
            shape[2],
            config.snippet_len,
            args.classifier.display()
        );
    }
    if let Some(name) = &args.skeleton {
        let skeleton = skeleton_by_name(name)?;
        classifier.check_skeleton(&skeleton).with_context(|| {
            format!(
                "{}: skeleton {name} does not match the classifier {}",
                args.samples.display(),
                args.classifier.display()
            )
        })?;
    }
    let protocols = Protocol::parse_list(&args.protocol)?;
    let snippets = SnippetConfig {
        snippet_len: config.snippet_len,
        stride: args.snippet_stride.unwrap_or(config.snippet_len),
    };
    let batch_size = usize::try_from(args.batch_size).context("--batch-size does not fit in memory")?;
    let eval_config = EvalConfig { protocols, snippets, batch_size, ..EvalConfig::default() };
    if !leader {
        return Ok(EvalSetup { classifier, samples, eval_config, leader: None });
    }
    let info: Option<ClassifierInfo> =
        classifier.training().and_then(|record| serde_json::from_value(record.source.clone()).ok());
    // The labels are checked before any real data is read or scored.
    let class_names = info.as_ref().map(|i| i.class_names.clone()).unwrap_or_default();
    let labels = args
        .labels
        .as_deref()
        .map(|path| read_sequence_labels(path, &args.samples, shape[0], config.n_classes, &class_names))
        .transpose()?
        .map(|labels| (labels, class_names));
    let script_segments = args
        .script
        .as_deref()
        .map(|path| read_script_segments(path, shape[2], config.n_classes))
        .transpose()?;
    let real_spec = match (&args.real, &info) {
        (Some(spec), _) => spec.clone(),
        (None, Some(info)) => info.data.parse().map_err(anyhow::Error::msg)?,
        (None, None) => bail!(
            "no real data: give --real SPEC ({} records no data `csgn classifier train` split{})",
            args.classifier.display(),
            classifier.training().map_or(String::new(), |t| format!("; it was trained on {}", t.data))
        ),
    };
    let settings = info.as_ref().map_or(SplitSettings { seed: 1, clips: 600, frames: 44 }, |i| i.split);
    let cache_dir = args.cache_dir.clone().unwrap_or_else(|| {
        args.classifier.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf()
    });
    let dataset_key = format!(
        "{real_spec}/held-out/seed-{}/clips-{}/frames-{}/snippets-{}",
        settings.seed, settings.clips, settings.frames, config.snippet_len
    );
    let (real, cached) = cached_real_stats(&cache_dir, &dataset_key, &classifier.fingerprint(), || {
        let split = classifier_split(&real_spec, &settings, config.snippet_len)
            .map_err(|e| csgn_metrics::MetricsError::invalid("csgn eval", "real data", format!("{e:#}")))?;
        let clips: Vec<_> = split.held_out.clips.iter().map(|clip| clip.view()).collect();
        let snippets = csgn_metrics::back_to_back_snippets(&clips, config.snippet_len)?;
        real_stats(&classifier, snippets.view(), 256)
    })
    .with_context(|| format!("real statistics of {real_spec}"))?;
    eprintln!(
        "csgn eval: {} sequences of {} frames; real statistics of {real_spec} ({} snippets{})",
        shape[0],
        shape[2],
        real.n_samples,
        if cached { ", cached" } else { "" }
    );
    let leader = LeaderSetup { real, labels, script_segments, real_spec, settings };
    Ok(EvalSetup { classifier, samples, eval_config, leader: Some(leader) })
}

/// The segments of a `csgn sample --script` record (`{"segments": [{"label", "start", "frames"}]}`),
/// checked to cover the `n_frames` frames of the samples with labels below `n_classes`.
fn read_script_segments(path: &Path, n_frames: usize, n_classes: usize) -> Result<Vec<Segment>> {
    let record = ScriptRecord::read(path)?;
    let segments: Vec<Segment> = record
        .segments
        .iter()
        .map(|e| Segment { label: e.label, start: e.start, end: e.start + e.frames })
        .collect();
    let end = segments.last().map_or(0, |s| s.end);
    if end != n_frames {
        bail!("{}: the script covers {end} frames, the samples have {n_frames}", path.display());
    }
    if let Some(bad) = segments.iter().find(|s| s.label >= n_classes) {
        bail!("{}: label {} is not below the classifier's {n_classes} classes", path.display(), bad.label);
    }
    Ok(segments)
}

/// The held-out real clips of `spec` (as the real statistics use them) cut into back-to-back
/// snippets, through the classifier, each snippet with its clip's label.
fn real_labelled_snippets(
    classifier: &StgcnClassifier,
    spec: &DataSpec,
    settings: &SplitSettings,
) -> Result<LabelledSnippets> {
    let split = classifier_split(spec, settings, classifier.config().snippet_len)?;
    let clips: Vec<_> = split.held_out.clips.iter().map(|clip| clip.view()).collect();
    Ok(LabelledSnippets::of_clips(classifier, &clips, &split.held_out.labels, 256)?.0)
}

/// [`read_labels`], checked to hold one label for each of the `n_sequences` sequences of `samples`.
fn read_sequence_labels(
    path: &Path,
    samples: &Path,
    n_sequences: usize,
    n_classes: usize,
    class_names: &[String],
) -> Result<Vec<usize>> {
    let labels = read_labels(path, n_classes, class_names)?;
    if labels.len() != n_sequences {
        bail!(
            "{}: {} labels for the {n_sequences} sequences of {}",
            path.display(),
            labels.len(),
            samples.display()
        );
    }
    Ok(labels)
}

/// Reads `--labels`: a `.npy` of integers (by its extension), or a text file with one class index or
/// class name (from `class_names`) per line, blank lines ignored. Every label must be below
/// `n_classes`; errors name the file and the entry or line.
fn read_labels(path: &Path, n_classes: usize, class_names: &[String]) -> Result<Vec<usize>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read the labels {}", path.display()))?;
    if path.extension().is_some_and(|ext| ext.eq_ignore_ascii_case("npy")) {
        return npy_labels(path, &bytes, n_classes);
    }
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| anyhow!("{}: not UTF-8 text ({e}); give a .npy or a text file", path.display()))?;
    let mut labels = Vec::new();
    for (line_idx, line) in text.lines().enumerate() {
        let token = line.trim();
        if token.is_empty() {
            continue;
        }
        let label = text_label(token, n_classes, class_names)
            .map_err(|message| anyhow!("{}: line {}: {message}", path.display(), line_idx + 1))?;
        labels.push(label);
    }
    Ok(labels)
}

/// One line of a text labels file: a class index below `n_classes`, or a class name.
fn text_label(token: &str, n_classes: usize, class_names: &[String]) -> std::result::Result<usize, String> {
    if let Ok(index) = token.parse::<i64>() {
        return usize::try_from(index)
            .ok()
            .filter(|&label| label < n_classes)
            .ok_or_else(|| format!("class {index} is not below the classifier's {n_classes} classes"));
    }
    if class_names.is_empty() {
        return Err(format!(
            "\"{}\" is not a class index (0 to {}), and the classifier records no class names",
            csgn_fs::excerpt(token),
            n_classes.saturating_sub(1)
        ));
    }
    class_names.iter().position(|name| name.eq_ignore_ascii_case(token)).ok_or_else(|| {
        format!(
            "unknown class \"{}\": not a class index (0 to {}) or one of {}",
            csgn_fs::excerpt(token),
            n_classes.saturating_sub(1),
            class_names.join(", ")
        )
    })
}

/// The labels of a one-dimensional `.npy` file (shape `(N,)` or `(N, 1)`) of integers (`i1` to
/// `i8`, `u1` to `u8`) or of integral floats (`f4`, `f8`), little-endian.
fn npy_labels(path: &Path, bytes: &[u8], n_classes: usize) -> Result<Vec<usize>> {
    let bad = |message: String| anyhow!("{}: {message}", path.display());
    let (_, end) =
        csgn_fs::npy_header::screen_header(bytes).map_err(|m| bad(format!("not a .npy file: {m}")))?;
    let header = npyz::NpyHeader::from_reader(&mut &bytes[..end])
        .map_err(|e| bad(format!("the .npy header: {}", csgn_fs::excerpt(&e.to_string()))))?;
    let n = match header.shape() {
        [n] | [n, 1] => usize::try_from(*n).map_err(|_| bad(format!("{n} labels do not fit in memory")))?,
        other => bad_shape(path, other)?,
    };
    let descr = header.dtype().descr();
    let kind = descr.trim_matches('\'');
    let (width, decode): (usize, fn(&[u8]) -> f64) = match kind {
        "|i1" | "<i1" => (1, |b| f64::from(b[0] as i8)),
        "|u1" | "<u1" => (1, |b| f64::from(b[0])),
        "<i2" => (2, |b| f64::from(i16::from_le_bytes([b[0], b[1]]))),
        "<u2" => (2, |b| f64::from(u16::from_le_bytes([b[0], b[1]]))),
        "<i4" => (4, |b| f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
        "<u4" => (4, |b| f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
        "<f4" => (4, |b| f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
        "<i8" => (8, |b| i64::from_le_bytes(b.try_into().expect("8 bytes")) as f64),
        "<u8" => (8, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as f64),
        "<f8" => (8, |b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
        other => {
            return Err(bad(format!(
                "dtype {} is not read; labels are little-endian integers or floats",
                csgn_fs::excerpt(other)
            )));
        }
    };
    let data = &bytes[end..];
    if n.checked_mul(width).is_none_or(|need| need > data.len()) {
        return Err(bad(format!("{n} labels of {width} bytes need more than the {} data bytes", data.len())));
    }
    data.chunks_exact(width)
        .take(n)
        .enumerate()
        .map(|(entry, chunk)| {
            let value = decode(chunk);
            if value.is_finite() && value.fract() == 0.0 && value >= 0.0 && value < n_classes as f64 {
                Ok(value as usize)
            } else {
                Err(bad(format!(
                    "entry {entry} is {value}, not a class index below the classifier's {n_classes} classes"
                )))
            }
        })
        .collect()
}

/// The error of a labels `.npy` whose shape is not `(N,)` or `(N, 1)`.
fn bad_shape(path: &Path, shape: &[u64]) -> Result<usize> {
    bail!("{}: shape {shape:?}; labels are one per sequence, shape (N,)", path.display())
}
