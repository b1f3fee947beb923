// SPDX-License-Identifier: GPL-3.0-or-later
//! Sparse least squares by QR (faer's multifrontal QR, COLAMD ordering): the fallback when the
//! normal equations square the condition number beyond what Cholesky resolves.
//!
//! `min ‖A x − b‖` for a tall sparse `A` (`rows × cols`, full column rank) and three right-hand
//! sides at once. About 2–3× the cost of Cholesky on the normal equations (measured on the
//! deformation systems), which is why it is only used when [`super::Cholesky`]'s answer fails a
//! check.

use faer::linalg::solvers::SolveLstsq;
use faer::sparse::linalg::solvers::{Qr, SymbolicQr};
use faer::sparse::{SparseColMat, Triplet};

use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::util::try_collect;

/// A QR factorisation of a sparse least-squares matrix, kept for many right-hand sides.
#[derive(Debug)]
pub struct LeastSquares {
    qr: Qr<u32, f64>,
    rows: usize,
    cols: usize,
}

impl LeastSquares {
    /// Factors the `rows × cols` matrix given by its entries (duplicates are summed).
    pub fn new(rows: usize, cols: usize, entries: &[Triplet<u32, u32, f64>]) -> Result<LeastSquares> {
        let a = SparseColMat::try_new_from_triplets(rows, cols, entries)
            .map_err(|e| Error::solver(format!("could not build the least-squares matrix: {e:?}")))?;
        let sym = SymbolicQr::try_new(a.symbolic()).map_err(|e| Error::solver(format!("sparse QR analysis failed: {e:?}")))?;
        let qr = Qr::try_new_with_symbolic(sym, a.as_ref()).map_err(|e| Error::solver(format!("sparse QR failed: {e:?}")))?;
        Ok(LeastSquares { qr, rows, cols })
    }

    /// The least-squares solution (`cols` points) for the right-hand side `b` (`rows` points,
    /// given row by row through `b(i)`).
    pub fn solve_points(&self, b: impl Fn(usize) -> Vec3) -> Result<Vec<Vec3>> {
        let mut m = super::try_mat(self.rows, 3, "the least-squares right-hand side", |_, _| 0.0)?;
        for i in 0..self.rows {
            let v = b(i);
            for k in 0..3 {
                m[(i, k)] = v[k];
            }
        }
        self.qr.solve_lstsq_in_place(m.as_mut());
        try_collect((0..self.cols).map(|u| [m[(u, 0)], m[(u, 1)], m[(u, 2)]]), "the least-squares solution")
    }
}
