//! Snippets per second of no-grad ST-GCN inference, the Rust side of `bench/torch_classifier_bench.py`.
//!
//! ```text
//! RAYON_NUM_THREADS=2 cargo run --release -p csgn-metrics --example classifier_bench -- full 256 3
//! ```
//! Arguments: configuration (`full`, `small`, `tiny`), batch size, timed batches.

use std::time::Instant;

use csgn_graph::Skeleton;
use csgn_metrics::{StgcnClassifier, StgcnConfig};
use ndarray::Array4;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let config_name = args.first().map_or("full", String::as_str);
    let batch: usize = args.get(1).map_or(Ok(256), |a| a.parse())?;
    let batches: usize = args.get(2).map_or(Ok(3), |a| a.parse())?;
    let classifier = StgcnClassifier::new(StgcnConfig::by_name(config_name, 12)?, &Skeleton::ntu25(), 0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let x = Array4::from_shape_simple_fn((batch, 3, 32, 25), || rng.random::<f32>() * 2.0 - 1.0);
    classifier.infer(x.view())?; // warm-up
    let start = Instant::now();
    for _ in 0..batches {
        std::hint::black_box(classifier.infer(x.view())?);
    }
    let elapsed = start.elapsed().as_secs_f64();
    println!(
        "csgn-metrics config={config_name} params={} batch={batch} threads={}: {:.1} snippets/s ({:.3} s per batch)",
        classifier.n_parameters(),
        rayon::current_num_threads(),
        (batch * batches) as f64 / elapsed,
        elapsed / batches as f64
    );
    Ok(())
}
