//! How the camera frames each panel: one fit shared by every panel, a fit per panel, or a view that
//! follows each panel's root joint, and the `auto` rule that picks between the last two.
//!
//! A shared fit covers every panel's whole trajectory, so a figure that walks 10 m (or two figures
//! standing metres apart, as real and generated sequences do when they are centred differently) is drawn
//! a few dozen pixels tall. [`ViewMode::PerPanel`] fits each panel to its own sequence;
//! [`ViewMode::Follow`] moves the camera with the figure, so its size depends only on the figure.

use std::ops::Range;

use crate::camera::{Camera, UpAxis, ViewFit};
use crate::{Panel, VizError};

/// Half-width in frames of the centred moving average that smooths the followed root (15 frames: a
/// one-second window at 30 fps, which removes the bounce of the steps and keeps the turns). The window
/// narrows symmetrically near the ends, so a steady walk is followed without lag.
pub const FOLLOW_HALF_WINDOW: usize = 15;

/// [`ViewMode::Auto`] follows a panel whose root travels more than this many times the figure's size
/// (see [`ViewMode::Auto`]).
pub const AUTO_TRAVEL_RATIO: f64 = 1.0;

/// How the camera frames the panels of a picture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ViewMode {
    /// One fit over every panel and every frame: positions compare across panels and frames, but a
    /// figure that travels (or panels far apart) is drawn small.
    Shared,
    /// Each panel fitted to its own whole sequence: a still camera per panel, the panel's travel visible.
    PerPanel,
    /// Each panel's camera centred on its root joint in every frame (a centred moving average over
    /// [`FOLLOW_HALF_WINDOW`] frames each side; see [`root_joint`]), its scale fitted to the figure's own extent around that
    /// centre, not to its trajectory: a walking figure stays large, its travel is not shown.
    Follow,
    /// [`ViewMode::Follow`] for a panel whose root travels more than [`AUTO_TRAVEL_RATIO`] times the
    /// figure's size (the diagonal of the root's bounding box over the frames against the median over
    /// frames of the figure's largest bounding-box side, about its height for a standing figure), where a
    /// per-panel fit would draw the figure at about half the panel or less; [`ViewMode::PerPanel`]
    /// otherwise.
    #[default]
    Auto,
}

impl ViewMode {
    /// Every mode, in the order of the command line's help.
    pub const ALL: [ViewMode; 4] = [ViewMode::Shared, ViewMode::PerPanel, ViewMode::Follow, ViewMode::Auto];

    /// The command-line name: `shared`, `per-panel`, `follow` or `auto`.
    pub fn name(self) -> &'static str {
        match self {
            ViewMode::Shared => "shared",
            ViewMode::PerPanel => "per-panel",
            ViewMode::Follow => "follow",
            ViewMode::Auto => "auto",
        }
    }
}

impl std::fmt::Display for ViewMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ViewMode {
    type Err = VizError;

    fn from_str(s: &str) -> Result<ViewMode, VizError> {
        ViewMode::ALL.into_iter().find(|mode| mode.name() == s).ok_or_else(|| {
            VizError::option("ViewMode", format!("'{s}' is not shared, per-panel, follow or auto"))
        })
    }
}

/// The framing of one panel: its fit and, when it follows its root, the centre subtracted in each frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelView {
    mode: ViewMode,
    fit: ViewFit,
    /// The smoothed root (y-up frame) of frames `first_frame..first_frame + track.len()`; empty unless
    /// the mode is [`ViewMode::Follow`].
    track: Vec<[f64; 3]>,
    first_frame: usize,
}

impl PanelView {
    /// The mode this panel was drawn with: [`ViewMode::Shared`], [`ViewMode::PerPanel`] or
    /// [`ViewMode::Follow`] ([`ViewMode::Auto`] resolved).
    pub fn mode(&self) -> ViewMode {
        self.mode
    }

    /// The fit (for [`ViewMode::Follow`], of the positions relative to the followed centre).
    pub fn fit(&self) -> &ViewFit {
        &self.fit
    }

    /// The point (y-up frame) that the camera follows in `frame` (clamped to the panel's frames), or
    /// `None` when the panel does not follow its root.
    pub fn followed_centre(&self, frame: usize) -> Option<[f64; 3]> {
        let last = self.track.len().checked_sub(1)?;
        Some(self.track[frame.saturating_sub(self.first_frame).min(last)])
    }

    /// The pixel position (within the panel's area) of a data point in `frame`, or `None` when it is
    /// not finite or behind the eye.
    pub fn project(&self, p: [f32; 3], frame: usize) -> Option<[f32; 2]> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let q = self.fit.camera().up.to_y_up(p);
        match self.followed_centre(frame) {
            None => self.fit.project_y_up(q),
            Some(c) => self.fit.project_y_up([q[0] - c[0], q[1] - c[1], q[2] - c[2]]),
        }
    }

    /// The largest |x| and |y| of the points of `panel` over `frames` in the fit's unit projection (data
    /// units at the centre's depth, relative to the centre): how far the figure reaches from the middle
    /// of its panel at the fitted camera angle.
    pub(crate) fn unit_half_extent(&self, panel: &Panel<'_>, frames: &Range<usize>) -> [f64; 2] {
        let mut reach = [0.0f64; 2];
        for frame in shown_frames(panel, frames) {
            for joint_idx in 0..panel.skeleton().n_joints() {
                let Some(p) = panel.joint(frame, joint_idx) else { continue };
                let mut q = self.fit.camera().up.to_y_up(p);
                if let Some(c) = self.followed_centre(frame) {
                    q = [q[0] - c[0], q[1] - c[1], q[2] - c[2]];
                }
                if let Some([u, v]) = self.fit.unit_projection_y_up(q) {
                    reach = [reach[0].max(u.abs()), reach[1].max(v.abs())];
                }
            }
        }
        reach
    }
}

/// The framing of every panel of a picture.
#[derive(Clone, Debug, PartialEq)]
pub struct Framing {
    panels: Vec<PanelView>,
}

impl Framing {
    /// Frames `panels` over `frames` with `camera` in `mode`, each panel's area `width` x `height`
    /// pixels with `margin` pixels free on each side. A panel shorter than the frames is fitted to the
    /// frames it shows (its last one past its end); a panel with no finite joint in them gets the shared
    /// fit. Fails when no panel has a finite joint.
    pub fn new(
        camera: Camera,
        mode: ViewMode,
        panels: &[Panel<'_>],
        frames: Range<usize>,
        width: f64,
        height: f64,
        margin: f64,
    ) -> Result<Framing, VizError> {
        let shared = ViewFit::fit(camera, panels, frames.clone(), width, height, margin)?;
        let shared_view =
            || PanelView { mode: ViewMode::Shared, fit: shared.clone(), track: Vec::new(), first_frame: 0 };
        let mut views = Vec::with_capacity(panels.len());
        for panel in panels {
            let shown = shown_frames(panel, &frames);
            let mode = match mode {
                ViewMode::Auto => auto_mode(panel, shown.clone()),
                other => other,
            };
            let view = match mode {
                ViewMode::Shared | ViewMode::Auto => None,
                ViewMode::PerPanel => ViewFit::fit_points(
                    camera,
                    || y_up_points(panel, camera, shown.clone()),
                    width,
                    height,
                    margin,
                )?
                .map(|fit| PanelView {
                    mode,
                    fit,
                    track: Vec::new(),
                    first_frame: shown.start,
                }),
                ViewMode::Follow => {
                    match smoothed_root(panel, shown.clone(), FOLLOW_HALF_WINDOW, camera.up) {
                        None => None,
                        Some(track) => {
                            let relative = || {
                                shown.clone().flat_map(|frame| {
                                    let c = track[frame - shown.start];
                                    (0..panel.skeleton().n_joints()).filter_map(move |joint_idx| {
                                        let q = camera.up.to_y_up(panel.joint(frame, joint_idx)?);
                                        Some([q[0] - c[0], q[1] - c[1], q[2] - c[2]])
                                    })
                                })
                            };
                            ViewFit::fit_points(camera, relative, width, height, margin)?
                                .map(|fit| PanelView { mode, fit, track, first_frame: shown.start })
                        }
                    }
                }
            };
            views.push(view.unwrap_or_else(shared_view));
        }
        Ok(Framing { panels: views })
    }

    /// The framing of panel `panel_idx`.
    ///
    /// # Panics
    /// If `panel_idx` is not below the number of panels.
    pub fn panel(&self, panel_idx: usize) -> &PanelView {
        &self.panels[panel_idx]
    }

    /// Every panel's framing, in panel order.
    pub fn panels(&self) -> &[PanelView] {
        &self.panels
    }
}

/// The frames of `frames` that `panel` shows: its own frames in the range, or its last frame when the
/// range starts past its end (a shorter panel holds its last frame).
fn shown_frames(panel: &Panel<'_>, frames: &Range<usize>) -> Range<usize> {
    let last = panel.n_frames() - 1;
    let start = frames.start.min(last);
    start..frames.end.min(panel.n_frames()).max(start + 1)
}

/// The finite joints of `frames` in the y-up frame.
fn y_up_points<'a>(
    panel: &'a Panel<'_>,
    camera: Camera,
    frames: Range<usize>,
) -> impl Iterator<Item = [f64; 3]> + 'a {
    frames.flat_map(move |frame| {
        (0..panel.skeleton().n_joints())
            .filter_map(move |joint_idx| panel.joint(frame, joint_idx).map(|p| camera.up.to_y_up(p)))
    })
}

/// The joint a panel follows: the root of a skeleton built from parents, otherwise its centre joint.
pub fn root_joint(panel: &Panel<'_>) -> usize {
    let skeleton = panel.skeleton();
    skeleton
        .parents()
        .and_then(|parents| parents.iter().position(Option::is_none))
        .unwrap_or_else(|| skeleton.centre())
}

/// The root position (data frame, not y-up) of each frame of `frames`: the root joint, or the mean of
/// the finite joints when it is missing, or `None` when no joint of the frame is finite.
fn raw_root(panel: &Panel<'_>, frames: Range<usize>) -> Vec<Option<[f64; 3]>> {
    let root = root_joint(panel);
    frames
        .map(|frame| {
            if let Some(p) = panel.joint(frame, root) {
                return Some(p.map(f64::from));
            }
            let (mut sum, mut n) = ([0.0f64; 3], 0usize);
            for p in (0..panel.skeleton().n_joints()).filter_map(|j| panel.joint(frame, j)) {
                (0..3).for_each(|c| sum[c] += f64::from(p[c]));
                n += 1;
            }
            (n > 0).then(|| sum.map(|s| s / n as f64))
        })
        .collect()
}

/// The followed centre of each frame of `frames` in the y-up frame of `up`: the root (frames without any finite
/// joint take the nearest frame's), averaged over the frames within `half_window` each side (a
/// symmetric window, so the first and last frames are the root itself).
/// `None` when no frame has a finite joint.
fn smoothed_root(
    panel: &Panel<'_>,
    frames: Range<usize>,
    half_window: usize,
    up: UpAxis,
) -> Option<Vec<[f64; 3]>> {
    let raw = raw_root(panel, frames);
    let first = raw.iter().position(Option::is_some)?;
    // Fill the gaps: forward from the first finite frame, then the leading frames from it.
    let mut filled = Vec::with_capacity(raw.len());
    let mut last = raw[first].expect("found above");
    for r in &raw {
        if let Some(r) = r {
            last = *r;
        }
        filled.push(last);
    }
    let first_value = raw[first].expect("found above");
    filled[..first].fill(first_value);
    let points: Vec<[f64; 3]> =
        filled.iter().map(|p| up.to_y_up([p[0] as f32, p[1] as f32, p[2] as f32])).collect();
    // Prefix sums for the moving average.
    let mut prefix = vec![[0.0f64; 3]; points.len() + 1];
    for (k, p) in points.iter().enumerate() {
        prefix[k + 1] = std::array::from_fn(|c| prefix[k][c] + p[c]);
    }
    let n = points.len();
    Some(
        (0..n)
            .map(|k| {
                // A symmetric window, narrower near the ends: no lag behind a steady walk.
                let h = half_window.min(k).min(n - 1 - k);
                let (lo, hi) = (k - h, k + h + 1);
                std::array::from_fn(|c| (prefix[hi][c] - prefix[lo][c]) / (hi - lo) as f64)
            })
            .collect(),
    )
}

/// The mode [`ViewMode::Auto`] picks for `panel` over `frames`.
fn auto_mode(panel: &Panel<'_>, frames: Range<usize>) -> ViewMode {
    let travel = root_travel(panel, frames.clone());
    let size = figure_size(panel, frames);
    if travel > AUTO_TRAVEL_RATIO * size { ViewMode::Follow } else { ViewMode::PerPanel }
}

/// The diagonal of the bounding box of the root over `frames` (data units).
pub fn root_travel(panel: &Panel<'_>, frames: Range<usize>) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in raw_root(panel, frames).into_iter().flatten() {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    if !lo[0].is_finite() {
        return 0.0;
    }
    (0..3).map(|c| (hi[c] - lo[c]).powi(2)).sum::<f64>().sqrt()
}

/// The figure's size: the median over `frames` of the largest side of each frame's bounding box (data
/// units; about the height of a standing figure). Zero when no joint is finite.
pub fn figure_size(panel: &Panel<'_>, frames: Range<usize>) -> f64 {
    let mut sizes: Vec<f64> = frames
        .filter_map(|frame| {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for p in (0..panel.skeleton().n_joints()).filter_map(|j| panel.joint(frame, j)) {
                for c in 0..3 {
                    lo[c] = lo[c].min(f64::from(p[c]));
                    hi[c] = hi[c].max(f64::from(p[c]));
                }
            }
            lo[0].is_finite().then(|| (0..3).map(|c| hi[c] - lo[c]).fold(0.0, f64::max))
        })
        .collect();
    if sizes.is_empty() {
        return 0.0;
    }
    sizes.sort_by(f64::total_cmp);
    sizes[sizes.len() / 2]
}
