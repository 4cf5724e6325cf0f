//! Screening of `.npy` headers before a parser sees them, shared by csgn-data (`.npy` files) and
//! csgn-nn (`.npz` entries) so that neither depends on the other for it. The format is NumPy's
//! "NPY format" specification (`numpy.lib.format`): a magic string, a version, a little-endian
//! header length and a Python dict literal.

use crate::excerpt;

/// The magic string at byte 0 of every `.npy` file.
pub const MAGIC: &[u8] = b"\x93NUMPY";

/// The largest header an `.npy` file may declare, in bytes. NumPy's own `np.load` refuses headers
/// over 10,000 bytes by default (`max_header_size`); real skeleton arrays have headers of 128 bytes.
pub const MAX_HEADER_LEN: usize = 10_000;

/// The deepest nesting of brackets allowed in a header. A supported header (a dict holding a shape
/// tuple) has depth 2; npyz's parser (py_literal, a backtracking PEG) overflows the stack on
/// `[[[[...` and takes seconds to minutes on 15 nested `{` (found by `cargo xtask fuzz`).
const MAX_HEADER_DEPTH: usize = 4;

/// The checks that come before a parser such as npyz may see an `.npy` header, for every reader of
/// `.npy` bytes (csgn-data's `.npy` files and csgn-nn's `.npz` entries): the magic, a format version
/// of 1, 2 or 3, a declared header length within [`MAX_HEADER_LEN`] and within `bytes`, and
/// [`screen_header_text`]. Returns the byte range of the header text; the error says what is wrong
/// and at which byte.
pub fn screen_header(bytes: &[u8]) -> Result<(usize, usize), String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("missing the \\x93NUMPY magic at byte 0".to_string());
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("truncated header length at byte 8".to_string());
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(format!("format version {v} at byte 6 (versions 1, 2 and 3 are read)")),
    };
    if header_len > MAX_HEADER_LEN {
        return Err(format!(
            "header length {header_len} at byte 8 exceeds the limit of {MAX_HEADER_LEN} bytes"
        ));
    }
    let end = start + header_len;
    if bytes.len() < end {
        return Err(format!(
            "truncated header: it declares {header_len} bytes from byte {start}, the file has {}",
            bytes.len()
        ));
    }
    screen_header_text(&bytes[start..end], start)?;
    Ok((start, end))
}

/// Checks the header text before npyz parses it: bracket depth, identifiers (only `True`, `False`
/// and `None` outside strings) and the product of its non-zero integers (at most `u64::MAX`).
/// `offset` is the byte offset of the text in the file, for the message.
fn screen_header_text(text: &[u8], offset: usize) -> Result<(), String> {
    let mut depth = 0usize;
    let mut quote: Option<u8> = None;
    let mut product: u64 = 1;
    let mut i = 0;
    while i < text.len() {
        let b = text[i];
        if let Some(q) = quote {
            if b == b'\\' {
                i += 1;
            } else if b == q {
                quote = None;
            }
            i += 1;
            continue;
        }
        match b {
            b'\'' | b'"' => quote = Some(b),
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_HEADER_DEPTH {
                    return Err(format!(
                        "header nests brackets deeper than {MAX_HEADER_DEPTH} at byte {}",
                        offset + i
                    ));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            b'0'..=b'9' => {
                let first = i;
                while i < text.len() && text[i].is_ascii_digit() {
                    i += 1;
                }
                let digits = std::str::from_utf8(&text[first..i]).unwrap_or_default();
                let value: u64 = digits.parse().map_err(|_| {
                    format!("header integer {} at byte {} exceeds 64 bits", excerpt(digits), offset + first)
                })?;
                if value != 0 {
                    product = product.checked_mul(value).ok_or_else(|| {
                        format!(
                            "header field 'shape': the dimensions up to {value} at byte {} multiply past 64 bits",
                            offset + first
                        )
                    })?;
                }
                continue;
            }
            b'A'..=b'Z' | b'a'..=b'z' | b'_' => {
                let first = i;
                while i < text.len() && (text[i].is_ascii_alphanumeric() || text[i] == b'_') {
                    i += 1;
                }
                let word = std::str::from_utf8(&text[first..i]).unwrap_or_default();
                if !matches!(word, "True" | "False" | "None") {
                    return Err(format!("header holds `{}` at byte {}", excerpt(word), offset + first));
                }
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A version-1 file prefix holding `dict` as its header text.
    fn npy_with_header(dict: &str) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes
    }

    #[test]
    fn a_plain_header_passes_and_its_range_is_returned() {
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }\n";
        assert_eq!(screen_header(&npy_with_header(dict)), Ok((10, 10 + dict.len())));
    }

    #[test]
    fn each_screen_names_what_is_wrong_and_where() {
        let cases: [(Vec<u8>, &str); 6] = [
            (b"NUMPY\x01\x00\x00\x00".to_vec(), "magic at byte 0"),
            ([MAGIC, &[9, 0, 0, 0]].concat(), "format version 9 at byte 6"),
            ([MAGIC, &[1, 0, 0xff, 0xff]].concat(), "exceeds the limit of 10000 bytes"),
            (npy_with_header("{'shape': (2,)}")[..14].to_vec(), "truncated header"),
            (npy_with_header("{'shape': [[[[[1]]]]]}"), "deeper than 4 at byte 23"),
            (npy_with_header("{'shape': (4294967296, 4294967296)}"), "multiply past 64 bits"),
        ];
        for (bytes, expected) in cases {
            let message = screen_header(&bytes).expect_err(expected);
            assert!(message.contains(expected), "{message:?} should contain {expected:?}");
        }
        let message = screen_header(&npy_with_header("{'shape': (2,), 'x': import_os}")).unwrap_err();
        assert_eq!(message, "header holds `import_os` at byte 31");
    }
}
