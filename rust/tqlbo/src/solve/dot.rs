// SPDX-License-Identifier: GPL-3.0-or-later
//! Deterministic dot products: summed in fixed chunks, in a fixed order, so that the result
//! does not depend on how rayon splits the work (a plain parallel `sum` does, in the last
//! bits). Deform's cold solves and the skeleton's contraction are bit-identical on every call
//! and for every thread count.

use rayon::prelude::*;

use crate::geometry::Vec3;

/// Entries per chunk of [`det_dot`]: one chunk is one rayon task; the chunk sums are added in
/// chunk order on the calling thread.
const DOT_CHUNK: usize = 8192;

/// `a · b`, summed in fixed chunks (see the module docs).
pub fn det_dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let parts: Vec<f64> =
        a.par_chunks(DOT_CHUNK).zip(b.par_chunks(DOT_CHUNK)).map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum()).collect();
    parts.iter().sum()
}

/// `Σᵢ aᵢ · bᵢ` over two point fields (the Frobenius product of two `n × 3` matrices), summed
/// in fixed chunks of points (see the module docs).
pub fn det_dot_points(a: &[Vec3], b: &[Vec3]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    const POINTS: usize = DOT_CHUNK / 3;
    let parts: Vec<f64> = a
        .par_chunks(POINTS)
        .zip(b.par_chunks(POINTS))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p[0] * q[0] + p[1] * q[1] + p[2] * q[2]).sum())
        .collect();
    parts.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_do_not_depend_on_the_thread_count() {
        let n = 100_003;
        let a: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.5).collect();
        let b: Vec<f64> = (0..n).map(|i| ((i * 104_729) % 997) as f64 * 1e-2 + 1e-9).collect();
        let pa: Vec<Vec3> = a.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let pb: Vec<Vec3> = b.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let (d1, p1) = one.install(|| (det_dot(&a, &b), det_dot_points(&pa, &pb)));
        let many = rayon::ThreadPoolBuilder::new().num_threads(7).build().unwrap();
        let (d7, p7) = many.install(|| (det_dot(&a, &b), det_dot_points(&pa, &pb)));
        assert_eq!(d1.to_bits(), d7.to_bits());
        assert_eq!(p1.to_bits(), p7.to_bits());
        // And they are the dot products (to rounding).
        let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((d1 - exact).abs() <= 1e-12 * exact.abs());
        let exact_p: f64 = pa.iter().zip(&pb).map(|(x, y)| x[0] * y[0] + x[1] * y[1] + x[2] * y[2]).sum();
        assert!((p1 - exact_p).abs() <= 1e-12 * exact_p.abs());
    }
}
