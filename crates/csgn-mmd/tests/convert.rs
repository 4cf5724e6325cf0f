//! Folder conversion into the mmd46 data set and loading it back.

use csgn_mmd::{
    DatasetIndex, EvalOptions, MMD46_N_JOINTS, Mmd46Rig, MmdError, PmdModel, VmdMotion,
    convert_motion_folder, read_npy_f32, transpose_layout,
};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("csgn-mmd-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_folder_of_motions_becomes_named_sequences_with_an_index() {
    let out = temp_dir("convert");
    let model = std::path::Path::new(DATA).join("mei.pmd");
    let mut calls = Vec::new();
    let index = convert_motion_folder(
        &model,
        DATA.as_ref(),
        &out,
        &EvalOptions::default(),
        &mut |done, total, name| calls.push((done, total, name.to_string())),
    )
    .unwrap();
    let names: Vec<&str> = index.sequences.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["mei_bye", "mei_greeting", "mei_idle_boredom"]);
    assert_eq!(index.sequences.iter().map(|s| s.n_frames).collect::<Vec<_>>(), [71, 61, 121]);
    assert_eq!(calls.len(), 4);
    assert_eq!(calls[3], (3, 3, String::new()));
    assert_eq!(index.joints.len(), 46);
    assert_eq!(index.quaternion_channels, ["x", "y", "z", "w"]);
    // The skeleton spec beside the index is the mmd46 skeleton.
    let spec = std::fs::read_to_string(out.join(csgn_mmd::SKELETON_FILE)).unwrap();
    let skeleton = csgn_graph::Skeleton::from_json_str(&spec).unwrap();
    assert_eq!(skeleton, index.skeleton().unwrap());
    assert_eq!(skeleton.edges(), csgn_mmd::mmd46_skeleton().edges());
    assert_eq!(skeleton.n_joints(), 46);

    let read = DatasetIndex::read(&out).unwrap();
    assert_eq!(
        (&read.sequences, &read.joints, &read.parents),
        (&index.sequences, &index.joints, &index.parents)
    );
    for (a, b) in read.rest_offsets.iter().zip(&index.rest_offsets) {
        assert!((0..3).all(|c| (a[c] - b[c]).abs() < 1e-12));
    }
    let rig = Mmd46Rig::new(&PmdModel::read_file(&model).unwrap()).unwrap();
    for entry in &read.sequences {
        let loaded = read.load(&out, entry).unwrap();
        let motion = VmdMotion::read_file(std::path::Path::new(DATA).join(&entry.source)).unwrap();
        let expected = rig.sample_motion(&entry.name, &motion, &EvalOptions::default()).unwrap();
        assert_eq!(loaded, expected);
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// The committed motions converted on the committed model into a fresh folder: (folder, model, index).
fn converted_fixtures(tag: &str) -> (std::path::PathBuf, std::path::PathBuf, DatasetIndex) {
    let out = temp_dir(tag);
    let model = std::path::Path::new(DATA).join("mei.pmd");
    let index =
        convert_motion_folder(&model, DATA.as_ref(), &out, &EvalOptions::default(), &mut |_, _, _| {})
            .unwrap();
    (out, model, index)
}

#[test]
fn the_index_gives_the_forward_kinematics_of_the_model_it_came_from() {
    let (out, model, index) = converted_fixtures("index-fk");
    let rig = Mmd46Rig::new(&PmdModel::read_file(&model).unwrap()).unwrap();
    let motion = index.load(&out, &index.sequences[0]).unwrap();
    let (q, centre) = (motion.quaternions.view(), motion.centre.view());
    let from_index = index.forward_kinematics(q, centre).unwrap();
    let from_rig = rig.forward_kinematics(q, centre).unwrap();
    let gap = (&from_index - &from_rig).iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(gap < 1e-4, "{gap}");
    // Strided (4, T, 46) views are accepted: the files' (4, 46, T) layout permuted back.
    let stored = transpose_layout(q);
    assert_eq!(index.forward_kinematics(stored.view().permuted_axes([0, 2, 1]), centre).unwrap(), from_index);
    let mut broken = index.clone();
    broken.rest_offsets.pop();
    let message = broken.forward_kinematics(q, centre).unwrap_err().to_string();
    assert!(message.contains("index.json") && message.contains("rest_offsets"), "{message}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_broken_motion_is_named_in_the_error() {
    let motions = temp_dir("broken-in");
    std::fs::create_dir_all(&motions).unwrap();
    let good = std::fs::read(format!("{DATA}/mei_greeting.vmd")).unwrap();
    std::fs::write(motions.join("a.vmd"), &good).unwrap();
    std::fs::write(motions.join("b.VMD"), &good[..1000]).unwrap();
    std::fs::write(motions.join("notes.txt"), b"not a motion").unwrap();
    let out = temp_dir("broken-out");
    let err = convert_motion_folder(
        &std::path::Path::new(DATA).join("mei.pmd"),
        &motions,
        &out,
        &EvalOptions::default(),
        &mut |_, _, _| {},
    )
    .unwrap_err();
    assert!(matches!(&err, MmdError::Truncated { file, .. } if file.ends_with("b.VMD")), "{err}");
    let err = DatasetIndex::read(&motions).unwrap_err();
    assert!(err.to_string().contains("index.json"));
    std::fs::remove_dir_all(&motions).unwrap();
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn motions_that_do_not_fit_the_model_are_reported() {
    let model = std::path::Path::new(DATA).join("mei.pmd");
    let rig = Mmd46Rig::new(&PmdModel::read_file(&model).unwrap()).unwrap();
    // The committed motions were made for Mei; mei_bye keys two IK tip bones that Mei lacks.
    for (path, matched) in csgn_mmd::match_motion_folder(&model, DATA.as_ref()).unwrap() {
        assert!(!matched.model_differs(), "{}: {matched:?}", path.display());
        let motion = VmdMotion::read_file(&path).unwrap();
        assert_eq!(rig.evaluator().bind(&motion).n_unmatched_keys(), matched.n_unmatched_keys());
        if path.ends_with("mei_bye.vmd") {
            assert_eq!(matched.unmatched, [("右足ＩＫ先".to_string(), 2), ("右つま先ＩＫ先".to_string(), 2)]);
            assert_eq!(matched.warnings("bye", 5).len(), 1);
        }
    }
    // A motion for another model whose keys of two bones are renamed (as a motion for a model with
    // other bone names would be): the renamed keys are counted, named in order and dropped.
    let mut motion = VmdMotion::read_file(format!("{DATA}/mei_bye.vmd")).unwrap();
    let fits = rig.evaluator().match_motion(&motion);
    motion.bone_keys.retain(|k| fits.unmatched.iter().all(|(name, _)| *name != k.name.to_text()));
    motion.model_name = csgn_mmd::MmdName::encode("Miku", csgn_mmd::VMD_MODEL_NAME_LEN).unwrap();
    let renamed = [motion.bone_keys[0].name.clone(), motion.bone_keys.last().unwrap().name.clone()];
    assert_ne!(renamed[0], renamed[1]);
    let replacements = ["NoSuchBone", "左つま先IK2"];
    let mut counts = [0usize; 2];
    for key in &mut motion.bone_keys {
        if let Some(k) = renamed.iter().position(|r| *r == key.name) {
            key.name = csgn_mmd::MmdName::encode(replacements[k], csgn_mmd::VMD_BONE_NAME_LEN).unwrap();
            counts[k] += 1;
        }
    }
    let dir = temp_dir("mismatch");
    std::fs::create_dir_all(&dir).unwrap();
    motion.write_file(dir.join("other.vmd")).unwrap();
    let reports = csgn_mmd::match_motion_folder(&model, &dir).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let (path, matched) = &reports[0];
    assert!(path.ends_with("other.vmd"));
    assert_eq!(
        matched.unmatched,
        vec![("NoSuchBone".to_string(), counts[0]), ("左つま先IK2".to_string(), counts[1])]
    );
    assert_eq!(matched.n_unmatched_keys(), counts[0] + counts[1]);
    assert_eq!((matched.model.as_str(), matched.motion_model.as_str()), ("Mei", "Miku"));
    // The dropped keys are exactly those `bind` does not match.
    assert_eq!(rig.evaluator().bind(&motion).n_unmatched_keys(), matched.n_unmatched_keys());
    let warnings = matched.warnings("other.vmd", 1);
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    let n = motion.bone_keys.len();
    assert_eq!(
        warnings[0],
        format!(
            "other.vmd: {} of {n} bone keys (2 of {} bone names) match no bone of model `Mei` and are dropped: \
             `NoSuchBone` ({}) and 1 more",
            counts[0] + counts[1],
            matched.n_names,
            counts[0]
        )
    );
    assert!(warnings[1].contains("made for model `Miku`, not `Mei`"), "{}", warnings[1]);
    assert!(warnings.iter().all(|w| !w.contains('\n')));
}

/// Arrays in memory are (C, T, 46) and the files (C, 46, T), with the values csgn-mmd gave when it
/// kept (C, 46, T) in memory too: entries and the f64 sum of `mei_bye`'s positions as its files held
/// them before the change of layout.
#[test]
fn sampled_arrays_are_frames_before_joints_and_the_files_joints_before_frames() {
    let (out, model, index) = converted_fixtures("layout");
    let entry = index.sequences.iter().find(|e| e.name == "mei_bye").unwrap();
    let motion = index.load(&out, entry).unwrap();
    assert_eq!(motion.quaternions.shape(), &[4, 71, MMD46_N_JOINTS]);
    assert_eq!(motion.positions.shape(), &[3, 71, MMD46_N_JOINTS]);
    let stored = read_npy_f32(&out.join(&entry.positions), &[3, MMD46_N_JOINTS, 71]).unwrap();
    let stored = stored.into_dimensionality::<ndarray::Ix3>().unwrap();
    assert_eq!(transpose_layout(stored.view()), motion.positions);
    assert_eq!(motion.positions[[0, 30, 7]], 0.700_729_2);
    assert_eq!(motion.positions[[1, 70, 45]], 10.740_466);
    assert_eq!(motion.positions[[2, 0, 10]], 0.767_370_34);
    assert_eq!(motion.quaternions[[3, 30, 7]], 0.998_816_85);
    let sum: f64 = motion.positions.iter().map(|&p| p as f64).sum();
    assert!((sum - 44_222.443_093_350_26).abs() < 1e-8, "{sum}");
    // The rig samples the same arrays as the folder holds.
    let rig = Mmd46Rig::new(&PmdModel::read_file(&model).unwrap()).unwrap();
    let motion_file = VmdMotion::read_file(std::path::Path::new(DATA).join("mei_bye.vmd")).unwrap();
    let sampled = rig.sample_motion("mei_bye", &motion_file, &EvalOptions::default()).unwrap();
    assert_eq!(sampled, motion);
    std::fs::remove_dir_all(&out).unwrap();
}
