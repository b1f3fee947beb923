// SPDX-License-Identifier: GPL-3.0-or-later
//! Small helpers every layer shares: fallible allocation of buffers sized by the input,
//! disjoint mutable parts of a slice for parallel workers, and the one CPU-feature dispatch of
//! the crate.
//!
//! # Fallible allocation
//!
//! Rust's `Vec` aborts the process when an allocation fails ("memory allocation of N bytes
//! failed", SIGABRT) — in Blender that is the whole session lost. Every buffer whose size comes
//! from the input (per vertex, per corner, per face, per matrix entry) is therefore allocated
//! through [`try_with_capacity`] / [`try_vec`] / [`try_collect`], which turn a failed
//! `try_reserve_exact` into an [`Error::InvalidMesh`] naming the buffer and its size ("not
//! enough memory for the vertex → corner map (240.0 MB): the mesh is too large for this
//! machine"). Buffers of a fixed or tiny size (a face's corners, per-thread scratch of bounded
//! size, error messages) keep plain `Vec`s. The cost is nil: `try_vec` writes its fill value
//! where `vec![0; n]` could hand out zeroed pages, but those pages are written by the algorithm
//! anyway — smoothing 3 iterations, a deform bind + solve and a Laplacian on a 9.6k-vertex mixed
//! sphere, single-threaded under callgrind: 1 891 222 216 instructions before, 1 888 895 695
//! after (2026-12-18), same results bit for bit.
//!
//! What is not made fallible here, and why:
//! * faer's internals. `solve/cholesky.rs` reserves the numeric factor's values with
//!   `try_reserve_exact` and its workspace with `MemBuffer::try_new`, and faer's symbolic
//!   analysis returns its own out-of-memory error (mapped to `Error::Solver`); what faer
//!   allocates inside those calls (elimination trees, supernode structure, its sort buffers)
//!   goes through faer's own allocation, which we cannot change from outside. The dense
//!   right-hand sides of faer's solves (`Cholesky::solve_points` without the supernodal
//!   sweeps, `Cholesky::solve`, `LeastSquares::solve_points`) are made by `solve::try_mat`
//!   (`Mat::try_reserve`), their workspaces by `MemBuffer::try_new`;
//! * rayon's temporary buffers (`par_sort`, unindexed `collect`), and numpy's output arrays
//!   (numpy raises `MemoryError` itself);
//! * rayon's unindexed collects in deform's bind (the local step's rest edge weights `nb_w`,
//!   a `flat_map_iter`, and `tangent_frames`' `unzip`), like the rayon buffers above;
//! * not converted yet (issue 15, item 1; each as large as a buffer converted before it, so a
//!   mesh that does not fit fails earlier, fallibly, in practice):
//!   - the supernodal sweeps' per-task `Scratch` (the largest supernode's rows and columns,
//!     three points each; one per worker and solve);
//!   - a few lists of at most `#anchors` or a neighbourhood's size: the Kabsch fit's members in
//!     `deform/guidance.rs`, the followers' layers and neighbour lists in
//!     `deform/components.rs`, the per-column lists of `normal_eq::restricted_product`;
//!   - `spectrum::cg_iterations` / `jacobi_condition` (four vectors of the block's size, only
//!     where `Solver::Auto` asks; the caller caches it in a `OnceLock`, which has no fallible
//!     initialiser on stable);
//!   - growth beyond the reserved size: deform's followers' source list (their placed
//!     neighbours, pushed layer by layer), the surgery's edge queue (reserved for `3n`, grows
//!     on bumps), the skeleton's boundary loops and the refinement's cut map (`HashMap`s), the
//!     brush's `EnhanceBrush::free_vertices` outside a stroke, and the per-column vectors of
//!     `SymPattern::from_pairs` and `SquarePlan::new` (each a vertex's neighbourhood; their
//!     outer arrays are fallible);
//!   - buffers a fraction of the input's size: the fixed-order dot products' chunk sums
//!     (1 per 8192 entries) and the parallel blocks' bounds (1 per 1024–4096 rows).
//!
//! # SIMD dispatch
//!
//! The hot kernels (the supernodal triangular sweeps in [`crate::solve`], the batched polar
//! decomposition in [`crate::geometry`]) are plain scalar loops over fixed-size lanes that the
//! compiler vectorises. They are compiled several times — for AVX-512, for AVX2 + FMA and for
//! the baseline target — and [`dispatch`] picks the best version the running CPU supports
//! (`is_x86_feature_detected!` caches its answer, so a call costs one relaxed load). A kernel is
//! a value implementing [`Kernel`] whose [`Kernel::run`] is `#[inline(always)]`, so its body is
//! generated inside each `#[target_feature]` wrapper; this is the pattern of the `pulp` crate
//! (`Arch::dispatch` with a `WithSimd` value) that faer uses. We do not depend on `pulp` for it:
//! the kernels use no SIMD types, only the dispatch, and pulp's AVX-512 level needs its
//! `x86-v4` feature, which needs a newer Rust than this crate's minimum (1.80). Nothing else in
//! the crate may test CPU features.
//!
//! The versions compute the same floating-point operations in the same order (Rust never
//! contracts `a * b + c` into an FMA on its own), so results are bit-identical on every CPU.

use crate::error::{Error, Result};

/// The error of a failed allocation of `bytes` bytes for `what` (a phrase such as
/// "the vertex → corner map").
pub fn out_of_memory(bytes: usize, what: &str) -> Error {
    Error::mesh(format!("not enough memory for {what} ({:.1} MB): the mesh is too large for this machine", bytes as f64 / 1e6))
}

/// An empty `Vec` with room for `len` items, or [`out_of_memory`] instead of an abort.
pub fn try_with_capacity<T>(len: usize, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| out_of_memory(len.saturating_mul(std::mem::size_of::<T>()), what))?;
    Ok(v)
}

/// `vec![value; len]`, or [`out_of_memory`] instead of an abort.
pub fn try_vec<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(len, what)?;
    v.resize(len, value);
    Ok(v)
}

/// `len` zeros (`vec![0; len]`), or [`out_of_memory`] instead of an abort. Allocated zeroed
/// (`calloc`): fresh pages from the kernel are already zero, so a big buffer that is about to be
/// overwritten is not written twice — first by a `memset`, then by its owner (issue 23: the
/// pattern's arrays and maps, ~6 % of a 90k-vertex smoothing set-up's instructions).
pub fn try_zeroed<T: bytemuck::Zeroable>(len: usize, what: &str) -> Result<Vec<T>> {
    let size = std::mem::size_of::<T>();
    if len == 0 || size == 0 {
        let mut v = try_with_capacity(len, what)?;
        v.resize_with(len, T::zeroed);
        return Ok(v);
    }
    let layout = std::alloc::Layout::array::<T>(len).map_err(|_| out_of_memory(len.saturating_mul(size), what))?;
    // SAFETY: the layout has a non-zero size (len > 0, size > 0).
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<T>();
    if ptr.is_null() {
        return Err(out_of_memory(layout.size(), what));
    }
    // SAFETY: `ptr` comes from the global allocator with the layout of `[T; len]` (so capacity
    // `len` matches it), and all-zero bytes are a valid `T` (`Zeroable`), so all `len` items
    // are initialised.
    Ok(unsafe { Vec::from_raw_parts(ptr, len, len) })
}

/// `iter.collect::<Vec<_>>()` for an iterator of known length, or [`out_of_memory`].
pub fn try_collect<T>(iter: impl ExactSizeIterator<Item = T>, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(iter.len(), what)?;
    v.extend(iter);
    Ok(v)
}

/// A parallel `collect` into a buffer reserved up front, or [`out_of_memory`] (rayon's own
/// `collect` reserves infallibly; with the room already there it allocates nothing).
pub fn try_par_collect<T: Send>(iter: impl rayon::iter::IndexedParallelIterator<Item = T>, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(iter.len(), what)?;
    iter.collect_into_vec(&mut v);
    Ok(v)
}

/// `slice.to_vec()`, or [`out_of_memory`].
pub fn try_to_vec<T: Clone>(slice: &[T], what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(slice.len(), what)?;
    v.extend_from_slice(slice);
    Ok(v)
}

/// Splits `slice` into the consecutive parts `bounds[k]..bounds[k + 1]` (bounds start at 0 and
/// end at `slice.len()`), so that parallel workers get disjoint mutable parts without unsafe code.
pub(crate) fn split_mut_at<'s, T>(slice: &'s mut [T], bounds: &[usize]) -> Vec<&'s mut [T]> {
    let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
    let mut rest = slice;
    for w in bounds.windows(2) {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        parts.push(head);
        rest = tail;
    }
    parts
}

/// A kernel [`dispatch`] runs with the best instruction set available. Implement
/// [`Kernel::run`] as `#[inline(always)]`: its body is then compiled for each instruction set.
pub(crate) trait Kernel {
    type Output;
    fn run(self) -> Self::Output;
}

/// Runs `k` compiled for AVX-512, for AVX2 + FMA, or for the baseline, whichever is the best
/// the CPU supports (see the module documentation).
#[inline]
pub(crate) fn dispatch<K: Kernel>(k: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports the features the function is compiled for.
            return unsafe { run_avx512(k) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: as above.
            return unsafe { run_avx2(k) };
        }
    }
    k.run()
}

/// The instruction set [`dispatch`] runs the kernels with on this CPU: `"avx512"`, `"avx2+fma"`
/// or `"baseline"` (any CPU that is not x86-64, or an x86-64 without AVX2). For reports and for
/// the platform check (`examples/platform_check.rs`); the choice itself is made in [`dispatch`].
pub fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return "avx2+fma";
        }
    }
    "baseline"
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn run_avx512<K: Kernel>(k: K) -> K::Output {
    k.run()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<K: Kernel>(k: K) -> K::Output {
    k.run()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impossible_allocation_is_an_error_naming_the_buffer() {
        let e = try_vec(usize::MAX / 16, 0u64, "the test buffer").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("not enough memory for the test buffer ("), "{msg}");
        assert!(matches!(e, Error::InvalidMesh(_)));
        assert_eq!(try_vec(3, 7u8, "x").unwrap(), vec![7, 7, 7]);
        assert_eq!(try_zeroed::<u32>(3, "x").unwrap(), vec![0, 0, 0]);
        assert_eq!(try_zeroed::<[f64; 3]>(0, "x").unwrap(), Vec::<[f64; 3]>::new());
        let big = try_zeroed::<f64>(1 << 20, "x").unwrap();
        assert!(big.len() == 1 << 20 && big.capacity() == 1 << 20 && big.iter().all(|&x| x == 0.0));
        let e = try_zeroed::<u64>(usize::MAX / 16, "the test buffer").unwrap_err();
        assert!(e.to_string().starts_with("not enough memory for the test buffer ("), "{e}");
        assert_eq!(try_collect([1, 2].into_iter(), "x").unwrap(), vec![1, 2]);
        use rayon::prelude::*;
        assert_eq!(try_par_collect((0..5).into_par_iter().map(|i| i * 2), "x").unwrap(), vec![0, 2, 4, 6, 8]);
    }

    #[test]
    fn parts_are_the_bounded_ranges() {
        let mut v: Vec<u32> = (0..10).collect();
        let parts = split_mut_at(&mut v, &[0, 3, 3, 10]);
        assert_eq!(parts.len(), 3);
        assert_eq!(&*parts[0], &[0, 1, 2]);
        assert!(parts[1].is_empty());
        assert_eq!(parts[2].len(), 7);
    }

    #[test]
    fn simd_level_names_what_the_cpu_has() {
        let level = simd_level();
        #[cfg(target_arch = "x86_64")]
        assert_eq!(level == "avx512", std::arch::is_x86_feature_detected!("avx512f"));
        assert!(["avx512", "avx2+fma", "baseline"].contains(&level), "{level}");
    }

    #[test]
    fn dispatch_runs_the_kernel() {
        struct Sum<'a>(&'a [f64]);
        impl Kernel for Sum<'_> {
            type Output = f64;
            #[inline(always)]
            fn run(self) -> f64 {
                self.0.iter().sum()
            }
        }
        assert_eq!(dispatch(Sum(&[1.0, 2.0, 3.5])), 6.5);
    }
}
