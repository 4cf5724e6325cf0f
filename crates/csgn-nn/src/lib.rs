//! csgn-nn: a pure-ndarray reverse-mode autodiff with second-order gradients.
