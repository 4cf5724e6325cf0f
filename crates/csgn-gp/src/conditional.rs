//! Exact conditioning of the GP prior on observed latent values (paper section 4: prediction and
//! completion), by Matheron's rule (Wilson et al., "Efficiently Sampling Functions from Gaussian Process
//! Posteriors", ICML 2020, section 3).

use std::ops::Range;
use std::sync::Arc;

use ndarray::{Array2, Array3, Axis};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use rayon::prelude::*;

use crate::factor::{CHOLESKY_JITTERS, cholesky_with_jitter};
use crate::prior::lag_table;
use crate::sampler::{Plan, row_rng};
use crate::{GpError, GpSampler};

/// The noise variances tried, in order, for the observed block `K_KK + delta I`. The floor `1e-10`
/// keeps `(K_KK + delta I)^-1` bounded by `1e10` when observed steps are strongly correlated (long
/// length scales), so the conditional stays accurate to about `1e-10 * |observed values|`.
pub const OBSERVATION_NOISE_LADDER: [f64; 7] = [1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4];

/// Latent values observed at some time steps of every channel: a prefix for prediction, several
/// disjoint ranges for completion, or any set of distinct steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    steps: Vec<usize>,
    values: Array2<f64>,
}

impl Observations {
    /// `values[(c, j)]` is channel `c` at time step `steps[j]`; steps are distinct, in any order.
    ///
    /// Fails when the column count differs from the number of steps, a step repeats, or a value is NaN
    /// or infinite. Whether the steps lie inside the sequence is checked by [`GpSampler::condition`].
    pub fn new(steps: Vec<usize>, values: Array2<f64>) -> Result<Observations, GpError> {
        if values.ncols() != steps.len() {
            return Err(GpError::ObservationShape {
                n_steps_listed: steps.len(),
                n_value_columns: values.ncols(),
            });
        }
        let mut sorted = steps.clone();
        sorted.sort_unstable();
        if let Some(pair) = sorted.windows(2).find(|pair| pair[0] == pair[1]) {
            return Err(GpError::DuplicateStep { step: pair[0] });
        }
        if let Some(((channel, column), &value)) = values.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(GpError::NonFiniteObservation { channel, step: steps[column], value });
        }
        Ok(Observations { steps, values })
    }

    /// Observations of the first `values.ncols()` steps (prediction).
    pub fn prefix(values: Array2<f64>) -> Result<Observations, GpError> {
        Observations::new((0..values.ncols()).collect(), values)
    }

    /// Observations of the steps of `ranges`, in order (completion); `values` has one column per step.
    pub fn from_ranges(ranges: &[Range<usize>], values: Array2<f64>) -> Result<Observations, GpError> {
        Observations::new(ranges.iter().flat_map(|r| r.clone()).collect(), values)
    }

    /// The observed time steps, in the order of the value columns.
    pub fn steps(&self) -> &[usize] {
        &self.steps
    }

    /// The observed values, `(C0, n_observed)`.
    pub fn values(&self) -> &Array2<f64> {
        &self.values
    }
}

/// The observed block of one distinct length scale: the Cholesky factor of `K_KK + delta I`.
struct ObservedBlock {
    lags: Vec<f64>,
    /// [`kernel_support`] of `lags`.
    support: usize,
    lower: Array2<f64>,
    noise: f64,
    /// `delta` minus the jitter the prior samples already carry, drawn as explicit noise in
    /// Matheron's rule.
    extra_noise: f64,
}

/// The GP prior conditioned on [`Observations`] over a sequence of `n_steps` steps.
///
/// The model treats the observations as carrying a tiny noise of variance `delta` (the smallest of
/// [`OBSERVATION_NOISE_LADDER`] for which `K_KK + delta I` factors, per length scale): with
/// `A = K_KK + delta I`, the conditional of the unobserved steps `U` is
/// `N(K_UK A^-1 z_K, K_UU - K_UK A^-1 K_KU)` (Rasmussen and Williams eq. 2.19). Observed steps are
/// returned exactly as given, in the mean and in every sample.
///
/// It holds one `k x k` Cholesky factor per distinct length scale (`8 k^2` bytes each; the paper's
/// spectrum has `C0` of them) and the `(C0, n_steps)` mean. Sums `K_UK c` are evaluated on the grid
/// within the kernel's support (lags where `kappa >= 1e-25`, about `10.7 sigma`), never forming `K_UK`.
pub struct Conditional {
    sampler: GpSampler,
    plan: Arc<Plan>,
    observed: Vec<usize>,
    unknown: Vec<usize>,
    values: Array2<f64>,
    blocks: Vec<ObservedBlock>,
    mean: Array2<f64>,
}

impl std::fmt::Debug for Conditional {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Conditional")
            .field("n_steps", &self.plan.n_steps)
            .field("observed", &self.observed)
            .finish_non_exhaustive()
    }
}

/// `K_{K U}`: kernel between the observed steps (rows) and the unknown steps (columns).
fn cross_kernel(lags: &[f64], observed: &[usize], unknown: &[usize]) -> Array2<f64> {
    Array2::from_shape_fn((observed.len(), unknown.len()), |(j, q)| lags[observed[j].abs_diff(unknown[q])])
}

/// Kernel values below this are left out of the sums `sum_j c_j kappa(t - s_j)`: at
/// `|t - s_j| > 10.7 sigma` they are below `1e-25`, so even coefficients of `1e10` (the largest
/// `(K_KK + delta I)^-1` allows) change the sum by less than `1e-15`.
const KERNEL_CUTOFF: f64 = 1e-25;

/// Number of leading lags whose kernel value is at least [`KERNEL_CUTOFF`].
fn kernel_support(lags: &[f64]) -> usize {
    lags.iter().position(|&k| k < KERNEL_CUTOFF).unwrap_or(lags.len())
}

/// `dst[t] += sum_j coeffs[j] * lags[|t - steps[j]|]` over the grid, within the kernel's support
/// (`K_UK c` written onto the grid without forming `K_UK`).
fn add_kernel_combination(dst: &mut [f64], lags: &[f64], support: usize, steps: &[usize], coeffs: &[f64]) {
    for (&s, &c) in steps.iter().zip(coeffs) {
        let hi = (s + support).min(dst.len());
        for (d, &k) in dst[s..hi].iter_mut().zip(&lags[..hi - s]) {
            *d += c * k;
        }
        let lo = (s + 1).saturating_sub(support);
        for (d, &k) in dst[lo..s].iter_mut().rev().zip(&lags[1..]) {
            *d += c * k;
        }
    }
}

fn expect_shapes<T>(result: Result<T, csgn_linalg::LinalgError>, op: &str) -> T {
    result.unwrap_or_else(|e| panic!("{op}: internal shape error: {e}"))
}

impl GpSampler {
    /// The prior conditioned on latent values observed at arbitrary steps of a sequence of `n_steps`.
    ///
    /// Fails when the observations' channel count is not `C0` or a step is `>= n_steps`.
    pub fn condition(&self, n_steps: usize, observed: &Observations) -> Result<Conditional, GpError> {
        let n_channels = self.n_channels();
        if observed.values.nrows() != n_channels {
            return Err(GpError::ChannelMismatch { expected: n_channels, got: observed.values.nrows() });
        }
        if let Some(&step) = observed.steps.iter().find(|&&s| s >= n_steps) {
            return Err(GpError::ObservationOutOfRange { step, n_steps });
        }
        let plan = self.plan(n_steps)?;
        let steps = &observed.steps;
        let mut is_observed = vec![false; n_steps];
        steps.iter().for_each(|&s| is_observed[s] = true);
        let unknown: Vec<usize> = (0..n_steps).filter(|&t| !is_observed[t]).collect();

        let per_group = self
            .group_scales()
            .par_iter()
            .enumerate()
            .map(|(group, &sigma)| {
                let lags = lag_table(sigma, n_steps);
                let k_kk = Array2::from_shape_fn((steps.len(), steps.len()), |(i, j)| {
                    lags[steps[i].abs_diff(steps[j])]
                });
                let prior_jitter = plan.groups[group].prior_jitter();
                let ladder: Vec<f64> =
                    OBSERVATION_NOISE_LADDER.iter().copied().filter(|&d| d >= prior_jitter).collect();
                let (lower, noise) =
                    cholesky_with_jitter(k_kk.view(), &ladder).ok_or(GpError::FactorizationFailed {
                        what: "observed block K_KK + delta I",
                        sigma,
                        size: steps.len(),
                        max_jitter: OBSERVATION_NOISE_LADDER[OBSERVATION_NOISE_LADDER.len() - 1],
                    })?;
                // Conditional mean of the unknown steps, K_UK A^-1 z_K, for all channels of the group.
                let channels = &self.group_channels()[group];
                let z_k = Array2::from_shape_fn((steps.len(), channels.len()), |(j, g)| {
                    observed.values[(channels[g], j)]
                });
                let alpha = expect_shapes(csgn_linalg::cholesky_solve(lower.view(), z_k.view()), "condition");
                let support = kernel_support(&lags);
                let mut mean_rows = Array2::<f64>::zeros((channels.len(), n_steps));
                for (g, mut row) in mean_rows.axis_iter_mut(Axis(0)).enumerate() {
                    let coeffs = alpha.column(g).to_vec();
                    let dst = row
                        .as_slice_mut()
                        .unwrap_or_else(|| unreachable!("rows of a fresh array are contiguous"));
                    add_kernel_combination(dst, &lags, support, steps, &coeffs);
                }
                let block = ObservedBlock { lags, support, lower, noise, extra_noise: noise - prior_jitter };
                Ok((block, mean_rows))
            })
            .collect::<Result<Vec<_>, GpError>>()?;

        let mut mean = Array2::<f64>::zeros((n_channels, n_steps));
        for (channel, mut row) in mean.axis_iter_mut(Axis(0)).enumerate() {
            let group = self.channel_group()[channel];
            row.assign(&per_group[group].1.row(self.position_in_group()[channel]));
            for (j, &s) in steps.iter().enumerate() {
                row[s] = observed.values[(channel, j)];
            }
        }
        Ok(Conditional {
            sampler: self.clone(),
            plan,
            observed: steps.clone(),
            unknown,
            values: observed.values.clone(),
            blocks: per_group.into_iter().map(|(block, _)| block).collect(),
            mean,
        })
    }
}

impl Conditional {
    /// Length of the sequence.
    pub fn n_steps(&self) -> usize {
        self.plan.n_steps
    }

    /// The observed steps, in the order they were given.
    pub fn observed_steps(&self) -> &[usize] {
        &self.observed
    }

    /// The unobserved steps, ascending.
    pub fn unknown_steps(&self) -> &[usize] {
        &self.unknown
    }

    /// The observation noise variance `delta` used for `channel` (shared by channels of equal length
    /// scale). Panics if `channel >= C0`.
    pub fn noise_variance(&self, channel: usize) -> f64 {
        self.block_of(channel, "Conditional::noise_variance").noise
    }

    /// The conditional mean `(C0, n_steps)`: the observed values at observed steps and
    /// `K_UK (K_KK + delta I)^-1 z_K` elsewhere.
    pub fn mean(&self) -> &Array2<f64> {
        &self.mean
    }

    /// The conditional covariance of `channel` over the whole grid, `n_steps x n_steps`:
    /// `K_UU - K_UK (K_KK + delta I)^-1 K_KU` on the unobserved steps, zero in rows and columns of
    /// observed steps. Panics if `channel >= C0`.
    pub fn covariance(&self, channel: usize) -> Array2<f64> {
        let block = self.block_of(channel, "Conditional::covariance");
        let sigma_uu = self.unknown_covariance(block);
        let mut full = Array2::<f64>::zeros((self.n_steps(), self.n_steps()));
        for (a, &t) in self.unknown.iter().enumerate() {
            for (b, &t2) in self.unknown.iter().enumerate() {
                full[(t, t2)] = sigma_uu[(a, b)];
            }
        }
        full
    }

    fn block_of(&self, channel: usize, op: &str) -> &ObservedBlock {
        let n_channels = self.sampler.n_channels();
        match self.sampler.channel_group().get(channel) {
            Some(&group) => &self.blocks[group],
            None => panic!("{op}: channel {channel} out of range for {n_channels} channels"),
        }
    }

    /// `K_UU - W^T W` with `W = L^-1 K_KU`, over the unknown steps only.
    fn unknown_covariance(&self, block: &ObservedBlock) -> Array2<f64> {
        let k_ku = cross_kernel(&block.lags, &self.observed, &self.unknown);
        let w = expect_shapes(
            csgn_linalg::solve_lower(block.lower.view(), k_ku.view()),
            "conditional covariance",
        );
        let wtw = csgn_linalg::matmul(w.t(), w.view());
        Array2::from_shape_fn((self.unknown.len(), self.unknown.len()), |(a, b)| {
            block.lags[self.unknown[a].abs_diff(self.unknown[b])] - wtw[(a, b)]
        })
    }

    /// One exact conditional sample `(C0, n_steps)` by Matheron's rule; takes one `u64` from `rng` as the
    /// seed of [`Conditional::sample_batch`].
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Array2<f64> {
        let seed = rng.next_u64();
        self.sample_batch(1, seed).index_axis_move(Axis(0), 0)
    }

    /// `batch` exact conditional samples `(batch, C0, n_steps)` by Matheron's rule (Wilson et al., ICML 2020):
    /// a joint prior sample `f` from the fast sampler, then
    /// `z_U = f_U + K_UK (K_KK + delta I)^-1 (z_K - f_K - eps)` with `eps ~ N(0, delta' I)`, where
    /// `delta'` is `delta` minus the jitter the prior sampler already adds. Only the factor of the
    /// observed block is needed. Deterministic per seed, like [`GpSampler::sample_batch`].
    pub fn sample_batch(&self, batch: usize, seed: u64) -> Array3<f64> {
        let n_steps = self.n_steps();
        let n_channels = self.sampler.n_channels();
        let mut out = Array3::<f64>::zeros((batch, n_channels, n_steps));
        if batch == 0 || n_steps == 0 {
            return out;
        }
        let slice = out.as_slice_mut().unwrap_or_else(|| unreachable!("a fresh Array3 is contiguous"));
        self.sampler.fill_prior(&self.plan, batch, seed, slice);
        if self.observed.is_empty() {
            return out;
        }
        let observed = &self.observed;
        let group_channels = self.sampler.group_channels();
        let prior = &out;
        // Per length scale, beta = A^-1 (z_K - f_K - eps) of all its rows, (rows, n_observed).
        let betas: Vec<Array2<f64>> = self
            .blocks
            .par_iter()
            .enumerate()
            .map(|(group, block)| {
                let channels = &group_channels[group];
                let n_rows = batch * channels.len();
                let noise_scale = block.extra_noise.max(0.0).sqrt();
                let mut residual = Array2::<f64>::zeros((n_rows, observed.len()));
                residual.axis_iter_mut(Axis(0)).into_par_iter().enumerate().for_each(|(r, mut row)| {
                    let sample_idx = r / channels.len();
                    let channel = channels[r % channels.len()];
                    let mut rng = row_rng(seed, 1, sample_idx, channel, n_channels);
                    for (j, &s) in observed.iter().enumerate() {
                        let eps: f64 = rng.sample(StandardNormal);
                        row[j] =
                            self.values[(channel, j)] - prior[(sample_idx, channel, s)] - noise_scale * eps;
                    }
                });
                let beta = expect_shapes(
                    csgn_linalg::cholesky_solve(block.lower.view(), residual.t()),
                    "Conditional::sample_batch",
                );
                beta.t().as_standard_layout().into_owned()
            })
            .collect();
        let channel_group = self.sampler.channel_group();
        let position_in_group = self.sampler.position_in_group();
        out.as_slice_mut().unwrap_or_else(|| unreachable!()).par_chunks_mut(n_steps).enumerate().for_each(
            |(row, dst)| {
                let sample_idx = row / n_channels;
                let channel = row % n_channels;
                let group = channel_group[channel];
                let r = sample_idx * group_channels[group].len() + position_in_group[channel];
                let beta = betas[group].row(r);
                let coeffs =
                    beta.as_slice().unwrap_or_else(|| unreachable!("standard layout rows are contiguous"));
                let block = &self.blocks[group];
                // z_U = f_U + K_UK beta; observed steps are overwritten below.
                add_kernel_combination(dst, &block.lags, block.support, observed, coeffs);
                for (j, &s) in observed.iter().enumerate() {
                    dst[s] = self.values[(channel, j)];
                }
            },
        );
        out
    }

    /// One conditional sample by the slow reference path: a Cholesky factor of the dense conditional
    /// covariance of every length scale (`O(n_unknown^3)`), see [`Conditional::sample_reference_batch`].
    pub fn sample_reference<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Array2<f64>, GpError> {
        Ok(self.sample_reference_batch(1, rng)?.index_axis_move(Axis(0), 0))
    }

    /// `batch` conditional samples by the reference path: `mean + L_S xi` with `L_S` the Cholesky factor
    /// of the conditional covariance `S = K_UU - K_UK (K_KK + delta I)^-1 K_KU` (plus the smallest jitter
    /// of the prior's ladder that succeeds) and `xi` drawn sequentially from `rng`, group by group.
    pub fn sample_reference_batch<R: Rng + ?Sized>(
        &self,
        batch: usize,
        rng: &mut R,
    ) -> Result<Array3<f64>, GpError> {
        let n_channels = self.sampler.n_channels();
        let mut out = Array3::<f64>::zeros((batch, n_channels, self.n_steps()));
        for i in 0..batch {
            out.index_axis_mut(Axis(0), i).assign(&self.mean);
        }
        let n_unknown = self.unknown.len();
        if n_unknown == 0 {
            return Ok(out);
        }
        for (group, block) in self.blocks.iter().enumerate() {
            let sigma_uu = self.unknown_covariance(block);
            let (lower, _) = cholesky_with_jitter(sigma_uu.view(), &CHOLESKY_JITTERS).ok_or(
                GpError::FactorizationFailed {
                    what: "conditional covariance",
                    sigma: self.sampler.group_scales()[group],
                    size: n_unknown,
                    max_jitter: CHOLESKY_JITTERS[CHOLESKY_JITTERS.len() - 1],
                },
            )?;
            for i in 0..batch {
                for &channel in &self.sampler.group_channels()[group] {
                    let xi: Vec<f64> = (0..n_unknown).map(|_| rng.sample(StandardNormal)).collect();
                    for (a, &t) in self.unknown.iter().enumerate() {
                        let dot: f64 = lower.row(a).iter().zip(&xi).map(|(l, x)| l * x).sum();
                        out[(i, channel, t)] += dot;
                    }
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GpPrior;

    #[test]
    fn windowed_kernel_sum_equals_the_dense_sum() {
        let n = 40;
        let steps = [0, 7, 8, 39, 20];
        let coeffs = [1.5, -2.0, 0.25, 3.0, -1.0];
        for sigma in [0.0, 0.3, 2.0, 50.0, f64::INFINITY] {
            let lags = lag_table(sigma, n);
            let support = kernel_support(&lags);
            let mut dst = vec![0.5; n];
            add_kernel_combination(&mut dst, &lags, support, &steps, &coeffs);
            for (t, &got) in dst.iter().enumerate() {
                let dense: f64 = 0.5
                    + steps
                        .iter()
                        .zip(&coeffs)
                        .map(|(&s, &c)| c * GpPrior::kernel(sigma, t as f64, s as f64))
                        .sum::<f64>();
                assert!((got - dense).abs() < 1e-14, "sigma {sigma}, t {t}: {got} vs {dense}");
            }
        }
    }

    #[test]
    fn kernel_support_stops_below_the_cutoff() {
        assert_eq!(kernel_support(&lag_table(0.0, 10)), 1);
        assert_eq!(kernel_support(&lag_table(f64::INFINITY, 10)), 10);
        let lags = lag_table(1.0, 100);
        let support = kernel_support(&lags);
        assert!(lags[support - 1] >= KERNEL_CUTOFF && lags[support] < KERNEL_CUTOFF);
        assert!(support <= 11);
    }
}
