//! The one progress display of a reproduction: an overall bar over the whole job (estimated seconds
//! of work, with its ETA) and a bar for the current phase (which run, which phase, its own ETA).

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The progress display. With `visible = false` nothing is drawn; phase lines still go to stderr
/// unless `quiet`.
#[derive(Debug)]
pub struct Progress {
    multi: MultiProgress,
    overall: ProgressBar,
    phase: ProgressBar,
    visible: bool,
    quiet: bool,
}

/// Scale of the overall bar: work is counted in milliseconds of estimated time.
const UNITS_PER_SECOND: f64 = 1000.0;

impl Progress {
    /// A display for a job of `total_seconds` estimated seconds.
    pub fn new(total_seconds: f64, visible: bool, quiet: bool) -> Progress {
        let multi = if visible {
            MultiProgress::with_draw_target(ProgressDrawTarget::stderr())
        } else {
            MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
        };
        let overall = multi.add(ProgressBar::new((total_seconds * UNITS_PER_SECOND).max(1.0) as u64));
        overall.set_style(
            ProgressStyle::with_template(
                "reproduce {bar:30.cyan} {percent:>3}%  elapsed {elapsed}  ETA {eta}  {msg}",
            )
            .expect("a valid template"),
        );
        let phase = multi.add(ProgressBar::new(1));
        phase.set_style(
            ProgressStyle::with_template("  {prefix} {bar:30} {pos}/{len}  ETA {eta}  {msg}")
                .expect("a valid template"),
        );
        Progress { multi, overall, phase, visible, quiet }
    }

    /// Prints a line above the bars (or to stderr when they are hidden).
    pub fn println(&self, line: &str) {
        if self.quiet {
            return;
        }
        if self.visible {
            let _ = self.multi.println(line);
        } else {
            eprintln!("{line}");
        }
    }

    /// Starts a phase of `len` units named `prefix` (e.g. `run 2/7 csgn-gc: training`).
    pub fn start_phase(&self, prefix: &str, len: u64) {
        self.phase.reset();
        self.phase.set_length(len.max(1));
        self.phase.set_position(0);
        self.phase.set_prefix(prefix.to_string());
        self.phase.set_message(String::new());
        self.overall.set_message(prefix.to_string());
        self.println(&format!("[reproduce] {prefix}"));
    }

    /// Advances the phase by `units` and the overall bar by `seconds` of estimated work.
    pub fn advance(&self, units: u64, seconds: f64) {
        self.phase.inc(units);
        self.overall.inc((seconds * UNITS_PER_SECOND) as u64);
    }

    /// Sets the phase position (after a resume) without counting work.
    pub fn set_phase_position(&self, pos: u64) {
        self.phase.set_position(pos);
    }

    /// The phase bar's message (losses, ...).
    pub fn set_message(&self, message: String) {
        self.phase.set_message(message);
    }

    /// Counts `seconds` of estimated work as done without a phase (skipped, cached work).
    pub fn skip(&self, seconds: f64) {
        self.overall.inc((seconds * UNITS_PER_SECOND) as u64);
    }

    /// Clears the bars.
    pub fn finish(&self) {
        self.phase.finish_and_clear();
        self.overall.finish_and_clear();
    }
}
