//! Training curves: a generic reader for JSON-lines logs (one series per numeric field) and SVG panels
//! of curves with axes, ticks and legends.

use std::fmt::Write as _;
use std::path::Path;

use crate::io::{fmt_num, xml_escape};
use crate::raster::{PANEL_COLOURS, Rgb};
use crate::{VizError, io};

/// One named curve: (x, y) points in order of x as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// The name (a JSON field path such as `wasserstein` or `diagnostics.speed_ratio`).
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// Reads a JSON-lines log: every non-empty line must be a JSON object. Each numeric field becomes a
/// series (nested objects give dotted names, arrays and non-numeric values are skipped, `null` leaves a
/// gap); x is the field `x_field` when the line has it as a number, else the 1-based line number.
/// Series come in the order their names first appear (the fields of one line in alphabetical order).
pub fn read_jsonl_series(path: &Path, x_field: &str) -> Result<Vec<Series>, VizError> {
    let text = std::fs::read_to_string(path).map_err(|e| VizError::io(path, "read", e))?;
    parse_jsonl_series(&text, path, x_field)
}

/// [`read_jsonl_series`] on text already read (`path` names it in errors).
pub fn parse_jsonl_series(text: &str, path: &Path, x_field: &str) -> Result<Vec<Series>, VizError> {
    let mut series: Vec<Series> = Vec::new();
    for (line_idx, line) in text.lines().enumerate() {
        let line_no = line_idx + 1;
        if line.trim().is_empty() {
            continue;
        }
        let value: serde_json::Value = serde_json::from_str(line).map_err(|e| VizError::Json {
            path: path.to_path_buf(),
            line: line_no,
            message: format!("not JSON: {e}"),
        })?;
        let serde_json::Value::Object(object) = value else {
            return Err(VizError::Json {
                path: path.to_path_buf(),
                line: line_no,
                message: "expected a JSON object".into(),
            });
        };
        let x = object.get(x_field).and_then(serde_json::Value::as_f64).unwrap_or(line_no as f64);
        let mut fields = Vec::new();
        flatten("", &object, x_field, &mut fields);
        for (name, y) in fields {
            if !y.is_finite() {
                continue;
            }
            match series.iter_mut().find(|s| s.name == name) {
                Some(s) => s.points.push((x, y)),
                None => series.push(Series { name, points: vec![(x, y)] }),
            }
        }
    }
    Ok(series)
}

/// Numeric leaves of a JSON object with dotted names (the top-level `x_field` excluded).
fn flatten(
    prefix: &str,
    object: &serde_json::Map<String, serde_json::Value>,
    x_field: &str,
    out: &mut Vec<(String, f64)>,
) {
    for (key, value) in object {
        if prefix.is_empty() && key == x_field {
            continue;
        }
        let name = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
        match value {
            serde_json::Value::Number(n) => {
                if let Some(v) = n.as_f64() {
                    out.push((name, v));
                }
            }
            serde_json::Value::Object(inner) => flatten(&name, inner, x_field, out),
            _ => {}
        }
    }
}

/// Options of [`write_curves_svg`].
#[derive(Clone, Debug, PartialEq)]
pub struct CurveOptions {
    /// Title on top of the picture.
    pub title: String,
    /// Which series share a panel: each inner list names the series of one panel (names not found are
    /// skipped, series not named get a panel each, after the groups). Empty: one panel per series.
    pub groups: Vec<Vec<String>>,
    /// Panels per row.
    pub columns: usize,
    /// Width of one panel in pixels.
    pub panel_width: u32,
    /// Height of one panel in pixels.
    pub panel_height: u32,
    /// Label of the x axis.
    pub x_label: String,
}

impl Default for CurveOptions {
    fn default() -> CurveOptions {
        CurveOptions {
            title: "training curves".into(),
            groups: Vec::new(),
            columns: 3,
            panel_width: 360,
            panel_height: 240,
            x_label: "step".into(),
        }
    }
}

impl CurveOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VizError> {
        if !(1..=16).contains(&self.columns) {
            return Err(VizError::option(
                "CurveOptions::columns",
                format!("{} is not in 1..=16", self.columns),
            ));
        }
        if !(120..=4096).contains(&self.panel_width) || !(100..=4096).contains(&self.panel_height) {
            return Err(VizError::option(
                "CurveOptions::panel_width/panel_height",
                format!("{} x {} is outside 120..=4096 x 100..=4096", self.panel_width, self.panel_height),
            ));
        }
        Ok(())
    }
}

/// What [`write_curves_svg`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CurvesReport {
    /// Number of panels.
    pub n_panels: usize,
    /// Number of curves (one `<polyline>` each).
    pub n_curves: usize,
}

/// The series of each panel (indices into `series`), following [`CurveOptions::groups`].
fn panel_groups(series: &[Series], groups: &[Vec<String>]) -> Vec<Vec<usize>> {
    let mut used = vec![false; series.len()];
    let mut panels = Vec::new();
    for group in groups {
        let members: Vec<usize> = group
            .iter()
            .filter_map(|name| series.iter().position(|s| &s.name == name))
            .filter(|&idx| !std::mem::replace(&mut used[idx], true))
            .collect();
        if !members.is_empty() {
            panels.push(members);
        }
    }
    panels.extend((0..series.len()).filter(|&idx| !used[idx]).map(|idx| vec![idx]));
    panels
}

/// "Nice" tick values covering `[lo, hi]` (steps of 1, 2 or 5 times a power of ten, about `n` ticks).
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let step =
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * magnitude).find(|s| *s >= raw).unwrap_or(10.0 * magnitude);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A y-range narrower than this fraction of its values is drawn as a constant.
const NOISE_SPAN: f64 = 1e-4;

/// Formats a tick label compactly, with the digits that tell ticks `step` apart.
fn tick_label(value: f64, step: f64) -> String {
    let a = value.abs();
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    if a != 0.0 && (!(1e-3..1e5).contains(&a) || decimals > 6) {
        // Significant digits beyond the first that the step needs.
        let digits = (a.log10().floor() - step.log10().floor()).clamp(1.0, 12.0) as usize;
        return format!("{value:.digits$e}");
    }
    fmt_num(value, decimals)
}

/// Writes panels of curves as an SVG picture: each panel has a frame, x and y ticks with labels, the
/// x-axis label and a legend; each series is one `<polyline>` (gaps of `null` values are bridged).
/// Fails when there is no series or no finite point.
pub fn write_curves_svg(
    path: &Path,
    series: &[Series],
    options: &CurveOptions,
) -> Result<CurvesReport, VizError> {
    options.validate()?;
    let svg = curves_svg(series, options)?;
    io::write_atomic(path, svg.0.as_bytes())?;
    Ok(svg.1)
}

/// The SVG text and its report.
fn curves_svg(series: &[Series], options: &CurveOptions) -> Result<(String, CurvesReport), VizError> {
    let series: Vec<Series> = series.iter().filter(|s| !s.points.is_empty()).cloned().collect();
    if series.is_empty() {
        return Err(VizError::Empty("no series with points".into()));
    }
    let panels = panel_groups(&series, &options.groups);
    let (pw, ph) = (options.panel_width as f64, options.panel_height as f64);
    let columns = options.columns.min(panels.len());
    let rows = panels.len().div_ceil(columns);
    let title_h = 30.0;
    let (width, height) = (columns as f64 * pw, title_h + rows as f64 * ph);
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
    let mut n_curves = 0;
    for (panel_idx, members) in panels.iter().enumerate() {
        let ox = (panel_idx % columns) as f64 * pw;
        let oy = title_h + (panel_idx / columns) as f64 * ph;
        // Plot area inside the panel.
        let (left, right, top, bottom) =
            (ox + 58.0, ox + pw - 12.0, oy + 10.0 + 14.0 * members.len() as f64, oy + ph - 36.0);
        let points = members.iter().flat_map(|&idx| series[idx].points.iter());
        let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in points {
            if x.is_finite() && y.is_finite() {
                x_lo = x_lo.min(x);
                x_hi = x_hi.max(x);
                y_lo = y_lo.min(y);
                y_hi = y_hi.max(y);
            }
        }
        if !x_lo.is_finite() {
            return Err(VizError::Empty(format!("series '{}' has no finite point", series[members[0]].name)));
        }
        if x_hi <= x_lo {
            (x_lo, x_hi) = (x_lo - 0.5, x_hi + 0.5);
        }
        // A span below a ten-thousandth of the values is noise around a constant (f32 rounding of a
        // quantity that should not change): drawn as a constant, so that the ticks show distinct
        // values and the picture no variation that is not there.
        if y_hi - y_lo <= NOISE_SPAN * y_lo.abs().max(y_hi.abs()) {
            let mid = 0.5 * (y_lo + y_hi);
            (y_lo, y_hi) = (mid, mid);
        }
        if y_hi <= y_lo {
            let pad = if y_lo == 0.0 { 1.0 } else { 0.05 * y_lo.abs() };
            (y_lo, y_hi) = (y_lo - pad, y_hi + pad);
        } else {
            let pad = 0.04 * (y_hi - y_lo);
            (y_lo, y_hi) = (y_lo - pad, y_hi + pad);
        }
        let sx = |x: f64| left + (x - x_lo) / (x_hi - x_lo) * (right - left);
        let sy = |y: f64| bottom - (y - y_lo) / (y_hi - y_lo) * (bottom - top);
        let _ = writeln!(svg, "<g class=\"panel\">");
        let _ = writeln!(
            svg,
            "<rect class=\"frame\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#444444\"/>",
            fmt_num(left, 1),
            fmt_num(top, 1),
            fmt_num(right - left, 1),
            fmt_num(bottom - top, 1)
        );
        let x_ticks = nice_ticks(x_lo, x_hi, 5);
        let x_step = if x_ticks.len() > 1 { x_ticks[1] - x_ticks[0] } else { 1.0 };
        for &t in &x_ticks {
            let x = fmt_num(sx(t), 1);
            let _ = writeln!(
                svg,
                "<line class=\"tick\" x1=\"{x}\" y1=\"{b}\" x2=\"{x}\" y2=\"{b2}\" stroke=\"#444444\"/>\
<text x=\"{x}\" y=\"{ty}\" font-size=\"10\" text-anchor=\"middle\">{}</text>",
                tick_label(t, x_step),
                b = fmt_num(bottom, 1),
                b2 = fmt_num(bottom + 4.0, 1),
                ty = fmt_num(bottom + 15.0, 1)
            );
        }
        let y_ticks = nice_ticks(y_lo, y_hi, 4);
        let y_step = if y_ticks.len() > 1 { y_ticks[1] - y_ticks[0] } else { 1.0 };
        for &t in &y_ticks {
            let y = fmt_num(sy(t), 1);
            let _ = writeln!(
                svg,
                "<line class=\"tick\" x1=\"{l2}\" y1=\"{y}\" x2=\"{l}\" y2=\"{y}\" stroke=\"#444444\"/>\
<line class=\"grid\" x1=\"{l}\" y1=\"{y}\" x2=\"{r}\" y2=\"{y}\" stroke=\"#e4e4e4\"/>\
<text x=\"{tx}\" y=\"{y}\" dy=\"3\" font-size=\"10\" text-anchor=\"end\">{}</text>",
                tick_label(t, y_step),
                l = fmt_num(left, 1),
                l2 = fmt_num(left - 4.0, 1),
                r = fmt_num(right, 1),
                tx = fmt_num(left - 6.0, 1)
            );
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\">{}</text>",
            fmt_num(0.5 * (left + right), 1),
            fmt_num(bottom + 29.0, 1),
            xml_escape(&options.x_label)
        );
        for (k, &idx) in members.iter().enumerate() {
            let s = &series[idx];
            let colour = curve_colour(k);
            let mut coords = String::new();
            for &(x, y) in s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()) {
                if !coords.is_empty() {
                    coords.push(' ');
                }
                let _ = write!(coords, "{},{}", fmt_num(sx(x), 2), fmt_num(sy(y), 2));
            }
            let _ = writeln!(
                svg,
                "<polyline class=\"curve\" data-series=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\" points=\"{coords}\"/>",
                xml_escape(&s.name)
            );
            n_curves += 1;
            let ly = oy + 14.0 + 14.0 * k as f64;
            let _ = writeln!(
                svg,
                "<g class=\"legend\"><line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{colour}\" stroke-width=\"2\"/>\
<text x=\"{}\" y=\"{y}\" dy=\"4\" font-size=\"11\">{}</text></g>",
                fmt_num(left + 4.0, 1),
                fmt_num(left + 22.0, 1),
                fmt_num(left + 26.0, 1),
                xml_escape(&s.name),
                y = fmt_num(ly, 1)
            );
        }
        let _ = writeln!(svg, "</g>");
    }
    svg.push_str("</svg>\n");
    Ok((svg, CurvesReport { n_panels: panels.len(), n_curves }))
}

/// The SVG colour of the `k`-th curve of a panel.
fn curve_colour(k: usize) -> String {
    let extra: [Rgb; 2] = [[214, 39, 40], [23, 190, 207]];
    let [r, g, b] =
        if k < PANEL_COLOURS.len() { PANEL_COLOURS[k] } else { extra[(k - PANEL_COLOURS.len()) % 2] };
    format!("#{r:02x}{g:02x}{b:02x}")
}
