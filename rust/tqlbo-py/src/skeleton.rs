// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::skeleton`: `skeleton(...)` in one call (with an optional
//! progress callback) and `Contraction`, the same pipeline one iteration at a time.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use tqlbo::algorithms::skeleton as sk;

use crate::arrays::MeshArgs;
use crate::error::{run, to_py};

#[allow(clippy::too_many_arguments)]
fn options(
    kind: &str,
    wl0: Option<f64>,
    sl: f64,
    wh0: f64,
    wl_max: f64,
    wh_max: f64,
    wd: f64,
    volume_ratio: f64,
    max_iterations: usize,
    row_cap: f64,
    shape_weight: f64,
    sampling_weight: f64,
    refine: bool,
    prune: bool,
) -> PyResult<sk::Options> {
    let o = sk::Options {
        kind: tqlbo::Kind::parse(kind).map_err(to_py)?,
        wl0,
        sl,
        wh0,
        wl_max,
        wh_max,
        wd,
        volume_ratio,
        max_iterations,
        row_cap,
        shape_weight,
        sampling_weight,
        refine,
        prune,
    };
    o.validate().map_err(to_py)?;
    Ok(o)
}

fn progress_dict<'py>(py: Python<'py>, p: &sk::Progress) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "stage",
        match p.stage {
            sk::Stage::Contraction => "contraction",
            sk::Stage::Surgery => "surgery",
            sk::Stage::Refinement => "refinement",
        },
    )?;
    d.set_item("iteration", p.iteration)?;
    d.set_item("max_iterations", p.max_iterations)?;
    d.set_item("ratio", p.ratio)?;
    d.set_item("fraction", p.fraction)?;
    Ok(d)
}

type Out<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyList>,
);

fn points(py: Python<'_>, p: Vec<[f64; 3]>) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let n = p.len();
    let flat: Vec<f64> = bytemuck::cast_slice(&p).to_vec();
    Ok(Array2::from_shape_vec((n, 3), flat).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?.into_pyarray(py))
}

fn output(py: Python<'_>, s: sk::Skeleton) -> PyResult<Out<'_>> {
    let ne = s.edges.len();
    let edges: Vec<i32> = s.edges.iter().flat_map(|e| [e[0] as i32, e[1] as i32]).collect();
    let edges =
        Array2::from_shape_vec((ne, 2), edges).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?.into_pyarray(py);
    let comps = PyList::empty(py);
    for c in &s.components {
        let d = PyDict::new(py);
        d.set_item("vertices", c.vertices)?;
        d.set_item("faces", c.faces)?;
        d.set_item("holes_filled", c.holes_filled)?;
        d.set_item("iterations", c.iterations)?;
        d.set_item("stop", c.stop.name())?;
        d.set_item("ratio", c.ratio)?;
        d.set_item("measured_area", c.measured_area)?;
        d.set_item("nodes", c.nodes)?;
        d.set_item("edges", c.edges)?;
        d.set_item("cycles", c.cycles)?;
        d.set_item("pruned", c.pruned)?;
        comps.append(d)?;
    }
    let node_component: Vec<i32> = s.node_component.iter().map(|&c| c as i32).collect();
    Ok((points(py, s.nodes)?, edges, s.vertex_node.into_pyarray(py), node_component.into_pyarray(py), points(py, s.contracted)?, comps))
}

/// skeleton(positions, corner_verts, face_offsets, kind, wl0, sl, wh0, wl_max, wh_max, wd,
///          volume_ratio, max_iterations, row_cap, shape_weight, sampling_weight, refine,
///          prune, progress)
/// -> (nodes, edges, vertex_node, node_component, contracted, components)
///
/// See `tqlbo.skeleton` for the documentation.
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, kind, wl0, sl, wh0, wl_max, wh_max, wd, volume_ratio, max_iterations, row_cap, shape_weight, sampling_weight, refine, prune, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn skeleton<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    kind: &str,
    wl0: Option<f64>,
    sl: f64,
    wh0: f64,
    wl_max: f64,
    wh_max: f64,
    wd: f64,
    volume_ratio: f64,
    max_iterations: usize,
    row_cap: f64,
    shape_weight: f64,
    sampling_weight: f64,
    refine: bool,
    prune: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Out<'py>> {
    let o = options(
        kind,
        wl0,
        sl,
        wh0,
        wl_max,
        wh_max,
        wd,
        volume_ratio,
        max_iterations,
        row_cap,
        shape_weight,
        sampling_weight,
        refine,
        prune,
    )?;
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let (p, cv, fo) = args.views();
    // An exception raised by the callback cancels the core and is re-raised as it was.
    let mut callback_error: Option<PyErr> = None;
    let result = run(py, || {
        let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
        let mut cb = |pr: sk::Progress| -> bool {
            let Some(f) = &progress else { return true };
            Python::attach(|py| {
                let r = progress_dict(py, &pr).and_then(|d| f.bind(py).call1((d,)));
                match r {
                    Ok(v) => !v.is_instance_of::<pyo3::types::PyBool>() || v.is_truthy().unwrap_or(true),
                    Err(e) => {
                        callback_error = Some(e);
                        false
                    }
                }
            })
        };
        sk::skeleton(&mesh, p, &o, &mut cb)
    });
    if let Some(e) = callback_error {
        return Err(e);
    }
    output(py, result?)
}

/// The skeleton pipeline one contraction iteration at a time (previews, cancellable UIs).
///
/// See `tqlbo.SkeletonContraction` for the documentation.
#[pyclass(module = "tqlbo._native")]
pub struct Contraction {
    inner: Option<sk::Contraction>,
}

impl Contraction {
    fn get(&self) -> PyResult<&sk::Contraction> {
        self.inner.as_ref().ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("this contraction was already finished"))
    }
}

#[pymethods]
impl Contraction {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, kind, wl0, sl, wh0, wl_max, wh_max, wd, volume_ratio, max_iterations, row_cap, shape_weight, sampling_weight, refine, prune))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        kind: &str,
        wl0: Option<f64>,
        sl: f64,
        wh0: f64,
        wl_max: f64,
        wh_max: f64,
        wd: f64,
        volume_ratio: f64,
        max_iterations: usize,
        row_cap: f64,
        shape_weight: f64,
        sampling_weight: f64,
        refine: bool,
        prune: bool,
    ) -> PyResult<Self> {
        let o = options(
            kind,
            wl0,
            sl,
            wh0,
            wl_max,
            wh_max,
            wd,
            volume_ratio,
            max_iterations,
            row_cap,
            shape_weight,
            sampling_weight,
            refine,
            prune,
        )?;
        let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
        let (p, cv, fo) = args.views();
        let inner = run(py, || {
            let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
            sk::Contraction::new(&mesh, p, &o)
        })?;
        Ok(Contraction { inner: Some(inner) })
    }

    /// One iteration of every component still contracting; returns `done`.
    fn step(&mut self, py: Python<'_>) -> PyResult<bool> {
        let c = self.inner.as_mut().ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("this contraction was already finished"))?;
        run(py, || {
            c.step()?;
            Ok(c.is_done())
        })
    }

    #[getter]
    fn done(&self) -> PyResult<bool> {
        Ok(self.get()?.is_done())
    }

    #[getter]
    fn iteration(&self) -> PyResult<usize> {
        Ok(self.get()?.iteration())
    }

    /// Progress report (same keys as the callback's).
    fn progress<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        progress_dict(py, &self.get()?.progress())
    }

    /// `(N, 3)` current contracted positions.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let c = self.get()?;
        let p = run(py, || Ok(c.positions()))?;
        points(py, p)
    }

    /// Surgery and refinement on the current state; the object is used up.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Out<'py>> {
        let c = self.inner.take().ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("this contraction was already finished"))?;
        let s = run(py, || c.finish(&mut |_| true))?;
        output(py, s)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(skeleton, m)?)?;
    m.add_class::<Contraction>()?;
    Ok(())
}
