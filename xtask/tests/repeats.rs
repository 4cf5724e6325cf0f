//! `--repeats K` at the plan level (nothing is trained): every generator row gets K runs with distinct
//! seeds and cache hashes, repeat 0 is exactly the single-repeat run, the classifier is shared, and the
//! plan printout and estimate count the repeats.

use std::collections::HashSet;
use std::path::PathBuf;

use xtask::options::{ReproduceOptions, Scale};
use xtask::plan::{RowSource, RunKind, RunSpec, repeat_seed};

fn out_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xtask-repeats-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn options(scale: Scale, out: &std::path::Path, repeats: usize) -> ReproduceOptions {
    let mut options = ReproduceOptions::new(scale, out.to_path_buf());
    options.repeats = repeats;
    options.progress = false;
    options
}

/// The run's configuration with its seed and folder name set to those of `like`: equal to `like`'s
/// configuration exactly when the two runs differ in nothing but the seed.
fn reseeded(spec: &RunSpec, like: &RunSpec) -> RunKind {
    let mut kind = spec.kind.clone();
    match (&mut kind, &like.kind) {
        (RunKind::Csgn(config), RunKind::Csgn(other)) => {
            config.run.seed = other.run.seed;
            config.run.name = other.run.name.clone();
        }
        (RunKind::Baseline(config), RunKind::Baseline(other)) => {
            config.run.seed = other.run.seed;
            config.run.name = other.run.name.clone();
        }
        _ => panic!("{} and {} are different kinds of run", spec.slug, like.slug),
    }
    kind
}

#[test]
fn every_generator_row_has_k_runs_and_repeat_0_is_the_single_run() {
    let out = out_dir("plan");
    // The default scale plans every row of every table.
    let single = xtask::setup(&options(Scale::Default, &out, 1), &out).unwrap();
    let repeated = xtask::setup(&options(Scale::Default, &out, 3), &out).unwrap();
    let (one, three) = (&single.plan, &repeated.plan);
    assert_eq!(one.repeats(), 1);
    assert_eq!(three.repeats(), 3);
    assert_eq!(three.train_seeds, vec![1, 1001, 2001]);
    assert_eq!(three.sample_seeds(), vec![501, 1501, 2501]);
    assert_eq!(three.train_seeds, (0..3).map(|r| repeat_seed(1, r)).collect::<Vec<_>>());

    // Repeat 0's runs are the single-repeat runs, in the same order, with the same hashes; the other
    // repeats add as many again each.
    assert_eq!(three.runs.len(), 3 * one.runs.len());
    assert_eq!(&three.runs[..one.runs.len()], &one.runs[..]);
    let hashes: HashSet<&str> = three.runs.iter().map(|r| r.hash.as_str()).collect();
    assert_eq!(hashes.len(), three.runs.len(), "every run has its own cache hash");
    let folders: HashSet<String> = three.runs.iter().map(RunSpec::folder_name).collect();
    assert_eq!(folders.len(), three.runs.len(), "every run has its own folder");

    assert_eq!(three.rows.len(), one.rows.len());
    let mut generator_rows = 0;
    for (row1, row3) in one.rows.iter().zip(&three.rows) {
        assert_eq!((row1.table, &row1.group, &row1.label), (row3.table, &row3.group, &row3.label));
        assert_eq!(std::mem::discriminant(&row1.source), std::mem::discriminant(&row3.source));
        if matches!(row1.source, RowSource::Missing(_)) {
            assert!(row3.source.runs().is_empty());
            continue;
        }
        generator_rows += 1;
        let name = format!("{} {}", row1.table, row1.label);
        assert_eq!(row1.source.runs().len(), 1, "{name}");
        assert_eq!(row3.source.runs().len(), 3, "{name}");
        let specs: Vec<&RunSpec> = row3.source.runs().iter().map(|&i| &three.runs[i]).collect();
        let first = &one.runs[row1.source.runs()[0]];
        assert_eq!(specs[0], first, "{name}: repeat 0 is the single-repeat run");
        assert_eq!(specs[0].hash, first.hash);
        let seeds: Vec<u64> = specs.iter().map(|s| s.seed()).collect();
        assert_eq!(seeds, three.train_seeds, "{name}");
        let row_hashes: HashSet<&str> = specs.iter().map(|s| s.hash.as_str()).collect();
        assert_eq!(row_hashes.len(), 3, "{name}: three distinct cache hashes");
        for (repeat, spec) in specs.iter().enumerate() {
            assert_eq!(spec.repeat, repeat, "{name}");
            assert_eq!(spec.slug, first.slug, "{name}");
            assert_eq!(spec.steps(), first.steps(), "{name}");
            assert_eq!(reseeded(spec, first), first.kind, "{name}: repeat {repeat} differs only in its seed");
        }
    }
    // Table 2 (CSGN, four baselines, untrained), Table 3 (ten priors), Table 4 (six designs), the
    // conditional table (two critics, conditional batch norm, and it with 8x windows and 6x steps).
    assert_eq!(generator_rows, 6 + 10 + 6 + 4);

    // One classifier and one data set for every repeat.
    assert_eq!(repeated.classifier, single.classifier);
    assert_eq!(repeated.data.key, single.data.key);
    assert_eq!(repeated.base, single.base);

    // The estimate and the evaluation count cover every repeat.
    let (estimate1, estimate3) =
        (xtask::estimate(one, false).unwrap(), xtask::estimate(three, false).unwrap());
    assert_eq!(three.n_evaluations(), 3 * one.n_evaluations());
    let training = |plan: &xtask::plan::Plan, e: &xtask::Estimate| -> f64 {
        plan.runs.iter().zip(&e.step_seconds).map(|(r, s)| r.steps() as f64 * s).sum()
    };
    assert!((training(three, &estimate3) - 3.0 * training(one, &estimate1)).abs() < 1e-6);
    let fixed = estimate1.classifier_seconds + estimate1.params_seconds;
    let expected = fixed + 3.0 * (estimate1.total(one) - fixed);
    assert!((estimate3.total(three) - expected).abs() < 1e-6, "{} vs {expected}", estimate3.total(three));

    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn dry_run_prints_the_repeats_and_labels_runs_by_seed() {
    let out = out_dir("dry");
    let mut opts = options(Scale::Quick, &out, 3);
    opts.dry_run = true;
    let outcome = xtask::reproduce(&opts).unwrap();
    assert!(!outcome.complete);
    let text = &outcome.plan_text;
    assert!(
        text.contains(
            "repeats: K = 3 training run(s) per generator row (training seeds 1, 1001, 2001; sampling \
                       seeds 501, 1501, 2501)"
        ),
        "{text}"
    );
    assert!(text.contains("evaluation classifier (one for all rows and repeats)"), "{text}");
    let setup = xtask::setup(&opts, &out).unwrap();
    let n_runs = setup.plan.runs.len();
    assert_eq!(outcome.n_runs, n_runs);
    assert!(text.contains(&format!("evaluations: {} (", setup.plan.n_evaluations())), "{text}");
    for (idx, spec) in setup.plan.runs.iter().enumerate() {
        let expected = format!(
            "run {}/{n_runs} {} (seed {}/3: {})",
            idx + 1,
            spec.folder_name(),
            spec.repeat + 1,
            spec.seed()
        );
        assert!(text.contains(&expected), "{expected} not in {text}");
        assert_eq!(
            xtask::run_label(&setup.plan, idx),
            format!("run {}/{n_runs} {} seed {}/3", idx + 1, spec.slug, spec.repeat + 1)
        );
    }
    let written = std::fs::read_to_string(outcome.out.join("PLAN.txt")).unwrap();
    assert_eq!(&written, text);
    // A single repeat keeps today's labels.
    let single = xtask::setup(&options(Scale::Quick, &out, 1), &out).unwrap();
    assert_eq!(
        xtask::run_label(&single.plan, 0),
        format!("run 1/{} {}", single.plan.runs.len(), single.plan.runs[0].slug)
    );
    // Zero repeats is refused with a clear error.
    let err = xtask::setup(&options(Scale::Quick, &out, 0), &out).unwrap_err();
    assert!(format!("{err:#}").contains("--repeats"), "{err:#}");
    let _ = std::fs::remove_dir_all(&out);
}
