//! Collective operations across the processes ("ranks") of a data-parallel run.
//!
//! A data-parallel run holds the whole model on every rank and splits each batch across the ranks;
//! the ranks then agree on sums: of the parameter gradients (in the trainers) and of batch norm's
//! per-channel statistics and input-gradient sums (in [`crate::nn::BatchNorm`], which carries an
//! optional [`Communicator`]). [`Collective`] is what they need: every rank's buffer of the same
//! length, gathered in rank order. The sums built on it ([`Collective::sum_f64`],
//! [`Collective::sum_f32`], [`all_sum`]) add the ranks' values in rank order in `f64`, so that they
//! are the same on every rank and the same from run to run, whatever the transport. Work that is
//! split rather than summed (sampling and evaluation over ranks) takes a [`balanced_block`] of the
//! items on each rank and gathers the blocks with [`Collective::all_gather_varied_f32`]; every rank
//! reports its failure through [`Collective::failed_ranks`] before a gather.
//!
//! Two implementations live here: [`SingleProcess`] (one rank; the sums return their input) and
//! [`ThreadGroup`] (K ranks as K threads of one process, for tests). The MPI implementation lives in
//! the binary that links MPI (`csgn-cli`, feature `mpi`). A communicator is always passed explicitly:
//! there is no process-wide one.

use std::fmt;
use std::ops::Range;
use std::sync::{Arc, Barrier, Mutex};

use crate::tensor::Float;

/// A group of ranks that gather buffers in rank order.
///
/// Every rank calls the same operations in the same order with buffers of the same length; an
/// implementation may block until all ranks have called.
pub trait Collective: Send + Sync + fmt::Debug {
    /// This rank, `0..size()`.
    fn rank(&self) -> usize;

    /// The number of ranks.
    fn size(&self) -> usize;

    /// Every rank's `local`, concatenated in rank order (`size() * local.len()` values).
    fn all_gather_f32(&self, local: &[f32]) -> Vec<f32>;

    /// Every rank's `local`, concatenated in rank order (`size() * local.len()` values).
    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64>;

    /// Returns once every rank has called it.
    fn barrier(&self);

    /// Replaces `values` by their sum over the ranks, added in rank order in `f64`
    /// (`((v_0 + v_1) + v_2) + ...`), the same on every rank.
    fn sum_f64(&self, values: &mut [f64]) {
        if self.size() == 1 {
            return;
        }
        let all = self.all_gather_f64(values);
        sum_gathered(&all, values.len(), values, |v| v, |s| s);
    }

    /// Replaces `values` by their sum over the ranks, added in rank order in `f64` and rounded once
    /// to `f32`, the same on every rank. The buffers travel as `f32`.
    fn sum_f32(&self, values: &mut [f32]) {
        if self.size() == 1 {
            return;
        }
        let all = self.all_gather_f32(values);
        sum_gathered(&all, values.len(), values, f64::from, |s| s as f32);
    }

    /// Whether the group has more than one rank (a run whose batches are split).
    fn is_parallel(&self) -> bool {
        self.size() > 1
    }

    /// Every rank's `local`, of any length, in rank order (one buffer per rank). Built on the
    /// equal-length gathers: the lengths first, then every buffer padded to the longest.
    fn all_gather_varied_f32(&self, local: &[f32]) -> Vec<Vec<f32>> {
        if self.size() == 1 {
            return vec![local.to_vec()];
        }
        // Lengths travel as f64, exact up to 2^53.
        let lengths: Vec<usize> =
            self.all_gather_f64(&[local.len() as f64]).into_iter().map(|n| n as usize).collect();
        let longest = lengths.iter().copied().max().unwrap_or(0);
        let mut padded = local.to_vec();
        padded.resize(longest, 0.0);
        let all = self.all_gather_f32(&padded);
        lengths.iter().enumerate().map(|(r, &n)| all[r * longest..r * longest + n].to_vec()).collect()
    }

    /// The ranks whose `failed` is true, in order, the same list on every rank: what each rank
    /// calls at the same point so that one rank's failure stops all of them instead of leaving the
    /// others waiting in the next gather.
    fn failed_ranks(&self, failed: bool) -> Vec<usize> {
        if self.size() == 1 {
            return if failed { vec![0] } else { Vec::new() };
        }
        let flags = self.all_gather_f64(&[f64::from(u8::from(failed))]);
        flags.iter().enumerate().filter(|(_, f)| **f > 0.0).map(|(r, _)| r).collect()
    }
}

/// The contiguous block of `0..n` that `rank` of `size` ranks takes: `rank n / size .. (rank + 1) n
/// / size`, so that the blocks are in rank order, cover `0..n` and differ in length by at most one.
///
/// Panics if `rank` is not below `size`.
pub fn balanced_block(n: usize, size: usize, rank: usize) -> Range<usize> {
    assert!(rank < size, "balanced_block: rank {rank} of {size} ranks");
    rank * n / size..(rank + 1) * n / size
}

/// A shared handle on a [`Collective`], as layers and trainers hold it.
pub type Communicator = Arc<dyn Collective>;

/// `out[i] = sum_r all[r * n + i]`, ranks in order, in `f64`.
fn sum_gathered<V: Copy>(
    all: &[V],
    n: usize,
    out: &mut [V],
    widen: impl Fn(V) -> f64,
    narrow: impl Fn(f64) -> V,
) {
    for (i, value) in out.iter_mut().enumerate() {
        let mut total = widen(all[i]);
        for chunk in all.chunks_exact(n.max(1)).skip(1) {
            total += widen(chunk[i]);
        }
        *value = narrow(total);
    }
}

/// Replaces `values` by their sum over the ranks of `comm` (rank order, `f64`), for either float type.
pub fn all_sum<T: Float>(comm: &dyn Collective, values: &mut [T]) {
    if comm.size() == 1 {
        return;
    }
    let mut wide: Vec<f64> = values.iter().map(|v| v.as_f64()).collect();
    comm.sum_f64(&mut wide);
    for (v, w) in values.iter_mut().zip(wide) {
        *v = T::from_f64(w);
    }
}

/// The one-rank group: gathers return their input, sums change nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct SingleProcess;

impl Collective for SingleProcess {
    fn rank(&self) -> usize {
        0
    }

    fn size(&self) -> usize {
        1
    }

    fn all_gather_f32(&self, local: &[f32]) -> Vec<f32> {
        local.to_vec()
    }

    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        local.to_vec()
    }

    fn barrier(&self) {}
}

/// The state the threads of a [`ThreadGroup`] share: one slot per rank and a barrier.
#[derive(Debug)]
struct Shared {
    slots: Mutex<Vec<Vec<f64>>>,
    barrier: Barrier,
}

/// K ranks as K threads of one process: [`ThreadGroup::ranks`] gives one [`Communicator`] per rank, to
/// be moved into its thread. Gathers go through shared memory behind two barrier waits. Meant for
/// tests of data-parallel code without MPI; every rank must run in its own thread.
#[derive(Debug)]
pub struct ThreadGroup {
    rank: usize,
    size: usize,
    shared: Arc<Shared>,
}

impl ThreadGroup {
    /// The communicators of a group of `size` ranks, rank 0's first.
    ///
    /// Panics if `size` is 0.
    pub fn ranks(size: usize) -> Vec<Communicator> {
        assert!(size > 0, "ThreadGroup: a group needs at least one rank");
        let shared =
            Arc::new(Shared { slots: Mutex::new(vec![Vec::new(); size]), barrier: Barrier::new(size) });
        (0..size)
            .map(|rank| Arc::new(ThreadGroup { rank, size, shared: Arc::clone(&shared) }) as Communicator)
            .collect()
    }

    /// Every rank's `local` (as `f64`, which holds every `f32` exactly) in rank order.
    fn gather(&self, local: Vec<f64>) -> Vec<f64> {
        let n = local.len();
        self.shared.slots.lock().expect("a rank panicked during a gather")[self.rank] = local;
        self.shared.barrier.wait();
        let all: Vec<f64> = {
            let slots = self.shared.slots.lock().expect("a rank panicked during a gather");
            assert!(
                slots.iter().all(|s| s.len() == n),
                "ThreadGroup: the ranks gathered buffers of different lengths"
            );
            slots.concat()
        };
        // No rank writes its next buffer before every rank has read this one.
        self.shared.barrier.wait();
        all
    }
}

impl Collective for ThreadGroup {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_gather_f32(&self, local: &[f32]) -> Vec<f32> {
        self.gather(local.iter().map(|&v| f64::from(v)).collect()).into_iter().map(|v| v as f32).collect()
    }

    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        self.gather(local.to_vec())
    }

    fn barrier(&self) {
        self.shared.barrier.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_group_sums_in_rank_order_and_agrees_on_every_rank() {
        let comms = ThreadGroup::ranks(3);
        let results: Vec<(Vec<f64>, Vec<f32>, Vec<f64>)> = std::thread::scope(|s| {
            let handles: Vec<_> = comms
                .iter()
                .map(|comm| {
                    s.spawn(move || {
                        let r = comm.rank() as f64;
                        let big = [1e16, 1.0, -1e16][comm.rank()];
                        let mut wide = vec![r, big, 0.5];
                        comm.sum_f64(&mut wide);
                        let mut narrow = vec![r as f32 + 0.25, -(r as f32)];
                        comm.sum_f32(&mut narrow);
                        let gathered = comm.all_gather_f64(&[r * 10.0]);
                        comm.barrier();
                        (wide, narrow, gathered)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("rank thread")).collect()
        });
        for (wide, narrow, gathered) in &results {
            // Rank order: (1e16 + 1) + -1e16 is 0 in f64 (any other order gives 1).
            assert_eq!(wide, &vec![3.0, 0.0, 1.5]);
            assert_eq!(narrow, &vec![3.75f32, -3.0]);
            assert_eq!(gathered, &vec![0.0, 10.0, 20.0]);
        }
    }

    #[test]
    fn varied_gathers_and_failures_come_back_in_rank_order_on_every_rank() {
        let comms = ThreadGroup::ranks(3);
        let results: Vec<(Vec<Vec<f32>>, Vec<usize>)> = std::thread::scope(|s| {
            let handles: Vec<_> = comms
                .iter()
                .map(|comm| {
                    s.spawn(move || {
                        // Rank r sends r values r.5, r + 1.5, ...; rank 0 sends none.
                        let r = comm.rank();
                        let local: Vec<f32> = (0..r).map(|i| (r + i) as f32 + 0.5).collect();
                        let gathered = comm.all_gather_varied_f32(&local);
                        (gathered, comm.failed_ranks(r == 2))
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("rank thread")).collect()
        });
        for (gathered, failed) in &results {
            assert_eq!(gathered, &vec![vec![], vec![1.5f32], vec![2.5, 3.5]]);
            assert_eq!(failed, &vec![2]);
        }
        assert_eq!(SingleProcess.all_gather_varied_f32(&[1.0, 2.0]), vec![vec![1.0f32, 2.0]]);
        assert_eq!(SingleProcess.failed_ranks(true), vec![0]);
        assert!(SingleProcess.failed_ranks(false).is_empty());
    }

    #[test]
    fn balanced_blocks_cover_the_range_in_rank_order() {
        for (n, size) in [(0, 1), (1, 3), (7, 3), (8, 2), (64, 5)] {
            let blocks: Vec<Range<usize>> = (0..size).map(|r| balanced_block(n, size, r)).collect();
            assert_eq!(blocks[0].start, 0);
            assert_eq!(blocks[size - 1].end, n);
            assert!(blocks.windows(2).all(|w| w[0].end == w[1].start), "{blocks:?}");
            let lengths: Vec<usize> = blocks.iter().map(|b| b.len()).collect();
            let (lo, hi) = (lengths.iter().min().unwrap(), lengths.iter().max().unwrap());
            assert!(hi - lo <= 1, "{n} over {size}: {lengths:?}");
        }
        assert_eq!(balanced_block(7, 3, 1), 2..4);
    }

    #[test]
    fn single_process_changes_nothing() {
        let mut values = vec![1.5f32, -2.0];
        SingleProcess.sum_f32(&mut values);
        assert_eq!(values, vec![1.5, -2.0]);
        let mut wide = vec![0.1f64];
        all_sum(&SingleProcess, &mut wide);
        assert_eq!(wide, vec![0.1]);
        assert!(!SingleProcess.is_parallel());
    }
}
