//! The tables of a reproduction, side by side with the paper's numbers, as Markdown (`REPORT.md`),
//! CSV and JSON.

use std::fmt::Write as _;

use csgn_metrics::bootstrap::percentile_interval;
use csgn_metrics::{Bootstrap, FidInfinity, Interval, Protocol, Report};
use csgn_train::diagnostics::SampleDiagnostics;
use serde::Serialize;

use crate::options::TableId;

/// The values of one cell over the repeats of a row: their mean, their sample standard deviation and
/// the values themselves, repeat 0 first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    /// The mean over the repeats.
    pub mean: f64,
    /// The sample standard deviation over the repeats (divisor `n - 1`).
    pub sd: f64,
    /// The value of every repeat.
    pub values: Vec<f64>,
}

impl Spread {
    /// The mean and sample standard deviation (`n - 1`) of `values`, which needs at least two.
    pub fn of(values: &[f64]) -> Option<Spread> {
        if values.len() < 2 {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sum_sq: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
        Some(Spread { mean, sd: (sum_sq / (n - 1.0)).sqrt(), values: values.to_vec() })
    }

    /// Whether two rows are told apart by their repeats: their means differ by more than the sum of their
    /// standard deviations, `|mean_a - mean_b| > sd_a + sd_b`.
    pub fn separated(&self, other: &Spread) -> bool {
        (self.mean - other.mean).abs() > self.sd + other.sd
    }
}

/// Coverage of every bootstrap interval of the report.
pub const INTERVAL_LEVEL: f64 = 0.95;

/// A score with its percentile bootstrap interval over the generated sequences (csgn-metrics'
/// `bootstrap`) and, with `--repeats`, its spread over the repeats.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// The score (the mean over the repeats with `--repeats`).
    pub value: f64,
    /// The 95 % percentile bootstrap interval ([`INTERVAL_LEVEL`]); over the repeats, the interval of
    /// the mean of the repeats' bootstrap replicates.
    pub interval: Interval,
    /// The spread over the repeats (absent for a single run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spread: Option<Spread>,
    /// The bootstrap replicates (replicate `b` of every score of one evaluation uses the same resample,
    /// so differences within a row can be bootstrapped); not written to the tables' files.
    #[serde(skip)]
    pub replicates: Vec<f64>,
}

impl Estimate {
    /// A single run's score with its bootstrap replicates; the interval is their percentile interval.
    pub fn from_replicates(value: f64, replicates: Vec<f64>) -> Estimate {
        Estimate {
            value,
            interval: percentile_interval(&replicates, INTERVAL_LEVEL),
            spread: None,
            replicates,
        }
    }
}

/// One cell: a measured value, a score with its bootstrap interval, the spread of a value over repeats,
/// or text saying why it is missing.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cell {
    /// A number (a single run, or a value every repeat shares such as a parameter count).
    Value(f64),
    /// A score with its bootstrap interval (and, over repeats, its spread).
    Estimate(Estimate),
    /// A number measured in every repeat of the row (`--repeats K`, K > 1).
    Spread(Spread),
    /// `missing: <why>`.
    Missing(String),
}

impl Cell {
    /// The value, if any (the mean over the repeats for a spread).
    pub fn value(&self) -> Option<f64> {
        match self {
            Cell::Value(v) => Some(*v),
            Cell::Estimate(estimate) => Some(estimate.value),
            Cell::Spread(spread) => Some(spread.mean),
            Cell::Missing(_) => None,
        }
    }

    /// The spread over the repeats, if the cell has one.
    pub fn spread(&self) -> Option<&Spread> {
        match self {
            Cell::Spread(spread) => Some(spread),
            Cell::Estimate(estimate) => estimate.spread.as_ref(),
            _ => None,
        }
    }

    /// The bootstrap interval, if the cell has one.
    pub fn interval(&self) -> Option<&Interval> {
        match self {
            Cell::Estimate(estimate) => Some(&estimate.interval),
            _ => None,
        }
    }

    /// The bootstrap replicates, if the cell has them.
    pub fn replicates(&self) -> Option<&[f64]> {
        match self {
            Cell::Estimate(estimate) if !estimate.replicates.is_empty() => Some(&estimate.replicates),
            _ => None,
        }
    }

    /// The cell as table text: the value with two decimals (`mean ± sd` for a spread), or
    /// `missing: <why>`.
    pub fn text(&self) -> String {
        self.text_with(2)
    }

    /// The cell as table text with `decimals` decimals.
    pub fn text_with(&self, decimals: usize) -> String {
        match self {
            Cell::Value(v) => format!("{v:.decimals$}"),
            Cell::Estimate(estimate) => {
                let interval =
                    format!("[{:.decimals$}, {:.decimals$}]", estimate.interval.low, estimate.interval.high);
                match &estimate.spread {
                    Some(spread) => {
                        format!("{:.decimals$} ± {:.decimals$} {interval}", spread.mean, spread.sd)
                    }
                    None => format!("{:.decimals$} {interval}", estimate.value),
                }
            }
            Cell::Spread(spread) => format!("{:.decimals$} ± {:.decimals$}", spread.mean, spread.sd),
            Cell::Missing(why) => format!("missing: {why}"),
        }
    }

    /// The cells of one column over the repeats of a row combined: a single cell as it is, the first
    /// missing cell when any repeat lacks the value, else the [`Spread`] of the values. Panics on an
    /// empty slice (a row without repeats has nothing to combine).
    pub fn combine(cells: &[Cell]) -> Cell {
        assert!(!cells.is_empty(), "Cell::combine: no cells to combine");
        if cells.len() == 1 {
            return cells[0].clone();
        }
        if let Some(missing) = cells.iter().find(|c| c.value().is_none()) {
            return missing.clone();
        }
        let values: Vec<f64> = cells.iter().filter_map(Cell::value).collect();
        let spread = Spread::of(&values).expect("at least two values");
        let replicates: Vec<&[f64]> = cells.iter().filter_map(Cell::replicates).collect();
        let n_replicates = replicates.first().map_or(0, |r| r.len());
        if replicates.len() == cells.len() && replicates.iter().all(|r| r.len() == n_replicates) {
            // The repeats are independent evaluations: replicate b of the mean is the mean of their
            // replicates b, whose percentile interval is the mean's bootstrap interval.
            let mean: Vec<f64> = (0..n_replicates)
                .map(|b| replicates.iter().map(|r| r[b]).sum::<f64>() / replicates.len() as f64)
                .collect();
            let mut estimate = Estimate::from_replicates(spread.mean, mean);
            estimate.spread = Some(spread);
            return Cell::Estimate(estimate);
        }
        Cell::Spread(spread)
    }

    /// The rows of per-repeat cells (`per_repeat[r][column]`) combined column by column with
    /// [`Cell::combine`]. Panics when the repeats have different numbers of cells.
    pub fn combine_columns(per_repeat: &[Vec<Cell>]) -> Vec<Cell> {
        let n_columns = per_repeat.first().map_or(0, Vec::len);
        assert!(
            per_repeat.iter().all(|cells| cells.len() == n_columns),
            "Cell::combine_columns: repeats with different numbers of cells"
        );
        (0..n_columns)
            .map(|col| Cell::combine(&per_repeat.iter().map(|cells| cells[col].clone()).collect::<Vec<_>>()))
            .collect()
    }
}

/// The sample-diagnostics columns under every table.
pub const DIAGNOSTIC_COLUMNS: [&str; 5] = [
    "bone-length error",
    "bone length rel. std",
    "joint speed / data's",
    "frames out of range",
    "classes made",
];

/// Decimals of the diagnostics columns in the report.
const DIAGNOSTIC_DECIMALS: [usize; 5] = [3, 3, 2, 2, 1];

/// The diagnostics numbers of [`DIAGNOSTIC_COLUMNS`] of one evaluation: the sample diagnostics and
/// the number of classes the evaluation classifier finds in at least half their fair share of the
/// snippets ([`csgn_metrics::classes_covered`]; missing for evaluations cached without it).
pub fn diagnostic_cells(evaluation: &crate::runs::Evaluation) -> Vec<Cell> {
    diagnostic_cells_of(&evaluation.diagnostics, &evaluation.class_shares)
}

/// The [`DIAGNOSTIC_COLUMNS`] of sample diagnostics `d` and the snippets' class shares (empty: not
/// counted).
pub fn diagnostic_cells_of(d: &SampleDiagnostics, class_shares: &[f64]) -> Vec<Cell> {
    let mut cells: Vec<Cell> =
        [d.bone_length_error_weighted, d.bone_rel_std_mean, d.speed_ratio, d.frac_frames_out_of_range]
            .into_iter()
            .map(Cell::Value)
            .collect();
    cells.push(if class_shares.is_empty() {
        Cell::Missing("evaluated before classes were counted".into())
    } else {
        Cell::Value(csgn_metrics::classes_covered(class_shares) as f64)
    });
    cells
}

/// One repeat of an evaluated row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RepeatResult {
    /// The repeat (0-based).
    pub repeat: usize,
    /// Its training seed.
    pub train_seed: u64,
    /// Its sampling seed.
    pub sample_seed: u64,
    /// Its run folder (relative to the output folder).
    pub run: String,
    /// Its evaluation (all protocols, standard deviations).
    pub evaluation: Report,
    /// Its sample diagnostics.
    pub diagnostics: SampleDiagnostics,
    /// The bias-corrected FID_inf of every protocol where it could be fitted, with the fit's points.
    pub fid_inf: Vec<FidInfinity>,
}

/// One row of a reproduced table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowResult {
    /// The group of the paper's table (Table 3: `Singular`, `Single`, `Spectrum`), or empty.
    pub group: String,
    /// The row label.
    pub label: String,
    /// The measured cells, one per column of the table (over the repeats: the mean, the standard
    /// deviation and the values).
    pub cells: Vec<Cell>,
    /// The paper's values, one per paper column (`None` for the paper's dashes); absent when the
    /// paper has no such row.
    pub paper: Option<Vec<Option<f64>>>,
    /// The run folder of repeat 0 (relative to the output folder).
    pub run: Option<String>,
    /// The full evaluation of repeat 0 (all protocols, standard deviations), when the row was evaluated.
    pub evaluation: Option<Report>,
    /// Bone lengths, joint speed and range of repeat 0's generated sequences against held-out real
    /// clips, when the row was evaluated.
    pub diagnostics: Option<SampleDiagnostics>,
    /// The [`DIAGNOSTIC_COLUMNS`] over the repeats (empty when the row was not evaluated).
    pub diagnostic_cells: Vec<Cell>,
    /// Every repeat's seeds, run and evaluation (empty when the row was not evaluated).
    pub repeats: Vec<RepeatResult>,
    /// The training budget of repeat 0's run (absent for rows that are not trained generators).
    pub budget: Option<Budget>,
    /// FID_inf of every FID column of the table ([`fid_columns`]), combined over the repeats; the
    /// report shows them as columns where the calibration calls for it ([`add_fid_inf_columns`]).
    #[serde(skip)]
    pub fid_inf_cells: Vec<Cell>,
    /// Repeat 0's bootstrap replicates, for the differences against the calibration rows
    /// ([`crate::calibration::difference_note`]).
    #[serde(skip)]
    pub bootstrap: Option<Bootstrap>,
}

/// What a generator row's training cost: steps, clips and frames seen and CPU time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Budget {
    /// Generator steps.
    pub steps: u64,
    /// Clips per batch.
    pub batch_size: usize,
    /// Frames per training clip.
    pub clip_frames: usize,
    /// Critic steps per generator step (absent for the autoregressive baselines, which have no critic).
    pub n_critic: Option<usize>,
    /// Clips the generator saw: `steps * batch`.
    pub generator_clips: u64,
    /// Clips the critic saw: `steps * batch * n_critic`.
    pub critic_clips: Option<u64>,
    /// Frames the generator produced for its updates: `steps * batch * clip_frames` (the budget rule
    /// of Table 2 holds this equal).
    pub generator_frames: u64,
    /// CPU-seconds of training (user + system, all threads), when recorded for the whole run.
    pub cpu_seconds: Option<f64>,
    /// Wall-clock seconds of training.
    pub wall_seconds: Option<f64>,
}

impl Budget {
    /// The budget of `steps` generator steps at `batch_size` clips of `clip_frames` frames with
    /// `n_critic` critic steps each.
    pub fn new(steps: u64, batch_size: usize, clip_frames: usize, n_critic: Option<usize>) -> Budget {
        let generator_clips = steps * batch_size as u64;
        Budget {
            steps,
            batch_size,
            clip_frames,
            n_critic,
            generator_clips,
            critic_clips: n_critic.map(|k| generator_clips * k as u64),
            generator_frames: generator_clips * clip_frames as u64,
            cpu_seconds: None,
            wall_seconds: None,
        }
    }
}

impl RowResult {
    /// A row labelled `label` in `group` with nothing measured yet.
    pub fn new(group: &str, label: &str) -> RowResult {
        RowResult {
            group: group.to_string(),
            label: label.to_string(),
            cells: Vec::new(),
            paper: None,
            run: None,
            evaluation: None,
            diagnostics: None,
            diagnostic_cells: Vec::new(),
            repeats: Vec::new(),
            budget: None,
            fid_inf_cells: Vec::new(),
            bootstrap: None,
        }
    }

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
    /// Which rows the repeats tell apart (absent with a single repeat).
    pub seed_spread: Option<SeedSpread>,
}

/// The seed-spread analysis of a table: on its main FID column and on the joint-speed diagnostic, which
/// pairs of rows are separated by more than their standard deviations over the repeats.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedSpread {
    /// The number of repeats `K`.
    pub repeats: usize,
    /// The training seed of every repeat.
    pub train_seeds: Vec<u64>,
    /// The sampling seed of every repeat.
    pub sample_seeds: Vec<u64>,
    /// The pairs on the main FID column ([`main_fid_column`]).
    pub fid: Separation,
    /// The pairs on the joint speed against the data's ([`JOINT_SPEED_COLUMN`]), which tells frozen and
    /// jittering generators apart where the classifier's FID may not.
    pub joint_speed: Separation,
}

/// Which pairs of rows one column's repeats tell apart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Separation {
    /// The column compared.
    pub column: String,
    /// Pairs of rows with `|mean_a - mean_b| > sd_a + sd_b`, in table order.
    pub separated: Vec<(String, String)>,
    /// Pairs of rows whose means lie within the sum of their standard deviations.
    pub not_separated: Vec<(String, String)>,
    /// Rows without a spread in the column (missing there), left out of the comparison.
    pub left_out: Vec<String>,
}

/// The diagnostics column the seed spread also judges: the mean joint speed as a multiple of the data's.
pub const JOINT_SPEED_COLUMN: &str = DIAGNOSTIC_COLUMNS[2];

impl Separation {
    /// Every pair of `rows` (name and cell, in table order) classified on `column`; rows whose cell has
    /// no spread are left out.
    fn of<'a>(column: &str, rows: impl IntoIterator<Item = (String, Option<&'a Cell>)>) -> Separation {
        let mut with_spread = Vec::new();
        let mut left_out = Vec::new();
        for (name, cell) in rows {
            match cell.and_then(Cell::spread) {
                Some(spread) => with_spread.push((name, spread)),
                None => left_out.push(name),
            }
        }
        let (mut separated, mut not_separated) = (Vec::new(), Vec::new());
        for (i, (name_a, a)) in with_spread.iter().enumerate() {
            for (name_b, b) in &with_spread[i + 1..] {
                let pair = (name_a.clone(), name_b.clone());
                if a.separated(b) { separated.push(pair) } else { not_separated.push(pair) }
            }
        }
        Separation { column: column.to_string(), separated, not_separated, left_out }
    }

    /// The sentences of the report on this column.
    fn markdown(&self) -> String {
        let pairs = |pairs: &[(String, String)]| {
            pairs.iter().map(|(a, b)| format!("{a} / {b}")).collect::<Vec<_>>().join("; ")
        };
        let n_pairs = self.separated.len() + self.not_separated.len();
        let mut text = String::new();
        if n_pairs == 0 {
            text.push_str("No two rows have numbers to compare.");
        } else if self.separated.is_empty() {
            let _ = write!(text, "No pair is separated (all {n_pairs} pairs lie within their spreads).");
        } else if self.not_separated.is_empty() {
            let _ =
                write!(text, "Every pair is separated ({n_pairs} of {n_pairs}): {}.", pairs(&self.separated));
        } else {
            let _ = write!(
                text,
                "Separated ({} of {n_pairs} pairs): {}. Not separated ({} of {n_pairs}): {}.",
                self.separated.len(),
                pairs(&self.separated),
                self.not_separated.len(),
                pairs(&self.not_separated)
            );
        }
        if !self.left_out.is_empty() {
            let _ = write!(text, " Rows without {} numbers: {}.", self.column, self.left_out.join(", "));
        }
        text
    }
}

/// The column a table's seed spread is judged on: FID^e for Table 3, FID^t (mean-time FID) otherwise.
pub fn main_fid_column(table: TableId) -> &'static str {
    match table {
        TableId::Table2 => "FID Time",
        TableId::Table3 => "FID^e",
        TableId::Table4 => "FID^t",
        TableId::Conditional => CONDITIONAL_COLUMNS[0],
    }
}

/// A row's name in the seed-spread paragraph: Table 3's labels with their group (`Spectrum 0 ~ 10`),
/// other rows by label.
fn row_name(table: TableId, row: &RowResult) -> String {
    if table == TableId::Table3 && !row.group.is_empty() {
        format!("{} {}", row.group, row.label)
    } else {
        row.label.clone()
    }
}

impl SeedSpread {
    /// The analysis of `table` (its cells already combined over the repeats) with the repeats' seeds.
    pub fn of(table: &TableResult, train_seeds: &[u64], sample_seeds: &[u64]) -> SeedSpread {
        let column = main_fid_column(table.table);
        let fid = Separation::of(
            column,
            table.rows.iter().map(|row| (row_name(table.table, row), row.cell(&table.columns, column))),
        );
        let speed_idx =
            DIAGNOSTIC_COLUMNS.iter().position(|c| *c == JOINT_SPEED_COLUMN).expect("a diagnostic");
        let joint_speed = Separation::of(
            JOINT_SPEED_COLUMN,
            table.rows.iter().map(|row| (row_name(table.table, row), row.diagnostic_cells.get(speed_idx))),
        );
        SeedSpread {
            repeats: train_seeds.len(),
            train_seeds: train_seeds.to_vec(),
            sample_seeds: sample_seeds.to_vec(),
            fid,
            joint_speed,
        }
    }

    /// The paragraph of the report.
    pub fn markdown(&self) -> String {
        let list = |seeds: &[u64]| seeds.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ");
        let mut text = format!(
            "Seed spread: every row was trained K = {} times (training seeds {}; sampling seeds {}); cells are \
             mean ± sample standard deviation (n - 1) over the repeats. On {}, a pair of rows counts as \
             separated when |mean_a - mean_b| > sd_a + sd_b. {}",
            self.repeats,
            list(&self.train_seeds),
            list(&self.sample_seeds),
            self.fid.column,
            self.fid.markdown(),
        );
        // Rows without diagnostics (none evaluated) give nothing to say about speed.
        if self.joint_speed.separated.len() + self.joint_speed.not_separated.len() > 0 {
            let _ = write!(
                text,
                " On the sample diagnostic {}, by the same rule: {}",
                self.joint_speed.column,
                self.joint_speed.markdown()
            );
        }
        text
    }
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
        TableId::Conditional => &CONDITIONAL_COLUMNS,
    };
    names.iter().map(|s| s.to_string()).collect()
}

/// The measured columns of the conditional table: recognition accuracy of the requested class
/// (top-1, top-5, in %), diversity and multimodality (Action2Motion's), FID short against every
/// table's real statistics and the mean FID per class against the held-out clips of each class, the
/// per-segment accuracy of three-action scripts (in %) and the joint acceleration at their transitions
/// over the real clips'.
pub const CONDITIONAL_COLUMNS: [&str; 8] = [
    "Top-1 (%)",
    "Top-5 (%)",
    "Diversity",
    "Multimodality",
    "FID Short",
    "FID per class (mean)",
    "Per-segment accuracy (%)",
    "Boundary / real acceleration",
];

/// The paper's columns of `table`.
pub fn paper_columns(table: TableId) -> Vec<String> {
    let names: &[&str] = match table {
        TableId::Table2 => &["FID Short", "FID Ensemble", "FID Time", "IS Short", "IS Ensemble", "IS Time"],
        TableId::Table3 => &["FID^e", "FID^t"],
        TableId::Table4 => &["Param (M)", "FID^e", "FID^t"],
        TableId::Conditional => &[],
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
        TableId::Conditional => {
            "Conditional table (not in the paper). Action-conditioned CSGN: the requested action, scripts of \
             actions, and the metrics of conditional generation"
        }
    }
}

/// The FID and IS cells of an evaluation for `table`'s score columns (`FID Short` ...), each with its
/// bootstrap interval from `bootstrap`.
pub fn score_cells(table: TableId, report: &Report, bootstrap: &Bootstrap) -> Vec<Cell> {
    let cell = |p: Protocol, fid: bool| match (report.score(p), bootstrap.of(p)) {
        (Some(s), Some(b)) if fid => {
            Cell::Estimate(Estimate::from_replicates(s.fid, b.fid_replicates.clone()))
        }
        (Some(s), Some(b)) => {
            Cell::Estimate(Estimate::from_replicates(s.inception, b.inception_replicates.clone()))
        }
        (Some(s), None) => Cell::Value(if fid { s.fid } else { s.inception }),
        (None, _) => Cell::Missing("not computed".into()),
    };
    let fid = |p| cell(p, true);
    let is = |p| cell(p, false);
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
        // Its cells come from `crate::conditional` (`lib::conditional_table`), not from this report.
        TableId::Conditional => Vec::new(),
    }
}

/// The FID columns of Table 2.
pub const FID_COLUMNS: [&str; 3] = ["FID Short", "FID Ensemble", "FID Time"];

/// The FID columns of `table` with their protocols.
pub fn fid_columns(table: TableId) -> Vec<(Protocol, &'static str)> {
    match table {
        TableId::Table2 => vec![
            (Protocol::Short, FID_COLUMNS[0]),
            (Protocol::Ensemble, FID_COLUMNS[1]),
            (Protocol::Time, FID_COLUMNS[2]),
        ],
        TableId::Table3 | TableId::Table4 => vec![(Protocol::Ensemble, "FID^e"), (Protocol::Time, "FID^t")],
        TableId::Conditional => Vec::new(),
    }
}

/// The name of the FID_inf column beside an FID column: `FID_inf Time` for `FID Time`, `FID_inf^e` for
/// `FID^e`.
pub fn fid_inf_column(column: &str) -> String {
    match column.strip_prefix("FID") {
        Some(rest) => format!("FID_inf{rest}"),
        None => format!("FID_inf {column}"),
    }
}

/// The column a claim about `column` is judged on: its FID_inf column where the table shows one, else
/// the column itself.
pub fn verdict_column(table: &TableResult, column: &str) -> String {
    let inf = fid_inf_column(column);
    if table.columns.contains(&inf) { inf } else { column.to_string() }
}

/// An FID_inf cell from one evaluation's fit and the column's bootstrap: the fitted value, with the
/// column's interval and replicates moved by the correction `FID_inf - FID` (the bias correction
/// shifts the estimate; its spread over resampled sequences is taken to be the column's).
pub fn fid_inf_cell(fit: Option<&FidInfinity>, column: &Cell) -> Cell {
    let Some(fit) = fit else {
        return Cell::Missing("FID_inf not fitted (too few sequences or snippets)".into());
    };
    match column {
        Cell::Estimate(estimate) => {
            let shift = fit.fid_inf - estimate.value;
            Cell::Estimate(Estimate {
                value: fit.fid_inf,
                interval: estimate.interval.shifted(shift),
                spread: None,
                replicates: estimate.replicates.iter().map(|r| r + shift).collect(),
            })
        }
        Cell::Missing(why) => Cell::Missing(why.clone()),
        _ => Cell::Value(fit.fid_inf),
    }
}

/// The share of the CSGN row's FID above which the held-out real row's FID counts as too large a bias
/// (issue 16: the held-out real sequences should score at most 20 % of CSGN).
pub const BIAS_SHARE: f64 = 0.2;

/// The calibration row of held-out real sequences.
pub const HELD_OUT_LABEL: &str = "real, held out";

/// Appends an FID_inf column after the table's columns for every FID column in which the held-out real
/// row scores more than [`BIAS_SHARE`] of the row `csgn_label`; returns the sentence saying which and
/// why (`None` when no column needs one or either row lacks numbers).
pub fn add_fid_inf_columns(table: &mut TableResult, csgn_label: &str) -> Option<String> {
    let mut added = Vec::new();
    for (idx, (_, column)) in fid_columns(table.table).into_iter().enumerate() {
        let value =
            |label: &str| table.row(label).and_then(|r| r.cell(&table.columns, column)).and_then(Cell::value);
        let (Some(real), Some(csgn)) = (value(HELD_OUT_LABEL), value(csgn_label)) else { continue };
        if real <= BIAS_SHARE * csgn {
            continue;
        }
        let name = fid_inf_column(column);
        table.columns.push(name.clone());
        for row in &mut table.rows {
            let cell = row.fid_inf_cells.get(idx).cloned().unwrap_or_else(|| match row.cells.first() {
                Some(Cell::Missing(why)) => Cell::Missing(why.clone()),
                _ => Cell::Missing("not a scored row".into()),
            });
            row.cells.push(cell);
        }
        added.push(format!("{column} (held-out real {real:.2} against {csgn_label} {csgn:.2})"));
    }
    (!added.is_empty()).then(|| {
        format!(
            "The held-out real sequences score more than {:.0} % of {csgn_label} in {}: the estimator's \
             small-sample bias is not small next to the differences between rows there, so the table also \
             gives the bias-corrected FID_inf (Chong and Forsyth, \"Effectively Unbiased FID and Inception Score \
             and where to find them\", CVPR 2020: the protocol's FID on random subsets of 1/2 to all of each \
             group, a line fitted against 1 / group size, its value at 0). An FID_inf cell's interval is the \
             bootstrap interval of its column moved by the correction. The verdict judges these columns on \
             FID_inf.",
            BIAS_SHARE * 100.0,
            added.join(", ")
        )
    })
}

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
    let diagnosed: Vec<_> = table.rows.iter().filter(|r| !r.diagnostic_cells.is_empty()).collect();
    if !diagnosed.is_empty() {
        let _ = writeln!(
            out,
            "\nSample diagnostics of the same generated sequences against the held-out real clips (what the \
             classifier's features may not show): the length-weighted bone-length error `sum |l - L| / sum L` \
             (0 for the data's bones, about 1 for joints collapsed to a point), the relative standard \
             deviation of bone lengths over time (0 for rigid bones), the mean joint speed as a multiple of \
             the data's (0: frozen), the fraction of frames with a coordinate outside the data's range, and \
             the classes made: how many of the classifier's classes get at least half of a fair share \
             (1 / K) of the snippets, which shows a generator that drops actions even where its FID on \
             the actions it makes looks fair.\n"
        );
        let _ = writeln!(out, "| Row | {} |", DIAGNOSTIC_COLUMNS.join(" | "));
        let _ = writeln!(out, "|---{}|", "|---".repeat(DIAGNOSTIC_COLUMNS.len()));
        for row in diagnosed {
            let cells: Vec<String> = row
                .diagnostic_cells
                .iter()
                .zip(DIAGNOSTIC_DECIMALS)
                .map(|(cell, decimals)| cell.text_with(decimals))
                .collect();
            let _ = writeln!(out, "| {} | {} |", row.label, cells.join(" | "));
        }
    }
    let budgeted: Vec<_> = table.rows.iter().filter_map(|r| r.budget.as_ref().map(|b| (r, b))).collect();
    if !budgeted.is_empty() {
        let _ = writeln!(
            out,
            "\nBudgets of the generator rows (repeat 0's run): generator steps, clips per batch, frames per clip, \
             critic steps per generator step, clips the generator saw (steps x batch), frames the generator \
             saw (steps x batch x frames; the rule that Table 2 holds equal), clips the critic saw (steps x \
             batch x critic steps; the autoregressive baselines have no critic), and the CPU-seconds (all \
             threads) and wall-clock seconds of training where the run recorded them.\n"
        );
        let _ = writeln!(
            out,
            "| Row | steps | batch | frames per clip | critic steps | clips seen by G | frames seen by G | clips \
             seen by the critic | CPU-s | wall-s |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
        let dash = || "—".to_string();
        let seconds = |s: Option<f64>| s.map_or("not recorded".to_string(), |s| format!("{s:.0}"));
        for (row, b) in budgeted {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                row.label,
                b.steps,
                b.batch_size,
                b.clip_frames,
                b.n_critic.map_or_else(dash, |k| k.to_string()),
                b.generator_clips,
                b.generator_frames,
                b.critic_clips.map_or_else(dash, |c| c.to_string()),
                if b.steps == 0 { dash() } else { seconds(b.cpu_seconds) },
                if b.steps == 0 { dash() } else { seconds(b.wall_seconds) },
            );
        }
    }
    if let Some(spread) = &table.seed_spread {
        let _ = writeln!(out, "\n{}", spread.markdown());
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

/// The number of repeats of a table's rows (1 for a table of single runs).
fn n_repeats(table: &TableResult) -> usize {
    table.seed_spread.as_ref().map_or(1, |s| s.repeats)
}

/// The CSV columns of one measured column: the value alone with a single repeat; with `K` repeats the
/// mean, the standard deviation and the value of every repeat; with `interval`, the bootstrap interval's
/// `low` and `high` after the value.
fn csv_header_of(column: &str, repeats: usize, interval: bool) -> Vec<String> {
    let mut header = vec![column.to_string()];
    if interval {
        header.extend([format!("{column} low"), format!("{column} high")]);
    }
    if repeats > 1 {
        header.push(format!("{column} sd"));
        header.extend((1..=repeats).map(|r| format!("{column} repeat {r}")));
    }
    header
}

/// The CSV fields of one cell under [`csv_header_of`]'s columns.
fn csv_fields_of(cell: &Cell, repeats: usize, interval: bool) -> Vec<String> {
    let spread_fields = |spread: Option<&Spread>| -> Vec<String> {
        if repeats == 1 {
            return Vec::new();
        }
        let mut fields = vec![spread.map_or(String::new(), |s| format!("{}", s.sd))];
        fields.extend(
            (0..repeats)
                .map(|r| spread.and_then(|s| s.values.get(r)).map_or(String::new(), |v| format!("{v}"))),
        );
        fields
    };
    let interval_fields = |i: Option<&Interval>| -> Vec<String> {
        if !interval {
            return Vec::new();
        }
        match i {
            Some(i) => vec![format!("{}", i.low), format!("{}", i.high)],
            None => vec![String::new(), String::new()],
        }
    };
    let mut fields = match cell {
        Cell::Missing(why) => vec![format!("missing: {why}")],
        _ => vec![format!("{}", cell.value().expect("not missing"))],
    };
    fields.extend(interval_fields(cell.interval()));
    fields.extend(spread_fields(cell.spread()));
    fields
}

/// Whether any row's cell in measured column `col` has a bootstrap interval.
fn column_has_interval(table: &TableResult, col: usize) -> bool {
    table.rows.iter().any(|r| r.cells.get(col).and_then(Cell::interval).is_some())
}

/// The table as CSV: `group,row,<measured columns>,paper <columns>,run,<diagnostics columns>`, values
/// with full precision. With `K` repeats every measured and diagnostics column becomes the mean, `sd`
/// and `repeat 1` ... `repeat K`.
pub fn to_csv(table: &TableResult) -> String {
    let repeats = n_repeats(table);
    let intervals: Vec<bool> = (0..table.columns.len()).map(|col| column_has_interval(table, col)).collect();
    let mut header = vec!["group".to_string(), "row".to_string()];
    header.extend(table.columns.iter().zip(&intervals).flat_map(|(c, &i)| csv_header_of(c, repeats, i)));
    header.extend(table.paper_columns.iter().map(|c| format!("paper {c}")));
    header.push("run".to_string());
    header.extend(DIAGNOSTIC_COLUMNS.iter().flat_map(|c| csv_header_of(c, repeats, false)));
    let mut out = header.iter().map(|h| csv_field(h)).collect::<Vec<_>>().join(",");
    out.push('\n');
    for row in &table.rows {
        let mut fields = vec![row.group.clone(), row.label.clone()];
        fields.extend(row.cells.iter().zip(&intervals).flat_map(|(c, &i)| csv_fields_of(c, repeats, i)));
        match &row.paper {
            Some(values) => fields.extend(values.iter().map(|v| v.map_or(String::new(), |v| format!("{v}")))),
            None => fields.extend(table.paper_columns.iter().map(|_| String::new())),
        }
        fields.push(row.run.clone().unwrap_or_default());
        for col in 0..DIAGNOSTIC_COLUMNS.len() {
            match row.diagnostic_cells.get(col) {
                Some(cell) => fields.extend(csv_fields_of(cell, repeats, false)),
                None => fields.extend(csv_header_of("", repeats, false).into_iter().map(|_| String::new())),
            }
        }
        out.push_str(&fields.iter().map(|f| csv_field(f)).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn spread(mean: f64, sd: f64) -> Cell {
        // Three values with the given mean and sample standard deviation: mean - sd, mean, mean + sd.
        Cell::Spread(Spread::of(&[mean - sd, mean, mean + sd]).unwrap())
    }

    fn row(group: &str, label: &str, cells: Vec<Cell>) -> RowResult {
        RowResult { cells, ..RowResult::new(group, label) }
    }

    fn table3(rows: Vec<RowResult>) -> TableResult {
        TableResult {
            table: TableId::Table3,
            title: title(TableId::Table3).into(),
            columns: columns(TableId::Table3),
            paper_columns: paper_columns(TableId::Table3),
            paper_dataset: "NTU-RGB+D".into(),
            rows,
            notes: Vec::new(),
            seed_spread: None,
        }
    }

    #[test]
    fn spread_is_the_mean_and_the_n_minus_1_standard_deviation() {
        let s = Spread::of(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert!(close(s.mean, 3.0));
        // Squared deviations 4 + 1 + 0 + 9 = 14 over n - 1 = 3.
        assert!(close(s.sd, (14.0f64 / 3.0).sqrt()), "{}", s.sd);
        assert_eq!(s.values, vec![1.0, 2.0, 3.0, 6.0]);
        let two = Spread::of(&[10.0, 14.0]).unwrap();
        assert!(close(two.mean, 12.0) && close(two.sd, 8.0f64.sqrt()));
        assert!(Spread::of(&[5.0]).is_none(), "one value has no sample standard deviation");
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn cells_combine_over_repeats() {
        // A single repeat keeps its cell as it is (the plain reproduction).
        assert_eq!(Cell::combine(&[Cell::Value(4.5)]), Cell::Value(4.5));
        let combined = Cell::combine(&[Cell::Value(4.0), Cell::Value(6.0), Cell::Value(8.0)]);
        let s = combined.spread().expect("a spread over three repeats");
        assert!(close(s.mean, 6.0) && close(s.sd, 2.0));
        assert_eq!(s.values, vec![4.0, 6.0, 8.0]);
        assert_eq!(combined.value(), Some(6.0));
        // A repeat without the value leaves the cell missing with its reason.
        let missing = Cell::combine(&[Cell::Value(1.0), Cell::Missing("not computed".into())]);
        assert_eq!(missing, Cell::Missing("not computed".into()));
        // Column by column.
        let per_repeat =
            vec![vec![Cell::Value(1.0), Cell::Value(10.0)], vec![Cell::Value(3.0), Cell::Value(20.0)]];
        let columns = Cell::combine_columns(&per_repeat);
        assert_eq!(columns.len(), 2);
        assert!(close(columns[0].value().unwrap(), 2.0) && close(columns[1].value().unwrap(), 15.0));
        assert!(close(columns[1].spread().unwrap().sd, 50.0f64.sqrt()));
        assert_eq!(columns[1].spread().unwrap().values, vec![10.0, 20.0]);
    }

    #[test]
    fn rows_are_separated_only_when_the_means_differ_by_more_than_both_sds() {
        let a = Spread { mean: 10.0, sd: 1.0, values: vec![] };
        let far = Spread { mean: 12.5, sd: 1.0, values: vec![] };
        let near = Spread { mean: 11.5, sd: 1.0, values: vec![] };
        let touching = Spread { mean: 8.0, sd: 1.0, values: vec![] };
        assert!(a.separated(&far) && far.separated(&a));
        assert!(!a.separated(&near) && !near.separated(&a));
        // |10 - 8| = 2 = 1 + 1 is not more than the sum.
        assert!(!a.separated(&touching));
        assert!(near.separated(&touching), "|11.5 - 8| = 3.5 > 2");
    }

    #[test]
    fn seed_spread_classifies_every_pair_on_the_main_fid_column() {
        let mut table = table3(vec![
            row("Singular", "0", vec![spread(20.0, 1.0), spread(99.0, 50.0)]),
            row("Spectrum", "0 ~ 10", vec![spread(12.0, 2.0), spread(14.0, 0.1)]),
            row("Spectrum", "0 ~ 100", vec![spread(15.0, 2.0), spread(30.0, 0.1)]),
            row("Single", "100", vec![Cell::Missing("not computed".into()), spread(1.0, 0.1)]),
        ]);
        let s = SeedSpread::of(&table, &[1, 1001, 2001], &[501, 1501, 2501]);
        assert_eq!(main_fid_column(TableId::Table3), "FID^e");
        assert_eq!(s.fid.column, "FID^e");
        assert_eq!(s.repeats, 3);
        let pair = |a: &str, b: &str| (a.to_string(), b.to_string());
        // On FID^e: 20 ± 1 against 12 ± 2 and 15 ± 2 (8 > 3, 5 > 3); 12 ± 2 against 15 ± 2 (3 < 4).
        assert_eq!(
            s.fid.separated,
            vec![pair("Singular 0", "Spectrum 0 ~ 10"), pair("Singular 0", "Spectrum 0 ~ 100")]
        );
        assert_eq!(s.fid.not_separated, vec![pair("Spectrum 0 ~ 10", "Spectrum 0 ~ 100")]);
        assert_eq!(s.fid.left_out, vec!["Single 100".to_string()]);
        // These rows carry no diagnostics: nothing to compare on joint speed, and nothing said about it.
        assert_eq!(s.joint_speed.left_out.len(), 4);
        table.seed_spread = Some(s);
        let md = to_markdown(&table);
        assert!(md.contains("| Spectrum | 0 ~ 10 | 12.00 ± 2.00 | 14.00 ± 0.10 |"), "{md}");
        assert!(md.contains("| Single | 100 | missing: not computed | 1.00 ± 0.10 |"), "{md}");
        assert!(
            md.contains(
                "Seed spread: every row was trained K = 3 times (training seeds 1, 1001, 2001; sampling seeds \
                 501, 1501, 2501)"
            ),
            "{md}"
        );
        assert!(
            md.contains("On FID^e, a pair of rows counts as separated when |mean_a - mean_b| > sd_a + sd_b")
        );
        assert!(
            md.contains(
                "Separated (2 of 3 pairs): Singular 0 / Spectrum 0 ~ 10; Singular 0 / Spectrum 0 ~ 100. Not \
                 separated (1 of 3): Spectrum 0 ~ 10 / Spectrum 0 ~ 100."
            ),
            "{md}"
        );
        assert!(md.contains("Rows without FID^e numbers: Single 100."), "{md}");
        assert!(!md.contains("joint speed / data's, by the same rule"), "{md}");
    }

    #[test]
    fn seed_spread_also_judges_the_joint_speed() {
        let with_speed = |group: &str, label: &str, fid: Cell, speed: Cell| {
            let mut r = row(group, label, vec![fid, spread(1.0, 0.1)]);
            r.diagnostic_cells = vec![spread(0.5, 0.1), spread(0.1, 0.01), speed, spread(0.05, 0.01)];
            r
        };
        // FID cannot tell the rows apart; the joint speed separates the frozen row from the others.
        let table = table3(vec![
            with_speed("Singular", "inf", spread(30.0, 20.0), spread(0.01, 0.01)),
            with_speed("Spectrum", "0 ~ 10", spread(20.0, 10.0), spread(0.82, 0.14)),
            with_speed("Single", "1", spread(12.0, 7.0), spread(1.0, 0.3)),
        ]);
        let s = SeedSpread::of(&table, &[1, 1001, 2001], &[501, 1501, 2501]);
        assert!(s.fid.separated.is_empty());
        assert_eq!(s.joint_speed.column, "joint speed / data's");
        let pair = |a: &str, b: &str| (a.to_string(), b.to_string());
        assert_eq!(
            s.joint_speed.separated,
            vec![pair("Singular inf", "Spectrum 0 ~ 10"), pair("Singular inf", "Single 1")]
        );
        assert_eq!(s.joint_speed.not_separated, vec![pair("Spectrum 0 ~ 10", "Single 1")]);
        let text = s.markdown();
        assert!(
            text.contains(
                "No pair is separated (all 3 pairs lie within their spreads). On the sample diagnostic joint \
                 speed / data's, by the same rule: Separated (2 of 3 pairs): Singular inf / Spectrum 0 ~ 10; \
                 Singular inf / Single 1. Not separated (1 of 3): Spectrum 0 ~ 10 / Single 1."
            ),
            "{text}"
        );
    }

    #[test]
    fn seed_spread_says_plainly_when_no_pair_or_every_pair_is_separated() {
        let overlapping = table3(vec![
            row("Spectrum", "0 ~ 10", vec![spread(12.0, 2.0), spread(14.0, 1.0)]),
            row("Spectrum", "0 ~ 100", vec![spread(13.0, 2.0), spread(30.0, 1.0)]),
            row("Single", "10", vec![spread(15.0, 2.0), spread(30.0, 1.0)]),
        ]);
        let s = SeedSpread::of(&overlapping, &[1, 1001], &[501, 1501]);
        assert!(s.fid.separated.is_empty() && s.fid.not_separated.len() == 3);
        let text = s.markdown();
        assert!(text.ends_with("No pair is separated (all 3 pairs lie within their spreads)."), "{text}");
        let apart = table3(vec![
            row("Spectrum", "0 ~ 10", vec![spread(12.0, 0.5), spread(14.0, 1.0)]),
            row("Spectrum", "0 ~ 100", vec![spread(20.0, 0.5), spread(30.0, 1.0)]),
        ]);
        let text = SeedSpread::of(&apart, &[1, 1001], &[501, 1501]).markdown();
        assert!(
            text.ends_with("Every pair is separated (1 of 1): Spectrum 0 ~ 10 / Spectrum 0 ~ 100."),
            "{text}"
        );
    }

    #[test]
    fn the_main_fid_column_is_fid_t_where_there_is_one() {
        for table in TableId::ALL {
            let column = main_fid_column(table);
            assert!(columns(table).iter().any(|c| c == column), "{table}: {column}");
        }
        assert_eq!(main_fid_column(TableId::Table2), "FID Time");
        assert_eq!(main_fid_column(TableId::Table4), "FID^t");
    }

    #[test]
    fn repeated_diagnostics_and_csv_carry_mean_sd_and_every_repeat() {
        let mut r = row("Spectrum", "0 ~ 10", vec![spread(12.0, 2.0), Cell::Missing("not computed".into())]);
        r.diagnostic_cells = vec![spread(0.5, 0.25), spread(0.1, 0.01), spread(0.9, 0.2), spread(0.05, 0.01)];
        let mut table = table3(vec![r]);
        table.seed_spread = Some(SeedSpread::of(&table, &[1, 1001, 2001], &[501, 1501, 2501]));
        let md = to_markdown(&table);
        assert!(
            md.contains("| 0 ~ 10 | 0.500 ± 0.250 | 0.100 ± 0.010 | 0.90 ± 0.20 | 0.05 ± 0.01 |"),
            "{md}"
        );

        let csv = to_csv(&table);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 2);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(
            &header[..7],
            ["group", "row", "FID^e", "FID^e sd", "FID^e repeat 1", "FID^e repeat 2", "FID^e repeat 3"]
        );
        assert_eq!(header[7], "FID^t");
        let fields: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(fields.len(), header.len(), "{csv}");
        assert_eq!(&fields[..7], ["Spectrum", "0 ~ 10", "12", "2", "10", "12", "14"]);
        // A missing cell states its reason once and leaves its spread columns empty.
        assert_eq!(&fields[7..12], ["missing: not computed", "", "", "", ""]);
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}"));
        assert_eq!(fields[col("bone-length error")], "0.5");
        assert_eq!(fields[col("bone-length error sd")], "0.25");
        assert_eq!(fields[col("bone-length error repeat 3")], "0.75");

        let json = serde_json::to_value(&table).unwrap();
        let cell = &json["rows"][0]["cells"][0];
        assert_eq!(cell["mean"], 12.0);
        assert_eq!(cell["sd"], 2.0);
        assert_eq!(cell["values"], serde_json::json!([10.0, 12.0, 14.0]));
        assert_eq!(json["seed_spread"]["train_seeds"], serde_json::json!([1, 1001, 2001]));
    }

    #[test]
    fn single_runs_keep_plain_cells_and_columns() {
        let mut r = row("Spectrum", "0 ~ 10", vec![Cell::Value(12.345), Cell::Value(14.0)]);
        r.diagnostic_cells = vec![Cell::Value(0.5), Cell::Value(0.1), Cell::Value(0.9), Cell::Value(0.05)];
        let table = table3(vec![r]);
        let md = to_markdown(&table);
        assert!(md.contains("| Spectrum | 0 ~ 10 | 12.35 | 14.00 |"), "{md}");
        assert!(md.contains("| 0 ~ 10 | 0.500 | 0.100 | 0.90 | 0.05 |"), "{md}");
        assert!(!md.contains('±') && !md.contains("Seed spread"), "{md}");
        let csv = to_csv(&table);
        let header = csv.lines().next().unwrap();
        assert!(
            header.starts_with("group,row,FID^e,FID^t,paper FID^e,paper FID^t,run,bone-length error,"),
            "{header}"
        );
        assert!(!header.contains(" sd"), "{header}");
        let json = serde_json::to_value(&table).unwrap();
        assert_eq!(json["rows"][0]["cells"][0], 12.345);
    }
}
