//! End-to-end pipelines through the `csgn` program on small committed data, each step reading what
//! the step before wrote:
//! - NTU RGB+D `.skeleton` files -> `data convert-ntu` -> `data inspect` -> `train` on the converted
//!   ST-GCN layout -> `sample` -> `classifier train` -> `eval` -> `render` (PNG strip and HTML player);
//! - MikuMikuDance motions -> `data convert-mmd` -> `train` a 4-channel model on the mmd46 skeleton ->
//!   `sample` -> `export` to VMD and to BVH -> `render` (GIF through the model's forward kinematics).

mod common;

use common::{TempDir, head, npy_shape, ok, repo, tiny_config, write_config};
use csgn_train::data::DataSource;

#[test]
fn ntu_skeleton_files_to_scored_and_rendered_samples() {
    let tmp = TempDir::new("pipeline-ntu");
    let ntu = repo("crates/csgn-data/tests/data/ntu");
    let data = tmp.path("ntu");
    let (stdout, _) =
        ok(&["data", "convert-ntu", "--input", ntu.to_str().unwrap(), "--output", &data, "--no-progress"]);
    assert!(stdout.contains("converted 3 samples"), "{stdout}");
    let train_data = format!("{data}/xview/train_data.npy");
    assert_eq!(npy_shape(&train_data), [2, 3, 300, 25, 2]);
    let (stdout, _) = ok(&["data", "inspect", &train_data]);
    assert!(stdout.contains("(N, C, T, V, M) = 2 samples"), "{stdout}");
    assert!(stdout.contains("frames before zero padding: min 30, mean 45.0, max 60"), "{stdout}");

    // Body 0 of the two samples (30 and 60 frames) gives 1 + 3 clips of 16 frames.
    let source = DataSource::Npy { path: train_data.clone().into(), labels: None };
    let config = tiny_config(&tmp.0, "run", source, 16, 2, 2);
    let config_path = write_config(&tmp, "ntu.toml", &config);
    ok(&["train", "--config", &config_path, "--no-progress"]);
    let run = tmp.path("run");
    let samples = tmp.path("samples.npy");
    ok(&["sample", &run, "--n", "4", "--frames", "64", "--seed", "3", "--out", &samples]);
    assert_eq!(npy_shape(&samples), [4, 3, 64, 25]);

    let classifier = tmp.path("classifier.npz");
    let (stdout, _) = ok(&[
        "classifier",
        "train",
        "--data",
        "synthetic",
        "--preset",
        "tiny",
        "--clips",
        "48",
        "--frames",
        "40",
        "--epochs",
        "1",
        "--batch-size",
        "8",
        "--seed",
        "3",
        "--out",
        &classifier,
        "--no-progress",
    ]);
    assert!(stdout.contains("held-out top-1"), "{stdout}");
    let report = tmp.path("report.json");
    let (stdout, _) = ok(&[
        "eval",
        "--classifier",
        &classifier,
        "--samples",
        &samples,
        "--protocol",
        "short,ensemble,time",
        "--json",
        &report,
        "--cache-dir",
        &tmp.path("cache"),
        "--name",
        "ntu-csgn",
    ]);
    assert!(stdout.contains("| ntu-csgn |"), "{stdout}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["n_sequences"], 4);
    let scores = report["scores"].as_array().unwrap();
    assert_eq!(scores.len(), 3);
    assert!(
        scores.iter().all(|s| s["fid"].as_f64().is_some_and(|fid| fid.is_finite() && fid >= 0.0)),
        "{report}"
    );

    let strip = tmp.path("strip.png");
    let (_, stderr) = ok(&[
        "render",
        "--input",
        &train_data,
        "--input",
        &samples,
        "--labels",
        "real,CSGN",
        "--n",
        "2",
        "--columns",
        "4",
        "--out",
        &strip,
    ]);
    assert!(stderr.contains("drawing body 0 of each sample, zero padding removed"), "{stderr}");
    assert_eq!(head(&strip, 8), b"\x89PNG\r\n\x1a\n");
    let player = tmp.path("player.html");
    ok(&["render", "--input", &samples, "--n", "2", "--out", &player]);
    assert!(std::fs::read_to_string(&player).unwrap().contains("<canvas"), "an HTML player");
}

#[test]
fn mmd_motions_to_vmd_bvh_and_a_gif() {
    let tmp = TempDir::new("pipeline-mmd");
    let mei = repo("crates/csgn-mmd/tests/data");
    let model = mei.join("mei.pmd").to_str().unwrap().to_string();
    let data = tmp.path("mei");
    let (stdout, _) = ok(&[
        "data",
        "convert-mmd",
        "--model",
        &model,
        "--motions",
        mei.to_str().unwrap(),
        "--out",
        &data,
        "--no-progress",
    ]);
    assert!(stdout.contains("converted 3 motions (253 frames"), "{stdout}");

    let mut config = tiny_config(&tmp.0, "miku", DataSource::Mmd { path: data.clone().into() }, 32, 4, 2);
    config.skeleton.name = format!("{data}/skeleton.json");
    config.model.out_channels = Some(4);
    let config_path = write_config(&tmp, "miku.toml", &config);
    ok(&["train", "--config", &config_path, "--no-progress"]);
    let quaternions = tmp.path("dance.npy");
    ok(&["sample", &tmp.path("miku"), "--n", "2", "--frames", "48", "--seed", "5", "--out", &quaternions]);
    assert_eq!(npy_shape(&quaternions), [2, 4, 48, 46]);

    let vmd = tmp.path("vmd");
    std::fs::create_dir_all(&vmd).unwrap();
    ok(&["export", "--to", "vmd", "--input", &quaternions, "--model", &model, "--out", &vmd]);
    for n in 0..2 {
        assert_eq!(head(&format!("{vmd}/dance_{n}.vmd"), 25), b"Vocaloid Motion Data 0002");
    }
    let bvh = tmp.path("bvh");
    std::fs::create_dir_all(&bvh).unwrap();
    ok(&["export", "--to", "bvh", "--input", &quaternions, "--model", &model, "--out", &bvh, "--index", "1"]);
    let text = std::fs::read_to_string(format!("{bvh}/dance_1.bvh")).unwrap();
    assert!(text.starts_with("HIERARCHY") && text.contains("Frames: 48"), "{}", &text[..200.min(text.len())]);
    assert!(!std::path::Path::new(&format!("{bvh}/dance_0.bvh")).exists(), "--index 1 writes one file");

    let gif = tmp.path("dance.gif");
    ok(&["render", "--input", &quaternions, "--skeleton", "mmd46", "--model", &model, "--out", &gif]);
    assert_eq!(head(&gif, 6), b"GIF89a");
}
