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

/// The most characters of a file's token that an error message quotes.
pub const MAX_QUOTED_CHARS: usize = 80;

/// `token` as error messages quote it: control characters escaped (`\u{0}`) so that the message stays
/// on one line, and whole when that takes at most [`MAX_QUOTED_CHARS`] characters, otherwise cut to at
/// most [`MAX_QUOTED_CHARS`] characters followed by `...` and the token's length in bytes, so that a
/// corrupt file cannot put a megabyte token (or a few hundred escaped control bytes) into a message.
pub fn excerpt(token: &str) -> String {
    let mut out = String::new();
    let mut written = 0;
    for (at, c) in token.char_indices() {
        let shown: String = if c.is_control() { c.escape_default().collect() } else { c.to_string() };
        let width = shown.chars().count();
        if written + width > MAX_QUOTED_CHARS {
            debug_assert!(at < token.len());
            out.push_str(&format!("... ({} bytes)", token.len()));
            return out;
        }
        out.push_str(&shown);
        written += width;
    }
    out
}

/// The result type of csgn-data.
pub type Result<T> = std::result::Result<T, DataError>;

#[cfg(test)]
mod tests {
    use super::{MAX_QUOTED_CHARS, excerpt};

    #[test]
    fn excerpts_stay_within_the_quoted_length_after_escaping() {
        assert_eq!(excerpt("12x"), "12x");
        let plain = "a".repeat(MAX_QUOTED_CHARS);
        assert_eq!(excerpt(&plain), plain, "exactly the limit is quoted whole");
        let long = "b".repeat(1000);
        assert_eq!(excerpt(&long), format!("{}... (1000 bytes)", "b".repeat(MAX_QUOTED_CHARS)));
        // 400 NUL bytes escape to 6 characters each: at most 80 of them are quoted.
        let nuls = "\0".repeat(400);
        let quoted = excerpt(&nuls);
        let shown = quoted.split("...").next().unwrap();
        assert!(shown.chars().count() <= MAX_QUOTED_CHARS, "{quoted}");
        assert!(shown.starts_with("\\u{0}") && quoted.ends_with("... (400 bytes)"), "{quoted}");
        assert!(!quoted.contains('\0') && !quoted.contains('\n'));
        assert_eq!(excerpt("a\nb"), "a\\nb");
    }
}
