# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian smoothing and Enhance/Inflate (thesis ch. 3–4).

One iteration solves ``(I − |λ| W L) V' = V`` and moves each vertex by
``sign(λ) (V' − V)``: positive ``lambda_factor`` smooths, negative inflates / enhances.
Parameter names follow Blender's Laplacian Smooth modifier where they overlap.
"""

from __future__ import annotations

import numpy as np

from . import _native
from ._arrays import as_positions, mesh_arrays

__all__ = ["Smoother", "smooth"]


def _weights(weights, n, invert):
    if weights is None:
        return None if not invert else np.zeros(n)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},), got {w.shape}")
    return 1.0 - w if invert else w


def _vref(ref):
    if ref is None:
        return None
    c, v = ref
    return (tuple(float(x) for x in c), float(v))


_DOC_PARAMS = """
    Parameters
    ----------
    lambda_factor : float
        Signed diffusion factor λ (|λ| ≤ 1e5): > 0 smooths, < 0 inflates / enhances
        (the thesis's families of shapes use 0 … −240).
    lambda_border : float
        Signed factor for boundary vertices (edges used by one face, or by three or more),
        smoothed as a 1-D curve with inverse edge-length weights (eq. 4-3). 0 keeps them fixed.
    iterations : int
        Implicit steps. Each rebuilds the operator from the current positions unless
        ``update_curvature=False`` (Blender's built-in behaviour: factor once, re-solve).
    use_volume_preserve : bool
        After each step, rescale the moved vertices about the original centroid so the enclosed
        (cone) volume is the initial one — exactly, even with pinned vertices or masked axes.
        On open meshes this preserves the cone volume from the centroid, not a physical volume.
    use_normalized : bool
        Normalized operator ``D⁻¹C`` (thesis eq. 3-7; scale-independent λ, the default) or the
        area-weighted Laplace–Beltrami operator ``M⁻¹C`` (λ then has units of area: one step on
        the unit sphere gives radius 1 / (1 + 2λ)).
    use_x, use_y, use_z : bool
        Which coordinates are written; masked coordinates are returned bit-identical.
    weights : (N,) array or None
        Per-vertex factor in [0, 1] (a vertex group); 0 pins a vertex exactly.
    invert_weights : bool
        Use ``1 − weights`` (Blender's *invert vertex group*).
    update_curvature : bool
        See ``iterations``.
    solver : {"auto", "cholesky", "cg"}
        Sparse Cholesky (symbolic analysis kept) or Jacobi-preconditioned CG; "auto" picks by
        estimated cost.
    mass : {"voronoi", "ring", "barycentric"}
        Mass of the area-weighted operator (ignored when normalized).
    volume_reference : (centroid, volume) or None
        Preserve this signed cone volume about this centroid instead of the input's (pass
        ``report["centroid"], report["volume_before"]`` of the first call when running
        iterations one call at a time).
    progress : callable or None
        ``progress(iteration, iterations)`` is called before each iteration; returning
        ``False`` cancels with :class:`tqlbo.Cancelled` (an exception it raises propagates).
    return_report : bool
        Also return a dict: iterations, solver, cg_iterations, free_vertices,
        boundary_vertices, centroid, volume_before, volume_after.

    Returns
    -------
    positions : (N, 3) float64 — or ``(positions, report)`` with ``return_report=True``.
    The input arrays are never modified.
"""


def smooth(
    positions,
    corner_verts,
    face_offsets,
    lambda_factor=0.01,
    lambda_border=0.01,
    iterations=1,
    use_volume_preserve=True,
    use_normalized=True,
    use_x=True,
    use_y=True,
    use_z=True,
    weights=None,
    invert_weights=False,
    laplacian="tqlbo",
    update_curvature=True,
    solver="auto",
    mass="voronoi",
    volume_reference=None,
    progress=None,
    return_report=False,
):
    p, cv, fo = mesh_arrays(positions, corner_verts, face_offsets)
    out, report = _native.smooth(
        p, cv, fo, _weights(weights, len(p), invert_weights),
        float(lambda_factor), float(lambda_border), int(iterations),
        bool(use_volume_preserve), bool(use_normalized), bool(use_x), bool(use_y), bool(use_z),
        str(laplacian), bool(update_curvature), str(solver), str(mass), _vref(volume_reference), progress,
    )
    return (out, report) if return_report else out


smooth.__doc__ = (
    """Smooth (λ > 0) or inflate / enhance (λ < 0) a polygon mesh.

    ``laplacian`` selects the operator: "tqlbo" (default), "cotan", "uniform" or "polygon".
    """
    + _DOC_PARAMS
)


class Smoother:
    """Smoothing state for one topology, for repeated calls (families of shapes, the same
    selection smoothed with several λ): the operator's sparsity pattern and the Cholesky
    symbolic analysis are kept between calls.

    ``Smoother(positions, corner_verts, face_offsets, laplacian="tqlbo")`` — ``positions``
    only fixes the vertex count; :meth:`smooth` takes the positions to work on.
    """

    def __init__(self, positions, corner_verts, face_offsets, laplacian="tqlbo"):
        p, cv, fo = mesh_arrays(positions, corner_verts, face_offsets)
        self._inner = _native.Smoother(p, cv, fo, str(laplacian))
        self.laplacian = str(laplacian)

    @property
    def n_vertices(self):
        return self._inner.n_vertices

    def smooth(
        self,
        positions,
        lambda_factor=0.01,
        lambda_border=0.01,
        iterations=1,
        use_volume_preserve=True,
        use_normalized=True,
        use_x=True,
        use_y=True,
        use_z=True,
        weights=None,
        invert_weights=False,
        update_curvature=True,
        solver="auto",
        mass="voronoi",
        volume_reference=None,
        progress=None,
        return_report=False,
    ):
        p = as_positions(positions)
        out, report = self._inner.smooth(
            p, _weights(weights, len(p), invert_weights),
            float(lambda_factor), float(lambda_border), int(iterations),
            bool(use_volume_preserve), bool(use_normalized), bool(use_x), bool(use_y), bool(use_z),
            bool(update_curvature), str(solver), str(mass), _vref(volume_reference), progress,
        )
        return (out, report) if return_report else out

    smooth.__doc__ = "Smooth or inflate ``positions`` (see :func:`tqlbo.smooth`)." + _DOC_PARAMS
