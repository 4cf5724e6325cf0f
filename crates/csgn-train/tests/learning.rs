//! Evidence of learning: the tiny preset on the synthetic NTU-25 dataset (clean clips of 32 frames,
//! batch 16, 5 critic steps per generator step, the paper's optimiser settings).
//!
//! Measured (2 cores, test profile, `cargo run --profile test -p csgn-train --example learning_curve --
//! 150 25`): the training Wasserstein estimate, averaged over blocks of 25 steps, rises to 1.84 while
//! the critic learns to separate the untrained generator (steps 26-50) and falls to 0.03 by steps
//! 126-150; the bone-length error of the fixed-latent samples (mean `|l - L| / L` against the data's
//! bone lengths) peaks at 5.16 (step 50) and falls to 2.82 (step 150). It is still above the untrained
//! generator's 1.53 after 150 steps: the tiny model's samples are jittery (joint speed 5x the data's)
//! this early, so the test checks the fall from the peak, not a win over the untrained generator.
//!
//! Ignored by default because it takes about 100 s on 2 cores; run it with
//! `cargo test --release -p csgn-train --test learning -- --ignored --nocapture`.

mod common;

use anyhow::Result;
use common::TempDir;
use csgn_train::data::DataSource;
use csgn_train::trainer::Trainer;

const STEPS: u64 = 150;
const BLOCK: u64 = 25;
/// The last block's W estimate must be below this fraction of the largest block's (measured 0.015).
const W_RATIO: f64 = 0.25;
/// The last bone-length error must be below this fraction of the largest one (measured 0.55).
const BONE_RATIO: f64 = 0.7;

#[test]
#[ignore = "about 100 s on 2 cores; run with --ignored (see the module documentation)"]
fn the_tiny_preset_learns_the_synthetic_dataset() -> Result<()> {
    let tmp = TempDir::new("learn");
    let mut config = common::tiny_config(&tmp.0, "learn");
    config.data.source = DataSource::Synthetic { n_clips: 256, seed: 7, noise: false };
    config.training.steps = STEPS;
    config.training.batch_size = 16;
    config.training.n_critic = 5;
    config.training.diagnostics_batch = 32;
    let mut trainer = Trainer::new(config, None, &[])?;
    let mut w_blocks = Vec::new();
    let mut bone_errors = Vec::new();
    while trainer.step() < STEPS {
        let mut w = 0.0;
        for _ in 0..BLOCK {
            let log = trainer.train_step()?;
            assert!(log.critic_loss.is_finite() && log.generator_loss.is_finite());
            w += log.wasserstein / BLOCK as f64;
        }
        w_blocks.push(w);
        bone_errors.push(trainer.diagnostics()?.bone_length_error);
        println!("step {}: W {w:.4}, bone-length error {:.4}", trainer.step(), bone_errors.last().unwrap());
    }
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (w_last, bone_last) = (*w_blocks.last().unwrap(), *bone_errors.last().unwrap());
    assert!(
        w_last < W_RATIO * max(&w_blocks),
        "W estimate {w_last} not clearly below its peak {}",
        max(&w_blocks)
    );
    assert!(
        bone_last < BONE_RATIO * max(&bone_errors),
        "bone-length error {bone_last} not clearly below its peak {}",
        max(&bone_errors)
    );
    Ok(())
}
