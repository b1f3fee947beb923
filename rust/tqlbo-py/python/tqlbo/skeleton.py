# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton extraction by Laplacian contraction: ``skeleton`` and ``SkeletonContraction``.

Thesis ch. 6 and Au, Tai, Chu, Cohen-Or, Lee, "Skeleton extraction by mesh contraction"
(SIGGRAPH 2008), for triangle, quad and mixed polygon meshes. See docs/skeleton.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _native
from ._arrays import mesh_arrays as _mesh

__all__ = ["Skeleton", "SkeletonContraction", "skeleton"]


@dataclass
class Skeleton:
    """A curve skeleton: a graph embedded in space, with the mesh region of every node.

    Attributes
    ----------
    nodes : (K, 3) float64
        Node positions (at the centres of their mesh regions unless ``refine=False``).
    edges : (E, 2) int32
        Node pairs, ``a < b``. The graph may have cycles (a torus gives one).
    vertex_node : (N,) int32
        The node each mesh vertex was merged into (its region); −1 for loose vertices.
    node_component : (K,) int32
        The mesh component each node belongs to (one skeleton per connected component).
    contracted : (N, 3) float64
        The contracted mesh positions (loose vertices unchanged), for a preview.
    components : list of dict
        Per component: ``vertices``, ``faces``, ``holes_filled`` (boundary loops closed
        virtually), ``iterations``, ``stop`` (``"volume_ratio"``, ``"max_iterations"`` or
        ``"stalled"``), ``ratio`` (final volume ratio; area ratio if ``measured_area``),
        ``nodes``, ``edges``, ``cycles``, ``pruned`` (twigs removed).
    """

    nodes: np.ndarray
    edges: np.ndarray
    vertex_node: np.ndarray
    node_component: np.ndarray
    contracted: np.ndarray
    components: list = field(default_factory=list)

    @property
    def degrees(self) -> np.ndarray:
        """(K,) number of edges at each node."""
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes)).astype(np.int32)

    @property
    def cycles(self) -> int:
        """Independent cycles of the whole skeleton (sum over components)."""
        return int(sum(c["cycles"] for c in self.components))


def _options(laplacian, wl0, sl, wh0, wl_max, wh_max, wd, volume_ratio, max_iterations, row_cap,
             shape_weight, sampling_weight, refine, prune):
    if max_iterations is None or int(max_iterations) != max_iterations or max_iterations < 0:
        raise ValueError(f"max_iterations must be a non-negative integer, got {max_iterations!r}")
    return (str(laplacian), None if wl0 is None else float(wl0), float(sl), float(wh0), float(wl_max),
            float(wh_max), float(wd), float(volume_ratio), int(max_iterations), float(row_cap),
            float(shape_weight), float(sampling_weight), bool(refine), bool(prune))


def _result(out):
    nodes, edges, vertex_node, node_component, contracted, comps = out
    return Skeleton(nodes, edges, vertex_node, node_component, contracted, list(comps))


def skeleton(positions, corner_verts, face_offsets, *, laplacian="tqlbo", wl0=None, sl=2.0, wh0=1.0,
             wl_max=2048.0, wh_max=10000.0, wd=0.0, volume_ratio=1e-5, max_iterations=30, row_cap=1e3,
             shape_weight=0.1, sampling_weight=1.0, refine=True, prune=True, progress=None) -> Skeleton:
    """Extract a curve skeleton by Laplacian contraction, one per connected component.

    1. Contraction: iterate ``[W_L L; W_H] X(t+1) = [0; W_H X(t)]`` (thesis eq. 6-1) in least
       squares, the operator recomputed from the current positions each time, until the
       enclosed volume is ``volume_ratio`` of the original or ``max_iterations`` are done.
    2. Surgery: collapse edges of the contracted mesh by Au's shape + sampling cost until no
       face is left; the remaining graph keeps cycles.
    3. Refinement: move each node to the centre of the original mesh region it stands for;
       prune twigs shorter than the local radius.

    Each component is normalised to unit surface area first, so the weights are pure numbers
    and the result does not depend on the model's scale or position. Open meshes are handled:
    every boundary loop is closed virtually (a fan around its centroid) for the computation.

    Parameters
    ----------
    laplacian : {"tqlbo", "cotan", "uniform", "polygon"}
        Operator (stiffness, no area normalisation; see :func:`tqlbo.laplacian`).
    wl0 : float or None
        Initial contraction weight ``W_L`` (a pure number: each component is scaled to unit
        area first); ``None``: ``1e-3 * F`` for ``F`` faces, i.e. ``1e-3 / mean face area``,
        which makes the number of iterations independent of the resolution.
    sl : float
        Growth of ``W_L`` per iteration (``S_L``, ≥ 1).
    wh0 : float
        Initial attraction weight ``W_H``; it grows as ``sqrt(A_i(0) / A_i(t))`` (one-ring areas).
    wl_max, wh_max : float
        Caps (Au's code: 2048 and 10000).
    wd : float
        Plane constraint of thesis eq. 6-3, relative to ``W_H`` (0: off). With ``wd > 0`` the
        attraction is anisotropic (weak along each vertex's normal) and the solve couples
        x, y, z (conjugate gradients on the ``3N × 3N`` system, preconditioned by the uncoupled
        factor; 1.4–4.6× slower). It reduces the inward shrink of the raw contraction, but does
        not improve the result once nodes are refined (docs/skeleton.md).
    volume_ratio : float
        Stop when volume(t)/volume(0) ≤ this.
    max_iterations : int
        Stop after this many iterations (0: no contraction at all; a small number gives a
        preview of the contraction in ``contracted``).
    row_cap : float
        A Laplacian row whose weight sum exceeds ``row_cap`` × its initial sum is rescaled.
    shape_weight, sampling_weight : float
        Surgery cost weights ``w_a``, ``w_b`` (defaults chosen by the acceptance tests).
    refine : bool
        Move nodes to the centres of their regions (and absorb curled leaf caps).
    prune : bool
        Merge twigs shorter than the local radius into their junction.
    progress : callable or None
        Called as ``progress(info)`` between iterations and stages with a dict
        (``stage``, ``iteration``, ``max_iterations``, ``ratio``, ``fraction``); returning
        ``False`` cancels with :class:`tqlbo.Cancelled`. An exception it raises propagates.

    Returns
    -------
    Skeleton
    """
    if progress is not None and not callable(progress):
        raise ValueError("progress must be callable or None")
    p, cv, fo = _mesh(positions, corner_verts, face_offsets)
    opts = _options(laplacian, wl0, sl, wh0, wl_max, wh_max, wd, volume_ratio, max_iterations, row_cap,
                    shape_weight, sampling_weight, refine, prune)
    return _result(_native.skeleton(p, cv, fo, *opts, progress))


class SkeletonContraction:
    """The :func:`skeleton` pipeline one contraction iteration at a time.

    For previews (the contracted mesh after N iterations) and cancellable UIs::

        job = tqlbo.SkeletonContraction(positions, corner_verts, face_offsets)
        while not job.done:
            job.step()                 # one iteration, GIL released
            preview = job.positions()  # (N, 3)
        sk = job.finish()              # surgery + refinement -> Skeleton

    Takes the same keyword arguments as :func:`skeleton` (except ``progress``).
    """

    def __init__(self, positions, corner_verts, face_offsets, *, laplacian="tqlbo", wl0=None, sl=2.0,
                 wh0=1.0, wl_max=2048.0, wh_max=10000.0, wd=0.0, volume_ratio=1e-5, max_iterations=30,
                 row_cap=1e3, shape_weight=0.1, sampling_weight=1.0, refine=True, prune=True):
        p, cv, fo = _mesh(positions, corner_verts, face_offsets)
        opts = _options(laplacian, wl0, sl, wh0, wl_max, wh_max, wd, volume_ratio, max_iterations, row_cap,
                        shape_weight, sampling_weight, refine, prune)
        self._c = _native.Contraction(p, cv, fo, *opts)

    @property
    def done(self) -> bool:
        """Every component has stopped contracting."""
        return self._c.done

    @property
    def iteration(self) -> int:
        """Iterations done so far."""
        return self._c.iteration

    def progress(self) -> dict:
        """``stage``, ``iteration``, ``max_iterations``, ``ratio``, ``fraction``."""
        return self._c.progress()

    def step(self) -> bool:
        """One contraction iteration of every component still running; returns ``done``."""
        return self._c.step()

    def positions(self) -> np.ndarray:
        """(N, 3) current contracted positions."""
        return self._c.positions()

    def finish(self) -> Skeleton:
        """Surgery and refinement on the current contraction (the object is used up)."""
        return _result(self._c.finish())
