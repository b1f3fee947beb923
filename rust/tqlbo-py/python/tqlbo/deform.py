# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian deformation: ``DeformBinding``."""

from __future__ import annotations

__all__: list[str] = []
