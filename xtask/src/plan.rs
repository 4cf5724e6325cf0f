//! The plan of a reproduction: the settings of a scale, the rows of every table, and the training runs
//! they need, each identified by a hash of its full configuration.

use std::path::Path;

use anyhow::Result;
use csgn_metrics::cache::fnv1a64;
use csgn_train::baselines::{BaselineConfig, BaselineKind};
use csgn_train::config::{LatentRule, TrainConfig};
use csgn_train::model::{GeneratorVariant, ModelConfig, OutputHead};
use serde::{Deserialize, Serialize};

use crate::options::{Scale, TableId};
use crate::paper;

/// The compute settings of a scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleSettings {
    /// The scale.
    pub scale: Scale,
    /// csgn-train model preset of every CSGN generator (the baselines': [`ScaleSettings::baseline_preset`];
    /// the conditional table's: `crate::conditional::table_base`).
    pub preset: String,
    /// Generator steps of every CSGN run (each with `n_critic` critic steps).
    pub steps: u64,
    /// Clips per batch.
    pub batch_size: usize,
    /// Critic steps per generator step (5 in WGAN-GP).
    pub n_critic: usize,
    /// Frames per training clip.
    pub seq_len: usize,
    /// Synthetic training clips of the generator.
    pub generator_clips: usize,
    /// Steps between checkpoints.
    pub checkpoint_every: u64,
    /// Steps between sample diagnostics.
    pub diagnostics_every: u64,
    /// Generated sequences `N` per evaluated row.
    pub n_sequences: usize,
    /// Snippets `M` of 32 frames per sequence (each sequence has `32 M` frames).
    pub n_snippets: usize,
    /// ST-GCN configuration of the evaluation classifier (`tiny`, `small`, `full`).
    pub classifier: String,
    /// Epochs of classifier training.
    pub classifier_epochs: usize,
    /// Synthetic clips the classifier trains on.
    pub classifier_clips: usize,
    /// Synthetic held-out clips (classifier accuracy and the real statistics).
    pub real_clips: usize,
    /// Generator steps of every baseline run.
    pub baseline_steps: u64,
    /// Decay of the moving average of G's weights that samples are drawn from (csgn-train's
    /// `training.generator_ema`): its horizon `1 / (1 - decay)` steps must be short next to the run,
    /// so that the average does not reach back into the first, worst steps.
    pub generator_ema: f64,
    /// Adam's learning rate of every CSGN run (the paper's 2e-4 except where a short run measured
    /// better with a larger one).
    pub lr: f64,
    /// G's output head of every CSGN run (csgn-train's `model.output`; the paper's coordinates except
    /// where the learning-curve study measured the kinematic head to converge faster).
    pub output: OutputHead,
    /// Latent steps G generates beyond each end of a training clip (csgn-train's
    /// `training.edge_margin`; 0 is the paper's training).
    pub edge_margin: usize,
    /// The critic's own Adam learning rate (csgn-train's `training.critic_lr`; `None`: `lr`, as the
    /// paper).
    pub critic_lr: Option<f64>,
    /// The temporal kernel of every CSGN run's `Conv_st` (csgn-train's `model.temporal_kernel`; `None`:
    /// the preset's).
    pub temporal_kernel: Option<usize>,
    /// On the synthetic data: the generators train on windows of long choreographies in which the
    /// action changes (csgn-train's `synthetic-long` source) and the real statistics come from
    /// snippets of held-out choreographies, so that a generator that repeats one action is seen
    /// (the paper's long-sequence claim); `false`: single-action clips, as the learning-curve study.
    pub long_choreographies: bool,
    /// Adam's betas of every CSGN run (csgn-train's `training.betas`; the paper's (0.5, 0.999) except
    /// where the learning-curve study measured another pair to learn faster).
    pub betas: (f64, f64),
}

/// Adam's betas of the paper (section 6.1, "Implementation detail").
pub const PAPER_BETAS: (f64, f64) = (0.5, 0.999);

/// Frames of every synthetic choreography that the generators' training windows are cut from (2
/// windows of 128 frames at the default scale, 8 of 32 at the quick scale; 2 to 4 actions each).
pub const CHOREOGRAPHY_FRAMES: usize = 256;

/// Generator steps of every CSGN run at the default scale (the small preset's budget in the
/// learning-curve study of session 18).
pub const DEFAULT_STEPS: u64 = 3000;

/// The csgn-train model preset of every CSGN run at the default scale.
pub const DEFAULT_PRESET: &str = "small";

/// Clips per CSGN batch at the default scale.
pub const DEFAULT_BATCH: usize = 8;

/// Frames per CSGN training clip at the default scale (8 latent steps).
pub const DEFAULT_CLIP_FRAMES: usize = 128;

/// Clips per batch of the tiny baselines (csgn-train's `BaselineConfig::preset(_, "tiny", ..)`).
pub const TINY_BASELINE_BATCH: usize = 8;

/// Frames per training clip of the tiny ERD, acLSTM and Two-Stage baselines (HP-GAN's are 30).
pub const TINY_BASELINE_FRAMES: usize = 32;

/// Baseline steps that let a baseline generator see as many training frames as a CSGN generator
/// trained `steps` steps of `batch` clips of `frames` frames:
/// `ceil(steps batch frames / (baseline_batch baseline_frames))`.
pub const fn equal_frames_steps(
    steps: u64,
    batch: usize,
    frames: usize,
    baseline_batch: usize,
    baseline_frames: usize,
) -> u64 {
    (steps * (batch * frames) as u64).div_ceil((baseline_batch * baseline_frames) as u64)
}

/// Frames per evaluation snippet (paper section 6.1).
pub const SNIPPET_LEN: usize = 32;

impl ScaleSettings {
    /// The csgn-train baseline preset of Table 2's baselines: `paper` at the paper scale, else `tiny`
    /// (8 clips of 32 frames per step, [`TINY_BASELINE_BATCH`] and [`TINY_BASELINE_FRAMES`], which
    /// `baseline_steps` counts frames with), whichever CSGN preset the scale trains.
    pub fn baseline_preset(&self) -> &'static str {
        if self.scale == Scale::Paper { "paper" } else { "tiny" }
    }

    /// The settings of `scale`. The default scale's recipe and budget come from the learning-curve
    /// study (`cargo xtask learning-curve`; BENCHMARKS.md, csgn-train, "Learning curves"): the small
    /// preset for 3000 steps of 8 clips of 128 frames, about 3800 CPU-seconds per CSGN run on the
    /// 2-core development machine.
    pub fn of(scale: Scale) -> ScaleSettings {
        match scale {
            // The full recipe (5 critic steps, batch 16) for 100 steps: a smoke run of every phase.
            // Measured 2026-12-12 (seed 1), the trained generator scores FID 22 / 24 / 30 against the
            // untrained 81 / 84 / 84 with an average of decay 0.9; with the default's 0.99 the average
            // still held the first 50 steps' weights and lost (99 / 117 / 129), without an average
            // it scored 43 / 38 / 44.
            Scale::Quick => ScaleSettings {
                scale,
                preset: "tiny".into(),
                steps: 100,
                batch_size: 16,
                n_critic: 5,
                seq_len: 32,
                generator_clips: 256,
                checkpoint_every: 25,
                diagnostics_every: 50,
                n_sequences: 32,
                n_snippets: 4,
                // The default scale's classifier (about 10 s more than 4 epochs on 360 clips): on the clean
                // clips of 2026-12-17 the smaller one scored the collapsed untrained generator at FID 33,
                // below a trained one.
                classifier: "tiny".into(),
                classifier_epochs: 8,
                classifier_clips: 600,
                real_clips: 240,
                baseline_steps: equal_frames_steps(100, 16, 32, TINY_BASELINE_BATCH, TINY_BASELINE_FRAMES),
                generator_ema: 0.9,
                // Adam 1e-3 as at the default scale: with the clean classifier clips of 2026-12-17 the
                // paper's 2e-4 left the 100-step generator behind the untrained one (FID short 44.3
                // against 33.2).
                lr: 1e-3,
                output: OutputHead::Coordinates,
                edge_margin: 0,
                critic_lr: None,
                temporal_kernel: None,
                long_choreographies: true,
                betas: PAPER_BETAS,
            },
            Scale::Default => ScaleSettings {
                scale,
                // The small preset (64 latent channels, G's blocks 64-48-32-24-16 wide, the critic's
                // 16-64) for 3000 steps: in the learning-curve study of session 18 it was below the
                // frozen real pose beyond the noise on three seeds of four, where the tiny preset
                // settled at FID short about 2 from 1500 steps on and beat the frozen pose on at most
                // one seed of three or five, up to 2000 steps (BENCHMARKS.md, csgn-train, "Session
                // 18"). A step costs about 1.5 times the tiny preset's CPU.
                preset: DEFAULT_PRESET.into(),
                steps: DEFAULT_STEPS,
                // Clips of 128 frames (8 latent steps) in batches of 8: twice the frames, and the CPU
                // time, of the earlier 16 clips of 32 per step. At 32 frames G's latent sequence has 2
                // steps and every output frame lies in the zero padding of its temporal convolutions,
                // so G learned motion that only the sequence ends drive, and long samples slowed to
                // 0.47-0.62 of the data's speed. The learning-curve study of session 8: 128 frames in
                // batches of 4 (the old CPU per step) reached FID short 3.87 and 4.75 at 1000 steps
                // (two seeds) with joint speed 0.85 and 1.03; in batches of 8, 1.63 [1.52, 2.74] at
                // 1000 steps (1117 CPU-s) with speed 1.16, where batches of 4 took 2000 steps (1107-1114
                // CPU-s) for 3.36 and 2.91.
                batch_size: DEFAULT_BATCH,
                n_critic: 5,
                seq_len: DEFAULT_CLIP_FRAMES,
                generator_clips: 512,
                checkpoint_every: 50,
                diagnostics_every: 50,
                n_sequences: 64,
                // 32 snippets (1024 frames) per sequence: with M = 8 the held-out real sequences scored a
                // mean-time FID of 11.0 against CSGN's 11.1 (the time protocol's estimator bias, which
                // falls about as 1 / M); generation and scoring stay a few seconds per row.
                n_snippets: 32,
                classifier: "tiny".into(),
                classifier_epochs: 8,
                classifier_clips: 600,
                real_clips: 240,
                // Equal generator frames seen (the budget rule of Table 2): CSGN's G sees 8 clips of
                // 128 frames per step, the tiny baselines 8 of 32 (`TINY_BASELINE_BATCH`,
                // `TINY_BASELINE_FRAMES`).
                baseline_steps: equal_frames_steps(
                    DEFAULT_STEPS,
                    DEFAULT_BATCH,
                    DEFAULT_CLIP_FRAMES,
                    TINY_BASELINE_BATCH,
                    TINY_BASELINE_FRAMES,
                ),
                generator_ema: 0.99,
                // Measured 2026-12-12 (seed 1, the tiny preset, 200 steps): 1e-3 gives FID 12.7 / 13.3 /
                // 21.8 and a length-weighted bone error of 0.59 where the paper's 2e-4 gives 12.8 / 25.1
                // / 29.3 and 1.18 (BENCHMARKS.md, csgn-train, Learning).
                lr: 1e-3,
                critic_lr: None,
                // The learning-curve study of 2026-12-17 (BENCHMARKS.md, csgn-train, Learning curves;
                // `cargo xtask learning-curve`): with the kinematic head, bone lengths are exact and at
                // 1000 steps (678 CPU-seconds) FID short is 5.48 [4.44, 7.10] with the joints at 0.82 of
                // the data's speed. The coordinate head kept a length-weighted bone error of 0.39-0.61;
                // the training margin slowed motion to 0.47 of the data's speed; two time scales were
                // cheaper per step but plateaued at FID short 6.6-7.0 (1000-2000 steps).
                output: OutputHead::Bones,
                edge_margin: 0,
                // The paper's temporal kernel of 9 (Table 1) instead of the tiny preset's 3, at the same
                // CPU per step (0.57 s against 0.53-0.68). In the study's session 6 it reached FID short
                // 3.69 [3.15, 5.01] at 500 steps (the plain kinematic head: 9.39) and 5.24 [4.54, 6.70]
                // at 1000 (5.48); no recipe up to 3000 steps beat the frozen reference (2.17).
                temporal_kernel: Some(9),
                long_choreographies: true,
                // Adam without momentum, (0, 0.9) as in the WGAN-GP paper (Gulrajani et al. 2017): in
                // the study's session 7 the only recipe whose FID kept falling (6.22, 3.61, 3.32, 2.42
                // at 250, 500, 1000, 1500 steps, against bones-kernel-9's 5.24 at 1000 and 4.79 at
                // 2000), making 8 to 9 of the 12 actions, but with joints at 0.56-0.62 of the data's
                // speed from 1000 steps on.
                betas: (0.0, 0.9),
            },
            Scale::Paper => ScaleSettings {
                scale,
                preset: "paper-ntu".into(),
                // 50 epochs over the NTU cross-subject training part (40 320 clips) in batches of 32.
                steps: 50 * 40_320 / 32,
                batch_size: 32,
                n_critic: 5,
                seq_len: 64,
                generator_clips: 40_320,
                checkpoint_every: 500,
                diagnostics_every: 500,
                n_sequences: 1000,
                n_snippets: 1000,
                classifier: "full".into(),
                classifier_epochs: 80,
                classifier_clips: 16_560,
                real_clips: 16_560,
                baseline_steps: 50 * 40_320 / 32,
                // The paper samples G itself; over 63 000 steps an average of horizon 1000 steps only
                // smooths the last few epochs.
                generator_ema: 0.999,
                lr: 2e-4,
                output: OutputHead::Coordinates,
                edge_margin: 0,
                critic_lr: None,
                temporal_kernel: None,
                long_choreographies: true,
                betas: PAPER_BETAS,
            },
        }
    }

    /// Frames of every generated sequence, `32 M`.
    pub fn n_frames(&self) -> usize {
        SNIPPET_LEN * self.n_snippets
    }
}

/// What a training run trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RunKind {
    /// A CSGN generator (any Table 4 variant, any Table 3 prior) trained by csgn-train's `Trainer`.
    Csgn(Box<TrainConfig>),
    /// A Table 2 baseline trained by csgn-train's `BaselineTrainer`.
    Baseline(Box<BaselineConfig>),
}

/// One training run, identified by the hash of its full configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// A readable name (`csgn-spectrum-100`).
    pub slug: String,
    /// 16 hex digits: FNV-1a of the canonical JSON of the configuration.
    pub hash: String,
    /// What is trained.
    pub kind: RunKind,
    /// Which repeat of its row the run is (0 for the first; `--repeats`); the repeat's training seed
    /// is in the configuration, so the hash tells repeats apart.
    #[serde(default)]
    pub repeat: usize,
}

impl RunSpec {
    /// The folder name `<slug>-<hash>`.
    pub fn folder_name(&self) -> String {
        format!("{}-{}", self.slug, self.hash)
    }

    /// A CSGN run of `config`: the run folder name and output folder are set from the hash of the
    /// rest of the configuration, so equal configurations share one run.
    pub fn csgn(slug: &str, mut config: TrainConfig, runs_dir: &Path) -> RunSpec {
        config.run.name = String::new();
        config.run.out_dir = Default::default();
        let hash = config_hash(&("csgn", &config));
        let folder = format!("{slug}-{hash}");
        config.run.name = folder;
        config.run.out_dir = runs_dir.to_path_buf();
        RunSpec { slug: slug.to_string(), hash, kind: RunKind::Csgn(Box::new(config)), repeat: 0 }
    }

    /// A baseline run of `kind` at `preset` size on the CSGN row's data, skeleton and seed.
    pub fn baseline(
        kind: BaselineKind,
        preset: &str,
        steps: u64,
        base: &TrainConfig,
        runs_dir: &Path,
    ) -> Result<RunSpec> {
        let mut config = BaselineConfig::preset(
            kind,
            preset,
            base.data.source.clone(),
            base.skeleton.clone(),
            runs_dir.to_path_buf(),
            "pending".into(),
            base.run.seed,
        )?;
        config.set_steps(steps as usize);
        config.run.name = String::new();
        config.run.out_dir = Default::default();
        let hash = config_hash(&("baseline", &config));
        let slug = slugify(kind.paper_name());
        config.run.name = format!("{slug}-{hash}");
        config.run.out_dir = runs_dir.to_path_buf();
        Ok(RunSpec { slug, hash, kind: RunKind::Baseline(Box::new(config)), repeat: 0 })
    }

    /// Generator steps the run trains for.
    pub fn steps(&self) -> u64 {
        match &self.kind {
            RunKind::Csgn(config) => config.training.steps,
            RunKind::Baseline(config) => config.training.steps,
        }
    }

    /// The run's training seed (`run.seed` of its configuration).
    pub fn seed(&self) -> u64 {
        match &self.kind {
            RunKind::Csgn(config) => config.run.seed,
            RunKind::Baseline(config) => config.run.seed,
        }
    }
}

/// Training seeds of successive repeats are this far apart (repeat `r` of master seed `s` trains with
/// `s + 1000 r`).
pub const REPEAT_SEED_STRIDE: u64 = 1000;

/// A repeat's sampling seed is its training seed plus this (repeat 0: the master seed + 500, as with a
/// single repeat).
pub const SAMPLE_SEED_OFFSET: u64 = 500;

/// The training seed of repeat `repeat` (0-based) under master seed `master`: repeat 0 trains with the
/// master seed itself, so a single repeat is the plain reproduction and its runs are reused by more.
pub fn repeat_seed(master: u64, repeat: usize) -> u64 {
    master.wrapping_add(REPEAT_SEED_STRIDE.wrapping_mul(repeat as u64))
}

/// A stable 16-hex-digit hash of a value's JSON (64-bit FNV-1a, csgn-metrics' fingerprint function;
/// the JSON of a serde struct lists fields in declaration order, so it is canonical).
pub fn config_hash<T: Serialize + ?Sized>(value: &T) -> String {
    let json = serde_json::to_vec(value).expect("a configuration serialises");
    format!("{:016x}", fnv1a64(&json))
}

/// Lower-case ASCII letters and digits, other characters as `-`.
pub fn slugify(name: &str) -> String {
    let slug: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect();
    slug.trim_matches('-').to_string()
}

/// Where the numbers of a table row come from: indices into [`Plan::runs`], one per repeat, repeat 0
/// first.
#[derive(Debug, Clone, PartialEq)]
pub enum RowSource {
    /// Trained CSGN runs, evaluated from their last checkpoints.
    Trained(Vec<usize>),
    /// The same runs before training (their step-0 checkpoints): the reference every trained row must
    /// beat.
    Untrained(Vec<usize>),
    /// Trained baseline runs.
    Baseline(Vec<usize>),
    /// The row cannot be computed; the reason is shown in its cells.
    Missing(String),
}

impl RowSource {
    /// The runs of the row, one per repeat (empty for a missing row).
    pub fn runs(&self) -> &[usize] {
        match self {
            RowSource::Trained(runs) | RowSource::Untrained(runs) | RowSource::Baseline(runs) => runs,
            RowSource::Missing(_) => &[],
        }
    }

    fn push_run(&mut self, idx: usize) {
        match self {
            RowSource::Trained(runs) | RowSource::Untrained(runs) | RowSource::Baseline(runs) => {
                runs.push(idx)
            }
            RowSource::Missing(_) => {}
        }
    }
}

/// One planned row of a table.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRow {
    /// The table.
    pub table: TableId,
    /// The group of the paper's table (`Singular`, `Single`, `Spectrum` in Table 3), or empty.
    pub group: String,
    /// The row label as in the paper (`CSGN`, `0 ~ 100`, `CSGN-GC`).
    pub label: String,
    /// Where the numbers come from.
    pub source: RowSource,
    /// The generator design, for Table 4's parameter counts.
    pub variant: Option<Table4Variant>,
}

/// A Table 4 design: one of the five variants, or CSGN-Narrow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Table4Variant {
    /// The generator variant.
    pub variant: GeneratorVariant,
    /// Whether channels are halved (CSGN-Narrow).
    pub narrow: bool,
}

impl Table4Variant {
    /// The paper's name.
    pub fn name(self) -> &'static str {
        if self.narrow { "CSGN-Narrow" } else { self.variant.paper_name() }
    }

    /// The six designs in the paper's order.
    pub fn all() -> [Table4Variant; 6] {
        let v = |variant| Table4Variant { variant, narrow: false };
        [
            v(GeneratorVariant::TempConv),
            v(GeneratorVariant::StGcn),
            v(GeneratorVariant::StSgcn),
            v(GeneratorVariant::CsgnGc),
            v(GeneratorVariant::Csgn),
            Table4Variant { variant: GeneratorVariant::Csgn, narrow: true },
        ]
    }

    /// This design on top of `base` (a preset).
    pub fn apply(self, base: &ModelConfig) -> ModelConfig {
        let config = base.with_variant(self.variant);
        if self.narrow { config.halved() } else { config }
    }
}

/// A Table 3 prior: how the GP length scales are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Table3Prior {
    /// `sigma_c = 0` (independent noise).
    Independent,
    /// `sigma_c = infinity` (constant latents).
    Constant,
    /// One length scale for every channel.
    Single(f64),
    /// The spectrum `sigma_c = (c / C0) b`, `0 ~ b`.
    Spectrum(f64),
}

impl Table3Prior {
    /// The ten rows of Table 3 with their groups and labels.
    pub fn rows() -> Vec<(&'static str, String, Table3Prior)> {
        let mut rows = vec![
            ("Singular", "0".to_string(), Table3Prior::Independent),
            ("Singular", "inf".to_string(), Table3Prior::Constant),
        ];
        for s in [1.0, 10.0, 100.0, 1000.0] {
            rows.push(("Single", format!("{s}"), Table3Prior::Single(s)));
        }
        for b in [1.0, 10.0, 100.0, 1000.0] {
            rows.push(("Spectrum", format!("0 ~ {b}"), Table3Prior::Spectrum(b)));
        }
        rows
    }

    /// The training configuration for this prior on top of `base` (csgn-train's `training.latent_rule`,
    /// `latent_base_scale` and `latent_single_scale`).
    pub fn configure(self, base: &TrainConfig) -> TrainConfig {
        let mut config = base.clone();
        let t = &mut config.training;
        match self {
            Table3Prior::Spectrum(b) => {
                t.latent_rule = LatentRule::Spectrum;
                t.latent_base_scale = b;
            }
            Table3Prior::Single(sigma) => {
                t.latent_rule = LatentRule::Single;
                t.latent_single_scale = sigma;
            }
            Table3Prior::Independent => t.latent_rule = LatentRule::Independent,
            Table3Prior::Constant => t.latent_rule = LatentRule::Constant,
        }
        config
    }

    /// A slug for run folders.
    pub fn slug(self) -> String {
        match self {
            Table3Prior::Spectrum(b) => format!("csgn-spectrum-{b}"),
            Table3Prior::Single(s) => format!("csgn-single-{s}"),
            Table3Prior::Independent => "csgn-sigma-0".into(),
            Table3Prior::Constant => "csgn-sigma-inf".into(),
        }
    }
}

/// The names of Table 2's baselines, in the paper's order.
pub const BASELINES: [&str; 4] = ["ERD", "acLSTM", "HP-GAN", "Two-Stage"];

/// The full plan of a reproduction.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The scale's settings.
    pub settings: ScaleSettings,
    /// The tables, in order.
    pub tables: Vec<TableId>,
    /// Every row of every table.
    pub rows: Vec<PlannedRow>,
    /// The distinct training runs, in training order (every row's repeat 0, then repeat 1, ...).
    pub runs: Vec<RunSpec>,
    /// The GP base scale of Table 2's CSGN row.
    pub base_scale: f64,
    /// The training seed of every repeat ([`repeat_seed`]); its length is the number of repeats `K`.
    pub train_seeds: Vec<u64>,
}

impl Plan {
    /// Plans `tables` at `settings`, with `base` the CSGN configuration of Table 2's CSGN row (data,
    /// preset and schedule already set) and `runs_dir` the folder of run folders.
    ///
    /// The quick scale keeps a reduced set: Table 2's CSGN and untrained rows (and ERD), Table 3's
    /// spectra `0 ~ 10` and `0 ~ 100`, Table 4's CSGN-GC and CSGN.
    pub fn build(
        settings: ScaleSettings,
        tables: &[TableId],
        base: &TrainConfig,
        runs_dir: &Path,
    ) -> Result<Plan> {
        Plan::build_repeated(settings, tables, base, runs_dir, 1)
    }

    /// [`Plan::build`] with every generator row trained `repeats` times: repeat `r` is the plan of
    /// `base` with the training seed [`repeat_seed`]`(base.run.seed, r)`, so repeat 0's runs are
    /// exactly those of a single repeat. Panics when `repeats` is 0 (the command line refuses it).
    pub fn build_repeated(
        settings: ScaleSettings,
        tables: &[TableId],
        base: &TrainConfig,
        runs_dir: &Path,
        repeats: usize,
    ) -> Result<Plan> {
        assert!(repeats >= 1, "Plan::build_repeated: repeats must be at least 1, got {repeats}");
        let master = base.run.seed;
        let mut plan = Plan {
            settings,
            tables: tables.to_vec(),
            rows: Vec::new(),
            runs: Vec::new(),
            base_scale: base.training.latent_base_scale,
            train_seeds: (0..repeats).map(|r| repeat_seed(master, r)).collect(),
        };
        for repeat in 0..repeats {
            let mut repeat_base = base.clone();
            repeat_base.run.seed = plan.train_seeds[repeat];
            let first_run = plan.runs.len();
            let rows = plan.plan_rows(tables, &repeat_base, runs_dir)?;
            for spec in &mut plan.runs[first_run..] {
                spec.repeat = repeat;
            }
            if repeat == 0 {
                plan.rows = rows;
                continue;
            }
            for (row, repeated) in plan.rows.iter_mut().zip(rows) {
                assert_eq!(
                    (&row.table, &row.label),
                    (&repeated.table, &repeated.label),
                    "repeats plan the same rows"
                );
                for &idx in repeated.source.runs() {
                    row.source.push_run(idx);
                }
            }
        }
        Ok(plan)
    }

    /// The rows of `tables` for one repeat (`base` carries its seed), adding their runs.
    fn plan_rows(
        &mut self,
        tables: &[TableId],
        base: &TrainConfig,
        runs_dir: &Path,
    ) -> Result<Vec<PlannedRow>> {
        let quick = self.settings.scale == Scale::Quick;
        let mut rows = Vec::new();
        let base_model = base.model.resolve()?;
        for &table in tables {
            match table {
                TableId::Table2 => {
                    let slug = format!("csgn-spectrum-{}", base.training.latent_base_scale);
                    let idx = self.add_run(RunSpec::csgn(&slug, base.clone(), runs_dir));
                    push(&mut rows, table, "", "CSGN", RowSource::Trained(vec![idx]), None);
                    for name in BASELINES {
                        if quick && name != "ERD" {
                            continue;
                        }
                        let kind = crate::baselines::kind_of(name)?;
                        let spec = RunSpec::baseline(
                            kind,
                            self.settings.baseline_preset(),
                            self.settings.baseline_steps,
                            base,
                            runs_dir,
                        )?;
                        let idx = self.add_run(spec);
                        push(&mut rows, table, "", name, RowSource::Baseline(vec![idx]), None);
                    }
                    push(
                        &mut rows,
                        table,
                        "reference",
                        "CSGN, untrained",
                        RowSource::Untrained(vec![idx]),
                        None,
                    );
                }
                TableId::Table3 => {
                    for (group, label, prior) in Table3Prior::rows() {
                        if quick && !matches!(prior, Table3Prior::Spectrum(b) if b == 10.0 || b == 100.0) {
                            continue;
                        }
                        let config = prior.configure(base);
                        let idx = self.add_run(RunSpec::csgn(&prior.slug(), config, runs_dir));
                        let source = RowSource::Trained(vec![idx]);
                        push(&mut rows, table, group, &label, source, None);
                    }
                }
                TableId::Conditional => {
                    // Both critics, conditional batch norm and the longer budget: the table measures
                    // which to use; the quick scale, a smoke test, trains the first design only.
                    for design in crate::conditional::DESIGNS {
                        if quick && design != crate::conditional::DESIGNS[0] {
                            continue;
                        }
                        let label = crate::conditional::row_label(design);
                        let source = match crate::conditional::classes_of(&base.data.source) {
                            Some(classes) => {
                                let table_base = crate::conditional::table_base(base, &self.settings);
                                let config = crate::conditional::configure(&table_base, classes, design);
                                let slug = crate::conditional::slug(design);
                                RowSource::Trained(vec![self.add_run(RunSpec::csgn(&slug, config, runs_dir))])
                            }
                            None => {
                                RowSource::Missing(crate::conditional::unlabelled_reason(&base.data.source))
                            }
                        };
                        push(&mut rows, table, "", &label, source, None);
                    }
                }
                TableId::Table4 => {
                    for design in Table4Variant::all() {
                        if quick && !matches!(design.name(), "CSGN" | "CSGN-GC") {
                            continue;
                        }
                        let model = design.apply(&base_model);
                        let mut config = base.clone();
                        config.model.variant = Some(model.variant);
                        config.model.channels = Some(model.channels.clone());
                        config.model.critic_channels = Some(model.critic_channels.clone());
                        // The CSGN row is the same run as Table 2's when the overrides equal the preset.
                        let config = canonical_model(config, &base_model);
                        let slug = if design.name() == "CSGN" {
                            format!("csgn-spectrum-{}", base.training.latent_base_scale)
                        } else {
                            slugify(design.name())
                        };
                        let idx = self.add_run(RunSpec::csgn(&slug, config, runs_dir));
                        push(
                            &mut rows,
                            table,
                            "",
                            design.name(),
                            RowSource::Trained(vec![idx]),
                            Some(design),
                        );
                    }
                }
            }
        }
        Ok(rows)
    }

    /// Adds a run unless one with the same hash is planned; returns its index.
    fn add_run(&mut self, spec: RunSpec) -> usize {
        if let Some(idx) = self.runs.iter().position(|r| r.hash == spec.hash) {
            return idx;
        }
        self.runs.push(spec);
        self.runs.len() - 1
    }

    /// The rows of one table.
    pub fn rows_of(&self, table: TableId) -> impl Iterator<Item = &PlannedRow> {
        self.rows.iter().filter(move |r| r.table == table)
    }

    /// Training steps of all runs.
    pub fn total_steps(&self) -> u64 {
        self.runs.iter().map(RunSpec::steps).sum()
    }

    /// Evaluations the plan needs: one per repeat of every row that is not missing.
    pub fn n_evaluations(&self) -> usize {
        self.rows.iter().map(|r| r.source.runs().len()).sum()
    }

    /// The number of repeats `K`.
    pub fn repeats(&self) -> usize {
        self.train_seeds.len()
    }

    /// The sampling seed of repeat `repeat`: its training seed + [`SAMPLE_SEED_OFFSET`].
    pub fn sample_seed(&self, repeat: usize) -> u64 {
        self.train_seeds[repeat].wrapping_add(SAMPLE_SEED_OFFSET)
    }

    /// The sampling seeds of all repeats.
    pub fn sample_seeds(&self) -> Vec<u64> {
        (0..self.repeats()).map(|r| self.sample_seed(r)).collect()
    }

    /// The paper's numbers for a row, if the paper has the row.
    pub fn paper_row(row: &PlannedRow, mikudance: bool) -> Option<paper::PaperRow> {
        paper::row(row.table, &row.group, &row.label, mikudance)
    }
}

fn push(
    rows: &mut Vec<PlannedRow>,
    table: TableId,
    group: &str,
    label: &str,
    source: RowSource,
    variant: Option<Table4Variant>,
) {
    rows.push(PlannedRow { table, group: group.to_string(), label: label.to_string(), source, variant });
}

/// Drops model overrides that equal the preset's values, so that equal models hash equally.
fn canonical_model(mut config: TrainConfig, base: &ModelConfig) -> TrainConfig {
    if config.model.variant == Some(base.variant) {
        config.model.variant = None;
    }
    if config.model.channels.as_ref() == Some(&base.channels) {
        config.model.channels = None;
    }
    if config.model.critic_channels.as_ref() == Some(&base.critic_channels) {
        config.model.critic_channels = None;
    }
    config
}

#[cfg(test)]
mod budget_tests {
    use csgn_train::baselines::{BaselineConfig, BaselineKind};
    use csgn_train::config::SkeletonSection;
    use csgn_train::data::DataSource;

    use super::{ScaleSettings, TINY_BASELINE_BATCH, TINY_BASELINE_FRAMES, equal_frames_steps};
    use crate::options::Scale;

    #[test]
    fn the_baselines_see_as_many_clips_as_csgn_at_the_quick_and_default_scales() {
        for scale in [Scale::Quick, Scale::Default] {
            assert_eq!(ScaleSettings::of(scale).baseline_preset(), "tiny", "{scale:?}");
        }
        for kind in BaselineKind::ALL {
            let config = BaselineConfig::preset(
                kind,
                ScaleSettings::of(Scale::Default).baseline_preset(),
                DataSource::Synthetic { n_clips: 8, seed: 1, noise: false },
                SkeletonSection { name: "ntu25".into() },
                "runs".into(),
                "x".into(),
                1,
            )
            .unwrap();
            assert_eq!(config.training.batch_size, TINY_BASELINE_BATCH, "{kind:?}");
        }
        for scale in [Scale::Quick, Scale::Default] {
            let s = ScaleSettings::of(scale);
            assert_eq!(
                s.baseline_steps * (TINY_BASELINE_BATCH * TINY_BASELINE_FRAMES) as u64,
                s.steps * (s.batch_size * s.seq_len) as u64,
                "{scale:?}: equal frames seen"
            );
        }
        assert_eq!(equal_frames_steps(3, 5, 2, 4, 2), 4, "rounded up");
    }
}
