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
use crate::geometry::Vec3;
use crate::solve::{pcg, PcgOptions, PcgStop, SymMatrix};
use crate::util::{try_collect, try_vec};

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

/// The kept Lanczos basis of one family input.
pub(super) struct Krylov {
    /// `β₀ = ‖G⁻¹f‖_G` per coordinate (0: that coordinate does not move).
    beta0: [f64; 3],
    /// `α_j`, `β_j` (the coupling of `p_j` and `p_j+1`) per coordinate.
    alpha: Vec<[f64; 3]>,
    beta: Vec<[f64; 3]>,
    /// `p_0 … p_{steps−1}`.
    basis: Vec<Vec<Vec3>>,
    /// Per `p_j+1`: `max_i |p_i|` and `max_i G_i |p_i| / K_ii` per coordinate.
    bound: Vec<[[f64; 3]; 2]>,
    /// The recurrence's state: `p_j = cur · sc`, `p_j−1 = prev · sp` (float64).
    cur: Vec<Vec3>,
    prev: Vec<Vec3>,
    sc: [f64; 3],
    sp: [f64; 3],
    /// `G_i / K_ii` (the bound's second form).
    g_over_k: Vec<f64>,
    /// Vectors of an earlier basis of the same size, reused for new steps (every entry is
    /// written before it is read).
    spare: Vec<Vec<Vec3>>,
}

/// How the Krylov basis is used: the ordinary CG's tolerance (absolute, `CG_TOL` × the
/// diagonal; each λ divides it by `1 + λ`) and the most bytes the basis may keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct KrylovCfg {
    pub(super) cg_tol: f64,
    pub(super) max_bytes: usize,
}

/// `(A x)_i` for one row of a CSR symmetric matrix, three columns.
#[inline]
fn row(a: &SymMatrix, i: usize, x: &[Vec3]) -> Vec3 {
    let p = &*a.pattern;
    let mut s = [0.0; 3];
    for e in p.col_ptr[i] as usize..p.col_ptr[i + 1] as usize {
        let xc = x[p.row_idx[e] as usize];
        let w = a.values[e];
        s[0] += w * xc[0];
        s[1] += w * xc[1];
        s[2] += w * xc[2];
    }
    s
}

fn add3(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn max3(a: Vec3, b: Vec3) -> Vec3 {
    [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])]
}

/// The steps coordinate `c` needs at `sigma`, with the solution coefficients, or `None` when
/// the kept steps are not enough.
fn coefficients(k: &Krylov, c: usize, sigma: f64, tol: f64) -> Option<Vec<f64>> {
    if k.beta0[c] == 0.0 {
        return Some(Vec::new());
    }
    // LDLᵀ of T_m + σI, step by step: the last entry of the m-step solution is y_m / d_m.
    let (mut d, mut y) = (0.0f64, k.beta0[c]);
    for m in 1..=k.alpha.len() {
        let j = m - 1;
        if j == 0 {
            d = k.alpha[0][c] + sigma;
        } else {
            let l = k.beta[j - 1][c] / d;
            d = k.alpha[j][c] + sigma - k.beta[j - 1][c] * l;
            y *= -l;
        }
        let last = y / d;
        let [pmax, pgk] = [k.bound[j][0][c], k.bound[j][1][c]];
        let est = k.beta[j][c] * last.abs() * (pmax / sigma).min(pgk);
        if est <= tol {
            return Some(tridiagonal_solve(k, c, m, sigma));
        }
    }
    None
}

/// `(T_m + σI) t = β₀ e₁` for coordinate `c` (Thomas' algorithm; T_m + σI is SPD).
fn tridiagonal_solve(k: &Krylov, c: usize, m: usize, sigma: f64) -> Vec<f64> {
    let mut d = vec![0.0; m];
    let mut y = vec![0.0; m];
    d[0] = k.alpha[0][c] + sigma;
    y[0] = k.beta0[c];
    for j in 1..m {
        let l = k.beta[j - 1][c] / d[j - 1];
        d[j] = k.alpha[j][c] + sigma - k.beta[j - 1][c] * l;
        y[j] = -l * y[j - 1];
    }
    let mut t = vec![0.0; m];
    t[m - 1] = y[m - 1] / d[m - 1];
    for j in (0..m - 1).rev() {
        t[j] = (y[j] - k.beta[j][c] * t[j + 1]) / d[j];
    }
    t
}

impl Krylov {
    /// Starts the recurrence for `f = r − K b` (no step made yet).
    fn new(fam: &Family, mut spare: Vec<Vec<Vec3>>) -> Result<Krylov> {
        let n = fam.bf.len();
        let mut kb = try_vec(n, [0.0; 3], "the Krylov right-hand side")?;
        fam.k.mul_points(&fam.bf, &mut kb);
        let mut cur = try_vec(n, [0.0; 3], "a Krylov vector")?;
        let parts: Vec<Vec3> = cur
            .par_chunks_mut(ROWS)
            .enumerate()
            .map(|(ch, cs)| {
                let mut s = [0.0; 3];
                for (k, v) in cs.iter_mut().enumerate() {
                    let i = ch * ROWS + k;
                    let g = fam.g[i];
                    for c in 0..3 {
                        let f = fam.r[i][c] - kb[i][c];
                        v[c] = f / g;
                        s[c] += f * f / g;
                    }
                }
                s
            })
            .collect();
        let b2 = parts.iter().fold([0.0; 3], |s, &p| add3(s, p));
        let beta0: Vec3 = b2.map(f64::sqrt);
        let diag = &fam.k.pattern.diag;
        let g_over_k = try_collect((0..n).map(|i| fam.g[i] / fam.k.values[diag[i] as usize]), "the Krylov bounds")?;
        Ok(Krylov {
            beta0,
            alpha: Vec::new(),
            beta: Vec::new(),
            basis: Vec::new(),
            bound: Vec::new(),
            cur,
            prev: try_vec(n, [0.0; 3], "a Krylov vector")?,
            sc: beta0.map(|b| if b > 0.0 { 1.0 / b } else { 0.0 }),
            sp: [0.0; 3],
            g_over_k,
            spare: {
                spare.retain(|v| v.len() == n);
                spare
            },
        })
    }

    /// The kept vectors, for the next input's basis.
    pub(super) fn into_spare(self) -> Vec<Vec<Vec3>> {
        let mut v = self.basis;
        v.extend(self.spare);
        v
    }

    /// One Lanczos step: stores `p_j`, makes `α_j`, `β_j` and `p_j+1` (two fused passes).
    fn step(&mut self, fam: &Family) -> Result<()> {
        let n = self.cur.len();
        let j = self.alpha.len();
        let (sc, sp) = (self.sc, self.sp);
        let beta_prev = if j > 0 { self.beta[j - 1] } else { [0.0; 3] };
        let mut store = match self.spare.pop() {
            Some(v) => v,
            None => try_vec(n, [0.0; 3], "the Krylov basis")?,
        };
        // Pass 1: u = G⁻¹K p_j − β_j−1 p_j−1 (into prev), α_j = p_jᵀ G u; p_j stored.
        let cur = &self.cur;
        let parts: Vec<Vec3> = self
            .prev
            .par_chunks_mut(ROWS)
            .zip(store.par_chunks_mut(ROWS))
            .enumerate()
            .map(|(ch, (ps, st))| {
                let mut s = [0.0; 3];
                for k in 0..ps.len() {
                    let i = ch * ROWS + k;
                    let kp = row(&fam.k, i, cur);
                    let g = fam.g[i];
                    for c in 0..3 {
                        let pj = sc[c] * cur[i][c];
                        let u = sc[c] * kp[c] / g - beta_prev[c] * sp[c] * ps[k][c];
                        ps[k][c] = u;
                        st[k][c] = pj;
                        s[c] += g * pj * u;
                    }
                }
                s
            })
            .collect();
        let alpha = parts.iter().fold([0.0; 3], |s, &p| add3(s, p));
        // Pass 2: w = u − α_j p_j (into prev), β_j² = wᵀ G w, the bounds of w.
        type Sums = (Vec3, Vec3, Vec3);
        let g_over_k = &self.g_over_k;
        let parts: Vec<Sums> = self
            .prev
            .par_chunks_mut(ROWS)
            .enumerate()
            .map(|(ch, ps)| {
                let (mut s, mut pm, mut pg): Sums = ([0.0; 3], [0.0; 3], [0.0; 3]);
                for k in 0..ps.len() {
                    let i = ch * ROWS + k;
                    let g = fam.g[i];
                    for c in 0..3 {
                        let w = ps[k][c] - alpha[c] * sc[c] * cur[i][c];
                        ps[k][c] = w;
                        s[c] += g * w * w;
                        pm[c] = pm[c].max(w.abs());
                        pg[c] = pg[c].max(w.abs() * g_over_k[i]);
                    }
                }
                (s, pm, pg)
            })
            .collect();
        let (b2, pm, pg) = parts.iter().fold(([0.0; 3], [0.0; 3], [0.0; 3]), |a, p| (add3(a.0, p.0), max3(a.1, p.1), max3(a.2, p.2)));
        let mut beta = [0.0; 3];
        let mut next = [0.0; 3];
        for c in 0..3 {
            let b = b2[c].sqrt();
            // A coordinate whose Krylov space is exhausted (or that never moved) stops: its
            // later vectors are zero, so its T_m decouples and the bound is 0.
            if sc[c] != 0.0 && b > 1e-13 * alpha[c].abs().max(f64::MIN_POSITIVE) && b.is_finite() {
                beta[c] = b;
                next[c] = 1.0 / b;
            }
        }
        let alpha = std::array::from_fn(|c| if sc[c] != 0.0 { alpha[c] } else { 0.0 });
        self.alpha.push(alpha);
        self.beta.push(beta);
        self.bound.push([std::array::from_fn(|c| pm[c] * next[c]), std::array::from_fn(|c| pg[c] * next[c])]);
        self.basis.push(store);
        std::mem::swap(&mut self.cur, &mut self.prev);
        self.sp = sc;
        self.sc = next;
        Ok(())
    }

    /// `z = Σ_j t_j p_j` per coordinate, from the kept basis: rows in parallel, the steps in
    /// order, two at a time, on the flat coordinates (twelve at a time, so the three
    /// coordinates' coefficients repeat in a vector register).
    fn combine(&self, t: &[Vec<f64>; 3]) -> Result<Vec<Vec3>> {
        const LANES: usize = 12;
        let n = self.cur.len();
        let steps = t.iter().map(Vec::len).max().unwrap_or(0);
        let mut z = try_vec(n, [0.0; 3], "the Krylov solution")?;
        let coef: Vec<[f64; LANES]> = (0..steps).map(|j| std::array::from_fn(|k| t[k % 3].get(j).copied().unwrap_or(0.0))).collect();
        z.par_chunks_mut(ROWS).enumerate().for_each(|(ch, zs)| {
            let (base, rows) = (ch * ROWS, zs.len());
            let zf = zs.as_flattened_mut();
            let body = zf.len() / LANES * LANES;
            let mut j = 0;
            while j < steps {
                let two = j + 1 < steps;
                let p0 = self.basis[j][base..base + rows].as_flattened();
                let p1 = if two { self.basis[j + 1][base..base + rows].as_flattened() } else { p0 };
                let (c0, c1) = (&coef[j], if two { &coef[j + 1] } else { &[0.0; LANES] });
                for ((zb, a), b) in zf[..body].chunks_exact_mut(LANES).zip(p0.chunks_exact(LANES)).zip(p1.chunks_exact(LANES)) {
                    for k in 0..LANES {
                        zb[k] += c0[k] * a[k] + c1[k] * b[k];
                    }
                }
                for k in body..zf.len() {
                    zf[k] += c0[k % LANES] * p0[k] + c1[k % LANES] * p1[k];
                }
                j += 2;
            }
        });
        Ok(z)
    }

    fn bytes_per_step(&self) -> usize {
        24 * self.cur.len().max(1)
    }
}

impl Family {
    /// The interior solution at `lam` (> 0) through the kept Krylov basis, to the ordinary
    /// CG's tolerance at `lam`, with the solver that made it (`"krylov"`, or `"cg"` where the
    /// check failed or the basis would pass its budget).
    pub(super) fn krylov_solve(&mut self, lam: f64, cfg: KrylovCfg) -> Result<(Vec<Vec3>, &'static str)> {
        let mut kr = match self.krylov.take() {
            Some(k) => k,
            None => {
                let spare = std::mem::take(&mut self.spare);
                Box::new(Krylov::new(self, spare)?)
            }
        };
        let out = self.krylov_in(&mut kr, lam, cfg);
        self.krylov = Some(kr);
        out
    }

    fn krylov_in(&self, kr: &mut Krylov, lam: f64, cfg: KrylovCfg) -> Result<(Vec<Vec3>, &'static str)> {
        let max_steps = MAX_STEPS.min(cfg.max_bytes / kr.bytes_per_step()).min(self.bf.len() + 1);
        let tol = cfg.cg_tol / (1.0 + lam);
        // Each coordinate's coefficients, extending the basis as needed.
        let mut t: [Vec<f64>; 3] = Default::default();
        let mut c = 0;
        while c < 3 {
            match coefficients(kr, c, 1.0 / lam, tol) {
                Some(tc) => {
                    t[c] = tc;
                    c += 1;
                }
                None if kr.alpha.len() < max_steps => kr.step(self)?,
                None => return Ok((self.finish_with_cg(lam, tol, None)?, "cg")),
            }
        }
        let mut y = kr.combine(&t)?;
        y.par_iter_mut().zip(self.bf.par_iter()).with_min_len(ROWS).for_each(|(z, b)| *z = add3(*b, *z));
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
                    let ky = row(&self.k, i, y);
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
        self.krylov.as_ref().map_or(0, |k| k.alpha.len())
    }
}
