//! Shape primitives: `reshape`, `permute`, `slice` and its adjoint `embed` (strided zero padding),
//! `concat` (adjoint: slices); and the ops composed from them.

use ndarray::{Axis, IxDyn, Slice};

use crate::autograd::rules;
use crate::ops::arrays::to_standard;
use crate::tensor::{Float, Tensor};

rules! {
    /// The shape primitives.
    const RULES;
    /// Reshape; rule: reshape `g` back.
    ReshapeOp { input_shape: Vec<usize> } = "reshape", |op, c| vec![Some(c.g().reshape(&op.input_shape))];
    /// Axis permutation; rule: the inverse permutation of `g`.
    PermuteOp { inverse: Vec<usize> } = "permute", |op, c| vec![Some(c.g().permute(&op.inverse))];
    /// Strided slice along one axis; rule: `embed` `g` back at the sliced positions (zeros elsewhere).
    SliceOp { axis: usize, start: usize, step: usize, input_len: usize } = "slice",
        |op, c| vec![Some(c.g().embed(op.axis, op.input_len, op.start, op.step))];
    /// Placement at strided positions of a zero tensor; rule: the matching strided `slice` of `g`.
    EmbedOp { axis: usize, start: usize, step: usize, input_len: usize } = "embed", |op, c| {
        let end = if op.input_len == 0 { op.start } else { op.start + (op.input_len - 1) * op.step + 1 };
        vec![Some(c.g().slice(op.axis, op.start, end, op.step))]
    };
    /// Concatenation along an axis; rule: the slice of `g` that each input filled.
    ConcatOp { axis: usize, offsets: Vec<usize> } = "concat", |op, c| {
        let filled = |i: usize, len: usize| c.g().slice(op.axis, op.offsets[i], op.offsets[i] + len, 1);
        c.inputs().iter().enumerate().map(|(i, x)| c.grad(i, || filled(i, x.shape()[op.axis]))).collect()
    };
}

impl<T: Float> Tensor<T> {
    /// Reshape to `shape` with the same number of elements, in row-major order (primitive). Shares the
    /// storage when the value is in standard layout.
    ///
    /// Panics naming both shapes when the element counts differ.
    pub fn reshape(&self, shape: &[usize]) -> Tensor<T> {
        let count: usize = shape.iter().product();
        assert_eq!(count, self.len(), "reshape: cannot reshape {:?} into {:?}", self.shape(), shape);
        if self.shape() == shape {
            return self.clone();
        }
        let value = if self.value().is_standard_layout() {
            self.value().clone().into_shape_with_order(IxDyn(shape)).expect("standard layout, same count")
        } else {
            to_standard(&self.view())
                .into_shape_with_order(IxDyn(shape))
                .expect("standard layout, same count")
                .into_shared()
        };
        Tensor::from_op_shared(value, ReshapeOp { input_shape: self.shape().to_vec() }, vec![self.clone()])
    }

    /// Permutes the axes: axis `i` of the result is axis `axes[i]` of `self` (primitive, no copy).
    ///
    /// Panics when `axes` is not a permutation of `0..ndim`.
    pub fn permute(&self, axes: &[usize]) -> Tensor<T> {
        let ndim = self.ndim();
        let mut seen = vec![false; ndim];
        let valid =
            axes.len() == ndim && axes.iter().all(|&a| a < ndim && !std::mem::replace(&mut seen[a], true));
        assert!(valid, "permute: {:?} is not a permutation of the axes of shape {:?}", axes, self.shape());
        if axes.iter().enumerate().all(|(i, &a)| i == a) {
            return self.clone();
        }
        let mut inverse = vec![0; ndim];
        for (i, &a) in axes.iter().enumerate() {
            inverse[a] = i;
        }
        let value = self.value().clone().permuted_axes(IxDyn(axes));
        Tensor::from_op_shared(value, PermuteOp { inverse }, vec![self.clone()])
    }

    /// Swaps two axes (composed: `permute`).
    pub fn transpose(&self, axis_a: usize, axis_b: usize) -> Tensor<T> {
        let ndim = self.ndim();
        assert!(
            axis_a < ndim && axis_b < ndim,
            "transpose: axes ({axis_a}, {axis_b}) out of range for shape {:?}",
            self.shape()
        );
        let mut axes: Vec<usize> = (0..ndim).collect();
        axes.swap(axis_a, axis_b);
        self.permute(&axes)
    }

    /// Positions `start, start + step, ...` below `end` along `axis` (primitive, no copy).
    ///
    /// Panics when `start > end`, `end` exceeds the axis length or `step` is zero.
    pub fn slice(&self, axis: usize, start: usize, end: usize, step: usize) -> Tensor<T> {
        assert!(axis < self.ndim(), "slice: axis {axis} is out of range for shape {:?}", self.shape());
        let len = self.shape()[axis];
        assert!(
            start <= end && end <= len && step > 0,
            "slice: range {start}..{end} step {step} does not fit axis {axis} of shape {:?}",
            self.shape()
        );
        if start == 0 && end == len && step == 1 {
            return self.clone();
        }
        let mut value = self.value().clone();
        value.slice_axis_inplace(Axis(axis), Slice::new(start as isize, Some(end as isize), step as isize));
        Tensor::from_op_shared(value, SliceOp { axis, start, step, input_len: len }, vec![self.clone()])
    }

    /// Places `self` along `axis` at positions `start, start + step, ...` of a zero tensor whose axis has
    /// length `output_len` (primitive; the adjoint of [`Tensor::slice`]). With `step = 1` this is zero
    /// padding; with `step > 1` it interleaves zeros (the adjoint of a strided subsampling).
    ///
    /// Panics when the positions do not fit in `output_len`.
    pub fn embed(&self, axis: usize, output_len: usize, start: usize, step: usize) -> Tensor<T> {
        assert!(axis < self.ndim(), "embed: axis {axis} is out of range for shape {:?}", self.shape());
        let len = self.shape()[axis];
        let end = if len == 0 { start } else { start + (len - 1) * step + 1 };
        assert!(
            step > 0 && end <= output_len,
            "embed: shape {:?} with start {start} and step {step} does not fit length {output_len} of axis {axis}",
            self.shape()
        );
        if start == 0 && step == 1 && output_len == len {
            return self.clone();
        }
        let mut shape = self.shape().to_vec();
        shape[axis] = output_len;
        let mut value = crate::pool::filled(&shape, T::zero());
        value
            .slice_axis_mut(Axis(axis), Slice::new(start as isize, Some(end as isize), step as isize))
            .assign(&self.view());
        Tensor::from_op(value, EmbedOp { axis, start, step, input_len: len }, vec![self.clone()])
    }

    /// Zero padding along `axis` (composed: `embed` with step 1).
    pub fn pad(&self, axis: usize, before: usize, after: usize) -> Tensor<T> {
        assert!(axis < self.ndim(), "pad: axis {axis} is out of range for shape {:?}", self.shape());
        self.embed(axis, self.shape()[axis] + before + after, before, 1)
    }

    /// Concatenation along `axis` (primitive; rule: slices of the gradient).
    ///
    /// Panics when `tensors` is empty or the shapes differ off `axis`, naming the shapes.
    pub fn concat(tensors: &[Tensor<T>], axis: usize) -> Tensor<T> {
        assert!(!tensors.is_empty(), "concat: no tensors to concatenate");
        let first = tensors[0].shape();
        assert!(axis < first.len(), "concat: axis {axis} is out of range for shape {first:?}");
        for t in tensors {
            let fits = t.ndim() == first.len()
                && t.shape().iter().zip(first).enumerate().all(|(i, (a, b))| i == axis || a == b);
            assert!(fits, "concat: shapes {:?} and {:?} differ off axis {axis}", first, t.shape());
        }
        if tensors.len() == 1 {
            return tensors[0].clone();
        }
        let mut offsets = Vec::with_capacity(tensors.len());
        let mut offset = 0;
        for t in tensors {
            offsets.push(offset);
            offset += t.shape()[axis];
        }
        let views: Vec<_> = tensors.iter().map(Tensor::view).collect();
        let value = ndarray::concatenate(Axis(axis), &views).expect("shapes checked above");
        Tensor::from_op(value, ConcatOp { axis, offsets }, tensors.to_vec())
    }

    /// Stacks tensors of one shape along a new axis (composed: `unsqueeze`, then `concat`).
    pub fn stack(tensors: &[Tensor<T>], axis: usize) -> Tensor<T> {
        let expanded: Vec<Tensor<T>> = tensors.iter().map(|t| t.unsqueeze(axis)).collect();
        Tensor::concat(&expanded, axis)
    }

    /// Inserts an axis of length one at `axis` (composed: `reshape`).
    pub fn unsqueeze(&self, axis: usize) -> Tensor<T> {
        assert!(axis <= self.ndim(), "unsqueeze: axis {axis} is out of range for shape {:?}", self.shape());
        let mut shape = self.shape().to_vec();
        shape.insert(axis, 1);
        self.reshape(&shape)
    }

    /// Removes the axis `axis` of length one (composed: `reshape`).
    pub fn squeeze(&self, axis: usize) -> Tensor<T> {
        assert!(
            axis < self.ndim() && self.shape()[axis] == 1,
            "squeeze: axis {axis} of shape {:?} does not have length one",
            self.shape()
        );
        let mut shape = self.shape().to_vec();
        shape.remove(axis);
        self.reshape(&shape)
    }

    /// Merges axes `start..=end` into one (composed: `reshape`).
    pub fn flatten(&self, start: usize, end: usize) -> Tensor<T> {
        assert!(
            start <= end && end < self.ndim(),
            "flatten: axes {start}..={end} do not fit shape {:?}",
            self.shape()
        );
        let shape = self.shape();
        let merged: usize = shape[start..=end].iter().product();
        let mut new_shape = shape[..start].to_vec();
        new_shape.push(merged);
        new_shape.extend_from_slice(&shape[end + 1..]);
        self.reshape(&new_shape)
    }
}
