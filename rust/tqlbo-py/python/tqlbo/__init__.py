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

from . import _native
from ._arrays import mesh_arrays as _mesh
from ._native import Cancelled, InternalError, MeshError, SolverError
from .brush import *  # noqa: F403  (EnhanceBrush)
from .brush import __all__ as _brush_all
from .deform import *  # noqa: F403  (DeformBinding)
from .deform import __all__ as _deform_all
from .skeleton import *  # noqa: F403  (skeleton)
from .skeleton import __all__ as _skeleton_all
from .smooth import *  # noqa: F403  (smooth)
from .smooth import __all__ as _smooth_all

__version__: str = _native.__version__

__all__ = [  # noqa: PLE0604  (the submodules' lists are spliced in)
    "__version__",
    "laplacian",
    "MeshError",
    "SolverError",
    "Cancelled",
    "InternalError",
    "KINDS",
    "MASSES",
    *_smooth_all,
    *_deform_all,
    *_skeleton_all,
    *_brush_all,
]

#: Operator kinds accepted by :func:`laplacian` (and the algorithms' ``laplacian=`` option).
KINDS = ("tqlbo", "cotan", "uniform", "polygon")
#: Lumped mass kinds accepted by :func:`laplacian`.
MASSES = ("ring", "barycentric", "voronoi")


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
