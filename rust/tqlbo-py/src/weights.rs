// SPDX-License-Identifier: GPL-3.0-or-later
//! Binding of `tqlbo::algorithms::weights`: `skin_weights(...)`, automatic skinning weights.

use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use tqlbo::algorithms::weights as wt;

use crate::arrays::{param_points, MeshArgs};
use crate::error::{to_py, InternalError};
use crate::params::{callback, options, parse, Reporter};

options! {
    /// Keyword options of `skin_weights()` (documented there).
    pub struct WeightsOptions {
        max_influences: usize = 4,
        laplacian: String = "tqlbo".into(),
        heat: f64 = 6.0,
        prune: f64 = 1e-3,
        visibility: bool = true,
        segment_test: bool = false,
        smooth_cut: bool = true,
        near_cut: f64 = 0.1,
        smooth_passes: usize = 1,
    }
}

impl WeightsOptions {
    fn core(&self) -> PyResult<wt::Options> {
        let o = wt::Options {
            kind: tqlbo::Kind::parse(&self.laplacian).map_err(to_py)?,
            max_influences: self.max_influences,
            heat: self.heat,
            prune: self.prune,
            visibility: self.visibility,
            segment_test: self.segment_test,
            smooth_cut: self.smooth_cut,
            near_cut: self.near_cut,
            smooth_passes: self.smooth_passes,
        };
        o.validate().map_err(to_py)?;
        Ok(o)
    }
}

/// Automatic skinning weights: one weight per vertex and bone, for linear blend skinning.
///
/// Heat diffusion (Baran & Popović 2007, Blender's *Automatic Weights*) on the chosen operator
/// of the polygons as they are, with one factorisation for every bone (docs/skeleton.md,
/// *Weights*): ``(−C + M H) w_b = M H p_b`` with ``h_i = heat / d_i²``, ``d_i`` the distance
/// from vertex ``i`` to the nearest bone that sees it (whose closest point lies behind the
/// surface; the nearest bone when none does), then per vertex: clamped at 0, the
/// ``max_influences`` largest kept (less the first one left out: ``smooth_cut``), what was cut
/// handed to the kept bones near the bones it came from (``near_cut``), renormalised; then
/// ``smooth_passes`` times the same system on the cut weights, ``(−C + M H) w' = M H w``, and
/// the cut again.
///
/// Every vertex gets weights — islands no bone sees, loose vertices, zero-area faces,
/// non-manifold edges, bones outside the mesh — and the weights do not depend on the model's
/// scale. The only errors: no vertices, no bones, non-finite input.
///
/// Parameters
/// ----------
/// positions, corner_verts, face_offsets
///     The mesh (see :func:`tqlbo.laplacian`).
/// bone_heads, bone_tails : (B, 3) float64
///     The bones as segments, in the same space as ``positions``.
/// max_influences : int
///     Bones per vertex at most (1 … 64, default 4).
/// laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
///     Operator (stiffness and ring mass).
/// heat : float
///     The constant of ``h_i = heat / d_i²`` (> 0, default 6; Baran & Popović and Blender use
///     1); larger follows the nearest bone more closely (docs/skeleton.md has the measurements).
/// prune : float
///     Relative threshold (0 … 0.5, default 1e-3) below which a vertex's weights are dropped.
/// visibility : bool
///     Use the visibility test (default True).
/// segment_test : bool
///     With ``visibility``: among the bones the local test lets through, prefer the nearest
///     whose segment from the vertex crosses no other face (Blender's ray test; a face grid).
///     Default False: it mends a torso that takes the flipper beside it (the penguin after four
///     subdivision levels) but widened the camel's tail onto its rump (docs/skeleton.md).
/// smooth_cut : bool
///     Subtract the largest weight left out (or ``prune`` × the largest) from the weights kept
///     instead of dropping the rest: continuous where two bones swap ranks (default True).
/// near_cut : float
///     With ``smooth_cut``: what the cut takes from bone ``j`` goes to the kept bones ``i`` in
///     proportion to ``e_i / (D_ji/ℓ + near_cut)²`` (``D`` the distance between the bones, ``ℓ``
///     the median bone length, ``e_i`` the kept weight): mostly to the bones touching ``j``.
///     0 gives it to every kept bone alike (0 … 10, default 0.1).
/// smooth_passes : int
///     Passes of the same system on the cut weights, each followed by the cut (0 … 8, default
///     1): smooths the cut's kinks over the heat's own length, the factorisation reused.
/// progress : callable or None
///     ``progress(info)`` after the factorisation and every solve (the contract in
///     :mod:`tqlbo`): ``done``/``total`` count solves, three bones each, over every pass; tool
///     keys ``stage`` ("factor", "solve", "normalise") and ``bones`` (bones solved so far in
///     this pass).
///
/// Returns
/// -------
/// (N, B) float32
///     ``w[i, b]`` the weight of bone ``b`` at vertex ``i``: ≥ 0, each row summing to 1 within
///     1e-6, at most ``max_influences`` non-zeros per row.
#[pyfunction]
#[pyo3(signature = (positions, corner_verts, face_offsets, bone_heads, bone_tails, *, progress=None, **options))]
pub fn skin_weights<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    corner_verts: &Bound<'py, PyAny>,
    face_offsets: &Bound<'py, PyAny>,
    bone_heads: &Bound<'py, PyAny>,
    bone_tails: &Bound<'py, PyAny>,
    progress: Option<&Bound<'py, PyAny>>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let progress = callback(progress)?;
    let o = parse::<WeightsOptions>("skin_weights", options)?.core()?;
    let args = MeshArgs::extract(positions, corner_verts, face_offsets)?;
    let heads = param_points(bone_heads, "bone_heads", false)?;
    let tails = param_points(bone_tails, "bone_tails", false)?;
    let mut reporter = Reporter::new(py, "skin_weights", progress);
    let result = args.with_mesh(py, false, |mesh, p| {
        wt::skin_weights(&mesh, p, &heads, &tails, &o, &mut |pr| {
            reporter.report(pr.done, pr.total, pr.fraction, |d| {
                d.set_item("stage", pr.stage.name())?;
                d.set_item("bones", pr.bones)
            })
        })
    });
    let w = reporter.finish(result)?;
    numpy::ndarray::Array2::from_shape_vec((w.n, w.bones), w.values)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| InternalError::new_err(e.to_string()))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(skin_weights, m)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_core_defaults() {
        assert_eq!(WeightsOptions::default().core().unwrap(), wt::Options::default());
    }
}
