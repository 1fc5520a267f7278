"""The skin-normal self-shadow method: closed forms for the core, the skin lookup, and --self-shadow."""
from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import REPO, run_here

from hairusd import _core


def _straight_fur(hairs: int, points: int, length: float, width: float, seed: int = 0):
    """Straight hairs growing radially out of the unit sphere from uniformly random roots."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1.0, 1.0, hairs)
    phi = rng.uniform(0.0, 2.0 * np.pi, hairs)
    r = np.sqrt(1.0 - z * z)
    normal = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    s = np.linspace(0.0, 1.0, points)
    pts = (normal[:, None, :] * (1.0 + length * s[None, :, None])).reshape(-1, 3).astype(np.float32)
    return normal, s, pts, np.full(hairs, points, np.int32), np.full(hairs * points, width, np.float32)


def test_straight_fur_on_a_sphere_closed_form():
    H, P, L, w = 40_000, 9, 0.5, 0.002
    normal, s, pts, counts, widths = _straight_fur(H, P, L, w)
    out = _core.skin_shadow(pts, counts, widths)
    # the normal is radial (the first segment's direction), the same at every point of a hair
    np.testing.assert_allclose(out["normals"].reshape(H, P, 3), np.broadcast_to(normal[:, None, :], (H, P, 3)),
                               atol=1e-5)
    # the depth is linear in arc length: 1 at the root, 0 at the tip
    np.testing.assert_allclose(out["depth"].reshape(H, P), np.broadcast_to(1.0 - s, (H, P)), atol=1e-5)
    assert out["segment_normal_curves"] == H and out["fallback_curves"] == 0
    # the scale: the layer's optical depth along the normal, the integral of the extinction
    # (pi/4) x w x H / (4 pi r^2) from r = 1 to 1 + L: (pi/4) x rho_root x w x L x R / (R + L). The
    # density comes from the mean nearest-neighbour distance of a Poisson process (within a few percent),
    # R from the radial normals of neighbouring roots, the height is L
    density = H / (4.0 * np.pi)
    assert out["root_density"] == pytest.approx(density, rel=0.05)
    assert out["skin_radius"] == pytest.approx(1.0, rel=0.02)
    assert out["mean_height"] == pytest.approx(L, rel=1e-4)
    assert out["mean_hair_area"] == pytest.approx(L * w, rel=1e-4)
    assert out["scale"] == pytest.approx(np.pi / 4.0 * density * w * L / (1.0 + L), rel=0.05)


def test_flat_skin_scale_is_the_flat_layer():
    # straight hairs standing up from the plane z = 0 (roots on a jittered grid): no curvature correction
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(np.arange(150), np.arange(150)), -1).reshape(-1, 2).astype(np.float64)
    g += rng.uniform(-0.3, 0.3, g.shape)
    roots = np.concatenate([g * 0.01, np.zeros((len(g), 1))], axis=1)
    pts = (roots[:, None, :] + np.array([0, 0, 0.2])[None, None, :] * np.linspace(0, 1, 5)[None, :, None])
    out = _core.skin_shadow(pts.reshape(-1, 3).astype(np.float32), np.full(len(g), 5, np.int32),
                            np.full(len(g) * 5, 0.001, np.float32), density_samples=0)
    assert np.isinf(out["skin_radius"])
    d = np.sqrt(((roots[:, None, :2] - roots[None, ::97, :2]) ** 2).sum(-1))
    d[d == 0] = np.inf
    assert out["mean_root_spacing"] == pytest.approx(d.min(axis=0).mean(), rel=0.05)
    assert out["scale"] == pytest.approx(np.pi / 4.0 * out["root_density"] * 0.2 * 0.001, rel=1e-6)


def test_depth_follows_arc_length_not_point_index():
    # one hair with unequal segments: 1, 3 (arc 0, 1, 4 of 4)
    pts = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 4]], np.float32)
    out = _core.skin_shadow(pts, np.array([3], np.int32))
    np.testing.assert_allclose(out["depth"], [1.0, 0.75, 0.0], atol=1e-6)
    assert out["scale"] == 1.0  # no widths: no layer to measure


def test_root_normals_win_and_degenerate_hairs_fall_back():
    pts = np.array([[0, 0, 0], [1, 0, 0],  # along +x, but the skin says +y
                    [2, 2, 2], [2, 2, 2], [2, 2, 3],  # a zero first segment: the next one (+z)
                    [5, 5, 5],  # one point: fallback
                    [np.nan, 0, 0], [0, 0, 1]], np.float32)  # non-finite root: fallback, depth 0
    counts = np.array([2, 3, 1, 2], np.int32)
    roots = np.array([[0, 2, 0], [np.nan] * 3, [np.nan] * 3, [np.nan] * 3], np.float32)
    out = _core.skin_shadow(pts, counts, None, roots)
    n, d = out["normals"], out["depth"]
    np.testing.assert_allclose(n[0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(n[2], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(n[5], [0, 0, 1], atol=1e-6)
    assert np.isfinite(n).all() and np.isfinite(d).all()
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert d[5] == 0.0 and d[6] == 0.0
    assert (out["skin_normal_curves"], out["segment_normal_curves"], out["fallback_curves"]) == (1, 1, 2)
    with pytest.raises(ValueError):
        _core.skin_shadow(pts, counts, None, roots[:2])


def test_nearest_points_matches_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(3000, 3)).astype(np.float32)
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)  # a surface-like set (the grid's case)
    q = (rng.normal(size=(500, 3)) * 0.7).astype(np.float32)
    got = _core.nearest_points(pts, q, max_rings=64)
    d = np.linalg.norm(q[:, None, :] - pts[None, :, :], axis=2)
    want = d.argmin(axis=1)
    np.testing.assert_allclose(d[np.arange(len(q)), got], d[np.arange(len(q)), want], rtol=1e-6)


def _tilted_fur_stage(path, hairs=400):
    """A UV-sphere skin of radius 2 and straight hairs leaving it 60 degrees off the normal."""
    import hairusd  # noqa: F401
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    th, ph = np.meshgrid(np.linspace(0.05, np.pi - 0.05, 40), np.linspace(0, 2 * np.pi, 80, endpoint=False),
                         indexing="ij")
    verts = 2.0 * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    quads = []
    for i in range(39):
        for j in range(80):
            a, b = i * 80 + j, i * 80 + (j + 1) % 80
            quads.append([a, b, b + 80, a + 80])
    mesh = UsdGeom.Mesh.Define(stage, "/World/Skin")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(verts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.array(quads, np.int32).reshape(-1)))
    rng = np.random.default_rng(5)
    t = rng.uniform(0.3, np.pi - 0.3, hairs)
    p = rng.uniform(0, 2 * np.pi, hairs)
    n = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    tang = np.cross(n, [0.0, 0.0, 1.0])
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    d = 0.5 * n + np.sqrt(0.75) * tang  # 60 degrees from the normal
    pts = (2.0 * n)[:, None, :] + d[:, None, :] * np.linspace(0, 0.6, 4)[None, :, None]
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Fur")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(hairs, 4, np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.reshape(-1, 3).astype(np.float32)))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(hairs * 4, 0.01, np.float32)))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    stage.GetRootLayer().Save()
    return n


def test_skin_lookup_gives_the_surface_normal_not_the_hair_direction(tmp_path):
    from hairusd.errors import Diagnostics
    from hairusd.render.skin_shadow import skin_self_shadow
    from hairusd.scene.pipeline import build_scene

    n = _tilted_fur_stage(tmp_path / "tilted.usda")
    scene = build_scene(str(tmp_path / "tilted.usda"), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    got = skin_self_shadow(hair, scene.meshes())
    roots = got.normal.reshape(-1, 4, 3)[:, 0]
    cos = (roots * n).sum(axis=1)
    assert got.stats["skin_normal_curves"] == len(n)
    assert cos.min() > np.cos(np.radians(6.0))  # a 40 x 80 UV sphere's vertex normals: a few degrees
    without = skin_self_shadow(hair, [])  # no skin: the first segment, 60 degrees off
    assert without.stats["segment_normal_curves"] == len(n)
    np.testing.assert_allclose((without.normal.reshape(-1, 4, 3)[:, 0] * n).sum(axis=1), 0.5, atol=1e-4)


def test_cli_self_shadow_methods(tmp_path, capsys):
    stage = REPO / "sample_stages" / "furball.usda"
    means = {}
    for method in ("auto", "none", "skin", "bake"):
        out, stats = tmp_path / f"{method}.exr", tmp_path / f"{method}.json"
        rc, _, err = run_here(["render", stage, "-o", out, "--resolution", 64, 48, "--self-shadow", method,
                               "--json-stats", stats], capsys)
        assert rc == 0, err
        st = json.loads(stats.read_text())
        assert st["self_shadow"]["requested"] == method
        means[method] = st
        if method == "bake":  # the stage is not baked: said, and rendered without
            assert "--self-shadow bake" in err and "without a self-shadow bake" in err
        import OpenImageIO as oiio
        means[method] = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    assert np.array_equal(means["auto"], means["none"]) and np.array_equal(means["bake"], means["none"])
    rgb_none, rgb_skin = means["none"][..., :3], means["skin"][..., :3]
    # self-shadowing only darkens: same coverage, less light
    np.testing.assert_allclose(means["skin"][..., 3], means["none"][..., 3], atol=2e-3)
    assert (rgb_skin <= rgb_none + 2e-3).all() and rgb_skin.sum() < 0.9 * rgb_none.sum()
    rc, _, err = run_here(["render", stage, "-o", tmp_path / "x.exr", "--self-shadow", "voxels"], capsys)
    assert rc == 2 and "--self-shadow" in err
