//! Trains an ST-GCN classifier on the synthetic NTU-25 dataset and reports held-out accuracy, then
//! optionally saves a checkpoint.
//!
//! ```text
//! cargo run --release -p csgn-metrics --example train_synth -- tiny 10 600 240 [out.npz]
//! ```
//! Arguments: configuration (`full`, `small`, `tiny`), epochs, training clips, held-out clips, and an
//! optional checkpoint path. Clips are 44 frames; training uses random 32-frame crops, held-out
//! accuracy centre crops. Held-out clips come from another seed (other bodies, views and speeds).

use std::time::Instant;

use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_graph::Skeleton;
use csgn_metrics::{ClipDataset, StgcnConfig, TrainConfig, accuracy, train_classifier};

fn dataset(name: &str, seed: u64, n_clips: usize) -> anyhow::Result<ClipDataset> {
    let (clips, labels) = SynthGenerator::new(SynthConfig::default(), seed).labelled_clips(0, n_clips, 44);
    Ok(ClipDataset::new(name, clips, labels, SynthAction::COUNT)?)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let config_name = args.first().map_or("tiny", String::as_str);
    let epochs: usize = args.get(1).map_or(Ok(10), |a| a.parse())?;
    let n_train: usize = args.get(2).map_or(Ok(600), |a| a.parse())?;
    let n_held_out: usize = args.get(3).map_or(Ok(240), |a| a.parse())?;
    let train = dataset("synth-train", 100, n_train)?;
    let held_out = dataset("synth-heldout", 200, n_held_out)?;
    let config = TrainConfig {
        epochs,
        batch_size: 32,
        lr_steps: vec![(epochs * 7).div_ceil(10)],
        ..TrainConfig::reference(StgcnConfig::by_name(config_name, SynthAction::COUNT)?, 1)
    };
    let start = Instant::now();
    let outcome = train_classifier(&config, &Skeleton::ntu25(), &train, Some(&held_out), |r| {
        println!(
            "epoch {:>3}  lr {:.4}  loss {:.4}  train top-1 {:.3}  held-out top-1 {:.3} top-5 {:.3}  ({:.1} s)",
            r.epoch,
            r.learning_rate,
            r.loss,
            r.train_top1,
            r.validation.map_or(f64::NAN, |v| v.top1),
            r.validation.map_or(f64::NAN, |v| v.top5),
            start.elapsed().as_secs_f64()
        );
        true
    })?;
    let acc = accuracy(&outcome.classifier, &held_out, 256)?;
    println!(
        "{config_name}: {} parameters, held-out top-1 {:.2} %, top-5 {:.2} % on {} clips, {:.1} s",
        outcome.classifier.n_parameters(),
        100.0 * acc.top1,
        100.0 * acc.top5,
        acc.n_clips,
        start.elapsed().as_secs_f64()
    );
    if let Some(path) = args.get(4) {
        outcome.classifier.save(path)?;
        println!("saved {path} (fingerprint {})", outcome.classifier.fingerprint());
    }
    Ok(())
}
