// SPDX-License-Identifier: GPL-3.0-or-later
//! `tqlbo._native`: the thin pyo3 layer over the `tqlbo` core — and the whole public Python
//! API: `python/tqlbo/__init__.py` only re-exports it and adds the name tuples.
//!
//! One file per core module (`operators.rs`, `smooth.rs`, `deform.rs`, `skeleton.rs`,
//! `brush.rs`, `weights.rs`), array handling in `arrays.rs`, every error mapping in `error.rs`, keyword
//! options, the parameter rules and the progress contract in `params.rs`, thread-safe state in
//! `shared.rs`. No algorithm lives here: each function extracts arrays (borrowed, no copy,
//! for Blender's buffers), reads its options, releases the GIL, calls the core, and wraps the
//! result in numpy arrays.
//!
//! The Python-facing docstrings are the `///` comments of the `#[pyfunction]`s and
//! `#[pyclass]`es; `python/tqlbo/_native.pyi` carries the typed signatures, checked against
//! this module by `tests/test_api.py`.

mod arrays;
mod brush;
mod deform;
mod error;
mod operators;
mod params;
mod shared;
mod skeleton;
mod smooth;
mod weights;

use pyo3::prelude::*;
use pyo3::types::PyDict;

use params::{defaults, Options};

/// Test hook: panics inside core-style work, to prove panics surface as
/// `tqlbo.InternalError` instead of aborting the interpreter (or Blender).
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
    error::run(py, || -> tqlbo::Result<()> { panic!("deliberate test panic") })
}

/// `{callable: {option: default}}`: the keyword options each callable takes as `**options`
/// (for the stub check and for introspection; `inspect.signature` shows `**options`).
fn option_table(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    fn add<O: Options>(t: &Bound<'_, PyDict>, names: &[&str]) -> PyResult<()> {
        for n in names {
            t.set_item(*n, defaults::<O>(t.py())?)?;
        }
        Ok(())
    }
    let t = PyDict::new(py);
    add::<operators::LaplacianOptions>(&t, &["laplacian"])?;
    add::<(smooth::KindOption, smooth::SmoothOptions)>(&t, &["smooth"])?;
    add::<smooth::KindOption>(&t, &["Smoother", "EnhanceBrush"])?;
    add::<smooth::SmoothOptions>(&t, &["Smoother.smooth"])?;
    add::<skeleton::SkeletonOptions>(&t, &["skeleton", "SkeletonContraction"])?;
    add::<deform::DeformOptions>(&t, &["DeformBinding"])?;
    add::<deform::SolveOptions>(&t, &["DeformBinding.solve"])?;
    add::<weights::WeightsOptions>(&t, &["skin_weights"])?;
    add::<brush::DabOptions>(&t, &["EnhanceBrush.dab", "EnhanceBrush.apply", "EnhanceBrush.stroke_dab"])?;
    Ok(t)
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
    weights::register(m)?;
    m.add("_OPTIONS", option_table(m.py())?)?;
    // pyo3 lists every added name in `__all__`; the test hook and the option table are private.
    let public: Vec<String> = m.index()?.iter().map(|n| n.to_string()).filter(|n| !n.starts_with('_') || n == "__version__").collect();
    m.setattr("__all__", public)?;
    Ok(())
}
