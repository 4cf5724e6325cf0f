//! `csgn render` and `csgn plot` through the real binary: every output kind, mmd46 quaternions through
//! forward kinematics, and errors that name the file.

mod common;

use std::path::Path;

use common::{TempDir, csgn_fails as fails, csgn_ok as ok};
use csgn_train::generate::write_npy;
use csgn_train::trainer::StepLog;
use ndarray::{Array3, Array4};

const MEI_PMD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../csgn-mmd/tests/data/mei.pmd");

/// (N, 3, T, 25) NTU-like sequences: a standing figure whose joints sway.
fn ntu_samples(n: usize, n_frames: usize, phase: f32) -> Array4<f32> {
    Array4::from_shape_fn((n, 3, n_frames, 25), |(s, c, t, v)| match c {
        0 => 0.02 * v as f32 + 0.05 * (0.1 * t as f32 + phase + s as f32).sin(),
        1 => 0.06 * (v % 7) as f32 - 0.2,
        _ => 0.03 * (v % 3) as f32,
    })
}

fn gif_frames(path: &Path) -> (u16, u16, usize) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let mut n = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    (w, h, n)
}

#[test]
fn render_writes_gif_png_and_html_from_sample_files() {
    let tmp = TempDir::new("render");
    let (real, generated) = (tmp.0.join("real.npy"), tmp.0.join("gen.npy"));
    write_npy(&real, &ntu_samples(3, 40, 0.0)).unwrap();
    write_npy(&generated, &ntu_samples(2, 30, 1.0)).unwrap();
    let (r, g) = (real.to_str().unwrap(), generated.to_str().unwrap());
    let out = |name: &str| tmp.0.join(name).to_str().unwrap().to_string();

    let gif = out("grid.gif");
    let stdout = ok(&[
        "render",
        "--input",
        r,
        "--input",
        g,
        "--labels",
        "real,generated",
        "--n",
        "2",
        "--skeleton",
        "ntu25",
        "--out",
        &gif,
        "--size",
        "64",
        "--frames",
        "5:",
        "--camera",
        "-30,20",
    ]);
    assert!(stdout.contains("4 panels, 35 frames"), "{stdout}");
    // Four panels of 64 x (64 + label bar) on a 2 x 2 grid.
    let (w, h, n) = gif_frames(Path::new(&gif));
    assert_eq!((w, h, n), (128, 2 * (64 + 14), 35));

    let capped = out("capped.gif");
    let stdout =
        ok(&["render", "--input", r, "--n", "1", "--out", &capped, "--size", "48", "--max-frames", "10"]);
    assert!(stdout.contains("subsampled"), "{stdout}");
    assert!(gif_frames(Path::new(&capped)).2 <= 10);

    let png = out("strip.png");
    let stdout = ok(&["render", "--input", r, "--input", g, "--n", "1", "--out", &png, "--columns", "4"]);
    assert!(stdout.contains("2 rows, frames [0, 13, 26, 39]"), "{stdout}");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    let html = out("player.html");
    ok(&["render", "--input", g, "--labels", "generated", "--out", &html]);
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("\"label\":\"generated #0\"") && page.contains("\"label\":\"generated #1\""));
}

#[test]
fn render_draws_mmd46_quaternions_through_forward_kinematics() {
    let tmp = TempDir::new("render-mmd");
    // Identity rotations: the model's rest pose in every frame, in the (N, 4, T, 46) layout of `csgn sample`.
    let quats = Array4::from_shape_fn((1, 4, 12, 46), |(_, c, _, _)| if c == 3 { 1.0f32 } else { 0.0 });
    let path = tmp.0.join("mmd.npy");
    write_npy(&path, &quats).unwrap();
    let p = path.to_str().unwrap();
    let gif = tmp.0.join("mmd.gif");
    let g = gif.to_str().unwrap();
    let stdout =
        ok(&["render", "--input", p, "--skeleton", "mmd46", "--model", MEI_PMD, "--out", g, "--size", "64"]);
    assert!(stdout.contains("1 panels, 12 frames"), "{stdout}");
    assert_eq!(gif_frames(&gif).2, 12);
    // (3, 46, T) positions of `csgn data convert-mmd` need no model.
    let positions = Array3::from_shape_fn((3, 46, 20), |(c, v, t)| (c * v) as f32 * 0.1 + t as f32 * 0.01);
    let pos_path = tmp.0.join("m.pos.npy");
    write_npy(&pos_path, &positions).unwrap();
    ok(&["render", "--input", pos_path.to_str().unwrap(), "--skeleton", "mmd46", "--out", g]);
    assert_eq!(gif_frames(&gif).2, 20);
    // Without the model, the error says what is missing.
    let err = fails(&["render", "--input", p, "--skeleton", "mmd46", "--out", g]);
    assert!(err.contains("--model") && err.contains("mmd.npy"), "{err}");
}

#[test]
fn render_errors_name_the_file_and_the_problem() {
    let tmp = TempDir::new("render-err");
    let wrong_v = tmp.0.join("v20.npy");
    write_npy(&wrong_v, &Array4::<f32>::zeros((1, 3, 10, 20))).unwrap();
    let wrong_c = tmp.0.join("c5.npy");
    write_npy(&wrong_c, &Array4::<f32>::zeros((1, 5, 10, 25))).unwrap();
    let good = tmp.0.join("good.npy");
    write_npy(&good, &ntu_samples(1, 10, 0.0)).unwrap();
    let out = tmp.0.join("x.gif");
    let o = out.to_str().unwrap();
    let err = fails(&["render", "--input", wrong_v.to_str().unwrap(), "--out", o]);
    assert!(err.contains("v20.npy") && err.contains("V = 20") && err.contains("25"), "{err}");
    let err = fails(&["render", "--input", wrong_c.to_str().unwrap(), "--out", o]);
    assert!(err.contains("c5.npy") && err.contains("C = 5"), "{err}");
    let g = good.to_str().unwrap();
    let err = fails(&["render", "--input", g, "--out", tmp.0.join("x.jpg").to_str().unwrap()]);
    assert!(err.contains(".gif") && err.contains(".html"), "{err}");
    let err = fails(&["render", "--input", g, "--labels", "a,b", "--out", o]);
    assert!(err.contains("2 labels for 1"), "{err}");
    let err = fails(&["render", "--input", g, "--out", o, "--frames", "20:30"]);
    assert!(err.contains("frames"), "{err}");
    let err = fails(&["render", "--input", g, "--out", o, "--camera", "10"]);
    assert!(err.contains("AZ,EL"), "{err}");
    let err = fails(&["render", "--input", tmp.0.join("missing.npy").to_str().unwrap(), "--out", o]);
    assert!(err.contains("missing.npy"), "{err}");
    assert!(!out.exists());
    let help = ok(&["render", "--help"]);
    assert!(help.contains("Examples:") && help.contains("--skeleton mmd46"), "{help}");
}

#[test]
fn plot_writes_curves_and_pyramids() {
    let tmp = TempDir::new("plot");
    let run = tmp.0.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let lines: Vec<String> = (1..=5u64)
        .map(|step| {
            serde_json::to_string(&StepLog {
                step,
                critic_loss: -1.0 / step as f64,
                wasserstein: 0.5 + step as f64,
                gradient_penalty: 0.01,
                grad_norm: 0.1,
                generator_loss: 0.3,
                cycle_loss: (step > 1).then_some(0.05),
                step_time_s: 0.2,
                cpu_time_s: Some(0.4),
                critic_class_loss: None,
                generator_class_loss: None,
            })
            .unwrap()
        })
        .collect();
    std::fs::write(run.join("log.jsonl"), lines.join("\n") + "\n").unwrap();
    let svg = tmp.0.join("curves.svg");
    let stdout = ok(&["plot", "curves", run.to_str().unwrap(), "--out", svg.to_str().unwrap()]);
    // critic + generator loss share a panel; the other six fields (CPU time included) get one each.
    assert!(stdout.contains("7 panels, 8 curves"), "{stdout}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("<polyline").count(), 8);

    let pyr = tmp.0.join("pyr.svg");
    let stdout = ok(&["plot", "pyramid", "--skeleton", "ntu25", "--out", pyr.to_str().unwrap()]);
    assert!(stdout.contains("[25, 11, 5, 1]"), "{stdout}");
    let stdout =
        ok(&["plot", "pyramid", "--skeleton", "mmd46", "--model", MEI_PMD, "--out", pyr.to_str().unwrap()]);
    assert!(stdout.contains("[46, 20, 4, 1]"), "{stdout}");
    assert_eq!(std::fs::read_to_string(&pyr).unwrap().matches("class=\"vertex\"").count(), 71);

    let err = fails(&["plot", "curves", tmp.0.to_str().unwrap(), "--out", svg.to_str().unwrap()]);
    assert!(err.contains("log.jsonl"), "{err}");
    let err = fails(&["plot", "pyramid", "--out", tmp.0.join("p.png").to_str().unwrap()]);
    assert!(err.contains(".svg"), "{err}");
}

const CSGN_DATA_TESTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../csgn-data/tests/data");

/// Writes `x` as a float64 `.npy`.
fn write_npy_f64(path: &Path, x: &Array4<f64>) {
    use npyz::WriterBuilder;
    let shape: Vec<u64> = x.shape().iter().map(|&d| d as u64).collect();
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer =
        npyz::WriteOptions::<f64>::new().default_dtype().shape(&shape).writer(file).begin_nd().unwrap();
    writer.extend(x.iter().copied()).unwrap();
    writer.finish().unwrap();
}

#[test]
fn render_reads_convert_ntu_output_float64_and_convert_bvh_output() {
    let tmp = TempDir::new("render-layouts");
    let path = |name: &str| tmp.0.join(name).to_str().unwrap().to_string();
    // `csgn data convert-ntu`'s own (N, 3, T, 25, M) output, zero-padded to T = 48.
    let ntu = path("ntu");
    ok(&[
        "data",
        "convert-ntu",
        "--input",
        &format!("{CSGN_DATA_TESTS}/ntu"),
        "--output",
        &ntu,
        "--benchmark",
        "xsub",
        "--max-frames",
        "48",
        "--no-progress",
    ]);
    let gif = path("ntu.gif");
    let output = common::csgn(&["render", "--input", &format!("{ntu}/xsub/train_data.npy"), "--out", &gif]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("drawing body 0 of each sample, zero padding removed"), "{stderr}");
    // Two samples of 40 and 30 valid frames: the padding is not drawn, so the GIF has 40 frames.
    assert_eq!(gif_frames(Path::new(&gif)).2, 40);

    // float64 sequences.
    let f64_path = tmp.0.join("f64.npy");
    write_npy_f64(&f64_path, &ntu_samples(2, 20, 0.5).mapv(f64::from));
    let png = path("f64.png");
    ok(&["render", "--input", f64_path.to_str().unwrap(), "--out", &png]);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    // `csgn data convert-bvh` on a z-up capture, drawn with its skeleton.
    let input = tmp.0.join("bvh");
    std::fs::create_dir_all(&input).unwrap();
    std::fs::copy(format!("{CSGN_DATA_TESTS}/fair1_dab.bvh"), input.join("dab.bvh")).unwrap();
    let converted = path("converted");
    let stdout = ok(&[
        "data",
        "convert-bvh",
        "--input",
        input.to_str().unwrap(),
        "--output",
        &converted,
        "--frames",
        "32",
    ]);
    assert!(stdout.contains("z-up (detected), turned y-up"), "{stdout}");
    assert!(stdout.contains("into 10 clips of 32 frames"), "{stdout}");
    let html = path("bvh.html");
    ok(&[
        "render",
        "--input",
        &format!("{converted}/data.npy"),
        "--skeleton",
        &format!("{converted}/skeleton.json"),
        "--n",
        "2",
        "--out",
        &html,
    ]);
    assert!(std::fs::read_to_string(&html).unwrap().contains("<html"));
    // The layout an `npy` training source reads.
    let clips = csgn_train::data::npy_clips(Path::new(&format!("{converted}/data.npy")), 32).unwrap();
    assert_eq!(clips.shape(), &[10, 3, 32, 27]);
    let err = fails(&["data", "convert-bvh", "--input", &ntu, "--output", &path("none")]);
    assert!(err.contains("holds no .bvh files"), "{err}");
}

/// (N = 1, 3, T, 25): a 1.7 m NTU-25 figure walking 10 m along x, 3 m from the Kinect.
fn walking_figure(n_frames: usize) -> Array4<f32> {
    let rest = csgn_viz::layout::ntu25_rest_pose_2d();
    let k = 1.7 / (rest[[3, 1]] - rest[[15, 1]]);
    Array4::from_shape_fn((1, 3, n_frames, 25), |(_, c, t, v)| match c {
        0 => -5.0 + 10.0 * t as f32 / (n_frames - 1) as f32 + k * rest[[v, 0]],
        1 => k * rest[[v, 1]],
        _ => 3.0 + 0.1 * ((0.3 * t as f32).sin() * (v % 2) as f32),
    })
}

/// The height in pixels of the box around the coloured (not white, not grey) pixels of the first GIF
/// frame below the label bar.
fn first_frame_figure_height(path: &Path) -> u32 {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let width = decoder.width() as usize;
    let frame = decoder.read_next_frame().unwrap().unwrap();
    let rows: Vec<usize> = frame
        .buffer
        .chunks(4)
        .enumerate()
        .filter(|(_, px)| px[0].max(px[1]).max(px[2]) - px[0].min(px[1]).min(px[2]) > 24)
        .map(|(i, _)| i / width)
        .filter(|&y| y >= 14)
        .collect();
    (rows.iter().max().unwrap() - rows.iter().min().unwrap() + 1) as u32
}

#[test]
fn render_view_keeps_a_walking_figure_large() {
    let tmp = TempDir::new("render-view");
    let input = tmp.0.join("walk.npy");
    write_npy(&input, &walking_figure(90)).unwrap();
    let i = input.to_str().unwrap();
    let gif = |name: &str| tmp.0.join(name).to_str().unwrap().to_string();
    let (auto, shared) = (gif("auto.gif"), gif("shared.gif"));
    let stdout = ok(&["render", "--input", i, "--out", &auto, "--size", "96"]);
    assert!(stdout.contains("view auto: follow 1"), "{stdout}");
    let stdout = ok(&["render", "--input", i, "--out", &shared, "--size", "96", "--view", "shared"]);
    assert!(stdout.contains("view shared: shared 1"), "{stdout}");
    let (h_auto, h_shared) =
        (first_frame_figure_height(Path::new(&auto)), first_frame_figure_height(Path::new(&shared)));
    assert!(h_auto >= 48, "auto: the walking figure is {h_auto} pixels tall in a 96-pixel panel");
    assert!(h_shared < 24, "shared: {h_shared} pixels");
    let png = gif("strip.png");
    let stdout = ok(&["render", "--input", i, "--out", &png, "--view", "per-panel"]);
    assert!(stdout.contains("view per-panel: per-panel 1"), "{stdout}");
    let html = gif("fixed.html");
    let stdout = ok(&["render", "--input", i, "--out", &html, "--view", "follow", "--fixed-size"]);
    assert!(stdout.contains("view follow: follow 1"), "{stdout}");
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("\"view\":\"follow\"") && page.contains("\"fit_window\":false"));
    let err = fails(&["render", "--input", i, "--out", &html, "--view", "perpanel"]);
    assert!(err.contains("per-panel") && err.contains("follow"), "{err}");
}
