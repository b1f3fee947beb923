// SPDX-License-Identifier: GPL-3.0-or-later
//! Sparse Cholesky `A = LLᵀ`: the one factorisation of the crate (smoothing, the brush,
//! deformation and contraction all use it).
//!
//! Three steps, kept apart the way faer keeps them (faer 0.24, its low-level
//! `sparse::linalg::cholesky` API):
//!
//! 1. **Symbolic** ([`Cholesky::analyse`] → [`Symbolic`]): AMD ordering, elimination tree,
//!    supernodes — a function of the pattern only, shared (`Arc`) by every factor of matrices on
//!    that pattern, and with it the layout of our triangular sweeps ([`super::supernodal`]).
//! 2. **Numeric** ([`Cholesky::with_symbolic`], [`Cholesky::refactor`]): faer's simplicial or
//!    supernodal factorisation, parallel as [`CholeskyOptions::par`] says.
//! 3. **Solve** ([`Cholesky::solve_points`]): three right-hand sides stored as points. A
//!    supernodal factor is solved by our tree-parallel sweeps, a simplicial one by faer.
//!
//! # Why one type with options
//!
//! The tools call it in three patterns, and each has its fastest path behind the same API:
//!
//! * **factor once, solve many** (deformation: one bind, then two sweeps per pose; contraction
//!   and plane-constrained CG: many solves per factor) — [`Layout::Supernodal`], parallel:
//!   the tree-parallel sweeps are what make a pose at ~90k vertices ~25 ms;
//! * **factor per call, small systems on a foreign thread** (a brush dab: 500–50k unknowns,
//!   from Blender's thread) — [`Layout::Simplicial`] below 1k unknowns (faster there),
//!   supernodal above, and [`Par::Seq`] up to 20k unknowns, because handing work to rayon's pool
//!   from a foreign thread costs tens of microseconds per call, more than a small solve;
//! * **refactor per iteration, reuse the analysis** (smoothing iterations, families of shapes,
//!   contraction steps) — [`CholeskyOptions::default`]: faer's own choice of layout and its
//!   default (global) parallelism, exactly what faer's high-level `Llt` does.
//!
//! The numeric factor is the same floating-point computation as faer's high-level solver for
//! the same options; the sweeps differ from faer's solve only in the order of the additions.
//!
//! Errors: [`Error::Solver`] when the matrix is not positive definite (or memory runs out),
//! never a panic.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering};
use faer::sparse::linalg::SupernodalThreshold;
use faer::{Conj, Par, Side};
use rayon::prelude::*;

use super::supernodal::Supernodal;
use super::sym::{SymMatrix, SymPattern};
use crate::error::{Error, Result};
use crate::geometry::{norm, sub, Vec3};
use crate::util::{try_collect, try_to_vec, try_vec};

/// Largest relative error of a kept factor's bind-time check solve ([`Cholesky::check_error`])
/// that a tool accepts: above it Laplacian Deform falls back to the QR of its least-squares
/// matrix and its ARAP energy refuses to bind (`algorithms::deform::ACCURACY_LIMIT` is this
/// value).
pub const ACCURACY_LIMIT: f64 = 1e-6;

/// Which numeric layout the factor uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// faer's choice by the flop ratio of the two (its default).
    #[default]
    Auto,
    /// Dense supernodes (solved by our tree-parallel sweeps): big factors, many solves.
    Supernodal,
    /// Column by column: small systems.
    Simplicial,
}

/// How a factorisation is made and solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CholeskyOptions {
    pub layout: Layout,
    /// Parallelism of the numeric factorisation and of the solves ([`Par::Seq`]: the calling
    /// thread only, no rayon call).
    pub par: Par,
}

impl Default for CholeskyOptions {
    /// faer's defaults: automatic layout, its default global parallelism (all of rayon's pool).
    fn default() -> Self {
        CholeskyOptions { layout: Layout::Auto, par: faer::get_global_parallelism() }
    }
}

impl CholeskyOptions {
    /// Supernodal on rayon's pool: factor once, solve many (see the module documentation).
    pub fn solve_many() -> CholeskyOptions {
        CholeskyOptions { layout: Layout::Supernodal, ..Default::default() }
    }
}

/// The symbolic analysis of a pattern (ordering, elimination tree, supernodes) and the layout
/// of the triangular sweeps: everything about a factor that does not depend on the values.
#[derive(Debug)]
pub struct Symbolic {
    faer: SymbolicCholesky<u32>,
    pattern: Arc<SymPattern>,
    opts: CholeskyOptions,
    /// Our sweeps (supernodal factors only).
    sweeps: Option<Supernodal>,
}

impl Symbolic {
    /// Entries of the factor `L`.
    pub fn factor_nnz(&self) -> usize {
        self.faer.len_val()
    }
    /// Whether the factor is supernodal.
    pub fn is_supernodal(&self) -> bool {
        self.sweeps.is_some()
    }
    /// The options it was made with.
    pub fn options(&self) -> CholeskyOptions {
        self.opts
    }
    /// The analysed pattern.
    pub fn pattern(&self) -> &Arc<SymPattern> {
        &self.pattern
    }
}

/// A numeric factor `A = LLᵀ` on a shared [`Symbolic`] analysis.
#[derive(Debug, Clone)]
pub struct Cholesky {
    symbolic: Arc<Symbolic>,
    values: Vec<f64>,
}

impl Cholesky {
    /// Symbolic analysis of `a`'s pattern (AMD ordering).
    pub fn analyse(a: &SymMatrix, opts: CholeskyOptions) -> Result<Arc<Symbolic>> {
        let threshold = match opts.layout {
            Layout::Auto => SupernodalThreshold::AUTO,
            Layout::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
            Layout::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
        };
        let params = CholeskySymbolicParams { supernodal_flop_ratio_threshold: threshold, ..Default::default() };
        let faer = factorize_symbolic_cholesky(a.as_faer().symbolic(), Side::Lower, SymmetricOrdering::Amd, params)
            .map_err(|e| Error::solver(format!("sparse Cholesky analysis failed: {e:?}")))?;
        let sweeps = Supernodal::new(&faer, opts.par)?;
        Ok(Arc::new(Symbolic { faer, pattern: a.pattern.clone(), opts, sweeps }))
    }

    /// Analyses and factors `a` (symmetric positive definite).
    pub fn new(a: &SymMatrix, opts: CholeskyOptions) -> Result<Cholesky> {
        Self::with_symbolic(Self::analyse(a, opts)?, a)
    }

    /// Factors `a` re-using a symbolic analysis of its pattern.
    pub fn with_symbolic(symbolic: Arc<Symbolic>, a: &SymMatrix) -> Result<Cholesky> {
        let mut values = Vec::new();
        values.try_reserve_exact(symbolic.factor_nnz()).map_err(|_| Error::solver("out of memory for the Cholesky factor"))?;
        values.resize(symbolic.factor_nnz(), 0.0);
        let mut c = Cholesky { symbolic, values };
        c.refactor(a)?;
        Ok(c)
    }

    /// Numeric refactorisation of a matrix with the analysed pattern.
    pub fn refactor(&mut self, a: &SymMatrix) -> Result<()> {
        let s = &*self.symbolic;
        if !Arc::ptr_eq(&s.pattern, &a.pattern) && *s.pattern != *a.pattern {
            return Err(Error::solver("refactor: the matrix pattern changed since the analysis"));
        }
        let par = s.opts.par;
        let mut mem = MemBuffer::try_new(s.faer.factorize_numeric_llt_scratch::<f64>(par, Default::default()))
            .map_err(|_| Error::solver("out of memory for the Cholesky workspace"))?;
        self.values.fill(0.0);
        s.faer
            .factorize_numeric_llt(
                &mut self.values,
                a.as_faer(),
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                Error::solver(format!(
                    "the system matrix is not positive definite (sparse Cholesky failed: {e:?}); \
                     the mesh may be degenerate or the parameters extreme"
                ))
            })?;
        Ok(())
    }

    /// The kept symbolic analysis.
    pub fn symbolic(&self) -> &Arc<Symbolic> {
        &self.symbolic
    }

    /// Entries of the factor `L`.
    pub fn factor_nnz(&self) -> usize {
        self.values.len()
    }

    /// Solves `A X = B` for a point field, in place.
    pub fn solve_points(&self, b: &mut [Vec3]) -> Result<()> {
        match &self.symbolic.sweeps {
            Some(sw) => sw.solve_points(&self.values, b)?,
            None => {
                let mut m = super::try_mat(b.len(), 3, "the right-hand side", |i, k| b[i][k])?;
                self.faer_solve(m.as_mut())?;
                for (i, bi) in b.iter_mut().enumerate() {
                    *bi = [m[(i, 0)], m[(i, 1)], m[(i, 2)]];
                }
            }
        }
        Ok(())
    }

    /// The factor's row order when the factor is supernodal (`None` for a simplicial one):
    /// position `k` of [`Cholesky::solve_points_in_factor_order`]'s vector is row `order[k]` of
    /// `A`. A caller that makes its right-hand sides in this order and reads its solution from
    /// it saves the solve's two permutation passes and its copy of the vector.
    pub fn factor_order(&self) -> Option<&[u32]> {
        self.symbolic.sweeps.as_ref().map(|sw| sw.order())
    }

    /// [`Cholesky::solve_points`] for `x` in the factor's order ([`Cholesky::factor_order`]), in
    /// place and in that order: bit for bit the same solution, without the permutations.
    /// [`Error::Solver`] for a simplicial factor.
    pub fn solve_points_in_factor_order(&self, x: &mut [Vec3]) -> Result<()> {
        match &self.symbolic.sweeps {
            Some(sw) => sw.solve_points_permuted(&self.values, x),
            None => Err(Error::solver("internal: a solve in the factor's order needs a supernodal factor")),
        }
    }

    /// Solves `A X = B` for a point field with one step of iterative refinement: `X = L⁻ᵀL⁻¹B`,
    /// then `X += L⁻ᵀL⁻¹(B − A X)` with the residual computed from `a`, the matrix this factor
    /// was made of. Worth its mat-vec and second pair of sweeps where the matrix is badly
    /// conditioned (the skeleton's `W_L² LᵀL + W_H²` grows to condition numbers ~1e12 as the
    /// contraction proceeds): it recovers the digits the factorisation's rounding lost.
    pub fn solve_points_refined(&self, a: &SymMatrix, b: &[Vec3]) -> Result<Vec<Vec3>> {
        let mut x = try_to_vec(b, "the refined solution")?;
        self.solve_points(&mut x)?;
        let mut r = try_vec(x.len(), [0.0; 3], "the refinement's residual")?;
        a.mul_points(&x, &mut r);
        r.par_iter_mut().zip(b.par_iter()).for_each(|(ri, bi)| *ri = [bi[0] - ri[0], bi[1] - ri[1], bi[2] - ri[2]]);
        self.solve_points(&mut r)?;
        x.par_iter_mut().zip(r.par_iter()).for_each(|(xi, ri)| *xi = [xi[0] + ri[0], xi[1] + ri[1], xi[2] + ri[2]]);
        Ok(x)
    }

    /// Relative error (max norm over the points) of a solve with a known pseudo-random answer
    /// `Z`: `max‖X − Z‖ / max‖Z‖` for `X = A⁻¹(A Z)`, `a` the matrix this factor was made of;
    /// infinity when the solve is not finite. The bind-time accuracy check of a factor that
    /// will be solved many times (Deform, its ARAP energy): a factor this inaccurate is
    /// replaced (QR) or refused. The answer is the same on every call (a fixed xorshift seed).
    pub fn check_error(&self, a: &SymMatrix) -> Result<f64> {
        let n = a.n();
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let z: Vec<Vec3> = try_collect((0..n).map(|_| [next(), next(), next()]), "the check solve's answer")?;
        let mut b = try_vec(n, [0.0; 3], "the check solve")?;
        a.mul_points(&z, &mut b);
        self.solve_points(&mut b)?;
        let err = b.iter().zip(&z).fold(0.0f64, |m, (x, y)| m.max(norm(sub(*x, *y))));
        let top = z.iter().fold(0.0f64, |m, y| m.max(norm(*y)));
        Ok(if err.is_finite() { err / top } else { f64::INFINITY })
    }

    /// Solves `A x = b` in place (faer's solve).
    pub fn solve(&self, b: &mut [f64]) -> Result<()> {
        let mut m = super::try_mat(b.len(), 1, "the right-hand side", |i, _| b[i])?;
        self.faer_solve(m.as_mut())?;
        for (i, bi) in b.iter_mut().enumerate() {
            *bi = m[(i, 0)];
        }
        Ok(())
    }

    fn faer_solve(&self, rhs: faer::MatMut<'_, f64>) -> Result<()> {
        let s = &*self.symbolic;
        let par = s.opts.par;
        let req: StackReq = s.faer.solve_in_place_scratch::<f64>(rhs.ncols(), par);
        let mut mem = MemBuffer::try_new(req).map_err(|_| Error::solver("out of memory for the Cholesky solve's workspace"))?;
        LltRef::<'_, u32, f64>::new(&s.faer, &self.values).solve_in_place_with_conj(Conj::No, rhs, par, MemStack::new(&mut mem));
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use faer::Mat;

    /// `(L² + εI)` of an `m × m` grid graph Laplacian: SPD, 2-ring pattern like the real system.
    pub(crate) fn grid_bilaplacian(m: usize) -> SymMatrix {
        let n = m * m;
        let id = |i: usize, j: usize| i * m + j;
        let mut lap: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for i in 0..m {
            for j in 0..m {
                let mut nb = Vec::new();
                if i > 0 {
                    nb.push(id(i - 1, j));
                }
                if i + 1 < m {
                    nb.push(id(i + 1, j));
                }
                if j > 0 {
                    nb.push(id(i, j - 1));
                }
                if j + 1 < m {
                    nb.push(id(i, j + 1));
                }
                lap[id(i, j)].push((id(i, j), -(nb.len() as f64)));
                for w in nb {
                    lap[id(i, j)].push((w, 1.0));
                }
            }
        }
        let mut dense = std::collections::BTreeMap::new();
        for r in 0..n {
            for &(k, a) in &lap[r] {
                for &(c, b) in &lap[k] {
                    *dense.entry((c, r)).or_insert(0.0) += a * b;
                }
            }
            *dense.entry((r, r)).or_insert(0.0) += 1e-3;
        }
        let pairs: Vec<(u32, u32)> = dense.keys().filter(|(i, j)| i < j).map(|&(i, j)| (i as u32, j as u32)).collect();
        let (pat, _) = SymPattern::from_pairs(n, &pairs).unwrap();
        let pat = Arc::new(pat);
        let mut k = SymMatrix::zeros(pat.clone()).unwrap();
        for (&(i, j), &v) in &dense {
            let e = pat.find(i, j).unwrap();
            k.values[e] = v;
        }
        k
    }

    /// faer's high-level solver, the reference.
    fn reference(k: &SymMatrix, b: &[Vec3]) -> Mat<f64> {
        use faer::linalg::solvers::Solve;
        use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
        let llt = Llt::try_new_with_symbolic(SymbolicLlt::try_new(k.as_faer().symbolic(), Side::Lower).unwrap(), k.as_faer(), Side::Lower)
            .unwrap();
        let mut m = Mat::<f64>::from_fn(b.len(), 3, |i, j| b[i][j]);
        llt.solve_in_place(m.as_mut());
        m
    }

    pub(crate) fn max_error(x: &[Vec3], r: &Mat<f64>) -> (f64, f64) {
        let n = x.len();
        let top = (0..n).flat_map(|i| (0..3).map(move |c| (i, c))).map(|(i, c)| r[(i, c)].abs()).fold(0.0, f64::max);
        let err = (0..n).flat_map(|i| (0..3).map(move |c| (i, c))).map(|(i, c)| (x[i][c] - r[(i, c)]).abs()).fold(0.0, f64::max);
        (err, top)
    }

    pub(crate) fn rhs(n: usize) -> Vec<Vec3> {
        (0..n).map(|i| [(i % 7) as f64 - 3.0, (i % 3) as f64, ((i * 13) % 11) as f64 * 0.1]).collect()
    }

    #[test]
    fn every_layout_and_parallelism_solves_like_faer() {
        let k = grid_bilaplacian(40);
        let b = rhs(k.n());
        let want = reference(&k, &b);
        for layout in [Layout::Auto, Layout::Supernodal, Layout::Simplicial] {
            for par in [Par::Seq, Par::rayon(0)] {
                let ch = Cholesky::new(&k, CholeskyOptions { layout, par }).unwrap();
                match layout {
                    Layout::Supernodal => assert!(ch.symbolic().is_supernodal()),
                    Layout::Simplicial => assert!(!ch.symbolic().is_supernodal()),
                    Layout::Auto => {}
                }
                let mut x = b.clone();
                ch.solve_points(&mut x).unwrap();
                let (err, top) = max_error(&x, &want);
                assert!(err <= 1e-10 * top, "{layout:?} {par:?}: error {err:e} (top {top:e})");
                // One column at a time agrees too.
                let mut x0: Vec<f64> = b.iter().map(|p| p[0]).collect();
                ch.solve(&mut x0).unwrap();
                assert!(x0.iter().enumerate().all(|(i, v)| (v - want[(i, 0)]).abs() <= 1e-10 * top));
            }
        }
    }

    #[test]
    fn tree_parallel_sweeps_match_faer() {
        let k = grid_bilaplacian(60);
        let n = k.n();
        let b = rhs(n);
        let want = reference(&k, &b);
        let ch = Cholesky::new(&k, CholeskyOptions::solve_many()).unwrap();
        for threads in [1, 2, 3, 8] {
            // Force a plan for this many threads even though the factor is small.
            let sweeps = ch.symbolic.sweeps.clone().unwrap().with_plan(threads, 0);
            if threads > 1 {
                assert!(sweeps.is_parallel(), "no parallel plan for {threads} threads");
            }
            let mut x = b.clone();
            sweeps.solve_points(&ch.values, &mut x).unwrap();
            let (err, top) = max_error(&x, &want);
            assert!(err <= 1e-10 * top, "{threads} threads: error {err:e} (top {top:e})");
        }
    }

    #[test]
    fn a_solve_in_the_factor_order_is_the_permuted_solve_bit_for_bit() {
        let k = grid_bilaplacian(60);
        let b = rhs(k.n());
        for par in [Par::Seq, Par::rayon(0)] {
            let ch = Cholesky::new(&k, CholeskyOptions { par, ..CholeskyOptions::solve_many() }).unwrap();
            let order = ch.factor_order().unwrap();
            // A fill-reducing order, not the identity (else the test would not test it).
            assert!(order.iter().enumerate().any(|(i, &r)| r as usize != i));
            let mut want = b.clone();
            ch.solve_points(&mut want).unwrap();
            let mut x: Vec<Vec3> = order.iter().map(|&r| b[r as usize]).collect();
            ch.solve_points_in_factor_order(&mut x).unwrap();
            for (k, &r) in order.iter().enumerate() {
                assert!(x[k].iter().zip(&want[r as usize]).all(|(a, w)| a.to_bits() == w.to_bits()), "{par:?}: row {r} differs");
            }
        }
        let simplicial = Cholesky::new(&k, CholeskyOptions { layout: Layout::Simplicial, ..Default::default() }).unwrap();
        assert!(simplicial.factor_order().is_none());
        assert!(matches!(simplicial.solve_points_in_factor_order(&mut b.clone()), Err(Error::Solver(_))));
    }

    #[test]
    fn the_default_factor_is_faers_high_level_one() {
        use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
        let k = grid_bilaplacian(30);
        let ours = Cholesky::new(&k, CholeskyOptions::default()).unwrap();
        let sym = SymbolicLlt::try_new(k.as_faer().symbolic(), Side::Lower).unwrap();
        let theirs = Llt::try_new_with_symbolic(sym.clone(), k.as_faer(), Side::Lower).unwrap();
        // Same analysis and the same numeric values: compare through a 1-column solve, which
        // both route through faer.
        let b: Vec<f64> = (0..k.n()).map(|i| (i % 5) as f64 - 2.0).collect();
        let mut x = b.clone();
        ours.solve(&mut x).unwrap();
        let mut m = Mat::<f64>::from_fn(k.n(), 1, |i, _| b[i]);
        faer::linalg::solvers::Solve::solve_in_place(&theirs, m.as_mut());
        assert!(x.iter().enumerate().all(|(i, v)| v.to_bits() == m[(i, 0)].to_bits()), "bit-identical");
    }

    #[test]
    fn refactor_keeps_the_analysis_and_rejects_another_pattern() {
        let k = grid_bilaplacian(20);
        let mut ch = Cholesky::new(&k, CholeskyOptions::solve_many()).unwrap();
        let mut k2 = k.clone();
        k2.values.iter_mut().for_each(|v| *v *= 2.0);
        ch.refactor(&k2).unwrap();
        let b = rhs(k.n());
        let mut x = b.clone();
        ch.solve_points(&mut x).unwrap();
        let want = reference(&k2, &b);
        let (err, top) = max_error(&x, &want);
        assert!(err <= 1e-10 * top);
        let other = grid_bilaplacian(21);
        assert!(matches!(ch.refactor(&other), Err(Error::Solver(_))));
        // Not positive definite: an error, not a panic.
        let mut bad = k.clone();
        bad.values.iter_mut().for_each(|v| *v = -*v);
        assert!(matches!(Cholesky::new(&bad, CholeskyOptions::default()), Err(Error::Solver(_))));
    }
}
