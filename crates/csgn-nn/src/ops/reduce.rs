//! Reductions: `sum` over axes and `broadcast_to` (primitives, each other's adjoint), and the ops
//! composed from them (`sum_to`, `mean`, norms).

use ndarray::{ArrayD, Axis, IxDyn};

use crate::autograd::rules;
use crate::ops::arrays::{broadcasts_to, map_unary, sum_axes_keepdim};
use crate::tensor::{Float, Tensor};

rules! {
    /// The reduction primitives.
    const RULES;
    /// Sum over axes; rule: reshape `g` to the kept-dimension shape, then `broadcast_to` the input shape.
    SumOp { keepdim_shape: Vec<usize>, input_shape: Vec<usize> } = "sum",
        |op, c| vec![Some(c.g().reshape(&op.keepdim_shape).broadcast_to(&op.input_shape))];
    /// Broadcast to a larger shape; rule: `sum_to` the input shape.
    BroadcastToOp { input_shape: Vec<usize> } = "broadcast_to",
        |op, c| vec![Some(c.g().sum_to(&op.input_shape))];
}

/// Sorted, distinct axes, each checked against `ndim`.
pub(crate) fn normalize_axes(op: &str, axes: &[usize], shape: &[usize]) -> Vec<usize> {
    let mut sorted = axes.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    if let Some(&bad) = sorted.iter().find(|&&a| a >= shape.len()) {
        panic!("{op}: axis {bad} is out of range for a tensor of shape {shape:?}");
    }
    sorted
}

impl<T: Float> Tensor<T> {
    /// Sum over `axes` (primitive); reduced axes are kept with length one when `keepdim` is true.
    ///
    /// Parallel for large tensors with a fixed reduction order (bitwise reproducible).
    pub fn sum(&self, axes: &[usize], keepdim: bool) -> Tensor<T> {
        let axes = normalize_axes("sum", axes, self.shape());
        if axes.is_empty() {
            return self.clone();
        }
        let value = sum_axes_keepdim(&self.view(), &axes);
        let keepdim_shape = value.shape().to_vec();
        let value = if keepdim {
            value
        } else {
            // Dropping the reduced axes (length one) works in any memory layout, without a copy.
            axes.iter().rev().fold(value, |v, &axis| v.index_axis_move(Axis(axis), 0))
        };
        Tensor::from_op(
            value,
            SumOp { keepdim_shape, input_shape: self.shape().to_vec() },
            vec![self.clone()],
        )
    }

    /// Sum of all elements as a 0-dimensional tensor (composed: `sum` over every axis).
    pub fn sum_all(&self) -> Tensor<T> {
        let axes: Vec<usize> = (0..self.ndim()).collect();
        if axes.is_empty() {
            return self.clone();
        }
        self.sum(&axes, false)
    }

    /// Broadcasts to `shape` by NumPy rules, copying the values (primitive).
    ///
    /// Panics naming both shapes when `self` does not broadcast to `shape`.
    pub fn broadcast_to(&self, shape: &[usize]) -> Tensor<T> {
        assert!(
            broadcasts_to(self.shape(), shape),
            "broadcast_to: shape {:?} does not broadcast to {:?}",
            self.shape(),
            shape
        );
        if self.shape() == shape {
            return self.clone();
        }
        let view = self.view();
        let broadcast = view.broadcast(IxDyn(shape)).expect("checked above");
        let value = map_unary(&broadcast, |x| x);
        Tensor::from_op(value, BroadcastToOp { input_shape: self.shape().to_vec() }, vec![self.clone()])
    }

    /// Sums a broadcast tensor back to `shape`, the adjoint of [`Tensor::broadcast_to`] (composed:
    /// `sum` with `keepdim`, then `reshape`).
    ///
    /// Panics naming both shapes when `shape` does not broadcast to the shape of `self`.
    pub fn sum_to(&self, shape: &[usize]) -> Tensor<T> {
        assert!(
            broadcasts_to(shape, self.shape()),
            "sum_to: shape {:?} does not broadcast to {:?}, so {:?} cannot be summed to it",
            shape,
            self.shape(),
            self.shape()
        );
        if self.shape() == shape {
            return self.clone();
        }
        let offset = self.ndim() - shape.len();
        let axes: Vec<usize> = (0..self.ndim())
            .filter(|&i| i < offset || (shape[i - offset] == 1 && self.shape()[i] != 1))
            .collect();
        self.sum(&axes, true).reshape(shape)
    }

    /// Mean over `axes` (composed: `sum` times a constant).
    pub fn mean(&self, axes: &[usize], keepdim: bool) -> Tensor<T> {
        let axes = normalize_axes("mean", axes, self.shape());
        let count: usize = axes.iter().map(|&a| self.shape()[a]).product();
        self.sum(&axes, keepdim).mul_scalar(T::one() / T::from_f64(count as f64))
    }

    /// Mean of all elements as a 0-dimensional tensor (composed).
    pub fn mean_all(&self) -> Tensor<T> {
        let count = self.len();
        self.sum_all().mul_scalar(T::one() / T::from_f64(count as f64))
    }

    /// Sum of squares over `axes` (composed: `square`, then `sum`).
    pub fn sum_squares(&self, axes: &[usize], keepdim: bool) -> Tensor<T> {
        self.square().sum(axes, keepdim)
    }

    /// Euclidean norm over `axes`: `sqrt(sum(x^2))` (composed). Its gradient is undefined where the
    /// norm is zero, as in PyTorch.
    pub fn norm2(&self, axes: &[usize], keepdim: bool) -> Tensor<T> {
        self.sum_squares(axes, keepdim).sqrt()
    }

    /// The maximum along `axis`, kept as an axis of length one, as a constant (no gradient). Used to
    /// stabilise softmax; panics on an empty axis.
    pub fn max_detached(&self, axis: usize) -> Tensor<T> {
        assert!(axis < self.ndim(), "max_detached: axis {axis} is out of range for shape {:?}", self.shape());
        assert!(self.shape()[axis] > 0, "max_detached: axis {axis} of shape {:?} is empty", self.shape());
        let max: ArrayD<T> =
            self.value().fold_axis(Axis(axis), T::neg_infinity(), |&acc, &x| if x > acc { x } else { acc });
        Tensor::from_array(max.insert_axis(Axis(axis)))
    }
}
