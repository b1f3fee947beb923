// SPDX-License-Identifier: GPL-3.0-or-later
//! Core errors → Python exceptions, all in one place.
//!
//! ```text
//! Exception
//! └── tqlbo.Error                              everything tqlbo raises on purpose
//!     ├── tqlbo.MeshError      (also ValueError)    the mesh cannot be processed
//!     ├── tqlbo.ParameterError (also ValueError)    a parameter's value is unusable
//!     ├── tqlbo.SolverError    (also RuntimeError)  a linear solve failed
//!     ├── tqlbo.Cancelled      (also RuntimeError)  the progress callback returned False
//!     └── tqlbo.InternalError  (also RuntimeError)  a bug: a Rust panic, caught
//! ```
//!
//! | core `Error`        | Python                  |
//! |---------------------|-------------------------|
//! | `InvalidMesh`       | `tqlbo.MeshError`       |
//! | `InvalidParameter`  | `tqlbo.ParameterError`  |
//! | `Solver`            | `tqlbo.SolverError`     |
//! | `Cancelled`         | `tqlbo.Cancelled`       |
//! | a Rust panic        | `tqlbo.InternalError`   |
//!
//! Each class keeps the built-in base it had before `tqlbo.Error` existed (`MeshError` a
//! `ValueError`, the others `RuntimeError`s), so `except ValueError` callers keep working, and
//! `ParameterError` is a `ValueError` because that is what a bad parameter raised before it.
//! Not `tqlbo.Error`s, on purpose: a `TypeError` for a call that is wrong whatever the data (an
//! argument of the wrong type, an unknown keyword, a non-callable `progress` — as Python's own
//! functions do), an exception raised by a progress callback or by a signal handler
//! (`KeyboardInterrupt`), which propagates unchanged, and the `RuntimeError` of a shared object
//! re-entered from its own progress callback (`crate::shared`).
//!
//! pyo3's `create_exception!` takes a single base class, so the classes are made at module
//! initialisation with `type(name, (tqlbo.Error, ValueError), ...)` and added to `tqlbo._native`;
//! `import_exception!` then gives Rust the usual `MeshError::new_err(..)` for each (the type is
//! looked up once, on first use, when the module is long imported).
//!
//! Panics never unwind into Python as pyo3's `PanicException` (a `BaseException`, which Blender
//! operators catching `Exception` would not catch): [`run`] catches them first.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple, PyType};

mod classes {
    pyo3::import_exception!(tqlbo._native, Error);
    pyo3::import_exception!(tqlbo._native, MeshError);
    pyo3::import_exception!(tqlbo._native, ParameterError);
    pyo3::import_exception!(tqlbo._native, SolverError);
    pyo3::import_exception!(tqlbo._native, Cancelled);
    pyo3::import_exception!(tqlbo._native, InternalError);
}
pub use classes::{Cancelled, InternalError, MeshError, ParameterError, SolverError};

/// Converts a core error into the matching Python exception.
pub fn to_py(e: tqlbo::Error) -> PyErr {
    match e {
        tqlbo::Error::InvalidMesh(m) => MeshError::new_err(m),
        tqlbo::Error::InvalidParameter(m) => ParameterError::new_err(m),
        tqlbo::Error::Solver(m) => SolverError::new_err(m),
        tqlbo::Error::Cancelled => Cancelled::new_err("cancelled: the progress callback returned False"),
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

const DOCS: [(&str, &str); 6] = [
    ("Error", "Base class of every exception tqlbo raises on purpose (bad meshes, bad parameter values, failed solves, cancellation, caught internal errors)."),
    (
        "MeshError",
        "The mesh cannot be processed: an index out of range, a face with fewer than 3 corners, a vertex repeated in a face, a non-finite coordinate, or arrays of the wrong shape or dtype. The message names the face, vertex or array. Also a ValueError.",
    ),
    (
        "ParameterError",
        "A parameter's value cannot be used: out of range, NaN, negative or fractional where a count is needed, an unknown choice. The message names the parameter. Also a ValueError.",
    ),
    ("SolverError", "A linear solve failed (singular or indefinite system, or no convergence). Also a RuntimeError."),
    ("Cancelled", "The operation was cancelled: its progress callback returned False. Nothing was changed. Also a RuntimeError."),
    ("InternalError", "A bug in tqlbo (a Rust panic, caught). Please report it with the message. Also a RuntimeError."),
];

fn new_class<'py>(py: Python<'py>, name: &str, bases: Vec<Bound<'py, PyType>>) -> PyResult<Bound<'py, PyType>> {
    let doc = DOCS.iter().find(|(n, _)| *n == name).map(|(_, d)| *d).unwrap_or_default();
    let ns = PyDict::new(py);
    ns.set_item("__module__", "tqlbo")?;
    ns.set_item("__doc__", doc)?;
    let class = py.get_type::<PyType>().call1((name, PyTuple::new(py, bases)?, ns))?;
    Ok(class.cast_into::<PyType>()?)
}

/// Creates the exception classes and adds them to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = new_class(py, "Error", vec![py.get_type::<PyException>()])?;
    m.add("Error", &base)?;
    let value = py.get_type::<PyValueError>();
    let runtime = py.get_type::<PyRuntimeError>();
    for (name, builtin) in
        [("MeshError", &value), ("ParameterError", &value), ("SolverError", &runtime), ("Cancelled", &runtime), ("InternalError", &runtime)]
    {
        m.add(name, new_class(py, name, vec![base.clone(), builtin.clone()])?)?;
    }
    Ok(())
}
