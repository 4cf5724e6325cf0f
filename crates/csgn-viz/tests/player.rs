//! The HTML player: self-contained page, embedded JSON, and (in headless Chromium) no console errors, a
//! canvas that shows the skeleton, panels sized to the window and figures drawn at least half the
//! panel's height (a walking figure followed, a standing one fitted to itself).
//!
//! Without `/usr/bin/chromium` the browser test prints a SKIPPED line and returns, unless
//! `CSGN_REQUIRE_BROWSER=1` is set (CI), in which case it fails.

mod common;

use common::TempDir;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use csgn_graph::Skeleton;
use csgn_viz::html::{PlayerOptions, write_player};
use csgn_viz::{Camera, Panel, Projection, UpAxis, ViewMode};
use ndarray::Array3;

const CHROMIUM: &str = "/usr/bin/chromium";

/// A moving NTU-25 rest pose (x sways), with joint 3 missing in odd frames.
fn sequence(n_frames: usize, phase: f32) -> Array3<f32> {
    let rest = csgn_viz::layout::ntu25_rest_pose_2d();
    Array3::from_shape_fn((3, n_frames, 25), |(c, t, v)| {
        if v == 3 && t % 2 == 1 {
            return f32::NAN;
        }
        match c {
            0 => rest[[v, 0]] + 0.1 * (0.2 * t as f32 + phase).sin(),
            1 => rest[[v, 1]],
            _ => 3.0 + 0.05 * rest[[v, 0]],
        }
    })
}

/// Writes a two-panel player page and returns its text.
fn write_page(path: &Path, labels: [&str; 2]) -> String {
    let skeleton = Skeleton::ntu25();
    let (a, b) = (sequence(60, 0.0), sequence(45, 1.0));
    let panels = [
        Panel::new(labels[0], a.view(), &skeleton).unwrap(),
        Panel::new(labels[1], b.view(), &skeleton).unwrap(),
    ];
    let options = PlayerOptions {
        camera: Camera {
            azimuth_deg: 180.0,
            elevation_deg: 10.0,
            projection: Projection::Perspective { distance: 4.0 },
            up: UpAxis::Y,
        },
        panel_width: 200,
        panel_height: 200,
        title: "player test".into(),
        ..PlayerOptions::default()
    };
    let report = write_player(path, &panels, &options).unwrap();
    assert_eq!(report.n_frames, 60);
    assert!(!report.subsampled);
    std::fs::read_to_string(path).unwrap()
}

/// The JSON between the data script tags.
fn embedded_json(page: &str) -> serde_json::Value {
    let start = page.find("id=\"csgn-data\">").unwrap() + "id=\"csgn-data\">".len();
    let end = start + page[start..].find("</script>").unwrap();
    serde_json::from_str(&page[start..end].replace("<\\/", "</")).unwrap()
}

#[test]
fn page_is_self_contained_with_the_data_embedded() {
    let dir = TempDir::new("player-page");
    let path = dir.0.join("p.html");
    let page = write_page(&path, ["real", "generated </script> #1"]);
    assert!(!page.contains("http://") && !page.contains("https://"), "no network references");
    assert!(!page.contains("<script src"), "no external scripts");
    for id in ["play", "scrub", "speed", "orbit", "view"] {
        assert!(page.contains(&format!("id=\"{id}\"")), "control {id}");
    }
    let data = embedded_json(&page);
    let panels = data["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 2);
    assert_eq!(panels[1]["label"], "generated </script> #1", "labels survive the script escaping");
    assert_eq!(panels[0]["frames"].as_array().unwrap().len(), 60);
    assert_eq!(panels[1]["frames"].as_array().unwrap().len(), 45);
    assert_eq!(panels[0]["edges"].as_array().unwrap().len(), 24);
    let frame1 = panels[0]["frames"][1].as_array().unwrap();
    assert_eq!(frame1.len(), 75);
    assert!(frame1[9].is_null() && frame1[10].is_null() && frame1[11].is_null(), "missing joint 3 is null");
    assert!(panels[0]["frames"][0][9].is_number());
    // Deterministic bytes.
    let again = dir.0.join("q.html");
    write_page(&again, ["real", "generated </script> #1"]);
    assert_eq!(page, std::fs::read_to_string(&again).unwrap());
}

#[test]
fn long_sequences_are_subsampled_in_the_page() {
    let skeleton = Skeleton::ntu25();
    let a = sequence(9000, 0.0);
    let panels = [Panel::new("long", a.view(), &skeleton).unwrap()];
    let dir = TempDir::new("player-long");
    let path = dir.0.join("long.html");
    let options = PlayerOptions { max_frames: 500, ..PlayerOptions::default() };
    let report = write_player(&path, &panels, &options).unwrap();
    assert!(report.subsampled);
    assert_eq!(report.stride, 18);
    assert_eq!(report.n_frames, 500);
    let data = embedded_json(&std::fs::read_to_string(&path).unwrap());
    assert_eq!(data["panels"][0]["frames"].as_array().unwrap().len(), 500);
    assert_eq!(data["stride"], 18);
}

#[test]
fn a_scripted_panel_names_the_current_action_of_every_frame() {
    let skeleton = Skeleton::ntu25();
    let a = sequence(90, 0.0);
    let labels: Vec<String> =
        (0..90).map(|t| if t < 40 { "wave".to_string() } else { "squat".to_string() }).collect();
    let panel = Panel::new("scripted", a.view(), &skeleton).unwrap().with_frame_labels(labels).unwrap();
    assert_eq!((panel.label_at(0), panel.label_at(40)), ("scripted: wave".into(), "scripted: squat".into()));
    let plain = Panel::new("plain", a.view(), &skeleton).unwrap();
    assert_eq!(plain.label_at(5), "plain");
    let error =
        Panel::new("short", a.view(), &skeleton).unwrap().with_frame_labels(vec!["x".into(); 3]).unwrap_err();
    assert!(error.to_string().contains("one per frame (90)"), "{error}");

    let dir = TempDir::new("player-script");
    let path = dir.0.join("s.html");
    // Subsampled: every 3rd frame is shown, and so is its label.
    let options = PlayerOptions { max_frames: 30, ..PlayerOptions::default() };
    write_player(&path, &[panel, plain], &options).unwrap();
    let data = embedded_json(&std::fs::read_to_string(&path).unwrap());
    let shown = data["panels"][0]["frame_labels"].as_array().unwrap();
    assert_eq!(shown.len(), 30);
    assert_eq!((shown[13].as_str(), shown[14].as_str()), (Some("wave"), Some("squat")), "frames 39 and 42");
    assert!(data["panels"][1]["frame_labels"].is_null());
    assert!(data["panels"][0]["track"].is_null() || data["panels"][0]["track"].is_array());

    // The GIF draws the label of each frame: the label bar (the top rows) is the same while the
    // action is, and changes with it.
    let gif_path = dir.0.join("s.gif");
    let labels: Vec<String> =
        (0..90).map(|t| if t < 40 { "wave".to_string() } else { "squat".to_string() }).collect();
    let labelled = Panel::new("scripted", a.view(), &skeleton).unwrap().with_frame_labels(labels).unwrap();
    let options = csgn_viz::gif::GifOptions { frame_counter: false, ..csgn_viz::gif::GifOptions::default() };
    csgn_viz::gif::write_gif(&gif_path, &[labelled], &options).unwrap();
    let mut decode = gif::DecodeOptions::new();
    decode.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = decode.read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
    let width = decoder.width() as usize;
    let mut bars = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        bars.push(frame.buffer[..4 * width * 12].to_vec());
    }
    assert_eq!(bars.len(), 90);
    assert_eq!(bars[0], bars[39], "the same label while the action is the same");
    assert_ne!(bars[39], bars[40], "the label changes with the action");
}

/// Runs headless Chromium on `page` (with `extra` flags) and returns (dumped DOM, stderr), or None when
/// it is not installed.
fn dump_dom(page: &Path, work: &Path, extra: &[&str]) -> Option<(String, String)> {
    if !Path::new(CHROMIUM).exists() {
        if std::env::var("CSGN_REQUIRE_BROWSER").as_deref() == Ok("1") {
            panic!("CSGN_REQUIRE_BROWSER=1 but {CHROMIUM} is not installed (apt-get install chromium)");
        }
        println!("SKIPPED html player browser test: chromium not installed (apt-get install chromium)");
        return None;
    }
    let profile = work.join("profile");
    std::fs::create_dir_all(&profile).unwrap();
    let (out_path, err_path) = (work.join("dom.html"), work.join("stderr.txt"));
    let mut child = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=3000",
        ])
        .args(extra)
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("start chromium");
    let deadline = Instant::now() + Duration::from_secs(90);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let dom = std::fs::read_to_string(&out_path).unwrap();
            let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
            assert!(
                status.success() || dom.contains("id=\"status\""),
                "chromium failed ({status}): {stderr}"
            );
            return Some((dom, stderr));
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish within 90 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The value of attribute `name` on the status element of a dumped DOM.
fn status_attribute(dom: &str, name: &str) -> Option<String> {
    let start = dom.find("id=\"status\"")?;
    let tag_start = dom[..start].rfind('<')?;
    let tag = &dom[tag_start..tag_start + dom[tag_start..].find('>')?];
    let key = format!("{name}=\"");
    let at = tag.find(&key)? + key.len();
    Some(tag[at..at + tag[at..].find('"')?].to_string())
}

#[test]
fn headless_chromium_plays_the_page_without_errors_and_draws_the_skeleton() {
    let dir = TempDir::new("player-browser");
    let page = dir.0.join("player.html");
    write_page(&page, ["real", "generated #1"]);
    let Some((dom, stderr)) = dump_dom(&page, &dir.0, &[]) else { return };
    // The player logs nothing, so any console line (an error, a warning, a log) fails the test.
    let console: Vec<&str> = stderr.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(console.is_empty(), "console messages: {console:?}");
    assert_eq!(status_attribute(&dom, "data-ready").as_deref(), Some("yes"), "the page drew a frame: {dom}");
    assert_eq!(status_attribute(&dom, "data-errors").as_deref(), Some("0"), "{dom}");
    let pixels: usize = status_attribute(&dom, "data-skeleton-pixels").unwrap().parse().unwrap();
    // Two 200 x 200 panels with 24 bones each: well over a thousand drawn pixels, far below the area.
    assert!((1000..40_000).contains(&pixels), "skeleton pixels in the canvas: {pixels}");

    // The same check catches a broken page: a script error shows up.
    let broken = dir.0.join("broken.html");
    let text =
        std::fs::read_to_string(&page).unwrap().replace("var data = JSON.parse(", "var data = JSON.parze(");
    std::fs::write(&broken, text).unwrap();
    let (dom, stderr) = dump_dom(&broken, &dir.0, &[]).unwrap();
    assert_ne!(status_attribute(&dom, "data-ready").as_deref(), Some("yes"));
    assert!(stderr.lines().any(|l| l.contains(":CONSOLE") && l.contains("Uncaught")), "{stderr}");
}

/// The walker (60 frames, 10 m) and the stander of `common` in a player page with `view`.
fn write_scene_page(path: &Path, view: ViewMode, fit_window: bool) {
    let skeleton = Skeleton::ntu25();
    let (a, b) = (common::walker(60), common::stander(45));
    let panels = [
        Panel::new("walker", a.view(), &skeleton).unwrap(),
        Panel::new("stander", b.view(), &skeleton).unwrap(),
    ];
    let options = PlayerOptions {
        camera: common::camera(),
        view,
        panel_width: 120,
        panel_height: 120,
        fit_window,
        ..PlayerOptions::default()
    };
    write_player(path, &panels, &options).unwrap();
}

/// (panel width, panel height, figure heights, views) that the page reported after its first frame.
fn measured(dom: &str) -> (u32, u32, Vec<u32>, String) {
    assert_eq!(status_attribute(dom, "data-ready").as_deref(), Some("yes"), "{dom}");
    assert_eq!(status_attribute(dom, "data-errors").as_deref(), Some("0"), "{dom}");
    let size = status_attribute(dom, "data-panel-size").unwrap();
    let (w, h) = size.split_once('x').unwrap();
    let heights = status_attribute(dom, "data-figure-heights").unwrap();
    let heights = heights.split(',').map(|v| v.parse().unwrap()).collect();
    (w.parse().unwrap(), h.parse().unwrap(), heights, status_attribute(dom, "data-views").unwrap())
}

#[test]
fn player_embeds_each_panels_view_and_the_followed_track() {
    let dir = TempDir::new("player-views");
    let path = dir.0.join("p.html");
    write_scene_page(&path, ViewMode::Auto, true);
    let data = embedded_json(&std::fs::read_to_string(&path).unwrap());
    assert_eq!(data["view"], "auto");
    assert_eq!(data["fit_window"], true);
    let (walker, stander) = (&data["panels"][0], &data["panels"][1]);
    assert_eq!(walker["view"], "follow");
    assert_eq!(stander["view"], "per-panel");
    assert!(stander["track"].is_null());
    let track = walker["track"].as_array().unwrap();
    assert_eq!(track.len(), 3 * 60, "x, y, z of the followed centre per embedded frame");
    // The followed centre walks with the root: 10 m along x.
    let (x0, x1) = (track[0].as_f64().unwrap(), track[3 * 59].as_f64().unwrap());
    assert!((x1 - x0 - 10.0).abs() < 1e-3, "{x0} -> {x1}");
    // Each panel has its own centre and radius: the stander's radius is about its own size.
    let radius = stander["radius"].as_f64().unwrap();
    assert!((0.8..1.2).contains(&radius), "stander radius {radius}");
    let shared = dir.0.join("s.html");
    write_scene_page(&shared, ViewMode::Shared, true);
    let data = embedded_json(&std::fs::read_to_string(&shared).unwrap());
    assert_eq!(data["panels"][0]["centre"], data["panels"][1]["centre"]);
    assert_eq!(data["panels"][0]["radius"], data["panels"][1]["radius"]);
    assert_eq!(data["panels"][0]["half_extent"], data["panels"][1]["half_extent"], "one scale for all");
}

#[test]
fn headless_chromium_sizes_the_panels_to_the_window_and_draws_the_figures_large() {
    let dir = TempDir::new("player-sizes");
    let page = dir.0.join("auto.html");
    write_scene_page(&page, ViewMode::Auto, true);
    let Some((dom, stderr)) = dump_dom(&page, &dir.0, &["--window-size=1000,800"]) else { return };
    let console: Vec<&str> = stderr.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(console.is_empty(), "console messages: {console:?}");
    let (w, h, heights, views) = measured(&dom);
    println!("auto, 1000 x 800 window: panels {w} x {h}, figure heights {heights:?} ({views})");
    assert_eq!(views, "follow,per-panel");
    // Two columns in a 1000-pixel window: each panel close to half of it, not the 120 pixels asked.
    assert!((400..=500).contains(&w) && w == h, "panel {w} x {h}");
    // The figure's reach over every frame fills 92 % of the panel: a standing figure about 87 %.
    for (idx, &fh) in heights.iter().enumerate() {
        assert!(fh as f64 >= 0.75 * h as f64, "panel {idx}: figure {fh} pixels tall in a {h}-pixel panel");
    }

    // A smaller window gives smaller panels.
    let (dom, _) = dump_dom(&page, &dir.0, &["--window-size=600,900"]).unwrap();
    let (w_small, _, heights_small, _) = measured(&dom);
    assert!(w_small < w && w_small >= 250, "panel width {w_small} in a 600-pixel window");
    assert!(heights_small.iter().all(|&fh| fh as f64 >= 0.5 * w_small as f64), "{heights_small:?}");

    // Shared, fixed-size panels: the old picture, the walker a sliver of its panel.
    let shared = dir.0.join("shared.html");
    write_scene_page(&shared, ViewMode::Shared, false);
    let (dom, _) = dump_dom(&shared, &dir.0, &["--window-size=1000,800"]).unwrap();
    let (w, h, heights, views) = measured(&dom);
    println!("shared, fixed: panels {w} x {h}, figure heights {heights:?} ({views})");
    assert_eq!((w, h), (120, 120));
    assert_eq!(views, "shared,shared");
    assert!(heights.iter().all(|&fh| (fh as f64) < 0.3 * h as f64), "{heights:?}");
}
