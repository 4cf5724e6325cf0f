//! Raster drawing on a tiny-skia pixmap: antialiased bones and joints, bitmap-font labels, and the fixed
//! palette that turns the pictures into GIF frames.

use std::collections::HashMap;

use tiny_skia::{LineCap, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::view::PanelView;
use crate::{Panel, VizError};

/// An RGB colour.
pub type Rgb = [u8; 3];

/// The background of every raster picture.
pub const BACKGROUND: Rgb = [255, 255, 255];
/// Text colour.
pub const TEXT: Rgb = [20, 20, 20];
/// Secondary text and grid colour.
pub const MUTED: Rgb = [150, 150, 150];
/// Bone colours of panels 0, 1, 2, ... (cycled): blue, orange, green, purple.
pub const PANEL_COLOURS: [Rgb; 4] = [[31, 119, 180], [230, 110, 14], [44, 160, 44], [148, 103, 189]];

/// The colour of panel `panel_idx`.
pub fn panel_colour(panel_idx: usize) -> Rgb {
    PANEL_COLOURS[panel_idx % PANEL_COLOURS.len()]
}

/// Height in pixels of a line of label text (8x8 glyphs at scale 1, plus spacing).
pub const TEXT_HEIGHT: u32 = 10;

/// A white canvas.
pub(crate) struct Canvas {
    pub(crate) pixmap: Pixmap,
}

impl Canvas {
    /// A `width` x `height` canvas filled with [`BACKGROUND`].
    pub(crate) fn new(width: u32, height: u32, field: &'static str) -> Result<Canvas, VizError> {
        let mut pixmap = Pixmap::new(width, height)
            .ok_or_else(|| VizError::option(field, format!("cannot make a {width} x {height} picture")))?;
        let [r, g, b] = BACKGROUND;
        pixmap.fill(tiny_skia::Color::from_rgba8(r, g, b, 255));
        Ok(Canvas { pixmap })
    }

    /// An antialiased line of `width` pixels with round caps.
    pub(crate) fn line(&mut self, a: [f32; 2], b: [f32; 2], width: f32, colour: Rgb) {
        let mut pb = PathBuilder::new();
        pb.move_to(a[0], a[1]);
        pb.line_to(b[0], b[1]);
        if let Some(path) = pb.finish() {
            let stroke = Stroke { width, line_cap: LineCap::Round, ..Stroke::default() };
            self.pixmap.stroke_path(&path, &paint(colour), &stroke, Transform::identity(), None);
        }
    }

    /// A filled antialiased disc.
    pub(crate) fn disc(&mut self, centre: [f32; 2], radius: f32, colour: Rgb) {
        if let Some(path) = PathBuilder::from_circle(centre[0], centre[1], radius) {
            self.pixmap.fill_path(
                &path,
                &paint(colour),
                tiny_skia::FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }

    /// A filled axis-aligned rectangle.
    pub(crate) fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, colour: Rgb) {
        if let Some(rect) = Rect::from_xywh(x, y, w, h) {
            self.pixmap.fill_rect(rect, &paint(colour), Transform::identity(), None);
        }
    }

    /// Text in the 8x8 bitmap font with its top-left corner at (x, y); characters outside ASCII are
    /// drawn as '?'. Clipped to the canvas.
    pub(crate) fn text(&mut self, x: i32, y: i32, text: &str, colour: Rgb) {
        let (width, height) = (self.pixmap.width() as i32, self.pixmap.height() as i32);
        let pixels = self.pixmap.pixels_mut();
        let [r, g, b] = colour;
        let value = tiny_skia::ColorU8::from_rgba(r, g, b, 255).premultiply();
        for (char_idx, ch) in text.chars().enumerate() {
            let code = if ch.is_ascii() { ch as usize } else { '?' as usize };
            let glyph = font8x8::legacy::BASIC_LEGACY[code];
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits >> col & 1 == 1 {
                        let px = x + 8 * char_idx as i32 + col;
                        let py = y + row as i32;
                        if (0..width).contains(&px) && (0..height).contains(&py) {
                            pixels[(py * width + px) as usize] = value;
                        }
                    }
                }
            }
        }
    }

    /// Draws frame `frame` of `panel` (bones, then joints) through `view`, offset by `origin`; a panel
    /// shorter than `frame` shows its last frame. Joints with a non-finite coordinate are skipped, with
    /// their bones.
    pub(crate) fn skeleton(
        &mut self,
        panel: &Panel<'_>,
        frame: usize,
        view: &PanelView,
        origin: [f32; 2],
        style: &SkeletonStyle,
    ) {
        let frame = frame.min(panel.n_frames() - 1);
        let n_joints = panel.skeleton().n_joints();
        let points: Vec<Option<[f32; 2]>> = (0..n_joints)
            .map(|joint_idx| {
                panel
                    .joint(frame, joint_idx)
                    .and_then(|p| view.project(p, frame))
                    .map(|[x, y]| [x + origin[0], y + origin[1]])
            })
            .collect();
        for &(a, b) in panel.skeleton().edges() {
            if let (Some(pa), Some(pb)) = (points[a], points[b]) {
                self.line(pa, pb, style.bone_width, style.colour);
            }
        }
        for p in points.iter().flatten() {
            self.disc(*p, style.joint_radius, style.colour);
        }
    }

    /// PNG bytes.
    pub(crate) fn encode_png(&self, path: &std::path::Path) -> Result<Vec<u8>, VizError> {
        self.pixmap
            .encode_png()
            .map_err(|e| VizError::Encode { path: path.to_path_buf(), message: e.to_string() })
    }
}

/// How a skeleton is drawn.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SkeletonStyle {
    pub(crate) colour: Rgb,
    pub(crate) bone_width: f32,
    pub(crate) joint_radius: f32,
}

/// A solid antialiased paint.
fn paint(colour: Rgb) -> Paint<'static> {
    let mut paint = Paint::default();
    let [r, g, b] = colour;
    paint.set_color_rgba8(r, g, b, 255);
    paint.anti_alias = true;
    paint
}

/// The GIF palette: the background, then `SHADES` blends from the background to each drawing colour,
/// so antialiased edges keep their smooth look.
pub(crate) struct Palette {
    colours: Vec<Rgb>,
    cache: HashMap<Rgb, u8>,
}

/// Blend steps per drawing colour.
const SHADES: usize = 36;

impl Palette {
    /// The palette of [`TEXT`], [`MUTED`] and the panel colours.
    pub(crate) fn new() -> Palette {
        let mut colours = vec![BACKGROUND];
        let drawing = [TEXT, MUTED].into_iter().chain(PANEL_COLOURS);
        for colour in drawing {
            for shade in 1..=SHADES {
                let t = shade as f64 / SHADES as f64;
                colours.push(std::array::from_fn(|c| {
                    (BACKGROUND[c] as f64 + t * (colour[c] as f64 - BACKGROUND[c] as f64)).round() as u8
                }));
            }
        }
        debug_assert!(colours.len() <= 256);
        Palette { colours, cache: HashMap::new() }
    }

    /// The flat RGB table for the GIF header.
    pub(crate) fn rgb_table(&self) -> Vec<u8> {
        self.colours.iter().flatten().copied().collect()
    }

    /// Palette indices of an opaque pixmap (nearest colour, ties to the lower index).
    pub(crate) fn indices(&mut self, pixmap: &Pixmap) -> Vec<u8> {
        pixmap
            .pixels()
            .iter()
            .map(|px| {
                let rgb = [px.red(), px.green(), px.blue()];
                if rgb == BACKGROUND {
                    return 0;
                }
                if let Some(&idx) = self.cache.get(&rgb) {
                    return idx;
                }
                let idx = nearest(&self.colours, rgb);
                self.cache.insert(rgb, idx);
                idx
            })
            .collect()
    }
}

/// Index of the colour nearest to `rgb` in squared RGB distance.
fn nearest(colours: &[Rgb], rgb: Rgb) -> u8 {
    let mut best = (u32::MAX, 0usize);
    for (idx, c) in colours.iter().enumerate() {
        let d: u32 = (0..3).map(|k| (c[k] as i32 - rgb[k] as i32).pow(2) as u32).sum();
        if d < best.0 {
            best = (d, idx);
        }
    }
    best.1 as u8
}
