//! `cargo xtask reproduce`: the paper's Tables 2, 3 and 4 end to end.
//!
//! [`reproduce`] prepares the data ([`dataset`]: the generators and the evaluation classifier never
//! share a clip), trains or loads the ST-GCN evaluation classifier and the real statistics
//! ([`classifier`]), plans every generator configuration the chosen tables need ([`plan`]: Table 2's
//! CSGN, Table 3's length-scale rows, Table 4's six designs; equal configurations share one run),
//! trains each run with csgn-train's `Trainer` ([`runs`]: a folder per run named by the hash of its
//! full configuration; finished runs are skipped, unfinished ones resume from their last checkpoint),
//! generates `N` long sequences from each, scores the short, mean-ensemble and mean-time FID and IS
//! (csgn-metrics' `evaluate`), and writes `REPORT.md`, the tables as CSV and JSON, and the figures
//! ([`report`], [`figures`]) into the output folder, with the paper's numbers ([`paper`]) beside ours.
//! [`progress`] draws one display for the whole job.
//!
//! ```
//! use xtask::options::{Scale, TableId};
//! use xtask::plan::ScaleSettings;
//!
//! // The quick scale: a smoke run; sequences of 32 M frames.
//! let quick = ScaleSettings::of(Scale::Quick);
//! assert_eq!(quick.n_frames(), 32 * quick.n_snippets);
//! assert_eq!(TableId::parse_list("4,2,2").unwrap(), vec![TableId::Table2, TableId::Table4]);
//! ```

pub mod baselines;
pub mod calibration;
pub mod classifier;
pub mod conditional;
pub mod conditional_curve;
pub mod dataset;
pub mod figures;
pub mod options;
pub mod paper;
pub mod plan;
pub mod progress;
pub mod report;
pub mod runs;
pub mod study;
pub mod verdict;
pub mod versions;

use std::fmt::Write as _;
use std::fs;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::nn::Module;
use csgn_train::config::TrainConfig;
use csgn_train::model::{Generator, ModelConfig, OutputHead, table4_variants};
use csgn_train::trainer::Trainer;
use rand::SeedableRng;
use serde::Serialize;

use crate::conditional::DESIGNS;
use crate::options::{ReproduceOptions, Scale, TableId};
use crate::plan::{Plan, RowSource, ScaleSettings};
use crate::progress::Progress;
use crate::report::{Cell, RepeatResult, RowResult, SeedSpread, TableResult};
use crate::runs::{TrainStatus, Which};

/// What a call of [`reproduce`] did.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Whether every table was written (false when the step budget interrupted training).
    pub complete: bool,
    /// The output folder.
    pub out: PathBuf,
    /// The tables (empty when interrupted).
    pub tables: Vec<TableResult>,
    /// Generator steps trained in this call.
    pub trained_steps: u64,
    /// Runs resumed from a checkpoint in this call.
    pub resumed_runs: usize,
    /// Runs found finished and skipped.
    pub skipped_runs: usize,
    /// Distinct training runs of the plan.
    pub n_runs: usize,
    /// Wall-clock seconds of this call.
    pub seconds: f64,
    /// The plan as printed.
    pub plan_text: String,
}

/// Estimated seconds of the parts of a plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// Seconds per generator step, per run.
    pub step_seconds: Vec<f64>,
    /// Classifier training.
    pub classifier_seconds: f64,
    /// Generation and scoring of one row.
    pub eval_seconds: f64,
    /// Table 4's parameter counts at paper size.
    pub params_seconds: f64,
    /// Whether the step times were measured on this machine just now (else taken from BENCHMARKS.md).
    pub measured: bool,
}

impl Estimate {
    /// The whole job.
    pub fn total(&self, plan: &Plan) -> f64 {
        let training: f64 = plan.runs.iter().zip(&self.step_seconds).map(|(r, s)| r.steps() as f64 * s).sum();
        training
            + self.classifier_seconds
            + self.eval_seconds * plan.n_evaluations() as f64
            + self.params_seconds
    }
}

/// Seconds per step of the tiny preset at batch 16 and 32 frames on the 2-core development machine
/// under load (BENCHMARKS.md, csgn-train: 0.65 s with 5 critic steps).
const TINY_STEP_SECONDS: f64 = 0.65;

/// A CSGN step's CPU time at `preset` as a multiple of the tiny preset's, for the presets that
/// [`TINY_STEP_SECONDS`] scales to: the small preset's step took 1.48 times the tiny one's in the
/// learning-curve study (1222-1231 CPU-seconds for 1000 steps against 829-832; BENCHMARKS.md,
/// csgn-train, "Session 18"). `None`: a paper-size preset.
fn preset_step_factor(preset: &str) -> Option<f64> {
    match preset {
        "tiny" => Some(1.0),
        "small" => Some(1.48),
        _ => None,
    }
}

/// Seconds per step of the paper-ntu preset at batch 32, 64 frames, 5 critic steps (BENCHMARKS.md,
/// csgn-train: 64.6 s); the paper-size baselines are counted at the same rate.
const PAPER_STEP_SECONDS: f64 = 64.6;

/// Seconds per step of a tiny baseline (ERD measured at 0.04 s at batch 8; a margin for the GANs).
const BASELINE_STEP_SECONDS: f64 = 0.1;

/// Everything a reproduction decides before it trains: the settings, the data, Table 2's CSGN
/// configuration, the plan of runs (with its repeats) and the one evaluation classifier.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The scale's settings.
    pub settings: ScaleSettings,
    /// The prepared data.
    pub data: dataset::PreparedData,
    /// The configuration of Table 2's CSGN row (repeat 0).
    pub base: TrainConfig,
    /// The plan.
    pub plan: Plan,
    /// The evaluation classifier, shared by every row and repeat.
    pub classifier: classifier::ClassifierSpec,
}

/// Prepares the data of `options` under the output folder `out` and plans the reproduction (nothing
/// is trained).
pub fn setup(options: &ReproduceOptions, out: &std::path::Path) -> Result<Setup> {
    if options.repeats == 0 {
        bail!("--repeats: every row needs at least one training run (got 0)");
    }
    let settings = ScaleSettings::of(options.scale);
    let data = dataset::prepare(&options.dataset, &settings, options.seed, &out.join("data"))?;
    let base = base_config(&settings, &data, options.seed);
    let plan =
        Plan::build_repeated(settings.clone(), &options.tables, &base, &out.join("runs"), options.repeats)?;
    let classifier = classifier::spec(&data, &settings, options.seed)?;
    Ok(Setup { settings, data, base, plan, classifier })
}

/// The progress label of a run: `run 3/12 csgn-gc`, with ` seed 2/3` when rows are repeated.
pub fn run_label(plan: &Plan, idx: usize) -> String {
    let spec = &plan.runs[idx];
    let mut label = format!("run {}/{} {}", idx + 1, plan.runs.len(), spec.slug);
    if plan.repeats() > 1 {
        let _ = write!(label, " seed {}/{}", spec.repeat + 1, plan.repeats());
    }
    label
}

/// The CSGN configuration of Table 2's CSGN row at `settings` on `data`.
pub fn base_config(settings: &ScaleSettings, data: &dataset::PreparedData, seed: u64) -> TrainConfig {
    let mut config = TrainConfig::example();
    config.run.seed = seed;
    config.skeleton = data.skeleton_section.clone();
    config.model.preset = Some(settings.preset.clone());
    config.data.source = data.generator_source.clone();
    config.data.seq_len = settings.seq_len;
    let t = &mut config.training;
    t.steps = settings.steps;
    t.batch_size = settings.batch_size;
    t.n_critic = settings.n_critic;
    t.generator_ema = settings.generator_ema;
    t.lr = settings.lr;
    t.edge_margin = settings.edge_margin;
    t.critic_lr = settings.critic_lr;
    t.betas = settings.betas;
    // The paper's head is left unset, so that configurations (and run hashes) of the scales that
    // keep it do not change. Quaternion data (MikuMikuDance) takes 4 output channels and the paper's
    // head: the kinematic head builds positions.
    let positions = data.space.generator_channels() == 3;
    let output = if positions { settings.output } else { OutputHead::Coordinates };
    config.model.output = (output != OutputHead::Coordinates).then_some(output);
    if !positions {
        config.model.out_channels = Some(data.space.generator_channels());
    }
    config.model.temporal_kernel = settings.temporal_kernel;
    let t = &mut config.training;
    // The paper's spectrum 0 ~ 100 at paper size; at the smaller scales the csgn-train example's base
    // scale, chosen for the tiny preset's 16 latent channels.
    if settings.scale == Scale::Paper {
        t.latent_base_scale = csgn_gp::PAPER_BASE_SCALE;
    }
    t.checkpoint_every = settings.checkpoint_every;
    t.keep_checkpoints = 2;
    t.diagnostics_every = settings.diagnostics_every;
    t.diagnostics_batch = 8;
    config
}

/// Estimates the plan's durations; with `measure`, times two training steps of every run's model on
/// this machine (after one warm-up step).
pub fn estimate(plan: &Plan, measure: bool) -> Result<Estimate> {
    let s = &plan.settings;
    let scale_factor =
        (s.batch_size as f64 / 16.0) * (s.seq_len as f64 / 32.0) * (s.n_critic as f64 + 2.0) / 7.0;
    let mut step_seconds = Vec::new();
    // Repeats differ only in their seed: each configuration is timed once.
    let mut measured: Vec<(String, f64)> = Vec::new();
    for spec in &plan.runs {
        if measure {
            // Runs are timed by configuration without seed, name and folder: repeats, and rows
            // that share a model, are timed once.
            let key = match &spec.kind {
                plan::RunKind::Csgn(config) => {
                    let mut unseeded = config.clone();
                    unseeded.run.seed = 0;
                    unseeded.run.name = String::new();
                    unseeded.run.out_dir = Default::default();
                    plan::config_hash(&unseeded)
                }
                plan::RunKind::Baseline(config) => {
                    let mut unseeded = config.clone();
                    unseeded.run.seed = 0;
                    unseeded.run.name = String::new();
                    unseeded.run.out_dir = Default::default();
                    plan::config_hash(&unseeded)
                }
            };
            if let Some((_, seconds)) = measured.iter().find(|(k, _)| *k == key) {
                step_seconds.push(*seconds);
                continue;
            }
            let seconds = time_two_steps(&spec.kind)?;
            measured.push((key, seconds));
            step_seconds.push(seconds);
            continue;
        }
        let seconds = if let Some(config) = runs::csgn_config(spec) {
            match preset_step_factor(config.model.preset.as_deref().unwrap_or(&s.preset)) {
                Some(factor) => TINY_STEP_SECONDS * scale_factor * factor,
                None => PAPER_STEP_SECONDS,
            }
        } else if s.baseline_preset() != "tiny" {
            PAPER_STEP_SECONDS
        } else {
            // The tiny baselines train at about 0.04 s per step at batch 8 (quick scale, measured).
            BASELINE_STEP_SECONDS * scale_factor
        };
        step_seconds.push(seconds);
    }
    // Classifier: about 2 ms per clip and epoch for the tiny ST-GCN; generation and scoring about
    // 0.1 ms per generated frame (both measured on the development machine).
    let classifier_factor = match s.classifier.as_str() {
        "tiny" => 1.0,
        "small" => 4.0,
        _ => 30.0,
    };
    let classifier_seconds = 0.002 * classifier_factor * (s.classifier_clips * s.classifier_epochs) as f64;
    // Generation is counted at the training step's ratio between presets (not measured on its own).
    let preset_factor = preset_step_factor(&s.preset).unwrap_or(50.0);
    let eval_seconds = 1e-4 * preset_factor * (s.n_sequences * s.n_frames()) as f64 + 1.0;
    let params_seconds = if plan.tables.contains(&TableId::Table4) { 5.0 } else { 0.0 };
    Ok(Estimate { step_seconds, classifier_seconds, eval_seconds, params_seconds, measured: measure })
}

/// Seconds per training step of a run's model on this machine, in memory: the mean of two steps
/// after one warm-up step. A Two-Stage baseline is timed in both stages, and its two step times are
/// weighted by the stages' shares of the steps (its sequence stage costs far more per step).
fn time_two_steps(kind: &plan::RunKind) -> Result<f64> {
    use csgn_train::baselines::{BaselineConfig, BaselineTrainer, ModelSpec};
    let time_baseline = |config: BaselineConfig| -> Result<f64> {
        let mut trainer = BaselineTrainer::in_memory(config)?;
        time_steps(|| trainer.train_step().map(|_| ()).map_err(Into::into))
    };
    match kind {
        plan::RunKind::Csgn(config) => {
            let mut probe = (**config).clone();
            probe.training.steps = 3;
            let mut trainer = Trainer::new(probe, None, &[])?;
            time_steps(|| trainer.train_step().map(|_| ()).map_err(Into::into))
        }
        plan::RunKind::Baseline(config) => match &config.model {
            ModelSpec::TwoStage(spec) => {
                let pose_share = spec.pose_fraction;
                let pose = time_baseline((**config).clone())?;
                let mut sequence_only = (**config).clone();
                if let ModelSpec::TwoStage(m) = &mut sequence_only.model {
                    m.pose_fraction = 0.0;
                }
                let sequence = time_baseline(sequence_only)?;
                Ok(pose_share * pose + (1.0 - pose_share) * sequence)
            }
            _ => time_baseline((**config).clone()),
        },
    }
}

/// The mean seconds of two calls of `step` after one warm-up call.
fn time_steps(mut step: impl FnMut() -> Result<()>) -> Result<f64> {
    step()?;
    let started = Instant::now();
    step()?;
    step()?;
    Ok(started.elapsed().as_secs_f64() / 2.0)
}

fn duration_text(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s >= 86_400 {
        format!("{:.1} days", seconds / 86_400.0)
    } else if s >= 3600 {
        format!("{} h {:02} min", s / 3600, (s % 3600) / 60)
    } else {
        format!("{} min {:02} s", s / 60, s % 60)
    }
}

/// The plan as text: settings, repeats, the classifier, runs with their estimated durations, rows,
/// total ETA.
pub fn plan_text(
    plan: &Plan,
    estimate: &Estimate,
    options: &ReproduceOptions,
    classifier: &classifier::ClassifierSpec,
) -> String {
    let s = &plan.settings;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Plan: {} at scale {} on {} (seed {}), output {}",
        plan.tables.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "),
        s.scale,
        options.dataset,
        options.seed,
        options.out.display()
    );
    let _ = writeln!(
        out,
        "  generators: preset {}, {} steps x {} critic steps, batch {}, {} frames per clip; N = {} sequences \
         of {} frames (M = {} snippets); classifier ST-GCN {} for {} epochs on {} clips",
        s.preset,
        s.steps,
        s.n_critic,
        s.batch_size,
        s.seq_len,
        s.n_sequences,
        s.n_frames(),
        s.n_snippets,
        s.classifier,
        s.classifier_epochs,
        s.classifier_clips
    );
    let seeds = |seeds: &[u64]| seeds.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
    let _ = writeln!(
        out,
        "  repeats: K = {} training run(s) per generator row (training seeds {}; sampling seeds {})",
        plan.repeats(),
        seeds(&plan.train_seeds),
        seeds(&plan.sample_seeds())
    );
    let _ = writeln!(
        out,
        "  evaluation classifier (one for all rows and repeats): classifier/{} (seed {})",
        classifier.hash, classifier.config.seed
    );
    let _ = writeln!(
        out,
        "  step times {} on this machine",
        if estimate.measured { "measured just now" } else { "estimated from BENCHMARKS.md" }
    );
    let _ = writeln!(out, "  classifier: ~{}", duration_text(estimate.classifier_seconds));
    for (i, (spec, secs)) in plan.runs.iter().zip(&estimate.step_seconds).enumerate() {
        let done = runs::run_dir(spec).join(runs::DONE).exists();
        let repeat = if plan.repeats() > 1 {
            format!(" (seed {}/{}: {})", spec.repeat + 1, plan.repeats(), spec.seed())
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "  run {}/{} {}{repeat}: {} steps at {:.2} s/step, ~{}{}",
            i + 1,
            plan.runs.len(),
            spec.folder_name(),
            spec.steps(),
            secs,
            duration_text(spec.steps() as f64 * secs),
            if done { " (finished, cached)" } else { "" }
        );
    }
    let n_rows = plan.rows.iter().filter(|r| !r.source.runs().is_empty()).count();
    let _ = writeln!(
        out,
        "  evaluations: {} ({n_rows} rows x {} repeats) at ~{} each",
        plan.n_evaluations(),
        plan.repeats(),
        duration_text(estimate.eval_seconds)
    );
    for row in &plan.rows {
        if let RowSource::Missing(why) = &row.source {
            let _ = writeln!(out, "  {} row {} {}: missing ({why})", row.table, row.group, row.label);
        }
    }
    let _ = writeln!(out, "  estimated total (nothing cached): {}", duration_text(estimate.total(plan)));
    out
}

/// Parameter counts of a Table 4 design: (effective at paper size, stored at paper size), millions,
/// on the NTU-25 skeleton, as `csgn params` prints them.
fn paper_size_params(name: &str) -> Result<(f64, f64)> {
    let row = table4_variants()
        .into_iter()
        .find(|r| r.name == name)
        .with_context(|| format!("csgn-train's table4_variants has no {name}"))?;
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let generator = Generator::new(&row.config, &pyramid, &mut rng)?;
    Ok((generator.num_effective_parameters() as f64 / 1e6, generator.num_parameters() as f64 / 1e6))
}

fn trained_size_params(config: &TrainConfig) -> Result<f64> {
    let model: ModelConfig = config.model.resolve()?;
    let skeleton = config.skeleton.build()?;
    let pyramid = GraphPyramid::build(&skeleton);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let generator = Generator::new(&model, &pyramid, &mut rng)?;
    Ok(generator.num_effective_parameters() as f64 / 1e6)
}

/// Runs the reproduction described by `options`.
pub fn reproduce(options: &ReproduceOptions) -> Result<Outcome> {
    let started = Instant::now();
    let out = options.out.clone();
    fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let out = out.canonicalize().with_context(|| format!("cannot resolve {}", out.display()))?;
    let quiet = !options.progress && options.command.is_empty();
    let Setup { data, plan, classifier: classifier_spec, .. } = setup(options, &out)?;
    let estimate = estimate(&plan, options.scale == Scale::Default)?;
    let text = plan_text(&plan, &estimate, options, &classifier_spec);
    if !quiet {
        eprint!("{text}");
    }
    runs::write_atomic(&out.join("PLAN.txt"), &text)?;
    if options.scale == Scale::Paper && !options.yes {
        bail!(
            "--scale paper trains every generator at the paper's size for the paper's epochs and scores N = M = \
             1000: estimated {} on this machine. Pass --yes to start it (it can be interrupted and resumed).",
            duration_text(estimate.total(&plan))
        );
    }
    let mut outcome = Outcome {
        complete: false,
        out: out.clone(),
        tables: Vec::new(),
        trained_steps: 0,
        resumed_runs: 0,
        skipped_runs: 0,
        n_runs: plan.runs.len(),
        seconds: 0.0,
        plan_text: text,
    };
    if options.dry_run {
        return Ok(outcome);
    }
    let progress = Progress::new(estimate.total(&plan), options.progress, quiet);
    let evaluator =
        classifier::prepare(&data, &classifier_spec, &out, estimate.classifier_seconds, &progress)?;
    let mut budget = options.max_steps;
    let mut statuses = Vec::new();
    for (i, (spec, step_seconds)) in plan.runs.iter().zip(&estimate.step_seconds).enumerate() {
        let label = run_label(&plan, i);
        let status = runs::ensure_trained(
            spec,
            &label,
            &mut budget,
            *step_seconds,
            &progress,
            &options.command,
            options.mpi.as_ref(),
        )?;
        // The next run's tensors have other sizes: hand csgn-nn's pooled buffers back.
        csgn_nn::release_pooled_buffers();
        match &status {
            TrainStatus::Done { trained_now, resumed_from, .. } => {
                outcome.trained_steps += trained_now;
                outcome.resumed_runs += usize::from(resumed_from.is_some());
                outcome.skipped_runs += usize::from(*trained_now == 0 && resumed_from.is_none());
            }
            TrainStatus::Interrupted { at_step, trained_now, resumed_from } => {
                outcome.trained_steps += trained_now;
                outcome.resumed_runs += usize::from(resumed_from.is_some());
                progress.finish();
                progress.println(&format!(
                    "[reproduce] step budget used up: {} checkpointed at step {at_step}; run the same command \
                     again to resume",
                    spec.folder_name()
                ));
                outcome.seconds = started.elapsed().as_secs_f64();
                return Ok(outcome);
            }
        }
        statuses.push(status);
    }
    let calibrations =
        calibration::evaluate_all(&data, &evaluator, &plan.settings, options.seed, &out, &progress)?;
    let mikudance = options.dataset.compares_with_mikudance();
    let mut tables = Vec::new();
    for &table in &plan.tables {
        if table == TableId::Conditional {
            tables.push(conditional_table(&plan, &evaluator, &data, &statuses, &progress)?);
            continue;
        }
        let columns = report::columns(table);
        let mut rows = Vec::new();
        for row in plan.rows_of(table) {
            let mut result = evaluate_row(&plan, row, &columns, &evaluator, &estimate, &statuses, &progress)?;
            result.paper = Plan::paper_row(row, mikudance).map(|p| p.values);
            rows.push(result);
        }
        for row in &calibrations.rows {
            rows.push(calibration_row(table, row, &columns, &evaluator));
        }
        tables.push(TableResult {
            table,
            title: report::title(table).to_string(),
            columns,
            paper_columns: report::paper_columns(table),
            paper_dataset: if mikudance { "MikuDance" } else { "NTU-RGB+D" }.to_string(),
            rows,
            notes: Vec::new(),
            seed_spread: None,
        });
    }
    progress.skip(estimate.params_seconds);
    let figures = figures::write_figures(&plan, &data.space, &out)?;
    for (i, table) in tables.iter_mut().enumerate() {
        let fid_inf_note = report::add_fid_inf_columns(table, &csgn_label(table.table, &plan));
        // The conditional table comes with its own notes.
        let mut notes = if table.table == TableId::Conditional { table.notes.clone() } else { Vec::new() };
        // The data and calibration notes go under the first of the paper's tables.
        if plan.tables.iter().position(|t| t.in_paper()) == Some(i) {
            notes.extend(data.table_note.clone());
            notes.push(calibration::note(&calibrations, &plan.settings));
        }
        notes.extend(fid_inf_note);
        if table.table.in_paper() {
            notes.extend(calibration::difference_note(table));
        }
        notes.extend(notes_for(table, &plan));
        table.notes = notes;
        if plan.repeats() > 1 {
            table.seed_spread = Some(SeedSpread::of(table, &plan.train_seeds, &plan.sample_seeds()));
        }
    }
    let verdict = verdict::Verdict::of(&tables);
    progress.finish();
    outcome.seconds = started.elapsed().as_secs_f64();
    write_outputs(options, &plan, &data, &evaluator, &tables, &verdict, &figures, &statuses, &outcome)?;
    outcome.tables = tables;
    outcome.complete = true;
    if !quiet {
        eprintln!(
            "[reproduce] done in {}; report in {}",
            duration_text(outcome.seconds),
            out.join("REPORT.md").display()
        );
    }
    Ok(outcome)
}

/// The label of the row of `table` that is Table 2's CSGN run (Table 3: the spectrum of the base
/// scale).
fn csgn_label(table: TableId, plan: &Plan) -> String {
    match table {
        TableId::Table3 => format!("0 ~ {}", plan.base_scale),
        TableId::Table2 | TableId::Table4 => "CSGN".to_string(),
        TableId::Conditional => conditional::row_label(DESIGNS[0]).to_string(),
    }
}

/// The FID_inf cells of one evaluation for `table`'s FID columns ([`report::fid_columns`]), next to its
/// score cells `scores` (the columns after the fixed ones).
fn fid_inf_cells(
    table: TableId,
    scores: &[Cell],
    columns: &[String],
    fits: &[csgn_metrics::FidInfinity],
) -> Vec<Cell> {
    let first_score = columns.len() - scores.len();
    report::fid_columns(table)
        .into_iter()
        .map(|(protocol, column)| {
            let idx = columns.iter().position(|c| c == column).expect("an FID column of the table");
            report::fid_inf_cell(runs::fid_inf_of(fits, protocol), &scores[idx - first_score])
        })
        .collect()
}

/// A calibration row of `table`: its score cells with intervals and FID_inf, diagnostics and evaluation,
/// or its cells missing with the reason.
fn calibration_row(
    table: TableId,
    row: &calibration::CalibrationRow,
    columns: &[String],
    evaluator: &classifier::Evaluator,
) -> RowResult {
    let mut result = RowResult::new(calibration::GROUP, row.kind.label());
    let n_fixed = if table == TableId::Table4 { 3 } else { 0 };
    let evaluation = match &row.evaluation {
        Ok(evaluation) => evaluation,
        Err(why) => {
            result.cells = vec![Cell::Missing(why.clone()); columns.len()];
            return result;
        }
    };
    result.cells = vec![Cell::Missing("real data, no generator".into()); n_fixed];
    let scores = match &evaluator.degenerate {
        Some(why) => vec![Cell::Missing(why.clone()); columns.len() - n_fixed],
        None => report::score_cells(table, &evaluation.report, &evaluation.bootstrap),
    };
    result.fid_inf_cells = fid_inf_cells(table, &scores, columns, &evaluation.fid_inf);
    result.cells.extend(scores);
    result.diagnostic_cells = report::diagnostic_cells(evaluation);
    result.bootstrap = Some(evaluation.bootstrap.clone());
    result.evaluation = Some(evaluation.report.clone());
    result.diagnostics = Some(evaluation.diagnostics.clone());
    result
}

/// The budget of run `idx` of the plan (`untrained`: its step-0 state, nothing trained).
fn run_budget(plan: &Plan, idx: usize, statuses: &[TrainStatus], untrained: bool) -> report::Budget {
    let spec = &plan.runs[idx];
    let (steps, batch, frames, n_critic) = match &spec.kind {
        plan::RunKind::Csgn(config) => (
            config.training.steps,
            config.training.batch_size,
            config.data.seq_len,
            Some(config.training.n_critic),
        ),
        plan::RunKind::Baseline(config) => {
            use csgn_train::baselines::ModelSpec;
            let n_critic = match &config.model {
                ModelSpec::HpGan(m) => Some(m.n_critic),
                ModelSpec::TwoStage(m) => Some(m.n_critic),
                ModelSpec::Erd(_) | ModelSpec::AcLstm(_) => None,
            };
            (config.training.steps, config.training.batch_size, config.seq_len(), n_critic)
        }
    };
    if untrained {
        return report::Budget::new(0, batch, frames, n_critic);
    }
    let mut budget = report::Budget::new(steps, batch, frames, n_critic);
    if let Some(TrainStatus::Done { info, .. }) = statuses.get(idx) {
        budget.cpu_seconds = info.cpu_seconds;
        budget.wall_seconds = Some(info.train_seconds);
    }
    budget
}

/// Evaluates every repeat of `row` and combines the cells over the repeats ([`Cell::combine`]); the
/// paper's values are left for the caller.
fn evaluate_row(
    plan: &Plan,
    row: &plan::PlannedRow,
    columns: &[String],
    evaluator: &classifier::Evaluator,
    estimate: &Estimate,
    statuses: &[TrainStatus],
    progress: &Progress,
) -> Result<RowResult> {
    let mut result = RowResult::new(&row.group, &row.label);
    if let RowSource::Missing(why) = &row.source {
        result.cells = vec![Cell::Missing(why.clone()); columns.len()];
        return Ok(result);
    }
    let which = if matches!(row.source, RowSource::Untrained(_)) { Which::Untrained } else { Which::Trained };
    result.budget = Some(run_budget(plan, row.source.runs()[0], statuses, which == Which::Untrained));
    let table = row.table;
    // Parameter counts depend on the design only, not on the repeat.
    let mut fixed_cells = Vec::new();
    if table == TableId::Table4 {
        let design = row.variant.expect("Table 4 rows name their design");
        let (effective, stored) = paper_size_params(design.name())?;
        fixed_cells.push(Cell::Value(effective));
        fixed_cells.push(Cell::Value(stored));
        let first = &plan.runs[row.source.runs()[0]];
        let config = runs::csgn_config(first).context("Table 4 rows are CSGN runs")?;
        fixed_cells.push(Cell::Value(trained_size_params(config)?));
    }
    let n_scores = columns.len() - fixed_cells.len();
    let mut score_cells = Vec::new();
    let mut fid_inf_per_repeat = Vec::new();
    let mut diagnostic_cells = Vec::new();
    for (repeat, &idx) in row.source.runs().iter().enumerate() {
        let spec = &plan.runs[idx];
        let sample_seed = plan.sample_seed(repeat);
        let mut label = format!("{} {}", table, row.label);
        if plan.repeats() > 1 {
            let _ = write!(label, " seed {}/{}", repeat + 1, plan.repeats());
        }
        let evaluation = runs::evaluate_run(
            spec,
            which,
            &label,
            evaluator,
            &plan.settings,
            sample_seed,
            estimate.eval_seconds,
            progress,
        )?;
        let scores = match &evaluator.degenerate {
            Some(why) => vec![Cell::Missing(why.clone()); n_scores],
            None => report::score_cells(table, &evaluation.report, &evaluation.bootstrap),
        };
        fid_inf_per_repeat.push(fid_inf_cells(table, &scores, columns, &evaluation.fid_inf));
        score_cells.push(scores);
        diagnostic_cells.push(report::diagnostic_cells(&evaluation));
        let run = format!("runs/{}", spec.folder_name());
        if repeat == 0 {
            result.bootstrap = Some(evaluation.bootstrap.clone());
            result.run = Some(run.clone());
            result.evaluation = Some(evaluation.report.clone());
            result.diagnostics = Some(evaluation.diagnostics.clone());
        }
        result.repeats.push(RepeatResult {
            repeat,
            train_seed: spec.seed(),
            sample_seed,
            run,
            evaluation: evaluation.report,
            diagnostics: evaluation.diagnostics,
            fid_inf: evaluation.fid_inf,
        });
    }
    result.cells = fixed_cells;
    result.cells.extend(Cell::combine_columns(&score_cells));
    result.fid_inf_cells = Cell::combine_columns(&fid_inf_per_repeat);
    result.diagnostic_cells = Cell::combine_columns(&diagnostic_cells);
    Ok(result)
}

/// The conditional table: every conditional row evaluated by class and by script
/// ([`conditional::evaluate`]), then the held-out real row, with the notes of [`conditional::notes`].
fn conditional_table(
    plan: &Plan,
    evaluator: &classifier::Evaluator,
    data: &dataset::PreparedData,
    statuses: &[TrainStatus],
    progress: &Progress,
) -> Result<TableResult> {
    let table = TableId::Conditional;
    let columns = report::columns(table);
    let mut rows = Vec::new();
    let mut evaluations = Vec::new();
    for row in plan.rows_of(table) {
        let mut result = RowResult::new(&row.group, &row.label);
        match &row.source {
            RowSource::Missing(why) => result.cells = vec![Cell::Missing(why.clone()); columns.len()],
            source => {
                // Every repeat is evaluated and its cells combined as in the other tables; the notes
                // and the diagnostics shown are repeat 0's.
                let (mut cells, mut diagnostic_cells) = (Vec::new(), Vec::new());
                for (repeat, &idx) in source.runs().iter().enumerate() {
                    let spec = &plan.runs[idx];
                    let mut label = format!("{table} {}", row.label);
                    if plan.repeats() > 1 {
                        let _ = write!(label, " seed {}/{}", repeat + 1, plan.repeats());
                    }
                    let sample_seed = plan.sample_seed(repeat);
                    let evaluation = conditional::evaluate(
                        spec,
                        &label,
                        evaluator,
                        data,
                        &plan.settings,
                        sample_seed,
                        progress,
                    )?;
                    cells.push(conditional::model_cells(&evaluation));
                    diagnostic_cells
                        .push(report::diagnostic_cells_of(&evaluation.diagnostics, &evaluation.class_shares));
                    if repeat == 0 {
                        result.budget = Some(run_budget(plan, idx, statuses, false));
                        result.run = Some(format!("runs/{}", spec.folder_name()));
                        result.diagnostics = Some(evaluation.diagnostics.clone());
                        evaluations.push((row.label.clone(), evaluation));
                    }
                }
                result.cells = Cell::combine_columns(&cells);
                result.diagnostic_cells = Cell::combine_columns(&diagnostic_cells);
            }
        }
        rows.push(result);
    }
    let mut real = RowResult::new("reference", conditional::REAL_ROW);
    real.cells = match evaluations.first() {
        Some((_, evaluation)) => conditional::real_cells(evaluation),
        None => vec![Cell::Missing("no conditional row was evaluated".into()); columns.len()],
    };
    rows.push(real);
    let mut result = TableResult {
        table,
        title: report::title(table).to_string(),
        columns,
        paper_columns: report::paper_columns(table),
        paper_dataset: String::new(),
        rows,
        notes: Vec::new(),
        seed_spread: None,
    };
    result.notes = conditional::notes(&result, &evaluations);
    Ok(result)
}

/// Samples whose mean joint speed is below this fraction of the data's are called nearly frozen.
const FROZEN_SPEED_RATIO: f64 = 0.1;

/// The notes under each table: what differs from the paper, and the checks of the paper's findings.
fn notes_for(table: &TableResult, plan: &Plan) -> Vec<String> {
    let s = &plan.settings;
    let mut notes = Vec::new();
    let missing: Vec<&str> = table
        .rows
        .iter()
        .filter(|r| r.cells.iter().all(|c| c.value().is_none()))
        .map(|r| r.label.as_str())
        .collect();
    if !missing.is_empty() {
        notes.push(format!("Rows without numbers (the reason is in their cells): {}.", missing.join(", ")));
    }
    match table.table {
        TableId::Conditional => {}
        TableId::Table2 => {
            match report::trained_vs_untrained(table) {
                Some(columns) => {
                    let beats = columns.iter().all(|(_, t, u)| t < u);
                    let cell_text = |label: &str, column: &str, mean: f64| {
                        table
                            .row(label)
                            .and_then(|r| r.cell(&table.columns, column))
                            .filter(|c| c.spread().is_some())
                            .map_or(format!("{mean:.2}"), Cell::text)
                    };
                    let detail: Vec<String> = columns
                        .iter()
                        .map(|(c, t, u)| {
                            format!("{c} {} vs {}", cell_text("CSGN", c, *t), cell_text("CSGN, untrained", c, *u))
                        })
                        .collect();
                    notes.push(format!(
                        "Check: trained CSGN {} the untrained generator (the same run at step 0) on every FID \
                         column ({}).",
                        if beats { "beats" } else { "does NOT beat" },
                        detail.join(", ")
                    ));
                }
                None => notes.push("Check: trained vs untrained CSGN could not be compared.".into()),
            }
            let autoregressive: Vec<String> = ["ERD", "acLSTM"]
                .iter()
                .filter_map(|b| report::time_gap(table, b).map(|(gap, csgn)| (b, gap, csgn)))
                .map(|(b, gap, csgn)| {
                    if gap > csgn {
                        format!(
                            "as in the paper, {b}'s mean-time FID exceeds its mean-ensemble FID by {gap:.2}, more \
                             than CSGN's {csgn:.2}"
                        )
                    } else {
                        format!(
                            "unlike the paper, {b}'s mean-time FID exceeds its mean-ensemble FID by {gap:.2}, NOT \
                             more than CSGN's {csgn:.2}"
                        )
                    }
                })
                .collect();
            if autoregressive.is_empty() {
                notes.push(
                    "The paper's finding that the autoregressive baselines lose more from mean-ensemble to \
                     mean-time FID than CSGN is not checked: no autoregressive baseline row has numbers."
                        .into(),
                );
            } else {
                notes.push(format!("Check of the paper's Table 2 finding: {}.", autoregressive.join("; ")));
            }
        }
        TableId::Table3 => notes.push(format!(
            "Spectrum 0 ~ {} is the same run as Table 2's CSGN (the paper's CSGN uses 0 ~ 100; at scale `{}` the \
             csgn-train example's base scale for the preset's latent width is used); rows of one run share its \
             folder.",
            plan.base_scale, s.scale
        )),
        TableId::Table4 => notes.push(format!(
            "Parameters: generator parameters on NTU-25 at the paper's size (the paper-ntu preset; `csgn params`). \
             \"Effective\" leaves out the zero padding csgn-nn stores in spatially varying graph convolutions and \
             is the count to compare with the paper; \"trained size\" is the {} preset the FIDs were measured with.",
            s.preset
        )),
    }
    // The joint-speed ratio is the third diagnostics column (its mean over the repeats).
    let frozen: Vec<String> = table
        .rows
        .iter()
        .filter_map(|r| r.diagnostic_cells.get(2).and_then(Cell::value).map(|speed| (r, speed)))
        .filter(|(_, speed)| *speed < FROZEN_SPEED_RATIO)
        .map(|(r, speed)| format!("{} ({speed:.3})", r.label))
        .collect();
    if !frozen.is_empty() {
        notes.push(format!(
            "Nearly frozen samples (joint speed below {FROZEN_SPEED_RATIO} of the data's): {}; their FIDs score \
             poses, not motion, and a frozen sequence's mean-time FID cannot exceed its mean-ensemble FID.",
            frozen.join(", ")
        ));
    }
    if s.scale != Scale::Paper {
        notes.push(format!(
            "Scale `{}`: {} preset{}, {} generator steps per CSGN run ({} per baseline run: equal frames seen \
             by the generators), N = {} and M = {} instead of the paper's full model, 50 epochs and N = M = 1000.",
            s.scale,
            s.preset,
            s.temporal_kernel.map_or(String::new(), |k| format!(" with a temporal kernel of {k}")),
            s.steps,
            s.baseline_steps,
            s.n_sequences,
            s.n_snippets
        ));
        let mut departures = vec![format!("Adam {} for G and H", s.lr)];
        if let Some(critic_lr) = s.critic_lr {
            departures
                .push(format!("{critic_lr} for the critic with {} critic steps per G step", s.n_critic));
        }
        match s.output {
            OutputHead::Bones => departures.push(
                "the kinematic output head (bone directions from G, the data's mean bone lengths)".into(),
            ),
            OutputHead::RestBones => departures.push(
                "the kinematic output head around the data's rest pose (G's bone vectors added to the \
                 data's mean bone directions, the data's mean bone lengths)"
                    .into(),
            ),
            OutputHead::Coordinates => {}
        }
        if s.edge_margin > 0 {
            departures.push(format!(
                "a training margin of {} latent steps beyond each end of every clip",
                s.edge_margin
            ));
        }
        if s.generator_ema > 0.0 {
            departures
                .push(format!("samples from a moving average of G's weights (decay {})", s.generator_ema));
        }
        if s.betas != plan::PAPER_BETAS {
            departures.push(format!("Adam betas ({}, {})", s.betas.0, s.betas.1));
        }
        notes.push(format!(
            "Recipe at this scale, where it departs from the paper (Adam 2e-4, 5 critic steps, coordinates, \
             no margin, G itself; chosen by `cargo xtask learning-curve`, BENCHMARKS.md): {}.",
            departures.join("; ")
        ));
    }
    notes
}

fn join_seeds(seeds: &[u64]) -> String {
    seeds.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")
}

fn write_outputs(
    options: &ReproduceOptions,
    plan: &Plan,
    data: &dataset::PreparedData,
    evaluator: &classifier::Evaluator,
    tables: &[TableResult],
    verdict: &verdict::Verdict,
    figures: &figures::Figures,
    statuses: &[TrainStatus],
    outcome: &Outcome,
) -> Result<()> {
    let out = &outcome.out;
    let versions = versions::Versions::collect();
    let s = &plan.settings;
    let mut md = String::from("# Reproduction of the CSGN paper's tables\n\n");
    let _ = writeln!(
        md,
        "Yan et al., \"Convolutional Sequence Generation for Skeleton-Based Action Synthesis\", ICCV 2019. \
         Written by `cargo xtask reproduce` at scale `{}` (this invocation: {}; the work of earlier \
         invocations is cached, see Durations).\n",
        s.scale,
        duration_text(outcome.seconds)
    );
    md.push_str(&verdict.markdown());
    md.push('\n');
    let _ = writeln!(md, "## Data and protocol\n");
    let _ = writeln!(md, "- Data: {}.", data.description);
    for note in &data.notes {
        let _ = writeln!(md, "- {note}");
    }
    let info = &evaluator.info;
    let _ = writeln!(
        md,
        "- Evaluation classifier: ST-GCN `{}`, {} epochs on {} clips no generator sees; held-out top-1 {:.1}%, \
         top-5 {:.1}% on {} clips (the paper's NTU classifier: 60.52% / 86.83%). Fingerprint `{}`.",
        info.config.model.name,
        info.config.epochs,
        info.n_train,
        info.held_out.top1 * 100.0,
        info.held_out.top5 * 100.0,
        info.held_out.n_clips,
        info.fingerprint
    );
    let _ = writeln!(
        md,
        "- Real statistics: {} held-out clips (centre 32-frame crops). Generated: N = {} sequences of {} frames \
         per row, cut into M = {} snippets of 32 frames (paper: N = M = 1000). Sampling seed {}.",
        evaluator.real.n_samples,
        s.n_sequences,
        s.n_frames(),
        s.n_snippets,
        join_seeds(&plan.sample_seeds())
    );
    let _ = writeln!(
        md,
        "- Intervals: every FID and IS cell carries its {:.0} % percentile bootstrap interval `[low, high]` over \
         the generated sequences ({} resamples of the N sequences with replacement, the protocol's score \
         recomputed from the classifier's features of the resampled sequences, the real statistics held \
         fixed; resampling seed = the row's sampling seed). FID's resamples repeat sequences, so its interval \
         sits a little above the estimate; it measures how much the score moves with the sequences drawn. \
         The CSV files give the interval as `<column> low` and `<column> high`, the JSON files as `interval`.",
        report::INTERVAL_LEVEL * 100.0,
        runs::BOOTSTRAP_RESAMPLES
    );
    if plan.repeats() > 1 {
        let _ = writeln!(
            md,
            "- Repeats: every generator row is trained K = {} times (training seeds {}, each repeat sampled with its \
             own seed {}); the data, the evaluation classifier and the real statistics are the same for all \
             repeats. Cells are mean ± sample standard deviation (n - 1) over the repeats; the CSV and JSON \
             files also hold every repeat's value, and each table's Seed spread paragraph says which rows the \
             spread separates.",
            plan.repeats(),
            join_seeds(&plan.train_seeds),
            join_seeds(&plan.sample_seeds())
        );
    } else {
        let _ = writeln!(
            md,
            "- Every row is a single training run (one seed), so differences between rows include seed noise of \
             unknown size; `--repeats K` trains every generator row with K seeds and reports mean ± sd."
        );
    }
    let _ = writeln!(
        md,
        "- Generators: csgn-train preset `{}`, WGAN-GP ({} critic steps per generator step, penalty 10 towards \
         norm 0.1, Adam {:e} (paper: 2e-4), betas {}/{} (paper: 0.5/0.999); samples from a moving average of \
         G's weights of decay {}), batch {}, {} steps, clips of {} frames, GP prior spectrum 0 ~ {} (Table 2's \
         CSGN); {} distinct runs.\n",
        s.preset,
        s.n_critic,
        s.lr,
        s.betas.0,
        s.betas.1,
        s.generator_ema,
        s.batch_size,
        s.steps,
        s.seq_len,
        plan.base_scale,
        plan.runs.len()
    );
    let mut seed_lens: Vec<usize> = plan
        .runs
        .iter()
        .filter_map(|r| match &r.kind {
            plan::RunKind::Baseline(config) => Some(config.training.seed_len),
            plan::RunKind::Csgn(_) => None,
        })
        .collect();
    seed_lens.sort_unstable();
    seed_lens.dedup();
    if !seed_lens.is_empty() {
        let _ = writeln!(
            md,
            "- Baselines (Table 2): csgn-train's `{}` presets with their own recipes, {} generator steps each, on \
             the same generator clips. Each generated sequence continues {} real frames of a random generator \
             training clip, drawn from the sampling seed; those frames are not scored. ERD, acLSTM and HP-GAN \
             generate the same N sequences of {} frames as CSGN (closed loop; HP-GAN by chaining windows); \
             Two-Stage generates its fixed length, scored with the short protocol only, as in the paper.\n",
            s.baseline_preset(),
            s.baseline_steps,
            seed_lens.iter().map(ToString::to_string).collect::<Vec<_>>().join(" or "),
            s.n_frames()
        );
    }
    let _ = writeln!(md, "## Tables\n");
    for table in tables {
        md.push_str(&report::to_markdown(table));
        md.push('\n');
        let stem = table.table.stem();
        runs::write_atomic(&out.join(format!("{stem}.csv")), &report::to_csv(table))?;
        runs::write_atomic(&out.join(format!("{stem}.json")), &serde_json::to_string_pretty(table)?)?;
    }
    md.push_str(&figures.markdown());
    let _ = writeln!(md, "## Durations\n");
    let _ = writeln!(md, "- evaluation classifier: {} of training", duration_text(info.train_seconds));
    for (spec, status) in plan.runs.iter().zip(statuses) {
        if let TrainStatus::Done { info, .. } = status {
            let cpu = info.cpu_seconds.map_or(String::new(), |c| format!(", {c:.0} CPU-seconds"));
            let _ = writeln!(
                md,
                "- `{}`: {} steps in {} ({:.2} s/step{cpu})",
                spec.folder_name(),
                info.steps,
                duration_text(info.train_seconds),
                info.seconds_per_step
            );
        }
    }
    md.push('\n');
    let _ = writeln!(md, "## Versions, seeds and commands\n");
    let _ = writeln!(
        md,
        "- git commit: `{}`{}",
        versions.git_commit,
        if versions.git_dirty { " (with uncommitted changes)" } else { "" }
    );
    let _ = writeln!(md, "- rustc: `{}`", versions.rustc);
    let _ = writeln!(
        md,
        "- crates: {}",
        versions.crates.iter().map(|(n, v)| format!("{n} {v}")).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(
        md,
        "- master seed: {} (data {}, classifier {}, runs {}, sampling {})",
        options.seed,
        options.seed.wrapping_add(7),
        classifier::classifier_seed(options.seed),
        join_seeds(&plan.train_seeds),
        join_seeds(&plan.sample_seeds())
    );
    let command = if options.command.is_empty() {
        let mut command = format!(
            "cargo xtask reproduce --scale {} --dataset {} --seed {}",
            s.scale, options.dataset, options.seed
        );
        if plan.repeats() > 1 {
            let _ = write!(command, " --repeats {}", plan.repeats());
        }
        command
    } else {
        options.command.join(" ")
    };
    let _ = writeln!(md, "- command: `{command}`");
    let _ = writeln!(md, "- runs (configuration, logs, checkpoints in `runs/<name>/`):");
    for spec in &plan.runs {
        let _ = writeln!(md, "  - `{}`", spec.folder_name());
    }
    let _ = writeln!(md, "\n## Plan\n\n```text\n{}```", outcome.plan_text);
    runs::write_atomic(&out.join("REPORT.md"), &md)?;
    let results = serde_json::json!({
        "scale": s,
        "dataset": options.dataset.to_string(),
        "seed": options.seed,
        "repeats": plan.repeats(),
        "train_seeds": plan.train_seeds,
        "sample_seeds": plan.sample_seeds(),
        "command": command,
        "versions": versions,
        "classifier": info,
        "runs": plan.runs.iter().map(|r| r.folder_name()).collect::<Vec<_>>(),
        "tables": tables,
        "verdict": verdict,
        "bootstrap_resamples": runs::BOOTSTRAP_RESAMPLES,
        "seconds": outcome.seconds,
    });
    runs::write_atomic(&out.join("results.json"), &serde_json::to_string_pretty(&results)?)?;
    Ok(())
}
