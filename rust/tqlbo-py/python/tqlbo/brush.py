# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance sculpt brush: ``EnhanceBrush``."""

from __future__ import annotations

__all__: list[str] = []
