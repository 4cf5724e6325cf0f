//! Graph aggregation of ST-GCN's graph convolution (CSGN paper section 3.2; ST-GCN's
//! `ConvTemporalGraphical`, `net/utils/tgcn.py` in github.com/yysijie/st-gcn): the vertex
//! contraction of `K` channel groups with the `K` matrices of a partition,
//!
//! `y[n, c, t, w] = sum_k sum_v h[n, k, c, t, v] a[k, v, w]`,
//!
//! with `h` of shape `(N, K, C, T, V)`, `a` of shape `(K, V, W)` and `y` of shape `(N, C, T, W)`. The
//! op is bilinear; its two adjoints are
//!
//! - the transpose `gh[n, k, c, t, v] = sum_w g[n, c, t, w] a[k, v, w]` (`(N, K, C, T, V)`), and
//! - the weight gradient `ga[k, v, w] = sum_{n, c, t} h[n, k, c, t, v] g[n, c, t, w]` (`(K, V, W)`).
//!
//! Every sample's `(k, c, t)` rows are contiguous in `h`, so each kernel is a sequence of matrix
//! products `(C T, V) @ (V, W)` on row blocks, with no permuted copy of `h`. Row blocks have a fixed
//! length and every output element is computed by one sequence of products whose order does not depend
//! on the thread count; the weight gradient sums fixed per-block partial products in block order. So
//! the results are bitwise the same however many threads run.

use csgn_linalg::faer_engine::gemm_with;
use csgn_linalg::{Element, Threading};
use ndarray::{
    Array3, Array4, Array5, ArrayView2, ArrayView3, ArrayView4, ArrayView5, ArrayViewMut2, Axis, s,
};
use rayon::prelude::*;

use crate::kernels::copy::standard_cow;

/// Rows `(c, t)` of one sample per block of work.
const ROW_BLOCK: usize = 1024;

fn check_shapes(op: &str, h_shape: &[usize], a_shape: &[usize], g_shape: &[usize]) {
    let fits = h_shape[0] == g_shape[0]
        && h_shape[1] == a_shape[0]
        && h_shape[2] == g_shape[1]
        && h_shape[3] == g_shape[2]
        && h_shape[4] == a_shape[1]
        && g_shape[3] == a_shape[2];
    assert!(
        fits,
        "{op}: groups {h_shape:?} (N, K, C, T, V), partition {a_shape:?} (K, V, W) and output {g_shape:?} \
         (N, C, T, W) do not fit"
    );
}

/// A zeroed `(N, C, T, W)` array (from the buffer pool when large).
fn zeroed4<T: Element>(shape: [usize; 4]) -> Array4<T> {
    crate::pool::filled(&shape, T::zero()).into_dimensionality::<ndarray::Ix4>().expect("four axes")
}

/// Row blocks `(start, end)` of `rows` rows.
fn blocks(rows: usize) -> Vec<(usize, usize)> {
    (0..rows.div_ceil(ROW_BLOCK).max(1)).map(|b| (b * ROW_BLOCK, ((b + 1) * ROW_BLOCK).min(rows))).collect()
}

/// `y[n, c, t, w] = sum_k sum_v h[n, k, c, t, v] a[k, v, w]`.
///
/// Panics naming the shapes if `h` `(N, K, C, T, V)` and `a` `(K, V, W)` do not fit.
pub fn graph_aggregate<T: Element>(h: ArrayView5<'_, T>, a: ArrayView3<'_, T>) -> Array4<T> {
    let (n_batch, k_groups, c, t_len, n_in) = h.dim();
    let n_out = a.shape()[2];
    check_shapes("graph_aggregate", h.shape(), a.shape(), &[n_batch, c, t_len, n_out]);
    let h = standard_cow(h);
    let a = standard_cow(a);
    let rows = c * t_len;
    let mut y = zeroed4([n_batch, c, t_len, n_out]);
    if y.is_empty() {
        return y;
    }
    let row_blocks = blocks(rows);
    let h_flat = h.view().into_shape_with_order((n_batch, k_groups, rows, n_in)).expect("standard layout");
    let y_flat = y.as_slice_mut().expect("fresh arrays are contiguous");
    y_flat.par_chunks_mut(rows * n_out).enumerate().for_each(|(n, y_n)| {
        let h_n = h_flat.index_axis(Axis(0), n);
        // Row blocks of one sample are disjoint slices of its output.
        let mut rest: &mut [T] = y_n;
        let mut pieces = Vec::with_capacity(row_blocks.len());
        for &(start, end) in &row_blocks {
            let (piece, tail) = rest.split_at_mut((end - start) * n_out);
            pieces.push((start, end, piece));
            rest = tail;
        }
        pieces.into_par_iter().for_each(|(start, end, piece)| {
            let mut out = ArrayViewMut2::from_shape((end - start, n_out), piece).expect("block shape");
            for k in 0..k_groups {
                let lhs = h_n.slice(s![k, start..end, ..]);
                gemm_with(
                    out.view_mut(),
                    k > 0,
                    lhs,
                    a.index_axis(Axis(0), k),
                    T::one(),
                    Threading::Sequential,
                );
            }
        });
    });
    y
}

/// The transpose: `gh[n, k, c, t, v] = sum_w g[n, c, t, w] a[k, v, w]`, shape `(N, K, C, T, V)`.
///
/// Panics naming the shapes if `g` `(N, C, T, W)` and `a` `(K, V, W)` do not fit.
pub fn graph_aggregate_transpose<T: Element>(g: ArrayView4<'_, T>, a: ArrayView3<'_, T>) -> Array5<T> {
    let (n_batch, c, t_len, n_out) = g.dim();
    let (k_groups, n_in, _) = a.dim();
    check_shapes("graph_aggregate_transpose", &[n_batch, k_groups, c, t_len, n_in], a.shape(), g.shape());
    let g = standard_cow(g);
    let a = standard_cow(a);
    let rows = c * t_len;
    let mut gh = crate::pool::filled(&[n_batch, k_groups, c, t_len, n_in], T::zero())
        .into_dimensionality::<ndarray::Ix5>()
        .expect("five axes");
    if gh.is_empty() {
        return gh;
    }
    let row_blocks = blocks(rows);
    let g_flat = g.view().into_shape_with_order((n_batch, rows, n_out)).expect("standard layout");
    let gh_flat = gh.as_slice_mut().expect("fresh arrays are contiguous");
    gh_flat.par_chunks_mut(rows * n_in).enumerate().for_each(|(nk, gh_nk)| {
        let (n, k) = (nk / k_groups, nk % k_groups);
        let g_n = g_flat.index_axis(Axis(0), n);
        let a_k_t = a.index_axis(Axis(0), k).reversed_axes();
        let mut rest: &mut [T] = gh_nk;
        let mut pieces = Vec::with_capacity(row_blocks.len());
        for &(start, end) in &row_blocks {
            let (piece, tail) = rest.split_at_mut((end - start) * n_in);
            pieces.push((start, end, piece));
            rest = tail;
        }
        pieces.into_par_iter().for_each(|(start, end, piece)| {
            let out = ArrayViewMut2::from_shape((end - start, n_in), piece).expect("block shape");
            gemm_with(out, false, g_n.slice(s![start..end, ..]), a_k_t, T::one(), Threading::Sequential);
        });
    });
    gh
}

/// The weight gradient: `ga[k, v, w] = sum_{n, c, t} h[n, k, c, t, v] g[n, c, t, w]`, shape `(K, V, W)`.
///
/// Panics naming the shapes if `h` `(N, K, C, T, V)` and `g` `(N, C, T, W)` do not fit.
pub fn graph_aggregate_weight_grad<T: Element>(h: ArrayView5<'_, T>, g: ArrayView4<'_, T>) -> Array3<T> {
    let (n_batch, k_groups, c, t_len, n_in) = h.dim();
    let n_out = g.shape()[3];
    check_shapes("graph_aggregate_weight_grad", h.shape(), &[k_groups, n_in, n_out], g.shape());
    let h = standard_cow(h);
    let g = standard_cow(g);
    let rows = c * t_len;
    let h_flat = h.view().into_shape_with_order((n_batch, k_groups, rows, n_in)).expect("standard layout");
    let g_flat = g.view().into_shape_with_order((n_batch, rows, n_out)).expect("standard layout");
    let row_blocks = blocks(rows);
    let tasks: Vec<(usize, usize, usize)> =
        (0..n_batch).flat_map(|n| row_blocks.iter().map(move |&(start, end)| (n, start, end))).collect();
    let partials: Vec<Array3<T>> = tasks
        .into_par_iter()
        .map(|(n, start, end)| {
            let mut acc = Array3::<T>::zeros((k_groups, n_in, n_out));
            let g_block: ArrayView2<'_, T> = g_flat.slice(s![n, start..end, ..]);
            for k in 0..k_groups {
                let h_block = h_flat.slice(s![n, k, start..end, ..]);
                gemm_with(
                    acc.index_axis_mut(Axis(0), k),
                    false,
                    h_block.reversed_axes(),
                    g_block,
                    T::one(),
                    Threading::Sequential,
                );
            }
            acc
        })
        .collect();
    let mut total = Array3::<T>::zeros((k_groups, n_in, n_out));
    for partial in &partials {
        total += partial;
    }
    total
}

/// Slow nested-loop references of the three kernels, straight from the defining sums.
pub mod reference {
    use csgn_linalg::Element;
    use ndarray::{Array3, Array4, Array5, ArrayView3, ArrayView4, ArrayView5};

    /// `y[n, c, t, w] = sum_k sum_v h[n, k, c, t, v] a[k, v, w]`.
    pub fn graph_aggregate<T: Element>(h: ArrayView5<'_, T>, a: ArrayView3<'_, T>) -> Array4<T> {
        let (n_batch, k_groups, c, t_len, n_in) = h.dim();
        let n_out = a.shape()[2];
        Array4::from_shape_fn((n_batch, c, t_len, n_out), |(n, ci, t, w)| {
            let mut acc = T::zero();
            for k in 0..k_groups {
                for v in 0..n_in {
                    acc += h[[n, k, ci, t, v]] * a[[k, v, w]];
                }
            }
            acc
        })
    }

    /// `gh[n, k, c, t, v] = sum_w g[n, c, t, w] a[k, v, w]`.
    pub fn graph_aggregate_transpose<T: Element>(g: ArrayView4<'_, T>, a: ArrayView3<'_, T>) -> Array5<T> {
        let (n_batch, c, t_len, n_out) = g.dim();
        let (k_groups, n_in, _) = a.dim();
        Array5::from_shape_fn((n_batch, k_groups, c, t_len, n_in), |(n, k, ci, t, v)| {
            let mut acc = T::zero();
            for w in 0..n_out {
                acc += g[[n, ci, t, w]] * a[[k, v, w]];
            }
            acc
        })
    }

    /// `ga[k, v, w] = sum_{n, c, t} h[n, k, c, t, v] g[n, c, t, w]`.
    pub fn graph_aggregate_weight_grad<T: Element>(h: ArrayView5<'_, T>, g: ArrayView4<'_, T>) -> Array3<T> {
        let (n_batch, k_groups, c, t_len, n_in) = h.dim();
        let n_out = g.shape()[3];
        Array3::from_shape_fn((k_groups, n_in, n_out), |(k, v, w)| {
            let mut acc = T::zero();
            for n in 0..n_batch {
                for ci in 0..c {
                    for t in 0..t_len {
                        acc += h[[n, k, ci, t, v]] * g[[n, ci, t, w]];
                    }
                }
            }
            acc
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp5(shape: (usize, usize, usize, usize, usize)) -> Array5<f64> {
        Array5::from_shape_fn(shape, |(a, b, c, d, e)| {
            ((a * 11 + b * 7 + c * 5 + d * 3 + e) as f64 * 0.13).sin()
        })
    }

    #[test]
    fn fast_kernels_match_the_references_across_row_blocks() {
        // C T = 1100 rows: two row blocks, the second one short.
        let h = ramp5((3, 2, 11, 100, 4));
        let a = Array3::from_shape_fn((2, 4, 5), |(k, v, w)| ((k * 5 + v * 3 + w) as f64 * 0.29).cos());
        let y = graph_aggregate(h.view(), a.view());
        let y_ref = reference::graph_aggregate(h.view(), a.view());
        assert!(y.iter().zip(y_ref.iter()).all(|(p, q)| (p - q).abs() < 1e-10));
        let gh = graph_aggregate_transpose(y.view(), a.view());
        let gh_ref = reference::graph_aggregate_transpose(y.view(), a.view());
        assert!(gh.iter().zip(gh_ref.iter()).all(|(p, q)| (p - q).abs() < 1e-10));
        let ga = graph_aggregate_weight_grad(h.view(), y.view());
        let ga_ref = reference::graph_aggregate_weight_grad(h.view(), y.view());
        assert!(ga.iter().zip(ga_ref.iter()).all(|(p, q)| (p - q).abs() < 1e-8));
    }
}
