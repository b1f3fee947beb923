# SPDX-License-Identifier: GPL-3.0-or-later
"""Input normalisation shared by every public function: dtype and contiguity fixed once,
no copy when the caller already passes Blender-layout buffers."""

from __future__ import annotations

import numpy as np

from ._native import MeshError


def as_positions(a, name="positions"):
    """(N, 3) float32 kept as is (widened once in Rust) or contiguous float64."""
    a = np.asarray(a)
    if a.dtype != np.float32:
        if not np.issubdtype(a.dtype, np.number):
            raise MeshError(f"{name} must be a numeric (N, 3) array, got dtype {a.dtype}")
        a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise MeshError(f"{name} must have shape (N, 3), got {a.shape}")
    return a


def as_indices(a, name):
    """1-D contiguous int32 (other integer dtypes converted after a range check)."""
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


def mesh_arrays(positions, corner_verts, face_offsets):
    """Normalised (positions, corner_verts, face_offsets)."""
    return as_positions(positions), as_indices(corner_verts, "corner_verts"), as_indices(face_offsets, "face_offsets")
