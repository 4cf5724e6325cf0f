//! Gaussian-process latent sequences for CSGN (paper sections 3.1 and 4, Table 3; conditioning by Matheron's rule as in Wilson et al.,
//! "Efficiently Sampling Functions from Gaussian Process Posteriors", ICML 2020).
//!
//! The generator's input is a latent sequence of `C0` channels and `T0` steps; channel `c` is an
//! independent zero-mean GP with the RBF kernel of eq. (2), `exp(-|t - t'|^2 / (2 sigma_c^2))`, on the
//! integer grid of latent steps. This crate provides
//!
//! - [`GpPrior`]: the validated prior, with every length-scale rule of Table 3 ([`LengthScaleRule`]):
//!   the paper's spectrum `sigma_c = (c / C0) * base_scale`, a single scale, and the singular cases
//!   `sigma = 0` (independent noise) and `sigma = infinity` (constant over time);
//! - [`GpSampler`]: exact, seeded, parallel sampling by a jittered Cholesky factor or by circulant
//!   embedding with a real FFT, chosen per length scale (see [`SamplerMethod::Auto`] for when each is
//!   used and why) with factors cached per length scale and sequence length;
//! - [`Conditional`]: the prior conditioned on values observed at arbitrary steps (prediction,
//!   completion), with exact samples by Matheron's rule and a slow dense reference sampler.
//!
//! The crate does no I/O. All linear algebra goes through `csgn-linalg`.
//!
//! # Which sampler, and why
//!
//! Both samplers are exact (up to a jitter of at most `1e-4`, usually none or `1e-12..1e-8`, for
//! Cholesky, and clipped eigenvalues of at most `1e-12 lambda_max` for the embedding); the channel's
//! method is reported by [`GpSampler::methods`]. [`SamplerMethod::Auto`] (the default) uses, per length
//! scale:
//!
//! - closed forms for `sigma = 0` and `sigma = infinity`;
//! - Cholesky for `T0 <= 64`: the factor is tiny and a cached mat-vec beats an FFT of length
//!   `m >= 2 (T0 - 1)`;
//! - circulant embedding for `T0 > 64` when an embedding of length at most 16 times the minimal power
//!   of two is positive semi-definite to `1e-12`; for the RBF kernel that holds once `m` is about
//!   `16 sigma`, so the paper's spectrum (sigma <= 100) uses it for every channel from `T0 = 65` on. A
//!   Cholesky factor per channel would cost `T0^3 / 3` flops and `8 T0^2` bytes for each of the `C0`
//!   distinct scales (2.6 GB of factors for 1024 channels at `T0 = 563`);
//! - Cholesky otherwise (a length scale so long that the embedding would be much longer than the
//!   sequence, e.g. sigma = 1000 at `T0 = 100`).
//!
//! [`SamplerMethod::Circulant`] tries embeddings up to `2^22` and falls back to Cholesky;
//! [`SamplerMethod::Cholesky`] always factors.
//!
//! # Randomness
//!
//! Row `(sample i, channel c)` of a batch draws from its own ChaCha8 stream (`seed_from_u64(seed)`,
//! stream `i * C0 + c`), so results depend on the seed only, not on the number of rayon threads, and a
//! batch's first samples do not depend on its size.
//!
//! ```
//! use csgn_gp::{GpPrior, GpSampler, Observations};
//! use ndarray::Array2;
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//!
//! // The paper's prior for 16 channels: sigma_c = c / 16 * 100.
//! let sampler = GpSampler::new(GpPrior::paper(16));
//! let mut rng = ChaCha8Rng::seed_from_u64(7);
//! let z = sampler.sample(100, &mut rng)?;
//! assert_eq!(z.dim(), (16, 100));
//!
//! // Same seed, same numbers.
//! let a = sampler.sample_batch(4, 100, 42)?;
//! assert_eq!(a, sampler.sample_batch(4, 100, 42)?);
//!
//! // Prediction: observe the first 10 steps, draw the remaining 90.
//! let observed = Observations::prefix(z.slice(ndarray::s![.., ..10]).to_owned())?;
//! let conditional = sampler.condition(100, &observed)?;
//! let completion = conditional.sample(&mut rng);
//! assert_eq!(completion.slice(ndarray::s![.., ..10]), z.slice(ndarray::s![.., ..10]));
//! assert_eq!(conditional.mean().dim(), (16, 100));
//! # let _ = Array2::<f64>::zeros((1, 1));
//! # Ok::<(), csgn_gp::GpError>(())
//! ```

mod conditional;
mod factor;
mod prior;
mod sampler;

pub use conditional::{Conditional, OBSERVATION_NOISE_LADDER, Observations};
pub use factor::CHOLESKY_JITTERS;
pub use prior::{GpPrior, LengthScaleRule, PAPER_BASE_SCALE};
pub use sampler::{ChannelMethod, GpSampler, SamplerMethod, SamplerOptions};

/// Errors of csgn-gp: invalid priors, invalid observations, and factorizations that fail even with
/// the largest jitter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// A prior with zero channels.
    #[error("GpPrior::new: a prior needs at least one channel, got 0")]
    NoChannels,
    /// A length scale or base scale that is not finite and positive.
    #[error("GpPrior::new: {field} must be finite and positive, got {value}")]
    InvalidLengthScale {
        /// The rule field at fault.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// The value matrix of observations has a column count different from the number of steps.
    #[error(
        "Observations::new: {n_steps_listed} time steps listed but the values have {n_value_columns} columns"
    )]
    ObservationShape {
        /// Number of time steps listed.
        n_steps_listed: usize,
        /// Number of value columns.
        n_value_columns: usize,
    },
    /// A time step observed twice.
    #[error("Observations::new: time step {step} is observed twice")]
    DuplicateStep {
        /// The repeated step.
        step: usize,
    },
    /// An observed value that is NaN or infinite.
    #[error("Observations::new: the value of channel {channel} at time step {step} is not finite ({value})")]
    NonFiniteObservation {
        /// Channel of the value.
        channel: usize,
        /// Time step of the value.
        step: usize,
        /// The value.
        value: f64,
    },
    /// An observed time step outside the sequence.
    #[error("GpSampler::condition: observed time step {step} is outside the sequence of {n_steps} steps")]
    ObservationOutOfRange {
        /// The step.
        step: usize,
        /// Length of the sequence.
        n_steps: usize,
    },
    /// Observations whose channel count differs from the prior's.
    #[error("GpSampler::condition: the observations have {got} channels, the prior has {expected}")]
    ChannelMismatch {
        /// Channels of the prior.
        expected: usize,
        /// Channels of the observations.
        got: usize,
    },
    /// A Cholesky factorization failed with every jitter of its ladder.
    #[error(
        "{what}: Cholesky of a {size}x{size} matrix (sigma = {sigma}) failed with every jitter up to {max_jitter}"
    )]
    FactorizationFailed {
        /// Which matrix.
        what: &'static str,
        /// Length scale of the kernel.
        sigma: f64,
        /// Size of the matrix.
        size: usize,
        /// The largest jitter tried.
        max_jitter: f64,
    },
}
