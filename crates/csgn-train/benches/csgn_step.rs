//! Per-iteration CSGN training time (issue 6's evidence): one [`Trainer::train_step`] = 5 critic
//! updates (each with the second-order WGAN-GP backward, penalty towards norm 0.1), one generator
//! update and one update of the inverse mapping H (`inverse = "joint"`, latent cycle loss), batch 32,
//! clips of 64 frames of the synthetic NTU-25 set, f32. `bench/torch_csgn_bench.py` is the PyTorch twin.
//!
//! ```text
//! RAYON_NUM_THREADS=2 cargo bench -p csgn-train --bench csgn_step -- time tiny small paper-ntu
//! cargo bench -p csgn-train --bench csgn_step -- export tiny /tmp/csgn_tiny.json
//! OMP_NUM_THREADS=2 python3 bench/torch_csgn_bench.py /tmp/csgn_tiny.json
//! ```
//!
//! `export` writes the architecture the twin builds, layer by layer (partition tensors, neighbourhood
//! lists, up- and downsampling matrices, channels, kernels, strides), the training settings, and the
//! name and shape of every parameter of G, D and H in order, so that the twin can check that its
//! parameters match ours one for one.

use anyhow::{Context, Result, bail};
use csgn_graph::{DownsampleMode, GraphPyramid, HopCompat, PartitionStrategy, PyramidLevel};
use csgn_nn::nn::Module;
use csgn_train::config::{InverseSchedule, ModelSection, TrainConfig};
use csgn_train::data::DataSource;
use csgn_train::model::{
    Coarsening, GeneratorVariant, GraphUp, ModelConfig, SpatialConvKind, TemporalUpsampling, plan_blocks,
};
use csgn_train::trainer::Trainer;
use ndarray::{Array2, Array3};
use serde_json::{Value, json};

const BATCH: usize = 32;
const SEQ_LEN: usize = 64;
const N_CRITIC: usize = 5;

fn bench_config(preset: &str) -> TrainConfig {
    let mut config = TrainConfig::example();
    config.model = ModelSection { preset: Some(preset.to_string()), ..ModelSection::default() };
    config.data.source = DataSource::Synthetic { n_clips: 64, seed: 7, noise: false };
    config.data.seq_len = SEQ_LEN;
    config.training.batch_size = BATCH;
    config.training.n_critic = N_CRITIC;
    config
}

use csgn_nn::process_cpu_seconds;

fn time_presets(presets: &[String]) -> Result<()> {
    for preset in presets {
        let mut trainer = Trainer::new(bench_config(preset), None, &[])?;
        let warmup = trainer.train_step()?;
        let repeats = if warmup.step_time_s > 20.0 {
            1
        } else if warmup.step_time_s > 2.0 {
            3
        } else {
            5
        };
        let mut times: Vec<f64> = Vec::new();
        let cpu_start = process_cpu_seconds();
        for _ in 0..repeats {
            times.push(trainer.train_step()?.step_time_s);
        }
        let cpu = match (cpu_start, process_cpu_seconds()) {
            (Some(a), Some(b)) => format!("{:.3} s", (b - a) / repeats as f64),
            _ => "n/a".to_string(),
        };
        times.sort_by(f64::total_cmp);
        println!(
            "csgn-train {preset}: per-iteration median {:.3} s, min {:.3} s, CPU {cpu} over {repeats} (warm-up \
             {:.3} s; {} rayon threads; G {} D {} H {} parameters)",
            times[times.len() / 2],
            times[0],
            warmup.step_time_s,
            rayon::current_num_threads(),
            trainer.generator().num_parameters(),
            trainer.critic().num_parameters(),
            trainer.inverse().num_parameters(),
        );
    }
    Ok(())
}

fn matrix(m: &Array2<f64>) -> Value {
    json!(m.outer_iter().map(|row| row.to_vec()).collect::<Vec<_>>())
}

fn tensor3(a: &Array3<f64>) -> Value {
    json!(a.outer_iter().map(|m| matrix(&m.to_owned())).collect::<Vec<_>>())
}

/// One `Conv_st` as `StConv::new` builds it: the spatial part on `level` (if any), then the temporal
/// convolution with padding `(K_t - 1) / 2`.
fn st_conv(
    kind: Option<SpatialConvKind>,
    c_in: usize,
    c_out: usize,
    level: Option<&PyramidLevel>,
    model: &ModelConfig,
    stride: usize,
) -> Value {
    let spatial = match (kind, level) {
        (Some(SpatialConvKind::Shared), Some(level)) => json!({
            "kind": "shared",
            "c_in": c_in,
            "c_out": c_out,
            "partition": tensor3(&level.partition(PartitionStrategy::Spatial, HopCompat::TrueDistance)),
            "edge_importance": model.edge_importance,
        }),
        (Some(SpatialConvKind::Varying), Some(level)) => json!({
            "kind": "varying",
            "c_in": c_in,
            "c_out": c_out,
            "n_in": level.n_vertices(),
            "neighbourhoods": level.neighbourhoods(),
        }),
        _ => Value::Null,
    };
    let t_in = if spatial.is_null() { c_in } else { c_out };
    let k = model.temporal_kernel;
    json!({
        "spatial": spatial,
        "temporal": {"c_in": t_in, "c_out": c_out, "kernel": k, "stride": stride, "padding": (k - 1) / 2},
    })
}

fn params(module: &dyn Module<f32>) -> Value {
    json!(module.parameters().iter().map(|(name, p)| json!([name, p.shape()])).collect::<Vec<_>>())
}

fn export(preset: &str, path: &str) -> Result<()> {
    let config = bench_config(preset);
    let trainer = Trainer::new(config.clone(), None, &[])?;
    let model = config.model.resolve()?;
    if model.variant != GeneratorVariant::Csgn && model.variant != GeneratorVariant::CsgnGc {
        bail!("export mirrors the pyramid variants (CSGN, CSGN-GC) only, got {:?}", model.variant);
    }
    if model.upsampling != TemporalUpsampling::Nearest {
        bail!("export mirrors nearest temporal upsampling only");
    }
    let pyramid: &GraphPyramid = trainer.pyramid();
    let plans = plan_blocks(&model, pyramid)?;
    let kind = model.variant.spatial_kind();

    // The generator, as `Generator::new` builds it.
    let mut blocks = Vec::new();
    let mut c_in = model.latent_channels;
    for (plan, &c_out) in plans.iter().zip(&model.channels) {
        let graph_up = match plan.graph_up {
            GraphUp::Pyramid { to } => matrix(&pyramid.upsample_matrix(to)),
            GraphUp::None => Value::Null,
            GraphUp::Broadcast => bail!("the pyramid variants never broadcast"),
        };
        let level = plan.level.map(|l| pyramid.level(l));
        blocks.push(json!({
            "temporal_up": plan.temporal_up,
            "graph_up": graph_up,
            "conv": st_conv(kind, c_in, c_out, level, &model, 1),
            "bn": c_out,
        }));
        c_in = c_out;
    }
    let out = st_conv(kind, c_in, model.out_channels, Some(pyramid.level(0)), &model, 1);
    let generator = json!({"latent_channels": model.latent_channels, "blocks": blocks, "out": out});

    // The critic and the inverse mapping, as `Encoder::new` builds them.
    let encoder = |inverse: bool| -> Result<Value> {
        let plans = plan_blocks(&model.with_variant(GeneratorVariant::Csgn), pyramid)?;
        let kind = Some(model.critic_conv);
        let mode = match model.coarsening {
            Coarsening::Select => DownsampleMode::Select,
            Coarsening::MeanPool => DownsampleMode::MeanPool,
        };
        let widths = &model.critic_channels;
        let input = st_conv(kind, model.out_channels, widths[0], Some(pyramid.level(0)), &model, 1);
        let n_blocks = plans.len();
        let mut blocks = Vec::new();
        for (j, plan) in plans.iter().rev().enumerate() {
            let last = j + 1 == n_blocks;
            let c_out = match (last, inverse) {
                (true, true) => model.latent_channels,
                (true, false) => widths[j],
                (false, _) => widths[j + 1],
            };
            let level = plan.level.map(|l| pyramid.level(l));
            let stride = if plan.temporal_up { 2 } else { 1 };
            let coarsen = match plan.graph_up {
                GraphUp::Pyramid { to } => matrix(&pyramid.downsample_matrix(to, mode)),
                GraphUp::None | GraphUp::Broadcast => Value::Null,
            };
            blocks.push(json!({
                "conv": st_conv(kind, widths[j], c_out, level, &model, stride),
                "coarsen": coarsen,
                "activation": !(last && inverse),
            }));
        }
        let fc = if inverse {
            Value::Null
        } else {
            json!({"n_in": widths[n_blocks - 1] * (SEQ_LEN / model.temporal_factor()), "n_out": 1})
        };
        Ok(json!({"input": input, "blocks": blocks, "fc": fc}))
    };

    let t = &config.training;
    let spec = json!({
        "preset": preset,
        "n_joints": pyramid.level(0).n_vertices(),
        "out_channels": model.out_channels,
        "leaky_slope": model.leaky_slope,
        "generator": generator,
        "critic": encoder(false)?,
        "inverse": encoder(true)?,
        "training": {
            "batch_size": t.batch_size,
            "seq_len": config.data.seq_len,
            "latent_len": config.data.seq_len / model.temporal_factor(),
            "n_critic": t.n_critic,
            "lr": t.lr,
            "betas": t.betas,
            "gp_weight": t.gp_weight,
            "gp_target": t.gp_target,
            "inverse_joint": t.inverse == InverseSchedule::Joint,
            "cycle_weight": t.cycle_weight,
            "data_cycle_weight": t.data_cycle_weight,
        },
        "parameters": {
            "generator": params(trainer.generator()),
            "critic": params(trainer.critic()),
            "inverse": params(trainer.inverse()),
        },
        "num_parameters": {
            "generator": trainer.generator().num_parameters(),
            "critic": trainer.critic().num_parameters(),
            "inverse": trainer.inverse().num_parameters(),
        },
    });
    std::fs::write(path, serde_json::to_string(&spec)?).with_context(|| format!("writing {path}"))?;
    println!("wrote {path} ({preset})");
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    match args.first().map(String::as_str) {
        Some("export") if args.len() == 3 => export(&args[1], &args[2]),
        Some("time") => {
            let presets = if args.len() > 1 {
                args[1..].to_vec()
            } else {
                vec!["tiny".to_string(), "small".to_string()]
            };
            time_presets(&presets)
        }
        _ => bail!("usage: csgn_step time [PRESET...] | csgn_step export PRESET FILE.json"),
    }
}
