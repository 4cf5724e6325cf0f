//! Pictures of skeleton motion for csgn-rs.
//!
//! Inputs are joint positions in data units, `(C = 3, T, V)` per sequence, with a
//! [`csgn_graph::Skeleton`] whose edges are the bones, wrapped in a labelled [`Panel`]. Non-finite
//! coordinates mark missing joints, which are not drawn. Every picture is deterministic (the same input
//! gives the same bytes) and written atomically.
//!
//! - [`gif::write_gif`]: an animated GIF of a grid of sequences, projected with a [`Camera`] (azimuth,
//!   elevation, perspective or orthographic, configurable up axis), with caps that subsample long
//!   sequences.
//! - [`strip::write_strip_png`]: frames over time, one row per sequence (the paper's Figure 6).
//! - [`html::write_player`]: one self-contained HTML page playing the sequences (play/pause, scrub,
//!   speed, drag to orbit, auto-orbit), its panels sized to the window, data embedded as JSON, no
//!   network access.
//! - [`curves::read_jsonl_series`] and [`curves::write_curves_svg`]: training curves from a JSON-lines
//!   log, one series per numeric field.
//! - [`pyramid::write_pyramid_svg`]: the graph pyramid level by level (the paper's Figure 4), with
//!   [`layout::ntu25_rest_pose_2d`] or [`layout::tree_layout`] for the vertex positions.
//!
//! Every picture frames its panels by a [`ViewMode`] (the `view` field of each options struct):
//! [`ViewMode::Shared`], one fit over every panel and frame, for comparing positions;
//! [`ViewMode::PerPanel`], each panel fitted to its own sequence; [`ViewMode::Follow`], each panel's
//! camera on its (smoothed) root joint, scaled to the figure's own extent so that a walking figure stays
//! large; and the default [`ViewMode::Auto`], follow for a panel whose root travels more than the
//! figure's size, per-panel otherwise. [`view::Framing`] is the framing itself.
//!
//! # Example
//!
//! ```
//! use csgn_graph::Skeleton;
//! use csgn_viz::gif::{GifOptions, write_gif};
//! use csgn_viz::{Camera, Panel, ViewMode};
//! use ndarray::Array3;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let skeleton = Skeleton::ntu25();
//! let rest = csgn_viz::layout::ntu25_rest_pose_2d();
//! // A 20-frame sequence: the rest pose sliding 0.4 m to the right (less than its height, so the
//! // default `ViewMode::Auto` fits the panel to the whole slide; `ViewMode::Follow` would keep it centred).
//! let positions = Array3::from_shape_fn((3, 20, 25), |(c, t, v)| match c {
//!     0 => rest[[v, 0]] + 0.02 * t as f32,
//!     1 => rest[[v, 1]],
//!     _ => 3.0,
//! });
//! let panel = Panel::new("real", positions.view(), &skeleton)?;
//! let options = GifOptions { camera: Camera::new(180.0, 0.0), panel_width: 96, panel_height: 96, ..GifOptions::default() };
//! let path = std::env::temp_dir().join("csgn_viz_doc_example.gif");
//! let report = write_gif(&path, std::slice::from_ref(&panel), &options)?;
//! assert_eq!(report.n_frames, 20);
//! let framing = csgn_viz::gif::gif_framing(&[panel], &options)?;
//! assert_eq!(framing.panel(0).mode(), ViewMode::PerPanel);
//! # std::fs::remove_file(&path)?;
//! # Ok(())
//! # }
//! ```

pub mod camera;
pub mod curves;
mod error;
pub mod gif;
pub mod html;
mod io;
pub mod layout;
mod panel;
pub mod pyramid;
mod raster;
pub mod strip;
pub mod view;

pub use camera::{Camera, Projection, UpAxis, ViewFit};
pub use error::VizError;
pub use panel::Panel;
pub use raster::{BACKGROUND, PANEL_COLOURS, Rgb, panel_colour};
pub use view::{Framing, PanelView, ViewMode};
