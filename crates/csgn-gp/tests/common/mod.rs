//! Statistical helpers shared by the integration tests: empirical moments and tolerances derived from
//! the sample count.
#![allow(dead_code)]

use ndarray::{Array1, Array2, ArrayView1, ArrayView2, Axis};

/// Complementary error function, Numerical Recipes `erfcc` (fractional error below 1.2e-7 everywhere).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Two-sided Bonferroni threshold: the `z` with `n_tests * P(|N(0,1)| > z) = alpha`, so that the
/// maximum of `n_tests` standardized, approximately normal deviations exceeds `z` with probability at
/// most `alpha` under the null hypothesis (whatever their correlation).
pub fn bonferroni_z(n_tests: usize, alpha: f64) -> f64 {
    let target = alpha / n_tests.max(1) as f64;
    let (mut lo, mut hi) = (0.0_f64, 40.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        // P(|Z| > z) = erfc(z / sqrt 2).
        if erfc(mid / std::f64::consts::SQRT_2) > target { lo = mid } else { hi = mid }
    }
    hi
}

/// The family-wise false-alarm probability every statistical test uses. The tests are seeded, so they
/// are deterministic; alpha says how unlucky a seed would have to be to fail a correct sampler.
pub const ALPHA: f64 = 1e-4;

/// Empirical second moments `(1/n) sum_s (x_s - mu)(x_s - mu)^T` of the rows of `samples` (n x d) around
/// a known mean `mu`.
pub fn second_moment(samples: ArrayView2<'_, f64>, mean: ArrayView1<'_, f64>) -> Array2<f64> {
    let centred = &samples - &mean.insert_axis(Axis(0));
    csgn_linalg::matmul(centred.t(), centred.view()) / samples.nrows() as f64
}

/// The largest standardized deviation of an empirical covariance `c_hat` (from `n` i.i.d. Gaussian
/// samples centred at the true mean) from the true `c`, over the upper triangle:
/// `Var(c_hat_ij) = (c_ii c_jj + c_ij^2) / n` exactly for Gaussian data. Entries with zero variance
/// must match to 1e-12. Returns (max z, number of entries).
pub fn max_covariance_z(c_hat: &Array2<f64>, c: &Array2<f64>, n: usize) -> (f64, usize) {
    let d = c.nrows();
    let mut worst = 0.0_f64;
    let mut count = 0;
    for i in 0..d {
        for j in i..d {
            let var = (c[(i, i)] * c[(j, j)] + c[(i, j)] * c[(i, j)]) / n as f64;
            let dev = (c_hat[(i, j)] - c[(i, j)]).abs();
            if var <= 1e-24 {
                assert!(dev < 1e-12, "zero-variance entry ({i},{j}) deviates by {dev}");
            } else {
                worst = worst.max(dev / var.sqrt());
                count += 1;
            }
        }
    }
    (worst, count)
}

/// Largest standardized deviation of empirical means from the true mean (`Var = c_ii / n`).
pub fn max_mean_z(samples: ArrayView2<'_, f64>, mean: ArrayView1<'_, f64>, c: &Array2<f64>) -> (f64, usize) {
    let n = samples.nrows() as f64;
    let emp: Array1<f64> = samples.mean_axis(Axis(0)).unwrap_or_else(|| panic!("no samples"));
    let mut worst = 0.0_f64;
    let mut count = 0;
    for t in 0..emp.len() {
        let var = c[(t, t)] / n;
        let dev = (emp[t] - mean[t]).abs();
        if var <= 1e-24 {
            assert!(dev < 1e-12, "zero-variance mean entry {t} deviates by {dev}");
        } else {
            worst = worst.max(dev / var.sqrt());
            count += 1;
        }
    }
    (worst, count)
}

/// Asserts that `n` samples (rows) have mean `mean` and covariance `c` within the Bonferroni bound of
/// [`ALPHA`] over all checked entries.
pub fn assert_gaussian(
    label: &str,
    samples: ArrayView2<'_, f64>,
    mean: ArrayView1<'_, f64>,
    c: &Array2<f64>,
) {
    let n = samples.nrows();
    let c_hat = second_moment(samples, mean);
    let (z_cov, n_cov) = max_covariance_z(&c_hat, c, n);
    let (z_mean, n_mean) = max_mean_z(samples, mean, c);
    let bound = bonferroni_z(n_cov + n_mean, ALPHA);
    assert!(
        z_cov <= bound && z_mean <= bound,
        "{label}: max |z| covariance {z_cov:.2}, mean {z_mean:.2}, bound {bound:.2} over {} entries, n = {n}",
        n_cov + n_mean
    );
}

/// Whether the samples would pass [`assert_gaussian`] (to show that the check can fail).
pub fn passes_gaussian(samples: ArrayView2<'_, f64>, mean: ArrayView1<'_, f64>, c: &Array2<f64>) -> bool {
    let n = samples.nrows();
    let c_hat = second_moment(samples, mean);
    let (z_cov, n_cov) = max_covariance_z(&c_hat, c, n);
    let (z_mean, n_mean) = max_mean_z(samples, mean, c);
    let bound = bonferroni_z(n_cov + n_mean, ALPHA);
    z_cov <= bound && z_mean <= bound
}
