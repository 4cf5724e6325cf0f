//! The conditional table (`cargo xtask reproduce --table conditional`; not in the paper): CSGN
//! conditioned on an action label per latent step, with a projection critic and with an auxiliary
//! classifier, against the held-out real clips, on the metrics of action-conditioned generation
//! (Guo et al., "Action2Motion", ACM MM 2020, section 5; Petrovich et al., "ACTOR", ICCV 2021):
//! recognition accuracy (top-1, top-5), diversity, multimodality, FID overall and per class, and for
//! three-action scripts the per-segment accuracy and the joint acceleration at the transitions.
//!
//! Every number has a 95 % percentile bootstrap interval over the generated sequences (200
//! resamples), as the paper's tables have; the snippets of one sequence are resampled together.

use std::fs;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_metrics::conditional::{
    ConditionalReplicates, DiversityConfig, Segment, TransitionSmoothness, boundaries_of,
    conditional_replicates, flatten_snippets, repeat_labels, segment_accuracy, transition_smoothness,
};
use csgn_metrics::{
    ConditionalReport, EvalConfig, LabelledSnippets, Protocol, SnippetConfig, bootstrap, score_conditional,
    score_features, snippet_features,
};
use csgn_train::data::DataSource;
use csgn_train::diagnostics::SampleDiagnostics;
use csgn_train::generate::{Model, write_npy};
use csgn_train::model::CriticConditioning;
use csgn_train::script::{Script, ScriptSegment};
use ndarray::{Array3, Array4, ArrayView3, Axis, stack};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::classifier::Evaluator;
use crate::dataset::{CalibrationSource, PreparedData};
use crate::options::Scale;
use crate::plan::{RunSpec, ScaleSettings, config_hash};
use crate::progress::Progress;
use crate::report::{Cell, Estimate, RowResult, TableResult};
use crate::runs::{bootstrap_config, root_centred, run_dir, write_atomic};

/// One conditional design of the table: how the critic reads the label, whether G's batch norms
/// are class-conditional (`model.label_norm`), and how much longer than the scale's CSGN runs it
/// trains on how much more data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConditionalDesign {
    /// The critic's conditioning.
    pub critic: CriticConditioning,
    /// Class-conditional batch norm in G.
    pub label_norm: bool,
    /// Training windows, a multiple of the scale's (`data.n_clips`).
    pub data_factor: usize,
    /// Generator steps, a multiple of the scale's (`training.steps`).
    pub step_factor: u64,
}

impl Default for ConditionalDesign {
    fn default() -> Self {
        DESIGNS[0]
    }
}

/// The designs the table compares, in row order: the two critics the issue asks to measure and
/// choose between; the projection critic with class-conditional batch norm in G (the generator of
/// Miyato and Koyama's projection cGAN); and that design with the budget that the conditional
/// learning curve (`cargo xtask learning-curve --conditional`) measured to reach the targets: 8 times
/// the training windows and 6 times the steps (the study's milestone 6000 at the default scale).
pub const DESIGNS: [ConditionalDesign; 4] = [
    ConditionalDesign {
        critic: CriticConditioning::Projection,
        label_norm: false,
        data_factor: 1,
        step_factor: 1,
    },
    ConditionalDesign {
        critic: CriticConditioning::Auxiliary,
        label_norm: false,
        data_factor: 1,
        step_factor: 1,
    },
    ConditionalDesign {
        critic: CriticConditioning::Projection,
        label_norm: true,
        data_factor: 1,
        step_factor: 1,
    },
    ConditionalDesign {
        critic: CriticConditioning::Projection,
        label_norm: true,
        data_factor: 8,
        step_factor: 6,
    },
];

impl ConditionalDesign {
    /// Whether it trains with more data or steps than the scale's CSGN runs.
    pub fn trains_longer(&self) -> bool {
        self.data_factor > 1 || self.step_factor > 1
    }
}

/// The row label and run slug of the critic and batch norm of `design`.
fn base_names(design: ConditionalDesign) -> (&'static str, &'static str) {
    match (design.critic, design.label_norm) {
        (CriticConditioning::Projection, false) => ("CSGN, projection critic", "csgn-conditional-projection"),
        (CriticConditioning::Auxiliary, false) => {
            ("CSGN, auxiliary classifier", "csgn-conditional-auxiliary")
        }
        (CriticConditioning::Projection, true) => {
            ("CSGN, projection critic, conditional BN", "csgn-conditional-projection-cbn")
        }
        (CriticConditioning::Auxiliary, true) => {
            ("CSGN, auxiliary classifier, conditional BN", "csgn-conditional-auxiliary-cbn")
        }
        (CriticConditioning::Info, false) => ("CSGN, InfoGAN code", "csgn-conditional-info"),
        (CriticConditioning::Info, true) => {
            ("CSGN, InfoGAN code, conditional BN", "csgn-conditional-info-cbn")
        }
    }
}

/// The row label of a conditional CSGN of `design`.
pub fn row_label(design: ConditionalDesign) -> String {
    let label = base_names(design).0;
    if design.trains_longer() {
        format!("{label}, {}x windows, {}x steps", design.data_factor, design.step_factor)
    } else {
        label.to_string()
    }
}

/// The run slug of a conditional CSGN of `design`.
pub fn slug(design: ConditionalDesign) -> String {
    let slug = base_names(design).1;
    if design.trains_longer() {
        format!("{slug}-data{}x-steps{}x", design.data_factor, design.step_factor)
    } else {
        slug.to_string()
    }
}

/// The label of the real reference row.
pub const REAL_ROW: &str = "held-out real";

/// The number of action classes of a training source whose clips carry labels xtask can give a
/// conditional model: the synthetic sources (csgn-data's 12 actions). `None` for the others (xtask's
/// NTU, BVH and MMD splits pass no label file).
pub fn classes_of(source: &DataSource) -> Option<usize> {
    match source {
        DataSource::Synthetic { .. } | DataSource::SyntheticLong { .. } => {
            Some(SynthConfig::clean().classes.len())
        }
        _ => None,
    }
}

/// Why the conditional rows cannot be trained on `source`, if they cannot.
pub fn unlabelled_reason(source: &DataSource) -> String {
    format!(
        "the generators' data ({}) carries no action labels that xtask passes on; the conditional table \
         needs the synthetic data",
        source.key()
    )
}

/// Base generator steps of the conditional table at the default scale, which each design's
/// `step_factor` multiplies.
pub const DEFAULT_SCALE_BASE_STEPS: u64 = 1000;

/// The CSGN configuration the conditional designs start from at `settings`: the scale's (`base`),
/// except at the default scale. There the conditional rows keep the tiny preset and
/// [`DEFAULT_SCALE_BASE_STEPS`] base steps with which the conditional learning curve measured them to
/// meet their targets (BENCHMARKS.md, csgn-train, "Session 14"), while the unconditional rows train
/// the small preset for 3000 steps: told the action, the tiny generator makes all 12, and the fourth
/// design's 6 times 3000 steps on the small preset would take about 6 CPU-hours.
pub fn table_base(
    base: &csgn_train::config::TrainConfig,
    settings: &ScaleSettings,
) -> csgn_train::config::TrainConfig {
    let mut config = base.clone();
    if settings.scale == Scale::Default {
        config.model.preset = Some("tiny".into());
        config.training.steps = DEFAULT_SCALE_BASE_STEPS;
    }
    config
}

/// The configuration of the conditional row of `design`: `base` with `model.classes`, for the
/// auxiliary classifier `model.critic_conditioning` and for conditional batch norm
/// `model.label_norm` (defaults are left unset, so that the hashes of the first rows stay), and its
/// multiples of the steps and training windows of `base` (see [`table_base`]).
pub fn configure(
    base: &csgn_train::config::TrainConfig,
    classes: usize,
    design: ConditionalDesign,
) -> csgn_train::config::TrainConfig {
    let mut config = base.clone();
    config.model.classes = Some(classes);
    config.model.critic_conditioning = (!design.critic.is_projection()).then_some(design.critic);
    config.model.label_norm = design.label_norm.then_some(true);
    config.training.steps *= design.step_factor;
    if let DataSource::Synthetic { n_clips, .. } | DataSource::SyntheticLong { n_clips, .. } =
        &mut config.data.source
    {
        *n_clips *= design.data_factor;
    }
    config
}

/// What one conditional evaluation generates and how it scores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalProtocol {
    /// Clips generated per class.
    pub per_class: usize,
    /// Frames per generated clip (the training clip length).
    pub clip_frames: usize,
    /// Frames per script segment (a whole number of latent steps).
    pub segment_frames: usize,
    /// Scripted sequences generated per script.
    pub per_script: usize,
    /// Latent steps over which each transition is blended (`csgn sample --blend`).
    pub blend_steps: usize,
    /// Stride of the snippets that per-segment accuracy classifies (`csgn eval --snippet-stride`).
    pub script_stride: usize,
    /// Frames left out of a segment at each boundary it shares (`csgn eval --blend-margin`).
    pub blend_margin: usize,
    /// Half-width of the window around a boundary where the acceleration is measured
    /// (`csgn eval --boundary-window`).
    pub boundary_window: usize,
    /// Real choreographies of the scripted reference row.
    pub real_sequences: usize,
    /// The pair counts of diversity and multimodality.
    pub pairs: DiversityConfig,
}

impl ConditionalProtocol {
    /// The protocol at a scale: 20 clips per class and 20 sequences per script at the default scale
    /// (240 and 80 for the 12 synthetic actions), 4 and 4 at the quick scale; segments of 64 frames
    /// (4 latent steps, 2.1 s at 30 fps); the transition and scoring settings of `csgn sample` and
    /// `csgn eval`.
    pub fn of(settings: &ScaleSettings) -> ConditionalProtocol {
        let (per_class, per_script, real_sequences) = match settings.scale {
            Scale::Quick => (4, 4, 16),
            Scale::Default => (20, 20, 80),
            Scale::Paper => (100, 100, 400),
        };
        ConditionalProtocol {
            per_class,
            clip_frames: settings.seq_len,
            segment_frames: 64,
            per_script,
            blend_steps: 2,
            script_stride: 8,
            blend_margin: 16,
            boundary_window: 8,
            real_sequences,
            pairs: DiversityConfig::default(),
        }
    }
}

/// Per-segment accuracy and transition smoothness of a set of scripted sequences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptSummary {
    /// What was scored (the scripts' actions, or the real choreographies).
    pub description: String,
    /// Segments scored (at least one snippet inside, blend margins excluded).
    pub scored: usize,
    /// Segments whose snippets mostly show their action.
    pub correct: usize,
    /// `correct / scored`.
    pub fraction: Option<f64>,
    /// Bootstrap replicates of the fraction (sequences resampled).
    pub fraction_replicates: Vec<f64>,
    /// Joint acceleration at the boundaries against the real clips'.
    pub smoothness: Option<TransitionSmoothness>,
    /// Bootstrap replicates of the smoothness ratio (sequences resampled).
    pub smoothness_replicates: Vec<f64>,
    /// Per script (or one entry for the real set): its description, correct and scored segments.
    pub parts: Vec<(String, usize, usize)>,
}

/// One conditional evaluation, cached in the run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalEvaluation {
    /// The protocol.
    pub protocol: ConditionalProtocol,
    /// The sampling seed.
    pub sample_seed: u64,
    /// Frames per snippet of the evaluation classifier.
    pub snippet_len: usize,
    /// Accuracy, diversity, multimodality and FID per class of the generated clips and of the real
    /// reference.
    pub report: ConditionalReport,
    /// Bootstrap replicates of the generated clips' scores.
    pub generated: ConditionalReplicates,
    /// Bootstrap replicates of the real reference's scores.
    pub real: ConditionalReplicates,
    /// FID short of the generated clips against the real statistics of every table.
    pub fid_short: f64,
    /// Its bootstrap replicates.
    pub fid_short_replicates: Vec<f64>,
    /// FID short of the real labelled snippets (the reference row).
    pub real_fid_short: Option<f64>,
    /// Scripted sequences of the model.
    pub script: ScriptSummary,
    /// Real choreographies under the same scoring (absent where the data has none with labels).
    pub real_script: Option<ScriptSummary>,
    /// Bone lengths, joint speed and range of the clips by class against the held-out real clips.
    pub diagnostics: SampleDiagnostics,
    /// The share of the clips' snippets the classifier gives each class.
    pub class_shares: Vec<f64>,
    /// Seconds of generation and scoring.
    pub seconds: f64,
}

/// Bumped when the evaluation changes, so that cached evaluations are redone.
const CONDITIONAL_EVALUATION_VERSION: u32 = 2;

/// The first scripted sequence of every script, `(S, C, T, V)` in the generator's channels, that the
/// report's figure of a conditional row shows.
pub const SCRIPT_SAMPLE: &str = "sample-conditional.npy";

/// The action of every frame of [`SCRIPT_SAMPLE`]'s sequences (JSON: one list of class names per
/// sequence).
pub const SCRIPT_SAMPLE_LABELS: &str = "sample-conditional-labels.json";

/// What one conditional evaluation scores: a run folder's newest checkpoint (a table's row), or one
/// saved checkpoint of it (a milestone of `cargo xtask learning-curve --conditional`).
#[derive(Debug, Clone, Copy)]
pub struct Checkpointed<'a> {
    /// The run folder.
    pub run: &'a Path,
    /// The checkpoint (`None`: the run's newest).
    pub checkpoint: Option<&'a Path>,
    /// Where the cached evaluation and the scripted sample go: the run folder for its newest
    /// checkpoint, the checkpoint's folder otherwise.
    pub out: &'a Path,
}

impl<'a> Checkpointed<'a> {
    /// The newest checkpoint of the run folder `run`, evaluated into it.
    pub fn newest(run: &'a Path) -> Checkpointed<'a> {
        Checkpointed { run, checkpoint: None, out: run }
    }
}

/// Evaluates the conditional run `spec` (trained) with `evaluator`; cached in the run folder by a
/// hash of the classifier, the protocol and the seed.
pub fn evaluate(
    spec: &RunSpec,
    label: &str,
    evaluator: &Evaluator,
    data: &PreparedData,
    settings: &ScaleSettings,
    sample_seed: u64,
    progress: &Progress,
) -> Result<ConditionalEvaluation> {
    let dir = run_dir(spec);
    evaluate_checkpoint(Checkpointed::newest(&dir), label, evaluator, data, settings, sample_seed, progress)
}

/// Evaluates `target` with `evaluator`; cached in `target.out` by a hash of the classifier, the
/// protocol, the seed and (for a saved checkpoint) the checkpoint's file name.
pub fn evaluate_checkpoint(
    target: Checkpointed<'_>,
    label: &str,
    evaluator: &Evaluator,
    data: &PreparedData,
    settings: &ScaleSettings,
    sample_seed: u64,
    progress: &Progress,
) -> Result<ConditionalEvaluation> {
    let protocol = ConditionalProtocol::of(settings);
    let base_key = (
        CONDITIONAL_EVALUATION_VERSION,
        evaluator.classifier.fingerprint(),
        evaluator.real.n_samples,
        &protocol,
        sample_seed,
        bootstrap_config(sample_seed),
    );
    // A table row's key is the one it has always had, so that its cached evaluations stay valid.
    let key = match target.checkpoint {
        None => config_hash(&base_key),
        Some(checkpoint) => {
            let name = checkpoint.file_name().map(|n| n.to_string_lossy().into_owned());
            config_hash(&(base_key, name))
        }
    };
    let cache = target.out.join(format!("eval-conditional-{key}.json"));
    if let Ok(text) = fs::read_to_string(&cache)
        && let Ok(evaluation) = serde_json::from_str::<ConditionalEvaluation>(&text)
    {
        return Ok(evaluation);
    }
    let started = Instant::now();
    let model = Model::load(target.run, target.checkpoint)?;
    let classes = model.classes().to_vec();
    let k = classes.len();
    let n_classes = evaluator.classifier.config().n_classes;
    if k != n_classes {
        bail!("{label}: the model has {k} classes, the evaluation classifier {n_classes}");
    }
    progress.start_phase(&format!("{label}: generating and scoring by class and by script"), 3);

    // Clips by class: clip j of class c is sequence c * per_class + j of the sampling seed.
    let mut clips = Vec::with_capacity(k * protocol.per_class);
    let mut labels = Vec::with_capacity(k * protocol.per_class);
    for class in 0..k {
        for j in 0..protocol.per_class {
            let index = (class * protocol.per_class + j) as u64;
            clips.push(model.sample_class(sample_seed, index, protocol.clip_frames, class)?);
            labels.push(class);
        }
    }
    let positions = evaluator.space.clips(stack_clips(&clips)?)?;
    let diagnostics =
        SampleDiagnostics::of(root_centred(positions.clone()).view(), &evaluator.bones, &evaluator.reference);
    let eval_config = EvalConfig::default();
    let features = snippet_features(&evaluator.classifier, positions.view(), &eval_config)
        .with_context(|| format!("{label}: classifying the clips by class"))?;
    let held_out: Vec<ArrayView3<'_, f32>> = data.held_out.clips.iter().map(|c| c.view()).collect();
    let (real_snippets, real_groups) =
        LabelledSnippets::of_clips(&evaluator.classifier, &held_out, &data.held_out.labels, 256)?;
    let report =
        score_conditional(&features, &labels, Some(&real_snippets), classes.clone(), &protocol.pairs)?;
    let boot = bootstrap_config(sample_seed);
    let used = features.features.shape()[1];
    let rows = flatten_snippets(features.features.view());
    let scores = flatten_snippets(features.probabilities.view());
    let groups: Vec<usize> = (0..rows.nrows()).map(|r| r / used).collect();
    let generated = conditional_replicates(
        rows.view(),
        scores.view(),
        &repeat_labels(&labels, used),
        &groups,
        &protocol.pairs,
        &boot,
    )?;
    let real = conditional_replicates(
        real_snippets.features.view(),
        real_snippets.probabilities.view(),
        &real_snippets.labels,
        &real_groups,
        &protocol.pairs,
        &boot,
    )?;
    let short = EvalConfig { protocols: vec![Protocol::Short], ..EvalConfig::default() };
    let fid_report = score_features(&features, &evaluator.real, &short)?;
    let fid_short = fid_report.score(Protocol::Short).map(|s| s.fid).context("FID short is computed")?;
    let fid_boot = bootstrap(
        features.features.view(),
        features.probabilities.view(),
        &evaluator.real,
        &[Protocol::Short],
        1,
        &boot,
    )?;
    let fid_short_replicates =
        fid_boot.of(Protocol::Short).map(|b| b.fid_replicates.clone()).unwrap_or_default();
    let real_fid_short = csgn_metrics::stats::FeatureStats::from_features(real_snippets.features.view())
        .ok()
        .and_then(|stats| csgn_metrics::stats::frechet_distance(&stats, &evaluator.real).ok());
    progress.advance(1, 0.0);

    let script =
        score_model_scripts(target.out, &model, &classes, &protocol, evaluator, &held_out, sample_seed)
            .with_context(|| format!("{label}: scripted sequences"))?;
    progress.advance(1, 0.0);
    let real_script = match &data.calibration {
        CalibrationSource::Synthetic { seed } => {
            Some(score_real_choreographies(*seed, &protocol, evaluator, &held_out, sample_seed)?)
        }
        CalibrationSource::HeldOut(_) => None,
    };
    progress.advance(1, 0.0);
    let evaluation = ConditionalEvaluation {
        protocol,
        sample_seed,
        snippet_len: evaluator.classifier.config().snippet_len,
        report,
        generated,
        real,
        fid_short,
        fid_short_replicates,
        real_fid_short,
        script,
        real_script,
        diagnostics,
        class_shares: features.class_shares(),
        seconds: started.elapsed().as_secs_f64(),
    };
    write_atomic(&cache, &serde_json::to_string_pretty(&evaluation)?)?;
    Ok(evaluation)
}

/// `(N, C, T, V)` of clips of one length.
fn stack_clips(clips: &[Array3<f32>]) -> Result<Array4<f32>> {
    let views: Vec<_> = clips.iter().map(|c| c.view()).collect();
    Ok(stack(Axis(0), &views)?)
}

/// The three-action scripts of `k` classes: classes `3 s, 3 s + 1, 3 s + 2` for script `s` (the last
/// wraps around to the first classes when `k` is not a multiple of 3), so that every class is asked
/// for once.
pub fn script_classes(k: usize) -> Vec<[usize; 3]> {
    (0..k.div_ceil(3)).map(|s| [3 * s % k, (3 * s + 1) % k, (3 * s + 2) % k]).collect()
}

/// The predicted class of every snippet of every sequence, cut at `stride`.
fn predicted_snippets(
    evaluator: &Evaluator,
    positions: &Array4<f32>,
    stride: usize,
) -> Result<Vec<Vec<usize>>> {
    let snippet_len = evaluator.classifier.config().snippet_len;
    let config = EvalConfig { snippets: SnippetConfig { snippet_len, stride }, ..EvalConfig::default() };
    Ok(snippet_features(&evaluator.classifier, positions.view(), &config)?.predicted_classes())
}

/// Generates every script of [`script_classes`] `per_script` times and scores the sequences; writes
/// the first sequence of each script into `run_dir` ([`SCRIPT_SAMPLE`], [`SCRIPT_SAMPLE_LABELS`]).
fn score_model_scripts(
    run_dir: &Path,
    model: &Model,
    classes: &[String],
    protocol: &ConditionalProtocol,
    evaluator: &Evaluator,
    real: &[ArrayView3<'_, f32>],
    sample_seed: u64,
) -> Result<ScriptSummary> {
    let mut sequences = Vec::new();
    let mut all_segments = Vec::new();
    let mut owners = Vec::new();
    let mut figure = Vec::new();
    let mut figure_labels: Vec<Vec<String>> = Vec::new();
    let scripts = script_classes(classes.len());
    for (s, triple) in scripts.iter().enumerate() {
        let script = Script {
            segments: triple
                .iter()
                .map(|&label| ScriptSegment {
                    label,
                    class: classes[label].clone(),
                    frames: protocol.segment_frames,
                })
                .collect(),
        };
        let segments: Vec<Segment> = triple
            .iter()
            .enumerate()
            .map(|(i, &label)| Segment {
                label,
                start: i * protocol.segment_frames,
                end: (i + 1) * protocol.segment_frames,
            })
            .collect();
        for j in 0..protocol.per_script {
            let index = (s * protocol.per_script + j) as u64;
            // The scripts' sequences come from their own stream of the sampling seed.
            sequences.push(model.sample_script(
                sample_seed.wrapping_add(1),
                index,
                &script,
                protocol.blend_steps,
            )?);
            all_segments.push(segments.clone());
            owners.push(s);
            if j == 0 {
                figure.push(sequences.last().expect("just pushed").clone());
                figure_labels.push(
                    script.segments.iter().flat_map(|seg| vec![seg.class.clone(); seg.frames]).collect(),
                );
            }
        }
    }
    write_npy(&run_dir.join(SCRIPT_SAMPLE), &stack_clips(&figure)?)?;
    write_atomic(&run_dir.join(SCRIPT_SAMPLE_LABELS), &serde_json::to_string(&figure_labels)?)?;
    let names: Vec<String> = scripts
        .iter()
        .map(|t| t.iter().map(|&c| classes[c].as_str()).collect::<Vec<_>>().join(", "))
        .collect();
    let positions = evaluator.space.clips(stack_clips(&sequences)?)?;
    let description = format!(
        "{} three-action scripts ({}), {} sequences each, segments of {} frames blended over {} latent steps",
        scripts.len(),
        names.join("; "),
        protocol.per_script,
        protocol.segment_frames,
        protocol.blend_steps
    );
    let seed = sample_seed.wrapping_add(1);
    let set = ScriptSet { positions, segments: all_segments, owners, names, description };
    summarise_scripts(evaluator, &set, protocol, real, seed)
}

/// Scores `protocol.real_sequences` held-out synthetic choreographies (csgn-data's long sequences of
/// `seed`, the calibration rows' source, 3 segments' frames long) under the same rules: their segments
/// are the runs of equal frame labels.
fn score_real_choreographies(
    seed: u64,
    protocol: &ConditionalProtocol,
    evaluator: &Evaluator,
    real: &[ArrayView3<'_, f32>],
    sample_seed: u64,
) -> Result<ScriptSummary> {
    let generator = SynthGenerator::new(SynthConfig::clean(), seed);
    let n_frames = 3 * protocol.segment_frames;
    let mut sequences = Vec::new();
    let mut all_segments = Vec::new();
    for i in 0..protocol.real_sequences as u64 {
        let sequence = generator.sequence(i, n_frames);
        let mut segments: Vec<Segment> = Vec::new();
        for (frame, &label) in sequence.labels.iter().enumerate() {
            match segments.last_mut() {
                Some(last) if last.label == label => last.end = frame + 1,
                _ => segments.push(Segment { label, start: frame, end: frame + 1 }),
            }
        }
        sequences.push(sequence.data);
        all_segments.push(segments);
    }
    let owners = vec![0; sequences.len()];
    let description = format!(
        "{} held-out synthetic choreographies of {n_frames} frames (seed {seed}), segments as their frame \
         labels change",
        sequences.len()
    );
    let names = vec!["real choreographies".to_string()];
    let positions = stack_clips(&sequences)?;
    let seed = sample_seed.wrapping_add(2);
    let set = ScriptSet { positions, segments: all_segments, owners, names, description };
    summarise_scripts(evaluator, &set, protocol, real, seed)
}

/// Scripted sequences and what they should show.
struct ScriptSet {
    /// The sequences `(N, C, T, V)` as the classifier sees them.
    positions: Array4<f32>,
    /// The segments of every sequence.
    segments: Vec<Vec<Segment>>,
    /// The part (script) of every sequence, an index into `names`.
    owners: Vec<usize>,
    /// The parts' names.
    names: Vec<String>,
    /// What the set is, for the notes.
    description: String,
}

/// Per-segment accuracy and smoothness of a script set, pooled and per part, with bootstrap
/// replicates over the sequences (seed `seed`).
fn summarise_scripts(
    evaluator: &Evaluator,
    set: &ScriptSet,
    protocol: &ConditionalProtocol,
    real: &[ArrayView3<'_, f32>],
    seed: u64,
) -> Result<ScriptSummary> {
    let ScriptSet { positions, segments, owners, names, description } = set;
    let predicted = predicted_snippets(evaluator, positions, protocol.script_stride)?;
    let snippet_len = evaluator.classifier.config().snippet_len;
    let snippets = SnippetConfig { snippet_len, stride: protocol.script_stride };
    let n_classes = evaluator.classifier.config().n_classes;
    let mut per_sequence = Vec::with_capacity(predicted.len());
    let mut parts: Vec<(String, usize, usize)> = names.iter().map(|n| (n.clone(), 0, 0)).collect();
    for ((p, segs), &owner) in predicted.iter().zip(segments).zip(owners) {
        let result = segment_accuracy(p, &snippets, segs, protocol.blend_margin, n_classes)?;
        parts[owner].1 += result.correct;
        parts[owner].2 += result.scored;
        per_sequence.push((result.correct, result.scored));
    }
    let correct: usize = per_sequence.iter().map(|c| c.0).sum();
    let scored: usize = per_sequence.iter().map(|c| c.1).sum();
    let sequences: Vec<ArrayView3<'_, f32>> = positions.outer_iter().collect();
    let boundaries: Vec<Vec<usize>> = segments.iter().map(|s| boundaries_of(s)).collect();
    let smoothness = transition_smoothness(&sequences, &boundaries, real, protocol.boundary_window).ok();
    let boot = bootstrap_config(seed);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(boot.seed);
    let n = per_sequence.len();
    let mut fraction_replicates = Vec::with_capacity(boot.resamples);
    let mut smoothness_replicates = Vec::new();
    for _ in 0..boot.resamples {
        let drawn: Vec<usize> = (0..n).map(|_| rand::RngExt::random_range(&mut rng, 0..n)).collect();
        let (c, s) =
            drawn.iter().fold((0, 0), |acc, &i| (acc.0 + per_sequence[i].0, acc.1 + per_sequence[i].1));
        if s > 0 {
            fraction_replicates.push(c as f64 / s as f64);
        }
        if smoothness.is_some() {
            let seqs: Vec<ArrayView3<'_, f32>> = drawn.iter().map(|&i| sequences[i]).collect();
            let bounds: Vec<Vec<usize>> = drawn.iter().map(|&i| boundaries[i].clone()).collect();
            if let Ok(t) = transition_smoothness(&seqs, &bounds, real, protocol.boundary_window) {
                smoothness_replicates.push(t.ratio);
            }
        }
    }
    Ok(ScriptSummary {
        description: description.clone(),
        scored,
        correct,
        fraction: (scored > 0).then(|| correct as f64 / scored as f64),
        fraction_replicates,
        smoothness,
        smoothness_replicates,
        parts,
    })
}

/// An estimate of `value` from its bootstrap replicates (the finite ones), times `scale`; the value
/// alone where no replicate is finite.
fn estimate(value: f64, replicates: &[f64], scale: f64) -> Cell {
    let finite: Vec<f64> = replicates.iter().filter(|v| v.is_finite()).map(|v| v * scale).collect();
    if finite.is_empty() {
        return Cell::Value(value * scale);
    }
    Cell::Estimate(Estimate::from_replicates(value * scale, finite))
}

/// The per-segment accuracy and boundary smoothness cells of a script summary.
fn script_cells(summary: Option<&ScriptSummary>, why: &str) -> [Cell; 2] {
    let Some(summary) = summary else { return [Cell::Missing(why.into()), Cell::Missing(why.into())] };
    let fraction = match summary.fraction {
        Some(f) => estimate(f, &summary.fraction_replicates, 100.0),
        None => Cell::Missing("no segment held a whole snippet".into()),
    };
    let smoothness = match &summary.smoothness {
        Some(s) => estimate(s.ratio, &summary.smoothness_replicates, 1.0),
        None => Cell::Missing("no boundary to measure".into()),
    };
    [fraction, smoothness]
}

/// The cells of a conditional CSGN row ([`crate::report::CONDITIONAL_COLUMNS`]).
pub fn model_cells(evaluation: &ConditionalEvaluation) -> Vec<Cell> {
    let scores = &evaluation.report.generated;
    let replicates = &evaluation.generated;
    let mut cells = vec![
        estimate(scores.accuracy.top1, &replicates.top1, 100.0),
        estimate(scores.accuracy.top5, &replicates.top5, 100.0),
        estimate(scores.diversity.value, &replicates.diversity, 1.0),
        match scores.multimodality.value {
            Some(v) => estimate(v, &replicates.multimodality, 1.0),
            None => Cell::Missing("no class has 2 clips".into()),
        },
        estimate(evaluation.fid_short, &evaluation.fid_short_replicates, 1.0),
        match scores.fid_per_class.as_ref().and_then(|f| f.mean) {
            Some(mean) => Cell::Value(mean),
            None => Cell::Missing("too few clips per class".into()),
        },
    ];
    cells.extend(script_cells(Some(&evaluation.script), ""));
    cells
}

/// The cells of the real reference row, from any conditional row's evaluation (all share the
/// held-out clips and the classifier).
pub fn real_cells(evaluation: &ConditionalEvaluation) -> Vec<Cell> {
    let mut cells = match &evaluation.report.real {
        Some(real) => vec![
            estimate(real.accuracy.top1, &evaluation.real.top1, 100.0),
            estimate(real.accuracy.top5, &evaluation.real.top5, 100.0),
            estimate(real.diversity.value, &evaluation.real.diversity, 1.0),
            match real.multimodality.value {
                Some(v) => estimate(v, &evaluation.real.multimodality, 1.0),
                None => Cell::Missing("no class has 2 clips".into()),
            },
        ],
        None => vec![Cell::Missing("not scored".into()); 4],
    };
    cells.push(match evaluation.real_fid_short {
        Some(fid) => Cell::Value(fid),
        None => Cell::Missing("too few real snippets".into()),
    });
    cells.push(Cell::Missing("the real side of FID per class".into()));
    cells.extend(script_cells(evaluation.real_script.as_ref(), "the data has no labelled long sequences"));
    cells
}

/// The notes under the conditional table: the protocol, the targets of the conditional model and
/// whether each row meets them, and which critic the measurements choose.
pub fn notes(table: &TableResult, evaluations: &[(String, ConditionalEvaluation)]) -> Vec<String> {
    let mut notes = Vec::new();
    let Some((_, first)) = evaluations.first() else { return notes };
    let p = &first.protocol;
    let k = first.report.class_names.len();
    notes.push(format!(
        "Protocol: {} clips of {} frames per class ({} classes, {} clips), each asked for its class at every \
         latent step, cut into back-to-back {}-frame snippets that the evaluation classifier scores, every \
         snippet with its clip's label; the real row scores the held-out clips of every table the same way. \
         Diversity: {} random pairs of snippets; multimodality: {} pairs within each class (Action2Motion, ACM \
         MM 2020, section 5). FID short is against the real statistics of the other tables; FID per class \
         against the held-out clips of the class (mean over the classes). Intervals are 95 % percentile \
         bootstrap intervals over the clips (200 resamples), as in the other tables.",
        p.per_class,
        p.clip_frames,
        k,
        p.per_class * k,
        first.snippet_len,
        p.pairs.pairs,
        p.pairs.per_class_pairs,
    ));
    if let Some((_, evaluation)) = evaluations.first() {
        notes.push(format!(
            "Scripts: {}. A segment counts as shown when most of its {}-frame snippets (stride {}, {} frames \
             at each shared boundary left out) are classified as its action; boundary acceleration is the \
             mean joint acceleration within {} frames of a transition over the real clips' mean (1: as \
             smooth as the data). The real row: {}.",
            evaluation.script.description,
            evaluation.snippet_len,
            p.script_stride,
            p.blend_margin,
            p.boundary_window,
            evaluation.real_script.as_ref().map_or("no labelled long sequences", |r| r.description.as_str()),
        ));
    }
    let real_top1 = first.report.real.as_ref().map(|r| r.accuracy.top1);
    let real_diversity = first.report.real.as_ref().map(|r| r.diversity.value);
    for (label, evaluation) in evaluations {
        let scores = &evaluation.report.generated;
        let mut checks = Vec::new();
        if let Some(real) = real_top1 {
            let ratio = scores.accuracy.top1 / real;
            checks.push(format!(
                "top-1 {:.1} % is {:.0} % of the real clips' {:.1} % (target: at least 80 %: {})",
                100.0 * scores.accuracy.top1,
                100.0 * ratio,
                100.0 * real,
                met(ratio >= 0.8)
            ));
        }
        if let Some(real) = real_diversity {
            let off = (scores.diversity.value - real).abs() / real;
            checks.push(format!(
                "diversity {:.3} is {:.0} % off the real {:.3} (target: within 20 %: {})",
                scores.diversity.value,
                100.0 * off,
                real,
                met(off <= 0.2)
            ));
        }
        if let Some(fraction) = evaluation.script.fraction {
            checks.push(format!(
                "{} of {} script segments shown, {:.1} % (target: at least 70 %: {})",
                evaluation.script.correct,
                evaluation.script.scored,
                100.0 * fraction,
                met(fraction >= 0.7)
            ));
        }
        let per_script: Vec<String> = evaluation
            .script
            .parts
            .iter()
            .map(|(name, correct, scored)| format!("{name}: {correct} of {scored}"))
            .collect();
        notes.push(format!("{label}: {}. Per script: {}.", checks.join("; "), per_script.join("; ")));
    }
    notes.extend(choose(table));
    notes
}

/// "met" or "not met".
fn met(ok: bool) -> &'static str {
    if ok { "met" } else { "not met" }
}

/// What the table's numbers choose between the first design and the others: for each other design,
/// the row whose top-1 accuracy interval lies above the other's, else the one whose per-segment
/// accuracy interval does; not separated otherwise (then the first design, the simpler, stays).
pub fn choose(table: &TableResult) -> Vec<String> {
    let find = |design: ConditionalDesign| table.rows.iter().find(|r| r.label == row_label(design));
    let Some(first) = find(DESIGNS[0]) else { return Vec::new() };
    DESIGNS[1..]
        .iter()
        .filter_map(|&design| find(design).map(|row| (design, row)))
        .map(|(design, other)| {
            let what = if design.trains_longer() {
                "budget"
            } else if design.label_norm {
                "conditional batch norm"
            } else {
                "critic"
            };
            compare(&table.columns, first, other).map_or_else(
                || {
                    format!(
                        "Choice of {what}: {} and {} are not separated by their intervals on top-1 or \
                         per-segment accuracy; the first, the simpler, stays the default.",
                        first.label, other.label
                    )
                },
                |(winner, loser, column, a, b)| {
                    format!(
                        "Choice of {what}: {winner} ({column} {:.1} against {:.1} for {loser}, intervals apart).",
                        a.max(b),
                        a.min(b)
                    )
                },
            )
        })
        .collect()
}

/// The better of rows `a` and `b` on the first of top-1 and per-segment accuracy whose intervals do not
/// overlap: `(winner, loser, column, a's value, b's value)`; `None` when neither column separates them.
fn compare<'a>(
    columns: &[String],
    a: &'a RowResult,
    b: &'a RowResult,
) -> Option<(&'a str, &'a str, &'static str, f64, f64)> {
    for column in ["Top-1 (%)", "Per-segment accuracy (%)"] {
        let (Some(ca), Some(cb)) = (a.cell(columns, column), b.cell(columns, column)) else { continue };
        let (Some(ia), Some(ib), Some(va), Some(vb)) = (ca.interval(), cb.interval(), ca.value(), cb.value())
        else {
            continue;
        };
        if !ia.overlaps(ib) {
            let (winner, loser) = if vb > va { (&b.label, &a.label) } else { (&a.label, &b.label) };
            return Some((winner, loser, column, va, vb));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::script_classes;

    #[test]
    fn the_scripts_ask_for_every_class_once_in_triples() {
        assert_eq!(script_classes(12), vec![[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]]);
        let five = script_classes(5);
        assert_eq!(five, vec![[0, 1, 2], [3, 4, 0]]);
        let asked: std::collections::BTreeSet<usize> = five.iter().flatten().copied().collect();
        assert_eq!(asked.len(), 5);
    }
}
