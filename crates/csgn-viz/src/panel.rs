//! [`Panel`]: one labelled skeleton sequence to draw.

use csgn_graph::Skeleton;
use ndarray::ArrayView3;

use crate::VizError;

/// One sequence to draw: joint positions `(C = 3, T, V)` in data units, its skeleton (bones are the
/// skeleton's edges) and a label such as "real" or "generated #3".
///
/// Non-finite coordinates (NaN, infinities) mark a joint as missing in that frame: it is not drawn, and
/// neither are its bones.
#[derive(Clone, Debug)]
pub struct Panel<'a> {
    label: String,
    positions: ArrayView3<'a, f32>,
    skeleton: &'a Skeleton,
    frame_labels: Option<Vec<String>>,
}

impl<'a> Panel<'a> {
    /// A panel; fails when `positions` is not `(3, T, V)` with `V` the skeleton's joint count and
    /// `T >= 1`.
    pub fn new(
        label: impl Into<String>,
        positions: ArrayView3<'a, f32>,
        skeleton: &'a Skeleton,
    ) -> Result<Panel<'a>, VizError> {
        let label = label.into();
        let shape = positions.shape();
        if shape[0] != 3 || shape[1] == 0 || shape[2] != skeleton.n_joints() {
            return Err(VizError::Shape {
                what: format!("positions of panel '{label}' (skeleton {})", skeleton.name()),
                expected: format!("(3, T >= 1, {})", skeleton.n_joints()),
                found: shape.to_vec(),
            });
        }
        Ok(Panel { label, positions, skeleton, frame_labels: None })
    }

    /// The label drawn with the panel.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The panel with a label for every frame (the current action of a scripted sequence), drawn
    /// after its label; fails unless there is one per frame.
    pub fn with_frame_labels(mut self, labels: Vec<String>) -> Result<Panel<'a>, VizError> {
        if labels.len() != self.n_frames() {
            return Err(VizError::Shape {
                what: format!("frame labels of panel '{}'", self.label),
                expected: format!("one per frame ({})", self.n_frames()),
                found: vec![labels.len()],
            });
        }
        self.frame_labels = Some(labels);
        Ok(self)
    }

    /// The label of `frame`: the panel's label, followed by the frame's own label when there is one.
    pub fn label_at(&self, frame: usize) -> String {
        match self.frame_labels.as_ref().and_then(|labels| labels.get(frame)) {
            Some(current) => format!("{}: {current}", self.label),
            None => self.label.clone(),
        }
    }

    /// The labels of every frame, when the panel has them.
    pub fn frame_labels(&self) -> Option<&[String]> {
        self.frame_labels.as_deref()
    }

    /// The positions `(3, T, V)`.
    pub fn positions(&self) -> ArrayView3<'a, f32> {
        self.positions
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &'a Skeleton {
        self.skeleton
    }

    /// Number of frames `T`.
    pub fn n_frames(&self) -> usize {
        self.positions.shape()[1]
    }

    /// The position of `joint_idx` at `frame`, or `None` when a coordinate is not finite.
    pub fn joint(&self, frame: usize, joint_idx: usize) -> Option<[f32; 3]> {
        let p = [
            self.positions[[0, frame, joint_idx]],
            self.positions[[1, frame, joint_idx]],
            self.positions[[2, frame, joint_idx]],
        ];
        p.iter().all(|v| v.is_finite()).then_some(p)
    }
}

/// Checks that there is at least one panel.
pub(crate) fn check_panels(panels: &[Panel<'_>]) -> Result<(), VizError> {
    if panels.is_empty() {
        return Err(VizError::Empty("no panels were given".into()));
    }
    Ok(())
}

/// The frames `start..end` (clamped to the longest panel) taken every `stride`-th frame.
pub(crate) fn frame_range(
    panels: &[Panel<'_>],
    frames: Option<std::ops::Range<usize>>,
    field: &'static str,
) -> Result<std::ops::Range<usize>, VizError> {
    let n_frames = panels.iter().map(Panel::n_frames).max().unwrap_or(0);
    let range = frames.unwrap_or(0..n_frames);
    if range.start >= range.end {
        return Err(VizError::option(field, format!("empty frame range {}:{}", range.start, range.end)));
    }
    if range.start >= n_frames {
        return Err(VizError::option(
            field,
            format!("frame range starts at {}, the longest panel has {n_frames} frames", range.start),
        ));
    }
    Ok(range.start..range.end.min(n_frames))
}
