// SPDX-License-Identifier: GPL-3.0-or-later
//! One dab's system (see the module documentation of [`super`]): the faces touching a free
//! vertex, their pair weights scattered into the free rows of the cached pattern, the fixed
//! neighbours moved to the right-hand side, the SPD form `(diag(D/W) − |λ| C_II) X = …`, and
//! its solve — PCG on the calling thread for brush-sized systems, or a [`Cholesky`] whose
//! symbolic analysis is kept while the free set does not change (simplicial below
//! [`SUPERNODAL_FROM`] unknowns, sequential up to [`PAR_ROWS`]).

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use super::{BrushSolver, Dab, DabParams, DabStats, EnhanceBrush, AUTO_PCG_UP_TO, NOT_FREE, NO_SLOT, PAR_ROWS, PCG_TOLERANCE};
use crate::error::{Error, Result};
use crate::geometry::{norm, sub, Vec3};
use crate::mesh::{MAX_COORDINATE, MIN_EXTENT};
use crate::operators::{FaceWeights, Kind};
use crate::solve::{pcg, Cholesky, CholeskyOptions, Layout, Par, PcgOptions, PcgStop, SymMatrix, SymPattern};
use crate::util::{out_of_memory, try_collect, try_to_vec, try_vec, try_with_capacity};

/// Cholesky uses the supernodal factorisation from this many free vertices on (simplicial
/// below: measured faster on small dabs).
const SUPERNODAL_FROM: usize = 1000;
/// Below this many faces a dab evaluates face weights on one thread.
const PAR_FACES: usize = 4096;
/// PCG iteration cap.
const PCG_MAX_ITER: usize = 20_000;

impl EnhanceBrush {
    /// The system of one dab on its free vertices, solved: assembles the free rows from the
    /// faces touching them, eliminates the fixed neighbours, solves, and steps.
    pub(super) fn solve_free(&mut self, positions: &[Vec3], free: &[(u32, f64)], params: &DabParams) -> Result<Dab> {
        let t0 = Instant::now();
        let k = free.len();
        for (l, &(v, _)) in free.iter().enumerate() {
            self.local[v as usize] = l as u32;
        }
        // Faces touching a free vertex, each once.
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.face_stamp.iter_mut().for_each(|s| *s = 0);
            self.stamp = 1;
        }
        let mut faces: Vec<u32> = Vec::new();
        for &(v, _) in free {
            let of = self.faces.of(v as usize);
            faces.try_reserve(of.len()).map_err(|_| out_of_memory((faces.len() + of.len()) * 4, "the dab's faces"))?;
            for &f in of {
                if self.face_stamp[f as usize] != self.stamp {
                    self.face_stamp[f as usize] = self.stamp;
                    faces.push(f);
                }
            }
        }
        // Every corner of those faces enters the system: it must be finite and in the supported
        // range (crate::mesh::check_geometry's rules, applied to the dab's region only, so a dab
        // stays O(region)).
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for &f in &faces {
            for &v in self.mesh.face(f as usize) {
                let p = positions[v as usize];
                if !(p[0].abs() <= MAX_COORDINATE && p[1].abs() <= MAX_COORDINATE && p[2].abs() <= MAX_COORDINATE) {
                    return Err(if p.iter().all(|c| c.is_finite()) {
                        Error::mesh(format!(
                            "vertex {v} has a coordinate out of the supported range ({:e}, {:e}, {:e}): coordinates must be \
                             at most {MAX_COORDINATE:e} in magnitude; scale the mesh down",
                            p[0], p[1], p[2]
                        ))
                    } else {
                        Error::mesh(format!("vertex {v} has a non-finite coordinate ({}, {}, {})", p[0], p[1], p[2]))
                    });
                }
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        let extent = if faces.is_empty() { 0.0 } else { norm(sub(hi, lo)) };
        if extent > 0.0 && extent < MIN_EXTENT {
            return Err(Error::mesh(format!(
                "the brushed region is too small for the supported range: its bounding box diagonal is {extent:e}, the \
                 minimum is {MIN_EXTENT:e}; scale the mesh up"
            )));
        }

        // Per-face pair weights, in the layout's canonical order.
        let layout = self.layout;
        let kind = self.kind;
        let mesh = &self.mesh;
        let mut offsets = try_with_capacity(faces.len() + 1, "the dab's face offsets")?;
        offsets.push(0usize);
        for &f in &faces {
            let c = layout.count(mesh.face(f as usize).len());
            offsets.push(offsets.last().unwrap() + c);
        }
        let mut pair_w = try_vec(*offsets.last().unwrap(), 0.0f64, "the dab's pair weights")?;
        {
            let eval = |f: u32, out: &mut [f64], scratch: &mut FaceWeights| scratch.eval(kind, mesh.face(f as usize), positions, out);
            if faces.len() < PAR_FACES {
                let mut scratch = FaceWeights::default();
                let mut rest = &mut pair_w[..];
                for (q, &f) in faces.iter().enumerate() {
                    let (head, tail) = std::mem::take(&mut rest).split_at_mut(offsets[q + 1] - offsets[q]);
                    eval(f, head, &mut scratch);
                    rest = tail;
                }
            } else {
                let chunk = 1024;
                let bounds: Vec<usize> = (0..=faces.len().div_ceil(chunk)).map(|b| offsets[(b * chunk).min(faces.len())]).collect();
                let parts = crate::util::split_mut_at(&mut pair_w, &bounds);
                parts.into_par_iter().enumerate().for_each_init(FaceWeights::default, |scratch, (b, part)| {
                    let base = bounds[b];
                    for q in b * chunk..((b + 1) * chunk).min(faces.len()) {
                        eval(faces[q], &mut part[offsets[q] - base..offsets[q + 1] - base], scratch);
                    }
                });
            }
        }

        // Local rows: each free vertex's cached pattern row; weights scattered by binary search.
        let rp = &self.row_ptr;
        let ci = &self.col_idx;
        let mut lrow = try_with_capacity(k + 1, "the dab's row pointers")?;
        lrow.push(0usize);
        for &(v, _) in free {
            let v = v as usize;
            lrow.push(lrow.last().unwrap() + (rp[v + 1] - rp[v]) as usize);
        }
        let mut w_row = try_vec(*lrow.last().unwrap(), 0.0f64, "the dab's row weights")?;
        let local = &self.local;
        let add = |i: u32, j: u32, slot: u16, w: f64, w_row: &mut [f64]| {
            let li = local[i as usize];
            if li == NOT_FREE {
                return;
            }
            let pos = if slot != NO_SLOT {
                slot as usize
            } else {
                let (s, e) = (rp[i as usize] as usize, rp[i as usize + 1] as usize);
                // The pattern holds every pair of every face: the search cannot fail.
                match ci[s..e].binary_search(&j) {
                    Ok(pos) => pos,
                    Err(_) => return,
                }
            };
            w_row[lrow[li as usize] + pos] += w;
        };
        let slots = &self.pair_slot;
        for (q, &f) in faces.iter().enumerate() {
            let face = mesh.face(f as usize);
            let w = &pair_w[offsets[q]..offsets[q + 1]];
            let sl = &slots[self.face_pairs[f as usize] as usize..self.face_pairs[f as usize + 1] as usize];
            let mut p = 0;
            layout.for_each(face.len(), |a, b| {
                let (i, j) = (face[a], face[b]);
                add(i, j, sl[p][0], w[p], &mut w_row);
                add(j, i, sl[p][1], w[p], &mut w_row);
                p += 1;
            });
        }
        if kind == Kind::Uniform {
            // The uniform Laplacian has weight 1 per edge, however many faces share it.
            w_row.iter_mut().for_each(|w| *w = if *w > 0.0 { 1.0 } else { 0.0 });
        }

        // Weight sums and the fixed-free split.
        let mut dsum = try_vec(k, 0.0f64, "the dab's weight sums")?;
        for li in 0..k {
            let v = free[li].0 as usize;
            let s: f64 = (lrow[li]..lrow[li + 1]).filter(|&e| ci[rp[v] as usize + e - lrow[li]] as usize != v).map(|e| w_row[e]).sum();
            dsum[li] = s;
        }
        let movable = try_collect(dsum.iter().map(|&d| d > 0.0 && d.is_finite()), "the dab's movable flags")?;

        // The SPD system (diag(D/W) − |λ| C_II) X = diag(D/W) V_I + |λ| C_IB V_B.
        let lam = params.strength.abs();
        let mut col_ptr = try_with_capacity(k + 1, "the dab system's column pointers")?;
        col_ptr.push(0u32);
        let mut row_idx: Vec<u32> = try_with_capacity(w_row.len(), "the dab system's row indices")?;
        let mut diag = try_with_capacity(k, "the dab system's diagonal")?;
        let mut values: Vec<f64> = try_with_capacity(w_row.len(), "the dab system's values")?;
        let mut rhs = try_vec(k, [0.0f64; 3], "the dab system's right-hand side")?;
        for li in 0..k {
            let (v, wv) = free[li];
            let v = v as usize;
            let base = rp[v] as usize;
            let pv = positions[v];
            let d_over_w = dsum[li] / wv;
            let mut b = if movable[li] { [d_over_w * pv[0], d_over_w * pv[1], d_over_w * pv[2]] } else { pv };
            for e in lrow[li]..lrow[li + 1] {
                let j = ci[base + e - lrow[li]] as usize;
                if j == v {
                    diag.push(row_idx.len() as u32);
                    row_idx.push(li as u32);
                    values.push(if movable[li] { d_over_w + lam * dsum[li] } else { 1.0 });
                    continue;
                }
                let lj = local[j];
                let w = w_row[e];
                if lj == NOT_FREE || !movable[lj as usize] {
                    if movable[li] {
                        let pj = positions[j];
                        b = [b[0] + lam * w * pj[0], b[1] + lam * w * pj[1], b[2] + lam * w * pj[2]];
                    }
                    if lj != NOT_FREE {
                        // Keep the entry (as zero) so the pattern only depends on the free set.
                        row_idx.push(lj);
                        values.push(0.0);
                    }
                } else {
                    row_idx.push(lj);
                    values.push(if movable[li] { -lam * w } else { 0.0 });
                }
            }
            col_ptr.push(row_idx.len() as u32);
            rhs[li] = b;
        }
        let nnz = values.len();
        let pattern = Arc::new(SymPattern { n: k, col_ptr, row_idx, diag });
        let a = SymMatrix { pattern, values };
        let t_assemble = t0.elapsed().as_secs_f64();

        // Solve.
        let t1 = Instant::now();
        let use_pcg = match params.solver {
            BrushSolver::Pcg => true,
            BrushSolver::Cholesky => false,
            BrushSolver::Auto => params.strength.abs() <= AUTO_PCG_UP_TO,
        };
        let mut x: Vec<Vec3> = try_collect(free.iter().map(|&(v, _)| positions[v as usize]), "the dab's solution")?;
        let mut stats = DabStats { free: k, faces: faces.len(), nnz, used_pcg: use_pcg, ..Default::default() };
        let free_ids: Vec<u32> = try_collect(free.iter().map(|&(v, _)| v), "the dab's vertex ids")?;
        if use_pcg {
            // Position corrections below PCG_TOLERANCE · r / (1 + |λ|) per row bound the
            // error by about PCG_TOLERANCE · r (the Jacobi-scaled system's smallest
            // eigenvalue is at least 1 / (1 + |λ|)).
            let tol_abs = PCG_TOLERANCE * params.radius / (1.0 + lam);
            let opts = PcgOptions { stop: PcgStop::JacobiCorrection(tol_abs), max_iter: PCG_MAX_ITER, parallel: k > PAR_ROWS };
            stats.iterations = pcg(&a, &rhs, &mut x, opts)?.iterations;
        } else {
            let reuse = matches!(&self.last_symbolic, Some((ids, _)) if *ids == free_ids);
            if !reuse {
                let layout = if k >= SUPERNODAL_FROM { Layout::Supernodal } else { Layout::Simplicial };
                let par = if k > PAR_ROWS { Par::rayon(0) } else { Par::Seq };
                let sym = Cholesky::analyse(&a, CholeskyOptions { layout, par })?;
                self.last_symbolic = Some((try_to_vec(&free_ids, "the dab's kept vertex ids")?, sym));
            }
            stats.reused_symbolic = reuse;
            let sym = self.last_symbolic.as_ref().unwrap().1.clone();
            x.copy_from_slice(&rhs);
            Cholesky::with_symbolic(sym, &a)?.solve_points(&mut x)?;
        }
        // V_new = V + sign(λ)(V' − V); fixed vertices keep their coordinates exactly.
        let sign = params.strength.signum();
        let mut out = try_with_capacity(k, "the dab's new positions")?;
        for li in 0..k {
            let pv = positions[free[li].0 as usize];
            if !movable[li] {
                out.push(pv);
                continue;
            }
            let xi = x[li];
            let p = if sign > 0.0 { xi } else { [pv[0] - (xi[0] - pv[0]), pv[1] - (xi[1] - pv[1]), pv[2] - (xi[2] - pv[2])] };
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                return Err(Error::solver(format!("the brush solve gave a non-finite position at vertex {}", free[li].0)));
            }
            out.push(p);
        }
        stats.t_assemble = t_assemble;
        stats.t_solve = t1.elapsed().as_secs_f64();
        Ok(Dab { indices: free_ids, positions: out, stats })
    }
}
