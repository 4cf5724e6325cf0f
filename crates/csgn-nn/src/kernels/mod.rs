//! Raw, engine-free compute kernels on `ndarray` arrays.
//!
//! These are the fast paths behind the fused primitives of [`crate::nn`]: they know nothing about the
//! autodiff graph. Each fast kernel has a slow nested-loop twin in a `reference` module that the tests
//! compare against.

pub mod batch_norm;
pub mod copy;
pub mod graph_agg;
pub mod temporal_conv;

pub use temporal_conv::ConvGeometry;
