//! Animated GIFs of a grid of skeleton sequences.

use std::ops::Range;
use std::path::Path;

use crate::camera::Camera;
use crate::panel::{check_panels, frame_range};
use crate::raster::{Canvas, MUTED, Palette, SkeletonStyle, TEXT, TEXT_HEIGHT, panel_colour};
use crate::view::{Framing, ViewMode};
use crate::{Panel, VizError, io};

/// Options of [`write_gif`].
#[derive(Clone, Debug, PartialEq)]
pub struct GifOptions {
    /// The camera.
    pub camera: Camera,
    /// How the camera frames the panels: one fit for all, one per panel, following each root, or the
    /// [`ViewMode::Auto`] rule (default).
    pub view: ViewMode,
    /// Width in pixels of each panel's drawing area.
    pub panel_width: u32,
    /// Height in pixels of each panel's drawing area (the label bar comes on top).
    pub panel_height: u32,
    /// Panels per row (default: the smallest n with n * n >= the panel count).
    pub columns: Option<usize>,
    /// Frame rate of the data in frames per second (NTU and mmd46: 30).
    pub fps: f64,
    /// Draw every `stride`-th frame.
    pub stride: usize,
    /// The frames to draw, `start..end` (default: all; clamped to the longest panel).
    pub frames: Option<Range<usize>>,
    /// At most this many GIF frames; a longer selection is subsampled (the stride grows) and the
    /// [`GifReport`] says so.
    pub max_frames: usize,
    /// At most this many pixels over all GIF frames (width x height x frames), which bounds the file size;
    /// the stride grows to stay below it.
    pub max_total_pixels: u64,
    /// Draw the frame number in the corner.
    pub frame_counter: bool,
}

impl Default for GifOptions {
    fn default() -> GifOptions {
        GifOptions {
            camera: Camera::default(),
            view: ViewMode::default(),
            panel_width: 240,
            panel_height: 240,
            columns: None,
            fps: 30.0,
            stride: 1,
            frames: None,
            max_frames: 300,
            max_total_pixels: 150_000_000,
            frame_counter: true,
        }
    }
}

impl GifOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VizError> {
        self.camera.validate()?;
        check_size(self.panel_width, self.panel_height, "GifOptions::panel_width/panel_height")?;
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(VizError::option("GifOptions::fps", format!("{} is not in (0, 1000]", self.fps)));
        }
        if self.stride == 0 {
            return Err(VizError::option("GifOptions::stride", "must be at least 1"));
        }
        if self.max_frames == 0 {
            return Err(VizError::option("GifOptions::max_frames", "must be at least 1"));
        }
        if self.columns == Some(0) {
            return Err(VizError::option("GifOptions::columns", "must be at least 1"));
        }
        Ok(())
    }
}

/// Checks a panel size.
pub(crate) fn check_size(width: u32, height: u32, field: &'static str) -> Result<(), VizError> {
    if !(16..=2048).contains(&width) || !(16..=2048).contains(&height) {
        return Err(VizError::option(field, format!("{width} x {height} is outside 16..=2048 pixels")));
    }
    Ok(())
}

/// What [`write_gif`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GifReport {
    /// Number of GIF frames.
    pub n_frames: usize,
    /// The data frames between two GIF frames (the requested stride, or more when the caps applied).
    pub stride: usize,
    /// Whether the caps raised the stride above the requested one.
    pub subsampled: bool,
    /// Picture width in pixels.
    pub width: u32,
    /// Picture height in pixels.
    pub height: u32,
    /// Delay between GIF frames in hundredths of a second.
    pub delay_cs: u16,
    /// The view each panel was drawn with ([`ViewMode::Auto`] resolved), in panel order.
    pub views: Vec<ViewMode>,
}

/// The grid geometry shared by the GIF and its tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridLayout {
    /// Panels per row.
    pub columns: usize,
    /// Rows.
    pub rows: usize,
    /// Width of a cell (= the panel width).
    pub cell_width: u32,
    /// Height of a cell (label bar + panel height).
    pub cell_height: u32,
    /// Height of the label bar on top of each cell.
    pub label_height: u32,
}

impl GridLayout {
    /// The layout of `n_panels` panels.
    pub fn new(n_panels: usize, options: &GifOptions) -> GridLayout {
        let columns = options.columns.unwrap_or_else(|| (1..).find(|c| c * c >= n_panels).unwrap_or(1));
        let columns = columns.min(n_panels).max(1);
        let label_height = TEXT_HEIGHT + 4;
        GridLayout {
            columns,
            rows: n_panels.div_ceil(columns),
            cell_width: options.panel_width,
            cell_height: options.panel_height + label_height,
            label_height,
        }
    }

    /// Top-left pixel of panel `panel_idx`'s drawing area (below its label bar).
    pub fn panel_origin(&self, panel_idx: usize) -> [f32; 2] {
        let (row, col) = (panel_idx / self.columns, panel_idx % self.columns);
        [(col as u32 * self.cell_width) as f32, (row as u32 * self.cell_height + self.label_height) as f32]
    }

    /// Picture width.
    pub fn width(&self) -> u32 {
        self.columns as u32 * self.cell_width
    }

    /// Picture height.
    pub fn height(&self) -> u32 {
        self.rows as u32 * self.cell_height
    }
}

/// The framing used by [`write_gif`] for these panels and options (exposed so that callers and tests
/// can find where a joint lands: [`crate::PanelView::project`] plus [`GridLayout::panel_origin`]).
pub fn gif_framing(panels: &[Panel<'_>], options: &GifOptions) -> Result<Framing, VizError> {
    check_panels(panels)?;
    options.validate()?;
    let range = frame_range(panels, options.frames.clone(), "GifOptions::frames")?;
    let (width, height) = (options.panel_width as f64, options.panel_height as f64);
    Framing::new(options.camera, options.view, panels, range, width, height, 10.0)
}

/// Writes an animated GIF (looping) of `panels` side by side in a grid, each with its label, framed as
/// [`GifOptions::view`] says, bones from each panel's skeleton.
///
/// A selection longer than [`GifOptions::max_frames`] or [`GifOptions::max_total_pixels`] is
/// subsampled: the stride grows and [`GifReport::subsampled`] is set. Panels shorter than the selection
/// hold their last frame. The same input gives the same bytes.
pub fn write_gif(path: &Path, panels: &[Panel<'_>], options: &GifOptions) -> Result<GifReport, VizError> {
    let framing = gif_framing(panels, options)?;
    let range = frame_range(panels, options.frames.clone(), "GifOptions::frames")?;
    let layout = GridLayout::new(panels.len(), options);
    let (width, height) = (layout.width(), layout.height());
    if width > u16::MAX as u32 || height > u16::MAX as u32 {
        return Err(VizError::option(
            "GifOptions::columns",
            format!("a {width} x {height} GIF is too large"),
        ));
    }
    let n_selected = range.len();
    let pixel_cap = (options.max_total_pixels / (width as u64 * height as u64)).max(1) as usize;
    let frame_cap = options.max_frames.min(pixel_cap);
    let mut stride = options.stride;
    while n_selected.div_ceil(stride) > frame_cap {
        stride += 1;
    }
    let frames: Vec<usize> = range.step_by(stride).collect();
    let delay_cs = ((100.0 * stride as f64 / options.fps).round() as u16).max(2);

    let mut palette = Palette::new();
    let mut bytes = Vec::new();
    {
        let mut encoder = ::gif::Encoder::new(&mut bytes, width as u16, height as u16, &palette.rgb_table())
            .map_err(|e| encode_error(path, e))?;
        encoder.set_repeat(::gif::Repeat::Infinite).map_err(|e| encode_error(path, e))?;
        for &frame in &frames {
            let canvas = draw_grid(panels, frame, &framing, &layout, options)?;
            let indices = palette.indices(&canvas.pixmap);
            let mut gif_frame = ::gif::Frame::from_indexed_pixels(width as u16, height as u16, indices, None);
            gif_frame.delay = delay_cs;
            encoder.write_frame(&gif_frame).map_err(|e| encode_error(path, e))?;
        }
    }
    io::write_atomic(path, &bytes)?;
    Ok(GifReport {
        n_frames: frames.len(),
        stride,
        subsampled: stride > options.stride,
        width,
        height,
        delay_cs,
        views: framing.panels().iter().map(|p| p.mode()).collect(),
    })
}

/// One GIF frame: every panel at data frame `frame`.
fn draw_grid(
    panels: &[Panel<'_>],
    frame: usize,
    framing: &Framing,
    layout: &GridLayout,
    options: &GifOptions,
) -> Result<Canvas, VizError> {
    let mut canvas = Canvas::new(layout.width(), layout.height(), "GifOptions::panel_width")?;
    let size = options.panel_width.min(options.panel_height) as f32;
    for (panel_idx, panel) in panels.iter().enumerate() {
        let origin = layout.panel_origin(panel_idx);
        let style = SkeletonStyle {
            colour: panel_colour(panel_idx),
            bone_width: (size / 80.0).clamp(1.5, 5.0),
            joint_radius: (size / 110.0).clamp(1.2, 4.0),
        };
        canvas.skeleton(panel, frame, framing.panel(panel_idx), origin, &style);
        let label_y = origin[1] as i32 - layout.label_height as i32 + 3;
        canvas.text(origin[0] as i32 + 4, label_y, &panel.label_at(frame), TEXT);
        // A thin separator under the label bar.
        canvas.rect(origin[0], origin[1] - 1.0, layout.cell_width as f32, 1.0, MUTED);
    }
    if options.frame_counter {
        let text = format!("t={frame}");
        let x = layout.width() as i32 - 8 * text.len() as i32 - 4;
        canvas.text(x, layout.height() as i32 - TEXT_HEIGHT as i32, &text, MUTED);
    }
    Ok(canvas)
}

/// A GIF encoder error on `path`.
fn encode_error(path: &Path, error: impl std::fmt::Display) -> VizError {
    VizError::Encode { path: path.to_path_buf(), message: error.to_string() }
}
