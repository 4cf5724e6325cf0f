//! Criterion benches of issue 3: (a) ST-GCN block, (b) spatially-varying graph convolution, (c) WGAN-GP
//! critic step, plus the fused temporal convolution against its composed twin. Run with
//! `RAYON_NUM_THREADS=2 cargo bench -p csgn-nn --bench nn_layers`.

mod common;

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use csgn_nn::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("csgn-nn");
    group.sample_size(10).warm_up_time(Duration::from_secs(2)).measurement_time(Duration::from_secs(10));

    let x = common::input(common::C, 1).requires_grad_();
    let w = Tensor::<f32>::randn(&[common::C, common::C, common::KT], &mut ChaCha8Rng::seed_from_u64(2))
        .mul_scalar(0.05)
        .requires_grad_();
    group.bench_function("temporal_conv_fused_fwd_bwd", |b| b.iter(|| common::conv_step(&x, &w, true)));
    group.bench_function("temporal_conv_composed_fwd_bwd", |b| b.iter(|| common::conv_step(&x, &w, false)));

    let x = common::input(common::C, 3);
    let block = common::StgcnBlock::new(4);
    group.bench_function("a_stgcn_block_fwd_bwd", |b| b.iter(|| common::stgcn_step(&block, &x)));

    let layer = common::svgc_layer(5);
    group.bench_function("b_svgc_fwd_bwd", |b| b.iter(|| common::svgc_step(&layer, &x)));

    let critic = common::Critic::new(6);
    let (real, fake) = (common::input(3, 7), common::input(3, 8));
    group.bench_function("c_wgan_gp_critic_step", |b| {
        b.iter(|| common::critic_step(&critic, &real, &fake, 9))
    });
    group.finish();
}

criterion_group!(nn_layers, benches);
criterion_main!(nn_layers);
