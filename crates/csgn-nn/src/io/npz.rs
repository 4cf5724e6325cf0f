//! Named arrays in NumPy's `.npz` format (a zip archive of `.npy` files), readable by `np.load`.
//!
//! Writes are atomic: the archive goes to a temporary file in the target's directory, is flushed to disk
//! (`fsync`) and then renamed over the target, so a crash never leaves a half-written file under the
//! target's name. Reading accepts what `np.savez` and `np.savez_compressed` write (stored or deflated
//! entries, C or Fortran order, either endianness) for `float32`, `float64` and `int64` arrays.

use std::collections::BTreeMap;
use std::fs;
use std::io::{self, Cursor, Read, Seek, Write};
use std::path::{Path, PathBuf};

use ndarray::{ArrayD, IxDyn, ShapeBuilder};
use npyz::WriterBuilder;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipArchive, ZipWriter};

use crate::error::NnError;
use csgn_fs::excerpt;

/// The error of reading or writing `.npz` files: csgn-nn's one error type, [`NnError`], whose `.npz`
/// variants (`Io`, `Format`, `Missing`, `Extra`, `WrongShape`, `WrongDType`, `Duplicate`,
/// `NonFinite`) name the file, and the array where one is involved. The alias keeps the historical
/// name working (`NpzError::Missing { .. }` and `Result<_, NpzError>`).
pub type NpzError = NnError;

/// One array of an `.npz` file, in one of the element types csgn-nn stores.
#[derive(Debug, Clone, PartialEq)]
pub enum NpzArray {
    /// `float32`.
    F32(ArrayD<f32>),
    /// `float64`.
    F64(ArrayD<f64>),
    /// `int64` (step counters, random-generator state words).
    I64(ArrayD<i64>),
}

impl NpzArray {
    /// Shape of the array.
    pub fn shape(&self) -> &[usize] {
        match self {
            NpzArray::F32(a) => a.shape(),
            NpzArray::F64(a) => a.shape(),
            NpzArray::I64(a) => a.shape(),
        }
    }

    /// NumPy's name of the element type.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            NpzArray::F32(_) => f32::DTYPE_NAME,
            NpzArray::F64(_) => f64::DTYPE_NAME,
            NpzArray::I64(_) => i64::DTYPE_NAME,
        }
    }
}

impl From<ArrayD<f32>> for NpzArray {
    fn from(a: ArrayD<f32>) -> Self {
        NpzArray::F32(a)
    }
}
impl From<ArrayD<f64>> for NpzArray {
    fn from(a: ArrayD<f64>) -> Self {
        NpzArray::F64(a)
    }
}
impl From<ArrayD<i64>> for NpzArray {
    fn from(a: ArrayD<i64>) -> Self {
        NpzArray::I64(a)
    }
}

/// Element types an [`NpzArray`] can hold.
pub trait NpzElement: Copy + Sized + 'static {
    /// NumPy's name of the type (`float32`, ...).
    const DTYPE_NAME: &'static str;
    /// Wraps an array of this type.
    fn wrap(array: ArrayD<Self>) -> NpzArray;
    /// Unwraps an array of this type, or gives the array back if it holds another type.
    fn unwrap(array: NpzArray) -> Result<ArrayD<Self>, NpzArray>;
    /// Whether the value is finite (always true for integers).
    fn is_finite_value(self) -> bool;
}

impl NpzElement for f32 {
    const DTYPE_NAME: &'static str = "float32";
    fn wrap(array: ArrayD<Self>) -> NpzArray {
        NpzArray::F32(array)
    }
    fn unwrap(array: NpzArray) -> Result<ArrayD<Self>, NpzArray> {
        match array {
            NpzArray::F32(a) => Ok(a),
            other => Err(other),
        }
    }
    fn is_finite_value(self) -> bool {
        self.is_finite()
    }
}

impl NpzElement for f64 {
    const DTYPE_NAME: &'static str = "float64";
    fn wrap(array: ArrayD<Self>) -> NpzArray {
        NpzArray::F64(array)
    }
    fn unwrap(array: NpzArray) -> Result<ArrayD<Self>, NpzArray> {
        match array {
            NpzArray::F64(a) => Ok(a),
            other => Err(other),
        }
    }
    fn is_finite_value(self) -> bool {
        self.is_finite()
    }
}

impl NpzElement for i64 {
    const DTYPE_NAME: &'static str = "int64";
    fn wrap(array: ArrayD<Self>) -> NpzArray {
        NpzArray::I64(array)
    }
    fn unwrap(array: NpzArray) -> Result<ArrayD<Self>, NpzArray> {
        match array {
            NpzArray::I64(a) => Ok(a),
            other => Err(other),
        }
    }
    fn is_finite_value(self) -> bool {
        true
    }
}

/// How many times its own size an `.npz` archive may decompress to, in all. Our writer stores entries
/// (a ratio of 1); `np.savez_compressed` of a checkpoint, whose parameters barely compress, comes to
/// about 3 even with zero optimizer moments; a decompression bomb reaches 1,000.
pub const MAX_EXPANSION: usize = 16;

/// The decompressed bytes any `.npz` archive may hold, however small.
pub const MIN_EXPANSION_BUDGET: usize = 1 << 20;

/// A message from a parser, on one line and with no long token: each word cut as
/// [`csgn_fs::excerpt`] cuts a token.
fn excerpt_message(message: &str) -> String {
    message.split_whitespace().map(excerpt).collect::<Vec<_>>().join(" ")
}

/// An ordered set of named arrays: what is written to, or was read from, one `.npz` file.
///
/// Reading is meant to be consumed: [`NpzBundle::take`] removes an array after checking its dtype and
/// shape, and [`NpzBundle::finish`] fails if anything the caller did not ask for is left.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NpzBundle {
    /// The file the arrays came from (used in error messages), if any.
    path: PathBuf,
    arrays: BTreeMap<String, NpzArray>,
}

impl NpzBundle {
    /// An empty bundle.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of arrays.
    pub fn len(&self) -> usize {
        self.arrays.len()
    }

    /// Whether the bundle holds no array.
    pub fn is_empty(&self) -> bool {
        self.arrays.is_empty()
    }

    /// The file the arrays were read from (empty for a bundle made in memory).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Names of the arrays, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.arrays.keys().map(String::as_str)
    }

    /// The array called `name`, if present.
    pub fn get(&self, name: &str) -> Option<&NpzArray> {
        self.arrays.get(name)
    }

    /// Adds an array; fails if the name is taken.
    pub fn insert(&mut self, name: impl Into<String>, array: impl Into<NpzArray>) -> Result<(), NpzError> {
        let name = name.into();
        if self.arrays.contains_key(&name) {
            return Err(NpzError::Duplicate { array: name });
        }
        self.arrays.insert(name, array.into());
        Ok(())
    }

    /// Removes and returns the array `name` with element type `T`, checking that it exists and has the
    /// `expected` shape.
    pub fn take<T: NpzElement>(&mut self, name: &str, expected: &[usize]) -> Result<ArrayD<T>, NpzError> {
        let array = self.take_any(name)?;
        if array.shape() != expected {
            return Err(NpzError::WrongShape {
                path: self.path.clone(),
                array: name.to_string(),
                expected: expected.to_vec(),
                found: array.shape().to_vec(),
            });
        }
        T::unwrap(array).map_err(|other| NpzError::WrongDType {
            path: self.path.clone(),
            array: name.to_string(),
            expected: T::DTYPE_NAME,
            found: other.dtype_name().to_string(),
        })
    }

    /// [`NpzBundle::take`], then a check that every value is finite.
    pub fn take_finite<T: NpzElement>(
        &mut self,
        name: &str,
        expected: &[usize],
    ) -> Result<ArrayD<T>, NpzError> {
        let array = self.take::<T>(name, expected)?;
        if let Some(index) = array.iter().position(|v| !v.is_finite_value()) {
            return Err(NpzError::NonFinite { path: self.path.clone(), array: name.to_string(), index });
        }
        Ok(array)
    }

    /// Adds a text (a JSON configuration, say) as a 1-D `int64` array of its UTF-8 bytes, which NumPy
    /// reads back with `bytes(a.astype("u1")).decode()`; fails if the name is taken.
    pub fn insert_text(&mut self, name: impl Into<String>, text: &str) -> Result<(), NpzError> {
        let bytes: Vec<i64> = text.bytes().map(i64::from).collect();
        let array = ArrayD::from_shape_vec(IxDyn(&[bytes.len()]), bytes).expect("one value per byte");
        self.insert(name, NpzArray::I64(array))
    }

    /// Removes and returns the text stored by [`NpzBundle::insert_text`] as `name`; fails naming the
    /// file and the array if it is missing, not a 1-D `int64` array, holds a value outside `0..=255`
    /// or is not UTF-8.
    pub fn take_text(&mut self, name: &str) -> Result<String, NpzError> {
        let format = |path: &Path, message: String| NpzError::Format {
            path: path.to_path_buf(),
            array: excerpt(name),
            message,
        };
        let len = match self.get(name) {
            Some(array) if array.shape().len() == 1 => array.shape()[0],
            Some(array) => {
                let message = format!("a text is a 1-D array of bytes, found shape {:?}", array.shape());
                return Err(format(&self.path, message));
            }
            None => return Err(NpzError::Missing { path: self.path.clone(), array: name.to_string() }),
        };
        let values = self.take::<i64>(name, &[len])?;
        let bytes = values
            .iter()
            .map(|&v| u8::try_from(v))
            .collect::<Result<Vec<u8>, _>>()
            .map_err(|_| format(&self.path, "a text byte is outside 0..=255".to_string()))?;
        String::from_utf8(bytes).map_err(|e| format(&self.path, format!("the text is not UTF-8: {e}")))
    }

    /// Removes and returns the array `name` whatever its type and shape.
    pub fn take_any(&mut self, name: &str) -> Result<NpzArray, NpzError> {
        self.arrays
            .remove(name)
            .ok_or_else(|| NpzError::Missing { path: self.path.clone(), array: name.to_string() })
    }

    /// Fails with [`NpzError::Extra`] if arrays are left that nobody took.
    pub fn finish(self) -> Result<(), NpzError> {
        if self.arrays.is_empty() {
            Ok(())
        } else {
            Err(NpzError::Extra { path: self.path, arrays: self.arrays.into_keys().collect() })
        }
    }

    /// Reads every array of an `.npz` file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, NpzError> {
        let path = path.as_ref();
        let bytes = fs::read(path).map_err(|e| io_error(path, "open", &e))?;
        Self::from_bytes(bytes, path)
    }

    /// Reads every array of an `.npz` file's contents, `bytes`; `path` names the file in errors.
    ///
    /// Bounded by the bytes given: the entries may decompress to at most [`MAX_EXPANSION`] times
    /// `bytes.len()` (at least [`MIN_EXPANSION_BUDGET`]) in all, checked against each entry's
    /// declared size before it is read and while it is read; each `.npy` header is screened by
    /// [`csgn_fs::npy_header::screen_header`] before npyz parses it, and its shape must fit the entry's
    /// bytes before any value is allocated. Names from the file are quoted as
    /// [`csgn_fs::excerpt`] quotes a token.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<Self, NpzError> {
        let format = |array: &str, message: String| NpzError::Format {
            path: path.to_path_buf(),
            array: excerpt(array),
            message: excerpt_message(&message),
        };
        let mut budget = bytes.len().saturating_mul(MAX_EXPANSION).max(MIN_EXPANSION_BUDGET);
        let mut archive =
            ZipArchive::new(Cursor::new(bytes)).map_err(|e| format("", format!("not a zip archive: {e}")))?;
        let mut arrays = BTreeMap::new();
        for index in 0..archive.len() {
            let entry = archive.by_index(index).map_err(|e| format("", format!("entry {index}: {e}")))?;
            let entry_name =
                entry.name().map_err(|e| format("", format!("entry {index}: bad name: {e}")))?.to_string();
            let Some(name) = entry_name.strip_suffix(".npy") else {
                return Err(format(&entry_name, "entry is not a .npy file".to_string()));
            };
            let name = name.to_string();
            let too_big = |size: u64| {
                format(
                    &name,
                    format!(
                        "entry {index} expands to {size} bytes or more, past the {budget} bytes left of {MAX_EXPANSION} \
                         times the archive's size"
                    ),
                )
            };
            if entry.size() > budget as u64 {
                return Err(too_big(entry.size()));
            }
            let mut data = Vec::new();
            entry
                .take(budget as u64 + 1)
                .read_to_end(&mut data)
                .map_err(|e| format(&name, format!("cannot read entry: {e}")))?;
            if data.len() > budget {
                return Err(too_big(data.len() as u64));
            }
            budget -= data.len();
            let array = parse_npy(&data).map_err(|message| format(&name, message))?;
            if arrays.insert(name.clone(), array).is_some() {
                return Err(format(&name, "array appears twice".to_string()));
            }
        }
        Ok(Self { path: path.to_path_buf(), arrays })
    }

    /// Writes every array to an `.npz` file atomically (through [`csgn_fs::AtomicFile`]: a temporary
    /// file in the same directory, `fsync`, rename). Entries are stored uncompressed, as `np.savez`
    /// does.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), NpzError> {
        let path = path.as_ref();
        let out = csgn_fs::AtomicFile::create(path).map_err(write_error)?;
        let mut zip = ZipWriter::new(out);
        let options =
            SimpleFileOptions::default().compression_method(CompressionMethod::Stored).large_file(true);
        for (name, array) in &self.arrays {
            let npy = encode_npy(array).map_err(|e| io_error(path, "encode", &e))?;
            zip.start_file(format!("{name}.npy"), options).map_err(|e| NpzError::Io {
                path: path.to_path_buf(),
                op: "write",
                message: format!("array '{name}': {e}"),
            })?;
            zip.write_all(&npy).map_err(|e| io_error(path, "write", &e))?;
        }
        let out = zip.finish().map_err(|e| NpzError::Io {
            path: path.to_path_buf(),
            op: "write",
            message: e.to_string(),
        })?;
        out.commit().map_err(write_error)
    }
}

fn write_error(e: csgn_fs::WriteError) -> NpzError {
    io_error(&e.path, e.op, &e.source)
}

fn io_error(path: &Path, op: &'static str, e: &io::Error) -> NpzError {
    NpzError::Io { path: path.to_path_buf(), op, message: e.to_string() }
}

fn encode_npy(array: &NpzArray) -> io::Result<Vec<u8>> {
    fn encode<T: npyz::AutoSerialize + Copy>(a: &ArrayD<T>) -> io::Result<Vec<u8>> {
        let mut buf = Cursor::new(Vec::with_capacity(a.len() * size_of::<T>() + 128));
        let shape: Vec<u64> = a.shape().iter().map(|&d| d as u64).collect();
        {
            let mut writer =
                npyz::WriteOptions::new().default_dtype().shape(&shape).writer(&mut buf).begin_nd()?;
            // `iter` walks in logical (row-major) order whatever the memory layout.
            writer.extend(a.iter().copied())?;
            writer.finish()?;
        }
        buf.seek(io::SeekFrom::Start(0))?;
        Ok(buf.into_inner())
    }
    match array {
        NpzArray::F32(a) => encode(a),
        NpzArray::F64(a) => encode(a),
        NpzArray::I64(a) => encode(a),
    }
}

fn parse_npy(bytes: &[u8]) -> Result<NpzArray, String> {
    let (_, data_offset) =
        csgn_fs::npy_header::screen_header(bytes).map_err(|e| format!("bad .npy header: {e}"))?;
    // npyz's syntax errors span several lines and quote the header: one excerpt of them.
    let npy = npyz::NpyFile::new(bytes)
        .map_err(|e| format!("bad .npy header: {}", excerpt(&excerpt_message(&e.to_string()))))?;
    let shape = npy
        .shape()
        .iter()
        .map(|&d| usize::try_from(d))
        .collect::<Result<Vec<usize>, _>>()
        .map_err(|_| "bad .npy header: a dimension does not fit in usize".to_string())?;
    let element = match npy.dtype() {
        npyz::DType::Plain(type_str) => usize::try_from(type_str.size_field()).unwrap_or(usize::MAX),
        _ => 1,
    };
    let need = shape.iter().try_fold(element.max(1), |n, &d| n.checked_mul(d));
    let held = bytes.len() - data_offset;
    if need.is_none_or(|need| need > held) {
        return Err(format!(
            "shape {shape:?} of {element}-byte values needs more than the entry's {held} data bytes"
        ));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let npyz::DType::Plain(type_str) = npy.dtype() else {
        return Err(format!("unsupported structured dtype {:?}", npy.dtype()));
    };
    fn build<T: npyz::Deserialize>(
        npy: npyz::NpyFile<&[u8]>,
        shape: &[usize],
        fortran: bool,
    ) -> Result<ArrayD<T>, String> {
        let values = npy.into_vec::<T>().map_err(|e| format!("cannot read values: {e}"))?;
        let dim = IxDyn(shape);
        let array = if fortran {
            ArrayD::from_shape_vec(dim.f(), values)
        } else {
            ArrayD::from_shape_vec(dim, values)
        };
        array.map_err(|e| format!("values do not fill shape {shape:?}: {e}"))
    }
    match (type_str.type_char(), type_str.size_field()) {
        (npyz::TypeChar::Float, 4) => {
            build::<f32>(npy, &shape, fortran).map(|a| NpzArray::F32(a.as_standard_layout().into_owned()))
        }
        (npyz::TypeChar::Float, 8) => {
            build::<f64>(npy, &shape, fortran).map(|a| NpzArray::F64(a.as_standard_layout().into_owned()))
        }
        (npyz::TypeChar::Int, 8) => {
            build::<i64>(npy, &shape, fortran).map(|a| NpzArray::I64(a.as_standard_layout().into_owned()))
        }
        _ => Err(format!("unsupported dtype {type_str} (csgn-nn stores float32, float64 and int64)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn missing_extra_and_wrong_shape_name_the_array() {
        let dir = std::env::temp_dir().join(format!("csgn-nn-npz-unit-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npz");
        let mut bundle = NpzBundle::new();
        bundle.insert("w", array![[1.0f32, 2.0], [3.0, 4.0]].into_dyn()).unwrap();
        bundle.insert("step", array![7i64].into_dyn()).unwrap();
        bundle.save(&path).unwrap();
        let mut back = NpzBundle::load(&path).unwrap();
        let err = back.take::<f32>("w", &[4]).unwrap_err();
        assert!(err.to_string().contains("'w'") && err.to_string().contains("[2, 2]"), "{err}");
        let mut back = NpzBundle::load(&path).unwrap();
        assert!(matches!(back.take::<f32>("b", &[2]), Err(NpzError::Missing { .. })));
        back.take::<f32>("w", &[2, 2]).unwrap();
        let err = back.finish().unwrap_err();
        assert!(err.to_string().contains("step"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// An archive of `entries` (name, `.npy` bytes), deflated or stored.
    fn archive(entries: &[(&str, Vec<u8>)], deflated: bool) -> Vec<u8> {
        let method = if deflated { CompressionMethod::Deflated } else { CompressionMethod::Stored };
        let mut zip = ZipWriter::new(Cursor::new(Vec::new()));
        for (name, bytes) in entries {
            zip.start_file(*name, SimpleFileOptions::default().compression_method(method)).unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap().into_inner()
    }

    fn npy(header: &str, data: &[u8]) -> Vec<u8> {
        let mut dict = header.to_string();
        dict.push_str(&" ".repeat((64 - (11 + dict.len()) % 64) % 64));
        dict.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        out.extend_from_slice(dict.as_bytes());
        out.extend_from_slice(data);
        out
    }

    fn refused(bytes: Vec<u8>) -> String {
        let message = NpzBundle::from_bytes(bytes, Path::new("bad.npz")).unwrap_err().to_string();
        assert!(!message.contains('\n') && message.len() < 400, "{message}");
        assert!(message.split(' ').all(|w| w.chars().count() <= 100), "{message}");
        message
    }

    // Found by `cargo xtask fuzz --target checkpoint`: each of these panicked, allocated without
    // bound, or gave a message of several lines or a long token.
    #[test]
    fn corrupt_entries_are_refused_in_one_bounded_line() {
        let f4 = |shape: &str| format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
        // A shape whose product overflows (npyz multiplied it unchecked: a panic).
        let overflow = npy(&f4("(9223372036854775807, 21, 21, 4294967295, 0)"), &[]);
        assert!(refused(archive(&[("w.npy", overflow)], false)).contains("64 bits"));
        // A shape larger than the entry's bytes is refused before the values are allocated.
        let short = npy(&f4("(1000000000,)"), &[0; 16]);
        assert!(
            refused(archive(&[("w.npy", short)], false))
                .contains("needs more than the entry's 16 data bytes")
        );
        // npyz's syntax errors span several lines and quote the header.
        let syntax = npy("{'descr': '<f4', 'for'ran_order': False, 'shape': (4, ), }", &[0; 16]);
        assert!(refused(archive(&[("w.npy", syntax.clone())], false)).contains("bad .npy header"));
        // Its text between backticks stays short too (found by the campaign, input 238,029).
        let message = refused(archive(&[("w.npy", syntax)], false));
        assert!(message.split('`').skip(1).step_by(2).all(|t| t.chars().count() <= 100), "{message}");
        // An entry name holding a newline, or 1,000 characters long.
        let good = npy(&f4("(1,)"), &[0; 4]);
        assert!(refused(archive(&[("w\nx", good.clone())], false)).contains("w\\nx"));
        let long = format!("{}.txt", "x".repeat(1000));
        assert!(refused(archive(&[(long.as_str(), good.clone())], false)).contains("(1004 bytes)"));
        // A deflated entry of 64 MiB of zeros in a 64 KiB archive.
        let n = 1usize << 24;
        let bomb = archive(&[("w.npy", npy(&f4(&format!("({n},)")), &vec![0; 4 * n]))], true);
        assert!(bomb.len() < 1 << 20, "{}", bomb.len());
        assert!(refused(bomb).contains("times the archive's size"));
        // Many unexpected arrays are listed by their first five names and a count.
        let names: Vec<String> = (0..200).map(|i| format!("a{i}.npy")).collect();
        let entries: Vec<(&str, Vec<u8>)> = names.iter().map(|n| (n.as_str(), good.clone())).collect();
        let bundle = NpzBundle::from_bytes(archive(&entries, false), Path::new("many.npz")).unwrap();
        let message = bundle.finish().unwrap_err().to_string();
        assert_eq!(message, "many.npz: unexpected arrays 'a0', 'a1', 'a10', 'a100', 'a101' and 195 more");
    }
}
