//! Strips of frames over time, one row per sequence, like the paper's Figure 6.

use std::ops::Range;
use std::path::Path;

use crate::camera::Camera;
use crate::gif::check_size;
use crate::panel::{check_panels, frame_range};
use crate::raster::{Canvas, MUTED, SkeletonStyle, TEXT, TEXT_HEIGHT, panel_colour};
use crate::view::{Framing, ViewMode};
use crate::{Panel, VizError, io};

/// Options of [`write_strip_png`].
#[derive(Clone, Debug, PartialEq)]
pub struct StripOptions {
    /// The camera.
    pub camera: Camera,
    /// How the camera frames the rows: one fit for every cell, one per row, following each row's root,
    /// or the [`ViewMode::Auto`] rule (default).
    pub view: ViewMode,
    /// Number of frames per row, evenly spaced over the selection (fewer when the selection is shorter).
    pub n_columns: usize,
    /// Width of one frame cell in pixels.
    pub cell_width: u32,
    /// Height of one frame cell in pixels.
    pub cell_height: u32,
    /// The frames to choose from, `start..end` (default: all; clamped to the longest panel).
    pub frames: Option<Range<usize>>,
    /// Width of the label column on the left.
    pub label_width: u32,
}

impl Default for StripOptions {
    fn default() -> StripOptions {
        StripOptions {
            camera: Camera::default(),
            view: ViewMode::default(),
            n_columns: 8,
            cell_width: 120,
            cell_height: 160,
            frames: None,
            label_width: 112,
        }
    }
}

impl StripOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VizError> {
        self.camera.validate()?;
        check_size(self.cell_width, self.cell_height, "StripOptions::cell_width/cell_height")?;
        if !(1..=64).contains(&self.n_columns) {
            return Err(VizError::option(
                "StripOptions::n_columns",
                format!("{} is not in 1..=64", self.n_columns),
            ));
        }
        if self.label_width > 1024 {
            return Err(VizError::option("StripOptions::label_width", "at most 1024 pixels"));
        }
        Ok(())
    }
}

/// The data frames shown in the columns: `n_columns` evenly spaced frames of `range`, first and last
/// included (all of them when the range is shorter).
pub fn strip_frames(range: Range<usize>, n_columns: usize) -> Vec<usize> {
    let n = range.len();
    if n <= n_columns {
        return range.collect();
    }
    if n_columns == 1 {
        return vec![range.start];
    }
    (0..n_columns).map(|k| range.start + (k * (n - 1) + (n_columns - 1) / 2) / (n_columns - 1)).collect()
}

/// What [`write_strip_png`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StripReport {
    /// The data frames of the columns.
    pub frames: Vec<usize>,
    /// Picture width in pixels.
    pub width: u32,
    /// Picture height in pixels.
    pub height: u32,
    /// The view each panel was drawn with ([`ViewMode::Auto`] resolved), in panel order.
    pub views: Vec<ViewMode>,
}

/// Height of the header row with the frame numbers.
const HEADER: u32 = TEXT_HEIGHT + 6;

/// Writes a PNG with one row per panel and one column per chosen frame (the same frames in every row),
/// the panel labels on the left and the frame numbers on top, framed as [`StripOptions::view`] says
/// (the fits cover the whole frame selection, not only the columns' frames). A panel
/// shorter than a column's frame shows its last frame. The same input gives the same bytes.
pub fn write_strip_png(
    path: &Path,
    panels: &[Panel<'_>],
    options: &StripOptions,
) -> Result<StripReport, VizError> {
    check_panels(panels)?;
    options.validate()?;
    let range = frame_range(panels, options.frames.clone(), "StripOptions::frames")?;
    let frames = strip_frames(range.clone(), options.n_columns);
    let framing = Framing::new(
        options.camera,
        options.view,
        panels,
        range,
        options.cell_width as f64,
        options.cell_height as f64,
        6.0,
    )?;
    let width = options.label_width + frames.len() as u32 * options.cell_width;
    let height = HEADER + panels.len() as u32 * options.cell_height;
    if height > 16384 {
        return Err(VizError::option(
            "StripOptions::cell_height",
            format!("{} rows make the picture too tall", panels.len()),
        ));
    }
    let mut canvas = Canvas::new(width, height, "StripOptions::cell_width")?;
    for (col, &frame) in frames.iter().enumerate() {
        let x = options.label_width + col as u32 * options.cell_width;
        canvas.text(x as i32 + 4, 4, &format!("t={frame}"), MUTED);
    }
    let size = options.cell_width.min(options.cell_height) as f32;
    for (row, panel) in panels.iter().enumerate() {
        let y = HEADER + row as u32 * options.cell_height;
        canvas.rect(0.0, y as f32, width as f32, 1.0, MUTED);
        canvas.text(4, (y + options.cell_height / 2) as i32 - 4, panel.label(), TEXT);
        let style = SkeletonStyle {
            colour: panel_colour(row),
            bone_width: (size / 70.0).clamp(1.2, 4.0),
            joint_radius: (size / 100.0).clamp(1.0, 3.0),
        };
        for (col, &frame) in frames.iter().enumerate() {
            let origin = [(options.label_width + col as u32 * options.cell_width) as f32, y as f32];
            canvas.skeleton(panel, frame, framing.panel(row), origin, &style);
        }
    }
    io::write_atomic(path, &canvas.encode_png(path)?)?;
    let views = framing.panels().iter().map(|p| p.mode()).collect();
    Ok(StripReport { frames, width, height, views })
}
