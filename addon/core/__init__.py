# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-independent helpers (except mesh_io and checks, which read bpy data): no UI, no registration."""
