//! `csgn tour`: the most complete pipeline that exists today, end to end on the embedded synthetic
//! NTU-25 data: graph pyramid, GP latents, the evaluation classifier, WGAN-GP training of CSGN, long
//! generation and the paper's three FID/IS protocols, against the same generator before training.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_gp::{GpPrior, GpSampler};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_metrics::train::{TrainConfig as ClassifierConfig, accuracy, centre_crops};
use csgn_metrics::{ClipDataset, EvalConfig, Report, StgcnConfig, evaluate, real_stats, train_classifier};
use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;
use csgn_train::generate::{Model, write_npy};
use csgn_train::trainer::Trainer;
use ndarray::{Array4, Axis, stack};

/// Run the whole pipeline that exists today on the embedded synthetic data and write a report.
#[derive(Debug, Args)]
#[command(long_about = "Run, end to end on the embedded synthetic NTU-25 action data (no download), \
the most complete pipeline csgn-rs has today:\n\n\
  1. the NTU-25 skeleton's graph pyramid (Figure 4), printed and written as Graphviz DOT files;\n  \
2. Gaussian-process latents of the paper's prior for a five-minute sequence;\n  \
3. the ST-GCN evaluation classifier, trained on clips the generator never sees, with its accuracy;\n  \
4. WGAN-GP training of the CSGN generator, critic and inverse network (tiny preset by default);\n  \
5. long sequences from the trained and from the untrained generator, scored with the short, \
mean-ensemble and mean-time FID and IS of the paper (equations 6 to 8).\n\n\
Everything lands in OUT (default target/tour): REPORT.md, report.json, the DOT files, the run folder \
with its checkpoints and logs, and the generated sequences as .npy. `cargo xtask reproduce`, which \
reproduces the paper's tables, is not built yet; this tour is what stands in for it.\n\n\
Examples:\n\n  csgn tour\n  csgn tour --steps 1000 --sequences 128 --frames 512 --out target/tour-long")]
pub struct TourArgs {
    /// The output folder.
    #[arg(long, value_name = "DIR", default_value = "target/tour")]
    pub out: PathBuf,
    /// Generator steps of WGAN-GP training (each with 5 critic steps).
    #[arg(long, default_value_t = 300)]
    pub steps: u64,
    /// Generated sequences N for the metrics.
    #[arg(long, default_value_t = 64)]
    pub sequences: usize,
    /// Frames per generated sequence (a multiple of 16; M = frames / 32 snippets each).
    #[arg(long, default_value_t = 256)]
    pub frames: usize,
    /// Epochs of classifier training.
    #[arg(long, default_value_t = 8)]
    pub classifier_epochs: usize,
    /// The seed every random choice flows from.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Do not draw progress bars.
    #[arg(long)]
    pub no_progress: bool,
}

const CLIP_FRAMES: usize = 44;

fn synthetic_clips(name: &str, seed: u64, n_clips: usize) -> Result<ClipDataset> {
    let generator = SynthGenerator::new(SynthConfig::default(), seed);
    let clips: Vec<_> = (0..n_clips as u64).map(|i| generator.clip_with_len(i, CLIP_FRAMES)).collect();
    Ok(ClipDataset::new(
        name,
        clips.iter().map(|c| c.data.clone()).collect(),
        clips.iter().map(|c| c.label).collect(),
        SynthAction::COUNT,
    )?)
}

fn sample_all(model: &Model, n: usize, n_frames: usize, seed: u64) -> Result<Array4<f32>> {
    let sequences: Vec<_> =
        (0..n as u64).map(|i| model.sample_one(seed, i, n_frames)).collect::<Result<Vec<_>, _>>()?;
    let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
    Ok(stack(Axis(0), &views)?)
}

fn table_row(markdown: &mut String, name: &str, report: &Report) {
    let _ = write!(markdown, "| {name} ");
    for score in &report.scores {
        let _ = write!(markdown, "| {:.2} ", score.fid);
    }
    for score in &report.scores {
        let _ = write!(markdown, "| {:.2} ", score.inception);
    }
    let _ = writeln!(markdown, "|");
}

/// Runs `csgn tour`.
pub fn run_tour(args: &TourArgs) -> Result<()> {
    if args.frames == 0 || !args.frames.is_multiple_of(32) {
        anyhow::bail!(
            "--frames must be a positive multiple of 32 (one 32-frame snippet each), got {}",
            args.frames
        );
    }
    let started = Instant::now();
    eprintln!(
        "csgn tour: `cargo xtask reproduce` (the paper's tables) is not built yet; this runs the most complete \
pipeline that exists today, on the embedded synthetic NTU-25 data. Output: {}",
        args.out.display()
    );
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut report = String::from("# csgn tour\n\n");
    let _ = writeln!(
        report,
        "The most complete pipeline of csgn-rs today, on the embedded synthetic NTU-25 data (seed {}). \
`cargo xtask reproduce`, which reproduces the paper's tables, is not built yet.\n",
        args.seed
    );

    // 1. The graph pyramid.
    let skeleton = Skeleton::ntu25();
    let pyramid = GraphPyramid::build(&skeleton);
    let dot_dir = args.out.join("pyramid");
    std::fs::create_dir_all(&dot_dir).with_context(|| format!("cannot create {}", dot_dir.display()))?;
    let sizes: Vec<String> = pyramid.sizes().iter().map(usize::to_string).collect();
    eprintln!("[1/5] graph pyramid {}", sizes.join(" -> "));
    let _ = writeln!(report, "## 1. Graph pyramid (Figure 4)\n\nNTU-25: {}.\n", sizes.join(" -> "));
    for level_idx in 0..pyramid.n_levels() {
        let level = pyramid.level(level_idx);
        let names: Vec<&str> = level.kept().iter().map(|&j| skeleton.joint_names()[j].as_str()).collect();
        let _ = writeln!(report, "- level {level_idx} ({} joints): {}", level.n_vertices(), names.join(", "));
        let path = dot_dir.join(format!("level_{level_idx}.dot"));
        std::fs::write(&path, pyramid.level_to_dot(level_idx, &skeleton))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let _ = writeln!(
        report,
        "\nGraphviz files: `pyramid/level_*.dot` (`dot -Tpng level_0.dot -o level_0.png`).\n"
    );

    // 2. GP latents for five minutes at 30 fps.
    let gp_start = Instant::now();
    let sampler = GpSampler::new(GpPrior::paper(1024));
    let latents = sampler.sample_batch(1, 9000 / 16, args.seed)?;
    let gp_seconds = gp_start.elapsed().as_secs_f64();
    eprintln!("[2/5] GP latents (1024 channels x 563 steps, paper prior) in {gp_seconds:.2} s");
    let _ = writeln!(
        report,
        "## 2. Gaussian-process latents\n\nThe paper's prior (1024 channels, sigma_c = c/1024 * 100) for a \
five-minute sequence at 30 fps: latent shape {:?}, sampled in {gp_seconds:.2} s.\n",
        latents.shape()
    );

    // 3. The evaluation classifier, on clips the generator never sees.
    eprintln!("[3/5] training the ST-GCN evaluation classifier (tiny configuration)");
    let train = synthetic_clips("synth-classifier-train", args.seed.wrapping_add(100), 600)?;
    let held_out = synthetic_clips("synth-classifier-heldout", args.seed.wrapping_add(200), 240)?;
    let classifier_config = ClassifierConfig {
        epochs: args.classifier_epochs,
        batch_size: 16,
        lr_steps: vec![args.classifier_epochs * 3 / 4],
        ..ClassifierConfig::reference(StgcnConfig::tiny(SynthAction::COUNT), args.seed)
    };
    let outcome = train_classifier(&classifier_config, &skeleton, &train, None, |epoch| {
        eprintln!("      epoch {} loss {:.4} train top-1 {:.3}", epoch.epoch, epoch.loss, epoch.train_top1);
        true
    })?;
    let classifier = outcome.classifier;
    let acc = accuracy(&classifier, &held_out, 256)?;
    eprintln!("      held-out top-1 {:.3}, top-5 {:.3}", acc.top1, acc.top5);
    let _ = writeln!(
        report,
        "## 3. Evaluation classifier\n\nST-GCN (tiny configuration), {} classes, trained on {} synthetic clips \
the generator never sees: held-out top-1 {:.1}%, top-5 {:.1}% on {} clips.\n",
        SynthAction::COUNT,
        train.len(),
        acc.top1 * 100.0,
        acc.top5 * 100.0,
        acc.n_clips
    );
    let held_views: Vec<_> = held_out.clips.iter().map(|c| c.view()).collect();
    let real = real_stats(&classifier, centre_crops(&held_views, 32)?.view(), 256)?;

    // 4. WGAN-GP training.
    let mut config = TrainConfig::example();
    config.run.name = "csgn-tiny".to_string();
    config.run.out_dir = args.out.join("runs");
    config.run.seed = args.seed;
    config.data.source =
        DataSource::Synthetic { n_clips: 512, seed: args.seed.wrapping_add(7), noise: false };
    config.training.steps = args.steps;
    let run_dir = config.run_dir();
    if run_dir.exists() {
        std::fs::remove_dir_all(&run_dir).with_context(|| format!("cannot clear {}", run_dir.display()))?;
    }
    let command: Vec<String> = std::env::args().collect();
    let mut trainer = Trainer::new(config, Some(run_dir.clone()), &command)?;
    let untrained_path = run_dir.join("untrained.npz");
    trainer.save_checkpoint_to(&untrained_path)?;
    eprintln!("[4/5] WGAN-GP training, {} generator steps (run folder {})", args.steps, run_dir.display());
    let train_start = Instant::now();
    let logs = trainer.run(!args.no_progress)?;
    let train_seconds = train_start.elapsed().as_secs_f64();
    let tail = logs.len().clamp(1, 25);
    let late_w = logs.iter().rev().take(tail).map(|l| l.wasserstein).sum::<f64>() / tail as f64;
    let early_w = logs.iter().take(tail).map(|l| l.wasserstein).sum::<f64>() / tail as f64;
    let _ = writeln!(
        report,
        "## 4. WGAN-GP training\n\nTiny preset, {} generator steps in {train_seconds:.0} s ({:.2} s/step). \
Wasserstein estimate: {early_w:.4} over the first {tail} steps, {late_w:.4} over the last {tail}. Run \
folder: `runs/csgn-tiny` (config.toml, log.jsonl, diagnostics.jsonl, checkpoints/).\n",
        args.steps,
        train_seconds / args.steps.max(1) as f64
    );

    // 5. Long generation and the three protocols.
    eprintln!("[5/5] generating {} sequences of {} frames and scoring them", args.sequences, args.frames);
    let trained = Model::load(&run_dir, None)?;
    let untrained = Model::load(&run_dir, Some(&untrained_path))?;
    let eval_config = EvalConfig::default();
    let trained_samples = sample_all(&trained, args.sequences, args.frames, args.seed)?;
    let untrained_samples = sample_all(&untrained, args.sequences, args.frames, args.seed)?;
    write_npy(&args.out.join("samples_trained.npy"), &trained_samples)?;
    let trained_report = evaluate(&classifier, &real, trained_samples.view(), &eval_config)?;
    let untrained_report = evaluate(&classifier, &real, untrained_samples.view(), &eval_config)?;
    let _ = writeln!(
        report,
        "## 5. Generation quality (FID lower is better, IS higher)\n\nN = {} sequences of {} frames, M = {} \
snippets of 32 frames each; real statistics from {} held-out clips.\n",
        args.sequences, args.frames, trained_report.n_snippets, real.n_samples
    );
    let _ = writeln!(
        report,
        "| generator | FID short | FID ensemble | FID time | IS short | IS ensemble | IS time |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|");
    table_row(&mut report, "CSGN (tiny, trained)", &trained_report);
    table_row(&mut report, "CSGN (tiny, untrained)", &untrained_report);
    let mean_fid = |r: &Report| r.scores.iter().map(|s| s.fid).sum::<f64>() / r.scores.len().max(1) as f64;
    let (trained_fid, untrained_fid) = (mean_fid(&trained_report), mean_fid(&untrained_report));
    if trained_fid < untrained_fid {
        let _ = writeln!(
            report,
            "\nTraining lowered the mean FID over the three protocols from {untrained_fid:.2} to {trained_fid:.2}."
        );
    } else {
        let _ = writeln!(
            report,
            "\nAt {} steps the trained generator does NOT yet beat the untrained one on FID (mean over the \
three protocols {trained_fid:.2} against {untrained_fid:.2}): early WGAN-GP samples \
jitter, with joint speeds well above the data's (see diagnostics.jsonl in the run folder). Train \
longer with --steps.",
            args.steps
        );
    }
    let _ = writeln!(report, "\nTotal time: {:.0} s.", started.elapsed().as_secs_f64());
    let json = serde_json::json!({
        "seed": args.seed,
        "pyramid": pyramid.sizes(),
        "classifier": { "top1": acc.top1, "top5": acc.top5, "n_clips": acc.n_clips },
        "training": { "steps": args.steps, "seconds": train_seconds, "early_wasserstein": early_w, "late_wasserstein": late_w },
        "trained": serde_json::from_str::<serde_json::Value>(&trained_report.to_json())?,
        "untrained": serde_json::from_str::<serde_json::Value>(&untrained_report.to_json())?,
    });
    let report_path = args.out.join("REPORT.md");
    std::fs::write(&report_path, &report)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    let json_path = args.out.join("report.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    println!("{report}");
    eprintln!(
        "csgn tour: done in {:.0} s; report in {}",
        started.elapsed().as_secs_f64(),
        report_path.display()
    );
    Ok(())
}
