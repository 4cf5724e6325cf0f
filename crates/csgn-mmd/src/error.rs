//! The one error type of the crate.

/// Everything that can be wrong with an MMD file, a model, a motion or user data given to the crate.
///
/// File errors name the file, the section, the record and the field involved.
#[derive(Debug, thiserror::Error)]
pub enum MmdError {
    /// A file could not be read or written.
    #[error("{file}: {op} failed: {source}")]
    Io {
        /// The file (or folder) involved.
        file: String,
        /// What was being done, e.g. "read" or "create".
        op: &'static str,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file ends inside a record.
    #[error(
        "{file}: truncated in section `{section}`, {record}, field `{field}`: needs {needed} bytes at offset {offset}, but the file has {len}"
    )]
    Truncated {
        /// The file involved.
        file: String,
        /// The section being read, e.g. "bones".
        section: &'static str,
        /// The record being read, e.g. "record 17" or "count".
        record: String,
        /// The field being read, e.g. "position".
        field: &'static str,
        /// The byte offset at which the field starts.
        offset: usize,
        /// The number of bytes the field needs.
        needed: usize,
        /// The length of the file.
        len: usize,
    },
    /// The file does not start with the magic bytes of its format.
    #[error("{file}: not a {format} file: expected magic {expected:?}, found {found:?}")]
    BadMagic {
        /// The file involved.
        file: String,
        /// The format expected, e.g. "PMD".
        format: &'static str,
        /// The magic bytes expected, as text.
        expected: String,
        /// The bytes found, as lossy text.
        found: String,
    },
    /// A record holds a value that is out of range or inconsistent.
    #[error("{file}: section `{section}`, {record}, field `{field}`: {message}")]
    Invalid {
        /// The file involved.
        file: String,
        /// The section, e.g. "IK chains".
        section: &'static str,
        /// The record, e.g. "record 3".
        record: String,
        /// The field, e.g. "parent".
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A bone the operation needs is not in the model.
    #[error("model `{model}`: has no bone named `{bone}` (needed for {purpose})")]
    MissingBone {
        /// The model's name.
        model: String,
        /// The bone name looked for.
        bone: String,
        /// What needs it, e.g. "the mmd46 joint set".
        purpose: &'static str,
    },
    /// A name cannot be stored in its fixed-size Shift-JIS field.
    #[error("name `{name}`: {message}")]
    BadName {
        /// The name involved.
        name: String,
        /// What is wrong (not encodable, too long).
        message: String,
    },
    /// User data has the wrong shape.
    #[error("{op}: `{what}` has shape {found:?}, expected {expected}")]
    Shape {
        /// The operation, e.g. "mmd46_to_vmd".
        op: &'static str,
        /// The argument involved.
        what: &'static str,
        /// The shape given.
        found: Vec<usize>,
        /// The shape expected, in words.
        expected: String,
    },
    /// User data holds a NaN or an infinity.
    #[error("{op}: `{what}` holds a non-finite value at {index:?}")]
    NonFinite {
        /// The operation.
        op: &'static str,
        /// The argument involved.
        what: &'static str,
        /// The index of the first non-finite value.
        index: Vec<usize>,
    },
    /// A motion is longer than the frame limit of [`crate::EvalOptions::max_frames`] (a corrupt frame number
    /// would otherwise ask for an enormous array).
    #[error(
        "motion `{motion}`: {n_frames} frames (last key at frame {last_frame}) exceed the limit of {max_frames}"
    )]
    TooManyFrames {
        /// The motion's name.
        motion: String,
        /// The number of frames the motion would have.
        n_frames: usize,
        /// Its last bone key frame.
        last_frame: u32,
        /// The limit.
        max_frames: usize,
    },
    /// A JSON index could not be written or read.
    #[error("{file}: JSON: {source}")]
    Json {
        /// The file involved.
        file: String,
        /// The serde_json error.
        #[source]
        source: serde_json::Error,
    },
    /// The mmd46 skeleton could not be built (a model whose bones do not form the expected tree).
    #[error("mmd46 skeleton: {0}")]
    Graph(#[from] csgn_graph::GraphError),
    /// An array file could not be read, or holds no usable mmd46 sequences (the message names it).
    #[error(transparent)]
    Data(#[from] csgn_data::DataError),
}

impl From<csgn_fs::WriteError> for MmdError {
    /// An atomic write that failed, as [`MmdError::Io`] on the target file.
    fn from(e: csgn_fs::WriteError) -> MmdError {
        MmdError::io(e.path.display().to_string(), e.op, e.source)
    }
}

impl MmdError {
    /// An I/O error on `file` during `op`.
    pub(crate) fn io(file: impl Into<String>, op: &'static str, source: std::io::Error) -> MmdError {
        MmdError::Io { file: file.into(), op, source }
    }
}
