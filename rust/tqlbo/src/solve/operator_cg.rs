// SPDX-License-Identifier: GPL-3.0-or-later
//! Preconditioned conjugate gradients for a symmetric positive definite operator given as a
//! function, on a field of points (an `n × 3` unknown that the operator may couple across the
//! three coordinates — unlike [`super::pcg`], whose three columns are independent systems of
//! one stored matrix).
//!
//! For systems that are a cheap correction of a matrix one can factor: the skeleton's
//! plane-constrained contraction solves `A = B ⊗ I₃ − blockdiag(wᵢ nᵢnᵢᵀ)` preconditioned by
//! the Cholesky factor of `B` (see `algorithms/skeleton/contract.rs`), a handful of iterations
//! of one mat-vec and one 3-column triangular solve each instead of a `3n × 3n` factorisation.
//!
//! Every inner product is [`super::dot::det_dot_points`] (fixed chunks, fixed order), so the
//! iterates do not depend on the thread count.

use rayon::prelude::*;

use super::dot::det_dot_points;
use crate::error::Result;
use crate::geometry::{sub, Vec3};
use crate::util::{try_to_vec, try_vec};

/// Options of [`operator_cg`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorCgOptions {
    /// Converged when `‖b − A x‖ ≤ tolerance · ‖b‖` (Frobenius norms over the point field).
    pub tolerance: f64,
    /// At most this many iterations.
    pub max_iter: usize,
}

/// Why [`operator_cg`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CgStop {
    /// The relative residual reached the tolerance.
    Converged,
    /// `pᵀ A p ≤ 0` (or NaN): the operator is not positive definite to working precision, or
    /// the residual is at the level of rounding.
    Breakdown,
    /// `max_iter` iterations without reaching the tolerance.
    MaxIterations,
}

/// Outcome of [`operator_cg`]. The caller decides whether a [`CgStop::Breakdown`] or
/// [`CgStop::MaxIterations`] with a small enough residual is good enough.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorCgReport {
    pub stop: CgStop,
    pub iterations: usize,
    /// `‖b − A x‖ / ‖b‖` at the end (the recursively updated residual).
    pub relative_residual: f64,
}

/// Preconditioned CG for `A x = b`, warm-started at the given `x` (for example `M⁻¹ b`).
///
/// `apply(x, y)` writes `y = A x` (every entry of `y`); `precondition(z)` replaces `z` by
/// `M⁻¹ z` for an SPD `M ≈ A`. `A` must be symmetric positive definite. The relative
/// residual is tested before each iteration, so a warm start that already solves the system
/// returns after zero iterations.
pub fn operator_cg(
    apply: impl Fn(&[Vec3], &mut [Vec3]),
    precondition: impl Fn(&mut [Vec3]) -> Result<()>,
    b: &[Vec3],
    x: &mut [Vec3],
    opts: OperatorCgOptions,
) -> Result<OperatorCgReport> {
    let n = b.len();
    let mut r = try_vec(n, [0.0; 3], "a conjugate-gradient residual")?;
    apply(x, &mut r);
    r.par_iter_mut().zip(b.par_iter()).for_each(|(ri, bi)| *ri = sub(*bi, *ri));
    let bnorm = det_dot_points(b, b).sqrt().max(f64::MIN_POSITIVE);
    let mut z = try_to_vec(&r, "a conjugate-gradient preconditioned residual")?;
    precondition(&mut z)?;
    let mut p = try_to_vec(&z, "a conjugate-gradient search direction")?;
    let mut rz = det_dot_points(&r, &z);
    let mut q = try_vec(n, [0.0; 3], "a conjugate-gradient operator product")?;
    let mut stop = CgStop::MaxIterations;
    let mut iterations = 0;
    for it in 0..opts.max_iter {
        if det_dot_points(&r, &r).sqrt() <= opts.tolerance * bnorm {
            stop = CgStop::Converged;
            iterations = it;
            break;
        }
        apply(&p, &mut q);
        let pq = det_dot_points(&p, &q);
        #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` also catches NaN.
        if !(pq > 0.0) {
            stop = CgStop::Breakdown;
            iterations = it;
            break;
        }
        let alpha = rz / pq;
        x.par_iter_mut().zip(p.par_iter()).for_each(|(xi, pi)| *xi = [xi[0] + alpha * pi[0], xi[1] + alpha * pi[1], xi[2] + alpha * pi[2]]);
        r.par_iter_mut().zip(q.par_iter()).for_each(|(ri, qi)| *ri = [ri[0] - alpha * qi[0], ri[1] - alpha * qi[1], ri[2] - alpha * qi[2]]);
        z.copy_from_slice(&r);
        precondition(&mut z)?;
        let rz_new = det_dot_points(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut().zip(z.par_iter()).for_each(|(pi, zi)| *pi = [zi[0] + beta * pi[0], zi[1] + beta * pi[1], zi[2] + beta * pi[2]]);
        iterations = it + 1;
    }
    Ok(OperatorCgReport { stop, iterations, relative_residual: det_dot_points(&r, &r).sqrt() / bnorm })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::cholesky::tests::grid_bilaplacian;
    use crate::solve::{Cholesky, CholeskyOptions};

    /// `A = B ⊗ I₃ − blockdiag(wᵢ uᵢuᵢᵀ)` with `B` SPD and `wᵢ` below `B`'s smallest
    /// eigenvalue share: CG preconditioned by `B`'s factor solves it to the tolerance, in far
    /// fewer iterations than unknowns, and the answer satisfies the original equations.
    #[test]
    fn coupled_point_system_preconditioned_by_a_factor() {
        let mut bm = grid_bilaplacian(30);
        let n = bm.n();
        for i in 0..n {
            bm.add_diag(i, 1.0);
        }
        let w: Vec<f64> = (0..n).map(|i| 0.9 * ((i % 7) as f64) / 7.0).collect();
        let u: Vec<Vec3> = (0..n)
            .map(|i| {
                let t = i as f64 * 0.37;
                let v = [t.cos(), t.sin(), 0.5];
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                [v[0] / l, v[1] / l, v[2] / l]
            })
            .collect();
        let apply = |x: &[Vec3], y: &mut [Vec3]| {
            bm.mul_points(x, y);
            for i in 0..n {
                let c = w[i] * (u[i][0] * x[i][0] + u[i][1] * x[i][1] + u[i][2] * x[i][2]);
                for k in 0..3 {
                    y[i][k] -= c * u[i][k];
                }
            }
        };
        let truth: Vec<Vec3> = (0..n).map(|i| [(i % 5) as f64, -((i % 3) as f64), 0.25 * i as f64 / n as f64]).collect();
        let mut b = vec![[0.0; 3]; n];
        apply(&truth, &mut b);
        let chol = Cholesky::new(&bm, CholeskyOptions::default()).unwrap();
        let mut x = b.clone();
        chol.solve_points(&mut x).unwrap();
        let rep =
            operator_cg(apply, |z: &mut [Vec3]| chol.solve_points(z), &b, &mut x, OperatorCgOptions { tolerance: 1e-11, max_iter: 200 })
                .unwrap();
        assert_eq!(rep.stop, CgStop::Converged, "{rep:?}");
        assert!(rep.iterations > 0 && rep.iterations < 40, "{rep:?}");
        let err = x.iter().zip(&truth).map(|(a, t)| (0..3).map(|k| (a[k] - t[k]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
        assert!(err < 1e-8, "max error {err:.2e}");
        // A warm start at the answer returns at once.
        let mut y = x.clone();
        let again =
            operator_cg(apply, |z: &mut [Vec3]| chol.solve_points(z), &b, &mut y, OperatorCgOptions { tolerance: 1e-6, max_iter: 200 })
                .unwrap();
        assert_eq!((again.stop, again.iterations), (CgStop::Converged, 0));
        assert_eq!(x, y);
    }

    /// An indefinite operator is reported as a breakdown, not looped on.
    #[test]
    fn indefinite_operator_breaks_down() {
        let n = 10;
        let apply = |x: &[Vec3], y: &mut [Vec3]| {
            for i in 0..n {
                y[i] = [-x[i][0], -x[i][1], -x[i][2]];
            }
        };
        let b = vec![[1.0, 2.0, 3.0]; n];
        let mut x = vec![[0.0; 3]; n];
        let rep = operator_cg(apply, |_: &mut [Vec3]| Ok(()), &b, &mut x, OperatorCgOptions { tolerance: 1e-12, max_iter: 50 }).unwrap();
        assert_eq!((rep.stop, rep.iterations), (CgStop::Breakdown, 0));
        assert!((rep.relative_residual - 1.0).abs() < 1e-15);
    }
}
