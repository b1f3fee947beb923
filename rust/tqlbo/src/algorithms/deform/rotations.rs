// SPDX-License-Identifier: GPL-3.0-or-later
//! The local step: a rotation `Rᵢ` per vertex from the current positions, and the rotated
//! differential coordinates `ρᵢ = Rᵢ δᵢ − δᵢ` the next solve uses ([`Rotation`]):
//!
//! * [`Rotation::BestFit`] — the local step of as-rigid-as-possible (Sorkine & Alexa 2007):
//!   `Rᵢ = argmax tr(Rᵀ Sᵢ)` over rotations, `Sᵢ = Σⱼ eᵢⱼ e⁰ᵢⱼᵀ/|e⁰ᵢⱼ|² + nᵢ n⁰ᵢᵀ`, the
//!   rotation factor of the polar decomposition of the 3×3 covariance
//!   ([`crate::geometry::polar`]: scaled Newton iteration, eight matrices at a time in SIMD
//!   lanes; the eigen route with the determinant fixed for reflections and rank-2 rings).
//!   Parallel over chunks of vertices, each chunk's covariances then its polar factors.
//! * [`Rotation::TangentEdge`] — Blender's: a frame from the vertex normal and the neighbour
//!   edge that is "most tangent" at rest, rebuilt on the deformed surface.
//!
//! The default is [`Rotation::BestFit`], chosen by `rotation_estimators_compared` in
//! `tests/deform.rs`: the two agree within ~1 % on a clean bend (cactus, 70°: |δ| change
//! 0.0549 vs 0.0555) and on rigid rotations, and the best fit is better where one edge is a
//! poor witness of its ring's rotation — a jittered cactus (0.0205 vs 0.0211) and a strongly
//! sheared in-plane bend of a polygon patch (corner angles change 0.166 vs 0.183 rad). It
//! costs ~65 ns more per vertex and iteration.

use rayon::prelude::*;

use super::{Binding, Rotation, CHUNK, NONE};
use crate::error::Result;
use crate::geometry::mat3::{add_outer, mat_mul_bt, mat_vec, outer};
use crate::geometry::{best_rotation, best_rotations_in_place, cross, dot, norm, norm2, scale, sub, Mat3, Vec3, IDENTITY, POLAR_CHUNK};
use crate::mesh::unit_vertex_normals;
use crate::util::{try_par_collect, try_vec};

impl Binding {
    /// `ρᵢ = Rᵢ δᵢ − δᵢ` with rotations estimated from the current positions.
    pub(super) fn rotated_change(&self, cur: &[Vec3], rho: &mut [Vec3]) -> Result<()> {
        if self.opts.rotation == Rotation::BestFit {
            // As `rotations`, but each chunk's rotations are used at once (no `#V` matrices).
            let normals = unit_vertex_normals(&self.mesh, &self.vf, cur)?;
            rho.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| {
                let i0 = c * POLAR_CHUNK;
                let mut rot = vec![IDENTITY; part.len()];
                self.best_fit_rotations(i0, &mut rot, cur, &normals);
                for (k, (r, m)) in part.iter_mut().zip(&rot).enumerate() {
                    let d = self.delta[i0 + k];
                    *r = sub(mat_vec(m, d), d);
                }
            });
            return Ok(());
        }
        let rot = self.rotations(cur)?;
        rho.par_iter_mut().zip(rot.par_iter()).zip(self.delta.par_iter()).with_min_len(CHUNK).for_each(|((r, m), &d)| {
            *r = sub(mat_vec(m, d), d);
        });
        Ok(())
    }

    /// Per-vertex rotations (rest → `cur`) with the binding's estimator.
    pub fn rotations(&self, cur: &[Vec3]) -> Result<Vec<Mat3>> {
        if let Some(a) = &self.arap {
            return a.rotations(cur);
        }
        let normals = unit_vertex_normals(&self.mesh, &self.vf, cur)?;
        if self.opts.rotation == Rotation::BestFit {
            // Covariances first, then their polar factors four at a time (vectorised).
            let mut out = try_vec(self.n, IDENTITY, "the rotations")?;
            out.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| self.best_fit_rotations(c * POLAR_CHUNK, part, cur, &normals));
            return Ok(out);
        }
        try_par_collect((0..self.n).into_par_iter().with_min_len(CHUNK).map(|i| self.rotation_at(i, cur, &normals)), "the rotations")
    }

    /// Best-fit rotations of the vertices `i0..i0 + out.len()`: their covariances, then the
    /// polar factors, vectorised over the chunk.
    fn best_fit_rotations(&self, i0: usize, out: &mut [Mat3], cur: &[Vec3], normals: &[Vec3]) {
        for (k, m) in out.iter_mut().enumerate() {
            *m = self.covariance(i0 + k, cur, normals);
        }
        best_rotations_in_place(out);
    }

    /// The best-fit covariance `Sᵢ = nᵢ n⁰ᵢᵀ + Σⱼ (xⱼ − xᵢ) e⁰ᵢⱼᵀ/|e⁰ᵢⱼ|²` (zero without neighbours).
    #[inline]
    fn covariance(&self, i: usize, cur: &[Vec3], normals: &[Vec3]) -> Mat3 {
        let (s, e) = (self.nb_ptr[i] as usize, self.nb_ptr[i + 1] as usize);
        if s == e {
            return [[0.0; 3]; 3];
        }
        let mut cov = outer(normals[i], self.rest_normals[i]);
        let xi = cur[i];
        for (&j, &w) in self.nb_idx[s..e].iter().zip(&self.nb_w[s..e]) {
            add_outer(&mut cov, sub(cur[j as usize], xi), w);
        }
        cov
    }

    #[inline]
    fn rotation_at(&self, i: usize, cur: &[Vec3], normals: &[Vec3]) -> Mat3 {
        match self.opts.rotation {
            Rotation::None => IDENTITY,
            Rotation::TangentEdge => {
                let k = self.tangent_nb[i];
                if k == NONE {
                    return IDENTITY;
                }
                match frame(normals[i], sub(cur[k as usize], cur[i])) {
                    Some(f) => mat_mul_bt(&f, &self.rest_frames[i]),
                    None => IDENTITY,
                }
            }
            Rotation::BestFit => {
                let cov = self.covariance(i, cur, normals);
                if cov.iter().flatten().all(|&x| x == 0.0) {
                    IDENTITY
                } else {
                    best_rotation(&cov)
                }
            }
        }
    }
}

/// The orthonormal frame (columns `n`, `t`, `n × t`) of a normal and an edge projected into
/// the tangent plane; `None` when either degenerates.
fn frame(n: Vec3, edge: Vec3) -> Option<Mat3> {
    if norm2(n) == 0.0 {
        return None;
    }
    let t = sub(edge, scale(n, dot(edge, n)));
    let l = norm(t);
    if !(l > 1e-12 * norm(edge)) {
        return None;
    }
    let t = scale(t, 1.0 / l);
    let b = cross(n, t);
    Some([[n[0], t[0], b[0]], [n[1], t[1], b[1]], [n[2], t[2], b[2]]])
}

/// Blender's choice: per vertex the neighbour whose edge is most orthogonal to the normal.
pub(super) fn tangent_frames(x: &[Vec3], normals: &[Vec3], nb_ptr: &[u32], nb_idx: &[u32]) -> (Vec<u32>, Vec<Mat3>) {
    (0..x.len())
        .into_par_iter()
        .map(|i| {
            let mut best = (NONE, f64::INFINITY);
            for &j in &nb_idx[nb_ptr[i] as usize..nb_ptr[i + 1] as usize] {
                let e = sub(x[j as usize], x[i]);
                let l = norm(e);
                if l > 0.0 {
                    let c = (dot(e, normals[i]) / l).abs();
                    if c < best.1 {
                        best = (j, c);
                    }
                }
            }
            match (best.0, best.0 != NONE) {
                (j, true) => match frame(normals[i], sub(x[j as usize], x[i])) {
                    Some(f) => (j, f),
                    None => (NONE, IDENTITY),
                },
                _ => (NONE, IDENTITY),
            }
        })
        .unzip()
}
