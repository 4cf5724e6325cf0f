//! Atomic file output: every picture is written through [`csgn_fs::write_atomic`] (a temporary file
//! beside its target, synced, then renamed).

use std::path::Path;

use crate::VizError;

/// Writes `bytes` to `path` atomically.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), VizError> {
    csgn_fs::write_atomic(path, bytes).map_err(|e| VizError::io(&e.path, e.op, e.source))
}

/// Formats a coordinate for SVG/JSON with at most `decimals` decimals and no trailing zeros, so output
/// is short and identical across runs ("-0" becomes "0").
pub(crate) fn fmt_num(value: f64, decimals: usize) -> String {
    let mut s = format!("{value:.decimals$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" { "0".to_string() } else { s }
}

/// Escapes text for XML content and attribute values.
pub(crate) fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}
