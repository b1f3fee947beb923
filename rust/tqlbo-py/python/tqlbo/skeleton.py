# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton extraction by Laplacian contraction: ``skeleton``."""

from __future__ import annotations

__all__: list[str] = []
