//! Sampling speed of csgn-gp (BENCHMARKS.md, section csgn-gp): the paper's prior with C0 = 1024
//! channels (spectrum, base scale 100) for T0 in {4, 64, 563, 4096}, and a conditional sample with 32
//! observed and 2000 unknown steps.
//!
//! `RAYON_NUM_THREADS=1 cargo bench -p csgn-gp --bench gp` for the one-core numbers.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use csgn_gp::{GpPrior, GpSampler, Observations};
use ndarray::s;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const N_CHANNELS: usize = 1024;

fn prior(c: &mut Criterion) {
    let mut group = c.benchmark_group("prior_1024ch_spectrum100");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    let sampler = GpSampler::new(GpPrior::paper(N_CHANNELS));
    for n_steps in [4, 64, 563, 4096] {
        // Factors cached by a first call: the steady state of training.
        sampler.sample_batch(1, n_steps, 0).unwrap_or_else(|e| panic!("{e}"));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        group.bench_function(format!("sample_T{n_steps}"), |b| {
            b.iter(|| black_box(sampler.sample(n_steps, &mut rng).unwrap_or_else(|e| panic!("{e}"))))
        });
    }
    // First call of a fresh sampler: factors (circulant eigenvalues) included.
    for n_steps in [563, 4096] {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        group.bench_function(format!("cold_sample_T{n_steps}"), |b| {
            b.iter(|| {
                let fresh = GpSampler::new(GpPrior::paper(N_CHANNELS));
                black_box(fresh.sample(n_steps, &mut rng).unwrap_or_else(|e| panic!("{e}")))
            })
        });
    }
    group.finish();
}

fn conditional(c: &mut Criterion) {
    let mut group = c.benchmark_group("conditional_1024ch_32obs_2000unknown");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    let n_steps = 2032;
    let sampler = GpSampler::new(GpPrior::paper(N_CHANNELS));
    let z = sampler.sample_batch(1, n_steps, 5).unwrap_or_else(|e| panic!("{e}"));
    let observed =
        Observations::prefix(z.slice(s![0, .., ..32]).to_owned()).unwrap_or_else(|e| panic!("{e}"));
    group.bench_function("condition", |b| {
        b.iter(|| black_box(sampler.condition(n_steps, &observed).unwrap_or_else(|e| panic!("{e}"))))
    });
    let conditional = sampler.condition(n_steps, &observed).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    group.bench_function("sample", |b| b.iter(|| black_box(conditional.sample(&mut rng))));
    group.finish();
}

criterion_group!(benches, prior, conditional);
criterion_main!(benches);
