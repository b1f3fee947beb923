# SPDX-License-Identifier: GPL-3.0-or-later
"""Our smoothing against Blender's own Laplacian Smooth modifier (the same author's earlier
implementation, evaluated through the depsgraph in the same process).

Where the two formulas coincide — pure-triangle or pure-quad meshes, ``use_normalized``, one
iteration (or several with ``update_curvature=False``, which is what Blender's repeat does) —
they must agree within 1e-4 of the bounding-box diagonal (measured: ~1e-7, float32 round-off of
Blender's solver), both through ``tqlbo.smooth`` on mesh_io arrays and through
``bpy.ops.object.tq_smooth``. The documented differences are tested as such:

1. mixed triangle/quad meshes: Blender adds a triangle at every polygon corner (a triangle
   counts 3 times, a quad's two triangulations once each: 3:2); we count every face once;
2. Blender's boundary curve also uses interior *chords* joining two boundary vertices;
3. Blender locks vertices next to edges or corner triangles smaller than an absolute 1e-5;
4. Blender moves loose vertices; we leave them in place;
5. non-normalized: ours is the area-weighted Laplace–Beltrami operator M⁻¹C (closed form on
   the sphere), Blender's divides the normalized weights by 4× the ring area.
"""

import numpy as np
import pytest
from smooth_support import (
    blender_smooth,
    bumpy,
    chords,
    cube_sphere,
    diag,
    grid,
    grid_cube,
    grid_quads,
    grid_triangles,
    mean_edge_length,
    noisy_icosphere,
    noisy_quad_cube,
    positions,
    set_group,
    split_quads,
    topology,
)
from support import new_mesh_object

TOL = 1e-4  # of the bounding-box diagonal


@pytest.fixture
def mesh_io(addon_module):
    return addon_module("core.mesh_io")


def _ours_api(tqlbo, mesh_io, obj, **params):
    p, cv, fo = mesh_io.read_mesh(obj.data)
    weights = None
    group = params.pop("vertex_group", "")
    invert = params.pop("invert_vertex_group", False)
    if group:
        weights = mesh_io.vertex_group_weights(obj, group)
    return tqlbo.smooth(p, cv, fo, weights=weights, invert_weights=invert, **params)


def _ours_operator(bpy, obj, **params):
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.tq_smooth(**params) == {'FINISHED'}
    return positions(obj.data)


def _shape(bpy, kind):
    if kind == "triangles":
        return noisy_icosphere(bpy, subdivisions=4, noise=0.01)
    return noisy_quad_cube(n=8, noise=0.01)


def _rel(a, b, ref):
    return float(np.abs(a - b).max() / diag(ref))


CASES = [
    dict(lambda_factor=0.5, use_volume_preserve=True),
    dict(lambda_factor=0.5, use_volume_preserve=False),
    dict(lambda_factor=-2.0, use_volume_preserve=True),
    dict(lambda_factor=-2.0, use_volume_preserve=False),
    dict(lambda_factor=5.0, use_volume_preserve=True),
    dict(lambda_factor=5.0, use_volume_preserve=False, use_y=False),
]


@pytest.mark.parametrize("kind", ["triangles", "quads"])
@pytest.mark.parametrize("case", CASES, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_equals_blender_on_pure_meshes(bpy, tqlbo, mesh_io, kind, case):
    obj = _shape(bpy, kind)
    params = dict(lambda_border=0.0, iterations=1, use_normalized=True, **case)
    p0 = positions(obj.data)
    theirs = blender_smooth(bpy, obj, **params)
    assert _rel(theirs, p0, p0) > 1e-3, "the case must actually move the mesh"
    api = _ours_api(tqlbo, mesh_io, obj, update_curvature=True, **params)
    assert _rel(api, theirs, p0) <= TOL
    op = _ours_operator(bpy, obj, **params)
    assert _rel(op, theirs, p0) <= TOL
    # The operator wrote exactly what the API computed (rounded to float32).
    np.testing.assert_array_equal(op.astype(np.float32), api.astype(np.float32))


@pytest.mark.parametrize("kind", ["triangles", "quads"])
def test_blender_repeat_equals_ours_without_curvature_update(bpy, tqlbo, mesh_io, kind):
    """Blender factors once and re-solves: that is update_curvature=False; with the update
    (our default) three repeats differ measurably."""
    obj = _shape(bpy, kind)
    params = dict(lambda_factor=0.5, lambda_border=0.0, iterations=3, use_volume_preserve=False)
    p0 = positions(obj.data)
    theirs = blender_smooth(bpy, obj, **params)
    fixed = _ours_api(tqlbo, mesh_io, obj, update_curvature=False, **params)
    assert _rel(fixed, theirs, p0) <= TOL
    updated = _ours_api(tqlbo, mesh_io, obj, update_curvature=True, **params)
    assert _rel(updated, theirs, p0) > 1e-4
    op = _ours_operator(bpy, obj, update_curvature=False, **params)
    assert _rel(op, theirs, p0) <= TOL


@pytest.mark.parametrize("kind", ["triangles", "quads"])
@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("preserve", [False, True])
def test_equals_blender_with_a_vertex_group(bpy, tqlbo, mesh_io, kind, invert, preserve):
    """Weights scale λ per vertex. They stay in (0, 1) here: Blender's volume preservation also
    scales pinned (weight 0) vertices, ours keeps them in place (see test_smooth.py)."""
    obj = _shape(bpy, kind)
    p0 = positions(obj.data)
    w = 0.1 + 0.8 * (p0[:, 0] - p0[:, 0].min()) / np.ptp(p0[:, 0])
    set_group(obj, "ramp", w)
    params = dict(lambda_factor=3.0, lambda_border=0.0, iterations=1, use_volume_preserve=preserve,
                  vertex_group="ramp", invert_vertex_group=invert)
    theirs = blender_smooth(bpy, obj, **params)
    uniform = blender_smooth(bpy, obj, **dict(params, vertex_group=""))
    assert _rel(theirs, uniform, p0) > 1e-3, "the weights must matter"
    assert _rel(_ours_api(tqlbo, mesh_io, obj, **params), theirs, p0) <= TOL
    assert _rel(_ours_operator(bpy, obj, **params), theirs, p0) <= TOL


def _open_grid(faces_kind, n=12):
    p = bumpy(grid(n))
    faces = grid_quads(n) if faces_kind == "quads" else grid_triangles(n, towards_centre=True)
    return new_mesh_object(f"grid_{faces_kind}", p.tolist(), [], faces), faces


@pytest.mark.parametrize("kind", ["triangles", "quads"])
@pytest.mark.parametrize("border", [0.5, 2.0, -1.0])
def test_equals_blender_on_an_open_mesh_with_border_and_group(bpy, tqlbo, mesh_io, kind, border):
    """Boundary vertices move along the boundary curve (eq. 4-3) with lambda_border."""
    obj, faces = _open_grid(kind)
    p0 = positions(obj.data)
    assert chords(faces, len(p0)) == [], "precondition: no interior edge joins two boundary vertices"
    w = 0.2 + 0.7 * (p0[:, 1] - p0[:, 1].min()) / np.ptp(p0[:, 1])
    set_group(obj, "ramp", w)
    params = dict(lambda_factor=1.0, lambda_border=border, iterations=1, use_volume_preserve=False,
                  vertex_group="ramp")
    theirs = blender_smooth(bpy, obj, **params)
    fixed_border = blender_smooth(bpy, obj, **dict(params, lambda_border=0.0))
    assert _rel(theirs, fixed_border, p0) > 1e-3, "lambda_border must matter"
    assert _rel(_ours_api(tqlbo, mesh_io, obj, **params), theirs, p0) <= TOL
    assert _rel(_ours_operator(bpy, obj, **params), theirs, p0) <= TOL


# --- 1. mixed meshes: Blender weighs triangles 3 : 2 against quads ---------------------------


def _corner_weight_reference(p, faces, lam, tri_weight, quad_weight):
    """One normalized implicit step, (1 + λ) x'_i − λ Σ_j (W_ij / Σ_j W_ij) x'_j = x_i, with
    W the cotangent weights (cot/2 per triangle) of the triangles a face is made of: a
    triangle itself with ``tri_weight``; a quad's four corner triangles — its two
    triangulations — with ``quad_weight`` each. Dense numpy (the alternative bpy venvs have no
    scipy; a few hundred vertices here)."""
    n = len(p)
    W = np.zeros((n, n))

    def add_triangle(t, alpha):
        for k in range(3):
            i, j, o = t[(k + 1) % 3], t[(k + 2) % 3], t[k]
            u, v = p[i] - p[o], p[j] - p[o]
            cot = np.dot(u, v) / np.linalg.norm(np.cross(u, v))
            W[i, j] += alpha * cot / 2
            W[j, i] += alpha * cot / 2

    for f in faces:
        if len(f) == 3:
            add_triangle(f, tri_weight)
        else:
            a, b, c, d = f
            for t in ((a, b, c), (a, c, d), (b, c, d), (b, d, a)):
                add_triangle(t, quad_weight)
    D = W.sum(axis=1)
    A = (1 + lam) * np.eye(n) - lam * W / D[:, None]
    return np.linalg.solve(A, p)


def test_mixed_meshes_differ_as_documented(bpy, tqlbo, mesh_io):
    """Blender = corner triangles (triangle 3×, quad triangulation 1× each); ours = each face
    once (triangle 1×, quad triangulation ½× each). Both match their formula; they differ."""
    co, quads = grid_cube(8)
    co /= np.linalg.norm(co, axis=1, keepdims=True)  # a sphere, so every vertex has curvature
    co += np.random.default_rng(4).normal(0, 0.01, co.shape)
    faces = split_quads(quads, every=3)
    obj = new_mesh_object("mixed", co.tolist(), [], faces)
    p0 = positions(obj.data)
    lam = 2.0
    params = dict(lambda_factor=lam, lambda_border=0.0, iterations=1, use_volume_preserve=False)
    theirs = blender_smooth(bpy, obj, **params)
    ours = _ours_api(tqlbo, mesh_io, obj, **params)
    blender_formula = _corner_weight_reference(p0, faces, lam, tri_weight=3.0, quad_weight=1.0)
    our_formula = _corner_weight_reference(p0, faces, lam, tri_weight=1.0, quad_weight=0.5)
    assert _rel(theirs, blender_formula, p0) <= TOL
    assert _rel(ours, our_formula, p0) <= 1e-9
    assert _rel(ours, theirs, p0) > 1e-3
    # On the same sphere with pure quads the two agree again (the weighting is what differs).
    pure = new_mesh_object("pure", co.tolist(), [], quads)
    assert _rel(_ours_api(tqlbo, mesh_io, pure, **params), blender_smooth(bpy, pure, **params), p0) <= TOL


# --- 2. corner chords in Blender's boundary curve --------------------------------------------


def test_blender_boundary_uses_interior_chords_at_corners(bpy, tqlbo, mesh_io):
    """Every diagonal the same way: two corner cells are cut by a chord joining two boundary
    vertices. Blender adds the chord to its boundary Laplacian; ours smooths the boundary along
    boundary edges only. The difference is largest at the chords' ends."""
    n = 12
    p = bumpy(grid(n))
    faces = grid_triangles(n, towards_centre=False)
    found = chords(faces, len(p))
    assert len(found) == 2, found
    obj = new_mesh_object("grid_chords", p.tolist(), [], faces)
    p0 = positions(obj.data)
    params = dict(lambda_factor=1.0, lambda_border=2.0, iterations=1, use_volume_preserve=False)
    theirs = blender_smooth(bpy, obj, **params)
    ours = _ours_api(tqlbo, mesh_io, obj, **params)
    diff = np.linalg.norm(theirs - ours, axis=1)
    assert diff.max() / diag(p0) > 1e-3
    ends = {v for e in found for v in e}
    assert int(np.argmax(diff)) in ends, f"largest difference at vertex {int(np.argmax(diff))}, chords {found}"
    # Away from the two chord corners the results agree far better.
    corner_dist = np.min([np.linalg.norm(p0[:, :2] - p0[v, :2], axis=1) for v in ends], axis=0)
    far = corner_dist > 0.5 * diag(p0)
    assert diff[far].max() < 0.1 * diff.max()


# --- 3. Blender's absolute 1e-5 locking threshold ----------------------------------------------


def test_blender_freezes_a_tiny_mesh_ours_smooths_it_the_same_at_any_scale(bpy, tqlbo, mesh_io):
    obj = noisy_icosphere(bpy, subdivisions=4, noise=0.01)
    unit = positions(obj.data)
    params = dict(lambda_factor=1.0, lambda_border=0.0, iterations=1, use_volume_preserve=True)
    ours_unit = _ours_api(tqlbo, mesh_io, obj, **params)
    scale = 1e-2  # edges ~1e-3, corner triangles ~1e-6 < 1e-5: Blender locks them
    tiny = new_mesh_object("tiny", (unit * scale).tolist(), [], [tuple(f.vertices) for f in obj.data.polygons])
    p0 = positions(tiny.data)
    theirs = blender_smooth(bpy, tiny, **params)
    assert np.abs(theirs - p0).max() / diag(p0) < 1e-6, "Blender's modifier should leave the tiny mesh (nearly) as is"
    ours = _ours_operator(bpy, tiny, **params)
    assert np.abs(ours - p0).max() / diag(p0) > 1e-3
    # Scale invariance: smoothing the scaled mesh = scaling the smoothed mesh.
    assert np.abs(ours - scale * ours_unit).max() / diag(p0) < 1e-5


# --- 4. loose vertices --------------------------------------------------------------------------


def test_blender_moves_loose_vertices_ours_keeps_them(bpy, tqlbo, mesh_io, run_op):
    ico = noisy_icosphere(bpy, subdivisions=3, noise=0.01)
    p = positions(ico.data)
    loose = np.array([[5.0, 0.0, 0.0], [0.0, -3.0, 1.0]])
    obj = new_mesh_object("loose", np.vstack([p, loose]).tolist(), [], [tuple(f.vertices) for f in ico.data.polygons])
    params = dict(lambda_factor=1.0, lambda_border=0.0, iterations=2, use_volume_preserve=False)
    theirs = blender_smooth(bpy, obj, **params)
    assert np.linalg.norm(theirs[-2:] - loose, axis=1).min() > 1.0, "Blender pulls loose vertices in"
    before = positions(obj.data)
    result, reports = run_op(bpy.ops.object.tq_smooth, **params)
    assert result == {'FINISHED'}
    ours = positions(obj.data)
    np.testing.assert_array_equal(ours[-2:], before[-2:])
    assert np.abs(ours[:-2] - before[:-2]).max() > 1e-3
    assert any("2 loose vertices left in place" in r for r in reports), reports


# --- 5. non-normalized: the area-weighted operator ---------------------------------------------


def test_area_weighted_step_on_the_unit_sphere_has_the_closed_form_radius(bpy):
    """(M − λC) X' = M X with C x ≈ −2 M x on the unit sphere ⇒ |X'| = 1 / (1 + 2λ), through
    the operator; Blender's non-normalized mode is a different operator."""
    obj = cube_sphere(32)
    for lam in (0.05, 0.5):
        p0 = positions(obj.data)
        params = dict(lambda_factor=lam, lambda_border=0.0, iterations=1, use_volume_preserve=False,
                      use_normalized=False)
        theirs = blender_smooth(bpy, obj, **params)
        assert bpy.ops.object.tq_smooth(**params) == {'FINISHED'}
        r = np.linalg.norm(positions(obj.data), axis=1)
        expect = 1 / (1 + 2 * lam)
        assert abs(r.mean() - expect) <= 2e-5, (lam, r.mean(), expect)
        r_blender = np.linalg.norm(theirs, axis=1)
        assert abs(r_blender.mean() - expect) > 1e-2, (lam, r_blender.mean(), expect)
        set_back = obj.data
        set_back.vertices.foreach_set("co", p0.astype(np.float32).ravel())
        set_back.update()


def test_noise_is_removed(bpy, tqlbo):
    """Radial noise of 30% of the edge length on a quad sphere: three steps of λ = 2 remove most
    of it — what is left (the result minus the same smoothing of the clean sphere) has less
    than a third of the noise's RMS (measured 0.26; one step of λ = 1 leaves 0.61, since
    implicit smoothing damps the noise's low frequencies little)."""
    obj = cube_sphere(16)
    p = positions(obj.data)
    cv, fo = topology(obj.data)
    edge = mean_edge_length(p, cv, fo)
    clean = tqlbo.smooth(p, cv, fo, lambda_factor=2.0, iterations=3)
    r = 1.0 + np.random.default_rng(5).normal(0.0, 0.3 * edge, len(p))
    obj.data.vertices.foreach_set("co", (p * r[:, None]).astype(np.float32).ravel())
    obj.data.update()
    noise = np.linalg.norm(positions(obj.data) - p, axis=1)
    assert bpy.ops.object.tq_smooth(lambda_factor=2.0, iterations=3) == {'FINISHED'}
    left = np.linalg.norm(positions(obj.data) - clean, axis=1)
    assert np.sqrt(np.mean(left**2)) < np.sqrt(np.mean(noise**2)) / 3, (left.std(), noise.std())
