//! The three evaluation protocols of the paper (section 6.1, equations (6) to (8)) on `N` generated
//! sequences cut into `M` snippets.
//!
//! With `F^{nm}` the `m`-th snippet of sequence `n`:
//! - short (eq. (8)): `FID^s = FID({F^{n1}}_{n=1..N})`, the first snippets of all sequences;
//! - mean ensemble (eq. (6)): `FID^e = (1/M) sum_m FID({F^{nm}}_{n=1..N})`;
//! - mean time (eq. (7)): `FID^t = (1/N) sum_n FID({F^{nm}}_{m=1..M})`;
//!
//! and likewise for IS. Every FID compares a group's feature statistics with the real-data statistics.

use ndarray::{Array4, ArrayView2, ArrayView3, ArrayView4, Axis, s};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, Result};
use crate::stats::{FeatureStats, frechet_distance, inception_score};

/// One of the paper's three protocols.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// Short FID/IS, eq. (8): the first snippet of every sequence.
    Short,
    /// Mean ensemble FID/IS, eq. (6): mean over the snippet index `m` of the score across sequences.
    Ensemble,
    /// Mean time FID/IS, eq. (7): mean over sequences `n` of the score across that sequence's snippets.
    Time,
}

impl Protocol {
    /// All three, in the paper's column order.
    pub const ALL: [Protocol; 3] = [Protocol::Short, Protocol::Ensemble, Protocol::Time];

    /// The name used on the command line and in JSON: `short`, `ensemble`, `time`.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Short => "short",
            Protocol::Ensemble => "ensemble",
            Protocol::Time => "time",
        }
    }

    /// The column title of the paper's tables: `Short`, `Ensemble`, `Time`.
    pub fn title(self) -> &'static str {
        match self {
            Protocol::Short => "Short",
            Protocol::Ensemble => "Ensemble",
            Protocol::Time => "Time",
        }
    }

    /// Parses a comma-separated list such as `short,ensemble,time` (names as in [`Protocol::name`],
    /// case-insensitive; `all` means all three). Duplicates are dropped, order follows [`Protocol::ALL`].
    pub fn parse_list(list: &str) -> Result<Vec<Protocol>> {
        let mut chosen = Vec::new();
        for item in list.split(',').map(str::trim).filter(|item| !item.is_empty()) {
            match item.to_ascii_lowercase().as_str() {
                "short" => chosen.push(Protocol::Short),
                "ensemble" | "mean-ensemble" => chosen.push(Protocol::Ensemble),
                "time" | "mean-time" => chosen.push(Protocol::Time),
                "all" => chosen.extend(Protocol::ALL),
                other => {
                    return Err(MetricsError::invalid(
                        "Protocol::parse_list",
                        "protocol",
                        format!("unknown protocol {other:?} (expected short, ensemble, time or all)"),
                    ));
                }
            }
        }
        if chosen.is_empty() {
            return Err(MetricsError::invalid("Protocol::parse_list", "protocol", "the list is empty"));
        }
        chosen.sort();
        chosen.dedup();
        Ok(chosen)
    }
}

/// How long sequences are cut into snippets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SnippetConfig {
    /// Frames per snippet (the classifier's input length; 32 in the paper).
    pub snippet_len: usize,
    /// Frames between the starts of consecutive snippets (`snippet_len` = back to back).
    pub stride: usize,
}

impl Default for SnippetConfig {
    /// 32-frame snippets, back to back (paper section 6.1).
    fn default() -> Self {
        SnippetConfig { snippet_len: 32, stride: 32 }
    }
}

impl SnippetConfig {
    /// The start frames `0, stride, 2 stride, ...` of every snippet that fits into `n_frames`.
    ///
    /// Errors: zero length or stride, or a sequence shorter than one snippet.
    pub fn starts(&self, n_frames: usize) -> Result<Vec<usize>> {
        const OP: &str = "SnippetConfig::starts";
        if self.snippet_len == 0 || self.stride == 0 {
            return Err(MetricsError::invalid(OP, "snippet length and stride", "must be at least 1"));
        }
        if n_frames < self.snippet_len {
            return Err(MetricsError::invalid(
                OP,
                "sequence length",
                format!("{n_frames} frames are shorter than one snippet of {}", self.snippet_len),
            ));
        }
        Ok((0..=n_frames - self.snippet_len).step_by(self.stride).collect())
    }

    /// The number of snippets `M` per sequence of `n_frames` frames.
    pub fn count(&self, n_frames: usize) -> Result<usize> {
        Ok(self.starts(n_frames)?.len())
    }
}

/// Back-to-back snippets `(S, C, L, V)` of `snippet_len` frames cut from every clip `(C, T_i, V)` of
/// any length, in clip order, at [`SnippetConfig::starts`] with stride `snippet_len` (a clip shorter
/// than one snippet gives none): the real snippets of `csgn eval`.
pub fn back_to_back_snippets(clips: &[ArrayView3<'_, f32>], snippet_len: usize) -> Result<Array4<f32>> {
    const OP: &str = "back_to_back_snippets";
    let config = SnippetConfig { snippet_len, stride: snippet_len };
    let mut views = Vec::new();
    for clip in clips {
        let n_frames = clip.shape()[1];
        if n_frames < snippet_len.max(1) {
            continue;
        }
        for start in config.starts(n_frames)? {
            views.push(clip.slice(s![.., start..start + snippet_len, ..]));
        }
    }
    if views.is_empty() {
        return Err(MetricsError::invalid(
            OP,
            "clips",
            format!("no clip holds a whole {snippet_len}-frame snippet"),
        ));
    }
    ndarray::stack(Axis(0), &views).map_err(|e| MetricsError::invalid(OP, "clip shape", e.to_string()))
}

/// Cuts sequences `(N, C, T, V)` into snippets `(N * M, C, snippet_len, V)`, sequence-major (snippet
/// `m` of sequence `n` is row `n * M + m`). Only the first `max_snippets` of each sequence are kept
/// when it is `Some`.
pub fn cut_snippets(
    sequences: ArrayView4<'_, f32>,
    config: &SnippetConfig,
    max_snippets: Option<usize>,
) -> Result<Array4<f32>> {
    let (n_sequences, n_channels, n_frames, n_joints) = sequences.dim();
    let mut starts = config.starts(n_frames)?;
    if let Some(limit) = max_snippets {
        starts.truncate(limit);
    }
    let n_snippets = starts.len();
    let mut out = Array4::<f32>::zeros((n_sequences * n_snippets, n_channels, config.snippet_len, n_joints));
    out.axis_chunks_iter_mut(Axis(0), n_snippets.max(1))
        .into_par_iter()
        .zip(sequences.axis_iter(Axis(0)))
        .for_each(|(mut block, sequence)| {
            for (snippet_idx, &start) in starts.iter().enumerate() {
                block.index_axis_mut(Axis(0), snippet_idx).assign(&sequence.slice(s![
                    ..,
                    start..start + config.snippet_len,
                    ..
                ]));
            }
        });
    Ok(out)
}

/// The FID and IS of one protocol: the mean over its groups (one group for short), and the spread.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProtocolScores {
    /// The protocol.
    pub protocol: Protocol,
    /// The FID (mean over groups), lower is better.
    pub fid: f64,
    /// The population standard deviation of the FID over groups (0 for short).
    pub fid_std: f64,
    /// The inception score (mean over groups), higher is better.
    pub inception: f64,
    /// The population standard deviation of the IS over groups; for short, the std over IS splits.
    pub inception_std: f64,
    /// How many groups were averaged (1 for short, `M` for ensemble, `N` for time).
    pub n_groups: usize,
    /// How many snippets each group holds (`N` for short and ensemble, `M` for time).
    pub group_size: usize,
}

/// Scores one protocol from per-snippet features `(N, M, D)` and class probabilities `(N, M, K)`
/// (`M >= 1`; short only reads `m = 0`) against the real-data statistics `real`.
///
/// Values may be `f32` (what [`crate::evaluate`] stores, to halve the memory of `N = M = 1000`) or
/// `f64`; every group is converted to `f64` before its statistics are taken.
///
/// IS uses `is_splits` splits per group (1 = the whole group, the paper's choice is not stated).
/// Errors: groups of fewer than 2 snippets (a covariance needs 2), mismatched shapes, non-finite values.
pub fn score_protocol<F: Copy + Into<f64> + Sync>(
    protocol: Protocol,
    features: ArrayView3<'_, F>,
    probabilities: ArrayView3<'_, F>,
    real: &FeatureStats,
    is_splits: usize,
) -> Result<ProtocolScores> {
    const OP: &str = "score_protocol";
    let (n_sequences, n_snippets, dim) = features.dim();
    let (p_sequences, p_snippets, _) = probabilities.dim();
    if (p_sequences, p_snippets) != (n_sequences, n_snippets) {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "snippets of probabilities vs features",
            expected: n_sequences * n_snippets,
            got: p_sequences * p_snippets,
        });
    }
    if dim != real.dim() {
        return Err(MetricsError::DimensionMismatch {
            op: OP,
            what: "feature dimension vs real statistics",
            expected: real.dim(),
            got: dim,
        });
    }
    if n_snippets == 0 {
        return Err(MetricsError::TooFewSamples { op: OP, needed: 1, got: 0 });
    }
    let group = |features: ArrayView2<'_, F>, probabilities: ArrayView2<'_, F>| -> Result<(f64, f64, f64)> {
        let stats = FeatureStats::from_features(features.mapv(Into::into).view())?;
        let fid = frechet_distance(&stats, real)?;
        let score = inception_score(probabilities.mapv(Into::into).view(), is_splits)?;
        Ok((fid, score.mean, score.std))
    };
    let (groups, group_size): (Vec<(f64, f64, f64)>, usize) = match protocol {
        Protocol::Short => {
            (vec![group(features.index_axis(Axis(1), 0), probabilities.index_axis(Axis(1), 0))?], n_sequences)
        }
        Protocol::Ensemble => (
            (0..n_snippets)
                .into_par_iter()
                .map(|m| group(features.index_axis(Axis(1), m), probabilities.index_axis(Axis(1), m)))
                .collect::<Result<_>>()?,
            n_sequences,
        ),
        Protocol::Time => (
            (0..n_sequences)
                .into_par_iter()
                .map(|n| group(features.index_axis(Axis(0), n), probabilities.index_axis(Axis(0), n)))
                .collect::<Result<_>>()?,
            n_snippets,
        ),
    };
    let n_groups = groups.len();
    let mean = |values: &mut dyn Iterator<Item = f64>| values.sum::<f64>() / n_groups as f64;
    let fid = mean(&mut groups.iter().map(|g| g.0));
    let inception = mean(&mut groups.iter().map(|g| g.1));
    let fid_std = mean(&mut groups.iter().map(|g| (g.0 - fid).powi(2))).sqrt();
    let inception_std = if protocol == Protocol::Short {
        groups[0].2
    } else {
        mean(&mut groups.iter().map(|g| (g.1 - inception).powi(2))).sqrt()
    };
    Ok(ProtocolScores { protocol, fid, fid_std, inception, inception_std, n_groups, group_size })
}

#[cfg(test)]
mod back_to_back_tests {
    use super::*;
    use ndarray::Array3;

    #[test]
    fn back_to_back_snippets_cut_whole_snippets_in_clip_order() {
        // Clip 0 has 7 frames (two snippets of 3, frame 6 left out), clip 1 has 2 (none), clip 2 has 3.
        let clip = |t: usize, offset: f32| {
            Array3::from_shape_fn((2, t, 4), |(c, f, v)| offset + (100 * c + 10 * f + v) as f32)
        };
        let clips = [clip(7, 0.0), clip(2, 1000.0), clip(3, 2000.0)];
        let views: Vec<_> = clips.iter().map(|c| c.view()).collect();
        let snippets = back_to_back_snippets(&views, 3).unwrap();
        assert_eq!(snippets.shape(), &[3, 2, 3, 4]);
        assert_eq!(snippets[[0, 1, 2, 3]], 123.0);
        assert_eq!(snippets[[1, 0, 0, 0]], 30.0);
        assert_eq!(snippets[[2, 1, 2, 1]], 2121.0);
        let err = back_to_back_snippets(&views[1..2], 3).unwrap_err().to_string();
        assert!(err.contains("no clip holds a whole 3-frame snippet"), "{err}");
        assert!(back_to_back_snippets(&views, 0).is_err());
        let mismatched = [clip(3, 0.0), Array3::zeros((3, 3, 4))];
        let views: Vec<_> = mismatched.iter().map(|c| c.view()).collect();
        assert!(back_to_back_snippets(&views, 3).unwrap_err().to_string().contains("clip shape"));
    }
}
