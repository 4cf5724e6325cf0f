//! The one training loop of csgn-train: CSGN's [`crate::trainer::Trainer`] and the baselines'
//! [`crate::baselines::BaselineTrainer`] both run their steps through [`run_steps`].
//!
//! Each step is trained, its log line appended to the run folder's `log.jsonl`, the progress bar
//! advanced, the trainer's per-step work done (CSGN's diagnostics), and a checkpoint written every
//! `checkpoint_every` steps and at the stop step.

use std::path::Path;

use serde::Serialize;

use crate::error::Result;
use crate::run_folder::{append_line, files};

/// A trainer as the loop drives it.
pub(crate) trait StepTrainer {
    /// One step's log line.
    type Log: Serialize;

    /// Steps done so far.
    fn steps_done(&self) -> u64;

    /// Trains one step, with the run's advice on failure.
    fn train_one(&mut self) -> Result<Self::Log>;

    /// The run folder, if the trainer writes one.
    fn folder(&self) -> Option<&Path>;

    /// The progress bar's message after a step.
    fn message(log: &Self::Log) -> String;

    /// Work after each logged step (CSGN's diagnostics); nothing by default.
    fn after_step(&mut self) -> Result<()> {
        Ok(())
    }

    /// Checkpoint every this many steps.
    fn checkpoint_every(&self) -> u64;

    /// Writes a checkpoint into the run folder.
    fn checkpoint(&mut self) -> Result<()>;
}

/// Trains `trainer` until `stop` steps are done, with a progress bar over `bar_total` steps when
/// `progress`; returns the steps' logs.
pub(crate) fn run_steps<T: StepTrainer>(
    trainer: &mut T,
    stop: u64,
    bar_total: u64,
    progress: bool,
) -> Result<Vec<T::Log>> {
    let bar = crate::progress::Progress::new("csgn train", "steps", bar_total, progress);
    bar.set_position(trainer.steps_done());
    let mut logs = Vec::new();
    while trainer.steps_done() < stop {
        let log = trainer.train_one()?;
        if let Some(dir) = trainer.folder() {
            append_line(&dir.join(files::LOG), &serde_json::to_string(&log).expect("serialises"))?;
        }
        bar.set_message(T::message(&log));
        bar.inc(1);
        trainer.after_step()?;
        let step = trainer.steps_done();
        if trainer.folder().is_some() && (step.is_multiple_of(trainer.checkpoint_every()) || step == stop) {
            trainer.checkpoint()?;
        }
        logs.push(log);
    }
    bar.finish();
    Ok(logs)
}
