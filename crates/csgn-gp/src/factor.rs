//! Exact square roots of the stationary kernel matrix on the grid: a jittered Cholesky factor and the
//! eigenvalues of a circulant embedding.

use std::sync::{Arc, Mutex};

use ndarray::{Array2, ArrayView2};
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner};

use crate::prior::lag_table;

/// The diagonal jitters tried, in order, until the Cholesky factorization of `K + jitter I` succeeds:
/// none, then `1e-12 * 10^k` up to `1e-4`. RBF matrices with long length scales are numerically
/// singular, so a factorization may need a tiny positive jitter; the smallest one that works is used.
pub const CHOLESKY_JITTERS: [f64; 10] = [0.0, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4];

/// Lower Cholesky factor of `matrix + jitter I` for the first jitter of `jitters` that succeeds, with
/// the jitter used.
pub(crate) fn cholesky_with_jitter(
    matrix: ArrayView2<'_, f64>,
    jitters: &[f64],
) -> Option<(Array2<f64>, f64)> {
    let n = matrix.nrows();
    for &jitter in jitters {
        let mut a = matrix.to_owned();
        for i in 0..n {
            a[(i, i)] += jitter;
        }
        if let Ok(l) = csgn_linalg::cholesky(a.view())
            && l.iter().all(|x| x.is_finite())
        {
            return Some((l, jitter));
        }
    }
    None
}

/// The Toeplitz kernel matrix `K_{ij} = lags[|i - j|]`, `n x n`.
pub(crate) fn toeplitz(lags: &[f64], n: usize) -> Array2<f64> {
    Array2::from_shape_fn((n, n), |(i, j)| lags[i.abs_diff(j)])
}

/// A circulant embedding of the `n_steps x n_steps` kernel matrix that is positive semi-definite up to
/// the tolerance: its eigenvalues, pre-scaled for sampling, and the inverse real FFT that applies them.
pub(crate) struct CirculantFactor {
    /// Embedding length `m` (even).
    pub embedding_len: usize,
    /// `sqrt(max(lambda_k, 0) / m)` for `k = 0..=m/2`.
    pub scales: Vec<f64>,
    /// The most negative eigenvalue divided by the largest (0 when none is negative).
    pub min_eigen_ratio: f64,
    /// Inverse real FFT of length `m`, shared between factors of equal length.
    pub inverse_fft: Arc<dyn ComplexToReal<f64>>,
}

/// The smallest power of two `m >= max(2 (n_steps - 1), 2)`: the shortest embedding of the grid.
pub(crate) fn minimal_embedding_len(n_steps: usize) -> usize {
    (2 * n_steps.saturating_sub(1)).max(2).next_power_of_two()
}

/// Searches embedding lengths `m = minimal_embedding_len(n_steps) * 2^j <= max_len` for the first whose
/// circulant matrix has no eigenvalue below `-tolerance * lambda_max`; `None` when none up to
/// `max_len` qualifies (the caller falls back to Cholesky).
///
/// The circulant's first row is the kernel at lags `min(j, m - j)`, so its leading `n_steps x n_steps`
/// block is exactly the kernel matrix; its eigenvalues are the real FFT of that row. Embeddings only
/// shorter than about `16 sigma` have clearly negative eigenvalues for the RBF kernel; beyond that the
/// negatives are at rounding level (about `1e-16 lambda_max`) and are clipped to zero.
pub(crate) fn circulant_factor(
    sigma: f64,
    n_steps: usize,
    max_len: usize,
    tolerance: f64,
    planner: &Mutex<RealFftPlanner<f64>>,
) -> Option<CirculantFactor> {
    let mut m = minimal_embedding_len(n_steps);
    while m <= max_len {
        let forward = planner.lock().unwrap_or_else(|e| e.into_inner()).plan_fft_forward(m);
        let lags = lag_table(sigma, m / 2 + 1);
        let mut row: Vec<f64> = (0..m).map(|j| lags[j.min(m - j)]).collect();
        let mut spectrum = vec![Complex::new(0.0, 0.0); m / 2 + 1];
        forward
            .process(&mut row, &mut spectrum)
            .unwrap_or_else(|e| panic!("circulant_factor: forward FFT of length {m}: {e}"));
        let max_eig = spectrum.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        let min_eig = spectrum.iter().map(|z| z.re).fold(f64::INFINITY, f64::min);
        if max_eig > 0.0 && min_eig >= -tolerance * max_eig {
            let inverse_fft = planner.lock().unwrap_or_else(|e| e.into_inner()).plan_fft_inverse(m);
            return Some(CirculantFactor {
                embedding_len: m,
                scales: spectrum.iter().map(|z| (z.re.max(0.0) / m as f64).sqrt()).collect(),
                min_eigen_ratio: (min_eig / max_eig).min(0.0),
                inverse_fft,
            });
        }
        m *= 2;
    }
    None
}

/// Reusable buffers for [`CirculantFactor::sample_into`], one set per worker thread.
#[derive(Default)]
pub(crate) struct CirculantScratch {
    spectrum: Vec<Complex<f64>>,
    signal: Vec<f64>,
    fft_scratch: Vec<Complex<f64>>,
}

impl CirculantFactor {
    /// Draws one exact sample of the channel's first `n_steps` values from `m` standard normals taken
    /// from `normal`, and returns it (it lives in `scratch`).
    ///
    /// With Hermitian-symmetric complex white noise `zeta` (`zeta_0`, `zeta_{m/2}` real `N(0, 1)`,
    /// `zeta_k = (a + i b) / sqrt 2` otherwise), `y_j = sum_k sqrt(lambda_k / m) zeta_k e^{2 pi i jk/m}` is
    /// real with covariance exactly the circulant matrix, whose leading block is the kernel matrix.
    pub fn sample_into<'s>(
        &self,
        n_steps: usize,
        scratch: &'s mut CirculantScratch,
        mut normal: impl FnMut() -> f64,
    ) -> &'s [f64] {
        let m = self.embedding_len;
        let half = m / 2;
        scratch.spectrum.clear();
        scratch.spectrum.reserve(half + 1);
        let inv_sqrt2 = std::f64::consts::FRAC_1_SQRT_2;
        for (k, &scale) in self.scales.iter().enumerate() {
            let z = if k == 0 || k == half {
                Complex::new(scale * normal(), 0.0)
            } else {
                let re = normal();
                let im = normal();
                Complex::new(scale * inv_sqrt2 * re, scale * inv_sqrt2 * im)
            };
            scratch.spectrum.push(z);
        }
        scratch.signal.resize(m, 0.0);
        let scratch_len = self.inverse_fft.get_scratch_len();
        if scratch.fft_scratch.len() < scratch_len {
            scratch.fft_scratch.resize(scratch_len, Complex::new(0.0, 0.0));
        }
        self.inverse_fft
            .process_with_scratch(
                &mut scratch.spectrum,
                &mut scratch.signal,
                &mut scratch.fft_scratch[..scratch_len],
            )
            .unwrap_or_else(|e| panic!("circulant sample: inverse FFT of length {m}: {e}"));
        &scratch.signal[..n_steps]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_embedding_is_the_next_power_of_two_of_2t_minus_2() {
        assert_eq!(minimal_embedding_len(0), 2);
        assert_eq!(minimal_embedding_len(1), 2);
        assert_eq!(minimal_embedding_len(2), 2);
        assert_eq!(minimal_embedding_len(3), 4);
        assert_eq!(minimal_embedding_len(563), 2048);
        assert_eq!(minimal_embedding_len(4096), 8192);
    }

    /// The covariance the circulant sampler realizes, `c_j = (1/m) sum_k lambda_k cos(2 pi j k / m)`
    /// with `lambda_k = m scale_k^2`, equals the kernel at every lag of the sequence.
    #[test]
    fn circulant_embedding_reproduces_the_kernel_exactly() {
        let planner = Mutex::new(RealFftPlanner::new());
        for (sigma, n_steps, expected_m) in
            [(3.0, 50, 128), (100.0, 65, 2048), (100.0, 4096, 8192), (1000.0, 48, 16384)]
        {
            let factor = circulant_factor(sigma, n_steps, 1 << 20, 1e-12, &planner).unwrap();
            let m = factor.embedding_len;
            assert_eq!(m, expected_m, "sigma {sigma}, T {n_steps}");
            let lags = lag_table(sigma, n_steps);
            for (j, &lag) in lags.iter().enumerate().step_by(7) {
                let realized: f64 = (0..m)
                    .map(|k| {
                        let k_half = k.min(m - k);
                        let lambda = m as f64 * factor.scales[k_half].powi(2);
                        lambda * (2.0 * std::f64::consts::PI * (j * k % m) as f64 / m as f64).cos()
                    })
                    .sum::<f64>()
                    / m as f64;
                assert!((realized - lag).abs() < 1e-10, "sigma {sigma}, lag {j}: {realized} vs {lag}");
            }
        }
        // Too short a cap: no embedding qualifies.
        assert!(circulant_factor(100.0, 65, 1024, 1e-12, &planner).is_none());
    }

    #[test]
    fn jittered_cholesky_reconstructs_the_shifted_matrix() {
        let lags = lag_table(300.0, 100);
        let k = toeplitz(&lags, 100);
        let (l, jitter) = cholesky_with_jitter(k.view(), &CHOLESKY_JITTERS).unwrap();
        assert!(jitter > 0.0);
        let back = csgn_linalg::matmul(l.view(), l.t());
        for i in 0..100 {
            for j in 0..100 {
                let target = k[(i, j)] + if i == j { jitter } else { 0.0 };
                assert!((back[(i, j)] - target).abs() < 1e-12, "({i},{j})");
            }
        }
    }
}
