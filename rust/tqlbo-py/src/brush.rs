// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::brush`: `tqlbo._native.EnhanceBrush`.
//!
//! The Python wrapper (`python/tqlbo/brush.py`) documents the API; here the arrays are checked,
//! the GIL is released and the core's result is handed back as numpy arrays.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tqlbo::algorithms::brush::{BrushSolver, DabParams, DabStats, EnhanceBrush as CoreBrush, Falloff};

use crate::arrays::{MeshArgs, Positions};
use crate::error::{run, to_py};

type DabOut<'py> = (Bound<'py, PyArray1<i32>>, Bound<'py, PyArray2<f64>>);

/// Brush state for one topology (see `tqlbo.EnhanceBrush`).
#[pyclass(module = "tqlbo._native", name = "EnhanceBrush")]
pub struct EnhanceBrush {
    inner: CoreBrush,
    hash: u64,
    stats: DabStats,
}

fn stats_dict<'py>(py: Python<'py>, s: &DabStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("free", s.free)?;
    d.set_item("faces", s.faces)?;
    d.set_item("nnz", s.nnz)?;
    d.set_item("iterations", s.iterations)?;
    d.set_item("reused_symbolic", s.reused_symbolic)?;
    d.set_item("solver", if s.used_pcg { "pcg" } else { "cholesky" })?;
    d.set_item("t_find", s.t_find)?;
    d.set_item("t_assemble", s.t_assemble)?;
    d.set_item("t_solve", s.t_solve)?;
    Ok(d)
}

/// `(3,)` or `(m, 3)` float64 centres.
fn centers(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        if a.shape()[1] != 3 {
            return Err(PyValueError::new_err(format!("center must have shape (3,) or (m, 3), got {:?}", a.shape())));
        }
        let a = a.as_array();
        return Ok(a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect());
    }
    let v: Vec<f64> = obj.extract().map_err(|_| PyValueError::new_err("center must be 3 numbers or an (m, 3) float64 array"))?;
    if v.len() != 3 {
        return Err(PyValueError::new_err(format!("center must have 3 coordinates, got {}", v.len())));
    }
    Ok(vec![[v[0], v[1], v[2]]])
}

#[pymethods]
impl EnhanceBrush {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, laplacian))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        laplacian: &str,
    ) -> PyResult<Self> {
        let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
        let (p, cv, fo) = args.views();
        let kind = tqlbo::Kind::parse(laplacian).map_err(to_py)?;
        let (inner, hash) = run(py, || {
            let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
            tqlbo::mesh::check_geometry(&mesh, p)?;
            let hash = mesh.connectivity_hash();
            Ok((CoreBrush::new(&mesh, kind)?, hash))
        })?;
        Ok(EnhanceBrush { inner, hash, stats: DabStats::default() })
    }

    /// Number of vertices of the cached topology.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.n_vertices()
    }

    /// Fingerprint of the cached connectivity (`Mesh::connectivity_hash`).
    #[getter]
    fn connectivity_hash(&self) -> u64 {
        self.hash
    }

    /// The operator kind's name.
    #[getter]
    fn laplacian(&self) -> &'static str {
        self.inner.kind().name()
    }

    /// What the last dab solved and where its time went (seconds).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, &self.stats)
    }

    /// Starts a stroke on fixed positions (copied, with a grid for the sphere queries).
    fn begin_stroke(&mut self, py: Python<'_>, positions: &Bound<'_, PyAny>) -> PyResult<()> {
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        let inner = &mut self.inner;
        run(py, || inner.begin_stroke(p))
    }

    /// Ends the stroke.
    fn end_stroke(&mut self) {
        self.inner.end_stroke();
    }

    /// Whether a stroke is active.
    #[getter]
    fn in_stroke(&self) -> bool {
        self.inner.in_stroke()
    }

    #[pyo3(signature = (center, radius, strength, falloff, solver))]
    fn stroke_dab<'py>(
        &mut self,
        py: Python<'py>,
        center: &Bound<'py, PyAny>,
        radius: f64,
        strength: f64,
        falloff: &str,
        solver: &str,
    ) -> PyResult<DabOut<'py>> {
        let c = centers(center)?;
        let params = dab_params(radius, strength, falloff, solver)?;
        let inner = &mut self.inner;
        let dab = run(py, || inner.stroke_dab(&c, &params))?;
        self.finish(py, dab)
    }

    #[pyo3(signature = (positions, center, radius, strength, falloff, solver))]
    #[allow(clippy::too_many_arguments)]
    fn dab<'py>(
        &mut self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        center: &Bound<'py, PyAny>,
        radius: f64,
        strength: f64,
        falloff: &str,
        solver: &str,
    ) -> PyResult<DabOut<'py>> {
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        let c = centers(center)?;
        let params = dab_params(radius, strength, falloff, solver)?;
        let inner = &mut self.inner;
        let dab = run(py, || inner.dab(p, &c, &params))?;
        self.finish(py, dab)
    }
}

impl EnhanceBrush {
    fn finish<'py>(&mut self, py: Python<'py>, dab: tqlbo::algorithms::brush::Dab) -> PyResult<DabOut<'py>> {
        self.stats = dab.stats;
        let k = dab.indices.len();
        let idx: Vec<i32> = dab.indices.iter().map(|&i| i as i32).collect();
        let flat: Vec<f64> = bytemuck::cast_slice(&dab.positions).to_vec();
        let out = flat.into_pyarray(py).reshape([k, 3])?;
        Ok((idx.into_pyarray(py), out))
    }
}

fn dab_params(radius: f64, strength: f64, falloff: &str, solver: &str) -> PyResult<DabParams> {
    Ok(DabParams { radius, strength, falloff: Falloff::parse(falloff).map_err(to_py)?, solver: BrushSolver::parse(solver).map_err(to_py)? })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<EnhanceBrush>()?;
    Ok(())
}
