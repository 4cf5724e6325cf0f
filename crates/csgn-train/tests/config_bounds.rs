//! Regression tests of issue 20's configuration reproducers: sizes refused by a memory estimate
//! before anything is allocated, and malformed values refused naming the field.

use std::path::Path;
use std::time::Instant;

use csgn_train::config::{EXAMPLE_CONFIG, MemoryEstimate, TrainConfig};

fn refused(text: &str) -> String {
    match TrainConfig::from_toml_str(text, Path::new("bad.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn example_with(from: &str, to: &str) -> String {
    assert!(EXAMPLE_CONFIG.contains(from), "the example holds `{from}`");
    EXAMPLE_CONFIG.replace(from, to)
}

#[test]
fn huge_sizes_are_refused_by_the_memory_estimate_naming_the_field() {
    let cases = [
        ("preset = \"tiny\"", "preset = \"tiny\"\nchannels = [100000, 16, 12, 8, 8]", "model.channels"),
        ("preset = \"tiny\"", "preset = \"tiny\"\nlatent_channels = 2000000000", "model.latent_channels"),
        ("preset = \"tiny\"", "preset = \"tiny\"\ntemporal_kernel = 1000000001", "model.temporal_kernel"),
        (
            "preset = \"tiny\"",
            "preset = \"tiny\"\ncritic_channels = [16, 16, 24, 32, 3000000]",
            "model.critic_channels",
        ),
        ("n_clips = 512", "n_clips = 100000000000", "data.n_clips"),
        ("batch_size = 16", "batch_size = 100000000", "training.batch_size"),
    ];
    for (from, to, field) in cases {
        let start = Instant::now();
        let message = refused(&example_with(from, to));
        assert!(message.contains(&format!("config field `{field}`")), "`{to}`: {message}");
        assert!(message.contains("would need about") && message.contains("GB"), "`{to}`: {message}");
        assert!(!message.contains('\n'), "one line: {message}");
        assert!(start.elapsed().as_secs_f64() < 1.0, "refused before any work");
    }
    // A sequence length that used to hang is refused at once.
    let start = Instant::now();
    let message = refused(&example_with("seq_len = 32", "seq_len = 1600000"));
    assert!(message.contains("data.seq_len"), "{message}");
    assert!(start.elapsed().as_secs_f64() < 1.0);
    // The paper's own model passes the estimate.
    let paper = example_with("preset = \"tiny\"", "preset = \"paper-ntu\"")
        .replace("batch_size = 16", "batch_size = 64")
        .replace("seq_len = 32", "seq_len = 64");
    let config =
        TrainConfig::from_toml_str(&paper, Path::new("paper.toml")).expect("the paper's model is accepted");
    let model = config.model.resolve().unwrap();
    let estimate = MemoryEstimate::of(&config, &model, 25);
    assert!(estimate.total() < 20e9, "{estimate:?}");
}

#[test]
fn betas_steps_and_run_names_are_checked() {
    for (from, to, field) in [
        ("betas = [0.5, 0.999]", "betas = [0.5, 0.9, 0.1]", "training.betas"),
        ("betas = [0.5, 0.999]", "betas = [0.5]", "training.betas"),
        ("betas = [0.5, 0.999]", "betas = [0.5, 1.0]", "training.betas"),
        ("betas = [0.5, 0.999]", "betas = [-0.1, 0.9]", "training.betas"),
        ("steps = 300", "steps = 0", "training.steps"),
        ("name = \"tiny-synthetic\"", "name = \"..\"", "run.name"),
        ("name = \"tiny-synthetic\"", "name = \".\"", "run.name"),
        ("name = \"tiny-synthetic\"", "name = \"\"", "run.name"),
        ("name = \"tiny-synthetic\"", "name = \"a/b\"", "run.name"),
        ("name = \"tiny-synthetic\"", "name = \"a\\\\b\"", "run.name"),
    ] {
        let message = refused(&example_with(from, to));
        assert!(message.contains(field), "`{to}`: {message}");
        assert!(!message.contains('\n'), "one line: {message}");
    }
    // The file and line are named for a parse error.
    let message = refused(&example_with("betas = [0.5, 0.999]", "betas = [0.5, 0.9, 0.1]"));
    assert!(message.starts_with("bad.toml: ") && message.contains("line "), "{message}");
}

#[test]
fn every_built_in_skeleton_has_one_lookup_and_an_unknown_name_is_named() {
    for name in csgn_train::config::SKELETON_NAMES {
        let skeleton = csgn_train::config::skeleton_by_name(name).expect(name);
        assert!(skeleton.n_joints() >= 25, "{name}");
    }
    assert_eq!(csgn_train::config::skeleton_by_name("mmd46").unwrap().n_joints(), 46);
    let error = csgn_train::config::skeleton_by_name("no-such-skeleton").unwrap_err().to_string();
    assert!(error.contains("no-such-skeleton"), "{error}");
}
