# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's own evaluation of a step's input: the object's modifier stack down to the step.

A step's input is what the modifiers above it make — Blender's modifiers and the TQ steps above,
each with this frame's result already in its helper. :class:`Stages` gets it from the object
itself, in the depsgraph the caller was given (the viewport's or a render's): the modifiers
*below* the step are switched off for the moment (``show_viewport``, or ``show_render`` in a
render depsgraph), the step's node group is put in *Capture* mode (it passes its input through
and stores its vertex group as a point attribute), ``Depsgraph.update()`` evaluates, and the
evaluated mesh is read. Steps are evaluated top to bottom, so Blender modifiers may sit between
any two steps; every switch is put back by :meth:`Stages.restore`, which evaluates once more so
that the depsgraph holds the final result when the caller returns.

Why this and not a probe object (the design of issue 16): a probe had to share the object's
mesh to see its shape keys and vertex groups, which made the mesh multi-user (Blender then
refuses Apply, Ctrl+A and more), and it could only evaluate the modifiers above the *first*
step. Reading the object itself needs no second copy of anything: shape keys, vertex groups,
drivers (also those with *Use Self*) and keyframes are the object's own.

Measured with bpy 5.0.1 (docs/smooth.md, *Notes for developers*): ``Depsgraph.update()`` in a
``frame_change_post`` handler, with the modifiers toggled, evaluates correctly in the viewport
depsgraph and in a render's. In a render's depsgraph an update of the object re-copies it from
the original, which does not hold the render's animated values: the object is therefore also
tagged ``TIME`` there, which evaluates its animation again at the render's frame. (Not in the
viewport: there the animated values are already written back to the original, and re-running
the animation would undo a value the user just typed over a keyed one.)
"""

from . import nodes, state


class Stages:
    """Switches of one object for one evaluation; always :meth:`restore` (use ``try/finally``)."""

    def __init__(self, obj, depsgraph):
        self.obj = obj
        self.depsgraph = depsgraph
        self.render = depsgraph.mode == 'RENDER'
        self.flag = "show_render" if self.render else "show_viewport"
        self.off = {}  # modifier name -> True: switched off by us, on again in restore
        self.capture = None  # the step modifier in Capture mode
        self.touched = False

    def sync(self):
        """Evaluate what is still tagged before the first stage (viewport only). Measured with bpy
        5.0.1: after an object was added to or removed from the scene, a stage's
        ``Depsgraph.update()`` from the handler crashed Blender in a later evaluation
        (``BKE_object_eval_eval_base_flags``, a stale base), before issue 23 too; a
        ``ViewLayer.update()`` first does not (nothing left to evaluate: it costs nothing after the
        evaluation that called the handler). Not in a render's depsgraph: that would evaluate
        the viewport's."""
        if not self.render:
            self.depsgraph.view_layer.update()

    def enabled(self, md):
        """Whether ``md`` takes part in this depsgraph's evaluation (as the user set it)."""
        return md.name in self.off or getattr(md, self.flag)

    def input_of(self, position, vertex_group=""):
        """The evaluated object with the mesh entering the step modifier at ``position`` (its
        vertex group ``vertex_group`` stored as :data:`nodes.WEIGHT_ATTRIBUTE`)."""
        mods = self.obj.modifiers
        for index, md in enumerate(mods):
            if index > position and getattr(md, self.flag):
                setattr(md, self.flag, False)
                self.off[md.name] = True
            elif index <= position and md.name in self.off:
                setattr(md, self.flag, True)
                del self.off[md.name]
        md = mods[position]
        if self.capture is not None and self.capture != md:
            nodes.set_input(self.capture, "Capture", False)
        nodes.set_input(md, "Vertex Group", vertex_group)
        nodes.set_input(md, "Capture", True)
        self.capture = md
        self._update()
        return self.obj.evaluated_get(self.depsgraph)

    def _update(self):
        self.obj.update_tag(refresh={'OBJECT', 'DATA', 'TIME'} if self.render else {'OBJECT', 'DATA'})
        self.touched = True
        state.stats["stages"] += 1
        self.depsgraph.update()

    def restore(self):
        """Everything as the user set it, and the depsgraph evaluated with this frame's results."""
        for name in list(self.off):
            md = self.obj.modifiers.get(name)
            if md is not None:
                setattr(md, self.flag, True)
        self.off.clear()
        if self.capture is not None:
            nodes.set_input(self.capture, "Capture", False)
            self.capture = None
        if self.touched:
            self._update()
