//! Fréchet distance (FID: Heusel et al., NeurIPS 2017) and inception score (IS: Salimans et al.,
//! NeurIPS 2016), the metrics of the CSGN paper's section 6.1, in `f64`.
//!
//! - [`FeatureStats`]: mean `mu` and covariance `Sigma` of a feature set. The covariance is the unbiased
//!   estimate `X_c^T X_c / (n - 1)` of the centred features `X_c`, the default of NumPy's `np.cov`
//!   (with `rowvar=False`), which FID implementations use.
//! - [`frechet_distance`]: `||mu1 - mu2||^2 + Tr(S1 + S2 - 2 (S1 S2)^(1/2))` in the symmetric eigen form:
//!   `Tr (S1 S2)^(1/2) = sum_i sqrt(lambda_i)` where `lambda_i` are the eigenvalues of the symmetric
//!   positive semi-definite matrix `sqrt(S1) S2 sqrt(S1)` (clamped at zero), and `sqrt(S1)` is the
//!   symmetric square root from the eigendecomposition of `S1`. `S1 S2` and `sqrt(S1) S2 sqrt(S1)` are
//!   similar, so the traces agree; the symmetric form needs no general (non-symmetric) matrix square
//!   root and stays real and stable for singular covariances (fewer samples than dimensions).
//! - [`inception_score`]: `exp(mean_x KL(p(y|x) || p(y)))` with the usual split option.

use ndarray::{Array1, Array2, ArrayView1, ArrayView2, Axis};
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result, first_non_finite};

/// Mean and covariance of a feature set, in `f64`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureStats {
    /// The feature mean `mu`, length `D`.
    pub mu: Array1<f64>,
    /// The unbiased covariance `Sigma` (`(D, D)`, symmetric; divisor `n - 1` like `np.cov`).
    pub sigma: Array2<f64>,
    /// The number of samples the statistics were computed from.
    pub n_samples: usize,
}

impl FeatureStats {
    /// The statistics of the rows of `features` (`(n, D)`, one sample per row).
    ///
    /// Errors: fewer than 2 samples, no feature dimension, or a non-finite feature.
    pub fn from_features(features: ArrayView2<'_, f64>) -> Result<FeatureStats> {
        const OP: &str = "FeatureStats::from_features";
        let (n_samples, dim) = features.dim();
        if n_samples < 2 {
            return Err(MetricsError::TooFewSamples { op: OP, needed: 2, got: n_samples });
        }
        if dim == 0 {
            return Err(MetricsError::invalid(OP, "features", "the feature dimension is 0"));
        }
        if let Some(index) = first_non_finite(features.iter()) {
            return Err(MetricsError::NonFinite { op: OP, what: "features", index });
        }
        let mu = features.mean_axis(Axis(0)).expect("n_samples >= 2");
        let centred = &features - &mu.view().insert_axis(Axis(0));
        let mut sigma = csgn_linalg::matmul(centred.t(), centred.view());
        sigma.mapv_inplace(|v| v / (n_samples - 1) as f64);
        symmetrize(&mut sigma);
        Ok(FeatureStats { mu, sigma, n_samples })
    }

    /// [`FeatureStats::from_features`] of `f32` features (converted to `f64` first).
    pub fn from_features_f32(features: ArrayView2<'_, f32>) -> Result<FeatureStats> {
        FeatureStats::from_features(features.mapv(f64::from).view())
    }

    /// The feature dimension `D`.
    pub fn dim(&self) -> usize {
        self.mu.len()
    }

    /// Checks that `mu` and `sigma` fit each other and are finite (for statistics read from a file).
    pub fn validate(&self, op: &'static str) -> Result<()> {
        let dim = self.mu.len();
        if self.sigma.dim() != (dim, dim) {
            return Err(MetricsError::DimensionMismatch {
                op,
                what: "covariance rows and columns (must equal the mean's length)",
                expected: dim,
                got: if self.sigma.nrows() != dim { self.sigma.nrows() } else { self.sigma.ncols() },
            });
        }
        if let Some(index) = first_non_finite(self.mu.iter()) {
            return Err(MetricsError::NonFinite { op, what: "mean", index });
        }
        if let Some(index) = first_non_finite(self.sigma.iter()) {
            return Err(MetricsError::NonFinite { op, what: "covariance", index });
        }
        Ok(())
    }
}

fn symmetrize(a: &mut Array2<f64>) {
    let n = a.nrows();
    for i in 0..n {
        for j in 0..i {
            let mean = 0.5 * (a[[i, j]] + a[[j, i]]);
            a[[i, j]] = mean;
            a[[j, i]] = mean;
        }
    }
}

/// The symmetric square root `Q diag(sqrt(max(w, 0))) Q^T` of a symmetric positive semi-definite matrix.
fn symmetric_sqrt(a: ArrayView2<'_, f64>, op: &'static str) -> Result<Array2<f64>> {
    let (w, q) = csgn_linalg::eigh(a).map_err(|source| MetricsError::Linalg { op, source })?;
    let mut q_scaled = q.clone();
    for (mut column, &lambda) in q_scaled.columns_mut().into_iter().zip(w.iter()) {
        let root = lambda.max(0.0).sqrt();
        column.mapv_inplace(|v| v * root);
    }
    let mut root = csgn_linalg::matmul(q_scaled.view(), q.t());
    symmetrize(&mut root);
    Ok(root)
}

/// `Tr (S1 S2)^(1/2)` by the symmetric eigen form: `S1 S2` and the symmetric `sqrt(S1) S2 sqrt(S1)`
/// have the same eigenvalues, which are computed, clamped at zero, square-rooted and summed.
pub fn trace_sqrt_product(s1: ArrayView2<'_, f64>, s2: ArrayView2<'_, f64>) -> Result<f64> {
    const OP: &str = "trace_sqrt_product";
    if s1.dim() != s2.dim() {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "covariance size",
            expected: s1.nrows(),
            got: s2.nrows(),
        });
    }
    let root1 = symmetric_sqrt(s1, OP)?;
    let mut middle = csgn_linalg::matmul(csgn_linalg::matmul(root1.view(), s2).view(), root1.view());
    symmetrize(&mut middle);
    let eigenvalues =
        csgn_linalg::eigvalsh(middle.view()).map_err(|source| MetricsError::Linalg { op: OP, source })?;
    Ok(eigenvalues.iter().map(|&lambda| lambda.max(0.0).sqrt()).sum())
}

/// The Fréchet distance `||mu1 - mu2||^2 + Tr(S1 + S2 - 2 (S1 S2)^(1/2))` between two Gaussians
/// (FID, Heusel et al., NeurIPS 2017), with the trace of the square root by [`trace_sqrt_product`].
///
/// The result is clamped at 0 (rounding can make the distance of a set to itself `-1e-13`).
pub fn frechet_distance(a: &FeatureStats, b: &FeatureStats) -> Result<f64> {
    const OP: &str = "frechet_distance";
    if a.dim() != b.dim() {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "feature dimension",
            expected: a.dim(),
            got: b.dim(),
        });
    }
    a.validate(OP)?;
    b.validate(OP)?;
    let mean_term: f64 = a.mu.iter().zip(b.mu.iter()).map(|(x, y)| (x - y) * (x - y)).sum();
    let trace_term = a.sigma.diag().sum() + b.sigma.diag().sum();
    let cross = trace_sqrt_product(a.sigma.view(), b.sigma.view())?;
    Ok((mean_term + trace_term - 2.0 * cross).max(0.0))
}

/// One side of many Fréchet distances, prepared once: the statistics of the real data with the
/// symmetric square root of their covariance, so that the distance of each generated group costs one
/// symmetric eigenvalue problem (`Tr (S1 S2)^(1/2) = Tr (sqrt(S2) S1 sqrt(S2))^(1/2)`, the trace is
/// symmetric in the two covariances). [`FrechetReference::distance`] equals [`frechet_distance`] up to
/// rounding; the bootstrap of [`crate::bootstrap`] scores hundreds of resampled groups with it.
#[derive(Debug, Clone)]
pub struct FrechetReference {
    stats: FeatureStats,
    root: Array2<f64>,
}

impl FrechetReference {
    /// Prepares `stats` (validated) as the fixed side of [`FrechetReference::distance`].
    pub fn new(stats: &FeatureStats) -> Result<FrechetReference> {
        const OP: &str = "FrechetReference::new";
        stats.validate(OP)?;
        let root = symmetric_sqrt(stats.sigma.view(), OP)?;
        Ok(FrechetReference { stats: stats.clone(), root })
    }

    /// The statistics this reference was prepared from.
    pub fn stats(&self) -> &FeatureStats {
        &self.stats
    }

    /// The Fréchet distance of `other` to the reference (clamped at 0 as [`frechet_distance`]).
    pub fn distance(&self, other: &FeatureStats) -> Result<f64> {
        const OP: &str = "FrechetReference::distance";
        if other.dim() != self.stats.dim() {
            return Err(MetricsError::DimensionMismatch {
                op: OP,
                what: "feature dimension",
                expected: self.stats.dim(),
                got: other.dim(),
            });
        }
        other.validate(OP)?;
        let mean_term: f64 = other.mu.iter().zip(self.stats.mu.iter()).map(|(x, y)| (x - y) * (x - y)).sum();
        let trace_term = other.sigma.diag().sum() + self.stats.sigma.diag().sum();
        let mut middle = csgn_linalg::matmul(
            csgn_linalg::matmul(self.root.view(), other.sigma.view()).view(),
            self.root.view(),
        );
        symmetrize(&mut middle);
        let eigenvalues =
            csgn_linalg::eigvalsh(middle.view()).map_err(|source| MetricsError::Linalg { op: OP, source })?;
        let cross: f64 = eigenvalues.iter().map(|&lambda| lambda.max(0.0).sqrt()).sum();
        Ok((mean_term + trace_term - 2.0 * cross).max(0.0))
    }
}

/// FID between two feature sets (rows are samples): [`frechet_distance`] of their [`FeatureStats`].
pub fn fid_from_features(a: ArrayView2<'_, f64>, b: ArrayView2<'_, f64>) -> Result<f64> {
    frechet_distance(&FeatureStats::from_features(a)?, &FeatureStats::from_features(b)?)
}

/// An inception score: mean and standard deviation over splits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InceptionScore {
    /// The mean of the per-split scores.
    pub mean: f64,
    /// The population standard deviation (`np.std`, divisor = number of splits) of the per-split
    /// scores; 0 for a single split.
    pub std: f64,
}

/// The inception score `exp( mean_x KL(p(y|x) || p(y)) )` (Salimans et al., NeurIPS 2016) of class
/// probabilities (`(n, K)`, one sample per row), with `p(y)` the mean of the rows.
///
/// With `n_splits > 1` the rows are cut into `n_splits` consecutive parts of `n / n_splits` rows (the
/// remainder is dropped, as in the original implementation), the score is computed on each part, and
/// the mean and standard deviation of the parts are returned. `0 log 0` counts as 0.
///
/// Errors: `n_splits == 0`, fewer rows than splits, non-finite or negative probabilities, or rows that
/// do not sum to 1 within `1e-3`.
pub fn inception_score(probabilities: ArrayView2<'_, f64>, n_splits: usize) -> Result<InceptionScore> {
    const OP: &str = "inception_score";
    let n_samples = probabilities.nrows();
    if n_splits == 0 {
        return Err(MetricsError::invalid(OP, "n_splits", "must be at least 1"));
    }
    if n_samples < n_splits.max(1) {
        return Err(MetricsError::TooFewSamples { op: OP, needed: n_splits.max(1), got: n_samples });
    }
    if let Some(index) = first_non_finite(probabilities.iter()) {
        return Err(MetricsError::NonFinite { op: OP, what: "probabilities", index });
    }
    for (row_idx, row) in probabilities.rows().into_iter().enumerate() {
        if let Some(col) = row.iter().position(|&p| p < 0.0) {
            return Err(MetricsError::invalid(
                OP,
                "probabilities",
                format!("row {row_idx}, class {col} is negative ({})", row[col]),
            ));
        }
        let total = row.sum();
        if (total - 1.0).abs() > 1e-3 {
            return Err(MetricsError::invalid(
                OP,
                "probabilities",
                format!("row {row_idx} sums to {total}, not 1"),
            ));
        }
    }
    let part_len = n_samples / n_splits;
    let scores: Vec<f64> = (0..n_splits)
        .map(|split_idx| {
            split_score(
                probabilities.slice(ndarray::s![split_idx * part_len..(split_idx + 1) * part_len, ..]),
            )
        })
        .collect();
    let mean = scores.iter().sum::<f64>() / n_splits as f64;
    let variance = scores.iter().map(|s| (s - mean) * (s - mean)).sum::<f64>() / n_splits as f64;
    Ok(InceptionScore { mean, std: variance.sqrt() })
}

/// The score of one part: `exp(mean_x sum_y p(y|x) (log p(y|x) - log p(y)))`.
fn split_score(part: ArrayView2<'_, f64>) -> f64 {
    let marginal: Array1<f64> = part.mean_axis(Axis(0)).expect("a split has at least one row");
    let mean_kl = part.rows().into_iter().map(|row| kl_divergence(row, marginal.view())).sum::<f64>()
        / part.nrows() as f64;
    mean_kl.exp()
}

fn kl_divergence(p: ArrayView1<'_, f64>, q: ArrayView1<'_, f64>) -> f64 {
    p.iter().zip(q.iter()).filter(|(pi, _)| **pi > 0.0).map(|(&pi, &qi)| pi * (pi.ln() - qi.ln())).sum()
}
