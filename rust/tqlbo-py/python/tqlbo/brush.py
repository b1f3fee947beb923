# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance sculpt brush (thesis §3.5): ``EnhanceBrush``.

One dab builds the normalized Laplacian (thesis eq. 3-7) of the vertices inside the brush
sphere — the neighbours just outside are a fixed boundary — and takes one implicit step of
eq. 3-8 on them: ``(I − |λ| W L) V' = V``, ``V_new = V + sign(λ)(V' − V)``, ``W`` the falloff.
Negative strength enhances (inflates along the reverse curvature direction, keeping detail),
positive strength smooths. Only vertices inside the sphere move; the rim stays fixed.
"""

from __future__ import annotations

import numpy as np

from . import _native
from ._arrays import as_positions, mesh_arrays

__all__ = ["BRUSH_SOLVERS", "FALLOFFS", "EnhanceBrush"]

#: Falloff curves accepted by :meth:`EnhanceBrush.dab` (``t`` = distance / radius).
FALLOFFS = ("smooth", "sphere", "root", "sharp", "linear", "constant")
#: Solvers accepted by :meth:`EnhanceBrush.dab`.
BRUSH_SOLVERS = ("auto", "cholesky", "pcg")


class EnhanceBrush:
    """The Enhance brush for one mesh topology.

    Parameters
    ----------
    positions : (N, 3) float array
        Vertex coordinates (used to validate the mesh; each dab takes its own positions).
    corner_verts, face_offsets : int32 arrays
        The mesh in Blender's layout (see :mod:`tqlbo`). Triangles, quads, n-gons, boundaries,
        non-manifold edges and loose vertices are all accepted.
    laplacian : {"tqlbo", "cotan", "uniform"}
        The operator whose normalized form is used (thesis: ``"tqlbo"``).

    The adjacency (vertex → faces) and the operator's neighbour pattern are built once here
    (linear in the mesh size); each :meth:`dab` then costs a scan of the positions at memory
    speed plus work proportional to the vertices inside the sphere. Make a new brush when the
    topology changes (:attr:`connectivity_hash` tells two topologies apart).
    """

    def __init__(self, positions, corner_verts, face_offsets, laplacian="tqlbo"):
        p, cv, fo = mesh_arrays(positions, corner_verts, face_offsets)
        self._native = _native.EnhanceBrush(p, cv, fo, str(laplacian))

    @property
    def n_vertices(self) -> int:
        """Number of vertices of the cached topology."""
        return self._native.n_vertices

    @property
    def connectivity_hash(self) -> int:
        """Fingerprint of the cached connectivity (counts, offsets and corners)."""
        return self._native.connectivity_hash

    @property
    def laplacian(self) -> str:
        return self._native.laplacian

    @property
    def stats(self) -> dict:
        """The last dab: ``free`` vertices, ``faces``, ``nnz``, ``solver``, ``iterations``,
        ``reused_symbolic`` and the core's time in seconds (``t_find``, ``t_assemble``, ``t_solve``)."""
        return self._native.stats

    def dab(self, positions, center, radius, strength, falloff="smooth", solver="auto"):
        """Apply one dab; returns ``(indices, new_positions)`` of the vertices that move.

        Parameters
        ----------
        positions : (N, 3) float array
            Current coordinates (float32 is widened once; float64 is used in place).
        center : (3,) or (m, 3) float array
            The sphere centre — or several (mirrored copies for a symmetric dab), solved as one
            system over the union of the spheres so overlapping mirror copies stay symmetric.
        radius : float
            Sphere radius in the units of ``positions`` (> 0).
        strength : float
            λ of thesis eq. 3-8: negative enhances / inflates, positive smooths, 0 does nothing.
            Brush-sized regions: |λ| ≈ 2–10 subtle, 10–50 strong, 100+ saturates (the region
            is reflected across the smooth membrane spanning the rim). ``|λ| ≤ 1e6``.
        falloff : {"smooth", "sphere", "root", "sharp", "linear", "constant"}
            Per-vertex weight ``W = f(distance / radius)`` inside the implicit system: 1 at the
            centre, 0 at the rim; the displacement is proportional to it.
        solver : {"auto", "cholesky", "pcg"}

        Returns
        -------
        indices : (k,) int32, increasing — the vertices inside the sphere(s).
        new_positions : (k, 3) float64 — their new coordinates. Every other vertex is unchanged.
        A dab that hits nothing returns empty arrays.
        """
        p = as_positions(positions)
        return self._native.dab(p, _centres(center), float(radius), float(strength), str(falloff), str(solver))

    def begin_stroke(self, positions):
        """Start a stroke: later :meth:`stroke_dab` calls dab on these positions (copied).

        A Drag Dot drag dabs again and again on the positions it started from; the stroke keeps
        them with a grid, so finding the vertices in the sphere costs time proportional to the
        sphere instead of a scan of every vertex. Results equal :meth:`dab`'s bit for bit.
        """
        self._native.begin_stroke(as_positions(positions))

    def stroke_dab(self, center, radius, strength, falloff="smooth", solver="auto"):
        """:meth:`dab` on the positions given to :meth:`begin_stroke`; ``(indices, new_positions)``."""
        return self._native.stroke_dab(_centres(center), float(radius), float(strength), str(falloff), str(solver))

    def end_stroke(self):
        """Free the stroke's copy of the positions and its grid."""
        self._native.end_stroke()

    @property
    def in_stroke(self) -> bool:
        return self._native.in_stroke

    def apply(self, positions, center, radius, strength, falloff="smooth", solver="auto"):
        """Like :meth:`dab`, but returns a new ``(N, 3)`` float64 array with the dab applied."""
        idx, newp = self.dab(positions, center, radius, strength, falloff, solver)
        out = np.array(positions, dtype=np.float64, copy=True)
        out[idx] = newp
        return out


def _centres(center):
    c = np.asarray(center, dtype=np.float64)
    if c.ndim == 1:
        c = c.reshape(1, -1)
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"center must have shape (3,) or (m, 3), got {np.shape(center)}")
    return np.ascontiguousarray(c)
