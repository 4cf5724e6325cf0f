//! The LAPACK engine (ndarray-linalg on the system OpenBLAS), compiled under the `lapack` feature.

use ndarray::{Array1, Array2, ArrayView2};
use ndarray_linalg::{Cholesky, Diag, Eigh, SolveTriangular, UPLO};

use crate::{LinalgError, check_rhs, check_square};

/// Lower Cholesky factor; see [`crate::cholesky`].
pub fn cholesky(a: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    let n = check_square("cholesky", &a)?;
    if n == 0 {
        return Ok(Array2::zeros((0, 0)));
    }
    a.to_owned().cholesky(UPLO::Lower).map_err(|_| LinalgError::NotPositiveDefinite { n, pivot: 0 })
}

fn solve(
    op: &'static str,
    l: ArrayView2<'_, f64>,
    b: ArrayView2<'_, f64>,
    transpose: bool,
) -> Result<Array2<f64>, LinalgError> {
    let n = check_rhs(op, &l, &b)?;
    if b.is_empty() {
        return Ok(b.to_owned());
    }
    let result = if transpose {
        l.t().to_owned().solve_triangular(UPLO::Upper, Diag::NonUnit, &b.to_owned())
    } else {
        l.to_owned().solve_triangular(UPLO::Lower, Diag::NonUnit, &b.to_owned())
    };
    result.map_err(|_| LinalgError::NotPositiveDefinite { n, pivot: 0 })
}

/// Solves `L X = B`; see [`crate::solve_lower`].
pub fn solve_lower(l: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    solve("solve_lower", l, b, false)
}

/// Solves `L^T X = B`; see [`crate::solve_lower_transpose`].
pub fn solve_lower_transpose(
    l: ArrayView2<'_, f64>,
    b: ArrayView2<'_, f64>,
) -> Result<Array2<f64>, LinalgError> {
    solve("solve_lower_transpose", l, b, true)
}

/// Symmetric eigendecomposition; see [`crate::eigh`].
pub fn eigh(a: ArrayView2<'_, f64>) -> Result<(Array1<f64>, Array2<f64>), LinalgError> {
    let n = check_square("eigh", &a)?;
    if n == 0 {
        return Ok((Array1::zeros(0), Array2::zeros((0, 0))));
    }
    a.to_owned().eigh(UPLO::Lower).map_err(|_| LinalgError::NoConvergence { n })
}
