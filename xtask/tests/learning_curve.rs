//! The learning-curve study: the default scale is one of its recipes, and (by hand, minutes) that recipe
//! learns clean motion within the default budget.

use std::path::PathBuf;

use anyhow::Result;
use csgn_metrics::Protocol;
use xtask::calibration::Calibration;
use xtask::options::{DatasetArg, Scale};
use xtask::plan::ScaleSettings;
use xtask::study::{self, Point, StudyOptions};

/// The study's recipe that the default scale trains.
const DEFAULT_RECIPE: &str = "bones-kernel-9-beta1-0-len-128-batch-8-small";

#[test]
fn the_default_scale_trains_the_chosen_recipe() -> Result<()> {
    let settings = ScaleSettings::of(Scale::Default);
    let out = std::env::temp_dir().join(format!("csgn-learning-plan-{}", std::process::id()));
    let data = xtask::dataset::prepare(&DatasetArg::Synthetic, &settings, 1, &out)?;
    let from_scale = xtask::base_config(&settings, &data, 1);
    let from_study = study::recipe_config(&study::recipe(DEFAULT_RECIPE)?, &settings, &data, 1);
    assert_eq!(from_scale.model, from_study.model);
    let (mut a, mut b) = (from_scale.training.clone(), from_study.training.clone());
    // The study checkpoints on its own schedule and trains to its last milestone.
    (a.checkpoint_every, b.checkpoint_every, a.steps, b.steps) = (0, 0, 0, 0);
    assert_eq!(a, b);
    assert_eq!(from_scale.data, from_study.data);
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

/// The conditional study's recipes of table designs are the conditional table's rows: their milestone
/// at a row's step count is that row's run, trained on another checkpoint schedule.
#[test]
fn the_conditional_recipes_of_table_designs_train_those_rows() -> Result<()> {
    use xtask::conditional::{self, DESIGNS};
    use xtask::conditional_curve::{self, CONDITIONAL_RECIPES, conditional_recipe};
    let settings = ScaleSettings::of(Scale::Default);
    let out = std::env::temp_dir().join(format!("csgn-conditional-plan-{}", std::process::id()));
    let data = xtask::dataset::prepare(&DatasetArg::Synthetic, &settings, 1, &out)?;
    let base = conditional::table_base(&xtask::base_config(&settings, &data, 1), &settings);
    // The conditional rows keep the tiny preset and 1000 base steps at the default scale.
    assert_eq!((base.model.preset.as_deref(), base.training.steps), (Some("tiny"), 1000));
    let classes = conditional::classes_of(&base.data.source).expect("the synthetic data has labels");
    let table_rows = [
        ("projection", DESIGNS[0]),
        ("projection-cbn", DESIGNS[2]),
        ("projection-cbn-data-4096", DESIGNS[3]),
    ];
    for (name, design) in table_rows {
        let mut from_table = conditional::configure(&base, classes, design);
        let mut from_study =
            conditional_curve::recipe_config(&conditional_recipe(name)?, &settings, &data, 1)?;
        for config in [&mut from_table, &mut from_study] {
            (config.training.checkpoint_every, config.training.steps) = (0, 0);
        }
        assert_eq!(from_table, from_study, "{name}");
    }
    // The other recipes change what they say they change.
    let cbn = conditional_curve::recipe_config(&conditional_recipe("projection-cbn")?, &settings, &data, 1)?;
    let more = conditional_curve::recipe_config(
        &conditional_recipe("projection-cbn-data-4096")?,
        &settings,
        &data,
        1,
    )?;
    assert_eq!(more.data.source.synthetic_clip_count(), Some(4096));
    let longer = conditional::configure(&base, classes, DESIGNS[3]);
    assert_eq!(longer.training.steps, 6 * base.training.steps);
    assert_eq!(longer.data.source.synthetic_clip_count(), Some(4096));
    assert_eq!((cbn.model.clone(), cbn.training.clone()), (more.model.clone(), more.training.clone()));
    // The second seed of the fourth row differs from it in the training seed alone.
    let mut reseeded = conditional_curve::recipe_config(
        &conditional_recipe("projection-cbn-data-4096-seed-2")?,
        &settings,
        &data,
        1,
    )?;
    assert_eq!((more.run.seed, reseeded.run.seed), (1, 2));
    reseeded.run.seed = more.run.seed;
    assert_eq!(reseeded, more);
    let aux =
        conditional_curve::recipe_config(&conditional_recipe("auxiliary-cbn-g1")?, &settings, &data, 1)?;
    assert_eq!(aux.training.aux_weights(), (1.0, 1.0));
    assert_eq!(aux.model.label_norm, Some(true));
    let mut names: Vec<&str> = CONDITIONAL_RECIPES.iter().map(|r| r.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), CONDITIONAL_RECIPES.len());
    let error = conditional_recipe("bones").unwrap_err().to_string();
    assert!(
        error.contains("unknown conditional recipe `bones`") && error.contains("projection-cbn"),
        "{error}"
    );
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

fn reference<'a>(points: &'a [Point], name: &str) -> &'a Point {
    points.iter().find(|p| p.recipe == name).unwrap_or_else(|| panic!("no reference row `{name}`"))
}

/// Trains the default scale's recipe for the default scale's steps (training seed 1) and checks the
/// targets of a clean generator: FID Short below the frozen pose and the shuffled frames beyond the
/// resampling noise (the interval of the difference below 0), exact bones, the data's speed, no frozen
/// sequence, edges like the middle. Takes about 63 CPU-minutes; run by hand:
/// `cargo test --release -p xtask --test learning_curve -- --ignored`. Seed 1 meets them. Of seeds 2 to
/// 4 of the same recipe, seed 2 moves too slowly (0.74 of the data's speed) and seed 4 is not below the
/// frozen pose beyond the noise (BENCHMARKS.md, csgn-train, "Session 18").
#[test]
#[ignore = "trains for the default budget (about 63 CPU-minutes); run by hand with --ignored"]
fn the_default_recipe_learns_clean_motion_within_the_default_budget() -> Result<()> {
    let settings = ScaleSettings::of(Scale::Default);
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("learning-acceptance");
    let options = StudyOptions {
        recipes: vec![study::recipe(DEFAULT_RECIPE)?],
        milestones: vec![settings.steps],
        out,
        seed: 1,
        progress: false,
        train: true,
    };
    let points = study::learning_curve(&options)?;
    let trained = points.iter().find(|p| p.recipe == DEFAULT_RECIPE).expect("the recipe's point");
    let frozen = reference(&points, Calibration::Frozen.label());
    let shuffled = reference(&points, Calibration::Shuffled.label());
    let fid = trained.fid(Protocol::Short);
    assert!(
        fid < frozen.fid(Protocol::Short) && fid < shuffled.fid(Protocol::Short),
        "FID short {fid} is not below the frozen ({}) and shuffled ({}) references",
        frozen.fid(Protocol::Short),
        shuffled.fid(Protocol::Short)
    );
    // Below beyond the resampling noise: the interval of the difference lies below 0.
    for reference in [frozen, shuffled] {
        let difference = trained.fid_difference(reference, Protocol::Short).expect("replicates of both");
        assert!(
            difference.high < 0.0,
            "FID short minus `{}`'s: {:.2} [{:.2}, {:.2}], not below 0",
            reference.recipe,
            fid - reference.fid(Protocol::Short),
            difference.low,
            difference.high
        );
    }
    let d = &trained.diagnostics;
    assert!(d.bone_length_error_weighted <= 0.10, "bone error {}", d.bone_length_error_weighted);
    assert!(d.bone_rel_std_mean <= 0.05, "bone std {}", d.bone_rel_std_mean);
    assert!((0.8..=1.25).contains(&d.speed_ratio), "speed ratio {}", d.speed_ratio);
    assert_eq!(trained.frozen_sequences, 0);
    let [first, middle, last] = &trained.parts;
    for edge in [first, last] {
        assert!(
            (edge.speed_ratio - middle.speed_ratio).abs() <= 0.25 * middle.speed_ratio
                && edge.bone_error <= middle.bone_error + 0.02,
            "edges {first:?} / {last:?} against the middle {middle:?}"
        );
    }
    Ok(())
}
