// SPDX-License-Identifier: GPL-3.0-or-later
//! Large work buffers kept between calls, for the hot paths that allocate per solve.
//!
//! glibc hands a freed multi-megabyte buffer back to the kernel (an `mmap`ed chunk, or the top
//! of the heap once it exceeds the trim threshold). The next call then faults its fresh
//! buffers in again page by page, and every unmap costs a TLB shoot-down on all cores. On a
//! 90k-vertex smoothing step that was ~4,600 page faults and a third of its time
//! (40 → 27 ms with glibc's trimming disabled). A global allocator that keeps memory
//! (mimalloc) fixed it too, but made faer's factorisations 1.5–2× slower, so the keeping is
//! scoped to the buffers that need it: CG's work vectors, the smoothing system's values and
//! right-hand sides.
//!
//! [`take_vec3`] / [`take_f64`] return a zeroed `Vec` of the asked length, re-using a kept one
//! when there is one (a fresh one is reserved fallibly: [`crate::util::out_of_memory`] instead
//! of an abort); [`keep_vec3`] / [`keep_f64`] hand a buffer back. Small buffers are not
//! kept (malloc serves those from its heap), and each pool keeps at most [`KEEP_BYTES`], so a
//! session that smoothed a huge mesh holds at most that much afterwards.

use std::sync::Mutex;

use crate::error::Result;
use crate::geometry::Vec3;
use crate::util::out_of_memory;

/// Bytes kept per pool (one for `f64`, one for `Vec3`) between calls.
pub const KEEP_BYTES: usize = 64 << 20;
/// Buffers smaller than this are dropped, not kept.
const MIN_BYTES: usize = 128 << 10;
/// Buffers kept per pool.
const MAX_BUFFERS: usize = 8;

struct Pool<T> {
    bufs: Mutex<Vec<Vec<T>>>,
}

impl<T: Copy + Default + bytemuck::Zeroable> Pool<T> {
    const fn new() -> Pool<T> {
        Pool { bufs: Mutex::new(Vec::new()) }
    }

    fn take(&self, n: usize, what: &str) -> Result<Vec<T>> {
        let kept = {
            let mut bufs = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
            // The smallest kept buffer that fits (growing a smaller one would copy it).
            let fit = (0..bufs.len()).filter(|&i| bufs[i].capacity() >= n).min_by_key(|&i| bufs[i].capacity());
            fit.map(|i| bufs.swap_remove(i))
        };
        // A fresh buffer is allocated zeroed (calloc): pages straight from the kernel are not
        // zeroed a second time (at 1.4M vertices the smoothing system's 103 MB of values are
        // above the kept budget, so every call makes them afresh).
        let Some(mut v) = kept else {
            return crate::util::try_zeroed(n, what);
        };
        v.clear();
        if v.capacity() < n {
            v.try_reserve_exact(n).map_err(|_| out_of_memory(n.saturating_mul(std::mem::size_of::<T>()), what))?;
        }
        v.resize(n, T::default());
        Ok(v)
    }

    fn keep(&self, v: Vec<T>) {
        let bytes = |v: &Vec<T>| v.capacity() * std::mem::size_of::<T>();
        if bytes(&v) < MIN_BYTES || bytes(&v) > KEEP_BYTES {
            return;
        }
        let mut bufs = self.bufs.lock().unwrap_or_else(|e| e.into_inner());
        bufs.push(v);
        // Over budget: drop the smallest buffers first.
        bufs.sort_unstable_by_key(|b| std::cmp::Reverse(b.capacity()));
        let mut total = 0;
        let keep = bufs
            .iter()
            .take(MAX_BUFFERS)
            .take_while(|b| {
                total += bytes(b);
                total <= KEEP_BYTES
            })
            .count();
        bufs.truncate(keep);
    }
}

static F64: Pool<f64> = Pool::new();
static VEC3: Pool<Vec3> = Pool::new();

/// `n` zeros, in a kept buffer when there is one; `what` names the buffer in the
/// [`out_of_memory`] error of a failed allocation.
pub fn take_f64(n: usize, what: &str) -> Result<Vec<f64>> {
    F64.take(n, what)
}

/// `n` zero points, in a kept buffer when there is one (see [`take_f64`]).
pub fn take_vec3(n: usize, what: &str) -> Result<Vec<Vec3>> {
    VEC3.take(n, what)
}

/// Keeps `v`'s memory for a later [`take_f64`].
pub fn keep_f64(v: Vec<f64>) {
    F64.keep(v)
}

/// Keeps `v`'s memory for a later [`take_vec3`].
pub fn keep_vec3(v: Vec<Vec3>) {
    VEC3.keep(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taken_buffers_are_zeroed_and_reused() {
        let pool: Pool<f64> = Pool::new();
        let mut v = pool.take(100_000, "a test buffer").unwrap();
        assert!(v.iter().all(|&x| x == 0.0));
        v.iter_mut().for_each(|x| *x = f64::NAN);
        let ptr = v.as_ptr();
        pool.keep(v);
        let w = pool.take(50_000, "a test buffer").unwrap();
        assert_eq!(w.as_ptr(), ptr, "the kept buffer is re-used");
        assert_eq!(w.len(), 50_000);
        assert!(w.iter().all(|&x| x == 0.0), "a re-used buffer comes back zeroed");
    }

    #[test]
    fn an_impossible_buffer_is_an_error_naming_it_not_an_abort() {
        // More than the address space: `Vec::resize` would abort ("capacity overflow").
        match take_vec3(usize::MAX / 8, "the test's work vector") {
            Err(crate::error::Error::InvalidMesh(msg)) => assert!(msg.contains("the test's work vector"), "{msg}"),
            other => panic!("expected an out-of-memory error, got {:?}", other.map(|v| v.len())),
        }
        // The pool still hands out buffers afterwards.
        assert_eq!(take_f64(10, "a small buffer").unwrap(), vec![0.0; 10]);
    }

    #[test]
    fn keeps_at_most_the_budget() {
        let pool: Pool<f64> = Pool::new();
        let big = KEEP_BYTES / 8 / 3 + 1; // three of these exceed the budget
        for _ in 0..3 {
            pool.keep(vec![0.0; big]);
        }
        let kept: usize = pool.bufs.lock().unwrap().iter().map(|b| b.capacity() * 8).sum();
        assert!(kept <= KEEP_BYTES, "kept {kept} bytes");
        assert_eq!(pool.bufs.lock().unwrap().len(), 2);
        pool.keep(vec![0.0; 10]); // small buffers are not kept
        assert_eq!(pool.bufs.lock().unwrap().len(), 2);
    }
}
