//! The quick scale end to end on its reduced table set: an interrupted first call (a step budget), a
//! second call that resumes and finishes, a third that finds everything cached; then the structure and
//! sanity of the output.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use xtask::options::{ReproduceOptions, Scale, TableId};
use xtask::report::{Cell, TableResult};
use xtask::{Outcome, reproduce};

/// Steps the first call may train before it is "interrupted".
const BUDGET: u64 = 7;

struct Fixture {
    out: PathBuf,
    first: Outcome,
    second: Outcome,
    third: Outcome,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let out = std::env::temp_dir().join(format!("xtask-quick-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut options = ReproduceOptions::new(Scale::Quick, out.clone());
        options.progress = false;
        options.max_steps = Some(BUDGET);
        let first = reproduce(&options).expect("the interrupted call runs");
        options.max_steps = None;
        let second = reproduce(&options).expect("the resuming call runs");
        let third = reproduce(&options).expect("the cached call runs");
        Fixture { out: first.out.clone(), first, second, third }
    })
}

/// Generator steps of every quick-scale CSGN run.
fn quick_steps() -> u64 {
    xtask::plan::ScaleSettings::of(Scale::Quick).steps
}

/// Generator steps of every quick-scale baseline run: as many generator frames as a CSGN run sees.
fn quick_baseline_steps() -> u64 {
    let settings = xtask::plan::ScaleSettings::of(Scale::Quick);
    let steps = xtask::plan::equal_frames_steps(
        settings.steps,
        settings.batch_size,
        settings.seq_len,
        xtask::plan::TINY_BASELINE_BATCH,
        xtask::plan::TINY_BASELINE_FRAMES,
    );
    assert_eq!(settings.baseline_steps, steps);
    steps
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// The one cell of the conditional table that is missing by design: the real row's FID per class
/// (the real clips are the other side of that distance).
fn conditional_reference(table: &TableResult, row: &xtask::report::RowResult, col: usize) -> bool {
    table.table == TableId::Conditional
        && row.label == xtask::conditional::REAL_ROW
        && table.columns[col] == "FID per class (mean)"
}

fn table(outcome: &Outcome, id: TableId) -> &TableResult {
    outcome.tables.iter().find(|t| t.table == id).unwrap_or_else(|| panic!("{id} missing"))
}

#[test]
fn interruption_resumes_and_finished_work_is_skipped() {
    let f = fixture();
    assert!(!f.first.complete, "the step budget must interrupt the first call");
    assert_eq!(f.first.trained_steps, BUDGET);
    assert!(f.first.tables.is_empty());
    assert!(!f.out.join("REPORT.md").exists() || f.second.complete);

    assert!(f.second.complete);
    assert_eq!(f.second.resumed_runs, 1, "the interrupted run resumes from its checkpoint");
    let n_csgn = std::fs::read_dir(f.out.join("runs"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("csgn"))
        .count() as u64;
    let n_baselines = f.second.n_runs as u64 - n_csgn;
    let total_steps: u64 = quick_steps() * n_csgn + quick_baseline_steps() * n_baselines;
    assert_eq!(f.first.trained_steps + f.second.trained_steps, total_steps, "no step is trained twice");

    assert!(f.third.complete);
    assert_eq!(f.third.trained_steps, 0);
    assert_eq!(f.third.skipped_runs, f.third.n_runs);
    // Cached evaluations give the same tables (JSON keeps f64 to within the last bit).
    for (a, b) in f.third.tables.iter().zip(&f.second.tables) {
        for (row_a, row_b) in a.rows.iter().zip(&b.rows) {
            assert_eq!(row_a.label, row_b.label);
            for (x, y) in row_a.cells.iter().zip(&row_b.cells) {
                match (x.value(), y.value()) {
                    (Some(x), Some(y)) => assert!(close(x, y), "{} {}: {x} vs {y}", a.table, row_a.label),
                    (x, y) => assert_eq!(x, y),
                }
            }
        }
    }

    // Every run's log has each step exactly once, in order.
    let runs: Vec<_> = std::fs::read_dir(f.out.join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(runs.len(), f.second.n_runs);
    for run in
        runs.into_iter().filter(|r| r.file_name().is_some_and(|n| n.to_string_lossy().starts_with("csgn")))
    {
        let steps: Vec<u64> = xtask::runs::read_log(&run).unwrap().iter().map(|l| l.step).collect();
        assert_eq!(steps, (1..=quick_steps()).collect::<Vec<_>>(), "{}", run.display());
        assert!(run.join(xtask::runs::DONE).exists());
        assert!(run.join(xtask::runs::UNTRAINED).exists());
    }
}

#[test]
fn output_is_complete_and_consistent() {
    let f = fixture();
    // The files on disk were written by the last (fully cached) call.
    let outcome = &f.third;
    assert_eq!(outcome.tables.iter().map(|t| t.table).collect::<Vec<_>>(), TableId::ALL.to_vec());
    let report = read(&f.out.join("REPORT.md"));
    for table in &outcome.tables {
        assert!(report.contains(&table.title), "REPORT.md lacks {}", table.title);
        let stem = table.table.stem();
        let csv = read(&f.out.join(format!("{stem}.csv")));
        let json: serde_json::Value =
            serde_json::from_str(&read(&f.out.join(format!("{stem}.json")))).unwrap();
        let json_rows = json["rows"].as_array().unwrap();
        assert_eq!(json_rows.len(), table.rows.len());
        let csv_lines: Vec<&str> = csv.lines().collect();
        assert_eq!(csv_lines.len(), table.rows.len() + 1, "{stem}.csv: a header and one line per row");
        for (row_idx, row) in table.rows.iter().enumerate() {
            assert_eq!(row.cells.len(), table.columns.len());
            assert!(
                report.contains(&format!("| {} | {} |", row.group, row.label)),
                "REPORT.md lacks row {}",
                row.label
            );
            assert!(csv_lines[row_idx + 1].contains(&row.label));
            for (col, cell) in row.cells.iter().enumerate() {
                let json_cell = &json_rows[row_idx]["cells"][col];
                match cell {
                    Cell::Estimate(e) => {
                        let v = e.value;
                        assert!(v.is_finite(), "{stem} {} {}: {v}", row.label, table.columns[col]);
                        assert!(e.interval.low <= e.interval.high, "{stem} {}: {:?}", row.label, e.interval);
                        assert!(e.spread.is_none(), "{stem} {}: a single repeat has no spread", row.label);
                        assert!(
                            close(json_cell["value"].as_f64().unwrap(), v),
                            "{stem} {}: {json_cell}",
                            row.label
                        );
                        assert!(close(json_cell["interval"]["low"].as_f64().unwrap(), e.interval.low));
                        assert!(
                            report
                                .contains(&format!("{v:.2} [{:.2}, {:.2}]", e.interval.low, e.interval.high))
                        );
                        assert!(csv_lines[row_idx + 1].contains(&format!("{v}")));
                        assert!(csv_lines[row_idx + 1].contains(&format!("{}", e.interval.high)));
                    }
                    Cell::Value(v) => {
                        assert!(v.is_finite(), "{stem} {} {}: {v}", row.label, table.columns[col]);
                        assert!(
                            close(json_cell.as_f64().unwrap(), *v),
                            "{stem} {}: JSON {json_cell}",
                            row.label
                        );
                        assert!(report.contains(&format!("{v:.2}")));
                        assert!(csv_lines[row_idx + 1].contains(&format!("{v}")));
                    }
                    Cell::Spread(spread) => {
                        panic!("{stem} {}: a single repeat gives plain values, got {spread:?}", row.label)
                    }
                    Cell::Missing(why) => {
                        // Only baseline rows, the parameter columns of calibration rows and the real
                        // side of the conditional table's FID per class may be missing at the quick
                        // scale, with a reason.
                        assert!(!why.is_empty());
                        if conditional_reference(table, row, col) {
                            assert!(report.contains(&format!("missing: {why}")));
                            continue;
                        }
                        let calibration_params = row.group == xtask::calibration::GROUP && col < 3;
                        assert!(
                            calibration_params || table.table == TableId::Table2,
                            "{} {} {}: {why}",
                            stem,
                            row.label,
                            table.columns[col]
                        );
                        assert!(calibration_params || xtask::plan::BASELINES.contains(&row.label.as_str()));
                        assert!(report.contains(&format!("missing: {why}")));
                    }
                }
            }
            if row.group == xtask::calibration::GROUP {
                let scores = if table.table == TableId::Table4 { &row.cells[3..] } else { &row.cells[..] };
                assert!(scores.iter().all(|c| c.value().is_some()), "{stem} {} must be scored", row.label);
            } else if row.label.starts_with("CSGN") || table.table != TableId::Table2 {
                for (col, cell) in row.cells.iter().enumerate() {
                    let allowed = conditional_reference(table, row, col);
                    assert!(allowed || cell.value().is_some(), "{stem} {} must be filled", row.label);
                }
            }
        }
    }
    // Table 4's parameter counts at paper size next to the paper's (effective CSGN within 5 %).
    let t4 = table(outcome, TableId::Table4);
    let csgn = t4.row("CSGN").unwrap();
    let effective = csgn.cells[0].value().unwrap();
    let paper = csgn.paper.as_ref().unwrap()[0].unwrap();
    assert!((effective - paper).abs() / paper < 0.05, "CSGN {effective}M vs the paper's {paper}M");
    // Figures: a GIF per evaluated row and the curves of every run.
    let figures = std::fs::read_dir(f.out.join("figures")).unwrap().count();
    assert!(figures >= f.second.n_runs + 4, "{figures} figure files");
    // The baselines' seed protocol is documented.
    assert!(report.contains("continues 10 real frames of a random generator training clip"), "{report}");
    // A single repeat says so once and names the option; no table has a seed-spread paragraph.
    assert!(report.contains("Every row is a single training run (one seed)"), "{report}");
    assert!(report.contains("`--repeats K`"), "{report}");
    assert!(!report.contains("Seed spread:"), "{report}");
    assert!(report.lines().filter(|l| l.starts_with('|')).all(|l| !l.contains('±')), "{report}");
    assert!(outcome.tables.iter().all(|t| t.seed_spread.is_none()));
    assert!(report.contains("git commit"));
    assert!(report.contains("rustc"));
}

/// The sanity check: Table 2's trained CSGN row beats the same generator untrained on every FID
/// column. Measured 2026-12-12 at the quick scale (100 steps, moving average of decay 0.9): 22 / 24 / 30
/// against 81 / 84 / 84 for seed 1, 34 / 44 / 51 against 99 / 98 / 98 for seed 2.
#[test]
fn trained_csgn_beats_the_untrained_generator_on_every_fid_column() {
    let f = fixture();
    let t2 = table(&f.second, TableId::Table2);
    let columns = xtask::report::trained_vs_untrained(t2).expect("both rows have FIDs");
    let report = read(&f.out.join("REPORT.md"));
    let beats = columns.iter().all(|(_, trained, untrained)| trained < untrained);
    // The report states the outcome plainly either way.
    assert!(report.contains(if beats { "trained CSGN beats the untrained" } else { "does NOT beat" }));
    assert!(beats, "trained vs untrained FID (column, trained, untrained): {columns:?}");
}

#[test]
fn the_report_states_the_autoregressive_time_gap_check_plainly() {
    let f = fixture();
    let t2 = table(&f.third, TableId::Table2);
    let (erd_gap, csgn_gap) =
        xtask::report::time_gap(t2, "ERD").expect("ERD and CSGN have FIDs at the quick scale");
    let report = read(&f.out.join("REPORT.md"));
    // The paper: an autoregressive baseline loses more from mean-ensemble to mean-time FID than CSGN.
    // Whatever the measurement says, the report must say it plainly.
    let expected = if erd_gap > csgn_gap { "as in the paper, ERD's" } else { "unlike the paper, ERD's" };
    assert!(
        report.contains(expected),
        "ERD gap {erd_gap}, CSGN gap {csgn_gap}; REPORT.md must say `{expected}`"
    );
}

#[test]
fn every_evaluated_row_has_sample_diagnostics_in_the_report() {
    let f = fixture();
    let report = read(&f.out.join("REPORT.md"));
    for table in &f.third.tables {
        for row in &table.rows {
            // The conditional table's real row scores the held-out clips themselves.
            if table.table == TableId::Conditional && row.label == xtask::conditional::REAL_ROW {
                continue;
            }
            let Some(d) = &row.diagnostics else {
                assert!(
                    row.cells.iter().all(|c| c.value().is_none()),
                    "{} {} lacks diagnostics",
                    table.table,
                    row.label
                );
                continue;
            };
            for value in
                [d.bone_length_error_weighted, d.bone_rel_std_mean, d.speed_ratio, d.frac_frames_out_of_range]
            {
                assert!(value.is_finite() && value >= 0.0, "{} {}: {d:?}", table.table, row.label);
            }
            assert!(
                report.contains(&format!(
                    "| {} | {:.3} | {:.3} |",
                    row.label, d.bone_length_error_weighted, d.bone_rel_std_mean
                )),
                "REPORT.md lacks the diagnostics of {} {}",
                table.table,
                row.label
            );
            // The report calls out frozen samples by name.
            let frozen = d.speed_ratio < 0.1;
            let named = table
                .notes
                .iter()
                .any(|n| n.starts_with("Nearly frozen") && n.contains(&format!("{} (", row.label)));
            assert_eq!(frozen, named, "{} {}: speed ratio {}", table.table, row.label, d.speed_ratio);
        }
    }
    // Trained CSGN moves like the data within a factor of a few; the untrained generator barely moves.
    let t2 = table(&f.third, TableId::Table2);
    let trained = t2.row("CSGN").and_then(|r| r.diagnostics.as_ref()).expect("CSGN diagnostics");
    assert!(trained.speed_ratio > 0.3 && trained.speed_ratio < 5.0, "{trained:?}");
    // Ranges are compared with both centred on the first frame's root: the untrained generator's
    // near-point output lies inside the data's range.
    let untrained = t2.row("CSGN, untrained").and_then(|r| r.diagnostics.as_ref()).expect("diagnostics");
    assert!(untrained.frac_frames_out_of_range < 0.5, "{untrained:?}");
}

/// Issue 16: calibration rows in every table, a bootstrap interval on every score, budgets, and the
/// verdict on the paper's claims at the top of the report.
#[test]
fn calibration_rows_intervals_budgets_and_the_verdict_are_written() {
    let f = fixture();
    let report = read(&f.out.join("REPORT.md"));
    let labels: Vec<&str> = xtask::calibration::Calibration::ALL.iter().map(|c| c.label()).collect();
    // The paper's tables carry the calibration rows; the conditional table has its real row instead.
    for table in f.third.tables.iter().filter(|t| t.table.in_paper()) {
        let calibration: Vec<&str> = table
            .rows
            .iter()
            .filter(|r| r.group == xtask::calibration::GROUP)
            .map(|r| r.label.as_str())
            .collect();
        assert_eq!(calibration, labels, "{}", table.table);
        // Every FID and IS cell of the CSGN row and the calibration rows carries an interval.
        for row in table.rows.iter().filter(|r| r.group == xtask::calibration::GROUP || r.label == "CSGN") {
            for (protocol, column) in xtask::report::fid_columns(table.table) {
                let cell = row.cell(&table.columns, column).unwrap();
                let interval =
                    cell.interval().unwrap_or_else(|| panic!("{} {} {column}", table.table, row.label));
                assert!(interval.low.is_finite() && interval.low <= interval.high, "{protocol:?}");
            }
        }
        let csv = read(&f.out.join(format!("{}.csv", table.table.stem())));
        let column = xtask::report::fid_columns(table.table)[0].1;
        assert!(csv.lines().next().unwrap().contains(&format!("{column} low,{column} high")), "{csv}");
        // The held-out real sequences score better than their frozen and shuffled copies in FID.
        let fid =
            |label: &str| table.row(label).unwrap().cell(&table.columns, column).unwrap().value().unwrap();
        assert!(fid("real, held out") < fid("real, first frame frozen"), "{}", table.table);
        // Budgets of the trained rows: steps, clips and frames seen and (on Linux) CPU-seconds.
        let csgn = table.row("CSGN").or_else(|| table.row("0 ~ 10")).expect("a CSGN row");
        let budget = csgn.budget.as_ref().expect("a budget");
        assert_eq!(budget.steps, quick_steps());
        assert_eq!(budget.generator_clips, quick_steps() * budget.batch_size as u64);
        assert_eq!(budget.generator_frames, budget.generator_clips * budget.clip_frames as u64);
        assert_eq!(budget.critic_clips, Some(budget.generator_clips * budget.n_critic.unwrap() as u64));
        if cfg!(target_os = "linux") {
            assert!(budget.cpu_seconds.is_some_and(|s| s > 0.0), "{budget:?}");
        }
    }
    assert!(report.contains("Calibration rows (group `calibration`)"), "{report}");
    assert!(report.contains("200 resamples"), "{report}");
    assert!(report.contains("Budgets of the generator rows"), "{report}");
    let t2 = table(&f.third, TableId::Table2);
    assert_eq!(t2.row("CSGN, untrained").and_then(|r| r.budget.as_ref()).map(|b| b.steps), Some(0));
    // Every generator row against the frozen pose by the interval of the difference: the untrained
    // generator lies above it beyond the noise.
    let against = t2.notes.iter().find(|n| n.starts_with("FID Short against")).expect("the difference note");
    assert!(against.contains("CSGN, untrained +") && against.contains("(above)"), "{against}");
    assert!(report.contains(against.as_str()), "{report}");
    // The verdict comes first, with its one-line count.
    let claims = report.find("## The paper's claims").expect("a verdict section");
    assert!(claims < report.find("## Data and protocol").unwrap());
    assert!(claims < report.find("## Tables").unwrap());
    let results: serde_json::Value = serde_json::from_str(&read(&f.out.join("results.json"))).unwrap();
    let n_claims = results["verdict"]["claims"].as_array().unwrap().len();
    assert!(n_claims >= 18, "{n_claims} claims");
    assert!(report.contains(&format!(" of {n_claims} hold, ")), "{report}");
    // The quick scale has Table 2's CSGN and ERD: the CSGN-beats-the-baselines claims are judged.
    let first = &results["verdict"]["claims"][0];
    assert_ne!(first["outcome"], "not_measured", "{first}");
    assert!(first["evidence"].as_str().unwrap().contains("CSGN"), "{first}");
}

/// The conditional table at the quick scale: the projection row (the quick scale trains only it) and
/// the held-out real row with every metric, the real clips recognised far above chance, and the notes
/// that state the protocol and the targets.
#[test]
fn the_conditional_table_scores_the_requested_actions_against_the_real_clips() {
    let f = fixture();
    let conditional = table(&f.third, TableId::Conditional);
    let labels: Vec<&str> = conditional.rows.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(
        labels,
        [xtask::conditional::row_label(Default::default()).as_str(), xtask::conditional::REAL_ROW]
    );
    let columns = &conditional.columns;
    let real = conditional.row(xtask::conditional::REAL_ROW).unwrap();
    let top1 = real.cell(columns, "Top-1 (%)").unwrap();
    assert!(top1.value().unwrap() > 50.0, "the classifier recognises the real clips: {top1:?}");
    assert!(top1.interval().is_some(), "intervals as in the other tables");
    let model = &conditional.rows[0];
    for column in
        ["Top-1 (%)", "Top-5 (%)", "Diversity", "Multimodality", "FID Short", "Per-segment accuracy (%)"]
    {
        let cell = model.cell(columns, column).unwrap();
        let (value, interval) = (cell.value().unwrap(), cell.interval().unwrap());
        assert!(value.is_finite() && interval.low <= interval.high, "{column}: {cell:?}");
    }
    let top5 = model.cell(columns, "Top-5 (%)").unwrap().value().unwrap();
    assert!((0.0..=100.0).contains(&top5));
    assert!(model.budget.as_ref().is_some_and(|b| b.steps == quick_steps()));
    let notes = conditional.notes.join("\n");
    assert!(notes.contains("Action2Motion") && notes.contains("(target: at least 80 %"), "{notes}");
    assert!(notes.contains("three-action scripts"), "{notes}");
    let report = read(&f.out.join("REPORT.md"));
    assert!(report.contains("### Conditional table (not in the paper)"), "{report}");
}
