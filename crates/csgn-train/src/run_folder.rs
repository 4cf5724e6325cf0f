//! The run folder: its file names, the atomic writes of its records, its JSON-lines logs, the
//! checkpoints (naming, the `checkpoints/latest` pointer, pruning, the newest intact one) and the
//! clean-up of interrupted writes. CSGN's [`crate::trainer::Trainer`] and the baselines'
//! [`crate::baselines::BaselineTrainer`] keep their runs through these functions, so that both write
//! the same files the same way.
//!
//! ```
//! use csgn_train::run_folder::{checkpoint_name, files};
//! assert_eq!(checkpoint_name(1000), "step-00001000.npz");
//! assert_eq!(files::LATEST, "checkpoints/latest");
//! ```

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::TrainConfig;
use crate::data::{ClipPool, DataSource, Normalizer};
use crate::error::{Result, TrainError};

/// File names inside a run folder.
pub mod files {
    /// The resolved configuration.
    pub const CONFIG: &str = "config.toml";
    /// Command, seed, versions and start time.
    pub const RUN_INFO: &str = "run.json";
    /// The data normaliser (scale between data units and `[-1, 1]`).
    pub const NORMALIZER: &str = "normalizer.json";
    /// Value range and speed statistics of the training data.
    pub const DATA_REFERENCE: &str = "data_reference.json";
    /// Per-step losses, one JSON object per line.
    pub const LOG: &str = "log.jsonl";
    /// Sample diagnostics, one JSON object per line.
    pub const DIAGNOSTICS: &str = "diagnostics.jsonl";
    /// Folder of checkpoints `step-XXXXXXXX.npz`.
    pub const CHECKPOINTS: &str = "checkpoints";
    /// Text file naming the newest good checkpoint.
    pub const LATEST: &str = "checkpoints/latest";
}

/// Writes `text` to `path` atomically ([`csgn_fs::write_atomic`]).
pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<()> {
    Ok(csgn_fs::write_atomic(path, text)?)
}

/// `value` as pretty JSON, written atomically.
pub(crate) fn write_json<V: Serialize + ?Sized>(path: &Path, value: &V) -> Result<()> {
    write_atomic(path, &serde_json::to_string_pretty(value).expect("run records serialise"))
}

/// Seconds since the Unix epoch (0 if the clock is before it).
pub(crate) fn unix_now_s() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// Creates the new run folder `dir` with its `checkpoints/` folder and writes `config_text` into
/// `config_name`; a folder that already holds a run (any of `run_files`) is refused with the way out.
pub(crate) fn create_run_folder(
    dir: &Path,
    run_files: &[&str],
    config_name: &str,
    config_text: &str,
) -> Result<()> {
    if run_files.iter().any(|name| dir.join(name).exists()) {
        return Err(TrainError::config(
            "run.name",
            format!(
                "{} already holds a run; use `csgn resume {}` (it starts from step 0 if no checkpoint was \
                 written), `csgn train --restart` to start it over with this configuration if it has no \
                 checkpoint, or choose another run.name",
                dir.display(),
                dir.display()
            ),
        ));
    }
    fs::create_dir_all(dir.join(files::CHECKPOINTS))
        .map_err(|e| TrainError::io(dir, "create the run folder", &e))?;
    write_atomic(&dir.join(config_name), config_text)
}

/// Clears a run folder that never wrote a checkpoint, for a restart: removes its configuration
/// files (`run_files`), run records, logs, `checkpoints/latest` and stale temporary files. Refuses
/// a folder that holds a checkpoint, naming the newest.
pub(crate) fn clear_run_without_checkpoint(dir: &Path, run_files: &[&str]) -> Result<()> {
    if let Some(newest) = checkpoints_newest_first(dir)?.first() {
        return Err(TrainError::config(
            "run.name",
            format!(
                "{} holds the checkpoint {}; `csgn resume {}` continues it (delete the folder to start over)",
                dir.display(),
                newest.display(),
                dir.display()
            ),
        ));
    }
    remove_stale_temporaries(dir)?;
    let records = [
        files::RUN_INFO,
        files::NORMALIZER,
        files::DATA_REFERENCE,
        files::LOG,
        files::DIAGNOSTICS,
        files::LATEST,
    ];
    for name in run_files.iter().chain(&records) {
        let path = dir.join(name);
        match fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(TrainError::io(&path, "remove for the restart", &e)),
        }
    }
    Ok(())
}

/// Appends `line` and a newline to the JSON-lines file `path`, creating it when missing.
pub(crate) fn append_line(path: &Path, line: &str) -> Result<()> {
    let mut file = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| TrainError::io(path, "open", &e))?;
    writeln!(file, "{line}").map_err(|e| TrainError::io(path, "append", &e))
}

/// Keeps only the lines of a JSON-lines log whose `step` is at most `step` (after a resume).
pub(crate) fn truncate_log(path: &Path, step: u64) -> Result<()> {
    let Ok(text) = fs::read_to_string(path) else { return Ok(()) };
    let kept: Vec<&str> = text
        .lines()
        .filter(|line| {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v.get("step").and_then(serde_json::Value::as_u64))
                .is_some_and(|s| s <= step)
        })
        .collect();
    let mut out = kept.join("\n");
    if !out.is_empty() {
        out.push('\n');
    }
    write_atomic(path, &out)
}

/// The normaliser saved in a run folder.
pub fn read_normalizer(run_dir: &Path) -> Result<Normalizer> {
    let path = run_dir.join(files::NORMALIZER);
    let text = fs::read_to_string(&path).map_err(|e| TrainError::io(&path, "read", &e))?;
    serde_json::from_str(&text)
        .map_err(|e| TrainError::BadData { op: "normalizer.json", message: e.to_string() })
}

/// The checkpoint that `checkpoints/latest` names (the newest one written); fails naming the file
/// when the run has none yet. [`load_newest_intact`] is the reader that falls back to older ones.
pub fn latest_checkpoint(run_dir: &Path) -> Result<PathBuf> {
    let latest = run_dir.join(files::LATEST);
    let name = fs::read_to_string(&latest).map_err(|e| {
        TrainError::io(
            &latest,
            "read (the run has no checkpoint yet; `csgn resume` starts it from step 0)",
            &e,
        )
    })?;
    Ok(run_dir.join(files::CHECKPOINTS).join(name.trim()))
}

/// The checkpoints `checkpoints/step-XXXXXXXX.npz` of a run folder, newest first (none when the
/// folder has no `checkpoints/`).
pub fn checkpoints_newest_first(run_dir: &Path) -> Result<Vec<PathBuf>> {
    let dir = run_dir.join(files::CHECKPOINTS);
    let entries = match fs::read_dir(&dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(TrainError::io(&dir, "list", &e)),
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| is_checkpoint_name(p) && p.is_file())
        .collect();
    // Names are zero-padded, so the name order is the step order.
    found.sort();
    found.reverse();
    Ok(found)
}

fn is_checkpoint_name(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "npz")
        && path.file_name().is_some_and(|n| n.to_string_lossy().starts_with("step-"))
}

/// Checkpoints that did not load, newest first, each with its error.
pub type SkippedCheckpoints = Vec<(PathBuf, String)>;

/// Loads the newest checkpoint of `run_dir` that `load` accepts, trying older ones when a newer one
/// is corrupt or does not fit; returns the one loaded (`None` when the run has no checkpoint at all)
/// and the ones skipped with their errors, newest first. Fails with
/// [`TrainError::NoIntactCheckpoint`] when checkpoints exist and none loads. `load` must change
/// nothing when it fails (the checkpoint readers of this crate do not).
pub fn load_newest_intact(
    run_dir: &Path,
    mut load: impl FnMut(&Path) -> Result<()>,
) -> Result<(Option<PathBuf>, SkippedCheckpoints)> {
    let mut skipped = Vec::new();
    for path in checkpoints_newest_first(run_dir)? {
        match load(&path) {
            Ok(()) => return Ok((Some(path), skipped)),
            Err(e) => skipped.push((path, e.to_string())),
        }
    }
    if skipped.is_empty() {
        Ok((None, skipped))
    } else {
        Err(TrainError::NoIntactCheckpoint {
            dir: run_dir.to_path_buf(),
            count: skipped.len(),
            newest: skipped[0].1.clone(),
        })
    }
}

/// Whether `name` is one of the temporary files that an atomic write leaves when killed mid-write:
/// `.NAME.tmp.PID.N` ([`csgn_fs::is_temporary_name`], every writer of the workspace) or `STEM.tmp`
/// (the run-record writer of earlier versions replaced the extension of `STEM.EXT`).
pub fn is_temporary_name(name: &str) -> bool {
    if name.starts_with('.') {
        return csgn_fs::is_temporary_name(name);
    }
    name.strip_suffix(".tmp").is_some_and(|stem| !stem.is_empty() && !stem.contains('.'))
}

/// Removes the temporary files of interrupted atomic writes ([`is_temporary_name`]) from a run folder
/// and its `checkpoints/`, and nothing else; returns what it removed. A run folder is written by one
/// process at a time, so no other writer owns them.
pub fn remove_stale_temporaries(run_dir: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    for dir in [run_dir.to_path_buf(), run_dir.join(files::CHECKPOINTS)] {
        let Ok(entries) = fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            let path = entry.path();
            let is_file = entry.file_type().is_ok_and(|t| t.is_file());
            if is_file && is_temporary_name(&entry.file_name().to_string_lossy()) {
                fs::remove_file(&path)
                    .map_err(|e| TrainError::io(&path, "remove a stale temporary file", &e))?;
                removed.push(path);
            }
        }
    }
    removed.sort();
    Ok(removed)
}

/// How a resumed run found its starting point (see [`Trainer::resume`]), for the command line and
/// logs to report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResumeReport {
    /// The checkpoint the run continues from; `None` when the run had none and starts from step 0.
    pub checkpoint: Option<PathBuf>,
    /// Newer checkpoints that could not be loaded, newest first, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
    /// Temporary files of interrupted writes that were removed.
    pub removed_temporaries: Vec<PathBuf>,
}

impl ResumeReport {
    /// The report as lines for a person: which checkpoint, which were skipped and why, what was
    /// cleaned up.
    pub fn lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        for (path, reason) in &self.skipped {
            lines.push(format!("skipped {}: {reason}", path.display()));
        }
        match &self.checkpoint {
            Some(path) => lines.push(format!("continuing from {}", path.display())),
            None => lines.push("no checkpoint was written yet; starting from step 0".to_string()),
        }
        if !self.removed_temporaries.is_empty() {
            lines.push(format!(
                "removed {} temporary file(s) of interrupted writes ({})",
                self.removed_temporaries.len(),
                self.removed_temporaries
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        lines
    }
}

/// The configuration of the run in `run_dir`; a folder without `config.toml` is named as no run.
pub(crate) fn run_config(run_dir: &Path) -> Result<TrainConfig> {
    let path = run_dir.join(files::CONFIG);
    if !path.is_file() {
        return Err(TrainError::NotARun { dir: run_dir.to_path_buf(), config: files::CONFIG });
    }
    TrainConfig::load(&path)
}

/// Removes all but the newest `keep` checkpoints of the `checkpoints/` folder `dir`.
pub(crate) fn prune_checkpoints(dir: &Path, keep: usize) -> Result<()> {
    let mut found: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| TrainError::io(dir, "list", &e))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| is_checkpoint_name(p))
        .collect();
    found.sort();
    if found.len() > keep {
        for old in &found[..found.len() - keep] {
            fs::remove_file(old).map_err(|e| TrainError::io(old, "remove an old checkpoint", &e))?;
        }
    }
    Ok(())
}

/// The file name of the checkpoint written after `step` steps, `step-XXXXXXXX.npz` (zero-padded, so
/// that the name order is the step order).
pub fn checkpoint_name(step: u64) -> String {
    format!("step-{step:08}.npz")
}

/// Writes the checkpoint of step `step` into the run folder `dir` with `write` (which must write
/// atomically, as [`crate::checkpoint::save_with`] does), then points `checkpoints/latest` at it and
/// keeps only the newest `keep` checkpoints; returns its path.
pub(crate) fn commit_checkpoint(
    dir: &Path,
    step: u64,
    keep: usize,
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    let name = checkpoint_name(step);
    let path = dir.join(files::CHECKPOINTS).join(&name);
    write(&path)?;
    write_atomic(&dir.join(files::LATEST), &format!("{name}\n"))?;
    prune_checkpoints(&dir.join(files::CHECKPOINTS), keep)?;
    Ok(path)
}

/// The clip pool of a resumed run: the training data of `source` (with its frame labels, if any) with
/// the normaliser the run saved,
/// or, when it stopped before writing one, the normaliser fitted as the fresh run fitted it.
pub(crate) fn resume_pool(run_dir: &Path, source: &DataSource, seq_len: usize) -> Result<ClipPool> {
    let (raw, labels) = crate::data::raw_labelled_clips(source, seq_len)?;
    let pool = if run_dir.join(files::NORMALIZER).exists() {
        ClipPool::with_normalizer(raw, read_normalizer(run_dir)?)?
    } else {
        let centring = source.centring(raw.shape()[1]);
        ClipPool::from_raw_with(raw, centring)?
    };
    pool.with_optional_labels(labels)
}
