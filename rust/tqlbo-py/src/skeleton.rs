// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::skeleton`: `skeleton(...)` in one call (with an optional
//! progress callback), `SkeletonContraction`, the same pipeline one iteration at a time, and
//! the `Skeleton` result.

use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use tqlbo::algorithms::skeleton as sk;

use crate::arrays::{on_mesh, points, MeshArgs};
use crate::error::{run, to_py, InternalError};
use crate::params::{callback, info_dict, options, parse, Reporter};
use crate::shared::Shared;

options! {
    /// Keyword options of `skeleton()` and `SkeletonContraction()` (documented on `skeleton`).
    pub struct SkeletonOptions {
        laplacian: String = "tqlbo".into(),
        wl0: Option<f64> = None,
        sl: f64 = 2.0,
        wh0: f64 = 1.0,
        wl_max: f64 = 2048.0,
        wh_max: f64 = 10000.0,
        wd: f64 = 0.0,
        volume_ratio: f64 = 1e-5,
        max_iterations: usize = 30,
        row_cap: f64 = 1e3,
        shape_weight: f64 = 0.1,
        sampling_weight: f64 = 1.0,
        refine: bool = true,
        prune: bool = true,
    }
}

impl SkeletonOptions {
    fn core(&self) -> PyResult<sk::Options> {
        let o = sk::Options {
            kind: tqlbo::Kind::parse(&self.laplacian).map_err(to_py)?,
            wl0: self.wl0,
            sl: self.sl,
            wh0: self.wh0,
            wl_max: self.wl_max,
            wh_max: self.wh_max,
            wd: self.wd,
            volume_ratio: self.volume_ratio,
            max_iterations: self.max_iterations,
            row_cap: self.row_cap,
            shape_weight: self.shape_weight,
            sampling_weight: self.sampling_weight,
            refine: self.refine,
            prune: self.prune,
        };
        o.validate().map_err(to_py)?;
        Ok(o)
    }
}

fn stage_name(s: sk::Stage) -> &'static str {
    match s {
        sk::Stage::Contraction => "contraction",
        sk::Stage::Surgery => "surgery",
        sk::Stage::Refinement => "refinement",
    }
}

/// The skeleton's progress keys after the common ones (`done`/`total` = contraction iterations
/// of `max_iterations`; the contraction may stop earlier at its volume ratio).
fn skeleton_keys(d: &Bound<'_, PyDict>, p: &sk::Progress) -> PyResult<()> {
    d.set_item("stage", stage_name(p.stage))?;
    d.set_item("iteration", p.iteration)?;
    d.set_item("max_iterations", p.max_iterations)?;
    d.set_item("ratio", p.ratio)
}

fn progress_dict<'py>(py: Python<'py>, p: &sk::Progress) -> PyResult<Bound<'py, PyDict>> {
    info_dict(py, "skeleton", p.iteration, p.max_iterations, p.fraction, |d| skeleton_keys(d, p))
}

/// A curve skeleton: a graph embedded in space, with the mesh region of every node.
///
/// Attributes
/// ----------
/// nodes : (K, 3) float64
///     Node positions (at the centres of their mesh regions unless ``refine=False``).
/// edges : (E, 2) int32
///     Node pairs, ``a < b``. The graph may have cycles (a torus gives one).
/// vertex_node : (N,) int32
///     The node each mesh vertex was merged into (its region); −1 for loose vertices.
/// node_component : (K,) int32
///     The mesh component each node belongs to (one skeleton per connected component).
/// contracted : (N, 3) float64
///     The contracted mesh positions (loose vertices unchanged), for a preview.
/// components : list of dict
///     Per component: ``vertices``, ``faces``, ``holes_filled`` (boundary loops closed
///     virtually), ``iterations``, ``stop`` (``"volume_ratio"``, ``"max_iterations"`` or
///     ``"stalled"``), ``ratio`` (final volume ratio; area ratio if ``measured_area``),
///     ``nodes``, ``edges``, ``cycles``, ``pruned`` (twigs removed).
/// degrees : (K,) int32
///     Number of edges at each node.
/// cycles : int
///     Independent cycles of the whole skeleton (sum over components).
#[pyclass(module = "tqlbo._native", name = "Skeleton", frozen)]
pub struct Skeleton {
    #[pyo3(get)]
    nodes: Py<PyArray2<f64>>,
    #[pyo3(get)]
    edges: Py<PyArray2<i32>>,
    #[pyo3(get)]
    vertex_node: Py<PyArray1<i32>>,
    #[pyo3(get)]
    node_component: Py<PyArray1<i32>>,
    #[pyo3(get)]
    contracted: Py<PyArray2<f64>>,
    #[pyo3(get)]
    components: Py<PyList>,
    degrees: Vec<i32>,
    cycles: usize,
}

#[pymethods]
impl Skeleton {
    #[getter]
    fn degrees<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i32>> {
        PyArray1::from_slice(py, &self.degrees)
    }

    #[getter]
    fn cycles(&self) -> usize {
        self.cycles
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Skeleton({} nodes, {} edges, {} components, {} cycles)",
            self.degrees.len(),
            self.degrees.iter().map(|&d| d as usize).sum::<usize>() / 2,
            self.components.bind(py).len(),
            self.cycles
        )
    }
}

fn output(py: Python<'_>, s: sk::Skeleton) -> PyResult<Skeleton> {
    let ne = s.edges.len();
    let mut degrees = vec![0i32; s.nodes.len()];
    for e in &s.edges {
        degrees[e[0] as usize] += 1;
        degrees[e[1] as usize] += 1;
    }
    let edges: Vec<i32> = s.edges.iter().flat_map(|e| [e[0] as i32, e[1] as i32]).collect();
    let edges = numpy::ndarray::Array2::from_shape_vec((ne, 2), edges).map_err(|e| InternalError::new_err(e.to_string()))?.into_pyarray(py);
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
    Ok(Skeleton {
        nodes: points(py, &s.nodes)?.unbind(),
        edges: edges.unbind(),
        vertex_node: s.vertex_node.into_pyarray(py).unbind(),
        node_component: node_component.into_pyarray(py).unbind(),
        contracted: points(py, &s.contracted)?.unbind(),
        components: comps.unbind(),
        degrees,
        cycles: s.components.iter().map(|c| c.cycles).sum(),
    })
}

/// Extract a curve skeleton by Laplacian contraction, one per connected component.
///
/// Thesis ch. 6 and Au, Tai, Chu, Cohen-Or, Lee, "Skeleton extraction by mesh contraction"
/// (SIGGRAPH 2008), for triangle, quad and mixed polygon meshes (docs/skeleton.md):
///
/// 1. Contraction: iterate ``[W_L L; W_H] X(t+1) = [0; W_H X(t)]`` (thesis eq. 6-1) in least
///    squares, the operator recomputed from the current positions each time, until the
///    enclosed volume is ``volume_ratio`` of the original or ``max_iterations`` are done.
/// 2. Surgery: collapse edges of the contracted mesh by Au's shape + sampling cost until no
///    face is left; the remaining graph keeps cycles.
/// 3. Refinement: move each node to the centre of the original mesh region it stands for;
///    prune twigs shorter than the local radius.
///
/// Each component is normalised to unit surface area first, so the weights are pure numbers
/// and the result does not depend on the model's scale or position. Open meshes are handled:
/// every boundary loop is closed virtually (a fan around its centroid) for the computation.
/// Every parameter after the mesh arrays is keyword-only.
///
/// Parameters
/// ----------
/// progress : callable or None
///     ``progress(info)`` between iterations and stages (the contract in :mod:`tqlbo`):
///     ``done``/``total`` count contraction iterations of ``max_iterations``; tool-specific
///     keys ``stage`` ("contraction", "surgery", "refinement"), ``iteration``,
///     ``max_iterations``, ``ratio``.
/// laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
///     Operator (stiffness, no area normalisation; see :func:`tqlbo.laplacian`).
/// wl0 : float or None
///     Initial contraction weight ``W_L`` (a pure number: each component is scaled to unit
///     area first); ``None``: ``1e-3 * F`` for ``F`` faces, i.e. ``1e-3 / mean face area``,
///     which makes the number of iterations independent of the resolution.
/// sl : float
///     Growth of ``W_L`` per iteration (``S_L``, ≥ 1; default 2).
/// wh0 : float
///     Initial attraction weight ``W_H``; it grows as ``sqrt(A_i(0) / A_i(t))`` (one-ring areas).
/// wl_max, wh_max : float
///     Caps (Au's code: 2048 and 10000).
/// wd : float
///     Plane constraint of thesis eq. 6-3, relative to ``W_H`` (0: off). With ``wd > 0`` the
///     attraction is anisotropic (weak along each vertex's normal) and the solve couples
///     x, y, z (conjugate gradients on the ``3N × 3N`` system, preconditioned by the uncoupled
///     factor; 1.4–4.6× slower). It reduces the inward shrink of the raw contraction, but does
///     not improve the result once nodes are refined (docs/skeleton.md).
/// volume_ratio : float
///     Stop when volume(t)/volume(0) ≤ this (default 1e-5).
/// max_iterations : int
///     Stop after this many iterations (0 … 1000, default 30; 0: no contraction at all; a small
///     number gives a preview of the contraction in ``contracted``).
/// row_cap : float
///     A Laplacian row whose weight sum exceeds ``row_cap`` × its initial sum is rescaled.
/// shape_weight, sampling_weight : float
///     Surgery cost weights ``w_a``, ``w_b`` (defaults 0.1 and 1, chosen by the acceptance tests).
/// refine : bool
///     Move nodes to the centres of their regions (and absorb curled leaf caps).
/// prune : bool
///     Merge twigs shorter than the local radius into their junction.
///
/// Returns
/// -------
/// Skeleton
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, *, progress=None, **options))]
pub fn skeleton<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    progress: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Skeleton> {
    let progress = callback(progress)?;
    let o = parse::<SkeletonOptions>("skeleton", options)?.core()?;
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let mut reporter = Reporter::new(py, "skeleton", progress);
    let result = args.with_mesh(py, false, |mesh, p| {
        sk::skeleton(&mesh, p, &o, &mut |pr| reporter.report(pr.iteration, pr.max_iterations, pr.fraction, |d| skeleton_keys(d, &pr)))
    });
    output(py, reporter.finish(result)?)
}

/// The :func:`skeleton` pipeline one contraction iteration at a time.
///
/// For previews (the contracted mesh after N iterations) and cancellable UIs::
///
///     job = tqlbo.SkeletonContraction(positions, corner_verts, face_offsets)
///     while not job.done:
///         job.step()                 # one iteration, GIL released
///         preview = job.positions()  # (N, 3)
///     sk = job.finish()              # surgery + refinement -> Skeleton
///
/// Takes the keyword options of :func:`skeleton` (not ``progress``: :meth:`progress` returns
/// the same dict). Safe to share between threads: calls run one at a time.
#[pyclass(module = "tqlbo._native", name = "SkeletonContraction", frozen)]
pub struct Contraction {
    inner: Shared<Option<sk::Contraction>>,
}

fn finished() -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err("this contraction was already finished")
}

impl Contraction {
    fn with<R>(&self, py: Python<'_>, f: impl FnOnce(&mut sk::Contraction) -> PyResult<R>) -> PyResult<R> {
        self.inner.with(py, |c| f(c.as_mut().ok_or_else(finished)?))
    }
}

#[pymethods]
impl Contraction {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, **options))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let o = parse::<SkeletonOptions>("SkeletonContraction", options)?.core()?;
        let inner = on_mesh(py, [positions, corner_verts, face_offsets], false, |mesh, p| sk::Contraction::new(&mesh, p, &o))?;
        Ok(Contraction { inner: Shared::new("SkeletonContraction", Some(inner)) })
    }

    /// One contraction iteration of every component still running; returns ``done``.
    fn step(&self, py: Python<'_>) -> PyResult<bool> {
        self.with(py, |c| {
            run(py, || {
                c.step()?;
                Ok(c.is_done())
            })
        })
    }

    /// Every component has stopped contracting.
    #[getter]
    fn done(&self, py: Python<'_>) -> PyResult<bool> {
        self.with(py, |c| Ok(c.is_done()))
    }

    /// Iterations done so far.
    #[getter]
    fn iteration(&self, py: Python<'_>) -> PyResult<usize> {
        self.with(py, |c| Ok(c.iteration()))
    }

    /// The progress dict of :func:`skeleton`'s callback for the current state.
    fn progress<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.with(py, |c| Ok(c.progress()))?;
        progress_dict(py, &p)
    }

    /// (N, 3) current contracted positions.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = self.with(py, |c| run(py, || c.positions()))?;
        points(py, &p)
    }

    /// Surgery and refinement on the current contraction (the object is used up).
    fn finish(&self, py: Python<'_>) -> PyResult<Skeleton> {
        let s = self.inner.with(py, |c| {
            let c = c.take().ok_or_else(finished)?;
            run(py, || c.finish(&mut |_| true))
        })?;
        output(py, s)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(skeleton, m)?)?;
    m.add_class::<Contraction>()?;
    m.add_class::<Skeleton>()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_core_defaults() {
        assert_eq!(SkeletonOptions::default().core().unwrap(), sk::Options::default());
    }
}
