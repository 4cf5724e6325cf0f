//! `cargo xtask fuzz`: a structure-aware mutation campaign against the library parsers, in process.
//!
//! Each target takes committed seed files (the crates' test fixtures, plus small seeds derived from
//! them), applies one to four mutations per input (bit flips, interesting bytes, truncations, huge,
//! negative, NaN and infinite numbers written into numeric tokens or binary count fields, duplicated,
//! deleted and repeated lines or chunks, non-UTF-8 bytes, format-specific rewrites such as `.npy`
//! shapes and nested BVH joints) and runs the result through the parser and what consumes its
//! output (forward kinematics, body tracks, IK evaluation), under three bounds:
//!
//! - a panic, caught with [`std::panic::catch_unwind`];
//! - a time bound per input (`--timeout-ms`) in CPU time of the process (the fuzzing thread does
//!   the work; the watchdog sleeps), so that a campaign at `nice -n 15` beside training runs is not
//!   charged for the time it waits for a core; a watchdog thread saves the input and ends the
//!   process when an input exceeds five times the bound (a hang never returns), or 150 times it in
//!   wall time (an input blocked without using CPU);
//! - an allocation bound per input (`--max-mib` plus 64 bytes per input byte of live heap on the
//!   fuzzing thread), enforced by the counting global allocator of the xtask binary: a request that
//!   would cross it saves the input and fails, which aborts the process.
//!
//! Every failing input is written to `target/fuzz/<target>/` with a text file saying why. Input `i`
//! of a campaign is a pure function of `(seed, target, i)`, so a failure can be reproduced with the
//! same command.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// The fuzz targets, each a library parser and what consumes its output.
pub const TARGETS: [&str; 9] = ["npy", "bvh", "ntu", "vmd", "pmd", "pkl", "config", "checkpoint", "skeleton"];

/// The live-heap bytes allowed per byte of input, on top of the fixed `--max-mib`.
const HEAP_PER_INPUT_BYTE: usize = 64;

/// What a campaign is asked to do.
#[derive(Debug, Clone)]
pub struct FuzzOptions {
    /// The targets to run, in order.
    pub targets: Vec<String>,
    /// Inputs per target.
    pub inputs: u64,
    /// The index of the first input (a campaign split over several sittings: inputs
    /// `first..first + inputs` of the same seed).
    pub first: u64,
    /// The campaign seed.
    pub seed: u64,
    /// The CPU-time bound of one input.
    pub timeout: Duration,
    /// The fixed part of the allocation bound, bytes.
    pub max_heap: usize,
    /// The workspace root (seeds are read from it, failures written under its `target/fuzz`).
    pub root: PathBuf,
    /// Print a progress line every this many inputs (0: never).
    pub progress_every: u64,
}

/// The outcome of one target's campaign.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TargetReport {
    /// The target.
    pub target: String,
    /// Inputs run.
    pub inputs: u64,
    /// Inputs the parser accepted.
    pub accepted: u64,
    /// Inputs rejected with an error.
    pub rejected: u64,
    /// Inputs that panicked (each saved).
    pub panics: u64,
    /// Inputs over the time bound that still returned (each saved).
    pub slow: u64,
    /// Error messages longer than one line or quoting a token over 80 characters (each saved).
    pub bad_messages: u64,
    /// The largest live heap of one input above its starting point, bytes.
    pub peak_heap: usize,
    /// The slowest input, microseconds of wall time.
    pub slowest_us: u64,
    /// The input that used the most CPU time, microseconds (10 ms resolution, from `/proc`).
    pub slowest_cpu_us: u64,
    /// The campaign's wall time, seconds.
    pub seconds: f64,
}

// ---------------------------------------------------------------------------------------------
// The counting allocator.

thread_local! {
    static TRACKING: Cell<bool> = const { Cell::new(false) };
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
    static LIMIT: Cell<usize> = const { Cell::new(usize::MAX) };
    /// Whether the thread is running an input (its panics are not printed).
    static IN_INPUT: Cell<bool> = const { Cell::new(false) };
}

/// The input being run, for the watchdog and the allocator to save when it breaks a bound.
struct Current {
    target: String,
    index: u64,
    input: Arc<Vec<u8>>,
    started: Instant,
    /// The process CPU seconds when the input started (`None` where `/proc` cannot be read).
    started_cpu: Option<f64>,
}

static CURRENT: Mutex<Option<Current>> = Mutex::new(None);
static IN_HANDLER: AtomicBool = AtomicBool::new(false);
static SEQUENCE: AtomicU64 = AtomicU64::new(0);

/// The global allocator of the xtask binary: the system allocator, counting the live bytes of a
/// thread while [`run_one`] tracks it and refusing (after saving the input) a request that would
/// take them over the thread's limit. Untracked threads pay one thread-local read per call.
pub struct CountingAlloc;

impl CountingAlloc {
    fn admit(size: usize) -> bool {
        let Ok(tracking) = TRACKING.try_with(Cell::get) else { return true };
        if !tracking {
            return true;
        }
        let live = LIVE.get().saturating_add(size);
        if live > LIMIT.get() {
            TRACKING.set(false);
            save_current(
                "allocation",
                &format!("a request of {size} bytes would make the live heap {live} bytes"),
            );
            return false;
        }
        LIVE.set(live);
        if live > PEAK.get() {
            PEAK.set(live);
        }
        true
    }

    fn release(size: usize) {
        if TRACKING.try_with(Cell::get).unwrap_or(false) {
            LIVE.set(LIVE.get().saturating_sub(size));
        }
    }
}

// SAFETY: every call is forwarded to `System` with the same layout; the bookkeeping only reads and
// writes thread-local cells and never unwinds.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !Self::admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !Self::admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        Self::release(layout.size());
        // SAFETY: `ptr` came from `System` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            if !Self::admit(new_size - layout.size()) {
                return std::ptr::null_mut();
            }
        } else {
            Self::release(layout.size() - new_size);
        }
        // SAFETY: `ptr` came from `System` with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Writes the current input to `target/fuzz/<target>/<kind>-<index>.bin` with a `.txt` saying why.
/// Called from the allocator and the watchdog, so it never blocks on the lock.
fn save_current(kind: &str, why: &str) {
    if IN_HANDLER.swap(true, Ordering::SeqCst) {
        return;
    }
    if let Ok(guard) = CURRENT.try_lock()
        && let Some(current) = guard.as_ref()
    {
        let dir = fuzz_dir(&current.target);
        let _ = save_failure(&dir, kind, current.index, &current.input, why);
        eprintln!(
            "fuzz {}: input {} broke the {kind} bound: {why}; saved under {}",
            current.target,
            current.index,
            dir.display()
        );
    }
    IN_HANDLER.store(false, Ordering::SeqCst);
}

static FUZZ_ROOT: Mutex<Option<PathBuf>> = Mutex::new(None);

fn fuzz_dir(target: &str) -> PathBuf {
    let root = FUZZ_ROOT.try_lock().ok().and_then(|r| r.clone()).unwrap_or_else(|| PathBuf::from("."));
    root.join("target").join("fuzz").join(target)
}

fn save_failure(dir: &Path, kind: &str, index: u64, input: &[u8], why: &str) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(dir)?;
    let path = dir.join(format!("{kind}-{index}.bin"));
    csgn_fs::write_atomic(&path, input).map_err(std::io::Error::other)?;
    csgn_fs::write_atomic(dir.join(format!("{kind}-{index}.txt")), format!("{why}\n"))
        .map_err(std::io::Error::other)?;
    Ok(path)
}

// ---------------------------------------------------------------------------------------------
// The random stream and the mutations.

/// SplitMix64: a tiny, fast, seedable stream (quality is ample for choosing mutations).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// The stream of `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform value in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Numbers written into numeric text tokens: huge counts, overflows, negatives, NaN and infinities.
const TEXT_NUMBERS: [&str; 20] = [
    "9223372036854775807",
    "9223372036854775808",
    "18446744073709551616",
    "4611686018427387904",
    "100000000",
    "4294967295",
    "65536",
    "-1",
    "0",
    "1",
    "1e308",
    "-1e308",
    "1e-30",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "0x10",
    "1.5",
];

/// 32-bit values written into binary fields.
const BINARY_U32: [u32; 10] =
    [u32::MAX, 0x7fff_ffff, 0x8000_0000, 0x0001_0000, 0xffff, 0, 1, 0x7fc0_0000, 0x7f80_0000, 0xff80_0000];

/// Whether a target's files are text (line mutations apply) or binary.
fn is_text(target: &str) -> bool {
    matches!(target, "bvh" | "ntu" | "config" | "skeleton")
}

/// The spans of the numeric tokens of `bytes` (ASCII digits with an optional sign, point, exponent).
fn numeric_tokens(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let starts = c.is_ascii_digit()
            || ((c == b'-' || c == b'.') && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric()) {
            let first = i;
            i += 1;
            while i < bytes.len()
                && (bytes[i].is_ascii_digit() || matches!(bytes[i], b'.' | b'e' | b'E' | b'-' | b'+'))
            {
                i += 1;
            }
            spans.push((first, i));
        } else {
            i += 1;
        }
    }
    spans
}

/// The byte spans of the lines of `bytes` (each including its line end).
fn line_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        spans.push((start, bytes.len()));
    }
    spans
}

/// The largest input a mutation may produce (larger results are cut back).
const MAX_INPUT: usize = 4 << 20;

/// Applies one random mutation to `data`.
pub fn mutate_once(target: &str, data: &mut Vec<u8>, rng: &mut Rng) {
    if data.is_empty() {
        data.push(b'0');
    }
    let text = is_text(target);
    let choice = rng.below(if text { 12 } else { 9 });
    match choice {
        // Bit flips.
        0 => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(data.len());
                data[at] ^= 1 << rng.below(8);
            }
        }
        // Interesting bytes, including non-UTF-8 ones.
        1 => {
            let at = rng.below(data.len());
            data[at] =
                *rng.pick(&[0u8, 0xff, 0x7f, 0x80, 0xc3, 0xfe, b'\n', b' ', b'{', b'}', b'(', b')', b'\'']);
        }
        // Truncation.
        2 => {
            let at = rng.below(data.len());
            data.truncate(at);
        }
        // A numeric text token replaced by a huge, negative, NaN or infinite number.
        3 => {
            let spans = numeric_tokens(data);
            if spans.is_empty() {
                return;
            }
            // Early tokens are counts and header fields more often: favour them.
            let idx = if rng.below(2) == 0 { rng.below(spans.len().min(64)) } else { rng.below(spans.len()) };
            let (a, b) = spans[idx];
            let number = rng.pick(&TEXT_NUMBERS).as_bytes().to_vec();
            data.splice(a..b, number);
        }
        // A 32-bit or 16-bit binary field overwritten with an extreme value.
        4 => {
            let value = *rng.pick(&BINARY_U32);
            let width = if rng.below(3) == 0 { 2 } else { 4 };
            // Count fields sit early: favour the first 4 KiB.
            let span = if rng.below(2) == 0 { data.len().min(4096) } else { data.len() };
            let at = rng.below(span);
            for (k, byte) in value.to_le_bytes().iter().take(width).enumerate() {
                if let Some(slot) = data.get_mut(at + k) {
                    *slot = *byte;
                }
            }
        }
        // A chunk repeated.
        5 => {
            let a = rng.below(data.len());
            let len = 1 + rng.below((data.len() - a).min(4096));
            let chunk = data[a..a + len].to_vec();
            for _ in 0..1 + rng.below(16) {
                data.splice(a..a, chunk.iter().copied());
            }
        }
        // A chunk deleted.
        6 => {
            let a = rng.below(data.len());
            let len = 1 + rng.below((data.len() - a).min(4096));
            data.drain(a..a + len);
        }
        // Random bytes inserted.
        7 => {
            let at = rng.below(data.len() + 1);
            let bytes: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next_u64() as u8).collect();
            data.splice(at..at, bytes);
        }
        // The format's own structure.
        8 => mutate_structure(target, data, rng),
        // Text: a line duplicated many times.
        9 => {
            let lines = line_spans(data);
            let (a, b) = lines[rng.below(lines.len())];
            let line = data[a..b].to_vec();
            let copies = *rng.pick(&[1usize, 2, 10, 100, 1000]);
            // The copies in one splice, and only as many bytes of them as the cut to MAX_INPUT
            // below keeps (a loop of splices of a long line took seconds and gigabytes).
            let kept = (copies * line.len()).min(MAX_INPUT.saturating_sub(b));
            data.splice(b..b, line.iter().copied().cycle().take(kept));
        }
        // Text: a line deleted.
        10 => {
            let lines = line_spans(data);
            let (a, b) = lines[rng.below(lines.len())];
            data.drain(a..b);
        }
        // Text: NaN or infinity text in place of a whitespace-separated token.
        _ => {
            let spans = numeric_tokens(data);
            if let Some(&(a, b)) = spans.get(rng.below(spans.len().max(1))) {
                const WORDS: [&[u8]; 6] = [b"NaN", b"inf", b"-inf", b"1e999", b"", b"--1"];
                let word = *rng.pick(&WORDS);
                data.splice(a..b, word.iter().copied());
            }
        }
    }
    data.truncate(MAX_INPUT);
}

/// Format-specific mutations.
fn mutate_structure(target: &str, data: &mut Vec<u8>, rng: &mut Rng) {
    match target {
        "npy" => rewrite_npy_shape(data, rng),
        "config" => mutate_config(data, rng),
        "checkpoint" => mutate_npz(data, rng),
        "skeleton" => *data = generated_skeleton_spec(rng),
        "bvh" => {
            // Nested or repeated joints.
            let Some(at) = find(data, b"JOINT") else { return };
            let depth = *rng.pick(&[2usize, 50, 300, 2000]);
            let mut block = Vec::new();
            for k in 0..depth {
                block.extend_from_slice(format!("JOINT fz{k}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n").as_bytes());
            }
            block.extend_from_slice(b"End Site\n{\nOFFSET 0 1 0\n}\n");
            block.extend(std::iter::repeat_n(b"}\n".as_slice(), depth).flatten());
            data.splice(at..at, block);
        }
        "ntu" => {
            // A body block repeated with fresh ids, or a frame count replaced.
            let lines = line_spans(data);
            if lines.len() < 30 || rng.below(2) == 0 {
                let (a, b) = lines[0];
                let number = rng.pick(&TEXT_NUMBERS[..9]).as_bytes().to_vec();
                data.splice(a..b, number.into_iter().chain(*b"\r\n"));
                return;
            }
            let first = 1 + rng.below(lines.len() - 28);
            let (a, b) = (lines[first].0, lines[first + 27].0);
            let block = data[a..b].to_vec();
            for _ in 0..1 + rng.below(8) {
                data.splice(a..a, block.iter().copied());
            }
        }
        _ => {
            // Binary formats: a u32 count at a 4-byte boundary set to an extreme.
            if data.len() < 4 {
                return;
            }
            let at = rng.below(data.len() / 4) * 4;
            let value = *rng.pick(&BINARY_U32);
            data[at..at + 4].copy_from_slice(&value.to_le_bytes());
        }
    }
}

/// Rewrites the shape tuple of a `.npy` header with random dimensions.
fn rewrite_npy_shape(data: &mut Vec<u8>, rng: &mut Rng) {
    let Some(open) = find(data, b"'shape': (") else { return };
    let start = open + b"'shape': (".len();
    let Some(close) = data[start..].iter().position(|&b| b == b')') else { return };
    let rank = rng.below(7);
    let dims: Vec<String> = (0..rank)
        .map(|_| match rng.below(6) {
            0 => "0".to_string(),
            1 => rng.pick(&TEXT_NUMBERS[..7]).to_string(),
            _ => (1 + rng.below(40)).to_string(),
        })
        .collect();
    let text = if rank == 1 { format!("{},", dims[0]) } else { dims.join(", ") };
    data.splice(start..start + close, text.into_bytes());
}

/// TOML values written over a configuration value: extreme and special numbers, other types,
/// path-like and empty strings.
const CONFIG_VALUES: [&str; 30] = [
    "nan",
    "+inf",
    "-inf",
    "-nan",
    "1e308",
    "-0.0",
    "1e-320",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1000000000",
    "65537",
    "-1",
    "0",
    "0.5",
    "0x7fffffff",
    "\"3\"",
    "true",
    "[]",
    "[1, 2, 3]",
    "[0.5, 0.9, 0.1]",
    "[100000000, 100000000]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
    "\"..\"",
    "\".\"",
    "\"\"",
    "\"a/b\"",
    "\"\\u0000\"",
];

/// A TOML value (or header) nested `depth` deep, or `n` long.
fn config_bulk(rng: &mut Rng) -> String {
    let n = *rng.pick(&[10usize, 100, 1000, 100_000]);
    match rng.below(6) {
        0 => format!("{}{}", "[".repeat(n), "]".repeat(n)),
        1 => format!("{}1{}", "{ a = ".repeat(n), " }".repeat(n)),
        2 => format!("\"{}\"", "x".repeat(n * 10)),
        3 => format!("[{}]", "100000, ".repeat(n)),
        4 => format!("'{}'", "é".repeat(n)),
        _ => format!("\"{}\"", "\\u00e9".repeat(n)),
    }
}

/// Configuration-specific mutations: values replaced by extreme numbers, other types, deep nesting
/// and long strings; unknown, nested and repeated sections and keys; run names outside `out_dir`.
fn mutate_config(data: &mut Vec<u8>, rng: &mut Rng) {
    let lines = line_spans(data);
    let (a, b) = lines[rng.below(lines.len())];
    let line = data[a..b].to_vec();
    let eq = line.iter().position(|&c| c == b'=');
    match rng.below(8) {
        // A value replaced (up to a comment or the line end).
        0..=2 => {
            let Some(eq) = eq else { return };
            let end = line.iter().position(|&c| c == b'#').unwrap_or(line.len()).max(eq + 1);
            let value =
                if rng.below(4) == 0 { config_bulk(rng) } else { rng.pick(&CONFIG_VALUES).to_string() };
            let value =
                format!(" {value}{}", if end == line.len() && line.ends_with(b"\n") { "\n" } else { " " });
            data.splice(a + eq + 1..a + end, value.into_bytes());
        }
        // A key renamed (an unknown or a long one).
        3 => {
            let Some(eq) = eq else { return };
            let key = match rng.below(3) {
                0 => "unknown_key".to_string(),
                1 => "k".repeat(*rng.pick(&[81usize, 1000, 100_000])),
                _ => format!("{}.z", "a.".repeat(*rng.pick(&[2usize, 100, 10_000]))),
            };
            data.splice(a..a + eq, key.into_bytes());
        }
        // A section inserted: unknown, nested under a known one, an array of tables, deep.
        4 => {
            let header = match rng.below(5) {
                0 => "[unknown]".to_string(),
                1 => "[run.nested]".to_string(),
                2 => "[[training]]".to_string(),
                3 => format!("[{}z]", "d.".repeat(*rng.pick(&[10usize, 1000, 100_000]))),
                _ => rng.pick(&["[run]", "[model]", "[data]", "[training]", "[skeleton]"]).to_string(),
            };
            data.splice(a..a, format!("{header}\nkey = 1\n").into_bytes());
        }
        // A run name that leaves out_dir, or is not a folder name.
        5 => {
            let Some(at) = find(data, b"name = ") else { return };
            let end = data[at..].iter().position(|&c| c == b'\n').map_or(data.len(), |e| at + e);
            let name = *rng.pick(&[
                "\"..\"",
                "\".\"",
                "\"\"",
                "\"../up\"",
                "\"a\\\\b\"",
                "\"/abs\"",
                "\"nul\\u0000\"",
            ]);
            data.splice(at + 7..end, name.bytes());
        }
        // A key and value line inserted where it may be a duplicate, or a whole section repeated.
        6 => {
            let Some(eq) = eq else { return };
            let key = String::from_utf8_lossy(&line[..eq]).trim().to_string();
            let value = rng.pick(&CONFIG_VALUES);
            let at = lines[rng.below(lines.len())].0;
            data.splice(at..at, format!("{key} = {value}\n").into_bytes());
        }
        // Everything from this line on repeated.
        _ => {
            let tail = data[a..].to_vec();
            data.extend_from_slice(&tail);
        }
    }
}

/// The entries of a `.npz` archive: name, contents, and whether the entry was deflated.
fn npz_entries(data: &[u8]) -> Option<Vec<(String, Vec<u8>, bool)>> {
    use std::io::Read;
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(data)).ok()?;
    let mut out = Vec::new();
    for index in 0..archive.len() {
        let mut entry = archive.by_index(index).ok()?;
        let name = entry.name().ok()?.to_string();
        let deflated = entry.compression() == zip::CompressionMethod::Deflated;
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).ok()?;
        out.push((name, bytes, deflated));
    }
    Some(out)
}

/// A `.npz` archive of `entries` (checksums and sizes consistent), optionally with a
/// decompression bomb under the name `bomb`.
fn npz_archive(entries: &[(String, Vec<u8>, bool)], large_file: bool, bomb: Option<&str>) -> Option<Vec<u8>> {
    use std::io::Write;
    use zip::write::SimpleFileOptions;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (name, bytes, deflated) in entries {
        let method =
            if *deflated { zip::CompressionMethod::Deflated } else { zip::CompressionMethod::Stored };
        let options = SimpleFileOptions::default().compression_method(method).large_file(large_file);
        zip.start_file(name.as_str(), options).ok()?;
        zip.write_all(bytes).ok()?;
    }
    if let Some(name) = bomb {
        let mut source = zip::ZipArchive::new(std::io::Cursor::new(npz_bomb())).ok()?;
        zip.raw_copy_file_rename(source.by_index_raw(0).ok()?, name).ok()?;
    }
    zip.finish().ok().map(std::io::Cursor::into_inner)
}

/// A one-entry archive whose deflated `.npy` entry declares and holds 2^26 float32 zeros (256 MiB)
/// in about 256 KiB: built once per process.
fn npz_bomb() -> &'static [u8] {
    static BOMB: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BOMB.get_or_init(|| {
        let n = 1usize << 26;
        let mut npy = csgn_data::npy::header_bytes(&[n]);
        npy.resize(npy.len() + 4 * n, 0);
        npz_archive(&[("bomb.npy".to_string(), npy, true)], false, None).expect("the bomb archive is written")
    })
}

/// The offsets of the fields of the zip headers in `data` that hold counts, sizes and offsets:
/// local headers (sizes, name and extra lengths), central headers (the same and the local offset),
/// the end record (entry counts, directory size and offset, comment length).
fn zip_count_fields(data: &[u8]) -> Vec<(usize, usize)> {
    let mut fields = Vec::new();
    for at in 0..data.len().saturating_sub(4) {
        let layout: &[(usize, usize)] = match &data[at..at + 4] {
            b"PK\x03\x04" => &[(14, 4), (18, 4), (22, 4), (26, 2), (28, 2)],
            b"PK\x01\x02" => &[(16, 4), (20, 4), (24, 4), (28, 2), (30, 2), (32, 2), (42, 4)],
            b"PK\x05\x06" => &[(8, 2), (10, 2), (12, 4), (16, 4), (20, 2)],
            b"PK\x06\x06" => &[(24, 8), (32, 8), (40, 8), (48, 8)],
            _ => continue,
        };
        fields.extend(layout.iter().map(|&(offset, width)| (at + offset, width)));
    }
    fields
}

/// `.npz` mutations: the archive's count and size fields set to extremes, or its entries (re-zipped
/// with consistent checksums) dropped, repeated, renamed, given other shapes, dtypes, values and
/// bytes, deflated, or joined by a decompression bomb.
fn mutate_npz(data: &mut Vec<u8>, rng: &mut Rng) {
    let entries = if rng.below(4) == 0 { None } else { npz_entries(data) };
    let Some(mut entries) = entries.filter(|e| !e.is_empty()) else {
        let fields = zip_count_fields(data);
        if fields.is_empty() {
            return;
        }
        let (at, width) = fields[rng.below(fields.len())];
        let value = u64::from(*rng.pick(&BINARY_U32))
            | if width == 8 && rng.below(2) == 0 { u64::MAX << 32 } else { 0 };
        for (k, byte) in value.to_le_bytes().iter().take(width).enumerate() {
            if let Some(slot) = data.get_mut(at + k) {
                *slot = *byte;
            }
        }
        return;
    };
    let k = rng.below(entries.len());
    let mut bomb = None;
    match rng.below(10) {
        0 => {
            entries.remove(k);
        }
        1 => {
            let copy = entries[k].clone();
            entries.insert(rng.below(entries.len() + 1), copy);
        }
        2 => {
            let name = &mut entries[k].0;
            match rng.below(4) {
                0 => name.push_str(".npy"),
                1 => *name = name.trim_end_matches(".npy").to_string(),
                2 => name.insert_str(0, &"x".repeat(*rng.pick(&[81usize, 1000, 60_000]))),
                _ => *name = format!("extra{k}.npy"),
            }
        }
        3 | 4 => rewrite_npy_shape(&mut entries[k].1, rng),
        5 => {
            let npy = &mut entries[k].1;
            if let Some(at) = find(npy, b"'descr': '") {
                let start = at + b"'descr': '".len();
                if let Some(len) = npy[start..].iter().position(|&c| c == b'\'') {
                    const DTYPES: [&str; 10] =
                        ["<f8", "<i8", ">f4", "<i4", "|u1", "<c8", "|b1", "<U4", "|O", "<f2"];
                    npy.splice(start..start + len, rng.pick(&DTYPES).bytes());
                }
            }
        }
        6 => {
            // Values past the header set to NaN, infinity or huge numbers.
            let npy = &mut entries[k].1;
            let start = find(npy, b"\n").map_or(npy.len(), |n| n + 1);
            if npy.len() >= start + 4 {
                let value = *rng.pick(&BINARY_U32);
                let at = start + rng.below((npy.len() - start) / 4) * 4;
                npy[at..at + 4].copy_from_slice(&value.to_le_bytes());
            }
        }
        7 => {
            let npy = &mut entries[k].1;
            for _ in 0..1 + rng.below(3) {
                mutate_once("npy", npy, rng);
            }
        }
        8 => {
            for entry in &mut entries {
                entry.2 = !entry.2;
            }
        }
        _ => bomb = Some(entries[k].0.clone()),
    }
    if let Some(archive) = npz_archive(&entries, rng.below(2) == 0, bomb.as_deref()) {
        *data = archive;
    }
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

// ---------------------------------------------------------------------------------------------
// Seeds.

/// The seed inputs of `target`, read from the committed fixtures under `root`, plus small seeds
/// derived from them (short motions, a PMD without its mesh) so that most inputs run in microseconds.
pub fn seeds(target: &str, root: &Path) -> Result<Vec<Vec<u8>>> {
    let read = |rel: &str| -> Result<Vec<u8>> {
        std::fs::read(root.join(rel)).with_context(|| format!("fuzz: cannot read the seed {rel}"))
    };
    let data = "crates/csgn-data/tests";
    let mmd = "crates/csgn-mmd/tests/data";
    let mut out = Vec::new();
    match target {
        "npy" => {
            for name in ["float64.npy", "xsub_val_data.npy", "xsub_train_data.npy"] {
                out.push(read(&format!("{data}/fixtures/stgcn_reference/{name}"))?);
            }
            for shape in [vec![2usize, 3, 4, 5, 1], vec![3, 2], vec![4], vec![]] {
                let n: usize = shape.iter().product();
                let mut bytes = csgn_data::npy::header_bytes(&shape);
                for v in 0..n {
                    bytes.extend_from_slice(&(v as f32).to_le_bytes());
                }
                out.push(bytes);
            }
        }
        "pkl" => {
            for name in ["protocol2_label.pkl", "xsub_train_label.pkl", "xsub_val_label.pkl"] {
                out.push(read(&format!("{data}/fixtures/stgcn_reference/{name}"))?);
            }
        }
        "bvh" => {
            for name in ["cmu_jumping_jacks.bvh", "fair1_dab.bvh"] {
                let full = read(&format!("{data}/data/{name}"))?;
                out.push(short_bvh(&full, 3));
                out.push(short_bvh(&full, 12));
                out.push(full);
            }
        }
        "ntu" => {
            out.push(read(&format!("{data}/data/ntu-bad/good.skeleton"))?);
            out.push(read(&format!("{data}/data/ntu/S001C002P005R002A008.skeleton"))?);
            let two = read(&format!("{data}/data/ntu/S001C002P002R001A023.skeleton"))?;
            out.push(short_ntu(&two, 8));
        }
        "vmd" => {
            for name in ["mei_idle_boredom.vmd", "mei_greeting.vmd", "mei_bye.vmd"] {
                out.push(read(&format!("{mmd}/{name}"))?);
            }
        }
        "pmd" => {
            let full = read(&format!("{mmd}/mei.pmd"))?;
            out.push(pmd_without_mesh(&full).context("fuzz: mei.pmd has an unexpected layout")?);
            out.push(full);
        }
        "config" => {
            let dir = "crates/csgn-train/tests/data/config";
            for name in ["tiny.toml", "paper-npy.toml", "overrides.toml"] {
                out.push(read(&format!("{dir}/{name}"))?);
            }
            out.push(csgn_train::config::EXAMPLE_CONFIG.as_bytes().to_vec());
            for kind in csgn_train::baselines::BaselineKind::ALL {
                out.push(csgn_train::baselines::config::BaselineConfig::example(kind, "tiny")?.into_bytes());
            }
        }
        "checkpoint" => {
            // A checkpoint of the miniature run, as the trainer writes it, and deflated as
            // `np.savez_compressed` writes one.
            let trainer = checkpoint_trainer(root)?;
            let dir = std::env::temp_dir().join(format!("csgn-fuzz-checkpoint-{}", std::process::id()));
            std::fs::create_dir_all(&dir)?;
            let path = dir.join("step-00000000.npz");
            trainer.save_checkpoint_to(&path)?;
            let stored = std::fs::read(&path)?;
            std::fs::remove_dir_all(&dir)?;
            let mut entries =
                npz_entries(&stored).context("fuzz: the seed checkpoint is not a zip archive")?;
            for entry in &mut entries {
                entry.2 = true;
            }
            out.push(stored);
            out.push(npz_archive(&entries, false, None).context("fuzz: cannot deflate the seed checkpoint")?);
        }
        "skeleton" => {
            // Small hand-written specs first (an edge list with a cycle and mixed references, a
            // parent list with `null`), then the built-in skeletons as `csgn data convert-*` writes them.
            out.push(SMALL_EDGE_SPEC.as_bytes().to_vec());
            out.push(SMALL_PARENT_SPEC.as_bytes().to_vec());
            for skeleton in [
                csgn_graph::Skeleton::ntu25(),
                csgn_graph::Skeleton::ntu25_stgcn_hands(),
                csgn_mmd::mmd46_skeleton(),
            ] {
                out.push(skeleton.to_json_string()?.into_bytes());
                out.push(skeleton.to_toml_string()?.into_bytes());
            }
        }
        other => bail!("fuzz: unknown target `{other}`; the targets are {}", TARGETS.join(", ")),
    }
    Ok(out)
}

/// A TOML skeleton spec with an edge list (a cycle, references by name and by index).
const SMALL_EDGE_SPEC: &str = r#"name = "fuzz-ring"
joints = ["pelvis", "chest", "head", "left_hand", "right_hand"]
edges = [["pelvis", "chest"], ["chest", "head"], ["chest", "left_hand"], [1, 4], ["left_hand", "right_hand"]]
centre = "chest"
"#;

/// A JSON skeleton spec with a parent list (`null` and `-1` roots are both written somewhere).
const SMALL_PARENT_SPEC: &str = r#"{
  "name": "fuzz-tree",
  "joints": ["pelvis", "chest", "head", "left_knee", "left_foot"],
  "parents": [null, "pelvis", 1, 0, "left_knee"],
  "centre": 1
}"#;

/// A generated skeleton spec: a chain, a star, a random tree, a grid (cycles) or a complete graph
/// of up to 60,000 joints, as JSON or TOML, by edges or parents, by names or indices.
fn generated_skeleton_spec(rng: &mut Rng) -> Vec<u8> {
    let n = *rng.pick(&[1usize, 2, 3, 40, 600, 1025, 5000, 60_000]);
    let shape = rng.below(5);
    // A complete graph of n joints has n (n - 1) / 2 edges: at most 300 joints keep it in MAX_INPUT.
    let n = if shape == 4 { n.min(300) } else { n };
    let mut edges: Vec<(usize, usize)> = Vec::new();
    match shape {
        0 => edges.extend((1..n).map(|j| (j - 1, j))),
        1 => edges.extend((1..n).map(|j| (0, j))),
        2 => edges.extend((1..n).map(|j| (rng.below(j), j))),
        3 => {
            let width = ((n as f64).sqrt() as usize).max(1);
            for j in 0..n {
                if j % width + 1 < width && j + 1 < n {
                    edges.push((j, j + 1));
                }
                if j + width < n {
                    edges.push((j, j + width));
                }
            }
        }
        _ => {
            for a in 0..n {
                edges.extend((a + 1..n).map(|b| (a, b)));
            }
        }
    }
    let json = rng.below(2) == 0;
    let by_name = rng.below(2) == 0;
    let name = |j: usize| format!("\"j{j}\"");
    let reference = |j: usize| if by_name { name(j) } else { j.to_string() };
    let joints: Vec<String> = (0..n).map(name).collect();
    let tree = shape <= 2 && rng.below(2) == 0;
    let bones = if tree {
        let mut parents = vec!["-1".to_string(); n];
        for &(p, c) in &edges {
            parents[c] = reference(p);
        }
        format!("\"parents\"{} [{}]", if json { ":" } else { " =" }, parents.join(", "))
    } else {
        let pairs: Vec<String> =
            edges.iter().map(|&(a, b)| format!("[{}, {}]", reference(a), reference(b))).collect();
        format!("\"edges\"{} [{}]", if json { ":" } else { " =" }, pairs.join(", "))
    };
    let centre = reference(rng.below(n));
    let text = if json {
        format!("{{\"name\": \"fuzz\", \"joints\": [{}], {bones}, \"centre\": {centre}}}", joints.join(", "))
    } else {
        format!("name = \"fuzz\"\njoints = [{}]\n{bones}\ncentre = {centre}\n", joints.join(", "))
    };
    let mut bytes = text.into_bytes();
    bytes.truncate(MAX_INPUT);
    bytes
}

/// The trainer of a miniature CSGN run (the committed `tiny.toml` seed with four channels per block
/// and a moving average of G): its networks and optimizers are what the `checkpoint` target loads
/// into, the way `csgn resume` and `csgn sample` do.
fn checkpoint_trainer(root: &Path) -> Result<csgn_train::trainer::Trainer> {
    let path = root.join("crates/csgn-train/tests/data/config/tiny.toml");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("fuzz: cannot read {}", path.display()))?;
    let text = text.replace(
        "preset = \"tiny\"",
        "preset = \"tiny\"\nlatent_channels = 4\nchannels = [4, 4, 4, 4, 4]\ncritic_channels = [4, 4, 4, 4, 4]",
    ) + "generator_ema = 0.9\n";
    let config = csgn_train::config::TrainConfig::from_toml_str(&text, &path)?;
    Ok(csgn_train::trainer::Trainer::new(config, None, &[])?)
}

/// A BVH file cut to its first `frames` frames (the `Frames:` line rewritten).
fn short_bvh(full: &[u8], frames: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(full);
    let mut out = String::new();
    let mut motion_lines = None;
    for line in text.lines() {
        match motion_lines {
            None if line.trim_start().starts_with("Frames:") => {
                out.push_str(&format!("Frames: {frames}\n"));
                motion_lines = Some(0usize);
                continue;
            }
            Some(n) if !line.trim_start().starts_with("Frame Time") => {
                if n >= frames {
                    break;
                }
                motion_lines = Some(n + 1);
            }
            _ => {}
        }
        out.push_str(line);
        out.push('\n');
    }
    out.into_bytes()
}

/// An NTU `.skeleton` file cut to its first `frames` frames.
fn short_ntu(full: &[u8], frames: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(full);
    let lines: Vec<&str> = text.lines().collect();
    let mut out = vec![format!("{frames}")];
    let mut at = 1;
    for _ in 0..frames {
        let Some(n_bodies) = lines.get(at).and_then(|l| l.trim().parse::<usize>().ok()) else { break };
        let end = (at + 1 + n_bodies * 27).min(lines.len());
        out.extend(lines[at..end].iter().map(|l| l.to_string()));
        at = end;
    }
    (out.join("\r\n") + "\r\n").into_bytes()
}

/// A PMD file with its vertex, index and material sections emptied (bones and IK kept).
fn pmd_without_mesh(full: &[u8]) -> Option<Vec<u8>> {
    let mut at = 283;
    let mut out = full.get(..at)?.to_vec();
    for size in [38usize, 2, 70] {
        let count = u32::from_le_bytes(full.get(at..at + 4)?.try_into().ok()?) as usize;
        out.extend_from_slice(&0u32.to_le_bytes());
        at = at.checked_add(4 + count.checked_mul(size)?)?;
    }
    out.extend_from_slice(full.get(at..)?);
    Some(out)
}

// ---------------------------------------------------------------------------------------------
// Running inputs.

/// What one input did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The parser accepted it (and its consumers ran).
    Accepted,
    /// The parser rejected it with this message.
    Rejected(String),
    /// It panicked with this message.
    Panicked(String),
}

/// What the targets run against, built once per campaign: a fixed model and motion for `vmd` and
/// `pmd`, and for `checkpoint` the miniature trainer whose networks a checkpoint is loaded into.
struct TargetContext {
    model: csgn_mmd::PmdModel,
    motion: csgn_mmd::VmdMotion,
    trainer: Option<csgn_train::trainer::Trainer>,
}

fn target_context(target: &str, root: &Path) -> Result<TargetContext> {
    let dir = root.join("crates/csgn-mmd/tests/data");
    Ok(TargetContext {
        model: csgn_mmd::PmdModel::read_file(dir.join("mei.pmd"))?,
        motion: csgn_mmd::VmdMotion::read_file(dir.join("mei_bye.vmd"))?,
        trainer: if target == "checkpoint" { Some(checkpoint_trainer(root)?) } else { None },
    })
}

/// Runs the parser of `target` and its consumers on `input`; `Err` is the parser's message.
fn exercise(target: &str, input: &[u8], context: &mut TargetContext) -> std::result::Result<(), String> {
    let path = Path::new("fuzz-input");
    match target {
        "npy" => {
            let (shape, values) = csgn_data::npy::parse_npy(input, path).map_err(|e| e.to_string())?;
            let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
            assert_eq!(n, Some(values.len()), "the value count matches the shape");
        }
        "pkl" => {
            let (names, labels) =
                csgn_data::npy::parse_stgcn_labels(input, path).map_err(|e| e.to_string())?;
            assert_eq!(names.len(), labels.len());
        }
        "bvh" => {
            let bvh = csgn_data::bvh::Bvh::parse_bytes(input, path).map_err(|e| e.to_string())?;
            let positions = bvh.positions();
            let _ = bvh.end_site_positions();
            let _ = bvh.local_quaternions();
            let _ = bvh.to_bvh_string();
            assert_eq!(positions.shape(), &[bvh.n_frames(), bvh.n_joints(), 3]);
            let _ = bvh.skeleton("fuzz", None);
        }
        "ntu" => {
            let skeleton =
                csgn_data::ntu::NtuSkeleton::parse_bytes(input, path).map_err(|e| e.to_string())?;
            let tracks = skeleton.tracks_by_motion();
            let _ = skeleton.main_body();
            let _ = skeleton.to_array(300, 2, csgn_data::ntu::BodyOrder::Motion);
            let _ = skeleton.to_array(300, 2, csgn_data::ntu::BodyOrder::FileOrder);
            assert!(tracks.iter().all(|t| t.n_present() <= skeleton.n_frames()));
        }
        "vmd" => {
            let motion = csgn_mmd::VmdMotion::from_bytes(input, "fuzz-input").map_err(|e| e.to_string())?;
            let _ = motion.to_bytes();
            let evaluator = csgn_mmd::ModelEvaluator::new(&context.model).map_err(|e| e.to_string())?;
            let bound = evaluator.bind(&motion);
            let last = bound.last_frame() as f64;
            for frame in [0.0, last / 2.0, last] {
                let _ = evaluator.pose(&bound, frame, &csgn_mmd::EvalOptions::default());
            }
        }
        "pmd" => {
            let model = csgn_mmd::PmdModel::from_bytes(input, "fuzz-input").map_err(|e| e.to_string())?;
            let _ = model.bone_order();
            let evaluator = csgn_mmd::ModelEvaluator::new(&model).map_err(|e| e.to_string())?;
            let bound = evaluator.bind(&context.motion);
            for frame in [0.0, 30.0, 60.0] {
                let _ = evaluator.pose(&bound, frame, &csgn_mmd::EvalOptions::default());
            }
            let _ = csgn_mmd::Mmd46Rig::new(&model);
        }
        "config" => exercise_config(input, path)?,
        "checkpoint" => {
            let trainer = context.trainer.as_mut().ok_or("the checkpoint target has no trainer")?;
            let bundle =
                csgn_nn::io::NpzBundle::from_bytes(input.to_vec(), path).map_err(|e| e.to_string())?;
            // What `csgn resume` loads (every network, optimizer, the step and the generator state),
            // and what `csgn sample` loads (G or its average, and H).
            let resumed = trainer.restore_checkpoint(bundle.clone(), path).map_err(|e| e.to_string());
            let sampled =
                csgn_train::generate::restore_networks(bundle, trainer.generator(), trainer.inverse())
                    .map(|_| ())
                    .map_err(|e| e.to_string());
            first_error(resumed, sampled)?;
        }
        "skeleton" => exercise_skeleton(input)?,
        other => return Err(format!("unknown target {other}")),
    }
    Ok(())
}

/// A skeleton spec read as `[skeleton] name = "FILE"` reads it (JSON when it starts with `{`, else
/// TOML), then what training builds from it: the memory estimate of the tiny preset, the graph
/// pyramid with every level's partition and the resampling matrices between levels, and the spec
/// written back and read again.
fn exercise_skeleton(input: &[u8]) -> std::result::Result<(), String> {
    use csgn_graph::{GraphPyramid, HopCompat, PartitionStrategy, Skeleton};
    let text = std::str::from_utf8(input).map_err(|e| format!("fuzz-input: not UTF-8 text ({e})"))?;
    let json = text.trim_start().starts_with('{');
    let skeleton = if json { Skeleton::from_json_str(text) } else { Skeleton::from_toml_str(text) }
        .map_err(|e| e.to_string())?;
    let config = csgn_train::config::TrainConfig::example();
    let model = config.model.resolve().map_err(|e| e.to_string())?;
    config.check_resources(&model, skeleton.n_joints()).map_err(|e| e.to_string())?;
    let pyramid = GraphPyramid::build(&skeleton);
    for level in pyramid.levels() {
        let _ = level.partition(PartitionStrategy::Spatial, HopCompat::TrueDistance);
    }
    for fine in 0..pyramid.n_levels() - 1 {
        let _ = pyramid.upsample_matrix(fine);
        let _ = pyramid.downsample_matrix(fine, csgn_graph::DownsampleMode::MeanPool);
        let _ = pyramid.cross_level_neighbourhoods(fine + 1);
    }
    let again = Skeleton::from_json_str(&skeleton.to_json_string().map_err(|e| e.to_string())?)
        .map_err(|e| format!("an accepted skeleton does not read back: {e}"))?;
    assert_eq!(again, skeleton, "the skeleton round-trips through JSON");
    Ok(())
}

/// The configuration path of `csgn train`: the bytes parsed and validated (a `[model] kind` makes
/// it a baseline configuration, as `csgn train --model KIND` reads), the memory estimate checked on
/// the built-in skeleton, and an accepted configuration written back and read again as the run
/// folder's copy is.
fn exercise_config(input: &[u8], path: &Path) -> std::result::Result<(), String> {
    use csgn_train::baselines::config::BaselineConfig;
    use csgn_train::config::{SKELETON_NAMES, TrainConfig};
    let text = String::from_utf8_lossy(input);
    if text.lines().any(|l| l.trim_start().starts_with("kind")) {
        let config = BaselineConfig::from_toml_bytes(input, path).map_err(|e| e.to_string())?;
        let again = BaselineConfig::from_toml_str(&config.to_toml_string(), path)
            .map_err(|e| format!("an accepted configuration does not read back: {e}"))?;
        assert_eq!(again.to_toml_string(), config.to_toml_string(), "the configuration round-trips");
        return Ok(());
    }
    let config = TrainConfig::from_toml_bytes(input, path).map_err(|e| e.to_string())?;
    if SKELETON_NAMES.contains(&config.skeleton.name.as_str()) {
        let skeleton = config.skeleton.build().map_err(|e| e.to_string())?;
        let model = config.model.resolve().map_err(|e| e.to_string())?;
        config.check_resources(&model, skeleton.n_joints()).map_err(|e| e.to_string())?;
    }
    let again = TrainConfig::from_toml_str(&config.to_toml_string(), path)
        .map_err(|e| format!("an accepted configuration does not read back: {e}"))?;
    assert_eq!(again.to_toml_string(), config.to_toml_string(), "the configuration round-trips");
    Ok(())
}

/// The first of two results' errors, except that a message breaking the rules
/// ([`message_problem`]) comes first, so that every message of the input is checked.
fn first_error(
    a: std::result::Result<(), String>,
    b: std::result::Result<(), String>,
) -> std::result::Result<(), String> {
    match (a, b) {
        (Err(a), _) if message_problem(&a).is_some() => Err(a),
        (Ok(()), Err(b)) | (Err(_), Err(b)) if message_problem(&b).is_some() => Err(b),
        (Err(a), _) => Err(a),
        (Ok(()), b) => b,
    }
}

/// What [`run_one`] measured of one input.
struct Measured {
    outcome: Outcome,
    /// The peak live heap above the starting point, bytes.
    peak: usize,
    /// Wall time.
    wall: Duration,
    /// Process CPU time (`None` where `/proc` cannot be read).
    cpu: Option<Duration>,
}

/// Runs one input under the panic and allocation bounds.
fn run_one(target: &str, input: &[u8], context: &mut TargetContext, max_heap: usize) -> Measured {
    let limit = max_heap.saturating_add(HEAP_PER_INPUT_BYTE.saturating_mul(input.len()));
    LIVE.set(0);
    PEAK.set(0);
    LIMIT.set(limit);
    let cpu_before = csgn_nn::process_cpu_seconds();
    let started = Instant::now();
    IN_INPUT.set(true);
    TRACKING.set(true);
    let result = catch_unwind(AssertUnwindSafe(|| exercise(target, input, context)));
    TRACKING.set(false);
    IN_INPUT.set(false);
    let wall = started.elapsed();
    let cpu = cpu_before
        .zip(csgn_nn::process_cpu_seconds())
        .map(|(before, after)| Duration::from_secs_f64((after - before).max(0.0)));
    let outcome = match result {
        Ok(Ok(())) => Outcome::Accepted,
        Ok(Err(message)) => Outcome::Rejected(message),
        Err(payload) => Outcome::Panicked(
            payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic without a message".to_string()),
        ),
    };
    Measured { outcome, peak: PEAK.get(), wall, cpu }
}

/// Whether an error message keeps the rules: one line, no quoted token (nor any word) over 80
/// characters, no repeated chain.
pub fn message_problem(message: &str) -> Option<String> {
    if message.contains('\n') {
        return Some("the message spans several lines".into());
    }
    for quoted in message.split('`').skip(1).step_by(2) {
        if quoted.chars().count() > csgn_data::error::MAX_QUOTED_CHARS + 32 {
            return Some(format!("the message quotes a token of {} characters", quoted.chars().count()));
        }
    }
    let limit = csgn_data::error::MAX_QUOTED_CHARS + 32;
    if let Some(word) = message.split_whitespace().find(|w| w.chars().count() > limit) {
        return Some(format!("the message holds a word of {} characters", word.chars().count()));
    }
    if message.len() > 2000 {
        return Some(format!("the message is {} bytes long", message.len()));
    }
    None
}

/// The input of campaign `seed`, target `target`, index `index`.
pub fn make_input(target: &str, seeds: &[Vec<u8>], seed: u64, index: u64) -> Vec<u8> {
    let salt =
        target.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x1000_0000_01b3));
    let mut rng = Rng::new(seed ^ salt ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    // The first seeds are the small ones: favour them three to one.
    let choice = if rng.below(4) == 0 { rng.below(seeds.len()) } else { rng.below(seeds.len().min(2)) };
    let mut data = seeds[choice].clone();
    for _ in 0..1 + rng.below(4) {
        mutate_once(target, &mut data, &mut rng);
    }
    data
}

/// Runs the campaign of one target.
pub fn run_target(target: &str, options: &FuzzOptions) -> Result<TargetReport> {
    if let Ok(mut root) = FUZZ_ROOT.lock() {
        *root = Some(options.root.clone());
    }
    let seeds = seeds(target, &options.root)?;
    let mut context = target_context(target, &options.root)?;
    let dir = fuzz_dir(target);
    let mut report = TargetReport { target: target.to_string(), ..TargetReport::default() };
    let started = Instant::now();
    // Panics of the inputs are counted, not printed; one of the harness itself still prints.
    let hook: Arc<dyn Fn(&std::panic::PanicHookInfo<'_>) + Send + Sync> = Arc::from(std::panic::take_hook());
    let printing = Arc::clone(&hook);
    std::panic::set_hook(Box::new(move |info| {
        if !IN_INPUT.get() {
            printing(info);
        }
    }));
    let watchdog = Watchdog::start(options.timeout);
    for index in options.first..options.first.saturating_add(options.inputs) {
        let input = Arc::new(make_input(target, &seeds, options.seed, index));
        if let Ok(mut current) = CURRENT.lock() {
            *current = Some(Current {
                target: target.to_string(),
                index,
                input: Arc::clone(&input),
                started: Instant::now(),
                started_cpu: csgn_nn::process_cpu_seconds(),
            });
        }
        SEQUENCE.fetch_add(1, Ordering::SeqCst);
        let Measured { outcome, peak, wall, cpu } = run_one(target, &input, &mut context, options.max_heap);
        if let Ok(mut current) = CURRENT.lock() {
            *current = None;
        }
        report.inputs += 1;
        report.peak_heap = report.peak_heap.max(peak);
        report.slowest_us = report.slowest_us.max(wall.as_micros() as u64);
        report.slowest_cpu_us = report.slowest_cpu_us.max(cpu.unwrap_or(wall).as_micros() as u64);
        match &outcome {
            Outcome::Accepted => report.accepted += 1,
            Outcome::Rejected(message) => {
                report.rejected += 1;
                if let Some(problem) = message_problem(message) {
                    report.bad_messages += 1;
                    save_failure(
                        &dir,
                        "message",
                        index,
                        &input,
                        &format!("{problem}: {}", message.chars().take(400).collect::<String>()),
                    )?;
                }
            }
            Outcome::Panicked(message) => {
                report.panics += 1;
                let saved = save_failure(&dir, "panic", index, &input, message)?;
                eprintln!("fuzz {target}: input {index} panicked: {message}; saved as {}", saved.display());
            }
        }
        if cpu.unwrap_or(wall) > options.timeout {
            report.slow += 1;
            let why = format!(
                "took {:.3} s of CPU time ({:.3} s of wall time)",
                cpu.unwrap_or(wall).as_secs_f64(),
                wall.as_secs_f64()
            );
            save_failure(&dir, "slow", index, &input, &why)?;
        }
        let done = index + 1 - options.first;
        if options.progress_every > 0 && done.is_multiple_of(options.progress_every) {
            eprintln!(
                "fuzz {target}: {done} of {} inputs (up to input {index}), {} accepted, {} rejected, {} panics, \
                 {:.0} inputs/s",
                options.inputs,
                report.accepted,
                report.rejected,
                report.panics,
                done as f64 / started.elapsed().as_secs_f64()
            );
        }
    }
    watchdog.stop();
    std::panic::set_hook(Box::new(move |info| hook(info)));
    if let Ok(mut current) = CURRENT.lock() {
        *current = None;
    }
    report.seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Runs one saved input of `target` (a file from `target/fuzz/`, or any file) under the same bounds
/// and returns what it did, in one line.
pub fn replay(target: &str, path: &Path, options: &FuzzOptions) -> Result<String> {
    if !TARGETS.contains(&target) {
        bail!("fuzz: unknown target `{target}`; the targets are {}", TARGETS.join(", "));
    }
    let input = std::fs::read(path).with_context(|| format!("fuzz: cannot read {}", path.display()))?;
    let mut context = target_context(target, &options.root)?;
    let Measured { outcome, peak, wall, cpu } = run_one(target, &input, &mut context, options.max_heap);
    let outcome = match outcome {
        Outcome::Accepted => "accepted".to_string(),
        Outcome::Rejected(message) => match message_problem(&message) {
            Some(problem) => format!("rejected with a bad message ({problem}): {message}"),
            None => format!("rejected: {message}"),
        },
        Outcome::Panicked(message) => format!("panicked: {message}"),
    };
    Ok(format!(
        "fuzz {target}: {}: {outcome} ({:.1} ms, {:.0} ms of CPU time, peak heap {:.1} MiB)",
        path.display(),
        wall.as_secs_f64() * 1000.0,
        cpu.unwrap_or(wall).as_secs_f64() * 1000.0,
        peak as f64 / (1 << 20) as f64
    ))
}

/// A thread that ends the process when one input runs past the time bound (after saving it).
struct Watchdog {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Watchdog {
    fn start(timeout: Duration) -> Watchdog {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        // A hang is several times the bound in CPU time (slower inputs that return are reported as
        // `slow`), or many times it in wall time.
        let hard = timeout.saturating_mul(5).max(Duration::from_secs(5));
        let hard_wall = hard.saturating_mul(30);
        let handle = std::thread::spawn(move || {
            let mut seen = (u64::MAX, Instant::now());
            while !flag.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(50));
                let sequence = SEQUENCE.load(Ordering::SeqCst);
                if sequence != seen.0 {
                    seen = (sequence, Instant::now());
                    continue;
                }
                // Between inputs (while the next one is made) nothing is timed.
                let Some((started, started_cpu)) =
                    CURRENT.try_lock().ok().and_then(|c| c.as_ref().map(|c| (c.started, c.started_cpu)))
                else {
                    continue;
                };
                let cpu = started_cpu
                    .zip(csgn_nn::process_cpu_seconds())
                    .map(|(before, now)| Duration::from_secs_f64((now - before).max(0.0)));
                if cpu.unwrap_or(started.elapsed()) > hard || started.elapsed() > hard_wall {
                    save_current(
                        "hang",
                        &format!(
                            "still running after {:.1} s of CPU time ({:.1} s of wall time)",
                            cpu.unwrap_or(started.elapsed()).as_secs_f64(),
                            started.elapsed().as_secs_f64()
                        ),
                    );
                    eprintln!("fuzz: an input hung; stopping the campaign");
                    std::process::exit(3);
                }
            }
        });
        Watchdog { stop, handle: Some(handle) }
    }

    fn stop(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}

/// Runs every target of `options` and returns their reports; fails when any target had a panic, a
/// slow input or a bad message.
pub fn run(options: &FuzzOptions) -> Result<Vec<TargetReport>> {
    let mut reports = Vec::new();
    for target in &options.targets {
        if !TARGETS.contains(&target.as_str()) {
            bail!("fuzz: unknown target `{target}`; the targets are {}", TARGETS.join(", "));
        }
        let report = run_target(target, options)?;
        eprintln!("{}", describe(&report));
        reports.push(report);
    }
    let failures: u64 = reports.iter().map(|r| r.panics + r.slow + r.bad_messages).sum();
    if failures > 0 {
        bail!("fuzz: {failures} failing inputs, saved under {}", options.root.join("target/fuzz").display());
    }
    Ok(reports)
}

/// One line describing a target's campaign.
pub fn describe(report: &TargetReport) -> String {
    format!(
        "fuzz {}: {} inputs in {:.1} s ({:.0}/s): {} accepted, {} rejected, {} panics, {} over the time \
         bound, {} bad messages; peak heap {:.1} MiB, slowest input {:.1} ms ({:.0} ms of CPU time at most)",
        report.target,
        report.inputs,
        report.seconds,
        report.inputs as f64 / report.seconds.max(1e-9),
        report.accepted,
        report.rejected,
        report.panics,
        report.slow,
        report.bad_messages,
        report.peak_heap as f64 / (1 << 20) as f64,
        report.slowest_us as f64 / 1000.0,
        report.slowest_cpu_us as f64 / 1000.0
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(target: &str, inputs: u64) -> FuzzOptions {
        FuzzOptions {
            targets: vec![target.to_string()],
            inputs,
            first: 0,
            seed: 20,
            // Generous for the unoptimised test build on a loaded CI machine (the slowest of these
            // inputs takes milliseconds when the machine is idle); a hang still trips the watchdog.
            timeout: Duration::from_secs(20),
            max_heap: 256 << 20,
            root: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."),
            progress_every: 0,
        }
    }

    #[test]
    fn inputs_are_a_pure_function_of_seed_target_and_index() {
        let seeds = vec![b"HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\n".to_vec(), b"0\n".to_vec()];
        assert_eq!(make_input("bvh", &seeds, 1, 7), make_input("bvh", &seeds, 1, 7));
        let distinct: std::collections::HashSet<Vec<u8>> =
            (0..50).map(|i| make_input("bvh", &seeds, 1, i)).collect();
        assert!(distinct.len() > 25, "mutations vary: {} distinct of 50", distinct.len());
    }

    #[test]
    fn seeds_parse_before_mutation() {
        let root = options("npy", 0).root;
        for target in TARGETS {
            let mut context = target_context(target, &root).unwrap();
            for (k, seed) in seeds(target, &root).unwrap().iter().enumerate() {
                assert_eq!(exercise(target, seed, &mut context), Ok(()), "{target} seed {k}");
            }
        }
    }

    #[test]
    fn message_rules_catch_long_tokens_and_lines() {
        assert!(message_problem("a.bvh:3: OFFSET x: `abc` is not a number").is_none());
        assert!(message_problem(&format!("`{}`", "x".repeat(500))).is_some());
        assert!(message_problem("one\ntwo").is_some());
        assert!(message_problem(&format!("invalid type: floating point {}", "1".repeat(309))).is_some());
    }

    #[test]
    fn a_short_campaign_per_target_has_no_failures() {
        // 2,000 inputs per target: seconds in CI; `cargo xtask fuzz` runs the long campaigns.
        for target in TARGETS {
            let report = run_target(target, &options(target, 2000)).unwrap();
            assert_eq!(report.inputs, 2000);
            assert_eq!((report.panics, report.slow, report.bad_messages), (0, 0, 0), "{}", describe(&report));
            assert!(report.accepted > 0 && report.rejected > 0, "{}", describe(&report));
        }
    }
}
