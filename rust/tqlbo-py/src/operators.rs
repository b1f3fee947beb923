// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::operators`.

use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;

use crate::arrays::MeshArgs;
use crate::error::run;

type Coo<'py> = (Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// laplacian(positions, corner_verts, face_offsets, kind, normalized, mass)
/// -> (rows, cols, values, mass)
///
/// See `tqlbo.laplacian` for the documentation.
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, kind, normalized, mass))]
pub fn laplacian<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    kind: &str,
    normalized: bool,
    mass: &str,
) -> PyResult<Coo<'py>> {
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let (p, cv, fo) = args.views();
    let (rows, cols, values, m) = run(py, || {
        let kind = tqlbo::Kind::parse(kind)?;
        let mass = tqlbo::MassKind::parse(mass)?;
        let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
        let lap = tqlbo::laplacian(&mesh, p, kind, mass)?;
        let rows = lap.coo_rows();
        let values = if normalized { lap.normalized_values() } else { lap.values().to_vec() };
        let (pattern, _, m) = lap.into_parts();
        let cols: Vec<i32> = bytemuck::cast_slice(pattern.col_idx()).to_vec();
        Ok((rows, cols, values, m))
    })?;
    Ok((rows.into_pyarray(py), cols.into_pyarray(py), values.into_pyarray(py), m.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(laplacian, m)?)?;
    Ok(())
}
