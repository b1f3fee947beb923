# SPDX-License-Identifier: GPL-3.0-or-later
"""Stacks saved by earlier versions, brought to this one when a file is loaded (and before any
evaluation, so a file appended from elsewhere is converted too):

* the **shape-key** stack (a ``TQ Result`` key over the Basis): the key (and the Basis it created)
  is removed and the steps become node modifiers at the top of the modifier stack — where the
  key acted, so the result is the same; the status line says so;
* the **probe** stack of issue 16 (step group version 1 with a *Probe* input; a hidden probe
  object sharing the object's mesh): the step modifiers move to the current group (their helper
  kept), the probe object is removed — so the mesh has one user again — and the node groups
  nothing uses any more are removed.
"""

import bpy

from .. import mesh_io, smoothing
from . import nodes, pieces, state
from .compute import LEGACY_NOTE, evaluate_now


def upgrade(obj):
    """Move ``obj``'s step modifiers to the current node group and remove its probe. True when
    something changed."""
    changed = False
    st = obj.tq_smooth_stack
    probe = st.probe
    if probe is not None:
        st.probe = None
        if probe.tq_smooth_stack.owner == obj or probe.tq_smooth_stack.owner is None:
            bpy.data.objects.remove(probe)  # its mesh is the object's own: kept
        changed = True
    for md in obj.modifiers:
        if nodes.is_step_modifier(md) and not nodes.is_current(md.node_group):
            helper = nodes.get_input(md, "Helper")
            old = md.node_group
            md.node_group = nodes.step_group()
            nodes.set_input(md, "Helper", helper)
            if old.users == 0:
                bpy.data.node_groups.remove(old)
            changed = True
    if changed:
        for g in [g for g in bpy.data.node_groups if g.get("tq_role") == 'PROBE' and g.users == 0]:
            bpy.data.node_groups.remove(g)
        state.forget(obj.session_uid)
    return changed


def convert_legacy(obj):
    """A stack saved with the shape-key carrier: remove its result key (and the Basis it
    created), put its steps at the top of the modifier stack (where the key acted), evaluate."""
    st = obj.tq_smooth_stack
    key = obj.data.shape_keys
    if key is not None and st.result_key in key.key_blocks:
        obj.shape_key_remove(key.key_blocks[st.result_key])
    key = obj.data.shape_keys
    if st.created_basis and key is not None and len(key.key_blocks) == 1:
        base = smoothing.read_key(key.reference_key)
        obj.shape_key_remove(key.reference_key)
        mesh_io.write_positions(obj.data, base)
    st.result_key = ""
    st.created_basis = False
    state.busy[0] = True
    try:
        for i, mod in enumerate(st.modifiers):
            if pieces.step_modifier(obj, mod) is not None:
                continue
            mod.helper = pieces.new_helper(obj, mod.name)
            md = obj.modifiers.new(mod.name, 'NODES')
            md.node_group = nodes.step_group()
            md.show_in_editmode = False
            nodes.set_input(md, "Helper", mod.helper)
            md.show_viewport = md.show_render = mod.show_viewport
            pieces.move_modifier(obj, len(obj.modifiers) - 1, i)
        st.status = LEGACY_NOTE
    finally:
        state.busy[0] = False
    evaluate_now(obj)
