//! Sparse symmetric linear algebra on faer: the matrices and solvers every algorithm shares.
//!
//! * [`SymMatrix`] — a symmetric matrix in full CSC storage (= CSR), sorted, on a shared
//!   pattern; built from a Laplacian's [`Pattern`] (`D + s·C` systems) or from triplets.
//! * [`Cholesky`] — sparse `LLᵀ` (faer, AMD ordering). The symbolic analysis depends on the
//!   pattern only and is kept: [`Cholesky::refactor`] redoes just the numeric part (faer's
//!   `Llt::try_new_with_symbolic`), which is what iterations, contraction steps and brush
//!   dabs need.
//! * [`pcg`] — Jacobi-preconditioned conjugate gradients on three right-hand sides at once,
//!   parallel mat-vecs; cheaper than a factorisation for mild, well-conditioned systems
//!   (`I + λL` with moderate λ), and memory-light.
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

/// Outcome of [`pcg`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcgReport {
    pub iterations: usize,
    /// Largest relative residual `‖b − A x‖ / ‖b‖` over the three columns.
    pub relative_residual: f64,
}

/// Jacobi-preconditioned CG for `A X = B` (three columns), starting from the given `x`.
///
/// `A` must be symmetric positive definite with a positive diagonal. Stops when every column's
/// relative residual is below `tol`; fails with [`Error::Solver`] after `max_iter`.
pub fn pcg(a: &SymMatrix, b: &[Vec3], x: &mut [Vec3], tol: f64, max_iter: usize) -> Result<PcgReport> {
    let n = a.n();
    let inv_d: Vec<f64> = a.diagonal().iter().map(|&d| if d > 0.0 { 1.0 / d } else { 1.0 }).collect();
    let mut r = vec![[0.0; 3]; n];
    a.mul_points(x, &mut r);
    r.par_iter_mut().zip(b.par_iter()).for_each(|(ri, bi)| *ri = [bi[0] - ri[0], bi[1] - ri[1], bi[2] - ri[2]]);
    let bnorm = col_norms(b);
    let target: [f64; 3] = std::array::from_fn(|k| tol * bnorm[k].max(f64::MIN_POSITIVE));
    let mut z: Vec<Vec3> = r.par_iter().zip(inv_d.par_iter()).map(|(ri, d)| [ri[0] * d, ri[1] * d, ri[2] * d]).collect();
    let mut p = z.clone();
    let mut rz = col_dots(&r, &z);
    let mut q = vec![[0.0; 3]; n];
    let mut it = 0;
    loop {
        let rn = col_norms(&r);
        if (0..3).all(|k| rn[k] <= target[k]) {
            let rel = (0..3).map(|k| if bnorm[k] > 0.0 { rn[k] / bnorm[k] } else { rn[k] }).fold(0.0, f64::max);
            return Ok(PcgReport { iterations: it, relative_residual: rel });
        }
        if it >= max_iter {
            return Err(Error::solver(format!(
                "conjugate gradients did not converge in {max_iter} iterations (relative residual {:.1e})",
                (0..3).map(|k| rn[k] / bnorm[k].max(f64::MIN_POSITIVE)).fold(0.0, f64::max)
            )));
        }
        a.mul_points(&p, &mut q);
        let pq = col_dots(&p, &q);
        let alpha: [f64; 3] = std::array::from_fn(|k| if pq[k] > 0.0 { rz[k] / pq[k] } else { 0.0 });
        if (0..3).any(|k| !alpha[k].is_finite() || pq[k] < 0.0) {
            return Err(Error::solver("conjugate gradients broke down: the system is not positive definite"));
        }
        x.par_iter_mut()
            .zip(r.par_iter_mut())
            .zip(p.par_iter().zip(q.par_iter()))
            .for_each(|((xi, ri), (pi, qi))| {
                for k in 0..3 {
                    xi[k] += alpha[k] * pi[k];
                    ri[k] -= alpha[k] * qi[k];
                }
            });
        z.par_iter_mut().zip(r.par_iter()).zip(inv_d.par_iter()).for_each(|((zi, ri), d)| *zi = [ri[0] * d, ri[1] * d, ri[2] * d]);
        let rz_new = col_dots(&r, &z);
        let beta: [f64; 3] = std::array::from_fn(|k| if rz[k] != 0.0 { rz_new[k] / rz[k] } else { 0.0 });
        rz = rz_new;
        p.par_iter_mut().zip(z.par_iter()).for_each(|(pi, zi)| {
            for k in 0..3 {
                pi[k] = zi[k] + beta[k] * pi[k];
            }
        });
        it += 1;
    }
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
