//! Gather and scatter along an axis: `index_select` and `scatter_add`, each the other's adjoint.

use std::sync::Arc;

use ndarray::Axis;

use crate::autograd::BackwardOp;
use crate::tensor::{Float, Tensor};

/// `out[.., i, ..] = x[.., indices[i], ..]`; rule: `scatter_add` of `g` into the input length.
struct IndexSelectOp {
    axis: usize,
    indices: Arc<[usize]>,
    input_len: usize,
}
impl<T: Float> BackwardOp<T> for IndexSelectOp {
    fn name(&self) -> &'static str {
        "index_select"
    }
    fn backward_needed(
        &self,
        _inputs: &[Tensor<T>],
        _out: &Tensor<T>,
        g: &Tensor<T>,
        _needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        vec![Some(g.scatter_add_shared(self.axis, Arc::clone(&self.indices), self.input_len))]
    }
}

/// `out[.., indices[i], ..] += x[.., i, ..]`; rule: `index_select` of `g`.
struct ScatterAddOp {
    axis: usize,
    indices: Arc<[usize]>,
}
impl<T: Float> BackwardOp<T> for ScatterAddOp {
    fn name(&self) -> &'static str {
        "scatter_add"
    }
    fn backward_needed(
        &self,
        _inputs: &[Tensor<T>],
        _out: &Tensor<T>,
        g: &Tensor<T>,
        _needs_grad: &[bool],
    ) -> Vec<Option<Tensor<T>>> {
        vec![Some(g.index_select_shared(self.axis, Arc::clone(&self.indices)))]
    }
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
        for (i, &src) in indices.iter().enumerate() {
            value.index_axis_mut(Axis(axis), i).assign(&source.index_axis(Axis(axis), src));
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
        for (i, &target) in indices.iter().enumerate() {
            let mut dst = value.index_axis_mut(Axis(axis), target);
            dst += &source.index_axis(Axis(axis), i);
        }
        Tensor::from_op(value, ScatterAddOp { axis, indices }, vec![self.clone()])
    }
}
