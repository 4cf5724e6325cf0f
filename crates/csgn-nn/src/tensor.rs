//! The tensor type: a shared n-dimensional value plus, for results of recorded ops, the op that made it.

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use ndarray::{ArcArray, ArrayD, ArrayViewD, IxDyn};
use rand_distr::{Distribution, StandardNormal};

use crate::autograd::{BackwardOp, is_grad_enabled};
use crate::error::NnError;

/// Element types of tensors: `f32` for training, `f64` for gradient checks.
///
/// The transcendental functions (`exp`, `ln`, `sqrt`, `powf`, `tanh`, ...) come from
/// [`num_traits::Float`]; the matrix products from [`csgn_linalg::Element`].
pub trait Float:
    csgn_linalg::Element
    + num_traits::Float
    + ndarray::ScalarOperand
    + Default
    + fmt::Display
    + std::iter::Sum
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
    + std::ops::DivAssign
    + Send
    + Sync
    + 'static
{
    /// Converts from `f64`, rounding to the nearest value of `Self`.
    fn from_f64(value: f64) -> Self;
    /// Converts to `f64` (exact for `f32` and `f64`).
    fn as_f64(self) -> f64;
}

impl Float for f32 {
    fn from_f64(value: f64) -> Self {
        value as f32
    }
    fn as_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Float for f64 {
    fn from_f64(value: f64) -> Self {
        value
    }
    fn as_f64(self) -> f64 {
        self
    }
}

/// Source of the unique tensor ids. Ids grow with creation time, so every op's inputs have smaller ids
/// than its output; the backward pass relies on that for its order.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

fn next_id() -> u64 {
    NEXT_ID.fetch_add(1, Ordering::Relaxed)
}

/// The recorded op of a non-leaf tensor: its backward rule and its inputs.
pub(crate) struct Node<T: Float> {
    pub(crate) op: Box<dyn BackwardOp<T>>,
    pub(crate) inputs: Vec<Tensor<T>>,
}

struct Inner<T: Float> {
    id: u64,
    value: ArcArray<T, IxDyn>,
    requires_grad: bool,
    node: Option<Node<T>>,
}

impl<T: Float> Drop for Inner<T> {
    /// Hands a large value's storage to the buffer pool when this was its last reference, and
    /// dismantles the graph below this tensor iteratively, so that dropping a very long chain of ops
    /// cannot overflow the stack.
    fn drop(&mut self) {
        if crate::pool::is_pooled::<T>(self.value.len()) {
            let value = std::mem::replace(&mut self.value, ArcArray::from_vec(Vec::new()).into_dyn());
            crate::pool::recycle(value);
        }
        let Some(node) = self.node.take() else { return };
        let mut stack = node.inputs;
        while let Some(tensor) = stack.pop() {
            if let Ok(mut inner) = Arc::try_unwrap(tensor.inner)
                && let Some(node) = inner.node.take()
            {
                stack.extend(node.inputs);
            }
        }
    }
}

/// An n-dimensional tensor of `T`, possibly recorded in an autodiff graph.
///
/// Cloning is cheap (a reference count); the value is never mutated after creation. A tensor is a
/// *leaf* when it was created directly (a constant, or a parameter that requires a gradient), and a
/// *non-leaf* when it is the result of an op recorded while grad mode was on and some input required a
/// gradient.
pub struct Tensor<T: Float = f32> {
    inner: Arc<Inner<T>>,
}

impl<T: Float> Clone for Tensor<T> {
    fn clone(&self) -> Self {
        Self { inner: Arc::clone(&self.inner) }
    }
}

impl<T: Float> fmt::Debug for Tensor<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Tensor")
            .field("id", &self.inner.id)
            .field("shape", &self.shape())
            .field("requires_grad", &self.inner.requires_grad)
            .field("op", &self.op_name())
            .field("value", &self.inner.value)
            .finish()
    }
}

impl<T: Float> Tensor<T> {
    fn make(value: ArcArray<T, IxDyn>, requires_grad: bool, node: Option<Node<T>>) -> Self {
        Self { inner: Arc::new(Inner { id: next_id(), value, requires_grad, node }) }
    }

    /// A constant (no gradient) holding `value`.
    pub fn from_array(value: ArrayD<T>) -> Self {
        Self::make(value.into_shared(), false, None)
    }

    /// A constant sharing an existing shared array (no copy).
    pub fn from_shared(value: ArcArray<T, IxDyn>) -> Self {
        Self::make(value, false, None)
    }

    /// A constant of the given shape from values in row-major order.
    ///
    /// Fails with [`NnError::ShapeData`] when `values.len()` is not the product of `shape`.
    pub fn from_vec(values: Vec<T>, shape: &[usize]) -> Result<Self, NnError> {
        let len = values.len();
        let array = ArrayD::from_shape_vec(IxDyn(shape), values).map_err(|_| NnError::ShapeData {
            op: "Tensor::from_vec",
            len,
            shape: shape.to_vec(),
        })?;
        Ok(Self::from_array(array))
    }

    /// A leaf that requires a gradient (a trainable parameter or an input to differentiate by).
    pub fn parameter(value: ArrayD<T>) -> Self {
        Self::make(value.into_shared(), true, None)
    }

    /// A constant filled with zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Self::from_array(ArrayD::zeros(IxDyn(shape)))
    }

    /// A constant filled with ones.
    pub fn ones(shape: &[usize]) -> Self {
        Self::from_array(ArrayD::ones(IxDyn(shape)))
    }

    /// A constant filled with `value`.
    pub fn full(shape: &[usize], value: T) -> Self {
        Self::from_array(ArrayD::from_elem(IxDyn(shape), value))
    }

    /// A 0-dimensional constant.
    pub fn scalar(value: T) -> Self {
        Self::full(&[], value)
    }

    /// A constant of standard normal draws in row-major order (drawn as `f64`, then rounded to `T`).
    pub fn randn<R: rand::Rng + ?Sized>(shape: &[usize], rng: &mut R) -> Self {
        let len = shape.iter().product();
        let values: Vec<T> = (0..len)
            .map(|_| {
                let z: f64 = StandardNormal.sample(rng);
                T::from_f64(z)
            })
            .collect();
        Self::from_vec(values, shape).expect("randn: the value count matches the shape by construction")
    }

    /// A constant of zeros with the shape of `self`.
    pub fn zeros_like(&self) -> Self {
        Self::zeros(self.shape())
    }

    /// A constant of ones with the shape of `self`.
    pub fn ones_like(&self) -> Self {
        Self::ones(self.shape())
    }

    /// A leaf that requires a gradient, sharing the value of `self` (no copy). The result is a new
    /// tensor with a new id; the history of `self`, if any, is not part of it.
    pub fn requires_grad_(self) -> Self {
        Self::make(self.inner.value.clone(), true, None)
    }

    /// A constant sharing the value of `self` (no copy), cut off from the graph.
    pub fn detach(&self) -> Self {
        Self::make(self.inner.value.clone(), false, None)
    }

    /// Records the result of an op: `value` computed from `inputs`, differentiated by `op`.
    ///
    /// This is the public registration point for new primitives (a fused convolution, say). The op is
    /// recorded only when grad mode is on and some input requires a gradient; otherwise the result is
    /// a constant. The backward rule must be written in tensor ops only, so that it is differentiable
    /// again (see [`BackwardOp`]).
    pub fn from_op(value: ArrayD<T>, op: impl BackwardOp<T> + 'static, inputs: Vec<Tensor<T>>) -> Self {
        Self::from_op_shared(value.into_shared(), op, inputs)
    }

    /// [`Tensor::from_op`] for a value that is already a shared array (a zero-copy reshape, say).
    pub fn from_op_shared(
        value: ArcArray<T, IxDyn>,
        op: impl BackwardOp<T> + 'static,
        inputs: Vec<Tensor<T>>,
    ) -> Self {
        if is_grad_enabled() && inputs.iter().any(Tensor::requires_grad) {
            Self::make(value, true, Some(Node { op: Box::new(op), inputs }))
        } else {
            Self::make(value, false, None)
        }
    }

    /// The value as a shared array (cheap to clone).
    pub fn value(&self) -> &ArcArray<T, IxDyn> {
        &self.inner.value
    }

    /// A view of the value.
    pub fn view(&self) -> ArrayViewD<'_, T> {
        self.inner.value.view()
    }

    /// A copy of the value as an owned array.
    pub fn to_array(&self) -> ArrayD<T> {
        self.inner.value.to_owned()
    }

    /// The values in row-major (logical) order.
    pub fn to_vec(&self) -> Vec<T> {
        self.inner.value.iter().copied().collect()
    }

    /// The only value of a tensor with one element.
    ///
    /// Panics when the tensor does not have exactly one element.
    pub fn item(&self) -> T {
        assert_eq!(self.len(), 1, "item: tensor of shape {:?} does not hold exactly one value", self.shape());
        *self.inner.value.iter().next().expect("one element")
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        self.inner.value.shape()
    }

    /// The number of axes.
    pub fn ndim(&self) -> usize {
        self.inner.value.ndim()
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        self.inner.value.len()
    }

    /// Whether the tensor holds no element.
    pub fn is_empty(&self) -> bool {
        self.inner.value.is_empty()
    }

    /// The unique id; later tensors have larger ids.
    pub fn id(&self) -> u64 {
        self.inner.id
    }

    /// Whether gradients flow to this tensor (a parameter, or the result of a recorded op).
    pub fn requires_grad(&self) -> bool {
        self.inner.requires_grad
    }

    /// Whether this tensor was created directly rather than by a recorded op.
    pub fn is_leaf(&self) -> bool {
        self.inner.node.is_none()
    }

    /// The name of the recorded op that produced this tensor, if any.
    pub fn op_name(&self) -> Option<&'static str> {
        self.inner.node.as_ref().map(|node| node.op.name())
    }

    /// The inputs of the recorded op that produced this tensor (empty for a leaf).
    pub fn op_inputs(&self) -> &[Tensor<T>] {
        self.inner.node.as_ref().map_or(&[], |node| node.inputs.as_slice())
    }

    pub(crate) fn node(&self) -> Option<&Node<T>> {
        self.inner.node.as_ref()
    }

    /// Adds `other` into `self` in place when `self` is an unshared constant of the same shape;
    /// returns whether it did. Used by the engine to accumulate first-order gradients without a copy.
    pub(crate) fn try_add_assign(&mut self, other: &Tensor<T>) -> bool {
        let Some(inner) = Arc::get_mut(&mut self.inner) else { return false };
        if inner.node.is_some() || inner.requires_grad || inner.value.shape() != other.shape() {
            return false;
        }
        crate::ops::arrays::add_assign(&mut inner.value, &other.inner.value.view());
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensors_are_send_and_sync() {
        fn check<S: Send + Sync>() {}
        check::<Tensor<f32>>();
        check::<Tensor<f64>>();
    }

    #[test]
    fn ids_grow() {
        let a = Tensor::<f32>::zeros(&[2]);
        let b = Tensor::<f32>::zeros(&[2]);
        assert!(b.id() > a.id());
    }

    #[test]
    fn from_vec_rejects_wrong_length() {
        let err = Tensor::<f64>::from_vec(vec![1.0, 2.0, 3.0], &[2, 2]).unwrap_err();
        assert!(err.to_string().contains("Tensor::from_vec"));
    }
}
