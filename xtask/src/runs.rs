//! Training runs, cached by configuration hash and resumable, and their evaluation, cached too.
//!
//! A run folder (`<out>/runs/<slug>-<hash>/`) is csgn-train's run folder (`config.toml`, `run.json`,
//! `normalizer.json`, `log.jsonl`, `diagnostics.jsonl`, `checkpoints/`) plus `untrained.npz` (the
//! step-0 state), `done.json` once training has finished, and `eval-<which>-<hash>.json` for every
//! evaluation. Running again skips a finished run, resumes an unfinished one from its newest checkpoint
//! (`Trainer::resume`, bitwise exact), and starts over only when no checkpoint was written yet.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use csgn_metrics::{
    Bootstrap, BootstrapConfig, EvalConfig, FidInfinity, FidInfinityConfig, Protocol, Report, bootstrap,
    fid_infinity, score_features, snippet_features,
};
use csgn_train::baselines::{BaselineConfig, BaselineModel, BaselineTrainer};
use csgn_train::config::{InverseSchedule, TrainConfig};
use csgn_train::diagnostics::SampleDiagnostics;
use csgn_train::generate::{Model, write_npy};
use csgn_train::run_folder::{files, latest_checkpoint};
use csgn_train::trainer::{StepLog, Trainer};
use ndarray::{Array4, Axis, s, stack};
use serde::{Deserialize, Serialize};

use crate::classifier::Evaluator;
use crate::options::MpiTraining;

/// The process CPU time helper shared with the Rust bench commands.
use crate::plan::{RunKind, RunSpec, ScaleSettings, config_hash};
use crate::progress::Progress;

/// The file marking a finished run.
pub const DONE: &str = "done.json";
/// The step-0 checkpoint of a run (the untrained reference).
pub const UNTRAINED: &str = "untrained.npz";

/// What `done.json` records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoneInfo {
    /// Generator steps trained.
    pub steps: u64,
    /// Seconds of training, summed over `log.jsonl` (all invocations).
    pub train_seconds: f64,
    /// Mean seconds per step.
    pub seconds_per_step: f64,
    /// CPU-seconds (user + system, all threads) of training over all invocations, when every
    /// invocation that trained the run recorded them (absent for runs finished before they were
    /// recorded, and off Linux). Invocations record as they go (every 10 CSGN steps, every baseline
    /// checkpoint), so a stopped one misses only the time since its last record.
    #[serde(default)]
    pub cpu_seconds: Option<f64>,
}

/// The file in a run folder that adds up the CPU-seconds of training over invocations.
pub const CPU_SECONDS: &str = "cpu-seconds.json";

/// The CPU time a run has used so far, summed over the invocations that trained it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct CpuRecord {
    /// CPU-seconds so far.
    seconds: f64,
    /// Whether every invocation since step 0 was recorded.
    complete: bool,
}

/// Adds `seconds` of CPU time to the run folder's record (a fresh run starts a complete record; a
/// resumed run without one starts an incomplete record) and returns the total when it is complete.
fn add_cpu_seconds(dir: &Path, seconds: Option<f64>, fresh: bool) -> Result<Option<f64>> {
    let path = dir.join(CPU_SECONDS);
    let previous = fs::read_to_string(&path).ok().and_then(|t| serde_json::from_str::<CpuRecord>(&t).ok());
    let mut record = match (previous, fresh) {
        (Some(record), false) => record,
        (_, true) => CpuRecord { seconds: 0.0, complete: true },
        (None, false) => CpuRecord { seconds: 0.0, complete: false },
    };
    match seconds {
        Some(s) => record.seconds += s,
        None => record.complete = false,
    }
    write_atomic(&path, &serde_json::to_string_pretty(&record)?)?;
    Ok(record.complete.then_some(record.seconds))
}

/// Adds this invocation's training CPU time to a run folder's record as it goes, so that a stopped
/// invocation (a kill, `--max-steps`) keeps what it spent up to its last record: every record adds
/// the CPU time since the one before. A fresh run's first record starts the total at 0.
struct CpuMeter<'a> {
    dir: &'a Path,
    mark: Option<f64>,
    fresh: bool,
}

impl<'a> CpuMeter<'a> {
    fn start(dir: &'a Path, fresh: bool) -> CpuMeter<'a> {
        CpuMeter { dir, mark: cpu_seconds_with_children(), fresh }
    }

    /// Records the CPU time since the last record; returns the run's total when every invocation
    /// since step 0 was recorded.
    fn record(&mut self) -> Result<Option<f64>> {
        let now = cpu_seconds_with_children();
        let spent = now.zip(self.mark).map(|(now, mark)| now - mark);
        let total = add_cpu_seconds(self.dir, spent, self.fresh)?;
        self.fresh = false;
        self.mark = now;
        Ok(total)
    }
}

/// The CPU time of this process and of its waited-for children (an `mpirun` of `--mpi` and its
/// ranks), so that a run trained in a child process records its CPU-seconds as one trained here.
fn cpu_seconds_with_children() -> Option<f64> {
    csgn_nn::process_cpu_seconds().zip(csgn_nn::children_cpu_seconds()).map(|(own, children)| own + children)
}

/// How `ensure_trained` left a run.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainStatus {
    /// Training is complete.
    Done {
        /// The record of the finished run.
        info: DoneInfo,
        /// Steps trained in this invocation (0 when the run was already finished).
        trained_now: u64,
        /// The step training resumed from, when it resumed.
        resumed_from: Option<u64>,
    },
    /// The step budget ran out; the run is checkpointed at `at_step`.
    Interrupted {
        /// The step of the last checkpoint.
        at_step: u64,
        /// Steps trained in this invocation.
        trained_now: u64,
        /// The step training resumed from, when it resumed.
        resumed_from: Option<u64>,
    },
}

/// Writes `text` to `path` atomically ([`csgn_fs::write_atomic`]: a temporary file in the same
/// folder, synced, then renamed).
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    Ok(csgn_fs::write_atomic(path, text)?)
}

/// The training log of a run folder.
pub fn read_log(run_dir: &Path) -> Result<Vec<StepLog>> {
    let path = run_dir.join(files::LOG);
    let Ok(text) = fs::read_to_string(&path) else { return Ok(Vec::new()) };
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{}: line {} is not a step log", path.display(), i + 1))
        })
        .collect()
}

/// The CSGN configuration of a run (`None` for a baseline).
pub fn csgn_config(spec: &RunSpec) -> Option<&TrainConfig> {
    match &spec.kind {
        RunKind::Csgn(config) => Some(config),
        RunKind::Baseline(_) => None,
    }
}

/// The skeleton section of a run.
pub fn skeleton_of(spec: &RunSpec) -> &csgn_train::config::SkeletonSection {
    match &spec.kind {
        RunKind::Csgn(config) => &config.skeleton,
        RunKind::Baseline(config) => &config.skeleton,
    }
}

/// The run folder of a run.
pub fn run_dir(spec: &RunSpec) -> PathBuf {
    match &spec.kind {
        RunKind::Csgn(config) => config.run_dir(),
        RunKind::Baseline(config) => config.run_dir(),
    }
}

fn read_done(dir: &Path) -> Result<Option<DoneInfo>> {
    match fs::read_to_string(dir.join(DONE)) {
        Ok(text) => Ok(Some(
            serde_json::from_str(&text)
                .with_context(|| format!("{} is not a done record", dir.join(DONE).display()))?,
        )),
        Err(_) => Ok(None),
    }
}

/// Trains a baseline run to its steps, skipping a finished run and resuming an unfinished one.
fn ensure_baseline_trained(
    spec: &RunSpec,
    config: &BaselineConfig,
    label: &str,
    budget: &mut Option<u64>,
    step_seconds: f64,
    progress: &Progress,
) -> Result<TrainStatus> {
    let dir = config.run_dir();
    let total = config.training.steps;
    if let Some(info) = read_done(&dir)? {
        progress.skip(total as f64 * step_seconds);
        progress.println(&format!("[reproduce] {label}: trained already ({} steps), skipped", info.steps));
        return Ok(TrainStatus::Done { info, trained_now: 0, resumed_from: None });
    }
    let resumed = if dir.exists() { BaselineTrainer::resume(&dir).ok() } else { None };
    let (mut trainer, resumed_from) = match resumed {
        Some(trainer) => {
            let step = trainer.step();
            progress.println(&format!("[reproduce] {label}: resuming from step {step} of {total}"));
            (trainer, Some(step))
        }
        None => {
            if dir.exists() {
                fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
            }
            (
                BaselineTrainer::new((*config).clone())
                    .with_context(|| format!("cannot start {}", spec.folder_name()))?,
                None,
            )
        }
    };
    progress.start_phase(&format!("{label}: training"), total);
    progress.set_phase_position(trainer.step());
    progress.skip(trainer.step() as f64 * step_seconds);
    let mut trained_now = 0;
    let started = Instant::now();
    let mut cpu = CpuMeter::start(&dir, resumed_from.is_none());
    while trainer.step() < total {
        let chunk = budget.map_or(10, |b| b.min(10));
        if chunk == 0 {
            // `run_steps` checkpoints when it stops, so the run resumes from here.
            cpu.record()?;
            return Ok(TrainStatus::Interrupted { at_step: trainer.step(), trained_now, resumed_from });
        }
        let before = trainer.step();
        trainer.run_steps(chunk, false)?;
        cpu.record()?;
        let done = trainer.step() - before;
        trained_now += done;
        if let Some(b) = budget.as_mut() {
            *b -= done;
        }
        progress.advance(done, done as f64 * step_seconds);
    }
    let train_seconds = started.elapsed().as_secs_f64();
    let cpu_seconds = cpu.record()?;
    let info = DoneInfo {
        steps: total,
        train_seconds,
        seconds_per_step: train_seconds / trained_now.max(1) as f64,
        cpu_seconds,
    };
    write_atomic(&dir.join(DONE), &serde_json::to_string_pretty(&info)?)?;
    Ok(TrainStatus::Done { info, trained_now, resumed_from })
}

/// Trains the run of `spec` to its configured steps, skipping a finished run and resuming an
/// unfinished one. `budget` counts generator steps left for this invocation (`None`: no limit) and is
/// decremented; `step_seconds` is the estimated time per step for the progress display.
///
/// With `mpi`, a CSGN run is started here (configuration, step-0 state and checkpoint) and trained to
/// its end by the child `mpirun -n K csgn resume RUN_DIR` ([`MpiTraining::command`]); the budget
/// must then be `None`.
pub fn ensure_trained(
    spec: &RunSpec,
    label: &str,
    budget: &mut Option<u64>,
    step_seconds: f64,
    progress: &Progress,
    command: &[String],
    mpi: Option<&MpiTraining>,
) -> Result<TrainStatus> {
    let config: &TrainConfig = match &spec.kind {
        RunKind::Csgn(config) => config,
        RunKind::Baseline(config) => {
            return ensure_baseline_trained(spec, config, label, budget, step_seconds, progress);
        }
    };
    let dir = config.run_dir();
    let total = config.training.steps;
    if let Ok(text) = fs::read_to_string(dir.join(DONE)) {
        let info: DoneInfo = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a done record", dir.join(DONE).display()))?;
        progress.skip(total as f64 * step_seconds);
        progress.println(&format!("[reproduce] {label}: trained already ({} steps), skipped", info.steps));
        return Ok(TrainStatus::Done { info, trained_now: 0, resumed_from: None });
    }
    anyhow::ensure!(
        config.training.inverse == InverseSchedule::Joint,
        "xtask trains H jointly (inverse = \"joint\"); {label} asks for {:?}",
        config.training.inverse
    );
    let has_checkpoint = latest_checkpoint(&dir).is_ok_and(|p| p.exists());
    let (mut trainer, resumed_from) = if dir.join(files::CONFIG).exists() && has_checkpoint {
        let trainer =
            Trainer::resume(&dir).with_context(|| format!("cannot resume the run in {}", dir.display()))?;
        let step = trainer.step();
        progress.println(&format!("[reproduce] {label}: resuming from step {step} of {total}"));
        (trainer, Some(step))
    } else {
        if dir.exists() {
            // A folder without a checkpoint holds nothing worth keeping.
            fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
        }
        let mut trainer = Trainer::new(config.clone(), Some(dir.clone()), command)?;
        trainer.save_checkpoint_to(&dir.join(UNTRAINED))?;
        trainer.save_checkpoint()?;
        (trainer, None)
    };
    progress.start_phase(&format!("{label}: training"), total);
    progress.set_phase_position(trainer.step());
    progress.skip(trainer.step() as f64 * step_seconds);
    let mut trained_now = 0;
    let mut cpu = CpuMeter::start(&dir, resumed_from.is_none());
    if let Some(mpi) = mpi {
        anyhow::ensure!(budget.is_none(), "--mpi trains every run to its end: it takes no --max-steps");
        let step = trainer.step();
        // The child reads the run folder; this process holds nothing of it while it trains.
        drop(trainer);
        if step < total {
            progress.println(&format!(
                "[reproduce] {label}: training steps {}..={total} on {} MPI ranks ({})",
                step + 1,
                mpi.ranks,
                mpi.binary.display()
            ));
            let status = mpi
                .command(&dir)
                .status()
                .with_context(|| format!("cannot start {} (is MPI installed?)", mpi.launcher[0]))?;
            // A failed child's CPU time counts too, so that the run's total stays whole on resume.
            cpu.record()?;
            anyhow::ensure!(
                status.success(),
                "{label}: the MPI training of {} failed ({status})",
                dir.display()
            );
        }
        trained_now = total - step;
        progress.advance(trained_now, trained_now as f64 * step_seconds);
        return finish_run(&dir, total, trained_now, resumed_from, cpu);
    }
    let every = config.training.checkpoint_every.max(1);
    while trainer.step() < total {
        // csgn-train's one loop trains up to the next checkpoint (logs, diagnostics, the checkpoint),
        // so a budget that runs out between checkpoints stops on a checkpoint too.
        let step = trainer.step();
        let next_checkpoint = (step / every + 1) * every;
        let chunk_end = next_checkpoint.min(total).min(step.saturating_add(budget.unwrap_or(u64::MAX)));
        if chunk_end == step {
            cpu.record()?;
            return Ok(TrainStatus::Interrupted { at_step: step, trained_now, resumed_from });
        }
        let logs = trainer.run_until(chunk_end, false)?;
        cpu.record()?;
        let done = trainer.step() - step;
        trained_now += done;
        if let Some(b) = budget.as_mut() {
            *b -= done;
        }
        if let Some(log) = logs.last() {
            progress.set_message(format!(
                "W {:.4}  G {:.4}  {:.2} s/step",
                log.wasserstein, log.generator_loss, log.step_time_s
            ));
        }
        progress.advance(done, done as f64 * step_seconds);
    }
    finish_run(&dir, total, trained_now, resumed_from, cpu)
}

/// Records a CSGN run trained to its `total` steps: the CPU time, then `done.json` from its log.
fn finish_run(
    dir: &Path,
    total: u64,
    trained_now: u64,
    resumed_from: Option<u64>,
    mut cpu: CpuMeter<'_>,
) -> Result<TrainStatus> {
    let cpu_seconds = cpu.record()?;
    let logs = read_log(dir)?;
    let train_seconds: f64 = logs.iter().map(|l| l.step_time_s).sum();
    let info = DoneInfo {
        steps: total,
        train_seconds,
        seconds_per_step: train_seconds / total.max(1) as f64,
        cpu_seconds,
    };
    write_atomic(&dir.join(DONE), &serde_json::to_string_pretty(&info)?)?;
    Ok(TrainStatus::Done { info, trained_now, resumed_from })
}

/// Which state of a run is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Which {
    /// The newest checkpoint (the trained generator).
    Trained,
    /// The step-0 checkpoint.
    Untrained,
}

impl Which {
    fn name(self) -> &'static str {
        match self {
            Which::Trained => "trained",
            Which::Untrained => "untrained",
        }
    }
}

/// A cached evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// FID and IS in the three protocols.
    pub report: Report,
    /// The sampling seed.
    pub sample_seed: u64,
    /// Seconds spent generating.
    pub generate_seconds: f64,
    /// Seconds spent scoring.
    pub score_seconds: f64,
    /// The first scored sequence, `(1, C, T, V)` in data units and the generators' channels
    /// (`sample-<which>.npy` in the run folder; quaternions on MikuMikuDance data, for `csgn export`).
    pub sample_path: PathBuf,
    /// Bone lengths, joint speed and value range of all generated sequences against the held-out real
    /// clips ([`crate::classifier::Evaluator::reference`]), in data units.
    pub diagnostics: SampleDiagnostics,
    /// Percentile bootstrap intervals of every protocol's FID and IS over the sequences.
    pub bootstrap: Bootstrap,
    /// FID_inf of every protocol whose groups are large enough to fit it.
    pub fid_inf: Vec<FidInfinity>,
    /// The share of snippets the evaluation classifier puts in each class
    /// ([`csgn_metrics::class_shares`]; empty in evaluations cached before it was recorded).
    #[serde(default)]
    pub class_shares: Vec<f64>,
}

/// Bootstrap resamples of every evaluation.
pub const BOOTSTRAP_RESAMPLES: usize = 200;

/// The bootstrap settings of an evaluation sampled with `seed`.
pub fn bootstrap_config(seed: u64) -> BootstrapConfig {
    BootstrapConfig { resamples: BOOTSTRAP_RESAMPLES, level: crate::report::INTERVAL_LEVEL, seed }
}

/// The FID_inf settings of an evaluation sampled with `seed`.
pub fn fid_inf_config(seed: u64) -> FidInfinityConfig {
    FidInfinityConfig { seed, ..FidInfinityConfig::default() }
}

/// The scores of sequences `(N, C, T, V)`: the protocols, their bootstrap, FID_inf and the sample
/// diagnostics, with the bootstrap and the FID_inf subsets drawn from `seed`.
pub struct Scored {
    /// FID and IS in the protocols of the evaluation settings.
    pub report: Report,
    /// Their bootstrap intervals.
    pub bootstrap: Bootstrap,
    /// FID_inf where it can be fitted.
    pub fid_inf: Vec<FidInfinity>,
    /// The sample diagnostics.
    pub diagnostics: SampleDiagnostics,
    /// The share of snippets in each predicted class.
    pub class_shares: Vec<f64>,
}

/// Scores `samples`, joint positions `(N, 3, T, V)` ([`crate::dataset::EvalSpace`]), with the evaluation
/// classifier: the classifier runs once, the protocols, the bootstrap and FID_inf read its features.
pub fn score_samples(
    samples: Array4<f32>,
    evaluator: &Evaluator,
    eval_config: &EvalConfig,
    seed: u64,
) -> Result<Scored> {
    let features = snippet_features(&evaluator.classifier, samples.view(), eval_config)?;
    let report = score_features(&features, &evaluator.real, eval_config)?;
    let (f, p) = (features.features.view(), features.probabilities.view());
    let bootstrap = bootstrap(
        f,
        p,
        &evaluator.real,
        &eval_config.protocols,
        eval_config.is_splits,
        &bootstrap_config(seed),
    )?;
    let fid_inf = eval_config
        .protocols
        .iter()
        .filter_map(|&protocol| fid_infinity(f, &evaluator.real, protocol, &fid_inf_config(seed)).ok())
        .collect();
    let diagnostics =
        SampleDiagnostics::of(root_centred(samples).view(), &evaluator.bones, &evaluator.reference);
    Ok(Scored { report, bootstrap, fid_inf, diagnostics, class_shares: features.class_shares() })
}

/// The cache key of an evaluation: [`EVALUATION_VERSION`], the classifier, the real statistics'
/// size, the sequences' count and length, the seed, the evaluation settings and the bootstrap and
/// FID_inf settings, and `extra` (what identifies the scored sequences beyond those).
pub fn evaluation_key<T: Serialize>(
    evaluator: &Evaluator,
    settings: &ScaleSettings,
    seed: u64,
    eval_config: &EvalConfig,
    extra: &T,
) -> String {
    config_hash(&(
        EVALUATION_VERSION,
        evaluator.classifier.fingerprint(),
        evaluator.real.n_samples,
        settings.n_sequences,
        settings.n_frames(),
        seed,
        eval_config,
        bootstrap_config(seed),
        fid_inf_config(seed),
        extra,
    ))
}

/// Which protocols an FID_inf list covers, for tests and the report.
pub fn fid_inf_of(fits: &[FidInfinity], protocol: Protocol) -> Option<&FidInfinity> {
    fits.iter().find(|f| f.protocol == protocol)
}

/// `x` `(N, C, T, V)` with every sequence translated so that its first frame's root joint (joint 0)
/// is the origin: generated sequences come out in the normaliser's centred frame and real clips in the
/// camera's, so value ranges are compared in this common frame (bone lengths and speeds do not move).
pub fn root_centred(mut x: Array4<f32>) -> Array4<f32> {
    for mut sequence in x.outer_iter_mut() {
        for mut channel in sequence.outer_iter_mut() {
            let origin = channel[[0, 0]];
            channel.mapv_inplace(|v| v - origin);
        }
    }
    x
}

/// Bumped when an evaluation's contents change, so that cached evaluations are recomputed (4: CSGN
/// samples carry the generator's edge margin; 5: bootstrap intervals and FID_inf).
pub const EVALUATION_VERSION: u32 = 5;

/// The file holding the first generated sequence of an evaluation, `(1, C, T, V)` in data units.
pub fn sample_path(spec: &RunSpec, which: Which) -> PathBuf {
    run_dir(spec).join(format!("sample-{}.npy", which.name()))
}

/// Generates `settings.n_sequences` sequences of `32 M` frames from the run (`which` state) and scores
/// them; cached in the run folder by a hash of the classifier, the settings and the seed.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_run(
    spec: &RunSpec,
    which: Which,
    label: &str,
    evaluator: &Evaluator,
    settings: &ScaleSettings,
    sample_seed: u64,
    eval_seconds: f64,
    progress: &Progress,
) -> Result<Evaluation> {
    let dir = run_dir(spec);
    let eval_config = EvalConfig::default();
    let key = evaluation_key(evaluator, settings, sample_seed, &eval_config, &());
    let cache = dir.join(format!("eval-{}-{key}.json", which.name()));
    if let Ok(text) = fs::read_to_string(&cache)
        && let Ok(evaluation) = serde_json::from_str::<Evaluation>(&text)
    {
        progress.skip(eval_seconds);
        return Ok(evaluation);
    }
    let n = settings.n_sequences;
    progress.start_phase(&format!("{label}: generating and scoring"), n as u64 + 1);
    let started = Instant::now();
    let per_unit = eval_seconds / (n as f64 + 1.0);
    let mut eval_config = eval_config;
    let samples: Array4<f32> = match &spec.kind {
        RunKind::Csgn(_) => {
            let model = match which {
                Which::Trained => Model::load(&dir, None)?,
                Which::Untrained => Model::load(&dir, Some(&dir.join(UNTRAINED)))?,
            };
            let mut sequences = Vec::with_capacity(n);
            for i in 0..n as u64 {
                sequences.push(model.sample_one(sample_seed, i, settings.n_frames())?);
                progress.advance(1, per_unit);
            }
            let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
            stack(Axis(0), &views)?
        }
        RunKind::Baseline(_) => {
            let model = BaselineModel::load(&dir)?;
            // Seeds: 10 real frames of the generator's training clips, not scored.
            let seeds = model.seed_clips(n, sample_seed)?;
            let n_frames = match model.fixed_length() {
                Some(fixed) => {
                    // Two-Stage: one clip of its fixed length; Short only, as the paper.
                    eval_config.protocols = vec![Protocol::Short];
                    let snippet = crate::plan::SNIPPET_LEN;
                    anyhow::ensure!(
                        fixed >= snippet,
                        "{label}: the model generates {fixed} frames, fewer than one {snippet}-frame \
                         evaluation snippet; use a preset whose window is at least {snippet} frames"
                    );
                    (fixed / snippet) * snippet
                }
                None => settings.n_frames(),
            };
            let generated = model.generate(seeds.view(), n_frames, sample_seed)?;
            progress.advance(n as u64, per_unit * n as f64);
            generated
        }
    };
    let generate_seconds = started.elapsed().as_secs_f64();
    let sample_path = sample_path(spec, which);
    write_npy(&sample_path, &samples.slice(s![0..1, .., .., ..]).to_owned())?;
    let started = Instant::now();
    let positions = evaluator.space.clips(samples)?;
    let Scored { report, bootstrap, fid_inf, diagnostics, class_shares } =
        score_samples(positions, evaluator, &eval_config, sample_seed)?;
    progress.advance(1, per_unit);
    let evaluation = Evaluation {
        report,
        sample_seed,
        generate_seconds,
        score_seconds: started.elapsed().as_secs_f64(),
        sample_path,
        diagnostics,
        bootstrap,
        fid_inf,
        class_shares,
    };
    write_atomic(&cache, &serde_json::to_string_pretty(&evaluation)?)?;
    Ok(evaluation)
}

#[cfg(test)]
mod tests {
    use ndarray::Array4;

    #[test]
    fn the_cpu_meter_keeps_a_stopped_invocations_time_and_a_fresh_run_starts_at_zero() {
        let dir = std::env::temp_dir().join(format!("xtask-cpu-meter-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // Spends at least 50 ms of CPU (the clock counts in ticks of 10 ms).
        let burn = || {
            let Some(start) = csgn_nn::process_cpu_seconds() else { return 0u64 };
            let mut a = 0u64;
            while csgn_nn::process_cpu_seconds().is_some_and(|now| now - start < 0.05) {
                a = (0..100_000u64).fold(a, |a, i| a.wrapping_mul(31).wrapping_add(i * i));
            }
            a
        };
        // The first invocation records twice and is then stopped without a final record.
        let mut first = super::CpuMeter::start(&dir, true);
        std::hint::black_box(burn());
        let after_one = first.record().unwrap();
        std::hint::black_box(burn());
        let after_two = first.record().unwrap();
        if csgn_nn::process_cpu_seconds().is_none() {
            assert_eq!(after_two, None, "no CPU clock: nothing is claimed");
            return;
        }
        let (one, two) = (after_one.unwrap(), after_two.unwrap());
        assert!(one > 0.0 && two > one, "{one} then {two}");
        // A resumed invocation adds to the record; a fresh run starts it again.
        let mut resumed = super::CpuMeter::start(&dir, false);
        std::hint::black_box(burn());
        let three = resumed.record().unwrap().unwrap();
        assert!(three > two, "{two} then {three}");
        let mut fresh = super::CpuMeter::start(&dir, true);
        let restarted = fresh.record().unwrap().unwrap();
        assert!(restarted < three, "a fresh run keeps {restarted} of the old {three}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn mpi_training_resumes_the_run_folder_under_the_launcher() {
        let mpi = crate::options::MpiTraining {
            ranks: 4,
            binary: std::path::PathBuf::from("/opt/csgn-mpi"),
            launcher: vec!["mpirun".into(), "--allow-run-as-root".into()],
        };
        let command = mpi.command(std::path::Path::new("out/runs/csgn-0123"));
        assert_eq!(command.get_program(), "mpirun");
        let args: Vec<_> = command.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        assert_eq!(
            args,
            [
                "--allow-run-as-root",
                "-n",
                "4",
                "/opt/csgn-mpi",
                "resume",
                "out/runs/csgn-0123",
                "--no-progress"
            ]
        );
    }

    #[test]
    fn root_centred_moves_each_sequence_to_its_first_root_position() {
        let x = Array4::from_shape_fn((2, 3, 4, 5), |(n, c, t, v)| {
            (100 * n + 10 * c + t) as f32 + 0.5 * v as f32
        });
        let centred = super::root_centred(x.clone());
        for n in 0..2 {
            for c in 0..3 {
                assert_eq!(centred[[n, c, 0, 0]], 0.0);
                for t in 0..4 {
                    for v in 0..5 {
                        let expected = x[[n, c, t, v]] - x[[n, c, 0, 0]];
                        assert_eq!(centred[[n, c, t, v]], expected);
                    }
                }
            }
        }
    }
}
