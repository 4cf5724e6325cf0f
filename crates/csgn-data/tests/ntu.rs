//! NTU RGB+D: the `.skeleton` parser on layout-faithful synthetic files (tests/data/ntu, written by
//! tests/fixtures/make_ntu_fixtures.py), malformed input, names and splits, the directory import
//! against ST-GCN's own conversion, and the `.npy`/`.pkl` readers.

use std::path::{Path, PathBuf};

use csgn_data::DataError;
use csgn_data::npy::{self, MmapNpy};
use csgn_data::ntu::{self, Benchmark, BodyOrder, NtuName, NtuSkeleton, Part};
use csgn_data::stgcn::{self, ImportConfig, LabelFile, StgcnDataset};
use ndarray::s;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(rel)
}

fn reference(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/stgcn_reference").join(rel)
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("csgn-data-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn parses_every_field_of_a_crlf_file() {
    let path = data("ntu/S001C001P001R001A001.skeleton");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\r\n"));
    let skeleton = NtuSkeleton::read(&path).unwrap();
    assert_eq!(skeleton.n_frames(), 40);
    assert_eq!(skeleton.max_bodies(), 1);
    let body = &skeleton.frames[0].bodies[0];
    assert_eq!(body.body_id, 72057594037931101);
    assert_eq!((body.clipped_edges, body.hand_left_confidence, body.tracking_state), (0, 1, 2));
    assert_eq!(body.joints.len(), 25);
    // The first joint line of the file, field by field.
    let first_joint: Vec<f64> =
        text.lines().nth(4).unwrap().split_whitespace().map(|t| t.parse().unwrap()).collect();
    let j = body.joints[0];
    let parsed = [
        j.position[0],
        j.position[1],
        j.position[2],
        j.depth[0],
        j.depth[1],
        j.color[0],
        j.color[1],
        j.orientation[0],
        j.orientation[1],
        j.orientation[2],
        j.orientation[3],
    ];
    for (a, b) in parsed.iter().zip(&first_joint) {
        assert!((*a as f64 - b).abs() < 1e-4 * b.abs().max(1.0));
    }
    assert_eq!(j.tracking_state as f64, first_joint[11]);
    assert!(
        skeleton.frames.iter().flat_map(|f| &f.bodies).flat_map(|b| &b.joints).any(|j| j.tracking_state == 1)
    );
}

#[test]
fn zero_two_and_three_bodies_and_main_body_selection() {
    let two = NtuSkeleton::read(data("ntu/S001C002P002R001A023.skeleton")).unwrap();
    assert_eq!(two.n_frames(), 30);
    assert!(two.frames[..5].iter().all(|f| f.bodies.is_empty()));
    assert_eq!(two.frames[5].bodies.len(), 2);
    let tracks = two.body_tracks();
    assert_eq!(tracks.len(), 2);
    assert_eq!(tracks[0].n_present(), 25);
    // The static body is listed first; the waving one is the main body.
    let main = two.main_body().unwrap();
    assert_eq!(main.body_id, 72057594037931202);
    let file_order = two.to_array(30, 2, BodyOrder::FileOrder);
    let motion = two.to_array(30, 2, BodyOrder::Motion);
    assert_eq!(file_order[[0, 10, 0, 0]], two.frames[10].bodies[0].joints[0].position[0]);
    assert_eq!(motion[[0, 10, 0, 0]], two.frames[10].bodies[1].joints[0].position[0]);
    assert_eq!(motion[[0, 2, 0, 0]], 0.0);

    let three = NtuSkeleton::read(data("ntu/S002C003P003R002A060.skeleton")).unwrap();
    assert_eq!(three.max_bodies(), 3);
    assert_eq!(three.frames[11].bodies.len(), 3);
    let array = three.to_array(48, 2, BodyOrder::FileOrder);
    assert_eq!(array.shape(), &[3, 48, 25, 2]);
    assert_eq!(three.main_body().unwrap().body_id, 72057594037931301);

    let empty = NtuSkeleton::read(data("ntu/S001C002P005R002A008.skeleton")).unwrap();
    assert_eq!(empty.n_frames(), 20);
    assert!(empty.main_body().is_none());
}

fn parse_error(name: &str) -> (usize, String, String) {
    match NtuSkeleton::read(data(&format!("ntu-bad/{name}"))) {
        Err(DataError::Parse { path, line, field, message }) => {
            assert!(path.ends_with(name));
            (line, field, message)
        }
        other => panic!("{name}: {other:?}"),
    }
}

#[test]
fn malformed_files_name_the_line_and_field() {
    assert_eq!(NtuSkeleton::read(data("ntu-bad/good.skeleton")).unwrap().n_frames(), 3);
    let (line, field, message) = parse_error("truncated.skeleton");
    assert_eq!(line, 71);
    assert!(field.contains("frame 2") && message.contains("truncated"), "{field}: {message}");
    let (line, field, message) = parse_error("wrong_joint_count.skeleton");
    assert_eq!(line, 32);
    assert!(field.contains("joint count") && message.contains("found 24"), "{field}: {message}");
    let (line, field, message) = parse_error("non_numeric.skeleton");
    assert_eq!(line, 8);
    assert!(field.contains("frame 0 body 0 joint 3: y") && message.contains("abc"), "{field}: {message}");
    let (line, field, message) = parse_error("negative_count.skeleton");
    assert_eq!(line, 58);
    assert!(field.contains("frame 2: body count") && message.contains("negative"), "{field}: {message}");
    let err = NtuSkeleton::parse("2\n0\n", Path::new("short.skeleton")).unwrap_err().to_string();
    assert!(err.starts_with("short.skeleton:3:"), "{err}");
    assert!(NtuSkeleton::parse("1\n0\n7\n", Path::new("extra.skeleton")).is_err());
    assert!(NtuSkeleton::read(data("ntu-bad/no-such-file.skeleton")).is_err());
}

#[test]
fn names_labels_and_splits() {
    let name = NtuName::parse("some/dir/S017C003P008R002A060.skeleton").unwrap();
    assert_eq!((name.setup, name.camera, name.performer, name.replication, name.action), (17, 3, 8, 2, 60));
    assert_eq!(name.label(), 59);
    assert_eq!(name.to_string(), "S017C003P008R002A060");
    assert_eq!(name.part(Benchmark::CrossSubject), Part::Train);
    assert_eq!(name.part(Benchmark::CrossView), Part::Train);
    let other = NtuName::parse("S001C001P003R001A001").unwrap();
    assert_eq!(other.part(Benchmark::CrossSubject), Part::Val);
    assert_eq!(other.part(Benchmark::CrossView), Part::Val);
    for bad in ["S001C001P003R001", "X001C001P003R001A001", "S001C001P0x3R001A001"] {
        assert!(matches!(NtuName::parse(bad), Err(DataError::Name { .. })), "{bad}");
    }
    assert_eq!(ntu::missing_skeletons().len(), 302);
    assert!(ntu::missing_skeletons().contains("S001C002P005R002A008"));
    let files = ntu::list_skeleton_files(&data("ntu"), true).unwrap();
    assert_eq!(files.len(), 3);
    assert_eq!(ntu::list_skeleton_files(&data("ntu"), false).unwrap().len(), 4);
}

fn assert_npy_close(ours: &Path, theirs: &Path) {
    let (shape_a, a) = npy::read_npy(ours).unwrap();
    let (shape_b, b) = npy::read_npy(theirs).unwrap();
    assert_eq!(shape_a, shape_b, "{}", ours.display());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-6, "{}: {x} vs {y}", ours.display());
    }
}

#[test]
fn directory_import_reproduces_stgcn_gendata_in_file_order() {
    let out = temp_dir("import-file-order");
    let config = ImportConfig {
        max_frames: 48,
        body_order: BodyOrder::FileOrder,
        chunk: 2,
        ..ImportConfig::default()
    };
    let mut calls = Vec::new();
    let summary =
        stgcn::import_ntu(&data("ntu"), &out, &config, &mut |done, total| calls.push((done, total))).unwrap();
    assert_eq!(summary.n_samples, 3);
    assert_eq!(summary.truncated, 1);
    assert_eq!(calls.last(), Some(&(3, 3)));
    for benchmark in ["xsub", "xview"] {
        for part in ["train", "val"] {
            let dir = out.join(benchmark);
            assert_npy_close(
                &dir.join(format!("{part}_data.npy")),
                &reference(&format!("{benchmark}_{part}_data.npy")),
            );
            let ours = npy::read_stgcn_labels(dir.join(format!("{part}_label.pkl"))).unwrap();
            let theirs = npy::read_stgcn_labels(reference(&format!("{benchmark}_{part}_label.pkl"))).unwrap();
            assert_eq!(ours, theirs);
            // ST-GCN's pickle holds the file names, suffix included; the JSON the sample names.
            assert!(ours.0.iter().all(|n| n.ends_with(".skeleton")), "{:?}", ours.0);
            let labels = LabelFile::read(dir.join(format!("{part}_label.json"))).unwrap();
            let with_suffix: Vec<String> = labels.names.iter().map(|n| format!("{n}.skeleton")).collect();
            assert_eq!(with_suffix, ours.0);
            assert_eq!(labels.max_frames, 48);
            assert_eq!(labels.body_order, "file");
        }
    }
    let labels = LabelFile::read(out.join("xsub/train_label.json")).unwrap();
    assert_eq!(labels.names, ["S001C001P001R001A001", "S001C002P002R001A023"]);
    assert_eq!(labels.labels, [0, 22]);
    assert_eq!(labels.frames, [40, 30]);
    assert_eq!(labels.bodies, [1, 2]);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn motion_order_import_puts_the_main_actor_in_slot_zero_and_reads_back_memory_mapped() {
    let out = temp_dir("import-motion");
    let config = ImportConfig {
        benchmarks: vec![Benchmark::CrossSubject],
        max_frames: 48,
        body_order: BodyOrder::Motion,
        ..ImportConfig::default()
    };
    stgcn::import_ntu(&data("ntu"), &out, &config, &mut |_, _| {}).unwrap();
    assert!(!out.join("xview").exists());
    let dataset = StgcnDataset::open_part(out.join("xsub"), Part::Train).unwrap();
    assert_eq!(dataset.len(), 2);
    assert_eq!((dataset.n_frames(), dataset.n_joints(), dataset.n_bodies()), (48, 25, 2));
    assert_eq!(dataset.labels(), &[0, 22]);
    let two = NtuSkeleton::read(data("ntu/S001C002P002R001A023.skeleton")).unwrap();
    let sample = dataset.sample(1).unwrap();
    assert_eq!(sample[[1, 12, 9, 0]], two.frames[12].bodies[1].joints[9].position[1]);
    // The main body without ST-GCN's zero padding: 30 frames.
    let body = dataset.body(1, 0).unwrap();
    assert_eq!(body.shape(), &[3, 30, 25]);
    assert!(body.slice(s![.., ..5, ..]).iter().all(|&v| v == 0.0));
    assert!(dataset.body(1, 2).is_err());
    assert!(dataset.sample(2).is_err());
    // The whole array at once: the same bodies.
    let (shape, values) = npy::read_npy(out.join("xsub/train_data.npy")).unwrap();
    let all = ndarray::Array5::from_shape_vec(<[usize; 5]>::try_from(shape).unwrap(), values).unwrap();
    let bodies = stgcn::bodies_of(all.view(), 0).unwrap();
    assert_eq!(bodies.len(), 2);
    assert_eq!(bodies[1], body);
    assert_eq!(bodies[0], dataset.body(0, 0).unwrap());
    assert!(stgcn::bodies_of(all.view(), 2).is_err());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn readers_accept_numpy_float64_and_python2_pickles_and_reject_garbage() {
    let (shape, values) = npy::read_npy(reference("float64.npy")).unwrap();
    assert_eq!(shape, [2, 3, 4]);
    assert_eq!(values[9], 9.0 / 8.0);
    let mapped = MmapNpy::open(reference("xsub_val_data.npy")).unwrap();
    assert_eq!(mapped.shape(), &[1, 3, 48, 25, 2]);
    let (names, labels) = npy::read_stgcn_labels(reference("protocol2_label.pkl")).unwrap();
    assert_eq!(names, ["S001C001P001R001A001", "S001C002P002R001A023"]);
    assert_eq!(labels, [0, 22]);
    // Label files written before the suffix was kept (no `.skeleton`) still split by sample name.
    let old_dir = temp_dir("old-labels");
    std::fs::create_dir_all(&old_dir).unwrap();
    std::fs::copy(reference("xsub_train_data.npy"), old_dir.join("train_data.npy")).unwrap();
    std::fs::copy(reference("protocol2_label.pkl"), old_dir.join("train_label.pkl")).unwrap();
    let old = StgcnDataset::open_part(&old_dir, Part::Train).unwrap();
    let new =
        StgcnDataset::open(reference("xsub_train_data.npy"), reference("xsub_train_label.pkl")).unwrap();
    assert_eq!(old.names(), ["S001C001P001R001A001", "S001C002P002R001A023"]);
    assert_eq!(old.names(), new.names());
    let (file_names, _) = npy::read_stgcn_labels(reference("xsub_train_label.pkl")).unwrap();
    for (a, b) in old.names().iter().zip(&file_names) {
        assert_eq!(format!("{a}.skeleton"), *b);
        for rule in
            [csgn_data::loader::SplitRule::NtuCrossSubject, csgn_data::loader::SplitRule::NtuCrossView]
        {
            assert_eq!(rule.role_of(0, a).unwrap(), rule.role_of(0, b).unwrap());
        }
        assert_eq!(NtuName::parse(a).unwrap(), NtuName::parse(b).unwrap());
    }
    std::fs::remove_dir_all(&old_dir).unwrap();

    let dir = temp_dir("garbage");
    let junk = dir.join("junk.npy");
    std::fs::write(&junk, b"not an npy file at all").unwrap();
    assert!(matches!(npy::read_npy(&junk), Err(DataError::Format { .. })));
    assert!(npy::read_stgcn_labels(&junk).is_err());
    // A truncated array: the header promises more than the file holds.
    let short = dir.join("short.npy");
    let mut bytes = npy::header_bytes(&[4, 3]);
    bytes.extend_from_slice(&[0u8; 20]);
    std::fs::write(&short, bytes).unwrap();
    assert!(npy::read_npy(&short).unwrap_err().to_string().contains("truncated"));
    assert!(MmapNpy::open(&short).is_err());
    // Written arrays and pickles read back.
    let path = dir.join("a.npy");
    npy::write_npy(&path, &[2, 5], &(0..10).map(|v| v as f32).collect::<Vec<_>>()).unwrap();
    let mapped = MmapNpy::open(&path).unwrap();
    assert_eq!(mapped.read_row(1).unwrap(), [5.0, 6.0, 7.0, 8.0, 9.0]);
    assert!(npy::write_npy(dir.join("b.npy"), &[2, 5], &[1.0]).is_err());
    // The writer is atomic: a short write leaves neither the file nor a temporary, and a failed
    // rewrite keeps the old content.
    assert!(!dir.join("b.npy").exists());
    assert!(npy::write_npy(&path, &[2, 5], &[1.0; 11]).is_err());
    assert_eq!(MmapNpy::open(&path).unwrap().read_row(1).unwrap(), [5.0, 6.0, 7.0, 8.0, 9.0]);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp.")), "{names:?}");
    let pkl = dir.join("l.pkl");
    npy::write_stgcn_labels(&pkl, &["a".to_string(), "b".to_string()], &[3, 4]).unwrap();
    assert_eq!(npy::read_stgcn_labels(&pkl).unwrap(), (vec!["a".to_string(), "b".to_string()], vec![3, 4]));
    std::fs::remove_dir_all(&dir).unwrap();
}
