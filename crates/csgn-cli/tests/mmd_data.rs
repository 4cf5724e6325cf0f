//! The MikuMikuDance data path: `csgn data convert-mmd` on the vendored Mei files (csgn-mmd's
//! `tests/data`: the model and three of its CC BY motions), the `mmd` data source, a few training
//! steps of a 4-channel model on the mmd46 skeleton, the `paper-miku` preset, and `csgn export` back
//! to VMD and BVH.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use common::{TempDir, csgn};
use csgn_graph::GraphPyramid;
use csgn_mmd::{DatasetIndex, EvalOptions, Mmd46Rig, PmdModel, VmdMotion};
use csgn_train::config::TrainConfig;
use csgn_train::data::{Centring, ClipPool, DataSource, FIT_MARGIN, mmd_clips, mmd_sequences, mmd_skeleton};
use csgn_train::generate::{Model, write_npy};
use csgn_train::model::{Generator, ModelConfig, plan_blocks};
use csgn_train::run_folder::latest_checkpoint;
use csgn_train::trainer::Trainer;
use ndarray::{Axis, s, stack};
use rand::SeedableRng;

const CSGN: &str = env!("CARGO_BIN_EXE_csgn");
const MEI: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../csgn-mmd/tests/data");

fn model_path() -> PathBuf {
    Path::new(MEI).join("mei.pmd")
}

/// The vendored Mei motions converted once through the command line.
fn converted() -> &'static Path {
    static CONVERTED: OnceLock<(TempDir, PathBuf)> = OnceLock::new();
    let (_, out) = CONVERTED.get_or_init(|| {
        let dir = TempDir::new("mmd-data");
        let out = dir.0.join("mei");
        let output = csgn(&[
            "data",
            "convert-mmd",
            "--model",
            model_path().to_str().unwrap(),
            "--motions",
            MEI,
            "--out",
            out.to_str().unwrap(),
            "--no-progress",
        ]);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
        assert!(stdout.contains("converted 3 motions (253 frames"), "{stdout}");
        // The three motions key two IK tip bones that Mei lacks: one warning line each names them.
        let stderr = String::from_utf8_lossy(&output.stderr);
        let warnings: Vec<&str> = stderr.lines().filter(|l| l.starts_with("warning: ")).collect();
        assert_eq!(warnings.len(), 3, "{stderr}");
        assert!(
            warnings[0].contains(
                "mei_bye.vmd: 4 of 463 bone keys (2 of 78 bone names) match no bone of model `Mei`"
            ),
            "{stderr}"
        );
        assert!(warnings.iter().all(|w| w.contains("`右足ＩＫ先` (2), `右つま先ＩＫ先` (2)")), "{stderr}");
        for name in ["mei_bye", "mei_greeting", "mei_idle_boredom"] {
            assert!(stdout.contains(name), "{stdout}");
        }
        (dir, out)
    });
    out
}

#[test]
fn convert_mmd_writes_an_index_and_the_mmd46_skeleton() {
    let out = converted();
    let index = DatasetIndex::read(out).unwrap();
    assert_eq!(index.sequences.iter().map(|s| s.n_frames).collect::<Vec<_>>(), [71, 61, 121]);
    let skeleton = mmd_skeleton(out).unwrap();
    assert_eq!(skeleton.n_joints(), 46);
    assert_eq!(skeleton.edges(), csgn_mmd::mmd46_skeleton().edges());
    assert_eq!(GraphPyramid::build(&skeleton).sizes(), [46, 20, 4, 1]);
    // The configuration's skeleton spec file is the same skeleton.
    let spec = csgn_train::config::SkeletonSection { name: out.join("skeleton.json").display().to_string() };
    assert_eq!(spec.build().unwrap(), skeleton);

    let missing = csgn(&["data", "convert-mmd", "--model", "nope.pmd", "--motions", MEI, "--out", "x"]);
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success());
    assert!(stderr.contains("nope.pmd"), "{stderr}");
}

#[test]
fn the_mmd_source_gives_quaternion_windows_without_recentring() {
    let out = converted();
    let (_, sequences) = mmd_sequences(out).unwrap();
    assert_eq!(sequences[0].shape(), &[4, 71, 46]);
    let clips = mmd_clips(out, 32).unwrap();
    // 71 / 32 + 61 / 32 + 121 / 32 = 2 + 1 + 3 windows.
    assert_eq!(clips.shape(), &[6, 4, 32, 46]);
    assert_eq!(clips.slice(s![1, .., .., ..]), sequences[0].slice(s![.., 32..64, ..]));
    assert_eq!(clips.slice(s![3, .., .., ..]), sequences[2].slice(s![.., ..32, ..]));

    let source = DataSource::Mmd { path: out.to_path_buf() };
    let pool = ClipPool::load(&source, 32).unwrap();
    let normalizer = pool.normalizer();
    assert_eq!(normalizer.centring, Centring::None);
    // Unit quaternions: the largest component is about 1, so the scale is about 1 / FIT_MARGIN.
    let largest = clips.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(largest > 0.9 && largest <= 1.0 + 1e-6, "{largest}");
    assert!((normalizer.scale - largest / FIT_MARGIN).abs() < 1e-6);
    // Only scaled: no joint or frame is moved to an origin.
    for (a, b) in pool.clips().iter().zip(clips.iter()) {
        assert!((a * normalizer.scale - b).abs() < 1e-6);
    }
    assert!(pool.clips().iter().all(|v| v.abs() <= FIT_MARGIN + 1e-6));
    assert!(mmd_clips(out, 128).unwrap_err().to_string().contains("fewer than data.seq_len = 128"));
    let missing = Path::new("/nonexistent/mei");
    assert!(mmd_clips(missing, 32).unwrap_err().to_string().contains("index.json"));
}

fn miku_config(out: &Path, runs: &Path) -> TrainConfig {
    let mut config = TrainConfig::example();
    config.run.out_dir = runs.to_path_buf();
    config.run.name = "tiny-miku".to_string();
    config.skeleton.name = out.join("skeleton.json").display().to_string();
    config.model.out_channels = Some(4);
    config.data.source = DataSource::Mmd { path: out.to_path_buf() };
    config.data.seq_len = 32;
    config.training.steps = 3;
    config.training.batch_size = 4;
    config.training.n_critic = 1;
    config.training.checkpoint_every = 3;
    config.training.diagnostics_every = 0;
    config
}

#[test]
fn a_four_channel_model_trains_on_mmd46_and_its_samples_export() {
    let out = converted();
    let runs = TempDir::new("mmd-train");
    let config = miku_config(out, &runs.0);
    config.validate().unwrap();
    let run_dir = config.run_dir();
    let mut trainer = Trainer::new(config, Some(run_dir.clone()), &[]).unwrap();
    assert_eq!(trainer.skeleton().n_joints(), 46);
    assert_eq!(trainer.pool().clips().shape(), &[6, 4, 32, 46]);
    let logs = trainer.run(false).unwrap();
    assert_eq!(logs.len(), 3);
    for log in &logs {
        assert!(log.critic_loss.is_finite() && log.generator_loss.is_finite(), "{log:?}");
        assert!(log.gradient_penalty.is_finite() && log.gradient_penalty >= 0.0, "{log:?}");
    }
    assert!(latest_checkpoint(&run_dir).unwrap().is_file());

    // Samples of the run are (4, T, 46) quaternion components, and export as a VMD motion for Mei.
    let model = Model::load(&run_dir, None).unwrap();
    let sequences: Vec<_> = (0..2).map(|i| model.sample_one(5, i, 48).unwrap()).collect();
    assert_eq!(sequences[0].shape(), &[4, 48, 46]);
    let views: Vec<_> = sequences.iter().map(|x| x.view()).collect();
    let samples = stack(Axis(0), &views).unwrap();
    let samples_path = runs.0.join("samples.npy");
    write_npy(&samples_path, &samples).unwrap();
    let exported = runs.0.join("exported");
    let output = csgn(&[
        "export",
        "--to",
        "vmd",
        "--input",
        samples_path.to_str().unwrap(),
        "--model",
        model_path().to_str().unwrap(),
        "--out",
        exported.to_str().unwrap(),
        "--index",
        "1",
    ]);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let motion = VmdMotion::read_file(exported.join("samples_1.vmd")).unwrap();
    assert_eq!(motion.bone_keys.len(), 46 * 48);
    assert!(!exported.join("samples_0.vmd").exists());
}

#[test]
fn the_paper_miku_preset_builds_on_mmd46_with_table_1_sizes() {
    let config = ModelConfig::preset("paper-miku").unwrap();
    assert_eq!(config.out_channels, 4);
    assert_eq!(config.latent_channels, 1024);
    assert_eq!(config.channels, [512, 256, 128, 64, 32]);
    let pyramid = GraphPyramid::build(&mmd_skeleton(converted()).unwrap());
    let plans = plan_blocks(&config, &pyramid).unwrap();
    // Table 1, MikuDance column: 5, 5, 20, 20, 46 vertices; our mmd46 pyramid's third level has 4.
    assert_eq!(plans.iter().map(|p| p.n_vertices).collect::<Vec<_>>(), [4, 4, 20, 20, 46]);
    assert_eq!(plans.iter().map(|p| p.temporal_up).collect::<Vec<_>>(), [false, true, true, true, true]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let generator = Generator::new(&config, &pyramid, &mut rng).unwrap();
    assert_eq!(generator.n_joints(), 46);
    assert_eq!(generator.config().out_channels, 4);
}

#[test]
fn a_real_converted_motion_round_trips_through_export_and_the_vmd_reader() {
    let out = converted();
    let index = DatasetIndex::read(out).unwrap();
    let entry = &index.sequences[0];
    let original = index.load(out, entry).unwrap();
    let dir = TempDir::new("mmd-export");
    let args = |to: &str| {
        vec![
            "export".to_string(),
            "--to".to_string(),
            to.to_string(),
            "--input".to_string(),
            out.join(&entry.quaternions).display().to_string(),
            "--centre".to_string(),
            out.join(&entry.centre).display().to_string(),
            "--model".to_string(),
            model_path().display().to_string(),
            "--out".to_string(),
            dir.0.display().to_string(),
        ]
    };
    let run = |to: &str| {
        let output = Command::new(CSGN).args(args(to)).output().unwrap();
        assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    };
    run("vmd");
    let vmd = dir.0.join(format!("{}_0.vmd", entry.name));
    let rig = Mmd46Rig::new(&PmdModel::read_file(model_path()).unwrap()).unwrap();
    let replayed =
        rig.sample_motion("replayed", &VmdMotion::read_file(&vmd).unwrap(), &EvalOptions::default()).unwrap();
    assert_eq!(replayed.quaternions.shape(), original.quaternions.shape());
    for joint_idx in 0..46 {
        for frame in 0..entry.n_frames {
            let dot: f32 = (0..4)
                .map(|c| {
                    replayed.quaternions[[c, frame, joint_idx]] * original.quaternions[[c, frame, joint_idx]]
                })
                .sum();
            assert!(1.0 - dot.abs() < 1e-5, "joint {joint_idx} frame {frame}: |dot| = {}", dot.abs());
        }
    }
    let centre_error = (&replayed.centre - &original.centre).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(centre_error < 1e-4, "centre error {centre_error}");
    let position_error = (&replayed.positions - &original.positions).iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(position_error < 1e-3, "position error {position_error}");

    run("bvh");
    let bvh = std::fs::read_to_string(dir.0.join(format!("{}_0.bvh", entry.name))).unwrap();
    assert!(bvh.starts_with("HIERARCHY\nROOT center"), "{}", &bvh[..60.min(bvh.len())]);
    assert!(bvh.contains(&format!("Frames: {}", entry.n_frames)));
    assert_eq!(bvh.matches("JOINT ").count(), 45);

    // A file of another shape is refused with both shapes named.
    let wrong = dir.0.join("positions.npy");
    std::fs::copy(out.join(&entry.positions), &wrong).unwrap();
    let output = csgn(&[
        "export",
        "--to",
        "vmd",
        "--input",
        wrong.to_str().unwrap(),
        "--model",
        model_path().to_str().unwrap(),
        "--out",
        dir.0.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("positions.npy")
            && stderr.contains("[3, 46, 71]")
            && stderr.contains("(N, 4, T, 46)"),
        "{stderr}"
    );
}
