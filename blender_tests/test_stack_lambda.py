# SPDX-License-Identifier: GPL-3.0-or-later
"""The λ slider of a TQ step (issue 23): a change that touches only the object reuses the step's
kept input instead of a stage evaluation (``core/stack/inputs.py``), and a frame whose input does
not depend on the frame does too. Each test compares with the captured path or with a direct
``tqlbo.smooth`` of an independently evaluated input, after different histories, and checks that
anything else changed in the same update is seen (a modifier above, the mesh, a shape key, the
transform under a modifier that reads it)."""

import numpy as np
import pytest
from smooth_support import noisy_quad_cube, positions32
from test_stack import TOL, _diag, _direct, _evaluated, _step


@pytest.fixture
def stack(addon_module):
    return addon_module("core.stack")


def _setup(bpy, level=1, lam=-30.0):
    obj = noisy_quad_cube(6, noise=0.02, name="cube")
    bpy.context.view_layer.objects.active = obj
    sub = obj.modifiers.new("Sub", 'SUBSURF')
    sub.levels = sub.render_levels = level
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    _step(obj).lambda_factor = lam
    return obj


def _forget(stack):
    """Drop every kept result and Smoother: the next evaluation solves from nothing."""
    stack.results.clear()
    stack.state.memo.clear()
    stack.cache.smoothers.clear()


def test_a_lambda_change_reuses_the_input_and_equals_the_captured_path(bpy, tqlbo, stack):
    # (The reference input is made once at the end: an object sharing the mesh, made and removed
    # between λ changes, crashes Blender in the next evaluations — also before issue 23.)
    obj = _setup(bpy)
    stack.evaluate_now(obj)
    mod = _step(obj)
    for lam in (-31.0, -12.5, -47.25):
        reused, stages = stack.state.stats["reused"], stack.state.stats["stages"]
        mod.lambda_factor = lam
        got = _evaluated(bpy, obj).copy()
        assert stack.state.stats["reused"] == reused + 1, "the kept input stood for the capture"
        assert stack.state.stats["stages"] == stages + 1, "one evaluation: the final one"
        # The captured path, from nothing, gives the same bits.
        _forget(stack)
        stack.state.switches["reuse_input"] = False
        try:
            mod.lambda_factor = lam + 1.0
            _evaluated(bpy, obj)
            _forget(stack)
            stages = stack.state.stats["stages"]
            mod.lambda_factor = lam
            captured = _evaluated(bpy, obj)
            assert stack.state.stats["stages"] == stages + 2, "captured: the stage and the final evaluation"
        finally:
            stack.state.switches["reuse_input"] = True
        assert captured.tobytes() == got.tobytes(), f"λ = {lam}: the kept input is the captured one"
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-47.25))
    assert np.abs(got - want).max() < TOL * _diag(inp)


def test_the_same_lambda_after_different_histories_is_bit_identical(bpy, tqlbo, stack):
    obj = _setup(bpy)
    mod = _step(obj)
    results = []
    for history in ((-2.0, -9.0), (-80.0,), (-20.0, 3.0, -19.0)):
        _forget(stack)
        for lam in history:
            mod.lambda_factor = lam
            _evaluated(bpy, obj)
        stack.results.clear()  # computed again, on the Smoother this history left (kept operator)
        mod.lambda_factor = -20.0
        results.append(_evaluated(bpy, obj).copy())
    assert all(r.tobytes() == results[0].tobytes() for r in results[1:])
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-20.0))
    assert np.abs(results[0] - want).max() < TOL * _diag(inp)


@pytest.mark.parametrize("change", ["levels", "mesh", "shape_key", "modifier_hidden", "vertex_group"])
def test_anything_else_changed_with_lambda_is_seen(bpy, tqlbo, stack, change):
    """λ and something the input depends on changed before one depsgraph evaluation: the input is
    captured again (the result is that of the new input, not of the kept one)."""
    obj = _setup(bpy)
    mod = _step(obj)
    p = positions32(obj.data)
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Bulge")
    key.points.foreach_set("co", (p * 1.3).ravel())
    key.value = 0.0
    stack.evaluate_now(obj)
    reused = stack.state.stats["reused"]
    mod.lambda_factor = -24.0
    _evaluated(bpy, obj)
    assert stack.state.stats["reused"] == reused + 1, "λ alone: the kept input (shape keys fingerprinted)"
    mod.lambda_factor = -25.0
    upto, weights = 1, None
    if change == "levels":
        obj.modifiers["Sub"].levels = 2
    elif change == "mesh":
        co = positions32(obj.data)
        co[:, 0] *= 1.5
        obj.data.shape_keys.key_blocks["Basis"].points.foreach_set("co", co.ravel())
        obj.data.attributes["position"].data.foreach_set("vector", co.ravel())
        obj.data.update()
    elif change == "shape_key":
        key.value = 0.5
    elif change == "modifier_hidden":
        obj.modifiers["Sub"].show_viewport = False
        upto = 0
    else:  # an object with vertex groups is always captured (their weights are not fingerprinted)
        vg = obj.vertex_groups.new(name="zone")
        vg.add([i for i in range(len(p)) if p[i, 2] > 0.2], 1.0, 'REPLACE')
        mod.vertex_group, weights = "zone", "zone"
    got = _evaluated(bpy, obj)
    want, inp = _direct(tqlbo, bpy, obj, upto, dict(lambda_factor=-25.0), weights_group=weights)
    assert len(got) == len(want)
    assert np.abs(got - want).max() < TOL * _diag(inp), change


@pytest.mark.parametrize("mover", ["target", "cube"])
def test_a_modifier_reading_another_object_or_the_transform_is_followed(bpy, tqlbo, stack, mover):
    """A Cast towards an empty: moving the empty (another ID) or the object itself (its
    transform) together with λ is seen."""
    obj = _setup(bpy)
    target = bpy.data.objects.new("target", None)
    bpy.context.scene.collection.objects.link(target)
    cast = obj.modifiers.new("Cast", 'CAST')
    cast.factor, cast.object = 0.8, target
    cast.use_transform = True
    bpy.ops.object.modifier_move_to_index(modifier="Cast", index=0)
    stack.sort_steps(obj)
    mod = _step(obj)
    stack.evaluate_now(obj)
    reused = stack.state.stats["reused"]
    mod.lambda_factor = -22.0
    before = _evaluated(bpy, obj).copy()
    assert stack.state.stats["reused"] == reused + 1, "λ alone: the kept input"
    stack.results.clear()
    mod.lambda_factor = -21.0
    bpy.data.objects[mover].location.x += 0.4
    _evaluated(bpy, obj)
    assert stack.state.stats["reused"] == reused + 1, "captured again"
    mod.lambda_factor = -22.0
    got = _evaluated(bpy, obj)
    assert np.abs(got - before).max() > 1e-3 * _diag(before), "the move changed the input"
    if mover == "target":  # (the reference object sits at the origin: only the target can move)
        want, inp = _direct(tqlbo, bpy, obj, 2, dict(lambda_factor=-22.0))
        assert np.abs(got - want).max() < TOL * _diag(inp)
    else:  # the captured path from nothing
        _forget(stack)
        stack.state.switches["reuse_input"] = False
        try:
            mod.lambda_factor = -23.0
            _evaluated(bpy, obj)
            mod.lambda_factor = -22.0
            assert _evaluated(bpy, obj).tobytes() == got.tobytes()
        finally:
            stack.state.switches["reuse_input"] = True


@pytest.fixture
def no_prefetch(stack):
    stack.state.switches["prefetch"] = False
    yield
    stack.state.switches["prefetch"] = True


def _keyed(bpy):
    """The set-up with its step's λ keyed: 0 at frame 1, −60 at frame 20."""
    obj = _setup(bpy)
    mod = _step(obj)
    mod.lambda_factor = 0.0
    mod.keyframe_insert("lambda_factor", frame=1)
    mod.lambda_factor = -60.0
    mod.keyframe_insert("lambda_factor", frame=20)
    return obj


def test_frames_reuse_a_frame_independent_input_and_capture_an_animated_one(bpy, tqlbo, stack, no_prefetch):
    obj = _keyed(bpy)
    mod = _step(obj)
    scene = bpy.context.scene
    scene.frame_set(1)
    got, reused = {}, stack.state.stats["reused"]
    for frame in (12, 3, 20):
        scene.frame_set(frame)
        got[frame] = _evaluated(bpy, obj).copy()
    assert stack.state.stats["reused"] == reused + 3, "λ alone is keyed: the input stands"
    stack.state.switches["reuse_input"] = False
    try:
        for frame in got:
            _forget(stack)
            scene.frame_set(frame)
            assert _evaluated(bpy, obj).tobytes() == got[frame].tobytes(), f"frame {frame}: the captured result"
    finally:
        stack.state.switches["reuse_input"] = True
    # A keyed Subdivision level makes the input depend on the frame: captured every frame.
    sub = obj.modifiers["Sub"]
    sub.levels = 1
    sub.keyframe_insert("levels", frame=1)
    sub.levels = 2
    sub.keyframe_insert("levels", frame=20)
    reused, animated = stack.state.stats["reused"], {}
    for frame in (20, 1, 20, 12):
        scene.frame_set(frame)
        animated[frame] = _evaluated(bpy, obj).copy()
    assert stack.state.stats["reused"] == reused
    assert len(animated[20]) > len(animated[1]), "the keyed level"
    for frame, result in animated.items():
        scene.frame_set(frame)
        want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=float(mod.lambda_factor)))
        assert len(result) == len(want), frame
        assert np.abs(result - want).max() < TOL * _diag(inp), frame


def test_render_after_lambda_changes_is_the_exact_result(bpy, tqlbo, stack, tmp_path):
    """A render never reuses a kept input: after λ changes in the viewport, F12 renders the
    result of the render's own input (render levels differ from the viewport's)."""
    from test_stack import _render_frames, _render_scene

    obj = _setup(bpy)
    obj.modifiers["Sub"].render_levels = 2
    mod = _step(obj)
    for lam in (-10.0, -33.0):
        mod.lambda_factor = lam
        _evaluated(bpy, obj)
    scene = _render_scene(bpy, tmp_path / "f_", 16)
    rendered = _render_frames(bpy, scene, obj, 1, ((1, 1),))
    obj.modifiers["Sub"].levels = 2
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-33.0))
    assert len(rendered[1]) == len(want)
    assert np.abs(rendered[1] - want).max() < TOL * _diag(inp)


@pytest.fixture
def ahead(stack):
    """Compute ahead in the parameter's callback, as in an interactive session."""
    stack.state.switches["ahead"] = True
    yield
    stack.state.switches["ahead"] = None


def test_headless_scripts_do_not_compute_in_the_callback(bpy, stack):
    obj = _setup(bpy)
    stack.evaluate_now(obj)
    computed = stack.state.stats["computed"]
    _step(obj).lambda_factor = -17.0
    assert stack.state.stats["computed"] == computed, "a script may set several parameters: one solve later"
    _evaluated(bpy, obj)
    assert stack.state.stats["computed"] == computed + 1


def test_computed_ahead_in_the_callback_is_the_update_result(bpy, tqlbo, stack, ahead):
    obj = _setup(bpy)
    stack.evaluate_now(obj)
    mod = _step(obj)
    for lam in (-31.0, -12.5):
        computed, stages = stack.state.stats["computed"], stack.state.stats["stages"]
        mod.lambda_factor = lam
        assert stack.state.stats["computed"] == computed + 1, "solved in the callback"
        got = _evaluated(bpy, obj).copy()
        assert stack.state.stats["computed"] == computed + 1, "the update found it in the helper"
        assert stack.state.stats["stages"] == stages, "Blender's own re-evaluation showed it: no other"
        _forget(stack)
        stack.state.switches.update(reuse_input=False, ahead=False)
        try:
            mod.lambda_factor = lam + 1.0
            _evaluated(bpy, obj)
            _forget(stack)
            mod.lambda_factor = lam
            assert _evaluated(bpy, obj).tobytes() == got.tobytes(), f"λ = {lam}: the captured path's bits"
        finally:
            stack.state.switches.update(reuse_input=True, ahead=True)


def test_computed_ahead_then_the_mesh_changed_is_computed_again(bpy, tqlbo, stack, ahead):
    obj = _setup(bpy)
    stack.evaluate_now(obj)
    mod = _step(obj)
    computed = stack.state.stats["computed"]
    mod.lambda_factor = -26.0  # computed ahead on the kept input
    co = positions32(obj.data)
    co[:, 2] *= 1.4
    obj.data.attributes["position"].data.foreach_set("vector", co.ravel())
    obj.data.update()
    got = _evaluated(bpy, obj)
    assert stack.state.stats["computed"] == computed + 2, "the update saw the new mesh"
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-26.0))
    assert np.abs(got - want).max() < TOL * _diag(inp)


def test_a_frame_seen_before_costs_the_final_evaluation_only(bpy, tqlbo, stack, no_prefetch):
    """Scrubbing back over keyed frames: the kept input and the kept result — no stage; each
    frame's result is the one its first visit computed, bit for bit."""
    obj = _keyed(bpy)
    mod = _step(obj)
    scene = bpy.context.scene
    first = {}
    for frame in (7, 2, 19, 11):
        scene.frame_set(frame)
        first[frame] = _evaluated(bpy, obj).copy()
    stages, computed = stack.state.stats["stages"], stack.state.stats["computed"]
    order = (19, 2, 11, 7, 2)
    for frame in order:
        scene.frame_set(frame)
        assert _evaluated(bpy, obj).tobytes() == first[frame].tobytes(), frame
    assert stack.state.stats["computed"] == computed
    assert stack.state.stats["stages"] == stages + len(order), "the final evaluation only"
    scene.frame_set(15)  # never seen: solved
    assert stack.state.stats["computed"] == computed + 1
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=float(mod.lambda_factor)))
    assert np.abs(_evaluated(bpy, obj) - want).max() < TOL * _diag(inp)


@pytest.mark.parametrize("removed", [False, True])
def test_lambda_changes_after_an_object_was_added_do_not_crash(bpy, tqlbo, stack, removed):
    """An object added to the scene (and removed again) after the stack was evaluated, then two λ
    changes: before the view layer was made to evaluate first (``staging.Stages.sync``), the
    stage's ``Depsgraph.update()`` left a stale base and the second evaluation crashed Blender
    (``BKE_object_eval_eval_base_flags``) — this test then kills the test process."""
    obj = _setup(bpy)
    stack.evaluate_now(obj)
    mod = _step(obj)
    other = bpy.data.objects.new("other", bpy.data.meshes.new("other"))
    bpy.context.collection.objects.link(other)
    bpy.context.evaluated_depsgraph_get()
    if removed:
        bpy.data.objects.remove(other)
    stack.state.switches["reuse_input"] = False  # the stage evaluations of the captured path
    try:
        for lam in (-12.0, -13.0, -12.0):
            mod.lambda_factor = lam
            got = _evaluated(bpy, obj)
    finally:
        stack.state.switches["reuse_input"] = True
    want, inp = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=-12.0))
    assert np.abs(got - want).max() < TOL * _diag(inp)


@pytest.fixture
def krylov_everywhere(stack):
    """The Krylov basis from any input size (it starts at 20k vertices; the test cube has 1.5k)."""
    stack.state.switches["krylov_min"] = 0
    yield
    stack.state.switches["krylov_min"] = 20_000


def _fresh_krylov(tqlbo, bpy, obj, lam):
    """The Krylov path's result at ``lam`` on a new Smoother of an independently evaluated input."""
    from test_stack import _reference_input

    p, cv, fo, _w = _reference_input(bpy, obj, 1)
    s = tqlbo.Smoother(p, cv, fo)
    out, rep = s.smooth(p, lambda_factor=lam, lambda_border=0.0, iterations=1, use_volume_preserve=True, krylov=True,
                        return_report=True)
    assert rep["solver"] == "krylov"
    return out.astype(np.float32), p


def test_lambda_changes_through_the_krylov_basis_are_a_fresh_solve_bit_for_bit(bpy, tqlbo, stack, krylov_everywhere):
    """Issue 23: a λ change on the kept Krylov basis (`compute.krylov_path`) gives the bits a new
    Smoother gives at that λ — whichever λs came before, extending the basis or not — and the
    ordinary CG's result to its tolerance; a render gives the same mesh."""
    from test_stack import _render_frames, _render_scene

    obj = _setup(bpy)
    mod = _step(obj)
    mod.lambda_border = 0.0
    got = {}
    for lam in (-12.5, -47.25, -20.0, -3.0, -47.25):
        mod.lambda_factor = lam
        got.setdefault(lam, []).append(_evaluated(bpy, obj).copy())
    smoother = [v for k, v in stack.cache.smoothers.items() if k[0] == "stack"][-1]
    steps = smoother.krylov_steps
    assert steps > 0, "the step solved through the Krylov basis"
    for lam, results in got.items():
        want, inp = _fresh_krylov(tqlbo, bpy, obj, lam)
        for r in results:
            assert r.tobytes() == want.tobytes(), f"λ = {lam}"
        ordinary, _ = _direct(tqlbo, bpy, obj, 1, dict(lambda_factor=lam))
        assert np.abs(results[0] - ordinary).max() < TOL * _diag(inp)
    assert smoother.krylov_steps == steps, "λ = −47.25 made the longest basis; the others used a prefix"
    # Without the basis (the switch, or a keyed λ) the digest differs: computed again, by CG.
    stack.state.switches["krylov"] = False
    try:
        assert _evaluated(bpy, obj).tobytes() != got[-47.25][0].tobytes()
    finally:
        stack.state.switches["krylov"] = True
    # F12 renders the same bits (the render's own input, the same path).
    mod.lambda_factor = -20.0
    scene = _render_scene(bpy, bpy.app.tempdir + "krylov_", 16)
    rendered = _render_frames(bpy, scene, obj, 1, ((1, 1),))
    assert rendered[1].tobytes() == got[-20.0][0].tobytes()
