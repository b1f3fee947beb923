// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::operators`: `laplacian(...)`.

use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::MeshArgs;
use crate::error::run;
use crate::params::{options, parse};

options! {
    /// Keyword options of `laplacian()`.
    pub struct LaplacianOptions {
        kind: String = "tqlbo".into(),
        normalized: bool = false,
        mass: String = "ring".into(),
    }
}

type Coo<'py> = (Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// Assemble a discrete Laplace–Beltrami operator.
///
/// Returns ``(rows, cols, values, mass)``: the stiffness matrix ``C`` (``N × N``) in COO form
/// — ``rows`` and ``cols`` int32, ``values`` float64, every stored entry once, diagonal
/// included, rows sorted — and the lumped mass per vertex (``(N,)`` float64). ``C`` is
/// symmetric and negative semi-definite, its rows sum to zero, and ``M⁻¹ C ≈ Δ`` (libigl's
/// ``cotmatrix`` sign convention). With scipy::
///
///     C = scipy.sparse.csr_matrix((values, (rows, cols)), shape=(N, N))
///
/// Keyword-only parameters
/// -----------------------
/// kind : {"tqlbo", "cotan", "uniform", "polygon"}
///     ``"tqlbo"`` (default) — the thesis operator: cotangent weights on triangles; a quad
///     adds the average of the cotangent operators of its two triangulations (diagonals
///     included); an n-gon the average over the fans from each of its corners.
///     ``"cotan"`` — cotangent Laplacian of the fan triangulation from each face's first corner.
///     ``"uniform"`` — 1 per edge (graph Laplacian).
///     ``"polygon"`` — Bunge et al. 2020 virtual-vertex polygon Laplacian.
///     On triangle meshes ``tqlbo``, ``cotan`` and ``polygon`` are all the cotangent Laplacian.
/// normalized : bool
///     Return ``D⁻¹ C`` instead, each row divided by its weight sum ``D_i = −C_ii``
///     (thesis eq. 3-7): diagonal −1, rows sum to 0, no longer symmetric. ``mass`` is unchanged.
/// mass : {"ring", "barycentric", "voronoi"}
///     ``"ring"`` (default) — the thesis's ring area divided by 3 (each triangle of the
///     operator's triangulations gives a third of its area to each corner; libigl's barycentric
///     mass on triangle meshes). ``"barycentric"`` — face area split evenly among its corners.
///     ``"voronoi"`` — mixed Voronoi areas (libigl's Voronoi mass; for ``"polygon"``, libigl's
///     polygon mass).
///
/// Degenerate faces (zero area, coincident or collinear corners) contribute nothing, so every
/// entry is finite. Loose vertices get empty rows and zero mass.
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, **options))]
pub fn laplacian<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Coo<'py>> {
    let o: LaplacianOptions = parse("laplacian", options)?;
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let (p, cv, fo) = args.views();
    let (rows, cols, values, m) = run(py, || {
        let kind = tqlbo::Kind::parse(&o.kind)?;
        let mass = tqlbo::MassKind::parse(&o.mass)?;
        let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
        let lap = tqlbo::laplacian(&mesh, p, kind, mass)?;
        let rows = lap.coo_rows()?;
        let values = if o.normalized { lap.normalized_values()? } else { tqlbo::util::try_to_vec(lap.values(), "the operator's values")? };
        let (pattern, _, m) = lap.into_parts();
        let cols: Vec<i32> = tqlbo::util::try_to_vec(bytemuck::cast_slice(pattern.col_idx()), "the operator's column indices")?;
        Ok((rows, cols, values, m))
    })?;
    Ok((rows.into_pyarray(py), cols.into_pyarray(py), values.into_pyarray(py), m.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(laplacian, m)?)?;
    Ok(())
}
