//! A self-contained HTML player: one file, no network access, the sequences embedded as JSON, plain
//! JavaScript drawing on a 2D canvas (play/pause, scrub slider, speed, drag to orbit, auto-orbit), its
//! panels sized to the window.

use std::fmt::Write as _;
use std::ops::Range;
use std::path::Path;

use crate::camera::{Camera, Projection};
use crate::gif::check_size;
use crate::io::{fmt_num, xml_escape};
use crate::panel::{check_panels, frame_range};
use crate::raster::panel_colour;
use crate::view::{Framing, ViewMode};
use crate::{Panel, VizError, io};

/// The player's script (embedded verbatim into every page).
const PLAYER_JS: &str = include_str!("player.js");

/// Options of [`write_player`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlayerOptions {
    /// The starting camera (the viewer orbits it by dragging). Its projection and up axis are kept.
    pub camera: Camera,
    /// How the camera frames the panels: one fit for all, one per panel, following each root, or the
    /// [`ViewMode::Auto`] rule (default). Each panel's scale is fitted at the starting angle (the figure's
    /// reach from its centre over every frame fills 92 % of the panel) and kept while the viewer orbits;
    /// what an orbit turns past the panel's edge is clipped.
    pub view: ViewMode,
    /// Width in pixels of each panel's drawing area (with [`PlayerOptions::fit_window`], the aspect
    /// ratio and the size before the page knows its window).
    pub panel_width: u32,
    /// Height in pixels of each panel's drawing area.
    pub panel_height: u32,
    /// Size the panels to the window: the grid takes the largest size that fits the window's width and
    /// the height below the controls (keeping `panel_width : panel_height`, at least 120 pixels wide or
    /// `panel_width` if smaller), recomputed when the window is resized. Off: fixed `panel_width` x
    /// `panel_height` panels.
    pub fit_window: bool,
    /// Panels per row (default: the smallest n with n * n >= the panel count).
    pub columns: Option<usize>,
    /// Frame rate of the data in frames per second.
    pub fps: f64,
    /// The frames to embed, `start..end` (default: all; clamped to the longest panel).
    pub frames: Option<Range<usize>>,
    /// At most this many frames per panel are embedded; a longer selection is subsampled.
    pub max_frames: usize,
    /// Decimals of the embedded coordinates.
    pub decimals: usize,
    /// The page title.
    pub title: String,
}

impl Default for PlayerOptions {
    fn default() -> PlayerOptions {
        PlayerOptions {
            camera: Camera::default(),
            view: ViewMode::default(),
            panel_width: 320,
            panel_height: 320,
            fit_window: true,
            columns: None,
            fps: 30.0,
            frames: None,
            max_frames: 3000,
            decimals: 4,
            title: "csgn sequences".to_string(),
        }
    }
}

impl PlayerOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VizError> {
        self.camera.validate()?;
        check_size(self.panel_width, self.panel_height, "PlayerOptions::panel_width/panel_height")?;
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(VizError::option("PlayerOptions::fps", format!("{} is not in (0, 1000]", self.fps)));
        }
        if self.max_frames == 0 {
            return Err(VizError::option("PlayerOptions::max_frames", "must be at least 1"));
        }
        if self.decimals > 8 {
            return Err(VizError::option("PlayerOptions::decimals", "at most 8"));
        }
        if self.columns == Some(0) {
            return Err(VizError::option("PlayerOptions::columns", "must be at least 1"));
        }
        Ok(())
    }
}

/// What [`write_player`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlayerReport {
    /// Frames embedded for the longest panel.
    pub n_frames: usize,
    /// Data frames between two embedded frames.
    pub stride: usize,
    /// Whether [`PlayerOptions::max_frames`] made the stride greater than 1.
    pub subsampled: bool,
    /// Size of the page in bytes.
    pub n_bytes: usize,
    /// The view each panel was drawn with ([`ViewMode::Auto`] resolved), in panel order.
    pub views: Vec<ViewMode>,
}

/// Writes one self-contained HTML page that plays `panels` (see the module docs). Coordinates are
/// embedded in the camera's y-up frame, each panel with its centre and radius from
/// [`PlayerOptions::view`] and, when it follows its root, the followed centre of every embedded frame;
/// missing joints (non-finite coordinates) are `null` and not drawn. The same input gives the same
/// bytes.
pub fn write_player(
    path: &Path,
    panels: &[Panel<'_>],
    options: &PlayerOptions,
) -> Result<PlayerReport, VizError> {
    check_panels(panels)?;
    options.validate()?;
    let range = frame_range(panels, options.frames.clone(), "PlayerOptions::frames")?;
    let framing = Framing::new(options.camera, options.view, panels, range.clone(), 1.0, 1.0, 0.0)?;
    let stride = range.len().div_ceil(options.max_frames).max(1);
    let columns = options
        .columns
        .unwrap_or_else(|| (1..).find(|c| c * c >= panels.len()).unwrap_or(1))
        .clamp(1, panels.len());
    let n_frames = range.len().div_ceil(stride);
    let json = player_json(panels, options, &framing, range, stride, columns);
    let page = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>\n\
body {{ font-family: sans-serif; margin: 12px; color: #141414; }}\n\
#controls {{ display: flex; gap: 10px; align-items: center; margin: 8px 0; flex-wrap: wrap; }}\n\
#scrub {{ width: 320px; }}\n\
canvas {{ display: block; border: 1px solid #ccc; cursor: grab; touch-action: none; }}\n\
</style>\n</head>\n<body>\n<h3>{title}</h3>\n<div id=\"controls\">\n\
<button id=\"play\" type=\"button\">Pause</button>\n\
<input id=\"scrub\" type=\"range\" min=\"0\" max=\"0\" value=\"0\" step=\"1\" aria-label=\"frame\">\n\
<span id=\"frame-label\"></span>\n\
<label>speed <select id=\"speed\"><option value=\"0.25\">0.25x</option><option value=\"0.5\">0.5x</option>\
<option value=\"1\" selected>1x</option><option value=\"2\">2x</option><option value=\"4\">4x</option></select></label>\n\
<label><input id=\"orbit\" type=\"checkbox\"> auto-orbit</label>\n\
<span>drag the picture to orbit; space plays/pauses</span>\n\
</div>\n<canvas id=\"view\" width=\"{w}\" height=\"{h}\"></canvas>\n\
<div id=\"status\" data-errors=\"0\" data-ready=\"no\" hidden></div>\n\
<script type=\"application/json\" id=\"csgn-data\">{json}</script>\n<script>\n{js}</script>\n</body>\n</html>\n",
        title = xml_escape(&options.title),
        w = columns as u32 * options.panel_width,
        h = panels.len().div_ceil(columns) as u32 * (options.panel_height + 18),
        json = json.replace("</", "<\\/"),
        js = PLAYER_JS,
    );
    io::write_atomic(path, page.as_bytes())?;
    let views = framing.panels().iter().map(|p| p.mode()).collect();
    Ok(PlayerReport { n_frames, stride, subsampled: stride > 1, n_bytes: page.len(), views })
}

/// `"frame_labels":[...],` with the label of every shown frame, for a panel that has them; empty
/// otherwise.
fn frame_labels_field(panel: &Panel<'_>, frames: &[usize]) -> String {
    match panel.frame_labels() {
        Some(labels) => {
            let shown: Vec<&str> = frames.iter().map(|&f| labels[f].as_str()).collect();
            format!("\"frame_labels\":{},", serde_json::to_string(&shown).expect("strings serialise"))
        }
        None => String::new(),
    }
}

/// The embedded data: camera, layout, and per panel its label, colour, bones, view (mode, centre,
/// radius, the largest |x| and |y| of its projection at the starting angle, and the followed centre per
/// frame as flat x, y, z or `null`) and frames (flat x, y, z per joint in the y-up frame).
fn player_json(
    panels: &[Panel<'_>],
    options: &PlayerOptions,
    framing: &Framing,
    range: Range<usize>,
    stride: usize,
    columns: usize,
) -> String {
    let num = |v: f64| fmt_num(v, options.decimals);
    let perspective = match options.camera.projection {
        Projection::Orthographic => 0.0,
        Projection::Perspective { distance } => distance,
    };
    let mut out = String::new();
    let _ = write!(
        out,
        "{{\"fps\":{},\"stride\":{stride},\"first_frame\":{},\"azimuth\":{},\"elevation\":{},\"perspective\":{},\
\"view\":\"{}\",\"panel_width\":{},\"panel_height\":{},\"fit_window\":{},\"columns\":{columns},\"panels\":[",
        num(options.fps),
        range.start,
        num(options.camera.azimuth_deg),
        num(options.camera.elevation_deg),
        num(perspective),
        options.view,
        options.panel_width,
        options.panel_height,
        options.fit_window,
    );
    // Panels on the shared fit share one scale too: the largest reach of any of them.
    let shared_half = panels
        .iter()
        .zip(framing.panels())
        .filter(|(_, view)| view.mode() == ViewMode::Shared)
        .fold([0.0f64; 2], |acc, (panel, view)| {
            let h = view.unit_half_extent(panel, &range);
            [acc[0].max(h[0]), acc[1].max(h[1])]
        });
    for (panel_idx, panel) in panels.iter().enumerate() {
        if panel_idx > 0 {
            out.push(',');
        }
        let [r, g, b] = panel_colour(panel_idx);
        let label = serde_json::Value::String(panel.label().to_string()).to_string();
        let _ = write!(
            out,
            "{{\"label\":{label},\"colour\":\"#{r:02x}{g:02x}{b:02x}\",\"n_joints\":{},\"edges\":[",
            panel.skeleton().n_joints()
        );
        for (edge_idx, (a, b)) in panel.skeleton().edges().iter().enumerate() {
            let _ = write!(out, "{}[{a},{b}]", if edge_idx > 0 { "," } else { "" });
        }
        let end = range.end.min(panel.n_frames());
        let start = range.start.min(end.saturating_sub(1));
        let frames: Vec<usize> =
            if start < end { (start..end).step_by(stride).collect() } else { vec![end - 1] };
        let view = framing.panel(panel_idx);
        let centre = view.fit().centre();
        let half =
            if view.mode() == ViewMode::Shared { shared_half } else { view.unit_half_extent(panel, &range) };
        let _ = write!(
            out,
            "],\"view\":\"{}\",\"centre\":[{},{},{}],\"radius\":{},\"half_extent\":[{},{}],{}\"track\":",
            view.mode(),
            num(centre[0]),
            num(centre[1]),
            num(centre[2]),
            fmt_num(view.fit().radius(), options.decimals.max(6)),
            fmt_num(half[0], options.decimals.max(6)),
            fmt_num(half[1], options.decimals.max(6)),
            frame_labels_field(panel, &frames),
        );
        if view.followed_centre(start).is_some() {
            out.push('[');
            for (k, &frame) in frames.iter().enumerate() {
                let c = view.followed_centre(frame).expect("a followed panel has a centre in every frame");
                let _ =
                    write!(out, "{}{},{},{}", if k > 0 { "," } else { "" }, num(c[0]), num(c[1]), num(c[2]));
            }
            out.push(']');
        } else {
            out.push_str("null");
        }
        out.push_str(",\"frames\":[");
        for (k, &frame) in frames.iter().enumerate() {
            out.push_str(if k > 0 { ",[" } else { "[" });
            for joint_idx in 0..panel.skeleton().n_joints() {
                if joint_idx > 0 {
                    out.push(',');
                }
                match panel.joint(frame, joint_idx) {
                    Some(p) => {
                        let q = options.camera.up.to_y_up(p);
                        let _ = write!(out, "{},{},{}", num(q[0]), num(q[1]), num(q[2]));
                    }
                    None => out.push_str("null,null,null"),
                }
            }
            out.push(']');
        }
        out.push_str("]}");
    }
    out.push_str("]}");
    out
}
