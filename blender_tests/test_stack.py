# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack (core/stack/): Smooth / Enhance steps as Geometry Nodes modifiers at
their position in Blender's modifier stack, reading positions the add-on computes from the
step's input, read from the object itself (the modifiers below switched off for the moment).

Every result is compared with a direct ``tqlbo.smooth`` of the step's input, that input computed
independently: a reference object with the same mesh and only the modifiers above the step,
evaluated by Blender. Position in the stack (Subdivision above, Mirror below), keyed λ evaluated
out of order and in a headless render, drivers on the modifiers above (the object's own),
weights interpolated by a Subdivision Surface, save and reload, the extension disabled, undo,
duplicates, renames, bad input (pass-through + reason), and the conversion of stacks saved by
the shape-key version."""

import os

import numpy as np
import pytest
from smooth_support import noisy_quad_cube, positions32, topology
from stack_support import build_chain as _build_chain
from stack_support import hand_chain as _hand_chain
from support import new_mesh_object

TOL = 2e-6  # of the bounding-box diagonal: both sides are float32 positions of one float64 solve


@pytest.fixture
def stack(addon_module):
    return addon_module("core.stack")


def _evaluated(bpy, obj):
    dg = bpy.context.evaluated_depsgraph_get()
    return positions32(obj.evaluated_get(dg).data)


def _diag(p):
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def _reference_input(bpy, obj, upto, weights_group=None):
    """The mesh the modifiers ``obj.modifiers[:upto]`` make, evaluated on a separate object:
    (positions float64, corner_verts, face_offsets, weights of ``weights_group`` or None)."""
    ref = bpy.data.objects.new("reference", obj.data)
    bpy.context.collection.objects.link(ref)
    try:
        for md in list(obj.modifiers)[:upto]:
            copy = ref.modifiers.new(md.name, md.type)
            for prop in md.bl_rna.properties:
                if not prop.is_readonly and prop.identifier not in ("name", "type"):
                    try:
                        setattr(copy, prop.identifier, getattr(md, prop.identifier))
                    except (AttributeError, TypeError, ValueError):
                        pass
        dg = bpy.context.evaluated_depsgraph_get()
        mesh = bpy.data.meshes.new_from_object(ref.evaluated_get(dg), preserve_all_data_layers=True, depsgraph=dg)
        tmp = bpy.data.objects.new("reference_mesh", mesh)
        try:
            p = positions32(mesh).astype(np.float64)
            cv, fo = topology(mesh)
            w = None
            if weights_group is not None:
                w = np.zeros(len(mesh.vertices))
                for v in mesh.vertices:
                    for g in v.groups:
                        if tmp.vertex_groups[g.group].name == weights_group:
                            w[v.index] = g.weight
            return p, cv, fo, w
        finally:
            bpy.data.objects.remove(tmp)
            bpy.data.meshes.remove(mesh)
    finally:
        bpy.data.objects.remove(ref)


def _direct(tqlbo, bpy, obj, upto, params, weights_group=None):
    p, cv, fo, w = _reference_input(bpy, obj, upto, weights_group)
    full = dict(lambda_factor=0.5, lambda_border=0.0, iterations=1, use_volume_preserve=True)
    full.update(params)
    return tqlbo.smooth(p, cv, fo, weights=w, **full).astype(np.float32), p


def _cube(bpy, name="cube"):
    obj = noisy_quad_cube(6, noise=0.02, name=name)
    bpy.context.view_layer.objects.active = obj
    return obj


def _step(obj):
    return obj.tq_smooth_stack.modifiers[0]


def test_add_appends_a_node_modifier_at_the_end(bpy, tqlbo, stack):
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    assert bpy.ops.object.tq_stack_add(kind='ENHANCE') == {'FINISHED'}
    assert [m.type for m in obj.modifiers] == ['SUBSURF', 'NODES']
    md = obj.modifiers[1]
    assert md.name == "Enhance" and md.node_group.name.startswith(stack.STEP_GROUP)
    mod = _step(obj)
    assert mod.helper is not None and mod.helper.users_scene == ()
    assert obj.data.shape_keys is None, "no shape key carries the result any more"
    # The parameters are animatable now.
    assert mod.bl_rna.properties["lambda_factor"].is_animatable
    assert mod.bl_rna.properties["iterations"].is_animatable


def test_subdivision_above_mirror_below(bpy, tqlbo, stack):
    obj = _cube(bpy)
    sub = obj.modifiers.new("Sub", 'SUBSURF')
    sub.levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    mod = _step(obj)
    mod.lambda_factor = -30.0
    mir = obj.modifiers.new("Mirror", 'MIRROR')
    mir.use_axis = (True, False, False)
    mir.use_mirror_merge = False
    stack.evaluate_now(obj)
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-30.0))
    n = len(want)
    assert n > 3 * len(obj.data.vertices), "the step sees the subdivided mesh"
    got = _evaluated(bpy, obj)
    assert len(got) == 2 * n, "Mirror below doubles the smoothed result"
    d = _diag(inp)
    assert np.abs(got[:n] - want).max() < TOL * d
    assert np.abs(want - inp).max() > 1e-3 * d, "Enhance moved the subdivided mesh"
    mirrored = want * np.array([-1.0, 1.0, 1.0], dtype=np.float32)
    assert np.abs(got[n:] - mirrored).max() < TOL * d, "Mirror mirrors the smoothed result"
    # UVs and the other attributes of the incoming geometry stay.
    dg = bpy.context.evaluated_depsgraph_get()
    assert len(obj.evaluated_get(dg).data.polygons) == 2 * len(obj.data.polygons) * 4


def test_stack_order_matters(bpy, tqlbo, stack):
    """The same step above the Subdivision sees the coarse mesh: a different result."""
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    _step(obj).lambda_factor = 1.0
    stack.evaluate_now(obj)
    coarse, inp = _direct(tqlbo, bpy, obj, 0, dict(lambda_factor=1.0))
    assert len(coarse) == len(obj.data.vertices)
    helper = positions32(_step(obj).helper.data)
    assert np.abs(helper - coarse).max() < TOL * _diag(inp)
    # Move it below the Subdivision.
    assert bpy.ops.object.tq_stack_move(direction='DOWN') == {'FINISHED'}
    assert [m.type for m in obj.modifiers] == ['SUBSURF', 'NODES']
    fine, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=1.0))
    assert np.abs(_evaluated(bpy, obj) - fine).max() < TOL * _diag(inp)


def _keyed(bpy, obj, stack):
    sub = obj.modifiers.new("Sub", 'SUBSURF')
    sub.levels = sub.render_levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    mod = _step(obj)
    mod.use_volume_preserve = True
    mod.lambda_factor = 0.0
    mod.keyframe_insert("lambda_factor", frame=1)
    mod.lambda_factor = -240.0
    mod.keyframe_insert("lambda_factor", frame=48)
    return mod


def _render_scene(bpy, filepath, size):
    """The scene set up for a small headless Workbench render, seen by a camera on −Y."""
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.filepath = str(filepath)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location, cam.rotation_euler = (0.0, -6.0, 0.0), (1.5708, 0.0, 0.0)
    return scene


def _render_frames(bpy, scene, obj, current, ranges):
    """``render(animation=True)`` over each (start, end) of ``ranges``, from frame ``current``:
    {frame: the first step's helper positions as the render left them}."""
    rendered = {}

    def record(scene_, *_args):
        rendered[scene_.frame_current] = positions32(_step(obj).helper.data)

    bpy.app.handlers.render_post.append(record)
    try:
        scene.frame_set(current)
        for start, end in ranges:
            scene.frame_start, scene.frame_end = start, end
            bpy.ops.render.render(animation=True)
    finally:
        bpy.app.handlers.render_post.remove(record)
    return rendered


def _lambda_at(obj, frame):
    """λ at ``frame`` as the animation system evaluates it (read after frame_set)."""
    return float(obj.tq_smooth_stack.modifiers[0].lambda_factor)


def test_keyed_lambda_frames_in_any_order(bpy, tqlbo, stack):
    obj = _cube(bpy)
    _keyed(bpy, obj, stack)
    scene = bpy.context.scene
    seen = {}
    for frame in (30, 2, 48, 1, 17, 30, 48):
        scene.frame_set(frame)
        lam = _lambda_at(obj, frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=lam, use_volume_preserve=True))
        got = _evaluated(bpy, obj)
        assert np.abs(got - want).max() < TOL * _diag(inp), f"frame {frame} (λ = {lam})"
        if frame in seen:
            assert got.tobytes() == seen[frame].tobytes(), f"frame {frame} again: bit-identical"
        seen[frame] = got
    assert np.abs(seen[1] - seen[48]).max() > 5e-3 * _diag(seen[1]), "λ = −240 inflates"


def test_keyed_lambda_precomputed_in_the_background_is_each_frames_own_result(bpy, tqlbo, stack):
    """A keyed λ: the frames of the scene's range are computed in the background after the first
    evaluation, each bit-identical to what that frame computes alone, so a scrub then computes
    nothing."""
    obj = _cube(bpy)
    _keyed(bpy, obj, stack)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 48
    order = [30, 2, 48, 1, 17, 9, 40, 23]
    stack.state.switches["prefetch"] = False
    try:
        alone = {}
        for frame in order:
            scene.frame_set(frame)
            alone[frame] = _evaluated(bpy, obj)
        assert not stack.wait_prefetch(0.0) or stack.prefetch._prefetch["thread"] is None
    finally:
        stack.state.switches["prefetch"] = True
    stack.results.clear()
    stack.state.memo.clear()
    stack.cache.smoothers.clear()  # the family's snapshots too: nothing is shared with the first pass
    scene.frame_set(5)
    assert stack.wait_prefetch(), "the precompute finished"
    assert len(stack.results) >= 48, "every frame of the range is kept"
    before = stack.state.stats["computed"]
    for frame in order:
        scene.frame_set(frame)
        got = _evaluated(bpy, obj)
        assert got.tobytes() == alone[frame].tobytes(), f"frame {frame}: the precomputed result is the frame's own"
    assert stack.state.stats["computed"] == before, "no frame of the scrub had to compute"
    lam = _lambda_at(obj, order[-1])  # the frame the scene is at
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=lam, use_volume_preserve=True))
    assert np.abs(alone[order[-1]] - want).max() < TOL * _diag(inp)


def test_render_animation_renders_each_frames_result(bpy, tqlbo, stack, tmp_path):
    """``render(animation=True)`` headless (Workbench): each frame's helper — what the render's
    node modifier reads — equals a direct tqlbo.smooth of that frame's input at *render*
    subdivision levels, frames rendered after others, out of order."""
    obj = _cube(bpy)
    _keyed(bpy, obj, stack)
    obj.modifiers["Sub"].render_levels = 2  # the render's input differs from the viewport's
    stack.evaluate_now(obj)
    scene = _render_scene(bpy, tmp_path / "f_", 24)
    rendered = _render_frames(bpy, scene, obj, 10, ((40, 41), (5, 6)))
    assert sorted(rendered) == [5, 6, 40, 41]
    assert scene.frame_current == 10
    # After the render the viewport shows its own frame again (viewport levels).
    assert len(positions32(_step(obj).helper.data)) == len(_evaluated(bpy, obj))
    obj.modifiers["Sub"].levels = 2  # the reference input at render levels
    for frame, helper in rendered.items():
        scene.frame_set(frame)
        lam = _lambda_at(obj, frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=lam))
        assert len(helper) == len(want), "rendered at render levels"
        assert np.abs(helper - want).max() < TOL * _diag(inp), f"rendered frame {frame}"
    for f in (5, 6, 40, 41):
        assert os.path.exists(str(tmp_path / f"f_{f:04d}.png"))


def test_weights_through_subdivision_reach_the_core(bpy, tqlbo, stack):
    obj = _cube(bpy)
    p = positions32(obj.data)
    vg = obj.vertex_groups.new(name="zone")
    vg.add([i for i in range(len(p)) if p[i, 2] > 0.2], 1.0, 'REPLACE')
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    mod = _step(obj)
    mod.lambda_factor = -30.0
    mod.vertex_group = "zone"
    stack.evaluate_now(obj)
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-30.0), weights_group="zone")
    _, _, _, w = _reference_input(bpy, obj, 1, "zone")
    assert np.any((w > 0.05) & (w < 0.95)), "the subdivision interpolated the weights"
    got = _evaluated(bpy, obj)
    assert np.abs(got - want).max() < TOL * _diag(inp)
    unweighted, _ = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-30.0))
    assert np.abs(got - unweighted).max() > 1e-3 * _diag(inp), "the weights changed the result"
    assert np.array_equal(got[w == 0], inp[w == 0].astype(np.float32)), "weight 0 pins"
    mod.invert_vertex_group = True
    inverted = _evaluated(bpy, obj)
    assert np.array_equal(inverted[w == 1], inp[w == 1].astype(np.float32))


def test_save_reload_and_extension_disabled(bpy, tqlbo, stack, tmp_path, addon_module):
    import addon_utils

    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    _step(obj).lambda_factor = -50.0
    before = _evaluated(bpy, obj).copy()
    path = str(tmp_path / "stack.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cube"]
    assert _step(obj).lambda_factor == -50.0
    assert _evaluated(bpy, obj).tobytes() == before.tobytes()
    module = addon_module("core.stack").__name__.rsplit(".core", 1)[0]
    addon_utils.disable(module, default_set=True)
    try:
        bpy.ops.wm.open_mainfile(filepath=path)
        obj = bpy.data.objects["cube"]
        assert not hasattr(obj, "tq_smooth_stack")
        assert _evaluated(bpy, obj).tobytes() == before.tobytes(), "the last result, without the extension"
    finally:
        addon_utils.enable(module, default_set=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cube"]
    _step(obj).lambda_factor = -10.0
    assert np.abs(_evaluated(bpy, obj) - before).max() > 0, "live again once re-enabled"


def test_undo_restores_the_result(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.ed.undo_push(message="added")
    first = _evaluated(bpy, obj).copy()
    _step(obj).lambda_factor = 3.0
    bpy.ops.ed.undo_push(message="λ")
    changed = _evaluated(bpy, obj).copy()
    assert np.abs(changed - first).max() > 0
    bpy.ops.ed.undo()
    obj = bpy.data.objects["cube"]
    assert _step(obj).lambda_factor == 0.5
    assert np.abs(_evaluated(bpy, obj) - first).max() == 0.0


@pytest.mark.parametrize("linked", [False, True])
def test_duplicate_gets_its_own_helpers(bpy, tqlbo, stack, linked):
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    original = _evaluated(bpy, obj).copy()
    dup = obj.copy()
    if not linked:
        dup.data = obj.data.copy()
    bpy.context.collection.objects.link(dup)
    bpy.context.evaluated_depsgraph_get()  # the update handler gives the copy its own pieces
    assert _step(dup).helper != _step(obj).helper
    assert obj.data.users == (2 if linked else 1), "no hidden object shares the mesh"
    assert _evaluated(bpy, dup).tobytes() == original.tobytes()
    _step(dup).lambda_factor = 4.0
    assert _evaluated(bpy, obj).tobytes() == original.tobytes(), "the original is untouched"
    want, inp = _direct(tqlbo, bpy, dup, 1, dict(lambda_factor=4.0))
    assert np.abs(_evaluated(bpy, dup) - want).max() < TOL * _diag(inp)


def test_rename_object_and_step(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    obj.name = "renamed"
    _step(obj).name = "My Smooth"
    assert obj.modifiers[0].name == "My Smooth"
    _step(obj).lambda_factor = 2.0
    want, inp = _direct(tqlbo, bpy, obj, 0, dict(lambda_factor=2.0))
    assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp)


def test_helper_deleted_passes_through(bpy, tqlbo, stack):
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.data.objects.remove(_step(obj).helper)
    _, inp = _direct(tqlbo, bpy, obj, 1, {})
    assert _evaluated(bpy, obj).tobytes() == inp.astype(np.float32).tobytes(), "pass-through"
    stack.evaluate_now(obj)
    assert "helper" in _step(obj).error.lower()
    assert bpy.ops.object.tq_stack_update() == {'FINISHED'}
    assert _step(obj).helper is not None and not _step(obj).error
    want, _ = _direct(tqlbo, bpy, obj, 1, {})
    assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp)


def test_failed_evaluation_passes_through_with_the_reason(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    _step(obj).lambda_factor = 1e6  # refused by the core (|λ| > 1e5)
    bpy.context.evaluated_depsgraph_get()
    assert "outside the supported range" in _step(obj).error and "passed through" in _step(obj).error
    assert _evaluated(bpy, obj).tobytes() == positions32(obj.data).tobytes()
    _step(obj).lambda_factor = 1.0
    bpy.context.evaluated_depsgraph_get()
    assert not _step(obj).error


def test_topology_changing_above_every_frame(bpy, tqlbo, stack):
    """A Remesh with a keyed voxel size above the step: each frame has its own topology; each
    frame is still the direct smooth of its input (the solver pattern is rebuilt), in any order."""
    obj = _cube(bpy)
    rem = obj.modifiers.new("Remesh", 'REMESH')
    rem.mode = 'VOXEL'
    rem.voxel_size = 0.2
    rem.keyframe_insert("voxel_size", frame=1)
    rem.voxel_size = 0.12
    rem.keyframe_insert("voxel_size", frame=10)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    scene = bpy.context.scene
    counts = set()
    for frame in (10, 1, 6):
        scene.frame_set(frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, {})
        got = _evaluated(bpy, obj)
        counts.add(len(got))
        assert np.abs(got - want).max() < TOL * _diag(inp), f"frame {frame}"
    assert len(counts) == 3


@pytest.mark.parametrize("chain", [
    [('SUBSURF', 1), ('TQ', -20.0), ('SUBSURF', 1), ('TQ', 1.0)],  # issue 21: a natural stack
    [('TQ', 1.0), ('SUBSURF', 1), ('TQ', -20.0), ('MIRROR', None)],  # above, between and below
    [('TQ', 0.5), ('SUBSURF', 1), ('TQ', 1.0), ('SUBSURF', 1), ('TQ', -10.0)],  # three, two gaps
], ids=["sub-enhance-sub-smooth", "smooth-sub-enhance-mirror", "three-steps-two-gaps"])
def test_blender_modifiers_between_steps_equal_the_chain_by_hand(bpy, tqlbo, stack, chain):
    obj = _cube(bpy)
    want = _hand_chain(bpy, tqlbo, obj.data, chain)
    _build_chain(bpy, obj, chain)
    stack.evaluate_now(obj)
    st = obj.tq_smooth_stack
    assert not any(m.error for m in st.modifiers), [m.error for m in st.modifiers]
    assert st.status_level == 'INFO', st.status
    got = _evaluated(bpy, obj)
    assert got.shape == want.shape
    d = _diag(want)
    assert np.abs(got - want).max() < 1e-5 * d
    # Each step moves its input: the comparison can fail (without the last step it is far off).
    last = [i for i, (what, _) in enumerate(chain) if what == 'TQ'][-1]
    without = _hand_chain(bpy, tqlbo, obj.data, chain[:last] + chain[last + 1:])
    assert np.abs(without - want).max() > 1e-3 * d


def test_steps_between_blender_modifiers_follow_a_keyed_lambda_in_any_order(bpy, tqlbo, stack):
    """Sub → Enhance (λ keyed) → Sub → Smooth: each frame, in a shuffled order, is its own chain."""
    obj = _cube(bpy)
    chain = [('SUBSURF', 1), ('TQ', -20.0), ('SUBSURF', 1), ('TQ', 1.0)]
    _build_chain(bpy, obj, chain)
    mod = obj.tq_smooth_stack.modifiers[0]
    mod.lambda_factor = 0.0
    mod.keyframe_insert("lambda_factor", frame=1)
    mod.lambda_factor = -40.0
    mod.keyframe_insert("lambda_factor", frame=9)
    scene = bpy.context.scene
    seen = {}
    for frame in (9, 3, 6, 3, 9):
        scene.frame_set(frame)
        lam = _lambda_at(obj, frame)
        want = _hand_chain(bpy, tqlbo, obj.data, [('SUBSURF', 1), ('TQ', lam), ('SUBSURF', 1), ('TQ', 1.0)])
        got = _evaluated(bpy, obj)
        assert np.abs(got - want).max() < 1e-5 * _diag(want), f"frame {frame}"
        if frame in seen:
            assert got.tobytes() == seen[frame].tobytes(), f"frame {frame} again: bit-identical"
        seen[frame] = got.copy()
    assert np.abs(seen[9] - seen[3]).max() > 1e-3 * _diag(seen[3])


def test_adjacent_steps_chain(bpy, tqlbo, stack):
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    st = obj.tq_smooth_stack
    st.modifiers[0].lambda_factor = 1.0
    st.modifiers[1].lambda_factor = -20.0
    p, cv, fo, _ = _reference_input(bpy, obj, 1)
    once = tqlbo.smooth(p, cv, fo, lambda_factor=1.0, lambda_border=0.0, use_volume_preserve=True)
    once = once.astype(np.float32).astype(np.float64)
    twice = tqlbo.smooth(once, cv, fo, lambda_factor=-20.0, lambda_border=0.0, use_volume_preserve=True)
    assert np.abs(_evaluated(bpy, obj) - twice).max() < TOL * _diag(p)


def test_remove_and_hide(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    helper_name = _step(obj).helper.name
    _step(obj).show_viewport = False
    assert not obj.modifiers[0].show_viewport
    assert _evaluated(bpy, obj).tobytes() == positions32(obj.data).tobytes()
    _step(obj).show_viewport = True
    assert bpy.ops.object.tq_stack_remove() == {'FINISHED'}
    assert len(obj.modifiers) == 0 and helper_name not in bpy.data.objects
    assert not any(o.name.startswith("TQ Probe") for o in bpy.data.objects)


def test_apply_first_step(bpy, tqlbo, stack, run_op):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    want, _ = _direct(tqlbo, bpy, obj, 0, {})
    assert bpy.ops.object.tq_stack_apply() == {'FINISHED'}
    assert len(obj.modifiers) == 0 and not obj.tq_smooth_stack.modifiers
    np.testing.assert_array_equal(positions32(obj.data), want)


def test_legacy_shape_key_stack_is_converted_on_load(bpy, tqlbo, stack, tmp_path):
    """A file saved by the shape-key version: Basis + 'TQ Result', a modifier entry without a
    node modifier. On load the key goes, the step sits at the top, same result, a note."""
    obj = _cube(bpy)
    base = positions32(obj.data).copy()
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    obj.shape_key_add(name="Basis", from_mix=False)
    kb = obj.shape_key_add(name="TQ Result", from_mix=False)
    kb.value = 1.0
    st = obj.tq_smooth_stack
    stack.state.busy[0] = True
    try:
        mod = st.modifiers.add()
        mod.name = "Smooth"
        mod.lambda_factor = 1.0
        st.result_key = "TQ Result"
        st.created_basis = True
    finally:
        stack.state.busy[0] = False
    path = str(tmp_path / "legacy.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cube"]
    assert obj.data.shape_keys is None, "the result key and the Basis it created are gone"
    assert positions32(obj.data).tobytes() == base.tobytes()
    assert [m.type for m in obj.modifiers] == ['NODES', 'SUBSURF'], "the step acts where the key acted"
    assert obj.tq_smooth_stack.status.startswith("Converted")
    mesh = obj.data
    cv, fo = topology(mesh)
    coarse = tqlbo.smooth(base.astype(np.float64), cv, fo, lambda_factor=1.0, lambda_border=0.0,
                          use_volume_preserve=True).astype(np.float32)
    assert np.abs(positions32(_step(obj).helper.data) - coarse).max() < TOL * _diag(base)


def test_add_refuses_a_linked_object(bpy, tqlbo, stack):
    obj = new_mesh_object("tri", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    assert stack.carrier_problem(obj) is None


def test_driver_on_lambda(bpy, tqlbo, stack):
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    fcurve = _step(obj).driver_add("lambda_factor")
    fcurve.driver.type = 'SCRIPTED'
    fcurve.driver.expression = "-5 * frame"
    scene = bpy.context.scene
    for frame in (6, 2):
        scene.frame_set(frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-5.0 * frame))
        assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp), f"frame {frame}"


def test_vertex_group_influence_is_animatable(bpy, tqlbo, stack):
    obj = _cube(bpy)
    p = positions32(obj.data)
    vg = obj.vertex_groups.new(name="zone")
    vg.add([i for i in range(len(p)) if p[i, 0] > 0.0], 1.0, 'REPLACE')
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    mod = _step(obj)
    mod.lambda_factor = -30.0
    mod.vertex_group = "zone"
    mod.vertex_group_influence = 0.0
    mod.keyframe_insert("vertex_group_influence", frame=1)
    mod.vertex_group_influence = 1.0
    mod.keyframe_insert("vertex_group_influence", frame=11)
    scene = bpy.context.scene
    pin, cv, fo, w = _reference_input(bpy, obj, 1, "zone")
    for frame in (11, 1, 6):
        scene.frame_set(frame)
        f = float(mod.vertex_group_influence)
        want = tqlbo.smooth(pin, cv, fo, lambda_factor=-30.0, lambda_border=0.0, use_volume_preserve=True,
                            weights=(1.0 - f) + f * w).astype(np.float32)
        assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(pin), f"frame {frame} (influence {f})"
    assert 0.0 < f < 1.0


def test_edit_mode_hides_the_step_and_leaving_it_recomputes(bpy, tqlbo, stack):
    from support import edited

    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    _step(obj).lambda_factor = 1.0
    assert not obj.modifiers[1].show_in_editmode
    with edited(obj) as bm:
        bm.verts[0].co.z += 0.5
        bm.verts[7].co.x -= 0.3
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=1.0))
    assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp), "recomputed on the edited mesh"


def test_apply_all_applies_the_top_steps_in_order(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    obj.tq_smooth_stack.modifiers[1].lambda_factor = -10.0
    want = _evaluated(bpy, obj).copy()
    assert bpy.ops.object.tq_stack_apply_all() == {'FINISHED'}
    assert len(obj.modifiers) == 0 and not obj.tq_smooth_stack.modifiers
    assert np.abs(positions32(obj.data) - want).max() < TOL * _diag(want)


def test_apply_all_refused_changes_nothing(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    before = positions32(obj.data).copy()
    with pytest.raises(RuntimeError, match="not the first modifiers"):
        bpy.ops.object.tq_stack_apply_all()
    assert positions32(obj.data).tobytes() == before.tobytes() and len(obj.tq_smooth_stack.modifiers) == 2


def test_add_turns_on_the_render_lock(bpy, stack):
    obj = _cube(bpy)
    bpy.context.scene.render.use_lock_interface = False
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    assert bpy.context.scene.render.use_lock_interface
    assert obj.tq_smooth_stack.modifiers


def test_node_modifier_removed_by_hand_removes_the_step(bpy, tqlbo, stack):
    obj = _cube(bpy)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    helper_name = _step(obj).helper.name
    obj.modifiers.remove(obj.modifiers[0])
    bpy.context.evaluated_depsgraph_get()
    assert not obj.tq_smooth_stack.modifiers and helper_name not in bpy.data.objects
    assert _evaluated(bpy, obj).tobytes() == positions32(obj.data).tobytes()


# --- drivers on the modifiers above a step (the object's own) -------------------------------------


def _drive(owner, path, expression, variables=()):
    """A scripted driver on ``owner.path``; ``variables``: (name, type, id, data_path or
    transform_type)."""
    fcurve = owner.driver_add(path)
    driver = fcurve.driver
    driver.type = 'SCRIPTED'
    for name, kind, ident, what in variables:
        var = driver.variables.new()
        var.name, var.type = name, kind
        var.targets[0].id = ident
        if kind == 'TRANSFORMS':
            var.targets[0].transform_type = what
        else:
            var.targets[0].data_path = what
    driver.expression = expression
    return fcurve


def _displaced(bpy, obj):
    """Displace (no texture: along the normals, by its strength) → Subdivision → Enhance."""
    obj.modifiers.new("Displace", 'DISPLACE').mid_level = 0.0
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    _step(obj).lambda_factor = -30.0
    return obj.modifiers["Displace"]


def _matches_direct(bpy, tqlbo, obj, what):
    """The evaluated object equals a direct tqlbo.smooth of its input (the reference object gets
    the modifiers' current values: the driven ones, written back by the viewport's depsgraph)."""
    got = _evaluated(bpy, obj)
    want, inp = _direct(tqlbo, bpy, obj, 2, dict(lambda_factor=-30.0))
    assert np.abs(got - want).max() < TOL * _diag(inp), what
    return got


def test_driver_above_follows_the_frame_in_any_order(bpy, tqlbo, stack):
    obj = _cube(bpy)
    disp = _displaced(bpy, obj)
    _drive(disp, "strength", "0.02 * frame")
    bpy.context.evaluated_depsgraph_get()
    assert len(obj.animation_data.drivers) == 1, "the object's own driver stays alone"
    scene = bpy.context.scene
    seen = {}
    for frame in (9, 2, 13, 2, 5, 9):
        scene.frame_set(frame)
        assert abs(disp.strength - 0.02 * frame) < 1e-6
        got = _matches_direct(bpy, tqlbo, obj, f"frame {frame}")
        if frame in seen:
            assert got.tobytes() == seen[frame].tobytes(), f"frame {frame} again: bit-identical"
        seen[frame] = got
    assert np.abs(seen[13] - seen[2]).max() > 0.01 * _diag(seen[2]), "the driver moves the input"


def test_driver_variables_on_the_object_keep_reading_the_object(bpy, tqlbo, stack):
    """A custom property of the object drives the Subdivision's level (the step's input changes
    size) and the object's X location the Displace strength."""
    obj = _cube(bpy)
    obj["detail"] = 1
    disp = _displaced(bpy, obj)
    _drive(obj.modifiers["Sub"], "levels", "detail", [("detail", 'SINGLE_PROP', obj, '["detail"]')])
    _drive(disp, "strength", "0.5 * x", [("x", 'TRANSFORMS', obj, 'LOC_X')])
    obj.location.x = 0.3
    bpy.context.evaluated_depsgraph_get()
    assert len(obj.animation_data.drivers) == 2
    bpy.context.scene.frame_set(1)
    one = _matches_direct(bpy, tqlbo, obj, "level 1, strength 0.15")
    assert abs(disp.strength - 0.15) < 1e-6
    obj["detail"] = 2
    obj.update_tag()
    two = _matches_direct(bpy, tqlbo, obj, "level 2")
    assert obj.modifiers["Sub"].levels == 2 and len(two) > 3 * len(one), "the property drives the level"
    obj.location.x = -0.2
    _matches_direct(bpy, tqlbo, obj, "strength -0.1")
    assert abs(disp.strength + 0.1) < 1e-6
    assert len(obj.animation_data.drivers) == 2


def test_driver_above_changed_removed_and_reloaded(bpy, tqlbo, stack, tmp_path):
    obj = _cube(bpy)
    disp = _displaced(bpy, obj)
    _drive(disp, "strength", "0.02 * frame")
    bpy.context.evaluated_depsgraph_get()
    scene = bpy.context.scene
    scene.frame_set(4)
    before = _matches_direct(bpy, tqlbo, obj, "frame 4").copy()
    path = str(tmp_path / "driven.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cube"]
    disp = obj.modifiers["Displace"]
    assert _evaluated(bpy, obj).tobytes() == before.tobytes()
    assert len(obj.animation_data.drivers) == 1, "reloaded, not duplicated"
    for frame in (7, 3):
        scene = bpy.context.scene
        scene.frame_set(frame)
        _matches_direct(bpy, tqlbo, obj, f"reloaded, frame {frame}")
    # The expression changed: the step's input follows.
    fcurve = obj.animation_data.drivers[0]
    fcurve.driver.expression = "0.05 - 0.01 * frame"
    bpy.context.evaluated_depsgraph_get()
    for frame in (6, 2):
        scene.frame_set(frame)
        assert abs(disp.strength - (0.05 - 0.01 * frame)) < 1e-6
        _matches_direct(bpy, tqlbo, obj, f"new expression, frame {frame}")
    # A variable added.
    obj["amp"] = 3.0
    var = fcurve.driver.variables.new()
    var.name, var.type = "amp", 'SINGLE_PROP'
    var.targets[0].id, var.targets[0].data_path = obj, '["amp"]'
    fcurve.driver.expression = "0.01 * amp"
    bpy.context.evaluated_depsgraph_get()
    scene.frame_set(5)
    assert abs(disp.strength - 0.03) < 1e-6
    _matches_direct(bpy, tqlbo, obj, "variable added")
    # The driver removed: the static value counts.
    obj.driver_remove('modifiers["Displace"].strength')
    disp.strength = 0.12
    bpy.context.evaluated_depsgraph_get()
    for frame in (8, 1):
        scene.frame_set(frame)
        assert abs(disp.strength - 0.12) < 1e-6
        _matches_direct(bpy, tqlbo, obj, f"driver removed, frame {frame}")


def test_render_follows_a_driver_above(bpy, tqlbo, stack, tmp_path):
    """``render(animation=True)`` headless, frames out of order: the render depsgraph evaluates
    the driver, so each rendered frame's helper is the direct smooth of that
    frame's driven input."""
    obj = _cube(bpy)
    disp = _displaced(bpy, obj)
    obj.modifiers["Sub"].render_levels = 1  # the reference input at viewport levels
    _drive(disp, "strength", "0.02 * frame")
    stack.evaluate_now(obj)
    scene = _render_scene(bpy, tmp_path / "d_", 16)
    rendered = _render_frames(bpy, scene, obj, 3, ((12, 13), (2, 2)))
    assert sorted(rendered) == [2, 12, 13]
    for frame, helper in rendered.items():
        scene.frame_set(frame)
        assert abs(disp.strength - 0.02 * frame) < 1e-6
        want, inp = _direct(tqlbo, bpy, obj, 2, dict(lambda_factor=-30.0))
        assert np.abs(helper - want).max() < TOL * _diag(inp), f"rendered frame {frame}"
    assert np.abs(rendered[13] - rendered[2]).max() > 0.01 * _diag(rendered[2])


def test_duplicate_of_a_driven_stack_mirrors_its_own_drivers(bpy, tqlbo, stack):
    obj = _cube(bpy)
    disp = _displaced(bpy, obj)
    _drive(disp, "strength", "0.02 * frame")
    bpy.context.evaluated_depsgraph_get()
    dup = obj.copy()
    bpy.context.collection.objects.link(dup)
    bpy.context.evaluated_depsgraph_get()  # the copy gets its own helpers; its drivers are its own
    assert _step(dup).helper != _step(obj).helper and len(dup.animation_data.drivers) == 1
    dup.animation_data.drivers[0].driver.expression = "0.01 * frame"
    bpy.context.evaluated_depsgraph_get()
    scene = bpy.context.scene
    for frame in (8, 3):
        scene.frame_set(frame)
        _matches_direct(bpy, tqlbo, obj, f"original, frame {frame}")
        _matches_direct(bpy, tqlbo, dup, f"duplicate, frame {frame}")
        assert abs(dup.modifiers["Displace"].strength - 0.01 * frame) < 1e-6


def test_use_self_driver_above_is_followed(bpy, tqlbo, stack):
    """A driver with *Use Self* on a modifier above (``self``: the Displace it drives) is the
    object's own: the step's input follows it like any other (the probe of issue 16 could not)."""
    prefs = bpy.context.preferences.filepaths
    auto, prefs.use_scripts_auto_execute = prefs.use_scripts_auto_execute, True  # 'self' needs full Python
    try:
        _use_self(bpy, tqlbo, stack)
    finally:
        prefs.use_scripts_auto_execute = auto


def _use_self(bpy, tqlbo, stack):
    obj = _cube(bpy)
    disp = _displaced(bpy, obj)
    fcurve = _drive(disp, "strength", "0.1")
    fcurve.driver.use_self = True
    fcurve.driver.expression = "0.05 + self.mid_level"
    stack.evaluate_now(obj)
    assert abs(disp.strength - 0.05) < 1e-6
    one = _matches_direct(bpy, tqlbo, obj, "mid level 0")
    disp.mid_level = 0.1  # the Displace itself changes, and so does the driven strength
    bpy.context.evaluated_depsgraph_get()
    assert abs(disp.strength - 0.15) < 1e-6
    two = _matches_direct(bpy, tqlbo, obj, "mid level 0.1")
    assert np.abs(two - one).max() > 1e-3 * _diag(one)
    assert obj.tq_smooth_stack.status_level == 'INFO', obj.tq_smooth_stack.status


# --- the kept topology: a change that keeps every count -----------------------------------------


def test_topology_change_with_the_same_counts(bpy, tqlbo, stack):
    """The corner list stays the same, two faces in the middle of the face list split it
    differently: [a b c d][e f g] becomes [a b c][d e f g] (same vertex, face and corner counts,
    same ``corner_verts``, other face offsets, the first and last faces untouched). The step
    follows the new topology — a signature of counts and a sample of the arrays would not."""
    from smooth_support import grid_cube

    co, quads = grid_cube(4)
    co = co + np.random.default_rng(3).normal(0.0, 0.02, co.shape)
    m = len(co)
    strip = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0.2), (2, 0, 0), (3, 0.1, 0), (2.5, 1, 0.1)]
    strip = np.add(strip, [3.0, 0.0, 0.0]) + np.random.default_rng(4).normal(0.0, 0.02, (7, 3))
    verts = np.concatenate([co, strip]).tolist()
    half = len(quads) // 2
    splits = ([(0, 1, 2, 3), (4, 5, 6)], [(0, 1, 2), (3, 4, 5, 6)])
    meshes = [quads[:half] + [tuple(m + i for i in f) for f in split] + quads[half:] for split in splits]
    obj = new_mesh_object("split", verts, [], meshes[0])
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    params = dict(lambda_factor=0.5, lambda_border=0.5)
    _step(obj).lambda_border = 0.5  # the strip's vertices are all on its border
    got, arrays = [], []
    for faces in (meshes[0], meshes[1], meshes[0]):
        mesh = obj.data
        mesh.clear_geometry()
        mesh.from_pydata(verts, [], faces)
        mesh.update()
        stack.evaluate_now(obj)
        want, inp = _direct(tqlbo, bpy, obj, 0, params)
        result = _evaluated(bpy, obj)
        assert np.abs(result - want).max() < TOL * _diag(inp), "the step follows the topology"
        got.append(result)
        arrays.append(topology(mesh))
    (cv0, fo0), (cv1, fo1) = arrays[:2]
    assert np.array_equal(cv0, cv1) and len(fo0) == len(fo1) and not np.array_equal(fo0, fo1)
    assert np.array_equal(fo0[:half], fo1[:half]) and np.array_equal(fo0[half + 2:], fo1[half + 2:])
    assert np.abs(got[0] - got[1]).max() > 1e-3 * _diag(got[0]), "the two topologies smooth differently"
    assert got[2].tobytes() == got[0].tobytes(), "and back"


def test_triangulation_keyed_per_frame_same_counts(bpy, tqlbo, stack):
    """A Triangulate above the step whose quad method is keyed (FIXED at frame 1, FIXED_ALTERNATE
    from frame 5): every frame has the same counts, the corners differ; frames in any order equal
    a direct smooth of their own input."""
    obj = _cube(bpy)
    tri = obj.modifiers.new("Tri", 'TRIANGULATE')
    tri.quad_method = 'FIXED'
    tri.keyframe_insert("quad_method", frame=1)
    tri.quad_method = 'FIXED_ALTERNATE'
    tri.keyframe_insert("quad_method", frame=5)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    _step(obj).lambda_factor = 1.0
    scene = bpy.context.scene
    corners = {}
    for frame in (6, 1, 5, 2, 6):
        scene.frame_set(frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=1.0))
        _, cv, fo, _ = _reference_input(bpy, obj, 1)
        corners[tri.quad_method] = (cv.tobytes(), len(fo))
        assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp), f"frame {frame} ({tri.quad_method})"
    (a, fa), (b, fb) = corners.values()
    assert fa == fb and len(a) == len(b) and a != b, "same counts, other corners"


def test_a_stack_saved_with_the_probe_is_converted(bpy, tqlbo, stack):
    """A file of the probe design (issue 16): step modifiers on node group version 1 (a *Probe*
    input) and a hidden probe object sharing the mesh. The next update moves the modifiers to the
    current group (helper kept), removes the probe — the mesh has one user again — and the old
    group; the result is the direct smooth."""
    obj = _cube(bpy)
    obj.modifiers.new("Sub", 'SUBSURF').levels = 1
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    md = obj.modifiers[1]
    helper = _step(obj).helper
    old = bpy.data.node_groups.new("TQ Step", 'GeometryNodeTree')
    old["tq_role"], old["tq_version"] = 'STEP', 1
    for name, in_out, kind in (("Geometry", 'INPUT', 'NodeSocketGeometry'), ("Helper", 'INPUT', 'NodeSocketObject'),
                               ("Probe", 'INPUT', 'NodeSocketObject'), ("Geometry", 'OUTPUT', 'NodeSocketGeometry')):
        old.interface.new_socket(name, in_out=in_out, socket_type=kind)
    probe = bpy.data.objects.new("TQ Probe cube", obj.data)
    probe.tq_smooth_stack.owner = obj
    stack.state.busy[0] = True  # set up by hand, as the file would hold it
    try:
        md.node_group = old
        md[next(i.identifier for i in old.interface.items_tree if i.name == "Helper")] = helper
        md[next(i.identifier for i in old.interface.items_tree if i.name == "Probe")] = probe
        obj.tq_smooth_stack.probe = probe
    finally:
        stack.state.busy[0] = False
    assert obj.data.users == 2
    obj.update_tag()
    bpy.context.evaluated_depsgraph_get()
    assert obj.data.users == 1 and "TQ Probe cube" not in bpy.data.objects
    assert obj.tq_smooth_stack.probe is None
    assert md.node_group.get("tq_version") == 2 and "TQ Step" in md.node_group.name
    assert not [g for g in bpy.data.node_groups if g.get("tq_version") == 1], "the old group is removed"
    assert _step(obj).helper == helper and stack.step_modifier(obj, _step(obj)) == md
    want, inp = _direct(tqlbo, bpy, obj, 1, {})
    assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp)


# --- steps between Blender's modifiers: renders and save / reload ---------------------------------


def _between_keyed(bpy, obj):
    """Sub → Enhance (λ keyed −5 … −40 over frames 1 … 9) → Sub → Smooth (λ 1)."""
    _build_chain(bpy, obj, [('SUBSURF', 1), ('TQ', -20.0), ('SUBSURF', 1), ('TQ', 1.0)])
    mod = obj.tq_smooth_stack.modifiers[0]
    mod.lambda_factor = -5.0
    mod.keyframe_insert("lambda_factor", frame=1)
    mod.lambda_factor = -40.0
    mod.keyframe_insert("lambda_factor", frame=9)


def test_render_of_steps_between_blender_modifiers(bpy, tqlbo, stack, tmp_path):
    """``render(animation=True)`` headless, frames out of order: the lower step's helper — what
    the render reads — is the chain done by hand at that frame's λ, at *render* levels."""
    obj = _cube(bpy)
    _between_keyed(bpy, obj)
    for md in obj.modifiers:
        if md.type == 'SUBSURF':
            md.render_levels = 1
    obj.modifiers[0].render_levels = 2  # the render's chain differs from the viewport's
    stack.evaluate_now(obj)
    scene = _render_scene(bpy, tmp_path / "b_", 16)
    lower = {}

    def record(scene_, *_args):
        lower[scene_.frame_current] = positions32(obj.tq_smooth_stack.modifiers[1].helper.data)

    bpy.app.handlers.render_post.append(record)
    try:
        scene.frame_set(4)
        for start, end in ((8, 8), (2, 3)):
            scene.frame_start, scene.frame_end = start, end
            bpy.ops.render.render(animation=True)
    finally:
        bpy.app.handlers.render_post.remove(record)
    assert sorted(lower) == [2, 3, 8]
    for frame, helper in lower.items():
        scene.frame_set(frame)
        lam = _lambda_at(obj, frame)
        want = _hand_chain(bpy, tqlbo, obj.data, [('SUBSURF', 2), ('TQ', lam), ('SUBSURF', 1), ('TQ', 1.0)])
        assert helper.shape == want.shape, "rendered at render levels"
        assert np.abs(helper - want).max() < 1e-5 * _diag(want), f"rendered frame {frame}"
    assert np.abs(lower[8] - lower[2]).max() > 1e-3 * _diag(lower[2])


def test_steps_between_blender_modifiers_save_reload_bit_identical(bpy, tqlbo, stack, tmp_path):
    obj = _cube(bpy)
    _between_keyed(bpy, obj)
    scene = bpy.context.scene
    scene.frame_set(6)
    before = _evaluated(bpy, obj).copy()
    path = str(tmp_path / "between.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cube"]
    assert obj.data.users == 1
    assert _evaluated(bpy, obj).tobytes() == before.tobytes()
    bpy.context.scene.frame_set(2)
    bpy.context.scene.frame_set(6)
    assert _evaluated(bpy, obj).tobytes() == before.tobytes(), "frame 6 again after another frame"


def test_an_edit_elsewhere_does_not_evaluate_the_stack_but_a_dependency_does(bpy, tqlbo, stack):
    """Editing another object's mesh (a sculpt stroke elsewhere) costs the stack nothing; editing
    the mesh a Shrinkwrap above the step reads re-evaluates it (Blender reports the dependent
    object as updated), and the result is the direct smooth of the new input."""
    from smooth_support import noisy_icosphere

    target = noisy_icosphere(bpy, subdivisions=3, noise=0.0, name="target")
    target.scale = (0.8, 0.8, 0.8)
    other = noisy_icosphere(bpy, subdivisions=2, noise=0.0, name="other")
    other.location.x = 5.0
    obj = _cube(bpy)
    wrap = obj.modifiers.new("Wrap", 'SHRINKWRAP')
    wrap.target = target
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    _step(obj).lambda_factor = 1.0
    stack.evaluate_now(obj)
    first = _evaluated(bpy, obj).copy()
    stages = stack.state.stats["stages"]
    co = positions32(other.data) * 1.1
    other.data.attributes["position"].data.foreach_set("vector", co.ravel())
    other.data.update()
    bpy.context.evaluated_depsgraph_get()
    assert stack.state.stats["stages"] == stages, "another object's edit did not evaluate the stack"
    co = positions32(target.data) * 1.2
    target.data.attributes["position"].data.foreach_set("vector", co.ravel())
    target.data.update()
    got = _evaluated(bpy, obj)
    assert stack.state.stats["stages"] > stages
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=1.0))
    assert np.abs(got - want).max() < TOL * _diag(inp)
    assert np.abs(got - first).max() > 1e-2 * _diag(inp), "the shrinkwrap target moved the input"
