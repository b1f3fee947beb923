// SPDX-License-Identifier: GPL-3.0-or-later
//! Symmetric sparse matrices: a structure ([`SymPattern`]) shared by many value arrays
//! ([`SymMatrix`]), and the mat-vecs every solver and tool uses.
//!
//! Storage: CSC with sorted row indices per column and *both* triangles stored, the diagonal
//! always present. Because the matrix is symmetric this is also its CSR form, so the same arrays
//! serve faer (which reads CSC, lower triangle) and our row-parallel mat-vecs.

use std::sync::Arc;

use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use rayon::prelude::*;

use crate::error::Result;
use crate::geometry::Vec3;
use crate::util::{split_mut_at, try_collect, try_par_collect, try_vec, try_with_capacity};

/// Rows per parallel task in mat-vecs.
pub(crate) const ROWS_PER_TASK: usize = 1024;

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
    pub fn from_pairs(n: usize, pairs: &[(u32, u32)]) -> Result<(SymPattern, Vec<[u32; 2]>)> {
        let mut cols: Vec<Vec<u32>> = try_vec(n, Vec::new(), "a sparse pattern's columns")?;
        for (j, c) in cols.iter_mut().enumerate() {
            c.push(j as u32);
        }
        for &(i, j) in pairs {
            cols[j as usize].push(i);
            cols[i as usize].push(j);
        }
        for c in &mut cols {
            c.sort_unstable();
            c.dedup();
        }
        let mut col_ptr = try_with_capacity(n + 1, "a sparse pattern's column pointers")?;
        col_ptr.push(0u32);
        let mut row_idx = try_with_capacity(cols.iter().map(Vec::len).sum(), "a sparse pattern's row indices")?;
        let mut diag = try_with_capacity(n, "a sparse pattern's diagonal")?;
        for (j, c) in cols.into_iter().enumerate() {
            let base = row_idx.len();
            diag.push((base + c.binary_search(&(j as u32)).unwrap()) as u32);
            row_idx.extend_from_slice(&c);
            col_ptr.push(row_idx.len() as u32);
        }
        let pat = SymPattern { n, col_ptr, row_idx, diag };
        let pos = try_collect(
            pairs
                .iter()
                .map(|&(i, j)| [pat.find(i as usize, j as usize).unwrap() as u32, pat.find(j as usize, i as usize).unwrap() as u32]),
            "a sparse pattern's entry positions",
        )?;
        Ok((pat, pos))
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
    pub fn zeros(pattern: Arc<SymPattern>) -> Result<SymMatrix> {
        let values = try_vec(pattern.nnz(), 0.0, "a sparse matrix's values")?;
        Ok(SymMatrix { pattern, values })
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
    pub fn diagonal(&self) -> Result<Vec<f64>> {
        crate::util::try_collect(self.pattern.diag.iter().map(|&d| self.values[d as usize]), "the diagonal")
    }

    /// Adds `v` to the diagonal entry of row `i`.
    #[inline]
    pub fn add_diag(&mut self, i: usize, v: f64) {
        let d = self.pattern.diag[i] as usize;
        self.values[d] += v;
    }

    /// `Y = A X` for point fields.
    pub fn mul_points(&self, x: &[Vec3], y: &mut [Vec3]) {
        csr_mul_points(&self.pattern.col_ptr, &self.pattern.row_idx, &self.values, x, y, ROWS_PER_TASK);
    }

    /// Row `i` of `A x` for a point field.
    #[inline]
    pub fn row_points(&self, i: usize, x: &[Vec3]) -> Vec3 {
        csr_row_points(&self.pattern.col_ptr, &self.pattern.row_idx, &self.values, i, x)
    }

    /// `y = A x` for a scalar field.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        csr_mul(&self.pattern.col_ptr, &self.pattern.row_idx, &self.values, x, y, ROWS_PER_TASK);
    }
}

/// The principal block `A_FF` of a symmetric pattern for a subset `F` of its rows, with where
/// each block entry comes from and the couplings `A_FB` to the other rows: the system of the
/// free vertices of an implicit step, whose fixed neighbours move to the right-hand side.
#[derive(Debug, Clone)]
pub struct Restriction {
    /// Pattern of the block (local indices; rows stay sorted because `F` is ascending).
    pub pattern: Arc<SymPattern>,
    /// For each block entry, its position in the full pattern.
    pub src: Vec<u32>,
    /// Couplings to the other rows: (block row, full row index, position in the full pattern).
    pub coupling: Vec<(u32, u32, u32)>,
}

impl Restriction {
    /// Restricts the pattern `(rp, ci)` (CSR of a symmetric pattern, sorted, diagonal present)
    /// to the rows `vertices` (ascending). Two row-parallel passes: count, then fill.
    pub fn new(rp: &[u32], ci: &[u32], vertices: &[u32]) -> Result<Restriction> {
        const ROWS_PER_TASK: usize = 4096;
        let n = rp.len() - 1;
        let m = vertices.len();
        let mut local = try_vec(n, u32::MAX, "the restriction's local indices")?;
        for (k, &v) in vertices.iter().enumerate() {
            local[v as usize] = k as u32;
        }
        // Pass 1: kept entries and couplings per block row.
        let counts: Vec<(u32, u32)> = try_par_collect(
            vertices.par_iter().with_min_len(ROWS_PER_TASK).map(|&v| {
                let (s, e) = (rp[v as usize] as usize, rp[v as usize + 1] as usize);
                let kept = ci[s..e].iter().filter(|&&j| local[j as usize] != u32::MAX).count() as u32;
                (kept, (e - s) as u32 - kept)
            }),
            "the restriction's row counts",
        )?;
        let mut col_ptr = try_with_capacity(m + 1, "the restriction's column pointers")?;
        let mut coup_ptr = try_with_capacity(m + 1, "the restriction's coupling pointers")?;
        col_ptr.push(0u32);
        coup_ptr.push(0usize);
        for &(k, c) in &counts {
            col_ptr.push(col_ptr.last().unwrap() + k);
            coup_ptr.push(coup_ptr.last().unwrap() + c as usize);
        }
        let nnz = *col_ptr.last().unwrap() as usize;
        let mut row_idx = try_vec(nnz, 0u32, "the restriction's row indices")?;
        let mut src = try_vec(nnz, 0u32, "the restriction's source positions")?;
        let mut diag = try_vec(m, 0u32, "the restriction's diagonal")?;
        let mut coupling = try_vec(*coup_ptr.last().unwrap(), (0u32, 0u32, 0u32), "the restriction's couplings")?;
        // Pass 2: fill, in parallel blocks of rows (local ids follow global order, so rows stay sorted).
        let rows: Vec<usize> = (0..=m.div_ceil(ROWS_PER_TASK)).map(|b| (b * ROWS_PER_TASK).min(m)).collect();
        let eb: Vec<usize> = rows.iter().map(|&r| col_ptr[r] as usize).collect();
        let cb: Vec<usize> = rows.iter().map(|&r| coup_ptr[r]).collect();
        let parts = split_mut_at(&mut row_idx, &eb)
            .into_iter()
            .zip(split_mut_at(&mut src, &eb))
            .zip(split_mut_at(&mut diag, &rows).into_iter().zip(split_mut_at(&mut coupling, &cb)))
            .collect::<Vec<_>>();
        parts.into_par_iter().enumerate().for_each(|(b, ((ri, sr), (dg, cp)))| {
            let (mut e, mut c) = (0usize, 0usize);
            for (kk, d) in dg.iter_mut().enumerate() {
                let k = rows[b] + kk;
                let v = vertices[k] as usize;
                for q in rp[v] as usize..rp[v + 1] as usize {
                    let j = ci[q];
                    let lj = local[j as usize];
                    if lj != u32::MAX {
                        if lj as usize == k {
                            *d = (eb[b] + e) as u32;
                        }
                        ri[e] = lj;
                        sr[e] = q as u32;
                        e += 1;
                    } else {
                        cp[c] = (k as u32, j, q as u32);
                        c += 1;
                    }
                }
            }
        });
        Ok(Restriction { pattern: Arc::new(SymPattern { n: m, col_ptr, row_idx, diag }), src, coupling })
    }
}

/// `Y = A X` for point fields, `A` in CSR (`row_ptr`, `col_idx`, `values`), rows in parallel
/// tasks of at least `rows_per_task`. Each row is summed in storage order, so the result does
/// not depend on the task size.
pub(crate) fn csr_mul_points(row_ptr: &[u32], col_idx: &[u32], values: &[f64], x: &[Vec3], y: &mut [Vec3], rows_per_task: usize) {
    y.par_iter_mut().enumerate().with_min_len(rows_per_task).for_each(|(r, yr)| *yr = csr_row_points(row_ptr, col_idx, values, r, x));
}

/// Row `r` of `A x` for a point field (the kernel of [`csr_mul_points`], for the solvers'
/// fused passes).
#[inline]
pub(crate) fn csr_row_points(row_ptr: &[u32], col_idx: &[u32], values: &[f64], r: usize, x: &[Vec3]) -> Vec3 {
    let mut s = [0.0; 3];
    let (lo, hi) = (row_ptr[r] as usize, row_ptr[r + 1] as usize);
    // Zipped row slices: one bounds check per entry (on `x`) instead of three.
    for (&c, &a) in col_idx[lo..hi].iter().zip(&values[lo..hi]) {
        let xc = x[c as usize];
        s[0] += a * xc[0];
        s[1] += a * xc[1];
        s[2] += a * xc[2];
    }
    s
}

/// `y = A x` for a scalar field (see [`csr_mul_points`]).
pub(crate) fn csr_mul(row_ptr: &[u32], col_idx: &[u32], values: &[f64], x: &[f64], y: &mut [f64], rows_per_task: usize) {
    y.par_iter_mut().enumerate().with_min_len(rows_per_task).for_each(|(r, yr)| {
        let mut s = 0.0;
        let (lo, hi) = (row_ptr[r] as usize, row_ptr[r + 1] as usize);
        for (&c, &a) in col_idx[lo..hi].iter().zip(&values[lo..hi]) {
            s += a * x[c as usize];
        }
        *yr = s;
    });
}
