//! Atomic file output, the one writer of csgn-rs, the one way to quote a file's tokens in an error
//! message ([`excerpt`], [`shorten_tokens`], [`located_message`]), and the screening of `.npy`
//! headers ([`npy_header`]) that every `.npy` reader runs before its parser.
//!
//! Every file the workspace writes goes through [`AtomicFile`] (streamed output) or [`write_atomic`]
//! (a whole buffer): the bytes go to a temporary file `.NAME.tmp.PID.N` in the target's folder, the
//! file is synced, then renamed onto the target, and the folder is synced (best effort). A reader
//! therefore sees either the old file or the complete new one, never a torn one; on any error, or
//! when an [`AtomicFile`] is dropped without [`AtomicFile::commit`], the temporary file is removed
//! and the target is untouched. A process killed mid-write leaves only a temporary file, which
//! [`is_temporary_name`] recognises and the next write of the same target removes (on Linux, when
//! the process that made it is gone).
//!
//! The writer does not create folders: a missing parent is an error naming the target. Each crate
//! maps [`WriteError`] into its own error type, keeping the path.
//!
//! The crate has no workspace dependencies, so that every crate (csgn-nn, csgn-data, csgn-viz and
//! those above) can share it without a dependency between them.
//!
//! ```
//! use std::io::Write;
//!
//! let dir = std::env::temp_dir().join(format!("csgn-fs-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! csgn_fs::write_atomic(dir.join("a.txt"), "whole").unwrap();
//! let mut file = csgn_fs::AtomicFile::create(dir.join("b.txt")).unwrap();
//! file.write_all(b"streamed").unwrap();
//! assert!(!dir.join("b.txt").exists(), "nothing is visible before the commit");
//! file.commit().unwrap();
//! assert_eq!(std::fs::read_to_string(dir.join("b.txt")).unwrap(), "streamed");
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

pub mod npy_header;
mod text;

pub use text::{MAX_QUOTED_CHARS, excerpt, located_message, shorten_tokens};

use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A failed atomic write: the target `path`, what was being done and the operating-system error.
#[derive(Debug, thiserror::Error)]
#[error("{}: {op} failed: {source}", path.display())]
pub struct WriteError {
    /// The file that was to be written (not the temporary file).
    pub path: PathBuf,
    /// The step that failed: `create`, `write`, `sync` or `rename into place`.
    pub op: &'static str,
    /// The underlying error.
    #[source]
    pub source: io::Error,
}

impl WriteError {
    fn new(path: &Path, op: &'static str, source: io::Error) -> WriteError {
        WriteError { path: path.to_path_buf(), op, source }
    }
}

/// Writes `bytes` to `path` atomically: the old content stays until the new one is complete.
pub fn write_atomic(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> Result<(), WriteError> {
    let mut file = AtomicFile::create(path)?;
    file.write_all(bytes.as_ref()).map_err(|e| WriteError::new(&file.path, "write", e))?;
    file.commit()
}

/// A file being written atomically: a buffered temporary file beside the target that becomes the
/// target on [`AtomicFile::commit`] and is removed if dropped before.
#[derive(Debug)]
pub struct AtomicFile {
    out: Option<BufWriter<File>>,
    path: PathBuf,
    tmp: PathBuf,
}

impl AtomicFile {
    /// Creates the temporary file for `path` (in `path`'s folder, which must exist).
    pub fn create(path: impl AsRef<Path>) -> Result<AtomicFile, WriteError> {
        let path = path.as_ref().to_path_buf();
        remove_stale_temporaries(&path);
        let tmp = temporary_path(&path);
        let file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| WriteError::new(&path, "create", e))?;
        Ok(AtomicFile { out: Some(BufWriter::with_capacity(1 << 20, file)), path, tmp })
    }

    /// The target path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes and syncs the temporary file and renames it onto the target.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let out = self.out.take().expect("an AtomicFile is committed once");
        let result = (|| {
            let file = out.into_inner().map_err(|e| WriteError::new(&self.path, "write", e.into_error()))?;
            file.sync_all().map_err(|e| WriteError::new(&self.path, "sync", e))?;
            drop(file);
            fs::rename(&self.tmp, &self.path).map_err(|e| WriteError::new(&self.path, "rename into place", e))
        })();
        if result.is_err() {
            let _ = fs::remove_file(&self.tmp);
            return result;
        }
        // Make the rename itself durable. Folders cannot be opened on every platform, and a failure
        // here does not undo the completed rename, so it is ignored.
        if let Some(dir) = folder_of(&self.path)
            && let Ok(d) = File::open(dir)
        {
            let _ = d.sync_all();
        }
        Ok(())
    }

    fn out(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("an AtomicFile is not used after commit")
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.out().write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out().flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.out().seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Whether `name` is a temporary file name of this writer: `.NAME.tmp.PID.N`.
pub fn is_temporary_name(name: &str) -> bool {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let Some(rest) = name.strip_prefix('.') else { return false };
    let mut parts = rest.rsplitn(3, '.');
    match (parts.next(), parts.next(), parts.next()) {
        (Some(n), Some(pid), Some(head)) => {
            digits(n) && digits(pid) && head.len() > 4 && head.ends_with(".tmp")
        }
        _ => false,
    }
}

/// `DIR/.NAME.tmp.PID.N` for `DIR/NAME`, unique within the process and across processes.
fn temporary_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = format!(".{name}.tmp.{}.{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
    match folder_of(path) {
        Some(dir) => dir.join(tmp),
        None => PathBuf::from(tmp),
    }
}

/// Removes the temporary files `.NAME.tmp.PID.N` of target `path` left by processes that no longer
/// run (killed mid-write). Only on Linux, where `/proc/PID` tells whether a process runs; a file
/// that cannot be removed is left.
fn remove_stale_temporaries(path: &Path) {
    if !cfg!(target_os = "linux") || !Path::new("/proc/self").exists() {
        return;
    }
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else { return };
    let prefix = format!(".{name}.tmp.");
    let dir = folder_of(path).unwrap_or(Path::new("."));
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file_name.strip_prefix(&prefix) else { continue };
        let Some((pid, n)) = rest.split_once('.') else { continue };
        let is_number = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if !is_number(pid) || !is_number(n) || pid == std::process::id().to_string() {
            continue;
        }
        if !Path::new("/proc").join(pid).exists() {
            let _ = fs::remove_file(entry.path());
        }
    }
}

fn folder_of(path: &Path) -> Option<&Path> {
    path.parent().filter(|p| !p.as_os_str().is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("csgn-fs-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn content_is_replaced_only_on_commit() {
        let dir = scratch("commit");
        let path = dir.join("a.json");
        write_atomic(&path, b"old").unwrap();
        let mut file = AtomicFile::create(&path).unwrap();
        file.write_all(b"new and longer").unwrap();
        file.flush().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"old", "the target is untouched until commit");
        assert_eq!(entries(&dir).len(), 2, "the temporary file sits beside the target");
        file.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"new and longer");
        assert_eq!(entries(&dir), ["a.json"]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_abandoned_write_leaves_the_old_file_and_no_temporary() {
        let dir = scratch("drop");
        let path = dir.join("a.npy");
        write_atomic(&path, b"old").unwrap();
        {
            let mut file = AtomicFile::create(&path).unwrap();
            file.write_all(&[7u8; 3 << 20]).unwrap();
        }
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(entries(&dir), ["a.npy"]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_rename_removes_the_temporary() {
        let dir = scratch("rename");
        // A non-empty folder at the target: the rename onto it fails.
        let path = dir.join("taken");
        fs::create_dir_all(path.join("inside")).unwrap();
        let err = write_atomic(&path, b"data").unwrap_err();
        assert_eq!(err.op, "rename into place");
        assert_eq!(err.path, path);
        assert_eq!(entries(&dir), ["taken"], "no temporary is left");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_target() {
        let dir = scratch("missing");
        let path = dir.join("no/such/folder/out.gif");
        let err = write_atomic(&path, b"x").unwrap_err();
        assert_eq!(err.op, "create");
        assert_eq!(err.source.kind(), io::ErrorKind::NotFound);
        let text = err.to_string();
        assert!(text.contains(&path.display().to_string()) && text.contains("create failed"), "{text}");
        assert_eq!(entries(&dir), Vec::<String>::new());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temporaries_are_unique_and_recognised() {
        let a = temporary_path(Path::new("runs/x/config.toml"));
        let b = temporary_path(Path::new("runs/x/config.toml"));
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("runs/x")));
        assert!(is_temporary_name(&a.file_name().unwrap().to_string_lossy()));
        assert!(temporary_path(Path::new("bare")).parent() == Some(Path::new("")));
        for not_ours in
            ["config.toml", ".tmp", ".x.tmp", ".a.tmp.12", ".a.tmp.x.0", "a.tmp.1.2", ".step.npz.tmp.x.0"]
        {
            assert!(!is_temporary_name(not_ours), "{not_ours}");
        }
        assert!(is_temporary_name(".step-00000100.npz.tmp.123.0"));
    }

    #[test]
    fn a_write_removes_its_targets_temporaries_from_dead_processes_only() {
        let dir = scratch("stale");
        // A process id above Linux's largest (4194304) has never run.
        let dead = dir.join(".x.npy.tmp.4000000000.0");
        let live = dir.join(format!(".x.npy.tmp.{}.99", std::process::id()));
        let other = dir.join(".y.npy.tmp.4000000000.0");
        for p in [&dead, &live, &other] {
            fs::write(p, b"partial").unwrap();
        }
        write_atomic(dir.join("x.npy"), b"done").unwrap();
        let left = entries(&dir);
        if cfg!(target_os = "linux") {
            assert!(!left.contains(&".x.npy.tmp.4000000000.0".to_string()), "{left:?}");
        }
        assert!(left.contains(&format!(".x.npy.tmp.{}.99", std::process::id())), "{left:?}");
        assert!(left.contains(&".y.npy.tmp.4000000000.0".to_string()), "{left:?}");
        assert_eq!(fs::read(dir.join("x.npy")).unwrap(), b"done");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn seek_goes_to_the_temporary_file() {
        let dir = scratch("seek");
        let path = dir.join("s.bin");
        let mut file = AtomicFile::create(&path).unwrap();
        file.write_all(b"hello world").unwrap();
        file.seek(SeekFrom::Start(0)).unwrap();
        file.write_all(b"J").unwrap();
        file.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"Jello world");
        fs::remove_dir_all(&dir).unwrap();
    }
}
