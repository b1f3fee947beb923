// SPDX-License-Identifier: GPL-3.0-or-later
//! The global step: the least-squares system of thesis eq. 5-2 on the unknowns, factored once
//! at bind, and one solve for the displacements given the rotated differential coordinates.
//!
//! With `ρ = Rδ − δ` (the change the rotations make to the rest differential coordinates) and
//! `g = −C_·A û_A` (the hard anchors' displacement on the right-hand side), a solve is
//! `K u = (C D (ρ + g))_U (+ soft anchor terms)` with `K = (Cᵀ D C)_UU (+ soft diagonal)` —
//! one multiplication by `C` and one pair of triangular sweeps. The factor is a
//! [`crate::solve::Cholesky`] ("factor once, solve many"), checked at bind on a known answer;
//! the QR of the least-squares matrix ([`crate::solve::LeastSquares`]) is the fallback.

use faer::sparse::Triplet;
use rayon::prelude::*;

use super::{AnchorMode, Binding, Method, SolverChoice, NONE};
use crate::error::{Error, Result};
use crate::geometry::{add, scale, Vec3};
use crate::solve::{normal_eq, Cholesky, CholeskyOptions, LeastSquares, SymMatrix, ACCURACY_LIMIT};
use crate::util::{try_collect, try_par_collect, try_vec, try_with_capacity};

/// The kept factorisation.
pub(super) enum Factor {
    /// Only between the struct's construction and [`Binding::factorise`].
    Pending,
    Cholesky(Cholesky),
    Qr(LeastSquares),
}

impl Binding {
    /// Factors the system (Cholesky of the normal equations, checked; QR of the least-squares
    /// matrix when that is inaccurate or asked for).
    pub(super) fn factorise(&mut self) -> Result<()> {
        let choice = self.opts.solver;
        if choice != SolverChoice::Qr {
            let clock = std::time::Instant::now();
            let k = self.normal_matrix()?;
            self.info.matrix_nnz = k.values.len();
            self.info.seconds[1] = clock.elapsed().as_secs_f64();
            let clock = std::time::Instant::now();
            let llt = Cholesky::new(&k, CholeskyOptions::solve_many());
            self.info.seconds[2] = clock.elapsed().as_secs_f64();
            match llt {
                Ok(ch) => {
                    self.info.factor_nnz = ch.factor_nnz();
                    let clock = std::time::Instant::now();
                    let err = ch.check_error(&k)?;
                    if !err.is_finite() {
                        // Overflow or NaN in the factor: QR on the same numbers would not fare better.
                        return Err(Error::solver(
                            "the Cholesky factor's check solve is not finite: the system is too badly scaled \
                             (bring laplacian_weight, strength and the anchor weights closer to 1)",
                        ));
                    }
                    self.info.seconds[3] = clock.elapsed().as_secs_f64();
                    self.info.check_error = err;
                    if err <= ACCURACY_LIMIT || choice == SolverChoice::Cholesky {
                        self.factor = Factor::Cholesky(ch);
                        self.info.method = Method::Cholesky;
                        return Ok(());
                    }
                }
                Err(e) => {
                    if choice == SolverChoice::Cholesky {
                        return Err(e);
                    }
                }
            }
        }
        let clock = std::time::Instant::now();
        self.factor = Factor::Qr(self.lstsq_factor()?);
        self.info.method = Method::Qr;
        self.info.seconds[2] += clock.elapsed().as_secs_f64();
        Ok(())
    }

    /// `K = (Cᵀ D C)_UU (+ soft anchor weights on the diagonal)` on the unknowns `U`
    /// ([`normal_eq::restricted_product`]).
    fn normal_matrix(&self) -> Result<SymMatrix> {
        let mut k = normal_eq::restricted_product(&self.lap, &self.row_w, &self.unknowns, &self.unknown_of)?;
        if let AnchorMode::Soft { .. } = self.opts.anchors {
            for (a, &v) in self.anchors.iter().enumerate() {
                let u = self.unknown_of[v as usize];
                if u != NONE {
                    k.add_diag(u as usize, self.soft_w2[a]);
                }
            }
        }
        Ok(k)
    }

    /// The QR of `A = [√(w_l² D) C_·U ; √W² on the soft anchors]`, `(#V + #soft rows) × #U`.
    fn lstsq_factor(&self) -> Result<LeastSquares> {
        let p = &*self.lap.pattern;
        let (rp, ci) = (&p.col_ptr, &p.row_idx);
        let sq: Vec<f64> = try_collect(self.row_w.iter().map(|w| w.sqrt()), "the row weights")?;
        let soft_rows = if let AnchorMode::Soft { .. } = self.opts.anchors { self.anchors.len() } else { 0 };
        let entries: usize = self
            .unknowns
            .iter()
            .map(|&v| {
                (rp[v as usize]..rp[v as usize + 1]).filter(|&e| self.lap.values[e as usize] * sq[ci[e as usize] as usize] != 0.0).count()
            })
            .sum();
        let mut trip = try_with_capacity(entries + soft_rows, "the least-squares matrix")?;
        for (u, &v) in self.unknowns.iter().enumerate() {
            let v = v as usize;
            // Column v of C = row v (symmetric).
            for e in rp[v] as usize..rp[v + 1] as usize {
                let i = ci[e] as usize;
                let val = self.lap.values[e] * sq[i];
                if val != 0.0 {
                    trip.push(Triplet::new(i as u32, u as u32, val));
                }
            }
        }
        let mut nrows = self.n;
        if let AnchorMode::Soft { .. } = self.opts.anchors {
            for (a, &v) in self.anchors.iter().enumerate() {
                let u = self.unknown_of[v as usize];
                trip.push(Triplet::new((self.n + a) as u32, u, self.soft_w2[a].sqrt()));
            }
            nrows += self.anchors.len();
        }
        LeastSquares::new(nrows, self.unknowns.len(), &trip)
    }

    /// `g = −C_·A û_A`: the hard anchors' displacement moved to the right-hand side (zero for
    /// soft anchors, whose targets enter through their own rows).
    ///
    /// Scattered from the anchors' own rows (`C` is symmetric, so column `a` is row `a`): the
    /// work is the anchors' entries only, not a product with the whole matrix.
    pub(super) fn anchor_rows(&self, rel: &[Vec3]) -> Result<Vec<Vec3>> {
        let mut g = try_vec(self.n, [0.0; 3], "the anchors' right-hand side")?;
        if self.opts.anchors == AnchorMode::Hard {
            let (rp, ci) = (&self.lap.pattern.col_ptr, &self.lap.pattern.row_idx);
            for (&a, r) in self.anchors.iter().zip(rel) {
                let a = a as usize;
                for e in rp[a] as usize..rp[a + 1] as usize {
                    let c = self.lap.values[e];
                    let gk = &mut g[ci[e] as usize];
                    gk[0] -= c * r[0];
                    gk[1] -= c * r[1];
                    gk[2] -= c * r[2];
                }
            }
        }
        Ok(g)
    }

    /// One linear solve for the displacement of the unknowns given `ρ = Rδ − δ`.
    pub(super) fn solve_displacement(&self, rho: &[Vec3], g: &[Vec3], rel: &[Vec3]) -> Result<Vec<Vec3>> {
        if let Some(a) = &self.arap {
            return a.solve(rho, g, rel);
        }
        // r = D (ρ + g) per row.
        let r: Vec<Vec3> = try_par_collect(
            rho.par_iter().zip(g.par_iter()).zip(self.row_w.par_iter()).map(|((a, b), w)| scale(add(*a, *b), *w)),
            "the weighted right-hand side",
        )?;
        match &self.factor {
            Factor::Pending => unreachable!("a Binding is only handed out once factorised"),
            Factor::Cholesky(ch) => {
                // b = (C r)_U (+ soft anchors).
                let mut cr = try_vec(self.n, [0.0; 3], "the right-hand side")?;
                self.lap.mul_points(&r, &mut cr);
                let mut b: Vec<Vec3> = try_par_collect(self.unknowns.par_iter().map(|&v| cr[v as usize]), "the unknowns' right-hand side")?;
                if let AnchorMode::Soft { .. } = self.opts.anchors {
                    for (a, &v) in self.anchors.iter().enumerate() {
                        let u = self.unknown_of[v as usize] as usize;
                        b[u] = add(b[u], scale(rel[a], self.soft_w2[a]));
                    }
                }
                ch.solve_points(&mut b)?;
                Ok(b)
            }
            Factor::Qr(qr) => {
                // Right-hand side rows: √w (ρ + g) / and √(soft) û_A.
                qr.solve_points(|i| {
                    if i < self.n {
                        scale(add(rho[i], g[i]), self.row_w[i].sqrt())
                    } else {
                        scale(rel[i - self.n], self.soft_w2[i - self.n].sqrt())
                    }
                })
            }
        }
    }
}
