//! `cargo xtask learning-curve`: how fast each training recipe learns clean motion per CPU-second.
//!
//! Every recipe is a change to the default scale's CSGN configuration (Table 2's CSGN row). Each is
//! trained once with csgn-train's `Trainer` in its own run folder (named by the hash of its
//! configuration, resumable like every run of `reproduce`), and at every milestone step its generator
//! is checkpointed and evaluated exactly as `reproduce` evaluates a row: `N` sequences of `32 M`
//! frames (with the edge margin), FID and IS in the short, mean-ensemble and mean-time protocols with
//! the default scale's evaluation classifier, and the sample diagnostics against the held-out real
//! clips, plus the number of frozen sequences and the diagnostics of the first, middle and last 32
//! frames. The calibration rows of `reproduce` (held-out real long sequences, with jitter, at half
//! speed, frozen at their first frame, shuffled in time), scored with the same classifier and
//! protocol, say what a number means. The results go to `learning.json`, `LEARNING.md` and
//! `learning.svg` (FID short, bone error and speed against training CPU-seconds) in the output folder.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use csgn_metrics::{EvalConfig, Interval, Protocol, Report};
use csgn_train::config::TrainConfig;
use csgn_train::diagnostics::SampleDiagnostics;
use csgn_train::generate::Model;
use csgn_train::model::{CriticConditioning, OutputHead};
use csgn_train::run_folder::files;
use csgn_train::trainer::{StepLog, Trainer};
use csgn_viz::curves::{CurveOptions, Series, write_curves_svg};
use ndarray::{Array3, Array4, Axis, s, stack};
use serde::{Deserialize, Serialize};

use crate::calibration::{self, Calibration};
use crate::classifier::{self, Evaluator};
use crate::dataset;
use crate::options::{DatasetArg, Scale};
use crate::plan::{RunSpec, SNIPPET_LEN, ScaleSettings};
use crate::progress::Progress;
use crate::runs::{read_log, root_centred, score_samples, write_atomic};

/// A training recipe: a named change to the default scale's CSGN configuration as it was before this
/// study (`before_study`).
#[derive(Debug, Clone, Copy)]
pub struct Recipe {
    /// The name given to `--recipe`.
    pub name: &'static str,
    /// What it changes, for the report.
    pub description: &'static str,
    /// The change.
    pub apply: fn(&mut TrainConfig),
}

/// The default scale's recipe before this study (session 4, 2026-12-12), set field by field so that
/// every recipe starts from it whatever the default scale becomes.
fn before_study(config: &mut TrainConfig) {
    config.model.preset = Some("tiny".into());
    config.model.output = None;
    config.model.temporal_kernel = None;
    config.model.latent_channels = None;
    config.model.channels = None;
    config.model.critic_channels = None;
    set_clips(config, 512);
    config.data.seq_len = 32;
    let t = &mut config.training;
    t.batch_size = 16;
    t.n_critic = 5;
    t.lr = 1e-3;
    t.critic_lr = None;
    t.generator_ema = 0.99;
    t.edge_margin = 0;
    t.lr_halflife = None;
    t.pack = 1;
    t.critic_velocities = false;
    t.critic_minibatch_std = 0;
    t.mode_seeking = 0.0;
    t.mode_seeking_window = 1;
    t.generator_cycle_weight = 0.0;
    t.betas = (0.5, 0.999);
}

fn bones(config: &mut TrainConfig) {
    config.model.output = Some(OutputHead::Bones);
}

/// The recipes of the study, today's default first.
pub const RECIPES: [Recipe; 60] = [
    Recipe {
        name: "default",
        description: "the default scale before this study: tiny preset, 512 clips of 32 frames, Adam 1e-3 for \
                      G, D and H, 5 critic steps, moving average 0.99, coordinate head, no training margin",
        apply: |_| {},
    },
    Recipe {
        name: "margin",
        description: "G generates 2 latent steps (32 frames) beyond each end of every training clip and the \
                      critic sees the middle 32 frames, as sampling does",
        apply: margin,
    },
    Recipe {
        name: "bones",
        description: "the kinematic output head (positions from the data's bone lengths and G's bone directions)",
        apply: bones,
    },
    Recipe {
        name: "bones-margin",
        description: "the kinematic head and the training margin",
        apply: |c| {
            bones(c);
            margin(c);
        },
    },
    Recipe {
        name: "bones-margin-ttur",
        description: "the kinematic head, the training margin and two time scales (critic Adam 1e-3, G and H \
                      3e-4, 2 critic steps per G step)",
        apply: |c| {
            bones(c);
            margin(c);
            ttur(c);
        },
    },
    Recipe {
        name: "ttur",
        description: "two time scales: critic Adam 1e-3, G and H 3e-4, 2 critic steps per G step",
        apply: ttur,
    },
    Recipe {
        name: "data-4096",
        description: "8 times the training data: 4096 synthetic clips instead of 512",
        apply: |c| set_clips(c, 4096),
    },
    Recipe {
        name: "rest-bones",
        description: "the kinematic head around the data's rest pose: G's bone vectors are added to the data's \
                      mean bone directions and its last layer starts 10 times smaller",
        apply: |c| c.model.output = Some(OutputHead::RestBones),
    },
    Recipe {
        name: "rest-bones-data-4096",
        description: "the kinematic head around the data's rest pose on 4096 synthetic clips",
        apply: |c| {
            c.model.output = Some(OutputHead::RestBones);
            set_clips(c, 4096);
        },
    },
    Recipe {
        name: "bones-kernel-9",
        description: "the kinematic head with the paper's temporal kernel of 9 (Table 1) instead of 3",
        apply: |c| {
            bones(c);
            c.model.temporal_kernel = Some(9);
        },
    },
    Recipe {
        name: "bones-kernel-9-decay",
        description: "the kinematic head, the temporal kernel of 9 and learning rates that halve every 500 \
                      generator steps",
        apply: |c| {
            bones(c);
            c.model.temporal_kernel = Some(9);
            c.training.lr_halflife = Some(500);
        },
    },
    Recipe {
        name: "bones-margin-kernel-9",
        description: "the kinematic head, the training margin and the temporal kernel of 9",
        apply: |c| {
            bones(c);
            margin(c);
            c.model.temporal_kernel = Some(9);
        },
    },
    Recipe {
        name: "bones-data-4096",
        description: "the kinematic head on 8 times the training data: 4096 synthetic clips instead of 512",
        apply: |c| {
            bones(c);
            set_clips(c, 4096);
        },
    },
    Recipe {
        name: "bones-kernel-9-ema-999",
        description: "the kinematic head, the temporal kernel of 9 and a moving average of G's weights over \
                      about 1000 steps (decay 0.999) instead of 100",
        apply: |c| {
            kernel_9(c);
            c.training.generator_ema = 0.999;
        },
    },
    Recipe {
        name: "bones-kernel-9-wide",
        description: "the kinematic head, the temporal kernel of 9 and twice the tiny preset's widths in G \
                      (32 latent, 32, 32, 24, 16, 16) and in the critic and H (32, 32, 48, 64, 64)",
        apply: |c| {
            kernel_9(c);
            c.model.latent_channels = Some(32);
            c.model.channels = Some(vec![32, 32, 24, 16, 16]);
            c.model.critic_channels = Some(vec![32, 32, 48, 64, 64]);
        },
    },
    Recipe {
        name: "bones-kernel-9-wide-critic",
        description: "the kinematic head, the temporal kernel of 9 and twice the tiny preset's critic and H \
                      widths (32, 32, 48, 64, 64), G unchanged",
        apply: |c| {
            kernel_9(c);
            c.model.critic_channels = Some(vec![32, 32, 48, 64, 64]);
        },
    },
    Recipe {
        name: "bones-kernel-9-batch-32",
        description: "the kinematic head, the temporal kernel of 9 and batches of 32 clips instead of 16",
        apply: |c| {
            kernel_9(c);
            c.training.batch_size = 32;
        },
    },
    Recipe {
        name: "bones-kernel-9-pack-2",
        description: "the kinematic head, the temporal kernel of 9 and a critic that judges 2 clips at a \
                      time (PacGAN, Lin et al. 2018): 8 packs of 2 per batch of 16",
        apply: |c| {
            kernel_9(c);
            c.training.pack = 2;
        },
    },
    Recipe {
        name: "bones-kernel-9-pack-4",
        description: "the kinematic head, the temporal kernel of 9 and a critic that judges 4 clips at a \
                      time (PacGAN): 4 packs of 4 per batch of 16",
        apply: |c| {
            kernel_9(c);
            c.training.pack = 4;
        },
    },
    Recipe {
        name: "bones-kernel-9-velocities",
        description: "the kinematic head, the temporal kernel of 9 and a critic that also reads every joint's \
                      velocity (scaled to the positions' spread)",
        apply: |c| {
            kernel_9(c);
            c.training.critic_velocities = true;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0",
        description: "the kinematic head, the temporal kernel of 9 and Adam without momentum, betas (0, 0.9) \
                      as in the WGAN-GP paper (Gulrajani et al. 2017), instead of (0.5, 0.999)",
        apply: beta1_0,
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-64",
        description: "`bones-kernel-9-beta1-0` on clips of 64 frames (4 latent steps) in batches of 8, the \
                      same frames per batch: G learns from latent sequences that vary in time, not from the \
                      zero padding of 2 latent steps",
        apply: |c| {
            beta1_0(c);
            set_clip_frames(c, 64);
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128",
        description: "`bones-kernel-9-beta1-0` on clips of 128 frames (8 latent steps) in batches of 4, the \
                      same frames per batch",
        apply: |c| {
            beta1_0(c);
            set_clip_frames(c, 128);
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8",
        description: "`bones-kernel-9-beta1-0` on clips of 128 frames in batches of 8: twice the frames, and \
                      the CPU time, of a default step",
        apply: |c| {
            default_recipe(c);
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the training \
                      seed 2 instead of 1 (initial weights, latent draws, batch order; data and classifier \
                      unchanged): the spread of the chosen recipe's trajectory",
        apply: |c| {
            default_recipe(c);
            c.run.seed = 2;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the training \
                      seed 3: with seeds 1 and 2, the seed spread of the chosen recipe",
        apply: |c| {
            default_recipe(c);
            c.run.seed = 3;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-seed-4",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the training seed 4",
        apply: |c| {
            default_recipe(c);
            c.run.seed = 4;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-seed-5",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the training seed 5",
        apply: |c| {
            default_recipe(c);
            c.run.seed = 5;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-16",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, in batches of 16: \
                      twice the clips per critic step, and the CPU time, of a default step",
        apply: |c| {
            default_recipe(c);
            c.training.batch_size = 16;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-16-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-16` with the training seed 3, the seed whose \
                      default-recipe run dropped the most actions",
        apply: |c| {
            default_recipe(c);
            c.training.batch_size = 16;
            c.run.seed = 3;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-data-4096",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, on 8 times the \
                      training windows (4096 instead of 512), as the conditional table's fourth row",
        apply: |c| {
            default_recipe(c);
            set_clips(c, 4096);
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-1",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the mode-seeking \
                      term of weight 1 in G's loss (Mao et al., CVPR 2019): G is rewarded for keeping the clips \
                      of distant latents apart, against the dropped actions",
        apply: |c| mode_seeking(c, 1.0, 1, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-1-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-1` with the training seed 2",
        apply: |c| mode_seeking(c, 1.0, 1, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-1-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-1` with the training seed 3",
        apply: |c| mode_seeking(c, 1.0, 1, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-quarter-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the mode-seeking \
                      term of weight 0.25 and the training seed 3",
        apply: |c| mode_seeking(c, 0.25, 1, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-window-16",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the mode-seeking \
                      term of weight 1 on the clips' means over windows of 16 frames (one latent step), which \
                      jitter does not raise",
        apply: |c| mode_seeking(c, 1.0, 16, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-window-16-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-window-16` with the training seed 2",
        apply: |c| mode_seeking(c, 1.0, 16, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-window-16-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-mode-seeking-window-16` with the training seed 3",
        apply: |c| mode_seeking(c, 1.0, 16, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with the latent cycle loss \
                      `|H(G(z)) - z|` of weight 1 in G's loss too (VEEGAN's reconstructor, Srivastava et al. \
                      2017): G must keep its latents readable from its clips",
        apply: |c| generator_cycle(c, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1` with the training seed 2",
        apply: |c| generator_cycle(c, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1` with the training seed 3",
        apply: |c| generator_cycle(c, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1-seed-4",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1` with the training seed 4",
        apply: |c| generator_cycle(c, 4),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1-seed-5",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-generator-cycle-1` with the training seed 5",
        apply: |c| generator_cycle(c, 5),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-info-12",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with InfoGAN's categorical \
                      code of 12 categories learnt without labels (Chen et al. 2016): G is told a code drawn per clip, \
                      the critic's auxiliary head reads it back from G's clips, both with weight 1",
        apply: |c| info_code(c, 12, 1.0, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-info-12-generator-weight-0.1",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-info-12` with G's weight on the code 0.1 (AC-GAN's \
                      `ACGAN_SCALE_G` for WGAN-GP) instead of 1",
        apply: |c| info_code(c, 12, 0.1, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, on the small preset \
                      (64 latent channels, G's blocks 64-48-32-24-16 wide, the critic's 16-64) instead of the tiny \
                      one: the larger generator and critic, at several times the CPU per step",
        apply: |c| small(c, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small` with the training seed 2",
        apply: |c| small(c, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small` with the training seed 3",
        apply: |c| small(c, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-seed-4",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small` with the training seed 4",
        apply: |c| small(c, 4),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-4",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small-seed-4` on 8 times the training windows (4096 \
                      instead of 512): whether the small critic, wider than the tiny one, drops actions because it \
                      learns 512 clips by heart",
        apply: |c| small_data_4096(c, 4),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-4` with the training seed 2",
        apply: |c| small_data_4096(c, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-4` with the training seed 1",
        apply: |c| small_data_4096(c, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-small-data-4096-seed-4` with the training seed 3",
        apply: |c| small_data_4096(c, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-lr-5e-4",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8`, the default scale's recipe, with half its learning rate \
                      (Adam 5e-4 for G, D and H): slower players, against the swings between checkpoints",
        apply: |c| half_lr(c, 1),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-lr-5e-4-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-lr-5e-4` with the training seed 2",
        apply: |c| half_lr(c, 2),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-batch-8-lr-5e-4-seed-3",
        description: "`bones-kernel-9-beta1-0-len-128-batch-8-lr-5e-4` with the training seed 3",
        apply: |c| half_lr(c, 3),
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-seed-2",
        description: "`bones-kernel-9-beta1-0-len-128` with the training seed 2 instead of 1 (G's, D's and H's \
                      initial weights, the latent draws and the batch order; data and classifier unchanged): \
                      the spread of one recipe's trajectory",
        apply: |c| {
            beta1_0(c);
            set_clip_frames(c, 128);
            c.run.seed = 2;
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-64-margin",
        description: "`bones-kernel-9-beta1-0-len-64` with the training margin: G generates 2 latent steps \
                      beyond each end of every clip and the critic sees the middle 64 frames",
        apply: |c| {
            beta1_0(c);
            set_clip_frames(c, 64);
            margin(c);
        },
    },
    Recipe {
        name: "bones-kernel-9-beta1-0-len-128-mbstd-4",
        description: "`bones-kernel-9-beta1-0-len-128` with a critic that also reads the standard deviation of \
                      its features over each batch of 4 inputs (minibatch standard deviation, Karras et al. \
                      2018)",
        apply: |c| {
            beta1_0(c);
            set_clip_frames(c, 128);
            c.training.critic_minibatch_std = 4;
        },
    },
    Recipe {
        name: "bones-margin-small",
        description: "the kinematic head and the training margin on the small preset (403k parameters in G \
                      instead of 43k)",
        apply: |c| {
            bones(c);
            margin(c);
            c.model.preset = Some("small".into());
        },
    },
];

fn kernel_9(config: &mut TrainConfig) {
    bones(config);
    config.model.temporal_kernel = Some(9);
}

/// `bones-kernel-9-beta1-0-len-128-batch-8`, the recipe the default scale trains: its variants
/// change one thing after it.
fn default_recipe(config: &mut TrainConfig) {
    beta1_0(config);
    set_clip_frames(config, 128);
    config.training.batch_size = 8;
}

/// The default recipe with the mode-seeking term of weight `lambda` on windows of `window` frames,
/// and the training seed `seed`.
fn mode_seeking(config: &mut TrainConfig, lambda: f64, window: usize, seed: u64) {
    default_recipe(config);
    config.training.mode_seeking = lambda;
    config.training.mode_seeking_window = window;
    config.run.seed = seed;
}

/// The default recipe with the latent cycle of weight 1 in G's loss, and the training seed `seed`.
fn generator_cycle(config: &mut TrainConfig, seed: u64) {
    default_recipe(config);
    config.training.generator_cycle_weight = 1.0;
    config.run.seed = seed;
}

/// The default recipe with an InfoGAN code of `k` categories, G's weight on it `generator_weight`
/// (the critic's 1), and the training seed `seed`.
fn info_code(config: &mut TrainConfig, k: usize, generator_weight: f64, seed: u64) {
    default_recipe(config);
    config.model.classes = Some(k);
    config.model.critic_conditioning = Some(CriticConditioning::Info);
    config.training.aux_weight = Some(1.0);
    config.training.aux_generator_weight = Some(generator_weight);
    config.run.seed = seed;
}

/// The default recipe on the small preset, with the training seed `seed`.
fn small(config: &mut TrainConfig, seed: u64) {
    default_recipe(config);
    config.model.preset = Some("small".into());
    config.run.seed = seed;
}

/// The small preset's recipe on 4096 training windows instead of 512, with the training seed `seed`.
fn small_data_4096(config: &mut TrainConfig, seed: u64) {
    small(config, seed);
    set_clips(config, 4096);
}

/// The default recipe at half its learning rate (Adam 5e-4), with the training seed `seed`.
fn half_lr(config: &mut TrainConfig, seed: u64) {
    default_recipe(config);
    config.training.lr = 5e-4;
    config.run.seed = seed;
}

fn beta1_0(config: &mut TrainConfig) {
    kernel_9(config);
    config.training.betas = (0.0, 0.9);
}

/// Clips of `frames` frames in batches of `16 * 32 / frames` clips: the frames of a batch, and so the
/// CPU time of a step, stay those of the default scale.
fn set_clip_frames(config: &mut TrainConfig, frames: usize) {
    config.data.seq_len = frames;
    config.training.batch_size = (16 * 32 / frames).max(1);
}

fn ttur(config: &mut TrainConfig) {
    config.training.lr = 3e-4;
    config.training.critic_lr = Some(1e-3);
    config.training.n_critic = 2;
}

fn margin(config: &mut TrainConfig) {
    config.training.edge_margin = 2;
}

fn set_clips(config: &mut TrainConfig, n: usize) {
    if let csgn_train::data::DataSource::Synthetic { n_clips, .. } = &mut config.data.source {
        *n_clips = n;
    }
}

/// The recipe called `name`.
pub fn recipe(name: &str) -> Result<Recipe> {
    RECIPES.iter().copied().find(|r| r.name == name).with_context(|| {
        let names: Vec<&str> = RECIPES.iter().map(|r| r.name).collect();
        format!("--recipe: unknown recipe `{name}`; choose from {}", names.join(", "))
    })
}

/// What `cargo xtask learning-curve` is asked to do (`R`: the kind of recipe, unconditional or
/// [`crate::conditional_curve::ConditionalRecipe`]).
#[derive(Debug, Clone)]
pub struct StudyOptions<R = Recipe> {
    /// The recipes, in order.
    pub recipes: Vec<R>,
    /// Generator steps at which each recipe is evaluated (ascending).
    pub milestones: Vec<u64>,
    /// The output folder.
    pub out: PathBuf,
    /// The master seed (data, classifier, initialisation).
    pub seed: u64,
    /// Draw the progress display.
    pub progress: bool,
    /// Train missing milestones (`false`: report the milestones evaluated or checkpointed already).
    pub train: bool,
}

/// Diagnostics of one 32-frame part of the generated sequences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartDiagnostics {
    /// Length-weighted bone-length error.
    pub bone_error: f64,
    /// Joint speed against the data's.
    pub speed_ratio: f64,
}

/// One evaluated milestone of one recipe (or a reference row with `step = 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// The recipe (or the reference's name).
    pub recipe: String,
    /// Generator steps trained.
    pub step: u64,
    /// Real clips the critic has seen (`step n_critic batch`).
    pub critic_clips_seen: u64,
    /// CPU seconds of training up to `step` (every thread; from the run's log).
    pub train_cpu_s: f64,
    /// Wall-clock seconds of training up to `step`.
    pub train_wall_s: f64,
    /// FID and IS.
    pub report: Report,
    /// The 95 % bootstrap interval `[low, high]` of the FID of every protocol of `report`, in its
    /// order (the generated sequences resampled, the real statistics fixed).
    pub fid_interval: Vec<[f64; 2]>,
    /// Sample diagnostics of every generated sequence against the held-out real clips.
    pub diagnostics: SampleDiagnostics,
    /// Sequences whose joint speed is below a tenth of the data's.
    pub frozen_sequences: usize,
    /// The first, the middle and the last 32 frames.
    pub parts: [PartDiagnostics; 3],
    /// The share of snippets the evaluation classifier puts in each class (empty in points evaluated
    /// before it was recorded).
    #[serde(default)]
    pub class_shares: Vec<f64>,
    /// The bootstrap replicates of the FID of every protocol of `report`, in its order (empty in
    /// points evaluated before they were recorded).
    #[serde(default)]
    pub fid_replicates: Vec<Vec<f64>>,
}

impl Point {
    /// The FID of `protocol`.
    pub fn fid(&self, protocol: Protocol) -> f64 {
        self.report.score(protocol).map_or(f64::NAN, |s| s.fid)
    }

    /// The bootstrap replicates of the FID of `protocol`, where they were recorded.
    fn replicates(&self, protocol: Protocol) -> Option<&[f64]> {
        let index = self.report.scores.iter().position(|s| s.protocol == protocol)?;
        self.fid_replicates.get(index).map(Vec::as_slice).filter(|r| !r.is_empty())
    }

    /// The 95 % basic bootstrap interval of this point's FID of `protocol` minus `other`'s
    /// ([`csgn_metrics::difference_interval`]): below 0 means this point scores lower, beyond the
    /// resampling noise. `None` where either lacks the replicates.
    pub fn fid_difference(&self, other: &Point, protocol: Protocol) -> Option<Interval> {
        let (a, b) = (self.replicates(protocol)?, other.replicates(protocol)?);
        csgn_metrics::difference_interval(self.fid(protocol), a, other.fid(protocol), b, 0.95).ok()
    }
}

/// A sequence counts as frozen below this fraction of the data's joint speed (as `reproduce`).
const FROZEN_SPEED_RATIO: f64 = 0.1;

/// The frozen sequences of `samples` and the diagnostics of their first, middle and last 32 frames
/// (the diagnostics of all frames come with the scores, `runs::score_samples`).
fn frozen_and_parts(samples: &Array4<f32>, evaluator: &Evaluator) -> (usize, [PartDiagnostics; 3]) {
    let centred = root_centred(samples.clone());
    let frozen = centred
        .outer_iter()
        .filter(|seq| {
            let one = seq.insert_axis(Axis(0));
            let d = SampleDiagnostics::of(one, &evaluator.bones, &evaluator.reference);
            d.speed_ratio < FROZEN_SPEED_RATIO
        })
        .count();
    let t = centred.shape()[2];
    let part = |start: usize| {
        let slice = root_centred(centred.slice(s![.., .., start..start + SNIPPET_LEN, ..]).to_owned());
        let d = SampleDiagnostics::of(slice.view(), &evaluator.bones, &evaluator.reference);
        PartDiagnostics { bone_error: d.bone_length_error_weighted, speed_ratio: d.speed_ratio }
    };
    let middle = (t / 2).saturating_sub(SNIPPET_LEN / 2);
    (frozen, [part(0), part(middle), part(t - SNIPPET_LEN)])
}

fn point_of(
    recipe: &str,
    step: u64,
    samples: &Array4<f32>,
    evaluator: &Evaluator,
    budget: (u64, f64, f64),
    seed: u64,
) -> Result<Point> {
    let scored = score_samples(samples.clone(), evaluator, &EvalConfig::default(), seed)?;
    let (fid_interval, fid_replicates) = scored
        .report
        .scores
        .iter()
        .map(|score| {
            scored
                .bootstrap
                .of(score.protocol)
                .map_or(([f64::NAN; 2], Vec::new()), |b| ([b.fid.low, b.fid.high], b.fid_replicates.clone()))
        })
        .unzip();
    let (frozen_sequences, parts) = frozen_and_parts(samples, evaluator);
    Ok(Point {
        recipe: recipe.to_string(),
        step,
        critic_clips_seen: budget.0,
        train_cpu_s: budget.1,
        train_wall_s: budget.2,
        report: scored.report,
        fid_interval,
        diagnostics: scored.diagnostics,
        frozen_sequences,
        parts,
        class_shares: scored.class_shares,
        fid_replicates,
    })
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Option<T> {
    serde_json::from_str(&fs::read_to_string(path).ok()?).ok()
}

/// The training cost up to `step` from the run's log: (critic clips seen, CPU seconds, wall seconds).
/// Steps logged without a CPU time count their wall time.
pub(crate) fn budget_at(logs: &[StepLog], step: u64, config: &TrainConfig) -> (u64, f64, f64) {
    let upto = logs.iter().filter(|l| l.step <= step);
    let (cpu, wall) =
        upto.fold((0.0, 0.0), |(c, w), l| (c + l.cpu_time_s.unwrap_or(l.step_time_s), w + l.step_time_s));
    let t = &config.training;
    (step * (t.n_critic * t.batch_size) as u64, cpu, wall)
}

/// The step target of every recipe's run: milestones stop training before it, so that the run (and
/// its folder, named by the hash of the configuration) does not depend on the milestones asked for and
/// a longer study resumes a shorter one.
pub const STUDY_STEPS: u64 = 10_000;

/// The configuration a recipe trains: the default scale's CSGN configuration as before the study,
/// changed by the recipe, checkpointed every 100 steps, with [`STUDY_STEPS`] steps.
pub fn recipe_config(
    recipe: &Recipe,
    settings: &ScaleSettings,
    data: &dataset::PreparedData,
    seed: u64,
) -> TrainConfig {
    let mut config = crate::base_config(settings, data, seed);
    before_study(&mut config);
    (recipe.apply)(&mut config);
    config.training.checkpoint_every = 100;
    config.training.steps = STUDY_STEPS;
    config
}

/// Snippets per generated sequence in the study's evaluations (M; 256 frames per sequence).
pub const STUDY_SNIPPETS: usize = 8;

/// The default scale's settings with the study's protocol ([`STUDY_SNIPPETS`]) on single-action
/// clips: the study was measured with them, and FID short and the diagnostics it is judged on do not
/// depend on M beyond the frames the diagnostics average over.
pub fn study_settings() -> ScaleSettings {
    ScaleSettings {
        n_snippets: STUDY_SNIPPETS,
        long_choreographies: false,
        ..ScaleSettings::of(Scale::Default)
    }
}

/// Runs the study.
pub fn learning_curve(options: &StudyOptions) -> Result<Vec<Point>> {
    if options.milestones.is_empty() || options.milestones.windows(2).any(|w| w[0] >= w[1]) {
        bail!("--milestones: give ascending step counts, e.g. 200,500,1000,2000");
    }
    let progress = Progress::new(0.0, options.progress, false);
    let settings = study_settings();
    let out = &options.out;
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let data = dataset::prepare(&DatasetArg::Synthetic, &settings, options.seed, &out.join("data"))?;
    let spec = classifier::spec(&data, &settings, options.seed)?;
    let evaluator = classifier::prepare(&data, &spec, out, 30.0, &progress)?;
    let n_frames = settings.n_frames();
    let mut points = Vec::new();

    // The calibration rows of `reproduce` as reference points: the same real sequences, classifier,
    // protocols, N and M.
    let reference_path = out.join(format!("references-v2-{}.json", evaluator.info.fingerprint));
    let references: Vec<Point> = match read_json(&reference_path) {
        Some(r) => r,
        None => {
            let (real, _) = calibration::real_sequences(&data, &settings).map_err(anyhow::Error::msg)?;
            let seed = options.seed.wrapping_add(calibration::PERTURBATION_SEED_OFFSET);
            let mut refs = Vec::new();
            for (i, kind) in Calibration::ALL.into_iter().enumerate() {
                let row_seed = seed.wrapping_add(i as u64);
                let spoiled = kind.apply(&real, row_seed);
                refs.push(point_of(kind.label(), 0, &spoiled, &evaluator, (0, 0.0, 0.0), row_seed)?);
            }
            write_atomic(&reference_path, &serde_json::to_string_pretty(&refs)?)?;
            refs
        }
    };
    points.extend(references);

    let last = *options.milestones.last().expect("checked non-empty");
    for recipe in &options.recipes {
        let config = recipe_config(recipe, &settings, &data, options.seed);
        anyhow::ensure!(
            last <= STUDY_STEPS,
            "--milestones: the study trains at most {STUDY_STEPS} steps per recipe, got {last}"
        );
        let spec = RunSpec::csgn(&format!("study-{}", recipe.name), config, &out.join("runs"));
        let config = crate::runs::csgn_config(&spec).expect("a CSGN run").clone();
        let dir = config.run_dir();
        let milestone_dir = dir.join("milestones");
        let mut trainer: Option<Trainer> = None;
        for &milestone in &options.milestones {
            let point_path =
                milestone_dir.join(format!("point-v2-{milestone:08}-{}.json", evaluator.info.fingerprint));
            if let Some(point) = read_json::<Point>(&point_path) {
                points.push(point);
                continue;
            }
            let checkpoint = milestone_dir.join(format!("step-{milestone:08}.npz"));
            let target = Milestone { step: milestone, checkpoint: &checkpoint };
            if !reach_milestone(
                recipe.name,
                &config,
                target,
                &mut trainer,
                &progress,
                options.progress,
                options.train,
            )? {
                continue;
            }
            let model = Model::load(&dir, Some(&checkpoint))?;
            let sample_seed = options.seed + 500;
            let sequences: Vec<Array3<f32>> = (0..settings.n_sequences as u64)
                .map(|i| model.sample_one(sample_seed, i, n_frames))
                .collect::<std::result::Result<_, _>>()?;
            let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
            let samples = stack(Axis(0), &views)?;
            let logs = read_log(&dir)?;
            let budget = budget_at(&logs, milestone, &config);
            let point = point_of(recipe.name, milestone, &samples, &evaluator, budget, sample_seed)?;
            write_atomic(&point_path, &serde_json::to_string_pretty(&point)?)?;
            progress.println(&format!(
                "[learning-curve] {} step {milestone}: FID {:.2} / {:.2} / {:.2}, bone error {:.3}, bone std {:.3}, speed {:.2}",
                recipe.name,
                point.fid(Protocol::Short),
                point.fid(Protocol::Ensemble),
                point.fid(Protocol::Time),
                point.diagnostics.bone_length_error_weighted,
                point.diagnostics.bone_rel_std_mean,
                point.diagnostics.speed_ratio
            ));
            points.push(point);
        }
    }
    write_atomic(&out.join("learning.json"), &serde_json::to_string_pretty(&points)?)?;
    write_atomic(&out.join("LEARNING.md"), &markdown(&points, options))?;
    write_curves(&points, options, &out.join("learning.svg"))?;
    Ok(points)
}

/// A milestone of a recipe's run: the step and the checkpoint saved there.
#[derive(Debug, Clone, Copy)]
pub struct Milestone<'a> {
    /// Generator steps.
    pub step: u64,
    /// Where its checkpoint is saved.
    pub checkpoint: &'a Path,
}

/// Whether the checkpoint of `milestone` is there: saved before, or (with `train`) trained now.
/// Training takes the run of `config` (recipe `name`) up to the milestone and saves its checkpoint:
/// it continues `trainer` (the previous milestone's), else resumes the run folder's newest
/// checkpoint, else starts the run afresh; `trainer` keeps the trainer for the next milestone.
pub fn reach_milestone(
    name: &str,
    config: &TrainConfig,
    milestone: Milestone<'_>,
    trainer: &mut Option<Trainer>,
    progress: &Progress,
    draw: bool,
    train: bool,
) -> Result<bool> {
    if milestone.checkpoint.exists() {
        return Ok(true);
    }
    if !train {
        return Ok(false);
    }
    let dir = config.run_dir();
    let mut t = match trainer.take() {
        Some(t) => t,
        None if dir.join(files::CONFIG).exists() && dir.join(files::LATEST).exists() => {
            Trainer::resume(&dir).with_context(|| format!("cannot resume {}", dir.display()))?
        }
        None => {
            if dir.exists() {
                fs::remove_dir_all(&dir)?;
            }
            Trainer::new(config.clone(), Some(dir.clone()), &[])?
        }
    };
    let step = milestone.step;
    anyhow::ensure!(
        t.step() <= step,
        "{} is at step {} beyond milestone {step} without its checkpoint; remove the folder",
        dir.display(),
        t.step()
    );
    progress.println(&format!("[learning-curve] {name}: training steps {}..{step}", t.step()));
    let started = Instant::now();
    t.run_until(step, draw)?;
    if let Some(parent) = milestone.checkpoint.parent() {
        fs::create_dir_all(parent)?;
    }
    t.save_checkpoint_to(milestone.checkpoint)?;
    progress.println(&format!(
        "[learning-curve] {name}: step {step} after {:.0} s",
        started.elapsed().as_secs_f64()
    ));
    *trainer = Some(t);
    Ok(true)
}

/// One number of a point, drawn as a curve.
type Metric = fn(&Point) -> f64;

/// Three panels against training CPU-seconds, one curve per recipe: FID short, the length-weighted
/// bone error and the joint speed against the data's.
fn write_curves(points: &[Point], options: &StudyOptions, path: &Path) -> Result<()> {
    let metrics: [(&str, Metric); 3] = [
        ("FID short", |p| p.fid(Protocol::Short)),
        ("bone error", |p| p.diagnostics.bone_length_error_weighted),
        ("speed / data", |p| p.diagnostics.speed_ratio),
    ];
    let mut series = Vec::new();
    let mut groups = Vec::new();
    for (metric, value) in metrics {
        let mut group = Vec::new();
        for recipe in &options.recipes {
            let name = format!("{metric}: {}", recipe.name);
            let mut curve: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.recipe == recipe.name)
                .map(|p| (p.train_cpu_s, value(p)))
                .collect();
            curve.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !curve.is_empty() {
                series.push(Series { name: name.clone(), points: curve });
                group.push(name);
            }
        }
        groups.push(group);
    }
    if series.is_empty() {
        return Ok(());
    }
    let options = CurveOptions {
        title: "learning curves (default scale, synthetic data)".into(),
        groups,
        columns: 3,
        panel_width: 420,
        panel_height: 300,
        x_label: "training CPU-seconds".into(),
    };
    write_curves_svg(path, &series, &options)?;
    Ok(())
}

/// The study as Markdown: the reference rows, then one row per recipe and milestone.
pub fn markdown(points: &[Point], options: &StudyOptions) -> String {
    let mut md = String::from("# Learning curves (`cargo xtask learning-curve`)\n\n");
    let _ = writeln!(
        md,
        "Default scale, synthetic data, seed {}. FID and IS with the default scale's evaluation classifier on \
         N sequences of 32 M frames; diagnostics against the held-out real clips (bone error: length-weighted; \
         bone std: relative std of bone lengths over time, mean over bones; speed: joint speed over the \
         data's). CPU: training CPU-seconds, every thread. Edges: speed ratio of the first / middle / last \
         32 frames. Classes: how many of the classifier's actions get at least half of a fair share of the \
         snippets, and the largest share (real data: all, near 1 / K). Minus frozen / minus shuffled: FID \
         Short minus that of the real sequences frozen at their first frame / shuffled in time, with the \
         95 % basic bootstrap interval of the difference; an interval below 0 means the row scores lower \
         beyond the resampling noise.\n",
        options.seed
    );
    for recipe in &options.recipes {
        let _ = writeln!(md, "- `{}`: {}", recipe.name, recipe.description);
    }
    md.push_str(
        "\n| recipe | step | CPU s | FID Short (95 % CI) | minus frozen | minus shuffled | FID Ens. | FID Time | IS Short | bone error | bone std | speed | frozen | edges (speed) | classes (largest share) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|\n",
    );
    let by_label = |kind: Calibration| points.iter().find(|p| p.step == 0 && p.recipe == kind.label());
    let against = |p: &Point, kind: Calibration| match by_label(kind) {
        Some(r) if r.recipe != p.recipe => {
            p.fid_difference(r, Protocol::Short).map_or("-".to_string(), |i| {
                let d = p.fid(Protocol::Short) - r.fid(Protocol::Short);
                format!("{d:+.2} [{:+.2}, {:+.2}] {}", i.low, i.high, calibration::separation(&i))
            })
        }
        _ => "-".to_string(),
    };
    for p in points {
        let is = p.report.score(Protocol::Short).map_or(f64::NAN, |s| s.inception);
        let classes = if p.class_shares.is_empty() {
            "-".to_string()
        } else {
            let largest = p.class_shares.iter().copied().fold(0.0, f64::max);
            format!(
                "{} of {} ({largest:.2})",
                csgn_metrics::classes_covered(&p.class_shares),
                p.class_shares.len()
            )
        };
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} | {:.2} ({:.2}-{:.2}) | {} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.2} | {} | {:.2} / {:.2} / {:.2} | {} |",
            p.recipe,
            p.step,
            p.train_cpu_s,
            p.fid(Protocol::Short),
            p.fid_interval.first().map_or(f64::NAN, |i| i[0]),
            p.fid_interval.first().map_or(f64::NAN, |i| i[1]),
            against(p, Calibration::Frozen),
            against(p, Calibration::Shuffled),
            p.fid(Protocol::Ensemble),
            p.fid(Protocol::Time),
            is,
            p.diagnostics.bone_length_error_weighted,
            p.diagnostics.bone_rel_std_mean,
            p.diagnostics.speed_ratio,
            p.frozen_sequences,
            p.parts[0].speed_ratio,
            p.parts[1].speed_ratio,
            p.parts[2].speed_ratio,
            classes,
        );
    }
    md
}

#[cfg(test)]
mod tests {
    #[test]
    fn recipes_have_unique_names_and_unknown_ones_are_refused() {
        let mut names: Vec<&str> = super::RECIPES.iter().map(|r| r.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), super::RECIPES.len());
        assert!(super::recipe("bones").is_ok());
        let error = super::recipe("nope").unwrap_err().to_string();
        assert!(error.contains("unknown recipe `nope`") && error.contains("bones"), "{error}");
    }
}
