//! Data-parallel training: K ranks (MPI processes, or threads in tests) each hold the whole model and
//! a consecutive slice of every batch.
//!
//! Every rank draws exactly what a one-rank run draws (the whole batch's real-clip indices, latents
//! and interpolation weights, from the same seeded stream) and keeps its slice: rank `r` of `K` the
//! rows `r B / K .. (r + 1) B / K`, whole packs of `training.pack` clips. Each rank's losses are means
//! over its slice, so the gradient of the whole batch's loss is the mean of the ranks' gradients:
//! [`DataParallel::mean_gradients`] sums them in rank order (one gather per update) and divides by
//! K, the same on every rank, and Adam then takes the same step everywhere. The generator's batch
//! norm is synchronised over the ranks (csgn-nn's `batch_norm_synced`), so its statistics, input
//! gradients and running statistics are the whole batch's. The run is therefore a function of the
//! configuration and K: a K-rank run equals the one-rank run up to the order in which the ranks'
//! gradient sums are added (and, for K not a power of two, the rounding of the division by K).
//!
//! Rank 0 alone writes the run folder (logs, diagnostics, checkpoints); the state it checkpoints is
//! the same on every rank and holds nothing rank-specific, so a run checkpointed under K ranks
//! resumes under any K' that divides its batch.

use std::ops::Range;

use csgn_nn::{Collective, Communicator, Tensor};
use ndarray::{Array2, s};

use crate::config::TrainConfig;
use crate::error::{Result, TrainError};

/// The ranks of a data-parallel run as a trainer uses them (more than one rank).
#[derive(Debug, Clone)]
pub struct DataParallel {
    comm: Communicator,
}

impl DataParallel {
    /// The data-parallel view of `comm`; `None` for a group of one rank, which trains as one
    /// process does (bitwise the same run).
    pub fn new(comm: Communicator) -> Option<DataParallel> {
        comm.is_parallel().then_some(DataParallel { comm })
    }

    /// The communicator.
    pub fn communicator(&self) -> &Communicator {
        &self.comm
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.comm.rank()
    }

    /// The number of ranks.
    pub fn size(&self) -> usize {
        self.comm.size()
    }

    /// Whether this rank writes the run folder (rank 0).
    pub fn is_writer(&self) -> bool {
        self.rank() == 0
    }

    /// Checks that `config` can be split over the ranks: whole packs per rank and no statistic
    /// across the critic's batch.
    pub fn check_config(&self, config: &TrainConfig) -> Result<()> {
        let (k, t) = (self.size(), &config.training);
        if !t.batch_size.is_multiple_of(k * t.pack) {
            return Err(TrainError::config(
                "training.batch_size",
                format!(
                    "{} clips cannot be split over {k} ranks in whole packs of {} (training.pack): the batch \
                     must be a multiple of {}",
                    t.batch_size,
                    t.pack,
                    k * t.pack
                ),
            ));
        }
        if t.critic_minibatch_std > 0 {
            return Err(TrainError::config(
                "training.critic_minibatch_std",
                "the critic's minibatch standard deviation mixes clips across the whole batch, which a \
                 data-parallel run splits over ranks; set it to 0 (the paper's critic) or train on one rank",
            ));
        }
        if t.mode_seeking > 0.0 {
            return Err(TrainError::config(
                "training.mode_seeking",
                "the mode-seeking term pairs clips across the whole batch, which a data-parallel run \
                 splits over ranks; set it to 0 (the paper's loss) or train on one rank",
            ));
        }
        Ok(())
    }

    /// The rows of a batch of `batch` samples that this rank holds.
    pub fn rows(&self, batch: usize) -> Range<usize> {
        let per = batch / self.size();
        self.rank() * per..(self.rank() + 1) * per
    }

    /// This rank's rows of a batch tensor (axis 0).
    pub fn slice(&self, batch: &Tensor<f32>) -> Tensor<f32> {
        let rows = self.rows(batch.shape()[0]);
        Tensor::from_array(batch.to_array().slice_axis(ndarray::Axis(0), rows.into()).to_owned())
    }

    /// This rank's rows of per-sample latent-step labels `(B, T0)`.
    pub fn slice_steps(&self, steps: Option<Array2<usize>>) -> Option<Array2<usize>> {
        steps.map(|steps| {
            let rows = self.rows(steps.nrows());
            steps.slice(s![rows, ..]).to_owned()
        })
    }

    /// The mean over the ranks of each rank's gradients (all of one update in one gather), the same
    /// on every rank.
    pub fn mean_gradients(&self, grads: Vec<Tensor<f32>>) -> Vec<Tensor<f32>> {
        let mut flat: Vec<f32> = Vec::with_capacity(grads.iter().map(Tensor::len).sum());
        for g in &grads {
            flat.extend(g.to_vec());
        }
        self.comm.sum_f32(&mut flat);
        let inv = 1.0 / self.size() as f32;
        let mut offset = 0;
        grads
            .iter()
            .map(|g| {
                let values: Vec<f32> = flat[offset..offset + g.len()].iter().map(|&v| v * inv).collect();
                offset += g.len();
                Tensor::from_array(
                    ndarray::ArrayD::from_shape_vec(g.shape(), values).expect("the gradient's own shape"),
                )
            })
            .collect()
    }

    /// Replaces each of `values` by its mean over the ranks (loss values for the log).
    pub fn mean_values(&self, values: &mut [f64]) {
        self.comm.sum_f64(values);
        let k = self.size() as f64;
        for v in values {
            *v /= k;
        }
    }

    /// `result` on this rank if every rank succeeded; otherwise this rank's error, or, on a rank that
    /// succeeded, an error naming the ranks that failed. Every rank calls it at the same point, so
    /// that one rank's failure stops all of them instead of leaving them waiting.
    pub fn agree<T>(&self, result: Result<T>) -> Result<T> {
        agree(self.comm.as_ref(), result)
    }

    /// Checks that every rank stands at the same step (after a resume).
    pub fn check_same_step(&self, step: u64) -> Result<()> {
        let steps = self.comm.all_gather_f64(&[step as f64]);
        if steps.iter().all(|&s| s == step as f64) {
            return Ok(());
        }
        let list: Vec<String> = steps.iter().map(|s| format!("{s}")).collect();
        Err(TrainError::Ranks {
            message: format!(
                "the ranks loaded checkpoints of different steps ({}, by rank); was the run folder changed \
                 while they started?",
                list.join(", ")
            ),
        })
    }
}

/// `result` on this rank if every rank of `comm` succeeded; otherwise this rank's error, or, on a
/// rank that succeeded, an error naming the ranks that failed. Every rank calls it at the same point
/// ([`DataParallel::agree`]; split sampling before each gather). One rank agrees with itself.
pub fn agree<T>(comm: &dyn Collective, result: Result<T>) -> Result<T> {
    let failed = comm.failed_ranks(result.is_err());
    match result {
        Err(e) => Err(e),
        Ok(_) if !failed.is_empty() => Err(TrainError::Ranks {
            message: format!(
                "rank(s) {} of {} failed (their error is on their standard error); rank {} stops too",
                failed.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "),
                comm.size(),
                comm.rank()
            ),
        }),
        Ok(value) => Ok(value),
    }
}
