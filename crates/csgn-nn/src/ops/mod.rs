//! The ops on [`Tensor`](crate::Tensor), all methods of the tensor type.
//!
//! A small closed set of primitives has backward rules; every other op is composed from them, so its
//! derivatives of every order follow. Primitives: `add`, `sub`, `mul`, `div`, `neg`, `exp`, `log`,
//! `sqrt`, `pow` (constant exponent), `tanh`, `leaky_relu` and its rule `leaky_relu_mask` (relu is
//! slope 0), `sum` (over axes), `broadcast_to`, `reshape`, `permute`,
//! `slice`, `embed` (strided zero padding, the adjoint of `slice`), `concat`, `index_select`,
//! `scatter_add` and `matmul` (batched, broadcasting). Multiplication by a constant mask is `mul` with
//! a constant operand. The fused primitives of [`crate::nn::functional`] (temporal convolution, graph
//! aggregation, batch norm, each with its adjoints, and `channel_affine`) complete the set.
//!
//! Each primitive's backward rule is one entry of a `rules!` block beside its forward: its doc line
//! gives the formula, and the rule itself is that formula in tensor ops on the [`Vjp`] context
//! (`c.g()`, `c.input(i)`, `c.out()`, and `c.grad(i, ..)`, which runs only when input `i` needs a
//! gradient). [`primitive_names`] lists every primitive the engine can record.
//!
//! [`Vjp`]: crate::autograd::Vjp

pub(crate) mod arrays;
mod elementwise;
mod index;
mod matmul;
mod nn;
mod reduce;
mod shape;

/// The name of every primitive the engine can record, as [`Tensor::op_name`](crate::Tensor::op_name)
/// reports it: the names of every `rules!` block, in the order of their files.
pub fn primitive_names() -> Vec<&'static str> {
    [
        elementwise::RULES,
        reduce::RULES,
        shape::RULES,
        index::RULES,
        matmul::RULES,
        crate::nn::functional::TEMPORAL_CONV_RULES,
        crate::nn::functional::GRAPH_AGGREGATE_RULES,
        crate::nn::functional::BATCH_NORM_RULES,
    ]
    .concat()
}
