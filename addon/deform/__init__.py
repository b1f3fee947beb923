# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform in Blender: bind once, pose live.

Python cannot add a modifier type, so the deformation is a *bound mesh* plus handlers:

* ``props``    — the per-object settings and bind record (``Object.tq_deform``, saved in the
                 .blend) and the handle list;
* ``session``  — the worker: bind / unbind / bake, the in-memory cache of native bindings
                 (rebuilt from the saved rest data on first use after loading a file or an undo),
                 the two live paths (Edit Mode anchors, handle empties) and the topology checks;
* ``handlers`` — the client of ``core.frame_eval`` (which owns the application handlers and
                 the render rules): live updates, exact frames, resets; the idle "settle" timer;
* ``guard``    — the check other tools' ``poll`` use to refuse a bound object.

Per-vertex rest data lives on the mesh as attributes (saved with the file; the leading dot hides
them from the UI, the names without it are read from older files and migrated):

===================== ======== ====================================================
``.tq_deform_rest``   FLOAT3   rest positions the binding was built from
``.tq_deform_weight`` FLOAT    anchor weights (the vertex group at bind time)
``.tq_deform_handle`` INT      for anchors: index of the handle that drives it, else -1
``.tq_deform_base``   FLOAT3   anchor positions the handles move from (rest at bind,
                               re-based after an Edit Mode session)
===================== ======== ====================================================
"""
