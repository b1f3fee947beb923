// SPDX-License-Identifier: GPL-3.0-or-later
//! Shifted SPD systems `(K + σG) z = f` for many σ > 0 from one kept Lanczos basis (three
//! right-hand sides sharing each mat-vec): the multi-shift CG of Frommer & Maass (1999) and
//! Jegerlehner (1996), with the basis kept because the shifts are not known in advance.
//!
//! In the `G` inner product the Krylov spaces of `G⁻¹K` and `G⁻¹K + σI` are the same for every
//! σ, so one Lanczos run on `G⁻¹K` from `G⁻¹f` gives, for any σ, the CG iterate of that σ's
//! system: `z_m = P_m (T_m + σI)⁻¹ β₀ e₁` with `P_m` the `G`-orthonormal Lanczos vectors and
//! `T_m` their tridiagonal matrix. A σ then costs a tridiagonal solve and one pass over the
//! kept vectors; a σ needing more steps than were made continues the recurrence
//! ([`ShiftedLanczos::step`]).
//!
//! **When a coordinate stops.** After `m` steps the residual of σ's system is
//! `ρ = −β_m t_m G p_m` (the Lanczos relation), so its Jacobi correction `max_i |ρ_i| / A_ii`
//! (`A = K + σG`) is bounded by `β_m |t_m| · min(max_i |p_m,i| / σ, max_i G_i |p_m,i| / K_ii)`,
//! from two numbers kept per vector. [`ShiftedLanczos::coefficients`] returns the
//! coefficients of the smallest `m` whose bound passes: a function of σ and of the basis's
//! first vectors only. The caller checks the true residual of the result.
//!
//! **Deterministic.** Every sum is taken in fixed row chunks added in chunk order, each step's
//! vectors and coefficients do not depend on how many steps follow, and a σ reads only the
//! first `m` vectors, in a fixed order: a σ's result is the same whatever was asked before.
//!
//! **Memory.** `24 n` bytes per step (float64: a float32 basis's rounding is high-frequency
//! noise whose Jacobi correction is its own size, which fails CG tolerances at large 1/σ).

use rayon::prelude::*;

use super::SymMatrix;
use crate::error::Result;
use crate::geometry::{add, Vec3};
use crate::util::{try_collect, try_vec};

/// Rows per chunk of the passes and their sums (chunk sums are added in chunk order).
const ROWS: usize = 4096;

/// A kept Lanczos basis of `(K, G, f)` (see the module docs).
pub struct ShiftedLanczos {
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

fn max3(a: Vec3, b: Vec3) -> Vec3 {
    [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])]
}

/// The steps coordinate `c` needs at `sigma`, with the solution coefficients, or `None` when
/// the kept steps are not enough.
fn coefficients_of(k: &ShiftedLanczos, c: usize, sigma: f64, tol: f64) -> Option<Vec<f64>> {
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
fn tridiagonal_solve(k: &ShiftedLanczos, c: usize, m: usize, sigma: f64) -> Vec<f64> {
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

impl ShiftedLanczos {
    /// Starts the recurrence for `(K + σG) z = f` (no step made yet). `K` must be symmetric
    /// positive semi-definite with a positive diagonal, `G` positive. `spare`: vectors of an
    /// earlier basis to reuse (those of another length are dropped).
    pub fn new(k: &SymMatrix, g: &[f64], f: &[Vec3], mut spare: Vec<Vec<Vec3>>) -> Result<ShiftedLanczos> {
        let n = f.len();
        let mut cur = try_vec(n, [0.0; 3], "a Krylov vector")?;
        let parts: Vec<Vec3> = cur
            .par_chunks_mut(ROWS)
            .enumerate()
            .map(|(ch, cs)| {
                let mut s = [0.0; 3];
                for (kk, v) in cs.iter_mut().enumerate() {
                    let i = ch * ROWS + kk;
                    for c in 0..3 {
                        v[c] = f[i][c] / g[i];
                        s[c] += f[i][c] * f[i][c] / g[i];
                    }
                }
                s
            })
            .collect();
        let b2 = parts.iter().fold([0.0; 3], |s, &p| add(s, p));
        let beta0: Vec3 = b2.map(f64::sqrt);
        let diag = &k.pattern.diag;
        let g_over_k = try_collect((0..n).map(|i| g[i] / k.values[diag[i] as usize]), "the Krylov bounds")?;
        Ok(ShiftedLanczos {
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
    pub fn into_spare(self) -> Vec<Vec<Vec3>> {
        let mut v = self.basis;
        v.extend(self.spare);
        v
    }

    /// One Lanczos step: stores `p_j`, makes `α_j`, `β_j` and `p_j+1` (two fused passes).
    /// `a` (the `K`) and `g` are those of [`ShiftedLanczos::new`].
    pub fn step(&mut self, a: &SymMatrix, g: &[f64]) -> Result<()> {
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
                    let kp = a.row_points(i, cur);
                    let g = g[i];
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
        let alpha = parts.iter().fold([0.0; 3], |s, &p| add(s, p));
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
                    let g = g[i];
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
        let (b2, pm, pg) = parts.iter().fold(([0.0; 3], [0.0; 3], [0.0; 3]), |a, p| (add(a.0, p.0), max3(a.1, p.1), max3(a.2, p.2)));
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
    pub fn combine(&self, t: &[Vec<f64>; 3]) -> Result<Vec<Vec3>> {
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

    /// Bytes one more step keeps.
    pub fn bytes_per_step(&self) -> usize {
        24 * self.cur.len().max(1)
    }

    /// The coefficients `t` of coordinate `c` at `sigma` for [`ShiftedLanczos::combine`]: the
    /// smallest number of steps whose residual bound is at most `tol`, or `None` when the
    /// steps made are not enough ([`ShiftedLanczos::step`] makes more).
    pub fn coefficients(&self, c: usize, sigma: f64, tol: f64) -> Option<Vec<f64>> {
        coefficients_of(self, c, sigma, tol)
    }

    /// Steps made.
    pub fn steps(&self) -> usize {
        self.alpha.len()
    }
}
