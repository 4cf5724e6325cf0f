//! The ranks `csgn` runs on: one process, or, under `mpirun` with the `mpi` feature, the ranks of
//! `MPI_COMM_WORLD` as a csgn-nn [`Collective`].
//!
//! A launcher announces its ranks in the environment ([`launched_ranks`]). A binary built without
//! `mpi` that finds itself one of several ranks refuses to run ([`refuse_unsupported_ranks`]), since
//! its K copies would otherwise each train the same run alone and write the same folder; so does any
//! command other than `csgn train`, `csgn resume`, `csgn sample` and `csgn eval` (the commands that
//! split their work: batches of training, sequences of sampling and evaluation).

use anyhow::{Result, anyhow};
use csgn_nn::{Collective, Communicator, SingleProcess};

/// Environment variables in which MPI launchers give the number of ranks: Open MPI, MPICH / Intel MPI
/// / Slurm's PMI, MVAPICH2.
const SIZE_VARIABLES: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "MV2_COMM_WORLD_SIZE"];

/// Environment variables in which launchers give this process's rank (PMIx gives only the rank).
const RANK_VARIABLES: [&str; 4] = ["OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK", "MV2_COMM_WORLD_RANK"];

/// How an MPI launcher started this process, from the environment `var` (a lookup such as
/// `std::env::var`): the number of ranks (or, where the launcher gives only this process's rank,
/// that rank plus one, a lower bound) and the variable that says so; `None` when no launcher
/// started it.
pub fn launched_ranks(var: impl Fn(&str) -> Option<String>) -> Option<(usize, String)> {
    let number =
        |name: &str| var(name).and_then(|v| v.trim().parse::<usize>().ok()).map(|n| (n, name.to_string()));
    SIZE_VARIABLES
        .iter()
        .find_map(|name| number(name))
        .or_else(|| RANK_VARIABLES.iter().find_map(|name| number(name)).map(|(rank, name)| (rank + 1, name)))
}

/// The error of a process that is one of several ranks where it cannot be: `command` (`csgn train`)
/// without the `mpi` feature (`built_with_mpi` false), or a command that does not split its work
/// over ranks. `None` when it may run.
pub fn refuse_unsupported_ranks(
    launched: Option<&(usize, String)>,
    splits_over_ranks: bool,
    built_with_mpi: bool,
    command: &str,
) -> Option<String> {
    let (ranks, variable) = launched.filter(|(n, _)| *n > 1)?;
    if !built_with_mpi {
        return Some(format!(
            "this csgn was built without the `mpi` feature but was started as one of {ranks} ranks ({variable}); \
             each would run {command} alone on the same files: rebuild with `cargo build --release -p csgn-cli \
             --features mpi` (Open MPI or MPICH and libclang installed), or run it without mpirun"
        ));
    }
    (!splits_over_ranks).then(|| {
        format!(
            "{command} runs on one process; of the commands only `csgn train`, `csgn resume`, `csgn sample` and \
             `csgn eval` split their work over MPI ranks, so start it without mpirun (it was started as one of {ranks} ranks, {variable})"
        )
    })
}

/// `result` on this rank if every rank of `comm` succeeded; otherwise this rank's error, or, on a
/// rank that succeeded, an error naming the ranks that failed (csgn-train's `parallel::agree` for
/// the binary's own steps). Every rank calls it at the same point, before the next collective.
pub fn agree<T>(comm: &dyn Collective, result: Result<T>) -> Result<T> {
    let failed = comm.failed_ranks(result.is_err());
    match result {
        Ok(_) if !failed.is_empty() => Err(anyhow!(
            "rank(s) {} of {} failed (their error is on their standard error); rank {} stops too",
            failed.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "),
            comm.size(),
            comm.rank()
        )),
        result => result,
    }
}

/// The ranks of this process's run: MPI's world under a launcher with the `mpi` feature (MPI is
/// finalised when it drops), one process otherwise.
pub struct Ranks {
    comm: Communicator,
    #[cfg(feature = "mpi")]
    _universe: Option<mpi::environment::Universe>,
}

impl Ranks {
    /// Starts MPI when a launcher started this process and the binary has the `mpi` feature; one
    /// process otherwise.
    pub fn start() -> Result<Ranks> {
        #[cfg(feature = "mpi")]
        if launched_ranks(|name| std::env::var(name).ok()).is_some() {
            return mpi_world::start();
        }
        Ok(Ranks {
            comm: std::sync::Arc::new(SingleProcess),
            #[cfg(feature = "mpi")]
            _universe: None,
        })
    }

    /// The communicator of the commands that split their work (training, sampling, evaluation).
    pub fn communicator(&self) -> Communicator {
        std::sync::Arc::clone(&self.comm)
    }

    /// Whether this process reports to the user (rank 0, or the only process).
    pub fn is_leader(&self) -> bool {
        self.comm.rank() == 0
    }

    /// The number of ranks.
    pub fn size(&self) -> usize {
        self.comm.size()
    }
}

#[cfg(feature = "mpi")]
mod mpi_world {
    use anyhow::{Context, Result};
    use csgn_nn::Collective;
    use mpi::topology::{Communicator as _, SimpleCommunicator};
    use mpi::traits::CommunicatorCollectives;

    use super::Ranks;

    /// `MPI_COMM_WORLD` as a [`Collective`]: gathers are `MPI_Allgather` of equal counts; the
    /// gradient sums ([`Collective::sum_f32`]) a reduce-scatter and gather of blocks. The handle
    /// is taken anew for each call (MPI's world handle is a process-wide constant), so the value
    /// holds no MPI object and may be shared; every call comes from the main thread (MPI is started
    /// with `MPI_THREAD_FUNNELED`, the compute threads never call MPI).
    #[derive(Debug)]
    struct MpiWorld {
        rank: usize,
        size: usize,
    }

    impl Collective for MpiWorld {
        fn rank(&self) -> usize {
            self.rank
        }

        fn size(&self) -> usize {
            self.size
        }

        fn all_gather_f32(&self, local: &[f32]) -> Vec<f32> {
            let mut all = vec![0.0f32; local.len() * self.size];
            SimpleCommunicator::world().all_gather_into(local, &mut all[..]);
            all
        }

        fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
            let mut all = vec![0.0f64; local.len() * self.size];
            SimpleCommunicator::world().all_gather_into(local, &mut all[..]);
            all
        }

        fn barrier(&self) {
            SimpleCommunicator::world().barrier();
        }

        /// The trait's sum (rank order, `f64`, rounded once), with the traffic of an allreduce instead
        /// of a gather: rank `r` receives block `r` of every rank's buffer (`MPI_Alltoall`), adds them
        /// in rank order and the ranks gather the summed blocks (`MPI_Allgather`), so each rank
        /// receives about `2 (K - 1) / K` buffers instead of `K - 1`. Every element is added in the
        /// same order as the gathered sum, so the result is bitwise the same.
        fn sum_f32(&self, values: &mut [f32]) {
            let (k, n) = (self.size, values.len());
            if k == 1 || n == 0 {
                return;
            }
            let block = n.div_ceil(k);
            let mut send = vec![0.0f32; k * block];
            send[..n].copy_from_slice(values);
            let mut received = vec![0.0f32; k * block];
            let world = SimpleCommunicator::world();
            world.all_to_all_into(&send[..], &mut received[..]);
            let mine: Vec<f32> = (0..block)
                .map(|i| {
                    let mut total = f64::from(received[i]);
                    for from in 1..k {
                        total += f64::from(received[from * block + i]);
                    }
                    total as f32
                })
                .collect();
            let mut summed = vec![0.0f32; k * block];
            world.all_gather_into(&mine[..], &mut summed[..]);
            values.copy_from_slice(&summed[..n]);
        }
    }

    pub(super) fn start() -> Result<Ranks> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)
            .context("MPI could not be initialised (was it initialised already?)")?;
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        Ok(Ranks { comm: std::sync::Arc::new(MpiWorld { rank, size }), _universe: Some(universe) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| pairs.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    #[test]
    fn launchers_are_recognised_from_the_environment() {
        assert_eq!(launched_ranks(env(&[])), None);
        assert_eq!(
            launched_ranks(env(&[("OMPI_COMM_WORLD_SIZE", "4")])),
            Some((4, "OMPI_COMM_WORLD_SIZE".into()))
        );
        assert_eq!(
            launched_ranks(env(&[("PMI_SIZE", "2"), ("PMI_RANK", "1")])),
            Some((2, "PMI_SIZE".into()))
        );
        assert_eq!(launched_ranks(env(&[("PMIX_RANK", "3")])), Some((4, "PMIX_RANK".into())));
        assert_eq!(launched_ranks(env(&[("PMIX_RANK", "0")])), Some((1, "PMIX_RANK".into())));
    }

    #[test]
    fn several_ranks_are_refused_without_mpi_and_outside_training() {
        let two = (2, "OMPI_COMM_WORLD_SIZE".to_string());
        let one = (1, "OMPI_COMM_WORLD_SIZE".to_string());
        let refused = refuse_unsupported_ranks(Some(&two), true, false, "csgn train").expect("refused");
        assert!(refused.contains("without the `mpi` feature") && refused.contains("2 ranks"), "{refused}");
        assert!(refuse_unsupported_ranks(Some(&two), true, true, "csgn train").is_none());
        let other = refuse_unsupported_ranks(Some(&two), false, true, "csgn render").expect("refused");
        assert!(other.contains("csgn render runs on one process"), "{other}");
        assert!(other.contains("`csgn sample` and `csgn eval` split their work"), "{other}");
        assert!(refuse_unsupported_ranks(Some(&one), false, false, "csgn render").is_none());
        assert!(refuse_unsupported_ranks(None, false, false, "csgn render").is_none());
    }
}
