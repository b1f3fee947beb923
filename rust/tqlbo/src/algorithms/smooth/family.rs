// SPDX-License-Identifier: GPL-3.0-or-later
//! The λ-family: one implicit step of fixed inputs solved for many `lambda_factor`s
//! (`SmoothParams::family`), for an animated λ (the thesis's 48-shape family, Fig. 3-1:
//! λ keyed 0 → −240 over 48 frames) where every frame used to be a full sparse solve.
//!
//! # The method: a reduced basis on a fixed λ ladder
//!
//! Multiplied by λ, the interior system of one step is affine in λ:
//!
//! ```text
//!     (G + λ K) y = G b + λ r,     G = diag(D / W),  K = −C_ff,  r = C_fp x_p
//! ```
//!
//! (`b` the input positions of the free vertices, `x_p` the fixed vertices and the already
//! solved boundary curve, which does not depend on λ). Its solution is a smooth function of λ,
//! so a handful of exact solutions ("snapshots") spans it to many digits. The snapshots are
//! taken at a **fixed ladder** `λ_k = 2^(k/2)` ([`LADDER_MIN`]…[`LADDER_MAX`], half an octave
//! apart), each by the ordinary exact path (the interior system of `system.rs`, factored by
//! [`Block::cholesky`] on the kept symbolic analysis — so a snapshot is bit-identical to a
//! `solver="cholesky"` smooth at `λ_k`). A requested λ uses the ladder points within
//! [`WINDOW_OCTAVES`] octaves of it (8–9 snapshots; the window is clamped to the ladder's
//! ends), computed on demand, and the Galerkin solution in the span of
//!
//! ```text
//!     b,  y_lo − b,  y_lo+1 − y_lo,  …,  y_hi − y_hi−1      (each field's 3 coordinates)
//! ```
//!
//! a basis of `p = 3 (m + 1)` columns: `(Yᵀ G Y + λ Yᵀ K Y) c = Yᵀ (G b + λ r)`, `y = Y c`.
//! The differences matter: the raw snapshots are nearly parallel (a basis condition number
//! of 1e9–1e11 on the 90k sword), the differences are not (1e4–1e6), so the small Gram
//! matrices can be formed directly and solved by a Jacobi-scaled dense Cholesky with the
//! accuracy of a QR of the tall basis (measured on the 90k sword: identical errors, 1e-11 …
//! 1e-8 of the bounding-box diagonal over λ ∈ [3, 240]) and without its cost. The Gram
//! matrices of a window (`p × p`, tiny) are kept per window; a new λ in a known window
//! costs the dense solve, one `n × p` product and the check below.
//!
//! # The check, and the fallback
//!
//! Every reduced solution is checked a posteriori: with the residual
//! `ρ = G (y − b) + λ (K y − r)`, the estimate `max_i ‖ρ_i‖ / G_i` must be at most
//! [`FAMILY_TOL`] (1e-6) of the bounding-box diagonal. When the off-diagonal weights of `C` are
//! non-negative (uniform weights, cotan weights without obtuse angles) `G + λK` is an M-matrix
//! with row margin `G_i`, and the estimate bounds the max-norm error of `y` — the discrete
//! maximum principle; otherwise it is an estimate. It is pessimistic: the Galerkin residual
//! oscillates, and the bound assumes the worst (a residual of one sign everywhere). Measured on
//! the real models (`tests/family.rs`; λ from 0.37 to 1200 and −240): the bound is 20–500× the
//! true error, which is ≤ 4e-9 of the diagonal on the sword (22k and subdivided to 90k), the
//! camel and spot, and ≤ 1.6e-8 on the open mixed hybrid with weights and a border λ — inside
//! the ~1e-7 target (float32 positions resolve ~3e-8) with the bound at 1e-6; a bound of 1e-7
//! would send half the camel's frames to the fallback for errors of 2e-9. A failed check (or a
//! non-finite small system) falls back to the exact solve at λ, the same computation as the
//! ordinary Cholesky path (bit for bit). Windows wider than two octaves do not help: the
//! small Gram system's rounding then dominates (measured: the bound grows at large λ).
//!
//! # Why it is deterministic
//!
//! The snapshots used for λ are a function of λ alone (the window), each snapshot is the
//! deterministic exact solve at its ladder point (computed again after an eviction or a
//! cache reset, it is bit-identical), the Gram sums are taken in fixed row chunks added in
//! chunk order, and the check is a function of the result. So a frame's result depends only
//! on that frame's inputs, never on which λs were evaluated before — no warm start. Any
//! change of the inputs (positions, weights, `|lambda_border|`, `use_normalized`, `mass`,
//! compared bit for bit) drops the family; the operator kind and the mesh are the Smoother's.
//!
//! # Scope, cost and memory
//!
//! One step only: `iterations == 1` (with more, every step starts from the previous one's
//! result, so nothing is shared between λs and the ordinary path runs; so it does for λ = 0).
//! The sign of λ (inflation), the axes, volume preservation and the boundary curve are
//! applied exactly as by the ordinary path ([`Smoother::apply_step`]); only the interior solve
//! is replaced. Snapshots cost one numeric factorisation each (~0.1–0.25 s at 90k); a new
//! window one mat-vec per field and the Gram sums (tens of ms at 90k); a new λ in a known
//! window a few ms. At most [`MAX_SNAPSHOTS`] snapshots are kept (`24 · 24 n` bytes: 52 MB at
//! 90k vertices); the one farthest from the requested window is dropped first. Besides them
//! the family keeps the operator, `−C_ff` and a few `n`-vectors (~35 MB at 90k).
//! `Smoother::clear_family` frees it all; `Smoother::prepare_family` makes the snapshots of a
//! list of λs ahead of the calls (the results are the same without it).

use std::collections::BTreeMap;
use std::sync::Arc;

use rayon::prelude::*;

use super::system::{coupling, interior_system, negated_block, Block};
use super::{SmoothParams, Smoother};
use crate::error::Result;
use crate::geometry::{norm, Vec3};
use crate::operators::{Laplacian, MassKind};
use crate::scratch;
use crate::solve::{dense::semidefinite_solve, SymMatrix};
use crate::util::{try_collect, try_to_vec, try_vec};

/// Accepted error estimate of a reduced solution, as a fraction of the bounding-box diagonal.
pub const FAMILY_TOL: f64 = 1e-6;
/// Ladder indices: `λ_k = 2^(k/2)` for `k` in `LADDER_MIN..=LADDER_MAX` (1/16 … 2^17, past
/// [`super::MAX_LAMBDA`]).
pub const LADDER_MIN: i32 = -8;
pub const LADDER_MAX: i32 = 34;
/// Half-width of a window, in octaves of λ (`WINDOW_OCTAVES · 2` ladder steps each side).
pub const WINDOW_OCTAVES: i32 = 2;
/// Most snapshots kept.
pub const MAX_SNAPSHOTS: usize = 24;
/// Basis columns whose pivot in the scaled Gram matrix is below this are left out (they are
/// in the span of the others to rounding: a coordinate that does not move, the differences
/// of snapshots that no longer change at large λ).
const DROP_PIVOT: f64 = 1e-14;
/// Rows per chunk of the Gram sums (chunk sums are added in chunk order).
const ROWS_PER_CHUNK: usize = 4096;

/// The ladder's λ at index `k`.
pub fn ladder_lambda(k: i32) -> f64 {
    (f64::from(k) * 0.5).exp2()
}

/// The ladder indices `lo..=hi` a solve at `lam` (> 0) uses.
pub fn window(lam: f64) -> (i32, i32) {
    let half = 2 * WINDOW_OCTAVES;
    let t = (2.0 * lam.log2()).clamp(f64::from(LADDER_MIN + half), f64::from(LADDER_MAX - half));
    ((t - f64::from(half)).ceil() as i32, (t + f64::from(half)).floor() as i32)
}

/// What a family depends on besides λ (compared bit for bit).
struct Key {
    positions: Vec<Vec3>,
    weights: Vec<f64>,
    lambda_border: u64,
    normalized: bool,
    mass: MassKind,
    /// The Krylov path (`SmoothParams::krylov`) or the ladder.
    krylov: bool,
}

impl Key {
    fn matches(&self, x: &[Vec3], w: &[f64], params: &SmoothParams) -> bool {
        self.lambda_border == params.lambda_border.abs().to_bits()
            && self.normalized == params.use_normalized
            && self.mass == params.mass
            && self.krylov == params.krylov
            && self.positions.len() == x.len()
            && self.positions.iter().zip(x).all(|(a, b)| (0..3).all(|k| a[k].to_bits() == b[k].to_bits()))
            && self.weights.len() == w.len()
            && self.weights.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

/// The Gram matrices of one window's basis (row-major `p × p`) and its right-hand sides.
struct Reduced {
    p: usize,
    mg: Vec<f64>,
    mk: Vec<f64>,
    fg: Vec<Vec3>,
    fr: Vec<Vec3>,
}

/// The kept λ-family of one set of inputs (see the module docs).
pub(super) struct Family {
    key: Key,
    l: Laplacian,
    /// Row scale `D` (or `M`) of every vertex.
    d: Vec<f64>,
    pub(super) block: Arc<Block>,
    /// The input positions with the solved boundary curve: the step's data for fixed vertices.
    pub(super) base: Vec<Vec3>,
    /// Boundary vertices that moved, and their number (`None`: none).
    pub(super) b_free: Vec<bool>,
    pub(super) boundary_vertices: Option<usize>,
    /// `−C_ff`, `G = D/W`, `b` and `r = C_fp x_p` on the block's rows.
    pub(super) k: SymMatrix,
    pub(super) g: Vec<f64>,
    pub(super) bf: Vec<Vec3>,
    pub(super) r: Vec<Vec3>,
    snapshots: BTreeMap<i32, Vec<Vec3>>,
    windows: BTreeMap<(i32, i32), Reduced>,
    /// The Lanczos basis of the Krylov path (`SmoothParams::krylov`, see [`super::krylov`]),
    /// and the vectors of the previous input's basis it may reuse.
    pub(super) krylov: Option<Box<crate::solve::ShiftedLanczos>>,
    pub(super) spare: Vec<Vec<Vec3>>,
}

/// How the interior of a family step was solved.
pub(super) enum Solved {
    /// The reduced-basis solution passed the check.
    Reduced(Vec<Vec3>),
    /// The direct solve at λ (the check failed), and the solver that made it.
    Exact(Vec<Vec3>, &'static str),
    /// No interior vertex is free.
    Nothing,
}

impl Family {
    /// The ordinary path's interior system at `lam`: the matrix and the right-hand side.
    pub(super) fn system(&self, lam: f64) -> Result<(SymMatrix, Vec<Vec3>)> {
        interior_system(&self.block, &self.l, &self.d, &self.key.weights, lam, &self.key.positions, &self.base)
    }

    /// The exact interior solve at `lam`: the ordinary path's system and Cholesky factor.
    pub(super) fn exact(&self, lam: f64) -> Result<Vec<Vec3>> {
        let (a, mut y) = self.system(lam)?;
        let chol = self.block.cholesky(&a)?;
        chol.solve_points(&mut y)?;
        scratch::keep_f64(a.values);
        Ok(y)
    }

    /// Makes sure the snapshots `lo..=hi` exist, dropping the farthest others beyond the cap.
    fn ensure_snapshots(&mut self, lo: i32, hi: i32) -> Result<()> {
        for k in lo..=hi {
            if self.snapshots.contains_key(&k) {
                continue;
            }
            while self.snapshots.len() >= MAX_SNAPSHOTS {
                // Farthest from the window (ties: the larger index); never one inside it.
                let far = *self.snapshots.keys().filter(|&&j| j < lo || j > hi).max_by_key(|&&j| ((j - (lo + hi) / 2).abs(), j)).unwrap();
                self.snapshots.remove(&far);
                self.windows.retain(|&(a, b), _| far < a || far > b);
            }
            let y = self.exact(ladder_lambda(k))?;
            self.snapshots.insert(k, y);
        }
        Ok(())
    }

    /// The basis fields of window `lo..=hi`: `b`, `y_lo − b`, `y_k − y_k−1`.
    fn fields(&self, lo: i32, hi: i32) -> Vec<&[Vec3]> {
        let mut f: Vec<&[Vec3]> = vec![&self.bf];
        f.extend((lo..=hi).map(|k| self.snapshots[&k].as_slice()));
        f
    }

    /// Basis field `f` at vertex `i` from the raw fields: `b`, then the differences
    /// `y_lo − b`, `y_k − y_k−1`.
    #[inline]
    fn basis_value(raw: &[&[Vec3]], f: usize, i: usize) -> Vec3 {
        if f == 0 {
            raw[0][i]
        } else {
            let (a, b) = (raw[f][i], raw[f - 1][i]);
            [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
        }
    }

    /// Row `i` of the basis (`p = 3 · fields` values) from the raw fields.
    #[inline]
    fn basis_row(raw: &[&[Vec3]], i: usize, out: &mut [f64]) {
        for f in 0..raw.len() {
            out[3 * f..3 * f + 3].copy_from_slice(&Self::basis_value(raw, f, i));
        }
    }

    /// The Gram matrices of window `lo..=hi` (its snapshots exist).
    fn reduce(&self, lo: i32, hi: i32) -> Result<Reduced> {
        let raw = self.fields(lo, hi);
        let nf = raw.len();
        let p = 3 * nf;
        let n = self.bf.len();
        // K applied to each basis field.
        let mut kf: Vec<Vec<Vec3>> = Vec::with_capacity(nf);
        let mut field = try_vec(n, [0.0; 3], "the family's basis field")?;
        for f in 0..nf {
            field.par_iter_mut().enumerate().for_each(|(i, v)| *v = Self::basis_value(&raw, f, i));
            let mut out = try_vec(n, [0.0; 3], "the family's basis field")?;
            self.k.mul_points(&field, &mut out);
            kf.push(out);
        }
        drop(field);
        // Chunked sums of the upper triangles and the right-hand sides.
        let width = p * p * 2 + 6 * p;
        let parts: Vec<Vec<f64>> = (0..n.div_ceil(ROWS_PER_CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut acc = vec![0.0; width];
                let mut y = vec![0.0; p];
                let mut ky = vec![0.0; p];
                for i in c * ROWS_PER_CHUNK..((c + 1) * ROWS_PER_CHUNK).min(n) {
                    Self::basis_row(&raw, i, &mut y);
                    for f in 0..nf {
                        ky[3 * f..3 * f + 3].copy_from_slice(&kf[f][i]);
                    }
                    let g = self.g[i];
                    for a in 0..p {
                        let (ga, ya) = (g * y[a], y[a]);
                        let row = &mut acc[a * p..(a + 1) * p];
                        for b in a..p {
                            row[b] += ga * y[b];
                        }
                        let row = &mut acc[p * p + a * p..p * p + (a + 1) * p];
                        for b in a..p {
                            row[b] += ya * ky[b];
                        }
                        let t = &mut acc[2 * p * p + 6 * a..2 * p * p + 6 * a + 6];
                        for k in 0..3 {
                            t[k] += ga * self.bf[i][k];
                            t[3 + k] += ya * self.r[i][k];
                        }
                    }
                }
                acc
            })
            .collect();
        let mut acc = vec![0.0; width];
        for part in &parts {
            acc.iter_mut().zip(part).for_each(|(s, v)| *s += v);
        }
        let mut mg = try_vec(p * p, 0.0, "the family's Gram matrix")?;
        let mut mk = try_vec(p * p, 0.0, "the family's Gram matrix")?;
        for a in 0..p {
            for b in a..p {
                mg[a * p + b] = acc[a * p + b];
                mg[b * p + a] = acc[a * p + b];
                mk[a * p + b] = acc[p * p + a * p + b];
                mk[b * p + a] = acc[p * p + a * p + b];
            }
        }
        let fg = (0..p).map(|a| [acc[2 * p * p + 6 * a], acc[2 * p * p + 6 * a + 1], acc[2 * p * p + 6 * a + 2]]).collect();
        let fr = (0..p).map(|a| [acc[2 * p * p + 6 * a + 3], acc[2 * p * p + 6 * a + 4], acc[2 * p * p + 6 * a + 5]]).collect();
        Ok(Reduced { p, mg, mk, fg, fr })
    }

    /// The reduced solution at `lam` in window `lo..=hi`, or `None` if its small system is
    /// not finite.
    fn reduced_solution(&self, lam: f64, lo: i32, hi: i32) -> Result<Option<Vec<Vec3>>> {
        let red = &self.windows[&(lo, hi)];
        let p = red.p;
        let a: Vec<f64> = red.mg.iter().zip(&red.mk).map(|(g, k)| g + lam * k).collect();
        let mut coef: Vec<Vec3> = (0..p).map(|i| std::array::from_fn(|c| red.fg[i][c] + lam * red.fr[i][c])).collect();
        if !matches!(semidefinite_solve(&a, p, &mut coef, DROP_PIVOT), Some(k) if k > 0) {
            return Ok(None);
        }
        let raw = self.fields(lo, hi);
        let n = self.bf.len();
        let mut y = try_vec(n, [0.0; 3], "the family's solution")?;
        y.par_iter_mut().enumerate().with_min_len(1024).for_each_init(
            || vec![0.0; p],
            |row, (i, yi)| {
                Self::basis_row(&raw, i, row);
                let mut v = [0.0; 3];
                for (a, &ra) in row.iter().enumerate() {
                    for c in 0..3 {
                        v[c] += ra * coef[a][c];
                    }
                }
                *yi = v;
            },
        );
        Ok(Some(y))
    }

    /// The check's estimate `max_i ‖G_i (y_i − b_i) + λ ((K y)_i − r_i)‖ / G_i`.
    fn error_estimate(&self, lam: f64, y: &[Vec3]) -> Result<f64> {
        let mut ky = try_vec(y.len(), [0.0; 3], "the family's residual")?;
        self.k.mul_points(y, &mut ky);
        let est = (0..y.len())
            .into_par_iter()
            .map(|i| {
                let g = self.g[i];
                let res: Vec3 = std::array::from_fn(|c| g * (y[i][c] - self.bf[i][c]) + lam * (ky[i][c] - self.r[i][c]));
                norm(res) / g
            })
            .reduce(|| 0.0, |a, b| if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) });
        Ok(if est.is_finite() { est } else { f64::INFINITY })
    }

    /// The interior solution at `lam` (> 0): reduced when it passes the check at `tol`
    /// (absolute), exact otherwise.
    pub(super) fn solve(&mut self, lam: f64, tol: f64) -> Result<Solved> {
        if self.bf.is_empty() {
            return Ok(Solved::Nothing);
        }
        let (lo, hi) = window(lam);
        self.ensure_snapshots(lo, hi)?;
        if !self.windows.contains_key(&(lo, hi)) {
            let red = self.reduce(lo, hi)?;
            self.windows.insert((lo, hi), red);
        }
        if let Some(y) = self.reduced_solution(lam, lo, hi)? {
            let est = self.error_estimate(lam, &y)?;
            if est <= tol {
                return Ok(Solved::Reduced(y));
            }
        }
        Ok(Solved::Exact(self.exact(lam)?, "cholesky"))
    }

    /// Number of kept snapshots.
    pub(super) fn snapshots(&self) -> usize {
        self.snapshots.len()
    }
}

impl Smoother {
    /// The family of these inputs: the kept one if its key matches, else a new one (the
    /// operator assembled, the boundary solved, the interior block set up — as the ordinary
    /// path does).
    pub(super) fn family_for(
        &mut self,
        x: &[Vec3],
        w: &[f64],
        params: &SmoothParams,
        interior_free: &[bool],
        boundary_free: &[bool],
    ) -> Result<Box<Family>> {
        // A new input's Krylov basis reuses the last one's vectors (no fresh pages to fault in).
        let mut spare = Vec::new();
        if let Some(mut f) = self.family.take() {
            if f.key.matches(x, w, params) {
                return Ok(f);
            }
            spare = f.krylov.take().map(|k| k.into_spare()).unwrap_or_default();
        }
        let l = self.assembler.assemble(&self.mesh, x, params.mass)?;
        let mut base = try_to_vec(x, "the family's step data")?;
        let mut b_free = try_to_vec(boundary_free, "the family's boundary flags")?;
        let boundary_vertices = self.boundary_stage(x, w, params.lambda_border.abs(), &mut b_free, &mut base, true, &mut None)?;
        let (d, block) = self.interior_setup(&l, interior_free, params.use_normalized)?;
        let k = negated_block(&block, &l, try_vec(block.pattern.nnz(), 0.0, "the family's operator")?);
        let r = coupling(&block, &l, &base)?;
        let g = try_collect(block.vertices.iter().map(|&v| d[v as usize] / w[v as usize]), "the family's row scale")?;
        let bf = try_collect(block.vertices.iter().map(|&v| x[v as usize]), "the family's positions")?;
        let key = Key {
            positions: try_to_vec(x, "the family's key")?,
            weights: try_to_vec(w, "the family's key")?,
            lambda_border: params.lambda_border.abs().to_bits(),
            normalized: params.use_normalized,
            mass: params.mass,
            krylov: params.krylov,
        };
        Ok(Box::new(Family {
            key,
            l,
            d,
            block,
            base,
            b_free,
            boundary_vertices,
            k,
            g,
            bf,
            r,
            snapshots: BTreeMap::new(),
            windows: BTreeMap::new(),
            krylov: None,
            spare,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_are_a_function_of_lambda_and_stay_on_the_ladder() {
        assert_eq!(window(1.0), (-4, 4));
        assert_eq!(window(2.0), (-2, 6));
        assert_eq!(window(2.1), (-1, 6));
        for lam in [1e-9, 1e-3, 0.3, 5.0, 240.0, 1e5] {
            let (lo, hi) = window(lam);
            assert!(LADDER_MIN <= lo && lo <= hi && hi <= LADDER_MAX, "{lam}: {lo}..{hi}");
            assert!(hi - lo >= 7 && hi - lo <= 8);
        }
        assert_eq!(ladder_lambda(2), 2.0);
        assert_eq!(ladder_lambda(-8), 1.0 / 16.0);
        assert!(ladder_lambda(LADDER_MAX) > super::super::MAX_LAMBDA);
    }
}
