//! `.npy` arrays (read, streamed write, memory-mapped read) and ST-GCN's `(names, labels)` pickles.
//!
//! Only what skeleton data needs: little-endian `float32` (`<f4`) in C order for writing, and `<f4`
//! or `<f8` for reading (NPY format versions 1, 2 and 3). The memory-mapped reader lets ST-GCN's
//! 7 GB cross-subject training file be used within 24 GB of RAM: only the samples touched are paged in.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{DataError, Result, excerpt};

use csgn_fs::npy_header::{MAGIC, screen_header};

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

pub use csgn_fs::npy_header::MAX_HEADER_LEN;

/// The largest number of dimensions read (NumPy 1's `NPY_MAXDIMS`); a larger rank is an error.
pub const MAX_RANK: usize = 32;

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
    /// The number of elements (saturating at `usize::MAX`; a header from [`parse_header`] always
    /// has an exact count).
    pub fn n_elements(&self) -> usize {
        checked_product(&self.shape).unwrap_or(usize::MAX)
    }

    /// The number of data bytes the shape needs, or `None` when that overflows `usize`.
    pub fn n_bytes(&self) -> Option<usize> {
        checked_product(&self.shape)?.checked_mul(self.dtype.size())
    }

    /// The number of bytes a file holding this header and its data needs, or `None` on overflow.
    pub fn file_len(&self) -> Option<usize> {
        self.data_offset.checked_add(self.n_bytes()?)
    }
}

/// The product of `values`, or `None` when it overflows `usize`.
fn checked_product(values: &[usize]) -> Option<usize> {
    values.iter().try_fold(1usize, |acc, &v| acc.checked_mul(v))
}

/// Parses the header at the start of `bytes` (the whole file, or at least its header) with npyz.
///
/// Before npyz sees the header, its declared length is checked against [`MAX_HEADER_LEN`] and
/// against `bytes` (npyz 0.9 allocates the declared length before reading it), its bracket depth
/// is capped, and the product of the non-zero integers it holds must fit in 64 bits (npyz 0.9
/// multiplies the shape and its strides without overflow checks). After parsing, the dtype must be
/// `<f4` or `<f8`, the order C, the rank at most [`MAX_RANK`], and the data size must fit in
/// `usize` (whether the file holds that many bytes is for the caller, who knows its length).
pub fn parse_header(bytes: &[u8], path: &Path) -> Result<NpyHeader> {
    let bad = |m: &str| DataError::format(path, format!("not a supported .npy file: {m}"));
    let (start, end) = screen_header(bytes).map_err(|m| bad(&m))?;
    let mut reader = &bytes[..end];
    let parsed = npyz::NpyHeader::from_reader(&mut reader)
        .map_err(|e| bad(&format!("header at byte {start}: {}", excerpt(&e.to_string()))))?;
    let descr = parsed.dtype().descr();
    let dtype = match descr.as_str() {
        "'<f4'" => NpyDtype::F32,
        "'<f8'" => NpyDtype::F64,
        other => {
            return Err(bad(&format!(
                "header field 'descr': dtype {} (only '<f4' and '<f8' are read)",
                excerpt(other)
            )));
        }
    };
    if parsed.order() == npyz::Order::Fortran {
        return Err(bad("header field 'fortran_order': Fortran order is not read"));
    }
    if parsed.shape().len() > MAX_RANK {
        return Err(bad(&format!(
            "header field 'shape': {} dimensions (at most {MAX_RANK} are read)",
            parsed.shape().len()
        )));
    }
    let shape = parsed
        .shape()
        .iter()
        .map(|&d| usize::try_from(d))
        .collect::<std::result::Result<Vec<usize>, _>>()
        .map_err(|_| bad("header field 'shape': a dimension does not fit in usize"))?;
    let header = NpyHeader { dtype, shape, data_offset: end };
    if header.n_bytes().is_none() || header.file_len().is_none() {
        return Err(bad(&format!(
            "header field 'shape': {:?} of {} would need more than {} bytes",
            header.shape,
            descr.trim_matches('\''),
            usize::MAX
        )));
    }
    // Rows of a zero-length array still have a length: it must fit too.
    let non_zero: Vec<usize> = header.shape.iter().copied().filter(|&d| d != 0).collect();
    if checked_product(&non_zero).and_then(|n| n.checked_mul(header.dtype.size())).is_none() {
        return Err(bad(&format!("header field 'shape': the row size of {:?} overflows", header.shape)));
    }
    Ok(header)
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

/// A streamed `.npy` writer, the workspace's one: the shape is fixed up front and the data arrives in
/// C order in any number of pieces, so arrays larger than memory can be written. The file is written
/// atomically ([`csgn_fs::AtomicFile`]): it appears under its name only when [`NpyWriter::finish`]
/// succeeds, and a writer dropped before leaves the old file (if any) and no temporary.
#[derive(Debug)]
pub struct NpyWriter {
    out: csgn_fs::AtomicFile,
    path: PathBuf,
    expected: usize,
    written: usize,
}

impl NpyWriter {
    /// Starts `path` for a `<f4` array of `shape` (its folder must exist).
    pub fn create(path: impl AsRef<Path>, shape: &[usize]) -> Result<NpyWriter> {
        let path = path.as_ref().to_path_buf();
        let mut out = csgn_fs::AtomicFile::create(&path).map_err(DataError::from)?;
        out.write_all(&header_bytes(shape)).map_err(|e| DataError::io(&path, "write", e))?;
        Ok(NpyWriter { out, path, expected: shape.iter().product(), written: 0 })
    }

    /// Appends values.
    pub fn write(&mut self, values: &[f32]) -> Result<()> {
        if self.written + values.len() > self.expected {
            return Err(self.too_many());
        }
        let mut bytes = Vec::with_capacity(values.len() * 4);
        for v in values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.out.write_all(&bytes).map_err(|e| DataError::io(&self.path, "write", e))?;
        self.written += values.len();
        Ok(())
    }

    /// Appends values from an iterator (for arrays not in standard layout).
    pub fn extend(&mut self, values: impl IntoIterator<Item = f32>) -> Result<()> {
        let mut chunk = Vec::with_capacity(4096);
        for v in values {
            chunk.push(v);
            if chunk.len() == chunk.capacity() {
                self.write(&chunk)?;
                chunk.clear();
            }
        }
        self.write(&chunk)
    }

    fn too_many(&self) -> DataError {
        DataError::invalid(
            "NpyWriter::write",
            format!("{}: more than the {} values of the declared shape", self.path.display(), self.expected),
        )
    }

    /// Completes the file and moves it into place; fails, leaving no file, if fewer values than the
    /// shape declares were written.
    pub fn finish(self) -> Result<()> {
        if self.written != self.expected {
            return Err(DataError::invalid(
                "NpyWriter::finish",
                format!("{}: {} of {} values written", self.path.display(), self.written, self.expected),
            ));
        }
        self.out.commit().map_err(DataError::from)
    }
}

/// Writes a whole `<f4` array atomically.
pub fn write_npy(path: impl AsRef<Path>, shape: &[usize], values: &[f32]) -> Result<()> {
    let mut writer = NpyWriter::create(path, shape)?;
    writer.write(values)?;
    writer.finish()
}

/// Writes an ndarray array of any layout and dimension as a `<f4` `.npy` file, atomically.
pub fn write_array<S, D>(path: impl AsRef<Path>, array: &ndarray::ArrayBase<S, D>) -> Result<()>
where
    S: ndarray::Data<Elem = f32>,
    D: ndarray::Dimension,
{
    let mut writer = NpyWriter::create(path, array.shape())?;
    match array.as_slice() {
        Some(values) => writer.write(values)?,
        None => writer.extend(array.iter().copied())?,
    }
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
    parse_npy(&bytes, path)
}

/// Parses the bytes of a whole `.npy` file into its shape and values (as `f32`); `path` names the
/// source in errors. The values are allocated only after the header's size has been checked against
/// `bytes`, so the allocation never exceeds the input's length.
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<(Vec<usize>, Vec<f32>)> {
    let header = parse_header(bytes, path)?;
    let need = checked_need(&header, bytes.len(), path)?;
    let data = &bytes[header.data_offset..];
    let mut values = vec![0f32; header.n_elements()];
    decode(&data[..need], header.dtype, &mut values);
    Ok((header.shape, values))
}

/// The number of data bytes `header` needs, after checking that a file of `file_len` bytes holds them.
fn checked_need(header: &NpyHeader, file_len: usize, path: &Path) -> Result<usize> {
    match (header.n_bytes(), header.file_len()) {
        (Some(need), Some(total)) if total <= file_len => Ok(need),
        (need, _) => Err(DataError::format(
            path,
            format!(
                "truncated: {} data bytes after the header at byte {}, the shape {:?} needs {}",
                file_len.saturating_sub(header.data_offset),
                header.data_offset,
                header.shape,
                need.map_or_else(|| "more than usize::MAX".to_string(), |n| n.to_string())
            ),
        )),
    }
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
        let header = parse_header(&map, &path)?;
        if header.shape.is_empty() {
            return Err(DataError::format(&path, "a 0-dimensional array has no rows"));
        }
        checked_need(&header, map.len(), &path)?;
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

    /// The number of values in one row (the header check in [`MmapNpy::open`] guarantees that it
    /// fits in `usize`, even for an array with no rows).
    pub fn row_len(&self) -> usize {
        checked_product(&self.header.shape[1..]).unwrap_or(usize::MAX)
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
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, "read", e))?;
    parse_stgcn_labels(&bytes, path)
}

/// Parses the bytes of a `(names, labels)` pickle (see [`read_stgcn_labels`]); `path` names the
/// source in errors.
pub fn parse_stgcn_labels(bytes: &[u8], path: &Path) -> Result<(Vec<String>, Vec<i64>)> {
    use serde_pickle::Value;
    let value = serde_pickle::value_from_slice(bytes, serde_pickle::DeOptions::new()).map_err(|e| {
        DataError::format(path, format!("not a readable pickle: {}", excerpt(&e.to_string())))
    })?;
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
            other => Err(bad(&format!("name {i} is {}", excerpt(&format!("{other:?}"))))),
        })
        .collect::<Result<Vec<String>>>()?;
    let labels = as_list(&parts[1])
        .ok_or_else(|| bad("labels are not a list"))?
        .into_iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::I64(l) => Ok(l),
            other => Err(bad(&format!("label {i} is {}", excerpt(&format!("{other:?}"))))),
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
    let mut out = csgn_fs::AtomicFile::create(path).map_err(DataError::from)?;
    serde_pickle::to_writer(&mut out, &(names, labels), serde_pickle::SerOptions::new())
        .map_err(|e| DataError::format(path, format!("pickling failed: {e}")))?;
    out.commit().map_err(DataError::from)
}
