"""scene.primvars: a resolved primvar as one row per curve or per control point, for every
interpolation (the one expansion the validator, delegate, bake, skin shadow and convert share)."""
from __future__ import annotations

import numpy as np
import pytest

from hairusd import _core
from hairusd.prims import HairPrim, Primvar
from hairusd.scene.primvars import curve_starts, per_curve, per_point, point_widths


def _hair(counts, curve_type="cubic", basis="bspline", wrap="nonperiodic", widths=None) -> HairPrim:
    counts = np.asarray(counts, np.int32)
    n = int(counts.sum())
    points = np.stack([np.arange(n), np.arange(n) % 3, np.zeros(n)], axis=1).astype(np.float32)
    return HairPrim(path="/hair", source="test", points=points, counts=counts, curve_type=curve_type,
                    basis=basis, wrap=wrap, to_world=np.eye(4), widths=widths)


def test_curve_starts():
    assert curve_starts(np.array([4, 2, 5], np.int32)).tolist() == [0, 4, 6]
    assert curve_starts(np.array([], np.int32)).tolist() == []


def test_constant_and_uniform():
    hair = _hair([4, 5, 6])
    const = Primvar("c", np.array([[0.5, 0.25, 2.0]], np.float32), "constant")
    uniform = Primvar("u", np.array([1.0, 2.0, 3.0], np.float32), "uniform")
    np.testing.assert_array_equal(per_curve(const, hair), [[0.5, 0.25, 2.0]] * 3)
    assert per_curve(uniform, hair) is uniform.values
    np.testing.assert_array_equal(per_point(const, hair), [[0.5, 0.25, 2.0]] * 15)
    np.testing.assert_array_equal(per_point(uniform, hair), [1.0] * 4 + [2.0] * 5 + [3.0] * 6)


def test_vertex_root_values_and_no_copy():
    hair = _hair([4, 5, 6])
    vertex = Primvar("v", np.arange(15, dtype=np.float32), "vertex")
    assert per_curve(vertex, hair).tolist() == [0.0, 4.0, 9.0]
    assert per_point(vertex, hair) is vertex.values


@pytest.mark.parametrize("basis", ["bspline", "catmullRom"])
def test_varying_per_curve_takes_each_curves_first_value(basis):
    hair = _hair([4, 6, 5], basis=basis)
    per = _core.varying_counts(hair.counts, *hair.codes)
    values = np.arange(int(per.sum()), dtype=np.float32) * 10
    got = per_curve(Primvar("v", values, "varying"), hair)
    assert got.tolist() == values[np.concatenate([[0], np.cumsum(per)[:-1]])].tolist()


def test_varying_pinned_reading_of_n_minus_2_values_per_curve():
    hair = _hair([4, 6], basis="catmullRom", wrap="pinned")
    values = np.array([1, 2, 3, 4, 5, 6], np.float32)  # 2 + 4: n - 2 per curve
    assert per_curve(Primvar("v", values, "varying"), hair).tolist() == [1.0, 3.0]


def test_varying_on_linear_curves_is_vertex_data():
    # linear curves have one varying value per point: the per-point evaluation gives them back
    hair = _hair([3, 5], curve_type="linear", basis="bezier")
    values = np.array([0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0], np.float32)
    np.testing.assert_array_equal(per_point(Primvar("v", values, "varying"), hair), values)


def test_varying_per_point_ends_at_each_curves_end_values():
    hair = _hair([4, 7], basis="bspline")
    per = _core.varying_counts(hair.counts, *hair.codes)
    values = np.linspace(1.0, 2.0, int(per.sum())).astype(np.float32)
    got = per_point(Primvar("v", values, "varying"), hair)
    assert got.shape == (11,) and got.dtype == np.float32
    first = np.concatenate([[0], np.cumsum(per)[:-1]])
    last = np.cumsum(per) - 1
    np.testing.assert_allclose(got[[0, 4]], values[first], rtol=1e-6)
    np.testing.assert_allclose(got[[3, 10]], values[last], rtol=1e-6)
    assert np.all(np.diff(got[:4]) >= 0) and np.all(np.diff(got[4:]) >= 0)  # rising values stay rising


def test_point_widths():
    assert point_widths(_hair([4])) is None
    hair = _hair([4, 2], widths=Primvar("widths", np.array([0.5, 0.25], np.float32), "uniform"))
    got = point_widths(hair)
    assert got.dtype == np.float32 and got.tolist() == [0.5] * 4 + [0.25] * 2
