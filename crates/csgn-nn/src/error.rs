//! The one error type of csgn-nn for data-dependent failures.

/// Errors from data that a caller passes in (class targets, probabilities, shapes of user data).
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
}
