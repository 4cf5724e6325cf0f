//! The faer engine: always compiled, the default for every operation.

use faer::linalg::solvers::{Llt, SelfAdjointEigen};
use faer::{Accum, Side};
use ndarray::{Array1, Array2, ArrayView2, ArrayViewMut2};

use crate::faer_bridge::{Element, PARALLEL_FLOP_THRESHOLD, Threading, as_faer, as_faer_mut, par_for};
use crate::{LinalgError, check_rhs, check_square};

/// `C = A B`; see [`crate::matmul`].
pub fn matmul<T: Element>(a: ArrayView2<'_, T>, b: ArrayView2<'_, T>) -> Array2<T> {
    assert_eq!(
        a.ncols(),
        b.nrows(),
        "matmul: inner dimensions differ: lhs {:?}, rhs {:?}",
        a.shape(),
        b.shape()
    );
    let mut c = Array2::<T>::zeros((a.nrows(), b.ncols()));
    gemm(c.view_mut(), false, a, b, T::one());
    c
}

/// `C <- [C +] alpha A B`; see [`crate::gemm`].
pub fn gemm<T: Element>(
    mut c: ArrayViewMut2<'_, T>,
    accumulate: bool,
    a: ArrayView2<'_, T>,
    b: ArrayView2<'_, T>,
    alpha: T,
) {
    assert!(
        a.ncols() == b.nrows() && c.nrows() == a.nrows() && c.ncols() == b.ncols(),
        "gemm: shapes do not fit: out {:?}, lhs {:?}, rhs {:?}",
        c.shape(),
        a.shape(),
        b.shape()
    );
    if c.is_empty() {
        return;
    }
    if a.ncols() == 0 {
        if !accumulate {
            c.fill(T::zero());
        }
        return;
    }
    let flops = a.nrows() * a.ncols() * b.ncols();
    let threading = if flops >= PARALLEL_FLOP_THRESHOLD { Threading::Rayon } else { Threading::Sequential };
    gemm_with(c, accumulate, a, b, alpha, threading);
}

/// [`gemm`] with an explicit threading choice.
pub fn gemm_with<T: Element>(
    mut c: ArrayViewMut2<'_, T>,
    accumulate: bool,
    a: ArrayView2<'_, T>,
    b: ArrayView2<'_, T>,
    alpha: T,
    threading: Threading,
) {
    let beta = if accumulate { Accum::Add } else { Accum::Replace };
    let a_ref = as_faer(&a);
    let b_ref = as_faer(&b);
    let mut c_view = c.view_mut();
    let c_mut = as_faer_mut(&mut c_view);
    faer::linalg::matmul::matmul(c_mut, beta, a_ref, b_ref, alpha, par_for(threading));
}

fn to_ndarray(m: faer::MatRef<'_, f64>) -> Array2<f64> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)])
}

/// Lower Cholesky factor; see [`crate::cholesky`].
pub fn cholesky(a: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    let n = check_square("cholesky", &a)?;
    if n == 0 {
        return Ok(Array2::zeros((0, 0)));
    }
    let llt = Llt::new(as_faer(&a), Side::Lower).map_err(|e| {
        let pivot = match e {
            faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } => index,
        };
        LinalgError::NotPositiveDefinite { n, pivot }
    })?;
    let mut l = to_ndarray(llt.L());
    // faer leaves the strict upper triangle untouched in its own storage; make the result exactly lower.
    for i in 0..n {
        for j in (i + 1)..n {
            l[(i, j)] = 0.0;
        }
    }
    Ok(l)
}

fn solve_impl(l: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>, transpose: bool) -> Array2<f64> {
    let mut x = b.to_owned();
    if x.is_empty() {
        return x;
    }
    let par = par_for(if l.nrows() * x.ncols() * l.nrows() >= PARALLEL_FLOP_THRESHOLD {
        Threading::Rayon
    } else {
        Threading::Sequential
    });
    let l_ref = as_faer(&l);
    let mut x_view = x.view_mut();
    let x_mut = as_faer_mut(&mut x_view);
    if transpose {
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(l_ref.transpose(), x_mut, par);
    } else {
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(l_ref, x_mut, par);
    }
    x
}

/// Solves `L X = B`; see [`crate::solve_lower`].
pub fn solve_lower(l: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Result<Array2<f64>, LinalgError> {
    check_rhs("solve_lower", &l, &b)?;
    Ok(solve_impl(l, b, false))
}

/// Solves `L^T X = B`; see [`crate::solve_lower_transpose`].
pub fn solve_lower_transpose(
    l: ArrayView2<'_, f64>,
    b: ArrayView2<'_, f64>,
) -> Result<Array2<f64>, LinalgError> {
    check_rhs("solve_lower_transpose", &l, &b)?;
    Ok(solve_impl(l, b, true))
}

/// Symmetric eigendecomposition; see [`crate::eigh`].
pub fn eigh(a: ArrayView2<'_, f64>) -> Result<(Array1<f64>, Array2<f64>), LinalgError> {
    let n = check_square("eigh", &a)?;
    if n == 0 {
        return Ok((Array1::zeros(0), Array2::zeros((0, 0))));
    }
    let evd =
        SelfAdjointEigen::new(as_faer(&a), Side::Lower).map_err(|_| LinalgError::NoConvergence { n })?;
    let s = evd.S().column_vector();
    let w = Array1::from_shape_fn(n, |i| s[i]);
    Ok((w, to_ndarray(evd.U())))
}

/// Eigenvalues of a symmetric matrix; see [`crate::eigvalsh`].
pub fn eigvalsh(a: ArrayView2<'_, f64>) -> Result<Array1<f64>, LinalgError> {
    let n = check_square("eigvalsh", &a)?;
    if n == 0 {
        return Ok(Array1::zeros(0));
    }
    let m = as_faer(&a);
    let w = m.self_adjoint_eigenvalues(Side::Lower).map_err(|_| LinalgError::NoConvergence { n })?;
    Ok(Array1::from(w))
}
