//! Exact, seeded, parallel sampling of latent sequences from a [`GpPrior`].

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use ndarray::{Array2, Array3, Axis};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use realfft::RealFftPlanner;

use crate::factor::{
    CHOLESKY_JITTERS, CirculantFactor, CirculantScratch, cholesky_with_jitter, circulant_factor,
    minimal_embedding_len, toeplitz,
};
use crate::prior::lag_table;
use crate::{GpError, GpPrior};

/// Which exact sampler a [`GpSampler`] uses for the channels with a finite, positive length scale.
///
/// Channels with `sigma = 0` (independent noise) and `sigma = infinity` (one value repeated) are sampled
/// in closed form under every method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SamplerMethod {
    /// Per length scale and length: Cholesky when `n_steps <= auto_cholesky_max_steps` (64 by
    /// default), otherwise circulant embedding when an embedding of length at most
    /// `auto_max_embedding_factor` (16) times the minimal one is positive semi-definite, otherwise
    /// Cholesky.
    ///
    /// Why: for short sequences the `T x T` factor is tiny and a cached mat-vec beats an FFT of length
    /// `m >= 2 (T - 1)` (padded further for long scales). For long sequences a Cholesky factor costs
    /// `T^3 / 3` flops and `8 T^2` bytes per distinct length scale, and the paper's spectrum has `C0`
    /// distinct scales (1024 factors of 2.5 MB each at `T = 563`), while the circulant path costs one real
    /// FFT of length `m` per channel and sample. Length scales long compared to `T` need `m` of about
    /// `16 sigma`; beyond 16 times the minimal `m` the FFT costs more than the mat-vec, so Cholesky wins.
    #[default]
    Auto,
    /// Always a Cholesky factor of `K + jitter I` with the smallest jitter of [`CHOLESKY_JITTERS`] that
    /// succeeds.
    Cholesky,
    /// Circulant embedding with embedding lengths up to `max_embedding_len`, falling back to Cholesky
    /// for a length scale whose embeddings all have eigenvalues below `-negative_eigen_tolerance *
    /// lambda_max`.
    Circulant,
}

/// Settings of a [`GpSampler`]; [`SamplerOptions::default`] is what [`GpSampler::new`] uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplerOptions {
    /// The sampler for finite, positive length scales.
    pub method: SamplerMethod,
    /// A circulant embedding is accepted when its smallest eigenvalue is at least `-tolerance` times
    /// its largest; the (rounding-level) negative eigenvalues are then clipped to zero. Default `1e-12`.
    pub negative_eigen_tolerance: f64,
    /// Longest embedding tried before falling back to Cholesky. Default `2^22`.
    pub max_embedding_len: usize,
    /// [`SamplerMethod::Auto`] uses Cholesky up to this many steps. Default 64.
    pub auto_cholesky_max_steps: usize,
    /// [`SamplerMethod::Auto`] tries embeddings up to this factor times the minimal length (the next
    /// power of two of `2 (T - 1)`). Default 16.
    pub auto_max_embedding_factor: usize,
}

impl Default for SamplerOptions {
    fn default() -> Self {
        SamplerOptions {
            method: SamplerMethod::Auto,
            negative_eigen_tolerance: 1e-12,
            max_embedding_len: 1 << 22,
            auto_cholesky_max_steps: 64,
            auto_max_embedding_factor: 16,
        }
    }
}

/// How one channel is sampled for a given sequence length; see [`GpSampler::methods`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ChannelMethod {
    /// `sigma = 0`: i.i.d. `N(0, 1)` values.
    Independent,
    /// `sigma = infinity`: one `N(0, 1)` value repeated.
    Constant,
    /// Cholesky factor of `K + jitter I`.
    Cholesky {
        /// The diagonal jitter that made the factorization succeed (0 when none was needed).
        jitter: f64,
    },
    /// Circulant embedding.
    Circulant {
        /// The embedding length `m`.
        embedding_len: usize,
        /// The most negative eigenvalue over the largest (clipped to zero; 0 when none is negative).
        min_eigen_ratio: f64,
    },
}

/// The factor of one distinct length scale for one sequence length.
pub(crate) enum GroupFactor {
    Independent,
    Constant,
    Cholesky { lower: Array2<f64>, jitter: f64 },
    Circulant(CirculantFactor),
}

impl GroupFactor {
    /// Diagonal jitter the prior samples carry on top of the kernel.
    pub(crate) fn prior_jitter(&self) -> f64 {
        match self {
            GroupFactor::Cholesky { jitter, .. } => *jitter,
            _ => 0.0,
        }
    }

    fn method(&self) -> ChannelMethod {
        match self {
            GroupFactor::Independent => ChannelMethod::Independent,
            GroupFactor::Constant => ChannelMethod::Constant,
            GroupFactor::Cholesky { jitter, .. } => ChannelMethod::Cholesky { jitter: *jitter },
            GroupFactor::Circulant(f) => ChannelMethod::Circulant {
                embedding_len: f.embedding_len,
                min_eigen_ratio: f.min_eigen_ratio,
            },
        }
    }
}

/// All factors for one sequence length, one per distinct length scale.
pub(crate) struct Plan {
    pub n_steps: usize,
    pub groups: Vec<GroupFactor>,
}

struct SamplerInner {
    prior: GpPrior,
    options: SamplerOptions,
    /// Distinct length scales.
    scales: Vec<f64>,
    /// For every channel, the index of its length scale in `scales`.
    channel_group: Vec<usize>,
    /// For every distinct scale, its channels in order.
    group_channels: Vec<Vec<usize>>,
    /// For every channel, its position in its group's channel list.
    position_in_group: Vec<usize>,
    planner: Mutex<RealFftPlanner<f64>>,
    plans: Mutex<HashMap<usize, Arc<Plan>>>,
}

/// Exact sampler of latent sequences `(C0, T0)` from a [`GpPrior`] (paper section 3.1).
///
/// Factors (Cholesky factors or circulant eigenvalues) are computed once per distinct length scale and
/// sequence length and cached; channels with equal length scales share them. Cloning is cheap and
/// shares the cache. The cache grows with every new sequence length; [`GpSampler::clear_cache`] empties
/// it.
///
/// Randomness: the numbers of sample `i`, channel `c` of a batch come from their own ChaCha8 stream,
/// `ChaCha8Rng::seed_from_u64(seed)` with stream `i * C0 + c`, so a batch is the same for the same seed
/// whatever the number of threads, and its first samples do not depend on the batch size.
#[derive(Clone)]
pub struct GpSampler {
    inner: Arc<SamplerInner>,
}

impl std::fmt::Debug for GpSampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpSampler")
            .field("prior", &self.inner.prior)
            .field("options", &self.inner.options)
            .finish_non_exhaustive()
    }
}

/// The ChaCha8 stream of one `(sample, channel)` row; `domain` separates independent uses of the row
/// (prior draws, observation noise) by starting them 2^64 words apart.
pub(crate) fn row_rng(
    seed: u64,
    domain: u64,
    sample_idx: usize,
    channel: usize,
    n_channels: usize,
) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream((sample_idx as u64).wrapping_mul(n_channels as u64).wrapping_add(channel as u64));
    rng.set_word_pos(u128::from(domain) << 64);
    rng
}

/// Element types a batch can be written in.
pub(crate) trait OutElem: Copy + Send + Sync + Default + 'static {
    fn from_f64(x: f64) -> Self;
}
impl OutElem for f64 {
    fn from_f64(x: f64) -> Self {
        x
    }
}
impl OutElem for f32 {
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl GpSampler {
    /// A sampler with the default options ([`SamplerMethod::Auto`]).
    pub fn new(prior: GpPrior) -> Self {
        GpSampler::with_options(prior, SamplerOptions::default())
    }

    /// A sampler with the given method and default tolerances.
    pub fn with_method(prior: GpPrior, method: SamplerMethod) -> Self {
        GpSampler::with_options(prior, SamplerOptions { method, ..SamplerOptions::default() })
    }

    /// A sampler with explicit options.
    pub fn with_options(prior: GpPrior, options: SamplerOptions) -> Self {
        let (scales, channel_group) = prior.scale_groups();
        let mut group_channels = vec![Vec::new(); scales.len()];
        let mut position_in_group = vec![0; channel_group.len()];
        for (channel, &group) in channel_group.iter().enumerate() {
            position_in_group[channel] = group_channels[group].len();
            group_channels[group].push(channel);
        }
        GpSampler {
            inner: Arc::new(SamplerInner {
                prior,
                options,
                scales,
                channel_group,
                group_channels,
                position_in_group,
                planner: Mutex::new(RealFftPlanner::new()),
                plans: Mutex::new(HashMap::new()),
            }),
        }
    }

    /// The prior this sampler draws from.
    pub fn prior(&self) -> &GpPrior {
        &self.inner.prior
    }

    /// The options this sampler was built with.
    pub fn options(&self) -> SamplerOptions {
        self.inner.options
    }

    /// Number of latent channels `C0`.
    pub fn n_channels(&self) -> usize {
        self.inner.prior.n_channels()
    }

    /// Drops every cached factor.
    pub fn clear_cache(&self) {
        self.inner.plans.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// How each channel is sampled for sequences of `n_steps` steps (computing and caching the factors).
    pub fn methods(&self, n_steps: usize) -> Result<Vec<ChannelMethod>, GpError> {
        let plan = self.plan(n_steps)?;
        Ok(self.inner.channel_group.iter().map(|&g| plan.groups[g].method()).collect())
    }

    /// One latent sequence of shape `(C0, n_steps)`.
    ///
    /// Takes one `u64` from `rng` as the seed of [`GpSampler::sample_batch`] with a batch of one.
    pub fn sample<R: Rng + ?Sized>(&self, n_steps: usize, rng: &mut R) -> Result<Array2<f64>, GpError> {
        let seed = rng.next_u64();
        Ok(self.sample_batch(1, n_steps, seed)?.index_axis_move(Axis(0), 0))
    }

    /// `batch` independent latent sequences, shape `(batch, C0, n_steps)`, in parallel on rayon and
    /// deterministic per seed (see the type's documentation for the streams).
    pub fn sample_batch(&self, batch: usize, n_steps: usize, seed: u64) -> Result<Array3<f64>, GpError> {
        self.sample_batch_generic(batch, n_steps, seed)
    }

    /// As [`GpSampler::sample_batch`], rounded to `f32` (the same numbers; sampling is in `f64`).
    pub fn sample_f32_batch(&self, batch: usize, n_steps: usize, seed: u64) -> Result<Array3<f32>, GpError> {
        self.sample_batch_generic(batch, n_steps, seed)
    }

    fn sample_batch_generic<E: OutElem>(
        &self,
        batch: usize,
        n_steps: usize,
        seed: u64,
    ) -> Result<Array3<E>, GpError> {
        let plan = self.plan(n_steps)?;
        let mut out = Array3::<E>::default((batch, self.n_channels(), n_steps));
        let slice = out.as_slice_mut().unwrap_or_else(|| unreachable!("a fresh Array3 is contiguous"));
        self.fill_prior(&plan, batch, seed, slice);
        Ok(out)
    }

    /// Writes `batch` prior samples into `out`, laid out `(batch, C0, n_steps)` row-major.
    pub(crate) fn fill_prior<E: OutElem>(&self, plan: &Plan, batch: usize, seed: u64, out: &mut [E]) {
        let n_steps = plan.n_steps;
        let n_channels = self.n_channels();
        if n_steps == 0 || batch == 0 {
            return;
        }
        let inner = &*self.inner;
        // Cholesky groups: the normals of all rows of the group times L^T, one GEMM per length scale.
        let cholesky_rows: Vec<Option<Array2<f64>>> = plan
            .groups
            .par_iter()
            .enumerate()
            .map(|(group, factor)| match factor {
                GroupFactor::Cholesky { lower, .. } => {
                    let channels = &inner.group_channels[group];
                    let mut normals = Array2::<f64>::zeros((batch * channels.len(), n_steps));
                    normals.axis_iter_mut(Axis(0)).into_par_iter().enumerate().for_each(
                        |(row, mut values)| {
                            let sample_idx = row / channels.len();
                            let channel = channels[row % channels.len()];
                            let mut rng = row_rng(seed, 0, sample_idx, channel, n_channels);
                            values.iter_mut().for_each(|x| *x = rng.sample(StandardNormal));
                        },
                    );
                    Some(csgn_linalg::matmul(normals.view(), lower.t()))
                }
                _ => None,
            })
            .collect();
        out.par_chunks_mut(n_steps).enumerate().for_each_init(
            CirculantScratch::default,
            |scratch, (row, dst)| {
                let sample_idx = row / n_channels;
                let channel = row % n_channels;
                let group = inner.channel_group[channel];
                match &plan.groups[group] {
                    GroupFactor::Cholesky { .. } => {
                        let rows = cholesky_rows[group].as_ref().unwrap_or_else(|| unreachable!());
                        let r =
                            sample_idx * inner.group_channels[group].len() + inner.position_in_group[channel];
                        for (d, &x) in dst.iter_mut().zip(rows.row(r)) {
                            *d = E::from_f64(x);
                        }
                    }
                    GroupFactor::Independent => {
                        let mut rng = row_rng(seed, 0, sample_idx, channel, n_channels);
                        for d in dst.iter_mut() {
                            *d = E::from_f64(rng.sample(StandardNormal));
                        }
                    }
                    GroupFactor::Constant => {
                        let mut rng = row_rng(seed, 0, sample_idx, channel, n_channels);
                        dst.fill(E::from_f64(rng.sample(StandardNormal)));
                    }
                    GroupFactor::Circulant(factor) => {
                        let mut rng = row_rng(seed, 0, sample_idx, channel, n_channels);
                        let values = factor.sample_into(n_steps, scratch, || rng.sample(StandardNormal));
                        for (d, &x) in dst.iter_mut().zip(values) {
                            *d = E::from_f64(x);
                        }
                    }
                }
            },
        );
    }

    /// The factors for `n_steps`, computed (in parallel over length scales) on first use and cached.
    pub(crate) fn plan(&self, n_steps: usize) -> Result<Arc<Plan>, GpError> {
        if let Some(plan) = self.inner.plans.lock().unwrap_or_else(|e| e.into_inner()).get(&n_steps) {
            return Ok(Arc::clone(plan));
        }
        let groups = self
            .inner
            .scales
            .par_iter()
            .map(|&sigma| self.build_factor(sigma, n_steps))
            .collect::<Result<Vec<_>, _>>()?;
        let plan = Arc::new(Plan { n_steps, groups });
        let mut plans = self.inner.plans.lock().unwrap_or_else(|e| e.into_inner());
        Ok(Arc::clone(plans.entry(n_steps).or_insert(plan)))
    }

    pub(crate) fn channel_group(&self) -> &[usize] {
        &self.inner.channel_group
    }

    pub(crate) fn group_channels(&self) -> &[Vec<usize>] {
        &self.inner.group_channels
    }

    pub(crate) fn position_in_group(&self) -> &[usize] {
        &self.inner.position_in_group
    }

    pub(crate) fn group_scales(&self) -> &[f64] {
        &self.inner.scales
    }

    fn build_factor(&self, sigma: f64, n_steps: usize) -> Result<GroupFactor, GpError> {
        if n_steps == 0 || sigma == 0.0 {
            return Ok(GroupFactor::Independent);
        }
        if sigma.is_infinite() {
            return Ok(GroupFactor::Constant);
        }
        let options = &self.inner.options;
        let cholesky = || {
            let lags = lag_table(sigma, n_steps);
            cholesky_with_jitter(toeplitz(&lags, n_steps).view(), &CHOLESKY_JITTERS)
                .map(|(lower, jitter)| GroupFactor::Cholesky { lower, jitter })
                .ok_or(GpError::FactorizationFailed {
                    what: "prior kernel matrix",
                    sigma,
                    size: n_steps,
                    max_jitter: CHOLESKY_JITTERS[CHOLESKY_JITTERS.len() - 1],
                })
        };
        let circulant = |max_len: usize| {
            circulant_factor(sigma, n_steps, max_len, options.negative_eigen_tolerance, &self.inner.planner)
                .map(GroupFactor::Circulant)
        };
        match options.method {
            SamplerMethod::Cholesky => cholesky(),
            SamplerMethod::Circulant => circulant(options.max_embedding_len).map_or_else(cholesky, Ok),
            SamplerMethod::Auto => {
                if n_steps <= options.auto_cholesky_max_steps {
                    cholesky()
                } else {
                    let cap = minimal_embedding_len(n_steps)
                        .saturating_mul(options.auto_max_embedding_factor)
                        .min(options.max_embedding_len);
                    circulant(cap).map_or_else(cholesky, Ok)
                }
            }
        }
    }
}
