// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::smooth`: `smooth(...)` and the reusable `Smoother`.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use tqlbo::algorithms::smooth::{SmoothParams, SmoothReport, Smoother as CoreSmoother, Solver};

use crate::arrays::{on_mesh, points, scalars, MeshArgs, Positions};
use crate::error::{run, to_py};
use crate::params::{callback, options, parse, Reporter};
use crate::shared::Shared;

options! {
    /// The operator kind of `smooth()`, `Smoother()` and `EnhanceBrush()`.
    pub struct KindOption {
        laplacian: String = "tqlbo".into(),
    }
}

impl KindOption {
    pub fn kind(&self) -> PyResult<tqlbo::Kind> {
        tqlbo::Kind::parse(&self.laplacian).map_err(to_py)
    }
}

options! {
    /// Keyword options of `smooth()` and `Smoother.smooth()`; names and defaults are those of
    /// Blender's Laplacian Smooth modifier where they overlap.
    pub struct SmoothOptions {
        lambda_factor: f64 = 0.01,
        lambda_border: f64 = 0.01,
        iterations: usize = 1,
        use_volume_preserve: bool = true,
        use_normalized: bool = true,
        use_x: bool = true,
        use_y: bool = true,
        use_z: bool = true,
        invert_weights: bool = false,
        update_curvature: bool = true,
        solver: String = "auto".into(),
        mass: String = "voronoi".into(),
        volume_reference: Option<([f64; 3], f64)> = None,
        family: bool = false,
        krylov: bool = false,
        return_report: bool = false,
    }
}

impl SmoothOptions {
    fn params(&self) -> PyResult<SmoothParams> {
        Ok(SmoothParams {
            lambda_factor: self.lambda_factor,
            lambda_border: self.lambda_border,
            iterations: self.iterations,
            use_normalized: self.use_normalized,
            use_volume_preserve: self.use_volume_preserve,
            axes: [self.use_x, self.use_y, self.use_z],
            update_operator: self.update_curvature,
            solver: Solver::parse(&self.solver).map_err(to_py)?,
            mass: tqlbo::MassKind::parse(&self.mass).map_err(to_py)?,
            volume_reference: self.volume_reference,
            family: self.family,
            krylov: self.krylov,
        })
    }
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
    d.set_item("non_manifold_edges", r.non_manifold_edges)?;
    d.set_item("loose_vertices", r.loose_vertices)?;
    Ok(d)
}

/// The weights the core gets: borrowed, or `1 − w` when inverted (all 0 for no weights).
enum Weights<'py> {
    None,
    Borrowed(PyReadonlyArray1<'py, f64>),
    Owned(Vec<f64>),
}

impl<'py> Weights<'py> {
    fn new(weights: Option<&Bound<'py, PyAny>>, n: usize, invert: bool) -> PyResult<Self> {
        let w = weights.filter(|w| !w.is_none()).map(|w| scalars(w, "weights", n)).transpose()?;
        Ok(match (w, invert) {
            (None, false) => Weights::None,
            (None, true) => Weights::Owned(tqlbo::util::try_vec(n, 0.0, "the inverted weights").map_err(to_py)?),
            (Some(w), false) => Weights::Borrowed(w),
            (Some(w), true) => Weights::Owned(
                tqlbo::util::try_collect(w.as_slice().expect("checked contiguous").iter().map(|x| 1.0 - x), "the inverted weights")
                    .map_err(to_py)?,
            ),
        })
    }

    fn as_slice(&self) -> Option<&[f64]> {
        match self {
            Weights::None => None,
            Weights::Borrowed(w) => Some(w.as_slice().expect("checked contiguous")),
            Weights::Owned(w) => Some(w),
        }
    }
}

fn run_smooth<'py>(
    py: Python<'py>,
    smoother: &mut CoreSmoother,
    positions: &[[f64; 3]],
    weights: Option<&Bound<'py, PyAny>>,
    o: &SmoothOptions,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let prm = o.params()?;
    let w = Weights::new(weights, positions.len(), o.invert_weights)?;
    let w = w.as_slice();
    let mut reporter = Reporter::new(py, "smooth", progress);
    let result = run(py, || {
        smoother.smooth(positions, w, &prm, &mut |p| {
            let fraction = p.iteration as f64 / p.iterations.max(1) as f64;
            reporter.report(p.iteration, p.iterations, fraction, |d| {
                d.set_item("iteration", p.iteration)?;
                d.set_item("iterations", p.iterations)
            })
        })
    });
    let (x, rep) = reporter.finish(result)?;
    let out = points(py, &x)?.into_any();
    if o.return_report {
        Ok(PyTuple::new(py, [out, report_dict(py, &rep)?.into_any()])?.into_any())
    } else {
        Ok(out)
    }
}

/// Smooth (λ > 0) or inflate / enhance (λ < 0) a polygon mesh (thesis ch. 3–4).
///
/// One iteration solves ``(I − |λ| W L) V' = V`` and moves each vertex by ``sign(λ) (V' − V)``.
/// Parameter names follow Blender's Laplacian Smooth modifier where they overlap. Every
/// parameter after the mesh arrays is keyword-only.
///
/// Parameters
/// ----------
/// positions, corner_verts, face_offsets
///     The mesh in Blender's layout (see :mod:`tqlbo`).
/// weights : (N,) array or None
///     Per-vertex factor in [0, 1] (a vertex group); 0 pins a vertex exactly.
/// progress : callable or None
///     ``progress(info)`` before each iteration (the contract in :mod:`tqlbo`); tool-specific
///     keys ``iteration``, ``iterations``.
/// laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
///     The operator (default "tqlbo"). Not an option of :meth:`Smoother.smooth`.
/// lambda_factor : float
///     Signed diffusion factor λ (|λ| ≤ 1e5, default 0.01): > 0 smooths, < 0 inflates /
///     enhances (the thesis's families of shapes use 0 … −240).
/// lambda_border : float
///     Signed factor for boundary vertices (edges used by one face, or by three or more),
///     smoothed as a 1-D curve with inverse edge-length weights (eq. 4-3); 0 keeps them fixed.
/// iterations : int
///     Implicit steps (0 … 10 000, default 1). Each rebuilds the operator from the current
///     positions unless ``update_curvature=False`` (Blender's behaviour: factor once, re-solve).
/// use_volume_preserve : bool
///     After each step, rescale the moved vertices about the original centroid so the enclosed
///     (cone) volume is the initial one — exactly, even with pinned vertices or masked axes.
///     On open meshes this preserves the cone volume from the centroid. Default True.
/// use_normalized : bool
///     Normalized operator ``D⁻¹C`` (thesis eq. 3-7; scale-independent λ, the default) or the
///     area-weighted Laplace–Beltrami operator ``M⁻¹C`` (λ then has units of area: one step on
///     the unit sphere gives radius 1 / (1 + 2λ)).
/// use_x, use_y, use_z : bool
///     Which coordinates are written; masked coordinates are returned bit-identical.
/// invert_weights : bool
///     Use ``1 − weights`` (Blender's *invert vertex group*).
/// update_curvature : bool
///     See ``iterations`` (default True).
/// solver : {"auto", "cholesky", "cg"}
///     Sparse Cholesky (symbolic analysis kept) or Jacobi-preconditioned CG; "auto" picks by
///     estimated cost.
/// mass : {"voronoi", "ring", "barycentric"}
///     Mass of the area-weighted operator (ignored when normalized).
/// volume_reference : (centroid, volume) or None
///     Preserve this signed cone volume about this centroid instead of the input's (pass
///     ``report["centroid"], report["volume_before"]`` of the first call when running
///     iterations one call at a time).
/// family : bool
///     Many calls differing only in ``lambda_factor`` (an animated λ): solve through the
///     :class:`Smoother`'s kept λ-family — exact solves at a fixed ladder of λ (2^(k/2)) and,
///     for the requested λ, the Galerkin solve in the span of the nearby ones, checked a
///     posteriori (error within ~1e-7 of the bounding-box diagonal of the ordinary solve,
///     else the exact solve). A never-seen λ then costs a few milliseconds instead of a
///     sparse solve; the result depends only on this call's inputs (not on earlier calls).
///     Used with ``iterations=1`` and λ ≠ 0 (the ordinary path otherwise); any other change of
///     positions, weights, ``lambda_border``, ``use_normalized`` or ``mass`` starts a new family.
///     The report's ``solver`` is ``"family"`` (or ``"cholesky"`` when the check fell back);
///     ``solver`` is not used (the family's exact solves are Cholesky). Memory: up to 24
///     snapshots (~52 MB at 90k vertices) plus the operator; :meth:`Smoother.clear_family`
///     frees them. Default False. With :func:`smooth` the family lives for one call only.
/// krylov : bool
///     Many calls differing only in ``lambda_factor`` on a big mesh (a λ slider): solve
///     through the :class:`Smoother`'s kept Krylov basis — one Lanczos run answers every λ
///     (the systems of different λ are shifts of one another), extended when a λ needs more
///     steps. A λ change then costs one pass over the basis instead of a CG solve whose
///     iteration count grows with √|λ|; the result is the ordinary CG's to its tolerance
///     (checked, else CG finishes it) and depends only on this call's inputs. Used with
///     ``iterations=1``, λ ≠ 0 and ``use_normalized`` (the ordinary path otherwise). The
///     report's ``solver`` is ``"krylov"`` (``cg_iterations``: the steps used) or ``"cg"``.
///     Memory: ``24 N`` bytes per step (≈ 50–100 steps at λ ≈ −30), at most 2 GiB (more: CG);
///     :meth:`Smoother.clear_family` frees it. Not with ``family``. Default False.
/// return_report : bool
///     Also return a dict: iterations, solver, cg_iterations, free_vertices,
///     boundary_vertices, centroid, volume_before, volume_after.
///
/// Returns
/// -------
/// positions : (N, 3) float64 — or ``(positions, report)`` with ``return_report=True``.
/// The input arrays are never modified.
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, *, weights=None, progress=None, **options))]
pub fn smooth<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    weights: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let progress = callback(progress)?;
    let (kind, o): (KindOption, SmoothOptions) = parse("smooth", options)?;
    let kind = kind.kind()?;
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let mut smoother = args.with_mesh(py, false, |mesh, _| CoreSmoother::new(mesh.into_owned()?, kind))?;
    run_smooth(py, &mut smoother, args.positions.as_rows(), weights, &o, progress)
}

/// Smoothing state for one topology, for repeated calls (families of shapes, the same
/// selection smoothed with several λ): the operator's sparsity pattern and the Cholesky
/// symbolic analysis are kept between calls. ``positions`` only fixes the vertex count and is
/// validated; :meth:`smooth` takes the positions to work on.
///
/// Safe to share between threads: calls on one Smoother run one at a time (see :mod:`tqlbo`).
#[pyclass(module = "tqlbo._native", name = "Smoother", frozen)]
pub struct Smoother {
    inner: Shared<CoreSmoother>,
    n_vertices: usize,
    laplacian: &'static str,
}

#[pymethods]
impl Smoother {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, **options))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let kind = parse::<KindOption>("Smoother", options)?.kind()?;
        let inner = on_mesh(py, [positions, corner_verts, face_offsets], true, |mesh, _| CoreSmoother::new(mesh, kind))?;
        Ok(Smoother { n_vertices: inner.n_vertices(), inner: Shared::new("Smoother", inner), laplacian: kind.name() })
    }

    /// Number of vertices.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// The operator kind's name.
    #[getter]
    fn laplacian(&self) -> &'static str {
        self.laplacian
    }

    /// Smooth or inflate ``positions`` (N, 3); the options of :func:`tqlbo.smooth` except
    /// ``laplacian`` (fixed by the Smoother).
    #[pyo3(signature = (positions, *, weights=None, progress=None, **options))]
    fn smooth<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        weights: Option<&Bound<'py, PyAny>>,
        progress: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let progress = callback(progress)?;
        let o: SmoothOptions = parse("Smoother.smooth", options)?;
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        self.inner.with(py, |s| run_smooth(py, s, p, weights, &o, progress))
    }

    /// Make the λ-family's snapshots for ``lambdas`` ahead of the ``family=True`` calls that
    /// will ask for them (e.g. an animation's keyed λs, from a background thread: the GIL is
    /// released while it works, but other calls on this Smoother wait for it). Takes the
    /// options of :meth:`smooth` (``lambda_factor`` and ``iterations`` are ignored; λ = 0 is
    /// skipped); ``progress(info)`` before each λ (``iteration`` = its index). Results of later
    /// calls are the same with or without it. Returns the number of snapshots kept.
    #[pyo3(signature = (positions, lambdas, *, weights=None, progress=None, **options))]
    fn prepare_family<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        lambdas: Vec<f64>,
        weights: Option<&Bound<'py, PyAny>>,
        progress: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<usize> {
        let progress = callback(progress)?;
        let o: SmoothOptions = parse("Smoother.smooth", options)?;
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        self.inner.with(py, |s| {
            let prm = o.params()?;
            let w = Weights::new(weights, p.len(), o.invert_weights)?;
            let w = w.as_slice();
            let mut reporter = Reporter::new(py, "smooth", progress);
            let result = run(py, || {
                s.prepare_family(p, w, &prm, &lambdas, &mut |pr| {
                    let fraction = pr.iteration as f64 / pr.iterations.max(1) as f64;
                    reporter.report(pr.iteration, pr.iterations, fraction, |d| {
                        d.set_item("iteration", pr.iteration)?;
                        d.set_item("iterations", pr.iterations)
                    })
                })
            });
            reporter.finish(result)
        })
    }

    /// Drop the kept λ-family (see ``family=True``): its snapshots and small matrices, and the
    /// Krylov basis (``krylov=True``).
    fn clear_family(&self, py: Python<'_>) -> PyResult<()> {
        self.inner.with(py, |s| {
            s.clear_family();
            Ok(())
        })
    }

    /// For the benchmarks' time breakdown (``scripts/bench_smooth.py``): wall seconds of the
    /// phases of the last :meth:`smooth` on the ordinary path, a dict with the keys ``start``,
    /// ``assembly``, ``systems``, ``solve``, ``step`` (see the core's ``Smoother::phase_seconds``).
    fn _phase_seconds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.with(py, |s| Ok(s.phase_seconds()))?;
        let d = PyDict::new(py);
        for (k, v) in ["start", "assembly", "systems", "solve", "step"].iter().zip(s) {
            d.set_item(*k, v)?;
        }
        Ok(d)
    }

    /// Lanczos steps the kept Krylov basis holds (see ``krylov=True``).
    #[getter]
    fn krylov_steps(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner.with(py, |s| Ok(s.krylov_steps()))
    }

    /// Number of exact solutions ("snapshots") the kept λ-family holds.
    #[getter]
    fn family_snapshots(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner.with(py, |s| Ok(s.family_snapshots()))
    }

    fn __repr__(&self) -> String {
        format!("Smoother({} vertices, laplacian={:?})", self.n_vertices, self.laplacian)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(smooth, m)?)?;
    m.add_class::<Smoother>()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_core_defaults() {
        let core = SmoothParams::default();
        let ours = SmoothOptions::default().params().unwrap();
        assert_eq!(ours, core);
        assert_eq!(KindOption::default().laplacian, tqlbo::Kind::Tqlbo.name());
    }
}
