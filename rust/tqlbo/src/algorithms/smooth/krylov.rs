// SPDX-License-Identifier: GPL-3.0-or-later
//! The λ-family by Lanczos: one Krylov basis of a fixed input answers every λ
//! (`SmoothParams::krylov`), for a λ slider dragged through values never seen before on a big
//! mesh (the TQ stack's step under a Subdivision), where every value used to be a full CG
//! solve whose iteration count grows with √|λ|.
//!
//! # The method: shifted systems share one Krylov space
//!
//! With `z = y − b` (the displacement of the free vertices) and `σ = 1/|λ|`, the interior
//! system of one step (`system.rs`: `(G/λ + K) y = (G/λ) b + r`, `G = diag(D / W)`,
//! `K = −C_ff`, `r = C_fp x_p`) becomes
//!
//! ```text
//!     (K + σ G) z = f,        f = r − K b        (f does not depend on λ)
//! ```
//!
//! a family of *shifted* systems. In the `G` inner product, the Krylov spaces of `G⁻¹K` and
//! `G⁻¹K + σI` are the same for every σ, so one Lanczos run on `G⁻¹K` from `G⁻¹f` (per
//! coordinate; the three share each mat-vec) gives, for any σ, the CG iterate of that σ's
//! system: `z_m = P_m (T_m + σI)⁻¹ β₀ e₁` with `P_m` the `G`-orthonormal Lanczos vectors and
//! `T_m` their tridiagonal matrix (the multi-shift CG of Frommer & Maass 1999 and Jegerlehner
//! 1996, with the basis kept because the shifts are not known in advance). `G` is the only
//! preconditioner that keeps the shift structure; it is the ordinary path's Jacobi
//! preconditioner exactly for the normalized operator with unit weights (`diag K = D = G`),
//! and close to it otherwise.
//!
//! The solver is [`crate::solve::ShiftedLanczos`] (`solve/shifted.rs`); this file makes the
//! family's system, the check and the fallback.
//!
//! A λ change then costs the small tridiagonal solve and one pass over the kept basis
//! (`z = Σ t_j p_j`), plus the check below — no mat-vec loop. The first λ of an input runs the
//! Lanczos recurrence (two fused passes per step, as the ordinary CG), and a λ needing more
//! steps than were made continues it. Memory: the basis is kept in float64, `24 n` bytes per
//! step (≈ 10 MB per step at 439k vertices; ~50–70 steps at λ = 31), at most
//! [`MAX_BASIS_BYTES`].
//!
//! # When it stops, and the check
//!
//! The ordinary CG stops when every row's Jacobi correction `|ρ_i| / A_ii` is at most
//! `tol = CG_TOL · diagonal / (1 + |λ|)`. After `m` steps the residual of σ's system is
//! `ρ = −β_m t_m G p_m` (the Lanczos relation), so its Jacobi correction is bounded by
//! `β_m |t_m| · min(max_i |p_m,i| / σ, max_i G_i |p_m,i| / K_ii)` — per coordinate, from two
//! numbers kept per Lanczos vector. Each coordinate uses the smallest `m` whose bound passes:
//! a function of σ and of the basis's first vectors only. Then the result's true Jacobi
//! correction is computed (one mat-vec): above [`CHECK_SLACK`]`· tol`, or a basis that would
//! pass [`MAX_BASIS_BYTES`] or [`MAX_STEPS`], the ordinary CG finishes the solve (started from
//! the Krylov result, or from `b` as the ordinary path is).
//!
//! Why float64: a float32 basis changes `z` by about `6e-8 · |z|`, invisible in Blender's
//! float32 positions, but that rounding is high-frequency noise, whose Jacobi correction is
//! its own size rather than `1/(1 + |λ|)` of it: measured on the camel, it failed the check by
//! 3.5× at λ = −31 and 86× at λ = −240, where the float64 basis passes at 0.9× (every λ).
//!
//! Why only the normalized operator: the shift structure allows one preconditioner, `G`. For
//! the normalized operator `G = D / W` is the Jacobi diagonal (up to the weights); for the
//! area-weighted one it is the mass `M / W`, which ignores how the cotangent weights grow on
//! small faces: spot needed 740–980 Lanczos steps where Jacobi CG needs tens. So
//! `krylov` with `use_normalized = false` takes the ordinary path.
//!
//! # Why it is deterministic
//!
//! The Lanczos recurrence is a function of the input alone (every sum in fixed row chunks,
//! added in chunk order), each step's vectors and coefficients do not depend on how many steps
//! follow, and the `m` used for σ and the reconstruction read only the first `m` vectors, in a
//! fixed order. So a λ's result is the same whether the basis was made for it, for a larger
//! |λ| before it, or after a reset — whatever λs came before.

use rayon::prelude::*;

use super::family::Family;
use crate::error::Result;
use crate::geometry::{add, Vec3};
use crate::solve::{pcg, PcgOptions, PcgStop, ShiftedLanczos};
use crate::util::try_vec;

/// Most memory the basis may take by default (bytes; `Smoother::set_krylov_budget`).
/// A λ needing more is solved by the ordinary CG.
pub const MAX_BASIS_BYTES: usize = 2 << 30;
/// Most Lanczos steps.
pub const MAX_STEPS: usize = 2000;
/// The Krylov result's true Jacobi correction may be this many times the CG tolerance (the
/// drift of the recurrence's residual from the true one) before CG finishes the solve.
pub const CHECK_SLACK: f64 = 4.0;
/// Rows per chunk of the passes and their sums (chunk sums are added in chunk order).
const ROWS: usize = 4096;

/// How the Krylov basis is used: the ordinary CG's tolerance (absolute, `CG_TOL` × the
/// diagonal; each λ divides it by `1 + λ`) and the most bytes the basis may keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct KrylovCfg {
    pub(super) cg_tol: f64,
    pub(super) max_bytes: usize,
}

impl Family {
    /// The interior solution at `lam` (> 0) through the kept Krylov basis, to the ordinary
    /// CG's tolerance at `lam`, with the solver that made it (`"krylov"`, or `"cg"` where the
    /// check failed or the basis would pass its budget).
    pub(super) fn krylov_solve(&mut self, lam: f64, cfg: KrylovCfg) -> Result<(Vec<Vec3>, &'static str)> {
        let mut kr = match self.krylov.take() {
            Some(k) => k,
            None => {
                // f = r − K b.
                let mut f = try_vec(self.bf.len(), [0.0; 3], "the Krylov right-hand side")?;
                self.k.mul_points(&self.bf, &mut f);
                f.par_iter_mut().zip(self.r.par_iter()).with_min_len(ROWS).for_each(|(f, r)| *f = std::array::from_fn(|c| r[c] - f[c]));
                let spare = std::mem::take(&mut self.spare);
                Box::new(ShiftedLanczos::new(&self.k, &self.g, &f, spare)?)
            }
        };
        let out = self.krylov_in(&mut kr, lam, cfg);
        self.krylov = Some(kr);
        out
    }

    fn krylov_in(&self, kr: &mut ShiftedLanczos, lam: f64, cfg: KrylovCfg) -> Result<(Vec<Vec3>, &'static str)> {
        let max_steps = MAX_STEPS.min(cfg.max_bytes / kr.bytes_per_step()).min(self.bf.len() + 1);
        let tol = cfg.cg_tol / (1.0 + lam);
        // Each coordinate's coefficients, extending the basis as needed.
        let mut t: [Vec<f64>; 3] = Default::default();
        let mut c = 0;
        while c < 3 {
            match kr.coefficients(c, 1.0 / lam, tol) {
                Some(tc) => {
                    t[c] = tc;
                    c += 1;
                }
                None if kr.steps() < max_steps => kr.step(&self.k, &self.g)?,
                None => return Ok((self.finish_with_cg(lam, tol, None)?, "cg")),
            }
        }
        let mut y = kr.combine(&t)?;
        y.par_iter_mut().zip(self.bf.par_iter()).with_min_len(ROWS).for_each(|(z, b)| *z = add(*b, *z));
        if self.jacobi_correction(lam, &y)? <= CHECK_SLACK * tol {
            return Ok((y, "krylov"));
        }
        Ok((self.finish_with_cg(lam, tol, Some(y))?, "cg"))
    }

    /// The largest Jacobi correction `|ρ_i| / A_ii` of `y` in the ordinary system at `lam`.
    fn jacobi_correction(&self, lam: f64, y: &[Vec3]) -> Result<f64> {
        let sigma = 1.0 / lam;
        let diag = &self.k.pattern.diag;
        let parts: Vec<f64> = (0..y.len().div_ceil(ROWS))
            .into_par_iter()
            .map(|ch| {
                let mut worst = 0.0f64;
                for i in ch * ROWS..((ch + 1) * ROWS).min(y.len()) {
                    let ky = self.k.row_points(i, y);
                    let g = self.g[i] * sigma;
                    let a = g + self.k.values[diag[i] as usize];
                    for c in 0..3 {
                        // ρ = S b + r − (S + K) y with S = σ G.
                        let rho = g * self.bf[i][c] + self.r[i][c] - g * y[i][c] - ky[c];
                        let e = rho.abs() / a;
                        worst = if e.is_nan() || worst.is_nan() { f64::NAN } else { worst.max(e) };
                    }
                }
                worst
            })
            .collect();
        let worst = parts.iter().fold(0.0f64, |a, &b| if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) });
        Ok(if worst.is_finite() { worst } else { f64::INFINITY })
    }

    /// The ordinary path's CG on the system at `lam`, from `start` (or from `b`, as the
    /// ordinary path starts), with Cholesky when CG fails.
    fn finish_with_cg(&self, lam: f64, tol: f64, start: Option<Vec<Vec3>>) -> Result<Vec<Vec3>> {
        let (a, rhs) = self.system(lam)?;
        let mut y = match start {
            Some(y) => y,
            None => crate::util::try_to_vec(&self.bf, "the Krylov start")?,
        };
        let budget = 3 * crate::solve::spectrum::cg_iterations(&a, super::CG_TOL).max(50);
        let solved = pcg(&a, &rhs, &mut y, PcgOptions::new(PcgStop::JacobiCorrection(tol), budget, a.n()));
        crate::scratch::keep_f64(a.values);
        match solved {
            Ok(_) => Ok(y),
            Err(_) => self.exact(lam),
        }
    }

    /// Floats kept by the Krylov basis (for the memory report).
    pub(super) fn krylov_steps(&self) -> usize {
        self.krylov.as_ref().map_or(0, |k| k.steps())
    }
}
