//! The one dense linear-algebra module of csgn-rs.
//!
//! Every crate of the workspace that needs a matrix product, a Cholesky factor, a triangular solve or a
//! symmetric eigendecomposition calls this crate, never an engine directly. The engine is
//! [faer](https://docs.rs/faer) by default (pure Rust, parallel on rayon, no system library); the
//! `lapack` cargo feature switches the factorizations to `ndarray-linalg` on the system OpenBLAS with
//! the same API. Matrix products always run on faer, which measured faster than OpenBLAS on this
//! project's machines (numbers and the bench command in BENCHMARKS.md, section csgn-linalg).
//!
//! All functions take and return `ndarray` arrays and views; views with any strides (transposes
//! included) are accepted without copying for products.
//!
//! ```
//! use ndarray::array;
//! let a = array![[4.0, 2.0], [2.0, 3.0]];
//! let l = csgn_linalg::cholesky(a.view()).unwrap();
//! let back = csgn_linalg::matmul(l.view(), l.t());
//! assert!((&back - &a).iter().all(|d| d.abs() < 1e-12));
//! ```

mod faer_bridge;
pub mod faer_engine;
#[cfg(feature = "lapack")]
pub mod lapack_engine;

use ndarray::{Array1, Array2, ArrayView2, ArrayViewMut2};

pub use faer_bridge::{Element, Threading};

/// Errors of the factorizations; every one names the operation and what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinalgError {
    /// The matrix is not square.
    #[error("{op}: matrix must be square, got {rows}x{cols}")]
    NotSquare {
        /// The operation that failed.
        op: &'static str,
        /// Row count of the offending matrix.
        rows: usize,
        /// Column count of the offending matrix.
        cols: usize,
    },
    /// Cholesky met a non-positive pivot: the matrix is not (numerically) positive definite.
    #[error("cholesky: matrix of size {n} is not positive definite (pivot {pivot} is not positive)")]
    NotPositiveDefinite {
        /// Size of the matrix.
        n: usize,
        /// Index of the first failing pivot, where the engine reports it.
        pivot: usize,
    },
    /// The input holds NaN or infinity.
    #[error("{op}: input holds a non-finite value")]
    NonFinite {
        /// The operation that failed.
        op: &'static str,
    },
    /// Right-hand side rows do not match the triangular matrix.
    #[error("{op}: right-hand side has {rhs_rows} rows, the matrix is {n}x{n}")]
    ShapeMismatch {
        /// The operation that failed.
        op: &'static str,
        /// Size of the triangular matrix.
        n: usize,
        /// Rows of the right-hand side.
        rhs_rows: usize,
    },
    /// The eigen solver did not converge.
    #[error("eigh: the symmetric eigen solver did not converge for a matrix of size {n}")]
    NoConvergence {
        /// Size of the matrix.
        n: usize,
    },
}

/// `C = A B` for `f32` or `f64` matrices, multi-threaded on rayon for large products.
///
/// Panics with both shapes if the inner dimensions differ.
pub fn matmul<T: Element>(a: ArrayView2<'_, T>, b: ArrayView2<'_, T>) -> Array2<T> {
    faer_engine::matmul(a, b)
}

/// `C <- beta C + alpha A B` in place, where `beta` is 0 (`accumulate = false`) or 1.
///
/// Panics with all three shapes if they do not fit.
pub fn gemm<T: Element>(
    c: ArrayViewMut2<'_, T>,
    accumulate: bool,
    a: ArrayView2<'_, T>,
    b: ArrayView2<'_, T>,
    alpha: T,
) {
    faer_engine::gemm(c, accumulate, a, b, alpha)
}

/// Lower Cholesky factor `L` with `A = L L^T` of a symmetric positive-definite matrix (its lower
/// triangle is read).
pub fn cholesky(a: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    #[cfg(feature = "lapack")]
    {
        lapack_engine::cholesky(a)
    }
    #[cfg(not(feature = "lapack"))]
    {
        faer_engine::cholesky(a)
    }
}

/// Solves `L X = B` for lower-triangular `L`.
pub fn solve_lower(l: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    #[cfg(feature = "lapack")]
    {
        lapack_engine::solve_lower(l, b)
    }
    #[cfg(not(feature = "lapack"))]
    {
        faer_engine::solve_lower(l, b)
    }
}

/// Solves `L^T X = B` for lower-triangular `L` (the second half of a Cholesky solve).
pub fn solve_lower_transpose(
    l: ArrayView2<'_, f64>,
    b: ArrayView2<'_, f64>,
) -> Result<Array2<f64>, LinalgError> {
    #[cfg(feature = "lapack")]
    {
        lapack_engine::solve_lower_transpose(l, b)
    }
    #[cfg(not(feature = "lapack"))]
    {
        faer_engine::solve_lower_transpose(l, b)
    }
}

/// Solves `A X = B` given the lower Cholesky factor `L` of `A`.
pub fn cholesky_solve(l: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    let y = solve_lower(l, b)?;
    solve_lower_transpose(l, y.view())
}

/// Symmetric eigendecomposition `A = Q diag(w) Q^T` (lower triangle read), eigenvalues ascending,
/// eigenvectors in the columns of `Q`.
pub fn eigh(a: ArrayView2<'_, f64>) -> Result<(Array1<f64>, Array2<f64>), LinalgError> {
    #[cfg(feature = "lapack")]
    {
        lapack_engine::eigh(a)
    }
    #[cfg(not(feature = "lapack"))]
    {
        faer_engine::eigh(a)
    }
}

/// Eigenvalues only of a symmetric matrix, ascending.
pub fn eigvalsh(a: ArrayView2<'_, f64>) -> Result<Array1<f64>, LinalgError> {
    #[cfg(feature = "lapack")]
    {
        lapack_engine::eigh(a).map(|(w, _)| w)
    }
    #[cfg(not(feature = "lapack"))]
    {
        faer_engine::eigvalsh(a)
    }
}

/// Name of the engine that the factorizations use in this build: `"faer"` or `"lapack"`.
pub fn engine_name() -> &'static str {
    if cfg!(feature = "lapack") { "lapack" } else { "faer" }
}

pub(crate) fn check_square(op: &'static str, a: &ArrayView2<'_, f64>) -> Result<usize, LinalgError> {
    let (rows, cols) = a.dim();
    if rows != cols {
        return Err(LinalgError::NotSquare { op, rows, cols });
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { op });
    }
    Ok(rows)
}

pub(crate) fn check_rhs(
    op: &'static str,
    l: &ArrayView2<'_, f64>,
    b: &ArrayView2<'_, f64>,
) -> Result<usize, LinalgError> {
    let n = check_square(op, l)?;
    if b.nrows() != n {
        return Err(LinalgError::ShapeMismatch { op, n, rhs_rows: b.nrows() });
    }
    if b.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { op });
    }
    Ok(n)
}
