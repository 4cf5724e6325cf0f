//! Snippets per second of ST-GCN inference (no-grad, eval mode; the Rust side of
//! `bench/torch_classifier_bench.py`) or of training (`train`: forward, backward and an SGD step per
//! batch, through `train_classifier` for one epoch with dropout on).
//!
//! ```text
//! RAYON_NUM_THREADS=2 cargo run --release -p csgn-metrics --example classifier_bench -- full 256 3
//! RAYON_NUM_THREADS=2 cargo run --release -p csgn-metrics --example classifier_bench -- tiny 16 32 train
//! ```
//! Arguments: configuration (`full`, `small`, `tiny`), batch size, timed batches, and `train` for the
//! training rate (batches of random 32-frame clips, 12 classes).

use std::time::Instant;

use csgn_graph::Skeleton;
use csgn_metrics::{ClipDataset, StgcnClassifier, StgcnConfig, TrainConfig, train_classifier};
use ndarray::{Array3, Array4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn clips(n: usize, rng: &mut ChaCha8Rng) -> anyhow::Result<ClipDataset> {
    let clips = (0..n).map(|_| Array3::from_shape_simple_fn((3, 32, 25), || rng.random::<f32>() * 2.0 - 1.0));
    let labels = (0..n).map(|i| i % 12).collect();
    Ok(ClipDataset::new("bench", clips.collect(), labels, 12)?)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let config_name = args.first().map_or("full", String::as_str);
    let batch: usize = args.get(1).map_or(Ok(256), |a| a.parse())?;
    let batches: usize = args.get(2).map_or(Ok(3), |a| a.parse())?;
    let train = args.get(3).is_some_and(|a| a == "train");
    let model = StgcnConfig::by_name(config_name, 12)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (rate, n_parameters) = if train {
        let config = TrainConfig { epochs: 1, batch_size: batch, ..TrainConfig::reference(model, 0) };
        let skeleton = Skeleton::ntu25();
        train_classifier(&config, &skeleton, &clips(2 * batch, &mut rng)?, None, |_| true)?; // warm-up
        let data = clips(batch * batches, &mut rng)?;
        let start = Instant::now();
        let outcome = train_classifier(&config, &skeleton, &data, None, |_| true)?;
        ((batch * batches) as f64 / start.elapsed().as_secs_f64(), outcome.classifier.n_parameters())
    } else {
        let classifier = StgcnClassifier::new(model, &Skeleton::ntu25(), 0)?;
        let x = Array4::from_shape_simple_fn((batch, 3, 32, 25), || rng.random::<f32>() * 2.0 - 1.0);
        classifier.infer(x.view())?; // warm-up
        let start = Instant::now();
        for _ in 0..batches {
            std::hint::black_box(classifier.infer(x.view())?);
        }
        ((batch * batches) as f64 / start.elapsed().as_secs_f64(), classifier.n_parameters())
    };
    println!(
        "csgn-metrics {} config={config_name} params={n_parameters} batch={batch} threads={}: {rate:.1} snippets/s ({:.3} s per batch)",
        if train { "training" } else { "inference" },
        rayon::current_num_threads(),
        batch as f64 / rate
    );
    Ok(())
}
