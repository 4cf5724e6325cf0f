//! The one error type of the crate.

/// Everything that can be wrong with a user-given skeleton, a skeleton spec or a deserialised pyramid.
///
/// Every variant names the skeleton and the joint, edge or field involved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GraphError {
    /// The skeleton has no joints.
    #[error("skeleton `{skeleton}`: it has no joints")]
    Empty {
        /// Name of the skeleton.
        skeleton: String,
    },
    /// A per-joint list (the parent list) does not have one entry per joint.
    #[error("skeleton `{skeleton}`: `{what}` has {found} entries, expected {expected} (one per joint)")]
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
        "skeleton `{skeleton}`: {context} refers to joint index {index}, but there are only {n_joints} joints"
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
    #[error("skeleton `{skeleton}`: {context} refers to unknown joint `{name}`")]
    UnknownJoint {
        /// Name of the skeleton.
        skeleton: String,
        /// Where the name occurs, e.g. "edge 3".
        context: String,
        /// The unknown name.
        name: String,
    },
    /// Two joints have the same name.
    #[error("skeleton `{skeleton}`: joints {first} and {second} are both named `{name}`")]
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
    #[error("skeleton `{skeleton}`: joint {index} has an empty name")]
    EmptyJointName {
        /// Name of the skeleton.
        skeleton: String,
        /// Index of the joint.
        index: usize,
    },
    /// An edge joins a joint to itself (or a joint is its own parent).
    #[error("skeleton `{skeleton}`: {context} joins joint {joint} (`{name}`) to itself")]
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
    #[error("skeleton `{skeleton}`: {context} joins joints {a} and {b}, which {first_context} already joins")]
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
        "skeleton `{skeleton}`: the graph is disconnected: joint {joint} (`{name}`) cannot be reached from joint 0 \
         ({n_reached} of {n_joints} joints reached)"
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
    #[error("skeleton `{skeleton}`: centre `{centre}` is not a joint (there are {n_joints} joints)")]
    CentreNotAJoint {
        /// Name of the skeleton.
        skeleton: String,
        /// The centre as given (an index or a name).
        centre: String,
        /// The number of joints.
        n_joints: usize,
    },
    /// A parent list does not have exactly one root.
    #[error("skeleton `{skeleton}`: the parent list has {n_roots} roots, a tree has exactly one")]
    RootCount {
        /// Name of the skeleton.
        skeleton: String,
        /// How many entries say "no parent".
        n_roots: usize,
    },
    /// A spec's parent entry is a negative number other than -1.
    #[error(
        "skeleton `{skeleton}`: parent of joint {joint} is {value}; use -1 (or null in JSON) for the root"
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
    #[error("skeleton `{skeleton}`: the spec gives both `edges` and `parents`; give exactly one of them")]
    EdgesAndParents {
        /// Name of the skeleton.
        skeleton: String,
    },
    /// A spec string is not valid JSON or TOML, or does not have the spec's fields.
    #[error("cannot parse skeleton spec as {format}: {message}")]
    Parse {
        /// "JSON" or "TOML".
        format: &'static str,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A skeleton could not be written as JSON or TOML.
    #[error("cannot write skeleton `{skeleton}` as {format}: {message}")]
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
