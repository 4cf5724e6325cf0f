//! Graphviz DOT text.

use std::fmt::Write;

/// Escapes a string for use inside a double-quoted DOT identifier.
pub(crate) fn dot_escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// An undirected DOT graph with nodes `v0`, `v1`, ... labelled by `labels` (unescaped), the centre drawn
/// as a double circle, and one `--` line per edge.
pub(crate) fn write_dot(
    escaped_name: &str,
    labels: &[String],
    edges: &[(usize, usize)],
    centre: usize,
) -> String {
    let mut out = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(out, "graph \"{escaped_name}\" {{");
    let _ = writeln!(out, "  node [shape=circle, fontsize=10];");
    for (v, label) in labels.iter().enumerate() {
        let shape = if v == centre { ", shape=doublecircle" } else { "" };
        let _ = writeln!(out, "  v{v} [label=\"{}\"{shape}];", dot_escape(label));
    }
    for &(a, b) in edges {
        let _ = writeln!(out, "  v{a} -- v{b};");
    }
    out.push_str("}\n");
    out
}
