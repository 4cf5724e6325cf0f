//! The paper's claims as checkable statements: every claim of sections 6.2 and 6.3 about Tables 2, 3
//! and 4, judged on our numbers as *holds* (separated in the paper's direction), *contradicted*
//! (separated the other way), *not separated*, or *not measured* (the rows are not in this run).
//!
//! Two rows are separated on a column when, with `--repeats`, their means differ by more than the sum
//! of their standard deviations over the seeds ([`crate::report::Spread::separated`]), and otherwise
//! when their 95 % bootstrap intervals do not overlap. A quantity derived within rows (one row's
//! ensemble against its time FID, a difference of gaps) is separated from 0 when its spread over the
//! seeds is smaller than its mean, or else when its bootstrap interval (the replicates of one
//! evaluation share their resample, so they pair) excludes 0. FID columns are judged on FID_inf where a
//! table shows it ([`crate::report::verdict_column`]). The same tests run on the paper's own numbers,
//! as exact values. A difference within floating-point rounding (`ROUNDING`, 1e-9 of the magnitudes)
//! separates nothing.

use std::fmt::Write as _;

use csgn_metrics::Interval;
use csgn_metrics::bootstrap::percentile_interval;
use serde::Serialize;

use crate::options::TableId;
use crate::plan::BASELINES;
use crate::report::{Cell, INTERVAL_LEVEL, Spread, TableResult, verdict_column};

/// How a claim fares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Separated in the paper's direction.
    Holds,
    /// Separated against the paper's direction.
    Contradicted,
    /// Measured, but the numbers do not tell the two sides apart.
    NotSeparated,
    /// Not measured: the rows are not in this run or have no numbers.
    NotMeasured,
}

impl Outcome {
    /// The word of the report.
    pub fn text(self) -> &'static str {
        match self {
            Outcome::Holds => "holds",
            Outcome::Contradicted => "contradicted",
            Outcome::NotSeparated => "not separated",
            Outcome::NotMeasured => "not measured",
        }
    }

    /// All parts must hold: contradicted when any part is, holds when every measured part does, not
    /// measured when none is.
    pub fn all(parts: &[Outcome]) -> Outcome {
        let measured: Vec<Outcome> = parts.iter().copied().filter(|&o| o != Outcome::NotMeasured).collect();
        if measured.is_empty() {
            Outcome::NotMeasured
        } else if measured.contains(&Outcome::Contradicted) {
            Outcome::Contradicted
        } else if measured.iter().all(|&o| o == Outcome::Holds) {
            Outcome::Holds
        } else {
            Outcome::NotSeparated
        }
    }

    /// One part must hold: holds when any part does, contradicted when every measured part is.
    pub fn any(parts: &[Outcome]) -> Outcome {
        let measured: Vec<Outcome> = parts.iter().copied().filter(|&o| o != Outcome::NotMeasured).collect();
        if measured.is_empty() {
            Outcome::NotMeasured
        } else if measured.contains(&Outcome::Holds) {
            Outcome::Holds
        } else if measured.iter().all(|&o| o == Outcome::Contradicted) {
            Outcome::Contradicted
        } else {
            Outcome::NotSeparated
        }
    }
}

/// One claim of the paper with its outcome on our numbers and on the paper's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// The table the claim is about.
    pub table: TableId,
    /// The paper's section.
    pub section: &'static str,
    /// The claim as a checkable statement.
    pub statement: String,
    /// Our numbers behind the outcome.
    pub evidence: String,
    /// The outcome on our numbers.
    pub outcome: Outcome,
    /// The outcome of the same test on the paper's numbers (exact values).
    pub paper: Outcome,
}

/// The verdict: every claim, and the rule that was applied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// The claims in the paper's order.
    pub claims: Vec<Claim>,
    /// What "separated" meant.
    pub rule: String,
}

/// Where a claim's numbers come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// Our cells (intervals, spreads).
    Ours,
    /// The paper's numbers, exact.
    Paper,
}

/// A claim's share of the short FID within which CSGN's ensemble FID counts as close to it (the paper:
/// 5.86 against 6.03 and 23.49 against 22.60, 3 % and 4 %).
pub const CLOSE_SHARE: f64 = 0.1;

struct Ctx<'a> {
    tables: &'a [TableResult],
}

impl Ctx<'_> {
    fn table(&self, id: TableId) -> Option<&TableResult> {
        self.tables.iter().find(|t| t.table == id)
    }

    /// The cell of row `label` in `column` of table `id` (ours: the verdict column, FID_inf where shown),
    /// when it has a value.
    fn cell(&self, source: Source, id: TableId, label: &str, column: &str) -> Option<Cell> {
        let table = self.table(id)?;
        let row = table.row(label)?;
        let cell = match source {
            Source::Ours => row.cell(&table.columns, &verdict_column(table, column))?.clone(),
            Source::Paper => {
                let idx = table.paper_columns.iter().position(|c| c == column)?;
                Cell::Value((*row.paper.as_ref()?.get(idx)?)?)
            }
        };
        cell.value().is_some().then_some(cell)
    }

    /// The labels of Table 2's baseline rows in this run.
    fn baselines(&self) -> Vec<&'static str> {
        let Some(table) = self.table(TableId::Table2) else { return Vec::new() };
        BASELINES.iter().copied().filter(|b| table.row(b).is_some()).collect()
    }
}

/// Differences smaller than this fraction of the magnitudes they are taken from are floating-point
/// rounding, not a measurement: a frozen generator's time and ensemble FID are one number computed
/// twice (24.280841645928593 and 24.280841645928597 in a default run), and must not separate.
const ROUNDING: f64 = 1e-9;

/// Whether `a` is better than `b` (lower when `lower_is_better`), by the rule of the module; values
/// within [`ROUNDING`] of each other are never separated.
fn compare(a: &Cell, b: &Cell, lower_is_better: bool, source: Source) -> Outcome {
    let (Some(va), Some(vb)) = (a.value(), b.value()) else { return Outcome::NotMeasured };
    if (va - vb).abs() <= ROUNDING * (va.abs() + vb.abs()) {
        return Outcome::NotSeparated;
    }
    let separated = match source {
        Source::Paper => true,
        Source::Ours => match (a.spread(), b.spread(), a.interval(), b.interval()) {
            (Some(sa), Some(sb), _, _) => sa.separated(sb),
            (_, _, Some(ia), Some(ib)) => !ia.overlaps(ib),
            _ => false,
        },
    };
    let a_better = if lower_is_better { va < vb } else { va > vb };
    match (separated, a_better) {
        (false, _) => Outcome::NotSeparated,
        (true, true) => Outcome::Holds,
        (true, false) => Outcome::Contradicted,
    }
}

/// A linear combination of cells: its value, and its bootstrap interval (from paired replicates) and
/// spread over the repeats where every cell has them.
#[derive(Debug, Clone, PartialEq)]
struct Derived {
    value: f64,
    interval: Option<Interval>,
    spread: Option<Spread>,
    /// The sum of the terms' magnitudes, `sum |c v|`: the scale of the quantity's rounding error.
    magnitude: f64,
}

impl Derived {
    fn of(terms: &[(f64, &Cell)]) -> Option<Derived> {
        let value = terms.iter().map(|(c, cell)| cell.value().map(|v| c * v)).sum::<Option<f64>>()?;
        let magnitude = terms.iter().filter_map(|(c, cell)| cell.value().map(|v| (c * v).abs())).sum();
        let replicates: Option<Vec<&[f64]>> = terms.iter().map(|(_, cell)| cell.replicates()).collect();
        let interval = replicates.and_then(|reps| {
            let n = reps[0].len();
            reps.iter().all(|r| r.len() == n).then(|| {
                let combined: Vec<f64> =
                    (0..n).map(|b| terms.iter().zip(&reps).map(|((c, _), r)| c * r[b]).sum()).collect();
                percentile_interval(&combined, INTERVAL_LEVEL)
            })
        });
        let spreads: Option<Vec<&Spread>> = terms.iter().map(|(_, cell)| cell.spread()).collect();
        let spread = spreads.and_then(|spreads| {
            let k = spreads[0].values.len();
            if !spreads.iter().all(|s| s.values.len() == k) {
                return None;
            }
            let values: Vec<f64> =
                (0..k).map(|r| terms.iter().zip(&spreads).map(|((c, _), s)| c * s.values[r]).sum()).collect();
            Spread::of(&values)
        });
        Some(Derived { value, interval, spread, magnitude })
    }

    /// Whether the quantity is positive, by the rule of the module; a quantity within rounding of 0
    /// ([`ROUNDING`] of its terms' magnitudes) is never separated from it.
    fn positive(&self, source: Source) -> Outcome {
        let rounding = ROUNDING * self.magnitude;
        let separated = self.value.abs() > rounding
            && match (source, &self.spread, &self.interval) {
                (Source::Paper, _, _) => true,
                (Source::Ours, Some(spread), _) => spread.mean.abs() > spread.sd,
                (Source::Ours, None, Some(interval)) => interval.low > rounding || interval.high < -rounding,
                (Source::Ours, None, None) => false,
            };
        match (separated, self.value > 0.0) {
            (false, _) => Outcome::NotSeparated,
            (true, true) => Outcome::Holds,
            (true, false) => Outcome::Contradicted,
        }
    }

    /// Whether `|value| <= tolerance`, by the rule of the module: holds when the whole interval (or
    /// `mean ± sd`) lies within the tolerance, contradicted when it lies wholly outside.
    fn within(&self, tolerance: f64, source: Source) -> Outcome {
        let (low, high) = match (source, &self.spread, &self.interval) {
            (Source::Paper, _, _) => (self.value, self.value),
            (Source::Ours, Some(s), _) => (s.mean - s.sd, s.mean + s.sd),
            (Source::Ours, None, Some(i)) => (i.low, i.high),
            (Source::Ours, None, None) => return Outcome::NotSeparated,
        };
        if low >= -tolerance && high <= tolerance {
            Outcome::Holds
        } else if low > tolerance || high < -tolerance {
            Outcome::Contradicted
        } else {
            Outcome::NotSeparated
        }
    }

    fn text(&self) -> String {
        let mut text = format!("{:.2}", self.value);
        if let Some(s) = &self.spread {
            let _ = write!(text, " ± {:.2}", s.sd);
        }
        if let Some(i) = &self.interval {
            let _ = write!(text, " [{:.2}, {:.2}]", i.low, i.high);
        }
        text
    }
}

/// A judged part of a claim and its sentence.
struct Part {
    outcome: Outcome,
    text: String,
}

impl Part {
    fn not_measured() -> Part {
        Part { outcome: Outcome::NotMeasured, text: String::new() }
    }
}

/// One side of a comparison: a row's cell in one table and column.
#[derive(Debug, Clone, Copy)]
struct Side {
    table: TableId,
    row: &'static str,
    column: &'static str,
}

/// The claim that `better` beats `worse` (lower is better for FID, higher for IS).
#[derive(Debug, Clone, Copy)]
struct Comparison {
    better: Side,
    worse: Side,
    lower_is_better: bool,
}

impl Comparison {
    /// `better` beats `worse`, FID-style (lower is better).
    fn fid(better: Side, worse: Side) -> Comparison {
        Comparison { better, worse, lower_is_better: true }
    }

    fn judge(&self, ctx: &Ctx<'_>, source: Source) -> Part {
        let (a, b) = (self.better, self.worse);
        let (Some(ca), Some(cb)) =
            (ctx.cell(source, a.table, a.row, a.column), ctx.cell(source, b.table, b.row, b.column))
        else {
            return Part::not_measured();
        };
        let outcome = compare(&ca, &cb, self.lower_is_better, source);
        let text = if a.column == b.column {
            format!("{}: {} {} vs {} {} ({})", a.column, a.row, ca.text(), b.row, cb.text(), outcome.text())
        } else {
            format!(
                "{} {} {} vs {} {} {} ({})",
                a.row,
                a.column,
                ca.text(),
                b.row,
                b.column,
                cb.text(),
                outcome.text()
            )
        };
        Part { outcome, text }
    }
}

fn summarise(parts: Vec<Part>, combine: fn(&[Outcome]) -> Outcome) -> (Outcome, String) {
    let outcome = combine(&parts.iter().map(|p| p.outcome).collect::<Vec<_>>());
    let texts: Vec<String> = parts.into_iter().filter(|p| !p.text.is_empty()).map(|p| p.text).collect();
    let evidence = if texts.is_empty() { "rows not in this run".to_string() } else { texts.join("; ") };
    (outcome, evidence)
}

/// How a claim is judged: the claims are data, and this is their one evaluator.
#[derive(Debug, Clone)]
enum Test {
    /// Every comparison holds.
    All(Vec<Comparison>),
    /// Some named group of comparisons holds entirely.
    AnyGroup(Vec<(&'static str, Vec<Comparison>)>),
    /// In each of `columns`, the best (lowest) of `candidates` beats `row`.
    BestOf {
        table: TableId,
        candidates: &'static [&'static str],
        row: &'static str,
        columns: &'static [&'static str],
    },
    /// The FID gap between `baseline` and CSGN (Table 2) is larger in the time than in the ensemble column.
    GapGrows { baseline: &'static str },
    /// CSGN's ensemble FID lies within [`CLOSE_SHARE`] of its short FID (Table 2).
    EnsembleCloseToShort,
    /// Every one of `methods` has a lower ensemble than time FID (Table 2).
    EnsembleBelowTime { methods: Vec<&'static str> },
}

impl Test {
    fn judge(&self, ctx: &Ctx<'_>, source: Source) -> (Outcome, String) {
        let t2 = TableId::Table2;
        let all = |comparisons: &[Comparison]| {
            summarise(comparisons.iter().map(|c| c.judge(ctx, source)).collect(), Outcome::all)
        };
        match self {
            Test::All(comparisons) => all(comparisons),
            Test::AnyGroup(groups) => {
                let per_group: Vec<(Outcome, String)> = groups
                    .iter()
                    .map(|(name, comparisons)| {
                        let (outcome, text) = all(comparisons);
                        (outcome, format!("{name}: {} [{text}]", outcome.text()))
                    })
                    .collect();
                let outcome = Outcome::any(&per_group.iter().map(|p| p.0).collect::<Vec<_>>());
                (outcome, per_group.into_iter().map(|p| p.1).collect::<Vec<_>>().join("; "))
            }
            Test::BestOf { table, candidates, row, columns } => {
                let parts = columns
                    .iter()
                    .map(|&column| {
                        let best = candidates
                            .iter()
                            .filter_map(|&c| ctx.cell(source, *table, c, column).map(|cell| (c, cell)))
                            .min_by(|a, b| {
                                a.1.value().expect("a value").total_cmp(&b.1.value().expect("a value"))
                            });
                        match best {
                            Some((best, _)) => Comparison::fid(
                                Side { table: *table, row: best, column },
                                Side { table: *table, row, column },
                            )
                            .judge(ctx, source),
                            None => Part::not_measured(),
                        }
                    })
                    .collect();
                summarise(parts, Outcome::all)
            }
            Test::GapGrows { baseline } => {
                let get = |label, column| ctx.cell(source, t2, label, column);
                let (Some(bt), Some(ct), Some(be), Some(ce)) = (
                    get(baseline, "FID Time"),
                    get("CSGN", "FID Time"),
                    get(baseline, "FID Ensemble"),
                    get("CSGN", "FID Ensemble"),
                ) else {
                    return (Outcome::NotMeasured, "rows not in this run".into());
                };
                let gap_t = Derived::of(&[(1.0, &bt), (-1.0, &ct)]).expect("values");
                let gap_e = Derived::of(&[(1.0, &be), (-1.0, &ce)]).expect("values");
                let d = Derived::of(&[(1.0, &bt), (-1.0, &ct), (-1.0, &be), (1.0, &ce)]).expect("values");
                let outcome = d.positive(source);
                let evidence = format!(
                    "gap in time {}, in ensemble {}; difference {} ({})",
                    gap_t.text(),
                    gap_e.text(),
                    d.text(),
                    outcome.text()
                );
                (outcome, evidence)
            }
            Test::EnsembleCloseToShort => {
                let (Some(e), Some(s)) =
                    (ctx.cell(source, t2, "CSGN", "FID Ensemble"), ctx.cell(source, t2, "CSGN", "FID Short"))
                else {
                    return (Outcome::NotMeasured, "rows not in this run".into());
                };
                let d = Derived::of(&[(1.0, &e), (-1.0, &s)]).expect("values");
                let tolerance = CLOSE_SHARE * s.value().expect("a value").abs();
                let outcome = d.within(tolerance, source);
                let evidence = format!(
                    "FID Ensemble {} - FID Short {} = {} against a tolerance of {tolerance:.2} ({})",
                    e.text(),
                    s.text(),
                    d.text(),
                    outcome.text()
                );
                (outcome, evidence)
            }
            Test::EnsembleBelowTime { methods } => {
                let parts = methods
                    .iter()
                    .map(|m| {
                        match (ctx.cell(source, t2, m, "FID Time"), ctx.cell(source, t2, m, "FID Ensemble")) {
                            (Some(t), Some(e)) => {
                                let d = Derived::of(&[(1.0, &t), (-1.0, &e)]).expect("values");
                                let outcome = d.positive(source);
                                Part {
                                    outcome,
                                    text: format!("{m}: time - ensemble = {} ({})", d.text(), outcome.text()),
                                }
                            }
                            _ => Part::not_measured(),
                        }
                    })
                    .collect();
                summarise(parts, Outcome::all)
            }
        }
    }
}

/// One claim of the paper before it is judged.
struct ClaimSpec {
    table: TableId,
    section: &'static str,
    statement: String,
    test: Test,
}

/// The FID columns of Tables 3 and 4.
const FID_COLUMNS: [&str; 2] = ["FID^e", "FID^t"];
/// Table 3's single length scales.
const SINGLE_SCALES: [&str; 4] = ["1", "10", "100", "1000"];
/// Table 4's graph designs.
const GRAPH_DESIGNS: [&str; 5] = ["ST-GCN", "ST-SGCN", "CSGN-GC", "CSGN", "CSGN-Narrow"];

/// The claims of sections 6.2 and 6.3 in the paper's order (the baselines are those in this run).
fn claims(ctx: &Ctx<'_>) -> Vec<ClaimSpec> {
    let (t2, t3, t4) = (TableId::Table2, TableId::Table3, TableId::Table4);
    let side = |table, row, column| Side { table, row, column };
    let claim = |table, section, statement: String, test| ClaimSpec { table, section, statement, test };
    let baselines = ctx.baselines();
    let mut out = Vec::new();
    // Table 2: CSGN beats every baseline, column by column.
    for (column, lower_is_better, what) in [
        ("FID Short", true, "FID Short is lower"),
        ("FID Ensemble", true, "FID Ensemble is lower"),
        ("FID Time", true, "FID Time is lower"),
        ("IS Short", false, "IS Short is higher"),
        ("IS Ensemble", false, "IS Ensemble is higher"),
        ("IS Time", false, "IS Time is higher"),
    ] {
        let comparisons = baselines
            .iter()
            .map(|b| Comparison {
                better: side(t2, "CSGN", column),
                worse: side(t2, b, column),
                lower_is_better,
            })
            .collect();
        out.push(claim(t2, "6.2", format!("CSGN's {what} than every baseline's"), Test::All(comparisons)));
    }
    // The autoregressive baselines' gap to CSGN grows from the ensemble to the time column.
    for baseline in ["ERD", "acLSTM"] {
        let statement = format!(
            "The FID gap between {baseline} and CSGN is larger in the time column than in the ensemble column"
        );
        out.push(claim(t2, "6.2", statement, Test::GapGrows { baseline }));
    }
    let statement = format!(
        "CSGN's FID Ensemble is close to its FID Short (within {:.0} % of FID Short)",
        CLOSE_SHARE * 100.0
    );
    out.push(claim(t2, "6.2", statement, Test::EnsembleCloseToShort));
    let methods = std::iter::once("CSGN").chain(baselines.iter().copied()).collect();
    out.push(claim(
        t2,
        "6.2",
        "Every method's FID Ensemble is lower than its FID Time".into(),
        Test::EnsembleBelowTime { methods },
    ));
    // Table 3.
    for (row, name) in [("0", "sigma = 0"), ("inf", "sigma = inf")] {
        out.push(claim(
            t3,
            "6.3",
            format!("{name} is worse than the best single length scale (FID^e and FID^t)"),
            Test::BestOf { table: t3, candidates: &SINGLE_SCALES, row, columns: &FID_COLUMNS },
        ));
    }
    for large in ["100", "1000"] {
        let comparisons = FID_COLUMNS
            .iter()
            .flat_map(|&c| ["1", "10"].map(|small| Comparison::fid(side(t3, small, c), side(t3, large, c))))
            .collect();
        out.push(claim(
            t3,
            "6.3",
            format!("A single length scale of {large} fails: worse than the single scales 1 and 10 (FID^e and FID^t)"),
            Test::All(comparisons),
        ));
    }
    let groups = ["0 ~ 10", "0 ~ 100"]
        .map(|spectrum| {
            let comparisons = FID_COLUMNS
                .iter()
                .flat_map(|&c| {
                    SINGLE_SCALES.map(|single| Comparison::fid(side(t3, spectrum, c), side(t3, single, c)))
                })
                .collect();
            (spectrum, comparisons)
        })
        .to_vec();
    out.push(claim(
        t3,
        "6.3",
        "The spectrum 0 ~ 10 or 0 ~ 100 beats every single length scale (FID^e and FID^t)".into(),
        Test::AnyGroup(groups),
    ));
    let mikudance = ctx.table(t3).is_some_and(|t| t.paper_dataset == "MikuDance");
    let (winner, loser, dataset) =
        if mikudance { ("10", "1", "MikuDance") } else { ("1", "10", "NTU-RGB+D") };
    let comparisons =
        FID_COLUMNS.iter().map(|&c| Comparison::fid(side(t3, winner, c), side(t3, loser, c))).collect();
    out.push(claim(
        t3,
        "6.3",
        format!("On {dataset} the single length scale {winner} beats {loser} (FID^e and FID^t)"),
        Test::All(comparisons),
    ));
    // Table 4.
    let comparisons = FID_COLUMNS
        .iter()
        .flat_map(|&c| {
            GRAPH_DESIGNS.map(|design| Comparison::fid(side(t4, design, c), side(t4, "Temp-Conv", c)))
        })
        .collect();
    out.push(claim(
        t4,
        "6.3",
        "Temp-Conv is worse than every graph design (FID^e and FID^t)".into(),
        Test::All(comparisons),
    ));
    for (better, worse, statement) in [
        (
            "ST-GCN",
            "ST-SGCN",
            "Spatially varying convolution without upsampling hurts: ST-SGCN is worse than ST-GCN",
        ),
        (
            "CSGN",
            "CSGN-GC",
            "Spatially varying convolution with upsampling helps: CSGN is better than CSGN-GC",
        ),
    ] {
        let comparisons =
            FID_COLUMNS.iter().map(|&c| Comparison::fid(side(t4, better, c), side(t4, worse, c))).collect();
        out.push(claim(t4, "6.3", format!("{statement} (FID^e and FID^t)"), Test::All(comparisons)));
    }
    let comparisons = baselines
        .iter()
        .flat_map(|b| {
            [("FID^e", "FID Ensemble"), ("FID^t", "FID Time")]
                .map(|(ours, theirs)| Comparison::fid(side(t4, "CSGN-Narrow", ours), side(t2, b, theirs)))
        })
        .collect();
    out.push(claim(
        t4,
        "6.3",
        "CSGN-Narrow still beats every baseline of Table 2 (its FID^e against their FID Ensemble, FID^t against \
         FID Time)"
            .into(),
        Test::All(comparisons),
    ));
    out
}

impl Verdict {
    /// Every claim judged on `tables` (their cells final: combined over the repeats, FID_inf columns
    /// added).
    pub fn of(tables: &[TableResult]) -> Verdict {
        let ctx = Ctx { tables };
        let claims = claims(&ctx)
            .into_iter()
            .map(|ClaimSpec { table, section, statement, test }| {
                let (outcome, evidence) = test.judge(&ctx, Source::Ours);
                let (paper, _) = test.judge(&ctx, Source::Paper);
                Claim { table, section, statement, evidence, outcome, paper }
            })
            .collect();
        let repeats = tables.iter().any(|t| t.seed_spread.is_some());
        let rule = if repeats {
            "with --repeats, two rows are separated when their means over the seeds differ by more than the sum \
             of their standard deviations (the Seed spread rule), and a difference within rows is separated \
             from 0 when its mean exceeds its standard deviation over the seeds"
        } else {
            "two rows are separated when their 95 % bootstrap intervals do not overlap, and a difference within \
             rows (one row's two columns, a difference of gaps) is separated from 0 when its own bootstrap \
             interval, from paired resamples, excludes 0"
        };
        Verdict { claims, rule: rule.to_string() }
    }

    /// How many claims have `outcome`.
    pub fn count(&self, outcome: Outcome) -> usize {
        self.claims.iter().filter(|c| c.outcome == outcome).count()
    }

    /// The one-line count: `7 of 20 hold, 2 contradicted, 5 not separated, 6 not measured`.
    pub fn count_line(&self) -> String {
        let mut line = format!(
            "{} of {} hold, {} contradicted, {} not separated",
            self.count(Outcome::Holds),
            self.claims.len(),
            self.count(Outcome::Contradicted),
            self.count(Outcome::NotSeparated)
        );
        let missing = self.count(Outcome::NotMeasured);
        if missing > 0 {
            let _ = write!(line, ", {missing} not measured (rows not in this run)");
        }
        line
    }

    /// The section "The paper's claims" of REPORT.md.
    pub fn markdown(&self) -> String {
        let mut md = String::from("## The paper's claims\n\n");
        let _ = writeln!(md, "**{}.**\n", self.count_line());
        let _ = writeln!(
            md,
            "Every claim of the paper's sections 6.2 and 6.3 about Tables 2 to 4 as a checkable statement, judged \
             on our numbers: *holds* (separated in the paper's direction), *contradicted* (separated the other \
             way), *not separated*, or *not measured*. Separated: {}. A claim made of several comparisons holds \
             when every measured comparison holds and is contradicted when any is. FID columns are judged on \
             FID_inf where the table shows an FID_inf column (see the note under the table). The last column \
             applies the same test to the paper's own numbers, taken as exact.\n",
            self.rule
        );
        let _ = writeln!(md, "| # | Section | Claim | Our numbers | Ours | Paper's numbers |");
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for (i, c) in self.claims.iter().enumerate() {
            let _ = writeln!(
                md,
                "| {} | {} ({}) | {} | {} | **{}** | {} |",
                i + 1,
                c.section,
                c.table,
                c.statement,
                c.evidence,
                c.outcome.text(),
                c.paper.text()
            );
        }
        md
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{Estimate, RowResult, columns, paper_columns, title};

    /// An estimate of `value` whose 200 replicates spread evenly over `value ± half_width`.
    fn est(value: f64, half_width: f64) -> Cell {
        let replicates: Vec<f64> =
            (0..200).map(|b| value - half_width + 2.0 * half_width * b as f64 / 199.0).collect();
        Cell::Estimate(Estimate::from_replicates(value, replicates))
    }

    fn table2(rows: Vec<(&str, Vec<Cell>)>) -> TableResult {
        TableResult {
            table: TableId::Table2,
            title: title(TableId::Table2).into(),
            columns: columns(TableId::Table2),
            paper_columns: paper_columns(TableId::Table2),
            paper_dataset: "NTU-RGB+D".into(),
            rows: rows
                .into_iter()
                .map(|(label, cells)| RowResult { cells, ..RowResult::new("", label) })
                .collect(),
            notes: Vec::new(),
            seed_spread: None,
        }
    }

    fn table_of(id: TableId, rows: Vec<(&str, Vec<Cell>)>) -> TableResult {
        TableResult {
            table: id,
            title: title(id).into(),
            columns: columns(id),
            paper_columns: paper_columns(id),
            ..table2(rows)
        }
    }

    fn claim<'a>(v: &'a Verdict, starts: &str) -> &'a Claim {
        v.claims.iter().find(|c| c.statement.starts_with(starts)).unwrap_or_else(|| panic!("{starts}"))
    }

    #[test]
    fn claims_hold_are_contradicted_or_not_separated_by_the_intervals() {
        // CSGN: short 10 ± 1, ensemble 10.8 ± 0.5, time 20 ± 1; IS 5 ± 1 everywhere (the percentile
        // interval of replicates evenly spread over value ± w is value ± 0.95 w).
        // ERD: short 30 ± 2 (CSGN holds), ensemble 11 ± 2 (overlaps: not separated), time 60 ± 2;
        // IS short 9 ± 1 (CSGN contradicted).
        let t = table2(vec![
            (
                "CSGN",
                vec![
                    est(10.0, 1.0),
                    est(10.8, 0.5),
                    est(20.0, 1.0),
                    est(5.0, 1.0),
                    est(5.0, 1.0),
                    est(5.0, 1.0),
                ],
            ),
            (
                "ERD",
                vec![
                    est(30.0, 2.0),
                    est(11.0, 2.0),
                    est(60.0, 2.0),
                    est(9.0, 1.0),
                    est(5.0, 1.0),
                    est(1.0, 0.2),
                ],
            ),
            ("CSGN, untrained", vec![est(99.0, 1.0); 6]),
        ]);
        let v = Verdict::of(&[t]);
        assert_eq!(claim(&v, "CSGN's FID Short").outcome, Outcome::Holds);
        assert_eq!(claim(&v, "CSGN's FID Ensemble").outcome, Outcome::NotSeparated);
        assert_eq!(claim(&v, "CSGN's FID Time").outcome, Outcome::Holds);
        assert_eq!(claim(&v, "CSGN's IS Short").outcome, Outcome::Contradicted);
        assert_eq!(claim(&v, "CSGN's IS Time").outcome, Outcome::Holds);
        // ERD's gap: 40 in time against 0.2 in ensemble: the difference's interval excludes 0.
        let gap = claim(&v, "The FID gap between ERD");
        assert_eq!(gap.outcome, Outcome::Holds, "{}", gap.evidence);
        assert_eq!(claim(&v, "The FID gap between acLSTM").outcome, Outcome::NotMeasured);
        // 10.8 against 10: the paired replicates of ensemble minus short run from 1.3 down to 0.3, an
        // interval neither within ± 1 nor wholly outside it.
        let close = claim(&v, "CSGN's FID Ensemble is close");
        assert_eq!(close.outcome, Outcome::NotSeparated, "{}", close.evidence);
        assert_eq!(claim(&v, "Every method's FID Ensemble").outcome, Outcome::Holds);
        // Tables 3 and 4 are not in this run.
        assert_eq!(claim(&v, "sigma = 0").outcome, Outcome::NotMeasured);
        assert_eq!(claim(&v, "CSGN-Narrow").outcome, Outcome::NotMeasured);
        assert_eq!(
            v.count_line(),
            format!(
                "5 of {} hold, 1 contradicted, 3 not separated, {} not measured (rows not in this run)",
                v.claims.len(),
                v.claims.len() - 9
            )
        );
        let md = v.markdown();
        assert!(md.starts_with("## The paper's claims\n\n**5 of "), "{md}");
        assert!(
            md.contains("FID Short: CSGN 10.00 [9.05, 10.95] vs ERD 30.00 [28.10, 31.90] (holds)"),
            "{md}"
        );
        assert!(md.contains("their 95 % bootstrap intervals do not overlap"), "{md}");
    }

    #[test]
    fn a_row_whose_time_fid_beats_its_ensemble_fid_contradicts_the_claim() {
        let t = table2(vec![
            (
                "CSGN",
                vec![
                    est(10.0, 0.5),
                    est(10.0, 0.5),
                    est(30.0, 0.5),
                    est(5.0, 1.0),
                    est(5.0, 1.0),
                    est(5.0, 1.0),
                ],
            ),
            (
                "ERD",
                vec![
                    est(30.0, 2.0),
                    est(40.0, 1.0),
                    est(20.0, 1.0),
                    est(9.0, 1.0),
                    est(5.0, 1.0),
                    est(1.0, 0.2),
                ],
            ),
        ]);
        let v = Verdict::of(&[t]);
        let c = claim(&v, "Every method's FID Ensemble");
        assert_eq!(c.outcome, Outcome::Contradicted, "{}", c.evidence);
        assert!(c.evidence.contains("ERD: time - ensemble = -20.00"), "{}", c.evidence);
        // ERD's gap shrinks from ensemble (30) to time (-10): contradicted.
        assert_eq!(claim(&v, "The FID gap between ERD").outcome, Outcome::Contradicted);
        // CSGN's ensemble equals its short FID: the paired difference is exactly 0, within ± 1.
        assert_eq!(claim(&v, "CSGN's FID Ensemble is close").outcome, Outcome::Holds);
    }

    #[test]
    fn a_frozen_row_whose_columns_differ_by_rounding_is_not_separated() {
        // A frozen generator's time and ensemble FID are one number computed twice (the values of
        // the default run of 2026-12-25): their difference, 4e-15, is rounding, not a finding.
        let exact = |v: f64| Cell::Estimate(Estimate::from_replicates(v, vec![v; 200]));
        let erd = [24.280841645928575, 24.280841645928593, 24.280841645928597];
        let t = table2(vec![
            (
                "CSGN",
                vec![
                    est(1.6, 0.5),
                    est(1.4, 0.3),
                    est(4.1, 0.5),
                    est(4.2, 0.3),
                    est(4.4, 0.2),
                    est(3.5, 0.1),
                ],
            ),
            ("ERD", vec![exact(erd[0]), exact(erd[1]), exact(erd[2]), exact(1.0), exact(1.0), exact(1.0)]),
        ]);
        let v = Verdict::of(&[t]);
        let c = claim(&v, "Every method's FID Ensemble");
        assert_eq!(c.outcome, Outcome::NotSeparated, "{}", c.evidence);
        assert!(
            c.evidence.contains("ERD: time - ensemble = 0.00 [0.00, 0.00] (not separated)"),
            "{}",
            c.evidence
        );
        // The same comparison of exact values a measurable distance apart still separates.
        assert_eq!(compare(&exact(24.0), &exact(24.001), true, Source::Ours), Outcome::Holds);
        assert_eq!(compare(&exact(erd[1]), &exact(erd[2]), true, Source::Ours), Outcome::NotSeparated);
        assert_eq!(compare(&exact(erd[1]), &exact(erd[2]), true, Source::Paper), Outcome::NotSeparated);
    }

    #[test]
    fn with_repeats_the_seed_spread_rule_decides() {
        let spread = |mean: f64, sd: f64| {
            let mut e = Estimate::from_replicates(mean, vec![mean - 0.1, mean, mean + 0.1]);
            e.spread = Spread::of(&[mean - sd, mean, mean + sd]);
            Cell::Estimate(e)
        };
        // Intervals far apart, but the seed spread overlaps: not separated.
        let mut t = table2(vec![("CSGN", vec![spread(10.0, 3.0); 6]), ("ERD", vec![spread(14.0, 3.0); 6])]);
        t.seed_spread = Some(crate::report::SeedSpread::of(&t, &[1, 1001, 2001], &[501, 1501, 2501]));
        let v = Verdict::of(&[t]);
        assert_eq!(claim(&v, "CSGN's FID Short").outcome, Outcome::NotSeparated);
        assert!(v.rule.contains("Seed spread rule"), "{}", v.rule);
    }

    #[test]
    fn the_paper_numbers_are_judged_as_exact_values() {
        let mut t = table2(vec![("CSGN", vec![est(1.0, 0.1); 6]), ("ERD", vec![est(2.0, 0.1); 6])]);
        t.rows[0].paper = Some([6.03, 5.86, 8.80, 15.40, 15.39, 12.71].map(Some).to_vec());
        t.rows[1].paper = Some([46.24, 41.60, 94.90, 5.11, 5.48, 1.18].map(Some).to_vec());
        let v = Verdict::of(&[t]);
        for c in &v.claims[..6] {
            assert_eq!(c.paper, Outcome::Holds, "{}", c.statement);
        }
        // 5.86 vs 6.03: within 10 %.
        assert_eq!(claim(&v, "CSGN's FID Ensemble is close").paper, Outcome::Holds);
        assert_eq!(claim(&v, "The FID gap between ERD").paper, Outcome::Holds);
    }

    #[test]
    fn the_claims_of_tables_3_and_4_compare_the_rows_they_name() {
        // FID^e and FID^t of every Table 3 row, each ± 0.5: sigma = 0 loses to the best single scale
        // (1), sigma = inf ties with it; 100 loses to 1 and 10, 1000 ties with 10 in FID^t; the
        // spectrum 0 ~ 100 beats every single scale, 0 ~ 10 does not.
        let fid = |e: f64, t: f64| vec![est(e, 0.5), est(t, 0.5)];
        let t3 = table_of(
            TableId::Table3,
            vec![
                ("0", fid(20.0, 30.0)),
                ("inf", fid(10.2, 12.0)),
                ("1", fid(10.0, 12.0)),
                ("10", fid(11.0, 14.0)),
                ("100", fid(15.0, 20.0)),
                ("1000", fid(16.0, 14.2)),
                ("0 ~ 10", fid(9.0, 12.1)),
                ("0 ~ 100", fid(5.0, 6.0)),
            ],
        );
        // Table 4: parameter columns, then FID^e and FID^t.
        let design =
            |e: f64, t: f64| vec![est(1.0, 0.0), est(1.0, 0.0), est(1.0, 0.0), est(e, 0.5), est(t, 0.5)];
        let t4 = table_of(
            TableId::Table4,
            vec![
                ("Temp-Conv", design(30.0, 40.0)),
                ("ST-GCN", design(10.0, 12.0)),
                ("ST-SGCN", design(14.0, 16.0)),
                ("CSGN-GC", design(9.0, 11.0)),
                ("CSGN", design(9.1, 11.2)),
                ("CSGN-Narrow", design(12.0, 13.0)),
            ],
        );
        let v = Verdict::of(&[t3, t4]);
        let outcome = |starts: &str| claim(&v, starts).outcome;
        assert_eq!(outcome("sigma = 0 "), Outcome::Holds);
        let inf = claim(&v, "sigma = inf");
        assert_eq!(inf.outcome, Outcome::NotSeparated, "{}", inf.evidence);
        assert!(inf.evidence.contains("FID^e: 1 10.00"), "the best single scale is 1: {}", inf.evidence);
        assert_eq!(outcome("A single length scale of 100"), Outcome::Holds);
        assert_eq!(outcome("A single length scale of 1000"), Outcome::NotSeparated);
        let spectrum = claim(&v, "The spectrum");
        assert_eq!(spectrum.outcome, Outcome::Holds, "{}", spectrum.evidence);
        assert!(spectrum.evidence.starts_with("0 ~ 10: not separated ["), "{}", spectrum.evidence);
        assert!(spectrum.evidence.contains("0 ~ 100: holds ["), "{}", spectrum.evidence);
        assert_eq!(outcome("On NTU-RGB+D the single length scale 1 beats 10"), Outcome::Holds);
        assert_eq!(outcome("Temp-Conv is worse"), Outcome::Holds);
        assert_eq!(outcome("Spatially varying convolution without upsampling hurts"), Outcome::Holds);
        // CSGN against CSGN-GC: the intervals overlap.
        assert_eq!(outcome("Spatially varying convolution with upsampling helps"), Outcome::NotSeparated);
        // No Table 2 in this run: the claims on it and against its baselines are not measured.
        assert_eq!(outcome("CSGN-Narrow still beats"), Outcome::NotMeasured);
        assert_eq!(outcome("CSGN's FID Short"), Outcome::NotMeasured);
        assert_eq!(outcome("The FID gap between ERD"), Outcome::NotMeasured);
    }

    #[test]
    fn outcomes_combine_all_and_any() {
        use Outcome::*;
        assert_eq!(Outcome::all(&[Holds, Holds, NotMeasured]), Holds);
        assert_eq!(Outcome::all(&[Holds, NotSeparated]), NotSeparated);
        assert_eq!(Outcome::all(&[Holds, Contradicted, NotSeparated]), Contradicted);
        assert_eq!(Outcome::all(&[NotMeasured]), NotMeasured);
        assert_eq!(Outcome::any(&[Contradicted, Holds]), Holds);
        assert_eq!(Outcome::any(&[Contradicted, Contradicted]), Contradicted);
        assert_eq!(Outcome::any(&[Contradicted, NotSeparated]), NotSeparated);
        assert_eq!(Outcome::any(&[]), NotMeasured);
    }
}
