# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian deformation: bind once, pose many times (thesis ch. 5).

>>> b = tqlbo.DeformBinding(positions, corner_verts, face_offsets, anchor_weights)
>>> posed = b.solve(new_anchor_positions)          # (N, 3), milliseconds per call

The binding records the differential coordinates ``δ = L x₀`` of the rest mesh and factors the
least-squares system ``[w_l L; W_c] X = [R(δ); W_c C]`` (thesis eq. 5-2) once. Each
:meth:`DeformBinding.solve` re-uses the factor: a pose costs triangular solves, never a
factorisation. Between iterations every ``δᵢ`` is rotated by the rotation of its vertex's
one-ring, estimated from the previous solution, so surface details turn with the surface.

The default energy is as-rigid-as-possible (``energy="arap"``: spokes and rims, libigl's
``arap_solve`` with plain iterations; its global step re-uses the factored Laplacian); the
above is ``energy="laplacian"``. ``solve(..., initial=None)`` is a cold start from rest.
"""

from __future__ import annotations

import numpy as np

from . import _native
from ._arrays import as_positions, mesh_arrays

__all__ = ["DeformBinding"]

#: Accepted values of the options (first = default).
ANCHOR_MODES = ("hard", "soft")
ROTATIONS = ("best_fit", "tangent_edge", "none")
WEIGHTINGS = ("stiffness", "area")
SOLVERS = ("auto", "cholesky", "qr")
ENERGIES = ("arap", "laplacian")


class DeformBinding:
    """A mesh bound for Laplacian deformation.

    Parameters
    ----------
    positions, corner_verts, face_offsets
        The rest mesh in Blender's layout (see :mod:`tqlbo`).
    anchor_weights : (N,) float
        One weight per vertex, e.g. a vertex group; a vertex with weight ``> 0`` is an anchor.
        With soft anchors the weight scales the anchor's row.
    laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
        The operator ``L`` (its stiffness matrix, no mass; see :func:`tqlbo.laplacian`).
    anchors : {"hard", "soft"}
        ``"hard"`` — anchors are exactly at their targets (they are eliminated from the
        system). ``"soft"`` — least-squares rows of weight ``strength × weight`` (as the thesis
        and Blender's modifier; Blender uses weight 1).
    strength : float
        Soft anchor strength (ignored for hard anchors).
    laplacian_weight : float
        ``w_l``, the Laplacian rows' weight against soft anchors.
    rotation : {"best_fit", "tangent_edge", "none"}
        How each ``δᵢ`` is rotated between iterations: ``"best_fit"`` — the rotation that best
        maps the rest one-ring onto the current one (as-rigid-as-possible local step);
        ``"tangent_edge"`` — Blender's frame from the normal and the "most tangent" edge;
        ``"none"`` — ``δ`` stays fixed in world space.
    weighting : {"stiffness", "area"}
        Row weights of the Laplacian rows: ``"stiffness"`` (Blender's) or ``"area"`` (the
        area-consistent energy, for meshes of very uneven density).
    solver : {"auto", "cholesky", "qr"}
        ``"auto"`` — Cholesky of the normal equations, checked at bind; sparse QR when that
        check shows lost precision.
    accelerate : bool
        Anderson acceleration of the rotation iterations.
    guidance : bool
        Start the rotations from each anchor group's rigid fit, blended over the mesh: rigid
        motions of the anchors come out exact without iterations.
    energy : {"arap", "laplacian"}
        ``"arap"`` (default) — as-rigid-as-possible, the spokes-and-rims energy (Chao et al.
        2010) with cotangent weights, extended to quads and n-gons by averaging fan
        triangulations (TQLBO); it has its own weights, so ``laplacian``, ``rotation`` and
        ``weighting`` do not apply. Its iterations are local/global steps as libigl's
        ``arap_solve``. ``"laplacian"`` — rotated differential coordinates (thesis eq. 5-2).
        The default was chosen by the quality table in docs/deform.md.

    Raises
    ------
    MeshError
        Unusable mesh (bad indices, non-finite coordinates, wrong shapes).
    ValueError
        No anchors, every vertex an anchor, a connected part without an anchor (the message
        gives the counts and a vertex of that part), bad options.
    SolverError
        The system could not be factored.
    """

    __slots__ = ("_native",)

    def __init__(self, positions, corner_verts, face_offsets, anchor_weights, *, laplacian="tqlbo", anchors="hard",
                 strength=1.0, laplacian_weight=1.0, rotation="best_fit", weighting="stiffness", solver="auto",
                 accelerate=True, guidance=True, energy="arap"):
        p, cv, fo = mesh_arrays(positions, corner_verts, face_offsets)
        w = np.ascontiguousarray(anchor_weights, dtype=np.float64)
        if w.ndim != 1:
            raise ValueError(f"anchor_weights must be 1-D (one weight per vertex), got shape {w.shape}")
        self._native = _native.DeformBinding(
            p, cv, fo, w, laplacian=str(laplacian), anchors=str(anchors), strength=float(strength),
            laplacian_weight=float(laplacian_weight), rotation=str(rotation), weighting=str(weighting),
            solver=str(solver), accelerate=bool(accelerate), guidance=bool(guidance), energy=str(energy))

    def solve(self, anchor_positions, iterations=2, initial=None, *, guess=None):
        """Positions of the whole mesh for new anchor positions.

        Parameters
        ----------
        anchor_positions : (A, 3) or (N, 3) float
            The anchors' targets in the order of :attr:`anchors`, or a full ``(N, 3)`` position
            array from which the anchors' rows are taken (what Blender hands out).
        iterations : int
            Laplacian energy: rotation updates after the first solve (each costs one more
            solve); 0 is exact for rigid motions of the anchor groups; 1–3 settle bends. ARAP
            energy: local/global steps in all (libigl's ``max_iter``; 0 counts as 1).
        initial : (N, 3) float, optional
            ``None`` (default): a cold start from the rest pose — the result depends only on the
            targets and the bind (bit-identical on every call). A previous pose: a warm start,
            the first solve already uses its rotations, so an interactive session converges by
            re-solving once per update.
        guess : (N, 3) float, optional
            Former name of ``initial`` (keyword only).

        Returns
        -------
        (N, 3) float64
            Hard anchors are exactly at their targets; loose vertices stay at rest.
        """
        a = as_positions(anchor_positions, "anchor_positions")
        n, na = self._native.n_vertices, len(self._native.anchors)
        if a.shape[0] == n and n != na:
            a = np.ascontiguousarray(np.asarray(a, dtype=np.float64)[self._native.anchors])
        if guess is not None:
            if initial is not None:
                raise ValueError("give initial= or its former name guess=, not both")
            initial = guess
        if initial is not None:
            initial = as_positions(initial, "initial")
        if int(iterations) < 0:
            raise ValueError(f"iterations must be >= 0, got {iterations}")
        return self._native.solve(a, int(iterations), initial)

    def rotations(self, positions):
        """(N, 3, 3) per-vertex rotations from the rest mesh to ``positions`` (the estimator's)."""
        return self._native.rotations(as_positions(positions))

    def check_topology(self, n_vertices, corner_verts, face_offsets):
        """Raise :class:`MeshError` if this connectivity is not the bound one (vertex, face and
        corner counts and a hash of the faces; the message says what changed)."""
        _, cv, fo = mesh_arrays(np.zeros((0, 3)), corner_verts, face_offsets)
        self._native.check_topology(int(n_vertices), cv, fo)

    @property
    def anchors(self):
        """(A,) int32 anchor vertex indices, ascending."""
        return self._native.anchors

    @property
    def n_vertices(self):
        return self._native.n_vertices

    @property
    def n_faces(self):
        return self._native.n_faces

    @property
    def n_corners(self):
        return self._native.n_corners

    @property
    def connectivity_hash(self):
        """64-bit hash of the bound faces (``Mesh::connectivity_hash``)."""
        return self._native.connectivity_hash

    @property
    def rest_positions(self):
        return self._native.rest_positions

    @property
    def differential_coordinates(self):
        """(N, 3) ``δ = C x₀``."""
        return self._native.differential_coordinates

    @property
    def info(self):
        """Bind facts: ``method`` ("cholesky"/"qr"), ``unknowns``, ``matrix_nnz``, ``factor_nnz``,
        ``check_error``, ``anchor_groups``, ``seconds`` and the main options."""
        return self._native.info

    def __repr__(self):
        return repr(self._native)
