//! `csgn classifier train` and `csgn eval`, run as the binary on tiny synthetic data: the success path
//! (table, JSON, cached real statistics) and every error path with its message.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use common::{TempDir, csgn};
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use ndarray::{Array3, Array4, Axis, stack};

fn text(output: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// One tiny classifier for all tests, trained once through the command line.
fn classifier() -> &'static Path {
    static CLASSIFIER: OnceLock<(TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = CLASSIFIER.get_or_init(|| {
        let dir = TempDir::new("eval-cli-classifier");
        let ck = dir.0.join("classifier.npz");
        let output = csgn(&[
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
            "2",
            "--batch-size",
            "8",
            "--seed",
            "3",
            "--out",
            ck.to_str().unwrap(),
            "--no-progress",
        ]);
        let (stdout, stderr) = text(&output);
        assert!(output.status.success(), "classifier train failed:\n{stdout}\n{stderr}");
        assert!(stdout.contains("held-out top-1"), "{stdout}");
        assert!(stdout.contains("top-5"), "{stdout}");
        (dir, ck)
    });
    path
}

/// Synthetic sequences `(N, 3, T, 25)` in metres.
fn synthetic_samples(n: usize, n_frames: usize, seed: u64) -> Array4<f32> {
    let generator = SynthGenerator::new(SynthConfig::default(), seed);
    let clips: Vec<_> = (0..n as u64).map(|i| generator.clip_with_len(i, n_frames).data).collect();
    let views: Vec<_> = clips.iter().map(|c| c.view()).collect();
    stack(Axis(0), &views).unwrap()
}

fn write_samples(dir: &Path, name: &str, samples: &Array4<f32>) -> PathBuf {
    let path = dir.join(name);
    let values: Vec<f32> = samples.iter().copied().collect();
    csgn_data::npy::write_npy(&path, samples.shape(), &values).unwrap();
    path
}

#[test]
fn classifier_train_writes_a_checkpoint_and_its_info() {
    let ck = classifier();
    let loaded = csgn_metrics::StgcnClassifier::load(ck).unwrap();
    assert_eq!((loaded.n_joints(), loaded.config().in_channels), (25, 3));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", ck.display())).unwrap()).unwrap();
    assert_eq!(info["data"], "synthetic");
    assert_eq!(info["n_classes"], 12);
    assert_eq!(info["train_clips"], 48);
    assert_eq!(info["held_out"]["n_clips"], 24);
    assert_eq!(info["fingerprint"], loaded.fingerprint());
    let top1 = info["held_out"]["top1"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&top1));
}

#[test]
fn eval_prints_the_table_and_writes_json() {
    let ck = classifier();
    let dir = TempDir::new("eval-cli-ok");
    let samples = write_samples(&dir.0, "samples.npy", &synthetic_samples(6, 96, 11));
    let json = dir.0.join("report.json");
    let cache = dir.0.join("cache");
    let args = [
        "eval",
        "--classifier",
        ck.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
        "--protocol",
        "short,ensemble,time",
        "--json",
        json.to_str().unwrap(),
        "--cache-dir",
        cache.to_str().unwrap(),
        "--name",
        "synthetic-real",
    ];
    let output = csgn(&args);
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "eval failed:\n{stdout}\n{stderr}");
    for column in ["Method", "FID Short", "FID Ensemble", "FID Time", "IS Short", "IS Ensemble", "IS Time"] {
        assert!(stdout.contains(column), "no column {column}:\n{stdout}");
    }
    assert!(stdout.contains("| synthetic-real |"), "{stdout}");
    assert!(stdout.contains("M = 3 snippets"), "{stdout}");
    assert!(!stderr.contains("cached"), "the first run computes the statistics: {stderr}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["n_sequences"], 6);
    assert_eq!(report["n_snippets"], 3);
    let scores = report["scores"].as_array().unwrap();
    assert_eq!(scores.len(), 3);
    for score in scores {
        let fid = score["fid"].as_f64().unwrap();
        let inception = score["inception"].as_f64().unwrap();
        assert!(fid.is_finite() && fid >= 0.0, "{score}");
        assert!((1.0..=12.0 + 1e-9).contains(&inception), "{score}");
    }
    // The real statistics are cached: a second run reads them and gives the same numbers.
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 1);
    let again = csgn(&args);
    let (stdout_again, stderr_again) = text(&again);
    assert!(again.status.success(), "{stderr_again}");
    assert!(stderr_again.contains("cached"), "{stderr_again}");
    assert_eq!(stdout_again, stdout);

    // Only the short protocol, with overlapping snippets.
    let output = csgn(&[
        "eval",
        "--classifier",
        ck.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
        "--protocol",
        "short",
        "--snippet-stride",
        "16",
        "--cache-dir",
        cache.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "{stderr}");
    assert!(stdout.contains("| samples | "), "{stdout}");
    assert!(stdout.contains("stride 16"), "{stdout}");
    assert!(stdout.contains("M = 5 snippets"), "{stdout}");
}

fn eval_error(samples: &Path, extra: &[&str]) -> String {
    let ck = classifier();
    let mut args = vec!["eval", "--classifier", ck.to_str().unwrap(), "--samples", samples.to_str().unwrap()];
    args.extend_from_slice(extra);
    let output = csgn(&args);
    let (stdout, stderr) = text(&output);
    assert!(!output.status.success(), "eval should fail:\n{stdout}\n{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    stderr
}

/// Bad samples files, as data: the file written (or `None` for a missing one), extra arguments, and
/// what the error must name.
#[test]
fn eval_names_the_file_and_the_problem_of_bad_samples() {
    let dir = TempDir::new("eval-cli-bad-samples");
    let samples = synthetic_samples(4, 64, 1);
    let twenty = samples.slice(ndarray::s![.., .., .., ..20]).to_owned();
    type Case<'a> = (&'a str, Option<Array4<f32>>, &'a [&'a str]);
    let cases: [Case; 4] = [
        ("twenty_joints.npy", Some(twenty), &["[4, 3, 64, 20]", "(N, 3, T >= 32, 25)", "classifier.npz"]),
        (
            "quaternions.npy",
            Some(Array4::from_elem((3, 4, 64, 25), 0.5)),
            &["[3, 4, 64, 25]", "(N, 3, T >= 32, 25)"],
        ),
        ("short.npy", Some(synthetic_samples(4, 16, 1)), &["16 frames", "32-frame snippet"]),
        ("no_such_samples.npy", None, &["does not exist"]),
    ];
    for (name, array, expected) in cases {
        let path = match array {
            Some(array) => write_samples(&dir.0, name, &array),
            None => dir.0.join(name),
        };
        let message = eval_error(&path, &[]);
        assert!(message.contains(name), "{message}");
        for part in expected {
            assert!(message.contains(part), "{name}: `{part}` missing from {message}");
        }
    }
}

#[test]
fn eval_rejects_another_skeleton_and_unknown_protocols() {
    let dir = TempDir::new("eval-cli-skeleton");
    let path = write_samples(&dir.0, "samples.npy", &synthetic_samples(4, 64, 1));
    let message = eval_error(&path, &["--skeleton", "mmd46"]);
    assert!(message.contains("skeleton mmd46 does not match"), "{message}");
    assert!(message.contains("\"mmd46\" with 46"), "{message}");
    let message = eval_error(&path, &["--protocol", "short,forever"]);
    assert!(message.contains("forever"), "{message}");
}

#[test]
fn eval_names_a_missing_classifier() {
    let dir = TempDir::new("eval-cli-no-classifier");
    let path = write_samples(&dir.0, "samples.npy", &synthetic_samples(4, 64, 1));
    let missing = dir.0.join("missing.ck");
    let output =
        csgn(&["eval", "--classifier", missing.to_str().unwrap(), "--samples", path.to_str().unwrap()]);
    let (_, stderr) = text(&output);
    assert!(!output.status.success());
    assert!(stderr.contains("cannot load the classifier") && stderr.contains("missing.ck"), "{stderr}");
}

#[test]
fn eval_reads_the_data_from_the_checkpoint_and_names_the_old_format() {
    let dir = TempDir::new("eval-cli-moved");
    // The checkpoint alone, without CK.json beside it: the data and split are recorded inside it.
    let moved = dir.0.join("moved.npz");
    std::fs::copy(classifier(), &moved).unwrap();
    let samples = write_samples(&dir.0, "samples.npy", &synthetic_samples(4, 64, 12));
    let cache = dir.0.join("cache");
    let output = csgn(&[
        "eval",
        "--classifier",
        moved.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
        "--cache-dir",
        cache.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "eval failed:\n{stdout}\n{stderr}");
    assert!(stderr.contains("real statistics of synthetic"), "{stderr}");
    // A classifier file of the retired binary format: one line saying what to do.
    let old = dir.0.join("old.clf");
    std::fs::write(&old, b"CSGNCLF1\x10\0\0\0\0\0\0\0{\"config\": null}").unwrap();
    let output =
        csgn(&["eval", "--classifier", old.to_str().unwrap(), "--samples", samples.to_str().unwrap()]);
    let (_, stderr) = text(&output);
    assert!(!output.status.success());
    assert!(
        stderr.contains("old.clf") && stderr.contains("CSGNCLF1") && stderr.contains("csgn classifier train"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

/// The stdout of a successful `csgn eval` of `samples` (named `name`), and its stderr.
fn eval_ok(samples: &Path, name: &str, cache: &Path) -> (String, String) {
    let ck = classifier();
    let output = csgn(&[
        "eval",
        "--classifier",
        ck.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
        "--cache-dir",
        cache.to_str().unwrap(),
        "--name",
        name,
    ]);
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "eval failed:\n{stdout}\n{stderr}");
    (stdout, stderr)
}

#[test]
fn eval_reads_float64_and_the_convert_ntu_layout() {
    let dir = TempDir::new("eval-cli-layouts");
    let cache = dir.0.join("cache");
    let samples = synthetic_samples(4, 120, 5);
    // The sequences as ST-GCN's (N, C, T, V, M) layout: body 0 holds 120, 110, 96 and 20 valid
    // frames, then zeros; body 1 is empty. The 20-frame sample is shorter than a snippet and left out;
    // the others are cut to 96 frames (three snippets).
    let valid = [120, 110, 96, 20];
    let padded = ndarray::Array5::from_shape_fn((4, 3, 128, 25, 2), |(n, c, t, v, m)| {
        if m == 0 && t < valid[n] { samples[[n, c, t, v]] } else { 0.0 }
    });
    let five = dir.0.join("five.npy");
    let values: Vec<f32> = padded.iter().copied().collect();
    csgn_data::npy::write_npy(&five, padded.shape(), &values).unwrap();
    let (stdout_five, stderr) = eval_ok(&five, "x", &cache);
    assert!(
        stderr.contains("scoring body 0 of 3 samples, zero padding removed and cut to 96 frames each (1 samples shorter than 32 frames left out)"),
        "{stderr}"
    );
    let cut = samples.slice(ndarray::s![..3, .., ..96, ..]).to_owned();
    let four = write_samples(&dir.0, "four.npy", &cut);
    let (stdout_four, _) = eval_ok(&four, "x", &cache);
    assert_eq!(stdout_five, stdout_four);
    // The same sequences in float64 score the same.
    let wide = dir.0.join("wide.npy");
    {
        use npyz::WriterBuilder;
        let shape: Vec<u64> = cut.shape().iter().map(|&d| d as u64).collect();
        let file = std::io::BufWriter::new(std::fs::File::create(&wide).unwrap());
        let mut writer =
            npyz::WriteOptions::<f64>::new().default_dtype().shape(&shape).writer(file).begin_nd().unwrap();
        writer.extend(cut.iter().map(|&v| f64::from(v))).unwrap();
        writer.finish().unwrap();
    }
    let (stdout_wide, _) = eval_ok(&wide, "x", &cache);
    assert_eq!(stdout_wide, stdout_four);
}

/// Writes integer labels as an int64 `.npy`.
fn write_int_labels(path: &Path, labels: &[i64]) {
    use npyz::WriterBuilder;
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = npyz::WriteOptions::<i64>::new()
        .default_dtype()
        .shape(&[labels.len() as u64])
        .writer(file)
        .begin_nd()
        .unwrap();
    writer.extend(labels.iter().copied()).unwrap();
    writer.finish().unwrap();
}

#[test]
fn eval_with_labels_adds_the_conditional_metrics_and_their_real_reference() {
    let ck = classifier();
    let dir = TempDir::new("eval-cli-labels");
    // Synthetic clip i shows action i: wave, walk_in_place, squat, jump, punch, kick.
    let samples = write_samples(&dir.0, "samples.npy", &synthetic_samples(6, 96, 11));
    let text_labels = dir.0.join("labels.txt");
    std::fs::write(&text_labels, "wave\n1\nSQUAT\n\njump\n4\nkick\n").unwrap();
    let npy_labels = dir.0.join("labels.npy");
    write_int_labels(&npy_labels, &[0, 1, 2, 3, 4, 5]);
    let cache = dir.0.join("cache");
    let run = |labels: &Path, json: &Path| {
        let output = csgn(&[
            "eval",
            "--classifier",
            ck.to_str().unwrap(),
            "--samples",
            samples.to_str().unwrap(),
            "--labels",
            labels.to_str().unwrap(),
            "--cache-dir",
            cache.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
            "--name",
            "labelled",
        ]);
        let (stdout, stderr) = text(&output);
        assert!(output.status.success(), "eval --labels failed:\n{stdout}\n{stderr}");
        (stdout, stderr)
    };
    let (stdout, stderr) = run(&text_labels, &dir.0.join("text.json"));
    assert!(stdout.contains("| labelled | "), "{stdout}");
    assert!(stdout.contains("| Labelled | Top-1 | Top-5 | Diversity (pairs)"), "{stdout}");
    assert!(stdout.contains("| real (held-out) | "), "{stdout}");
    assert!(stdout.contains("| Class | FID | Generated | Real |"), "{stdout}");
    assert!(stderr.contains("labelled metrics over 18 snippets of 6 sequences"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("text.json")).unwrap()).unwrap();
    let conditional = &report["conditional"];
    assert_eq!(conditional["class_names"][0], "wave");
    let generated = &conditional["generated"];
    // Six sequences of three snippets: 18 rows, fewer than the 200 pairs asked for.
    assert_eq!(generated["n_samples"], 18);
    assert_eq!(generated["diversity"]["pairs"], 18);
    assert_eq!(generated["diversity"]["requested_pairs"], 200);
    // Each sequence's three snippets form its class: 3 pairs in each of the 6 classes, 6 left out.
    let classes = generated["multimodality"]["classes"].as_array().unwrap();
    assert_eq!(classes.len(), 6);
    assert!(classes.iter().all(|c| c["pairs"] == 3), "{classes:?}");
    assert_eq!(generated["multimodality"]["skipped_classes"].as_array().unwrap().len(), 6);
    for field in ["top1", "top5"] {
        let value = generated["accuracy"][field].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&value), "{field} {value}");
    }
    assert!(generated["fid_per_class"]["classes"].as_array().is_some_and(|c| !c.is_empty()), "{generated}");
    let real = &conditional["real"];
    assert!(real["diversity"]["value"].as_f64().unwrap() > 0.0, "{real}");
    assert!(real["fid_per_class"].is_null(), "{real}");
    // The same labels as an int64 .npy give the same report.
    let (stdout_npy, _) = run(&npy_labels, &dir.0.join("npy.json"));
    assert_eq!(stdout_npy, stdout);
}

#[test]
fn eval_names_the_labels_file_and_line_of_bad_labels() {
    let dir = TempDir::new("eval-cli-bad-labels");
    let samples = write_samples(&dir.0, "samples.npy", &synthetic_samples(4, 64, 1));
    let cases: [(&str, &str, &[&str]); 3] = [
        ("short.txt", "wave\n1\n2\n", &["short.txt: 3 labels for the 4 sequences of", "samples.npy"]),
        (
            "misspelt.txt",
            "wave\n1\nwavee\n3\n",
            &["misspelt.txt: line 3: unknown class \"wavee\"", "walk_in_place"],
        ),
        (
            "range.txt",
            "0\n1\n12\n3\n",
            &["range.txt: line 3: class 12 is not below the classifier's 12 classes"],
        ),
    ];
    for (name, contents, expected) in cases {
        let path = dir.0.join(name);
        std::fs::write(&path, contents).unwrap();
        let message = eval_error(&samples, &["--labels", path.to_str().unwrap()]);
        assert_eq!(message.trim().lines().count(), 1, "{message}");
        for part in expected {
            assert!(message.contains(part), "{name}: `{part}` missing from {message}");
        }
    }
    // A NaN in a float .npy of labels names the entry.
    let nan = dir.0.join("nan.npy");
    csgn_data::npy::write_npy(&nan, &[4], &[0.0, f32::NAN, 2.0, 3.0]).unwrap();
    let message = eval_error(&samples, &["--labels", nan.to_str().unwrap()]);
    assert!(message.contains("nan.npy: entry 1 is NaN, not a class index"), "{message}");
}

#[test]
fn eval_with_a_script_scores_every_segment_and_the_transitions() {
    let ck = classifier();
    let dir = TempDir::new("eval-cli-script");
    // Real clips of three actions back to back: wave (0), squat (2), jump (3), 64 frames each.
    let generator = SynthGenerator::new(SynthConfig::default(), 21);
    let sequences: Vec<Array3<f32>> = (0..4u64)
        .map(|i| {
            let parts: Vec<Array3<f32>> = [SynthAction::Wave, SynthAction::Squat, SynthAction::Jump]
                .iter()
                .map(|&action| generator.clip_of(action, i, 64).data)
                .collect();
            let views: Vec<_> = parts.iter().map(|p| p.view()).collect();
            ndarray::concatenate(Axis(1), &views).unwrap()
        })
        .collect();
    let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
    let samples = write_samples(&dir.0, "scripted.npy", &stack(Axis(0), &views).unwrap());
    let script = dir.0.join("scripted.script.json");
    let record = serde_json::json!({"segments": [
        {"class": "wave", "label": 0, "start": 0, "frames": 64},
        {"class": "squat", "label": 2, "start": 64, "frames": 64},
        {"class": "jump", "label": 3, "start": 128, "frames": 64},
    ], "blend_steps": 0, "fps": 30.0});
    std::fs::write(&script, record.to_string()).unwrap();
    let json = dir.0.join("report.json");
    let output = csgn(&[
        "eval",
        "--classifier",
        ck.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
        "--script",
        script.to_str().unwrap(),
        "--snippet-stride",
        "8",
        "--blend-margin",
        "8",
        "--cache-dir",
        dir.0.join("cache").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "eval --script failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("| Scripted | Segments correct | Per-segment accuracy"), "{stdout}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let scored = &report["script"];
    // Every segment of every sequence holds whole snippets: 4 sequences x 3 segments scored.
    assert_eq!(scored["scored"], 12, "{scored}");
    let per_sequence = scored["sequences"].as_array().unwrap();
    assert_eq!(per_sequence.len(), 4);
    // Segment 2 (frames 64..128, 8 frames of margin at both ends) holds the 32-frame snippets
    // starting at 72, 80, 88: three votes.
    assert_eq!(per_sequence[0]["segments"][1]["snippets"], 3, "{}", per_sequence[0]);
    let correct = scored["correct"].as_u64().unwrap();
    let fraction = scored["fraction"].as_f64().unwrap();
    assert!((fraction - correct as f64 / 12.0).abs() < 1e-12);
    // Real clips cut together jump at the cuts: the boundaries move more than the real clips do.
    assert!(scored["smoothness"]["ratio"].as_f64().unwrap() > 1.0, "{scored}");

    // A script that does not cover the samples is named.
    let short = dir.0.join("short.script.json");
    std::fs::write(&short, r#"{"segments": [{"label": 0, "start": 0, "frames": 100}]}"#).unwrap();
    let error = eval_error(&samples, &["--script", short.to_str().unwrap()]);
    assert!(
        error.contains("short.script.json") && error.contains("covers 100 frames, the samples have 192"),
        "{error}"
    );
}
