# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's lower layer: data, workers and helpers, no UI and no operator classes.

Modules here import only each other (``blender_tests/test_addon_layout.py`` checks it);
operators, ``properties.py``, ``deform/`` and ``ui/`` import them. ``schema`` declares the
properties everyone shares; ``task`` the contract of stepwise work (what the modal runner
drives); ``cache`` the one policy for native objects kept between calls; ``mesh_io``,
``checks``, ``smoothing``, ``stack`` and ``skeleton`` read or write Blender data; ``native`` and
``diagnose`` do not touch ``bpy``.
"""
