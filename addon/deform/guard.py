# SPDX-License-Identifier: GPL-3.0-or-later
"""A cheap check for other tools' ``poll``: operators that add shape keys (the TQ stack, the
family of shapes) refuse a bound object, whose pose Laplacian Deform writes into the mesh and
shape keys would hide (issue 11, defect 5). No bpy import, no numpy: safe in ``poll``."""


def poll_not_bound(cls, obj):
    """``poll`` helper: False (with the reason as the poll message) when ``obj`` is bound."""
    st = getattr(obj, "tq_deform", None)
    if st is not None and st.bound:
        cls.poll_message_set(f"Object '{obj.name}' is bound for Laplacian Deform: shape keys would hide its pose; "
                             "bake or unbind it first")
        return False
    return True
