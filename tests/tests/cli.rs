//! Every `csgn` subcommand through the program, as data: one table of happy paths on tiny data (each
//! with a line it must print) and one table of error paths (each with what its one `error:` line must
//! say). The NTU, MMD and evaluation commands run in `pipeline.rs` on committed data.

mod common;

use common::{TempDir, fails, head, npy_shape, ok, repo, tiny_config, write_config};
use csgn_train::data::DataSource;

/// A command line and a piece of text its output (standard output and error together) must hold.
struct Expect {
    line: String,
    says: &'static str,
}

fn expect(line: impl Into<String>, says: &'static str) -> Expect {
    Expect { line: line.into(), says }
}

impl Expect {
    fn args(&self) -> Vec<&str> {
        self.line.split_whitespace().collect()
    }
}

#[test]
fn every_subcommand_has_a_working_path_and_a_clear_error() {
    let tmp = TempDir::new("cli");
    let source = DataSource::Synthetic { n_clips: 32, seed: 7, noise: false };
    let config = write_config(&tmp, "tiny.toml", &tiny_config(&tmp.0, "run", source, 32, 4, 2));
    let (bvh_in, bad_npy, bad_toml) = (tmp.path("bvh"), tmp.path("bad.npy"), tmp.path("bad.toml"));
    std::fs::create_dir_all(&bvh_in).unwrap();
    let jacks = repo("crates/csgn-data/tests/data/cmu_jumping_jacks.bvh");
    std::fs::copy(&jacks, format!("{bvh_in}/jacks.bvh")).unwrap();
    std::fs::write(&bad_npy, b"garbage").unwrap();
    std::fs::write(&bad_toml, "{not toml").unwrap();
    let run = tmp.path("run");
    let p = |name: &str| tmp.path(name);

    let happy = [
        expect(format!("train --config {config} --no-progress"), "done at step 2"),
        expect(format!("resume {run} --no-progress"), "continuing"),
        expect(
            format!("sample {run} --n 2 --frames 40 --seed 1 --out {}", p("s.npy")),
            "wrote 2 sequences of 40 frames",
        ),
        expect(
            format!(
                "predict {run} --synthetic-clip 2 --synthetic-frames 32 --frames 64 --k 2 --out {}",
                p("p.npy")
            ),
            "2 continuations of 64 frames",
        ),
        expect(
            format!("complete {run} --synthetic-clip 2 --keep 0:16 --keep 48:64 --k 2 --out {}", p("c.npy")),
            "2 completions",
        ),
        expect(
            format!(
                "interpolate {run} --a-synthetic 0 --b-synthetic 1 --synthetic-frames 32 --steps 3 --out {}",
                p("i.npy")
            ),
            "3 sequences",
        ),
        expect(format!("plot curves {run} --out {}", p("curves.svg")), "curves"),
        expect(format!("plot pyramid --out {}", p("pyramid.svg")), "levels of [25, 11, 5, 1] vertices"),
        expect(
            format!("data synth --output {} --clips 4 --frames 32 --no-progress", p("synth")),
            "wrote 4 clips of 32 frames",
        ),
        expect(
            format!("data convert-bvh --input {bvh_in} --output {}", p("bvh-out")),
            "converted 1 BVH files",
        ),
        expect(format!("data inspect {}", p("s.npy")), "(N, C, T, V)"),
        expect("params", "CSGN-GC"),
        expect("baselines --preset tiny", "HP-GAN"),
        expect("--version", "0.1.0"),
    ];
    for case in &happy {
        let (stdout, stderr) = ok(&case.args());
        assert!(
            stdout.contains(case.says) || stderr.contains(case.says),
            "csgn {}: no {:?} in\n{stdout}\n{stderr}",
            case.line,
            case.says
        );
    }
    assert_eq!(npy_shape(&p("p.npy"))[1..], [3, 64, 25]);
    assert_eq!(npy_shape(&p("synth/train_data.npy")), [4, 3, 32, 25, 1]);
    assert_eq!(head(&p("pyramid.svg"), 4), b"<svg");

    let missing = p("missing");
    let errors = [
        expect(format!("train --config {config} --no-progress"), "csgn resume"),
        expect(
            format!("train --config {bad_toml} --no-progress"),
            "bad.toml: cannot parse the TOML configuration: line 1",
        ),
        expect(format!("resume {missing} --no-progress"), "holds no run (no config.toml)"),
        expect(format!("sample {missing} --out {}", p("x.npy")), "csgn train --config"),
        expect(format!("sample {run} --n 0 --out {}", p("x.npy")), "--n and --frames must be at least 1"),
        expect(format!("sample {run} --class wave --out {}", p("x.npy")), "is an unconditional model"),
        expect(
            format!(
                "predict {run} --synthetic-clip 2 --synthetic-frames 32 --frames 16 --out {}",
                p("x.npy")
            ),
            "a total length beyond them",
        ),
        expect(format!("complete {run} --synthetic-clip 2 --keep 5-9 --out {}", p("x.npy")), "START:END"),
        expect(
            format!("interpolate {missing} --a-synthetic 0 --b-synthetic 1 --out {}", p("x.npy")),
            "holds no run",
        ),
        expect(
            format!("render --input {bad_npy} --out {}", p("x.png")),
            "missing the \\x93NUMPY magic at byte 0",
        ),
        expect(format!("plot curves {missing} --out {}", p("x.svg")), "log.jsonl does not exist"),
        expect(
            format!("plot pyramid --skeleton {missing} --out {}", p("x.svg")),
            "not ntu25, ntu25-stgcn-hands, mmd46 or a readable spec file",
        ),
        expect(format!("data synth --output {} --clips 0", p("x")), "--clips and --frames must be positive"),
        expect(
            format!("data convert-ntu --input {missing} --output {} --no-progress", p("x")),
            "list directory",
        ),
        expect(
            format!(
                "data convert-mmd --model {missing}.pmd --motions {bvh_in} --out {} --no-progress",
                p("x")
            ),
            "missing.pmd",
        ),
        expect(format!("data convert-bvh --input {missing} --output {}", p("x")), "missing"),
        expect(format!("data inspect {bad_npy}"), "bad.npy: not a supported .npy file"),
        expect("baselines --preset nope", "unknown preset `nope`"),
        expect(
            format!("classifier train --data npy:{bad_npy} --out {} --no-progress", p("k.npz")),
            "expected a file named PREFIX_data.npy",
        ),
        expect(format!("eval --classifier {missing}.npz --samples {bad_npy}"), "cannot load the classifier"),
        expect(
            format!("export --to vmd --input {bad_npy} --model {missing}.pmd --out {}", p("x")),
            "missing.pmd",
        ),
    ];
    for case in &errors {
        let error = fails(&case.args());
        assert!(error.contains(case.says), "csgn {}: no {:?} in {error:?}", case.line, case.says);
    }
    // The partial outputs of failed commands are not left behind.
    for name in ["x.npy", "x.png", "x.svg", "k.npz"] {
        assert!(!tmp.0.join(name).exists(), "{name} was written by a failed command");
    }
}

#[test]
fn a_conditional_run_samples_a_class_and_follows_a_script() {
    let tmp = TempDir::new("cli-conditional");
    let source = DataSource::SyntheticLong { n_clips: 16, seed: 7, noise: false, choreography_frames: 256 };
    let mut config = tiny_config(&tmp.0, "run", source, 32, 4, 2);
    config.model.classes = Some(12);
    let config = write_config(&tmp, "conditional.toml", &config);
    let run = tmp.path("run");
    ok(&["train", "--config", &config, "--no-progress"]);

    let waves = tmp.path("waves.npy");
    let (_, said) = ok(&["sample", &run, "--class", "wave", "--n", "3", "--frames", "40", "--out", &waves]);
    assert!(said.contains("wrote 3 sequences of 40 frames"), "{said}");
    assert_eq!(npy_shape(&waves), [3, 3, 40, 25]);
    assert_eq!(std::fs::read_to_string(tmp.path("waves.labels.txt")).unwrap(), "wave\nwave\nwave\n");

    let scripted = tmp.path("scripted.npy");
    let script = "wave:1s,squat:20,jump:0.5s";
    let (_, said) = ok(&["sample", &run, "--script", script, "--n", "2", "--fps", "30", "--out", &scripted]);
    assert!(said.contains("wrote 2 sequences of 65 frames"), "{said}");
    assert_eq!(npy_shape(&scripted), [2, 3, 65, 25]);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path("scripted.script.json")).unwrap()).unwrap();
    let starts: Vec<u64> =
        record["segments"].as_array().unwrap().iter().map(|s| s["start"].as_u64().unwrap()).collect();
    assert_eq!(starts, [0, 30, 50]);
    // The player names every frame's current action, the strip each class sequence's class.
    let page = tmp.path("scripted.html");
    ok(&["render", "--input", &scripted, "--n", "1", "--out", &page]);
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("\"frame_labels\":[\"wave\""), "the page holds the frame labels");
    assert!(html.contains("\"jump\"]"), "the last frames are jumps");
    let (said, _) = ok(&["render", "--input", &waves, "--n", "3", "--out", &tmp.path("waves.png")]);
    assert!(said.contains("3 rows"), "{said}");

    let error = fails(&["sample", &run, "--script", "wave:1s,fly:2s", "--out", &tmp.path("x.npy")]);
    assert!(error.contains("unknown class \"fly\""), "{error}");
    assert!(!std::path::Path::new(&tmp.path("x.npy")).exists(), "a refused script leaves no output");
}
