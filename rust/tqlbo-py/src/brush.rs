// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::brush`: `tqlbo.EnhanceBrush`.
//!
//! The arrays are checked, the GIL is released and the core's result is handed back as numpy
//! arrays. The brush's state (the symbolic analysis kept between dabs, a stroke) lives in a
//! [`Shared`], so one brush used from several threads serialises its dabs.

use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use tqlbo::algorithms::brush::{BrushSolver, Dab, DabParams, DabStats, EnhanceBrush as CoreBrush, Falloff};

use crate::arrays::{centers, flags, on_mesh, points, Positions};
use crate::error::{run, to_py};
use crate::params::{number, options, parse};
use crate::shared::Shared;
use crate::smooth::KindOption;

options! {
    /// Keyword options of `EnhanceBrush.dab()`, `.stroke_dab()` and `.apply()`.
    pub struct DabOptions {
        strength: f64 = -10.0,
        falloff: String = "smooth".into(),
        solver: String = "auto".into(),
    }
}

impl DabOptions {
    fn params(&self, radius: f64) -> PyResult<DabParams> {
        Ok(DabParams {
            radius,
            strength: self.strength,
            falloff: Falloff::parse(&self.falloff).map_err(to_py)?,
            solver: BrushSolver::parse(&self.solver).map_err(to_py)?,
        })
    }
}

struct State {
    brush: CoreBrush,
    stats: DabStats,
}

/// The Enhance sculpt brush (thesis §3.5) for one mesh topology.
///
/// ``EnhanceBrush(positions, corner_verts, face_offsets, *, laplacian="tqlbo")``
///
/// One dab builds the normalized Laplacian (thesis eq. 3-7) of the vertices inside the brush
/// sphere — the neighbours just outside are a fixed boundary — and takes one implicit step of
/// eq. 3-8 on them: ``(I − |λ| W L) V' = V``, ``V_new = V + sign(λ)(V' − V)``, ``W`` the
/// falloff. Negative strength enhances (inflates along the reverse curvature direction,
/// keeping detail), positive strength smooths. Only vertices inside the sphere move.
///
/// Parameters
/// ----------
/// positions : (N, 3) float array
///     Vertex coordinates (used to validate the mesh; each dab takes its own positions).
/// corner_verts, face_offsets : int32 arrays
///     The mesh in Blender's layout (see :mod:`tqlbo`). Triangles, quads, n-gons, boundaries,
///     non-manifold edges and loose vertices are all accepted.
/// laplacian : {"tqlbo", "cotan", "uniform"}
///     The operator whose normalized form is used (thesis: ``"tqlbo"``).
///
/// The adjacency (vertex → faces) and the operator's neighbour pattern are built once here
/// (linear in the mesh size); each :meth:`dab` then costs a scan of the positions at memory
/// speed plus work proportional to the vertices inside the sphere. Make a new brush when the
/// topology changes (:attr:`connectivity_hash` tells two topologies apart). Safe to share
/// between threads: dabs on one brush run one at a time.
#[pyclass(module = "tqlbo._native", name = "EnhanceBrush", frozen)]
pub struct EnhanceBrush {
    state: Shared<State>,
    n_vertices: usize,
    hash: u64,
    laplacian: &'static str,
}

#[pymethods]
impl EnhanceBrush {
    #[new]
    #[pyo3(signature = (positions, corner_verts, face_offsets, **options))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        corner_verts: &Bound<'_, PyAny>,
        face_offsets: &Bound<'_, PyAny>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let kind = parse::<KindOption>("EnhanceBrush", options)?.kind()?;
        let (brush, hash) = on_mesh(py, [positions, corner_verts, face_offsets], true, |mesh, _| {
            Ok((CoreBrush::new(&mesh, kind)?, mesh.connectivity_hash()))
        })?;
        let (n_vertices, laplacian) = (brush.n_vertices(), brush.kind().name());
        Ok(EnhanceBrush { state: Shared::new("EnhanceBrush", State { brush, stats: DabStats::default() }), n_vertices, hash, laplacian })
    }

    /// Number of vertices of the cached topology.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// Fingerprint of the cached connectivity (counts, offsets and corners).
    #[getter]
    fn connectivity_hash(&self) -> u64 {
        self.hash
    }

    /// The operator kind's name.
    #[getter]
    fn laplacian(&self) -> &'static str {
        self.laplacian
    }

    /// The last dab: ``free`` vertices, ``faces``, ``nnz``, ``solver``, ``iterations``,
    /// ``reused_symbolic`` and the core's time in seconds (``t_find``, ``t_assemble``,
    /// ``t_solve``).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.state.with(py, |st| Ok(st.stats))?;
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

    /// Apply one dab; returns ``(indices, new_positions)`` of the vertices that move.
    ///
    /// Parameters
    /// ----------
    /// positions : (N, 3) float array
    ///     Current coordinates (float32 is widened once; float64 is used in place).
    /// center : (3,) or (m, 3) float array
    ///     The sphere centre — or several (mirrored copies for a symmetric dab), solved as one
    ///     system over the union of the spheres so overlapping mirror copies stay symmetric.
    /// radius : float
    ///     Sphere radius in the units of ``positions`` (> 0).
    /// strength : float
    ///     λ of thesis eq. 3-8 (default −10): negative enhances / inflates, positive smooths,
    ///     0 does nothing. Brush-sized regions: |λ| ≈ 2–10 subtle, 10–50 strong, 100+
    ///     saturates (the region is reflected across the smooth membrane spanning the rim).
    ///     ``|λ| ≤ 1e6``.
    /// falloff : {"smooth", "sphere", "root", "sharp", "linear", "constant"}
    ///     Per-vertex weight ``W = f(distance / radius)`` inside the implicit system: 1 at the
    ///     centre, 0 at the rim; the displacement is proportional to it.
    /// solver : {"auto", "cholesky", "pcg"}
    /// fixed : (N,) bool array or None
    ///     Vertices that must not move (hidden, fully masked): not unknowns of the dab but a
    ///     fixed boundary like the vertices outside the sphere, so they keep their coordinates
    ///     bit for bit and are not returned, and their neighbours move as beside the rim.
    ///
    /// Returns
    /// -------
    /// indices : (k,) int32, increasing — the vertices inside the sphere(s).
    /// new_positions : (k, 3) float64 — their new coordinates. Every other vertex is unchanged.
    /// A dab that hits nothing returns empty arrays.
    #[pyo3(signature = (positions, center, radius, *, fixed=None, **options))]
    fn dab<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        center: &Bound<'py, PyAny>,
        radius: &Bound<'py, PyAny>,
        fixed: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (p, dab) = self.plain_dab(py, "EnhanceBrush.dab", positions, center, radius, fixed, options)?;
        drop(p);
        dab_tuple(py, dab)
    }

    /// Like :meth:`dab`, but returns a new ``(N, 3)`` float64 array with the dab applied.
    #[pyo3(signature = (positions, center, radius, *, fixed=None, **options))]
    fn apply<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        center: &Bound<'py, PyAny>,
        radius: &Bound<'py, PyAny>,
        fixed: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (p, dab) = self.plain_dab(py, "EnhanceBrush.apply", positions, center, radius, fixed, options)?;
        let mut out = tqlbo::util::try_to_vec(p.as_rows(), "a copy of the positions").map_err(crate::error::to_py)?;
        for (&i, q) in dab.indices.iter().zip(&dab.positions) {
            out[i as usize] = *q;
        }
        points(py, &out)
    }

    /// Start a stroke: later :meth:`stroke_dab` calls dab on these positions (copied).
    ///
    /// A Drag Dot drag dabs again and again on the positions it started from; the stroke keeps
    /// them with a grid, so finding the vertices in the sphere costs time proportional to the
    /// sphere instead of a scan of every vertex. Results equal :meth:`dab`'s bit for bit.
    fn begin_stroke(&self, py: Python<'_>, positions: &Bound<'_, PyAny>) -> PyResult<()> {
        let pos = Positions::extract(positions, "positions")?;
        let p = pos.as_rows();
        self.state.with(py, |st| run(py, || st.brush.begin_stroke(p)))
    }

    /// :meth:`dab` on the positions given to :meth:`begin_stroke`; ``(indices, new_positions)``.
    #[pyo3(signature = (center, radius, *, fixed=None, **options))]
    fn stroke_dab<'py>(
        &self,
        py: Python<'py>,
        center: &Bound<'py, PyAny>,
        radius: &Bound<'py, PyAny>,
        fixed: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let o: DabOptions = parse("EnhanceBrush.stroke_dab", options)?;
        let c = centers(center)?;
        let params = o.params(number(radius, "radius")?)?;
        let fixed = self.fixed(fixed)?;
        let f = fixed.as_ref().map_or(Ok(&[][..]), |a| a.as_slice())?;
        let dab = self.state.with(py, |st| {
            let dab = run(py, || st.brush.stroke_dab_with_fixed(&c, &params, f))?;
            st.stats = dab.stats;
            Ok(dab)
        })?;
        dab_tuple(py, dab)
    }

    /// Free the stroke's copy of the positions and its grid.
    fn end_stroke(&self, py: Python<'_>) -> PyResult<()> {
        self.state.with(py, |st| {
            st.brush.end_stroke();
            Ok(())
        })
    }

    /// Whether a stroke is active.
    #[getter]
    fn in_stroke(&self, py: Python<'_>) -> PyResult<bool> {
        self.state.with(py, |st| Ok(st.brush.in_stroke()))
    }

    fn __repr__(&self) -> String {
        format!("EnhanceBrush({} vertices, laplacian={:?})", self.n_vertices, self.laplacian)
    }
}

impl EnhanceBrush {
    /// One dab on given positions (for `dab` and `apply`): the borrowed positions and the dab.
    fn plain_dab<'py>(
        &self,
        py: Python<'py>,
        function: &str,
        positions: &Bound<'py, PyAny>,
        center: &Bound<'py, PyAny>,
        radius: &Bound<'py, PyAny>,
        fixed: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<(Positions<'py>, Dab)> {
        let o: DabOptions = parse(function, options)?;
        let pos = Positions::extract(positions, "positions")?;
        let c = centers(center)?;
        let params = o.params(number(radius, "radius")?)?;
        let fixed = self.fixed(fixed)?;
        let f = fixed.as_ref().map_or(Ok(&[][..]), |a| a.as_slice())?;
        let p = pos.as_rows();
        let dab = self.state.with(py, |st| {
            let dab = run(py, || st.brush.dab_with_fixed(p, &c, &params, f))?;
            st.stats = dab.stats;
            Ok(dab)
        })?;
        Ok((pos, dab))
    }
}

impl EnhanceBrush {
    /// The `fixed=` keyword: None, or one bool per vertex (borrowed).
    fn fixed<'py>(&self, fixed: Option<&Bound<'py, PyAny>>) -> PyResult<Option<numpy::PyReadonlyArray1<'py, bool>>> {
        fixed.filter(|f| !f.is_none()).map(|f| flags(f, "fixed", self.n_vertices)).transpose()
    }
}

fn dab_tuple(py: Python<'_>, dab: Dab) -> PyResult<Bound<'_, PyTuple>> {
    let k = dab.indices.len();
    let idx: Vec<i32> = dab.indices.iter().map(|&i| i as i32).collect();
    let flat: Vec<f64> = bytemuck::cast_slice(&dab.positions).to_vec();
    let out = flat.into_pyarray(py).reshape([k, 3])?;
    PyTuple::new(py, [idx.into_pyarray(py).into_any(), out.into_any()])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<EnhanceBrush>()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_core_defaults() {
        let core = DabParams::default();
        assert_eq!(DabOptions::default().params(core.radius).unwrap(), core);
    }
}
