//! Reuse of large value buffers.
//!
//! A training step allocates and frees the same large arrays over and over (activations, gradients,
//! kernel outputs). The system allocator returns blocks above its mmap threshold to the kernel on
//! every free, so each fresh array costs a page fault per 4 KiB page on first touch; on the shared
//! 2-core machine that was about a third of the ST-GCN block's CPU time. Tensor values of at least
//! [`MIN_BYTES`] are therefore handed back here when their last reference drops, and the kernels take
//! their output buffers from here.
//!
//! Buffers are matched by element type and exact length, newest first; the pool holds at most
//! [`MAX_BYTES`] and drops its oldest buffers beyond that. A taken buffer holds stale values: callers
//! either overwrite every element or ask for a zeroed one. So the pool never changes a result.
//! [`release_pooled_buffers`] frees what the pool holds (after training, before other work, say).

use std::any::{Any, TypeId};
use std::collections::VecDeque;
use std::sync::Mutex;

use ndarray::{ArcArray, ArrayD, IxDyn};

/// Buffers smaller than this (in bytes) go to the system allocator as usual.
pub(crate) const MIN_BYTES: usize = 1 << 18;

/// The most bytes the pool keeps.
pub(crate) const MAX_BYTES: usize = 1536 << 20;

struct Entry {
    type_id: TypeId,
    len: usize,
    bytes: usize,
    buffer: Box<dyn Any + Send>,
}

struct Pool {
    entries: VecDeque<Entry>,
    bytes: usize,
}

static POOL: Mutex<Pool> = Mutex::new(Pool { entries: VecDeque::new(), bytes: 0 });

fn lock() -> std::sync::MutexGuard<'static, Pool> {
    // A panic while the lock was held cannot leave the pool inconsistent in a way that matters: its
    // entries are whole buffers.
    POOL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

pub(crate) fn is_pooled<T>(len: usize) -> bool {
    len.saturating_mul(size_of::<T>()) >= MIN_BYTES
}

/// A buffer of exactly `len` elements from the pool, with stale contents, if one is there.
fn take<T: Copy + Send + 'static>(len: usize) -> Option<Vec<T>> {
    if !is_pooled::<T>(len) {
        return None;
    }
    let type_id = TypeId::of::<T>();
    let mut pool = lock();
    let position = pool.entries.iter().rposition(|e| e.type_id == type_id && e.len == len)?;
    let entry = pool.entries.remove(position)?;
    pool.bytes -= entry.bytes;
    drop(pool);
    entry.buffer.downcast::<Vec<T>>().ok().map(|b| *b)
}

/// Hands a buffer to the pool (or to the allocator, if it is small or the pool is full of newer ones).
pub(crate) fn give<T: Copy + Send + 'static>(buffer: Vec<T>) {
    let len = buffer.len();
    if !is_pooled::<T>(len) || buffer.capacity() != len {
        return;
    }
    let bytes = len * size_of::<T>();
    if bytes > MAX_BYTES {
        return;
    }
    let entry = Entry { type_id: TypeId::of::<T>(), len, bytes, buffer: Box::new(buffer) };
    let mut evicted = Vec::new();
    {
        let mut pool = lock();
        pool.bytes += bytes;
        pool.entries.push_back(entry);
        while pool.bytes > MAX_BYTES {
            let Some(old) = pool.entries.pop_front() else { break };
            pool.bytes -= old.bytes;
            evicted.push(old);
        }
    }
    // Freed outside the lock.
    drop(evicted);
}

/// Frees every pooled buffer now and returns how many bytes that released.
pub fn release_pooled_buffers() -> usize {
    let (entries, bytes) = {
        let mut pool = lock();
        let bytes = pool.bytes;
        pool.bytes = 0;
        (std::mem::take(&mut pool.entries), bytes)
    };
    drop(entries);
    bytes
}

/// The bytes the pool holds now.
pub fn pooled_bytes() -> usize {
    lock().bytes
}

/// Returns the storage of a shared array to the pool when this was its last reference and it is
/// large; otherwise just drops it.
pub(crate) fn recycle<T: Copy + Send + 'static>(value: ArcArray<T, IxDyn>) {
    if !is_pooled::<T>(value.len()) {
        return;
    }
    if let Ok(owned) = value.try_into_owned_nocopy() {
        let (buffer, offset) = owned.into_raw_vec_and_offset();
        if offset.unwrap_or(0) == 0 {
            give(buffer);
        }
    }
}

/// An array of `shape` whose every element the caller overwrites (stale values from the pool, or
/// `fill` for a fresh allocation).
pub(crate) fn for_overwrite<T: Copy + Send + 'static>(shape: &[usize], fill: T) -> ArrayD<T> {
    let len: usize = shape.iter().product();
    let buffer = take::<T>(len).unwrap_or_else(|| vec![fill; len]);
    ArrayD::from_shape_vec(IxDyn(shape), buffer).expect("buffer length is the shape's product")
}

/// An array of `shape` filled with `value`.
pub(crate) fn filled<T: Copy + Send + 'static>(shape: &[usize], value: T) -> ArrayD<T> {
    let len: usize = shape.iter().product();
    let buffer = match take::<T>(len) {
        Some(mut buffer) => {
            buffer.fill(value);
            buffer
        }
        None => vec![value; len],
    };
    ArrayD::from_shape_vec(IxDyn(shape), buffer).expect("buffer length is the shape's product")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_come_back_by_type_and_length() {
        let len = MIN_BYTES / 4 + 3;
        let mut a = vec![0.0f32; len];
        a[0] = 7.0;
        let ptr = a.as_ptr();
        give(a);
        // The same length of another type is not handed out.
        assert!(take::<u32>(len).is_none());
        let b = take::<f32>(len).expect("pooled");
        assert_eq!(b.as_ptr(), ptr);
        // Zeroed buffers are zero, whatever was in them.
        give(b);
        let z = filled::<f32>(&[len], 0.0);
        assert!(z.iter().all(|&v| v == 0.0));
        // Small buffers are not pooled.
        give(vec![1.0f64; 4]);
        assert!(take::<f64>(4).is_none());
        // Releasing empties the pool.
        give(vec![0.0f64; MIN_BYTES / 8 + 5]);
        assert!(pooled_bytes() > 0);
        release_pooled_buffers();
        assert!(take::<f64>(MIN_BYTES / 8 + 5).is_none());
    }
}
