//! The one error type of csgn-nn for data-dependent failures.

use std::path::PathBuf;

/// Errors from data that a caller passes in (class targets, probabilities, shapes of user data) and
/// from `.npz` files (checkpoints, optimizer state: [`crate::io::NpzError`] is this type).
///
/// Programmer misuse of tensor shapes panics instead, with a message naming the op and both shapes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NnError {
    /// A class target is not below the number of classes.
    #[error("{op}: target {target} at row {row} is out of range for {n_classes} classes")]
    TargetOutOfRange {
        /// The operation that failed.
        op: &'static str,
        /// Row of the offending target.
        row: usize,
        /// The offending target value.
        target: usize,
        /// Number of classes (size of the class axis).
        n_classes: usize,
    },
    /// The number of targets differs from the number of rows of the logits.
    #[error("{op}: {n_targets} targets for logits of shape {logits_shape:?}")]
    TargetCount {
        /// The operation that failed.
        op: &'static str,
        /// Number of targets given.
        n_targets: usize,
        /// Shape of the logits.
        logits_shape: Vec<usize>,
    },
    /// A probability lies outside its allowed range.
    #[error("{op}: probability {p} is outside [0, 1)")]
    BadProbability {
        /// The operation that failed.
        op: &'static str,
        /// The offending value.
        p: f64,
    },
    /// Data does not fit the shape it is meant to have.
    #[error("{op}: {len} values do not fill shape {shape:?}")]
    ShapeData {
        /// The operation that failed.
        op: &'static str,
        /// Number of values given.
        len: usize,
        /// The shape asked for.
        shape: Vec<usize>,
    },
    /// An index into an axis is out of range.
    #[error("{op}: index {index} is out of range for axis {axis} of length {len}")]
    IndexOutOfRange {
        /// The operation that failed.
        op: &'static str,
        /// The offending index.
        index: usize,
        /// The axis indexed.
        axis: usize,
        /// Length of that axis.
        len: usize,
    },
    /// The operating system refused an operation on the file.
    #[error("{path}: {op} failed: {message}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// What was being done (open, create, write, sync, rename, ...).
        op: &'static str,
        /// The operating system's message.
        message: String,
    },
    /// The file is not a valid `.npz` archive or one of its arrays is not a valid `.npy` entry.
    #[error("{path}: array '{array}': {message}")]
    Format {
        /// The file involved.
        path: PathBuf,
        /// The array entry, or an empty string for the archive itself.
        array: String,
        /// What was wrong.
        message: String,
    },
    /// An array the caller needs is not in the file.
    #[error("{path}: array '{array}' is missing")]
    Missing {
        /// The file involved.
        path: PathBuf,
        /// The missing array.
        array: String,
    },
    /// The file holds arrays nobody asked for (a checkpoint of a different model, say).
    #[error("{path}: unexpected arrays {}", list_names(arrays))]
    Extra {
        /// The file involved.
        path: PathBuf,
        /// Names of the arrays that were left over.
        arrays: Vec<String>,
    },
    /// An array has a different shape than the caller expects.
    #[error("{path}: array '{array}' has shape {found:?}, expected {expected:?}")]
    WrongShape {
        /// The file involved.
        path: PathBuf,
        /// The offending array.
        array: String,
        /// The shape the caller asked for.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// An array has a different element type than the caller expects.
    #[error("{path}: array '{array}' has dtype {found}, expected {expected}")]
    WrongDType {
        /// The file involved.
        path: PathBuf,
        /// The offending array.
        array: String,
        /// The dtype the caller asked for (`float32`, `float64`, `int64`).
        expected: &'static str,
        /// The dtype in the file.
        found: String,
    },
    /// Two arrays were given the same name.
    #[error("array '{array}' is given twice")]
    Duplicate {
        /// The repeated name.
        array: String,
    },
    /// A value that must be finite (a loaded parameter, say) is NaN or infinite.
    #[error("{path}: array '{array}' holds a non-finite value at flat index {index}")]
    NonFinite {
        /// The file involved.
        path: PathBuf,
        /// The offending array.
        array: String,
        /// Flat (row-major) index of the first non-finite value.
        index: usize,
    },
}

/// At most five names, each cut as [`csgn_fs::excerpt`] cuts a token, and how many more.
fn list_names(names: &[String]) -> String {
    let shown: Vec<String> = names.iter().take(5).map(|n| format!("'{}'", csgn_fs::excerpt(n))).collect();
    match names.len().saturating_sub(shown.len()) {
        0 => shown.join(", "),
        more => format!("{} and {more} more", shown.join(", ")),
    }
}
