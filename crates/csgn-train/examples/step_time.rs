//! Per-iteration training time (one generator step with its 5 critic steps and one H step, batch 32,
//! 64 frames) of a preset on the synthetic NTU-25 dataset; the numbers of BENCHMARKS.md.
//!
//! ```text
//! RAYON_NUM_THREADS=2 cargo run --profile test -p csgn-train --example step_time -- tiny small paper-ntu
//! ```

use anyhow::Result;
use csgn_train::config::{ModelSection, TrainConfig};
use csgn_train::data::DataSource;
use csgn_train::trainer::Trainer;

fn main() -> Result<()> {
    let presets: Vec<String> = std::env::args().skip(1).collect();
    let presets = if presets.is_empty() { vec!["tiny".to_string(), "small".to_string()] } else { presets };
    for preset in presets {
        let mut config = TrainConfig::example();
        config.model = ModelSection { preset: Some(preset.clone()), ..ModelSection::default() };
        config.data.source = DataSource::Synthetic { n_clips: 64, seed: 7, noise: false };
        config.data.seq_len = 64;
        config.training.batch_size = 32;
        config.training.n_critic = 5;
        let mut trainer = Trainer::new(config, None, &[])?;
        let warmup = trainer.train_step()?;
        let repeats = if warmup.step_time_s > 20.0 {
            1
        } else if warmup.step_time_s > 2.0 {
            2
        } else {
            5
        };
        let mut times = Vec::new();
        for _ in 0..repeats {
            times.push(trainer.train_step()?.step_time_s);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{preset:<10} per-iteration {:.3} s (median of {repeats}; warm-up {:.3} s)",
            times[times.len() / 2],
            warmup.step_time_s
        );
    }
    Ok(())
}
