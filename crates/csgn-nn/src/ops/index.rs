//! Gather and scatter along an axis: `index_select` and `scatter_add`, each the other's adjoint.

use std::sync::Arc;

use ndarray::Axis;
use rayon::prelude::*;

use crate::autograd::rules;
use crate::tensor::{Float, Tensor};

/// Elements per parallel task of the row-wise gather and scatter (whole outer rows, at least one).
const TASK_LEN: usize = 1 << 14;

/// Gather on standard-layout data viewed as `(outer, axis, inner)`:
/// `dst[o, i, :] = src[o, indices[i], :]`, outer rows in parallel (a pure copy, so any split gives the
/// same bits).
fn gather_rows<T: Float>(src: &[T], dst: &mut [T], indices: &[usize], axis_len: usize, inner: usize) {
    let (src_row, dst_row) = (axis_len * inner, indices.len() * inner);
    if dst_row == 0 {
        return;
    }
    let rows_per_task = (TASK_LEN / dst_row).max(1);
    let body = |(task, chunk): (usize, &mut [T])| {
        for (r, out) in chunk.chunks_mut(dst_row).enumerate() {
            let row = &src[(task * rows_per_task + r) * src_row..][..src_row];
            if inner == 1 {
                for (o, &i) in out.iter_mut().zip(indices) {
                    *o = row[i];
                }
            } else {
                for (o, &i) in out.chunks_mut(inner).zip(indices) {
                    o.copy_from_slice(&row[i * inner..(i + 1) * inner]);
                }
            }
        }
    };
    if dst.len() >= crate::ops::arrays::PARALLEL_LEN {
        dst.par_chunks_mut(rows_per_task * dst_row).enumerate().for_each(body);
    } else {
        dst.chunks_mut(rows_per_task * dst_row).enumerate().for_each(body);
    }
}

/// Scatter-add on standard-layout data viewed as `(outer, axis, inner)`:
/// `dst[o, indices[i], :] += src[o, i, :]` in index order for every element (the order of the
/// sequential definition), outer rows in parallel.
fn scatter_rows<T: Float>(src: &[T], dst: &mut [T], indices: &[usize], output_len: usize, inner: usize) {
    let (src_row, dst_row) = (indices.len() * inner, output_len * inner);
    if dst_row == 0 {
        return;
    }
    let rows_per_task = (TASK_LEN / dst_row).max(1);
    let body = |(task, chunk): (usize, &mut [T])| {
        for (r, out) in chunk.chunks_mut(dst_row).enumerate() {
            let row = &src[(task * rows_per_task + r) * src_row..][..src_row];
            for (i, &target) in indices.iter().enumerate() {
                for (o, &v) in
                    out[target * inner..(target + 1) * inner].iter_mut().zip(&row[i * inner..(i + 1) * inner])
                {
                    *o += v;
                }
            }
        }
    };
    if dst.len() >= crate::ops::arrays::PARALLEL_LEN {
        dst.par_chunks_mut(rows_per_task * dst_row).enumerate().for_each(body);
    } else {
        dst.chunks_mut(rows_per_task * dst_row).enumerate().for_each(body);
    }
}

rules! {
    /// The gather and scatter primitives.
    const RULES;
    /// `out[.., i, ..] = x[.., indices[i], ..]`; rule: `scatter_add` of `g` into the input length.
    IndexSelectOp { axis: usize, indices: Arc<[usize]>, input_len: usize } = "index_select",
        |op, c| vec![Some(c.g().scatter_add_shared(op.axis, Arc::clone(&op.indices), op.input_len))];
    /// `out[.., indices[i], ..] += x[.., i, ..]`; rule: `index_select` of `g`.
    ScatterAddOp { axis: usize, indices: Arc<[usize]> } = "scatter_add",
        |op, c| vec![Some(c.g().index_select_shared(op.axis, Arc::clone(&op.indices)))];
}

fn check_indices(op: &str, axis: usize, shape: &[usize], indices: &[usize], len: usize) {
    if let Some(&bad) = indices.iter().find(|&&i| i >= len) {
        panic!("{op}: index {bad} is out of range for length {len} of axis {axis} (input shape {shape:?})");
    }
}

impl<T: Float> Tensor<T> {
    /// Gathers positions `indices` along `axis` (primitive; indices may repeat).
    ///
    /// Panics when `axis` or an index is out of range, naming the shape.
    pub fn index_select(&self, axis: usize, indices: &[usize]) -> Tensor<T> {
        self.index_select_shared(axis, Arc::from(indices))
    }

    /// [`Tensor::index_select`] with shared indices (no copy of the index list).
    pub fn index_select_shared(&self, axis: usize, indices: Arc<[usize]>) -> Tensor<T> {
        assert!(axis < self.ndim(), "index_select: axis {axis} is out of range for shape {:?}", self.shape());
        let input_len = self.shape()[axis];
        check_indices("index_select", axis, self.shape(), &indices, input_len);
        let mut shape = self.shape().to_vec();
        shape[axis] = indices.len();
        // Every position along `axis` is written once, so a pooled buffer's stale values are all
        // overwritten.
        let mut value = crate::pool::for_overwrite(&shape, T::zero());
        let source = self.view();
        match (source.as_slice(), value.as_slice_mut()) {
            (Some(src), Some(dst)) => {
                let inner: usize = self.shape()[axis + 1..].iter().product();
                gather_rows(src, dst, &indices, input_len, inner);
            }
            _ => {
                for (i, &src) in indices.iter().enumerate() {
                    value.index_axis_mut(Axis(axis), i).assign(&source.index_axis(Axis(axis), src));
                }
            }
        }
        Tensor::from_op(value, IndexSelectOp { axis, indices, input_len }, vec![self.clone()])
    }

    /// Adds slice `i` along `axis` into position `indices[i]` of a zero tensor whose axis has length
    /// `output_len` (primitive; repeated indices accumulate, in index order).
    ///
    /// Panics when the index count differs from the axis length or an index is out of range.
    pub fn scatter_add(&self, axis: usize, indices: &[usize], output_len: usize) -> Tensor<T> {
        self.scatter_add_shared(axis, Arc::from(indices), output_len)
    }

    /// [`Tensor::scatter_add`] with shared indices (no copy of the index list).
    pub fn scatter_add_shared(&self, axis: usize, indices: Arc<[usize]>, output_len: usize) -> Tensor<T> {
        assert!(axis < self.ndim(), "scatter_add: axis {axis} is out of range for shape {:?}", self.shape());
        assert_eq!(
            indices.len(),
            self.shape()[axis],
            "scatter_add: {} indices for axis {axis} of shape {:?}",
            indices.len(),
            self.shape()
        );
        check_indices("scatter_add", axis, self.shape(), &indices, output_len);
        let mut shape = self.shape().to_vec();
        shape[axis] = output_len;
        let mut value = crate::pool::filled(&shape, T::zero());
        let source = self.view();
        match (source.as_slice(), value.as_slice_mut()) {
            (Some(src), Some(dst)) => {
                let inner: usize = self.shape()[axis + 1..].iter().product();
                scatter_rows(src, dst, &indices, output_len, inner);
            }
            _ => {
                for (i, &target) in indices.iter().enumerate() {
                    let mut dst = value.index_axis_mut(Axis(axis), target);
                    dst += &source.index_axis(Axis(axis), i);
                }
            }
        }
        Tensor::from_op(value, ScatterAddOp { axis, indices }, vec![self.clone()])
    }
}
