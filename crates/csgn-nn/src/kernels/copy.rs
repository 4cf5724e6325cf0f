//! Fast copies of permuted (transposed) arrays into standard (row-major) layout.
//!
//! The engine's `permute` is free (it only reorders strides); the copy comes when a permuted value has
//! to be contiguous (a `reshape`, a matrix product, a convolution kernel). ndarray's generic strided
//! copy walks a dynamic-dimension index per innermost lane, which is slow when the innermost axis is
//! short (the 1, 5 or 11 vertices of the coarse pyramid levels) or has a large stride. This kernel
//! first merges axes that are contiguous with each other and drops axes of length one, then copies
//! either contiguous runs (when the innermost axis of the result is also the source's contiguous
//! axis) or square tiles of the 2-D transpose between the result's innermost axis and the source's
//! contiguous axis, so that reads and writes both stay in cache. Large copies are split along the
//! leading axes of the result and run on rayon; a copy is exact, so the split cannot change the result.

use ndarray::{ArrayD, ArrayViewD, CowArray, Dimension};
use num_traits::Zero;
use rayon::prelude::*;

/// Arrays with at least this many elements are copied in parallel.
const PARALLEL_COPY_LEN: usize = 1 << 15;

/// Side of the square tiles of the transposing copy.
const TILE: usize = 16;

/// Leading output chunks are made at most this many (for the parallel split).
const MAX_CHUNKS: usize = 256;

/// A copy of `x` in standard (row-major) layout.
///
/// Permutations of a contiguous array go through the merged-axis run or tile copy described in the
/// module docs; other views (strided slices, negative strides, broadcasts) use ndarray's copy.
pub fn to_standard_layout<T>(x: &ArrayViewD<'_, T>) -> ArrayD<T>
where
    T: Copy + Zero + Send + Sync + 'static,
{
    if x.is_standard_layout() {
        return x.to_owned();
    }
    match permuted_copy(x) {
        Some(out) => out,
        None => x.as_standard_layout().into_owned(),
    }
}

/// `x` itself when it is in standard layout, otherwise a standard-layout copy (any dimension type).
pub fn standard_cow<'a, T, D>(x: ndarray::ArrayView<'a, T, D>) -> CowArray<'a, T, D>
where
    T: Copy + Zero + Send + Sync + 'static,
    D: Dimension,
{
    if x.is_standard_layout() {
        return CowArray::from(x);
    }
    let copied = to_standard_layout(&x.view().into_dyn());
    CowArray::from(copied.into_dimensionality::<D>().expect("a copy keeps the dimension"))
}

/// The merged shape and strides of a view with non-negative strides: axes of length one dropped, and
/// neighbours `(i, i + 1)` with `stride[i] = stride[i + 1] len[i + 1]` merged into one axis.
fn merged_axes(shape: &[usize], strides: &[isize]) -> (Vec<usize>, Vec<usize>) {
    let mut out_shape: Vec<usize> = Vec::with_capacity(shape.len());
    let mut out_strides: Vec<usize> = Vec::with_capacity(shape.len());
    for (&len, &stride) in shape.iter().zip(strides) {
        if len == 1 {
            continue;
        }
        let stride = stride as usize;
        if let (Some(last_len), Some(last_stride)) = (out_shape.last_mut(), out_strides.last_mut())
            && *last_stride == stride * len
        {
            *last_len *= len;
            *last_stride = stride;
            continue;
        }
        out_shape.push(len);
        out_strides.push(stride);
    }
    (out_shape, out_strides)
}

fn permuted_copy<T>(x: &ArrayViewD<'_, T>) -> Option<ArrayD<T>>
where
    T: Copy + Zero + Send + Sync + 'static,
{
    if x.strides().iter().any(|&s| s < 0) {
        return None;
    }
    let src = x.as_slice_memory_order()?;
    let (shape, strides) = merged_axes(x.shape(), x.strides());
    // Every element is copied, so a pooled buffer's stale values are all overwritten.
    let mut out = crate::pool::for_overwrite(x.shape(), T::zero());
    if !out.is_empty() {
        copy_parallel(src, &shape, &strides, out.as_slice_mut().expect("fresh standard layout"));
    }
    Some(out)
}

/// Splits the copy into chunks along leading output axes (neither the innermost axis nor the
/// source's contiguous axis) and copies them in parallel.
fn copy_parallel<T>(src: &[T], shape: &[usize], strides: &[usize], dst: &mut [T])
where
    T: Copy + Send + Sync,
{
    let ndim = shape.len();
    if dst.len() < PARALLEL_COPY_LEN || ndim < 2 {
        copy_strided(src, 0, shape, strides, dst);
        return;
    }
    let contiguous_axis = (0..ndim).min_by_key(|&a| strides[a]).expect("at least two axes");
    let mut n_lead = 0;
    let mut n_chunks = 1;
    while n_lead < ndim - 1 && n_lead != contiguous_axis && n_chunks < MAX_CHUNKS / 2 {
        n_chunks *= shape[n_lead];
        n_lead += 1;
    }
    if n_lead == 0 || n_chunks < 2 {
        copy_strided(src, 0, shape, strides, dst);
        return;
    }
    let chunk_len: usize = shape[n_lead..].iter().product();
    dst.par_chunks_mut(chunk_len).enumerate().for_each(|(chunk, dst_chunk)| {
        let mut rest = chunk;
        let mut base = 0;
        for axis in (0..n_lead).rev() {
            base += (rest % shape[axis]) * strides[axis];
            rest /= shape[axis];
        }
        copy_strided(src, base, &shape[n_lead..], &strides[n_lead..], dst_chunk);
    });
}

/// Iterates over every multi-index of `shape` in row-major order, calling `f` with the source offset
/// (by `src_strides`) and the destination offset (by `dst_strides`) of each.
fn for_each_offset(
    shape: &[usize],
    src_strides: &[usize],
    dst_strides: &[usize],
    mut f: impl FnMut(usize, usize),
) {
    let ndim = shape.len();
    if shape.contains(&0) {
        return;
    }
    let mut index = vec![0usize; ndim];
    let (mut src_off, mut dst_off) = (0usize, 0usize);
    loop {
        f(src_off, dst_off);
        let mut axis = ndim;
        loop {
            if axis == 0 {
                return;
            }
            axis -= 1;
            index[axis] += 1;
            src_off += src_strides[axis];
            dst_off += dst_strides[axis];
            if index[axis] < shape[axis] {
                break;
            }
            src_off -= src_strides[axis] * shape[axis];
            dst_off -= dst_strides[axis] * shape[axis];
            index[axis] = 0;
        }
    }
}

/// Copies the view (`shape`, `strides`, starting at `base` in `src`) into `dst` in row-major order.
fn copy_strided<T: Copy>(src: &[T], base: usize, shape: &[usize], strides: &[usize], dst: &mut [T]) {
    let ndim = shape.len();
    if ndim == 0 {
        dst[0] = src[base];
        return;
    }
    // Row-major strides of the destination.
    let mut dst_strides = vec![1usize; ndim];
    for axis in (0..ndim - 1).rev() {
        dst_strides[axis] = dst_strides[axis + 1] * shape[axis + 1];
    }
    let inner = ndim - 1;
    let (inner_len, inner_stride) = (shape[inner], strides[inner]);
    if inner_stride == 1 {
        for_each_offset(&shape[..inner], &strides[..inner], &dst_strides[..inner], |s, d| {
            dst[d..d + inner_len].copy_from_slice(&src[base + s..base + s + inner_len]);
        });
        return;
    }
    let contiguous = (0..inner).min_by_key(|&a| strides[a]).unwrap_or(inner);
    if contiguous == inner || strides[contiguous] != 1 {
        for_each_offset(&shape[..inner], &strides[..inner], &dst_strides[..inner], |s, d| {
            for (i, slot) in dst[d..d + inner_len].iter_mut().enumerate() {
                *slot = src[base + s + i * inner_stride];
            }
        });
        return;
    }
    // A tiled 2-D transpose between the destination's innermost axis (`b`) and the source's
    // contiguous axis (`a`), for every index of the other axes.
    let (a_len, a_dst_stride) = (shape[contiguous], dst_strides[contiguous]);
    let outer: Vec<usize> = (0..inner).filter(|&axis| axis != contiguous).collect();
    let outer_shape: Vec<usize> = outer.iter().map(|&axis| shape[axis]).collect();
    let outer_src: Vec<usize> = outer.iter().map(|&axis| strides[axis]).collect();
    let outer_dst: Vec<usize> = outer.iter().map(|&axis| dst_strides[axis]).collect();
    for_each_offset(&outer_shape, &outer_src, &outer_dst, |s, d| {
        let (src_origin, dst_origin) = (base + s, d);
        for a0 in (0..a_len).step_by(TILE) {
            let a1 = (a0 + TILE).min(a_len);
            for b0 in (0..inner_len).step_by(TILE) {
                let b1 = (b0 + TILE).min(inner_len);
                for a in a0..a1 {
                    let row = dst_origin + a * a_dst_stride;
                    let src_row = src_origin + a;
                    for b in b0..b1 {
                        dst[row + b] = src[src_row + b * inner_stride];
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array, Axis, IxDyn, Slice};

    fn ramp(shape: &[usize]) -> ArrayD<f64> {
        let len: usize = shape.iter().product();
        Array::from_shape_vec(IxDyn(shape), (0..len).map(|i| i as f64).collect()).expect("fills")
    }

    #[test]
    fn every_permutation_of_a_4d_array_copies_exactly() {
        let x = ramp(&[3, 1, 17, 5]);
        let axes = [0, 1, 2, 3];
        let mut perms = Vec::new();
        for a in axes {
            for b in axes {
                for c in axes {
                    for d in axes {
                        let p = [a, b, c, d];
                        let mut seen = [false; 4];
                        if p.iter().all(|&i| !std::mem::replace(&mut seen[i], true)) {
                            perms.push(p);
                        }
                    }
                }
            }
        }
        assert_eq!(perms.len(), 24);
        for p in perms {
            let view = x.view().permuted_axes(IxDyn(&p));
            let fast = to_standard_layout(&view);
            assert!(fast.is_standard_layout());
            assert_eq!(fast, view.as_standard_layout().into_owned(), "permutation {p:?}");
        }
    }

    #[test]
    fn large_permuted_copies_split_in_parallel_match_ndarray() {
        // Shapes of the engine's hot paths: the graph convolution's (N, K, C, T, V) -> (N, C, T, K, V)
        // and the spatially-varying gather's (N, C, T, W, L) -> (W, L, C, N, T).
        let cases: [(&[usize], &[usize]); 4] = [
            (&[4, 3, 8, 64, 25], &[0, 2, 3, 1, 4]),
            (&[4, 3, 8, 64, 1], &[0, 2, 3, 1, 4]),
            (&[4, 8, 32, 11, 4], &[3, 4, 1, 0, 2]),
            (&[25, 16, 4, 64], &[2, 1, 3, 0]),
        ];
        for (shape, perm) in cases {
            let x = ramp(shape);
            let view = x.view().permuted_axes(IxDyn(perm));
            assert_eq!(
                to_standard_layout(&view),
                view.as_standard_layout().into_owned(),
                "{shape:?} {perm:?}"
            );
        }
    }

    #[test]
    fn strided_views_fall_back_to_ndarray() {
        let x = ramp(&[6, 10]);
        let mut view = x.view();
        view.slice_axis_inplace(Axis(1), Slice::new(1, None, 3));
        let t = view.reversed_axes();
        assert_eq!(to_standard_layout(&t), t.as_standard_layout().into_owned());
        assert_eq!(standard_cow(x.view()).view(), x.view());
    }
}
