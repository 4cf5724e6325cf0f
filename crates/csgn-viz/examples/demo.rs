//! Writes every kind of picture for a made-up NTU-25 motion (arms waving over the rest pose) into a
//! folder, to look at: `cargo run -p csgn-viz --example demo -- OUT_DIR`.

use std::path::PathBuf;

use anyhow::Result;
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_viz::curves::{CurveOptions, Series, write_curves_svg};
use csgn_viz::gif::{GifOptions, write_gif};
use csgn_viz::html::{PlayerOptions, write_player};
use csgn_viz::layout::ntu25_rest_pose_2d;
use csgn_viz::pyramid::{PyramidOptions, write_pyramid_svg};
use csgn_viz::strip::{StripOptions, write_strip_png};
use csgn_viz::{Camera, Panel};
use ndarray::Array3;

/// The rest pose with both forearms waving at `speed` radians per frame, facing the Kinect (z = 3 m).
fn wave(n_frames: usize, speed: f32) -> Array3<f32> {
    let rest = ntu25_rest_pose_2d();
    let hands = [5usize, 6, 7, 21, 22, 9, 10, 11, 23, 24];
    Array3::from_shape_fn((3, n_frames, 25), |(c, t, v)| {
        let lift = if hands.contains(&v) { 0.25 * (speed * t as f32).sin().abs() } else { 0.0 };
        match c {
            0 => rest[[v, 0]],
            1 => rest[[v, 1]] + lift,
            _ => 3.0 - 0.3 * lift,
        }
    })
}

fn main() -> Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "target/viz-demo".into()));
    std::fs::create_dir_all(&out)?;
    let skeleton = Skeleton::ntu25();
    let (a, b) = (wave(90, 0.1), wave(90, 0.17));
    let panels = [Panel::new("real", a.view(), &skeleton)?, Panel::new("generated #1", b.view(), &skeleton)?];
    let camera = Camera::new(150.0, 15.0);
    let gif = write_gif(&out.join("demo.gif"), &panels, &GifOptions { camera, ..GifOptions::default() })?;
    println!("demo.gif: {gif:?}");
    let strip =
        write_strip_png(&out.join("demo.png"), &panels, &StripOptions { camera, ..StripOptions::default() })?;
    println!("demo.png: {strip:?}");
    let player =
        write_player(&out.join("demo.html"), &panels, &PlayerOptions { camera, ..PlayerOptions::default() })?;
    println!("demo.html: {player:?}");
    let pyramid = GraphPyramid::build(&skeleton);
    let pyr = write_pyramid_svg(
        &out.join("pyramid.svg"),
        &pyramid,
        &skeleton,
        ntu25_rest_pose_2d().view(),
        &PyramidOptions::default(),
    )?;
    println!("pyramid.svg: {pyr:?}");
    let loss =
        Series { name: "loss".into(), points: (1..=100).map(|s| (s as f64, 1.0 / s as f64)).collect() };
    let w = Series {
        name: "wasserstein".into(),
        points: (1..=100).map(|s| (s as f64, (s as f64).ln())).collect(),
    };
    let curves = write_curves_svg(&out.join("curves.svg"), &[loss, w], &CurveOptions::default())?;
    println!("curves.svg: {curves:?}");
    Ok(())
}
