// SPDX-License-Identifier: GPL-3.0-or-later
//! `tqlbo._native`: the thin pyo3 layer over the `tqlbo` core.
//!
//! One file per core module (`operators.rs`, …), array handling in `arrays.rs`, every error
//! mapping in `error.rs`. No algorithm lives here: each function extracts arrays, releases the
//! GIL, calls the core, and wraps the result in numpy arrays without copying it again.

mod arrays;
mod brush;
mod deform;
mod error;
mod operators;
mod skeleton;
mod smooth;

use pyo3::prelude::*;

/// Test hook: panics inside core-style work, to prove panics surface as
/// `tqlbo.InternalError` instead of aborting the interpreter (or Blender).
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
    error::run(py, || -> tqlbo::Result<()> { panic!("deliberate test panic") })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    error::register(m)?;
    operators::register(m)?;
    smooth::register(m)?;
    deform::register(m)?;
    skeleton::register(m)?;
    brush::register(m)?;
    Ok(())
}
