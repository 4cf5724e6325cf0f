//! Array kernels behind the primitives: parallel elementwise maps and deterministic reductions.
//!
//! Parallel work is split at boundaries that depend only on the shapes, never on the thread count,
//! and partial results are combined in a fixed order, so every kernel gives bitwise the same result
//! however many threads run it.

use ndarray::{ArcArray, ArrayD, ArrayViewD, Axis, IxDyn, RemoveAxis, Slice, Zip};
use rayon::prelude::*;

use crate::tensor::Float;

/// Arrays with at least this many elements are processed in parallel.
pub(crate) const PARALLEL_LEN: usize = 1 << 15;

/// Length of the fixed chunks of a full reduction.
const REDUCE_CHUNK: usize = 1 << 13;

/// The broadcast shape of two shapes (NumPy rules), panicking with both shapes when they do not fit.
pub(crate) fn broadcast_shape(op: &str, a: &[usize], b: &[usize]) -> Vec<usize> {
    let ndim = a.len().max(b.len());
    let mut shape = vec![0; ndim];
    for i in 0..ndim {
        let da = if i + a.len() >= ndim { a[i + a.len() - ndim] } else { 1 };
        let db = if i + b.len() >= ndim { b[i + b.len() - ndim] } else { 1 };
        shape[i] = if da == db || db == 1 {
            da
        } else if da == 1 {
            db
        } else {
            panic!("{op}: shapes {a:?} and {b:?} do not broadcast together");
        };
    }
    shape
}

/// Whether an array of shape `from` broadcasts to shape `to`.
pub(crate) fn broadcasts_to(from: &[usize], to: &[usize]) -> bool {
    if from.len() > to.len() {
        return false;
    }
    let offset = to.len() - from.len();
    from.iter().enumerate().all(|(i, &d)| d == 1 || d == to[i + offset])
}

/// `f` applied to every element.
pub(crate) fn map_unary<T: Float>(a: &ArrayViewD<'_, T>, f: impl Fn(T) -> T + Sync + Send) -> ArrayD<T> {
    if a.len() >= PARALLEL_LEN {
        let mut out = crate::pool::for_overwrite(a.shape(), T::zero());
        Zip::from(&mut out).and(a).par_for_each(|o, &x| *o = f(x));
        out
    } else {
        a.mapv(f)
    }
}

/// `f` applied elementwise to `a` and `b` broadcast together.
pub(crate) fn map_binary<T: Float>(
    op: &str,
    a: &ArrayViewD<'_, T>,
    b: &ArrayViewD<'_, T>,
    f: impl Fn(T, T) -> T + Sync + Send,
) -> ArrayD<T> {
    let shape = broadcast_shape(op, a.shape(), b.shape());
    let dim = IxDyn(&shape);
    let a_b = a.broadcast(dim.clone()).expect("broadcast shape checked");
    let b_b = b.broadcast(dim).expect("broadcast shape checked");
    if a_b.len() >= PARALLEL_LEN {
        let mut out = crate::pool::for_overwrite(&shape, T::zero());
        Zip::from(&mut out).and(&a_b).and(&b_b).par_for_each(|o, &x, &y| *o = f(x, y));
        out
    } else {
        Zip::from(&a_b).and(&b_b).map_collect(|&x, &y| f(x, y))
    }
}

/// `a += b` in place (same shapes), copying `a` first if its storage is shared.
pub(crate) fn add_assign<T: Float>(a: &mut ArcArray<T, IxDyn>, b: &ArrayViewD<'_, T>) {
    if a.len() >= PARALLEL_LEN {
        Zip::from(a.view_mut()).and(b).par_for_each(|x, &y| *x += y);
    } else {
        a.zip_mut_with(b, |x, &y| *x += y);
    }
}

/// Sum of a slice with eight independent accumulators (a fixed order).
fn sum_slice<T: Float>(values: &[T]) -> T {
    let mut acc = [T::zero(); 8];
    let mut chunks = values.chunks_exact(8);
    for chunk in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a += v;
        }
    }
    let mut total = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for &v in chunks.remainder() {
        total += v;
    }
    total
}

/// Sum of every element, in fixed chunks combined in order.
fn sum_all<T: Float>(x: &ArrayViewD<'_, T>) -> T {
    match x.as_slice_memory_order() {
        Some(values) if values.len() >= PARALLEL_LEN => {
            let partials: Vec<T> = values.par_chunks(REDUCE_CHUNK).map(sum_slice).collect();
            partials.into_iter().fold(T::zero(), |acc, v| acc + v)
        }
        Some(values) => sum_slice(values),
        None => x.iter().fold(T::zero(), |acc, &v| acc + v),
    }
}

/// Sum over one axis in an order fixed by the axis' stride alone (so slicing along other axes, as the
/// parallel split does, cannot change it): contiguous lanes with [`sum_slice`], other axes by adding
/// whole sub-arrays in index order. (ndarray's `sum_axis` picks its method by the smallest stride of
/// all axes, which slicing can change.)
fn sum_axis_fixed<T: Float>(x: &ArrayViewD<'_, T>, axis: usize) -> ArrayD<T> {
    if x.len_of(Axis(axis)) <= 1 || x.stride_of(Axis(axis)) == 1 {
        Zip::from(x.lanes(Axis(axis))).map_collect(|lane| match lane.as_slice() {
            Some(values) => sum_slice(values),
            None => lane.iter().fold(T::zero(), |acc, &v| acc + v),
        })
    } else {
        let mut result = ArrayD::<T>::zeros(x.raw_dim().remove_axis(Axis(axis)));
        for sub in x.axis_iter(Axis(axis)) {
            Zip::from(&mut result).and(&sub).for_each(|r, &v| *r += v);
        }
        result
    }
}

/// Sum over `axes` (sorted, distinct), keeping them as axes of length one; one thread.
fn sum_axes_sequential<T: Float>(x: &ArrayViewD<'_, T>, axes: &[usize]) -> ArrayD<T> {
    if axes.len() == x.ndim() {
        let mut shape = vec![1; x.ndim()];
        if x.ndim() == 0 {
            shape.clear();
        }
        return ArrayD::from_elem(IxDyn(&shape), sum_all(x));
    }
    let mut result: Option<ArrayD<T>> = None;
    for &axis in axes.iter().rev() {
        let next = match &result {
            None => sum_axis_fixed(x, axis),
            Some(r) => sum_axis_fixed(&r.view(), axis),
        };
        result = Some(next.insert_axis(Axis(axis)));
    }
    result.unwrap_or_else(|| x.to_owned())
}

/// Sum over `axes` (sorted, distinct), keeping them as axes of length one.
///
/// Large inputs are split along the longest kept axis into chunks whose boundaries depend only on the
/// shape; each output element is then summed by one thread in the same order as the sequential code.
pub(crate) fn sum_axes_keepdim<T: Float>(x: &ArrayViewD<'_, T>, axes: &[usize]) -> ArrayD<T> {
    if x.len() < PARALLEL_LEN || axes.is_empty() {
        return sum_axes_sequential(x, axes);
    }
    let kept =
        (0..x.ndim()).filter(|a| !axes.contains(a)).max_by_key(|&a| (x.len_of(Axis(a)), usize::MAX - a));
    match kept {
        Some(axis) if x.len_of(Axis(axis)) >= 2 => {
            let len = x.len_of(Axis(axis));
            let n_chunks = len.min(64);
            let chunk = len.div_ceil(n_chunks);
            let parts: Vec<ArrayD<T>> = (0..len.div_ceil(chunk))
                .into_par_iter()
                .map(|c| {
                    let part = x.slice_axis(Axis(axis), Slice::from(c * chunk..((c + 1) * chunk).min(len)));
                    sum_axes_sequential(&part, axes)
                })
                .collect();
            let views: Vec<_> = parts.iter().map(|p| p.view()).collect();
            ndarray::concatenate(Axis(axis), &views).expect("chunks of one array concatenate")
        }
        _ => sum_axes_sequential(x, axes),
    }
}

/// A copy of `x` in standard (row-major) layout: the fast permuted copy of
/// [`crate::kernels::copy::to_standard_layout`] (parallel for large arrays).
pub(crate) fn to_standard<T: Float>(x: &ArrayViewD<'_, T>) -> ArrayD<T> {
    crate::kernels::copy::to_standard_layout(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broadcast_shape_follows_numpy() {
        assert_eq!(broadcast_shape("t", &[3, 1, 5], &[4, 1]), vec![3, 4, 5]);
        assert_eq!(broadcast_shape("t", &[], &[2, 2]), vec![2, 2]);
        assert!(broadcasts_to(&[1, 5], &[3, 4, 5]));
        assert!(!broadcasts_to(&[2, 5], &[3, 4, 5]));
    }

    #[test]
    #[should_panic(expected = "add: shapes [2, 3] and [4] do not broadcast together")]
    fn broadcast_shape_panics_naming_op_and_shapes() {
        broadcast_shape("add", &[2, 3], &[4]);
    }

    #[test]
    fn parallel_sum_matches_sequential_exactly() {
        let x = ArrayD::from_shape_fn(IxDyn(&[7, 130, 41]), |i| {
            ((i[0] * 31 + i[1] * 7 + i[2]) % 17) as f64 * 0.1
        });
        for axes in [vec![0], vec![1], vec![2], vec![0, 2], vec![0, 1, 2]] {
            let par = sum_axes_keepdim(&x.view(), &axes);
            let seq = sum_axes_sequential(&x.view(), &axes);
            assert_eq!(par, seq, "axes {axes:?}");
        }
    }
}
