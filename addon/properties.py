# SPDX-License-Identifier: GPL-3.0-or-later
"""Data saved in .blend files: the TQ modifier stack of an object (``Object.tq_smooth_stack``).

The design (a Geometry Nodes modifier per step reading a helper mesh, the input read from the
object itself, the frame_eval client) is documented in ``core/stack/``; this module only declares the
PropertyGroups and registers the handlers. The numeric parameters are animatable (keyframes,
drivers: read from the evaluated object at every frame); changing one by hand requests a
(debounced) re-evaluation of its object.
"""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from .core.schema import KIND_ITEMS, parameter_properties


def _changed(self, context):
    from .core import stack

    stack.request_update(self.id_data)


def _renamed(self, context):
    from .core import stack

    stack.rename_step(self)


def _shown(self, context):
    from .core import stack

    stack.show_step(self)
    stack.request_update(self.id_data)


def _modifier_properties():
    # Animatable (the default options): evaluate() reads them from the evaluated object.
    props = parameter_properties(update=_changed)
    props.update(
        name=StringProperty(name="Name", default="", update=_renamed, options=set()),
        kind=EnumProperty(name="Type", items=KIND_ITEMS, default='SMOOTH', options=set()),
        show_viewport=BoolProperty(name="Show in Viewport", description="Use this modifier in the stack's result",
                                   default=True, update=_shown, options=set()),
        vertex_group_influence=FloatProperty(
            name="Influence", description="How much the vertex group scales λ: 1 uses its weights, 0 ignores "
            "them (weight 1 everywhere); in between, 1 − f + f·w. Animatable", default=1.0, min=0.0, max=1.0,
            subtype='FACTOR', update=_changed),
        helper=PointerProperty(type=bpy.types.Object, name="Helper",
                               description="Hidden mesh holding this step's last result (read by its Geometry "
                                           "Nodes modifier)", options=set()),
        show_expanded=BoolProperty(name="Expanded", default=True, options=set()),
        error=StringProperty(name="Error", description="Why the last evaluation of this modifier failed",
                             options=set()),
    )
    return props


class TQ_SmoothStackModifier(PropertyGroup):
    """One Smooth / Enhance step of an object's TQ stack (``name`` is its label)."""

    __annotations__ = _modifier_properties()


class TQ_SmoothStack(PropertyGroup):
    """An object's TQ modifier stack and the state of its last evaluation."""

    modifiers: CollectionProperty(type=TQ_SmoothStackModifier)
    active_index: IntProperty(name="Active Modifier", default=0, options=set())
    result_key: StringProperty(name="Result Key", description="Shape key of the stack of earlier versions "
                               "(converted on load)",
                               default="", options=set())
    created_basis: BoolProperty(description="The Basis key was created by the stack (removed with it)",
                                default=False, options=set())
    signature: StringProperty(description="Hash of the base, topology and parameters of the last evaluation",
                              default="", options=set())
    topology: StringProperty(description="Counts and connectivity hash at the last evaluation", default="",
                             options=set())
    status: StringProperty(name="Status", default="", options=set())
    probe: PointerProperty(type=bpy.types.Object, name="Probe",
                           description="Earlier versions only: the hidden object that evaluated the modifiers above "
                                       "the TQ steps (removed when the file is loaded)", options=set())
    owner: PointerProperty(type=bpy.types.Object, name="Owner",
                           description="On a helper or probe object: the object whose TQ stack it serves",
                           options=set())
    status_level: StringProperty(default='INFO', options=set())


classes = (
    TQ_SmoothStackModifier,
    TQ_SmoothStack,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    from .core import stack

    _register_classes()
    bpy.types.Object.tq_smooth_stack = PointerProperty(type=TQ_SmoothStack)
    stack.register_handlers()


def unregister():
    from .core import stack

    stack.unregister_handlers()
    stack.remove_all_helpers()  # no TQ data left behind once the extension is disabled
    del bpy.types.Object.tq_smooth_stack
    _unregister_classes()
