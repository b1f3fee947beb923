// SPDX-License-Identifier: GPL-3.0-or-later
//! Normal equations of least-squares systems whose rows are Laplacian rows.
//!
//! Deformation (thesis eq. 5-2) and contraction (eq. 6-1) solve `min ‖A x − b‖²` with `A` a
//! (weighted) Laplacian stacked on diagonal rows; through the normal equations that is one
//! symmetric positive definite matrix `Aᵀ D A (+ diagonal)` for the three coordinates, factored
//! by [`super::Cholesky`]. Its pattern (the 2-ring) depends on connectivity only:
//!
//! * [`SquarePlan`] — `Aᵀ diag(d) A` for a square `A` on a symmetric *pattern* (values need not be
//!   symmetric: the contraction's conditioned rows are not). The product's pattern and the
//!   transposition map are computed once; [`SquarePlan::compute`] only fills values.
//! * [`restricted_product`] — `(Cᵀ diag(d) C)_UU` for a symmetric `C`, restricted to a subset
//!   `U` of the columns (the unknowns, once hard anchors are eliminated), built in one pass.

use std::sync::Arc;

use rayon::prelude::*;

use super::sym::{SymMatrix, SymPattern, ROWS_PER_TASK};
use crate::error::Result;
use crate::util::{split_mut_at, try_par_collect, try_vec, try_with_capacity};

/// `Aᵀ diag(d) A` for matrices `A` on a fixed square pattern with symmetric structure (see the
/// module documentation). The product's pattern (the 2-ring) and, for every entry `(i, k)` of
/// `A`, the position of `(k, i)` are computed once.
#[derive(Debug, Clone)]
pub struct SquarePlan {
    a: Arc<SymPattern>,
    /// For every entry `(i, k)` of `A`, the position of `(k, i)`.
    tpos: Vec<u32>,
    pub product: Arc<SymPattern>,
}

impl SquarePlan {
    /// Plans `Aᵀ D A` for matrices on `a`.
    pub fn new(a: Arc<SymPattern>) -> Result<SquarePlan> {
        let n = a.n;
        let rows: Vec<Vec<u32>> = try_par_collect(
            (0..n).into_par_iter().map(|i| {
                let mut cols = Vec::new();
                for e in a.col_ptr[i] as usize..a.col_ptr[i + 1] as usize {
                    let k = a.row_idx[e] as usize;
                    cols.extend_from_slice(&a.row_idx[a.col_ptr[k] as usize..a.col_ptr[k + 1] as usize]);
                }
                cols.push(i as u32);
                cols.sort_unstable();
                cols.dedup();
                cols
            }),
            "the normal equations' 2-ring rows",
        )?;
        let mut col_ptr = try_with_capacity(n + 1, "the normal equations' column pointers")?;
        col_ptr.push(0u32);
        let mut total = 0usize;
        for r in &rows {
            total += r.len();
            col_ptr.push(total as u32);
        }
        let mut row_idx = try_with_capacity(total, "the normal equations' row indices")?;
        let mut diag = try_with_capacity(n, "the normal equations' diagonal")?;
        for (i, r) in rows.into_iter().enumerate() {
            diag.push((row_idx.len() + r.binary_search(&(i as u32)).unwrap()) as u32);
            row_idx.extend(r);
        }
        let (cp, ri) = (&a.col_ptr, &a.row_idx);
        let mut tpos: Vec<u32> = try_with_capacity(a.nnz(), "the normal equations' transposition map")?;
        tpos.par_extend((0..n).into_par_iter().flat_map_iter(|i| {
            (cp[i] as usize..cp[i + 1] as usize).map(move |e| {
                let k = ri[e] as usize;
                let (s, t) = (cp[k] as usize, cp[k + 1] as usize);
                (s + ri[s..t].binary_search(&(i as u32)).expect("symmetric pattern")) as u32
            })
        }));
        Ok(SquarePlan { a, tpos, product: Arc::new(SymPattern { n, col_ptr, row_idx, diag }) })
    }

    /// Writes `Aᵀ diag(d) A` (`d = None`: identity) into `out` (pattern `self.product`):
    /// `out_ij = Σ_k A_ki d_k A_kj`, the terms in the order of row `i`'s entries. Zero
    /// coefficients `A_ki d_k` are skipped.
    pub fn compute(&self, a_values: &[f64], d: Option<&[f64]>, out: &mut [f64]) {
        let a = &*self.a;
        let pr = &*self.product;
        let bounds: Vec<usize> = (0..=pr.n.div_ceil(ROWS_PER_TASK)).map(|b| pr.col_ptr[(b * ROWS_PER_TASK).min(pr.n)] as usize).collect();
        split_mut_at(out, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
            let e0 = bounds[b];
            for i in b * ROWS_PER_TASK..((b + 1) * ROWS_PER_TASK).min(pr.n) {
                let (s, t) = (pr.col_ptr[i] as usize, pr.col_ptr[i + 1] as usize);
                let row = &pr.row_idx[s..t];
                let dst = &mut part[s - e0..t - e0];
                dst.iter_mut().for_each(|v| *v = 0.0);
                for e in a.col_ptr[i] as usize..a.col_ptr[i + 1] as usize {
                    let k = a.row_idx[e] as usize;
                    let aki = a_values[self.tpos[e] as usize];
                    let coef = match d {
                        Some(d) => aki * d[k],
                        None => aki,
                    };
                    if coef == 0.0 {
                        continue;
                    }
                    for f in a.col_ptr[k] as usize..a.col_ptr[k + 1] as usize {
                        let pos = row.binary_search(&a.row_idx[f]).expect("2-ring pattern");
                        dst[pos] += coef * a_values[f];
                    }
                }
            }
        });
    }
}

/// `K = (Cᵀ diag(d) C)_UU` for a symmetric `C` restricted to the columns `U`: `unknowns[u]` is
/// the column of unknown `u` (ascending) and `unknown_of[v]` its inverse (`u32::MAX` outside
/// `U`).
///
/// Built directly (Gustavson's row-by-row product restricted to the unknowns, one dense
/// accumulator per parallel block of 4096 columns): column `j` (vertex `v`) is
/// `Σ_k C_kv d_k C_k·` over the rows `k` of `C` that touch `v`; zero coefficients `C_kv d_k`
/// are skipped. The pattern of `K` depends on `U`, so there is nothing to plan ahead.
pub fn restricted_product(c: &SymMatrix, d: &[f64], unknowns: &[u32], unknown_of: &[u32]) -> Result<SymMatrix> {
    const NONE: u32 = u32::MAX;
    const BLOCK: usize = 4096;
    let p = &*c.pattern;
    let (rp, ci, vals) = (&p.col_ptr, &p.row_idx, &c.values);
    let nu = unknowns.len();
    let blocks: Vec<Vec<(Vec<u32>, Vec<f64>)>> = unknowns
        .par_chunks(BLOCK)
        .enumerate()
        .map(|(b, vs)| -> Result<Vec<(Vec<u32>, Vec<f64>)>> {
            let mut acc = try_vec(nu, 0.0f64, "the normal matrix's accumulator")?;
            let mut mark = try_vec(nu, u32::MAX, "the normal matrix's accumulator")?;
            let mut list: Vec<u32> = Vec::new();
            Ok(vs
                .iter()
                .enumerate()
                .map(|(q, &v)| {
                    let j = (b * BLOCK + q) as u32;
                    list.clear();
                    mark[j as usize] = j;
                    acc[j as usize] = 0.0;
                    list.push(j);
                    let v = v as usize;
                    for e in rp[v] as usize..rp[v + 1] as usize {
                        let k = ci[e] as usize;
                        let a = vals[e] * d[k];
                        if a == 0.0 {
                            continue;
                        }
                        for f in rp[k] as usize..rp[k + 1] as usize {
                            let u = unknown_of[ci[f] as usize];
                            if u == NONE {
                                continue;
                            }
                            if mark[u as usize] != j {
                                mark[u as usize] = j;
                                acc[u as usize] = 0.0;
                                list.push(u);
                            }
                            acc[u as usize] += a * vals[f];
                        }
                    }
                    list.sort_unstable();
                    let values = list.iter().map(|&u| acc[u as usize]).collect();
                    (list.clone(), values)
                })
                .collect())
        })
        .collect::<Result<_>>()?;
    let total: usize = blocks.iter().flatten().map(|c| c.0.len()).sum();
    let mut col_ptr = try_with_capacity(nu + 1, "the normal matrix's columns")?;
    col_ptr.push(0u32);
    let mut row_idx = try_with_capacity(total, "the normal matrix's rows")?;
    let mut values = try_with_capacity(total, "the normal matrix's values")?;
    let mut diag = try_with_capacity(nu, "the normal matrix's diagonal")?;
    for (j, (idx, val)) in blocks.into_iter().flatten().enumerate() {
        let d = idx.binary_search(&(j as u32)).expect("diagonal present");
        diag.push((row_idx.len() + d) as u32);
        row_idx.extend(idx);
        values.extend(val);
        col_ptr.push(row_idx.len() as u32);
    }
    Ok(SymMatrix { pattern: Arc::new(SymPattern { n: nu, col_ptr, row_idx, diag }), values })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small matrix with symmetric structure and non-symmetric values, and a diagonal weight.
    fn example() -> (Arc<SymPattern>, Vec<f64>, Vec<f64>) {
        let (pat, _) = SymPattern::from_pairs(5, &[(0, 1), (1, 2), (2, 3), (3, 4), (0, 4), (1, 3)]).unwrap();
        let vals: Vec<f64> = (0..pat.nnz()).map(|e| ((e * 7 + 3) % 11) as f64 - 5.0).collect();
        let d = vec![1.0, 2.0, 0.5, 3.0, 1.5];
        (Arc::new(pat), vals, d)
    }

    fn dense(p: &SymPattern, v: &[f64]) -> Vec<Vec<f64>> {
        let mut m = vec![vec![0.0; p.n]; p.n];
        for j in 0..p.n {
            for e in p.col_ptr[j] as usize..p.col_ptr[j + 1] as usize {
                // Stored as CSR: row j, column row_idx[e].
                m[j][p.row_idx[e] as usize] = v[e];
            }
        }
        m
    }

    #[test]
    fn square_plan_is_at_d_a() {
        let (pat, vals, d) = example();
        let plan = SquarePlan::new(pat.clone()).unwrap();
        let mut out = vec![0.0; plan.product.nnz()];
        plan.compute(&vals, Some(&d), &mut out);
        let a = dense(&pat, &vals);
        let got = dense(&plan.product, &out);
        for i in 0..5 {
            for j in 0..5 {
                let want: f64 = (0..5).map(|k| a[k][i] * d[k] * a[k][j]).sum();
                assert!((got[i][j] - want).abs() < 1e-12, "({i}, {j}): {} vs {want}", got[i][j]);
            }
        }
    }

    #[test]
    fn restricted_product_is_the_principal_block() {
        let (pat, vals, d) = example();
        // Symmetrise the values for C.
        let a = dense(&pat, &vals);
        let sym: Vec<f64> = (0..pat.n)
            .flat_map(|j| (pat.col_ptr[j] as usize..pat.col_ptr[j + 1] as usize).map(move |e| (j, e)))
            .map(|(j, e)| {
                let i = pat.row_idx[e] as usize;
                a[i][j] + a[j][i]
            })
            .collect();
        let c = SymMatrix { pattern: pat.clone(), values: sym };
        let cd = dense(&pat, &c.values);
        let unknowns = [0u32, 2, 3];
        let mut unknown_of = vec![u32::MAX; 5];
        for (u, &v) in unknowns.iter().enumerate() {
            unknown_of[v as usize] = u as u32;
        }
        let k = restricted_product(&c, &d, &unknowns, &unknown_of).unwrap();
        let got = dense(&k.pattern, &k.values);
        for (p, &i) in unknowns.iter().enumerate() {
            for (q, &j) in unknowns.iter().enumerate() {
                let want: f64 = (0..5).map(|m| cd[m][i as usize] * d[m] * cd[m][j as usize]).sum();
                assert!((got[p][q] - want).abs() < 1e-12);
            }
        }
    }
}
