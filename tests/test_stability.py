"""Numerical stability: property tests of the shading model, ribbons and precision far from the origin."""
from __future__ import annotations


import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pxr import Gf, Usd, UsdGeom, Vt

from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.render.frame import render

from helpers import tessellate

finite = st.floats(-1e3, 1e3, allow_nan=False, width=32)


def _unit(v):
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-6, v / np.maximum(n, 1e-300), np.array([0.0, 0.0, 1.0]))


vectors = arrays(np.float32, (64, 3), elements=finite)


@settings(max_examples=60, deadline=None)
@given(vectors, vectors, vectors, st.floats(1.0, 500.0))
def test_kajiya_kay_is_finite_bounded_and_symmetric(t, l, e, p):
    T, L, E = (np.ascontiguousarray(_unit(x), np.float32) for x in (t, l, e))
    d, s = _core.kajiya_kay(T, L, E, p)
    assert np.isfinite(d).all() and np.isfinite(s).all()
    assert (d >= 0).all() and (d <= 1 + 1e-6).all() and (s >= 0).all() and (s <= 1 + 1e-6).all()
    d2, s2 = _core.kajiya_kay(np.ascontiguousarray(-T), L, E, p)  # a hair has no direction
    assert np.allclose(d, d2, atol=1e-6) and np.allclose(s, s2, atol=1e-5)


def test_fast_exp_and_pow_match_numpy_where_the_shading_uses_them():
    # the vertex shading's polynomials: attenuation exp(-tau) for tau in [0, 80], the specular
    # lobe c^p for c in (0, 1] and exponents up to 500
    tau = np.linspace(-80.0, 0.0, 20001)
    c = np.concatenate([np.geomspace(1e-6, 1.0, 20000), [1.0]])
    for p in (1.0, 8.0, 60.0, 500.0):
        e, w = _core.fast_exp_pow(np.ascontiguousarray(tau, np.float32), np.full(tau.size, p, np.float32))
        exact = np.exp(tau.astype(np.float32).astype(np.float64))
        assert np.all(np.abs(e / exact - 1) < 1e-5)  # 4e-6 at tau = 80: the rounding of tau log2(e)
        e, w = _core.fast_exp_pow(np.ascontiguousarray(c, np.float32), np.full(c.size, p, np.float32))
        exact = np.power(c.astype(np.float32).astype(np.float64), p)
        visible = exact > 1e-30
        assert np.all(np.abs(w[visible] / exact[visible] - 1) < 2e-5)  # 8e-6 at most, measured
        assert np.all(w[~visible] < 1e-29)
    # out of range and non-finite inputs stay finite and ordered: no NaN reaches the image
    e, w = _core.fast_exp_pow(np.array([np.nan, -np.inf, np.inf, -1e6, 0.0], np.float32), np.full(5, 60.0, np.float32))
    assert np.isfinite(e).all() and np.isfinite(w).all()
    assert e[1] < 1e-37 and e[4] == 1.0 and w[4] < 1e-37


def test_kajiya_kay_light_parallel_to_the_tangent():
    # sines of ~0 that rounding would make negative: zero, never NaN
    T = np.array([[1, 0, 0], [0, 1, 0], [0.6, 0.8, 0]], np.float32)
    d, s = _core.kajiya_kay(T, T.copy(), np.array([[0, 0, 1]] * 3, np.float32), 80.0)
    assert np.isfinite(d).all() and np.allclose(d, 0, atol=1e-3) and np.isfinite(s).all()


@settings(max_examples=60, deadline=None)
@given(vectors, vectors, arrays(np.float32, (64,), elements=st.floats(-1, 2, width=32)))
def test_sphere_model_penetration(n, l, depth):
    N, L = (np.ascontiguousarray(_unit(x), np.float32) for x in (n, l))
    t = _core.sphere_penetration(N, L, np.ascontiguousarray(depth))
    dc = np.clip(depth, 0, 1)
    assert np.isfinite(t).all() and (t >= -1e-5).all() and (t <= 2 + 1e-5).all()
    assert np.allclose(_core.sphere_penetration(N, N, np.ascontiguousarray(dc)), dc, atol=1e-5)  # t(n) = d
    assert np.allclose(_core.sphere_penetration(N, np.ascontiguousarray(-N), np.ascontiguousarray(dc)), 2 - dc,
                       atol=1e-5)  # t(-n) = 2 - d


@settings(max_examples=40, deadline=None)
@given(arrays(np.float32, (4, 3), elements=st.floats(-30, 30, width=32)),
       st.floats(0.0, 20.0), st.sampled_from([0, 1, 2]), st.sampled_from([0, 1, 2]))
def test_ribbons_are_finite_for_any_curve(pts, width, basis, wrap):
    view = dict(width=64, height=64, sx=1.0, sy=1.0, cx=32.0, cy=32.0, ortho=True, near=0.0, far=1e6)
    p = pts.copy()
    p[:, 2] -= 50.0
    rb = _core.Ribbons()
    light = [dict(kind=0, direction=[0.0, 0.0, 1.0], position=[0, 0, 0], radiance=[1, 1, 1], area=1.0)]
    tessellate(rb, np.ascontiguousarray(p), np.array([4], np.int32), 1, basis, wrap, np.eye(4), view, light,
                     widths=np.array([width], np.float32), widths_interp=0)
    a = rb.arrays()
    for key in ("x", "y", "z", "r", "rgb", "alpha"):
        assert np.isfinite(a[key]).all(), key
    fb = _core.rasterize(rb, 64, 64)
    assert np.isfinite(fb.rgba).all() and (fb.rgba[..., 3] <= 1 + 1e-6).all()


def _hair_stage(path, offset):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/World")
    root.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*offset))
    rng = np.random.default_rng(5)
    roots = rng.uniform(-1, 1, (200, 3)) * [1, 0, 1]
    t = np.linspace(0, 1, 8)[None, :, None]
    pts = roots[:, None, :] + t * np.array([0.1, 1.5, 0.05]) + 0.1 * np.sin(6 * t) * [1, 0, 0]
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    curves.CreateBasisAttr("catmullRom")
    curves.CreateWrapAttr("pinned")
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.reshape(-1, 3).astype(np.float32)))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([8] * 200))
    curves.CreateWidthsAttr(Vt.FloatArray([0.02]))
    curves.SetWidthsInterpolation("constant")
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(0, 0.75, 6))
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    stage.GetRootLayer().Save()
    return path


def test_hair_far_from_the_origin_renders_like_hair_at_the_origin(tmp_path):
    # camera and hair both 1e5 away: transforms compose in double, so float32 only sees camera space
    near = render(str(_hair_stage(tmp_path / "near.usda", (0, 0, 0))), resolution=(96, 72),
                  diagnostics=Diagnostics(echo=False))[0]
    far = render(str(_hair_stage(tmp_path / "far.usda", (1e5, -1e5, 1e5))), resolution=(96, 72),
                 diagnostics=Diagnostics(echo=False))[0]
    assert near.rgba[..., 3].sum() > 50
    assert np.abs(near.rgba - far.rgba).max() < 2e-3
