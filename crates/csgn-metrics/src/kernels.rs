//! Forward and backward kernels of the ST-GCN classifier on channel-major activations.
//!
//! Every activation is an `(C, N * T * V)` row-major matrix: one row per channel, columns ordered by
//! sample, frame, joint. In this layout a 1x1 convolution is one matrix product, batch normalisation
//! works on contiguous rows, and the graph and temporal convolutions are matrix products on (strided)
//! views, all through [`csgn_linalg`].

use csgn_linalg::Threading;
use csgn_linalg::faer_engine::gemm_with;
use ndarray::{Array1, Array2, Array3, ArrayView1, ArrayView2, ArrayView3, Axis, s};
use rayon::prelude::*;

/// Sample, frame and joint counts of a channel-major activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Geometry {
    pub n_samples: usize,
    pub n_frames: usize,
    pub n_joints: usize,
}

impl Geometry {
    pub fn columns(&self) -> usize {
        self.n_samples * self.n_frames * self.n_joints
    }
}

/// Adds `bias[c]` to row `c`.
pub(crate) fn add_row_bias(x: &mut Array2<f32>, bias: ArrayView1<'_, f32>) {
    x.axis_iter_mut(Axis(0)).into_par_iter().zip(bias.as_slice().expect("contiguous bias")).for_each(
        |(mut row, &b)| {
            row.mapv_inplace(|v| v + b);
        },
    );
}

/// Row sums (the gradient of a per-row bias).
pub(crate) fn row_sums(x: ArrayView2<'_, f32>) -> Array1<f32> {
    let sums: Vec<f32> = x.axis_iter(Axis(0)).into_par_iter().map(|row| sum_f32(row)).collect();
    Array1::from(sums)
}

/// A sum of `f32` values accumulated in `f64` (deterministic, accurate for long rows).
fn sum_f32(row: ArrayView1<'_, f32>) -> f32 {
    row.iter().map(|&v| f64::from(v)).sum::<f64>() as f32
}

/// The per-row mean and biased variance of `x` (accumulated in `f64`).
pub(crate) fn row_moments(x: ArrayView2<'_, f32>) -> (Array1<f32>, Array1<f32>) {
    let moments: Vec<(f32, f32)> = x
        .axis_iter(Axis(0))
        .into_par_iter()
        .map(|row| {
            let n = row.len() as f64;
            let mean = row.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let var = row.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
            (mean as f32, var as f32)
        })
        .collect();
    (moments.iter().map(|m| m.0).collect(), moments.iter().map(|m| m.1).collect())
}

/// `y = scale[c] x + shift[c]`, followed by ReLU when `relu`, in place.
pub(crate) fn affine_rows(x: &mut Array2<f32>, scale: &[f32], shift: &[f32], relu: bool) {
    x.axis_iter_mut(Axis(0)).into_par_iter().zip(scale.par_iter().zip(shift.par_iter())).for_each(
        |(mut row, (&a, &b))| {
            if relu {
                row.mapv_inplace(|v| (a * v + b).max(0.0));
            } else {
                row.mapv_inplace(|v| a * v + b);
            }
        },
    );
}

/// Backward of training-mode batch normalisation `y = gamma xhat + beta` per row, given `xhat` and
/// `1 / sqrt(var + eps)`: returns `(dx, dgamma, dbeta)`.
pub(crate) fn batch_norm_backward(
    dy: ArrayView2<'_, f32>,
    xhat: ArrayView2<'_, f32>,
    gamma: ArrayView1<'_, f32>,
    inv_std: ArrayView1<'_, f32>,
) -> (Array2<f32>, Array1<f32>, Array1<f32>) {
    let n = dy.ncols() as f64;
    let mut dx = Array2::<f32>::zeros(dy.raw_dim());
    let sums: Vec<(f32, f32)> = dx
        .axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(c, mut dx_row)| {
            let dy_row = dy.row(c);
            let xhat_row = xhat.row(c);
            let mut dbeta = 0.0f64;
            let mut dgamma = 0.0f64;
            for (&g, &h) in dy_row.iter().zip(xhat_row.iter()) {
                dbeta += f64::from(g);
                dgamma += f64::from(g) * f64::from(h);
            }
            let k = gamma[c] * inv_std[c];
            let mean_dy = (dbeta / n) as f32;
            let mean_dy_xhat = (dgamma / n) as f32;
            for ((d, &g), &h) in dx_row.iter_mut().zip(dy_row.iter()).zip(xhat_row.iter()) {
                *d = k * (g - mean_dy - h * mean_dy_xhat);
            }
            (dgamma as f32, dbeta as f32)
        })
        .collect();
    (dx, sums.iter().map(|s| s.0).collect(), sums.iter().map(|s| s.1).collect())
}

/// Graph aggregation `y = sum_k z_k (A_k * M_k)` (ST-GCN's `einsum('nkctv,kvw->nctw')`): `z` is
/// `(K * C_out, L)` with `L = N T V`, `a_eff` is `(K, V, W)`; the result is `(C_out, N T W)`.
pub(crate) fn graph_aggregate(
    z: ArrayView2<'_, f32>,
    a_eff: ArrayView3<'_, f32>,
    c_out: usize,
) -> Array2<f32> {
    let (n_subsets, n_in, n_out) = a_eff.dim();
    let rows_per_subset = z.len() / (n_subsets * n_in);
    let z_flat = z.as_standard_layout();
    let z_rows =
        z_flat.view().into_shape_with_order((n_subsets * rows_per_subset, n_in)).expect("contiguous z");
    let mut y = Array2::<f32>::zeros((rows_per_subset, n_out));
    for k in 0..n_subsets {
        let z_k = z_rows.slice(s![k * rows_per_subset..(k + 1) * rows_per_subset, ..]);
        csgn_linalg::gemm(y.view_mut(), k > 0, z_k, a_eff.index_axis(Axis(0), k), 1.0);
    }
    let columns = rows_per_subset * n_out / c_out;
    y.into_shape_with_order((c_out, columns)).expect("contiguous y")
}

/// Backward of [`graph_aggregate`]: returns `(dz, d a_eff)` for the upstream gradient `dy`
/// (`(C_out, N T W)`).
pub(crate) fn graph_aggregate_backward(
    dy: ArrayView2<'_, f32>,
    z: ArrayView2<'_, f32>,
    a_eff: ArrayView3<'_, f32>,
) -> (Array2<f32>, Array3<f32>) {
    let (n_subsets, n_in, n_out) = a_eff.dim();
    let rows_per_subset = z.len() / (n_subsets * n_in);
    let dy_rows = dy.into_shape_with_order((rows_per_subset, n_out)).expect("contiguous dy");
    let z_rows = z.into_shape_with_order((n_subsets * rows_per_subset, n_in)).expect("contiguous z");
    let mut dz = Array2::<f32>::zeros((n_subsets * rows_per_subset, n_in));
    let mut da = Array3::<f32>::zeros((n_subsets, n_in, n_out));
    for k in 0..n_subsets {
        let rows = k * rows_per_subset..(k + 1) * rows_per_subset;
        let a_k = a_eff.index_axis(Axis(0), k);
        csgn_linalg::gemm(dz.slice_mut(s![rows.clone(), ..]), false, dy_rows, a_k.t(), 1.0);
        csgn_linalg::gemm(da.index_axis_mut(Axis(0), k), false, z_rows.slice(s![rows, ..]).t(), dy_rows, 1.0);
    }
    let z_shape = z.raw_dim();
    (dz.into_shape_with_order(z_shape).expect("contiguous dz"), da)
}

/// The layout of a temporal convolution with kernel `K_t`, stride `s` and padding `(K_t - 1) / 2`,
/// lowered to `K_t` accumulated matrix products on shifted views.
///
/// The zero-padded input of length `T_p = T + 2p` (rounded up to a multiple of `s`) is split into `s`
/// phases, phase `r` holding padded frames `r, r + s, r + 2s, ...` (`Q = T_p / s` frames per sample).
/// Output frame `t` reads padded frame `s t + k = s (t + k div s) + (k mod s)`, i.e. frame
/// `t + k div s` of phase `k mod s`; over sample `n`'s flattened `(Q, V)` columns that is the
/// contiguous window starting at `n Q V + (k div s) V`, so `Y_n = sum_k W_k X_{k mod s}[:, window_k]`
/// with no im2col copy. Each phase buffer carries `(K_t div s + 1) V` zero columns at its end.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TemporalPlan {
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
    pub t_in: usize,
    pub t_out: usize,
    pub q: usize,
    pub n_samples: usize,
    pub n_joints: usize,
}

impl TemporalPlan {
    pub fn new(kernel: usize, stride: usize, geometry: Geometry) -> TemporalPlan {
        let padding = (kernel - 1) / 2;
        let t_padded = geometry.n_frames + 2 * padding;
        assert!(
            t_padded >= kernel,
            "temporal conv: {} frames are too short for kernel {kernel}",
            geometry.n_frames
        );
        let t_out = (t_padded - kernel) / stride + 1;
        TemporalPlan {
            kernel,
            stride,
            padding,
            t_in: geometry.n_frames,
            t_out,
            q: t_padded.div_ceil(stride),
            n_samples: geometry.n_samples,
            n_joints: geometry.n_joints,
        }
    }

    fn phase_columns(&self) -> usize {
        (self.n_samples * self.q + self.kernel / self.stride + 1) * self.n_joints
    }

    fn shift(&self, k: usize) -> usize {
        (k / self.stride) * self.n_joints
    }

    /// The output geometry.
    pub fn output(&self) -> Geometry {
        Geometry { n_samples: self.n_samples, n_frames: self.t_out, n_joints: self.n_joints }
    }

    /// Splits the channel-major input `(C, N T V)` into the `s` zero-padded phases `(C, phase_columns)`.
    pub fn phases(&self, x: ArrayView2<'_, f32>) -> Vec<Array2<f32>> {
        let (channels, v) = (x.nrows(), self.n_joints);
        (0..self.stride)
            .map(|r| {
                let mut phase = Array2::<f32>::zeros((channels, self.phase_columns()));
                phase.axis_iter_mut(Axis(0)).into_par_iter().zip(x.axis_iter(Axis(0))).for_each(
                    |(mut dst, src)| {
                        let dst = dst.as_slice_mut().expect("contiguous phase row");
                        let src = src.to_slice().expect("contiguous input row");
                        for n in 0..self.n_samples {
                            for q in 0..self.q {
                                let padded = q * self.stride + r;
                                if padded < self.padding || padded - self.padding >= self.t_in {
                                    continue;
                                }
                                let t = padded - self.padding;
                                let from = (n * self.t_in + t) * v;
                                let to = (n * self.q + q) * v;
                                dst[to..to + v].copy_from_slice(&src[from..from + v]);
                            }
                        }
                    },
                );
                phase
            })
            .collect()
    }

    /// `Y = conv_t(X)` from the phases of `X` and the weight `(K_t, C_out, C_in)`: `(C_out, N T_out V)`.
    ///
    /// One sequential product per sample and tap, samples in parallel: sample `n`'s output block reads
    /// the columns `n Q V + shift_k .. + T_out V` of its phase, so no output is computed and dropped.
    pub fn forward(&self, phases: &[Array2<f32>], weight: ArrayView3<'_, f32>) -> Array2<f32> {
        let c_out = weight.shape()[1];
        let out_len = self.t_out * self.n_joints;
        let q_len = self.q * self.n_joints;
        let mut y = Array2::<f32>::zeros((c_out, self.n_samples * out_len));
        y.axis_chunks_iter_mut(Axis(1), out_len).into_par_iter().enumerate().for_each(|(n, mut y_n)| {
            for k in 0..self.kernel {
                let start = n * q_len + self.shift(k);
                gemm_with(
                    y_n.view_mut(),
                    k > 0,
                    weight.index_axis(Axis(0), k),
                    phases[k % self.stride].slice(s![.., start..start + out_len]),
                    1.0,
                    Threading::Sequential,
                );
            }
        });
        y
    }

    /// Backward: the weight gradient `(K_t, C_out, C_in)` and, when `need_input`, the input gradient
    /// `(C_in, N T V)`.
    ///
    /// The weight gradient sums per-group partial products over fixed groups of samples in a fixed
    /// order, so its bits do not depend on the thread count.
    pub fn backward(
        &self,
        dy: ArrayView2<'_, f32>,
        phases: &[Array2<f32>],
        weight: ArrayView3<'_, f32>,
        need_input: bool,
    ) -> (Array3<f32>, Option<Array2<f32>>) {
        const GROUP: usize = 4;
        let (_, c_out, c_in) = weight.dim();
        let out_len = self.t_out * self.n_joints;
        let q_len = self.q * self.n_joints;
        let groups: Vec<usize> = (0..self.n_samples.div_ceil(GROUP)).collect();
        let partials: Vec<Array3<f32>> = groups
            .into_par_iter()
            .map(|group| {
                let mut dw = Array3::<f32>::zeros((self.kernel, c_out, c_in));
                for n in group * GROUP..((group + 1) * GROUP).min(self.n_samples) {
                    let dy_n = dy.slice(s![.., n * out_len..(n + 1) * out_len]);
                    for k in 0..self.kernel {
                        let start = n * q_len + self.shift(k);
                        gemm_with(
                            dw.index_axis_mut(Axis(0), k),
                            true,
                            dy_n,
                            phases[k % self.stride].slice(s![.., start..start + out_len]).t(),
                            1.0,
                            Threading::Sequential,
                        );
                    }
                }
                dw
            })
            .collect();
        let mut dw = Array3::<f32>::zeros((self.kernel, c_out, c_in));
        for partial in &partials {
            dw += partial;
        }
        if !need_input {
            return (dw, None);
        }
        let mut d_phases: Vec<Array2<f32>> =
            (0..self.stride).map(|_| Array2::<f32>::zeros((c_in, self.phase_columns()))).collect();
        {
            // Sample n only touches columns n Q V .. (n + 1) Q V of every phase: disjoint blocks.
            let mut per_sample: Vec<Vec<ndarray::ArrayViewMut2<'_, f32>>> =
                (0..self.n_samples).map(|_| Vec::with_capacity(self.stride)).collect();
            for phase in d_phases.iter_mut() {
                for (n, block) in phase.axis_chunks_iter_mut(Axis(1), q_len).take(self.n_samples).enumerate()
                {
                    per_sample[n].push(block);
                }
            }
            per_sample.into_par_iter().enumerate().for_each(|(n, mut blocks)| {
                let dy_n = dy.slice(s![.., n * out_len..(n + 1) * out_len]);
                for k in 0..self.kernel {
                    let shift = self.shift(k);
                    gemm_with(
                        blocks[k % self.stride].slice_mut(s![.., shift..shift + out_len]),
                        true,
                        weight.index_axis(Axis(0), k).t(),
                        dy_n,
                        1.0,
                        Threading::Sequential,
                    );
                }
            });
        }
        (dw, Some(self.merge_phases(&d_phases, c_in)))
    }

    /// The adjoint of [`TemporalPlan::phases`]: gathers phase gradients back onto `(C, N T V)`.
    fn merge_phases(&self, d_phases: &[Array2<f32>], channels: usize) -> Array2<f32> {
        let v = self.n_joints;
        let mut dx = Array2::<f32>::zeros((channels, self.n_samples * self.t_in * v));
        dx.axis_iter_mut(Axis(0)).into_par_iter().enumerate().for_each(|(c, mut dst)| {
            let dst = dst.as_slice_mut().expect("contiguous");
            for n in 0..self.n_samples {
                for t in 0..self.t_in {
                    let padded = t + self.padding;
                    let (q, r) = (padded / self.stride, padded % self.stride);
                    let src = d_phases[r].row(c);
                    let src = src.to_slice().expect("contiguous");
                    let from = (n * self.q + q) * v;
                    let to = (n * self.t_in + t) * v;
                    dst[to..to + v].copy_from_slice(&src[from..from + v]);
                }
            }
        });
        dx
    }
}

/// Keeps every `stride`-th frame of a channel-major activation (the input of a strided 1x1 residual).
pub(crate) fn subsample_frames(
    x: ArrayView2<'_, f32>,
    geometry: Geometry,
    stride: usize,
    t_out: usize,
) -> Array2<f32> {
    if stride == 1 && t_out == geometry.n_frames {
        return x.to_owned();
    }
    let v = geometry.n_joints;
    let mut out = Array2::<f32>::zeros((x.nrows(), geometry.n_samples * t_out * v));
    out.axis_iter_mut(Axis(0)).into_par_iter().zip(x.axis_iter(Axis(0))).for_each(|(mut dst, src)| {
        let dst = dst.as_slice_mut().expect("contiguous");
        let src = src.to_slice().expect("contiguous");
        for n in 0..geometry.n_samples {
            for t in 0..t_out {
                let from = (n * geometry.n_frames + t * stride) * v;
                let to = (n * t_out + t) * v;
                dst[to..to + v].copy_from_slice(&src[from..from + v]);
            }
        }
    });
    out
}

/// The adjoint of [`subsample_frames`].
pub(crate) fn subsample_frames_backward(
    dy: ArrayView2<'_, f32>,
    geometry: Geometry,
    stride: usize,
    t_out: usize,
) -> Array2<f32> {
    if stride == 1 && t_out == geometry.n_frames {
        return dy.to_owned();
    }
    let v = geometry.n_joints;
    let mut dx = Array2::<f32>::zeros((dy.nrows(), geometry.columns()));
    dx.axis_iter_mut(Axis(0)).into_par_iter().zip(dy.axis_iter(Axis(0))).for_each(|(mut dst, src)| {
        let dst = dst.as_slice_mut().expect("contiguous");
        let src = src.to_slice().expect("contiguous");
        for n in 0..geometry.n_samples {
            for t in 0..t_out {
                let to = (n * geometry.n_frames + t * stride) * v;
                let from = (n * t_out + t) * v;
                dst[to..to + v].copy_from_slice(&src[from..from + v]);
            }
        }
    });
    dx
}

/// Global average pooling over frames and joints: `(C, N T V)` to `(N, C)`.
pub(crate) fn global_average_pool(x: ArrayView2<'_, f32>, geometry: Geometry) -> Array2<f32> {
    let per_sample = geometry.n_frames * geometry.n_joints;
    let pooled: Vec<Vec<f32>> = x
        .axis_iter(Axis(0))
        .into_par_iter()
        .map(|row| {
            let row = row.to_slice().expect("contiguous");
            row.chunks(per_sample)
                .map(|chunk| (chunk.iter().map(|&v| f64::from(v)).sum::<f64>() / per_sample as f64) as f32)
                .collect()
        })
        .collect();
    let channels = pooled.len();
    Array2::from_shape_fn((geometry.n_samples, channels), |(n, c)| pooled[c][n])
}

/// The adjoint of [`global_average_pool`].
pub(crate) fn global_average_pool_backward(d_pooled: ArrayView2<'_, f32>, geometry: Geometry) -> Array2<f32> {
    let per_sample = geometry.n_frames * geometry.n_joints;
    let scale = 1.0 / per_sample as f32;
    let channels = d_pooled.ncols();
    let mut dx = Array2::<f32>::zeros((channels, geometry.columns()));
    dx.axis_iter_mut(Axis(0)).into_par_iter().enumerate().for_each(|(c, mut row)| {
        let row = row.as_slice_mut().expect("contiguous");
        for (n, chunk) in row.chunks_mut(per_sample).enumerate() {
            chunk.fill(d_pooled[[n, c]] * scale);
        }
    });
    dx
}
