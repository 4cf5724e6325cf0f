//! The one error type of the crate.

/// Everything that can be wrong with a user-given skeleton, a skeleton spec or a deserialised pyramid.
///
/// Every variant names the skeleton and the joint, edge or field involved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GraphError {
    /// The skeleton has no joints.
    #[error("skeleton `{sk}`: it has no joints", sk = csgn_fs::excerpt(.skeleton))]
    Empty {
        /// Name of the skeleton.
        skeleton: String,
    },
    /// A per-joint list (the parent list) does not have one entry per joint.
    #[error(
        "skeleton `{sk}`: `{what}` has {found} entries, expected {expected} (one per joint)",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    LengthMismatch {
        /// Name of the skeleton.
        skeleton: String,
        /// The list that has the wrong length.
        what: &'static str,
        /// The number of joints.
        expected: usize,
        /// The length found.
        found: usize,
    },
    /// A joint index is not smaller than the number of joints.
    #[error(
        "skeleton `{sk}`: {context} refers to joint index {index}, but there are only {n_joints} joints",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    JointOutOfRange {
        /// Name of the skeleton.
        skeleton: String,
        /// Where the index occurs, e.g. "edge 3" or "parent of joint 7".
        context: String,
        /// The offending index.
        index: usize,
        /// The number of joints.
        n_joints: usize,
    },
    /// A joint name used in a spec is not among the joint names.
    #[error(
        "skeleton `{sk}`: {context} refers to unknown joint `{nm}`",
        sk = csgn_fs::excerpt(.skeleton),
        nm = csgn_fs::excerpt(.name),
    )]
    UnknownJoint {
        /// Name of the skeleton.
        skeleton: String,
        /// Where the name occurs, e.g. "edge 3".
        context: String,
        /// The unknown name.
        name: String,
    },
    /// Two joints have the same name.
    #[error(
        "skeleton `{sk}`: joints {first} and {second} are both named `{nm}`",
        sk = csgn_fs::excerpt(.skeleton),
        nm = csgn_fs::excerpt(.name),
    )]
    DuplicateJoint {
        /// Name of the skeleton.
        skeleton: String,
        /// The repeated name.
        name: String,
        /// Index of the first joint with that name.
        first: usize,
        /// Index of the second joint with that name.
        second: usize,
    },
    /// A joint has an empty name.
    #[error("skeleton `{sk}`: joint {index} has an empty name", sk = csgn_fs::excerpt(.skeleton))]
    EmptyJointName {
        /// Name of the skeleton.
        skeleton: String,
        /// Index of the joint.
        index: usize,
    },
    /// An edge joins a joint to itself (or a joint is its own parent).
    #[error(
        "skeleton `{sk}`: {context} joins joint {joint} (`{nm}`) to itself",
        sk = csgn_fs::excerpt(.skeleton),
        nm = csgn_fs::excerpt(.name),
    )]
    SelfLoop {
        /// Name of the skeleton.
        skeleton: String,
        /// Which edge or parent entry, e.g. "edge 4".
        context: String,
        /// The joint index.
        joint: usize,
        /// The joint name.
        name: String,
    },
    /// The same undirected edge is given twice.
    #[error(
        "skeleton `{sk}`: {context} joins joints {a} and {b}, which {first_context} already joins",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    DuplicateEdge {
        /// Name of the skeleton.
        skeleton: String,
        /// The repeating edge, e.g. "edge 9".
        context: String,
        /// The edge that came first, e.g. "edge 2".
        first_context: String,
        /// Smaller joint index of the edge.
        a: usize,
        /// Larger joint index of the edge.
        b: usize,
    },
    /// Some joint cannot be reached from joint 0.
    #[error(
        "skeleton `{sk}`: the graph is disconnected: joint {joint} (`{nm}`) cannot be reached from joint 0 \
         ({n_reached} of {n_joints} joints reached)",
        sk = csgn_fs::excerpt(.skeleton),
        nm = csgn_fs::excerpt(.name),
    )]
    Disconnected {
        /// Name of the skeleton.
        skeleton: String,
        /// The first joint (by index) that joint 0 cannot reach.
        joint: usize,
        /// Its name.
        name: String,
        /// How many joints joint 0 reaches (itself included).
        n_reached: usize,
        /// The number of joints.
        n_joints: usize,
    },
    /// The centre joint is not a joint of the skeleton.
    #[error(
        "skeleton `{sk}`: centre `{ce}` is not a joint (there are {n_joints} joints)",
        sk = csgn_fs::excerpt(.skeleton),
        ce = csgn_fs::excerpt(.centre),
    )]
    CentreNotAJoint {
        /// Name of the skeleton.
        skeleton: String,
        /// The centre as given (an index or a name).
        centre: String,
        /// The number of joints.
        n_joints: usize,
    },
    /// A parent list does not have exactly one root.
    #[error(
        "skeleton `{sk}`: the parent list has {n_roots} roots, a tree has exactly one",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    RootCount {
        /// Name of the skeleton.
        skeleton: String,
        /// How many entries say "no parent".
        n_roots: usize,
    },
    /// A spec's parent entry is a negative number other than -1.
    #[error(
        "skeleton `{sk}`: parent of joint {joint} is {value}; use -1 (or null in JSON) for the root",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    BadParent {
        /// Name of the skeleton.
        skeleton: String,
        /// The joint whose parent entry is wrong.
        joint: usize,
        /// The entry.
        value: i64,
    },
    /// A spec gives both `edges` and `parents`.
    #[error(
        "skeleton `{sk}`: the spec gives both `edges` and `parents`; give exactly one of them",
        sk = csgn_fs::excerpt(.skeleton),
    )]
    EdgesAndParents {
        /// Name of the skeleton.
        skeleton: String,
    },
    /// The skeleton has more joints than [`crate::MAX_JOINTS`].
    #[error(
        "skeleton `{sk}`: it has {n_joints} joints, more than the {max} a skeleton may have (the graph \
         convolutions hold dense joint-by-joint matrices)",
        sk = csgn_fs::excerpt(.skeleton)
    )]
    TooManyJoints {
        /// Name of the skeleton.
        skeleton: String,
        /// The number of joints given.
        n_joints: usize,
        /// The limit.
        max: usize,
    },
    /// The skeleton has more bones than [`crate::MAX_EDGES`].
    #[error(
        "skeleton `{sk}`: it has {n_edges} bones, more than the {max} a skeleton may have (a body's \
         graph is sparse: a tree of N joints has N - 1 bones)",
        sk = csgn_fs::excerpt(.skeleton)
    )]
    TooManyEdges {
        /// Name of the skeleton.
        skeleton: String,
        /// The number of edges given.
        n_edges: usize,
        /// The limit.
        max: usize,
    },
    /// A spec string is not valid JSON or TOML, or does not have the spec's fields.
    #[error("cannot parse skeleton spec as {format}: {message}")]
    Parse {
        /// "JSON" or "TOML".
        format: &'static str,
        /// The parser's message on one line, with the line (and for JSON the column), its quoted
        /// tokens cut by [`csgn_fs::shorten_tokens`].
        message: String,
    },
    /// A skeleton could not be written as JSON or TOML.
    #[error("cannot write skeleton `{sk}` as {format}: {message}", sk = csgn_fs::excerpt(.skeleton))]
    Write {
        /// Name of the skeleton.
        skeleton: String,
        /// "JSON" or "TOML".
        format: &'static str,
        /// The serialiser's message.
        message: String,
    },
    /// A deserialised pyramid level, on its own, is inconsistent.
    #[error("invalid pyramid level: {reason}")]
    InvalidLevel {
        /// What is wrong.
        reason: String,
    },
    /// A deserialised pyramid is inconsistent.
    #[error("invalid pyramid level {level}: {reason}")]
    InvalidPyramid {
        /// The level index.
        level: usize,
        /// What is wrong.
        reason: String,
    },
}
