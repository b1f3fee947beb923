// SPDX-License-Identifier: GPL-3.0-or-later
//! Sparse symmetric linear algebra on faer: the matrices and solvers every algorithm shares.
//!
//! * [`SymMatrix`] — a symmetric matrix in full CSC storage (= CSR), sorted, on a shared
//!   pattern; built from a Laplacian's [`Pattern`] (`D + s·C` systems) or from triplets.
//! * [`Cholesky`] — sparse `LLᵀ` (faer, AMD ordering). The symbolic analysis depends on the
//!   pattern only and is kept: [`Cholesky::refactor`] redoes just the numeric part (faer's
//!   `Llt::try_new_with_symbolic`), which is what iterations, contraction steps and brush
//!   dabs need.
//! * [`pcg`] — Jacobi-preconditioned conjugate gradients on three right-hand sides at once,
//!   two fused row passes per iteration, parallel for big systems; cheaper than a
//!   factorisation for mild, well-conditioned systems (`I + λL` with moderate λ), memory-light.
//!   Its work vectors are kept between calls ([`crate::scratch`]).
//! * [`SquarePlan`] — `Cᵀ diag(d) C` for least-squares normal equations, with the product's
//!   pattern computed once.
//!
//! Every function returns [`Error::Solver`] instead of panicking when the system is singular,
//! indefinite or does not converge.

use std::sync::Arc;

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Mat, Side};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::operators::Pattern;

/// Rows per parallel task in mat-vecs.
const ROWS_PER_TASK: usize = 1024;

/// Structure of a symmetric sparse matrix: CSC with sorted row indices per column (equal to
/// its CSR), every stored entry explicit (both triangles), diagonal present.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SymPattern {
    pub n: usize,
    pub col_ptr: Vec<u32>,
    pub row_idx: Vec<u32>,
    /// Position of the diagonal entry of each column.
    pub diag: Vec<u32>,
}

impl SymPattern {
    /// The pattern of a Laplacian.
    pub fn from_laplacian(p: &Pattern) -> SymPattern {
        SymPattern { n: p.n(), col_ptr: p.row_ptr().to_vec(), row_idx: p.col_idx().to_vec(), diag: p.diag().to_vec() }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Position of entry `(i, j)`, if stored.
    #[inline]
    pub fn find(&self, i: usize, j: usize) -> Option<usize> {
        let (s, e) = (self.col_ptr[j] as usize, self.col_ptr[j + 1] as usize);
        self.row_idx[s..e].binary_search(&(i as u32)).ok().map(|k| s + k)
    }

    /// Builds a pattern from `(i, j)` pairs (both orders are added; diagonal always present)
    /// and returns, for each input pair, the positions of `(i, j)` and `(j, i)`.
    pub fn from_pairs(n: usize, pairs: &[(u32, u32)]) -> (SymPattern, Vec<[u32; 2]>) {
        let mut cols: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (j, c) in cols.iter_mut().enumerate() {
            c.push(j as u32);
        }
        for &(i, j) in pairs {
            cols[j as usize].push(i);
            cols[i as usize].push(j);
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0u32);
        let mut row_idx = Vec::new();
        let mut diag = Vec::with_capacity(n);
        for (j, mut c) in cols.into_iter().enumerate() {
            c.sort_unstable();
            c.dedup();
            let base = row_idx.len();
            diag.push((base + c.binary_search(&(j as u32)).unwrap()) as u32);
            row_idx.extend_from_slice(&c);
            col_ptr.push(row_idx.len() as u32);
        }
        let pat = SymPattern { n, col_ptr, row_idx, diag };
        let pos = pairs
            .iter()
            .map(|&(i, j)| [pat.find(i as usize, j as usize).unwrap() as u32, pat.find(j as usize, i as usize).unwrap() as u32])
            .collect();
        (pat, pos)
    }
}

/// A symmetric matrix on a shared [`SymPattern`].
#[derive(Debug, Clone)]
pub struct SymMatrix {
    pub pattern: Arc<SymPattern>,
    pub values: Vec<f64>,
}

impl SymMatrix {
    /// Zero matrix on `pattern`.
    pub fn zeros(pattern: Arc<SymPattern>) -> SymMatrix {
        let nnz = pattern.nnz();
        SymMatrix { pattern, values: vec![0.0; nnz] }
    }

    /// `n`.
    pub fn n(&self) -> usize {
        self.pattern.n
    }

    /// faer view (CSC; full storage, so either side can be used).
    pub fn as_faer(&self) -> SparseColMatRef<'_, u32, f64> {
        let p = &*self.pattern;
        // SAFETY-free: the checked constructor validates the invariants once per call; it is
        // linear and negligible next to a factorisation.
        let sym = SymbolicSparseColMatRef::new_checked(p.n, p.n, &p.col_ptr, None, &p.row_idx);
        SparseColMatRef::new(sym, &self.values)
    }

    /// Diagonal entries.
    pub fn diagonal(&self) -> Vec<f64> {
        self.pattern.diag.iter().map(|&d| self.values[d as usize]).collect()
    }

    /// Adds `v` to the diagonal entry of row `i`.
    #[inline]
    pub fn add_diag(&mut self, i: usize, v: f64) {
        let d = self.pattern.diag[i] as usize;
        self.values[d] += v;
    }

    /// `Y = A X` for point fields.
    pub fn mul_points(&self, x: &[Vec3], y: &mut [Vec3]) {
        let p = &*self.pattern;
        let v = &self.values;
        y.par_iter_mut().enumerate().with_min_len(ROWS_PER_TASK).for_each(|(r, yr)| {
            let mut s = [0.0; 3];
            for e in p.col_ptr[r] as usize..p.col_ptr[r + 1] as usize {
                let xc = x[p.row_idx[e] as usize];
                let a = v[e];
                s[0] += a * xc[0];
                s[1] += a * xc[1];
                s[2] += a * xc[2];
            }
            *yr = s;
        });
    }

    /// `y = A x` for a scalar field.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        let p = &*self.pattern;
        let v = &self.values;
        y.par_iter_mut().enumerate().with_min_len(ROWS_PER_TASK).for_each(|(r, yr)| {
            let mut s = 0.0;
            for e in p.col_ptr[r] as usize..p.col_ptr[r + 1] as usize {
                s += v[e] * x[p.row_idx[e] as usize];
            }
            *yr = s;
        });
    }
}

/// Sparse Cholesky `A = LLᵀ` with the symbolic analysis kept for refactorisation.
#[derive(Debug, Clone)]
pub struct Cholesky {
    symbolic: SymbolicLlt<u32>,
    llt: Llt<u32, f64>,
    pattern: Arc<SymPattern>,
}

impl Cholesky {
    /// Symbolic analysis (AMD ordering, elimination tree) of a pattern.
    pub fn analyse(a: &SymMatrix) -> Result<SymbolicLlt<u32>> {
        SymbolicLlt::try_new(a.as_faer().symbolic(), Side::Lower)
            .map_err(|e| Error::solver(format!("sparse Cholesky analysis failed: {e:?}")))
    }

    /// Analyses and factors `a` (symmetric positive definite).
    pub fn new(a: &SymMatrix) -> Result<Cholesky> {
        let symbolic = Self::analyse(a)?;
        Self::with_symbolic(symbolic, a)
    }

    /// Factors `a` re-using a symbolic analysis of its pattern.
    pub fn with_symbolic(symbolic: SymbolicLlt<u32>, a: &SymMatrix) -> Result<Cholesky> {
        let llt = numeric(&symbolic, a)?;
        Ok(Cholesky { symbolic, llt, pattern: a.pattern.clone() })
    }

    /// Numeric refactorisation of a matrix with the same pattern.
    pub fn refactor(&mut self, a: &SymMatrix) -> Result<()> {
        if !Arc::ptr_eq(&self.pattern, &a.pattern) && *self.pattern != *a.pattern {
            return Err(Error::solver("refactor: the matrix pattern changed since the analysis"));
        }
        self.llt = numeric(&self.symbolic, a)?;
        Ok(())
    }

    /// The kept symbolic analysis.
    pub fn symbolic(&self) -> &SymbolicLlt<u32> {
        &self.symbolic
    }

    /// Solves `A X = B` for a point field, in place.
    pub fn solve_points(&self, b: &mut [Vec3]) {
        let n = b.len();
        let mut m = Mat::<f64>::from_fn(n, 3, |i, k| b[i][k]);
        self.llt.solve_in_place(m.as_mut());
        for (i, bi) in b.iter_mut().enumerate() {
            *bi = [m[(i, 0)], m[(i, 1)], m[(i, 2)]];
        }
    }

    /// Solves `A x = b` in place.
    pub fn solve(&self, b: &mut [f64]) {
        let n = b.len();
        let mut m = Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
        self.llt.solve_in_place(m.as_mut());
        for (i, bi) in b.iter_mut().enumerate() {
            *bi = m[(i, 0)];
        }
    }
}

fn numeric(symbolic: &SymbolicLlt<u32>, a: &SymMatrix) -> Result<Llt<u32, f64>> {
    Llt::try_new_with_symbolic(symbolic.clone(), a.as_faer(), Side::Lower).map_err(|e| {
        Error::solver(format!(
            "the system matrix is not positive definite (sparse Cholesky failed: {e:?}); \
             the mesh may be degenerate or the parameters extreme"
        ))
    })
}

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
    fn take(n: usize) -> PcgWork {
        PcgWork { v: std::array::from_fn(|_| crate::scratch::take_vec3(n)) }
    }
}

impl Drop for PcgWork {
    fn drop(&mut self) {
        self.v.iter_mut().for_each(|v| crate::scratch::keep_vec3(std::mem::take(v)));
    }
}

/// Jacobi-preconditioned CG for `A X = B` (three columns), warm-started at the given `x`.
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
    let inv_d: Vec<f64> = p.diag.iter().map(|&d| if v[d as usize] > 0.0 { 1.0 / v[d as usize] } else { 1.0 }).collect();
    let row = |r: usize, x: &[Vec3]| -> Vec3 {
        let mut s = [0.0; 3];
        for e in p.col_ptr[r] as usize..p.col_ptr[r + 1] as usize {
            let xc = x[p.row_idx[e] as usize];
            let w = v[e];
            s[0] += w * xc[0];
            s[1] += w * xc[1];
            s[2] += w * xc[2];
        }
        s
    };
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
    let mut work = PcgWork::take(n);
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
                .reduce(|| NO_SUMS, merge)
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
                    .reduce(|| [0.0; 3], add3)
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
                    .reduce(|| NO_SUMS, merge)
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

fn col_dots(a: &[Vec3], b: &[Vec3]) -> [f64; 3] {
    a.par_iter()
        .zip(b.par_iter())
        .with_min_len(ROWS_PER_TASK)
        .map(|(x, y)| [x[0] * y[0], x[1] * y[1], x[2] * y[2]])
        .reduce(|| [0.0; 3], |s, t| [s[0] + t[0], s[1] + t[1], s[2] + t[2]])
}

fn col_norms(a: &[Vec3]) -> [f64; 3] {
    let d = col_dots(a, a);
    [d[0].sqrt(), d[1].sqrt(), d[2].sqrt()]
}

/// `Cᵀ diag(d) C` for a symmetric `C` on a fixed pattern: the normal-equation block of the
/// least-squares rows `√d_k · C_k·` (Laplacian rows in deformation and contraction). The
/// product's pattern (the 2-ring) is computed once; [`SquarePlan::compute`] only fills values.
#[derive(Debug, Clone)]
pub struct SquarePlan {
    c: Arc<SymPattern>,
    pub product: Arc<SymPattern>,
}

impl SquarePlan {
    /// Plans `Cᵀ D C` for matrices on `c`.
    pub fn new(c: Arc<SymPattern>) -> SquarePlan {
        let n = c.n;
        let rows: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut cols = Vec::new();
                for e in c.col_ptr[i] as usize..c.col_ptr[i + 1] as usize {
                    let k = c.row_idx[e] as usize;
                    cols.extend_from_slice(&c.row_idx[c.col_ptr[k] as usize..c.col_ptr[k + 1] as usize]);
                }
                cols.push(i as u32);
                cols.sort_unstable();
                cols.dedup();
                cols
            })
            .collect();
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0u32);
        let mut total = 0usize;
        for r in &rows {
            total += r.len();
            col_ptr.push(total as u32);
        }
        let mut row_idx = Vec::with_capacity(total);
        let mut diag = Vec::with_capacity(n);
        for (i, r) in rows.into_iter().enumerate() {
            diag.push((row_idx.len() + r.binary_search(&(i as u32)).unwrap()) as u32);
            row_idx.extend(r);
        }
        SquarePlan { c, product: Arc::new(SymPattern { n, col_ptr, row_idx, diag }) }
    }

    /// Writes `Cᵀ diag(d) C` (`d = None`: identity) into `out` (pattern `self.product`).
    pub fn compute(&self, c_values: &[f64], d: Option<&[f64]>, out: &mut [f64]) {
        let c = &*self.c;
        let pr = &*self.product;
        let bounds: Vec<usize> = (0..=pr.n.div_ceil(ROWS_PER_TASK)).map(|b| pr.col_ptr[(b * ROWS_PER_TASK).min(pr.n)] as usize).collect();
        crate::operators::pattern::split_mut_at(out, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
            let e0 = bounds[b];
            for i in b * ROWS_PER_TASK..((b + 1) * ROWS_PER_TASK).min(pr.n) {
                let (s, t) = (pr.col_ptr[i] as usize, pr.col_ptr[i + 1] as usize);
                part[s - e0..t - e0].iter_mut().for_each(|v| *v = 0.0);
                let row = &pr.row_idx[s..t];
                for e in c.col_ptr[i] as usize..c.col_ptr[i + 1] as usize {
                    let k = c.row_idx[e] as usize;
                    let cik = c_values[e] * d.map_or(1.0, |d| d[k]);
                    for f in c.col_ptr[k] as usize..c.col_ptr[k + 1] as usize {
                        let j = c.row_idx[f];
                        let pos = row.binary_search(&j).unwrap();
                        part[s - e0 + pos] += cik * c_values[f];
                    }
                }
            }
        });
    }
}
