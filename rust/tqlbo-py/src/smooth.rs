// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::smooth`: `smooth(...)` and the reusable `Smoother`.

use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tqlbo::algorithms::smooth::{Progress, SmoothParams, SmoothReport, Smoother as CoreSmoother, Solver};

use crate::arrays::{scalars, MeshArgs, Positions};
use crate::error::run;

/// Parameters as passed from Python (names follow Blender's Laplacian Smooth modifier).
#[allow(clippy::too_many_arguments)]
fn params(
    lambda_factor: f64,
    lambda_border: f64,
    iterations: usize,
    use_volume_preserve: bool,
    use_normalized: bool,
    axes: (bool, bool, bool),
    update_curvature: bool,
    solver: &str,
    mass: &str,
    volume_reference: Option<([f64; 3], f64)>,
) -> tqlbo::Result<SmoothParams> {
    Ok(SmoothParams {
        lambda_factor,
        lambda_border,
        iterations,
        use_normalized,
        use_volume_preserve,
        axes: [axes.0, axes.1, axes.2],
        update_operator: update_curvature,
        solver: Solver::parse(solver)?,
        mass: tqlbo::MassKind::parse(mass)?,
        volume_reference,
    })
}

fn report_dict<'py>(py: Python<'py>, r: &SmoothReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("iterations", r.iterations)?;
    d.set_item("solver", r.solver)?;
    d.set_item("cg_iterations", r.cg_iterations)?;
    d.set_item("free_vertices", r.free_vertices)?;
    d.set_item("boundary_vertices", r.boundary_vertices)?;
    d.set_item("centroid", (r.centroid[0], r.centroid[1], r.centroid[2]))?;
    d.set_item("volume_before", r.volume_before)?;
    d.set_item("volume_after", r.volume_after)?;
    Ok(d)
}

/// Calls the Python progress callable (if any) between iterations; `False` cancels.
fn progress_fn(cb: &Option<Py<PyAny>>) -> impl FnMut(Progress) -> bool + Send + '_ {
    move |p: Progress| match cb {
        None => true,
        Some(cb) => Python::attach(|py| match cb.call1(py, (p.iteration, p.iterations)) {
            Ok(v) => v.is_truthy(py).unwrap_or(true) || v.is_none(py),
            Err(e) => {
                e.restore(py);
                false
            }
        }),
    }
}

type Out<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>);

fn run_smooth<'py>(
    py: Python<'py>,
    smoother: &mut CoreSmoother,
    positions: &[[f64; 3]],
    weights: Option<PyReadonlyArray1<'py, f64>>,
    p: SmoothParams,
    progress: Option<Py<PyAny>>,
) -> PyResult<Out<'py>> {
    let w = weights.as_ref().map(|w| w.as_slice().expect("checked contiguous"));
    let mut cb = progress_fn(&progress);
    let result = run(py, || smoother.smooth(positions, w, &p, &mut cb));
    // A callback that raised: surface its exception rather than "cancelled".
    if let Some(err) = PyErr::take(py) {
        return Err(err);
    }
    let (x, rep) = result?;
    let flat: Vec<f64> = bytemuck::cast_slice(&x).to_vec();
    let arr = flat.into_pyarray(py).reshape([x.len(), 3])?;
    Ok((arr, report_dict(py, &rep)?))
}

/// smooth(positions, corner_verts, face_offsets, weights, lambda_factor, lambda_border,
/// iterations, use_volume_preserve, use_normalized, use_x, use_y, use_z, laplacian,
/// update_curvature, solver, mass, progress) -> (positions, report)
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, weights, lambda_factor, lambda_border, iterations,
    use_volume_preserve, use_normalized, use_x, use_y, use_z, laplacian, update_curvature, solver, mass, volume_reference, progress))]
#[allow(clippy::too_many_arguments)]
pub fn smooth<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    weights: Option<&Bound<'py, PyAny>>,
    lambda_factor: f64,
    lambda_border: f64,
    iterations: usize,
    use_volume_preserve: bool,
    use_normalized: bool,
    use_x: bool,
    use_y: bool,
    use_z: bool,
    laplacian: &str,
    update_curvature: bool,
    solver: &str,
    mass: &str,
    volume_reference: Option<([f64; 3], f64)>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Out<'py>> {
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let (p, cv, fo) = args.views();
    let weights = weights.map(|w| scalars(w, "weights", p.len())).transpose()?;
    let prm = params(
        lambda_factor,
        lambda_border,
        iterations,
        use_volume_preserve,
        use_normalized,
        (use_x, use_y, use_z),
        update_curvature,
        solver,
        mass,
        volume_reference,
    )
    .map_err(crate::error::to_py)?;
    let kind = tqlbo::Kind::parse(laplacian).map_err(crate::error::to_py)?;
    let mesh = run(py, || tqlbo::Mesh::new(p.len(), cv, fo).map(|m| m.into_owned()))?;
    let mut smoother = run(py, || CoreSmoother::new(mesh, kind))?;
    run_smooth(py, &mut smoother, p, weights, prm, progress)
}

/// Smoothing state for one topology (see `tqlbo.Smoother`).
#[pyclass(module = "tqlbo._native", name = "Smoother")]
pub struct Smoother {
    inner: CoreSmoother,
}

#[pymethods]
impl Smoother {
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
        let kind = tqlbo::Kind::parse(laplacian).map_err(crate::error::to_py)?;
        let inner = run(py, || {
            let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
            tqlbo::mesh::check_geometry(&mesh, p)?;
            CoreSmoother::new(mesh, kind)
        })?;
        Ok(Smoother { inner })
    }

    /// Number of vertices.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.n_vertices()
    }

    #[pyo3(signature = (positions, weights, lambda_factor, lambda_border, iterations, use_volume_preserve,
        use_normalized, use_x, use_y, use_z, update_curvature, solver, mass, volume_reference, progress))]
    #[allow(clippy::too_many_arguments)]
    fn smooth<'py>(
        &mut self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        weights: Option<&Bound<'py, PyAny>>,
        lambda_factor: f64,
        lambda_border: f64,
        iterations: usize,
        use_volume_preserve: bool,
        use_normalized: bool,
        use_x: bool,
        use_y: bool,
        use_z: bool,
        update_curvature: bool,
        solver: &str,
        mass: &str,
        volume_reference: Option<([f64; 3], f64)>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Out<'py>> {
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        let weights = weights.map(|w| scalars(w, "weights", p.len())).transpose()?;
        let prm = params(
            lambda_factor,
            lambda_border,
            iterations,
            use_volume_preserve,
            use_normalized,
            (use_x, use_y, use_z),
            update_curvature,
            solver,
            mass,
            volume_reference,
        )
        .map_err(crate::error::to_py)?;
        run_smooth(py, &mut self.inner, p, weights, prm, progress)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(smooth, m)?)?;
    m.add_class::<Smoother>()?;
    Ok(())
}
