//! Skeleton motion data for csgn-rs.
//!
//! - [`synth`]: the embedded synthetic NTU-25 action dataset, generated on the fly from a seed.
//! - [`ntu25`]: the NTU RGB+D joint order, names and parents.
//! - [`bvh`]: BVH motion capture: parse, forward kinematics, quaternions, write, skeleton graph.
//! - [`geom`]: rotations, quaternions and Euler angles.
//!
//! ```
//! use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
//! let generator = SynthGenerator::new(SynthConfig::default(), 42);
//! let clip = generator.clip_of(SynthAction::Wave, 0, 90);
//! assert_eq!(clip.data.shape(), &[3, 90, 25]); // (C, T, V), metres
//! assert_eq!(clip.label, SynthAction::Wave.label());
//! ```

pub mod bvh;
pub mod error;
pub mod geom;
pub mod ntu25;
pub mod synth;

pub use error::{DataError, Result};
