// SPDX-License-Identifier: GPL-3.0-or-later
//! The as-rigid-as-possible energy of a [`deform::Binding`](super::deform::Binding) built with
//! [`Energy::Arap`](super::deform::Energy::Arap): the spokes-and-rims energy of Chao et al.
//! 2010 ("A simple geometric model for elastic deformations"), extended to quads and n-gons the
//! TQLBO way.
//!
//! # The energy
//!
//! On a triangle mesh, with rest positions `x⁰`, one rotation `Rₖ` per vertex and the
//! cotangent weights `w_uv = ½ cot` of the angle opposite edge `uv` in its triangle,
//!
//! ```text
//!     E(x, R) = Σ_t Σ_{uv ∈ t} w_uv Σ_{k ∈ t} |(x_u − x_v) − Rₖ (x⁰_u − x⁰_v)|²
//! ```
//!
//! — every edge of a triangle (its *spokes* and its *rim*) is compared with the rotation of each
//! of the triangle's three corners. Sorkine & Alexa 2007 is the spokes-only variant (each edge
//! only with the rotations of its own end points); spokes-and-rims is what libigl's
//! `ARAP_ENERGY_TYPE_SPOKES_AND_RIMS` (its default in 3-D) implements, and its covariances are
//! positive semi-definite even on obtuse triangles (`Σ_e cot θ_e e eᵀ` is the triangle's area
//! times the projector onto its plane), so the rest pose is a fixed point of the local step.
//!
//! **Quads and n-gons** (no other implementation does this): a face's energy is the average of
//! the energies of its fan triangulations, one fan from every corner — the construction of the
//! TQLBO operator (thesis eq. 3-5). For a quad that is the mean of its two triangulations (each
//! triangle with weight ½), for an n-gon the `n` fans (each triangle with weight `1/n`). The
//! global matrix of this energy is then exactly the TQLBO stiffness `−C`, so the factor is the
//! one of the Laplacian itself (a 1-ring pattern, 4–5× sparser than the bi-Laplacian normal
//! equations of the Laplacian energy).
//!
//! # The iteration (as libigl's `arap_solve`)
//!
//! One iteration = a *local step* (for every vertex the rotation `Rₖ = argmax tr(Rᵀ Sₖ)`,
//! `Sₖ = Σ_{t ∋ k} Σ_{uv ∈ t} w_uv (x_u − x_v)(x⁰_u − x⁰_v)ᵀ`, by the binding's polar
//! decomposition, in parallel) followed by a *global step* (`−C x = b(R)`, the anchors
//! eliminated, with the factor kept from bind), where
//!
//! ```text
//!     b(R)ᵢ = Σ_{t ∋ i} ⅓ (R_a + R_b + R_c) Σ_{v ∈ t, v ≠ i} w_iv (x⁰ᵢ − x⁰_v)      (t = abc)
//! ```
//!
//! Both are evaluated on the Laplacian's pattern (the vertex pairs sharing a face), with
//! per-entry vectors computed once at bind: `Sᵢ = Σ_{p ≠ i} (x_p − xᵢ) aᵢₚᵀ` and
//! `b(R)ᵢ − b(I)ᵢ = Σ_j (R_j − I) hᵢⱼ`. The unknown is the displacement from rest, as in the
//! Laplacian energy, so the right-hand side is exactly zero for identity rotations (a
//! translation or the unchanged pose is exact to rounding).
//!
//! Conventions checked against libigl (`arap.cpp`, `arap_linear_block_spokes_and_rims`,
//! `covariance_scatter_matrix`, `fit_rotations`): weights `½ cot` (`cotmatrix_entries`), the
//! rim rotations are the three corners' of the edge's triangle with weight ⅓ each, the local
//! step comes first and sees the start pose *with the anchors already at their targets* (our cold
//! start without guidance does the same; a warm start uses the given pose as it is, so that a
//! translation from a pose stays exact), and an "iteration" is one local plus one global step. libigl's rotation fit is a single-precision
//! SVD (McAdams et al.'s Jacobi kernel, `polar_svd3x3`), ours double precision: the two agree
//! to the accuracy of that SVD (see `tests/test_arap.py`).
//!
//! # Where it sits
//!
//! The dependency runs one way, `deform → arap`: this module knows nothing of the binding. It
//! takes the bound data it needs (mesh, rest positions, the Laplacian's pattern and values, the
//! unknowns, the soft anchors) as arguments and builds on the shared layers only —
//! [`crate::geometry`] (`Mat3`, the batch polar decomposition and its task size
//! `POLAR_CHUNK`), [`crate::solve`] (the factor and its accuracy limit
//! [`crate::solve::ACCURACY_LIMIT`]), [`crate::mesh`]. The choice of energy
//! ([`Energy`](super::deform::Energy)) is an option of the binding and lives with its other
//! options in `deform/options.rs`.

// Index loops mirror the formulas (3×3 blocks, CSR rows).
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{add, best_rotations_in_place, dot, scale, sub, Mat3, TriangleCotan, Vec3, POLAR_CHUNK};
use crate::mesh::Mesh;
use crate::solve::{Cholesky, CholeskyOptions, SymMatrix, SymPattern, ACCURACY_LIMIT};
use crate::util::{try_collect, try_par_collect, try_to_vec, try_vec, try_with_capacity};

const NONE: u32 = u32::MAX;

/// Rows per parallel task of the per-vertex gathers.
const CHUNK: usize = 1024;

/// The weighted triangles of a face: `(corner, corner, corner, weight)` in local corner
/// indices — the face itself for a triangle, both triangulations (weight ½) for a quad, the
/// fans from every corner (weight `1/n`) for an n-gon. Same set as the TQLBO operator's.
pub(crate) fn fan_triangles(n: usize, mut f: impl FnMut(usize, usize, usize, f64)) {
    match n {
        3 => f(0, 1, 2, 1.0),
        4 => {
            f(0, 1, 2, 0.5);
            f(0, 2, 3, 0.5);
            f(0, 1, 3, 0.5);
            f(1, 2, 3, 0.5);
        }
        n => {
            let wt = 1.0 / n as f64;
            for r in 0..n {
                for k in 1..n - 1 {
                    f(r, (r + k) % n, (r + k + 1) % n, wt);
                }
            }
        }
    }
}

/// The ARAP energy's rest data and kept factor (see the module documentation).
pub(crate) struct Arap {
    /// The Laplacian's pattern (rows: vertices; entries: vertex pairs sharing a face).
    /// The structure of the binding's TQLBO stiffness `C` (its rows are the vertex pairs).
    lap: Arc<SymPattern>,
    /// Per pattern entry `(i, p)`, `p ≠ i`: `aᵢₚ` of the covariance `Sᵢ = Σ_p (x_p − xᵢ) aᵢₚᵀ`.
    cov_w: Vec<Vec3>,
    /// Per pattern entry `(i, j)` (diagonal included): `hᵢⱼ` of `b(R)ᵢ = Σ_j R_j hᵢⱼ`.
    rhs_w: Vec<Vec3>,
    /// Unknown → vertex (as the binding's).
    unknowns: Vec<u32>,
    /// The global step's own order of the unknowns, the factor's (its fill-reducing
    /// permutation; the binding's order for a simplicial factor): slot → unknown, and vertex →
    /// slot (`NONE` for a vertex that is not an unknown). [`Arap::step`] hands the solve its
    /// right-hand side in this order and returns the displacement in it, so the triangular solve
    /// needs neither its permutation passes nor its copy. The rows themselves are summed in
    /// vertex order (contiguous pattern rows, neighbouring rotations in cache: summed in the
    /// factor's order they took 2–3× as long) and gathered once.
    order: Vec<u32>,
    slot_of: Vec<u32>,
    /// Soft anchors: `(unknown, weight²)`; `w_l²` scales the energy's rows. `soft_slot`: the
    /// same anchors' slots.
    soft: Vec<(u32, f64)>,
    soft_slot: Vec<u32>,
    wl2: f64,
    factor: Cholesky,
    /// Stored entries of the factored matrix, entries of the factor, check-solve error.
    pub matrix_nnz: usize,
    pub factor_nnz: usize,
    pub check_error: f64,
}

impl Arap {
    /// Precomputes the per-entry weights from the rest pose and factors `w_l² (−C)_UU` (plus the
    /// soft anchors' weights on the diagonal). `lap` is the binding's TQLBO stiffness `C` —
    /// the global matrix of this energy; `soft` lists `(vertex, weight²)` of
    /// soft anchors (empty for hard anchors, which are not unknowns).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mesh: &Mesh,
        rest: &[Vec3],
        lap: &SymMatrix,
        unknown_of: &[u32],
        unknowns: &[u32],
        soft: &[(u32, f64)],
        laplacian_weight: f64,
    ) -> Result<Arap> {
        let lap_values = &lap.values;
        let (rp, ci) = (&lap.pattern.col_ptr[..], &lap.pattern.row_idx[..]);
        let entry = |i: u32, j: u32| -> Result<usize> {
            let (s, e) = (rp[i as usize] as usize, rp[i as usize + 1] as usize);
            ci[s..e]
                .binary_search(&j)
                .map(|k| s + k)
                .map_err(|_| Error::solver(format!("internal: vertices {i} and {j} share a face but not a Laplacian entry")))
        };
        let nnz = ci.len();
        let mut cov_w = try_vec(nnz, [0.0; 3], "the ARAP covariance weights")?;
        let mut rhs_w = try_vec(nnz, [0.0; 3], "the ARAP right-hand side weights")?;
        for face in mesh.faces() {
            let mut err = Ok(());
            fan_triangles(face.len(), |a, b, c, wt| {
                if err.is_err() {
                    return;
                }
                let v = [face[a], face[b], face[c]];
                let x = [rest[v[0] as usize], rest[v[1] as usize], rest[v[2] as usize]];
                let t = TriangleCotan::new(x[0], x[1], x[2]);
                if t.area == 0.0 {
                    return;
                }
                // Edge opposite corner k: (k+1, k+2), weight wt · ½ cot θₖ.
                let mut g = [[0.0; 3]; 3];
                let mut edges = [(0usize, 0usize, 0.0f64, [0.0; 3]); 3];
                for k in 0..3 {
                    let (u, w) = ((k + 1) % 3, (k + 2) % 3);
                    let we = 0.5 * wt * t.cot[k];
                    let e0 = sub(x[u], x[w]);
                    edges[k] = (u, w, we, scale(e0, we));
                    g[u] = add(g[u], scale(e0, we));
                    g[w] = sub(g[w], scale(e0, we));
                }
                let r = (|| -> Result<()> {
                    for i in 0..3 {
                        // Covariance of corner i: every edge of the triangle.
                        for &(u, w, _, we0) in &edges {
                            let eu = entry(v[i], v[u])?;
                            cov_w[eu] = add(cov_w[eu], we0);
                            let ew = entry(v[i], v[w])?;
                            cov_w[ew] = sub(cov_w[ew], we0);
                        }
                        // Right-hand side of corner i: the mean of the three corners' rotations.
                        let gi = scale(g[i], 1.0 / 3.0);
                        for j in 0..3 {
                            let e = entry(v[i], v[j])?;
                            rhs_w[e] = add(rhs_w[e], gi);
                        }
                    }
                    Ok(())
                })();
                if r.is_err() {
                    err = r;
                }
            });
            err?;
        }

        // K = w_l² (−C)_UU (+ soft weights), full storage, rows sorted (unknowns are numbered
        // in vertex order).
        let wl2 = laplacian_weight * laplacian_weight;
        let nu = unknowns.len();
        let mut col_ptr = try_with_capacity(nu + 1, "the ARAP matrix columns")?;
        col_ptr.push(0u32);
        let kept: usize = unknowns
            .iter()
            .map(|&v| (rp[v as usize]..rp[v as usize + 1]).filter(|&e| unknown_of[ci[e as usize] as usize] != NONE).count())
            .sum();
        let mut row_idx = try_with_capacity(kept, "the ARAP matrix rows")?;
        let mut values = try_with_capacity(kept, "the ARAP matrix values")?;
        let mut diag = try_with_capacity(nu, "the ARAP matrix diagonal")?;
        for (u, &v) in unknowns.iter().enumerate() {
            let v = v as usize;
            let mut has_diag = false;
            for e in rp[v] as usize..rp[v + 1] as usize {
                let k = unknown_of[ci[e] as usize];
                if k == NONE {
                    continue;
                }
                if k as usize == u {
                    diag.push(row_idx.len() as u32);
                    has_diag = true;
                }
                row_idx.push(k);
                values.push(-wl2 * lap_values[e]);
            }
            if !has_diag {
                return Err(Error::solver(format!("internal: vertex {v} has no diagonal entry")));
            }
            col_ptr.push(row_idx.len() as u32);
        }
        let mut k = SymMatrix { pattern: Arc::new(SymPattern { n: nu, col_ptr, row_idx, diag }), values };
        let soft: Vec<(u32, f64)> = try_collect(soft.iter().map(|&(v, w2)| (unknown_of[v as usize], w2)), "the soft anchors")?;
        for &(u, w2) in &soft {
            k.add_diag(u as usize, w2);
        }
        let factor = Cholesky::new(&k, CholeskyOptions::solve_many())?;
        let check_error = factor.check_error(&k)?;
        let order: Vec<u32> = match factor.factor_order() {
            Some(rows) => try_to_vec(rows, "the ARAP step's order")?,
            None => try_collect(0..unknowns.len() as u32, "the ARAP step's order")?,
        };
        let mut slot_of = try_vec(unknown_of.len(), NONE, "the ARAP step's slots")?;
        for (k, &u) in order.iter().enumerate() {
            slot_of[unknowns[u as usize] as usize] = k as u32;
        }
        let soft_slot = try_collect(soft.iter().map(|&(u, _)| slot_of[unknowns[u as usize] as usize]), "the soft anchors' slots")?;
        if !(check_error <= ACCURACY_LIMIT) {
            return Err(Error::solver(format!(
                "the ARAP system is too ill-conditioned for its Cholesky factor (check solve relative error {check_error:.1e})"
            )));
        }
        Ok(Arap {
            lap: lap.pattern.clone(),
            cov_w,
            rhs_w,
            unknowns: try_to_vec(unknowns, "the ARAP unknowns")?,
            order,
            slot_of,
            soft,
            soft_slot,
            wl2,
            matrix_nnz: k.values.len(),
            factor_nnz: factor.factor_nnz(),
            check_error,
            factor,
        })
    }

    /// The covariance `Sᵢ = Σ_{p ≠ i} (x_p − xᵢ) aᵢₚᵀ` of vertex `i` at positions `x`.
    #[inline]
    fn covariance(&self, i: usize, x: &[Vec3]) -> Mat3 {
        let (e0, e1) = (self.lap.col_ptr[i] as usize, self.lap.col_ptr[i + 1] as usize);
        let xi = x[i];
        let mut s = [[0.0; 3]; 3];
        for (&p, a) in self.lap.row_idx[e0..e1].iter().zip(&self.cov_w[e0..e1]) {
            let p = p as usize;
            if p == i {
                continue;
            }
            let d = sub(x[p], xi);
            for r in 0..3 {
                for c in 0..3 {
                    s[r][c] += d[r] * a[c];
                }
            }
        }
        s
    }

    /// The local step: every vertex's best rotation (rest → `x`), in parallel chunks with the
    /// vectorised polar decomposition. A vertex without non-degenerate faces gets the identity.
    pub fn rotations(&self, x: &[Vec3]) -> Result<Vec<Mat3>> {
        let mut out = try_vec(self.lap.n, [[0.0; 3]; 3], "the rotations")?;
        self.rotations_into(x, &mut out);
        Ok(out)
    }

    /// [`Arap::rotations`] into `out` (`#V`), a buffer kept across the steps of a solve.
    pub fn rotations_into(&self, x: &[Vec3], out: &mut [Mat3]) {
        out.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| {
            let i0 = c * POLAR_CHUNK;
            for (k, m) in part.iter_mut().enumerate() {
                *m = self.covariance(i0 + k, x);
            }
            best_rotations_in_place(part);
        });
    }

    /// The two halves of [`Arap::rotations_into`] apart, for the phase timings of
    /// `Binding::arap_phase_seconds`: every covariance into `out`, then (`polar`) every
    /// covariance replaced by its best rotation. Same results as `rotations_into`.
    pub fn covariances_into(&self, x: &[Vec3], out: &mut [Mat3]) {
        out.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| {
            let i0 = c * POLAR_CHUNK;
            for (k, m) in part.iter_mut().enumerate() {
                *m = self.covariance(i0 + k, x);
            }
        });
    }

    /// See [`Arap::covariances_into`].
    pub fn polar_in_place(out: &mut [Mat3]) {
        out.par_chunks_mut(POLAR_CHUNK).for_each(best_rotations_in_place);
    }

    /// `ρᵢ = b(R)ᵢ − b(I)ᵢ = Σ_j (R_j − I) hᵢⱼ`, the change of row `i` of the right-hand side for
    /// per-vertex rotations `rot`.
    #[inline]
    fn rho_row(&self, i: usize, rot: &[Mat3]) -> Vec3 {
        let (e0, e1) = (self.lap.col_ptr[i] as usize, self.lap.col_ptr[i + 1] as usize);
        let mut s = [0.0; 3];
        for (&j, &h) in self.lap.row_idx[e0..e1].iter().zip(&self.rhs_w[e0..e1]) {
            let m = &rot[j as usize];
            s = add(s, sub([dot(m[0], h), dot(m[1], h), dot(m[2], h)], h));
        }
        s
    }

    /// Vertex → its slot in the displacement of [`Arap::step`] (`NONE` for a vertex that is
    /// not an unknown).
    pub fn slot_of(&self) -> &[u32] {
        &self.slot_of
    }

    /// One global step for per-vertex rotations `rot` (`None`: identities, `ρ = 0`): the
    /// right-hand side of [`Arap::solve`] summed for the unknowns' rows only (an anchor's `ρ`
    /// is never used), straight into the solve's vector — the same arithmetic as
    /// summing a `#V` array `ρ` first, without that array. The vector and the returned
    /// displacement are in the step's own order ([`Arap::slot_of`]), the factor's: each row is
    /// the same number as in the binding's order, the solve skips its two permutations.
    pub fn step(&self, rot: Option<&[Mat3]>, g: &[Vec3], rel_of_soft: &[Vec3]) -> Result<Vec<Vec3>> {
        let mut b = self.step_rhs(rot, g, rel_of_soft)?;
        self.step_solve(&mut b)?;
        Ok(b)
    }

    /// The right-hand side of [`Arap::step`] (before the solve).
    pub fn step_rhs(&self, rot: Option<&[Mat3]>, g: &[Vec3], rel_of_soft: &[Vec3]) -> Result<Vec<Vec3>> {
        let wl2 = self.wl2;
        let rows: Vec<Vec3> = try_par_collect(
            self.unknowns.par_iter().with_min_len(CHUNK).map(|&v| {
                let v = v as usize;
                let r = match rot {
                    Some(rot) => self.rho_row(v, rot),
                    None => [0.0; 3],
                };
                scale(sub(r, g[v]), wl2)
            }),
            "the right-hand side",
        )?;
        let mut b: Vec<Vec3> = try_par_collect(
            self.order.par_iter().with_min_len(CHUNK).map(|&u| rows[u as usize]),
            "the right-hand side in the factor's order",
        )?;
        for ((&(_, w2), &k), r) in self.soft.iter().zip(&self.soft_slot).zip(rel_of_soft) {
            b[k as usize] = add(b[k as usize], scale(*r, w2));
        }
        Ok(b)
    }

    /// The solve of [`Arap::step`]: `b` (its right-hand side) becomes the unknowns'
    /// displacement, both in the step's order.
    pub fn step_solve(&self, b: &mut [Vec3]) -> Result<()> {
        match self.factor.factor_order() {
            Some(_) => self.factor.solve_points_in_factor_order(b),
            None => self.factor.solve_points(b),
        }
    }

    /// The global step for the unknowns' displacement, in the binding's order of the unknowns
    /// (the guidance's solves): `K u = w_l² (ρ − g)_U (+ soft anchors'
    /// `w² û_A`)`, `g = −C_·A û_A` the hard anchors' columns (see `Binding::anchor_rows`),
    /// `rel` the anchors' displacements (relative to the mean one), in anchor order.
    pub fn solve(&self, rho: &[Vec3], g: &[Vec3], rel_of_soft: &[Vec3]) -> Result<Vec<Vec3>> {
        let wl2 = self.wl2;
        let mut b: Vec<Vec3> =
            try_par_collect(self.unknowns.par_iter().map(|&v| scale(sub(rho[v as usize], g[v as usize]), wl2)), "the right-hand side")?;
        for (&(u, w2), r) in self.soft.iter().zip(rel_of_soft) {
            b[u as usize] = add(b[u as usize], scale(*r, w2));
        }
        self.factor.solve_points(&mut b)?;
        Ok(b)
    }
}
