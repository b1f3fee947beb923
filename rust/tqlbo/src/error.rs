// SPDX-License-Identifier: GPL-3.0-or-later
//! The one error type of the core.
//!
//! Few kinds, each with a message written for the artist who will read it in Blender's report
//! area: it names the offending face, vertex or parameter. The binding maps each kind to one
//! Python exception class (`tqlbo.MeshError`, `ValueError`, `tqlbo.SolverError`).

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the core. Nothing in the core panics on bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The mesh itself is unusable: an index out of range, a face with fewer than three corners,
    /// a vertex repeated in one face, a non-finite coordinate, mismatched array lengths.
    #[error("{0}")]
    InvalidMesh(String),
    /// A parameter is outside the range the algorithm can honour (NaN, infinite, negative
    /// where it must be positive, an array of the wrong length).
    #[error("{0}")]
    InvalidParameter(String),
    /// The linear solver failed: the system is singular or not positive definite even after
    /// the fallbacks, or an iterative solve did not converge.
    #[error("{0}")]
    Solver(String),
    /// The caller asked to stop (a progress callback returned `false`).
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    pub(crate) fn mesh(msg: impl Into<String>) -> Self {
        Error::InvalidMesh(msg.into())
    }
    pub(crate) fn param(msg: impl Into<String>) -> Self {
        Error::InvalidParameter(msg.into())
    }
    pub(crate) fn solver(msg: impl Into<String>) -> Self {
        Error::Solver(msg.into())
    }
}
