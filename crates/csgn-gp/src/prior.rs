//! The GP prior of the latent sequence: one independent zero-mean, unit-variance GP per channel with the
//! RBF kernel of eq. (2), paper section 3.1.

use ndarray::Array2;

use crate::GpError;

/// How the length scale `sigma_c` of each latent channel is chosen (paper section 3.1 and Table 3).
///
/// Every row of Table 3 is one of these: *Singular 0* is [`LengthScaleRule::Independent`],
/// *Singular infinity* is [`LengthScaleRule::Constant`], *Single s* is `Single(s)` and *Spectrum 0~b* is
/// `Spectrum { base_scale: b }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LengthScaleRule {
    /// The paper's spectrum `sigma_c = (c / C0) * base_scale` for `c = 1..=C0` (section 3.1).
    Spectrum {
        /// The base scale `bar sigma` (100 in the paper's experiments).
        base_scale: f64,
    },
    /// One length scale for every channel.
    Single(f64),
    /// `sigma = 0`: the kernel is the identity and every latent value is independent `N(0, 1)` noise.
    Independent,
    /// `sigma = infinity`: the kernel is all ones and each channel is one `N(0, 1)` value repeated over
    /// time.
    Constant,
}

/// A validated GP prior over latent sequences of `C0` channels (paper section 3.1).
///
/// Channel `c` (0-based here, `c + 1` in the paper's 1-based notation) is a zero-mean GP with kernel
/// `kappa(t, t') = exp(-|t - t'|^2 / (2 sigma_c^2))` on the integer grid of latent steps, independent of
/// the other channels. The length scales are finite and positive except for the two singular rules,
/// which store `0.0` and `f64::INFINITY`.
#[derive(Debug, Clone, PartialEq)]
pub struct GpPrior {
    rule: LengthScaleRule,
    length_scales: Vec<f64>,
}

/// The paper's base scale `bar sigma` (section 6, "Implementation detail").
pub const PAPER_BASE_SCALE: f64 = 100.0;

impl GpPrior {
    /// Validates the rule and computes the length scale of every channel.
    ///
    /// Fails for `n_channels == 0` and for a scale or base scale that is not finite and positive.
    pub fn new(n_channels: usize, rule: LengthScaleRule) -> Result<GpPrior, GpError> {
        if n_channels == 0 {
            return Err(GpError::NoChannels);
        }
        let check = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(value)
            } else {
                Err(GpError::InvalidLengthScale { field, value })
            }
        };
        let length_scales = match rule {
            LengthScaleRule::Spectrum { base_scale } => {
                let base = check("Spectrum.base_scale", base_scale)?;
                (1..=n_channels).map(|c| c as f64 / n_channels as f64 * base).collect()
            }
            LengthScaleRule::Single(sigma) => vec![check("Single", sigma)?; n_channels],
            LengthScaleRule::Independent => vec![0.0; n_channels],
            LengthScaleRule::Constant => vec![f64::INFINITY; n_channels],
        };
        Ok(GpPrior { rule, length_scales })
    }

    /// The paper's prior: the spectrum with base scale 100, `sigma_c = (c / C0) * 100`, `c = 1..=C0`.
    ///
    /// Panics if `n_channels` is 0 (a programming error: the architecture fixes `C0`).
    pub fn paper(n_channels: usize) -> GpPrior {
        GpPrior::new(n_channels, LengthScaleRule::Spectrum { base_scale: PAPER_BASE_SCALE })
            .unwrap_or_else(|e| panic!("GpPrior::paper({n_channels}): {e}"))
    }

    /// The rule this prior was built from.
    pub fn rule(&self) -> LengthScaleRule {
        self.rule
    }

    /// Number of latent channels `C0`.
    pub fn n_channels(&self) -> usize {
        self.length_scales.len()
    }

    /// The length scale `sigma_c` of every channel, in channel order.
    pub fn length_scales(&self) -> &[f64] {
        &self.length_scales
    }

    /// The RBF kernel of eq. (2), `exp(-|t - t'|^2 / (2 sigma^2))`, with its limits: for `sigma = 0` it is
    /// 1 where `t == t'` and 0 elsewhere, for `sigma = infinity` it is 1 everywhere.
    pub fn kernel(sigma: f64, t: f64, t2: f64) -> f64 {
        kernel_at_lag(sigma, t - t2)
    }

    /// The `n_steps x n_steps` prior covariance `K_{tt'} = kappa(t, t')` of channel `channel` on the grid
    /// `t = 0..n_steps`.
    ///
    /// Panics if `channel >= C0`.
    pub fn covariance(&self, channel: usize, n_steps: usize) -> Array2<f64> {
        let sigma = self.channel_scale(channel, "GpPrior::covariance");
        let lags = lag_table(sigma, n_steps);
        Array2::from_shape_fn((n_steps, n_steps), |(i, j)| lags[i.abs_diff(j)])
    }

    pub(crate) fn channel_scale(&self, channel: usize, op: &str) -> f64 {
        match self.length_scales.get(channel) {
            Some(&sigma) => sigma,
            None => {
                panic!("{op}: channel {channel} out of range for a prior with {} channels", self.n_channels())
            }
        }
    }

    /// Distinct length scales in order of first appearance, and for every channel the index of its scale.
    pub(crate) fn scale_groups(&self) -> (Vec<f64>, Vec<usize>) {
        let mut distinct: Vec<f64> = Vec::new();
        let mut index_of = std::collections::HashMap::new();
        let channel_group = self
            .length_scales
            .iter()
            .map(|&sigma| {
                *index_of.entry(sigma.to_bits()).or_insert_with(|| {
                    distinct.push(sigma);
                    distinct.len() - 1
                })
            })
            .collect();
        (distinct, channel_group)
    }
}

/// `kappa` of eq. (2) as a function of the lag `d = t - t'`, with the `sigma = 0` and `sigma = infinity`
/// limits.
pub(crate) fn kernel_at_lag(sigma: f64, d: f64) -> f64 {
    if sigma == 0.0 {
        if d == 0.0 { 1.0 } else { 0.0 }
    } else if sigma.is_infinite() {
        1.0
    } else {
        (-(d * d) / (2.0 * sigma * sigma)).exp()
    }
}

/// `kappa` at the integer lags `0..n_lags`: on the integer grid every kernel entry is one of these.
pub(crate) fn lag_table(sigma: f64, n_lags: usize) -> Vec<f64> {
    (0..n_lags).map(|lag| kernel_at_lag(sigma, lag as f64)).collect()
}
