//! The one error type of csgn-train for data-dependent failures.

use std::path::PathBuf;

/// Failures of configuration, data, checkpoints, training and generation. Every variant names the
/// file, field or operation involved and, where it helps, what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A configuration value is out of range or inconsistent with another one.
    #[error("config field `{field}`: {message}")]
    InvalidConfig {
        /// The dotted field name (`model.channels`, `training.n_critic`, ...).
        field: String,
        /// What is wrong and what would be accepted.
        message: String,
    },
    /// A configuration file could not be parsed.
    #[error("{path}: cannot parse the TOML configuration: {message}")]
    ConfigParse {
        /// The file.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {op} failed: {message}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// What was being done.
        op: &'static str,
        /// The operating system's message.
        message: String,
    },
    /// A checkpoint or `.npz` file is missing an array, has a wrong shape, or is not a checkpoint.
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] csgn_nn::io::NpzError),
    /// A checkpoint belongs to a different model or run.
    #[error("{path}: {message}")]
    CheckpointMismatch {
        /// The checkpoint file.
        path: PathBuf,
        /// What does not match.
        message: String,
    },
    /// A loss became NaN or infinite; training stopped and the last good checkpoint was kept.
    #[error("step {step}: the {loss} is {value}; training stopped. {advice}")]
    NonFiniteLoss {
        /// The step at which it happened.
        step: u64,
        /// Which loss.
        loss: &'static str,
        /// The value.
        value: f64,
        /// The last good checkpoint, or a note that none was written yet.
        last_good: String,
        /// What to do: which file to edit and which command continues (from the last good
        /// checkpoint, or from step 0 when there is none).
        advice: String,
    },
    /// A run folder holds checkpoints and none of them loads (corrupt files, or checkpoints of
    /// another model than its `config.toml`).
    #[error(
        "{dir}: none of its {count} checkpoint(s) can be loaded; the newest is corrupt or does not fit the \
         configuration: {newest}"
    )]
    NoIntactCheckpoint {
        /// The run folder.
        dir: PathBuf,
        /// How many checkpoints were tried.
        count: usize,
        /// The newest checkpoint's error.
        newest: String,
    },
    /// A folder holds no run (no configuration file).
    #[error("{dir} holds no run (no {config}): train one with `csgn train --config FILE`")]
    NotARun {
        /// The folder.
        dir: PathBuf,
        /// The configuration file it lacks (`config.toml`).
        config: &'static str,
    },
    /// A run folder has no checkpoint, so there is no trained model to load.
    #[error(
        "{dir} has no checkpoint yet: continue it with `csgn resume {dir}` (from step 0) or train a new run \
         with `csgn train --config FILE`"
    )]
    NoCheckpoint {
        /// The run folder.
        dir: PathBuf,
    },
    /// The GP prior or its conditioning failed.
    #[error("Gaussian-process latent: {0}")]
    Gp(#[from] csgn_gp::GpError),
    /// The skeleton graph could not be built.
    #[error("skeleton: {0}")]
    Graph(#[from] csgn_graph::GraphError),
    /// User data (observed frames, a motion file) has the wrong shape or values.
    #[error("{op}: {message}")]
    BadData {
        /// The operation that rejected the data.
        op: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A data file could not be read: what was being done, then csgn-data's error.
    #[error("{context}: {source}")]
    Data {
        /// What was being done (`cannot read FILE`).
        context: String,
        /// The underlying error.
        #[source]
        source: csgn_data::DataError,
    },
    /// A data file could not be read (csgn-data's error, which names the file).
    #[error(transparent)]
    DataFile(csgn_data::DataError),
    /// The evaluation classifier's clips could not be made (csgn-metrics' error).
    #[error(transparent)]
    Metrics(#[from] csgn_metrics::MetricsError),
    /// The evaluation classifier's data cannot be split as asked ([`crate::classifier_data`]).
    #[error("{message}")]
    ClassifierData {
        /// What is wrong, naming the data.
        message: String,
    },
    /// Another rank of a data-parallel run failed or disagrees with this one, so this rank stops
    /// too ([`crate::parallel`]).
    #[error("data-parallel run: {message}")]
    Ranks {
        /// What happened, naming the ranks.
        message: String,
    },
}

impl From<csgn_fs::WriteError> for TrainError {
    /// An atomic write that failed, as [`TrainError::Io`] on the target file.
    fn from(e: csgn_fs::WriteError) -> TrainError {
        TrainError::io(e.path, e.op, &e.source)
    }
}

impl From<csgn_data::DataError> for TrainError {
    /// A failure of csgn-data's `.npy` writer: [`TrainError::Io`] for the operating system's errors,
    /// [`TrainError::BadData`] otherwise.
    fn from(e: csgn_data::DataError) -> TrainError {
        match e {
            csgn_data::DataError::Io { path, op, source } => TrainError::io(path, op, &source),
            other => TrainError::BadData { op: "write .npy", message: other.to_string() },
        }
    }
}

impl TrainError {
    /// An [`TrainError::InvalidConfig`] for `field`; quoted tokens and words of the message are cut
    /// to 80 characters (values come from the file).
    pub fn config(field: impl Into<String>, message: impl Into<String>) -> TrainError {
        TrainError::InvalidConfig { field: field.into(), message: csgn_fs::shorten_tokens(&message.into()) }
    }

    /// An [`TrainError::Io`] from an operating-system error.
    pub fn io(path: impl Into<PathBuf>, op: &'static str, err: &std::io::Error) -> TrainError {
        TrainError::Io { path: path.into(), op, message: err.to_string() }
    }
}

/// `Result` with [`TrainError`].
pub type Result<T, E = TrainError> = std::result::Result<T, E>;
