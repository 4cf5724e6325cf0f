//! Comparison command for BENCHMARKS.md: runs one workload of issue 3 for a number of iterations and
//! prints the median and mean time per iteration, so that `/usr/bin/time -v` can measure its peak
//! memory alone. The PyTorch twin is `bench/torch_nn_bench.py` (same cases, same sizes, same output).
//!
//! `RAYON_NUM_THREADS=2 cargo bench -p csgn-nn --bench nn_compare -- <case> [iterations]` with case one
//! of `stgcn`, `svgc`, `critic`, `conv_fused`, `conv_composed`.

mod common;

use std::time::Instant;

use csgn_nn::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use csgn_nn::process_cpu_seconds;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let case = args.first().map(String::as_str).unwrap_or("stgcn");
    let iterations: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let x = common::input(common::C, 3);
    let mut run: Box<dyn FnMut()> = match case {
        "stgcn" => {
            let block = common::StgcnBlock::new(4);
            Box::new(move || drop(common::stgcn_step(&block, &x)))
        }
        "svgc" => {
            let layer = common::svgc_layer(5);
            Box::new(move || drop(common::svgc_step(&layer, &x)))
        }
        "critic" => {
            let critic = common::Critic::new(6);
            let (real, fake) = (common::input(3, 7), common::input(3, 8));
            let mut seed = 9;
            Box::new(move || {
                seed += 1;
                drop(common::critic_step(&critic, &real, &fake, seed))
            })
        }
        "conv_fused" | "conv_composed" => {
            let fused = case == "conv_fused";
            let x = x.requires_grad_();
            let w =
                Tensor::<f32>::randn(&[common::C, common::C, common::KT], &mut ChaCha8Rng::seed_from_u64(2))
                    .mul_scalar(0.05)
                    .requires_grad_();
            Box::new(move || drop(common::conv_step(&x, &w, fused)))
        }
        other => {
            eprintln!("unknown case {other}: use stgcn, svgc, critic, conv_fused or conv_composed");
            std::process::exit(2);
        }
    };
    run(); // warm-up
    let cpu_start = process_cpu_seconds();
    let mut times: Vec<f64> = (0..iterations)
        .map(|_| {
            let start = Instant::now();
            run();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu_ms = match (cpu_start, process_cpu_seconds()) {
        (Some(a), Some(b)) => format!("{:.1} ms", (b - a) * 1e3 / iterations as f64),
        _ => "n/a".to_string(),
    };
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    println!(
        "csgn-nn {case}: median {:.1} ms, mean {mean:.1} ms, min {:.1} ms, CPU {cpu_ms} per iteration over \
         {iterations} iterations ({} rayon threads)",
        times[times.len() / 2],
        times[0],
        rayon::current_num_threads()
    );
}
