// SPDX-License-Identifier: GPL-3.0-or-later
//! The two linear systems of one smoothing step, in symmetric positive definite form (see the
//! module documentation of [`super`]): the boundary curve (eq. 4-3, inverse-edge-length
//! weights along the open edges) and the interior block of the free vertices, `S − C_ff` with
//! `S = diag(D / (|λ| W))`, whose fixed neighbours move to the right-hand side.

use std::sync::Arc;

use rayon::prelude::*;

use super::Smoother;
use crate::error::Result;
use crate::geometry::{norm, sub, Vec3};
use crate::operators::Laplacian;
use crate::scratch;
use crate::solve::{Cholesky, CholeskyOptions, Restriction, SymMatrix, SymPattern, Symbolic};
use crate::util::{try_collect, try_to_vec, try_vec};

/// The free-vertex block of a symmetric system restricted from a larger pattern.
pub(super) struct Block {
    /// Global vertex id of each unknown.
    pub(super) vertices: Vec<u32>,
    /// Pattern of the block.
    pub(super) pattern: Arc<SymPattern>,
    /// For each block entry, where its coefficient comes from (a Laplacian entry or an edge);
    /// empty when the block is the whole Laplacian (entry `e` comes from entry `e`).
    pub(super) src: Vec<u32>,
    /// Couplings to fixed vertices: (block row, global vertex, source).
    pub(super) coupling: Vec<(u32, u32, u32)>,
    pub(super) symbolic: std::sync::OnceLock<Arc<Symbolic>>,
}

impl Block {
    /// Factors `a` (a matrix on this block's pattern) re-using, or making and keeping, the
    /// block's symbolic analysis.
    pub(super) fn cholesky(&self, a: &SymMatrix) -> Result<Cholesky> {
        let sym = match self.symbolic.get() {
            Some(s) => s.clone(),
            None => {
                let s = Cholesky::analyse(a, CholeskyOptions::default())?;
                let _ = self.symbolic.set(s.clone());
                s
            }
        };
        Cholesky::with_symbolic(sym, a)
    }
}

impl Smoother {
    /// Symmetric form of the boundary-curve system, or `None` when nothing is free.
    /// Clears `free` for boundary vertices left without usable edges.
    pub(super) fn boundary_system(
        &self,
        b: &[Vec3],
        w: &[f64],
        lam_b: f64,
        free: &mut [bool],
    ) -> Result<Option<(Block, SymMatrix, Vec<Vec3>)>> {
        if lam_b == 0.0 {
            return Ok(None);
        }
        let n = b.len();
        // Inverse edge lengths; zero-length edges carry no weight.
        let inv: Vec<f64> = self
            .boundary_edges
            .iter()
            .map(|e| {
                let len = norm(sub(b[e[0] as usize], b[e[1] as usize]));
                if len > 0.0 && (1.0 / len).is_finite() {
                    1.0 / len
                } else {
                    0.0
                }
            })
            .collect();
        let mut e_sum = try_vec(n, 0.0, "the boundary system")?;
        for (e, &c) in self.boundary_edges.iter().zip(&inv) {
            e_sum[e[0] as usize] += c;
            e_sum[e[1] as usize] += c;
        }
        for i in 0..n {
            if free[i] && !(e_sum[i] > 0.0) {
                free[i] = false;
            }
        }
        let vertices: Vec<u32> = (0..n).filter(|&i| free[i]).map(|i| i as u32).collect();
        if vertices.is_empty() {
            return Ok(None);
        }
        let mut local = try_vec(n, u32::MAX, "the boundary system")?;
        for (k, &v) in vertices.iter().enumerate() {
            local[v as usize] = k as u32;
        }
        let pairs: Vec<(u32, u32)> = self
            .boundary_edges
            .iter()
            .zip(&inv)
            .filter(|(e, &c)| c > 0.0 && local[e[0] as usize] != u32::MAX && local[e[1] as usize] != u32::MAX)
            .map(|(e, _)| (local[e[0] as usize], local[e[1] as usize]))
            .collect();
        let (pattern, _) = SymPattern::from_pairs(vertices.len(), &pairs)?;
        let pattern = Arc::new(pattern);
        let mut a = SymMatrix::zeros(pattern.clone())?;
        let mut rhs: Vec<Vec3> = vec![[0.0; 3]; vertices.len()];
        for (k, &v) in vertices.iter().enumerate() {
            let v = v as usize;
            let s = e_sum[v] / (2.0 * lam_b * w[v]);
            a.add_diag(k, s + e_sum[v]);
            rhs[k] = [s * b[v][0], s * b[v][1], s * b[v][2]];
        }
        for (e, &c) in self.boundary_edges.iter().zip(&inv) {
            if c == 0.0 {
                continue;
            }
            let (i, j) = (e[0] as usize, e[1] as usize);
            match (local[i], local[j]) {
                (u32::MAX, u32::MAX) => {}
                (li, u32::MAX) => add_rhs(&mut rhs[li as usize], c, b[j]),
                (u32::MAX, lj) => add_rhs(&mut rhs[lj as usize], c, b[i]),
                (li, lj) => {
                    let p1 = pattern.find(li as usize, lj as usize).unwrap();
                    let p2 = pattern.find(lj as usize, li as usize).unwrap();
                    a.values[p1] -= c;
                    a.values[p2] -= c;
                }
            }
        }
        let block = Block { vertices, pattern, src: Vec::new(), coupling: Vec::new(), symbolic: std::sync::OnceLock::new() };
        Ok(Some((block, a, rhs)))
    }
}

/// Row scale of the operator (`D` for normalized, `M` for area-weighted) and whether each row
/// can move (positive, finite scale).
pub(super) fn row_scale(l: &Laplacian, normalized: bool) -> Result<(Vec<f64>, Vec<bool>)> {
    let sums = try_collect(l.pattern().diag().iter().map(|&d| -l.values()[d as usize]), "the row scales")?;
    let d = if normalized { try_to_vec(&sums, "the row scales")? } else { try_to_vec(l.mass(), "the row scales")? };
    let usable = try_collect(d.iter().zip(&sums).map(|(&s, &ws)| s > 0.0 && s.is_finite() && ws > 0.0), "the row scales")?;
    Ok((d, usable))
}

pub(super) fn build_interior_block(l: &Laplacian, vertices: &[u32]) -> Result<Block> {
    let p = l.pattern();
    if vertices.len() == p.n() {
        // Every vertex is free (the common whole-mesh case): the block is the Laplacian itself.
        return Ok(Block {
            vertices: try_to_vec(vertices, "the free vertices")?,
            pattern: p.sym_pattern(),
            src: Vec::new(),
            coupling: Vec::new(),
            symbolic: std::sync::OnceLock::new(),
        });
    }
    let r = Restriction::new(p.row_ptr(), p.col_idx(), vertices)?;
    let vertices = try_to_vec(vertices, "the free vertices")?;
    Ok(Block { vertices, pattern: r.pattern, src: r.src, coupling: r.coupling, symbolic: std::sync::OnceLock::new() })
}

/// `(S − C_ff) y = S b_f + C_fp x_p` with `S = D / (|λ| w)`.
pub(super) fn interior_system(
    block: &Block,
    l: &Laplacian,
    d: &[f64],
    w: &[f64],
    lam: f64,
    b: &[Vec3],
    fixed: &[Vec3],
) -> Result<(SymMatrix, Vec<Vec3>)> {
    let c = l.values();
    let mut a = negated_block(block, l, scratch::take_f64(block.pattern.nnz(), "the smoothing system")?);
    let mut rhs = scratch::take_vec3(block.vertices.len(), "the smoothing system's right-hand side")?;
    for (k, &v) in block.vertices.iter().enumerate() {
        let v = v as usize;
        let s = d[v] / (lam * w[v]);
        a.add_diag(k, s);
        rhs[k] = [s * b[v][0], s * b[v][1], s * b[v][2]];
    }
    for &(k, j, e) in &block.coupling {
        add_rhs(&mut rhs[k as usize], c[e as usize], fixed[j as usize]);
    }
    Ok((a, rhs))
}

/// `−C_ff` on the block's pattern, written into `values` (of the pattern's length).
pub(super) fn negated_block(block: &Block, l: &Laplacian, mut values: Vec<f64>) -> SymMatrix {
    let c = l.values();
    if block.src.is_empty() {
        values.par_iter_mut().zip(c.par_iter()).for_each(|(v, &ce)| *v = -ce);
    } else {
        values.par_iter_mut().zip(block.src.par_iter()).for_each(|(v, &e)| *v = -c[e as usize]);
    }
    SymMatrix { pattern: block.pattern.clone(), values }
}

/// The coupling of the block's rows to the fixed vertices, `C_fp x_p` (what
/// [`interior_system`] adds to its right-hand side, in the same order).
pub(super) fn coupling(block: &Block, l: &Laplacian, fixed: &[Vec3]) -> Result<Vec<Vec3>> {
    let c = l.values();
    let mut r = try_vec(block.vertices.len(), [0.0; 3], "the boundary coupling")?;
    for &(k, j, e) in &block.coupling {
        add_rhs(&mut r[k as usize], c[e as usize], fixed[j as usize]);
    }
    Ok(r)
}

#[inline]
fn add_rhs(r: &mut Vec3, c: f64, x: Vec3) {
    r[0] += c * x[0];
    r[1] += c * x[1];
    r[2] += c * x[2];
}
