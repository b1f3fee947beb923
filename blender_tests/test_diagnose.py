# SPDX-License-Identifier: GPL-3.0-or-later
"""core.diagnose: the checks behind Check Mesh and the demo must catch what they claim to."""

import math

import numpy as np
import pytest


@pytest.fixture
def diagnose(addon_module):
    return addon_module("core.diagnose")


def _coo(dense):
    rows, cols = np.nonzero(dense)
    return rows.astype(np.int32), cols.astype(np.int32), dense[rows, cols]


def test_asymmetry(diagnose):
    C = np.array([[-2.0, 1.0, 1.0], [1.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    assert diagnose.asymmetry(*_coo(C), 3) == 0.0
    C2 = C.copy()
    C2[0, 1] += 1e-6
    assert diagnose.asymmetry(*_coo(C2), 3) == pytest.approx(1e-6 / 2.0)
    C3 = C.copy()
    C3[1, 2] = 0.5  # an entry without its mirror
    assert diagnose.asymmetry(*_coo(C3), 3) == math.inf


def test_row_sum_error(diagnose):
    C = np.array([[-2.0, 1.0, 1.0], [1.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    rows, _cols, values = _coo(C)
    assert diagnose.row_sum_error(rows, values, 3) == 0.0
    values = values.copy()
    values[0] += 0.4  # C_00 = -1.6: row 0 sums to 0.4, its magnitudes to 3.6
    assert diagnose.row_sum_error(rows, values, 3) == pytest.approx(0.4 / 3.6)


def _regular_polygon(s, radius=1.0, tilt=0.0):
    t = 2 * np.pi * np.arange(s) / s
    p = np.stack([radius * np.cos(t), radius * np.sin(t), tilt * np.cos(2 * t)], axis=1)
    return p, np.arange(s, dtype=np.int32), np.array([0, s], dtype=np.int32)


@pytest.mark.parametrize("kind", ["tqlbo", "cotan", "uniform", "polygon"])
@pytest.mark.parametrize("s", [3, 4, 6, 9])
def test_operator_area_of_planar_polygon_is_its_area(diagnose, kind, s):
    p, cv, fo = _regular_polygon(s, radius=2.0)
    exact = 0.5 * s * 4.0 * math.sin(2 * math.pi / s)
    assert diagnose.operator_area(p, cv, fo, kind) == pytest.approx(exact, rel=1e-12)


def test_operator_area_of_skew_quad_depends_on_triangulation(diagnose):
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 0]], dtype=float)
    cv, fo = np.arange(4, dtype=np.int32), np.array([0, 4], dtype=np.int32)
    tri = lambda a, b, c: 0.5 * np.linalg.norm(np.cross(p[b] - p[a], p[c] - p[a]))  # noqa: E731
    fan0 = tri(0, 1, 2) + tri(0, 2, 3)
    fan1 = tri(1, 2, 3) + tri(1, 3, 0)
    assert fan0 != pytest.approx(fan1)
    assert diagnose.operator_area(p, cv, fo, "cotan") == pytest.approx(fan0, rel=1e-14)
    assert diagnose.operator_area(p, cv, fo, "tqlbo") == pytest.approx((fan0 + fan1) / 2, rel=1e-14)
    # The virtual vertex minimises the sum of squared areas: never more area than the centroid fan.
    centroid = p.mean(axis=0)
    centroid_fan = sum(
        0.5 * np.linalg.norm(np.cross(p[i] - centroid, p[(i + 1) % 4] - centroid)) for i in range(4)
    )
    assert 0 < diagnose.operator_area(p, cv, fo, "polygon") <= centroid_fan
    assert math.isnan(diagnose.operator_area(p, cv, fo, "unknown-kind"))


def test_assess_flags_a_wrong_mass(diagnose, tqlbo):
    p, cv, fo = _regular_polygon(6, tilt=0.3)
    results = diagnose.assess(tqlbo, p, cv, fo)
    assert [r.kind for r in results] == list(tqlbo.KINDS)
    assert all(r.ok for r in results), [r.failures() for r in results]
    bad = results[0]
    bad.mass_sum *= 1 + 1e-6
    assert not bad.ok and bad.failures() == [f"mass {bad.mass_sum:.6g} != area {bad.area:.6g}"]


def test_assess_propagates_mesh_errors(diagnose, tqlbo):
    p, cv, fo = _regular_polygon(4)
    p[2, 0] = np.nan
    with pytest.raises(tqlbo.MeshError, match="vertex 2"):
        diagnose.assess(tqlbo, p, cv, fo)
