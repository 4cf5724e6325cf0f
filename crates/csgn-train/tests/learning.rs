//! Evidence of learning: the example configuration (tiny preset, synthetic NTU-25 clips of 32 frames,
//! batch 16, 5 critic steps per generator step, the paper's Adam betas, sampling from the moving average
//! of G) with five times the paper's learning rate (1e-3, as the xtask default scale) trained for 300
//! generator steps, against the same generator untrained.
//!
//! Checked: (1) the critic's Wasserstein estimate, averaged over blocks of 25 steps, falls clearly from
//! its peak (the critic first separates the untrained generator, then G closes the gap); (2) the FID of
//! long samples (N = 48 sequences of 256 frames, short, mean-ensemble and mean-time protocols) from a
//! tiny ST-GCN classifier trained on clips the generator never sees is clearly below the untrained
//! generator's on every protocol; (3) the length-weighted bone-length error `sum |l - L| / sum L` of the
//! fixed diagnostics batch is clearly below the untrained generator's (whose joints nearly collapse to a
//! point, about 1). The per-bone relative error and the final critic's estimate of the untrained and
//! trained samples are printed, not asserted: the former is dominated by the 2-4 cm hand bones, and a
//! WGAN critic is only trained against the current generator, so it need not rank a collapsed untrained
//! generator as far from the data.
//!
//! Measured (2026-12-12, 2 cores, load about 6, release): W blocks 2.05 (steps 1-25, the peak), then
//! 0.45, ..., 0.20 (steps 276-300); FID short/ensemble/time untrained 44.25 / 45.98 / 45.66, trained
//! 5.62 / 6.29 / 13.78; length-weighted bone error untrained 0.945, trained 0.456 (per-bone relative
//! 1.528 and 0.785). With the paper's 2e-4 for 200 steps the FIDs were 7.32 / 13.59 / 16.37 but the bone
//! error did not improve (1.10 against 0.945): the skeletons were still tangles.
//!
//! Ignored by default because it takes about four minutes on 2 cores; `cargo xtask reproduce
//! --scale quick` checks "trained beats untrained on every FID column" in CI. Run it with
//! `cargo test --release -p csgn-train --test learning -- --ignored --nocapture`.

mod common;

use anyhow::Result;
use common::TempDir;
use csgn_data::synth::{SynthAction, SynthConfig};
use csgn_graph::Skeleton;
use csgn_metrics::train::{TrainConfig as ClassifierConfig, centre_crops};
use csgn_metrics::{ClipDataset, EvalConfig, StgcnConfig, evaluate, real_stats, train_classifier};
use csgn_train::classifier_data::synthetic_clip_set;
use csgn_train::data::DataSource;
use csgn_train::trainer::Trainer;

const STEPS: u64 = 300;
const BLOCK: u64 = 25;
/// The last block's W estimate must be below this fraction of the largest block's.
const W_RATIO: f64 = 0.25;
/// The trained generator's length-weighted bone-length error must be below this fraction of the
/// untrained generator's.
const BONE_RATIO: f64 = 0.7;
/// Every trained FID must be below this fraction of the untrained generator's on the same protocol.
const FID_RATIO: f64 = 0.6;

fn clips(name: &str, seed: u64, n_clips: usize) -> Result<ClipDataset> {
    Ok(synthetic_clip_set(name, SynthConfig::default(), seed, 0, n_clips, 44)?)
}

#[test]
#[ignore = "about four minutes on 2 cores; run with --ignored (see the module documentation)"]
fn the_tiny_preset_learns_the_synthetic_dataset() -> Result<()> {
    let skeleton = Skeleton::ntu25();
    let classifier_config = ClassifierConfig {
        epochs: 8,
        batch_size: 16,
        lr_steps: vec![6],
        ..ClassifierConfig::reference(StgcnConfig::tiny(SynthAction::COUNT), 1)
    };
    let classifier =
        train_classifier(&classifier_config, &skeleton, &clips("train", 101, 600)?, None, |_| true)?
            .classifier;
    let held_out = clips("held-out", 201, 240)?;
    let views: Vec<_> = held_out.clips.iter().map(|c| c.view()).collect();
    let real = real_stats(&classifier, centre_crops(&views, 32)?.view(), 256)?;

    let tmp = TempDir::new("learn");
    let mut config = common::tiny_config(&tmp.0, "learn");
    config.data.source = DataSource::Synthetic { n_clips: 512, seed: 8, noise: false };
    config.training.steps = STEPS;
    config.training.batch_size = 16;
    config.training.n_critic = 5;
    config.training.diagnostics_batch = 32;
    // Five times the paper's rate: the tiny preset over a few hundred steps learns clearly faster with
    // it (BENCHMARKS.md, csgn-train, Learning), as at the xtask default scale.
    config.training.lr = 1e-3;
    let mut trainer = Trainer::new(config, None, &[])?;
    let latents = trainer.sampler().sample_f32_batch(48, 256 / 16, 999)?;
    let normalizer = trainer.pool().normalizer();
    let score = |trainer: &mut Trainer| -> Result<Vec<f64>> {
        let mut samples = trainer.generate_eval(latents.clone());
        normalizer.denormalize_in_place(&mut samples);
        let report = evaluate(&classifier, &real, samples.view(), &EvalConfig::default())?;
        Ok(report.scores.iter().map(|s| s.fid).collect())
    };
    let untrained_fid = score(&mut trainer)?;
    let untrained_diagnostics = trainer.diagnostics()?;
    let untrained_samples = trainer.diagnostic_samples()?;

    let mut w_blocks = Vec::new();
    while trainer.step() < STEPS {
        let mut w = 0.0;
        for _ in 0..BLOCK {
            let log = trainer.train_step()?;
            assert!(log.critic_loss.is_finite() && log.generator_loss.is_finite());
            w += log.wasserstein / BLOCK as f64;
        }
        w_blocks.push(w);
        println!("step {}: W {w:.4}", trainer.step());
    }
    let trained_fid = score(&mut trainer)?;
    let trained_diagnostics = trainer.diagnostics()?;
    // The trained critic's Wasserstein estimate of the untrained and the trained generator's samples
    // (the same fixed latents), against the same fixed real batch.
    let w_untrained = trainer.eval_wasserstein_of(untrained_samples, 64);
    let w_trained = trainer.eval_wasserstein(64)?;
    let (u, t) = (&untrained_diagnostics, &trained_diagnostics);
    println!("FID short/ensemble/time: untrained {untrained_fid:.2?}, trained {trained_fid:.2?}");
    println!("final critic's W estimate: untrained samples {w_untrained:.4}, trained samples {w_trained:.4}");
    println!(
        "bone-length error, length-weighted: untrained {:.3}, trained {:.3}; per-bone relative: untrained \
         {:.3}, trained {:.3}; bone rel. std: untrained {:.3}, trained {:.3} (data {:.3})",
        u.bone_length_error_weighted,
        t.bone_length_error_weighted,
        u.bone_length_error,
        t.bone_length_error,
        u.bone_rel_std_mean,
        t.bone_rel_std_mean,
        trainer.reference().bone_rel_std
    );

    let peak = w_blocks.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w_last = *w_blocks.last().expect("blocks");
    assert!(w_last < W_RATIO * peak, "W estimate {w_last} not clearly below its peak {peak}");
    assert!(
        t.bone_length_error_weighted < BONE_RATIO * u.bone_length_error_weighted,
        "length-weighted bone error {} not clearly below the untrained generator's {}",
        t.bone_length_error_weighted,
        u.bone_length_error_weighted
    );
    for ((trained, untrained), protocol) in
        trained_fid.iter().zip(&untrained_fid).zip(["short", "ensemble", "time"])
    {
        assert!(
            *trained < FID_RATIO * untrained,
            "{protocol} FID {trained:.2} is not clearly below the untrained generator's {untrained:.2}"
        );
    }
    Ok(())
}
