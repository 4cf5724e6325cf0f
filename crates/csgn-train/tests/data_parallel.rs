//! Data-parallel training over K ranks (threads of one process through csgn-nn's `ThreadGroup`):
//! the same parameters as one process training the same global batch, within a stated tolerance;
//! every rank the same, bitwise; rank 0 alone writing; resume across rank counts.

mod common;

use std::path::Path;

use anyhow::Result;
use common::{TempDir, tiny_config};
use csgn_nn::nn::Module;
use csgn_nn::{Communicator, ThreadGroup};
use csgn_train::TrainError;
use csgn_train::config::TrainConfig;
use csgn_train::run_folder::files;
use csgn_train::trainer::Trainer;

/// Every parameter and buffer of G, D, H (and G's moving average) in a fixed order.
fn all_values(trainer: &Trainer) -> Vec<(String, Vec<f32>)> {
    let mut out = Vec::new();
    let nets: [(&str, &dyn Module<f32>); 4] = [
        ("g", trainer.generator()),
        ("g_ema", trainer.sampling_generator()),
        ("d", trainer.critic()),
        ("h", trainer.inverse()),
    ];
    for (prefix, net) in nets {
        for (name, p) in net.parameters() {
            out.push((format!("{prefix}.{name}"), p.tensor().to_vec()));
        }
        for (name, b) in net.buffers() {
            out.push((format!("{prefix}.buffer.{name}"), b.get().iter().copied().collect()));
        }
    }
    out
}

/// The largest absolute difference between two sets of values, and the name where it is.
fn max_abs_difference(a: &[(String, Vec<f32>)], b: &[(String, Vec<f32>)]) -> (f32, String) {
    assert_eq!(a.len(), b.len());
    let mut worst = (0.0f32, String::new());
    for ((name, x), (other, y)) in a.iter().zip(b) {
        assert_eq!(name, other);
        for (u, v) in x.iter().zip(y) {
            let d = (u - v).abs();
            assert!(d.is_finite(), "{name}: {u} against {v}");
            if d > worst.0 {
                worst = (d, name.clone());
            }
        }
    }
    worst
}

/// The configuration the tests train: the tiny preset with every part a data-parallel step touches
/// (the data cycle through G's batch norm, packs of two, the moving average, velocities).
fn parallel_config(dir: &Path, name: &str, steps: u64) -> TrainConfig {
    let mut config = tiny_config(dir, name);
    config.training.steps = steps;
    config.training.checkpoint_every = 1;
    config.training.data_cycle_weight = 1.0;
    config.training.pack = 2;
    config.training.critic_velocities = true;
    config
}

/// Runs `f` on each rank of a `ranks`-rank thread group and returns the results, rank 0's first.
fn on_ranks<R: Send>(ranks: usize, f: impl Fn(Communicator) -> R + Sync) -> Vec<R> {
    let comms = ThreadGroup::ranks(ranks);
    std::thread::scope(|s| {
        let handles: Vec<_> = comms.into_iter().map(|comm| s.spawn(|| f(comm))).collect();
        handles.into_iter().map(|h| h.join().expect("a rank panicked")).collect()
    })
}

/// The tolerance of a K-rank run against the one-rank run after the few steps the tests train:
/// the ranks' gradient sums are added in another order than one process's batch sums, which moves
/// the parameters by a few float rounding steps; Adam's normalised step amplifies such differences
/// only for gradients near 0. Measured on this configuration: 6.9e-6 (2 ranks) and 1.1e-5 (4 ranks)
/// after 3 steps, 6.9e-6 after 4 steps on 2, 1 and 2 ranks, each in a critic weight.
const TOLERANCE: f32 = 1e-4;

#[test]
fn two_and_four_ranks_train_the_one_rank_parameters() -> Result<()> {
    let tmp = TempDir::new("parallel");
    ranks_train_the_one_rank_parameters(&parallel_config(&tmp.0, "one", 3), &[2, 4])
}

#[test]
fn an_infogan_code_splits_over_two_ranks_as_the_latents() -> Result<()> {
    let tmp = TempDir::new("parallel-info");
    let mut config = tiny_config(&tmp.0, "info");
    config.training.steps = 2;
    config.model.classes = Some(3);
    config.model.critic_conditioning = Some(csgn_train::model::CriticConditioning::Info);
    ranks_train_the_one_rank_parameters(&config, &[2])
}

/// Trains `config` on one process and on each count of `rank_counts`, and checks that every rank
/// holds the same parameters, within [`TOLERANCE`] of the one-process run's, and logs its losses.
fn ranks_train_the_one_rank_parameters(config: &TrainConfig, rank_counts: &[usize]) -> Result<()> {
    let steps = config.training.steps;
    let mut one = Trainer::new(config.clone(), None, &[])?;
    let one_logs = one.run(false)?;
    let reference = all_values(&one);
    for &ranks in rank_counts {
        let results = on_ranks(ranks, |comm| -> Result<_, TrainError> {
            let mut trainer = Trainer::new_on(config.clone(), None, &[], comm)?;
            let logs = trainer.run(false)?;
            Ok((all_values(&trainer), logs))
        });
        let results: Vec<_> = results.into_iter().collect::<Result<_, _>>()?;
        for (rank, (values, _)) in results.iter().enumerate() {
            assert!(values == &results[0].0, "{ranks} ranks: rank {rank} differs from rank 0");
        }
        let (diff, name) = max_abs_difference(&results[0].0, &reference);
        eprintln!(
            "{ranks} ranks against 1 after {steps} steps: max abs parameter difference {diff:e} ({name})"
        );
        assert!(diff <= TOLERANCE, "{ranks} ranks: {name} differs by {diff}");
        // The logged losses are the whole batch's.
        for (a, b) in results[0].1.iter().zip(&one_logs) {
            assert!((a.critic_loss - b.critic_loss).abs() <= 1e-4 * (1.0 + b.critic_loss.abs()));
            assert!((a.generator_loss - b.generator_loss).abs() <= 1e-4 * (1.0 + b.generator_loss.abs()));
        }
    }
    Ok(())
}

#[test]
fn a_group_of_one_rank_is_the_one_process_run_bitwise() -> Result<()> {
    let tmp = TempDir::new("parallel-one");
    let config = parallel_config(&tmp.0, "one", 2);
    let mut plain = Trainer::new(config.clone(), None, &[])?;
    plain.run(false)?;
    let single: Communicator = std::sync::Arc::new(csgn_nn::SingleProcess);
    let mut grouped = Trainer::new_on(config.clone(), None, &[], single)?;
    grouped.run(false)?;
    assert!(all_values(&plain) == all_values(&grouped));
    let mut threads = on_ranks(1, |comm| {
        let mut t = Trainer::new_on(config.clone(), None, &[], comm).expect("starts");
        t.run(false).expect("trains");
        all_values(&t)
    });
    assert!(threads.pop().expect("one rank") == all_values(&plain));
    Ok(())
}

/// The run folder's checkpoint files, by name.
fn checkpoint_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir.join(files::CHECKPOINTS))
        .expect("a checkpoints folder")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    names.sort();
    names
}

/// Raises the step target of the run in `dir`, as a user would before `csgn resume`.
fn raise_steps(dir: &Path, steps: u64) -> Result<()> {
    let path = dir.join(files::CONFIG);
    let mut config = TrainConfig::load(&path)?;
    config.training.steps = steps;
    std::fs::write(&path, config.to_toml_string())?;
    Ok(())
}

/// Trains the run in `dir` (fresh with `config` or resumed) on `ranks` ranks; returns rank 0's values.
fn train_on(ranks: usize, config: Option<&TrainConfig>, dir: &Path) -> Result<Vec<(String, Vec<f32>)>> {
    let results = on_ranks(ranks, |comm| -> Result<_, TrainError> {
        let mut trainer = match config {
            Some(config) => Trainer::new_on(config.clone(), Some(dir.to_path_buf()), &[], comm)?,
            None => Trainer::resume_on(dir, comm)?,
        };
        trainer.run(false)?;
        Ok(all_values(&trainer))
    });
    let mut results: Vec<_> = results.into_iter().collect::<Result<_, _>>()?;
    Ok(results.swap_remove(0))
}

#[test]
fn runs_checkpointed_on_some_ranks_resume_on_others() -> Result<()> {
    let tmp = TempDir::new("parallel-resume");
    let mut straight = Trainer::new(parallel_config(&tmp.0, "straight", 4), None, &[])?;
    straight.run(false)?;
    let reference = all_values(&straight);

    // Two ranks for two steps, then one rank, then two again: written by rank 0 alone.
    let dir = tmp.0.join("mixed");
    train_on(2, Some(&parallel_config(&tmp.0, "mixed", 2)), &dir)?;
    assert_eq!(checkpoint_names(&dir), ["latest", "step-00000001.npz", "step-00000002.npz"]);
    let log = std::fs::read_to_string(dir.join(files::LOG))?;
    assert_eq!(log.lines().count(), 2, "one log line per step, from rank 0 only");
    raise_steps(&dir, 3)?;
    train_on(1, None, &dir)?;
    raise_steps(&dir, 4)?;
    let mixed = train_on(2, None, &dir)?;
    assert_eq!(std::fs::read_to_string(dir.join(files::LOG))?.lines().count(), 4);
    let (diff, name) = max_abs_difference(&mixed, &reference);
    eprintln!("2, 1, then 2 ranks against 1 after 4 steps: max abs parameter difference {diff:e} ({name})");
    assert!(diff <= TOLERANCE, "{name} differs by {diff}");
    Ok(())
}

#[test]
fn batches_that_do_not_split_over_the_ranks_are_refused_on_every_rank() {
    let tmp = TempDir::new("parallel-refused");
    // 8 clips in packs of 2 make 4 packs: three ranks cannot hold whole packs.
    let config = parallel_config(&tmp.0, "three", 1);
    let errors =
        on_ranks(3, |comm| Trainer::new_on(config.clone(), None, &[], comm).err().map(|e| e.to_string()));
    for error in errors {
        let error = error.expect("refused");
        assert!(error.contains("training.batch_size") && error.contains("3 ranks"), "{error}");
    }
    // Settings that mix clips across the whole batch are refused on several ranks.
    type Edit = fn(&mut TrainConfig);
    let whole_batch: [(&str, Edit); 2] = [
        ("training.critic_minibatch_std", |c| c.training.critic_minibatch_std = 2),
        ("training.mode_seeking", |c| c.training.mode_seeking = 1.0),
    ];
    for (field, edit) in whole_batch {
        let mut config = tiny_config(&tmp.0, "whole-batch");
        edit(&mut config);
        let errors =
            on_ranks(2, |comm| Trainer::new_on(config.clone(), None, &[], comm).err().map(|e| e.to_string()));
        for error in errors {
            assert!(error.expect("refused").contains(field));
        }
    }
}

#[test]
fn a_rank_that_fails_to_start_stops_the_others() {
    let tmp = TempDir::new("parallel-fail");
    let dir = tmp.0.join("taken");
    std::fs::create_dir_all(dir.join(files::CHECKPOINTS)).expect("folder");
    std::fs::write(dir.join(files::CONFIG), "not a run of these tests").expect("file");
    std::fs::write(dir.join(files::CHECKPOINTS).join("step-00000001.npz"), b"x").expect("file");
    let config = parallel_config(&tmp.0, "taken", 1);
    // Rank 0 finds the folder taken; rank 1 writes nothing and learns of it instead of waiting.
    let errors = on_ranks(2, |comm| {
        Trainer::new_on(config.clone(), Some(dir.clone()), &[], comm).err().map(|e| e.to_string())
    });
    let rank1 = errors[1].clone().expect("rank 1 stops");
    assert!(errors[0].is_some(), "rank 0 fails");
    assert!(rank1.contains("rank(s) 0 of 2 failed"), "{rank1}");
}

/// A collective that counts what this rank contributes to each gather, by element type.
#[derive(Debug)]
struct Counting {
    inner: Communicator,
    f32_values: std::sync::atomic::AtomicUsize,
    f64_values: std::sync::atomic::AtomicUsize,
    gathers: std::sync::atomic::AtomicUsize,
}

impl csgn_nn::Collective for Counting {
    fn rank(&self) -> usize {
        self.inner.rank()
    }

    fn size(&self) -> usize {
        self.inner.size()
    }

    fn all_gather_f32(&self, local: &[f32]) -> Vec<f32> {
        self.f32_values.fetch_add(local.len(), std::sync::atomic::Ordering::Relaxed);
        self.gathers.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.all_gather_f32(local)
    }

    fn all_gather_f64(&self, local: &[f64]) -> Vec<f64> {
        self.f64_values.fetch_add(local.len(), std::sync::atomic::Ordering::Relaxed);
        self.gathers.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.all_gather_f64(local)
    }

    fn barrier(&self) {
        self.inner.barrier();
    }
}

/// BENCHMARKS.md, "Data-parallel training": what one rank of two contributes to the gathers of one
/// training step on the tiny and paper-ntu presets (batch 32 of 64 frames, 5 critic steps, the
/// paper's setting, as the csgn_step bench).
/// `cargo test --release -p csgn-train --test data_parallel -- --ignored --nocapture bytes_per_step`
#[test]
#[ignore = "a measurement for BENCHMARKS.md (paper-ntu steps take tens of seconds)"]
fn bytes_per_step() -> Result<()> {
    let tmp = TempDir::new("parallel-bytes");
    for preset in ["tiny", "paper-ntu"] {
        let mut config = tiny_config(&tmp.0, preset);
        config.model =
            csgn_train::config::ModelSection { preset: Some(preset.to_string()), ..Default::default() };
        config.data.seq_len = 64;
        config.training.batch_size = 32;
        config.training.n_critic = 5;
        config.training.steps = 1;
        let counts = on_ranks(2, |comm| -> Result<_, TrainError> {
            let counting = std::sync::Arc::new(Counting {
                inner: comm,
                f32_values: 0.into(),
                f64_values: 0.into(),
                gathers: 0.into(),
            });
            let mut trainer = Trainer::new_on(config.clone(), None, &[], counting.clone())?;
            let parameters = [
                trainer.generator().num_parameters(),
                trainer.critic().num_parameters(),
                trainer.inverse().num_parameters(),
            ];
            let start = [&counting.f32_values, &counting.f64_values, &counting.gathers]
                .map(|c| c.load(std::sync::atomic::Ordering::Relaxed));
            let started = std::time::Instant::now();
            trainer.train_step()?;
            let seconds = started.elapsed().as_secs_f64();
            let end = [&counting.f32_values, &counting.f64_values, &counting.gathers]
                .map(|c| c.load(std::sync::atomic::Ordering::Relaxed));
            Ok((parameters, [end[0] - start[0], end[1] - start[1], end[2] - start[2]], seconds))
        });
        let (parameters, [f32s, f64s, gathers], seconds) = counts.into_iter().next().expect("rank 0")?;
        eprintln!(
            "{preset}: G {} D {} H {} parameters; per step rank 0 contributes {f32s} f32 ({:.2} MB, gradients and \
             losses) and {f64s} f64 ({:.3} MB, batch-norm row sums of 16 clips) in {gathers} gathers; {seconds:.1} s",
            parameters[0],
            parameters[1],
            parameters[2],
            f32s as f64 * 4.0 / 1e6,
            f64s as f64 * 8.0 / 1e6
        );
    }
    Ok(())
}
