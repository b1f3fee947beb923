// SPDX-License-Identifier: GPL-3.0-or-later
//! The linear-algebra layer: every sparse matrix, factorisation and iterative solver the tools
//! use lives here, on faer, and nothing here knows about meshes or operators (the operators
//! build these types; the dependency runs `operators → solve` only).
//!
//! * [`sym`] — [`SymMatrix`]: a symmetric matrix in full CSC storage (= CSR), sorted, on a
//!   shared [`SymPattern`]; the mat-vecs; [`Restriction`], the block of a subset of rows.
//! * [`cholesky`] — sparse `LLᵀ` (faer, AMD ordering), the one factorisation: symbolic analysis
//!   kept and shared ([`Symbolic`]), numeric refactorisation ([`Cholesky::refactor`]), solves
//!   with three right-hand sides (also with one step of iterative refinement,
//!   [`Cholesky::solve_points_refined`]), the bind-time accuracy check
//!   ([`Cholesky::check_error`]); a layout and an explicit parallelism ([`CholeskyOptions`],
//!   faer's [`Par`]) per call pattern;
//! * `supernodal` (internal) — the tree-parallel supernodal triangular sweeps behind
//!   [`Cholesky::solve_points`];
//! * [`operator_cg`] — preconditioned conjugate gradients for an SPD operator given as a
//!   function on a point field (coupled coordinates), e.g. a factor's correction: the
//!   skeleton's plane-constrained contraction, preconditioned by a [`Cholesky`];
//! * [`dot`] — dot products summed in a fixed order (results independent of the thread count);
//! * [`pcg`] — Jacobi-preconditioned conjugate gradients on three right-hand sides at once,
//!   two fused row passes per iteration, parallel for big systems; cheaper than a
//!   factorisation for mild, well-conditioned systems (`I + λL` with moderate λ), memory-light.
//!   Its work vectors are kept between calls ([`crate::scratch`]).
//! * [`normal_eq`] — [`SquarePlan`]: `Aᵀ diag(d) A` for least-squares normal equations, with
//!   the product's pattern computed once; the product restricted to the unknowns;
//! * [`qr`] — sparse least squares by QR ([`LeastSquares`]), the fallback of ill-conditioned
//!   normal equations;
//! * [`spectrum`] — CG iteration and condition-number estimates (CG or Cholesky?);
//! * [`anderson`] — Anderson acceleration of fixed-point iterations;
//! * [`dense`] — the small dense SPD solve Anderson needs.
//!
//! Every function returns [`crate::Error::Solver`] instead of panicking when the system is
//! singular, indefinite or does not converge ([`operator_cg`] reports why it stopped and
//! leaves the acceptance to its caller).

pub mod anderson;
pub mod cholesky;
pub mod dense;
pub mod dot;
pub mod normal_eq;
pub mod operator_cg;
pub mod pcg;
pub mod qr;
pub mod shifted;
pub mod spectrum;
mod supernodal;
pub mod sym;

pub use anderson::Anderson;
pub use cholesky::{Cholesky, CholeskyOptions, Layout, Symbolic, ACCURACY_LIMIT};
pub use faer::Par;
pub use normal_eq::SquarePlan;
pub use operator_cg::{operator_cg, CgStop, OperatorCgOptions, OperatorCgReport};
pub use pcg::{pcg, PcgOptions, PcgReport, PcgStop};
pub use qr::LeastSquares;
pub use shifted::ShiftedLanczos;
pub use sym::{Restriction, SymMatrix, SymPattern};

/// `Mat::from_fn(nrows, ncols, f)` for a dense right-hand side, or
/// [`crate::util::out_of_memory`] instead of an abort: faer's `from_fn` unwraps its
/// allocation, `try_reserve` reports it (same capacity, so the same layout and results).
pub(crate) fn try_mat(nrows: usize, ncols: usize, what: &str, f: impl FnMut(usize, usize) -> f64) -> crate::error::Result<faer::Mat<f64>> {
    let mut m = faer::Mat::<f64>::new();
    m.try_reserve(nrows, ncols).map_err(|_| crate::util::out_of_memory(nrows.saturating_mul(ncols).saturating_mul(8), what))?;
    m.resize_with(nrows, ncols, f);
    Ok(m)
}
