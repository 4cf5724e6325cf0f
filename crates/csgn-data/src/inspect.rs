//! What a data file holds, as a text report (`csgn data inspect`): NTU RGB+D `.skeleton` files,
//! `.npy` arrays (memory-mapped, statistics in parallel), BVH files, ST-GCN label pickles and JSON
//! label files.
//!
//! ```no_run
//! let report = csgn_data::inspect::inspect(std::path::Path::new("data/synth/train_data.npy"), 2000)?;
//! print!("{report}");
//! # Ok::<(), csgn_data::DataError>(())
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;

use crate::bvh::Bvh;
use crate::error::{DataError, Result};
use crate::npy::{self, MmapNpy};
use crate::ntu::{Benchmark, NtuName, NtuSkeleton};
use crate::stgcn::LabelFile;

/// A report on `path` by its extension (in any case): `.skeleton`, `.npy` (scanning at most
/// `max_samples` samples, 0: all), `.bvh`, `.pkl` or `.json`. Another extension is an error naming
/// the file.
pub fn inspect(path: &Path, max_samples: usize) -> Result<String> {
    let extension = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    match extension.as_str() {
        "skeleton" => inspect_skeleton(path),
        "npy" => inspect_npy(path, max_samples),
        "bvh" => inspect_bvh(path),
        "pkl" => inspect_pkl(path),
        "json" => inspect_label_json(path),
        other => Err(DataError::format(
            path,
            format!("unknown kind `.{other}`: expected .skeleton, .npy, .bvh, .pkl or .json"),
        )),
    }
}

/// Running minimum and maximum of three coordinates.
#[derive(Debug, Clone, Copy)]
struct Ranges {
    low: [f32; 3],
    high: [f32; 3],
    count: usize,
}

impl Ranges {
    fn new() -> Ranges {
        Ranges { low: [f32::INFINITY; 3], high: [f32::NEG_INFINITY; 3], count: 0 }
    }

    fn add(&mut self, p: [f32; 3]) {
        for c in 0..3 {
            self.low[c] = self.low[c].min(p[c]);
            self.high[c] = self.high[c].max(p[c]);
        }
        self.count += 1;
    }

    fn describe(&self, unit: &str) -> String {
        if self.count == 0 {
            return "  (no values)\n".into();
        }
        ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(c, axis)| format!("  {axis}: {:9.3} .. {:9.3} {unit}\n", self.low[c], self.high[c]))
            .collect()
    }
}

fn percent(part: usize, total: usize) -> f64 {
    if total == 0 { 0.0 } else { 100.0 * part as f64 / total as f64 }
}

/// A report on an NTU RGB+D `.skeleton` file: its name's fields, frames, bodies, tracking quality and
/// coordinate ranges.
pub fn inspect_skeleton(path: &Path) -> Result<String> {
    let skeleton = NtuSkeleton::read(path)?;
    let mut out = format!("{}: NTU RGB+D skeleton file\n", path.display());
    match NtuName::parse(&path.to_string_lossy()) {
        Ok(name) => {
            out += &format!(
                "name: setup {} camera {} performer {} replication {} action {} (label {}); xsub {:?}, xview {:?}\n",
                name.setup,
                name.camera,
                name.performer,
                name.replication,
                name.action,
                name.label(),
                name.part(Benchmark::CrossSubject),
                name.part(Benchmark::CrossView)
            );
            if crate::ntu::missing_skeletons().contains(name.to_string().as_str()) {
                out += "note: listed among the samples with missing skeletons (skipped by convert-ntu)\n";
            }
        }
        Err(_) => out += "name: not of the form SsssCcccPpppRrrrAaaa\n",
    }
    let n_frames = skeleton.n_frames();
    out += &format!("frames: {n_frames} ({:.1} s at 30 fps)\n", n_frames as f64 / 30.0);
    let mut per_count: BTreeMap<usize, usize> = BTreeMap::new();
    for frame in &skeleton.frames {
        *per_count.entry(frame.bodies.len()).or_default() += 1;
    }
    let histogram: Vec<String> = per_count.iter().map(|(b, n)| format!("{n} frames with {b}")).collect();
    out += &format!("bodies per frame: {}\n", histogram.join(", "));
    out += "joints per body: 25\n";
    let tracks = skeleton.tracks_by_motion();
    out += &format!("distinct bodies: {}\n", tracks.len());
    for (rank, track) in tracks.iter().enumerate() {
        let present = track.n_present();
        out += &format!(
            "  body {}: in {present} frames, motion score {:.4}{}\n",
            track.body_id,
            track.motion_score(),
            if rank == 0 { " (main body)" } else { "" }
        );
    }
    let mut ranges = Ranges::new();
    let mut states = [0usize; 3];
    for joint in skeleton.frames.iter().flat_map(|f| &f.bodies).flat_map(|b| &b.joints) {
        states[joint.tracking_state as usize] += 1;
        if joint.tracking_state > 0 {
            ranges.add(joint.position);
        }
    }
    out += "camera-space ranges of tracked and inferred joints:\n";
    out += &ranges.describe("m");
    let total: usize = states.iter().sum();
    out += &format!(
        "tracking quality: {:.1}% tracked, {:.1}% inferred, {:.1}% not tracked ({total} joint samples)\n",
        percent(states[2], total),
        percent(states[1], total),
        percent(states[0], total)
    );
    Ok(out)
}

/// A report on a `.npy` array (memory-mapped): its shape and, for `(N, 3, T, V)` and `(N, 3, T, V, M)`,
/// value ranges, frames before zero padding and body slots over the first `max_samples` samples (0:
/// all), in parallel; the labels of `PREFIX_label.pkl` beside a `PREFIX_data.npy`.
pub fn inspect_npy(path: &Path, max_samples: usize) -> Result<String> {
    let mapped = MmapNpy::open(path)?;
    let shape = mapped.shape().to_vec();
    let mut out = format!("{}: .npy array of shape {shape:?}\n", path.display());
    let n_rows = mapped.n_rows();
    let scan = if max_samples == 0 { n_rows } else { n_rows.min(max_samples) };
    let five_d = shape.len() == 5 && shape[1] == 3;
    let four_d = shape.len() == 4 && shape[1] == 3;
    if five_d {
        out += &format!(
            "layout: (N, C, T, V, M) = {} samples, 3 coordinates, {} frames, {} joints, {} body slots\n",
            shape[0], shape[2], shape[3], shape[4]
        );
    } else if four_d {
        out += &format!(
            "layout: (N, C, T, V) = {} samples, 3 coordinates, {} frames, {} joints\n",
            shape[0], shape[2], shape[3]
        );
    }
    // Per-sample statistics in parallel: ranges, valid frames and non-empty body slots.
    let stats: Vec<Result<(Ranges, usize, usize, bool)>> = (0..scan)
        .into_par_iter()
        .map(|row| {
            let values = mapped.read_row(row)?;
            let mut ranges = Ranges::new();
            let finite = values.iter().all(|v| v.is_finite());
            if !(five_d || four_d) {
                let low = values.iter().copied().fold(f32::INFINITY, f32::min);
                let high = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                ranges.add([low; 3]);
                ranges.add([high; 3]);
                return Ok((ranges, 0, 0, finite));
            }
            let (t_len, v_len) = (shape[2], shape[3]);
            let m_len = if five_d { shape[4] } else { 1 };
            let at =
                |c: usize, t: usize, v: usize, m: usize| values[((c * t_len + t) * v_len + v) * m_len + m];
            let mut valid = 0;
            let mut bodies = 0;
            for m in 0..m_len {
                let mut body_used = false;
                for t in 0..t_len {
                    for v in 0..v_len {
                        let p = [at(0, t, v, m), at(1, t, v, m), at(2, t, v, m)];
                        if p != [0.0; 3] {
                            ranges.add(p);
                            valid = valid.max(t + 1);
                            body_used = true;
                        }
                    }
                }
                bodies += usize::from(body_used);
            }
            Ok((ranges, valid, bodies, finite))
        })
        .collect();
    let mut ranges = Ranges::new();
    let mut valid_frames = Vec::with_capacity(scan);
    let mut body_counts: BTreeMap<usize, usize> = BTreeMap::new();
    let mut non_finite = 0;
    for item in stats {
        let (r, valid, bodies, finite) = item?;
        if r.count > 0 {
            ranges.add(r.low);
            ranges.add(r.high);
        }
        valid_frames.push(valid);
        *body_counts.entry(bodies).or_default() += 1;
        non_finite += usize::from(!finite);
    }
    let scanned = if scan < n_rows {
        format!("first {scan} of {n_rows} samples")
    } else {
        format!("all {n_rows} samples")
    };
    if five_d || four_d {
        out += &format!("value ranges of non-zero joints ({scanned}):\n");
        out += &ranges.describe("");
        if let (Some(min), Some(max)) = (valid_frames.iter().min(), valid_frames.iter().max()) {
            let mean = valid_frames.iter().sum::<usize>() as f64 / valid_frames.len().max(1) as f64;
            out += &format!("frames before zero padding: min {min}, mean {mean:.1}, max {max}\n");
        }
        let bodies: Vec<String> = body_counts.iter().map(|(b, n)| format!("{n} with {b}")).collect();
        out += &format!("samples by non-empty body slots: {}\n", bodies.join(", "));
    } else if ranges.count > 0 {
        out += &format!("values ({scanned}): {:.4} .. {:.4}\n", ranges.low[0], ranges.high[0]);
    }
    if non_finite > 0 {
        out += &format!("warning: {non_finite} samples hold NaN or Inf\n");
    }
    // Labels next to ST-GCN-style data files.
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    if let Some(prefix) = file_name.strip_suffix("_data.npy") {
        let pkl = path.with_file_name(format!("{prefix}_label.pkl"));
        if pkl.exists() {
            let (names, labels) = npy::read_stgcn_labels(&pkl)?;
            out +=
                &format!("labels ({}): {} samples, {}\n", pkl.display(), names.len(), label_summary(&labels));
            if names.len() != n_rows {
                out += &format!("warning: {} labels for {n_rows} samples\n", names.len());
            }
        }
    }
    Ok(out)
}

fn label_summary(labels: &[i64]) -> String {
    let mut counts: BTreeMap<i64, usize> = BTreeMap::new();
    for &l in labels {
        *counts.entry(l).or_default() += 1;
    }
    let (min, max) = counts.values().fold((usize::MAX, 0), |(lo, hi), &n| (lo.min(n), hi.max(n)));
    match (counts.keys().next(), counts.keys().last()) {
        (Some(first), Some(last)) => {
            format!("{} classes ({first} .. {last}), {min} to {max} samples per class", counts.len())
        }
        _ => "no labels".into(),
    }
}

/// A report on a BVH file: frames, joints, channels, hierarchy, joint and root ranges.
pub fn inspect_bvh(path: &Path) -> Result<String> {
    let bvh = Bvh::read(path)?;
    let mut out = format!("{}: BVH motion capture\n", path.display());
    let fps = 1.0 / bvh.frame_time;
    out += &format!(
        "frames: {} at {fps:.2} fps ({:.2} s)\njoints: {} ({} channels per frame, {} end sites)\n",
        bvh.n_frames(),
        bvh.n_frames() as f64 * bvh.frame_time,
        bvh.n_joints(),
        bvh.n_channels(),
        bvh.joints.iter().map(|j| j.end_sites.len()).sum::<usize>()
    );
    let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
    out += &format!("hierarchy (depth-first): {}\n", names.join(", "));
    let positions = bvh.positions();
    let mut ranges = Ranges::new();
    let mut root = Ranges::new();
    for t in 0..bvh.n_frames() {
        for j in 0..bvh.n_joints() {
            let p = [positions[[t, j, 0]] as f32, positions[[t, j, 1]] as f32, positions[[t, j, 2]] as f32];
            ranges.add(p);
            if j == 0 {
                root.add(p);
            }
        }
    }
    out += "joint position ranges (file units):\n";
    out += &ranges.describe("");
    out += &format!("root `{}` trajectory:\n", names.first().unwrap_or(&"?"));
    out += &root.describe("");
    Ok(out)
}

/// A report on an ST-GCN `(names, labels)` label pickle.
pub fn inspect_pkl(path: &Path) -> Result<String> {
    let (names, labels) = npy::read_stgcn_labels(path)?;
    let mut out = format!("{}: ST-GCN label pickle (names, labels)\n", path.display());
    out += &format!("samples: {}, {}\n", names.len(), label_summary(&labels));
    let first: Vec<&str> = names.iter().take(5).map(String::as_str).collect();
    out += &format!("first names: {}\n", first.join(", "));
    Ok(out)
}

/// A report on a JSON label file (`csgn-synth/1`, `csgn-ntu/1`, ...): its format, labels and, for
/// converted NTU data, the benchmark, part and frame counts.
pub fn inspect_label_json(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, "read", e))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| DataError::format(path, format!("cannot be parsed as JSON: {e}")))?;
    let format = value.get("format").and_then(|f| f.as_str()).unwrap_or_default().to_string();
    let mut out = format!("{}: label file, format `{format}`\n", path.display());
    let labels: Vec<i64> = value
        .get("labels")
        .and_then(|l| l.as_array())
        .map(|a| a.iter().filter_map(|v| v.as_i64()).collect())
        .unwrap_or_default();
    out += &format!("samples: {}, {}\n", labels.len(), label_summary(&labels));
    if format == "csgn-ntu/1" {
        let file = LabelFile::read(path)?;
        out += &format!(
            "benchmark {} part {}, T = {}, M = {}, body order {}\n",
            file.benchmark, file.part, file.max_frames, file.max_bodies, file.body_order
        );
        if let (Some(min), Some(max)) = (file.frames.iter().min(), file.frames.iter().max()) {
            let longer = file.frames.iter().filter(|&&f| f > file.max_frames).count();
            out += &format!("source frames: {min} .. {max} ({longer} truncated)\n");
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::{inspect, inspect_bvh, inspect_npy, inspect_skeleton};
    use crate::npy;

    fn test_data() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
    }

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("csgn-data-inspect-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn npy_reports_give_layout_ranges_padding_bodies_and_labels() {
        let dir = temp_dir("npy");
        // (N, C, T, V, M) = (2, 3, 4, 2, 2): sample 0 uses one body for 3 frames, sample 1 both for 4.
        let shape = [2, 3, 4, 2, 2];
        let mut values = vec![0f32; shape.iter().product()];
        let at = |n: usize, c: usize, t: usize, v: usize, m: usize| (((n * 3 + c) * 4 + t) * 2 + v) * 2 + m;
        for c in 0..3 {
            for v in 0..2 {
                for t in 0..3 {
                    values[at(0, c, t, v, 0)] = 1.0 + c as f32;
                }
                for t in 0..4 {
                    for m in 0..2 {
                        values[at(1, c, t, v, m)] = -(c as f32) - 0.5;
                    }
                }
            }
        }
        let data = dir.join("train_data.npy");
        npy::write_npy(&data, &shape, &values).unwrap();
        npy::write_stgcn_labels(dir.join("train_label.pkl"), &["a".into(), "b".into()], &[0, 1]).unwrap();
        let report = inspect_npy(&data, 0).unwrap();
        assert!(report.contains("shape [2, 3, 4, 2, 2]"), "{report}");
        assert!(
            report.contains("(N, C, T, V, M) = 2 samples, 3 coordinates, 4 frames, 2 joints, 2 body slots")
        );
        assert!(report.contains("all 2 samples"), "{report}");
        assert!(report.contains("x:    -0.500 ..     1.000"), "{report}");
        assert!(report.contains("z:    -2.500 ..     3.000"), "{report}");
        assert!(report.contains("frames before zero padding: min 3, mean 3.5, max 4"), "{report}");
        assert!(report.contains("samples by non-empty body slots: 1 with 1, 1 with 2"), "{report}");
        assert!(report.contains("2 samples, 2 classes (0 .. 1), 1 to 1 samples per class"), "{report}");
        let first = inspect(&data, 1).unwrap();
        assert!(
            first.contains("first 1 of 2 samples") && first.contains("min 3, mean 3.0, max 3"),
            "{first}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn skeleton_and_bvh_reports_and_errors_name_the_file() {
        let report = inspect_skeleton(&test_data().join("ntu/S001C002P002R001A023.skeleton")).unwrap();
        assert!(report.contains("frames: 30"), "{report}");
        assert!(report.contains("5 frames with 0, 25 frames with 2"), "{report}");
        assert!(
            report.contains("72057594037931202: in 25 frames") && report.contains("(main body)"),
            "{report}"
        );
        assert!(report.contains("tracking quality"), "{report}");
        let report = inspect_bvh(&test_data().join("cmu_jumping_jacks.bvh")).unwrap();
        assert!(report.contains("frames: 125") && report.contains("joints: 31"), "{report}");
        let error = inspect(&test_data().join("ntu-bad/non_numeric.skeleton"), 0).unwrap_err().to_string();
        assert!(error.contains("non_numeric.skeleton:8"), "{error}");
        let error = inspect(Path::new("notes.txt"), 0).unwrap_err().to_string();
        assert_eq!(error, "notes.txt: unknown kind `.txt`: expected .skeleton, .npy, .bvh, .pkl or .json");
    }
}
