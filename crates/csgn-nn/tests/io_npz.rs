//! `.npz` interop: reading a NumPy-made archive, round-tripping ours, and clear errors.

use std::path::PathBuf;

use csgn_nn::io::{NpzArray, NpzBundle, NpzError};
use ndarray::{ArrayD, IxDyn, array};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/npz").join(name)
}

fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("csgn-nn-io-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn reads_the_numpy_made_archive() {
    let mut bundle = NpzBundle::load(fixture("numpy_made.npz")).unwrap();
    assert_eq!(bundle.len(), 5);
    let w = bundle.take::<f32>("block0.conv.weight", &[2, 3, 4]).unwrap();
    let expected_w =
        ArrayD::from_shape_fn(IxDyn(&[2, 3, 4]), |i| (i[0] * 12 + i[1] * 4 + i[2]) as f32 * 0.5 - 3.0);
    assert_eq!(w, expected_w);
    let b = bundle.take::<f64>("bias", &[5]).unwrap();
    let expected_b: Vec<f64> = (0..5).map(|i| -1.0 + 0.5 * i as f64).collect();
    assert_eq!(b.as_slice().unwrap(), expected_b.as_slice());
    let step = bundle.take::<i64>("step", &[3]).unwrap();
    assert_eq!(step.as_slice().unwrap(), &[3, -4, 5_000_000_000]);
    let f_order = bundle.take::<f64>("f_order", &[2, 3]).unwrap();
    assert_eq!(f_order, array![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]].into_dyn());
    let scalar = bundle.take::<f64>("scalar", &[]).unwrap();
    assert_eq!(scalar.first().copied(), Some(2.5));
    bundle.finish().unwrap();
}

#[test]
fn reads_a_compressed_numpy_archive() {
    let mut bundle = NpzBundle::load(fixture("numpy_made_compressed.npz")).unwrap();
    let w = bundle.take::<f32>("w", &[2, 3, 4]).unwrap();
    assert_eq!(w[[1, 2, 3]], 23.0 * 0.5 - 3.0);
    bundle.finish().unwrap();
}

#[test]
fn round_trips_all_element_types_and_overwrites_atomically() {
    let dir = scratch_dir("roundtrip");
    let path = dir.join("ckpt.npz");
    let mut bundle = NpzBundle::new();
    let w = ArrayD::from_shape_fn(IxDyn(&[3, 2, 5]), |i| (i[0] as f32 - i[1] as f32) * 0.25 + i[2] as f32);
    let permuted = w.clone().permuted_axes(IxDyn(&[2, 0, 1]));
    bundle.insert("layer.weight", w.clone()).unwrap();
    bundle.insert("layer.weight_t", permuted.clone()).unwrap();
    bundle.insert("adam.m", array![1.0e-300f64, -0.0, f64::MAX].into_dyn()).unwrap();
    bundle.insert("adam.step", array![i64::MIN, 0, i64::MAX].into_dyn()).unwrap();
    bundle.save(&path).unwrap();
    // Overwriting keeps the file valid and leaves no temporary file behind.
    bundle.save(&path).unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
    let mut back = NpzBundle::load(&path).unwrap();
    assert_eq!(back.take::<f32>("layer.weight", &[3, 2, 5]).unwrap(), w);
    assert_eq!(back.take::<f32>("layer.weight_t", &[5, 3, 2]).unwrap(), permuted);
    assert_eq!(back.take::<f64>("adam.m", &[3]).unwrap().as_slice().unwrap(), &[1.0e-300, -0.0, f64::MAX]);
    assert_eq!(back.take::<i64>("adam.step", &[3]).unwrap().as_slice().unwrap(), &[i64::MIN, 0, i64::MAX]);
    back.finish().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn errors_name_the_array_and_the_file() {
    let path = fixture("numpy_made.npz");
    let mut bundle = NpzBundle::load(&path).unwrap();
    let err = bundle.take::<f32>("bias", &[5]).unwrap_err();
    assert!(
        matches!(err, NpzError::WrongDType { ref array, expected: "float32", .. } if array == "bias"),
        "{err}"
    );
    let err = bundle.take::<f32>("block0.conv.weight", &[2, 3, 5]).unwrap_err();
    let message = err.to_string();
    assert!(message.contains("block0.conv.weight") && message.contains("numpy_made.npz"), "{message}");
    assert!(message.contains("[2, 3, 4]") && message.contains("[2, 3, 5]"), "{message}");
    let err = bundle.take::<f32>("nope", &[1]).unwrap_err();
    assert_eq!(err, NpzError::Missing { path: path.clone(), array: "nope".into() });
    let err = bundle.finish().unwrap_err();
    match err {
        NpzError::Extra { arrays, .. } => assert_eq!(arrays, vec!["f_order", "scalar", "step"]),
        other => panic!("expected Extra, got {other}"),
    }
}

#[test]
fn rejects_duplicates_non_finite_values_and_non_archives() {
    let mut bundle = NpzBundle::new();
    bundle.insert("a", NpzArray::F64(array![1.0, f64::NAN].into_dyn())).unwrap();
    assert_eq!(
        bundle.insert("a", array![1.0f64].into_dyn()).unwrap_err(),
        NpzError::Duplicate { array: "a".into() }
    );
    let dir = scratch_dir("errors");
    let path = dir.join("nan.npz");
    bundle.save(&path).unwrap();
    let mut back = NpzBundle::load(&path).unwrap();
    assert!(matches!(back.take_finite::<f64>("a", &[2]), Err(NpzError::NonFinite { index: 1, .. })));
    let not_zip = dir.join("not.npz");
    std::fs::write(&not_zip, b"definitely not a zip archive").unwrap();
    assert!(matches!(NpzBundle::load(&not_zip), Err(NpzError::Format { .. })));
    assert!(matches!(NpzBundle::load(dir.join("absent.npz")), Err(NpzError::Io { op: "open", .. })));
    // Saving into a missing folder names the target; a failed save leaves no temporary file.
    let lost = dir.join("no-such-folder").join("x.npz");
    let err = bundle.save(&lost).unwrap_err();
    assert!(matches!(&err, NpzError::Io { path, op: "create", .. } if *path == lost), "{err}");
    std::fs::create_dir_all(dir.join("taken.npz").join("inside")).unwrap();
    assert!(matches!(bundle.save(dir.join("taken.npz")), Err(NpzError::Io { op: "rename into place", .. })));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["nan.npz", "not.npz", "taken.npz"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn texts_round_trip_as_byte_arrays_and_bad_ones_name_the_array() {
    let dir = scratch_dir("text");
    let path = dir.join("text.npz");
    let mut bundle = NpzBundle::new();
    let text = "{\"name\": \"tiny\", \"note\": \"größer\"}";
    bundle.insert_text("config.json", text).unwrap();
    bundle.insert("weights", NpzArray::F32(ArrayD::zeros(IxDyn(&[2])))).unwrap();
    bundle.insert("bytes", NpzArray::I64(ArrayD::from_elem(IxDyn(&[2]), 300))).unwrap();
    bundle.save(&path).unwrap();
    let mut loaded = NpzBundle::load(&path).unwrap();
    assert_eq!(loaded.take::<i64>("config.json", &[text.len()]).unwrap()[[0]], i64::from(b'{'));
    let mut loaded = NpzBundle::load(&path).unwrap();
    assert_eq!(loaded.take_text("config.json").unwrap(), text);
    let err = loaded.take_text("weights").unwrap_err().to_string();
    assert!(err.contains("text.npz") && err.contains("weights") && err.contains("float32"), "{err}");
    let err = loaded.take_text("bytes").unwrap_err().to_string();
    assert!(err.contains("bytes") && err.contains("0..=255"), "{err}");
    assert!(matches!(loaded.take_text("absent"), Err(NpzError::Missing { .. })));
    std::fs::remove_dir_all(&dir).unwrap();
}
