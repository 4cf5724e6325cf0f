//! Skeleton motion data for csgn-rs.
//!
//! - [`synth`]: the embedded synthetic NTU-25 action dataset, generated on the fly from a seed.
//! - [`ntu`]: the NTU RGB+D `.skeleton` parser, sample names, splits, main-body selection.
//! - [`stgcn`]: ST-GCN's preprocessed `.npy`/`.pkl` files (memory-mapped) and the directory import.
//! - [`npy`]: `.npy` read/streamed write/memory map and `(names, labels)` pickles.
//! - [`ntu25`]: the NTU RGB+D joint order, names and parents.
//! - [`bvh`]: BVH motion capture: parse, forward kinematics, quaternions, write, skeleton graph.
//! - [`bvh_convert`]: a folder of BVH files as y-up training clips `(N, 3, T, V)` with their skeleton.
//! - [`preprocess`]: outlier removal, Savitzky-Golay and median filters (scipy-exact), normalisation
//!   into `[-1, 1]` and back, cropping, padding, resampling.
//! - [`loader`]: the dataset abstraction over all sources: seeded shuffling, batching, crops,
//!   padding or skipping, rayon decoding, and the generator/classifier split rule.
//! - [`geom`]: rotations, quaternions and Euler angles.
//! - [`inspect`]: what a data file holds, as the text report of `csgn data inspect`.
//!
//! ```
//! use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
//! let generator = SynthGenerator::new(SynthConfig::default(), 42);
//! let clip = generator.clip_of(SynthAction::Wave, 0, 90);
//! assert_eq!(clip.data.shape(), &[3, 90, 25]); // (C, T, V), metres
//! assert_eq!(clip.label, SynthAction::Wave.label());
//! ```

pub mod bvh;
pub mod bvh_convert;
pub mod error;
pub mod geom;
pub mod inspect;
pub mod loader;
pub mod npy;
pub mod ntu;
pub mod ntu25;
pub mod preprocess;
pub mod stgcn;
pub mod synth;

pub use error::{DataError, Result};
