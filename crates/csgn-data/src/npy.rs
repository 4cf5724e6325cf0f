//! `.npy` arrays (read, streamed write, memory-mapped read) and ST-GCN's `(names, labels)` pickles.
//!
//! Only what skeleton data needs: little-endian `float32` (`<f4`) in C order for writing, and `<f4`
//! or `<f8` for reading (NPY format versions 1, 2 and 3). The memory-mapped reader lets ST-GCN's
//! 7 GB cross-subject training file be used within 24 GB of RAM: only the samples touched are paged in.

use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{DataError, Result};

const MAGIC: &[u8] = b"\x93NUMPY";

/// The element type of an `.npy` file this crate reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NpyDtype {
    /// Little-endian `float32`.
    F32,
    /// Little-endian `float64` (converted to `f32` on read).
    F64,
}

impl NpyDtype {
    fn size(self) -> usize {
        match self {
            NpyDtype::F32 => 4,
            NpyDtype::F64 => 8,
        }
    }
}

/// The parsed header of an `.npy` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyHeader {
    /// The element type.
    pub dtype: NpyDtype,
    /// The shape.
    pub shape: Vec<usize>,
    /// Byte offset of the data.
    pub data_offset: usize,
}

impl NpyHeader {
    /// The number of elements.
    pub fn n_elements(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Parses the header at the start of `bytes` (at least the first few hundred bytes of the file).
pub fn parse_header(bytes: &[u8], path: &Path) -> Result<NpyHeader> {
    let bad = |m: &str| DataError::format(path, format!("not a supported .npy file: {m}"));
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("missing the \\x93NUMPY magic"));
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(bad(&format!("format version {v}"))),
    };
    let end = start + header_len;
    if bytes.len() < end {
        return Err(bad("truncated header"));
    }
    let dict = std::str::from_utf8(&bytes[start..end]).map_err(|_| bad("header is not text"))?;
    let value_of = |key: &str| -> Option<&str> {
        let at = dict.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = dict[at..].trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let descr = value_of("descr").ok_or_else(|| bad("no 'descr'"))?;
    let dtype = if descr.starts_with("'<f4'") {
        NpyDtype::F32
    } else if descr.starts_with("'<f8'") {
        NpyDtype::F64
    } else {
        return Err(bad(&format!(
            "dtype {} (only '<f4' and '<f8' are read)",
            descr.split(',').next().unwrap_or("")
        )));
    };
    let fortran = value_of("fortran_order").ok_or_else(|| bad("no 'fortran_order'"))?;
    if fortran.starts_with("True") {
        return Err(bad("Fortran order"));
    }
    let shape_text = value_of("shape").ok_or_else(|| bad("no 'shape'"))?;
    let close = shape_text.find(')').ok_or_else(|| bad("unterminated shape"))?;
    let shape = shape_text[1..close]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad(&format!("shape entry `{s}`"))))
        .collect::<Result<Vec<usize>>>()?;
    Ok(NpyHeader { dtype, shape, data_offset: end })
}

/// The header bytes of a C-order `<f4` array of `shape` (format version 1, padded to 64 bytes).
pub fn header_bytes(shape: &[usize]) -> Vec<u8> {
    let shape_text = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
    let unpadded = MAGIC.len() + 4 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut out = Vec::with_capacity(MAGIC.len() + 4 + dict.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// A streamed `.npy` writer: the shape is fixed up front and the data arrives in C order in any
/// number of pieces, so arrays larger than memory can be written.
#[derive(Debug)]
pub struct NpyWriter {
    out: BufWriter<File>,
    path: PathBuf,
    expected: usize,
    written: usize,
}

impl NpyWriter {
    /// Creates `path` for a `<f4` array of `shape`.
    pub fn create(path: impl AsRef<Path>, shape: &[usize]) -> Result<NpyWriter> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|e| DataError::io(&path, "create", e))?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        out.write_all(&header_bytes(shape)).map_err(|e| DataError::io(&path, "write", e))?;
        Ok(NpyWriter { out, path, expected: shape.iter().product(), written: 0 })
    }

    /// Appends values.
    pub fn write(&mut self, values: &[f32]) -> Result<()> {
        if self.written + values.len() > self.expected {
            return Err(DataError::invalid(
                "NpyWriter::write",
                format!(
                    "{}: more than the {} values of the declared shape",
                    self.path.display(),
                    self.expected
                ),
            ));
        }
        let mut bytes = Vec::with_capacity(values.len() * 4);
        for v in values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.out.write_all(&bytes).map_err(|e| DataError::io(&self.path, "write", e))?;
        self.written += values.len();
        Ok(())
    }

    /// Flushes the file; fails if fewer values than the shape declares were written.
    pub fn finish(mut self) -> Result<()> {
        if self.written != self.expected {
            return Err(DataError::invalid(
                "NpyWriter::finish",
                format!("{}: {} of {} values written", self.path.display(), self.written, self.expected),
            ));
        }
        self.out.flush().map_err(|e| DataError::io(&self.path, "write", e))
    }
}

/// Writes a whole `<f4` array.
pub fn write_npy(path: impl AsRef<Path>, shape: &[usize], values: &[f32]) -> Result<()> {
    let mut writer = NpyWriter::create(path, shape)?;
    writer.write(values)?;
    writer.finish()
}

fn decode(bytes: &[u8], dtype: NpyDtype, out: &mut [f32]) {
    match dtype {
        NpyDtype::F32 => {
            for (dst, chunk) in out.iter_mut().zip(bytes.chunks_exact(4)) {
                *dst = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
            }
        }
        NpyDtype::F64 => {
            for (dst, chunk) in out.iter_mut().zip(bytes.chunks_exact(8)) {
                let mut b = [0u8; 8];
                b.copy_from_slice(chunk);
                *dst = f64::from_le_bytes(b) as f32;
            }
        }
    }
}

/// Reads a whole `.npy` file: its shape and values (as `f32`).
pub fn read_npy(path: impl AsRef<Path>) -> Result<(Vec<usize>, Vec<f32>)> {
    let path = path.as_ref();
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| DataError::io(path, "read", e))?;
    let header = parse_header(&bytes, path)?;
    let need = header.n_elements() * header.dtype.size();
    let data = &bytes[header.data_offset..];
    if data.len() < need {
        return Err(DataError::format(
            path,
            format!("truncated: {} data bytes, the shape needs {need}", data.len()),
        ));
    }
    let mut values = vec![0f32; header.n_elements()];
    decode(&data[..need], header.dtype, &mut values);
    Ok((header.shape, values))
}

/// A memory-mapped `.npy` file, read one row (first-axis entry) at a time.
#[derive(Debug)]
pub struct MmapNpy {
    map: memmap2::Mmap,
    header: NpyHeader,
    path: PathBuf,
}

impl MmapNpy {
    /// Maps `path` and checks that it holds the data its header declares.
    pub fn open(path: impl AsRef<Path>) -> Result<MmapNpy> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| DataError::io(&path, "open", e))?;
        let map = map_read_only(&file).map_err(|e| DataError::io(&path, "memory-map", e))?;
        let header = parse_header(&map[..map.len().min(1 << 16)], &path)?;
        if header.shape.is_empty() {
            return Err(DataError::format(&path, "a 0-dimensional array has no rows"));
        }
        let need = header.data_offset + header.n_elements() * header.dtype.size();
        if map.len() < need {
            return Err(DataError::format(
                &path,
                format!("truncated: {} bytes, the header needs {need}", map.len()),
            ));
        }
        Ok(MmapNpy { map, header, path })
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.header.shape
    }

    /// The number of rows (the first dimension).
    pub fn n_rows(&self) -> usize {
        self.header.shape[0]
    }

    /// The number of values in one row.
    pub fn row_len(&self) -> usize {
        self.header.shape[1..].iter().product()
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Copies row `row` into `out` (length [`MmapNpy::row_len`]).
    pub fn read_row_into(&self, row: usize, out: &mut [f32]) -> Result<()> {
        let len = self.row_len();
        if row >= self.n_rows() || out.len() != len {
            return Err(DataError::invalid(
                "MmapNpy::read_row_into",
                format!(
                    "{}: row {row} of {} into a buffer of {} (row length {len})",
                    self.path.display(),
                    self.n_rows(),
                    out.len()
                ),
            ));
        }
        let size = self.header.dtype.size();
        let start = self.header.data_offset + row * len * size;
        decode(&self.map[start..start + len * size], self.header.dtype, out);
        Ok(())
    }

    /// Row `row` as a new vector.
    pub fn read_row(&self, row: usize) -> Result<Vec<f32>> {
        let mut out = vec![0f32; self.row_len()];
        self.read_row_into(row, &mut out)?;
        Ok(out)
    }
}

#[allow(unsafe_code)]
fn map_read_only(file: &File) -> std::io::Result<memmap2::Mmap> {
    // SAFETY: the map is read-only and private to this process. memmap2 cannot rule out another
    // process truncating or rewriting the file while it is mapped; the dataset files are inputs
    // nobody writes during training, and the length is checked against the header after mapping.
    unsafe { memmap2::Mmap::map(file) }
}

/// Reads ST-GCN's `{train,val}_label.pkl`: a pickled 2-tuple (list of sample names, list of integer
/// labels), from Python 2 (byte strings) or Python 3.
pub fn read_stgcn_labels(path: impl AsRef<Path>) -> Result<(Vec<String>, Vec<i64>)> {
    use serde_pickle::Value;
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| DataError::io(path, "open", e))?;
    let value =
        serde_pickle::value_from_reader(std::io::BufReader::new(file), serde_pickle::DeOptions::new())
            .map_err(|e| DataError::format(path, format!("not a readable pickle: {e}")))?;
    let bad = |m: &str| DataError::format(path, format!("expected a (names, labels) pair: {m}"));
    let parts = match value {
        Value::Tuple(items) | Value::List(items) => items,
        _ => return Err(bad("the top-level object is not a tuple or list")),
    };
    if parts.len() != 2 {
        return Err(bad(&format!("{} elements", parts.len())));
    }
    let as_list = |v: &Value| -> Option<Vec<Value>> {
        match v {
            Value::List(items) | Value::Tuple(items) => Some(items.clone()),
            _ => None,
        }
    };
    let names = as_list(&parts[0])
        .ok_or_else(|| bad("names are not a list"))?
        .into_iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::String(s) => Ok(s),
            Value::Bytes(b) => Ok(String::from_utf8_lossy(&b).into_owned()),
            other => Err(bad(&format!("name {i} is {other:?}"))),
        })
        .collect::<Result<Vec<String>>>()?;
    let labels = as_list(&parts[1])
        .ok_or_else(|| bad("labels are not a list"))?
        .into_iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::I64(l) => Ok(l),
            other => Err(bad(&format!("label {i} is {other:?}"))),
        })
        .collect::<Result<Vec<i64>>>()?;
    if names.len() != labels.len() {
        return Err(bad(&format!("{} names but {} labels", names.len(), labels.len())));
    }
    Ok((names, labels))
}

/// Writes a `(names, labels)` pickle that ST-GCN's loader reads.
pub fn write_stgcn_labels(path: impl AsRef<Path>, names: &[String], labels: &[i64]) -> Result<()> {
    let path = path.as_ref();
    if names.len() != labels.len() {
        return Err(DataError::invalid(
            "write_stgcn_labels",
            format!("{} names but {} labels", names.len(), labels.len()),
        ));
    }
    let file = File::create(path).map_err(|e| DataError::io(path, "create", e))?;
    let mut out = BufWriter::new(file);
    serde_pickle::to_writer(&mut out, &(names, labels), serde_pickle::SerOptions::new())
        .map_err(|e| DataError::format(path, format!("pickling failed: {e}")))?;
    out.flush().map_err(|e| DataError::io(path, "write", e))
}
