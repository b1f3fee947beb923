// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::deform`: the `DeformBinding` class.
//!
//! The class holds the core `Binding` (rest data and the kept factorisation) and never
//! changes after construction, so it is `frozen` and its solves may run concurrently from
//! several threads; every call releases the GIL while the core works.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tqlbo::algorithms::deform::{AnchorMode, Binding, Energy, Options, Rotation, RowWeighting, SolverChoice, SCALE_FACTOR_RANGE};

use crate::arrays::{indices, points, scalars, MeshArgs, Positions};
use crate::error::{run, InternalError};
use crate::params::{callback, count, options, parse, Reporter};

options! {
    /// Keyword options of `DeformBinding()` (documented on the class).
    pub struct DeformOptions {
        laplacian: String = "tqlbo".into(),
        anchors: String = "hard".into(),
        strength: f64 = 1.0,
        laplacian_weight: f64 = 1.0,
        rotation: String = "best_fit".into(),
        weighting: String = "stiffness".into(),
        solver: String = "auto".into(),
        accelerate: bool = true,
        guidance: bool = true,
        energy: String = "arap".into(),
    }
}

impl DeformOptions {
    fn core(&self) -> tqlbo::Result<Options> {
        let anchors = match self.anchors.as_str() {
            "hard" => {
                // Unused with hard anchors, but one rule for every parameter: a value that could
                // never be used is refused by name, not ignored.
                let (lo, hi) = SCALE_FACTOR_RANGE;
                if !(self.strength.is_finite() && (lo..=hi).contains(&self.strength)) {
                    return Err(tqlbo::Error::InvalidParameter(format!(
                        "strength must be between {lo:e} and {hi:e}, got {} (checked for hard anchors too, where it is unused)",
                        self.strength
                    )));
                }
                AnchorMode::Hard
            }
            "soft" => AnchorMode::Soft { strength: self.strength },
            other => return Err(tqlbo::Error::InvalidParameter(format!("unknown anchors {other:?}: expected \"hard\" or \"soft\""))),
        };
        Ok(Options {
            kind: tqlbo::Kind::parse(&self.laplacian)?,
            anchors,
            laplacian_weight: self.laplacian_weight,
            rotation: Rotation::parse(&self.rotation)?,
            weighting: RowWeighting::parse(&self.weighting)?,
            solver: SolverChoice::parse(&self.solver)?,
            accelerate: self.accelerate,
            guidance: self.guidance,
            energy: Energy::parse(&self.energy)?,
        })
    }
}

options! {
    /// Keyword options of `DeformBinding.solve()`.
    pub struct SolveOptions {
        iterations: usize = 2,
    }
}

/// A mesh bound for Laplacian deformation: bind once, pose many times (thesis ch. 5).
///
/// ``DeformBinding(positions, corner_verts, face_offsets, anchor_weights, **options)``
///
/// The binding records the differential coordinates ``δ = L x₀`` of the rest mesh and factors
/// the least-squares system ``[w_l L; W_c] X = [R(δ); W_c C]`` (thesis eq. 5-2) once. Each
/// :meth:`solve` re-uses the factor: a pose costs triangular solves, never a factorisation.
/// Between iterations every ``δᵢ`` is rotated by the rotation of its vertex's one-ring,
/// estimated from the previous solution, so surface details turn with the surface. The
/// binding never changes after construction: solves from several threads run concurrently,
/// and a cancelled or interrupted solve leaves it as it was.
///
/// Parameters
/// ----------
/// positions, corner_verts, face_offsets
///     The rest mesh in Blender's layout (see :mod:`tqlbo`).
/// anchor_weights : (N,) float
///     One weight per vertex, e.g. a vertex group; a vertex with weight ``> 0`` is an anchor.
///     With soft anchors the weight scales the anchor's row.
///
/// Keyword-only options:
///
/// energy : {"arap", "laplacian"}
///     ``"arap"`` (default) — as-rigid-as-possible, the spokes-and-rims energy (Chao et al.
///     2010) with cotangent weights, extended to quads and n-gons by averaging fan
///     triangulations (TQLBO); it has its own weights, so ``laplacian``, ``rotation`` and
///     ``weighting`` do not apply. Its iterations are local/global steps as libigl's
///     ``arap_solve``. ``"laplacian"`` — rotated differential coordinates (thesis eq. 5-2).
///     The default was chosen by the quality table in docs/deform.md.
/// laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
///     The operator ``L`` (its stiffness matrix, no mass; see :func:`tqlbo.laplacian`).
/// anchors : {"hard", "soft"}
///     ``"hard"`` — anchors are exactly at their targets (they are eliminated from the
///     system). ``"soft"`` — least-squares rows of weight ``strength × weight`` (as the thesis
///     and Blender's modifier; Blender uses weight 1).
/// strength : float
///     Soft anchor strength (ignored for hard anchors).
/// laplacian_weight : float
///     ``w_l``, the Laplacian rows' weight against soft anchors.
/// rotation : {"best_fit", "tangent_edge", "none"}
///     How each ``δᵢ`` is rotated between iterations: ``"best_fit"`` — the rotation that best
///     maps the rest one-ring onto the current one (as-rigid-as-possible local step);
///     ``"tangent_edge"`` — Blender's frame from the normal and the "most tangent" edge;
///     ``"none"`` — ``δ`` stays fixed in world space.
/// weighting : {"stiffness", "area"}
///     Row weights of the Laplacian rows: ``"stiffness"`` (Blender's) or ``"area"`` (the
///     area-consistent energy, for meshes of very uneven density).
/// solver : {"auto", "cholesky", "qr"}
///     ``"auto"`` — Cholesky of the normal equations, checked at bind; sparse QR when that
///     check shows lost precision.
/// accelerate : bool
///     Anderson acceleration of the rotation iterations.
/// guidance : bool
///     Start the rotations from each anchor group's rigid fit, blended over the mesh: rigid
///     motions of the anchors come out exact without iterations.
///
/// Raises
/// ------
/// MeshError
///     Unusable mesh (bad indices, non-finite coordinates, wrong shapes).
/// ParameterError
///     No anchors, every vertex an anchor, a connected part without an anchor (the message
///     gives the counts and a vertex of that part), bad options.
/// SolverError
///     The system could not be factored.
#[pyclass(name = "DeformBinding", module = "tqlbo._native", frozen)]
pub struct DeformBinding {
    inner: Binding,
}

#[pymethods]
impl DeformBinding {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, anchor_weights, **options))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        anchor_weights: &Bound<'_, PyAny>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let o: DeformOptions = parse("DeformBinding", options)?;
        let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
        let (p, cv, fo) = args.views();
        // The mesh first: a wrong positions array is named as such, not as anchor_weights of
        // the wrong length.
        let mesh = run(py, || tqlbo::Mesh::new(p.len(), cv, fo))?;
        let w = scalars(anchor_weights, "anchor_weights", p.len())?;
        let w = w.as_slice().expect("checked contiguous");
        let inner = run(py, || {
            let opts = o.core()?;
            Binding::new(&mesh, p, w, opts)
        })?;
        Ok(DeformBinding { inner })
    }

    /// Positions of the whole mesh for new anchor positions, (N, 3) float64.
    ///
    /// Parameters
    /// ----------
    /// anchor_positions : (A, 3) or (N, 3) float
    ///     The anchors' targets in the order of :attr:`anchors`, or a full ``(N, 3)`` position
    ///     array from which the anchors' rows are taken (what Blender hands out).
    /// initial : (N, 3) float, optional
    ///     ``None`` (default): a cold start from the rest pose — the result depends only on the
    ///     targets and the bind (bit-identical on every call). A previous pose: a warm start,
    ///     the first solve already uses its rotations, so an interactive session converges by
    ///     re-solving once per update.
    /// guess : (N, 3) float, optional
    ///     Former name of ``initial``.
    /// iterations : int
    ///     Laplacian energy: rotation updates after the first solve (0 … 1000, default 2; each
    ///     costs one more solve); 0 is exact for rigid motions of the anchor groups; 1–3 settle
    ///     bends. ARAP energy: local/global steps in all (libigl's ``max_iter``; 0 counts as 1).
    ///
    /// progress : callable or None
    ///     ``progress(info)`` before each linear solve (the contract in :mod:`tqlbo`); the
    ///     tool-specific keys are ``"solve"`` and ``"solves"`` (= ``"done"`` and ``"total"``: one
    ///     solve per ARAP iteration, ``1 + iterations`` for the Laplacian energy) and
    ///     ``"energy"``. Returning ``False`` raises :class:`Cancelled`; an exception raised by
    ///     the callback propagates. Ctrl-C (``KeyboardInterrupt``) also stops a solve between
    ///     its solves in the main thread, without a callback. The binding is unchanged either way.
    ///
    /// Hard anchors are exactly at their targets; loose vertices stay at rest.
    #[pyo3(signature = (anchor_positions, *, initial=None, guess=None, progress=None, **options))]
    #[allow(clippy::too_many_arguments)]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        anchor_positions: &Bound<'py, PyAny>,
        initial: Option<&Bound<'py, PyAny>>,
        guess: Option<&Bound<'py, PyAny>>,
        progress: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let progress = callback(progress)?;
        let o: SolveOptions = parse("DeformBinding.solve", options)?;
        let targets = Positions::extract(anchor_positions, "anchor_positions")?;
        let (initial, guess) = (initial.filter(|g| !g.is_none()), guess.filter(|g| !g.is_none()));
        if initial.is_some() && guess.is_some() {
            return Err(crate::error::ParameterError::new_err("give initial= or its former name guess=, not both"));
        }
        let name = if initial.is_some() { "initial" } else { "guess" };
        let guess = initial.or(guess).map(|g| Positions::extract(g, name)).transpose()?;
        let b = &self.inner;
        let (n, anchors) = (b.n_vertices(), b.anchors());
        let t = targets.as_rows();
        // A full position array: take the anchors' rows.
        let gathered: Option<Vec<[f64; 3]>> =
            (t.len() == n && n != anchors.len()).then(|| anchors.iter().map(|&a| t[a as usize]).collect());
        let t = gathered.as_deref().unwrap_or(t);
        let g = guess.as_ref().map(|g| g.as_rows());
        let energy = b.options().energy.name();
        let mut reporter = Reporter::new(py, "deform", progress);
        let result = run(py, || {
            b.solve_with(t, o.iterations, g, &mut |p| {
                reporter.report(p.solve, p.solves, p.solve as f64 / p.solves.max(1) as f64, |d| {
                    d.set_item("solve", p.solve)?;
                    d.set_item("solves", p.solves)?;
                    d.set_item("energy", energy)
                })
            })
            .map_err(|e| match e {
                // The core calls the start pose `guess`: name it as the caller did.
                tqlbo::Error::InvalidParameter(m) if name == "initial" && m.starts_with("guess") => {
                    tqlbo::Error::InvalidParameter(format!("initial{}", &m["guess".len()..]))
                }
                e => e,
            })
        });
        let x = reporter.finish(result)?;
        points(py, &x)
    }

    /// For the benchmarks' time breakdown (``scripts/bench_deform.py``): wall seconds of the
    /// phases of ``steps`` plain ARAP local/global steps to the hard anchors' targets
    /// (``anchor_positions``, one per anchor), summed over the steps, as a dict with the keys
    /// ``positions``, ``covariances``, ``polar``, ``rhs``, ``solve``. ARAP energy only.
    #[pyo3(signature = (anchor_positions, steps))]
    fn _arap_phase_seconds<'py>(
        &self,
        py: Python<'py>,
        anchor_positions: &Bound<'py, PyAny>,
        steps: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let targets = Positions::extract(anchor_positions, "anchor_positions")?;
        let t = targets.as_rows();
        let b = &self.inner;
        let s = run(py, || b.arap_phase_seconds(t, steps.min(1000)))?;
        let d = PyDict::new(py);
        for (k, v) in ["positions", "covariances", "polar", "rhs", "solve"].iter().zip(s) {
            d.set_item(*k, v)?;
        }
        Ok(d)
    }

    /// (N, 3, 3) per-vertex rotations from the rest mesh to ``positions`` (the estimator's).
    fn rotations<'py>(&self, py: Python<'py>, positions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let p = Positions::extract(positions, "positions")?;
        let rows = p.as_rows();
        let b = &self.inner;
        let r = run(py, || {
            if rows.len() != b.n_vertices() {
                return Err(tqlbo::Error::InvalidMesh(format!("{} positions given for a mesh of {} vertices", rows.len(), b.n_vertices())));
            }
            tqlbo::mesh::check_positions(rows)?;
            tqlbo::mesh::check_extent(rows)?;
            b.rotations(rows)
        })?;
        let n = r.len();
        let mut v: Vec<f64> = tqlbo::util::try_with_capacity(9 * n, "the rotations").map_err(crate::error::to_py)?;
        v.extend(r.into_iter().flat_map(|m| m.into_iter().flatten()));
        let a = numpy::ndarray::Array3::from_shape_vec((n, 3, 3), v).map_err(|e| InternalError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    /// Raise :class:`MeshError` if this connectivity is not the bound one (vertex, face and
    /// corner counts and a hash of the faces; the message says what changed).
    fn check_topology(
        &self,
        py: Python<'_>,
        n_vertices: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let n_vertices = count(n_vertices, "n_vertices")?;
        let cv = indices(corner_verts, "corner_verts")?;
        let fo = indices(face_offsets, "face_offsets")?;
        let (cv, fo) = (cv.as_slice().expect("checked contiguous"), fo.as_slice().expect("checked contiguous"));
        let b = &self.inner;
        run(py, || {
            let mesh = tqlbo::Mesh::new(n_vertices, cv, fo)?;
            b.check_topology(&mesh)
        })
    }

    /// (A,) int32 anchor vertex indices, ascending.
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
    /// 64-bit hash of the bound faces (``Mesh::connectivity_hash``).
    #[getter]
    fn connectivity_hash(&self) -> u64 {
        self.inner.connectivity_hash()
    }

    /// Rest positions (N, 3).
    #[getter]
    fn rest_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        points(py, self.inner.rest_positions())
    }

    /// (N, 3) differential coordinates ``δ = C x₀``.
    #[getter]
    fn differential_coordinates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        points(py, self.inner.differential_coordinates())
    }

    /// Bind facts: ``method`` ("cholesky"/"qr"), ``unknowns``, ``matrix_nnz``, ``factor_nnz``,
    /// ``check_error``, ``anchor_groups``, ``seconds`` (operator, matrix, factor,
    /// check+guidance) and the main options.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_core_defaults() {
        assert_eq!(DeformOptions::default().core().unwrap(), Options::default());
    }

    #[test]
    fn unknown_anchor_mode_is_a_parameter_error() {
        let o = DeformOptions { anchors: "glue".into(), ..Default::default() };
        assert!(matches!(o.core(), Err(tqlbo::Error::InvalidParameter(m)) if m.contains("unknown anchors")));
    }
}
