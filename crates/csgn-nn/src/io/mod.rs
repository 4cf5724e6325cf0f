//! File input and output: named arrays as NumPy `.npz` archives.

pub mod npz;

pub use npz::{NpzArray, NpzBundle, NpzElement, NpzError};
