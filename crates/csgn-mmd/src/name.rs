//! Fixed-size Shift-JIS names as MMD stores them.

use std::fmt;

use encoding_rs::SHIFT_JIS;
use serde::{Deserialize, Serialize};

use crate::error::MmdError;

/// A bone, morph or model name as stored in an MMD file: the Shift-JIS bytes of its fixed-size field, cut
/// at the first NUL (the rest of the field is filler).
///
/// MMD matches names on these bytes, so [`MmdName`] compares bytes, never decoded text. A VMD bone name
/// field holds 15 bytes: a model bone name longer than 15 bytes can never match a VMD key.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MmdName {
    bytes: Vec<u8>,
}

impl MmdName {
    /// The name stored in a fixed-size field: the bytes before the first NUL.
    pub fn from_field(field: &[u8]) -> MmdName {
        let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        MmdName { bytes: field[..end].to_vec() }
    }

    /// Encodes `text` as Shift-JIS, checking that it fits a field of `field_len` bytes.
    ///
    /// Fails when a character has no Shift-JIS encoding, when the text holds a NUL, or when the bytes are
    /// longer than the field.
    pub fn encode(text: &str, field_len: usize) -> Result<MmdName, MmdError> {
        if text.contains('\0') {
            return Err(MmdError::BadName { name: text.to_string(), message: "holds a NUL".to_string() });
        }
        let (bytes, _, had_unmappable) = SHIFT_JIS.encode(text);
        if had_unmappable {
            return Err(MmdError::BadName {
                name: text.to_string(),
                message: "has characters without a Shift-JIS encoding".to_string(),
            });
        }
        if bytes.len() > field_len {
            return Err(MmdError::BadName {
                name: text.to_string(),
                message: format!("is {} bytes in Shift-JIS, the field holds {field_len}", bytes.len()),
            });
        }
        Ok(MmdName { bytes: bytes.into_owned() })
    }

    /// The stored bytes (without the NUL and the filler).
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The name decoded from Shift-JIS; bytes that do not decode become U+FFFD.
    pub fn to_text(&self) -> String {
        let (text, _) = SHIFT_JIS.decode_without_bom_handling(&self.bytes);
        text.into_owned()
    }

    /// The field of `N` bytes that stores this name: the bytes, a NUL terminator when there is room, then
    /// zero filler. Names longer than the field are cut (only possible for names read from a longer field).
    pub fn to_field<const N: usize>(&self) -> [u8; N] {
        let mut field = [0u8; N];
        let n = self.bytes.len().min(N);
        field[..n].copy_from_slice(&self.bytes[..n]);
        field
    }

    /// True when this name, stored in a VMD key field of `field_len` bytes, would match `model_name`: MMD
    /// compares the stored bytes, so a model name longer than the field never matches.
    pub fn matches_in_field(&self, model_name: &MmdName, field_len: usize) -> bool {
        model_name.bytes.len() <= field_len && self.bytes == model_name.bytes
    }
}

impl fmt::Display for MmdName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_text())
    }
}
