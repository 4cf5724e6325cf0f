//! How far to trust a protocol score: percentile bootstrap intervals over the generated sequences, and
//! the bias-corrected FID_inf of Chong and Forsyth.
//!
//! - [`bootstrap`]: resamples the `N` generated sequences with replacement `B` times, recomputes the
//!   protocol's FID and IS from the per-snippet features each time (the real statistics held fixed, the
//!   classifier not rerun), and takes the `(1 - level) / 2` and `(1 + level) / 2` percentiles of the `B`
//!   replicates (Efron and Tibshirani, "An Introduction to the Bootstrap", 1993, ch. 13). Every protocol
//!   of one replicate uses the same resample, so differences between protocols of one evaluation can be
//!   bootstrapped from the replicates too. The replicates of FID sit above the estimate by about its own
//!   small-sample bias (a resample repeats sequences and so holds fewer distinct ones); the interval
//!   measures how much the score moves with the sequences drawn, which is what two rows are compared on.
//! - [`fid_infinity`]: FID is biased upwards by a term that falls like `1 / n` in the group size `n`
//!   (Chong and Forsyth, "Effectively Unbiased FID and Inception Score and where to find them", CVPR
//!   2020); the protocol's FID is computed on random subsets of `n' <= n` members of every group, a line
//!   is fitted to FID against `1 / n'`, and its value at `1 / n' = 0` is FID_inf. The group size is the
//!   number of sequences `N` for short and ensemble and the number of snippets `M` for time.
//!
//! Every random choice comes from a ChaCha8 stream fixed by (seed, replicate or subset index), so the
//! results do not depend on the thread count.

use ndarray::{Array2, ArrayView2, ArrayView3, Axis};
use rand::seq::index::sample;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result};
use crate::protocol::Protocol;
use crate::stats::{FeatureStats, FrechetReference, inception_score};

/// Settings of [`bootstrap`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapConfig {
    /// Resamples `B` (200).
    pub resamples: usize,
    /// The coverage of the interval (0.95).
    pub level: f64,
    /// The seed of the resampling.
    pub seed: u64,
}

impl Default for BootstrapConfig {
    /// 200 resamples, 95 % intervals, seed 0.
    fn default() -> Self {
        BootstrapConfig { resamples: 200, level: 0.95, seed: 0 }
    }
}

/// A closed interval `[low, high]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The lower end.
    pub low: f64,
    /// The upper end.
    pub high: f64,
}

impl Interval {
    /// Whether the two intervals share a point.
    pub fn overlaps(&self, other: &Interval) -> bool {
        self.low <= other.high && other.low <= self.high
    }

    /// Whether `value` lies in the interval.
    pub fn contains(&self, value: f64) -> bool {
        self.low <= value && value <= self.high
    }

    /// The interval moved by `offset`.
    pub fn shifted(&self, offset: f64) -> Interval {
        Interval { low: self.low + offset, high: self.high + offset }
    }
}

/// The percentile interval of `values` at coverage `level`: the `(1 - level) / 2` and
/// `(1 + level) / 2` quantiles, linearly interpolated between order statistics (NumPy's default
/// `percentile`). Panics on an empty slice or a level outside `(0, 1)`.
pub fn percentile_interval(values: &[f64], level: f64) -> Interval {
    assert!(!values.is_empty(), "percentile_interval: no values");
    assert!(level > 0.0 && level < 1.0, "percentile_interval: level {level} is not in (0, 1)");
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        let position = q * (sorted.len() - 1) as f64;
        let (below, frac) = (position.floor() as usize, position - position.floor());
        let above = (below + 1).min(sorted.len() - 1);
        sorted[below] + frac * (sorted[above] - sorted[below])
    };
    Interval { low: quantile((1.0 - level) / 2.0), high: quantile((1.0 + level) / 2.0) }
}

/// The basic bootstrap interval at coverage `level` of the difference `a - b` of two scores of
/// independent sample sets, from their estimates and their replicates, replicate `i` of each drawn from
/// its own set: with `d = a - b` and `d*_i = a*_i - b*_i`, the interval is `[2 d - q_hi, 2 d - q_lo]`,
/// `q` the percentile interval of the `d*` (Davison and Hinkley, "Bootstrap Methods and their
/// Application", 1997, eq. 5.6).
///
/// Two rows differ when this interval excludes 0. That is the test the question asks; whether their
/// own intervals overlap is a stricter one (two 95 % intervals that just touch mean a difference
/// significant far beyond 5 %). The basic interval, rather than the percentile one, because the
/// replicates of FID sit above the estimate by a resampling bias (duplicated sequences) that is not
/// the same for two sets of different spread; the basic interval subtracts the replicates' shift from
/// the estimate instead of carrying it over.
///
/// Errors: no replicate, unequal replicate counts, a level outside `(0, 1)`, or a non-finite value.
pub fn difference_interval(
    estimate_a: f64,
    replicates_a: &[f64],
    estimate_b: f64,
    replicates_b: &[f64],
    level: f64,
) -> Result<Interval> {
    const OP: &str = "difference_interval";
    if replicates_a.is_empty() || replicates_a.len() != replicates_b.len() {
        return Err(MetricsError::invalid(
            OP,
            "replicates",
            format!(
                "need as many replicates of each, at least 1, got {} and {}",
                replicates_a.len(),
                replicates_b.len()
            ),
        ));
    }
    if !(level > 0.0 && level < 1.0) {
        return Err(MetricsError::invalid(OP, "level", format!("{level} is not in (0, 1)")));
    }
    let mut all =
        [estimate_a, estimate_b].into_iter().chain(replicates_a.iter().chain(replicates_b).copied());
    if all.any(|v| !v.is_finite()) {
        return Err(MetricsError::invalid(OP, "values", "an estimate or a replicate is not finite"));
    }
    let d = estimate_a - estimate_b;
    let replicates: Vec<f64> = replicates_a.iter().zip(replicates_b).map(|(a, b)| a - b).collect();
    let q = percentile_interval(&replicates, level);
    Ok(Interval { low: 2.0 * d - q.high, high: 2.0 * d - q.low })
}

/// The bootstrap of one protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProtocolBootstrap {
    /// The protocol.
    pub protocol: Protocol,
    /// The percentile interval of its FID.
    pub fid: Interval,
    /// The percentile interval of its IS.
    pub inception: Interval,
    /// The FID of every resample, in resample order.
    pub fid_replicates: Vec<f64>,
    /// The IS of every resample, in resample order.
    pub inception_replicates: Vec<f64>,
}

/// The bootstrap of every protocol of one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bootstrap {
    /// The settings.
    pub config: BootstrapConfig,
    /// One entry per protocol, in protocol order.
    pub protocols: Vec<ProtocolBootstrap>,
}

impl Bootstrap {
    /// The bootstrap of `protocol`, if it was computed.
    pub fn of(&self, protocol: Protocol) -> Option<&ProtocolBootstrap> {
        self.protocols.iter().find(|p| p.protocol == protocol)
    }
}

/// The features of the snippets `rows` of one snippet column `m` (or of one sequence's snippets), as
/// `f64` rows of a matrix.
fn gather<F: Copy + Into<f64>>(group: ArrayView2<'_, F>, rows: &[usize]) -> Array2<f64> {
    Array2::from_shape_fn((rows.len(), group.ncols()), |(i, d)| group[[rows[i], d]].into())
}

/// FID and IS of the snippets `rows` of one group.
fn group_scores<F: Copy + Into<f64>>(
    features: ArrayView2<'_, F>,
    probabilities: ArrayView2<'_, F>,
    rows: &[usize],
    reference: &FrechetReference,
    is_splits: usize,
) -> Result<(f64, f64)> {
    let stats = FeatureStats::from_features(gather(features, rows).view())?;
    let fid = reference.distance(&stats)?;
    let score = inception_score(gather(probabilities, rows).view(), is_splits)?;
    Ok((fid, score.mean))
}

fn check_inputs<F>(
    op: &'static str,
    features: &ArrayView3<'_, F>,
    probabilities: &ArrayView3<'_, F>,
    real: &FeatureStats,
) -> Result<()> {
    let (n, m, d) = features.dim();
    let (pn, pm, _) = probabilities.dim();
    if (pn, pm) != (n, m) {
        return Err(MetricsError::DimensionMismatch {
            op,
            what: "snippets of probabilities vs features",
            expected: n * m,
            got: pn * pm,
        });
    }
    if d != real.dim() {
        return Err(MetricsError::DimensionMismatch {
            op,
            what: "feature dimension vs real statistics",
            expected: real.dim(),
            got: d,
        });
    }
    if n < 2 {
        return Err(MetricsError::TooFewSamples { op, needed: 2, got: n });
    }
    if m == 0 {
        return Err(MetricsError::TooFewSamples { op, needed: 1, got: 0 });
    }
    Ok(())
}

/// The resample of replicate `replicate`: `n` indices drawn with replacement from `0..n`, from the
/// ChaCha8 stream `replicate` of `seed`.
fn resample(seed: u64, replicate: usize, n: usize) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(replicate as u64);
    (0..n).map(|_| rng.random_range(0..n)).collect()
}

/// Percentile bootstrap intervals of the FID and IS of `protocols` from per-snippet features
/// `(N, M, D)` and probabilities `(N, M, K)` (what [`crate::snippet_features`] returns), with the real
/// statistics `real` held fixed and IS over `is_splits` splits per group as in
/// [`crate::score_protocol`]. Replicate `b` resamples the `N` sequences with replacement; the time
/// protocol's per-sequence scores do not depend on the other sequences, so they are computed once and
/// resampled.
///
/// Errors: no resample, a level outside `(0, 1)`, fewer than 2 sequences, no snippet, mismatched
/// shapes, or non-finite values.
pub fn bootstrap<F: Copy + Into<f64> + Sync>(
    features: ArrayView3<'_, F>,
    probabilities: ArrayView3<'_, F>,
    real: &FeatureStats,
    protocols: &[Protocol],
    is_splits: usize,
    config: &BootstrapConfig,
) -> Result<Bootstrap> {
    const OP: &str = "bootstrap";
    check_inputs(OP, &features, &probabilities, real)?;
    if config.resamples == 0 {
        return Err(MetricsError::invalid(OP, "resamples", "must be at least 1"));
    }
    if !(config.level > 0.0 && config.level < 1.0) {
        return Err(MetricsError::invalid(OP, "level", format!("{} is not in (0, 1)", config.level)));
    }
    let (n, m, _) = features.dim();
    let reference = FrechetReference::new(real)?;
    let mut protocols = protocols.to_vec();
    protocols.sort();
    protocols.dedup();
    // The time protocol's group scores, one per sequence.
    let per_sequence: Vec<(f64, f64)> = if protocols.contains(&Protocol::Time) {
        let all: Vec<usize> = (0..m).collect();
        (0..n)
            .into_par_iter()
            .map(|i| {
                group_scores(
                    features.index_axis(Axis(0), i),
                    probabilities.index_axis(Axis(0), i),
                    &all,
                    &reference,
                    is_splits,
                )
            })
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    // replicates[b][p] = (FID, IS) of protocol p in resample b.
    let replicates: Vec<Vec<(f64, f64)>> = (0..config.resamples)
        .into_par_iter()
        .map(|b| {
            let rows = resample(config.seed, b, n);
            protocols
                .iter()
                .map(|&protocol| {
                    let column = |k: usize| {
                        group_scores(
                            features.index_axis(Axis(1), k),
                            probabilities.index_axis(Axis(1), k),
                            &rows,
                            &reference,
                            is_splits,
                        )
                    };
                    match protocol {
                        Protocol::Short => column(0),
                        Protocol::Ensemble => {
                            let scores = (0..m).map(column).collect::<Result<Vec<_>>>()?;
                            Ok(mean_pair(&scores))
                        }
                        Protocol::Time => {
                            Ok(mean_pair(&rows.iter().map(|&i| per_sequence[i]).collect::<Vec<_>>()))
                        }
                    }
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<_>>()?;
    let protocols = protocols
        .iter()
        .enumerate()
        .map(|(p, &protocol)| {
            let fid_replicates: Vec<f64> = replicates.iter().map(|r| r[p].0).collect();
            let inception_replicates: Vec<f64> = replicates.iter().map(|r| r[p].1).collect();
            ProtocolBootstrap {
                protocol,
                fid: percentile_interval(&fid_replicates, config.level),
                inception: percentile_interval(&inception_replicates, config.level),
                fid_replicates,
                inception_replicates,
            }
        })
        .collect();
    Ok(Bootstrap { config: *config, protocols })
}

fn mean_pair(values: &[(f64, f64)]) -> (f64, f64) {
    let n = values.len() as f64;
    (values.iter().map(|v| v.0).sum::<f64>() / n, values.iter().map(|v| v.1).sum::<f64>() / n)
}

/// Settings of [`fid_infinity`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FidInfinityConfig {
    /// Group sizes `n'` fitted, evenly spaced from the smallest to the full group (5).
    pub n_sizes: usize,
    /// The smallest group size as a fraction of the full one (0.5; at least 2 members).
    pub min_fraction: f64,
    /// Random subsets averaged at every size below the full one (3).
    pub draws: usize,
    /// The seed of the subsets.
    pub seed: u64,
}

impl Default for FidInfinityConfig {
    /// 5 sizes from half the group to the whole, 3 subsets per size, seed 0.
    fn default() -> Self {
        FidInfinityConfig { n_sizes: 5, min_fraction: 0.5, draws: 3, seed: 0 }
    }
}

/// One point of the fit of [`fid_infinity`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FidPoint {
    /// The group size `n'`.
    pub size: usize,
    /// The protocol's FID at that size (mean over the subsets drawn).
    pub fid: f64,
}

/// The bias-corrected FID of one protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FidInfinity {
    /// The protocol.
    pub protocol: Protocol,
    /// The fitted FID at `1 / n' = 0`.
    pub fid_inf: f64,
    /// The fitted slope of FID against `1 / n'`.
    pub slope: f64,
    /// The protocol's FID at the full group size (the usual estimate).
    pub fid: f64,
    /// The points of the fit, smallest size first.
    pub points: Vec<FidPoint>,
}

/// The group sizes of the fit: `n_sizes` evenly spaced sizes from `max(2, ceil(min_fraction n))` to
/// `n`, without repeats.
fn fit_sizes(n: usize, config: &FidInfinityConfig) -> Vec<usize> {
    let low = ((config.min_fraction * n as f64).ceil() as usize).clamp(2, n);
    let steps = config.n_sizes.max(2) - 1;
    let mut sizes: Vec<usize> =
        (0..=steps).map(|i| low + ((n - low) as f64 * i as f64 / steps as f64).round() as usize).collect();
    sizes.dedup();
    sizes
}

/// The bias-corrected FID_inf of `protocol` (Chong and Forsyth, CVPR 2020) from per-snippet features
/// `(N, M, D)` against `real`: the protocol's FID on random subsets of `n'` members of every group (the
/// sequences for short and ensemble, each sequence's snippets for time), for the sizes of
/// [`FidInfinityConfig`], fitted by least squares as `FID(n') = FID_inf + slope / n'`. The full group
/// is its own single subset.
///
/// Errors: fewer than two distinct group sizes (a group of 2), too few sequences, mismatched shapes, or
/// non-finite values.
pub fn fid_infinity<F: Copy + Into<f64> + Sync>(
    features: ArrayView3<'_, F>,
    real: &FeatureStats,
    protocol: Protocol,
    config: &FidInfinityConfig,
) -> Result<FidInfinity> {
    const OP: &str = "fid_infinity";
    check_inputs(OP, &features, &features, real)?;
    let (n, m, _) = features.dim();
    let group = if protocol == Protocol::Time { m } else { n };
    let sizes = fit_sizes(group, config);
    if sizes.len() < 2 {
        return Err(MetricsError::invalid(
            OP,
            "group size",
            format!("a group of {group} gives fewer than two subset sizes to extrapolate from"),
        ));
    }
    let reference = FrechetReference::new(real)?;
    let fid_of = |view: ArrayView2<'_, F>, rows: &[usize]| -> Result<f64> {
        reference.distance(&FeatureStats::from_features(gather(view, rows).view())?)
    };
    let points = sizes
        .iter()
        .enumerate()
        .map(|(size_idx, &size)| {
            let draws = if size == group { 1 } else { config.draws.max(1) };
            let total = (0..draws)
                .into_par_iter()
                .map(|draw| {
                    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
                    rng.set_stream((size_idx * 1000 + draw) as u64);
                    let mut subset = || {
                        let mut rows = sample(&mut rng, group, size).into_vec();
                        rows.sort_unstable();
                        rows
                    };
                    let fids = match protocol {
                        Protocol::Short => vec![fid_of(features.index_axis(Axis(1), 0), &subset())?],
                        Protocol::Ensemble => {
                            let rows = subset();
                            (0..m)
                                .map(|k| fid_of(features.index_axis(Axis(1), k), &rows))
                                .collect::<Result<_>>()?
                        }
                        Protocol::Time => (0..n)
                            .map(|i| fid_of(features.index_axis(Axis(0), i), &subset()))
                            .collect::<Result<Vec<_>>>()?,
                    };
                    Ok(fids.iter().sum::<f64>() / fids.len() as f64)
                })
                .collect::<Result<Vec<f64>>>()?
                .iter()
                .sum::<f64>();
            Ok(FidPoint { size, fid: total / draws as f64 })
        })
        .collect::<Result<Vec<_>>>()?;
    let (fid_inf, slope) = fit_line(&points);
    let fid = points.last().expect("two sizes").fid;
    Ok(FidInfinity { protocol, fid_inf, slope, fid, points })
}

/// The least-squares line `fid = a + b / size` through the points: `(a, b)`.
fn fit_line(points: &[FidPoint]) -> (f64, f64) {
    let n = points.len() as f64;
    let xs: Vec<f64> = points.iter().map(|p| 1.0 / p.size as f64).collect();
    let mean_x = xs.iter().sum::<f64>() / n;
    let mean_y = points.iter().map(|p| p.fid).sum::<f64>() / n;
    let sxy: f64 = xs.iter().zip(points).map(|(x, p)| (x - mean_x) * (p.fid - mean_y)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mean_x).powi(2)).sum();
    let slope = sxy / sxx;
    (mean_y - slope * mean_x, slope)
}

#[cfg(test)]
mod tests {
    use ndarray::{Array2, Array3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;
    use crate::protocol::score_protocol;
    use crate::stats::frechet_distance;

    /// Features `(n, m, d)` standard normal plus `shift`, and softmax probabilities over `k` classes of
    /// the first `k` features.
    fn snippets(n: usize, m: usize, d: usize, k: usize, shift: f64, seed: u64) -> (Array3<f64>, Array3<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let features = Array3::from_shape_fn((n, m, d), |_| {
            let z: f64 = StandardNormal.sample(&mut rng);
            z + shift
        });
        let mut probabilities = Array3::zeros((n, m, k));
        for i in 0..n {
            for j in 0..m {
                let exps: Vec<f64> = (0..k).map(|c| (2.0 * features[[i, j, c]]).exp()).collect();
                let total: f64 = exps.iter().sum();
                for c in 0..k {
                    probabilities[[i, j, c]] = exps[c] / total;
                }
            }
        }
        (features, probabilities)
    }

    fn real(d: usize, n: usize, seed: u64) -> FeatureStats {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = Array2::from_shape_fn((n, d), |_| {
            let z: f64 = StandardNormal.sample(&mut rng);
            z
        });
        FeatureStats::from_features(x.view()).unwrap()
    }

    #[test]
    fn the_prepared_reference_gives_the_frechet_distance() {
        let r = real(6, 200, 1);
        let (f, _) = snippets(40, 1, 6, 3, 0.7, 2);
        let other = FeatureStats::from_features(f.index_axis(Axis(1), 0)).unwrap();
        let reference = FrechetReference::new(&r).unwrap();
        let (a, b) = (reference.distance(&other).unwrap(), frechet_distance(&other, &r).unwrap());
        assert!((a - b).abs() < 1e-9 * b.max(1.0), "{a} vs {b}");
        assert!(reference.distance(&r).unwrap() < 1e-9);
    }

    #[test]
    fn percentile_intervals_interpolate_like_numpy() {
        let values: Vec<f64> = (0..=100).map(f64::from).collect();
        // np.percentile(range(101), [2.5, 97.5]) = [2.5, 97.5].
        let i = percentile_interval(&values, 0.95);
        assert!((i.low - 2.5).abs() < 1e-12 && (i.high - 97.5).abs() < 1e-12, "{i:?}");
        // Order does not matter; np.percentile([3, 1, 2, 4], [5, 95]) = [1.15, 3.85].
        let i = percentile_interval(&[3.0, 1.0, 2.0, 4.0], 0.9);
        assert!((i.low - 1.15).abs() < 1e-12 && (i.high - 3.85).abs() < 1e-12, "{i:?}");
        assert!(
            i.overlaps(&Interval { low: 3.8, high: 9.0 }) && !i.overlaps(&Interval { low: 4.0, high: 9.0 })
        );
    }

    #[test]
    fn bootstrap_intervals_cover_the_estimate_and_separate_shifted_sets() {
        let r = real(4, 400, 3);
        let (f, p) = snippets(48, 4, 4, 3, 0.0, 4);
        let config = BootstrapConfig { resamples: 100, level: 0.95, seed: 9 };
        let b = bootstrap(f.view(), p.view(), &r, &Protocol::ALL, 1, &config).unwrap();
        assert_eq!(b.protocols.len(), 3);
        for pb in &b.protocols {
            let estimate = score_protocol(pb.protocol, f.view(), p.view(), &r, 1).unwrap();
            assert_eq!(pb.fid_replicates.len(), 100);
            assert!(pb.fid.low < pb.fid.high && pb.inception.low < pb.inception.high, "{pb:?}");
            // FID's replicates sit at or above the estimate (duplicates shrink the effective sample),
            // but not far: the estimate is within the interval or just below it.
            assert!(estimate.fid <= pb.fid.high, "{:?}: {} vs {:?}", pb.protocol, estimate.fid, pb.fid);
            assert!(estimate.fid >= pb.fid.low - (pb.fid.high - pb.fid.low), "{:?}", pb.protocol);
            assert!(pb.inception.contains(estimate.inception), "{:?}: {}", pb.protocol, estimate.inception);
        }
        // The same seed gives the same replicates; another seed other ones.
        let again = bootstrap(f.view(), p.view(), &r, &Protocol::ALL, 1, &config).unwrap();
        assert_eq!(again, b);
        let other =
            bootstrap(f.view(), p.view(), &r, &Protocol::ALL, 1, &BootstrapConfig { seed: 10, ..config })
                .unwrap();
        assert_ne!(other.protocols[0].fid_replicates, b.protocols[0].fid_replicates);
        // A set shifted by 1.5 in every dimension lies far away, with an interval that does not overlap.
        let (g, q) = snippets(48, 4, 4, 3, 1.5, 5);
        let far = bootstrap(g.view(), q.view(), &r, &[Protocol::Ensemble], 1, &config).unwrap();
        let near = b.of(Protocol::Ensemble).unwrap();
        let far = far.of(Protocol::Ensemble).unwrap();
        assert!(far.fid.low > near.fid.high, "{:?} vs {:?}", far.fid, near.fid);
        assert!(b.of(Protocol::Short).is_some());
    }

    #[test]
    fn time_replicates_are_means_of_resampled_sequence_scores() {
        // With one resample the time replicate is the mean of the per-sequence FIDs it drew.
        let r = real(3, 300, 6);
        let (f, p) = snippets(10, 5, 3, 2, 0.3, 7);
        let config = BootstrapConfig { resamples: 1, level: 0.5, seed: 11 };
        let b = bootstrap(f.view(), p.view(), &r, &[Protocol::Time], 1, &config).unwrap();
        let rows = resample(11, 0, 10);
        let expected: f64 = rows
            .iter()
            .map(|&i| {
                let stats = FeatureStats::from_features(f.index_axis(Axis(0), i)).unwrap();
                frechet_distance(&stats, &r).unwrap()
            })
            .sum::<f64>()
            / 10.0;
        let got = b.protocols[0].fid_replicates[0];
        assert!((got - expected).abs() < 1e-9 * expected, "{got} vs {expected}");
    }

    #[test]
    fn difference_intervals_reflect_the_replicates_about_the_estimate() {
        // d = 1 - 3 = -2; the replicates' differences are 0..=100 shifted: -1.0, -0.99, ..., 0.0, so
        // that their percentile interval is [-0.975, -0.025] and the basic one [-3.975, -3.025].
        let a: Vec<f64> = (0..=100).map(|i| 2.0 + i as f64 / 100.0).collect();
        let b: Vec<f64> = vec![3.0; 101];
        let i = difference_interval(1.0, &a, 3.0, &b, 0.95).unwrap();
        assert!((i.low + 3.975).abs() < 1e-12 && (i.high + 3.025).abs() < 1e-12, "{i:?}");
        // Replicates centred on the estimate give the percentile interval itself.
        let c: Vec<f64> = (0..=100).map(|i| -0.5 + i as f64 / 100.0).collect();
        let zero = vec![0.0; 101];
        let j = difference_interval(0.0, &c, 0.0, &zero, 0.9).unwrap();
        let p = percentile_interval(&c, 0.9);
        assert!((j.low - p.low).abs() < 1e-12 && (j.high - p.high).abs() < 1e-12, "{j:?} {p:?}");
        // A common shift of both sets' replicates cancels.
        let shifted: Vec<f64> = c.iter().map(|v| v + 7.0).collect();
        let sevens = vec![7.0; 101];
        let k = difference_interval(0.0, &shifted, 0.0, &sevens, 0.9).unwrap();
        assert!((k.low - j.low).abs() < 1e-12 && (k.high - j.high).abs() < 1e-12, "{k:?} {j:?}");
    }

    #[test]
    fn difference_intervals_refuse_bad_input() {
        let one = [1.0];
        assert!(difference_interval(0.0, &[], 0.0, &[], 0.95).is_err());
        assert!(difference_interval(0.0, &one, 0.0, &[1.0, 2.0], 0.95).is_err());
        assert!(difference_interval(0.0, &one, 0.0, &one, 1.0).is_err());
        assert!(difference_interval(f64::NAN, &one, 0.0, &one, 0.95).is_err());
        let error = difference_interval(0.0, &[f64::INFINITY], 0.0, &one, 0.95).unwrap_err().to_string();
        assert!(error.contains("difference_interval") && error.contains("not finite"), "{error}");
    }

    #[test]
    fn bootstrap_refuses_bad_settings() {
        let r = real(3, 50, 1);
        let (f, p) = snippets(5, 2, 3, 2, 0.0, 2);
        let zero = BootstrapConfig { resamples: 0, ..BootstrapConfig::default() };
        assert!(bootstrap(f.view(), p.view(), &r, &Protocol::ALL, 1, &zero).is_err());
        let level = BootstrapConfig { level: 1.0, ..BootstrapConfig::default() };
        assert!(bootstrap(f.view(), p.view(), &r, &Protocol::ALL, 1, &level).is_err());
        let wide = real(4, 50, 1);
        assert!(
            bootstrap(f.view(), p.view(), &wide, &Protocol::ALL, 1, &BootstrapConfig::default()).is_err()
        );
    }

    #[test]
    fn fid_infinity_removes_the_small_sample_bias() {
        // Generated features from the real distribution itself: the true FID is 0, while the FID of a
        // group of n is about d^2 / (2 n)-ish above it. FID_inf is much closer to 0 than FID.
        let d = 8;
        let r = real(d, 20_000, 12);
        let (f, p) = snippets(80, 2, d, 2, 0.0, 13);
        let config = FidInfinityConfig { n_sizes: 5, min_fraction: 0.25, draws: 4, seed: 3 };
        let inf = fid_infinity(f.view(), &r, Protocol::Ensemble, &config).unwrap();
        assert_eq!(inf.points.len(), 5);
        assert_eq!(inf.points[0].size, 20);
        assert_eq!(inf.points.last().unwrap().size, 80);
        // The full group's point is the protocol's usual FID.
        let estimate = score_protocol(Protocol::Ensemble, f.view(), p.view(), &r, 1).unwrap();
        assert!((inf.fid - estimate.fid).abs() < 1e-9 * estimate.fid, "{} vs {}", inf.fid, estimate.fid);
        assert!(inf.slope > 0.0, "FID falls with the group size: {inf:?}");
        assert!(inf.fid_inf.abs() < 0.5 * inf.fid, "{inf:?}");
        // Time groups are a sequence's snippets: with M = 2 there is nothing to extrapolate from.
        assert!(fid_infinity(f.view(), &r, Protocol::Time, &config).is_err());
    }

    #[test]
    fn fit_sizes_are_evenly_spaced_and_distinct() {
        let config = FidInfinityConfig::default();
        assert_eq!(fit_sizes(64, &config), vec![32, 40, 48, 56, 64]);
        assert_eq!(fit_sizes(4, &config), vec![2, 3, 4]);
        assert_eq!(fit_sizes(2, &config), vec![2]);
        let (a, b) = fit_line(&[FidPoint { size: 10, fid: 3.0 }, FidPoint { size: 20, fid: 2.0 }]);
        // fid = 1 + 20 / n.
        assert!((a - 1.0).abs() < 1e-12 && (b - 20.0).abs() < 1e-12);
    }
}
