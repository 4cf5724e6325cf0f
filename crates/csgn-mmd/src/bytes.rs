//! Little-endian byte reading and writing with error context (file, section, record, field).

use crate::error::MmdError;

/// Which record of a section is being read, for error messages.
#[derive(Clone, Copy, Debug)]
pub(crate) enum RecordRef {
    /// The section's header or count.
    Header,
    /// The record with this 0-based index.
    Index(usize),
    /// Sub-record `sub` of record `index` (e.g. an IK link).
    Sub(usize, &'static str, usize),
}

impl RecordRef {
    fn describe(self) -> String {
        match self {
            RecordRef::Header => "header".to_string(),
            RecordRef::Index(index) => format!("record {index}"),
            RecordRef::Sub(index, what, sub) => format!("record {index}, {what} {sub}"),
        }
    }
}

/// A cursor over a byte slice that names the file, section, record and field in every error.
pub(crate) struct ByteReader<'a> {
    data: &'a [u8],
    pos: usize,
    file: &'a str,
    section: &'static str,
    record: RecordRef,
}

impl<'a> ByteReader<'a> {
    /// A reader at the start of `data`, which came from `file`.
    pub(crate) fn new(data: &'a [u8], file: &'a str) -> ByteReader<'a> {
        ByteReader { data, pos: 0, file, section: "header", record: RecordRef::Header }
    }

    /// Starts a section: the following reads are attributed to its header.
    pub(crate) fn section(&mut self, section: &'static str) {
        self.section = section;
        self.record = RecordRef::Header;
    }

    /// Attributes the following reads to `record`.
    pub(crate) fn record(&mut self, record: RecordRef) {
        self.record = record;
    }

    /// The number of bytes not read yet.
    pub(crate) fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// The next `n` bytes.
    pub(crate) fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], MmdError> {
        if self.remaining() < n {
            return Err(self.truncated(field, n));
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    /// Skips `count` records of `size` bytes each, failing if the file is shorter.
    pub(crate) fn skip_records(
        &mut self,
        count: usize,
        size: usize,
        field: &'static str,
    ) -> Result<(), MmdError> {
        self.check_fits(count, size, field)?;
        self.pos += count * size;
        Ok(())
    }

    /// Checks up front that `count` records of at least `size` bytes each fit in the rest of the file, so
    /// that a corrupt count never makes the reader allocate more than the file could hold. The error names
    /// the first record that does not fit.
    pub(crate) fn check_fits(
        &mut self,
        count: usize,
        size: usize,
        field: &'static str,
    ) -> Result<(), MmdError> {
        let needed = count.saturating_mul(size);
        if self.remaining() < needed {
            let first_missing = self.remaining() / size;
            self.record = RecordRef::Index(first_missing);
            return Err(MmdError::Truncated {
                file: self.file.to_string(),
                section: self.section,
                record: self.record.describe(),
                field,
                offset: self.pos + first_missing * size,
                needed: size,
                len: self.data.len(),
            });
        }
        Ok(())
    }

    /// `count` capped at the number of `size`-byte records that fit in the rest of the file: a safe
    /// capacity to reserve for a count read from the file.
    pub(crate) fn capped_count(&self, count: usize, size: usize) -> usize {
        count.min(self.remaining() / size)
    }

    /// A fixed-size byte array.
    pub(crate) fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], MmdError> {
        let bytes = self.bytes(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// A `u8`.
    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8, MmdError> {
        Ok(self.array::<1>(field)?[0])
    }

    /// A little-endian `u16`.
    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16, MmdError> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    /// A little-endian `i16`.
    pub(crate) fn i16(&mut self, field: &'static str) -> Result<i16, MmdError> {
        Ok(i16::from_le_bytes(self.array(field)?))
    }

    /// A little-endian `u32`.
    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, MmdError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// A little-endian `f32`.
    pub(crate) fn f32(&mut self, field: &'static str) -> Result<f32, MmdError> {
        Ok(f32::from_le_bytes(self.array(field)?))
    }

    /// `N` little-endian `f32`s.
    pub(crate) fn f32s<const N: usize>(&mut self, field: &'static str) -> Result<[f32; N], MmdError> {
        let bytes = self.bytes(4 * N, field)?;
        let mut out = [0f32; N];
        for (value, chunk) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *value = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
        Ok(out)
    }

    /// An error about the current record.
    pub(crate) fn invalid(&self, field: &'static str, message: String) -> MmdError {
        MmdError::Invalid {
            file: self.file.to_string(),
            section: self.section,
            record: self.record.describe(),
            field,
            message,
        }
    }

    fn truncated(&self, field: &'static str, needed: usize) -> MmdError {
        MmdError::Truncated {
            file: self.file.to_string(),
            section: self.section,
            record: self.record.describe(),
            field,
            offset: self.pos,
            needed,
            len: self.data.len(),
        }
    }
}

/// Appends little-endian values to a byte vector.
pub(crate) trait PutLe {
    /// Appends a `u32`.
    fn put_u32(&mut self, value: u32);
    /// Appends `f32`s.
    fn put_f32s(&mut self, values: &[f32]);
}

impl PutLe for Vec<u8> {
    fn put_u32(&mut self, value: u32) {
        self.extend_from_slice(&value.to_le_bytes());
    }

    fn put_f32s(&mut self, values: &[f32]) {
        for value in values {
            self.extend_from_slice(&value.to_le_bytes());
        }
    }
}
