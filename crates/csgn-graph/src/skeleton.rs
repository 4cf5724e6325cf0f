//! Skeleton graphs: joint names, undirected bone edges, an optional parent list and a centre joint.

use std::collections::HashMap;

use ndarray::Array3;
use serde::{Deserialize, Serialize};

use crate::dot::{dot_escape, write_dot};
use crate::partition::{HopCompat, PartitionStrategy, partition_tensor};
use crate::spec::SkeletonSpec;
use crate::{GraphError, graph_util};

/// NTU RGB+D (Kinect v2) joint names in the dataset's order (Shahroudy et al., CVPR 2016, Figure 1).
pub const NTU25_JOINT_NAMES: [&str; 25] = [
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "LShoulder",
    "LElbow",
    "LWrist",
    "LHand",
    "RShoulder",
    "RElbow",
    "RWrist",
    "RHand",
    "LHip",
    "LKnee",
    "LAnkle",
    "LFoot",
    "RHip",
    "RKnee",
    "RAnkle",
    "RFoot",
    "SpineShoulder",
    "LHandTip",
    "LThumb",
    "RHandTip",
    "RThumb",
];

/// The official NTU RGB+D parent list, 1-based, from the dataset authors' viewer (github.com/shahroudy/NTURGB-D).
/// Joint 1 (SpineBase) is the root; its entry (2) is not an edge of the tree.
pub const NTU25_PARENTS_1BASED: [usize; 25] =
    [2, 1, 21, 3, 21, 5, 6, 7, 21, 9, 10, 11, 1, 13, 14, 15, 1, 17, 18, 19, 2, 8, 8, 12, 12];

/// The NTU centre joint for partitioning, 0-based: joint 21 (SpineShoulder) in 1-based numbering.
pub const NTU25_CENTRE: usize = 20;

/// A skeleton graph: named joints joined by undirected edges, with a centre joint.
///
/// Invariants (checked by every constructor): at least one joint; unique, non-empty joint names; edges
/// between existing joints, without self-loops or repetitions; the graph is connected; the centre is a
/// joint. Joint indices are 0-based.
///
/// Serialises as a [`SkeletonSpec`] (joint names, edges by name, parents by name where present, centre
/// by name), and deserialisation validates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SkeletonSpec", into = "SkeletonSpec")]
pub struct Skeleton {
    name: String,
    joint_names: Vec<String>,
    edges: Vec<(usize, usize)>,
    parents: Option<Vec<Option<usize>>>,
    centre: usize,
    neighbours: Vec<Vec<usize>>,
}

impl Skeleton {
    /// The NTU RGB+D 25-joint skeleton with the official Kinect parent list (github.com/shahroudy/NTURGB-D):
    /// hand tip and thumb both hang off the hand. Centre: SpineShoulder (index 20).
    pub fn ntu25() -> Skeleton {
        let parents = NTU25_PARENTS_1BASED
            .iter()
            .enumerate()
            .map(|(joint_idx, &parent_1based)| (joint_idx != 0).then(|| parent_1based - 1))
            .collect();
        Skeleton::from_parents("ntu25", ntu25_names(), parents, NTU25_CENTRE)
            .expect("the built-in NTU parent list is a valid tree")
    }

    /// The NTU RGB+D skeleton with the hand wiring of the ST-GCN code base: LHandTip-LThumb-LHand and
    /// RHandTip-RThumb-RHand chains (22-23, 23-8, 24-25, 25-12 in 1-based numbering) instead of tip and
    /// thumb both hanging off the hand. Centre: SpineShoulder (index 20).
    pub fn ntu25_stgcn_hands() -> Skeleton {
        let mut parents: Vec<Option<usize>> = NTU25_PARENTS_1BASED
            .iter()
            .enumerate()
            .map(|(joint_idx, &parent_1based)| (joint_idx != 0).then(|| parent_1based - 1))
            .collect();
        // 1-based: 22 -> 23, 23 -> 8, 24 -> 25, 25 -> 12.
        parents[21] = Some(22);
        parents[22] = Some(7);
        parents[23] = Some(24);
        parents[24] = Some(11);
        Skeleton::from_parents("ntu25-stgcn-hands", ntu25_names(), parents, NTU25_CENTRE)
            .expect("the built-in ST-GCN hand variant is a valid tree")
    }

    /// Tree from a parent list (None = root), e.g. from a BVH or MikuMikuDance hierarchy.
    ///
    /// `parents[j]` is the parent of joint `j`; exactly one entry must be `None`. Every other entry
    /// becomes the edge (j, parent). Fails on a wrong length, an out-of-range parent, a joint that is its
    /// own parent, a root count other than one, a cycle (which shows as a repeated edge or a
    /// disconnected graph) or a centre that is not a joint.
    pub fn from_parents(
        name: &str,
        joint_names: Vec<String>,
        parents: Vec<Option<usize>>,
        centre: usize,
    ) -> Result<Skeleton, GraphError> {
        check_names(name, &joint_names)?;
        if parents.len() != joint_names.len() {
            return Err(GraphError::LengthMismatch {
                skeleton: name.to_string(),
                what: "parents",
                expected: joint_names.len(),
                found: parents.len(),
            });
        }
        let n_roots = parents.iter().filter(|p| p.is_none()).count();
        if n_roots != 1 {
            return Err(GraphError::RootCount { skeleton: name.to_string(), n_roots });
        }
        let edges: Vec<(String, usize, usize)> = parents
            .iter()
            .enumerate()
            .filter_map(|(joint_idx, parent)| {
                parent.map(|p| (format!("parent of joint {joint_idx}"), joint_idx, p))
            })
            .collect();
        let (edges, neighbours) = check_graph(name, &joint_names, &edges, centre)?;
        Ok(Skeleton {
            name: name.to_string(),
            joint_names,
            edges,
            parents: Some(parents),
            centre,
            neighbours,
        })
    }

    /// Graph from an undirected edge list; each pair may be given in either order.
    ///
    /// Fails on out-of-range joints, self-loops, an edge given twice (in either orientation), a
    /// disconnected graph, no joints, duplicate or empty joint names, or a centre that is not a joint.
    pub fn from_edges(
        name: &str,
        joint_names: Vec<String>,
        edges: Vec<(usize, usize)>,
        centre: usize,
    ) -> Result<Skeleton, GraphError> {
        check_names(name, &joint_names)?;
        let edges: Vec<(String, usize, usize)> =
            edges.iter().enumerate().map(|(edge_idx, &(a, b))| (format!("edge {edge_idx}"), a, b)).collect();
        let (edges, neighbours) = check_graph(name, &joint_names, &edges, centre)?;
        Ok(Skeleton { name: name.to_string(), joint_names, edges, parents: None, centre, neighbours })
    }

    /// Parses a [`SkeletonSpec`] from a JSON string and validates it.
    pub fn from_json_str(s: &str) -> Result<Skeleton, GraphError> {
        SkeletonSpec::from_json_str(s)?.to_skeleton()
    }

    /// Parses a [`SkeletonSpec`] from a TOML string and validates it.
    pub fn from_toml_str(s: &str) -> Result<Skeleton, GraphError> {
        SkeletonSpec::from_toml_str(s)?.to_skeleton()
    }

    /// The skeleton as a [`SkeletonSpec`] (edges, parents and centre by joint name).
    pub fn to_spec(&self) -> SkeletonSpec {
        SkeletonSpec::from(self.clone())
    }

    /// The skeleton as a pretty-printed JSON spec; [`Skeleton::from_json_str`] reads it back.
    pub fn to_json_string(&self) -> Result<String, GraphError> {
        self.to_spec().to_json_string()
    }

    /// The skeleton as a TOML spec; [`Skeleton::from_toml_str`] reads it back.
    pub fn to_toml_string(&self) -> Result<String, GraphError> {
        self.to_spec().to_toml_string()
    }

    /// The skeleton's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of joints V.
    pub fn n_joints(&self) -> usize {
        self.joint_names.len()
    }

    /// Joint names, indexed by joint.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// The index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_names.iter().position(|n| n == name)
    }

    /// Undirected edges, each once, as `(a, b)` with `a < b`, sorted ascending (by `a`, then `b`).
    /// For a tree built from parents, `(a, b)` is the parent-child pair in index order; use
    /// [`Skeleton::parents`] for the direction.
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }

    /// The parent list (None = root) for skeletons built from parents; None for edge-list graphs.
    pub fn parents(&self) -> Option<&[Option<usize>]> {
        self.parents.as_deref()
    }

    /// The centre joint used by the spatial partition (index into the joints).
    pub fn centre(&self) -> usize {
        self.centre
    }

    /// Neighbours of a joint in ascending index order.
    ///
    /// # Panics
    /// If `joint_idx >= n_joints()`.
    pub fn neighbours(&self, joint_idx: usize) -> &[usize] {
        assert!(
            joint_idx < self.n_joints(),
            "Skeleton::neighbours: joint index {joint_idx} out of range for {} joints",
            self.n_joints()
        );
        &self.neighbours[joint_idx]
    }

    /// Per joint: itself first, then its neighbours in ascending index order.
    pub fn neighbourhoods(&self) -> Vec<Vec<usize>> {
        graph_util::neighbourhoods(&self.neighbours)
    }

    /// ST-GCN partition tensor (K, V, V) of the full skeleton, indexed `[k, v_in, w_out]`; the same as
    /// `GraphPyramid::build(self).level(0).partition(strategy, compat)` (ST-GCN, Yan et al., AAAI 2018).
    pub fn partition(&self, strategy: PartitionStrategy, compat: HopCompat) -> Array3<f64> {
        partition_tensor(&self.neighbours, self.centre, strategy, compat)
    }

    /// Graphviz DOT text of the skeleton: one node per joint (labelled with its index and name; the
    /// centre drawn as a double circle) and one `--` line per edge.
    pub fn to_dot(&self) -> String {
        let labels: Vec<String> = self
            .joint_names
            .iter()
            .enumerate()
            .map(|(joint_idx, joint_name)| format!("{joint_idx}: {joint_name}"))
            .collect();
        write_dot(&dot_escape(&self.name), &labels, &self.edges, self.centre)
    }
}

fn ntu25_names() -> Vec<String> {
    NTU25_JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}

/// The most joints a skeleton may have. Every pyramid level holds dense `K x V x V` partition
/// matrices and the resampling matrices between levels are dense too, so memory and time grow with
/// the square of the joint count: at 1024 joints one level's partition takes 25 MB. Body skeletons
/// have 15-150 joints (NTU RGB+D 25, a BVH with fingers about 70, the MMD rig 46).
pub const MAX_JOINTS: usize = 1024;

/// The most bones (edges) a skeleton may have: twice [`MAX_JOINTS`]. A body's graph is sparse (a tree
/// of N joints has N - 1 bones); a dense graph makes every coarsening step of the pyramid join
/// cliques, which takes time of the cube of the joint count.
pub const MAX_EDGES: usize = 2 * MAX_JOINTS;

/// Non-empty joint list with unique, non-empty names.
pub(crate) fn check_names(skeleton: &str, joint_names: &[String]) -> Result<(), GraphError> {
    if joint_names.is_empty() {
        return Err(GraphError::Empty { skeleton: skeleton.to_string() });
    }
    if joint_names.len() > MAX_JOINTS {
        return Err(GraphError::TooManyJoints {
            skeleton: skeleton.to_string(),
            n_joints: joint_names.len(),
            max: MAX_JOINTS,
        });
    }
    let mut seen: HashMap<&str, usize> = HashMap::with_capacity(joint_names.len());
    for (index, joint_name) in joint_names.iter().enumerate() {
        if joint_name.is_empty() {
            return Err(GraphError::EmptyJointName { skeleton: skeleton.to_string(), index });
        }
        if let Some(&first) = seen.get(joint_name.as_str()) {
            return Err(GraphError::DuplicateJoint {
                skeleton: skeleton.to_string(),
                name: joint_name.clone(),
                first,
                second: index,
            });
        }
        seen.insert(joint_name, index);
    }
    Ok(())
}

/// Checks the edges (given with a context string for messages) and the centre, and returns the
/// normalised sorted edge list and the sorted neighbour lists.
#[allow(clippy::type_complexity)]
fn check_graph(
    skeleton: &str,
    joint_names: &[String],
    edges: &[(String, usize, usize)],
    centre: usize,
) -> Result<(Vec<(usize, usize)>, Vec<Vec<usize>>), GraphError> {
    let n_joints = joint_names.len();
    if edges.len() > MAX_EDGES {
        return Err(GraphError::TooManyEdges {
            skeleton: skeleton.to_string(),
            n_edges: edges.len(),
            max: MAX_EDGES,
        });
    }
    let mut first_seen: HashMap<(usize, usize), &str> = HashMap::with_capacity(edges.len());
    let mut normalised = Vec::with_capacity(edges.len());
    for (context, a, b) in edges {
        for &index in [a, b] {
            if index >= n_joints {
                return Err(GraphError::JointOutOfRange {
                    skeleton: skeleton.to_string(),
                    context: context.clone(),
                    index,
                    n_joints,
                });
            }
        }
        if a == b {
            return Err(GraphError::SelfLoop {
                skeleton: skeleton.to_string(),
                context: context.clone(),
                joint: *a,
                name: joint_names[*a].clone(),
            });
        }
        let key = ((*a).min(*b), (*a).max(*b));
        if let Some(first_context) = first_seen.get(&key) {
            return Err(GraphError::DuplicateEdge {
                skeleton: skeleton.to_string(),
                context: context.clone(),
                first_context: first_context.to_string(),
                a: key.0,
                b: key.1,
            });
        }
        first_seen.insert(key, context);
        normalised.push(key);
    }
    if centre >= n_joints {
        return Err(GraphError::CentreNotAJoint {
            skeleton: skeleton.to_string(),
            centre: centre.to_string(),
            n_joints,
        });
    }
    normalised.sort_unstable();
    let neighbours = graph_util::neighbour_lists(n_joints, &normalised);
    let reached = graph_util::reachable_from(&neighbours, 0);
    if let Some(joint) = reached.iter().position(|&r| !r) {
        return Err(GraphError::Disconnected {
            skeleton: skeleton.to_string(),
            joint,
            name: joint_names[joint].clone(),
            n_reached: reached.iter().filter(|&&r| r).count(),
            n_joints,
        });
    }
    Ok((normalised, neighbours))
}
