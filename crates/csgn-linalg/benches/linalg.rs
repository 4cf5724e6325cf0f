//! Criterion benches of the linear-algebra engine: f32 GEMM at a square and an im2col shape, and the
//! f64 Cholesky and symmetric eigen at n = 512 (the sizes of the workspace issue's measurements).
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use ndarray::Array2;
use std::hint::black_box;

fn pseudo_random(rows: usize, cols: usize, seed: u64) -> Array2<f64> {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    Array2::from_shape_fn((rows, cols), |_| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    })
}

fn spd(n: usize) -> Array2<f64> {
    let a = pseudo_random(n, n, 7);
    let mut s = csgn_linalg::matmul(a.view(), a.t());
    for i in 0..n {
        s[(i, i)] += n as f64;
    }
    s
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("linalg");
    group.sample_size(10);
    let a = pseudo_random(1024, 1024, 1).mapv(|v| v as f32);
    let b = pseudo_random(1024, 1024, 2).mapv(|v| v as f32);
    group.bench_function("gemm_f32_1024", |bench| {
        bench.iter(|| csgn_linalg::matmul(black_box(a.view()), b.view()))
    });
    let w = pseudo_random(64, 576, 3).mapv(|v| v as f32);
    let cols = pseudo_random(576, 51200, 4).mapv(|v| v as f32);
    group.bench_function("gemm_f32_im2col_64x576x51200", |bench| {
        bench.iter(|| csgn_linalg::matmul(black_box(w.view()), cols.view()))
    });
    let s = spd(512);
    group.bench_function("cholesky_512", |bench| {
        bench.iter(|| csgn_linalg::cholesky(black_box(s.view())).unwrap())
    });
    group.bench_function("eigh_512", |bench| bench.iter(|| csgn_linalg::eigh(black_box(s.view())).unwrap()));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
