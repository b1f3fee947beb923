# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian smoothing and Enhance/Inflate: ``smooth``."""

from __future__ import annotations

__all__: list[str] = []
