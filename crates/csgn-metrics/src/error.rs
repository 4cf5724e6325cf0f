//! The one error type of the crate.

use std::path::PathBuf;

/// Data-dependent failures of the metrics, the classifier and their files. Every variant names the
/// operation (and where it applies the file or field) involved.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// A statistic needs more samples than it was given.
    #[error("{op}: needs at least {needed} samples, got {got}")]
    TooFewSamples {
        /// The operation that failed.
        op: &'static str,
        /// The minimum number of samples.
        needed: usize,
        /// The number given.
        got: usize,
    },
    /// Two inputs that must agree in a dimension do not.
    #[error("{op}: dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// The operation that failed.
        op: &'static str,
        /// What is being compared (`"feature dimension"`, `"joints"`, ...).
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size found.
        got: usize,
    },
    /// An input holds NaN or infinity.
    #[error("{op}: {what} holds a non-finite value at index {index}")]
    NonFinite {
        /// The operation that failed.
        op: &'static str,
        /// Which input (`"features"`, `"probabilities"`, ...).
        what: &'static str,
        /// The flat index of the first offending value.
        index: usize,
    },
    /// Another rank of an evaluation split over ranks failed, so this rank stops too.
    #[error("{message}")]
    Ranks {
        /// Which ranks failed.
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("{op}: invalid {what}: {message}")]
    InvalidValue {
        /// The operation that failed.
        op: &'static str,
        /// The parameter or field involved.
        what: &'static str,
        /// What was wrong.
        message: String,
    },
    /// A linear-algebra routine failed.
    #[error("{op}: {source}")]
    Linalg {
        /// The operation that failed.
        op: &'static str,
        /// The error of the linear-algebra crate.
        #[source]
        source: csgn_linalg::LinalgError,
    },
    /// Reading or writing a file failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// The operation that failed.
        op: &'static str,
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A classifier checkpoint (`.npz`) could not be read or written; the message names the file and
    /// the array.
    #[error(transparent)]
    Checkpoint(#[from] csgn_nn::NnError),
    /// A file does not have the expected format.
    #[error("{path}: {message}")]
    Format {
        /// The file involved.
        path: PathBuf,
        /// What was wrong, naming the field or section.
        message: String,
    },
}

/// The result type of the crate.
pub type Result<T> = std::result::Result<T, MetricsError>;

impl MetricsError {
    /// An [`MetricsError::InvalidValue`].
    pub fn invalid(op: &'static str, what: &'static str, message: impl Into<String>) -> MetricsError {
        MetricsError::InvalidValue { op, what, message: message.into() }
    }

    /// An [`MetricsError::Io`].
    pub fn io(op: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> MetricsError {
        MetricsError::Io { op, path: path.into(), source }
    }

    /// A [`MetricsError::Format`].
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> MetricsError {
        MetricsError::Format { path: path.into(), message: message.into() }
    }
}

/// Returns the flat index of the first non-finite value, if any.
pub(crate) fn first_non_finite<'a, I, F>(values: I) -> Option<usize>
where
    I: IntoIterator<Item = &'a F>,
    F: num_finite::Finite + 'a,
{
    values.into_iter().position(|v| !v.finite())
}

/// A tiny local trait so that `first_non_finite` works on `f32` and `f64`.
pub(crate) mod num_finite {
    /// Types with a finiteness test.
    pub trait Finite {
        /// `true` unless NaN or infinite.
        fn finite(&self) -> bool;
    }
    impl Finite for f32 {
        fn finite(&self) -> bool {
            self.is_finite()
        }
    }
    impl Finite for f64 {
        fn finite(&self) -> bool {
            self.is_finite()
        }
    }
}
