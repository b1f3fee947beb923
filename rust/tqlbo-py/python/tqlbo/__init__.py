# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo — Laplacian mesh processing for triangle, quad and polygon meshes.

Meshes are passed in Blender's own layout, as flat numpy arrays:

* ``positions``    — ``(N, 3)`` float64 or float32 vertex coordinates;
* ``corner_verts`` — ``(C,)`` int32, the vertex of every face corner, face after face;
* ``face_offsets`` — ``(F + 1,)`` int32, where each face starts in ``corner_verts``
  (0 first, ``C`` last).

Blender's ``foreach_get`` buffers are used in place (``Mesh.vertices`` ``"co"``,
``Mesh.loops`` ``"vertex_index"``, ``Mesh.polygons`` ``"loop_start"`` plus the corner count);
other integer dtypes, lists and non-contiguous arrays are converted once. The GIL is
released while Rust works. Inputs are never modified.

Calls
-----
The mesh arrays and what a tool needs to run at all (``DeformBinding``'s anchor weights,
``solve``'s anchor targets, a brush dab's centre and radius) are positional; every other
parameter is keyword-only::

    tqlbo.smooth(P, cv, fo, lambda_factor=-20.0, iterations=2)
    tqlbo.Smoother(P, cv, fo).smooth(P, lambda_factor=1.0)
    tqlbo.skeleton(P, cv, fo, max_iterations=20, progress=report)
    tqlbo.skin_weights(P, cv, fo, bone_heads, bone_tails, max_influences=4)
    tqlbo.DeformBinding(P, cv, fo, weights, anchors="soft").solve(targets, iterations=3)
    tqlbo.EnhanceBrush(P, cv, fo).dab(P, center, radius, strength=-10.0)
    tqlbo.laplacian(P, cv, fo, kind="cotan", mass="voronoi")

Parameter values follow one rule in every tool: a value of the wrong type (``None`` or a
string for a number, a float for a flag, a non-callable ``progress``, an unknown keyword)
raises ``TypeError``; a number that cannot be used (negative or fractional counts such as
``iterations=-1`` or ``2.7``, NaN, out of range, an unknown choice) raises
:class:`ParameterError`. Both name the parameter; nothing is truncated silently.

Progress callbacks
------------------
``smooth``, ``Smoother.smooth``, ``skeleton``, ``skin_weights`` and ``DeformBinding.solve`` take
``progress=callable``. It is called
between steps with ONE argument, a dict::

    {"tool": "smooth", "done": 3, "total": 10, "fraction": 0.3, ...tool-specific keys}

``done`` and ``total`` count the tool's steps (iterations; ``total`` is an upper bound where a
tool may stop early, as the skeleton does at its volume ratio), ``fraction`` in [0, 1] is the
best estimate of the share of work done — what a progress bar shows. Smooth adds
``iteration``, ``iterations``; the skeleton ``stage``, ``iteration``, ``max_iterations``,
``ratio`` (``SkeletonContraction.progress()`` returns the same dict); ``skin_weights``
``stage`` and ``bones`` (``done``/``total`` count solves of three bones each); a deform solve
``solve``, ``solves`` (one linear solve per step) and ``energy``.

* Returning exactly ``False`` cancels: the call raises :class:`Cancelled`.
* Any other return value (``None``, ``True``, ``0``, ``""``) continues.
* An exception raised by the callback propagates unchanged, after the core stopped cleanly.
* A non-callable ``progress`` is a ``TypeError`` before any work starts.

Between iterations the same hook checks for signals, so Ctrl-C interrupts a long
``smooth``/``skeleton``/``DeformBinding.solve`` with ``KeyboardInterrupt`` in the main thread, callback or not.

Errors
------
::

    Exception
    └── Error                 everything tqlbo raises on purpose
        ├── MeshError         (also ValueError)   the mesh cannot be processed
        ├── ParameterError    (also ValueError)   a parameter value cannot be used
        ├── SolverError       (also RuntimeError) a linear solve failed
        ├── Cancelled         (also RuntimeError) the progress callback returned False
        └── InternalError     (also RuntimeError) a bug (a caught Rust panic), never a crash

Every message names the culprit (the face, vertex, array or parameter). ``except tqlbo.Error``
catches all of them; what is not a ``tqlbo.Error`` is a programming error (``TypeError``), an
exception of your progress callback, or ``KeyboardInterrupt``.

Threads
-------
Every call releases the GIL. ``Smoother``, ``EnhanceBrush`` and ``SkeletonContraction`` keep
state between calls: one object shared by several threads runs their calls one after the
other. Calling the same object again from inside its own progress callback raises
``RuntimeError`` (it would wait for itself). ``DeformBinding`` never changes after bind, so its
solves run concurrently.
"""

from __future__ import annotations

from . import _native
from ._native import (
    Cancelled,
    DeformBinding,
    EnhanceBrush,
    Error,
    InternalError,
    MeshError,
    ParameterError,
    Skeleton,
    SkeletonContraction,
    Smoother,
    SolverError,
    laplacian,
    skeleton,
    skin_weights,
    smooth,
)

__version__: str = _native.__version__

#: Operator kinds accepted by :func:`laplacian` (and the tools' ``laplacian=`` option).
KINDS: tuple[str, ...] = ("tqlbo", "cotan", "uniform", "polygon")
#: Lumped mass kinds accepted by :func:`laplacian`.
MASSES: tuple[str, ...] = ("ring", "barycentric", "voronoi")
#: Falloff curves accepted by :meth:`EnhanceBrush.dab` (``t`` = distance / radius).
FALLOFFS: tuple[str, ...] = ("smooth", "sphere", "root", "sharp", "linear", "constant")
#: Solvers accepted by :meth:`EnhanceBrush.dab`.
BRUSH_SOLVERS: tuple[str, ...] = ("auto", "cholesky", "pcg")

__all__ = [
    "BRUSH_SOLVERS",
    "FALLOFFS",
    "KINDS",
    "MASSES",
    "Cancelled",
    "DeformBinding",
    "EnhanceBrush",
    "Error",
    "InternalError",
    "MeshError",
    "ParameterError",
    "Skeleton",
    "SkeletonContraction",
    "Smoother",
    "SolverError",
    "__version__",
    "laplacian",
    "skeleton",
    "skin_weights",
    "smooth",
]
