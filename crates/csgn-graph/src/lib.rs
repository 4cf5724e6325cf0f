//! Skeleton graphs for csgn-rs: the skeletons CSGN generates, the graph pyramid it upsamples along
//! (paper section 3.2, Figure 4), and the dense graph operators its layers use.
//!
//! - [`Skeleton`]: named joints, undirected bones, an optional parent list and a centre joint. Built in:
//!   [`Skeleton::ntu25`] (official Kinect parents) and [`Skeleton::ntu25_stgcn_hands`] (the ST-GCN hand
//!   wiring); user skeletons from parents, from edges, or from a JSON/TOML [`SkeletonSpec`].
//! - [`GraphPyramid`]: the leaf-first greedy coarsening of the paper's section 3.2 (Figure 4), 25 -> 11 -> 5 -> 1 on NTU,
//!   with upsampling ([`GraphPyramid::upsample_matrix`]) and downsampling
//!   ([`GraphPyramid::downsample_matrix`]) matrices between consecutive levels and the neighbourhood
//!   lists that spatially-varying convolutions index by.
//! - ST-GCN partition tensors (K, V, V) for the [`PartitionStrategy`] uniform, distance and spatial, with
//!   [`HopCompat::StgcnCompat`] reproducing the reference code's hop distances.
//! - Graphviz DOT text of skeletons and pyramid levels.
//!
//! All operators are `f64` ndarray matrices; [`to_f32`] converts any of them. The crate does no I/O.
//!
//! ```
//! use csgn_graph::{DownsampleMode, GraphPyramid, HopCompat, PartitionStrategy, Skeleton};
//!
//! let skeleton = Skeleton::ntu25();
//! let pyramid = GraphPyramid::build(&skeleton);
//! assert_eq!(pyramid.sizes(), vec![25, 11, 5, 1]);
//!
//! // Kept joints of level 1, as 0-based indices of the original joints.
//! assert_eq!(pyramid.level(1).kept(), &[0, 2, 5, 7, 9, 11, 13, 14, 17, 18, 20]);
//!
//! // Upsampling level 1 to level 0 preserves constants; select-downsampling undoes it.
//! let up = pyramid.upsample_matrix(0);
//! let down = pyramid.downsample_matrix(0, DownsampleMode::Select);
//! assert_eq!(up.shape(), &[25, 11]);
//! assert!(up.rows().into_iter().all(|row| (row.sum() - 1.0).abs() < 1e-12));
//! assert_eq!(down.dot(&up), ndarray::Array2::<f64>::eye(11));
//!
//! // The ST-GCN spatial partition: K = 3 subsets of the normalised adjacency A D^-1.
//! let a = skeleton.partition(PartitionStrategy::Spatial, HopCompat::TrueDistance);
//! assert_eq!(a.shape(), &[3, 25, 25]);
//! ```

mod dot;
mod error;
mod graph_util;
mod partition;
mod pyramid;
mod skeleton;
pub mod spec;

use ndarray::{Array, Dimension};

pub use error::GraphError;
pub use partition::{HopCompat, PartitionStrategy};
pub use pyramid::{DownsampleMode, GraphPyramid, PyramidLevel};
pub use skeleton::{MAX_EDGES, MAX_JOINTS, NTU25_CENTRE, NTU25_JOINT_NAMES, NTU25_PARENTS_1BASED, Skeleton};
pub use spec::{JointRef, ParentRef, SkeletonSpec};

/// Converts an operator (any dimension) from `f64` to `f32`, e.g. for the training code.
pub fn to_f32<D: Dimension>(a: &Array<f64, D>) -> Array<f32, D> {
    a.mapv(|x| x as f32)
}
