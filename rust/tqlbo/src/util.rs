// SPDX-License-Identifier: GPL-3.0-or-later
//! Small helpers every layer shares: disjoint mutable parts of a slice for parallel workers,
//! and the one CPU-feature dispatch of the crate.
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
    fn parts_are_the_bounded_ranges() {
        let mut v: Vec<u32> = (0..10).collect();
        let parts = split_mut_at(&mut v, &[0, 3, 3, 10]);
        assert_eq!(parts.len(), 3);
        assert_eq!(&*parts[0], &[0, 1, 2]);
        assert!(parts[1].is_empty());
        assert_eq!(parts[2].len(), 7);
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
