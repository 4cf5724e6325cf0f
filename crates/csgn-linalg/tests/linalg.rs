//! Value, property and determinism tests of the linear-algebra module; under the `lapack` feature also
//! the cross-test of the LAPACK engine against faer.

use csgn_linalg::{
    LinalgError, cholesky, cholesky_solve, eigh, eigvalsh, gemm, matmul, solve_lower, solve_lower_transpose,
};
use ndarray::{Array2, ArrayView2, array};
use proptest::prelude::*;

fn naive(a: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Array2<f64> {
    let mut c = Array2::zeros((a.nrows(), b.ncols()));
    for i in 0..a.nrows() {
        for j in 0..b.ncols() {
            let mut s = 0.0;
            for k in 0..a.ncols() {
                s += a[(i, k)] * b[(k, j)];
            }
            c[(i, j)] = s;
        }
    }
    c
}

fn lcg_matrix(rows: usize, cols: usize, seed: u64) -> Array2<f64> {
    let mut state = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    Array2::from_shape_fn((rows, cols), |_| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    })
}

fn spd(n: usize, seed: u64) -> Array2<f64> {
    let a = lcg_matrix(n, n, seed);
    let mut s = naive(a.view(), a.t());
    for i in 0..n {
        s[(i, i)] += 0.5;
    }
    s
}

fn max_abs_diff(a: &Array2<f64>, b: &Array2<f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn matmul_known_values() {
    let a = array![[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]];
    let b = array![[1.0, 0.0, -1.0], [2.0, 1.0, 0.5]];
    let c = matmul(a.view(), b.view());
    assert_eq!(c, array![[5.0, 2.0, 0.0], [11.0, 4.0, -1.0], [17.0, 6.0, -2.0]]);
    let c32 = matmul(a.mapv(|v| v as f32).view(), b.mapv(|v| v as f32).view());
    assert_eq!(c32, c.mapv(|v| v as f32));
}

#[test]
fn gemm_accumulates_and_scales() {
    let a = lcg_matrix(4, 3, 1);
    let b = lcg_matrix(3, 5, 2);
    let mut c = Array2::<f64>::ones((4, 5));
    gemm(c.view_mut(), true, a.view(), b.view(), 2.0);
    let expected = naive(a.view(), b.view()) * 2.0 + 1.0;
    assert!(max_abs_diff(&c, &expected) < 1e-12);
    gemm(c.view_mut(), false, a.view(), b.view(), 1.0);
    assert!(max_abs_diff(&c, &naive(a.view(), b.view())) < 1e-12);
}

#[test]
fn empty_inner_dimension_gives_zeros() {
    let a = Array2::<f64>::zeros((3, 0));
    let b = Array2::<f64>::zeros((0, 2));
    assert_eq!(matmul(a.view(), b.view()), Array2::<f64>::zeros((3, 2)));
}

#[test]
#[should_panic(expected = "matmul: inner dimensions differ")]
fn matmul_shape_misuse_names_the_op_and_shapes() {
    let _ = matmul(Array2::<f64>::zeros((2, 3)).view(), Array2::<f64>::zeros((2, 3)).view());
}

#[test]
fn large_parallel_product_is_bitwise_deterministic() {
    let a = lcg_matrix(300, 257, 3).mapv(|v| v as f32);
    let b = lcg_matrix(257, 401, 4).mapv(|v| v as f32);
    let first = matmul(a.view(), b.view());
    for _ in 0..3 {
        assert_eq!(matmul(a.view(), b.view()), first);
    }
    let reference = naive(a.mapv(f64::from).view(), b.mapv(f64::from).view());
    assert!(max_abs_diff(&first.mapv(f64::from), &reference) < 1e-3);
}

#[test]
fn cholesky_reconstructs_and_is_lower() {
    let a = spd(40, 5);
    let l = cholesky(a.view()).unwrap();
    for i in 0..40 {
        assert!(l[(i, i)] > 0.0);
        for j in (i + 1)..40 {
            assert_eq!(l[(i, j)], 0.0);
        }
    }
    assert!(max_abs_diff(&naive(l.view(), l.t()), &a) < 1e-10);
}

#[test]
fn cholesky_errors_are_clear() {
    let not_pd = array![[1.0, 2.0], [2.0, 1.0]];
    assert!(matches!(cholesky(not_pd.view()), Err(LinalgError::NotPositiveDefinite { n: 2, .. })));
    let rect = Array2::<f64>::zeros((2, 3));
    let err = cholesky(rect.view()).unwrap_err();
    assert_eq!(err.to_string(), "cholesky: matrix must be square, got 2x3");
    let nan = array![[f64::NAN, 0.0], [0.0, 1.0]];
    assert!(matches!(cholesky(nan.view()), Err(LinalgError::NonFinite { op: "cholesky" })));
    let l = array![[1.0, 0.0], [0.5, 1.0]];
    let b = Array2::<f64>::zeros((3, 1));
    assert!(matches!(
        solve_lower(l.view(), b.view()),
        Err(LinalgError::ShapeMismatch { n: 2, rhs_rows: 3, .. })
    ));
}

#[test]
fn triangular_and_cholesky_solves() {
    let a = spd(25, 9);
    let l = cholesky(a.view()).unwrap();
    let b = lcg_matrix(25, 3, 10);
    let y = solve_lower(l.view(), b.view()).unwrap();
    assert!(max_abs_diff(&naive(l.view(), y.view()), &b) < 1e-10);
    let z = solve_lower_transpose(l.view(), b.view()).unwrap();
    assert!(max_abs_diff(&naive(l.t(), z.view()), &b) < 1e-10);
    let x = cholesky_solve(l.view(), b.view()).unwrap();
    assert!(max_abs_diff(&naive(a.view(), x.view()), &b) < 1e-8);
}

#[test]
fn eigh_decomposes_and_sorts() {
    let a = spd(30, 11) - 3.0 * Array2::<f64>::eye(30);
    let (w, q) = eigh(a.view()).unwrap();
    for i in 1..30 {
        assert!(w[i] >= w[i - 1]);
    }
    let qtq = naive(q.t(), q.view());
    assert!(max_abs_diff(&qtq, &Array2::eye(30)) < 1e-10);
    let rebuilt = naive(naive(q.view(), Array2::from_diag(&w).view()).view(), q.t());
    assert!(max_abs_diff(&rebuilt, &a) < 1e-9);
    let w_only = eigvalsh(a.view()).unwrap();
    assert!(w_only.iter().zip(w.iter()).all(|(x, y)| (x - y).abs() < 1e-9));
    // Known spectrum: [[2, 1], [1, 2]] has eigenvalues 1 and 3.
    let (w2, _) = eigh(array![[2.0, 1.0], [1.0, 2.0]].view()).unwrap();
    assert!((w2[0] - 1.0).abs() < 1e-14 && (w2[1] - 3.0).abs() < 1e-14);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn matmul_matches_naive_on_strided_views(m in 1usize..40, k in 1usize..40, n in 1usize..40, seed in 0u64..1000, transpose_a: bool, transpose_b: bool) {
        let a_store = if transpose_a { lcg_matrix(k, m, seed) } else { lcg_matrix(m, k, seed) };
        let b_store = if transpose_b { lcg_matrix(n, k, seed + 1) } else { lcg_matrix(k, n, seed + 1) };
        let a = if transpose_a { a_store.t() } else { a_store.view() };
        let b = if transpose_b { b_store.t() } else { b_store.view() };
        let c = matmul(a, b);
        prop_assert!(max_abs_diff(&c, &naive(a, b)) < 1e-10);
        let c32 = matmul(a.mapv(|v| v as f32).view(), b.mapv(|v| v as f32).view());
        prop_assert!(max_abs_diff(&c32.mapv(f64::from), &naive(a, b)) < 1e-4);
    }

    #[test]
    fn cholesky_solve_inverts(n in 1usize..30, seed in 0u64..1000) {
        let a = spd(n, seed);
        let l = cholesky(a.view()).unwrap();
        prop_assert!(max_abs_diff(&naive(l.view(), l.t()), &a) < 1e-9);
        let b = lcg_matrix(n, 2, seed + 7);
        let x = cholesky_solve(l.view(), b.view()).unwrap();
        prop_assert!(max_abs_diff(&naive(a.view(), x.view()), &b) < 1e-7);
    }
}

/// The LAPACK engine agrees with faer; run in CI with `--features lapack` after installing OpenBLAS.
#[cfg(feature = "lapack")]
#[test]
fn lapack_engine_agrees_with_faer() {
    use csgn_linalg::{faer_engine, lapack_engine};
    for (n, seed) in [(1, 1), (7, 2), (64, 3), (200, 4)] {
        let a = spd(n, seed);
        let l_faer = faer_engine::cholesky(a.view()).unwrap();
        let l_lapack = lapack_engine::cholesky(a.view()).unwrap();
        assert!(max_abs_diff(&l_faer, &l_lapack) < 1e-9, "cholesky n={n}");
        let b = lcg_matrix(n, 3, seed + 5);
        let s_faer = faer_engine::solve_lower(l_faer.view(), b.view()).unwrap();
        let s_lapack = lapack_engine::solve_lower(l_faer.view(), b.view()).unwrap();
        assert!(max_abs_diff(&s_faer, &s_lapack) < 1e-9, "solve_lower n={n}");
        let t_faer = faer_engine::solve_lower_transpose(l_faer.view(), b.view()).unwrap();
        let t_lapack = lapack_engine::solve_lower_transpose(l_faer.view(), b.view()).unwrap();
        assert!(max_abs_diff(&t_faer, &t_lapack) < 1e-9, "solve_lower_transpose n={n}");
        let (w_faer, _) = faer_engine::eigh(a.view()).unwrap();
        let (w_lapack, q_lapack) = lapack_engine::eigh(a.view()).unwrap();
        let w_diff = w_faer.iter().zip(w_lapack.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(w_diff < 1e-8 * (1.0 + w_faer[n - 1].abs()), "eigh n={n}");
        let rebuilt = naive(naive(q_lapack.view(), Array2::from_diag(&w_lapack).view()).view(), q_lapack.t());
        assert!(max_abs_diff(&rebuilt, &a) < 1e-8);
    }
    assert!(lapack_engine::cholesky(array![[1.0, 2.0], [2.0, 1.0]].view()).is_err());
}
