//! The ops on [`Tensor`](crate::Tensor), all methods of the tensor type.
//!
//! A small closed set of primitives has backward rules; every other op is composed from them, so its
//! derivatives of every order follow. Primitives: `add`, `sub`, `mul`, `div`, `neg`, `exp`, `log`,
//! `sqrt`, `pow` (constant exponent), `tanh`, `leaky_relu` and its rule `leaky_relu_mask` (relu is
//! slope 0), `sum` (over axes), `broadcast_to`, `reshape`, `permute`,
//! `slice`, `embed` (strided zero padding, the adjoint of `slice`), `concat`, `index_select`,
//! `scatter_add` and `matmul` (batched, broadcasting). Multiplication by a constant mask is `mul` with
//! a constant operand.

pub(crate) mod arrays;
mod elementwise;
mod index;
mod matmul;
mod nn;
mod reduce;
mod shape;
