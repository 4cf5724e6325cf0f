//! Regressions of issue 20's bad-input campaign: each input that panicked, aborted, hung or took
//! seconds now fails (or succeeds) quickly with a one-line message naming the file and the place.
//! The small reproducers are committed under tests/data/hardening; the large ones are built here.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use csgn_data::DataError;
use csgn_data::bvh::Bvh;
use csgn_data::npy::{self, MmapNpy};
use csgn_data::ntu::NtuSkeleton;

fn hardening(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hardening").join(name)
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// A one-line message that names `file` and quotes no token over 80 characters (plus the note of
/// its length).
fn assert_clean_message(message: &str, file: &str) {
    assert!(!message.contains('\n'), "one line: {message}");
    assert!(message.contains(file), "names {file}: {message}");
    for quoted in message.split('`').skip(1).step_by(2) {
        assert!(
            quoted.chars().count() <= 80 + 20,
            "a quoted token of {} characters: {message}",
            quoted.len()
        );
    }
}

fn npy_error(name: &str) -> String {
    let path = hardening(name);
    let read = npy::read_npy(&path).expect_err(name);
    let mapped = MmapNpy::open(&path).expect_err(name);
    assert!(matches!(read, DataError::Format { .. }), "{name}: {read:?}");
    let (read, mapped) = (read.to_string(), mapped.to_string());
    assert_clean_message(&read, name);
    assert_clean_message(&mapped, name);
    read
}

#[test]
fn npy_headers_that_panicked_are_errors() {
    // `'shape': )` sliced out of range in the hand-written parser.
    let message = npy_error("npy_shape_no_open_paren.npy");
    assert!(message.contains("header"), "{message}");
    // A product that overflows usize passed the size check, then indexed out of range.
    let message = npy_error("npy_shape_product_overflow.npy");
    assert!(message.contains("shape"), "{message}");
    // `(3, 4611686018427387904, 25)`: capacity overflow.
    let message = npy_error("npy_shape_capacity_overflow.npy");
    assert!(message.contains("shape"), "{message}");
    // The 5-D array that reached the panic of `csgn data inspect`: its row length wrapped to 0.
    let message = npy_error("npy_5d_overflow.npy");
    assert!(message.contains("shape"), "{message}");
    // No rows, but rows of 2^65 values: `row_len` would overflow.
    let message = npy_error("npy_5d_zero_rows_huge_row.npy");
    assert!(message.contains("64 bits"), "{message}");
}

#[test]
fn npy_headers_are_bounded_before_npyz_sees_them() {
    // A version-2 header declaring 4 GB in a 28-byte file: refused without allocating it.
    let message = npy_error("npy_header_len_4g.npy");
    assert!(message.contains("header length 4294967295"), "{message}");
    // 2,000 nested brackets would overflow the stack of npyz's recursive parser.
    let message = npy_error("npy_nested_brackets.npy");
    assert!(message.contains("nests brackets deeper"), "{message}");
    // 15 nested `{` (found by `cargo xtask fuzz`, input 975,175 of seed 1): npyz's backtracking
    // parser ran for minutes.
    let start = Instant::now();
    let message = npy_error("npy_nested_braces_hang.npy");
    assert!(
        message.contains("nests brackets deeper") && start.elapsed() < Duration::from_secs(1),
        "{message}"
    );
    // More dimensions than NumPy 1 supports.
    let message = npy_error("npy_rank_40.npy");
    assert!(message.contains("40 dimensions"), "{message}");
}

#[test]
fn npy_files_that_are_fine_still_read_and_map() {
    let dir = std::env::temp_dir().join(format!("csgn-data-hardening-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("five.npy");
    let values: Vec<f32> = (0..2 * 3 * 4 * 5 * 2).map(|v| v as f32).collect();
    npy::write_npy(&path, &[2, 3, 4, 5, 2], &values).unwrap();
    let (shape, read) = npy::read_npy(&path).unwrap();
    assert_eq!((shape, read), (vec![2, 3, 4, 5, 2], values.clone()));
    let mapped = MmapNpy::open(&path).unwrap();
    assert_eq!((mapped.n_rows(), mapped.row_len()), (2, 120));
    assert_eq!(mapped.read_row(1).unwrap(), values[120..].to_vec());
    // Zero-length arrays with modest rows are fine.
    let empty = dir.join("empty.npy");
    npy::write_npy(&empty, &[0, 3, 300, 25], &[]).unwrap();
    assert_eq!(MmapNpy::open(&empty).unwrap().row_len(), 3 * 300 * 25);
    let _ = std::fs::remove_dir_all(&dir);
}

fn bvh_error(bytes: &[u8], name: &str) -> (usize, String, String) {
    let start = Instant::now();
    let result = Bvh::parse_bytes(bytes, Path::new(name));
    assert!(start.elapsed() < Duration::from_secs(2), "{name}: {:?}", start.elapsed());
    match result {
        Err(error @ DataError::Parse { .. }) => {
            let message = error.to_string();
            assert_clean_message(&message, name);
            let DataError::Parse { line, field, message, .. } = error else { unreachable!() };
            (line, field, message)
        }
        other => panic!("{name}: {other:?}"),
    }
}

#[test]
fn bvh_frame_counts_are_checked_against_the_bytes_left() {
    // `Frames: 100000000` allocated 77 GB and aborted; `Frames: 9223372036854775807` panicked.
    for name in ["bvh_frames_100000000.bvh", "bvh_frames_i64_max.bvh"] {
        let bytes = std::fs::read(hardening(name)).unwrap();
        let (line, field, message) = bvh_error(&bytes, name);
        assert_eq!((line, field.as_str()), (186, "Frames"), "{message}");
        assert!(message.contains("bytes follow `Frame Time`"), "{message}");
        // Through the file reader too.
        assert!(Bvh::read(hardening(name)).unwrap_err().to_string().contains(name));
    }
    // The exact count still reads.
    let bytes = std::fs::read(hardening("bvh_frames_100000000.bvh")).unwrap();
    let text = String::from_utf8(bytes).unwrap().replace("Frames: 100000000", "Frames: 3");
    assert_eq!(Bvh::parse(&text, Path::new("three.bvh")).unwrap().n_frames(), 3);
    // A last value without a line end is still a whole frame.
    let tight =
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 2\nFrame Time: 1\n1\n2";
    assert_eq!(Bvh::parse(tight, Path::new("tight.bvh")).unwrap().n_frames(), 2);
}

#[test]
fn bvh_channel_less_joints_cannot_multiply_into_huge_position_arrays() {
    let mut text = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n");
    for k in 0..2000 {
        text.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    text.push_str("}\nMOTION\nFrames: 40000\nFrame Time: 1\n");
    text.push_str(&"0\n".repeat(40_000));
    let (line, field, message) = bvh_error(text.as_bytes(), "wide.bvh");
    assert_eq!(field, "Frames");
    assert!(line > 8000 && message.contains("positions"), "{line}: {message}");
}

#[test]
fn bvh_nesting_is_capped() {
    // 20,000 nested JOINTs overflowed the stack.
    let mut text = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n");
    for k in 0..20_000 {
        text.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\n"));
    }
    let (line, field, message) = bvh_error(text.as_bytes(), "deep.bvh");
    assert_eq!(field, "JOINT");
    // Joint 256 (the root is level 1) starts on line 5 + 3 * 255.
    assert_eq!(line, 5 + 3 * 255, "{message}");
    assert!(message.contains("deeper than 256"), "{message}");
}

#[test]
fn bvh_many_siblings_are_linear() {
    // 100,000 sibling joints took 70 s in the quadratic duplicate-name check.
    let mut text = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n");
    for k in 0..100_000 {
        text.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    text.push_str("JOINT j77\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 1\n0\n");
    let (line, field, message) = bvh_error(text.as_bytes(), "wide.bvh");
    assert_eq!((line, field.as_str()), (5 + 4 * 100_000 + 1, "joint name"), "{message}");
    assert!(message.contains("`j77` appears twice"), "{message}");
}

#[test]
fn bvh_non_utf8_bytes_name_their_line() {
    let name = "bvh_non_utf8.bvh";
    let bytes = std::fs::read(hardening(name)).unwrap();
    let (line, field, message) = bvh_error(&bytes, name);
    assert_eq!((line, field.as_str()), (189, "text"), "{message}");
    assert!(message.contains("0xff") && message.contains("not UTF-8"), "{message}");
    // Through the file reader: the message names the file and the line.
    let message = Bvh::read(hardening(name)).unwrap_err().to_string();
    assert!(message.contains(&format!("{name}:189:")), "{message}");
}

#[test]
fn bvh_messages_quote_at_most_80_characters_of_a_token() {
    let token = "x".repeat(1 << 20);
    let text = format!("HIERARCHY\nROOT r\n{{\nOFFSET {token} 0 0\n}}\n");
    let (line, _, message) = bvh_error(text.as_bytes(), "token.bvh");
    assert_eq!(line, 4);
    assert!(message.len() < 200 && message.contains("(1048576 bytes)"), "{message}");
    let name = format!("HIERARCHY\nROOT {token}\n{{\nOFFSET 0 0 0\n}}\nROOT b\n");
    let (_, _, message) = bvh_error(name.as_bytes(), "name.bvh");
    assert!(message.len() < 200, "{}", message.len());
}

/// An NTU file whose every frame holds one body with a fresh id.
fn fresh_ids_file(frames: usize) -> String {
    let joint = "0.1 0.2 3.0 250 200 1000 500 1 0 0 0 2\r\n";
    let mut text = format!("{frames}\r\n");
    for t in 0..frames {
        text.push_str(&format!(
            "1\r\n{} 0 0 0 0 0 0 0.1 0.1 2\r\n25\r\n",
            72_057_594_037_930_000u64 + t as u64
        ));
        text.push_str(&joint.repeat(25));
    }
    text
}

#[test]
fn ntu_tracks_grow_with_the_bodies_not_frames_times_ids() {
    // Memory grew as frames x distinct body ids (an 8 MB file reached 1.7 GB): 3,000 frames with
    // 3,000 ids were 3,000 dense (3, 3000, 25) arrays, 2.9 GB. Each track now holds its own frames.
    let frames = 3000;
    let skeleton = NtuSkeleton::parse(&fresh_ids_file(frames), Path::new("ids.skeleton")).unwrap();
    let tracks = skeleton.body_tracks();
    assert_eq!(tracks.len(), frames);
    assert!(
        tracks.iter().all(|t| t.n_present() == 1 && t.data.shape() == [3, 1, 25] && t.n_frames == frames)
    );
    let stored: usize = tracks.iter().map(|t| t.data.len()).sum();
    assert_eq!(stored, 3 * 25 * frames);
    // The main body is still dense over the file's frames.
    let main = skeleton.main_body().unwrap();
    assert_eq!(main.data.shape(), &[3, frames, 25]);
    assert_eq!(main.present.iter().filter(|&&p| p).count(), 1);
}

#[test]
fn ntu_huge_counts_fail_at_the_end_of_the_file_without_reserving_them() {
    for count in ["9223372036854775807", "100000000"] {
        let text = format!("{count}\r\n0\r\n0\r\n");
        let start = Instant::now();
        let error = NtuSkeleton::parse(&text, Path::new("count.skeleton")).unwrap_err().to_string();
        assert!(start.elapsed() < Duration::from_secs(1));
        assert!(error.starts_with("count.skeleton:4:") && error.contains("truncated"), "{error}");
        let text = format!("1\r\n{count}\r\n");
        let error = NtuSkeleton::parse(&text, Path::new("bodies.skeleton")).unwrap_err().to_string();
        assert!(error.starts_with("bodies.skeleton:3:") && error.contains("truncated"), "{error}");
    }
    // A non-UTF-8 byte is reported on its line.
    let mut bytes = std::fs::read(data("ntu-bad/good.skeleton")).unwrap();
    let at = bytes.iter().position(|&b| b == b'.').unwrap();
    bytes[at] = 0xff;
    let error = NtuSkeleton::parse_bytes(&bytes, Path::new("bad.skeleton")).unwrap_err().to_string();
    assert!(error.starts_with("bad.skeleton:") && !error.contains('\n'), "{error}");
    let long = format!("1\r\n{}\r\n", "7".repeat(100_000));
    let error = NtuSkeleton::parse(&long, Path::new("long.skeleton")).unwrap_err().to_string();
    assert!(error.len() < 300, "{}", error.len());
}
