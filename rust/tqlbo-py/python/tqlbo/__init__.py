# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo — Laplacian mesh processing for triangle, quad and polygon meshes.

Meshes are passed in Blender's own layout, as flat numpy arrays:

* ``positions``    — ``(N, 3)`` float64 or float32 vertex coordinates;
* ``corner_verts`` — ``(C,)`` int32, the vertex of every face corner, face after face;
* ``face_offsets`` — ``(F + 1,)`` int32, where each face starts in ``corner_verts``
  (0 first, ``C`` last).

Blender's ``foreach_get`` buffers can be passed as they are (``Mesh.vertices`` ``"co"``,
``Mesh.loops`` ``"vertex_index"``, ``Mesh.polygons`` ``"loop_start"`` plus the corner count).
Other integer dtypes are converted once; nothing else is copied.

Errors: :class:`MeshError` (a ``ValueError``) for unusable meshes, with a message naming the
face or vertex; ``ValueError`` for bad parameters; :class:`SolverError` (a ``RuntimeError``)
when a linear solve fails; :class:`InternalError` for bugs (caught Rust panics).
"""

from __future__ import annotations

import numpy as np

from . import _native
from ._native import Cancelled, InternalError, MeshError, SolverError

__version__: str = _native.__version__

__all__ = [
    "__version__",
    "laplacian",
    "MeshError",
    "SolverError",
    "Cancelled",
    "InternalError",
    "KINDS",
    "MASSES",
]

#: Operator kinds accepted by :func:`laplacian` (and the algorithms' ``laplacian=`` option).
KINDS = ("tqlbo", "cotan", "uniform", "polygon")
#: Lumped mass kinds accepted by :func:`laplacian`.
MASSES = ("ring", "barycentric", "voronoi")


def _positions(a, name="positions"):
    a = np.asarray(a)
    if a.dtype != np.float32:
        if not np.issubdtype(a.dtype, np.number):
            raise MeshError(f"{name} must be a numeric (N, 3) array, got dtype {a.dtype}")
        a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise MeshError(f"{name} must have shape (N, 3), got {a.shape}")
    return a


def _indices(a, name):
    a = np.asarray(a)
    if a.ndim != 1:
        raise MeshError(f"{name} must be 1-D, got shape {a.shape}")
    if a.dtype == np.int32:
        return np.ascontiguousarray(a)
    if not np.issubdtype(a.dtype, np.integer):
        if a.size == 0:
            return np.zeros(0, dtype=np.int32)
        raise MeshError(f"{name} must hold integers, got dtype {a.dtype}")
    if a.size and (a.min() < np.iinfo(np.int32).min or a.max() > np.iinfo(np.int32).max):
        raise MeshError(f"{name} has values outside the int32 range")
    return a.astype(np.int32)


def _mesh(positions, corner_verts, face_offsets):
    return _positions(positions), _indices(corner_verts, "corner_verts"), _indices(face_offsets, "face_offsets")


def laplacian(positions, corner_verts, face_offsets, kind="tqlbo", normalized=False, mass="ring"):
    """Assemble a discrete Laplace–Beltrami operator.

    Returns ``(rows, cols, values, mass)``: the stiffness matrix ``C`` (``N × N``) in COO form
    — ``rows`` and ``cols`` int32, ``values`` float64, every stored entry once, diagonal
    included, rows sorted — and the lumped mass per vertex (``(N,)`` float64). ``C`` is
    symmetric and negative semi-definite, its rows sum to zero, and ``M⁻¹ C ≈ Δ`` (libigl's
    ``cotmatrix`` sign convention). With scipy::

        C = scipy.sparse.csr_matrix((values, (rows, cols)), shape=(N, N))

    Parameters
    ----------
    kind : {"tqlbo", "cotan", "uniform", "polygon"}
        ``"tqlbo"`` — the thesis operator: cotangent weights on triangles; a quad adds the
        average of the cotangent operators of its two triangulations (diagonals included); an
        n-gon the average over the fans from each of its corners.
        ``"cotan"`` — cotangent Laplacian of the fan triangulation from each face's first corner.
        ``"uniform"`` — 1 per edge (graph Laplacian).
        ``"polygon"`` — Bunge et al. 2020 virtual-vertex polygon Laplacian.
        On triangle meshes ``tqlbo``, ``cotan`` and ``polygon`` are all the cotangent Laplacian.
    normalized : bool
        Return ``D⁻¹ C`` instead, each row divided by its weight sum ``D_i = −C_ii``
        (thesis eq. 3-7): diagonal −1, rows sum to 0, no longer symmetric. ``mass`` is unchanged.
    mass : {"ring", "barycentric", "voronoi"}
        ``"ring"`` — the thesis's ring area divided by 3 (each triangle of the operator's
        triangulations gives a third of its area to each corner; libigl's barycentric mass on
        triangle meshes). ``"barycentric"`` — face area split evenly among its corners.
        ``"voronoi"`` — mixed Voronoi areas (libigl's Voronoi mass; for ``"polygon"``, libigl's
        polygon mass).

    Degenerate faces (zero area, coincident or collinear corners) contribute nothing, so every
    entry is finite. Loose vertices get empty rows and zero mass.
    """
    p, cv, fo = _mesh(positions, corner_verts, face_offsets)
    return _native.laplacian(p, cv, fo, str(kind), bool(normalized), str(mass))
