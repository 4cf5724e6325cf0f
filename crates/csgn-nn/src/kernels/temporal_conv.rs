//! Temporal convolution on `(N, C, T, V)` skeleton tensors: a 1-D convolution along the time axis `T`,
//! applied to every vertex `v` with the same weights (ST-GCN's `(K_t, 1)` convolution, paper Section 3.2).
//!
//! With input `x` of shape `(N, C_in, T, V)`, weight `w` of shape `(C_out, C_in, K_t)`, stride `s`,
//! zero padding `p` and dilation `d`, the output has shape `(N, C_out, T_out, V)` with
//! `T_out = (T + 2p - d (K_t - 1) - 1) / s + 1` and
//!
//! `y[n, o, t, v] = sum_{c, k} w[o, c, k] x[n, c, t s - p + k d, v]` (zero outside `0..T`).
//!
//! The fast kernels lower the convolution to matrix products through [`csgn_linalg`], one per kernel
//! tap on a shifted window of the input (no im2col copy; strided inputs are first split into phases),
//! run samples in parallel on rayon and are deterministic: every output element is
//! computed by the same sequence of operations whatever the thread count, and the weight gradient sums
//! per-chunk partial products in a fixed chunk order whose chunk boundaries do not depend on the thread
//! count.

use csgn_linalg::faer_engine::gemm_with;
use csgn_linalg::{Element, Threading};
use ndarray::{Array3, Array4, ArrayView2, ArrayView3, ArrayView4, ArrayViewMut2, Axis, Zip, s};
use rayon::prelude::*;

use crate::kernels::copy::standard_cow;

/// Number of partial sums of the weight gradient (consecutive chunks of the batch). Fixed, so that the
/// summation order (and hence the bits of the result) does not depend on how many threads run.
const WEIGHT_GRAD_CHUNKS: usize = 8;

/// Kernel size, stride, zero padding and dilation of a temporal convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ConvGeometry {
    /// Temporal kernel size `K_t` (at least 1).
    pub kernel_size: usize,
    /// Stride `s` along time (at least 1).
    pub stride: usize,
    /// Zero padding `p` added at both ends of the time axis.
    pub padding: usize,
    /// Dilation `d` between kernel taps (at least 1).
    pub dilation: usize,
}

impl ConvGeometry {
    /// A geometry with the given kernel size, stride, padding and dilation.
    ///
    /// Panics if the kernel size, stride or dilation is zero.
    pub fn new(kernel_size: usize, stride: usize, padding: usize, dilation: usize) -> Self {
        assert!(
            kernel_size >= 1 && stride >= 1 && dilation >= 1,
            "ConvGeometry: kernel size ({kernel_size}), stride ({stride}) and dilation ({dilation}) must be \
             at least 1"
        );
        Self { kernel_size, stride, padding, dilation }
    }

    /// Output length `T_out = (T + 2p - d (K_t - 1) - 1) / s + 1`, or `None` when the (padded) input is
    /// shorter than the dilated kernel.
    pub fn output_len(&self, t_in: usize) -> Option<usize> {
        let span = self.dilation * (self.kernel_size - 1) + 1;
        let padded = t_in + 2 * self.padding;
        if padded < span { None } else { Some((padded - span) / self.stride + 1) }
    }

    /// Input time index read by output step `t_out` and tap `k`, or `None` when it falls into the padding.
    #[inline]
    pub fn input_index(&self, t_out: usize, k: usize, t_in: usize) -> Option<usize> {
        let idx = (t_out * self.stride + k * self.dilation) as isize - self.padding as isize;
        if idx >= 0 && (idx as usize) < t_in { Some(idx as usize) } else { None }
    }

    fn output_len_or_panic(&self, op: &str, t_in: usize) -> usize {
        self.output_len(t_in).unwrap_or_else(|| {
            panic!(
                "{op}: input length {t_in} with padding {} is shorter than the dilated kernel {self:?}",
                self.padding
            )
        })
    }
}

/// One kernel tap `k` as a shifted window of the phase-split input: output steps `t0..t1` read
/// frames `src_start..src_start + (t1 - t0)` of phase `phase` (input frames `phase, phase + s, ...`).
#[derive(Debug, Clone, Copy)]
struct Tap {
    k: usize,
    phase: usize,
    src_start: usize,
    t0: usize,
    t1: usize,
}

/// The taps that read inside the input, and the frames per phase `ceil(T / s)`.
///
/// Output step `t` and tap `k` read input frame `t s + o` with `o = k d - p`; writing
/// `o = shift s + phase` (Euclidean division), that is frame `t + shift` of phase `phase`.
fn taps(geom: &ConvGeometry, t_in: usize, t_out: usize) -> (usize, Vec<Tap>) {
    let s = geom.stride;
    let t_phase = t_in.div_ceil(s);
    let taps = (0..geom.kernel_size)
        .filter_map(|k| {
            let o = (k * geom.dilation) as isize - geom.padding as isize;
            let phase = o.rem_euclid(s as isize) as usize;
            let shift = o.div_euclid(s as isize);
            let len = if phase < t_in { (t_in - phase).div_ceil(s) } else { 0 } as isize;
            let t0 = (-shift).max(0);
            let t1 = (t_out as isize).min(len - shift);
            (t0 < t1).then(|| Tap {
                k,
                phase,
                src_start: (t0 + shift) as usize,
                t0: t0 as usize,
                t1: t1 as usize,
            })
        })
        .collect();
    (t_phase, taps)
}

/// One sample `(C, T, V)` split into `s` phases `(s, C, ceil(T / s), V)` (zero-padded), so that every
/// tap reads a contiguous window of each row; for stride 1 the sample itself.
fn phased<'a, T: Element>(
    x_n: &'a [T],
    (c_in, t_in, n_vertices): (usize, usize, usize),
    s: usize,
) -> std::borrow::Cow<'a, [T]> {
    if s == 1 {
        return std::borrow::Cow::Borrowed(x_n);
    }
    let t_phase = t_in.div_ceil(s);
    let mut out = vec![T::zero(); s * c_in * t_phase * n_vertices];
    for c in 0..c_in {
        for t in 0..t_in {
            let dst = (((t % s) * c_in + c) * t_phase + t / s) * n_vertices;
            let src = (c * t_in + t) * n_vertices;
            out[dst..dst + n_vertices].copy_from_slice(&x_n[src..src + n_vertices]);
        }
    }
    std::borrow::Cow::Owned(out)
}

/// The window of `tap` in a phase-split sample, `(C, (t1 - t0) V)`.
fn window<'a, T>(
    phased: &'a [T],
    tap: &Tap,
    (c, t_phase, n_vertices): (usize, usize, usize),
) -> ArrayView2<'a, T> {
    let block = &phased[tap.phase * c * t_phase * n_vertices..(tap.phase + 1) * c * t_phase * n_vertices];
    let all = ArrayView2::from_shape((c, t_phase * n_vertices), block).expect("phase block shape");
    all.slice_move(s![.., tap.src_start * n_vertices..(tap.src_start + tap.t1 - tap.t0) * n_vertices])
}

/// The weight as `K_t` contiguous `(C_out, C_in)` matrices.
fn taps_first<T: Element>(w: ArrayView3<'_, T>) -> Array3<T> {
    w.permuted_axes([2, 0, 1]).as_standard_layout().into_owned()
}

/// A zeroed `(N, C, T, V)` array (from the buffer pool when large).
fn zeroed4<T: Element>(shape: [usize; 4]) -> Array4<T> {
    crate::pool::filled(&shape, T::zero()).into_dimensionality::<ndarray::Ix4>().expect("four axes")
}

fn check_weight(op: &str, x_shape: &[usize], w_shape: &[usize], geom: &ConvGeometry) {
    assert!(
        w_shape[1] == x_shape[1] && w_shape[2] == geom.kernel_size,
        "{op}: weight {w_shape:?} does not fit input {x_shape:?} with kernel size {}",
        geom.kernel_size
    );
}

/// Forward temporal convolution `y = conv_t(x, w)`: `x` is `(N, C_in, T, V)`, `w` is `(C_out, C_in, K_t)`,
/// the result is `(N, C_out, T_out, V)`.
///
/// Every sample is `K_t` accumulated products `W_k @ window_k(x_n)` of `(C_out, C_in)` by a shifted
/// window of the (phase-split, for stride > 1) input; no im2col copy.
///
/// Panics (naming both shapes) if the weight does not fit the input or the input is too short.
pub fn temporal_conv_forward<T: Element>(
    x: ArrayView4<'_, T>,
    w: ArrayView3<'_, T>,
    geom: &ConvGeometry,
) -> Array4<T> {
    check_weight("temporal_conv_forward", x.shape(), w.shape(), geom);
    let (n_batch, c_in, t_in, n_vertices) = x.dim();
    let c_out = w.shape()[0];
    let t_out = geom.output_len_or_panic("temporal_conv_forward", t_in);
    let x = standard_cow(x);
    let w_taps = taps_first(w);
    let (t_phase, taps) = taps(geom, t_in, t_out);
    let mut y = zeroed4([n_batch, c_out, t_out, n_vertices]);
    Zip::from(y.axis_iter_mut(Axis(0))).and(x.axis_iter(Axis(0))).par_for_each(|y_n, x_n| {
        let x_flat = x_n.to_slice().expect("standard layout");
        let x_ph = phased(x_flat, (c_in, t_in, n_vertices), geom.stride);
        let mut y_n: ArrayViewMut2<'_, T> =
            y_n.into_shape_with_order((c_out, t_out * n_vertices)).expect("output sample is contiguous");
        for tap in &taps {
            let src = window(&x_ph, tap, (c_in, t_phase, n_vertices));
            let dst = y_n.slice_mut(s![.., tap.t0 * n_vertices..tap.t1 * n_vertices]);
            gemm_with(dst, true, w_taps.index_axis(Axis(0), tap.k), src, T::one(), Threading::Sequential);
        }
    });
    y
}

/// Input gradient of the temporal convolution (a transposed convolution): given `gy`
/// (`(N, C_out, T_out, V)`) and `w` (`(C_out, C_in, K_t)`), returns `gx` (`(N, C_in, t_in, V)`) with
/// `gx[n, c, t_in, v] = sum_{o, k, t : t s - p + k d = t_in} w[o, c, k] gy[n, o, t, v]`.
///
/// Every sample accumulates `W_k^T @ gy_n` into the shifted windows (of the phase-split gradient for
/// stride > 1).
///
/// `t_in` is needed because several input lengths give the same output length when the stride exceeds 1.
/// Panics (naming the shapes) if `gy` does not have the output length of `t_in` or the weight does not fit.
pub fn temporal_conv_input_grad<T: Element>(
    gy: ArrayView4<'_, T>,
    w: ArrayView3<'_, T>,
    geom: &ConvGeometry,
    t_in: usize,
) -> Array4<T> {
    let (n_batch, c_out, t_out, n_vertices) = gy.dim();
    let (w_out, c_in, k_t) = w.dim();
    let expected_t_out = geom.output_len_or_panic("temporal_conv_input_grad", t_in);
    assert!(
        w_out == c_out && k_t == geom.kernel_size && t_out == expected_t_out,
        "temporal_conv_input_grad: output gradient {:?} does not fit weight {:?} and input length {t_in} \
         ({geom:?} gives output length {expected_t_out})",
        gy.shape(),
        w.shape()
    );
    let gy = standard_cow(gy);
    let w_taps = taps_first(w);
    let (t_phase, taps) = taps(geom, t_in, t_out);
    let s = geom.stride;
    let mut gx = zeroed4([n_batch, c_in, t_in, n_vertices]);
    Zip::from(gx.axis_iter_mut(Axis(0))).and(gy.axis_iter(Axis(0))).par_for_each(|mut gx_n, gy_n| {
        let gy_n =
            gy_n.into_shape_with_order((c_out, t_out * n_vertices)).expect("gradient sample is contiguous");
        let gx_flat = gx_n.as_slice_mut().expect("fresh gradient is contiguous");
        let mut split = if s == 1 { Vec::new() } else { vec![T::zero(); s * c_in * t_phase * n_vertices] };
        let target: &mut [T] = if s == 1 { gx_flat } else { &mut split };
        for tap in &taps {
            let block_len = c_in * t_phase * n_vertices;
            let block = &mut target[tap.phase * block_len..(tap.phase + 1) * block_len];
            let mut all =
                ArrayViewMut2::from_shape((c_in, t_phase * n_vertices), block).expect("phase block shape");
            let dst = all.slice_mut(s![
                ..,
                tap.src_start * n_vertices..(tap.src_start + tap.t1 - tap.t0) * n_vertices
            ]);
            let src = gy_n.slice(s![.., tap.t0 * n_vertices..tap.t1 * n_vertices]);
            gemm_with(dst, true, w_taps.index_axis(Axis(0), tap.k).t(), src, T::one(), Threading::Sequential);
        }
        if s > 1 {
            let gx_flat = gx_n.as_slice_mut().expect("fresh gradient is contiguous");
            for c in 0..c_in {
                for t in 0..t_in {
                    let src = (((t % s) * c_in + c) * t_phase + t / s) * n_vertices;
                    let dst = (c * t_in + t) * n_vertices;
                    gx_flat[dst..dst + n_vertices].copy_from_slice(&split[src..src + n_vertices]);
                }
            }
        }
    });
    gx
}

/// Weight gradient of the temporal convolution: given the input `x` (`(N, C_in, T, V)`) and the output
/// gradient `gy` (`(N, C_out, T_out, V)`), returns `gw` (`(C_out, C_in, K_t)`) with
/// `gw[o, c, k] = sum_{n, t, v} gy[n, o, t, v] x[n, c, t s - p + k d, v]`.
///
/// The batch is cut into [`WEIGHT_GRAD_CHUNKS`] fixed chunks; within a chunk every sample's products
/// `gy_n window_k(x_n)^T` accumulate into one `(K_t, C_out, C_in)` sum (one long product over the
/// chunk's samples), and the chunk sums are added in chunk order.
///
/// Panics (naming both shapes) if the shapes do not fit.
pub fn temporal_conv_weight_grad<T: Element>(
    x: ArrayView4<'_, T>,
    gy: ArrayView4<'_, T>,
    geom: &ConvGeometry,
) -> Array3<T> {
    let (n_batch, c_in, t_in, n_vertices) = x.dim();
    let (gy_batch, c_out, t_out, gy_vertices) = gy.dim();
    let expected_t_out = geom.output_len_or_panic("temporal_conv_weight_grad", t_in);
    assert!(
        gy_batch == n_batch && gy_vertices == n_vertices && t_out == expected_t_out,
        "temporal_conv_weight_grad: input {:?} and output gradient {:?} do not fit ({geom:?} gives output \
         length {expected_t_out})",
        x.shape(),
        gy.shape()
    );
    let k_t = geom.kernel_size;
    let x = standard_cow(x);
    let gy = standard_cow(gy);
    let (t_phase, taps) = taps(geom, t_in, t_out);
    let chunk_len = n_batch.div_ceil(WEIGHT_GRAD_CHUNKS).max(1);
    let n_chunks = n_batch.div_ceil(chunk_len);
    let partials: Vec<Array3<T>> = (0..n_chunks)
        .into_par_iter()
        .map(|chunk| {
            let mut acc = Array3::<T>::zeros((k_t, c_out, c_in));
            let start = chunk * chunk_len;
            for n in start..(start + chunk_len).min(n_batch) {
                let x_n = x.index_axis(Axis(0), n);
                let x_ph =
                    phased(x_n.to_slice().expect("standard layout"), (c_in, t_in, n_vertices), geom.stride);
                let gy_n = gy
                    .index_axis(Axis(0), n)
                    .into_shape_with_order((c_out, t_out * n_vertices))
                    .expect("gradient sample is contiguous");
                for tap in &taps {
                    let src = window(&x_ph, tap, (c_in, t_phase, n_vertices));
                    let g = gy_n.slice(s![.., tap.t0 * n_vertices..tap.t1 * n_vertices]);
                    gemm_with(
                        acc.index_axis_mut(Axis(0), tap.k),
                        true,
                        g,
                        src.t(),
                        T::one(),
                        Threading::Sequential,
                    );
                }
            }
            acc
        })
        .collect();
    let mut total = Array3::<T>::zeros((k_t, c_out, c_in));
    for partial in &partials {
        total += partial;
    }
    total.permuted_axes([1, 2, 0]).as_standard_layout().into_owned()
}

/// Slow nested-loop references of the three kernels, written straight from the defining sums.
pub mod reference {
    use super::ConvGeometry;
    use csgn_linalg::Element;
    use ndarray::{Array3, Array4, ArrayView3, ArrayView4};

    /// `y[n, o, t, v] = sum_{c, k} w[o, c, k] x[n, c, t s - p + k d, v]`.
    pub fn temporal_conv_forward<T: Element>(
        x: ArrayView4<'_, T>,
        w: ArrayView3<'_, T>,
        geom: &ConvGeometry,
    ) -> Array4<T> {
        let (n_batch, c_in, t_in, n_vertices) = x.dim();
        let c_out = w.shape()[0];
        let t_out = geom.output_len(t_in).expect("reference forward: input too short");
        let mut y = Array4::<T>::zeros((n_batch, c_out, t_out, n_vertices));
        for n in 0..n_batch {
            for o in 0..c_out {
                for t in 0..t_out {
                    for v in 0..n_vertices {
                        let mut acc = T::zero();
                        for c in 0..c_in {
                            for k in 0..geom.kernel_size {
                                if let Some(ti) = geom.input_index(t, k, t_in) {
                                    acc += w[[o, c, k]] * x[[n, c, ti, v]];
                                }
                            }
                        }
                        y[[n, o, t, v]] = acc;
                    }
                }
            }
        }
        y
    }

    /// `gx[n, c, i, v] = sum_{o, k, t : t s - p + k d = i} w[o, c, k] gy[n, o, t, v]`.
    pub fn temporal_conv_input_grad<T: Element>(
        gy: ArrayView4<'_, T>,
        w: ArrayView3<'_, T>,
        geom: &ConvGeometry,
        t_in: usize,
    ) -> Array4<T> {
        let (n_batch, c_out, t_out, n_vertices) = gy.dim();
        let c_in = w.shape()[1];
        let mut gx = Array4::<T>::zeros((n_batch, c_in, t_in, n_vertices));
        for n in 0..n_batch {
            for c in 0..c_in {
                for i in 0..t_in {
                    for v in 0..n_vertices {
                        let mut acc = T::zero();
                        for o in 0..c_out {
                            for k in 0..geom.kernel_size {
                                for t in 0..t_out {
                                    if geom.input_index(t, k, t_in) == Some(i) {
                                        acc += w[[o, c, k]] * gy[[n, o, t, v]];
                                    }
                                }
                            }
                        }
                        gx[[n, c, i, v]] = acc;
                    }
                }
            }
        }
        gx
    }

    /// `gw[o, c, k] = sum_{n, t, v} gy[n, o, t, v] x[n, c, t s - p + k d, v]`.
    pub fn temporal_conv_weight_grad<T: Element>(
        x: ArrayView4<'_, T>,
        gy: ArrayView4<'_, T>,
        geom: &ConvGeometry,
    ) -> Array3<T> {
        let (n_batch, c_in, t_in, n_vertices) = x.dim();
        let (_, c_out, t_out, _) = gy.dim();
        let mut gw = Array3::<T>::zeros((c_out, c_in, geom.kernel_size));
        for o in 0..c_out {
            for c in 0..c_in {
                for k in 0..geom.kernel_size {
                    let mut acc = T::zero();
                    for n in 0..n_batch {
                        for t in 0..t_out {
                            if let Some(ti) = geom.input_index(t, k, t_in) {
                                for v in 0..n_vertices {
                                    acc += gy[[n, o, t, v]] * x[[n, c, ti, v]];
                                }
                            }
                        }
                    }
                    gw[[o, c, k]] = acc;
                }
            }
        }
        gw
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array3, Array4};

    fn ramp4(shape: (usize, usize, usize, usize), scale: f64) -> Array4<f64> {
        Array4::from_shape_fn(shape, |(a, b, c, d)| ((a * 7 + b * 5 + c * 3 + d) as f64 * scale).sin())
    }

    #[test]
    fn fast_matches_reference_on_a_strided_dilated_case() {
        let geom = ConvGeometry::new(3, 2, 2, 2);
        let x = ramp4((3, 2, 9, 4), 0.37);
        let w = Array3::from_shape_fn((5, 2, 3), |(a, b, c)| ((a * 3 + b * 2 + c) as f64 * 0.21).cos());
        let y = temporal_conv_forward(x.view(), w.view(), &geom);
        let y_ref = reference::temporal_conv_forward(x.view(), w.view(), &geom);
        assert_eq!(y.dim(), y_ref.dim());
        assert!(y.iter().zip(y_ref.iter()).all(|(a, b)| (a - b).abs() < 1e-12));
        let gy = ramp4(y.dim(), 0.11);
        let gx = temporal_conv_input_grad(gy.view(), w.view(), &geom, 9);
        let gx_ref = reference::temporal_conv_input_grad(gy.view(), w.view(), &geom, 9);
        assert!(gx.iter().zip(gx_ref.iter()).all(|(a, b)| (a - b).abs() < 1e-12));
        let gw = temporal_conv_weight_grad(x.view(), gy.view(), &geom);
        let gw_ref = reference::temporal_conv_weight_grad(x.view(), gy.view(), &geom);
        assert!(gw.iter().zip(gw_ref.iter()).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn output_len_follows_the_formula() {
        assert_eq!(ConvGeometry::new(9, 1, 4, 1).output_len(64), Some(64));
        assert_eq!(ConvGeometry::new(9, 2, 4, 1).output_len(64), Some(32));
        assert_eq!(ConvGeometry::new(3, 1, 0, 3).output_len(6), None);
    }
}
