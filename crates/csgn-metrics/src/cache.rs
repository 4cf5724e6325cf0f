//! The real-data statistics `(mu, Sigma)`, computed once and cached in a file keyed by dataset and
//! classifier.
//!
//! # File format (`.stats`, version 1, little-endian)
//! | bytes | content |
//! |---|---|
//! | 8 | magic `CSGNSTAT` |
//! | 4 | `u32` format version (1) |
//! | 4 | `u32` key length `L` |
//! | `L` | the key, UTF-8: `"<dataset key>\n<classifier hash>"` |
//! | 8 | `u64` number of samples |
//! | 8 | `u64` feature dimension `D` |
//! | `8 D` | `mu`, `f64` |
//! | `8 D^2` | `Sigma`, `f64`, row-major |
//!
//! Files are written to a temporary name in the same folder and renamed, so a reader never sees a
//! half-written file. A file whose key differs from the requested one is recomputed and replaced.

use std::fs;
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2};

use crate::error::{MetricsError, Result};
use crate::stats::FeatureStats;

const MAGIC: &[u8; 8] = b"CSGNSTAT";
const VERSION: u32 = 1;

/// The 64-bit FNV-1a hash of `bytes`: a stable, dependency-free fingerprint (not cryptographic).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash = Fnv1a::new();
    hash.write(bytes);
    hash.finish()
}

/// The 64-bit FNV-1a hash fed in pieces ([`fnv1a64`] of the pieces' concatenation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a::new()
    }
}

impl Fnv1a {
    /// The hash of no bytes (FNV-1a's offset basis).
    pub fn new() -> Fnv1a {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }

    /// Feeds `bytes`.
    pub fn write(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            self.0 ^= u64::from(byte);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash of everything fed so far.
    pub fn finish(&self) -> u64 {
        self.0
    }

    /// [`Fnv1a::finish`] as 16 hex digits.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The cache file for `dataset_key` and `classifier_hash` in `dir`: `real-<dataset>-<hash>.stats`,
/// with characters other than ASCII letters, digits, `-` and `_` in the dataset key replaced by `_`.
pub fn cache_path(dir: &Path, dataset_key: &str, classifier_hash: &str) -> PathBuf {
    let clean = |s: &str| -> String {
        s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
    };
    // The key itself is stored in the file, so a sanitising collision is detected on reading.
    dir.join(format!("real-{}-{}.stats", clean(dataset_key), clean(classifier_hash)))
}

fn key_of(dataset_key: &str, classifier_hash: &str) -> String {
    format!("{dataset_key}\n{classifier_hash}")
}

/// Writes `stats` under `key` to `path` atomically (temporary file, then rename).
pub fn write_stats(
    path: &Path,
    dataset_key: &str,
    classifier_hash: &str,
    stats: &FeatureStats,
) -> Result<()> {
    stats.validate("write_stats")?;
    let key = key_of(dataset_key, classifier_hash);
    let dim = stats.dim();
    let mut bytes = Vec::with_capacity(40 + key.len() + 8 * dim * (dim + 1));
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&(key.len() as u32).to_le_bytes());
    bytes.extend_from_slice(key.as_bytes());
    bytes.extend_from_slice(&(stats.n_samples as u64).to_le_bytes());
    bytes.extend_from_slice(&(dim as u64).to_le_bytes());
    for value in stats.mu.iter().chain(stats.sigma.iter()) {
        bytes.extend_from_slice(&value.to_le_bytes());
    }
    write_atomically(path, &bytes)
}

/// Writes `bytes` to `path` atomically ([`csgn_fs::write_atomic`]), creating its folder if needed.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(|e| MetricsError::io("create folder", parent, e))?;
    }
    csgn_fs::write_atomic(path, bytes).map_err(|e| MetricsError::io(e.op, e.path, e.source))
}

/// Reads statistics from `path`; returns `Ok(None)` when the file holds another key.
pub fn read_stats(path: &Path, dataset_key: &str, classifier_hash: &str) -> Result<Option<FeatureStats>> {
    let bytes = fs::read(path).map_err(|e| MetricsError::io("read", path, e))?;
    let mut reader = ByteReader { bytes: &bytes, pos: 0, path };
    if reader.take(8, "magic")? != MAGIC {
        return Err(MetricsError::format(path, "not a csgn statistics file (magic CSGNSTAT missing)"));
    }
    let version = reader.u32("version")?;
    if version != VERSION {
        return Err(MetricsError::format(
            path,
            format!("unsupported format version {version} (expected {VERSION})"),
        ));
    }
    let key_len = reader.u32("key length")? as usize;
    let key = reader.take(key_len, "key")?;
    if key != key_of(dataset_key, classifier_hash).as_bytes() {
        return Ok(None);
    }
    let n_samples = reader.u64("sample count")? as usize;
    let dim = reader.u64("dimension")? as usize;
    let expected = dim.checked_mul(dim + 1).and_then(|n| n.checked_mul(8));
    if expected != Some(bytes.len() - reader.pos) {
        return Err(MetricsError::format(
            path,
            format!(
                "dimension {dim} needs {expected:?} bytes of mean and covariance, {} remain",
                bytes.len() - reader.pos
            ),
        ));
    }
    let mut values = Vec::with_capacity(dim * (dim + 1));
    for _ in 0..dim * (dim + 1) {
        values.push(f64::from_le_bytes(reader.take(8, "values")?.try_into().expect("8 bytes")));
    }
    let sigma = Array2::from_shape_vec((dim, dim), values.split_off(dim)).expect("length checked");
    let stats = FeatureStats { mu: Array1::from(values), sigma, n_samples };
    stats.validate("read_stats").map_err(|e| MetricsError::format(path, e.to_string()))?;
    Ok(Some(stats))
}

struct ByteReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> ByteReader<'a> {
    fn take(&mut self, len: usize, field: &str) -> Result<&'a [u8]> {
        if self.bytes.len() - self.pos < len {
            return Err(MetricsError::format(self.path, format!("file ends inside the field {field}")));
        }
        let out = &self.bytes[self.pos..self.pos + len];
        self.pos += len;
        Ok(out)
    }

    fn u32(&mut self, field: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4, field)?.try_into().expect("4 bytes")))
    }

    fn u64(&mut self, field: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8, field)?.try_into().expect("8 bytes")))
    }
}

/// The real-data statistics for `dataset_key` and `classifier_hash`: read from the cache file in `dir`
/// when it exists and holds that key, else computed by `compute` and written there.
///
/// Returns the statistics and whether they came from the cache.
pub fn cached_real_stats(
    dir: &Path,
    dataset_key: &str,
    classifier_hash: &str,
    compute: impl FnOnce() -> Result<FeatureStats>,
) -> Result<(FeatureStats, bool)> {
    let path = cache_path(dir, dataset_key, classifier_hash);
    if path.exists()
        && let Some(stats) = read_stats(&path, dataset_key, classifier_hash)?
    {
        return Ok((stats, true));
    }
    let stats = compute()?;
    write_stats(&path, dataset_key, classifier_hash, &stats)?;
    Ok((stats, false))
}
