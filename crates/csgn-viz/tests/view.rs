//! Views: a walking figure stays large with `follow`, a standing one with `per-panel`, `shared` draws
//! exactly what it drew before the view option existed, and `auto` picks between follow and per-panel.
//! Heights are measured on the written pictures: the box around a panel's coloured pixels.

mod common;

use std::path::Path;

use common::{FIGURE_HEIGHT, TempDir, camera, stander, walker};
use csgn_graph::Skeleton;
use csgn_viz::gif::{GifOptions, GridLayout, gif_framing, write_gif};
use csgn_viz::strip::{StripOptions, write_strip_png};
use csgn_viz::view::{figure_size, root_travel};
use csgn_viz::{Framing, Panel, ViewMode, VizError};
use ndarray::{Array3, s};

/// The goldens: written by `write_gif` and `write_strip_png` at commit 9a5b09c (before the view option,
/// when one fit covered every panel) from `scene()` with `gif_options` and `strip_options`.
const GOLDEN_GIF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/shared-before.gif");
const GOLDEN_PNG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/shared-before.png");

/// Height of the strip's header row (frame numbers).
const STRIP_HEADER: u32 = 16;

/// The walker (60 frames) and the stander (45 frames).
fn scene() -> (Array3<f32>, Array3<f32>) {
    (walker(60), stander(45))
}

fn gif_options(view: ViewMode) -> GifOptions {
    GifOptions {
        camera: camera(),
        view,
        panel_width: 64,
        panel_height: 64,
        stride: 10,
        ..GifOptions::default()
    }
}

fn strip_options(view: ViewMode) -> StripOptions {
    StripOptions {
        camera: camera(),
        view,
        n_columns: 4,
        cell_width: 60,
        cell_height: 80,
        ..StripOptions::default()
    }
}

/// An RGBA picture.
struct Picture {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

impl Picture {
    fn png(path: &Path) -> Picture {
        let pixmap = tiny_skia::Pixmap::load_png(path).unwrap();
        // Opaque pictures: premultiplied equals straight RGBA.
        Picture { width: pixmap.width(), height: pixmap.height(), rgba: pixmap.data().to_vec() }
    }

    fn gif_frames(path: &Path) -> Vec<Picture> {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(std::fs::File::open(path).unwrap()).unwrap();
        let (width, height) = (decoder.width() as u32, decoder.height() as u32);
        let mut frames = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            frames.push(Picture { width, height, rgba: frame.buffer.to_vec() });
        }
        frames
    }

    /// Whether (x, y) holds a skeleton's colour: not the white background and not a grey (labels,
    /// separators, the frame counter).
    fn coloured(&self, x: u32, y: u32) -> bool {
        let i = 4 * (y * self.width + x) as usize;
        let [r, g, b] = [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2]];
        r.max(g).max(b) - r.min(g).min(b) > 24
    }

    /// The box (x0, y0, x1, y1), inclusive, around the coloured pixels of the area `x0..x1` x `y0..y1`.
    fn figure_box(&self, x: std::ops::Range<u32>, y: std::ops::Range<u32>) -> Option<[u32; 4]> {
        let mut found: Option<[u32; 4]> = None;
        for py in y {
            for px in x.clone() {
                if self.coloured(px, py) {
                    let b = found.get_or_insert([px, py, px, py]);
                    *b = [b[0].min(px), b[1].min(py), b[2].max(px), b[3].max(py)];
                }
            }
        }
        found
    }
}

/// Per row and column of a strip: the figure's box relative to its cell.
fn strip_boxes(path: &Path, options: &StripOptions, n_rows: u32, n_columns: u32) -> Vec<Vec<[u32; 4]>> {
    let picture = Picture::png(path);
    (0..n_rows)
        .map(|row| {
            (0..n_columns)
                .map(|col| {
                    let (x0, y0) = (
                        options.label_width + col * options.cell_width,
                        STRIP_HEADER + row * options.cell_height,
                    );
                    // The first pixel row of a cell is the grey row separator.
                    let b = picture
                        .figure_box(x0..x0 + options.cell_width, y0 + 1..y0 + options.cell_height)
                        .unwrap_or_else(|| panic!("row {row} column {col} has no figure"));
                    [b[0] - x0, b[1] - y0, b[2] - x0, b[3] - y0]
                })
                .collect()
        })
        .collect()
}

fn height(b: &[u32; 4]) -> u32 {
    b[3] - b[1] + 1
}

#[test]
fn shared_draws_exactly_the_pixels_of_before_the_view_option() {
    let skeleton = Skeleton::ntu25();
    let (a, b) = scene();
    let panels = [
        Panel::new("walker", a.view(), &skeleton).unwrap(),
        Panel::new("stander", b.view(), &skeleton).unwrap(),
    ];
    let dir = TempDir::new("view-shared");
    let gif = dir.0.join("shared.gif");
    write_gif(&gif, &panels, &gif_options(ViewMode::Shared)).unwrap();
    let (now, before) = (Picture::gif_frames(&gif), Picture::gif_frames(Path::new(GOLDEN_GIF)));
    assert_eq!(now.len(), before.len());
    for (k, (n, b)) in now.iter().zip(&before).enumerate() {
        assert_eq!((n.width, n.height), (b.width, b.height));
        assert!(n.rgba == b.rgba, "GIF frame {k} differs from the golden");
    }
    let png = dir.0.join("shared.png");
    write_strip_png(&png, &panels, &strip_options(ViewMode::Shared)).unwrap();
    let (n, b) = (Picture::png(&png), Picture::png(Path::new(GOLDEN_PNG)));
    assert_eq!((n.width, n.height), (b.width, b.height));
    assert!(n.rgba == b.rgba, "the shared strip differs from the golden");
    // The other views draw something else on the same input: the comparison can fail.
    let per_panel = dir.0.join("per-panel.png");
    write_strip_png(&per_panel, &panels, &strip_options(ViewMode::PerPanel)).unwrap();
    assert!(Picture::png(&per_panel).rgba != b.rgba);
}

#[test]
fn follow_keeps_a_walking_figure_large_and_per_panel_a_standing_one() {
    let skeleton = Skeleton::ntu25();
    let (a, b) = scene();
    let panels = [
        Panel::new("walker", a.view(), &skeleton).unwrap(),
        Panel::new("stander", b.view(), &skeleton).unwrap(),
    ];
    let dir = TempDir::new("view-sizes");
    let cell = strip_options(ViewMode::Shared).cell_height as f64;
    let heights = |view: ViewMode| {
        let path = dir.0.join(format!("{view}.png"));
        let options = strip_options(view);
        write_strip_png(&path, &panels, &options).unwrap();
        let boxes = strip_boxes(&path, &options, 2, 4);
        let rows: Vec<Vec<f64>> =
            boxes.iter().map(|row| row.iter().map(|b| height(b) as f64 / cell).collect()).collect();
        (rows, boxes)
    };
    // Before: one fit over both trajectories, a 1.7 m figure is a few pixels tall.
    let (shared, _) = heights(ViewMode::Shared);
    for row in &shared {
        for &h in row {
            assert!(h < 0.25, "shared: {shared:?}");
        }
    }
    let (follow, follow_boxes) = heights(ViewMode::Follow);
    let (per_panel, _) = heights(ViewMode::PerPanel);
    let (auto, _) = heights(ViewMode::Auto);
    println!("figure height / cell height, rows walker and stander:");
    println!("  shared {shared:.2?}\n  per-panel {per_panel:.2?}\n  follow {follow:.2?}\n  auto {auto:.2?}");
    for col in 0..4 {
        assert!(follow[0][col] >= 0.5, "follow, walker: {follow:?}");
        assert!(per_panel[1][col] >= 0.5, "per-panel, stander: {per_panel:?}");
        // The walker stays in the middle of its cell while it walks 10 m.
        let b = follow_boxes[0][col];
        let centre_x = 0.5 * (b[0] + b[2]) as f64;
        assert!((centre_x - 30.0).abs() < 8.0, "follow, walker box {b:?} in column {col}");
        // Auto follows the walker and fits the stander to itself.
        assert_eq!(auto[0][col], follow[0][col]);
        assert_eq!(auto[1][col], per_panel[1][col]);
    }
    // Per-panel alone cannot keep the walker large: its fit covers the 10 m walk.
    assert!(per_panel[0].iter().all(|&h| h < 0.25), "per-panel, walker: {per_panel:?}");

    // The GIF grid: the same in every frame of both 64 x 64 panels.
    let gif = dir.0.join("auto.gif");
    let options = gif_options(ViewMode::Auto);
    write_gif(&gif, &panels, &options).unwrap();
    let layout = GridLayout::new(2, &options);
    for (k, frame) in Picture::gif_frames(&gif).iter().enumerate() {
        for panel_idx in 0..2 {
            let [x0, y0] = layout.panel_origin(panel_idx).map(|v| v as u32);
            let b = frame.figure_box(x0..x0 + 64, y0..y0 + 64).expect("a figure");
            assert!(height(&b) >= 32, "GIF frame {k}, panel {panel_idx}: box {b:?} in a 64-pixel panel");
        }
    }
}

#[test]
fn auto_follows_what_travels_further_than_its_size() {
    let skeleton = Skeleton::ntu25();
    let (a, b) = scene();
    let panels = [
        Panel::new("walker", a.view(), &skeleton).unwrap(),
        Panel::new("stander", b.view(), &skeleton).unwrap(),
    ];
    let travel = root_travel(&panels[0], 0..60);
    assert!((travel - 10.0).abs() < 0.01, "the walker's root travels {travel} m");
    assert_eq!(root_travel(&panels[1], 0..45), 0.0);
    let size = figure_size(&panels[1], 0..45);
    assert!((size - FIGURE_HEIGHT as f64).abs() < 1e-3, "the figure's size is {size} m");
    let framing = gif_framing(&panels, &gif_options(ViewMode::Auto)).unwrap();
    let modes: Vec<ViewMode> = framing.panels().iter().map(|p| p.mode()).collect();
    assert_eq!(modes, [ViewMode::Follow, ViewMode::PerPanel]);
    // A walk shorter than the figure's height keeps a still camera.
    let short = common::figure(60, |t| [0.02 * t as f32, -3.0]);
    let short_panel = [Panel::new("short", short.view(), &skeleton).unwrap()];
    let framing = gif_framing(&short_panel, &gif_options(ViewMode::Auto)).unwrap();
    assert_eq!(framing.panel(0).mode(), ViewMode::PerPanel);
    // Explicit modes are kept for every panel.
    for mode in [ViewMode::Shared, ViewMode::PerPanel, ViewMode::Follow] {
        let framing = gif_framing(&panels, &gif_options(mode)).unwrap();
        assert!(framing.panels().iter().all(|p| p.mode() == mode), "{mode}");
    }
}

#[test]
fn the_followed_centre_is_the_smoothed_root() {
    let skeleton = Skeleton::ntu25();
    let a = walker(60);
    let panels = [Panel::new("walker", a.view(), &skeleton).unwrap()];
    let framing = gif_framing(&panels, &gif_options(ViewMode::Follow)).unwrap();
    let view = framing.panel(0);
    // Inside the walk the moving average of a steady walk is the root itself (joint 0, SpineBase).
    for frame in [20, 30, 40] {
        let c = view.followed_centre(frame).unwrap();
        let root = [a[[0, frame, 0]], a[[1, frame, 0]], a[[2, frame, 0]]];
        assert!(
            (c[0] - root[0] as f64).abs() < 1e-4 && (c[1] - root[1] as f64).abs() < 1e-4,
            "{c:?} {root:?}"
        );
    }
    // Frames past the end hold the last centre; a still view follows nothing.
    assert_eq!(view.followed_centre(500), view.followed_centre(59));
    let still = gif_framing(&panels, &gif_options(ViewMode::PerPanel)).unwrap();
    assert_eq!(still.panel(0).followed_centre(10), None);
}

#[test]
fn missing_joints_and_empty_panels_do_not_break_the_views() {
    let skeleton = Skeleton::ntu25();
    // The walker's root is missing in every third frame; the second panel has no finite joint at all.
    let mut a = walker(60);
    for t in (0..60).step_by(3) {
        a.slice_mut(s![.., t, 0]).fill(f32::NAN);
    }
    let nan = Array3::from_elem((3, 30, 25), f32::NAN);
    let panels = [
        Panel::new("walker", a.view(), &skeleton).unwrap(),
        Panel::new("nothing", nan.view(), &skeleton).unwrap(),
    ];
    for mode in ViewMode::ALL {
        let framing = gif_framing(&panels, &gif_options(mode)).unwrap();
        // The empty panel falls back to the shared fit.
        assert_eq!(framing.panel(1).mode(), ViewMode::Shared, "{mode}");
        let dir = TempDir::new(&format!("view-nan-{mode}"));
        write_gif(&dir.0.join("x.gif"), &panels, &gif_options(mode)).unwrap();
        write_strip_png(&dir.0.join("x.png"), &panels, &strip_options(mode)).unwrap();
    }
    // Nothing finite anywhere is still an error.
    let only_nan = [Panel::new("nothing", nan.view(), &skeleton).unwrap()];
    let err = Framing::new(camera(), ViewMode::Follow, &only_nan, 0..30, 64.0, 64.0, 4.0).unwrap_err();
    assert!(matches!(err, VizError::Empty(_)), "{err}");
}

#[test]
fn view_names_parse_and_print() {
    for mode in ViewMode::ALL {
        assert_eq!(mode.name().parse::<ViewMode>().unwrap(), mode);
        assert_eq!(mode.to_string(), mode.name());
    }
    assert_eq!(ViewMode::default(), ViewMode::Auto);
    let err = "perpanel".parse::<ViewMode>().unwrap_err();
    assert!(err.to_string().contains("perpanel") && err.to_string().contains("per-panel"), "{err}");
}
