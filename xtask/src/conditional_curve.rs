//! `cargo xtask learning-curve --conditional`: how the action-conditioned CSGN learns to show the
//! requested action, per training step and CPU-second.
//!
//! Every recipe is a conditional row of the conditional table (`reproduce --table conditional`) at the
//! default scale, possibly changed (more data, a stronger classifier gradient). Each is trained once
//! with csgn-train's `Trainer` in its own run folder (named by the hash of its configuration,
//! resumable) and at every milestone step its checkpoint is evaluated exactly as the table evaluates
//! a row ([`crate::conditional::evaluate_checkpoint`]): recognition accuracy, diversity,
//! multimodality, FID short and per-segment accuracy of three-action scripts, each with its 95 %
//! bootstrap interval, with the table's evaluation classifier. The milestone of a table row's step
//! count is that row: the run does not depend on its step target or checkpoint interval. The results
//! go to `conditional-learning.json` and `CONDITIONAL-LEARNING.md` in the output folder.

use std::fmt::Write as _;
use std::fs;

use anyhow::{Context, Result, bail};
use csgn_train::config::TrainConfig;
use csgn_train::model::CriticConditioning;
use csgn_train::trainer::Trainer;
use serde::{Deserialize, Serialize};

use crate::classifier;
use crate::conditional::{self, Checkpointed, ConditionalDesign, ConditionalEvaluation};
use crate::dataset;
use crate::options::{DatasetArg, Scale};
use crate::plan::{RunSpec, ScaleSettings};
use crate::progress::Progress;
use crate::report::{CONDITIONAL_COLUMNS, Cell};
use crate::runs::{read_log, write_atomic};
use crate::study::{Milestone, STUDY_STEPS, StudyOptions, budget_at, reach_milestone, read_json};

/// A conditional training recipe: a design of the conditional table and a change to its
/// configuration.
#[derive(Debug, Clone, Copy)]
pub struct ConditionalRecipe {
    /// The name given to `--recipe`.
    pub name: &'static str,
    /// What it is, for the report.
    pub description: &'static str,
    /// The table's design it starts from.
    pub design: ConditionalDesign,
    /// The change to the design's configuration.
    pub apply: fn(&mut TrainConfig),
}

const PROJECTION: ConditionalDesign = conditional::DESIGNS[0];
const PROJECTION_CBN: ConditionalDesign = conditional::DESIGNS[2];
const AUXILIARY_CBN: ConditionalDesign = ConditionalDesign {
    critic: CriticConditioning::Auxiliary,
    label_norm: true,
    data_factor: 1,
    step_factor: 1,
};

fn unchanged(_: &mut TrainConfig) {}

/// The conditional recipes, in report order.
pub const CONDITIONAL_RECIPES: [ConditionalRecipe; 5] = [
    ConditionalRecipe {
        name: "projection",
        description: "the table's first row: projection critic, label embedding added to the latent",
        design: PROJECTION,
        apply: unchanged,
    },
    ConditionalRecipe {
        name: "projection-cbn",
        description: "the table's third row: projection critic and class-conditional batch norm in G",
        design: PROJECTION_CBN,
        apply: unchanged,
    },
    ConditionalRecipe {
        name: "projection-cbn-data-4096",
        description: "projection-cbn on 8 times the training windows (4096 instead of 512): the table's fourth row, \
                      whose 6 times the steps are the study's milestone 6000",
        design: conditional::DESIGNS[3],
        apply: unchanged,
    },
    ConditionalRecipe {
        name: "projection-cbn-data-4096-seed-2",
        description: "the fourth row with the training seed 2 instead of 1 (initial weights, latent and label \
                      draws, batch order; data and classifier unchanged): the spread of the row's trajectory",
        design: conditional::DESIGNS[3],
        apply: training_seed_2,
    },
    ConditionalRecipe {
        name: "auxiliary-cbn-g1",
        description: "auxiliary classifier and conditional batch norm, G's class loss weighted 1 instead of 0.1",
        design: AUXILIARY_CBN,
        apply: generator_class_weight_1,
    },
];

fn training_seed_2(config: &mut TrainConfig) {
    config.run.seed = 2;
}

fn generator_class_weight_1(config: &mut TrainConfig) {
    config.training.aux_generator_weight = Some(1.0);
}

/// The conditional recipe called `name`.
pub fn conditional_recipe(name: &str) -> Result<ConditionalRecipe> {
    CONDITIONAL_RECIPES.iter().copied().find(|r| r.name == name).with_context(|| {
        let names: Vec<&str> = CONDITIONAL_RECIPES.iter().map(|r| r.name).collect();
        format!("--recipe: unknown conditional recipe `{name}`; choose from {}", names.join(", "))
    })
}

/// What `cargo xtask learning-curve --conditional` is asked to do.
pub type ConditionalStudyOptions = StudyOptions<ConditionalRecipe>;

/// One evaluated milestone of one conditional recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionalPoint {
    /// The recipe.
    pub recipe: String,
    /// Generator steps trained.
    pub step: u64,
    /// Real clips the critic has seen.
    pub critic_clips_seen: u64,
    /// CPU seconds of training up to `step` (every thread; from the run's log).
    pub train_cpu_s: f64,
    /// Wall-clock seconds of training up to `step`.
    pub train_wall_s: f64,
    /// The table's evaluation of the checkpoint.
    pub evaluation: ConditionalEvaluation,
}

/// The configuration a conditional recipe trains: its design's row of the conditional table at the
/// default scale, changed by the recipe, checkpointed every 100 steps, with [`STUDY_STEPS`] steps.
pub fn recipe_config(
    recipe: &ConditionalRecipe,
    settings: &ScaleSettings,
    data: &dataset::PreparedData,
    seed: u64,
) -> Result<TrainConfig> {
    let base = conditional::table_base(&crate::base_config(settings, data, seed), settings);
    let classes = conditional::classes_of(&base.data.source)
        .with_context(|| conditional::unlabelled_reason(&base.data.source))?;
    let mut config = conditional::configure(&base, classes, recipe.design);
    (recipe.apply)(&mut config);
    config.training.checkpoint_every = 100;
    config.training.steps = STUDY_STEPS;
    Ok(config)
}

/// Runs the conditional study.
pub fn conditional_learning_curve(options: &ConditionalStudyOptions) -> Result<Vec<ConditionalPoint>> {
    if options.milestones.is_empty() || options.milestones.windows(2).any(|w| w[0] >= w[1]) {
        bail!("--milestones: give ascending step counts, e.g. 1000,2000,3000");
    }
    let last = *options.milestones.last().expect("checked non-empty");
    if last > STUDY_STEPS {
        bail!("--milestones: the study trains at most {STUDY_STEPS} steps per recipe, got {last}");
    }
    let progress = Progress::new(0.0, options.progress, false);
    let settings = ScaleSettings::of(Scale::Default);
    let out = &options.out;
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let data = dataset::prepare(&DatasetArg::Synthetic, &settings, options.seed, &out.join("data"))?;
    let spec = classifier::spec(&data, &settings, options.seed)?;
    let evaluator = classifier::prepare(&data, &spec, out, 30.0, &progress)?;
    let sample_seed = options.seed + 500;
    let mut points = Vec::new();
    for recipe in &options.recipes {
        let config = recipe_config(recipe, &settings, &data, options.seed)?;
        let spec = RunSpec::csgn(&format!("conditional-study-{}", recipe.name), config, &out.join("runs"));
        let config = crate::runs::csgn_config(&spec).expect("a CSGN run").clone();
        let dir = config.run_dir();
        let milestone_dir = dir.join("milestones");
        let mut trainer: Option<Trainer> = None;
        for &step in &options.milestones {
            let checkpoint = milestone_dir.join(format!("step-{step:08}.npz"));
            let point_path = milestone_dir
                .join(format!("conditional-point-{step:08}-{}.json", evaluator.info.fingerprint));
            if let Some(point) = read_json::<ConditionalPoint>(&point_path) {
                points.push(point);
                continue;
            }
            let milestone = Milestone { step, checkpoint: &checkpoint };
            if !reach_milestone(
                recipe.name,
                &config,
                milestone,
                &mut trainer,
                &progress,
                options.progress,
                options.train,
            )? {
                continue;
            }
            let target = Checkpointed { run: &dir, checkpoint: Some(&checkpoint), out: &milestone_dir };
            let label = format!("{} step {step}", recipe.name);
            let evaluation = conditional::evaluate_checkpoint(
                target,
                &label,
                &evaluator,
                &data,
                &settings,
                sample_seed,
                &progress,
            )?;
            let (critic_clips_seen, train_cpu_s, train_wall_s) = budget_at(&read_log(&dir)?, step, &config);
            let point = ConditionalPoint {
                recipe: recipe.name.to_string(),
                step,
                critic_clips_seen,
                train_cpu_s,
                train_wall_s,
                evaluation,
            };
            write_atomic(&point_path, &serde_json::to_string_pretty(&point)?)?;
            let cells = conditional::model_cells(&point.evaluation);
            progress.println(&format!(
                "[learning-curve] {label}: top-1 {} %, per-segment {} %, FID short {}",
                cell_text(&cells, "Top-1 (%)", 1),
                cell_text(&cells, "Per-segment accuracy (%)", 1),
                cell_text(&cells, "FID Short", 2)
            ));
            points.push(point);
        }
    }
    write_atomic(&out.join("conditional-learning.json"), &serde_json::to_string_pretty(&points)?)?;
    write_atomic(&out.join("CONDITIONAL-LEARNING.md"), &markdown(&points, options))?;
    Ok(points)
}

/// The columns of the study's table, from the cells of [`conditional::model_cells`]: (header, the
/// conditional table's column, decimals).
const COLUMNS: [(&str, &str, usize); 5] = [
    ("top-1 %", "Top-1 (%)", 1),
    ("per-segment %", "Per-segment accuracy (%)", 1),
    ("diversity", "Diversity", 2),
    ("FID short", "FID Short", 2),
    ("boundary accel.", "Boundary / real acceleration", 2),
];

/// The text of the conditional table's column `column` in a row's `cells`.
fn cell_text(cells: &[Cell], column: &str, decimals: usize) -> String {
    CONDITIONAL_COLUMNS
        .iter()
        .position(|c| *c == column)
        .and_then(|i| cells.get(i))
        .map_or_else(|| "?".to_string(), |cell| cell.text_with(decimals))
}

/// The study's report: one row per milestone, the real reference first.
pub fn markdown(points: &[ConditionalPoint], options: &ConditionalStudyOptions) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Conditional learning curves\n");
    let milestones: Vec<String> = options.milestones.iter().map(u64::to_string).collect();
    let recipes: Vec<&str> = options.recipes.iter().map(|r| r.name).collect();
    let _ = writeln!(
        out,
        "`cargo xtask learning-curve --conditional --recipe {} --milestones {} --out {}`\n",
        recipes.join(","),
        milestones.join(","),
        options.out.display()
    );
    let _ = writeln!(
        out,
        "Each milestone is evaluated as the conditional table evaluates a row (95 % bootstrap intervals over \
         the generated sequences). Targets of the default scale: top-1 at least 80 % of the real clips', \
         diversity within 20 % of the real data's, per-segment accuracy at least 70 %. The real row scores the \
         held-out clips, and for per-segment accuracy and boundary acceleration held-out choreographies, the same \
         way; its joint speed is the reference of the others.\n"
    );
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    let _ =
        writeln!(out, "| recipe | step | CPU s | {} | speed / data's | classes shown |", header.join(" | "));
    let _ = writeln!(out, "|---|---:|---:|{}---:|---:|", "---:|".repeat(COLUMNS.len()));
    if let Some(first) = points.first() {
        let real = conditional::real_cells(&first.evaluation);
        let cells: Vec<String> = COLUMNS.iter().map(|&(_, c, d)| cell_text(&real, c, d)).collect();
        let _ = writeln!(out, "| held-out real | | | {} | | |", cells.join(" | "));
    }
    for point in points {
        let cells = conditional::model_cells(&point.evaluation);
        let text: Vec<String> = COLUMNS.iter().map(|&(_, c, d)| cell_text(&cells, c, d)).collect();
        let shares = &point.evaluation.class_shares;
        let made = csgn_metrics::classes_covered(shares);
        let _ = writeln!(
            out,
            "| {} | {} | {:.0} | {} | {:.2} | {made} of {} |",
            point.recipe,
            point.step,
            point.train_cpu_s,
            text.join(" | "),
            point.evaluation.diagnostics.speed_ratio,
            shares.len()
        );
    }
    let _ = writeln!(out, "\nRecipes:\n");
    for recipe in &options.recipes {
        let _ = writeln!(out, "- `{}`: {}.", recipe.name, recipe.description);
    }
    out
}
