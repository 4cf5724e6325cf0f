//! csgn-nn: a pure-ndarray reverse-mode autodiff with second-order gradients.

pub mod io;
pub mod kernels;
