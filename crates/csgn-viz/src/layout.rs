//! 2D joint positions for pictures of a graph: the NTU-25 rest pose and a tree layout for any skeleton.

use csgn_graph::Skeleton;
use ndarray::Array2;

/// A front view of the NTU RGB+D 25-joint rest pose, `(25, 2)`: x to the viewer's right (the subject's
/// left), y up, metres, spine base at the origin. Joint order as `Skeleton::ntu25`.
pub fn ntu25_rest_pose_2d() -> Array2<f32> {
    const XY: [[f32; 2]; 25] = [
        [0.0, 0.0],     // SpineBase
        [0.0, 0.28],    // SpineMid
        [0.0, 0.56],    // Neck
        [0.0, 0.70],    // Head
        [0.18, 0.48],   // LShoulder
        [0.24, 0.22],   // LElbow
        [0.28, 0.0],    // LWrist
        [0.29, -0.06],  // LHand
        [-0.18, 0.48],  // RShoulder
        [-0.24, 0.22],  // RElbow
        [-0.28, 0.0],   // RWrist
        [-0.29, -0.06], // RHand
        [0.09, -0.02],  // LHip
        [0.10, -0.42],  // LKnee
        [0.10, -0.80],  // LAnkle
        [0.13, -0.86],  // LFoot
        [-0.09, -0.02], // RHip
        [-0.10, -0.42], // RKnee
        [-0.10, -0.80], // RAnkle
        [-0.13, -0.86], // RFoot
        [0.0, 0.50],    // SpineShoulder
        [0.31, -0.13],  // LHandTip
        [0.24, -0.09],  // LThumb
        [-0.31, -0.13], // RHandTip
        [-0.24, -0.09], // RThumb
    ];
    Array2::from_shape_fn((25, 2), |(joint_idx, c)| XY[joint_idx][c])
}

/// A layered tree layout of any skeleton, `(V, 2)`: breadth-first from the centre joint, depth going
/// down (y = -depth), leaves spread evenly along x in depth-first order and every other joint above the
/// mean of its children. Extra edges of a non-tree graph are ignored by the layout (they are still drawn).
pub fn tree_layout(skeleton: &Skeleton) -> Array2<f32> {
    let n_joints = skeleton.n_joints();
    let root = skeleton.centre();
    // Breadth-first spanning tree.
    let mut parent = vec![usize::MAX; n_joints];
    let mut depth = vec![0usize; n_joints];
    let mut order = vec![root];
    parent[root] = root;
    let mut head = 0;
    while head < order.len() {
        let v = order[head];
        head += 1;
        for &w in skeleton.neighbours(v) {
            if parent[w] == usize::MAX {
                parent[w] = v;
                depth[w] = depth[v] + 1;
                order.push(w);
            }
        }
    }
    let children: Vec<Vec<usize>> = (0..n_joints)
        .map(|v| order.iter().copied().filter(|&w| w != root && parent[w] == v).collect())
        .collect();
    let mut x = vec![0.0f32; n_joints];
    let mut next_leaf = 0.0f32;
    place(root, &children, &mut x, &mut next_leaf);
    let span = (next_leaf - 1.0).max(1.0);
    Array2::from_shape_fn(
        (n_joints, 2),
        |(v, c)| if c == 0 { x[v] / span } else { -(depth[v] as f32) * 0.25 },
    )
}

/// Depth-first placement: leaves get consecutive x, parents the mean of their children.
fn place(v: usize, children: &[Vec<usize>], x: &mut [f32], next_leaf: &mut f32) {
    if children[v].is_empty() {
        x[v] = *next_leaf;
        *next_leaf += 1.0;
        return;
    }
    for &w in &children[v] {
        place(w, children, x, next_leaf);
    }
    x[v] = children[v].iter().map(|&w| x[w]).sum::<f32>() / children[v].len() as f32;
}
