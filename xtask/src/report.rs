//! The tables of a reproduction, side by side with the paper's numbers, as Markdown (`REPORT.md`),
//! CSV and JSON.

use std::fmt::Write as _;

use csgn_metrics::{Protocol, Report};
use csgn_train::diagnostics::SampleDiagnostics;
use serde::Serialize;

use crate::options::TableId;

/// One cell: a measured value, or text saying why it is missing.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cell {
    /// A number.
    Value(f64),
    /// `missing: <why>`.
    Missing(String),
}

impl Cell {
    /// The value, if any.
    pub fn value(&self) -> Option<f64> {
        match self {
            Cell::Value(v) => Some(*v),
            Cell::Missing(_) => None,
        }
    }

    /// The cell as table text: the value with two decimals, or `missing: <why>`.
    pub fn text(&self) -> String {
        match self {
            Cell::Value(v) => format!("{v:.2}"),
            Cell::Missing(why) => format!("missing: {why}"),
        }
    }
}

/// One row of a reproduced table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowResult {
    /// The group of the paper's table (Table 3: `Singular`, `Single`, `Spectrum`), or empty.
    pub group: String,
    /// The row label.
    pub label: String,
    /// The measured cells, one per column of the table.
    pub cells: Vec<Cell>,
    /// The paper's values, one per paper column (`None` for the paper's dashes); absent when the
    /// paper has no such row.
    pub paper: Option<Vec<Option<f64>>>,
    /// The run folder the numbers come from (relative to the output folder).
    pub run: Option<String>,
    /// The full evaluation (all protocols, standard deviations), when the row was evaluated.
    pub evaluation: Option<Report>,
    /// Bone lengths, joint speed and range of the row's generated sequences against held-out real
    /// clips, when the row was evaluated.
    pub diagnostics: Option<SampleDiagnostics>,
}

impl RowResult {
    /// The cell under `column`.
    pub fn cell(&self, columns: &[String], column: &str) -> Option<&Cell> {
        columns.iter().position(|c| c == column).and_then(|i| self.cells.get(i))
    }
}

/// One reproduced table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableResult {
    /// Which table.
    pub table: TableId,
    /// The caption.
    pub title: String,
    /// The measured columns.
    pub columns: Vec<String>,
    /// The paper's columns.
    pub paper_columns: Vec<String>,
    /// The dataset of the paper's columns.
    pub paper_dataset: String,
    /// The rows.
    pub rows: Vec<RowResult>,
    /// What differs from the paper, and the checks.
    pub notes: Vec<String>,
}

impl TableResult {
    /// The row labelled `label`.
    pub fn row(&self, label: &str) -> Option<&RowResult> {
        self.rows.iter().find(|r| r.label == label)
    }
}

/// The measured columns of `table`.
pub fn columns(table: TableId) -> Vec<String> {
    let names: &[&str] = match table {
        TableId::Table2 => &["FID Short", "FID Ensemble", "FID Time", "IS Short", "IS Ensemble", "IS Time"],
        TableId::Table3 => &["FID^e", "FID^t"],
        TableId::Table4 => &[
            "Param paper size, effective (M)",
            "Param paper size, stored (M)",
            "Param trained size (M)",
            "FID^e",
            "FID^t",
        ],
    };
    names.iter().map(|s| s.to_string()).collect()
}

/// The paper's columns of `table`.
pub fn paper_columns(table: TableId) -> Vec<String> {
    let names: &[&str] = match table {
        TableId::Table2 => &["FID Short", "FID Ensemble", "FID Time", "IS Short", "IS Ensemble", "IS Time"],
        TableId::Table3 => &["FID^e", "FID^t"],
        TableId::Table4 => &["Param (M)", "FID^e", "FID^t"],
    };
    names.iter().map(|s| s.to_string()).collect()
}

/// The caption of `table`.
pub fn title(table: TableId) -> &'static str {
    match table {
        TableId::Table2 => {
            "Table 2. Human action generation: FID (lower is better) and IS (higher is better)"
        }
        TableId::Table3 => "Table 3. FID with different length scales of the GP prior",
        TableId::Table4 => "Table 4. Design decisions in graph modelling, with parameter counts",
    }
}

/// The FID and IS cells of an evaluation for `table`'s score columns (`FID Short` ...).
pub fn score_cells(table: TableId, report: &Report) -> Vec<Cell> {
    let fid = |p| report.score(p).map_or(Cell::Missing("not computed".into()), |s| Cell::Value(s.fid));
    let is = |p| report.score(p).map_or(Cell::Missing("not computed".into()), |s| Cell::Value(s.inception));
    match table {
        TableId::Table2 => vec![
            fid(Protocol::Short),
            fid(Protocol::Ensemble),
            fid(Protocol::Time),
            is(Protocol::Short),
            is(Protocol::Ensemble),
            is(Protocol::Time),
        ],
        TableId::Table3 | TableId::Table4 => vec![fid(Protocol::Ensemble), fid(Protocol::Time)],
    }
}

/// The FID columns of Table 2.
pub const FID_COLUMNS: [&str; 3] = ["FID Short", "FID Ensemble", "FID Time"];

/// Whether trained CSGN has a lower FID than the untrained generator in every FID column of Table 2:
/// `(column, trained, untrained)` for every column, or `None` when either row lacks numbers.
pub fn trained_vs_untrained(table2: &TableResult) -> Option<Vec<(String, f64, f64)>> {
    let (trained, untrained) = (table2.row("CSGN")?, table2.row("CSGN, untrained")?);
    FID_COLUMNS
        .iter()
        .map(|&c| {
            let t = trained.cell(&table2.columns, c)?.value()?;
            let u = untrained.cell(&table2.columns, c)?.value()?;
            Some((c.to_string(), t, u))
        })
        .collect()
}

/// The paper's qualitative Table 2 finding for one autoregressive baseline: its mean-time FID exceeds
/// its mean-ensemble FID by more than CSGN's does. Returns `(baseline gap, CSGN gap)` when both rows
/// have numbers.
pub fn time_gap(table2: &TableResult, baseline: &str) -> Option<(f64, f64)> {
    let gap = |label: &str| -> Option<f64> {
        let row = table2.row(label)?;
        Some(
            row.cell(&table2.columns, "FID Time")?.value()?
                - row.cell(&table2.columns, "FID Ensemble")?.value()?,
        )
    };
    Some((gap(baseline)?, gap("CSGN")?))
}

fn paper_text(value: Option<f64>) -> String {
    value.map_or("—".to_string(), |v| format!("{v:.2}"))
}

/// The table as Markdown: measured columns, then the paper's columns, then the notes.
pub fn to_markdown(table: &TableResult) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "### {}\n", table.title);
    let mut header = vec!["Group".to_string(), "Row".to_string()];
    header.extend(table.columns.iter().map(|c| format!("{c} (ours)")));
    header.extend(table.paper_columns.iter().map(|c| format!("{c} (paper, {})", table.paper_dataset)));
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
    for row in &table.rows {
        let mut cells = vec![row.group.clone(), row.label.clone()];
        match row.cells.first() {
            // A row missing for one reason states it once.
            Some(Cell::Missing(why)) if row.cells.iter().all(|c| c == &row.cells[0]) => {
                cells.push(format!("missing: {why}"));
                cells.extend(row.cells[1..].iter().map(|_| "—".to_string()));
            }
            _ => cells.extend(row.cells.iter().map(Cell::text)),
        }
        match &row.paper {
            Some(values) => cells.extend(values.iter().map(|v| paper_text(*v))),
            None => cells.extend(table.paper_columns.iter().map(|_| "not in the paper".to_string())),
        }
        let _ = writeln!(out, "| {} |", cells.join(" | "));
    }
    let diagnosed: Vec<_> =
        table.rows.iter().filter_map(|r| r.diagnostics.as_ref().map(|d| (r, d))).collect();
    if !diagnosed.is_empty() {
        let _ = writeln!(
            out,
            "\nSample diagnostics of the same generated sequences against the held-out real clips (what the \
             classifier's features may not show): the length-weighted bone-length error `sum |l - L| / sum L` \
             (0 for the data's bones, about 1 for joints collapsed to a point), the relative standard \
             deviation of bone lengths over time (0 for rigid bones), the mean joint speed as a multiple of \
             the data's (0: frozen), and the fraction of frames with a coordinate outside the data's range.\n"
        );
        let _ = writeln!(
            out,
            "| Row | bone-length error | bone length rel. std | joint speed / data's | frames out of range |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|");
        for (row, d) in diagnosed {
            let _ = writeln!(
                out,
                "| {} | {:.3} | {:.3} | {:.2} | {:.2} |",
                row.label,
                d.bone_length_error_weighted,
                d.bone_rel_std_mean,
                d.speed_ratio,
                d.frac_frames_out_of_range
            );
        }
    }
    if !table.notes.is_empty() {
        out.push('\n');
        for note in &table.notes {
            let _ = writeln!(out, "- {note}");
        }
    }
    out
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// The table as CSV: `group,row,<measured columns>,paper <columns>,run`, values with full precision.
pub fn to_csv(table: &TableResult) -> String {
    let mut header = vec!["group".to_string(), "row".to_string()];
    header.extend(table.columns.iter().cloned());
    header.extend(table.paper_columns.iter().map(|c| format!("paper {c}")));
    header.push("run".to_string());
    let mut out = header.iter().map(|h| csv_field(h)).collect::<Vec<_>>().join(",");
    out.push('\n');
    for row in &table.rows {
        let mut fields = vec![row.group.clone(), row.label.clone()];
        fields.extend(row.cells.iter().map(|c| match c {
            Cell::Value(v) => format!("{v}"),
            Cell::Missing(why) => format!("missing: {why}"),
        }));
        match &row.paper {
            Some(values) => fields.extend(values.iter().map(|v| v.map_or(String::new(), |v| format!("{v}")))),
            None => fields.extend(table.paper_columns.iter().map(|_| String::new())),
        }
        fields.push(row.run.clone().unwrap_or_default());
        out.push_str(&fields.iter().map(|f| csv_field(f)).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}
