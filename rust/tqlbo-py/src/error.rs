// SPDX-License-Identifier: GPL-3.0-or-later
//! Core errors → Python exceptions, all in one place.
//!
//! | core `Error`        | Python                                   |
//! |---------------------|------------------------------------------|
//! | `InvalidMesh`       | `tqlbo.MeshError` (a `ValueError`)       |
//! | `InvalidParameter`  | `ValueError`                             |
//! | `Solver`            | `tqlbo.SolverError` (a `RuntimeError`)   |
//! | `Cancelled`         | `tqlbo.Cancelled` (a `RuntimeError`)     |
//! | a Rust panic        | `tqlbo.InternalError` (a `RuntimeError`) |
//!
//! Panics never unwind into Python as pyo3's `PanicException` (a `BaseException`, which
//! Blender operators catching `Exception` would not catch): [`run`] catches them first.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    tqlbo,
    MeshError,
    PyValueError,
    "The mesh cannot be processed: an index out of range, a face with fewer than 3 corners, a vertex repeated in a face, a non-finite coordinate, or arrays of the wrong shape. The message names the face or vertex."
);
pyo3::create_exception!(tqlbo, SolverError, PyRuntimeError, "A linear solve failed (singular or indefinite system, or no convergence).");
pyo3::create_exception!(tqlbo, Cancelled, PyRuntimeError, "The operation was cancelled by its progress callback.");
pyo3::create_exception!(tqlbo, InternalError, PyRuntimeError, "A bug in tqlbo (a Rust panic, caught). Please report it with the message.");

/// Converts a core error into the matching Python exception.
pub fn to_py(e: tqlbo::Error) -> PyErr {
    match e {
        tqlbo::Error::InvalidMesh(m) => MeshError::new_err(m),
        tqlbo::Error::InvalidParameter(m) => PyValueError::new_err(m),
        tqlbo::Error::Solver(m) => SolverError::new_err(m),
        tqlbo::Error::Cancelled => Cancelled::new_err("cancelled"),
    }
}

/// Runs core work with the GIL released, turning core errors and panics into Python errors.
pub fn run<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> tqlbo::Result<T> + Send,
    T: Send,
{
    let outcome = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
    match outcome {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(e)),
        Err(payload) => Err(InternalError::new_err(format!("internal error in tqlbo: {}", panic_message(&payload)))),
    }
}

fn panic_message(payload: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Registers the exception classes on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("MeshError", py.get_type::<MeshError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("Cancelled", py.get_type::<Cancelled>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    Ok(())
}
