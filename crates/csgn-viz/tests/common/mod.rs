//! Shared by the csgn-viz tests: a temporary folder, and the scene of the view tests (a 1.7 m NTU-25
//! figure walking 10 m and one standing still metres away).

#![allow(dead_code)]

use std::path::PathBuf;

use csgn_viz::{Camera, Projection, UpAxis};
use ndarray::Array3;

/// A fresh temporary folder, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// `csgn-viz-<name>-<pid>` in the system's temporary folder, emptied.
    pub fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("csgn-viz-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The figure's height in metres.
pub const FIGURE_HEIGHT: f32 = 1.7;

/// The NTU-25 rest pose scaled to a `FIGURE_HEIGHT` figure standing with its feet at y = 0, facing +z,
/// its legs and arms swinging, its root at `root(t)` (x, z) in frame t.
pub fn figure(n_frames: usize, root: impl Fn(usize) -> [f32; 2]) -> Array3<f32> {
    let rest = csgn_viz::layout::ntu25_rest_pose_2d();
    let (top, bottom) = (rest[[3, 1]], rest[[15, 1]]);
    let k = FIGURE_HEIGHT / (top - bottom);
    let left_leg = [13usize, 14, 15];
    let right_leg = [17usize, 18, 19];
    let left_arm = [5usize, 6, 7, 21, 22];
    let right_arm = [9usize, 10, 11, 23, 24];
    Array3::from_shape_fn((3, n_frames, 25), |(c, t, v)| {
        let phase = (0.3 * t as f32).sin();
        let swing = if left_leg.contains(&v) || right_arm.contains(&v) {
            0.25 * phase
        } else if right_leg.contains(&v) || left_arm.contains(&v) {
            -0.25 * phase
        } else {
            0.0
        };
        let [x, z] = root(t);
        match c {
            0 => x + k * rest[[v, 0]],
            1 => k * (rest[[v, 1]] - bottom),
            _ => z + swing,
        }
    })
}

/// A figure walking 10 m along +x in `n_frames` frames, 3 m in front of the origin.
pub fn walker(n_frames: usize) -> Array3<f32> {
    figure(n_frames, |t| [-5.0 + 10.0 * t as f32 / (n_frames - 1) as f32, -3.0])
}

/// A figure standing still at (x, z) = (1.5, -6), away from the walker (a camera offset).
pub fn stander(n_frames: usize) -> Array3<f32> {
    figure(n_frames, |_| [1.5, -6.0])
}

/// The camera of the scene: in front, 10 degrees up, perspective.
pub fn camera() -> Camera {
    Camera {
        azimuth_deg: 0.0,
        elevation_deg: 10.0,
        projection: Projection::Perspective { distance: 4.0 },
        up: UpAxis::Y,
    }
}
