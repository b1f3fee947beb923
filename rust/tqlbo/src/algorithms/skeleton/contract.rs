// SPDX-License-Identifier: GPL-3.0-or-later
//! Iterative Laplacian contraction (thesis eq. 6-1 and 6-3; Au et al. 2008 §3).
//!
//! Each iteration solves, in least squares,
//!
//! ```text
//! [ W_L L        ]            [ 0            ]
//! [ W_H          ] X(t+1)  =  [ W_H X(t)     ]
//! [ W_D Π1, W_D Π2 ]          [ W_D Π X(t)   ]   (only with W_D > 0)
//! ```
//!
//! through the normal equations `(W_L² LᵀL + W_H² + W_D² P) X = W_H² X(t) + W_D² P X(t)`,
//! where `P_i = I − n_i n_iᵀ` projects onto the tangent plane of vertex `i` (the two planes of
//! eq. 6-3 both contain the normal line, so `Π1ᵀΠ1 + Π2ᵀΠ2 = I − n nᵀ` for orthonormal plane
//! normals): the plane constraint makes the attraction anisotropic — weak along the normal,
//! strong across it. `W_D` is given relative to `W_H,i`, so the anisotropy keeps its meaning
//! as the attraction grows.
//!
//! The sparsity of `LᵀL` (the 2-ring) depends on connectivity only: the pattern, its Cholesky
//! symbolic analysis (AMD) and the transposition map are built once; every iteration
//! re-assembles the operator, refills values and refactors numerically.
//!
//! Without the plane constraint the three coordinates share one `n × n` matrix. With it, the
//! system is `A = B ⊗ I₃ − blockdiag(W_D² n nᵀ)` with `B = W_L² LᵀL + diag(W_H² + W_D²)`; it is
//! solved by conjugate gradients ([`crate::solve::operator_cg`]) preconditioned with the factor
//! of `B` (the same pattern), whose preconditioned spectrum lies in `[1/(1 + w_d²), 1]` —
//! measured 3–5× faster than factoring the `3n × 3n` block system, with the same result. The
//! linear algebra (factor, refined solve, CG) is `solve/`'s; this file builds the systems.

use rayon::prelude::*;

use super::{Options, Stop};
use crate::error::{Error, Result};
use crate::geometry::{cross, dot, norm, scale, sub, Vec3};
use crate::mesh::{vertex_normals, Mesh, VertexFaces};
use crate::operators::{Assembler, MassKind, Pattern};
use crate::solve::{operator_cg, CgStop, Cholesky, CholeskyOptions, OperatorCgOptions, SquarePlan, SymMatrix};
use crate::util::{split_mut_at, try_collect, try_to_vec, try_vec, try_with_capacity};

const ROWS: usize = 1024;

/// Signed volume (divergence theorem over the fan triangles) and area of polygons.
pub fn volume_and_area(mesh: &Mesh, pos: &[Vec3]) -> (f64, f64) {
    let mut vol = 0.0;
    let mut area = 0.0;
    for f in mesh.faces() {
        let o = pos[f[0] as usize];
        for k in 1..f.len() - 1 {
            let (a, b) = (pos[f[k] as usize], pos[f[k + 1] as usize]);
            vol += dot(o, cross(a, b)) / 6.0;
            area += 0.5 * norm(cross(sub(a, o), sub(b, o)));
        }
    }
    (vol, area)
}

/// The per-component contraction state.
pub(crate) struct Contractor {
    mesh: Mesh<'static>,
    /// Vertex → faces, for the plane constraint's normals.
    faces: VertexFaces,
    assembler: Assembler,
    pub pos: Vec<Vec3>,
    area0: Vec<f64>,
    ref_sum: Vec<f64>,
    wl: f64,
    measure0: f64,
    pub use_volume: bool,
    pub ratio: f64,
    pub iteration: usize,
    pub stop: Option<Stop>,
    /// `LᵀL` (the conditioned rows are not symmetric, their pattern is).
    plan: SquarePlan,
    chol: Option<Cholesky>,
    opts: Options,
    /// Per-iteration history: (W_L, ratio).
    pub history: Vec<(f64, f64)>,
}

impl Contractor {
    pub fn new(mesh: Mesh<'static>, pos: Vec<Vec3>, n_faces: usize, opts: &Options) -> Result<Contractor> {
        let assembler = Assembler::new(&mesh, opts.kind)?;
        let lap = assembler.assemble(&mesh, &pos, MassKind::Ring)?;
        let area0: Vec<f64> = try_collect(lap.mass().iter().map(|m| 3.0 * m), "the contraction's rest areas")?;
        let mut ref_sum = lap.weight_sums();
        let mut valid: Vec<f64> = try_with_capacity(ref_sum.len(), "the contraction's valid weight sums")?;
        valid.extend(ref_sum.iter().copied().filter(|s| s.is_finite() && *s > 0.0));
        let median = if valid.is_empty() {
            1.0
        } else {
            let k = valid.len() / 2;
            *valid.select_nth_unstable_by(k, f64::total_cmp).1
        };
        for s in ref_sum.iter_mut() {
            if !(s.is_finite() && *s > 0.0) {
                *s = median;
            }
        }
        let (vol, area) = volume_and_area(&mesh, &pos);
        // Unit area after normalisation: a closed component of any sensible shape encloses far
        // more than 1e-6; below that it is flat (or open and degenerate): measure area instead.
        let use_volume = vol.abs() > 1e-6 * area.powf(1.5);
        let measure0 = if use_volume { vol.abs() } else { area };
        let wl0 = opts.wl0.unwrap_or_else(|| default_wl0(n_faces));
        let plan = SquarePlan::new(assembler.pattern().sym_pattern())?;
        let stop = if measure0 > 0.0 && opts.max_iterations > 0 { None } else { Some(Stop::MaxIterations) };
        Ok(Contractor {
            faces: mesh.vertex_faces()?,
            mesh,
            assembler,
            pos,
            area0,
            ref_sum,
            wl: wl0.min(opts.wl_max),
            measure0,
            use_volume,
            ratio: 1.0,
            iteration: 0,
            stop,
            plan,
            chol: None,
            opts: opts.clone(),
            history: Vec::new(),
        })
    }

    /// One iteration; sets `stop` when done.
    pub fn step(&mut self) -> Result<()> {
        if self.stop.is_some() {
            return Ok(());
        }
        let o = self.opts.clone();
        let n = self.pos.len();
        let lap = self.assembler.assemble(&self.mesh, &self.pos, MassKind::Ring)?;
        let wh: Vec<f64> = try_collect(
            lap.mass().iter().zip(&self.area0).map(|(&m, &a0)| {
                let a = 3.0 * m;
                let w = if a > 0.0 && a0 > 0.0 {
                    o.wh0 * (a0 / a).sqrt()
                } else if a0 > 0.0 {
                    o.wh_max
                } else {
                    o.wh0
                };
                if w.is_finite() {
                    w.min(o.wh_max)
                } else {
                    o.wh_max
                }
            }),
            "the contraction's attraction weights",
        )?;
        let (_, mut lv, _) = lap.into_parts();
        condition_rows(self.assembler.pattern(), &mut lv, &self.ref_sum, o.row_cap);
        let mut ltl = try_vec(self.plan.product.nnz(), 0.0, "the contraction's LᵀL")?;
        self.plan.compute(&lv, None, &mut ltl);
        drop(lv);
        let wl2 = self.wl * self.wl;
        let new_pos = if o.wd > 0.0 {
            // Unit normals (None where the one-ring is degenerate: no plane constraint there).
            let normals: Vec<Option<Vec3>> = try_collect(
                vertex_normals(&self.mesh, &self.faces, &self.pos)?.iter().map(|nv| {
                    let l = norm(*nv);
                    (l > 0.0 && l.is_finite()).then(|| [nv[0] / l, nv[1] / l, nv[2] / l])
                }),
                "the contraction's unit normals",
            )?;
            let wd2: Vec<f64> = try_collect(
                wh.iter().zip(&normals).map(|(w, nv)| if nv.is_some() { (o.wd * w).powi(2) } else { 0.0 }),
                "the plane weights",
            )?;
            let mut values = ltl;
            values.par_iter_mut().for_each(|v| *v *= wl2);
            let mut bm = SymMatrix { pattern: self.plan.product.clone(), values };
            for i in 0..n {
                bm.add_diag(i, wh[i] * wh[i] + wd2[i]);
            }
            // b_i = W_H² x_i + W_D² (I − n nᵀ) x_i
            let b: Vec<Vec3> = try_collect(
                (0..n).map(|i| {
                    let x = self.pos[i];
                    let t = match normals[i] {
                        Some(u) => sub(x, scale(u, dot(u, x))),
                        None => [0.0; 3],
                    };
                    std::array::from_fn(|k| wh[i] * wh[i] * x[k] + wd2[i] * t[k])
                }),
                "the contraction's right-hand side",
            )?;
            self.solve_planes(&bm, &wd2, &normals, &b)?
        } else {
            let mut values = ltl;
            values.par_iter_mut().for_each(|v| *v *= wl2);
            let mut a = SymMatrix { pattern: self.plan.product.clone(), values };
            for (i, w) in wh.iter().enumerate() {
                a.add_diag(i, w * w);
            }
            let b: Vec<Vec3> = try_collect(
                self.pos.iter().zip(&wh).map(|(x, w)| [w * w * x[0], w * w * x[1], w * w * x[2]]),
                "the contraction's right-hand side",
            )?;
            self.solve_points(&a, &b)?
        };
        if let Some(v) = new_pos.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(Error::solver(format!(
                "contraction iteration {} produced a non-finite position at vertex {v}",
                self.iteration + 1
            )));
        }
        self.iteration += 1;
        let (vol, area) = volume_and_area(&self.mesh, &new_pos);
        let m = if self.use_volume { vol.abs() } else { area };
        let ratio = m / self.measure0;
        self.history.push((self.wl, ratio));
        if ratio > self.ratio {
            // Growing again: keep the previous, smaller state.
            self.stop = Some(Stop::Stalled);
            return Ok(());
        }
        self.pos = new_pos;
        self.ratio = ratio;
        self.wl = (self.wl * o.sl).min(o.wl_max);
        if ratio <= o.volume_ratio {
            self.stop = Some(Stop::VolumeRatio);
        } else if self.iteration >= o.max_iterations {
            self.stop = Some(Stop::MaxIterations);
        }
        Ok(())
    }

    fn factor(&mut self, a: &SymMatrix) -> Result<()> {
        match &mut self.chol {
            Some(c) => c.refactor(a),
            None => {
                self.chol = Some(Cholesky::new(a, CholeskyOptions::default())?);
                Ok(())
            }
        }
    }

    /// Cholesky solve of three right-hand sides plus one step of iterative refinement
    /// ([`Cholesky::solve_points_refined`]).
    fn solve_points(&mut self, a: &SymMatrix, b: &[Vec3]) -> Result<Vec<Vec3>> {
        self.factor(a)?;
        self.chol.as_ref().unwrap().solve_points_refined(a, b)
    }

    /// The coupled system of the plane constraint, `A X = b` with
    /// `A = B ⊗ I₃ − blockdiag(W_D,i² n_i n_iᵀ)` and `B = W_L² LᵀL + diag(W_H² + W_D²)`:
    /// conjugate gradients on the 3-vector field ([`operator_cg`]), preconditioned by the
    /// Cholesky factor of `B` (same pattern as without the constraint, so the symbolic analysis
    /// is shared) and started at `B⁻¹ b`. With `W_D,i = w_d·W_H,i` the preconditioned spectrum
    /// lies in `[1/(1 + w_d²), 1]`: a handful of iterations, each one 3-column triangular
    /// solve, instead of a `3n × 3n` factorisation. Converged at a relative residual of 1e-11;
    /// a breakdown or the iteration limit is accepted down to 1e-6 (as far as rounding allows).
    fn solve_planes(&mut self, bm: &SymMatrix, wd2: &[f64], normals: &[Option<Vec3>], b: &[Vec3]) -> Result<Vec<Vec3>> {
        self.factor(bm)?;
        let chol = self.chol.as_ref().unwrap();
        let apply = |x: &[Vec3], y: &mut [Vec3]| {
            bm.mul_points(x, y);
            y.par_iter_mut().enumerate().for_each(|(i, yi)| {
                if let Some(u) = normals[i] {
                    let c = wd2[i] * dot(u, x[i]);
                    for k in 0..3 {
                        yi[k] -= c * u[k];
                    }
                }
            });
        };
        let mut x = try_to_vec(b, "the plane-constrained solution")?;
        chol.solve_points(&mut x)?;
        let rep =
            operator_cg(apply, |z: &mut [Vec3]| chol.solve_points(z), b, &mut x, OperatorCgOptions { tolerance: 1e-11, max_iter: 200 })?;
        if rep.stop == CgStop::Converged || rep.relative_residual <= 1e-6 {
            return Ok(x);
        }
        let rel = rep.relative_residual;
        Err(Error::solver(format!("the plane-constrained contraction solve did not converge (relative residual {rel:.1e})")))
    }
}

/// Makes every Laplacian row usable: non-finite entries become 0; a row whose weight sum
/// exceeds `cap` × its reference sum is scaled down to that bound; a row with a non-positive
/// weight sum (all faces degenerate, or obtuse angles dominating) becomes the umbrella row of
/// its neighbours with the reference magnitude. Rows of `C` are non-positive on the diagonal.
fn condition_rows(p: &Pattern, v: &mut [f64], ref_sum: &[f64], cap: f64) {
    let n = p.n();
    let rp = p.row_ptr();
    let bounds: Vec<usize> = (0..=n.div_ceil(ROWS)).map(|b| rp[(b * ROWS).min(n)] as usize).collect();
    let diag = p.diag();
    split_mut_at(v, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
        let e0 = bounds[b];
        for i in b * ROWS..((b + 1) * ROWS).min(n) {
            let (s, t) = (rp[i] as usize - e0, rp[i + 1] as usize - e0);
            let d = diag[i] as usize - e0;
            let row = &mut part[s..t];
            let dl = d - s;
            let mut sum = 0.0;
            for (k, x) in row.iter_mut().enumerate() {
                if k == dl {
                    continue;
                }
                if !x.is_finite() {
                    *x = 0.0;
                }
                sum += *x;
            }
            let deg = row.len() - 1;
            if deg == 0 {
                row[dl] = 0.0;
                continue;
            }
            let r = ref_sum[i];
            // `!(a > b)` also catches NaN.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let broken = !(sum > 1e-12 * r);
            if broken {
                // Umbrella row. (For quads under TQLBO the pattern also holds the diagonals;
                // they count as neighbours, as in the uniform operator of the same pattern.)
                let u = r / deg as f64;
                for (k, x) in row.iter_mut().enumerate() {
                    *x = if k == dl { -r } else { u };
                }
                continue;
            }
            let f = if sum > cap * r { cap * r / sum } else { 1.0 };
            for (k, x) in row.iter_mut().enumerate() {
                if k != dl {
                    *x *= f;
                }
            }
            row[dl] = -sum * f;
        }
    });
}

/// Default `W_L,0` for a component of `n_faces` faces at unit area: `10⁻³ / Ā` with `Ā = 1/F`
/// the mean face area. A tube of radius `r` sampled with vertex area `A_v` first contracts by
/// `1 / (1 + (W_L A_v / r²)²)`; with `W_L ∝ 1/Ā` that rate, and so the number of iterations,
/// does not depend on the resolution. (Au's `1/(10√Ā)` agrees at F ≈ 10⁴ and loses about one
/// iteration per factor 4 in faces beyond.)
pub(crate) fn default_wl0(n_faces: usize) -> f64 {
    1e-3 * n_faces.max(1) as f64
}
