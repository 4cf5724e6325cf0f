//! The one progress display of the `csgn` commands and `cargo xtask`: an indicatif bar when standard
//! error is a terminal, and otherwise (a log file, `nohup`, CI, a cluster job) a plain line now and
//! then, so that long work is visible in a log instead of silent until the end.
//!
//! A plain line is printed when the work starts, at most every [`PLAIN_EVERY_S`] seconds or at
//! every [`PLAIN_EVERY_FRACTION`] of the total, whichever comes first, and when it ends:
//!
//! ```text
//! csgn train: 120/300 steps (40%), 3.2 steps/s, elapsed 37s, ETA 56s; W 0.0123  GP 0.0040  G 0.21
//! ```

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// The longest pause between two plain progress lines.
pub const PLAIN_EVERY_S: f64 = 10.0;

/// The share of the total between two plain progress lines (5 %), however short the pause.
pub const PLAIN_EVERY_FRACTION: f64 = 0.05;

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    /// Nothing.
    Hidden,
    /// An indicatif bar redrawn in place (standard error is a terminal).
    Bar,
    /// Plain lines now and then (standard error is a file or a pipe).
    Lines,
}

impl ProgressMode {
    /// [`ProgressMode::Hidden`] unless `visible`; then a bar on a terminal and lines otherwise.
    pub fn for_stderr(visible: bool) -> ProgressMode {
        match (visible, std::io::stderr().is_terminal()) {
            (false, _) => ProgressMode::Hidden,
            (true, true) => ProgressMode::Bar,
            (true, false) => ProgressMode::Lines,
        }
    }
}

/// When to print plain progress lines and what they say: a pure function of the positions and
/// times it is given, so that the rule is tested without a clock.
#[derive(Debug, Clone)]
pub struct PlainReporter {
    label: String,
    unit: String,
    start: Instant,
    /// The position of the first line: a resumed run starts past 0, and its rate counts only the
    /// units done since.
    origin: Option<u64>,
    /// Time and position of the last line printed.
    last: Option<(Instant, u64)>,
}

impl PlainReporter {
    /// A reporter for work named `label` counted in `unit` (e.g. `steps`), started at `start`.
    pub fn new(label: &str, unit: &str, start: Instant) -> PlainReporter {
        PlainReporter { label: label.to_string(), unit: unit.to_string(), start, origin: None, last: None }
    }

    /// The line to print at `now` for `position` of `total` (0: unknown), if one is due: the first
    /// call, the last position, [`PLAIN_EVERY_S`] since the last line, or a further
    /// [`PLAIN_EVERY_FRACTION`] of the total.
    pub fn update(&mut self, position: u64, total: u64, message: &str, now: Instant) -> Option<String> {
        self.due(position, total, now).then(|| self.line(position, total, message, now))
    }

    /// Whether a line is due at `now` for `position` of `total` (the rule of [`PlainReporter::update`]);
    /// when it is, it counts as printed.
    pub fn due(&mut self, position: u64, total: u64, now: Instant) -> bool {
        let due = match self.last {
            None => true,
            Some((at, pos)) => {
                let finished = total > 0 && position >= total && pos < total;
                let waited = now.saturating_duration_since(at) >= Duration::from_secs_f64(PLAIN_EVERY_S);
                let advanced =
                    total > 0 && (position.saturating_sub(pos)) as f64 >= PLAIN_EVERY_FRACTION * total as f64;
                (finished || waited || advanced) && position != pos
            }
        };
        if due {
            self.last = Some((now, position));
            self.origin.get_or_insert(position);
        }
        due
    }

    /// The line for `position` of `total` at `now`, due or not.
    pub fn line(&self, position: u64, total: u64, message: &str, now: Instant) -> String {
        let elapsed = now.saturating_duration_since(self.start).as_secs_f64();
        let mut line = if total > 0 {
            format!(
                "{}: {position}/{total} {} ({:.0}%)",
                self.label,
                self.unit,
                100.0 * position as f64 / total as f64
            )
        } else {
            format!("{}: {position} {}", self.label, self.unit)
        };
        let done = position.saturating_sub(self.origin.unwrap_or(0));
        if elapsed > 0.0 && done > 0 {
            let rate = done as f64 / elapsed;
            line += &format!(", {} {}/s, elapsed {}", significant(rate), self.unit, duration(elapsed));
            if total > position {
                line += &format!(", ETA {}", duration((total - position) as f64 / rate));
            }
        }
        if !message.is_empty() {
            line += &format!("; {message}");
        }
        line
    }
}

fn significant(value: f64) -> String {
    if value >= 100.0 {
        format!("{value:.0}")
    } else if value >= 1.0 {
        format!("{value:.1}")
    } else {
        format!("{value:.3}")
    }
}

/// Seconds as `42s`, `3m07s` or `2h05m`.
pub fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s < 60 {
        format!("{s}s")
    } else if s < 3600 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    }
}

/// A progress display of `total` units: a bar, plain lines or nothing ([`ProgressMode`]). The
/// methods mirror indicatif's `ProgressBar`, which the bar mode uses.
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
    plain: Option<Mutex<PlainState>>,
}

#[derive(Debug)]
struct PlainState {
    reporter: PlainReporter,
    position: u64,
    total: u64,
    message: String,
}

impl Progress {
    /// A display for `total` units named `unit` (0: not known yet), labelled `label` (the command),
    /// shown as [`ProgressMode::for_stderr`] decides.
    pub fn new(label: &str, unit: &str, total: u64, visible: bool) -> Progress {
        Progress::with_mode(label, unit, total, ProgressMode::for_stderr(visible))
    }

    /// A display in a given mode.
    pub fn with_mode(label: &str, unit: &str, total: u64, mode: ProgressMode) -> Progress {
        let bar = match mode {
            ProgressMode::Bar => {
                let bar = ProgressBar::new(total);
                let template = format!("{label} {{bar:30}} {{pos}}/{{len}} {unit}  ETA {{eta}}  {{msg}}");
                bar.set_style(ProgressStyle::with_template(&template).expect("a valid template"));
                bar
            }
            ProgressMode::Hidden | ProgressMode::Lines => ProgressBar::hidden(),
        };
        let plain = (mode == ProgressMode::Lines).then(|| {
            Mutex::new(PlainState {
                reporter: PlainReporter::new(label, unit, Instant::now()),
                position: 0,
                total,
                message: String::new(),
            })
        });
        Progress { bar, plain }
    }

    fn plain(&self, change: impl FnOnce(&mut PlainState), force: bool) {
        let Some(plain) = &self.plain else { return };
        let mut state = plain.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        change(&mut state);
        let (position, total, message) = (state.position, state.total, state.message.clone());
        let now = Instant::now();
        let line = if force {
            Some(state.reporter.line(position, total, &message, now))
        } else {
            state.reporter.update(position, total, &message, now)
        };
        if let Some(line) = line {
            eprintln!("{line}");
        }
    }

    /// Sets the total.
    pub fn set_length(&self, total: u64) {
        self.bar.set_length(total);
        self.plain(|s| s.total = total, false);
    }

    /// Sets the position (after a resume, or from a callback that counts itself).
    pub fn set_position(&self, position: u64) {
        self.bar.set_position(position);
        self.plain(|s| s.position = position, false);
    }

    /// Advances by `units`.
    pub fn inc(&self, units: u64) {
        self.bar.inc(units);
        self.plain(|s| s.position += units, false);
    }

    /// The text after the counts (losses, the current file).
    pub fn set_message(&self, message: impl Into<String>) {
        let message = message.into();
        self.bar.set_message(message.clone());
        if let Some(plain) = &self.plain {
            plain.lock().unwrap_or_else(std::sync::PoisonError::into_inner).message = message;
        }
    }

    /// Ends the display, leaving the bar drawn (or printing a last line).
    pub fn finish(&self) {
        self.bar.finish();
        self.finish_plain();
    }

    /// Ends the display, clearing the bar (or printing a last line).
    pub fn finish_and_clear(&self) {
        self.bar.finish_and_clear();
        self.finish_plain();
    }

    fn finish_plain(&self) {
        let Some(plain) = &self.plain else { return };
        let state = plain.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        // Print the end unless the last line already showed it.
        if state.reporter.last.is_some_and(|(_, pos)| pos == state.position) {
            return;
        }
        drop(state);
        self.plain(|_| {}, true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_come_every_ten_seconds_or_five_percent_and_at_the_end() {
        let start = Instant::now();
        let at = |s: f64| start + Duration::from_secs_f64(s);
        let mut r = PlainReporter::new("csgn train", "steps", start);
        assert!(r.update(0, 1000, "", at(0.0)).is_some(), "the first call prints");
        assert!(r.update(10, 1000, "", at(1.0)).is_none(), "1 % after 1 s: not yet");
        assert!(r.update(49, 1000, "", at(2.0)).is_none());
        let line = r.update(50, 1000, "W 0.1", at(2.5)).expect("5 % prints");
        assert_eq!(line, "csgn train: 50/1000 steps (5%), 20.0 steps/s, elapsed 3s, ETA 48s; W 0.1");
        assert!(r.update(60, 1000, "", at(12.0)).is_none(), "9.5 s later: not yet");
        assert!(r.update(61, 1000, "", at(12.6)).is_some(), "10 s after the last line");
        assert!(r.update(61, 1000, "", at(40.0)).is_none(), "no line without progress");
        assert!(r.update(1000, 1000, "", at(41.0)).is_some(), "the end prints");
        // Without a known total, lines come by time only.
        let mut r = PlainReporter::new("convert", "files", start);
        assert_eq!(r.update(0, 0, "", at(0.0)).as_deref(), Some("convert: 0 files"));
        assert!(r.update(500, 0, "", at(5.0)).is_none());
        assert!(r.update(900, 0, "", at(10.0)).is_some());
        // A resumed run's rate and ETA count the units done since it started, not those before.
        let mut r = PlainReporter::new("csgn train", "steps", start);
        assert_eq!(r.update(500, 1000, "", at(0.0)).as_deref(), Some("csgn train: 500/1000 steps (50%)"));
        let line = r.update(600, 1000, "", at(100.0)).expect("10 s passed");
        assert_eq!(line, "csgn train: 600/1000 steps (60%), 1.0 steps/s, elapsed 1m40s, ETA 6m40s");
    }

    #[test]
    fn durations_read_as_a_person_writes_them() {
        assert_eq!(duration(42.4), "42s");
        assert_eq!(duration(187.0), "3m07s");
        assert_eq!(duration(7500.0), "2h05m");
    }
}
