//! Scripts of actions for a conditional model: "wave for 5 s, then squat for 3 s, then jump for 4 s"
//! as the label of every latent step, with the transitions blended over a few steps.
//!
//! A script is written `wave:5s,squat:3s,jump:4s` (seconds, at a given frame rate) or with frame
//! counts (`wave:150,squat:90`), or as JSON: `[{"class": "wave", "seconds": 5}, {"class": "squat",
//! "frames": 90}]`. A class is named by its name or its label.
//!
//! ```
//! use csgn_train::script::Script;
//! let classes: Vec<String> = ["wave", "walk", "squat"].iter().map(|s| s.to_string()).collect();
//! let script = Script::parse("wave:2s,squat:32", 16.0, &classes).unwrap();
//! assert_eq!(script.frames(), 64);
//! assert_eq!(script.frame_labels()[..3], [0, 0, 0]);
//! // Four latent steps of 16 frames; a blend of 2 steps around the boundary between steps 1 and 2.
//! let weights = script.step_weights(3, 16, 2);
//! assert_eq!(weights.shape(), &[3, 4]);
//! assert_eq!((weights[[0, 0]], weights[[2, 3]]), (1.0, 1.0));
//! assert!((weights[[0, 1]] - 0.75).abs() < 1e-6 && (weights[[2, 1]] - 0.25).abs() < 1e-6);
//! ```

use std::path::{Path, PathBuf};

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// The most frames a script may ask for (one hour at 30 frames per second).
pub const MAX_SCRIPT_FRAMES: usize = 108_000;

/// One segment of a script: an action for a number of frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScriptSegment {
    /// The class label.
    pub label: usize,
    /// The class name.
    pub class: String,
    /// Its length in frames.
    pub frames: usize,
}

/// Segments of actions one after another.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Script {
    /// The segments in order.
    pub segments: Vec<ScriptSegment>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonSegment {
    class: String,
    seconds: Option<f64>,
    frames: Option<usize>,
}

fn script_error(message: String) -> TrainError {
    TrainError::BadData { op: "script", message }
}

/// The label of `name` (a class name or a label) among `classes`.
pub fn class_label(name: &str, classes: &[String]) -> Result<usize> {
    if let Some(label) = classes.iter().position(|c| c == name) {
        return Ok(label);
    }
    match name.parse::<usize>() {
        Ok(label) if label < classes.len() => Ok(label),
        _ => Err(script_error(format!(
            "unknown class {name:?}; the model's classes are {} (or their labels 0 to {})",
            classes.join(", "),
            classes.len().saturating_sub(1)
        ))),
    }
}

impl Script {
    /// Parses `text` (the compact form or JSON; see the module documentation) with seconds counted
    /// at `fps` frames per second. Errors name the segment.
    pub fn parse(text: &str, fps: f64, classes: &[String]) -> Result<Script> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(script_error(format!("the frame rate must be positive, got {fps}")));
        }
        let trimmed = text.trim();
        let raw: Vec<(String, usize)> = if trimmed.starts_with('[') {
            let segments: Vec<JsonSegment> =
                serde_json::from_str(trimmed).map_err(|e| script_error(format!("not a JSON script: {e}")))?;
            segments
                .into_iter()
                .enumerate()
                .map(|(i, s)| {
                    let frames = match (s.seconds, s.frames) {
                        (Some(seconds), None) => seconds_to_frames(seconds, fps, i)?,
                        (None, Some(frames)) => frames,
                        _ => {
                            return Err(script_error(format!(
                                "segment {} needs exactly one of \"seconds\" and \"frames\"",
                                i + 1
                            )));
                        }
                    };
                    Ok((s.class, frames))
                })
                .collect::<Result<_>>()?
        } else {
            trimmed
                .split(',')
                .enumerate()
                .map(|(i, part)| {
                    let (class, length) = part.trim().split_once(':').ok_or_else(|| {
                        script_error(format!("segment {} ({part:?}) is not CLASS:LENGTH", i + 1))
                    })?;
                    let length = length.trim();
                    let frames = match length.strip_suffix('s') {
                        Some(seconds) => seconds_to_frames(
                            seconds.parse::<f64>().map_err(|_| {
                                script_error(format!("segment {}: {length:?} is not a duration", i + 1))
                            })?,
                            fps,
                            i,
                        )?,
                        None => length.parse::<usize>().map_err(|_| {
                            script_error(format!(
                                "segment {}: {length:?} is neither frames nor seconds",
                                i + 1
                            ))
                        })?,
                    };
                    Ok((class.trim().to_string(), frames))
                })
                .collect::<Result<_>>()?
        };
        if raw.is_empty() {
            return Err(script_error("the script has no segments".into()));
        }
        let mut segments = Vec::with_capacity(raw.len());
        for (i, (class, frames)) in raw.into_iter().enumerate() {
            if frames == 0 {
                return Err(script_error(format!("segment {} ({class}) has no frames", i + 1)));
            }
            let label = class_label(&class, classes)?;
            segments.push(ScriptSegment { label, class: classes[label].clone(), frames });
        }
        let script = Script { segments };
        if script.frames() > MAX_SCRIPT_FRAMES {
            return Err(script_error(format!(
                "the script asks for {} frames, more than {MAX_SCRIPT_FRAMES}",
                script.frames()
            )));
        }
        Ok(script)
    }

    /// Its length in frames.
    pub fn frames(&self) -> usize {
        self.segments.iter().map(|s| s.frames).sum()
    }

    /// The label of every frame.
    pub fn frame_labels(&self) -> Vec<usize> {
        self.segments.iter().flat_map(|s| std::iter::repeat_n(s.label, s.frames)).collect()
    }

    /// The first frame of every segment.
    pub fn starts(&self) -> Vec<usize> {
        self.segments
            .iter()
            .scan(0, |start, s| {
                let this = *start;
                *start += s.frames;
                Some(this)
            })
            .collect()
    }

    /// Label weights `(classes, ceil(frames / factor))` of the latent steps of `factor` frames: each
    /// step is its centre frame's class, and across every boundary between segments the weights
    /// go linearly from one class to the next over `blend_steps` steps centred on the boundary
    /// (0: a hard switch).
    pub fn step_weights(&self, classes: usize, factor: usize, blend_steps: usize) -> Array2<f32> {
        let labels = self.frame_labels();
        let n_steps = labels.len().div_ceil(factor);
        let mut weights = Array2::<f32>::zeros((classes, n_steps));
        for step in 0..n_steps {
            let centre = (step * factor + factor / 2).min(labels.len() - 1);
            weights[[labels[centre], step]] = 1.0;
        }
        if blend_steps == 0 {
            return weights;
        }
        let starts = self.starts();
        for (k, &start) in starts.iter().enumerate().skip(1) {
            let boundary = start as f64 / factor as f64;
            let (from, to) = (self.segments[k - 1].label, self.segments[k].label);
            for step in 0..n_steps {
                let centre = step as f64 + 0.5;
                let alpha = ((centre - boundary) / blend_steps as f64 + 0.5).clamp(0.0, 1.0) as f32;
                if (centre - boundary).abs() < blend_steps as f64 / 2.0 {
                    let mut column = weights.column_mut(step);
                    column.fill(0.0);
                    column[from] += 1.0 - alpha;
                    column[to] += alpha;
                }
            }
        }
        weights
    }
}

fn seconds_to_frames(seconds: f64, fps: f64, index: usize) -> Result<usize> {
    let frames = (seconds * fps).round();
    if !(frames.is_finite() && frames >= 1.0 && frames <= MAX_SCRIPT_FRAMES as f64) {
        return Err(script_error(format!(
            "segment {}: {seconds} s at {fps} frames per second is not 1 to {MAX_SCRIPT_FRAMES} frames",
            index + 1
        )));
    }
    Ok(frames as usize)
}

/// The record of a sampled script that `csgn sample --script` writes beside its output
/// (`<out>.script.json`), and `csgn eval --script` and `csgn render` read: the segments in frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptRecord {
    /// The segments in order.
    pub segments: Vec<RecordedSegment>,
    /// Latent steps over which each transition was blended.
    #[serde(default)]
    pub blend_steps: usize,
    /// The frame rate the script's seconds were counted at.
    #[serde(default)]
    pub fps: f64,
}

/// One segment of a [`ScriptRecord`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordedSegment {
    /// The class name (may be left out by hand-written records).
    #[serde(default)]
    pub class: String,
    /// The class label.
    pub label: usize,
    /// Its first frame.
    pub start: usize,
    /// Its length in frames.
    pub frames: usize,
}

impl ScriptRecord {
    /// The record of `script`, blended over `blend_steps` latent steps, at `fps`.
    pub fn of(script: &Script, blend_steps: usize, fps: f64) -> ScriptRecord {
        let segments = script
            .segments
            .iter()
            .zip(script.starts())
            .map(|(s, start)| RecordedSegment {
                class: s.class.clone(),
                label: s.label,
                start,
                frames: s.frames,
            })
            .collect();
        ScriptRecord { segments, blend_steps, fps }
    }

    /// Where the record of the samples `output` lies: `<output>.script.json`.
    pub fn beside(output: &Path) -> PathBuf {
        output.with_extension("script.json")
    }

    /// Reads a record; errors name the file.
    pub fn read(path: &Path) -> Result<ScriptRecord> {
        let text =
            std::fs::read_to_string(path).map_err(|e| TrainError::io(path, "read the script record", &e))?;
        serde_json::from_str(&text).map_err(|e| {
            script_error(format!("{}: not a script record of csgn sample --script: {e}", path.display()))
        })
    }

    /// Writes the record atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        Ok(csgn_fs::write_atomic(path, serde_json::to_string_pretty(self).expect("records serialise"))?)
    }

    /// The class of every frame, segment by segment (a segment without a name shows its label).
    pub fn frame_labels(&self) -> Vec<String> {
        self.segments
            .iter()
            .flat_map(|s| {
                let name = if s.class.is_empty() { s.label.to_string() } else { s.class.clone() };
                std::iter::repeat_n(name, s.frames)
            })
            .collect()
    }
}
