// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::deform`: the `DeformBinding` class.
//!
//! The class holds the core `Binding` (rest data and the kept factorisation) and never
//! changes after construction; every call releases the GIL while the core works.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tqlbo::algorithms::deform::{AnchorMode, Binding, Energy, Options, Rotation, RowWeighting, SolverChoice};

use crate::arrays::{indices, MeshArgs, Positions};
use crate::error::{run, to_py};

/// DeformBinding(positions, corner_verts, face_offsets, anchor_weights, *, laplacian, anchors,
/// strength, laplacian_weight, rotation, weighting, solver, accelerate, guidance, energy)
///
/// See `tqlbo.DeformBinding` for the documentation.
#[pyclass(name = "DeformBinding", module = "tqlbo._native", frozen)]
pub struct DeformBinding {
    inner: Binding,
}

fn flat(v: Vec<[f64; 3]>) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len() * 3);
    for p in v {
        out.extend_from_slice(&p);
    }
    out
}

fn points<'py>(py: Python<'py>, v: Vec<[f64; 3]>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = v.len();
    let a = numpy::ndarray::Array2::from_shape_vec((n, 3), flat(v)).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

#[pymethods]
impl DeformBinding {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, anchor_weights, *, laplacian="tqlbo", anchors="hard", strength=1.0, laplacian_weight=1.0, rotation="best_fit", weighting="stiffness", solver="auto", accelerate=true, guidance=true, energy="arap"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        anchor_weights: &Bound<'_, PyAny>,
        laplacian: &str,
        anchors: &str,
        strength: f64,
        laplacian_weight: f64,
        rotation: &str,
        weighting: &str,
        solver: &str,
        accelerate: bool,
        guidance: bool,
        energy: &str,
    ) -> PyResult<Self> {
        let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
        let (p, cv, fo) = args.views();
        let w = crate::arrays::scalars(anchor_weights, "anchor_weights", p.len())?;
        let w = w.as_slice().expect("checked contiguous");
        let anchors = anchors.to_string();
        let inner = run(py, || {
            let mode = match anchors.as_str() {
                "hard" => AnchorMode::Hard,
                "soft" => AnchorMode::Soft { strength },
                other => return Err(tqlbo::Error::InvalidParameter(format!("unknown anchors {other:?}: expected \"hard\" or \"soft\""))),
            };
            let opts = Options {
                kind: tqlbo::Kind::parse(laplacian)?,
                anchors: mode,
                laplacian_weight,
                rotation: Rotation::parse(rotation)?,
                weighting: RowWeighting::parse(weighting)?,
                solver: SolverChoice::parse(solver)?,
                accelerate,
                guidance,
                energy: Energy::parse(energy)?,
            };
            let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
            Binding::new(&mesh, p, w, opts)
        })?;
        Ok(DeformBinding { inner })
    }

    /// solve(anchor_positions, iterations, guess=None) -> (N, 3) float64
    #[pyo3(signature = (anchor_positions, iterations, guess=None))]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        anchor_positions: &Bound<'py, PyAny>,
        iterations: usize,
        guess: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let targets = Positions::extract(anchor_positions, "anchor_positions")?;
        let guess = guess.map(|g| Positions::extract(g, "guess")).transpose()?;
        let t = targets.as_rows();
        let g = guess.as_ref().map(|g| g.as_rows());
        let b = &self.inner;
        let x = run(py, || b.solve_from(t, iterations, g))?;
        points(py, x)
    }

    /// rotations(positions) -> (N, 3, 3): the per-vertex rotations (rest → positions) the
    /// binding's estimator finds.
    fn rotations<'py>(&self, py: Python<'py>, positions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let p = Positions::extract(positions, "positions")?;
        let rows = p.as_rows();
        let b = &self.inner;
        if rows.len() != b.n_vertices() {
            return Err(to_py(tqlbo::Error::InvalidMesh(format!(
                "{} positions given for a mesh of {} vertices",
                rows.len(),
                b.n_vertices()
            ))));
        }
        let r = run(py, || Ok(b.rotations(rows)))?;
        let n = r.len();
        let v: Vec<f64> = r.into_iter().flat_map(|m| m.into_iter().flatten()).collect();
        let a = numpy::ndarray::Array3::from_shape_vec((n, 3, 3), v).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    /// check_topology(n_vertices, corner_verts, face_offsets): raises MeshError naming what
    /// changed (counts, or the connectivity hash when the counts agree).
    fn check_topology(
        &self,
        py: Python<'_>,
        n_vertices: usize,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let cv: PyReadonlyArray1<'_, i32> = indices(corner_verts, "corner_verts")?;
        let fo: PyReadonlyArray1<'_, i32> = indices(face_offsets, "face_offsets")?;
        let (cv, fo) = (cv.as_slice().expect("checked contiguous"), fo.as_slice().expect("checked contiguous"));
        let b = &self.inner;
        run(py, || {
            let mesh = tqlbo::Mesh::new(n_vertices, cv, fo)?;
            b.check_topology(&mesh)
        })
    }

    /// Anchor vertex indices, ascending (int32).
    #[getter]
    fn anchors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i32>> {
        self.inner.anchors().iter().map(|&a| a as i32).collect::<Vec<i32>>().into_pyarray(py)
    }

    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.n_vertices()
    }
    #[getter]
    fn n_faces(&self) -> usize {
        self.inner.n_faces()
    }
    #[getter]
    fn n_corners(&self) -> usize {
        self.inner.n_corners()
    }
    /// The connectivity hash of the bound mesh (unsigned 64-bit).
    #[getter]
    fn connectivity_hash(&self) -> u64 {
        self.inner.connectivity_hash()
    }

    /// Rest positions (N, 3).
    #[getter]
    fn rest_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        points(py, self.inner.rest_positions().to_vec())
    }

    /// The differential coordinates δ = C x₀ (N, 3).
    #[getter]
    fn differential_coordinates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        points(py, self.inner.differential_coordinates().to_vec())
    }

    /// Bind facts: method, unknowns, matrix_nnz, factor_nnz, check_error, anchor_groups,
    /// seconds (operator, matrix, factor, check+guidance) and the options.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.inner.info();
        let o = self.inner.options();
        let d = PyDict::new(py);
        d.set_item("method", i.method.name())?;
        d.set_item("unknowns", i.unknowns)?;
        d.set_item("matrix_nnz", i.matrix_nnz)?;
        d.set_item("factor_nnz", i.factor_nnz)?;
        d.set_item("check_error", i.check_error)?;
        d.set_item("anchor_groups", i.anchor_groups)?;
        d.set_item("seconds", i.seconds.to_vec())?;
        d.set_item("laplacian", o.kind.name())?;
        d.set_item("rotation", o.rotation.name())?;
        d.set_item("energy", o.energy.name())?;
        d.set_item(
            "anchors",
            match o.anchors {
                AnchorMode::Hard => "hard",
                AnchorMode::Soft { .. } => "soft",
            },
        )?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let i = self.inner.info();
        format!(
            "DeformBinding({} vertices, {} faces, {} anchors, {}, {} unknowns)",
            self.inner.n_vertices(),
            self.inner.n_faces(),
            self.inner.anchors().len(),
            i.method.name(),
            i.unknowns
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<DeformBinding>()?;
    Ok(())
}
