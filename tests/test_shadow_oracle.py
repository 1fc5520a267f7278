"""The exact shadow oracle (render/shadow_oracle.py) against closed forms, and the reference render on it."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mitsuba", reason="the shadow oracle's tests need hairusd[reference] (Mitsuba 3)")

from hairusd import _core  # noqa: E402
from hairusd.render.shadow_oracle import Light, ShadowOracle, control_point_params, evaluate_world  # noqa: E402
from hairusd.prims import HairPrim, MeshPrim, Primvar  # noqa: E402


def _prim(points, counts, width, curve_type="linear", basis="bezier", wrap="nonperiodic", to_world=None,
          interpolation="constant"):
    widths = np.atleast_1d(np.asarray(width, np.float32))
    return HairPrim(path="/Hair", source="test", points=np.ascontiguousarray(points, np.float32),
                    counts=np.asarray(counts, np.int32), curve_type=curve_type, basis=basis, wrap=wrap,
                    to_world=np.eye(4) if to_world is None else np.asarray(to_world, np.float64),
                    widths=Primvar("widths", widths, interpolation))


def _slab(n, width, seed, cubic=False, half_height=0.5):
    """n straight hairs along x (x in [-1, 1]) at random (y, z) in [-h, h] x [-1, 0]: a light across them
    crosses n / (2 h) x width of them per unit path (sigma = hairs per area x width)."""
    rng = np.random.default_rng(seed)
    y, z = rng.uniform(-half_height, half_height, n), rng.uniform(-1, 0, n)
    xs = np.linspace(-1, 1, 4) if cubic else np.array([-1.0, 1.0])
    pts = np.stack([np.broadcast_to(xs, (n, len(xs))), np.repeat(y[:, None], len(xs), 1),
                    np.repeat(z[:, None], len(xs), 1)], axis=2).reshape(-1, 3)
    if cubic:  # collinear Catmull-Rom points, pinned: the same straight hair through the B-spline conversion
        return _prim(pts, [4] * n, width, "cubic", "catmullRom", "pinned")
    return _prim(pts, [2] * n, width)


@pytest.mark.parametrize("cubic", [False, True])
@pytest.mark.parametrize("z0,path", [(-1.5, 1.0), (-0.5, 0.5), (0.5, 0.0)])
def test_slab_of_random_straight_hairs_transmits_exp_minus_sigma_path(cubic, z0, path):
    n, width = 2000, 0.0006
    oracle = ShadowOracle.from_prims([_slab(n, width, seed=1, cubic=cubic)])
    rng = np.random.default_rng(2)
    pts = np.stack([rng.uniform(-0.8, 0.8, 4000), rng.uniform(-0.4, 0.4, 4000), np.full(4000, z0)], 1)
    got = oracle.light_fraction(pts, Light.distant([0, 0, 1])).mean()
    assert got == pytest.approx(math.exp(-n * width * path), abs=0.025)


def test_oblique_light_crosses_the_slab_over_a_longer_path():
    # 2000 hairs per unit area over y in [-1.5, 1.5]; the rays cross z = -1 .. 0 between y0 + 0.15 and
    # y0 + 0.9, inside the slab for y0 in [-1, 0]
    n, width = 6000, 0.0006
    oracle = ShadowOracle.from_prims([_slab(n, width, seed=3, half_height=1.5)])
    rng = np.random.default_rng(4)
    pts = np.stack([rng.uniform(-0.8, 0.8, 4000), rng.uniform(-1.0, 0.0, 4000), np.full(4000, -1.2)], 1)
    L = np.array([0.0, 0.6, 0.8])  # 1/cos = 1.25: the path through the slab
    got = oracle.light_fraction(pts, Light.distant(L)).mean()
    assert got == pytest.approx(math.exp(-1.25 * n / 3.0 * width), abs=0.025)


def _sheet(z, ys, width, length=1.2, points=2):
    xs = np.linspace(-length / 2, length / 2, points)
    pts = np.stack([np.broadcast_to(xs, (len(ys), points)), np.repeat(ys[:, None], points, 1),
                    np.full((len(ys), points), z)], axis=2).reshape(-1, 3)
    return pts, [points] * len(ys)


@pytest.mark.parametrize("light", [[0, 0, 1], [0, 0.5, 1], [0.5, 0, 1]])
def test_a_sheet_of_hair_shadows_a_second_sheet_by_its_coverage(light):
    # front sheet: parallel hairs 0.02 apart, 0.01 wide; back sheet 0.3 below, its hairs at random
    # heights: their mean light fraction is the front sheet's gap share across the light, 1 - w / (s cos),
    # cos the light's tilt across the hairs (a tilt along them leaves the gaps as they are)
    front, cf = _sheet(0.0, np.arange(-0.6, 0.6, 0.02), 0.01)
    back_y = np.random.default_rng(5).uniform(-0.3, 0.3, 400)
    back, cb = _sheet(-0.3, back_y, 0.004, length=0.4, points=5)
    both = _prim(np.concatenate([front, back]), cf + cb, 0.01)
    both.widths = Primvar("widths", np.concatenate([np.full(len(front), 0.01), np.full(len(back), 0.004)]).astype(np.float32),
                          "vertex")
    oracle = ShadowOracle.from_prims([both])
    f = oracle.control_point_fraction(both, Light.distant(light))
    n_front = len(front)
    assert f[:n_front].min() == 1.0  # the front sheet is not shadowed, by itself or by its neighbours
    cos = light[2] / math.hypot(light[1], light[2])
    assert f[n_front:].mean() == pytest.approx(1 - 0.5 / cos, abs=0.03)
    assert f[n_front:].min() < 0.3 and f[n_front:].max() > 0.7  # thin back hairs fall in stripes


def test_a_point_never_brighter_for_more_hair_and_a_mesh_blocks():
    hairs = _slab(600, 0.002, seed=6)
    fewer = _prim(hairs.points[:600], [2] * 300, 0.002)
    rng = np.random.default_rng(7)
    pts = np.stack([rng.uniform(-0.8, 0.8, 3000), rng.uniform(-0.4, 0.4, 3000), np.full(3000, -1.5)], 1)
    radius, tangent = np.full(3000, 0.001), np.tile([1.0, 0.0, 0.0], (3000, 1))
    for light in (Light.distant([0.2, 0.1, 1.0]), Light.point([0.0, 0.0, 3.0])):
        f_all = ShadowOracle.from_prims([hairs]).light_fraction(pts, light, radius, tangent)
        f_few = ShadowOracle.from_prims([fewer]).light_fraction(pts, light, radius, tangent)
        assert (f_all <= f_few).all() and f_all.mean() < f_few.mean() < 1.0
    # an opaque quad over x < 0 between the points and the light: dark there, the hair's shadow beside it
    quad = MeshPrim("/Skin", np.array([[-1, -1, 0.5], [0, -1, 0.5], [0, 1, 0.5], [-1, 1, 0.5]], np.float32),
                    np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.eye(4))
    f_mesh = ShadowOracle.from_prims([fewer], [quad]).light_fraction(pts, Light.distant([0, 0, 1]), radius, tangent)
    f_hair = ShadowOracle.from_prims([fewer]).light_fraction(pts, Light.distant([0, 0, 1]), radius, tangent)
    left = pts[:, 0] < -0.01
    assert f_mesh[left].max() == 0.0
    right = pts[:, 0] > 0.01
    np.testing.assert_array_equal(f_mesh[right], f_hair[right])


def test_point_light_rays_stop_at_the_light():
    hairs = _slab(2000, 0.002, seed=8)  # the slab lies above z = 0 ... -1; the light inside it at z = -0.5
    oracle = ShadowOracle.from_prims([hairs])
    pts = np.stack([np.zeros(500), np.linspace(-0.3, 0.3, 500), np.full(500, -1.5)], 1)
    below = oracle.light_fraction(pts, Light.point([0.0, 0.0, -0.5])).mean()
    through = oracle.light_fraction(pts, Light.point([0.0, 0.0, 0.5])).mean()
    assert below == pytest.approx(math.exp(-2000 * 0.002 * 0.5), abs=0.08)
    assert through == pytest.approx(math.exp(-2000 * 0.002), abs=0.05)


@pytest.mark.parametrize("curve_type,basis,wrap,count", [
    ("cubic", "catmullRom", "nonperiodic", 7), ("cubic", "catmullRom", "pinned", 6), ("cubic", "bspline", "pinned", 6),
    ("cubic", "bezier", "nonperiodic", 7), ("linear", "bezier", "nonperiodic", 6)])
def test_the_tube_is_the_evaluated_curve_at_its_width(curve_type, basis, wrap, count):
    # a wavy hair with tapering vertex widths, moved and scaled by its transform: rays across the tube at
    # the core's evaluated position hit it within 0.97 of the evaluated radius and miss beyond 1.03
    rng = np.random.default_rng(9)
    pts = np.cumsum(rng.normal(0, 0.3, (count, 3)) + [0, 0, 0.5], axis=0)
    widths = np.linspace(0.08, 0.01, count)
    m = np.diag([2.0, 2.0, 2.0, 1.0])
    m[3, :3] = [1.0, -2.0, 0.5]
    hair = _prim(pts, [count], widths, curve_type, basis, wrap, to_world=m, interpolation="vertex")
    oracle = ShadowOracle.from_prims([hair])
    nseg = int(_core.segment_counts(hair.counts, *hair.codes)[0])
    u = rng.uniform(0.05, nseg - 0.05, 300)
    pos, tangent, radius = evaluate_world(hair, np.zeros(300, np.int32), u)
    side = np.cross(tangent, rng.normal(size=(300, 3)))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    across = np.cross(tangent, side)  # rays along `across`, passing the axis at `side` x offset
    for k, hit in ((0.97, False), (1.03, True)):
        start = pos + side * (k * radius)[:, None] - across * 10.0
        free = oracle.unblocked(start, np.broadcast_to(across, start.shape).copy())
        assert (free == hit).mean() > 0.98, (k, free.mean())


def test_control_points_lie_on_the_curve_where_it_interpolates():
    pts = np.random.default_rng(10).normal(size=(7, 3))
    for basis, wrap, first in (("catmullRom", "nonperiodic", 1), ("catmullRom", "pinned", 0), ("bezier", "nonperiodic", 0)):
        hair = _prim(pts, [7], 0.01, "cubic", basis, wrap)
        curve, u = control_point_params(hair)
        got, _, _ = evaluate_world(hair, curve, u)
        on = np.arange(first, 7 - first, 3 if basis == "bezier" else 1)
        np.testing.assert_allclose(got[on], pts[on], atol=1e-5)


# ---- the reference render on the oracle -------------------------------------------------------------

def _stage(path, lights: bool, second_sheet: bool, width=0.012):
    """A sheet of 30 hairs (or one, with no second sheet) at z = 0, a second sheet at z = -0.3."""
    from pxr import Gf, Usd, UsdGeom, UsdLux, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    pts, counts = _sheet(0.0, np.linspace(-0.5, 0.5, 30) if second_sheet else np.zeros(1), 0.012)
    if second_sheet:
        back, cb = _sheet(-0.3, np.linspace(-0.49, 0.51, 30) + 0.008, 0.012)
        pts, counts = np.concatenate([pts, back]), counts + cb
    curves = UsdGeom.BasisCurves.Define(stage, "/Hair")
    curves.CreateTypeAttr("linear")
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray(counts))
    curves.CreateWidthsAttr(Vt.FloatArray([width]))
    curves.SetWidthsInterpolation("constant")
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 4))
    if lights:
        key = UsdLux.DistantLight.Define(stage, "/Key")  # emits along -Z: from the camera's side
        key.AddRotateXYZOp().Set(Gf.Vec3f(10, 20, 0))
        key.CreateIntensityAttr(1.0)
        rim = UsdLux.SphereLight.Define(stage, "/Rim")
        rim.AddTranslateOp().Set(Gf.Vec3d(0.5, 1.0, 2.0))
        rim.CreateIntensityAttr(3.0)
        UsdLux.DomeLight.Define(stage, "/Fill").CreateIntensityAttr(0.2)
    stage.GetRootLayer().Save()
    return str(path)


@pytest.mark.parametrize("lights", [True, False])
def test_reference_passes_sum_to_the_unshadowed_render_where_nothing_shadows(tmp_path, lights):
    # a lone hair casts no shadow (on itself neither): the per-light passes, each with its light's
    # fractions (all 1, the dome's too), sum to the one-pass render of the same tessellation
    from hairusd.errors import Diagnostics
    from hairusd.render.frame import render
    from hairusd.render.reference import reference_options
    from hairusd.scene.filters import FilterSettings

    from hairusd.render.delegate import RenderOptions

    stage = _stage(tmp_path / "hair.usda", lights, second_sheet=False, width=0.05)
    diag = Diagnostics(echo=False)
    # Kajiya-Kay: the fibre model reads the passes' encoded fractions as the sphere model, whose dome
    # term hides the far half of the sky, which an unshadowed render does not
    kk = RenderOptions(shading="kajiya-kay")
    ref, _, _ = render(stage, resolution=(48, 36), diagnostics=diag, reference=True, options=kk)
    same, _, _ = render(stage, resolution=(48, 36), diagnostics=diag, filters=FilterSettings.off(), spp=16,
                        options=reference_options(kk))
    assert ref.stats["reference_passes"] == (3 if lights else 2)
    assert ref.rgba[..., 3].sum() > 5
    np.testing.assert_allclose(ref.rgba, same.rgba, rtol=1e-4, atol=1e-4)


def test_reference_shadows_the_back_sheet_and_never_brightens(tmp_path):
    from hairusd.errors import Diagnostics
    from hairusd.render.frame import render
    from hairusd.render.reference import reference_options
    from hairusd.scene.filters import FilterSettings

    from hairusd.render.delegate import RenderOptions

    stage = _stage(tmp_path / "sheets.usda", True, second_sheet=True)
    diag = Diagnostics(echo=False)
    # Kajiya-Kay: the shadows alone (the fibre model's multiple scattering may brighten a shadowed vertex)
    kk = RenderOptions(shading="kajiya-kay")
    ref, _, _ = render(stage, resolution=(48, 36), diagnostics=diag, reference=True, options=kk)
    same, _, _ = render(stage, resolution=(48, 36), diagnostics=diag, filters=FilterSettings.off(), spp=16,
                        options=reference_options(kk))
    assert (ref.rgba[..., :3] <= same.rgba[..., :3] + 2e-3).all()
    assert ref.rgba[..., :3].sum() < 0.95 * same.rgba[..., :3].sum()
    covered = ref.rgba[..., 3] > 0.2
    assert ref.transmittance[covered].max() > 0.97 and ref.transmittance[covered].min() < 0.8


@pytest.mark.parametrize("curve_type,basis,wrap,count", [
    ("cubic", "catmullRom", "nonperiodic", 7), ("cubic", "bspline", "periodic", 6), ("cubic", "bezier", "nonperiodic", 7),
    ("linear", "bezier", "nonperiodic", 5)])
def test_cut_curves_are_the_same_curves_with_their_vertices_as_piece_ends(curve_type, basis, wrap, count):
    from hairusd.render.reference_curves import at_points, cut_curves

    rng = np.random.default_rng(11)
    hair = _prim(rng.normal(size=(2 * count, 3)), [count, count], np.linspace(0.05, 0.01, 2 * count), curve_type,
                 basis, wrap, interpolation="vertex")
    hair.display_color = Primvar("displayColor", rng.uniform(size=(2 * count, 3)).astype(np.float32), "vertex")
    cut = cut_curves(hair, 4)
    new = cut.hair
    assert new.points.shape[0] == new.counts.sum() == len(new.widths.values) == len(new.display_color.values)
    nseg = _core.segment_counts(hair.counts, *hair.codes)
    # the new curve's piece j of curve c is the old curve's u in [j / 4, (j + 1) / 4]
    t = rng.uniform(0, 1, 200)
    c = rng.integers(0, 2, 200).astype(np.int32)
    j = (rng.uniform(0, 1, 200) * 4 * nseg[c]).astype(np.int64)
    for values, interp, new_values in ((hair.points, 3, new.points), (hair.widths.values, 3, new.widths.values),
                                       (hair.display_color.values, 3, new.display_color.values)):
        old, _ = _core.evaluate(np.ascontiguousarray(values, np.float32), interp, hair.counts, *hair.codes, c,
                                ((j + t) / 4).astype(np.float32))
        got, _ = _core.evaluate(np.ascontiguousarray(new_values, np.float32), interp, new.counts, *new.codes, c,
                                (j + t).astype(np.float32))
        np.testing.assert_allclose(got, old, atol=2e-5)
    # piece ends are control points on the curve, and values given there come back at them
    np.testing.assert_allclose(new.points[cut.end_point], evaluate_world(hair, cut.end_curve, cut.end_u)[0], atol=2e-5)
    ends = rng.uniform(size=len(cut.end_u))
    np.testing.assert_allclose(at_points(cut, ends)[cut.end_point], ends)


def test_without_mitsuba_the_oracle_and_the_reference_name_the_extra(tmp_path, monkeypatch, capsys):
    import sys

    from helpers import run_here

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # as if hairusd[reference] were not installed
    with pytest.raises(ImportError, match=r"pip install 'hairusd\[reference\]'"):
        ShadowOracle()
    stage = _stage(tmp_path / "hair.usda", True, second_sheet=False)
    rc, _, err = run_here(["render", stage, "--reference", "--resolution", "16", "12", "-o", tmp_path / "r.exr"], capsys)
    assert rc == 2
    assert err.strip().splitlines()[-1] == ("hairusd: error: --reference: the shadow oracle needs Mitsuba 3: "
                                            "pip install 'hairusd[reference]'")
