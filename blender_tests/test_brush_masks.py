# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance brush respects what the sculptor protected (issue 12, item 1): the sculpt mask
(``.sculpt_mask``: a vertex moves by 1 − mask of its displacement), hidden vertices and the
vertices of hidden faces (``.hide_vert``, ``.hide_poly``), and *Face Sets* auto-masking
(``.sculpt_face_set``). Protected vertices are bit-identical; partial masks scale the core's
displacement exactly (one float32 rounding); symmetry and masks combine. Fully protected
vertices (mask 1, hidden, outside the auto-masked face set) are the core's ``fixed=`` set: not
unknowns of the dab, so their neighbours move as if they were fixed (the references below are
core dabs with that fixed set, and differ from the unprotected dab).
"""

import numpy as np
import pytest
from blender_env import read_topology
from support import import_obj
from test_brush import _mirror_grid, dab, diag, positions, sculpt, world


@pytest.fixture
def brush(addon_module):
    return addon_module("tools.brush")


def set_attribute(mesh, name, domain, data_type, values):
    attr = mesh.attributes.get(name) or mesh.attributes.new(name, data_type, domain)
    attr.data.foreach_set("value", np.ascontiguousarray(values))


def core_dab(tqlbo, brush, obj, loc_world, r, strength, fixed=None):
    """The dab the operator computes before masks scale it, in float64 (before its float32
    rounding); ``fixed``: the vertices the core keeps as constraints."""
    mesh = obj.data
    base = positions(mesh)
    cv, fo = read_topology(mesh)
    c_local, r_local = brush.local_sphere(obj, np.asarray(loc_world, dtype=np.float32), float(np.float32(r)))
    return tqlbo.EnhanceBrush(base, cv, fo).apply(base.astype(np.float64), c_local, r_local, strength=strength,
                                                  fixed=fixed)


def assert_neighbours_feel_the_constraint(mesh, base, fixed, constrained, unconstrained):
    """Free vertices next to a fixed one moved as beside a fixed vertex, not as in the
    unprotected dab: the constrained and unconstrained dabs differ there."""
    cv, fo = read_topology(mesh)
    corner_faces = np.repeat(np.arange(len(fo) - 1), np.diff(fo))
    face_has_fixed = np.zeros(len(fo) - 1, dtype=bool)
    np.logical_or.at(face_has_fixed, corner_faces, fixed[cv])
    near = np.zeros(len(base), dtype=bool)
    near[cv[face_has_fixed[corner_faces]]] = True
    near &= ~fixed & np.any(constrained.astype(np.float32) != base, axis=1)
    assert near.sum() > 10
    differ = np.any(constrained[near].astype(np.float32) != unconstrained[near].astype(np.float32), axis=1)
    assert differ.mean() > 0.5, f"only {differ.sum()} of {near.sum()} neighbours of fixed vertices feel them"


def test_mask_protects_and_partial_mask_scales_exactly(bpy, tqlbo, brush):
    obj = sculpt(bpy, import_obj("camel.obj"))
    mesh = obj.data
    base = positions(mesh)
    b64 = base.astype(np.float64)
    loc = world(obj, base[2500])
    r = 0.1 * diag(base)
    rng = np.random.default_rng(7)
    mask = rng.choice(np.array([0.0, 0.25, 0.5, 0.9, 1.0], dtype=np.float32), len(base))
    unprotected = core_dab(tqlbo, brush, obj, loc, r, -20.0)
    ref = core_dab(tqlbo, brush, obj, loc, r, -20.0, fixed=mask == 1.0)
    assert_neighbours_feel_the_constraint(mesh, base, mask == 1.0, ref, unprotected)
    moved = np.any(ref.astype(np.float32) != base, axis=1)
    assert moved.sum() > 100
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', mask)
    assert dab(bpy, location=loc, radius=r, strength=-20.0) == {'FINISHED'}
    after = positions(mesh)
    one = mask == 1.0
    assert after[one].tobytes() == base[one].tobytes(), "mask 1 must leave the vertex bit-identical"
    zero = mask == 0.0
    assert np.array_equal(after[zero], ref[zero].astype(np.float32)), "mask 0 is the dab with mask-1 vertices fixed"
    f = 1.0 - mask.astype(np.float64)
    expect = (b64 + f[:, None] * (ref - b64)).astype(np.float32)
    assert np.array_equal(after[~one], expect[~one])
    # The displacement ratio is 1 − mask to float32 rounding.
    part = moved & (mask > 0) & (mask < 1)
    assert part.sum() > 30
    d_ref = np.linalg.norm(ref[part] - b64[part], axis=1)
    d = np.linalg.norm(after[part].astype(np.float64) - b64[part], axis=1)
    big = d_ref > 1e-3 * r
    tol = 4 * np.spacing(np.abs(base[part][big]).max(1).astype(np.float32)) / d_ref[big]
    assert np.all(np.abs(d[big] / d_ref[big] - f[part][big]) <= tol)
    # Undo brings back the positions; the mask attribute is untouched.
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    assert positions(mesh).tobytes() == base.tobytes()


def test_fully_masked_dab_changes_nothing_and_pushes_nothing(bpy):
    obj = sculpt(bpy, import_obj("spot_control_mesh.obj"))
    mesh = obj.data
    base = positions(mesh)
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', np.ones(len(base), dtype=np.float32))
    assert dab(bpy, location=world(obj, base[5]), radius=0.5, strength=-30.0) == {'CANCELLED'}
    assert positions(mesh).tobytes() == base.tobytes()


def test_hidden_vertices_and_faces_stay_bit_identical(bpy, tqlbo, brush):
    obj = sculpt(bpy, import_obj("camel.obj"))
    mesh = obj.data
    base = positions(mesh)
    loc = world(obj, base[2500])
    r = 0.1 * diag(base)
    d = np.linalg.norm(base - base[2500], axis=1)
    hide_vert = (d < 0.5 * r) & (np.arange(len(base)) % 3 == 0)
    cv, fo = read_topology(mesh)
    hide_poly = np.zeros(len(mesh.polygons), dtype=bool)
    hide_poly[::4] = True
    set_attribute(mesh, ".hide_vert", 'POINT', 'BOOLEAN', hide_vert)
    set_attribute(mesh, ".hide_poly", 'FACE', 'BOOLEAN', hide_poly)
    of_hidden_face = np.zeros(len(base), dtype=bool)
    of_hidden_face[cv[np.repeat(hide_poly, np.diff(fo))]] = True
    protected = hide_vert | of_hidden_face
    inside = d < r
    unprotected = core_dab(tqlbo, brush, obj, loc, r, -20.0)
    assert (protected & inside & np.any(unprotected.astype(np.float32) != base, axis=1)).sum() > 50
    ref64 = core_dab(tqlbo, brush, obj, loc, r, -20.0, fixed=protected)
    assert_neighbours_feel_the_constraint(mesh, base, protected, ref64, unprotected)
    ref = ref64.astype(np.float32)
    assert dab(bpy, location=loc, radius=r, strength=-20.0) == {'FINISHED'}
    after = positions(mesh)
    assert after[protected].tobytes() == base[protected].tobytes()
    assert np.array_equal(after[~protected], ref[~protected])
    assert np.any(after[~protected] != base[~protected])


def test_face_sets_automask_moves_only_the_face_set_under_the_cursor(bpy, tqlbo, brush):
    obj = sculpt(bpy, import_obj("spot_quadrangulated.obj"))
    mesh = obj.data
    base = positions(mesh)
    cv, fo = read_topology(mesh)
    corner_faces = np.repeat(np.arange(len(fo) - 1), np.diff(fo))
    centroid = np.stack([np.bincount(corner_faces, base[cv, k].astype(np.float64)) for k in range(3)], 1)
    centroid /= np.diff(fo)[:, None]
    centre_v = 100
    split = float(base[centre_v, 0])
    fsets = np.where(centroid[:, 0] > split, 7, 3).astype(np.int32)
    set_attribute(mesh, ".sculpt_face_set", 'FACE', 'INT', fsets)
    bpy.ops.ed.undo_push(message="face sets")  # so that undoing a dab keeps them
    loc = world(obj, base[centre_v])
    r = 0.25 * diag(base)
    ref = core_dab(tqlbo, brush, obj, loc, r, -30.0).astype(np.float32)
    # Without auto-masking the face sets change nothing.
    assert dab(bpy, location=loc, radius=r, strength=-30.0) == {'FINISHED'}
    assert np.array_equal(positions(mesh), ref)
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    assert positions(mesh).tobytes() == base.tobytes()
    for face_set in (7, 3):
        members = np.zeros(len(base), dtype=bool)
        members[cv[fsets[corner_faces] == face_set]] = True
        ref = core_dab(tqlbo, brush, obj, loc, r, -30.0, fixed=~members).astype(np.float32)
        assert dab(bpy, location=loc, radius=r, strength=-30.0, use_automask_face_sets=True,
                   face_set=face_set) == {'FINISHED'}
        after = positions(mesh)
        assert after[~members].tobytes() == base[~members].tobytes()
        assert np.array_equal(after[members], ref[members])
        assert (np.any(after != base, axis=1) & members).sum() > 20
        bpy.ops.ed.undo()
        mesh = bpy.context.active_object.data
    # face_set=0: the face set of the surface nearest to the location (a vertex well inside set 7).
    c7 = int(np.argmax(np.where(centroid[:, 0] > split + 0.2 * r, 1.0, 0.0)))
    v7 = int(cv[fo[c7]])
    session = brush.DabSession(obj, tqlbo)
    assert session.face_set_at(base[v7].astype(np.float64)) == fsets[c7]


def test_masks_combine_with_symmetry(bpy, brush, tqlbo):
    obj, partner = _mirror_grid(bpy)
    sculpt(bpy, obj)
    mesh = obj.data
    mesh.use_mirror_x = True
    bpy.ops.ed.undo_push(message="mirror")  # so that undoing a dab keeps the flag
    base = positions(mesh)
    loc = (0.15, 0.1, float(np.exp(-0.15**2 - 2 * 0.1**2)))
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0) == {'FINISHED'}
    unmasked = positions(mesh)
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    # One side masked: it stays bit-identical, the other side is the symmetric dab's with the
    # masked side as a constraint.
    left = base[:, 0] < 0
    c_local, r_local = brush.local_sphere(obj, np.asarray(loc, dtype=np.float32), float(np.float32(0.5)))
    centres = brush.mirrored_centres(c_local, (0,))
    cv, fo = read_topology(mesh)
    constrained = tqlbo.EnhanceBrush(base, cv, fo).apply(base.astype(np.float64), centres, r_local, strength=-30.0,
                                                         fixed=left).astype(np.float32)
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', left.astype(np.float32))
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0) == {'FINISHED'}
    after = positions(mesh)
    assert after[left].tobytes() == base[left].tobytes()
    assert np.array_equal(after[~left], constrained[~left])
    assert not np.array_equal(after[~left], unmasked[~left]), "the masked side acts as a constraint"
    assert np.any(after[~left] != base[~left])
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    # A mirror-symmetric partial mask keeps the dab mirror-symmetric (to one float32 ulp).
    mask = (0.6 * np.exp(-4 * np.abs(base[:, 0]))).astype(np.float32)
    assert np.array_equal(mask, mask[partner])
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', mask)
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0) == {'FINISHED'}
    after = positions(mesh)
    mirrored = after[partner] * np.array([-1, 1, 1], dtype=np.float32)
    ulp = np.maximum(np.spacing(np.abs(after).astype(np.float32)), 1e-12)
    assert np.all(np.abs(after - mirrored) <= ulp)
    assert not np.array_equal(after, unmasked) and np.any(after != base)
