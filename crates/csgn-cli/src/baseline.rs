//! `csgn baselines`: the Table 2 baselines' presets and parameter counts. Training, resuming and
//! sampling a baseline go through `csgn train --model`, `csgn resume` and `csgn sample`.

use anyhow::Result;
use clap::Args;
use csgn_train::baselines::config::PRESETS;
use csgn_train::baselines::state::Nets;
use csgn_train::baselines::{BaselineConfig, BaselineKind};
use csgn_train::config::SkeletonSection;
use csgn_train::data::DataSource;
use rand::SeedableRng;

/// Parameter counts of the four Table 2 baselines.
#[derive(Debug, Args)]
#[command(
    long_about = "Build ERD, acLSTM, HP-GAN and Two-Stage GAN at a preset (paper, small, tiny) for frames of \
C x V values and print each network's parameter count; at the paper preset the counts of the original \
papers (on their own frame sizes; docs/baselines.md) are printed beside them. Train one with \
`csgn train --model erd --preset small` (synthetic data) or `csgn train --model erd --config FILE`; \
`csgn train --model erd --print-example-config` prints a configuration to start from.\n\nExample:\n\n  \
csgn baselines --preset paper"
)]
pub struct BaselinesArgs {
    /// The preset: paper, small or tiny.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Values per joint.
    #[arg(long, default_value_t = 3)]
    pub channels: usize,
    /// Joints (25 for NTU RGB+D).
    #[arg(long, default_value_t = 25)]
    pub joints: usize,
}

/// The original models' parameter counts, with the frame size of the original (docs/baselines.md).
fn reference(kind: BaselineKind) -> &'static str {
    match kind {
        BaselineKind::Erd => "17.4M (99-d angles)",
        BaselineKind::AcLstm => "21.9M (57 x 3)",
        BaselineKind::HpGan => "20.2M generator (75)",
        BaselineKind::TwoStage => "not stated",
    }
}

/// Runs `csgn baselines`.
pub fn run_baselines(args: &BaselinesArgs) -> Result<()> {
    if !PRESETS.contains(&args.preset.as_str()) {
        anyhow::bail!("unknown preset `{}`; choose one of {}", args.preset, PRESETS.join(", "));
    }
    println!("{:<10} {:<8} {:<10} {:>12}   original", "model", "preset", "network", "parameters");
    for kind in BaselineKind::ALL {
        let config = BaselineConfig::preset(
            kind,
            &args.preset,
            DataSource::Synthetic { n_clips: 1, seed: 0, noise: false },
            SkeletonSection { name: "ntu25".into() },
            "runs".into(),
            "params".into(),
            0,
        )?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let nets = Nets::build(&config, args.channels * args.joints, &mut rng);
        for (i, (name, count)) in nets.parameter_counts().into_iter().enumerate() {
            let note = if i == 0 && args.preset == "paper" { reference(kind) } else { "" };
            println!(
                "{:<10} {:<8} {:<10} {:>11.3}M   {}",
                kind.paper_name(),
                args.preset,
                name,
                count as f64 / 1e6,
                note
            );
        }
    }
    Ok(())
}
