//! Calibration rows: real motion scored exactly like the generators (the same classifier, protocols,
//! `N` sequences of `32 M` frames), as it is and spoiled in known ways, so that a reader can tell what
//! a number in the tables means. Held-out real sequences show the protocols' floor (the estimator's
//! bias at this `N` and `M`); 2 cm and 10 cm Gaussian jitter on every coordinate, playback at half
//! speed, the first frame frozen for the whole sequence and the frames shuffled in time show how far
//! each kind of damage moves every column (a frozen sequence is one pose, a shuffled one has the data's
//! poses without its motion).
//!
//! Every random choice is drawn from ChaCha8 streams fixed by (seed, calibration, sequence index).
//! Evaluations are cached in `<out>/calibration/` by the classifier, the settings, the data and the
//! seed, like the runs' evaluations.

use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_metrics::{EvalConfig, Interval, Protocol, difference_interval};
use csgn_train::generate::write_npy;
use ndarray::{Array3, Array4, Axis, s, stack};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::classifier::Evaluator;
use crate::dataset::{CalibrationSource, PreparedData};
use crate::plan::ScaleSettings;
use crate::progress::Progress;
use crate::report::{RowResult, TableResult};
use crate::runs::{self, Evaluation, Scored};

/// Offset of the master seed for the synthetic held-out long sequences (distinct from the data splits'
/// 7, 100 and 200 of [`crate::dataset`], the classifier's 300 and the sampling seeds' 500 + 1000 r).
pub const SEQUENCE_SEED_OFFSET: u64 = 400;

/// Offset of the master seed for the perturbations and the calibration rows' bootstrap.
pub const PERTURBATION_SEED_OFFSET: u64 = 450;

/// The group label of the calibration rows in every table.
pub const GROUP: &str = "calibration";

/// One calibration row: held-out real sequences, as they are or spoiled in one way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Calibration {
    /// The held-out real sequences as they are.
    HeldOut,
    /// Gaussian noise of 2 cm standard deviation on every coordinate of every frame.
    Jitter2cm,
    /// Gaussian noise of 10 cm standard deviation.
    Jitter10cm,
    /// Played at half speed: the first half of each sequence stretched to its whole length (linear
    /// interpolation between frames).
    HalfSpeed,
    /// The first frame held for the whole sequence.
    Frozen,
    /// The frames in a random order.
    Shuffled,
}

impl Calibration {
    /// The rows in the report's order.
    pub const ALL: [Calibration; 6] = [
        Calibration::HeldOut,
        Calibration::Jitter2cm,
        Calibration::Jitter10cm,
        Calibration::HalfSpeed,
        Calibration::Frozen,
        Calibration::Shuffled,
    ];

    /// The row label.
    pub fn label(self) -> &'static str {
        match self {
            Calibration::HeldOut => crate::report::HELD_OUT_LABEL,
            Calibration::Jitter2cm => "real + 2 cm jitter",
            Calibration::Jitter10cm => "real + 10 cm jitter",
            Calibration::HalfSpeed => "real at half speed",
            Calibration::Frozen => "real, first frame frozen",
            Calibration::Shuffled => "real, frames shuffled",
        }
    }

    /// A file-name slug.
    pub fn slug(self) -> &'static str {
        match self {
            Calibration::HeldOut => "held-out",
            Calibration::Jitter2cm => "jitter-2cm",
            Calibration::Jitter10cm => "jitter-10cm",
            Calibration::HalfSpeed => "half-speed",
            Calibration::Frozen => "frozen",
            Calibration::Shuffled => "shuffled",
        }
    }

    fn index(self) -> u64 {
        Calibration::ALL.iter().position(|&c| c == self).expect("listed") as u64
    }

    /// `real` `(N, C, T, V)` (metres) spoiled by this calibration; random choices from stream
    /// `(calibration, sequence)` of `seed`.
    pub fn apply(self, real: &Array4<f32>, seed: u64) -> Array4<f32> {
        let rng = |i: usize| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((self.index() << 32) | i as u64);
            rng
        };
        let mut out = real.clone();
        match self {
            Calibration::HeldOut => {}
            Calibration::Jitter2cm | Calibration::Jitter10cm => {
                let sd = if self == Calibration::Jitter2cm { 0.02 } else { 0.10 };
                for (i, mut seq) in out.outer_iter_mut().enumerate() {
                    let mut rng = rng(i);
                    seq.iter_mut().for_each(|v| *v += (sd * standard_normal(&mut rng)) as f32);
                }
            }
            Calibration::HalfSpeed => {
                for (mut seq, source) in out.outer_iter_mut().zip(real.outer_iter()) {
                    let n_frames = seq.shape()[1];
                    for t in 0..n_frames {
                        let (a, b) = (t / 2, (t / 2 + t % 2).min(n_frames - 1));
                        let frame = (&source.slice(s![.., a, ..]) + &source.slice(s![.., b, ..])) * 0.5;
                        seq.slice_mut(s![.., t, ..]).assign(&frame);
                    }
                }
            }
            Calibration::Frozen => {
                for mut seq in out.outer_iter_mut() {
                    let first = seq.slice(s![.., 0, ..]).to_owned();
                    for mut frame in seq.axis_iter_mut(Axis(1)) {
                        frame.assign(&first);
                    }
                }
            }
            Calibration::Shuffled => {
                for (i, (mut seq, source)) in out.outer_iter_mut().zip(real.outer_iter()).enumerate() {
                    let mut order: Vec<usize> = (0..seq.shape()[1]).collect();
                    order.shuffle(&mut rng(i));
                    for (t, &from) in order.iter().enumerate() {
                        seq.slice_mut(s![.., t, ..]).assign(&source.slice(s![.., from, ..]));
                    }
                }
            }
        }
        out
    }
}

/// A standard normal draw by the Box-Muller transform of two uniform draws.
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The held-out real sequences of the calibration rows: `N` sequences of `32 M` frames `(N, C, T, V)`
/// with a sentence saying where they come from, or why there are none.
pub fn real_sequences(
    data: &PreparedData,
    settings: &ScaleSettings,
) -> std::result::Result<(Array4<f32>, String), String> {
    let (n, n_frames) = (settings.n_sequences, settings.n_frames());
    match &data.calibration {
        CalibrationSource::Synthetic { seed } => {
            let generator = SynthGenerator::new(SynthConfig::clean(), *seed);
            let sequences: Vec<Array3<f32>> =
                (0..n as u64).map(|i| generator.sequence(i, n_frames).data).collect();
            let views: Vec<_> = sequences.iter().map(|s| s.view()).collect();
            let stacked = stack(Axis(0), &views).map_err(|e| e.to_string())?;
            Ok((
                stacked,
                format!(
                    "{n} long synthetic choreographies of {n_frames} frames in which actions change (csgn-data's \
                     long sequences, noise-free like the generators' clips, seed {seed}, which no generator, \
                     classifier or real-statistics split uses)"
                ),
            ))
        }
        CalibrationSource::HeldOut(sequences) => {
            let mut long: Vec<&Array3<f32>> = sequences.iter().filter(|s| s.dim().1 >= n_frames).collect();
            if long.len() < n {
                return Err(format!(
                    "only {} held-out sequences have the {n_frames} frames (32 M) of a generated sequence; the \
                     calibration rows need N = {n}",
                    long.len()
                ));
            }
            // The longest first; each cut to its first 32 M frames.
            long.sort_by_key(|s| std::cmp::Reverse(s.dim().1));
            let cut: Vec<Array3<f32>> =
                long[..n].iter().map(|s| s.slice(s![.., ..n_frames, ..]).to_owned()).collect();
            let views: Vec<_> = cut.iter().map(|s| s.view()).collect();
            let stacked = stack(Axis(0), &views).map_err(|e| e.to_string())?;
            Ok((
                stacked,
                format!(
                    "the {n} longest held-out sequences, cut to their first {n_frames} frames (the held-out part \
                     also gives the real statistics, so the held-out row shares clips with them and sits \
                     slightly below an independent sample)"
                ),
            ))
        }
    }
}

/// One evaluated calibration row.
#[derive(Debug, Clone)]
pub struct CalibrationRow {
    /// Which calibration.
    pub kind: Calibration,
    /// Its evaluation, or why it has none.
    pub evaluation: std::result::Result<Evaluation, String>,
}

/// The calibration rows and where their sequences come from.
#[derive(Debug, Clone)]
pub struct Calibrations {
    /// One per [`Calibration::ALL`].
    pub rows: Vec<CalibrationRow>,
    /// Where the real sequences come from, or why there are none.
    pub source: String,
}

/// Scores every calibration row (cached in `<out>/calibration/`).
pub fn evaluate_all(
    data: &PreparedData,
    evaluator: &Evaluator,
    settings: &ScaleSettings,
    master_seed: u64,
    out: &Path,
    progress: &Progress,
) -> Result<Calibrations> {
    let dir = out.join("calibration");
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let seed = master_seed.wrapping_add(PERTURBATION_SEED_OFFSET);
    let eval_config = EvalConfig::default();
    let (real, source) = match real_sequences(data, settings) {
        Ok((real, source)) => (Some(real), source),
        Err(why) => (None, why),
    };
    let mut rows = Vec::new();
    for kind in Calibration::ALL {
        let Some(real) = &real else {
            rows.push(CalibrationRow { kind, evaluation: Err(format!("unavailable: {source}")) });
            continue;
        };
        let row_seed = seed.wrapping_add(kind.index());
        let key = runs::evaluation_key(evaluator, settings, row_seed, &eval_config, &(kind, &data.key));
        let cache = dir.join(format!("{}-{key}.json", kind.slug()));
        if let Ok(text) = fs::read_to_string(&cache)
            && let Ok(evaluation) = serde_json::from_str::<Evaluation>(&text)
        {
            rows.push(CalibrationRow { kind, evaluation: Ok(evaluation) });
            continue;
        }
        progress.println(&format!("[reproduce] calibration row {}: scoring", kind.label()));
        let started = std::time::Instant::now();
        let samples = kind.apply(real, row_seed);
        let sample_path = dir.join(format!("sample-{}.npy", kind.slug()));
        write_npy(&sample_path, &samples.slice(s![0..1, .., .., ..]).to_owned())?;
        let Scored { report, bootstrap, fid_inf, diagnostics, class_shares } =
            runs::score_samples(samples, evaluator, &eval_config, row_seed)?;
        let evaluation = Evaluation {
            report,
            sample_seed: row_seed,
            generate_seconds: 0.0,
            score_seconds: started.elapsed().as_secs_f64(),
            sample_path,
            diagnostics,
            bootstrap,
            fid_inf,
            class_shares,
        };
        runs::write_atomic(&cache, &serde_json::to_string_pretty(&evaluation)?)?;
        rows.push(CalibrationRow { kind, evaluation: Ok(evaluation) });
    }
    Ok(Calibrations { rows, source })
}

/// The note under the first table: what the calibration rows are for.
pub fn note(calibrations: &Calibrations, settings: &ScaleSettings) -> String {
    format!(
        "Calibration rows (group `{GROUP}`) are real motion scored exactly like the generators: the same \
         classifier, protocols and N = {} sequences of {} frames (M = {}). Source: {}. `{}` is the floor of each \
         column: what a perfect generator would score at this N and M, i.e. the estimator's bias (FID is not 0 \
         for a finite sample). The spoiled copies put a scale on the columns: 2 cm and 10 cm of Gaussian jitter \
         on every coordinate, playback at half speed (the first half stretched over the whole length), the first \
         frame frozen for the whole sequence (one pose, no motion) and the frames shuffled in time (the data's \
         poses without its motion). A generator row is only as good as the calibration row it is close to, and \
         a difference between rows smaller than the gap between `{}` and `real + 2 cm jitter` is within what \
         slight noise does.",
        settings.n_sequences,
        settings.n_frames(),
        settings.n_snippets,
        calibrations.source,
        Calibration::HeldOut.label(),
        Calibration::HeldOut.label(),
    )
}

/// What a difference interval says: below or above 0 beyond the resampling noise, or not separated.
pub fn separation(interval: &Interval) -> &'static str {
    if interval.high < 0.0 {
        "below"
    } else if interval.low > 0.0 {
        "above"
    } else {
        "not separated"
    }
}

/// A row's FID Short and its bootstrap replicates, where it has both.
fn short_fid_and_replicates(row: &RowResult) -> Option<(f64, &[f64])> {
    let fid = row.evaluation.as_ref()?.score(Protocol::Short)?.fid;
    let replicates = &row.bootstrap.as_ref()?.of(Protocol::Short)?.fid_replicates;
    Some((fid, replicates.as_slice()))
}

/// The note under a paper table on every generator row's FID Short against the frozen pose and the
/// shuffled frames: the row's FID minus the calibration row's, with the 95 % basic bootstrap interval
/// of the difference ([`csgn_metrics::difference_interval`], repeat 0's replicates). `None` when the
/// table has no generator row with replicates or lacks either calibration row.
pub fn difference_note(table: &TableResult) -> Option<String> {
    let short = short_fid_and_replicates;
    let reference = |kind: Calibration| {
        table.rows.iter().find(|r| r.group == GROUP && r.label == kind.label()).and_then(short)
    };
    let (frozen, shuffled) = (reference(Calibration::Frozen)?, reference(Calibration::Shuffled)?);
    let against = |(fid, replicates): (f64, &[f64]), (ref_fid, ref_replicates): (f64, &[f64])| {
        let interval = difference_interval(fid, replicates, ref_fid, ref_replicates, 0.95).ok()?;
        Some(format!(
            "{:+.2} [{:+.2}, {:+.2}] ({})",
            fid - ref_fid,
            interval.low,
            interval.high,
            separation(&interval)
        ))
    };
    let rows: Vec<String> = table
        .rows
        .iter()
        .filter(|r| r.group != GROUP)
        .filter_map(|r| {
            let own = short(r)?;
            Some(format!("{} {} and {}", r.label, against(own, frozen)?, against(own, shuffled)?))
        })
        .collect();
    if rows.is_empty() {
        return None;
    }
    Some(format!(
        "FID Short against `{}` and `{}` (the row's minus the calibration row's, with the 95 % basic \
         bootstrap interval of the difference over both rows' sequences; *below* means lower beyond the \
         resampling noise, a sharper test than whether the two rows' own intervals overlap): {}.",
        Calibration::Frozen.label(),
        Calibration::Shuffled.label(),
        rows.join("; ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Array4<f32> {
        Array4::from_shape_fn((2, 3, 8, 4), |(n, c, t, v)| (100 * n + 10 * t + c) as f32 + 0.1 * v as f32)
    }

    /// A row whose FID Short is `fid` with the replicates `fid + shift + sign 0.03 (i - 50)`,
    /// `i = 0..=100`: the percentile interval `fid + shift -+ 1.425`.
    fn row_with_short_fid(group: &str, label: &str, fid: f64, shift: f64, sign: f64) -> RowResult {
        use csgn_metrics::bootstrap::{Bootstrap, BootstrapConfig, ProtocolBootstrap, percentile_interval};
        use csgn_metrics::{ProtocolScores, Report, SnippetConfig};
        let mut row = RowResult::new(group, label);
        let score = ProtocolScores {
            protocol: Protocol::Short,
            fid,
            fid_std: 0.0,
            inception: 1.0,
            inception_std: 0.0,
            n_groups: 1,
            group_size: 64,
        };
        row.evaluation = Some(Report {
            n_sequences: 64,
            n_snippets: 1,
            snippets: SnippetConfig::default(),
            classifier: "test".into(),
            real_samples: 64,
            scores: vec![score],
            conditional: None,
            script: None,
        });
        let replicates: Vec<f64> = (0..=100).map(|i| fid + shift + sign * 0.03 * (i as f64 - 50.0)).collect();
        row.bootstrap = Some(Bootstrap {
            config: BootstrapConfig { resamples: 101, ..BootstrapConfig::default() },
            protocols: vec![ProtocolBootstrap {
                protocol: Protocol::Short,
                fid: percentile_interval(&replicates, 0.95),
                inception: Interval { low: 1.0, high: 1.0 },
                fid_replicates: replicates,
                inception_replicates: vec![1.0; 101],
            }],
        });
        row
    }

    #[test]
    fn the_difference_note_separates_rows_by_the_interval_of_their_difference() {
        use crate::options::TableId;
        use crate::report::{columns, paper_columns, title};
        let rows = vec![
            // Replicates 1.5 above the estimate, the frozen pose's 0.5 above: their own intervals
            // ([1.075, 3.925] and [2.075, 4.925]) overlap.
            row_with_short_fid("", "CSGN", 1.0, 1.5, 1.0),
            row_with_short_fid("", "ERD", 2.6, 0.5, 1.0),
            row_with_short_fid(GROUP, Calibration::Frozen.label(), 3.0, 0.5, -1.0),
            row_with_short_fid(GROUP, Calibration::Shuffled.label(), 5.0, 0.0, -1.0),
        ];
        let table = TableResult {
            table: TableId::Table2,
            title: title(TableId::Table2).into(),
            columns: columns(TableId::Table2),
            paper_columns: paper_columns(TableId::Table2),
            paper_dataset: "NTU-RGB+D".into(),
            rows,
            notes: Vec::new(),
            seed_spread: None,
        };
        let note = difference_note(&table).expect("a note");
        // CSGN - frozen: d = -2, the replicates' differences -1 + 0.06 (i - 50), percentiles
        // [-3.85, 1.85]; the basic interval [2 d - 1.85, 2 d + 3.85].
        assert!(note.contains("CSGN -2.00 [-5.85, -0.15] (below)"), "{note}");
        // CSGN - shuffled: d = -4, the differences -2.5 + 0.06 (i - 50).
        assert!(note.contains("and -4.00 [-8.35, -2.65] (below)"), "{note}");
        // ERD - frozen: d = -0.4, the differences centred on it: the percentile interval itself.
        assert!(note.contains("ERD -0.40 [-3.25, +2.45] (not separated)"), "{note}");
        // Without a frozen row there is no note.
        let mut without = table.clone();
        without.rows.retain(|r| r.label != Calibration::Frozen.label());
        assert!(difference_note(&without).is_none());
    }

    #[test]
    fn perturbations_do_what_their_names_say() {
        let x = ramp();
        assert_eq!(Calibration::HeldOut.apply(&x, 1), x);
        let frozen = Calibration::Frozen.apply(&x, 1);
        for t in 0..8 {
            assert_eq!(frozen.slice(s![.., .., t, ..]), x.slice(s![.., .., 0, ..]));
        }
        // Half speed: frame t is the source at t / 2 (between frames: their mean).
        let half = Calibration::HalfSpeed.apply(&x, 1);
        assert_eq!(half[[1, 2, 4, 3]], x[[1, 2, 2, 3]]);
        assert!((half[[0, 1, 5, 0]] - 0.5 * (x[[0, 1, 2, 0]] + x[[0, 1, 3, 0]])).abs() < 1e-6);
        // Shuffled: the same frames in another order, seeded.
        let shuffled = Calibration::Shuffled.apply(&x, 3);
        assert_ne!(shuffled, x);
        assert_eq!(shuffled, Calibration::Shuffled.apply(&x, 3));
        for n in 0..2 {
            let mut firsts: Vec<i64> = (0..8).map(|t| shuffled[[n, 0, t, 0]] as i64).collect();
            firsts.sort_unstable();
            assert_eq!(firsts, (0..8).map(|t| 100 * n as i64 + 10 * t).collect::<Vec<_>>());
        }
    }

    #[test]
    fn jitter_has_the_stated_standard_deviation_and_is_seeded() {
        let x = Array4::<f32>::zeros((4, 3, 256, 25));
        for (kind, sd) in [(Calibration::Jitter2cm, 0.02), (Calibration::Jitter10cm, 0.10)] {
            let noisy = kind.apply(&x, 7);
            let n = noisy.len() as f64;
            let mean = noisy.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let measured = (noisy.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n).sqrt();
            assert!((measured - sd).abs() < 0.03 * sd, "{kind:?}: {measured}");
            assert_eq!(noisy, kind.apply(&x, 7));
            assert_ne!(noisy, kind.apply(&x, 8));
        }
        // The two jitters and the sequences draw from different streams.
        let a = Calibration::Jitter2cm.apply(&x, 7);
        let b = Calibration::Jitter10cm.apply(&x, 7);
        assert!((f64::from(b[[0, 0, 0, 0]]) / 5.0 - f64::from(a[[0, 0, 0, 0]])).abs() > 1e-6);
        assert_ne!(a.index_axis(Axis(0), 0), a.index_axis(Axis(0), 1));
    }
}
