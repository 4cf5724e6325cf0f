//! The one error type of csgn-data.

use std::path::PathBuf;

/// Every data-dependent failure of csgn-data. Each variant names the file, line, field or
/// operation involved.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// Reading or writing a file failed at the operating-system level.
    #[error("{path}: {op}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// What was being done (`open`, `read`, `write`, ...).
        op: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A text file (`.skeleton`, `.bvh`) did not parse.
    #[error("{path}:{line}: {field}: {message}")]
    Parse {
        /// The file involved (`<memory>` for in-memory text).
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// The field or section being read.
        field: String,
        /// What was wrong.
        message: String,
    },
    /// A binary file (`.npy`, `.pkl`) is malformed or of an unsupported kind.
    #[error("{path}: {message}")]
    Format {
        /// The file involved.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// User data has the wrong shape or value for an operation.
    #[error("{op}: {message}")]
    Invalid {
        /// The operation that rejected the data.
        op: &'static str,
        /// What was wrong.
        message: String,
    },
    /// A skeleton graph could not be built (e.g. from a BVH hierarchy).
    #[error(transparent)]
    Graph(#[from] csgn_graph::GraphError),
    /// A file name does not follow an expected pattern (e.g. NTU's `SsssCcccPpppRrrrAaaa`).
    #[error("{name}: {message}")]
    Name {
        /// The offending name.
        name: String,
        /// What was expected.
        message: String,
    },
}

impl From<csgn_fs::WriteError> for DataError {
    /// An atomic write that failed, as [`DataError::Io`] on the target file.
    fn from(e: csgn_fs::WriteError) -> DataError {
        DataError::Io { path: e.path, op: e.op, source: e.source }
    }
}

impl DataError {
    /// An I/O error on `path` during `op`.
    pub fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> DataError {
        DataError::Io { path: path.into(), op, source }
    }

    /// An invalid-data error of operation `op`.
    pub fn invalid(op: &'static str, message: impl Into<String>) -> DataError {
        DataError::Invalid { op, message: message.into() }
    }

    /// A format error in `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> DataError {
        DataError::Format { path: path.into(), message: message.into() }
    }
}

pub use csgn_fs::{MAX_QUOTED_CHARS, excerpt};

/// The result type of csgn-data.
pub type Result<T> = std::result::Result<T, DataError>;
