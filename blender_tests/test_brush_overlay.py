# SPDX-License-Identifier: GPL-3.0-or-later
"""The Drag Dot preview as a GPU overlay (issue 12, item 4): during a drag nothing is written to
the mesh; the overlay holds the region's triangles with the new positions, and what it shows is
bit for bit what the release (``sculpt.tq_enhance_dab`` with the tool's rounded values) writes —
with masks, hidden vertices, symmetry and Face Sets auto-masking. Its shader compiles and draws
where Blender's GPU module is available (headless: after a Workbench render has started it).
"""

from types import SimpleNamespace

import numpy as np
import pytest
from blender_env import init_gpu, read_topology
from support import import_obj
from test_brush import _mirror_grid, dab, diag, positions, sculpt, world
from test_brush_masks import set_attribute


@pytest.fixture
def brush(addon_module):
    return addon_module("tools.brush")


@pytest.fixture
def overlay_mod(addon_module):
    return addon_module("tools.brush_overlay")


def preview_then_release(bpy, tqlbo, brush, obj, loc_world, r, strength, use_automask_face_sets=False):
    """A tool stroke's preview in overlay mode and its release; returns (overlay copy, base, after)."""
    mesh = obj.data
    base = positions(mesh)
    loc, r, strength = brush.as_operator_values(loc_world, r, strength)
    session = brush.DabSession(obj, tqlbo, interactive=True, overlay=True)
    centre, radius = brush.local_sphere(obj, loc, r)
    face_set = session.face_set_at(centre) if use_automask_face_sets else None
    assert session.preview(centre, radius, strength, 'SMOOTH', True, face_set) > 0
    assert positions(mesh).tobytes() == base.tobytes(), "an overlay preview writes nothing"
    ov = session.overlay
    shown = (ov.vertices.copy(), ov.positions.copy(), ov.old.copy(), ov.indices.copy(), ov.normals.copy())
    session.restore()
    session.close()
    assert len(session.overlay.vertices) == 0
    assert dab(bpy, location=loc, radius=r, strength=strength, use_automask_face_sets=use_automask_face_sets,
               face_set=face_set or 0) == {'FINISHED'}
    return shown, base, positions(bpy.context.active_object.data)


def check_overlay_is_release(mesh, shown, base, after, overlay_mod):
    verts, pos, old, indices, normals = shown
    # Bit for bit what the release wrote, and every vertex the release moved is shown.
    assert pos.dtype == np.float32 and pos.tobytes() == after[verts].tobytes()
    assert old.tobytes() == base[verts].tobytes()
    changed = np.flatnonzero(np.any(after != base, axis=1))
    assert len(changed) > 20 and np.isin(changed, verts).all()
    # The overlay's triangles: exactly Blender's loop triangles that touch a changed vertex.
    tris = overlay_mod.read_loop_triangles(mesh)
    touching = np.isin(tris, changed).any(1)
    drawn = {tuple(t) for t in verts[indices].tolist()}
    assert {tuple(t) for t in tris[touching].tolist()} <= drawn
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)


def test_overlay_shows_what_release_writes(bpy, tqlbo, brush, overlay_mod):
    obj = sculpt(bpy, import_obj("camel.obj"))
    base = positions(obj.data)
    shown, base, after = preview_then_release(bpy, tqlbo, brush, obj, world(obj, base[2500]), 0.1 * diag(base), -20.0)
    check_overlay_is_release(bpy.context.active_object.data, shown, base, after, overlay_mod)


def test_overlay_with_masks_hidden_symmetry_and_face_sets(bpy, tqlbo, brush, overlay_mod):
    obj, _ = _mirror_grid(bpy, n=30)
    sculpt(bpy, obj)
    mesh = obj.data
    mesh.use_mirror_x = True
    base = positions(mesh)
    rng = np.random.default_rng(3)
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', rng.choice(np.array([0, 0.3, 1], np.float32), len(base)))
    set_attribute(mesh, ".hide_vert", 'POINT', 'BOOLEAN', rng.random(len(base)) < 0.05)
    cv, fo = read_topology(mesh)
    corner_faces = np.repeat(np.arange(len(fo) - 1), np.diff(fo))
    centroid_y = np.bincount(corner_faces, base[cv, 1].astype(np.float64)) / np.diff(fo)
    set_attribute(mesh, ".sculpt_face_set", 'FACE', 'INT', np.where(centroid_y > 0.05, 2, 1).astype(np.int32))
    bpy.ops.ed.undo_push(message="protection")
    loc = (0.2, 0.1, float(np.exp(-0.2**2 - 2 * 0.1**2)))
    for automask in (False, True):
        shown, b, after = preview_then_release(bpy, tqlbo, brush, bpy.context.active_object, loc, 0.5, -30.0, automask)
        mesh = bpy.context.active_object.data
        check_overlay_is_release(mesh, shown, b, after, overlay_mod)
        assert np.any(after[:, 0] < -0.05) and np.any(after != b)
        bpy.ops.ed.undo()
        assert positions(bpy.context.active_object.data).tobytes() == base.tobytes()


def _init_gpu(bpy, tmp_path):
    if init_gpu(bpy, tmp_path) is None:
        pytest.skip("no GPU module here, even after a Workbench render")


def test_overlay_shader_compiles_and_draws_the_region(bpy, tqlbo, brush, overlay_mod, tmp_path):
    import gpu
    import mathutils

    obj = sculpt(bpy, import_obj("spot_quadrangulated.obj"))
    _init_gpu(bpy, tmp_path)
    base = positions(obj.data)
    session = brush.DabSession(obj, tqlbo, interactive=True, overlay=True)
    c = base[100].astype(np.float64)
    assert session.preview(c, 0.3 * diag(base), -20.0) > 0
    size = 64
    lo, hi = base.min(0), base.max(0)
    centre = mathutils.Vector(((lo + hi) / 2).tolist())
    eye = centre + mathutils.Vector((0.0, 0.0, 3.0 * diag(base)))
    view = mathutils.Matrix.LocRotScale(eye, None, None).inverted()
    s = 2.0 / diag(base)  # an orthographic view from +Z that holds the whole model
    # Depth: view-space z from -2 to -4 diagonals maps to -1 … 1.
    proj = mathutils.Matrix(((s, 0, 0, 0), (0, s, 0, 0), (0, 0, -s / 2, -3.0), (0, 0, 0, 1)))
    offscreen = gpu.types.GPUOffScreen(size, size)
    with offscreen.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        overlay_mod.draw(session.overlay, mathutils.Matrix.Identity(4), view, proj @ view)
        pixels = np.array(fb.read_color(0, 0, size, size, 4, 0, 'FLOAT').to_list()).reshape(size, size, 4)
    offscreen.free()
    session.close()
    covered = pixels[..., 3] > 0.5
    assert 0 < covered.sum() < size * size, "the overlay should cover part of the view"
    # Shaded: lit, not flat (the matcap-like term varies with the normal).
    lum = pixels[covered][:, :3].mean(1)
    assert lum.max() > 0.4 and lum.max() - lum.min() > 0.02


def test_tool_previews_in_the_overlay_and_release_writes_it(bpy, tqlbo, brush, addon_module):
    """The stroke operator's own ``_update`` (preview) and ``_commit`` (release), with a
    stand-in for the viewport ray cast: the preview writes nothing, the release writes exactly
    what the overlay showed, as one undo step."""
    tool = addon_module("tools.brush_tool")
    op = tool.SCULPT_OT_tq_enhance_stroke
    obj = sculpt(bpy, import_obj("camel.obj"))
    base = positions(obj.data)
    face = 1234
    loc = world(obj, base[obj.data.polygons[face].vertices[0]]) + 1e-3  # not a float32 value
    stub = SimpleNamespace(_obj=obj, _session=brush.DabSession(obj, tqlbo, interactive=True, overlay=True),
                           _hit=None, _settings=bpy.context.scene.tq_enhance_brush, falloff='SMOOTH',
                           use_symmetry=True, use_automask_face_sets=True, stroke_method='DRAG_DOT')
    stub._hit_at = lambda *a: op._hit_at(stub, *a)
    stub._ray_cast = lambda context: stub._hit_at(loc, 0.1 * diag(base), -25.0, face)
    stub._cleanup = lambda context: stub._session.close()
    op._update(stub, bpy.context)
    assert positions(obj.data).tobytes() == base.tobytes(), "the preview must not write the mesh"
    ov = stub._session.overlay
    verts, shown = ov.vertices.copy(), ov.positions.copy()
    assert len(verts) > 100
    assert op._commit(stub, bpy.context) == {'FINISHED'}
    after = positions(bpy.context.active_object.data)
    assert after[verts].tobytes() == shown.tobytes()
    assert np.isin(np.flatnonzero(np.any(after != base, axis=1)), verts).all()
    bpy.ops.ed.undo()
    assert positions(bpy.context.active_object.data).tobytes() == base.tobytes()
