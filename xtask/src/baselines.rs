//! Table 2's baselines (ERD, acLSTM, HP-GAN, Two-Stage), trained by `csgn_train::baselines`.
//!
//! Seeds: every baseline continues 10 real frames (`BaselineModel::seed_clips`: the first frames of
//! random clips of the generator's training data); the seed frames are not part of the scored
//! sequences. Two-Stage generates one clip of its fixed length, so only its Short column is scored,
//! as in the paper.

use anyhow::{Context, Result};
use csgn_train::baselines::BaselineKind;

/// The baseline of a Table 2 row label.
pub fn kind_of(name: &str) -> Result<BaselineKind> {
    BaselineKind::ALL
        .into_iter()
        .find(|k| k.paper_name() == name)
        .with_context(|| format!("csgn-train has no baseline named {name}"))
}
