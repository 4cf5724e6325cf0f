//! csgn-train: the CSGN generator, critic and inverse network (paper sections 3 and 4, Tables 1 and
//! 4), WGAN-GP training as in section 6 with exact resume, generation of any length, probabilistic
//! prediction, completion and latent interpolation.
//!
//! - [`model`]: [`model::Generator`] (eq. 1, Table 1; the six variants of Table 4),
//!   [`model::Encoder`] as the critic (eq. 3) and as the inverse mapping `H`, and the presets
//!   `paper-ntu`, `paper-miku`, `narrow`, `small`, `tiny`.
//! - [`config`]: the TOML training configuration ([`config::TrainConfig`]), validated field by field.
//! - [`data`]: training clips in `[-1, 1]` (synthetic NTU-25 or a `.npy` file) and their normaliser.
//! - [`trainer`]: [`trainer::Trainer`], WGAN-GP with gradient penalty towards norm 0.1, `n_critic`
//!   critic steps, GP latents, the cycle-consistency loss of `H`, JSON-lines logs, atomic checkpoints
//!   and bitwise-exact resume.
//! - [`checkpoint`]: the checkpoint file format.
//! - [`parallel`]: data-parallel training over the ranks of a [`csgn_nn::Communicator`] (each rank a
//!   slice of every batch, gradients and batch-norm statistics summed over the ranks).
//! - [`run_folder`]: a run folder's files, logs, checkpoint pointer and pruning, and recovery from
//!   interrupted writes (CSGN and the baselines alike).
//! - [`labels`]: the action labels of a `.npy` training file from its label file, for conditional
//!   training.
//! - [`classifier_data`]: the evaluation classifier's training and held-out clips of a data spec.
//! - [`diagnostics`]: bone-length consistency, joint speed and range of samples against the data.
//! - [`script`]: scripts of actions (`wave:5s,squat:3s`) as label weights per latent step for a
//!   conditional model.
//! - [`generate`]: [`generate::Model`], a trained run for sampling (any length, windowed), prediction,
//!   completion (eqs. 4 and 5) and interpolation.
//!
//! ```
//! use csgn_train::config::TrainConfig;
//! use csgn_train::trainer::Trainer;
//!
//! // The example configuration (tiny preset, synthetic NTU-25 data), shortened for the doctest.
//! let mut config = TrainConfig::example();
//! config.data.source = csgn_train::data::DataSource::Synthetic { n_clips: 8, seed: 7, noise: false };
//! config.training.batch_size = 4;
//! config.training.n_critic = 1;
//! let mut trainer = Trainer::new(config, None, &[]).unwrap();
//! let log = trainer.train_step().unwrap();
//! assert_eq!(log.step, 1);
//! assert!(log.critic_loss.is_finite() && log.gradient_penalty >= 0.0);
//! ```

pub mod baselines;
pub mod checkpoint;
pub mod classifier_data;
pub mod config;
pub mod data;
pub mod diagnostics;
pub mod error;
pub mod generate;
pub mod labels;
mod mode_seeking;
pub mod model;
pub mod parallel;
mod penalty;
pub mod progress;
pub mod run_folder;
mod run_loop;
pub mod script;
pub mod staging;
pub mod trainer;

pub use error::{Result, TrainError};
