# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack: Smooth / Enhance steps anywhere in Blender's modifier stack.

Python cannot register a modifier type, so a TQ step is made of what Blender already evaluates,
saves and renders (docs/smooth.md, "The TQ modifier stack", has the user's view and the design's
reasons):

* a **Geometry Nodes modifier** at the step's position, using the one *TQ Step* node group, that
  writes the positions held by the step's hidden **helper** object (``nodes.py``);
* the step's **parameters** on ``Object.tq_smooth_stack.modifiers[i]`` with Blender's modifier
  names (``properties.py``), animatable;
* the **input** of a step is read from the object itself: its modifiers below the step switched
  off for the moment, the step in *Capture* mode, ``Depsgraph.update()`` (``staging.py``). No
  second object shares the user's mesh, so every Blender operator (Apply, Ctrl+A, Join,
  Separate, linked duplicates, export) treats the object as it would without a TQ step.

The data flows one way, step after step, top to bottom::

    Blender's evaluated input of step k  (staging.py: the object down to step k)
      → arrays                           (core/mesh_io.py)
      → tqlbo.Smoother                   (core/cache.py; results by digest: digests.py, state.py)
      → the helper of step k             (compute.py), read by step k's node modifier

One concept per file:

=================  ==============================================================================
``nodes.py``       the *TQ Step* node group and its inputs
``pieces.py``      the pieces in the file: entries, node modifiers, helpers (add, find, order,
                   rename, show, remove, duplicates, orphans)
``staging.py``     Blender's evaluation of a step's input
``inputs.py``      when a step's kept input stands for that evaluation (a λ change, a frame)
``compute.py``     computing the steps of one object for one depsgraph; the status line
``digests.py``     what a result is kept under (topology signature, step digest)
``state.py``       what is kept in memory between evaluations, the benchmark switches
``prefetch.py``    the background precompute of a keyed λ; what is animated
``apply.py``       TQ Apply through Blender's own Apply
``migration.py``   stacks saved by earlier versions (shape-key stack, probe stack)
``handlers.py``    when it runs: the ``core/frame_eval.py`` client (frames, updates, resets)
=================  ==============================================================================

This module only gathers the names the operators, the panel, the tests and the scripts use.
"""

from .. import cache
from . import prefetch, state
from .apply import apply_all, apply_modifier
from .compute import LEGACY_NOTE, evaluate, evaluate_now, input_problem, reason, request_update
from .handlers import CLIENT, register_handlers, stack_objects, unregister_handlers
from .migration import convert_legacy, upgrade
from .nodes import STEP_GROUP, WEIGHT_ATTRIBUTE, is_step_modifier, step_group
from .pieces import (
    add_step,
    base_problem,
    carrier_problem,
    has_stack,
    is_helper,
    is_legacy,
    move_step,
    own_pieces,
    prune,
    remove_all_helpers,
    remove_orphans,
    remove_step,
    rename_step,
    repair,
    show_step,
    sort_steps,
    step_modifier,
    steps,
)
from .prefetch import animated_paths
from .prefetch import stop as stop_prefetch
from .prefetch import wait as wait_prefetch

results = state.results

__all__ = [
    "CLIENT", "LEGACY_NOTE", "STEP_GROUP", "WEIGHT_ATTRIBUTE", "add_step", "animated_paths", "apply_all",
    "apply_modifier", "base_problem", "cache", "carrier_problem", "convert_legacy", "evaluate", "evaluate_now",
    "has_stack", "input_problem", "is_helper", "is_legacy", "is_step_modifier", "move_step", "own_pieces",
    "prefetch", "prune", "reason", "register_handlers", "remove_all_helpers", "remove_orphans", "remove_step", "rename_step", "repair",
    "request_update", "results", "show_step", "sort_steps", "stack_objects", "state", "step_group",
    "step_modifier", "steps", "stop_prefetch", "unregister_handlers", "upgrade", "wait_prefetch",
]
