# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-flight checks shared by every operator.

Each ``*_problem`` function returns a message for the report area, or ``None`` when all is well;
operators run them in ``execute`` and cancel on the first message. ``poll_*`` functions wrap the
cheap ones for ``poll`` (setting ``poll_message_set``, like ``node_wrangler/utils/nodes.py``).
They only look at counts and types, never at coordinates: bad coordinates (NaN, inf) are
reported by ``tqlbo`` itself (``tqlbo.MeshError``, naming the vertex).
"""


def active_object_problem(context):
    """The active object is missing or is not a mesh."""
    obj = context.active_object
    if obj is None:
        return "No active object: select a mesh object"
    if obj.type != 'MESH':
        return f"Active object '{obj.name}' is a {obj.type.lower()}, not a mesh"
    return None


def mode_problem(context, modes=('OBJECT', 'EDIT')):
    """The active object is in a mode the operator does not work in."""
    obj = context.active_object
    if obj is not None and obj.mode not in modes:
        return f"Not available in {obj.mode.replace('_', ' ').title()} Mode"
    return None


def mesh_problem(mesh):
    """The mesh has nothing a Laplacian can be built on (no vertices, or no faces)."""
    if len(mesh.vertices) == 0:
        return f"Mesh '{mesh.name}' is empty"
    if len(mesh.polygons) == 0:
        loose = f"{len(mesh.edges)} loose edges" if len(mesh.edges) else f"{len(mesh.vertices)} loose vertices"
        return f"Mesh '{mesh.name}' has no faces (only {loose})"
    return None


def first_problem(*messages):
    """The first message that is not ``None`` (checks are evaluated by the caller)."""
    return next((m for m in messages if m is not None), None)


def poll_active_mesh(cls, context, modes=('OBJECT', 'EDIT')):
    """``poll`` helper: an active mesh object in one of ``modes``; otherwise says why."""
    from . import native  # a broken install greys out every tool with the reason (cached, cheap)

    message = first_problem(active_object_problem(context), mode_problem(context, modes), native.problem())
    if message is not None:
        cls.poll_message_set(message)
        return False
    return True
