//! Training-mode batch normalisation kernels (Ioffe and Szegedy 2015; the `BN` of the paper's Table 1)
//! on arrays `(N, C, S...)`, normalised per channel `c` over the `M = N prod(S)` elements of that
//! channel:
//!
//! `mu_c = mean(x_c)`, `var_c = mean((x_c - mu_c)^2)`, `r_c = 1 / sqrt(var_c + eps)`,
//! `xhat = (x - mu_c) r_c`, `y = gamma_c xhat + beta_c`.
//!
//! Three kernels make the closed set of [`crate::nn::functional::batch_norm`]:
//!
//! - [`batch_norm_forward`]: `y` in one pass after the statistics;
//! - [`batch_norm_param_sums`]: the per-channel sums `(sum g, sum g xhat)` (the gradients of `beta`
//!   and `gamma`), shape `(2, C)`;
//! - [`batch_norm_input_grad`]: `gx = gamma r (g - mean(g) - xhat mean(g xhat))`.
//!
//! Eval mode (running statistics) folds the normalisation into one affine map per channel,
//! [`channel_affine`]: `y = a_c x + b_c` with `a_c = gamma_c / sqrt(var_c + eps)` and
//! `b_c = beta_c - a_c mu_c`, one pass.
//!
//! Every per-channel sum is taken by one thread in a fixed order (rows of a channel in sample order,
//! eight accumulators per row, rows combined in `f64`), and the elementwise passes split their work at
//! shape-fixed boundaries, so results are bitwise the same for any thread count.

use ndarray::{Array2, ArrayD, ArrayView2, ArrayViewD};
use rayon::prelude::*;

use crate::kernels::copy::standard_cow;
use crate::tensor::Float;

/// Elementwise passes over at least this many elements run in parallel.
const PARALLEL_LEN: usize = 1 << 15;

/// Elements per parallel task of the elementwise passes (whole rows, at least one).
const TASK_LEN: usize = 1 << 14;

/// Per-channel batch statistics: mean, biased variance and `r = 1 / sqrt(var + eps)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStats<T> {
    /// `mu_c`.
    pub mean: Vec<T>,
    /// `var_c` (biased, as used for the normalisation).
    pub var: Vec<T>,
    /// `r_c = 1 / sqrt(var_c + eps)`.
    pub rstd: Vec<T>,
    /// Elements per channel `M`.
    pub count: usize,
}

/// `(N, C, S)` dimensions of an array with at least two axes (`S = 1` for two axes).
fn dims(op: &str, shape: &[usize]) -> (usize, usize, usize) {
    assert!(shape.len() >= 2, "{op}: expected an (N, C, ...) array, got {shape:?}");
    (shape[0], shape[1], shape[2..].iter().product())
}

/// Sum of a slice with eight accumulators in a fixed order.
fn sum8<T: Float>(values: &[T], f: impl Fn(usize, T) -> T) -> T {
    let mut acc = [T::zero(); 8];
    let mut chunks = values.chunks_exact(8);
    let mut base = 0;
    for chunk in &mut chunks {
        for (j, (a, &v)) in acc.iter_mut().zip(chunk).enumerate() {
            *a += f(base + j, v);
        }
        base += 8;
    }
    let mut total = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (j, &v) in chunks.remainder().iter().enumerate() {
        total += f(base + j, v);
    }
    total
}

/// How per-sample partial sums reach every rank of a data-parallel run: every rank's buffer, in rank
/// order (the identity for one process). [`GATHER_NONE`] is the one-process gather.
pub type Gather<'a> = &'a dyn Fn(&[f64]) -> Vec<f64>;

/// The gather of one process: its own buffer.
pub const GATHER_NONE: Gather<'static> = &|local: &[f64]| local.to_vec();

/// For every channel, `sum_rows f(row of x, row of g)` in `f64`, rows in sample order; one thread per
/// channel. With a data-parallel `gather` the rows are every rank's samples in rank order, so the
/// sums are those of the whole batch, bitwise, when the ranks hold consecutive slices of it. Returns
/// the sums and the number of samples they cover.
fn channel_sums<T: Float>(
    x: &[T],
    g: Option<&[T]>,
    (n_batch, n_channels, row_len): (usize, usize, usize),
    row_sum: impl Fn(usize, &[T], Option<&[T]>) -> [f64; 2] + Sync,
    gather: Gather<'_>,
) -> (Vec<[f64; 2]>, usize) {
    let per_channel = |c: usize| {
        (0..n_batch)
            .map(|n| {
                let start = (n * n_channels + c) * row_len;
                let gx = g.map(|g| &g[start..start + row_len]);
                row_sum(c, &x[start..start + row_len], gx)
            })
            .collect::<Vec<[f64; 2]>>()
    };
    let rows: Vec<Vec<[f64; 2]>> = if x.len() >= PARALLEL_LEN {
        (0..n_channels).into_par_iter().map(per_channel).collect()
    } else {
        (0..n_channels).map(per_channel).collect()
    };
    // Sample-major `[n][c][2]`, so that the ranks' buffers in rank order are the batch's samples in
    // order.
    let mut local = Vec::with_capacity(n_batch * n_channels * 2);
    for n in 0..n_batch {
        for channel in &rows {
            local.extend_from_slice(&channel[n]);
        }
    }
    let all = gather(&local);
    let per_sample = (n_channels * 2).max(1);
    let total_batch = all.len() / per_sample;
    let sums = (0..n_channels)
        .map(|c| {
            let mut total = [0.0f64; 2];
            for n in 0..total_batch {
                total[0] += all[n * per_sample + 2 * c];
                total[1] += all[n * per_sample + 2 * c + 1];
            }
            total
        })
        .collect();
    (sums, total_batch)
}

/// The batch statistics of `x` `(N, C, ...)` (two passes: the mean, then the centred squares).
///
/// Panics if `x` has fewer than two axes.
pub fn batch_stats<T: Float>(x: ArrayViewD<'_, T>, eps: f64) -> BatchStats<T> {
    batch_stats_gathered(x, eps, GATHER_NONE)
}

/// [`batch_stats`] of the batch whose slices the ranks of `gather` hold (consecutive slices in rank
/// order, each `(N_r, C, ...)` with the same `C` and trailing axes): the statistics of the whole
/// batch, on every rank, bitwise those of one process holding it all; `count` is the whole batch's.
pub fn batch_stats_gathered<T: Float>(x: ArrayViewD<'_, T>, eps: f64, gather: Gather<'_>) -> BatchStats<T> {
    let (n_batch, n_channels, row_len) = dims("batch_stats", x.shape());
    let x = standard_cow(x);
    let xs = x.as_slice().expect("standard layout");
    let (sums, total_batch) = channel_sums(
        xs,
        None,
        (n_batch, n_channels, row_len),
        |_, row, _| [sum8(row, |_, v| v).as_f64(), 0.0],
        gather,
    );
    let count = total_batch * row_len;
    let scale = 1.0 / count.max(1) as f64;
    let mean: Vec<T> = sums.iter().map(|s| T::from_f64(s[0] * scale)).collect();
    let (sq, _) = channel_sums(
        xs,
        None,
        (n_batch, n_channels, row_len),
        |c, row, _| {
            let m = mean[c];
            [sum8(row, |_, v| (v - m) * (v - m)).as_f64(), 0.0]
        },
        gather,
    );
    let var_f64: Vec<f64> = sq.iter().map(|s| s[0] * scale).collect();
    let var = var_f64.iter().map(|&v| T::from_f64(v)).collect();
    let rstd = var_f64.iter().map(|&v| T::from_f64(1.0 / (v + eps).sqrt())).collect();
    BatchStats { mean, var, rstd, count }
}

/// `out[n, c, s] = a[c] src[n, c, s] + b[c] other[n, c, s] + k[c]` for standard-layout slices
/// (`other` optional), split into row-aligned tasks of fixed length.
fn affine_pass<T: Float>(
    out: &mut [T],
    src: &[T],
    other: Option<&[T]>,
    (n_channels, row_len): (usize, usize),
    coefficients: &[[T; 3]],
) {
    let rows_per_task = (TASK_LEN / row_len.max(1)).max(1);
    let task = rows_per_task * row_len.max(1);
    let body = |(i, chunk): (usize, &mut [T])| {
        let first_row = i * rows_per_task;
        for (r, out_row) in chunk.chunks_mut(row_len.max(1)).enumerate() {
            let row = first_row + r;
            let [a, b, k] = coefficients[row % n_channels];
            let start = row * row_len;
            let src_row = &src[start..start + out_row.len()];
            match other {
                Some(other) => {
                    let other_row = &other[start..start + out_row.len()];
                    for ((o, &s), &w) in out_row.iter_mut().zip(src_row).zip(other_row) {
                        *o = a * s + (b * w + k);
                    }
                }
                None => {
                    for (o, &s) in out_row.iter_mut().zip(src_row) {
                        *o = a * s + k;
                    }
                }
            }
        }
    };
    if out.len() >= PARALLEL_LEN {
        out.par_chunks_mut(task).enumerate().for_each(body);
    } else {
        out.chunks_mut(task).enumerate().for_each(body);
    }
}

fn check_channels(op: &str, what: &str, len: usize, n_channels: usize) {
    assert_eq!(len, n_channels, "{op}: {what} has {len} entries for {n_channels} channels");
}

/// `y = gamma (x - mu) r + beta` with the given statistics of `x` (from [`batch_stats`]).
///
/// Panics naming the shapes if `gamma`, `beta` or the statistics do not have one entry per channel.
pub fn batch_norm_forward<T: Float>(
    x: ArrayViewD<'_, T>,
    gamma: &[T],
    beta: &[T],
    stats: &BatchStats<T>,
) -> ArrayD<T> {
    let (_, n_channels, _) = dims("batch_norm_forward", x.shape());
    check_channels("batch_norm_forward", "gamma", gamma.len(), n_channels);
    check_channels("batch_norm_forward", "beta", beta.len(), n_channels);
    check_channels("batch_norm_forward", "the statistics", stats.mean.len(), n_channels);
    let scale: Vec<T> = (0..n_channels).map(|c| gamma[c] * stats.rstd[c]).collect();
    let shift: Vec<T> = (0..n_channels).map(|c| beta[c] - scale[c] * stats.mean[c]).collect();
    channel_affine(x, &scale, &shift)
}

/// `y[n, c, s] = scale[c] x[n, c, s] + shift[c]` for `x` `(N, C, ...)`: batch normalisation in eval
/// mode as one affine map per channel, one pass.
///
/// Panics naming the shapes if `scale` or `shift` does not have one entry per channel.
pub fn channel_affine<T: Float>(x: ArrayViewD<'_, T>, scale: &[T], shift: &[T]) -> ArrayD<T> {
    let (_, n_channels, row_len) = dims("channel_affine", x.shape());
    check_channels("channel_affine", "scale", scale.len(), n_channels);
    check_channels("channel_affine", "shift", shift.len(), n_channels);
    let coefficients: Vec<[T; 3]> = scale.iter().zip(shift).map(|(&a, &b)| [a, T::zero(), b]).collect();
    let x = standard_cow(x);
    // Every element is written, so a pooled buffer's stale values are all overwritten.
    let mut y = crate::pool::for_overwrite(x.shape(), T::zero());
    affine_pass(
        y.as_slice_mut().expect("fresh array"),
        x.as_slice().expect("standard layout"),
        None,
        (n_channels, row_len),
        &coefficients,
    );
    y
}

/// Per-channel `(sum g, sum g (x - mu))` in `f64`, over the rows `gather` brings together.
fn grad_sums<T: Float>(
    xs: &[T],
    gs: &[T],
    dims3: (usize, usize, usize),
    stats: &BatchStats<T>,
    gather: Gather<'_>,
) -> Vec<[f64; 2]> {
    let row_sum = |c: usize, row: &[T], g: Option<&[T]>| {
        let g = g.expect("gradient rows");
        let m = stats.mean[c];
        [sum8(g, |_, v| v).as_f64(), sum8(g, |j, v| v * (row[j] - m)).as_f64()]
    };
    channel_sums(xs, Some(gs), dims3, row_sum, gather).0
}

fn check_same_shape(op: &str, x: &[usize], g: &[usize]) {
    assert_eq!(x, g, "{op}: input {x:?} and gradient {g:?} differ in shape");
}

/// The parameter gradients of batch norm for an output gradient `g`: row 0 is `sum g` (for `beta`),
/// row 1 is `sum g xhat` (for `gamma`), per channel; shape `(2, C)`.
///
/// Panics naming the shapes if `x` and `g` differ in shape.
pub fn batch_norm_param_sums<T: Float>(
    x: ArrayViewD<'_, T>,
    g: ArrayViewD<'_, T>,
    stats: &BatchStats<T>,
) -> Array2<T> {
    batch_norm_param_sums_gathered(x, g, stats, GATHER_NONE)
}

/// [`batch_norm_param_sums`] over the whole batch whose consecutive slices the ranks of `gather`
/// hold (`stats` being the whole batch's, from [`batch_stats_gathered`]): the same on every rank, and
/// bitwise those of one process holding the whole batch.
pub fn batch_norm_param_sums_gathered<T: Float>(
    x: ArrayViewD<'_, T>,
    g: ArrayViewD<'_, T>,
    stats: &BatchStats<T>,
    gather: Gather<'_>,
) -> Array2<T> {
    check_same_shape("batch_norm_param_sums", x.shape(), g.shape());
    let dims3 = dims("batch_norm_param_sums", x.shape());
    let (x, g) = (standard_cow(x), standard_cow(g));
    let sums =
        grad_sums(x.as_slice().expect("standard"), g.as_slice().expect("standard"), dims3, stats, gather);
    Array2::from_shape_fn((2, dims3.1), |(row, c)| {
        let value = if row == 0 { sums[c][0] } else { sums[c][1] * stats.rstd[c].as_f64() };
        T::from_f64(value)
    })
}

/// The input gradient of batch norm: `gx = gamma r (g - mean(g) - xhat mean(g xhat))`, written as
/// `gamma r (g - mean(g)) - gamma r^3 mean(g (x - mu)) (x - mu)`. `sums` may pass the `(2, C)` result
/// of [`batch_norm_param_sums`] for the same `x` and `g`, which saves a pass.
///
/// Panics naming the shapes if they do not fit.
pub fn batch_norm_input_grad<T: Float>(
    x: ArrayViewD<'_, T>,
    gamma: &[T],
    g: ArrayViewD<'_, T>,
    stats: &BatchStats<T>,
    sums: Option<ArrayView2<'_, T>>,
) -> ArrayD<T> {
    check_same_shape("batch_norm_input_grad", x.shape(), g.shape());
    let dims3 = dims("batch_norm_input_grad", x.shape());
    let (_, n_channels, row_len) = dims3;
    check_channels("batch_norm_input_grad", "gamma", gamma.len(), n_channels);
    let (x, g) = (standard_cow(x), standard_cow(g));
    let (xs, gs) = (x.as_slice().expect("standard"), g.as_slice().expect("standard"));
    let inv_count = 1.0 / stats.count.max(1) as f64;
    // Per channel: (mean g, mean g (x - mu)) in f64.
    let means: Vec<[f64; 2]> = match sums {
        Some(s) => {
            assert_eq!(
                s.dim(),
                (2, n_channels),
                "batch_norm_input_grad: sums {:?} for {n_channels} channels",
                s.shape()
            );
            (0..n_channels)
                .map(|c| {
                    let r = stats.rstd[c].as_f64();
                    let sg = s[[0, c]].as_f64();
                    let sgx = s[[1, c]].as_f64() / r;
                    [sg * inv_count, sgx * inv_count]
                })
                .collect()
        }
        None => grad_sums(xs, gs, dims3, stats, GATHER_NONE)
            .iter()
            .map(|s| [s[0] * inv_count, s[1] * inv_count])
            .collect(),
    };
    // gx = k1 g - k2 x + k3 with k1 = gamma r, k2 = gamma r^3 mean(g (x - mu)),
    // k3 = -k1 mean(g) + k2 mu.
    let coefficients: Vec<[T; 3]> = (0..n_channels)
        .map(|c| {
            let gamma_c = gamma[c].as_f64();
            let r = stats.rstd[c].as_f64();
            let mu = stats.mean[c].as_f64();
            let k1 = gamma_c * r;
            let k2 = gamma_c * r * r * r * means[c][1];
            let k3 = -k1 * means[c][0] + k2 * mu;
            [k1, -k2, k3].map(T::from_f64)
        })
        .collect();
    let mut gx = crate::pool::for_overwrite(x.shape(), T::zero());
    affine_pass(gx.as_slice_mut().expect("fresh array"), gs, Some(xs), (n_channels, row_len), &coefficients);
    gx
}

/// Slow references written straight from the definitions, per channel and element, in `f64`.
pub mod reference {
    use ndarray::{Array2, ArrayD, ArrayViewD, IxDyn};

    fn channel_of(index: &IxDyn) -> usize {
        index[1]
    }

    /// `(mean, biased variance)` per channel.
    pub fn stats(x: ArrayViewD<'_, f64>) -> (Vec<f64>, Vec<f64>) {
        let n_channels = x.shape()[1];
        let count = (x.len() / n_channels.max(1)) as f64;
        let mut mean = vec![0.0; n_channels];
        for (index, &v) in x.indexed_iter() {
            mean[channel_of(&index)] += v / count;
        }
        let mut var = vec![0.0; n_channels];
        for (index, &v) in x.indexed_iter() {
            let c = channel_of(&index);
            var[c] += (v - mean[c]) * (v - mean[c]) / count;
        }
        (mean, var)
    }

    /// `y = gamma (x - mu) / sqrt(var + eps) + beta`.
    pub fn forward(x: ArrayViewD<'_, f64>, gamma: &[f64], beta: &[f64], eps: f64) -> ArrayD<f64> {
        let (mean, var) = stats(x.view());
        let mut y = x.to_owned();
        for (index, v) in y.indexed_iter_mut() {
            let c = channel_of(&index);
            *v = gamma[c] * (*v - mean[c]) / (var[c] + eps).sqrt() + beta[c];
        }
        y
    }

    /// `y = scale_c x + shift_c`.
    pub fn channel_affine(x: ArrayViewD<'_, f64>, scale: &[f64], shift: &[f64]) -> ArrayD<f64> {
        let mut y = x.to_owned();
        for (index, v) in y.indexed_iter_mut() {
            let c = channel_of(&index);
            *v = scale[c] * *v + shift[c];
        }
        y
    }

    /// `(sum g, sum g xhat)` per channel, shape `(2, C)`.
    pub fn param_sums(x: ArrayViewD<'_, f64>, g: ArrayViewD<'_, f64>, eps: f64) -> Array2<f64> {
        let (mean, var) = stats(x.view());
        let mut out = Array2::zeros((2, x.shape()[1]));
        for ((index, &xv), &gv) in x.indexed_iter().zip(g.iter()) {
            let c = channel_of(&index);
            out[[0, c]] += gv;
            out[[1, c]] += gv * (xv - mean[c]) / (var[c] + eps).sqrt();
        }
        out
    }

    /// `gx[i] = sum_j g[j] d y[j] / d x[i]` with `gamma` given, from the Jacobian of the normalisation
    /// `d xhat_j / d x_i = r (delta_ij - 1/M - xhat_i xhat_j / M)` summed element by element.
    pub fn input_grad(
        x: ArrayViewD<'_, f64>,
        gamma: &[f64],
        g: ArrayViewD<'_, f64>,
        eps: f64,
    ) -> ArrayD<f64> {
        let (mean, var) = stats(x.view());
        let n_channels = x.shape()[1];
        let count = (x.len() / n_channels.max(1)) as f64;
        let entries: Vec<(usize, f64, f64)> = x
            .indexed_iter()
            .zip(g.iter())
            .map(|((index, &xv), &gv)| {
                let c = channel_of(&index);
                (c, (xv - mean[c]) / (var[c] + eps).sqrt(), gv)
            })
            .collect();
        let mut gx = ArrayD::zeros(x.raw_dim());
        for (i, slot) in gx.iter_mut().enumerate() {
            let (c, xhat_i, _) = entries[i];
            let r = 1.0 / (var[c] + eps).sqrt();
            let mut acc = 0.0;
            for (j, &(cj, xhat_j, gj)) in entries.iter().enumerate() {
                if cj != c {
                    continue;
                }
                let delta = if i == j { 1.0 } else { 0.0 };
                acc += gj * gamma[c] * r * (delta - 1.0 / count - xhat_i * xhat_j / count);
            }
            *slot = acc;
        }
        gx
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Dimension, IxDyn};

    fn ramp(shape: &[usize], scale: f64) -> ArrayD<f64> {
        ArrayD::from_shape_fn(IxDyn(shape), |i| {
            let k: usize = i.slice().iter().enumerate().map(|(a, &v)| v * (3 * a + 5)).sum();
            (k as f64 * scale).sin() * 2.0 + 0.3
        })
    }

    #[test]
    fn kernels_match_the_references() {
        for shape in [vec![3, 2, 5, 4], vec![4, 3], vec![2, 3, 7]] {
            let eps = 1e-5;
            let x = ramp(&shape, 0.37);
            let g = ramp(&shape, 0.11);
            let n_channels = shape[1];
            let gamma: Vec<f64> = (0..n_channels).map(|c| 0.5 + c as f64).collect();
            let beta: Vec<f64> = (0..n_channels).map(|c| 0.1 * c as f64 - 0.2).collect();
            let stats = batch_stats(x.view(), eps);
            let (mean, var) = reference::stats(x.view());
            for c in 0..n_channels {
                assert!((stats.mean[c] - mean[c]).abs() < 1e-12 && (stats.var[c] - var[c]).abs() < 1e-12);
            }
            let y = batch_norm_forward(x.view(), &gamma, &beta, &stats);
            let y_ref = reference::forward(x.view(), &gamma, &beta, eps);
            assert!(y.iter().zip(&y_ref).all(|(a, b)| (a - b).abs() < 1e-12), "forward {shape:?}");
            let sums = batch_norm_param_sums(x.view(), g.view(), &stats);
            let sums_ref = reference::param_sums(x.view(), g.view(), eps);
            assert!(sums.iter().zip(&sums_ref).all(|(a, b)| (a - b).abs() < 1e-11), "sums {shape:?}");
            let gx = batch_norm_input_grad(x.view(), &gamma, g.view(), &stats, None);
            let gx_ref = reference::input_grad(x.view(), &gamma, g.view(), eps);
            assert!(gx.iter().zip(&gx_ref).all(|(a, b)| (a - b).abs() < 1e-11), "input grad {shape:?}");
            let gx_with = batch_norm_input_grad(x.view(), &gamma, g.view(), &stats, Some(sums.view()));
            assert!(gx_with.iter().zip(&gx).all(|(a, b)| (a - b).abs() < 1e-12), "input grad with sums");
            let affine = channel_affine(x.view(), &gamma, &beta);
            assert_eq!(affine, reference::channel_affine(x.view(), &gamma, &beta), "affine {shape:?}");
        }
    }
}
