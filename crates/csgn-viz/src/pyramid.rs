//! The graph pyramid drawn level by level, like the paper's Figure 4 (section 3.2).

use std::fmt::Write as _;
use std::path::Path;

use csgn_graph::{GraphPyramid, Skeleton};
use ndarray::ArrayView2;

use crate::io::{fmt_num, xml_escape};
use crate::{VizError, io};

/// Options of [`write_pyramid_svg`].
#[derive(Clone, Debug, PartialEq)]
pub struct PyramidOptions {
    /// Title on top of the picture.
    pub title: String,
    /// Width of one level's panel in pixels.
    pub panel_width: u32,
    /// Height of one level's panel in pixels.
    pub panel_height: u32,
    /// Draw the finest level's bones in light grey behind every level.
    pub show_context: bool,
    /// Write the joint name beside every vertex.
    pub vertex_labels: bool,
}

impl Default for PyramidOptions {
    fn default() -> PyramidOptions {
        PyramidOptions {
            title: "graph pyramid".into(),
            panel_width: 220,
            panel_height: 320,
            show_context: true,
            vertex_labels: false,
        }
    }
}

/// What [`write_pyramid_svg`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PyramidReport {
    /// Vertices drawn per level (`<circle class="vertex">` elements).
    pub vertices_per_level: Vec<usize>,
    /// Edges drawn per level (`<line class="edge">` elements).
    pub edges_per_level: Vec<usize>,
}

/// Writes the levels of `pyramid` side by side as SVG, finest first. Every level's vertices sit at
/// their original joints' positions `positions_2d` (`(V, 2)`, x right, y up, any units; see
/// [`crate::layout`]); its edges (original bones and the clique edges coarsening added) are drawn
/// between them, and each panel is titled with the level's vertex count. `skeleton` is the finest
/// level's graph (for the context bones and the joint names).
pub fn write_pyramid_svg(
    path: &Path,
    pyramid: &GraphPyramid,
    skeleton: &Skeleton,
    positions_2d: ArrayView2<'_, f32>,
    options: &PyramidOptions,
) -> Result<PyramidReport, VizError> {
    let (svg, report) = pyramid_svg(pyramid, skeleton, positions_2d, options)?;
    io::write_atomic(path, svg.as_bytes())?;
    Ok(report)
}

/// The SVG text and its report.
fn pyramid_svg(
    pyramid: &GraphPyramid,
    skeleton: &Skeleton,
    positions_2d: ArrayView2<'_, f32>,
    options: &PyramidOptions,
) -> Result<(String, PyramidReport), VizError> {
    let n_joints = skeleton.n_joints();
    if positions_2d.shape() != [n_joints, 2] {
        return Err(VizError::Shape {
            what: format!("2D positions for skeleton {}", skeleton.name()),
            expected: format!("({n_joints}, 2)"),
            found: positions_2d.shape().to_vec(),
        });
    }
    if let Some(((joint_idx, _), _)) = positions_2d.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(VizError::option(
            "positions_2d",
            format!("joint {joint_idx} ({}) has a non-finite coordinate", skeleton.joint_names()[joint_idx]),
        ));
    }
    if pyramid.level(0).n_vertices() != n_joints {
        return Err(VizError::Shape {
            what: format!("pyramid level 0 for skeleton {}", skeleton.name()),
            expected: format!("{n_joints} vertices"),
            found: vec![pyramid.level(0).n_vertices()],
        });
    }
    if !(80..=2048).contains(&options.panel_width) || !(80..=2048).contains(&options.panel_height) {
        return Err(VizError::option(
            "PyramidOptions::panel_width/panel_height",
            "must be in 80..=2048 pixels",
        ));
    }
    let (pw, ph) = (options.panel_width as f64, options.panel_height as f64);
    let (title_h, caption_h, margin) = (30.0, 26.0, 14.0);
    // One scale for all levels.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for row in positions_2d.rows() {
        for c in 0..2 {
            lo[c] = lo[c].min(row[c] as f64);
            hi[c] = hi[c].max(row[c] as f64);
        }
    }
    let (span_x, span_y) = ((hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9));
    let scale = ((pw - 2.0 * margin) / span_x).min((ph - caption_h - 2.0 * margin) / span_y);
    let n_levels = pyramid.n_levels();
    let (width, height) = (n_levels as f64 * pw, title_h + ph);
    let point = |level_idx: usize, joint_idx: usize| {
        let ox = level_idx as f64 * pw + 0.5 * pw;
        let oy = title_h + caption_h + 0.5 * (ph - caption_h);
        let x = ox + scale * (positions_2d[[joint_idx, 0]] as f64 - 0.5 * (lo[0] + hi[0]));
        let y = oy - scale * (positions_2d[[joint_idx, 1]] as f64 - 0.5 * (lo[1] + hi[1]));
        (fmt_num(x, 2), fmt_num(y, 2))
    };
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
font-family=\"sans-serif\">",
        w = fmt_num(width, 0),
        h = fmt_num(height, 0)
    );
    let _ = writeln!(svg, "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>");
    let _ = writeln!(
        svg,
        "<text x=\"{}\" y=\"20\" font-size=\"15\" text-anchor=\"middle\">{}</text>",
        fmt_num(width / 2.0, 1),
        xml_escape(&options.title)
    );
    let mut report = PyramidReport { vertices_per_level: Vec::new(), edges_per_level: Vec::new() };
    for (level_idx, level) in pyramid.levels().iter().enumerate() {
        let _ = writeln!(svg, "<g class=\"level\" data-level=\"{level_idx}\">");
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" font-size=\"13\" text-anchor=\"middle\">level {level_idx}: {} {}</text>",
            fmt_num(level_idx as f64 * pw + 0.5 * pw, 1),
            fmt_num(title_h + 16.0, 1),
            level.n_vertices(),
            if level.n_vertices() == 1 { "vertex" } else { "vertices" }
        );
        if options.show_context {
            for &(a, b) in skeleton.edges() {
                let ((x1, y1), (x2, y2)) = (point(level_idx, a), point(level_idx, b));
                let _ = writeln!(
                    svg,
                    "<line class=\"context\" x1=\"{x1}\" y1=\"{y1}\" x2=\"{x2}\" y2=\"{y2}\" stroke=\"#dddddd\" stroke-width=\"2\"/>"
                );
            }
        }
        let kept = level.kept();
        for &(a, b) in level.edges() {
            let ((x1, y1), (x2, y2)) = (point(level_idx, kept[a]), point(level_idx, kept[b]));
            let _ = writeln!(
                svg,
                "<line class=\"edge\" x1=\"{x1}\" y1=\"{y1}\" x2=\"{x2}\" y2=\"{y2}\" stroke=\"#1f77b4\" stroke-width=\"2\"/>"
            );
        }
        for (local_idx, &joint_idx) in kept.iter().enumerate() {
            let (x, y) = point(level_idx, joint_idx);
            let fill = if local_idx == level.centre() { "#d62728" } else { "#1f77b4" };
            let _ = writeln!(
                svg,
                "<circle class=\"vertex\" data-joint=\"{joint_idx}\" cx=\"{x}\" cy=\"{y}\" r=\"4\" fill=\"{fill}\"><title>{}</title></circle>",
                xml_escape(&skeleton.joint_names()[joint_idx])
            );
            if options.vertex_labels {
                let _ = writeln!(
                    svg,
                    "<text x=\"{x}\" y=\"{y}\" dx=\"6\" dy=\"-4\" font-size=\"8\">{}</text>",
                    xml_escape(&skeleton.joint_names()[joint_idx])
                );
            }
        }
        let _ = writeln!(svg, "</g>");
        report.vertices_per_level.push(level.n_vertices());
        report.edges_per_level.push(level.edges().len());
    }
    svg.push_str("</svg>\n");
    Ok((svg, report))
}
