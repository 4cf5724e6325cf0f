//! `--dataset mmd:DIR` on a converted MikuMikuDance folder: the paper's MikuDance protocol (section 6.1,
//! each piece cut in halves, the first for the generators, the second for the classifier, which tells
//! the pieces apart). The folder is written here: the header (model, joints, rest offsets) of csgn-mmd's
//! committed fixture model converted by `convert_motion_folder`, and generated quaternion pieces, each a
//! different swing of every joint, so that every piece is long enough to split.

use std::path::{Path, PathBuf};

use anyhow::Result;
use csgn_mmd::{
    DatasetIndex, EvalOptions, INDEX_FILE, MMD46_N_JOINTS, SKELETON_FILE, SequenceEntry,
    convert_motion_folder, transpose_layout, write_npy_f32,
};
use csgn_train::data::DataSource;
use ndarray::{Array2, Array3, s};
use xtask::dataset::{EvalSpace, MMD_METRES_PER_UNIT, prepare};
use xtask::options::{DatasetArg, ReproduceOptions, Scale, TableId};
use xtask::plan::ScaleSettings;

/// Long pieces and their length: halves of 160 frames give the quick scale's 16 generator clips of 32
/// frames and two 64-frame classifier clips per piece.
const N_PIECES: usize = 4;
const PIECE_FRAMES: usize = 320;
/// A piece too short to split (fewer than 64 frames), left out.
const SHORT_FRAMES: usize = 50;

/// csgn-mmd's committed fixtures (licences beside them).
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../crates/csgn-mmd/tests/data");

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xtask-mmd-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Piece `piece`: every joint swings about an axis of its own by a piece-specific period, `(4, T, 46)`.
fn piece_quaternions(piece: usize, n_frames: usize) -> Array3<f32> {
    Array3::from_shape_fn((4, n_frames, MMD46_N_JOINTS), |(c, t, j)| {
        let period = 30.0 + 17.0 * piece as f64;
        let angle = 0.4 * (2.0 * std::f64::consts::PI * t as f64 / period + 0.3 * j as f64).sin();
        let axis = (piece + j) % 3;
        let (half_sin, half_cos) = (0.5 * angle).sin_cos();
        (if c == 3 {
            half_cos
        } else if c == axis {
            half_sin
        } else {
            0.0
        }) as f32
    })
}

/// Writes the folder: the fixture model's header, `N_PIECES` long pieces and one short piece.
fn write_folder(dir: &Path) -> DatasetIndex {
    let model = Path::new(FIXTURES).join("mei.pmd");
    let mut index =
        convert_motion_folder(&model, FIXTURES.as_ref(), dir, &EvalOptions::default(), &mut |_, _, _| {})
            .unwrap();
    let lengths = (0..N_PIECES).map(|_| PIECE_FRAMES).chain([SHORT_FRAMES]);
    index.sequences = lengths
        .enumerate()
        .map(|(piece, n_frames)| {
            let name = format!("piece_{piece}");
            let quaternions = piece_quaternions(piece, n_frames);
            let centre = Array2::<f32>::zeros((3, n_frames));
            let positions = index.forward_kinematics(quaternions.view(), centre.view()).unwrap();
            let entry = SequenceEntry {
                name: name.clone(),
                source: format!("{name}.vmd"),
                n_frames,
                quaternions: format!("{name}.quat.npy"),
                positions: format!("{name}.pos.npy"),
                centre: format!("{name}.centre.npy"),
            };
            // The folder's files keep joints before frames.
            let (quaternions, positions) =
                (transpose_layout(quaternions.view()), transpose_layout(positions.view()));
            write_npy_f32(&dir.join(&entry.quaternions), &[4, MMD46_N_JOINTS, n_frames], quaternions)
                .unwrap();
            write_npy_f32(&dir.join(&entry.positions), &[3, MMD46_N_JOINTS, n_frames], positions).unwrap();
            write_npy_f32(&dir.join(&entry.centre), &[3, n_frames], centre).unwrap();
            entry
        })
        .collect();
    std::fs::write(dir.join(INDEX_FILE), serde_json::to_string_pretty(&index).unwrap()).unwrap();
    assert!(dir.join(SKELETON_FILE).is_file());
    index
}

#[test]
fn mmd_folders_split_each_piece_in_halves_and_label_clips_by_piece() -> Result<()> {
    let dir = temp_dir("split");
    let index = write_folder(&dir);
    let arg: DatasetArg = format!("mmd:{}", dir.display()).parse()?;
    assert_eq!(arg, DatasetArg::Mmd(dir.clone()));
    assert!(arg.compares_with_mikudance());
    let settings = ScaleSettings::of(Scale::Quick);
    let data = prepare(&arg, &settings, 1, &dir.join("prepared"))?;

    assert_eq!(data.skeleton.n_joints(), 46);
    assert_eq!(data.skeleton_section.name, dir.join(SKELETON_FILE).display().to_string());
    assert!(data.notes.iter().any(|n| n.contains("piece_4") && n.contains("left out")), "{:?}", data.notes);
    assert!(data.description.contains("4 pieces of 320 to 320 frames"), "{}", data.description);
    let note = data.table_note.as_deref().expect("a note on the data's size");
    assert!(note.contains("small") && note.contains("noisy"), "{note}");
    assert_eq!(data.space.generator_channels(), 4);

    // Generators: the first halves only, as quaternions in consecutive windows of the clip length.
    let DataSource::Npy { path, .. } = &data.generator_source else { panic!("{:?}", data.generator_source) };
    let (shape, values) = csgn_data::npy::read_npy(path)?;
    let (half, len) = (PIECE_FRAMES / 2, settings.seq_len);
    let per_piece = half / len;
    assert_eq!(shape, [N_PIECES * per_piece, 4, len, 46]);
    let generator = ndarray::Array4::from_shape_vec((shape[0], 4, len, 46), values)?;
    for piece in 0..N_PIECES {
        let sequence = piece_quaternions(piece, PIECE_FRAMES);
        for w in 0..per_piece {
            let expected = sequence.slice(s![.., w * len..(w + 1) * len, ..]);
            assert_eq!(generator.slice(s![piece * per_piece + w, .., .., ..]), expected);
        }
    }

    // Classifier and held-out clips: the second halves only, as forward-kinematics positions in metres,
    // cut in 64-frame clips labelled by piece; every fourth clip is held out.
    let space = EvalSpace::Mmd46(Box::new(index.clone()));
    let mut expected = Vec::new();
    for piece in 0..N_PIECES {
        let second = space.sequence(piece_quaternions(piece, PIECE_FRAMES).slice(s![.., half.., ..]))?;
        for w in 0..half / 64 {
            expected.push((second.slice(s![.., w * 64..(w + 1) * 64, ..]).to_owned(), piece));
        }
    }
    let (mut train, mut held) = (Vec::new(), Vec::new());
    for (i, clip) in expected.into_iter().enumerate() {
        if i % 4 == 3 { held.push(clip) } else { train.push(clip) }
    }
    let pairs = |d: &csgn_metrics::ClipDataset| -> Vec<(Array3<f32>, usize)> {
        d.clips.iter().cloned().zip(d.labels.iter().copied()).collect()
    };
    assert_eq!(pairs(&data.classifier_train), train);
    assert_eq!(pairs(&data.held_out), held);
    assert_eq!(data.classifier_train.n_classes, N_PIECES);

    // Forward kinematics of the rest pose: the root at the origin, every joint at its parent plus its
    // rest offset, in metres.
    let rest = ndarray::Array4::from_shape_fn((1, 4, 2, 46), |(_, c, _, _)| if c == 3 { 1.0 } else { 0.0 });
    let positions = space.clips(rest)?;
    assert_eq!(positions.shape(), [1, 3, 2, 46]);
    let parents = &index.parents;
    for joint in 0..46 {
        for c in 0..3 {
            let expected = match parents[joint] {
                None => 0.0,
                Some(parent) => {
                    positions[[0, c, 1, parent]] + index.rest_offsets[joint][c] as f32 * MMD_METRES_PER_UNIT
                }
            };
            assert!((positions[[0, c, 1, joint]] - expected).abs() < 1e-5, "joint {joint}, axis {c}");
        }
    }
    assert!(space.sequence(Array3::zeros((3, 4, 46)).view()).is_err(), "positions are not quaternions");

    // The whole command: the classifier trains on the second halves and a 4-channel generator on the
    // first (a step budget stops it after two steps; the synthetic quick test covers the rest).
    let mut options = ReproduceOptions::new(Scale::Quick, dir.join("repro"));
    options.dataset = arg;
    options.tables = vec![TableId::Table2];
    options.progress = false;
    options.max_steps = Some(2);
    let outcome = xtask::reproduce(&options)?;
    assert!(!outcome.complete);
    assert_eq!(outcome.trained_steps, 2);
    assert!(outcome.plan_text.contains(&format!("mmd:{}", dir.display())), "{}", outcome.plan_text);
    let setup = xtask::setup(&options, &dir.join("repro"))?;
    assert_eq!(setup.base.model.out_channels, Some(4));
    assert_eq!(setup.base.model.output, None, "the paper's coordinate head on quaternions");

    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[test]
fn an_mmd_folder_without_an_index_is_a_one_line_error() {
    let dir = temp_dir("no-index");
    let err = format!("mmd:{}", dir.display()).parse::<DatasetArg>().unwrap_err().to_string();
    assert!(err.contains(&dir.join(INDEX_FILE).display().to_string()), "{err}");
    assert!(err.contains("csgn data convert-mmd") && !err.contains('\n'), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
