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
const DEFAULT_RECIPE: &str = "bones-kernel-9-beta1-0-len-128-batch-8";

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

fn reference<'a>(points: &'a [Point], name: &str) -> &'a Point {
    points.iter().find(|p| p.recipe == name).unwrap_or_else(|| panic!("no reference row `{name}`"))
}

/// Trains the default scale's recipe for the default scale's steps and checks the targets of a clean
/// generator. Takes about 19 CPU-minutes; run by hand:
/// `cargo test --release -p xtask --test learning_curve -- --ignored`.
#[test]
#[ignore = "trains for the default budget (about 19 CPU-minutes); run by hand with --ignored"]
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
