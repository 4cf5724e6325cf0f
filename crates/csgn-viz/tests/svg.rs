//! Training curves and the graph pyramid as SVG: the JSON-lines reader, well-formed output with the
//! expected elements, ticks, errors.

use std::path::{Path, PathBuf};

use csgn_graph::{GraphPyramid, Skeleton};
use csgn_viz::VizError;
use csgn_viz::curves::{
    CurveOptions, Series, nice_ticks, parse_jsonl_series, read_jsonl_series, write_curves_svg,
};
use csgn_viz::layout::{ntu25_rest_pose_2d, tree_layout};
use csgn_viz::pyramid::{PyramidOptions, write_pyramid_svg};
use ndarray::Array2;
use proptest::prelude::*;

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("csgn-viz-svg-{}-{name}", std::process::id()))
}

/// The number of elements named `tag` with attribute class = `class`.
fn count(doc: &roxmltree::Document<'_>, tag: &str, class: &str) -> usize {
    doc.descendants().filter(|n| n.has_tag_name(tag) && n.attribute("class") == Some(class)).count()
}

const LOG: &str = r#"{"step":1,"critic_loss":-0.5,"wasserstein":0.9,"gradient_penalty":0.01,"generator_loss":0.3,"cycle_loss":null,"step_time_s":0.2}
{"step":2,"critic_loss":-0.7,"wasserstein":1.1,"gradient_penalty":0.02,"generator_loss":0.2,"cycle_loss":0.05,"step_time_s":0.2}

{"step":3,"critic_loss":-0.6,"wasserstein":1.0,"gradient_penalty":0.015,"generator_loss":0.25,"cycle_loss":0.04,"step_time_s":0.21,"note":"text is skipped","diagnostics":{"speed_ratio":0.8,"bone_rel_std":[0.1,0.2]}}
"#;

#[test]
fn jsonl_fields_become_series_keyed_on_step() {
    let series = parse_jsonl_series(LOG, Path::new("log.jsonl"), "step").unwrap();
    let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "critic_loss",
            "generator_loss",
            "gradient_penalty",
            "step_time_s",
            "wasserstein",
            "cycle_loss",
            "diagnostics.speed_ratio"
        ]
    );
    let cycle = series.iter().find(|s| s.name == "cycle_loss").unwrap();
    assert_eq!(cycle.points, vec![(2.0, 0.05), (3.0, 0.04)], "null leaves a gap");
    let w = series.iter().find(|s| s.name == "wasserstein").unwrap();
    assert_eq!(w.points, vec![(1.0, 0.9), (2.0, 1.1), (3.0, 1.0)]);
    // Without the x field, x is the line number.
    let by_line = parse_jsonl_series("{\"a\":1}\n{\"a\":2}\n", Path::new("x"), "step").unwrap();
    assert_eq!(by_line[0].points, vec![(1.0, 1.0), (2.0, 2.0)]);
}

#[test]
fn bad_log_lines_name_the_file_and_line() {
    let err = parse_jsonl_series("{\"a\":1}\n[1,2]\n", Path::new("run/log.jsonl"), "step").unwrap_err();
    assert!(matches!(err, VizError::Json { line: 2, .. }), "{err}");
    assert!(err.to_string().starts_with("run/log.jsonl:2:"), "{err}");
    let err = parse_jsonl_series("{\"a\":1}\n{oops\n", Path::new("l"), "step").unwrap_err();
    assert!(err.to_string().contains("l:2: not JSON"), "{err}");
    let err = read_jsonl_series(Path::new("/nonexistent/log.jsonl"), "step").unwrap_err();
    assert!(err.to_string().contains("/nonexistent/log.jsonl"), "{err}");
}

#[test]
fn curves_svg_is_well_formed_with_one_polyline_per_series() {
    let series = parse_jsonl_series(LOG, Path::new("log.jsonl"), "step").unwrap();
    let path = temp_path("curves.svg");
    let options = CurveOptions {
        groups: vec![vec!["critic_loss".into(), "generator_loss".into(), "missing".into()]],
        ..CurveOptions::default()
    };
    let report = write_curves_svg(&path, &series, &options).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("well-formed SVG");
    assert_eq!(report.n_curves, 7);
    assert_eq!(report.n_panels, 6, "one group of two, five single panels");
    assert_eq!(count(&doc, "polyline", "curve"), 7);
    assert_eq!(count(&doc, "g", "panel"), 6);
    assert_eq!(count(&doc, "g", "legend"), 7);
    assert!(count(&doc, "line", "tick") >= 6 * 3, "every panel has ticks");
    let first = doc.descendants().find(|n| n.has_tag_name("polyline")).unwrap();
    assert_eq!(first.attribute("data-series"), Some("critic_loss"));
    assert_eq!(first.attribute("points").unwrap().split(' ').count(), 3);
    // Deterministic bytes.
    let again = temp_path("curves2.svg");
    write_curves_svg(&again, &series, &options).unwrap();
    assert_eq!(text, std::fs::read_to_string(&again).unwrap());
    for p in [path, again] {
        std::fs::remove_file(p).unwrap();
    }
    let empty =
        write_curves_svg(&temp_path("e.svg"), &[Series { name: "x".into(), points: vec![] }], &options);
    assert!(matches!(empty, Err(VizError::Empty(_))));
}

/// The y tick labels of every panel of the SVG at `path`.
fn y_tick_labels(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.attribute("class") == Some("panel"))
        .map(|panel| {
            panel
                .descendants()
                .filter(|n| n.has_tag_name("text") && n.attribute("text-anchor") == Some("end"))
                .filter_map(|n| n.text().map(str::to_string))
                .collect()
        })
        .collect()
}

#[test]
fn tick_labels_of_narrow_and_noisy_ranges_are_distinct() {
    let series = |name: &str, ys: [f64; 3]| Series {
        name: name.into(),
        points: ys.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect(),
    };
    let path = temp_path("narrow.svg");
    let all = [
        // Noise around a constant bone error (spread 2.5e-5 of the value): drawn as a constant.
        series("noise", [0.0047681, 0.00476822, 0.0047681]),
        // A real but narrow range whose ticks need 7 decimals.
        series("narrow", [0.001234, 0.0012345, 0.001235]),
        series("tiny", [1e-9, 2e-9, 3e-9]),
    ];
    write_curves_svg(&path, &all, &CurveOptions::default()).unwrap();
    let panels = y_tick_labels(&path);
    assert_eq!(panels.len(), 3);
    for labels in &panels {
        assert!(labels.len() >= 2, "{labels:?}");
        let mut unique = labels.clone();
        unique.dedup();
        assert_eq!(&unique, labels, "repeated tick labels");
    }
    // The noise panel is a constant with a 5 % margin, not a magnified 2.5e-5 spread.
    let values: Vec<f64> = panels[0].iter().map(|l| l.parse().unwrap()).collect();
    let spread = values.last().unwrap() - values[0];
    assert!(spread > 0.02 * 0.0047681, "{:?}", panels[0]);
    std::fs::remove_file(path).unwrap();
}

#[test]
fn ntu_pyramid_svg_has_every_level_vertex_and_edge() {
    let skeleton = Skeleton::ntu25();
    let pyramid = GraphPyramid::build(&skeleton);
    let path = temp_path("pyramid.svg");
    let report = write_pyramid_svg(
        &path,
        &pyramid,
        &skeleton,
        ntu25_rest_pose_2d().view(),
        &PyramidOptions::default(),
    )
    .unwrap();
    assert_eq!(report.vertices_per_level, vec![25, 11, 5, 1], "the CSGN paper's Table 1: 25 -> 11 -> 5 -> 1");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("well-formed SVG");
    assert_eq!(count(&doc, "circle", "vertex"), 42);
    let n_edges: usize = pyramid.levels().iter().map(|l| l.edges().len()).sum();
    assert_eq!(count(&doc, "line", "edge"), n_edges);
    assert_eq!(report.edges_per_level.iter().sum::<usize>(), n_edges);
    assert_eq!(count(&doc, "line", "context"), 4 * skeleton.edges().len());
    for (level_idx, n) in [25, 11, 5].iter().enumerate() {
        assert!(text.contains(&format!("level {level_idx}: {n} vertices")));
    }
    assert!(text.contains("level 3: 1 vertex<"));
    // Vertices of level 1 sit on their original joints' rest positions: the same x offset in level 0's
    // panel plus one panel width.
    let cx = |level: &str, joint: &str| -> f64 {
        doc.descendants()
            .filter(|n| n.has_tag_name("g") && n.attribute("data-level") == Some(level))
            .flat_map(|g| g.descendants())
            .find(|n| n.attribute("data-joint") == Some(joint))
            .and_then(|n| n.attribute("cx"))
            .unwrap()
            .parse()
            .unwrap()
    };
    let kept = pyramid.level(1).kept()[0].to_string();
    assert!((cx("1", &kept) - cx("0", &kept) - 220.0).abs() < 0.02);
}

#[test]
fn pyramid_rejects_positions_of_the_wrong_shape_or_nan() {
    let skeleton = Skeleton::ntu25();
    let pyramid = GraphPyramid::build(&skeleton);
    let path = temp_path("bad.svg");
    let wrong = Array2::<f32>::zeros((24, 2));
    let err =
        write_pyramid_svg(&path, &pyramid, &skeleton, wrong.view(), &PyramidOptions::default()).unwrap_err();
    assert!(matches!(err, VizError::Shape { .. }), "{err}");
    let mut nan = ntu25_rest_pose_2d();
    nan[[3, 1]] = f32::NAN;
    let err =
        write_pyramid_svg(&path, &pyramid, &skeleton, nan.view(), &PyramidOptions::default()).unwrap_err();
    assert!(err.to_string().contains("Head"), "{err}");
    assert!(!path.exists());
}

#[test]
fn tree_layout_puts_children_below_parents() {
    let skeleton = Skeleton::ntu25();
    let xy = tree_layout(&skeleton);
    assert_eq!(xy.shape(), &[25, 2]);
    assert!(xy.iter().all(|v| v.is_finite()));
    for &(a, b) in skeleton.edges() {
        assert!((xy[[a, 1]] - xy[[b, 1]]).abs() > 0.2, "bone ({a}, {b}) joins two depths");
    }
    // Leaves are spread: no two joints share a position.
    for a in 0..25 {
        for b in a + 1..25 {
            assert!((xy[[a, 0]] - xy[[b, 0]]).abs() + (xy[[a, 1]] - xy[[b, 1]]).abs() > 1e-4, "{a} {b}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn nice_ticks_cover_the_range_in_round_steps(lo in -1e4f64..1e4, span in 1e-3f64..1e5) {
        let hi = lo + span;
        let ticks = nice_ticks(lo, hi, 5);
        prop_assert!(ticks.len() >= 2 && ticks.len() <= 11, "{:?}", ticks);
        prop_assert!(ticks.iter().all(|t| *t >= lo - 1e-9 * span && *t <= hi + 1e-9 * span));
        let step = ticks[1] - ticks[0];
        let mantissa = step / 10f64.powf(step.log10().floor());
        prop_assert!([1.0, 2.0, 5.0, 10.0].iter().any(|m| (mantissa - m).abs() < 1e-6), "step {}", step);
    }
}
