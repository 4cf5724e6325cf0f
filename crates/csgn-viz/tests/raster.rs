//! Cameras, animated GIFs and strips: known projections, decoded frames, bone pixels, NaN handling,
//! caps and determinism.

mod common;

use common::TempDir;
use csgn_graph::Skeleton;
use csgn_viz::gif::{GifOptions, GridLayout, gif_framing, write_gif};
use csgn_viz::strip::{StripOptions, strip_frames, write_strip_png};
use csgn_viz::{Camera, Panel, Projection, UpAxis, ViewFit, VizError, panel_colour};
use ndarray::{Array3, s};
use proptest::prelude::*;

/// A chain skeleton of `n` joints.
fn chain(n: usize) -> Skeleton {
    let names = (0..n).map(|j| format!("j{j}")).collect();
    let parents = (0..n).map(|j| j.checked_sub(1)).collect();
    Skeleton::from_parents("chain", names, parents, 0).unwrap()
}

/// Positions (3, T, V) from per-joint points, the same in every frame.
fn still(points: &[[f32; 3]], n_frames: usize) -> Array3<f32> {
    Array3::from_shape_fn((3, n_frames, points.len()), |(c, _, v)| points[v][c])
}

fn ortho(azimuth_deg: f64, elevation_deg: f64, up: UpAxis) -> Camera {
    Camera { azimuth_deg, elevation_deg, projection: Projection::Orthographic, up }
}

fn assert_near(found: [f32; 2], expected: [f32; 2]) {
    assert!(
        (found[0] - expected[0]).abs() < 1e-3 && (found[1] - expected[1]).abs() < 1e-3,
        "projected to {found:?}, expected {expected:?}"
    );
}

#[test]
fn known_points_project_where_the_camera_says() {
    let skeleton = chain(4);
    // A cross in the plane z = 0 around the origin: left, right, top, bottom.
    let points = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]];
    let positions = still(&points, 1);
    let panel = Panel::new("cross", positions.view(), &skeleton).unwrap();
    let fit =
        ViewFit::fit(ortho(0.0, 0.0, UpAxis::Y), std::slice::from_ref(&panel), 0..1, 100.0, 100.0, 10.0)
            .unwrap();
    assert_near(fit.project(points[0]).unwrap(), [10.0, 50.0]);
    assert_near(fit.project(points[1]).unwrap(), [90.0, 50.0]);
    assert_near(fit.project(points[2]).unwrap(), [50.0, 10.0]);
    assert_near(fit.project(points[3]).unwrap(), [50.0, 90.0]);
    assert_near(fit.project([0.0, 0.0, 0.0]).unwrap(), [50.0, 50.0]);
    // From behind (azimuth 180), left and right swap.
    let back = ViewFit::fit(ortho(180.0, 0.0, UpAxis::Y), &[panel], 0..1, 100.0, 100.0, 10.0).unwrap();
    assert_near(back.project(points[0]).unwrap(), [90.0, 50.0]);
    assert!(fit.project([f32::NAN, 0.0, 0.0]).is_none());
}

#[test]
fn azimuth_elevation_and_up_axis_turn_the_view() {
    let skeleton = chain(4);
    let points = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]];
    let positions = still(&points, 1);
    let panels = [Panel::new("p", positions.view(), &skeleton).unwrap()];
    // Azimuth 90: the viewer is on +x, so +z is on the left.
    let side = ViewFit::fit(ortho(90.0, 0.0, UpAxis::Y), &panels, 0..1, 100.0, 100.0, 10.0).unwrap();
    assert_near(side.project(points[0]).unwrap(), [10.0, 50.0]);
    assert_near(side.project(points[1]).unwrap(), [90.0, 50.0]);
    // Elevation 90 looks straight down: far (-z) is at the top, +y collapses onto the centre.
    let top = ViewFit::fit(ortho(0.0, 90.0, UpAxis::Y), &panels, 0..1, 100.0, 100.0, 10.0).unwrap();
    assert_near(top.project(points[1]).unwrap(), [50.0, 10.0]);
    assert_near(top.project(points[2]).unwrap(), [50.0, 50.0]);
    // With z up, +z is at the top of a front view.
    let z_up = ViewFit::fit(ortho(0.0, 0.0, UpAxis::Z), &panels, 0..1, 100.0, 100.0, 10.0).unwrap();
    assert_near(z_up.project(points[0]).unwrap(), [50.0, 10.0]);
}

#[test]
fn perspective_makes_near_things_larger() {
    let skeleton = chain(3);
    let points = [[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, 0.0]];
    let positions = still(&points, 1);
    let panels = [Panel::new("p", positions.view(), &skeleton).unwrap()];
    let camera = Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        projection: Projection::Perspective { distance: 3.0 },
        up: UpAxis::Y,
    };
    let fit = ViewFit::fit(camera, &panels, 0..1, 200.0, 200.0, 10.0).unwrap();
    let (near, far) = (fit.project(points[0]).unwrap(), fit.project(points[1]).unwrap());
    // Both are right of the centre's vertical line, the near one further right: x * eye / (eye - z).
    let centre_x = fit.project([0.0, 0.0, 0.0]).unwrap()[0];
    let (dn, df) = (near[0] - centre_x, far[0] - centre_x);
    let eye = 3.0 * fit.radius();
    let expected_ratio = ((eye + 1.0) / (eye - 1.0)) as f32;
    assert!((dn / df - expected_ratio).abs() < 1e-3, "ratio {} vs {expected_ratio}", dn / df);
}

#[test]
fn bad_inputs_are_errors_that_name_the_field() {
    let skeleton = chain(3);
    let wrong = Array3::<f32>::zeros((3, 5, 4));
    let err = Panel::new("generated #2", wrong.view(), &skeleton).unwrap_err();
    assert!(matches!(err, VizError::Shape { .. }));
    assert!(err.to_string().contains("generated #2"), "{err}");
    let positions = Array3::<f32>::zeros((3, 5, 3));
    let panels = [Panel::new("p", positions.view(), &skeleton).unwrap()];
    let dir = TempDir::new("bad");
    let path = dir.0.join("x.gif");
    for (options, field) in [
        (GifOptions { fps: 0.0, ..GifOptions::default() }, "fps"),
        (GifOptions { stride: 0, ..GifOptions::default() }, "stride"),
        (GifOptions { frames: Some(7..9), ..GifOptions::default() }, "frames"),
        (GifOptions { panel_width: 4, ..GifOptions::default() }, "panel_width"),
        (GifOptions { camera: Camera::new(0.0, 120.0), ..GifOptions::default() }, "elevation"),
    ] {
        let err = write_gif(&path, &panels, &options).unwrap_err();
        assert!(err.to_string().contains(field), "{err} should name {field}");
    }
    assert!(matches!(write_gif(&path, &[], &GifOptions::default()), Err(VizError::Empty(_))));
    let nan = Array3::from_elem((3, 5, 3), f32::NAN);
    let nan_panels = [Panel::new("nan", nan.view(), &skeleton).unwrap()];
    assert!(matches!(write_gif(&path, &nan_panels, &GifOptions::default()), Err(VizError::Empty(_))));
    assert!(!path.exists());
}

/// Decodes a GIF into RGBA frames.
fn decode_gif(path: &std::path::Path) -> (u16, u16, Vec<(u16, Vec<u8>)>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let mut frames = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.width, frame.height), (w, h), "every frame covers the picture");
        frames.push((frame.delay, frame.buffer.to_vec()));
    }
    (w, h, frames)
}

fn rgb_at(buffer: &[u8], width: u16, p: [f32; 2]) -> [u8; 3] {
    let (x, y) = (p[0].floor() as usize, p[1].floor() as usize);
    let i = 4 * (y * width as usize + x);
    [buffer[i], buffer[i + 1], buffer[i + 2]]
}

#[test]
fn gif_decodes_to_the_right_frames_and_size() {
    let skeleton = Skeleton::ntu25();
    let rest = csgn_viz::layout::ntu25_rest_pose_2d();
    let walk = |shift: f32, n_frames: usize| {
        Array3::from_shape_fn((3, n_frames, 25), |(c, t, v)| match c {
            0 => rest[[v, 0]] + shift * t as f32,
            1 => rest[[v, 1]],
            _ => 2.5 + 0.01 * t as f32,
        })
    };
    let (a, b, c) = (walk(0.01, 37), walk(-0.01, 37), walk(0.0, 20));
    let panels = [
        Panel::new("real", a.view(), &skeleton).unwrap(),
        Panel::new("generated #1", b.view(), &skeleton).unwrap(),
        Panel::new("generated #2", c.view(), &skeleton).unwrap(),
    ];
    let dir = TempDir::new("frames");
    let path = dir.0.join("grid.gif");
    let options =
        GifOptions { panel_width: 80, panel_height: 90, stride: 2, fps: 25.0, ..GifOptions::default() };
    let report = write_gif(&path, &panels, &options).unwrap();
    assert_eq!(report.n_frames, 19);
    assert!(!report.subsampled);
    let layout = GridLayout::new(3, &options);
    assert_eq!((layout.columns, layout.rows), (2, 2));
    let (w, h, frames) = decode_gif(&path);
    assert_eq!((w as u32, h as u32), (layout.width(), layout.height()));
    assert_eq!((report.width, report.height), (w as u32, h as u32));
    assert_eq!(frames.len(), 19);
    assert!(frames.iter().all(|(delay, _)| *delay == 8), "2 frames at 25 fps = 8 cs");
    // Consecutive frames differ (the skeletons move).
    assert_ne!(frames[0].1, frames[1].1);
    // The same input gives the same bytes.
    let again = dir.0.join("again.gif");
    write_gif(&again, &panels, &options).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn long_sequences_are_subsampled_to_the_caps() {
    let skeleton = chain(3);
    let positions = Array3::from_shape_fn((3, 9000, 3), |(c, t, v)| {
        if c == 0 {
            v as f32
        } else if c == 1 {
            (t as f32 * 0.01).sin()
        } else {
            0.0
        }
    });
    let panels = [Panel::new("long", positions.view(), &skeleton).unwrap()];
    let dir = TempDir::new("cap");
    let path = dir.0.join("long.gif");
    let options = GifOptions { panel_width: 48, panel_height: 48, max_frames: 40, ..GifOptions::default() };
    let report = write_gif(&path, &panels, &options).unwrap();
    assert!(report.subsampled);
    assert!(report.n_frames <= 40 && report.n_frames >= 39, "{report:?}");
    assert_eq!(report.stride, 9000usize.div_ceil(40));
    assert_eq!(decode_gif(&path).2.len(), report.n_frames);
    // The pixel cap binds too.
    let tight = GifOptions { max_total_pixels: 48 * 62 * 10, ..options };
    let report = write_gif(&path, &panels, &tight).unwrap();
    assert!(report.n_frames <= 10, "{report:?}");
}

#[test]
fn bone_pixels_appear_where_the_projection_says_and_nan_joints_are_missing() {
    let skeleton = chain(3);
    // Frame 0: an L of three joints; frame 1: the same with joint 2 missing.
    let mut positions = still(&[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.5, 0.0]], 2);
    positions.slice_mut(s![.., 1, 2]).fill(f32::NAN);
    let panels = [Panel::new("L", positions.view(), &skeleton).unwrap()];
    let options = GifOptions {
        camera: ortho(0.0, 0.0, UpAxis::Y),
        panel_width: 240,
        panel_height: 240,
        frame_counter: false,
        ..GifOptions::default()
    };
    let dir = TempDir::new("bones");
    let path = dir.0.join("l.gif");
    write_gif(&path, &panels, &options).unwrap();
    let framing = gif_framing(&panels, &options).unwrap();
    let origin = GridLayout::new(1, &options).panel_origin(0);
    let at = |p: [f32; 3]| {
        let q = framing.panel(0).project(p, 0).unwrap();
        [q[0] + origin[0], q[1] + origin[1]]
    };
    let (w, _, frames) = decode_gif(&path);
    let colour = panel_colour(0);
    let is_bone = |rgb: [u8; 3]| (0..3).all(|c| (rgb[c] as i32 - colour[c] as i32).abs() <= 12);
    let white = [255u8, 255, 255];
    let mid_01 = at([0.0, 0.0, 0.0]);
    let mid_12 = at([1.0, 0.75, 0.0]);
    assert!(is_bone(rgb_at(&frames[0].1, w, mid_01)), "{:?}", rgb_at(&frames[0].1, w, mid_01));
    assert!(is_bone(rgb_at(&frames[0].1, w, mid_12)));
    assert_eq!(rgb_at(&frames[0].1, w, at([-0.5, 1.0, 0.0])), white, "nothing is drawn off the bones");
    // Frame 1: the bone to the missing joint is gone, the other stays.
    assert!(is_bone(rgb_at(&frames[1].1, w, mid_01)));
    assert_eq!(rgb_at(&frames[1].1, w, mid_12), white);
}

#[test]
fn strip_has_one_row_per_panel_and_evenly_spaced_columns() {
    let skeleton = chain(3);
    let a = Array3::from_shape_fn(
        (3, 50, 3),
        |(c, t, v)| if c == 0 { v as f32 + 0.1 * t as f32 } else { c as f32 },
    );
    let b = still(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]], 30);
    let panels = [
        Panel::new("real", a.view(), &skeleton).unwrap(),
        Panel::new("generated", b.view(), &skeleton).unwrap(),
    ];
    let dir = TempDir::new("strip");
    let path = dir.0.join("strip.png");
    let options = StripOptions { n_columns: 5, cell_width: 60, cell_height: 80, ..StripOptions::default() };
    let report = write_strip_png(&path, &panels, &options).unwrap();
    assert_eq!(report.frames, vec![0, 12, 25, 37, 49]);
    let png = tiny_skia::Pixmap::load_png(&path).unwrap();
    assert_eq!((png.width(), png.height()), (report.width, report.height));
    assert_eq!(report.width, options.label_width + 5 * 60);
    assert_eq!(report.height, 16 + 2 * 80);
    // Every cell of both rows has skeleton pixels.
    for row in 0..2u32 {
        for col in 0..5u32 {
            let (x0, y0) = (options.label_width + col * 60, 16 + row * 80);
            let coloured = (y0 + 2..y0 + 78)
                .flat_map(|y| (x0..x0 + 60).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let p = png.pixel(x, y).unwrap();
                    p.red() < 200 || p.green() < 200
                })
                .count();
            assert!(coloured > 20, "cell ({row}, {col}) has {coloured} drawn pixels");
        }
    }
    let again = dir.0.join("again.png");
    write_strip_png(&again, &panels, &options).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&again).unwrap());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn strip_frames_are_spread_over_the_range(start in 0usize..100, len in 1usize..500, n_columns in 1usize..20) {
        let frames = strip_frames(start..start + len, n_columns);
        prop_assert_eq!(frames.len(), n_columns.min(len));
        prop_assert!(frames.windows(2).all(|w| w[0] < w[1]));
        prop_assert_eq!(frames[0], start);
        if frames.len() > 1 {
            prop_assert_eq!(*frames.last().unwrap(), start + len - 1);
        }
    }

    #[test]
    fn every_point_of_the_data_lands_inside_the_fitted_area(
        points in prop::collection::vec(prop::array::uniform3(-5.0f32..5.0), 3),
        azimuth in -180.0f64..180.0,
        elevation in -80.0f64..80.0,
        perspective in prop::bool::ANY,
    ) {
        let skeleton = chain(3);
        let positions = still(&points, 1);
        let panels = [Panel::new("p", positions.view(), &skeleton).unwrap()];
        let projection = if perspective { Projection::Perspective { distance: 3.0 } } else { Projection::Orthographic };
        let camera = Camera { azimuth_deg: azimuth, elevation_deg: elevation, projection, up: UpAxis::Y };
        let fit = ViewFit::fit(camera, &panels, 0..1, 100.0, 80.0, 5.0).unwrap();
        for p in &points {
            let [x, y] = fit.project(*p).unwrap();
            prop_assert!((4.99..=95.01).contains(&x) && (4.99..=75.01).contains(&y), "{:?}", (x, y));
        }
    }
}
