// SPDX-License-Identifier: GPL-3.0-or-later
//! Cheap spectral estimates of SPD systems, to choose between CG and a factorisation.
//!
//! Jacobi-preconditioned CG needs about `½ √κ ln(2/tol)` iterations, κ the condition number of
//! `D⁻¹A` (`D` the diagonal); a sparse Cholesky costs a super-linear factorisation whatever κ.
//! [`cg_iterations`] gives that estimate from Gershgorin's bound when every row is diagonally
//! dominant, otherwise from [`jacobi_condition`]'s ten mat-vecs. The smoothing solver's `Auto`
//! choice compares it with a measured cost model of the factorisation.

use rayon::prelude::*;

use super::sym::SymMatrix;

/// Estimated CG iterations for `A` with Jacobi preconditioning to a relative accuracy `tol`:
/// `½ √κ ln(2/tol)`, κ the
/// condition number of `D⁻¹A`. Gershgorin bounds κ when every row is diagonally dominant. The
/// negative cotangent weights of obtuse corners leave some rows not dominant — on real quad
/// meshes, whose TQLBO rows include both diagonals, most of them once |λ| > 1 — and the bound
/// then says nothing; κ is estimated instead ([`jacobi_condition`]).
pub fn cg_iterations(a: &SymMatrix, tol: f64) -> usize {
    let p = &*a.pattern;
    // The rows' Gershgorin ratios in parallel (a max, so the result does not depend on the
    // split; issue 23: this serial loop was a fifth of the smoothing call's serial work at 90k).
    // A row that is not dominant enough (or NaN) gives `None` and the mat-vec estimate.
    let ratio = |i: usize| -> Option<f64> {
        let d = p.diag[i] as usize;
        let dgl = a.values[d];
        let lo = p.col_ptr[i] as usize;
        let row = &a.values[lo..p.col_ptr[i + 1] as usize];
        // The same sum in the same order as over `lo..hi` without `d`, one bounds check per row.
        let off: f64 = row.iter().enumerate().filter(|&(k, _)| lo + k != d).map(|(_, v)| v.abs()).sum();
        let t = off / dgl;
        (t < 0.99).then(|| (1.0 + t) / (1.0 - t))
    };
    let worst = if p.n >= 20_000 {
        (0..p.n).into_par_iter().with_min_len(4096).map(ratio).try_reduce(|| 1.0f64, |x, y| Some(x.max(y)))
    } else {
        // Small systems on the calling thread (no rayon call).
        (0..p.n).map(ratio).try_fold(1.0f64, |x, y| y.map(|y| x.max(y)))
    };
    let kappa = match worst {
        Some(k) => k.max(1.0),
        None => jacobi_condition(a),
    };
    (0.5 * kappa.sqrt() * (2.0 / tol).ln()).ceil() as usize
}

/// κ(D⁻¹A) estimated from both ends of the spectrum: λ_min by the Rayleigh quotient of the
/// constant vector (the smoothest mode, the one a diffusion step damps least — exact for a
/// normalized step on a whole mesh, where the constant is the eigenvector), λ_max by eight power
/// iterations from a fixed pseudo-random start (a lower bound). Checked against scipy's `eigsh`
/// on the camel and the sword for λ = 1 … 100: λ_min exact, κ within 13 % (low). Costs ten
/// mat-vecs, about one CG iteration's worth of three.
pub fn jacobi_condition(a: &SymMatrix) -> f64 {
    let n = a.n();
    let d: Vec<f64> = a.pattern.diag.iter().map(|&e| a.values[e as usize]).collect();
    let mut y = vec![0.0; n];
    a.mul(&vec![1.0; n], &mut y);
    let lmin = y.iter().sum::<f64>() / d.iter().sum::<f64>();
    // Deterministic ±1 start (a multiplicative hash of the index).
    let mut x: Vec<f64> = (0..n).map(|i| if (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 63 == 0 { 1.0 } else { -1.0 }).collect();
    let mut lmax: f64 = 0.0;
    for _ in 0..8 {
        a.mul(&x, &mut y);
        // Fixed-chunk sums (deterministic: the estimate picks the solver).
        let xay = super::dot::det_dot(&x, &y);
        let xd: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a * b).collect();
        let xdx = super::dot::det_dot(&x, &xd);
        lmax = lmax.max(xay / xdx);
        let scale = y.iter().zip(&d).map(|(v, di)| (v / di).abs()).fold(0.0, f64::max);
        if !(scale > 0.0 && scale.is_finite()) {
            break;
        }
        x.par_iter_mut().zip(&y).zip(&d).for_each(|((xi, v), di)| *xi = v / di / scale);
    }
    if lmin > 0.0 && lmax.is_finite() {
        (lmax / lmin).max(1.0)
    } else {
        1e12
    }
}
