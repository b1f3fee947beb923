// SPDX-License-Identifier: GPL-3.0-or-later
//! Jacobi-preconditioned conjugate gradients on three right-hand sides at once.
//!
//! For mild, well-conditioned SPD systems (`I + λL` with moderate λ: a smoothing step, a brush
//! dab at low strength) CG is cheaper than a factorisation and needs no memory beyond four
//! point fields. Each iteration makes two fused passes over the rows (see [`pcg`]): on big
//! meshes every pass is a trip through memory, which matters more than flops. Its work
//! vectors are kept between calls ([`crate::scratch`]).

use rayon::prelude::*;

use super::sym::{SymMatrix, ROWS_PER_TASK};
use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::util::try_collect;

/// When [`pcg`] stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PcgStop {
    /// Every row's Jacobi-scaled residual `|r_i| / A_ii` — the correction Jacobi would apply to
    /// that unknown, in the unknowns' own units — is at most this. For the SPD systems of
    /// implicit Laplacian steps, `(S − |λ|C)`, the error is then at most about `(1 + |λ|)`
    /// times it. Robust where a norm-wise test is not: rows with a tiny vertex weight have a
    /// huge diagonal and would dominate `‖b‖`, stopping CG before the rows that matter moved.
    JacobiCorrection(f64),
    /// `‖b − A x‖ / ‖b‖` at most this, per column.
    RelativeResidual(f64),
}

/// Options of [`pcg`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcgOptions {
    pub stop: PcgStop,
    pub max_iter: usize,
    /// Run the row passes on rayon's pool. Hand-offs to the pool cost tens of microseconds
    /// from a foreign thread (Blender's), so small systems are faster on the calling thread.
    pub parallel: bool,
}

impl PcgOptions {
    /// Parallel above this many rows.
    pub const PARALLEL_ROWS: usize = 20_000;

    /// `stop` with `max_iter`, parallel when the system has more than [`Self::PARALLEL_ROWS`] rows.
    pub fn new(stop: PcgStop, max_iter: usize, rows: usize) -> PcgOptions {
        PcgOptions { stop, max_iter, parallel: rows > Self::PARALLEL_ROWS }
    }
}

/// Outcome of [`pcg`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcgReport {
    pub iterations: usize,
    /// Largest `|r_i| / A_ii` at the end.
    pub jacobi_correction: f64,
    /// Largest relative residual `‖b − A x‖ / ‖b‖` over the three columns at the end.
    pub relative_residual: f64,
}

/// `pcg`'s four work vectors (r, z, p, q), zeroed, kept between calls ([`crate::scratch`]):
/// handed back on drop, whatever the exit path.
struct PcgWork {
    v: [Vec<Vec3>; 4],
}

impl PcgWork {
    fn take(n: usize) -> Result<PcgWork> {
        let mut work = PcgWork { v: Default::default() };
        for v in &mut work.v {
            *v = crate::scratch::take_vec3(n, "a conjugate-gradient work vector")?;
        }
        Ok(work)
    }
}

impl Drop for PcgWork {
    fn drop(&mut self) {
        self.v.iter_mut().for_each(|v| crate::scratch::keep_vec3(std::mem::take(v)));
    }
}

/// Jacobi-preconditioned CG for `A X = B` (three columns), warm-started at the given `x`.
///
/// Deterministic: the sums of a pass are made per fixed chunk of rows and added in chunk order
/// on the calling thread, so the result does not depend on how rayon splits the work nor on the
/// thread count (a rayon `reduce` associates them as the work was stolen, which changed the last
/// bits of a 1.4M-vertex smoothing from run to run).
///
/// `A` must be symmetric positive definite with a positive diagonal. Each iteration makes
/// two fused passes over the rows — `x += αp, r −= αq, z = D⁻¹r` with `rᵀz` and the largest
/// Jacobi correction; then `p = z + βp` and `q = A p = A z + βq` (the recurrence of
/// Chronopoulos & Gear, so `p` needs no pass of its own) with `pᵀq` — which matters more than
/// flops on big meshes, where every pass is a trip through memory. Fails with
/// [`Error::Solver`] on breakdown (not positive definite) or after `max_iter` iterations.
pub fn pcg(a: &SymMatrix, b: &[Vec3], x: &mut [Vec3], opts: PcgOptions) -> Result<PcgReport> {
    const CHUNK: usize = 4096;
    let n = x.len();
    let p = &*a.pattern;
    let v = &a.values;
    let inv_d =
        try_collect(p.diag.iter().map(|&d| if v[d as usize] > 0.0 { 1.0 / v[d as usize] } else { 1.0 }), "the Jacobi preconditioner")?;
    let row = |r: usize, x: &[Vec3]| a.row_points(r, x);
    let add3 = |s: [f64; 3], t: [f64; 3]| [s[0] + t[0], s[1] + t[1], s[2] + t[2]];
    let mul3 = |s: Vec3, t: Vec3| [s[0] * t[0], s[1] * t[1], s[2] * t[2]];
    let bn = if opts.parallel {
        col_norms(b)
    } else {
        let d = b.iter().fold([0.0; 3], |s, x| add3(s, mul3(*x, *x)));
        [d[0].sqrt(), d[1].sqrt(), d[2].sqrt()]
    };
    // ‖r‖² is only needed every iteration for the norm-wise test.
    let track_rr = matches!(opts.stop, PcgStop::RelativeResidual(_));
    let done = |zmax: f64, rr: [f64; 3]| -> bool {
        match opts.stop {
            PcgStop::JacobiCorrection(t) => zmax <= t,
            PcgStop::RelativeResidual(t) => (0..3).all(|k| rr[k].sqrt() <= t * bn[k].max(f64::MIN_POSITIVE)),
        }
    };
    let report = |it: usize, zmax: f64, rr: [f64; 3]| PcgReport {
        iterations: it,
        jacobi_correction: zmax,
        relative_residual: (0..3).map(|k| rr[k].sqrt() / bn[k].max(f64::MIN_POSITIVE)).fold(0.0, f64::max),
    };
    // Per-chunk sums of the row passes: rᵀz, ‖r‖², max |z|; `accumulate` adds one row.
    type Sums = ([f64; 3], [f64; 3], f64);
    const NO_SUMS: Sums = ([0.0; 3], [0.0; 3], 0.0);
    let merge = |a: Sums, b: Sums| -> Sums { (add3(a.0, b.0), add3(a.1, b.1), a.2.max(b.2)) };
    let accumulate = |acc: &mut Sums, r: Vec3, z: Vec3, with_rr: bool| {
        acc.0 = add3(acc.0, mul3(z, r));
        if with_rr {
            acc.1 = add3(acc.1, mul3(r, r));
        }
        acc.2 = acc.2.max(z[0].abs()).max(z[1].abs()).max(z[2].abs());
    };
    let mut work = PcgWork::take(n)?;
    let [r, z, pd, q] = &mut work.v;
    // r = b − A x, z = D⁻¹ r (all row-local, so chunks write disjoint ranges).
    {
        let xs = &*x;
        let init = |rs: &mut [Vec3], zs: &mut [Vec3], base: usize| -> Sums {
            let mut acc = NO_SUMS;
            for k in 0..rs.len() {
                let i = base + k;
                let ax = row(i, xs);
                rs[k] = [b[i][0] - ax[0], b[i][1] - ax[1], b[i][2] - ax[2]];
                zs[k] = [rs[k][0] * inv_d[i], rs[k][1] * inv_d[i], rs[k][2] * inv_d[i]];
                accumulate(&mut acc, rs[k], zs[k], true);
            }
            acc
        };
        let (rz, rr, zm) = if opts.parallel {
            r.par_chunks_mut(CHUNK)
                .zip(z.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, (rs, zs))| init(rs, zs, c * CHUNK))
                .collect::<Vec<_>>()
                .into_iter()
                .fold(NO_SUMS, merge)
        } else {
            init(r, z, 0)
        };
        if done(zm, rr) {
            return Ok(report(0, zm, rr));
        }
        let mut rz = rz;
        // p = z + βp and q = A p = A z + β q in one pass (q's recurrence spares the separate
        // update of p before the mat-vec); returns pᵀq. With β = 0 it starts the iteration.
        let step_pq = |pd: &mut [Vec3], q: &mut [Vec3], z: &[Vec3], beta: [f64; 3]| -> [f64; 3] {
            let one = |ps: &mut [Vec3], qs: &mut [Vec3], base: usize| -> [f64; 3] {
                let mut s = [0.0; 3];
                for k in 0..ps.len() {
                    let i = base + k;
                    let az = row(i, z);
                    for c in 0..3 {
                        ps[k][c] = z[i][c] + beta[c] * ps[k][c];
                        qs[k][c] = az[c] + beta[c] * qs[k][c];
                    }
                    s = add3(s, mul3(ps[k], qs[k]));
                }
                s
            };
            if opts.parallel {
                pd.par_chunks_mut(CHUNK)
                    .zip(q.par_chunks_mut(CHUNK))
                    .enumerate()
                    .map(|(c, (ps, qs))| one(ps, qs, c * CHUNK))
                    .collect::<Vec<_>>()
                    .into_iter()
                    .fold([0.0; 3], add3)
            } else {
                one(pd, q, 0)
            }
        };
        let mut pq = step_pq(pd, q, z, [0.0; 3]);
        for it in 1..=opts.max_iter {
            let alpha: [f64; 3] = std::array::from_fn(|k| if pq[k] > 0.0 { rz[k] / pq[k] } else { 0.0 });
            if (0..3).any(|k| !alpha[k].is_finite() || pq[k] < 0.0) {
                return Err(Error::solver("conjugate gradients broke down: the system is not positive definite"));
            }
            // x += αp, r −= αq, z = D⁻¹r; rᵀz, ‖r‖² (if tracked), max |z|.
            let upd = |xs: &mut [Vec3], rs: &mut [Vec3], zs: &mut [Vec3], base: usize| -> Sums {
                let mut acc = NO_SUMS;
                for k in 0..xs.len() {
                    let i = base + k;
                    for c in 0..3 {
                        xs[k][c] += alpha[c] * pd[i][c];
                        rs[k][c] -= alpha[c] * q[i][c];
                        zs[k][c] = rs[k][c] * inv_d[i];
                    }
                    accumulate(&mut acc, rs[k], zs[k], track_rr);
                }
                acc
            };
            let (rz_new, rr, zm) = if opts.parallel {
                x.par_chunks_mut(CHUNK)
                    .zip(r.par_chunks_mut(CHUNK))
                    .zip(z.par_chunks_mut(CHUNK))
                    .enumerate()
                    .map(|(c, ((xs, rs), zs))| upd(xs, rs, zs, c * CHUNK))
                    .collect::<Vec<_>>()
                    .into_iter()
                    .fold(NO_SUMS, merge)
            } else {
                upd(x, r, z, 0)
            };
            if done(zm, rr) {
                let rr = if track_rr { rr } else { r.iter().fold([0.0; 3], |s, x| add3(s, mul3(*x, *x))) };
                return Ok(report(it, zm, rr));
            }
            let beta: [f64; 3] = std::array::from_fn(|k| if rz[k] != 0.0 { rz_new[k] / rz[k] } else { 0.0 });
            rz = rz_new;
            pq = step_pq(pd, q, z, beta);
        }
    }
    Err(Error::solver(format!("conjugate gradients did not converge in {} iterations", opts.max_iter)))
}

/// Column dot products, summed in fixed chunks added in chunk order (deterministic, see
/// [`pcg`]).
fn col_dots(a: &[Vec3], b: &[Vec3]) -> [f64; 3] {
    let add = |s: [f64; 3], t: [f64; 3]| [s[0] + t[0], s[1] + t[1], s[2] + t[2]];
    let parts: Vec<[f64; 3]> = a
        .par_chunks(ROWS_PER_TASK)
        .zip(b.par_chunks(ROWS_PER_TASK))
        .map(|(xs, ys)| xs.iter().zip(ys).fold([0.0; 3], |s, (x, y)| add(s, [x[0] * y[0], x[1] * y[1], x[2] * y[2]])))
        .collect();
    parts.into_iter().fold([0.0; 3], add)
}

fn col_norms(a: &[Vec3]) -> [f64; 3] {
    let d = col_dots(a, a);
    [d[0].sqrt(), d[1].sqrt(), d[2].sqrt()]
}
