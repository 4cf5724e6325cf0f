//! Trains the tiny preset on the synthetic NTU-25 dataset and prints the learning curve: the training
//! Wasserstein estimate (mean over blocks of steps) and the sample diagnostics of the fixed latents.
//! This is the long form of the learning test (`tests/learning.rs`):
//!
//! ```text
//! cargo run --release -p csgn-train --example learning_curve -- [STEPS] [EVERY]
//! ```

use anyhow::Result;
use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;
use csgn_train::trainer::Trainer;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let steps: u64 = args.next().map_or(Ok(300), |s| s.parse())?;
    let every: u64 = args.next().map_or(Ok(25), |s| s.parse())?;
    let mut config = TrainConfig::example();
    config.data.source = DataSource::Synthetic { n_clips: 256, seed: 7, noise: false };
    config.training.steps = every;
    config.training.diagnostics_every = 0;
    config.training.diagnostics_batch = 32;
    let mut trainer = Trainer::new(config, None, &[])?;
    let d = trainer.diagnostics()?;
    println!("step      W  bone-err  bone-rstd  speed-ratio  out-of-range  s/step");
    println!(
        "{:>4} {:>6} {:>9.4} {:>10.4} {:>12.3} {:>13.3}",
        0, "-", d.bone_length_error, d.bone_rel_std_mean, d.speed_ratio, d.frac_frames_out_of_range
    );
    while trainer.step() < steps {
        let start = std::time::Instant::now();
        let mut w = 0.0;
        for _ in 0..every {
            w += trainer.train_step()?.wasserstein / every as f64;
        }
        let per_step = start.elapsed().as_secs_f64() / every as f64;
        let d = trainer.diagnostics()?;
        println!(
            "{:>4} {:>6.3} {:>9.4} {:>10.4} {:>12.3} {:>13.3} {:>7.3}",
            trainer.step(),
            w,
            d.bone_length_error,
            d.bone_rel_std_mean,
            d.speed_ratio,
            d.frac_frames_out_of_range,
            per_step
        );
    }
    Ok(())
}
