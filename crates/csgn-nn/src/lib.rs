//! csgn-nn: a pure-ndarray reverse-mode autodiff with second-order gradients.
//!
//! [`Tensor`] holds an n-dimensional value and, when it results from a recorded op, the op's backward
//! rule and inputs. [`grad`] differentiates outputs with respect to chosen inputs like
//! `torch.autograd.grad`; with `create_graph = true` the gradients are differentiable again, which is
//! what the WGAN-GP gradient penalty needs. Every backward rule is written in tensor ops, so
//! derivatives of any order work by construction. [`gradcheck`] compares analytic first and second
//! derivatives with central finite differences.
//!
//! ```
//! use csgn_nn::{Tensor, grad};
//! use ndarray::array;
//!
//! let x = Tensor::<f64>::parameter(array![1.0, 2.0, 3.0].into_dyn());
//! // f(x) = sum(x^3), so df/dx = 3 x^2 and d/dx <df/dx, 1> = 6 x.
//! let f = x.pow(3.0).sum_all();
//! let df = grad(&[f], &[x.clone()], None, true)[0].clone().unwrap();
//! assert_eq!(df.to_vec(), vec![3.0, 12.0, 27.0]);
//! let d2f = grad(&[df.sum_all()], &[x], None, false)[0].clone().unwrap();
//! assert_eq!(d2f.to_vec(), vec![6.0, 12.0, 18.0]);
//! ```

pub mod autograd;
pub mod checkpoint;
pub mod collective;
pub mod cpu_time;
pub mod error;
pub mod gradcheck;
pub mod io;
pub mod kernels;
pub mod nn;
pub mod ops;
pub mod optim;
pub mod pool;
pub mod tensor;

pub use autograd::{
    BackwardOp, GradModeGuard, Vjp, enable_grad, grad, is_grad_enabled, no_grad, no_grad_guard,
};
pub use collective::{Collective, Communicator, SingleProcess, ThreadGroup, balanced_block};
pub use cpu_time::{children_cpu_seconds, process_cpu_seconds};
pub use error::NnError;
pub use pool::{pooled_bytes, release_pooled_buffers};
pub use tensor::{Float, Tensor};
