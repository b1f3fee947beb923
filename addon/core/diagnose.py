# SPDX-License-Identifier: GPL-3.0-or-later
"""Assemble each Laplacian kind on a mesh and check the invariants every kind must satisfy.

Pure numpy (Blender's Python has no scipy), no bpy: used by the Check Mesh operator, the demo
and the tests. For every kind of ``tqlbo.laplacian`` (stiffness matrix ``C`` and lumped mass):

* finite:        every entry of ``C`` and of the mass is finite;
* symmetric:     ``C == Cᵀ`` (same pattern, values within ``SYMMETRY_RTOL`` of ``max|C|``);
* rows sum to 0: ``|Σ_j C_ij| <= ROW_SUM_RTOL · Σ_j |C_ij|`` for every row;
* mass = area:   the mass sums to the area of the triangles the operator is built on, within
                 ``AREA_RTOL`` (see :func:`operator_area`; computed here independently).
"""

import time
from dataclasses import dataclass

import numpy as np

SYMMETRY_RTOL = 1e-12
ROW_SUM_RTOL = 1e-10
AREA_RTOL = 1e-9


@dataclass
class KindResult:
    """What assembling one kind gave; ``failures()`` lists the broken invariants."""

    kind: str
    seconds: float
    nnz: int
    finite: bool
    asymmetry: float  # max |C_ij - C_ji| / max |C|  (inf when the patterns differ)
    row_sum_error: float  # max over rows of |Σ_j C_ij| / Σ_j |C_ij|
    mass_sum: float
    area: float  # area of the operator's triangulation; nan when not known for this kind

    @property
    def symmetric(self):
        return self.asymmetry <= SYMMETRY_RTOL

    @property
    def rows_sum_to_zero(self):
        return self.row_sum_error <= ROW_SUM_RTOL

    @property
    def area_rel_error(self):
        if np.isnan(self.area):
            return float("nan")
        return abs(self.mass_sum - self.area) / self.area if self.area > 0 else abs(self.mass_sum)

    @property
    def mass_is_area(self):
        """True/False, or None when the reference area of this kind is not known."""
        if np.isnan(self.area):
            return None
        return self.area_rel_error <= AREA_RTOL

    def failures(self):
        out = []
        if not self.finite:
            out.append("non-finite entries")
        if not self.symmetric:
            out.append(f"not symmetric ({self.asymmetry:.1e})")
        if not self.rows_sum_to_zero:
            out.append(f"rows do not sum to 0 ({self.row_sum_error:.1e})")
        if self.mass_is_area is False:
            out.append(f"mass {self.mass_sum:.6g} != area {self.area:.6g}")
        return out

    @property
    def ok(self):
        return not self.failures()


def asymmetry(rows, cols, values, n):
    """max |C_ij - C_ji| / max |C| of a COO matrix with unique entries (inf if the patterns differ)."""
    if len(values) == 0:
        return 0.0
    key = rows.astype(np.int64) * n + cols
    tkey = cols.astype(np.int64) * n + rows
    order = np.argsort(key, kind="stable")
    torder = np.argsort(tkey, kind="stable")
    if not np.array_equal(key[order], tkey[torder]):
        return float("inf")
    scale = np.max(np.abs(values))
    diff = np.max(np.abs(values[order] - values[torder]))
    return float(diff / scale) if scale > 0 else float(diff)


def row_sum_error(rows, values, n):
    """max over rows of |Σ_j C_ij| / Σ_j |C_ij| (empty rows count as 0)."""
    sums = np.abs(np.bincount(rows, weights=values, minlength=n))
    mags = np.bincount(rows, weights=np.abs(values), minlength=n)
    nonzero = mags > 0
    if not nonzero.any():
        return 0.0
    return float(np.max(sums[nonzero] / mags[nonzero]))


def _faces_of_size(positions, corner_verts, face_offsets):
    """Yield ``(s, V)`` with ``V`` the (F_s, s, 3) corner positions of all faces with s corners."""
    sizes = np.diff(face_offsets)
    for s in np.unique(sizes):
        starts = face_offsets[:-1][sizes == s]
        yield int(s), positions[corner_verts[starts[:, None] + np.arange(s)]]


def _fan_area(V, apex):
    """(F,) area of the fan triangulation of each polygon in ``V`` from corner ``apex``."""
    D = V - V[:, apex : apex + 1]
    return 0.5 * np.linalg.norm(np.cross(D, np.roll(D, -1, axis=1)), axis=2).sum(axis=1)


def _virtual_vertex_area(V):
    """(F,) area of the triangles joining each edge to the polygon's virtual vertex.

    The virtual vertex (Bunge et al. 2020) minimises the sum of squared triangle areas
    Σ_i |(x_i − p) × (x_{i+1} − p)|²: with e_i = x_{i+1} − x_i and c_i = x_i × x_{i+1},
    (Σ_i |e_i|² I − e_i e_iᵀ) p = Σ_i e_i × c_i. Collinear polygons fall back to the centroid.
    """
    Vn = np.roll(V, -1, axis=1)
    E = Vn - V
    A = np.einsum("fs,ij->fij", np.einsum("fsi,fsi->fs", E, E), np.eye(3)) - np.einsum("fsi,fsj->fij", E, E)
    b = np.cross(E, np.cross(V, Vn)).sum(axis=1)
    p = V.mean(axis=1)
    scale = np.trace(A, axis1=1, axis2=2) / 3.0
    solvable = np.abs(np.linalg.det(A)) > 1e-12 * scale**3
    if solvable.any():
        p[solvable] = np.linalg.solve(A[solvable], b[solvable][..., None])[..., 0]
    P = p[:, None, :]
    return 0.5 * np.linalg.norm(np.cross(V - P, Vn - P), axis=2).sum(axis=1)


def operator_area(positions, corner_verts, face_offsets, kind):
    """Area of the triangles that ``kind``'s operator (and its "ring" mass) is built on.

    ``tqlbo`` and ``uniform``: the mean over a face's corners of the fan triangulation from that
    corner (a quad: the mean of its two triangulations). ``cotan``: the fan from the first
    corner. ``polygon``: the virtual-vertex triangles. Triangles are themselves in every case.
    Returns nan for other kinds.
    """
    if kind not in ("tqlbo", "uniform", "cotan", "polygon"):
        return float("nan")
    total = 0.0
    for s, V in _faces_of_size(positions, corner_verts, face_offsets):
        if s == 3 or kind == "cotan":
            area = _fan_area(V, 0)
        elif kind == "polygon":
            area = _virtual_vertex_area(V)
        else:
            area = sum(_fan_area(V, k) for k in range(s)) / s
        total += float(area.sum())
    return total


def assess(tqlbo, positions, corner_verts, face_offsets, kinds=None):
    """Assemble every kind (default ``tqlbo.KINDS``) and check it; one :class:`KindResult` each.

    ``tqlbo.MeshError`` (bad mesh, e.g. NaN coordinates) propagates to the caller.
    """
    n = len(positions)
    results = []
    for kind in kinds or tqlbo.KINDS:
        t0 = time.perf_counter()
        rows, cols, values, mass = tqlbo.laplacian(positions, corner_verts, face_offsets, kind=kind)
        seconds = time.perf_counter() - t0
        results.append(
            KindResult(
                kind=kind,
                seconds=seconds,
                nnz=len(values),
                finite=bool(np.isfinite(values).all() and np.isfinite(mass).all()),
                asymmetry=asymmetry(rows, cols, values, n),
                row_sum_error=row_sum_error(rows, values, n),
                mass_sum=float(mass.sum()),
                area=operator_area(positions, corner_verts, face_offsets, kind),
            )
        )
    return results
