// SPDX-License-Identifier: GPL-3.0-or-later
//! Sparse Cholesky `A = LLᵀ` with the symbolic analysis kept for refactorisation.

use std::sync::Arc;

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::{Mat, Side};

use super::sym::{SymMatrix, SymPattern};
use crate::error::{Error, Result};
use crate::geometry::Vec3;

/// Sparse Cholesky `A = LLᵀ` with the symbolic analysis kept for refactorisation.
#[derive(Debug, Clone)]
pub struct Cholesky {
    symbolic: SymbolicLlt<u32>,
    llt: Llt<u32, f64>,
    pattern: Arc<SymPattern>,
}

impl Cholesky {
    /// Symbolic analysis (AMD ordering, elimination tree) of a pattern.
    pub fn analyse(a: &SymMatrix) -> Result<SymbolicLlt<u32>> {
        SymbolicLlt::try_new(a.as_faer().symbolic(), Side::Lower)
            .map_err(|e| Error::solver(format!("sparse Cholesky analysis failed: {e:?}")))
    }

    /// Analyses and factors `a` (symmetric positive definite).
    pub fn new(a: &SymMatrix) -> Result<Cholesky> {
        let symbolic = Self::analyse(a)?;
        Self::with_symbolic(symbolic, a)
    }

    /// Factors `a` re-using a symbolic analysis of its pattern.
    pub fn with_symbolic(symbolic: SymbolicLlt<u32>, a: &SymMatrix) -> Result<Cholesky> {
        let llt = numeric(&symbolic, a)?;
        Ok(Cholesky { symbolic, llt, pattern: a.pattern.clone() })
    }

    /// Numeric refactorisation of a matrix with the same pattern.
    pub fn refactor(&mut self, a: &SymMatrix) -> Result<()> {
        if !Arc::ptr_eq(&self.pattern, &a.pattern) && *self.pattern != *a.pattern {
            return Err(Error::solver("refactor: the matrix pattern changed since the analysis"));
        }
        self.llt = numeric(&self.symbolic, a)?;
        Ok(())
    }

    /// The kept symbolic analysis.
    pub fn symbolic(&self) -> &SymbolicLlt<u32> {
        &self.symbolic
    }

    /// Solves `A X = B` for a point field, in place.
    pub fn solve_points(&self, b: &mut [Vec3]) {
        let n = b.len();
        let mut m = Mat::<f64>::from_fn(n, 3, |i, k| b[i][k]);
        self.llt.solve_in_place(m.as_mut());
        for (i, bi) in b.iter_mut().enumerate() {
            *bi = [m[(i, 0)], m[(i, 1)], m[(i, 2)]];
        }
    }

    /// Solves `A x = b` in place.
    pub fn solve(&self, b: &mut [f64]) {
        let n = b.len();
        let mut m = Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
        self.llt.solve_in_place(m.as_mut());
        for (i, bi) in b.iter_mut().enumerate() {
            *bi = m[(i, 0)];
        }
    }
}

fn numeric(symbolic: &SymbolicLlt<u32>, a: &SymMatrix) -> Result<Llt<u32, f64>> {
    Llt::try_new_with_symbolic(symbolic.clone(), a.as_faer(), Side::Lower).map_err(|e| {
        Error::solver(format!(
            "the system matrix is not positive definite (sparse Cholesky failed: {e:?}); \
             the mesh may be degenerate or the parameters extreme"
        ))
    })
}
