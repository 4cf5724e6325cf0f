//! Batched matrix products with broadcasting of the batch axes, on `csgn_linalg::gemm` (faer).

use ndarray::{ArrayD, ArrayView2, ArrayViewD, ArrayViewMut2, Axis, Ix2, IxDyn};
use rayon::prelude::*;

use crate::autograd::rules;
use crate::ops::arrays::{broadcast_shape, to_standard};
use crate::tensor::{Float, Tensor};

/// Multiply-adds per batch below which batches run in parallel with one thread each.
const SMALL_PRODUCT: usize = 1 << 16;

rules! {
    /// The matrix product primitive.
    const RULES;
    /// `a @ b` over the last two axes; rule: `(g @ b^T, a^T @ g)`, un-broadcast by the engine.
    MatMulOp = "matmul", |_, c| {
        let (a, b, g) = (c.input(0), c.input(1), c.g());
        let grad_a = c.grad(0, || g.matmul(&b.transpose_last()));
        let grad_b = c.grad(1, || {
            if b.ndim() == 2 && a.ndim() > 2 {
                // Summed over the batch in one product: [k, batch * m] @ [batch * m, n].
                let rows = a.ndim() - 2;
                a.flatten(0, rows).transpose_last().matmul(&g.flatten(0, rows))
            } else {
                a.transpose_last().matmul(g)
            }
        });
        vec![grad_a, grad_b]
    };
}

fn batch_matrix<'a, T>(view: &ArrayViewD<'a, T>, batch_index: &[usize]) -> ArrayView2<'a, T> {
    let mut v = view.clone();
    for &i in batch_index {
        v.index_axis_inplace(Axis(0), i);
    }
    v.into_dimensionality::<Ix2>().expect("two matrix axes remain")
}

fn unravel(mut flat: usize, shape: &[usize], out: &mut [usize]) {
    for (slot, &d) in out.iter_mut().zip(shape).rev() {
        *slot = flat % d;
        flat /= d;
    }
}

/// The product of two arrays with at least two axes each, batch axes broadcast.
pub(crate) fn batched_matmul<T: Float>(a: &ArrayViewD<'_, T>, b: &ArrayViewD<'_, T>) -> ArrayD<T> {
    let (sa, sb) = (a.shape(), b.shape());
    assert!(
        sa.len() >= 2 && sb.len() >= 2 && sa[sa.len() - 1] == sb[sb.len() - 2],
        "matmul: shapes {sa:?} and {sb:?} do not fit (need [.., m, k] and [.., k, n])"
    );
    let (m, k, n) = (sa[sa.len() - 2], sa[sa.len() - 1], sb[sb.len() - 1]);
    let batch = broadcast_shape("matmul", &sa[..sa.len() - 2], &sb[..sb.len() - 2]);
    let mut a_shape = batch.clone();
    a_shape.extend([m, k]);
    let mut b_shape = batch.clone();
    b_shape.extend([k, n]);
    let mut out_shape = batch.clone();
    out_shape.extend([m, n]);
    let a_b = a.broadcast(IxDyn(&a_shape)).expect("batch shape checked");
    let b_b = b.broadcast(IxDyn(&b_shape)).expect("batch shape checked");
    // Every product overwrites its block (`k = 0` gives zeros), so pooled stale values never survive.
    let mut out = if k == 0 {
        ArrayD::<T>::zeros(IxDyn(&out_shape))
    } else {
        crate::pool::for_overwrite(&out_shape, T::zero())
    };
    let n_batches: usize = batch.iter().product();
    if n_batches == 0 || m * n == 0 {
        return out;
    }
    // When `b` has no batch axes of its own, the batch folds into the rows of one large product
    // `[batch * m, k] @ [k, n]`, which runs far faster than many small ones.
    if n_batches > 1 && sa.len() - 2 == batch.len() && sb[..sb.len() - 2].iter().all(|&d| d == 1) {
        let copied;
        let a_standard = if a.is_standard_layout() {
            a.view()
        } else {
            copied = to_standard(a);
            copied.view()
        };
        let a_rows = a_standard.into_shape_with_order((n_batches * m, k)).expect("standard layout");
        let b_matrix = batch_matrix(&b_b, &vec![0; batch.len()]);
        let mut out_rows =
            out.into_shape_with_order((n_batches * m, n)).expect("fresh arrays are contiguous");
        csgn_linalg::gemm(out_rows.view_mut(), false, a_rows.view(), b_matrix, T::one());
        return out_rows.into_shape_with_order(IxDyn(&out_shape)).expect("contiguous");
    }
    let product = |chunk: &mut [T], bi: usize| {
        let mut index = vec![0; batch.len()];
        unravel(bi, &batch, &mut index);
        let c = ArrayViewMut2::from_shape((m, n), chunk).expect("chunk of m * n values");
        csgn_linalg::gemm(c, false, batch_matrix(&a_b, &index), batch_matrix(&b_b, &index), T::one());
    };
    let values = out.as_slice_mut().expect("fresh arrays are contiguous");
    if n_batches > 1 && m * k * n < SMALL_PRODUCT {
        values.par_chunks_mut(m * n).enumerate().for_each(|(bi, chunk)| product(chunk, bi));
    } else {
        values.chunks_mut(m * n).enumerate().for_each(|(bi, chunk)| product(chunk, bi));
    }
    out
}

impl<T: Float> Tensor<T> {
    /// Matrix product over the last two axes, broadcasting the leading (batch) axes (primitive).
    /// Both operands need at least two axes; `[m, k] @ [k, n]` is the plain matrix product.
    ///
    /// Panics naming both shapes when they do not fit.
    pub fn matmul(&self, other: &Tensor<T>) -> Tensor<T> {
        let value = batched_matmul(&self.view(), &other.view());
        Tensor::from_op(value, MatMulOp, vec![self.clone(), other.clone()])
    }

    /// Swaps the last two axes (composed: `permute`).
    pub fn transpose_last(&self) -> Tensor<T> {
        let ndim = self.ndim();
        assert!(ndim >= 2, "transpose_last: shape {:?} has fewer than two axes", self.shape());
        self.transpose(ndim - 2, ndim - 1)
    }
}
