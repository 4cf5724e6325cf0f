//! The NTU RGB+D (Kinect v2) 25-joint skeleton: joint order, names and parents (Shahroudy et al.,
//! CVPR 2016, Figure 1; the parent list of the authors' viewer, github.com/shahroudy/NTURGB-D).
//!
//! Indices are 0-based (the dataset's 1-based index minus one).

/// The number of joints of the NTU skeleton.
pub const N_JOINTS: usize = 25;

/// Joint names in NTU order: the one table of csgn-graph.
pub use csgn_graph::NTU25_JOINT_NAMES as JOINT_NAMES;

/// The parent of each joint (the dataset authors' wiring, hand tip and thumb on the hand); the root
/// SpineBase has none.
pub const PARENTS: [Option<usize>; N_JOINTS] = [
    None,
    Some(0),
    Some(20),
    Some(2),
    Some(20),
    Some(4),
    Some(5),
    Some(6),
    Some(20),
    Some(8),
    Some(9),
    Some(10),
    Some(0),
    Some(12),
    Some(13),
    Some(14),
    Some(0),
    Some(16),
    Some(17),
    Some(18),
    Some(1),
    Some(7),
    Some(7),
    Some(11),
    Some(11),
];

/// The centre joint used for spatial partitioning: SpineShoulder.
pub const CENTRE: usize = 20;

/// The joint data are centred on: SpineBase.
pub const SPINE_BASE: usize = 0;

/// Named joint indices, so code reads `joint::L_KNEE` rather than `13`.
pub mod joint {
    /// SpineBase (the root).
    pub const SPINE_BASE: usize = 0;
    /// SpineMid.
    pub const SPINE_MID: usize = 1;
    /// Neck.
    pub const NECK: usize = 2;
    /// Head.
    pub const HEAD: usize = 3;
    /// Left shoulder.
    pub const L_SHOULDER: usize = 4;
    /// Left elbow.
    pub const L_ELBOW: usize = 5;
    /// Left wrist.
    pub const L_WRIST: usize = 6;
    /// Left hand.
    pub const L_HAND: usize = 7;
    /// Right shoulder.
    pub const R_SHOULDER: usize = 8;
    /// Right elbow.
    pub const R_ELBOW: usize = 9;
    /// Right wrist.
    pub const R_WRIST: usize = 10;
    /// Right hand.
    pub const R_HAND: usize = 11;
    /// Left hip.
    pub const L_HIP: usize = 12;
    /// Left knee.
    pub const L_KNEE: usize = 13;
    /// Left ankle.
    pub const L_ANKLE: usize = 14;
    /// Left foot.
    pub const L_FOOT: usize = 15;
    /// Right hip.
    pub const R_HIP: usize = 16;
    /// Right knee.
    pub const R_KNEE: usize = 17;
    /// Right ankle.
    pub const R_ANKLE: usize = 18;
    /// Right foot.
    pub const R_FOOT: usize = 19;
    /// SpineShoulder (the centre joint).
    pub const SPINE_SHOULDER: usize = 20;
    /// Left hand tip.
    pub const L_HAND_TIP: usize = 21;
    /// Left thumb.
    pub const L_THUMB: usize = 22;
    /// Right hand tip.
    pub const R_HAND_TIP: usize = 23;
    /// Right thumb.
    pub const R_THUMB: usize = 24;
}

/// The bones of the NTU skeleton as `(child, parent)` pairs, 24 of them.
pub fn bones() -> impl Iterator<Item = (usize, usize)> {
    PARENTS.iter().enumerate().filter_map(|(child, parent)| parent.map(|p| (child, p)))
}

/// A topological order of the joints (every parent before its children), computed once.
pub fn topological_order() -> [usize; N_JOINTS] {
    let mut order = [0usize; N_JOINTS];
    let mut placed = [false; N_JOINTS];
    let mut filled = 0;
    while filled < N_JOINTS {
        for j in 0..N_JOINTS {
            if !placed[j] && PARENTS[j].is_none_or(|p| placed[p]) {
                placed[j] = true;
                order[filled] = j;
                filled += 1;
            }
        }
    }
    order
}
