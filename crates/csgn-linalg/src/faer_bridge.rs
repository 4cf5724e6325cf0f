//! Zero-copy views between ndarray and faer. This is the only place in the workspace with `unsafe`.
#![allow(unsafe_code)]

use faer::{MatMut, MatRef};
use ndarray::{ArrayView2, ArrayViewMut2};

/// Element types the engine multiplies: `f32` (training) and `f64` (gradient checks, GP, metrics).
pub trait Element:
    faer::traits::RealField + ndarray::LinalgScalar + Copy + Send + Sync + std::fmt::Debug + 'static
{
}
impl Element for f32 {}
impl Element for f64 {}

/// How many rayon threads a product may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Threading {
    /// One thread.
    Sequential,
    /// The current rayon pool.
    Rayon,
}

/// Products below this many multiply-adds run on one thread: spawning costs more than it saves.
pub(crate) const PARALLEL_FLOP_THRESHOLD: usize = 1 << 18;

pub(crate) fn par_for(threading: Threading) -> faer::Par {
    match threading {
        Threading::Sequential => faer::Par::Seq,
        Threading::Rayon => {
            let n = rayon::current_num_threads();
            if n <= 1 { faer::Par::Seq } else { faer::Par::rayon(n) }
        }
    }
}

pub(crate) fn as_faer<'a, T>(a: &'a ArrayView2<'a, T>) -> MatRef<'a, T> {
    let (rows, cols) = a.dim();
    let strides = a.strides();
    // SAFETY: the pointer, dimensions and element strides come from a live ndarray view that outlives
    // the returned reference; faer reads exactly the elements the view describes.
    unsafe { MatRef::from_raw_parts(a.as_ptr(), rows, cols, strides[0], strides[1]) }
}

pub(crate) fn as_faer_mut<'a, T>(a: &'a mut ArrayViewMut2<'a, T>) -> MatMut<'a, T> {
    let (rows, cols) = a.dim();
    let strides = [a.strides()[0], a.strides()[1]];
    // SAFETY: as above, and the view is borrowed mutably for the lifetime of the result, so nothing else
    // can alias it. ndarray views never have overlapping elements when they are mutable.
    unsafe { MatMut::from_raw_parts_mut(a.as_mut_ptr(), rows, cols, strides[0], strides[1]) }
}
