//! The one error type of csgn-viz.

use std::path::PathBuf;

/// Everything that can go wrong while drawing or writing a picture. Every variant names the file, the
/// field or the panel involved.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// Reading or writing a file failed.
    #[error("{op} {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done ("create", "write", "read", "rename").
        op: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An array has the wrong shape for its skeleton or its role.
    #[error("{what}: expected shape {expected}, found {found:?}")]
    Shape {
        /// The array (e.g. "positions of panel 'real'").
        what: String,
        /// The expected shape in words.
        expected: String,
        /// The shape found.
        found: Vec<usize>,
    },
    /// A parameter of an options struct is out of range.
    #[error("invalid option {field}: {message}")]
    InvalidOption {
        /// The field, e.g. "GifOptions::fps".
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// There is nothing to draw (no panel, no frame, no series, or no finite coordinate at all).
    #[error("nothing to draw: {0}")]
    Empty(String),
    /// A line of a JSON-lines log is not a JSON object.
    #[error("{}:{line}: {message}", path.display())]
    Json {
        /// The log file.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// The image encoder failed.
    #[error("encoding {}: {message}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
}

impl VizError {
    /// An I/O error on `path`.
    pub(crate) fn io(path: &std::path::Path, op: &'static str, source: std::io::Error) -> VizError {
        VizError::Io { path: path.to_path_buf(), op, source }
    }

    /// An invalid option.
    pub(crate) fn option(field: &'static str, message: impl Into<String>) -> VizError {
        VizError::InvalidOption { field, message: message.into() }
    }
}
