//! Throughput of the synthetic dataset generator (frames per second).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use csgn_data::synth::{SynthConfig, SynthGenerator};
use std::hint::black_box;

fn bench_synth(c: &mut Criterion) {
    let mut group = c.benchmark_group("synth");
    let generator = SynthGenerator::new(SynthConfig::default(), 1);
    group.throughput(Throughput::Elements(300));
    group.bench_function("clip_300_frames_noisy", |b| {
        let mut index = 0u64;
        b.iter(|| {
            index += 1;
            black_box(generator.clip_with_len(index, 300))
        })
    });
    let clean = SynthGenerator::new(SynthConfig::clean(), 1);
    group.bench_function("clip_300_frames_clean", |b| {
        let mut index = 0u64;
        b.iter(|| {
            index += 1;
            black_box(clean.clip_with_len(index, 300))
        })
    });
    group.throughput(Throughput::Elements(3000));
    group.bench_function("sequence_3000_frames_noisy", |b| {
        let mut index = 0u64;
        b.iter(|| {
            index += 1;
            black_box(generator.sequence(index, 3000))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_synth);
criterion_main!(benches);
