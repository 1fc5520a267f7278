"""The skin-normal self-shadow method: closed forms for the core, the skin lookup, and --self-shadow."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import REPO, run_here

from hairusd import _core


def _skin(*args, **kw):
    """_core.skin_shadow as one record: normals, depth and the stats (SkinShadowStats)."""
    normals, depth, stats = _core.skin_shadow(*args, **kw)
    return SimpleNamespace(normals=normals, depth=depth, stats=stats)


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
    out = _skin(pts, counts, widths)
    # the normal is radial (the first segment's direction), the same at every point of a hair
    np.testing.assert_allclose(out.normals.reshape(H, P, 3), np.broadcast_to(normal[:, None, :], (H, P, 3)),
                               atol=1e-5)
    # the depth: the share of the layer's optical depth above the point, (1/r - 1/(R+L)) / (1/R - 1/(R+L)) at
    # radius r (1 at the root, 0 at the tip; on a flat skin it would be linear, 1 - s)
    r = 1.0 + L * s
    want = (1.0 / r - 1.0 / (1.0 + L)) / (1.0 - 1.0 / (1.0 + L))
    np.testing.assert_allclose(out.depth.reshape(H, P), np.broadcast_to(want, (H, P)), atol=1e-4)
    assert out.stats.segment_normal_curves == H and out.stats.fallback_curves == 0
    # the scale: the layer's optical depth along the normal, the integral of the extinction
    # (pi/4) x w x H / (4 pi r^2) from r = 1 to 1 + L: (pi/4) x rho_root x w x L x R / (R + L). The
    # density comes from the mean nearest-neighbour distance of a Poisson process (within a few percent),
    # R from the radial normals of neighbouring roots, the height is L
    density = H / (4.0 * np.pi)
    assert out.stats.root_density == pytest.approx(density, rel=0.05)
    assert out.stats.skin_radius == pytest.approx(1.0, rel=0.02)
    assert out.stats.mean_height == pytest.approx(L, rel=1e-4)
    assert out.stats.mean_hair_area == pytest.approx(L * w, rel=1e-4)
    assert out.stats.scale == pytest.approx(np.pi / 4.0 * density * w * L / (1.0 + L), rel=0.05)


def _flat_fur(roots2d: np.ndarray, height=0.2, width=0.001, points=5, samples=20_000):
    roots = np.concatenate([roots2d, np.zeros((len(roots2d), 1))], axis=1)
    pts = roots[:, None, :] + np.array([0, 0, height])[None, None, :] * np.linspace(0, 1, points)[None, :, None]
    return _skin(pts.reshape(-1, 3).astype(np.float32), np.full(len(roots), points, np.int32),
                             np.full(len(roots) * points, width, np.float32), density_samples=samples)


def test_flat_skin_scale_is_the_flat_layer():
    # straight hairs standing up from the plane z = 0, roots on a jittered 0.01 grid (10^4 per unit area):
    # no curvature correction, the layer's optical depth (pi/4) x rho x height x width. The density counts
    # the roots near each root but not the root itself: 7% low on this near-regular layout (the nearest
    # distance alone, as for random roots, would say 56% low)
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(np.arange(300), np.arange(300)), -1).reshape(-1, 2).astype(np.float64)
    g += rng.uniform(-0.3, 0.3, g.shape)
    out = _flat_fur(g * 0.01)
    assert np.isinf(out.stats.skin_radius)
    assert out.stats.root_density == pytest.approx(1e4, rel=0.08)
    assert out.stats.scale == pytest.approx(np.pi / 4.0 * 1e4 * 0.2 * 0.001, rel=0.08)
    assert out.stats.scale == pytest.approx(np.pi / 4.0 * out.stats.root_density * 0.2 * 0.001, rel=1e-6)


@pytest.mark.parametrize("layout", ["square", "hexagonal", "random"])
def test_root_density_does_not_depend_on_the_layout(layout):
    # the nearest-root distance alone says 1 / (4 d^2) for random roots but 1 / d^2 for a square grid and
    # 1.15 / d^2 for a hexagonal one: the density counts the roots near each root instead
    rng = np.random.default_rng(2)
    if layout == "random":
        roots, area = rng.uniform(0.0, 3.0, (90_000, 2)), 3.0 * 3.0
    else:
        i, j = np.meshgrid(np.arange(300), np.arange(300), indexing="ij")
        roots = np.stack([i + (0.5 * (j % 2) if layout == "hexagonal" else 0.0),
                          j * (np.sqrt(0.75) if layout == "hexagonal" else 1.0)], -1).reshape(-1, 2) * 0.01
        area = 3.0 * 3.0 * (np.sqrt(0.75) if layout == "hexagonal" else 1.0)
    out = _flat_fur(roots)
    assert out.stats.root_density == pytest.approx(len(roots) / area, rel=0.03 if layout == "random" else 0.06)


def test_depth_follows_arc_length_not_point_index():
    # one hair with unequal segments: 1, 3 (arc 0, 1, 4 of 4)
    pts = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 4]], np.float32)
    out = _skin(pts, np.array([3], np.int32))
    np.testing.assert_allclose(out.depth, [1.0, 0.75, 0.0], atol=1e-6)
    assert out.stats.scale == 1.0  # no widths: no layer to measure


def test_depth_is_the_share_of_the_hair_above_the_point():
    # on a flat skin (normal +z), no widths: the depth is the share of the hair's length above the point's
    # height. A hair that rises 1 and then lies level for 2: 1, 2/3, 1/3, 0 (level: tip-ward counts as above);
    # a hair that rises to 2 and curls back down to 1: its tip lies under 1 + sqrt 2 of its 2 + sqrt 2 length
    pts = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 1], [2, 0, 1],
                    [5, 0, 0], [5, 0, 2], [6, 0, 1]], np.float32)
    counts = np.array([4, 3], np.int32)
    up = np.array([[0, 0, 1], [0, 0, 1]], np.float32)
    out = _skin(pts, counts, None, up, root_curvature=np.zeros(2, np.float32))
    np.testing.assert_allclose(out.depth, [1, 2 / 3, 1 / 3, 0, 1, 0, (1 + np.sqrt(2)) / (2 + np.sqrt(2))],
                               atol=1e-6)


def test_root_normals_win_and_degenerate_hairs_fall_back():
    pts = np.array([[0, 0, 0], [1, 0, 0],  # along +x, but the skin says +y
                    [2, 2, 2], [2, 2, 2], [2, 2, 3],  # a zero first segment: the next one (+z)
                    [5, 5, 5],  # one point: fallback
                    [np.nan, 0, 0], [0, 0, 1]], np.float32)  # non-finite root: fallback, depth 0
    counts = np.array([2, 3, 1, 2], np.int32)
    roots = np.array([[0, 2, 0], [np.nan] * 3, [np.nan] * 3, [np.nan] * 3], np.float32)
    out = _skin(pts, counts, None, roots)
    n, d = out.normals, out.depth
    np.testing.assert_allclose(n[0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(n[2], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(n[5], [0, 0, 1], atol=1e-6)
    assert np.isfinite(n).all() and np.isfinite(d).all()
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert d[5] == 0.0 and d[6] == 0.0
    assert (out.stats.skin_normal_curves, out.stats.segment_normal_curves, out.stats.fallback_curves) == (1, 1, 2)
    with pytest.raises(ValueError):
        _skin(pts, counts, None, roots[:2])


def test_a_non_finite_point_inside_a_hair_leaves_every_depth_finite():
    # the segments next to the NaN point carry no material; the rest of the hair keeps its depths
    pts = np.array([[0, 0, 0], [0, 0, 1], [np.nan, np.nan, np.nan], [0, 0, 3], [0, 0, 4]], np.float32)
    out = _skin(pts, np.array([5], np.int32), None, np.array([[0, 0, 1]], np.float32),
                            root_curvature=np.zeros(1, np.float32))
    d = out.depth
    assert np.isfinite(d).all()
    # material: segments 0-1 (height 0..1) and 3-4 (3..4), equal lengths; the NaN point gets 0
    np.testing.assert_allclose(d, [1, 0.5, 0, 0.5, 0], atol=1e-6)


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
    assert means["skin"][..., :3].sum() < 0.9 * means["none"][..., :3].sum()
    # self-shadowing only darkens: the same coverage, less light, pixel by pixel. (With the same ribbons:
    # the adaptive tessellation keeps more pieces where the attenuation varies along a hair.)
    from hairusd.errors import Diagnostics
    from hairusd.render.delegate import RenderOptions
    from hairusd.render.frame import render

    fixed = {}
    for method in ("none", "skin"):
        img, _, _ = render(str(stage), resolution=(64, 48), diagnostics=Diagnostics(echo=False),
                           options=RenderOptions(self_shadow=method, adaptive=False, fixed_subdivisions=4,
                                                 shading="kajiya-kay"))  # the shadows alone
        fixed[method] = img.rgba
    rgb_none, rgb_skin = fixed["none"][..., :3], fixed["skin"][..., :3]
    np.testing.assert_allclose(fixed["skin"][..., 3], fixed["none"][..., 3], atol=2e-3)
    assert (rgb_skin <= rgb_none + 2e-3).all() and rgb_skin.sum() < 0.9 * rgb_none.sum()
    rc, _, err = run_here(["render", stage, "-o", tmp_path / "x.exr", "--self-shadow", "voxels"], capsys)
    assert rc == 2 and "--self-shadow" in err


def _uv_sphere(radius=1.0, n_lat=48, n_lon=96, inward=False):
    """A closed UV sphere (Y up): vertices (V, 3), face counts and indices (quads, triangle fans at the poles)."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n_lat + 1)[1:-1], np.linspace(0, 2 * np.pi, n_lon, endpoint=False),
                         indexing="ij")
    verts = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], -1).reshape(-1, 3)
    verts = np.concatenate([verts, [[0, 1, 0], [0, -1, 0]]]) * radius
    top, bot = len(verts) - 2, len(verts) - 1
    faces, counts = [], []
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
            faces += [a, a + n_lon, b + n_lon, b]
            counts.append(4)
    for j in range(n_lon):
        a, b = (n_lat - 2) * n_lon + j, (n_lat - 2) * n_lon + (j + 1) % n_lon
        faces += [top, (j + 1) % n_lon, j, bot, a, b]
        counts += [3, 3]
    if not inward:  # the rings above run against the outward winding: reversed, the normals point out
        out, k = [], 0
        for c in counts:
            out += faces[k:k + c][::-1]
            k += c
        faces = out
    return verts, counts, faces


def test_vertex_curvature_of_a_sphere_is_one_over_r():
    from hairusd.prims import MeshPrim
    from hairusd.render.skin_shadow import vertex_curvature, vertex_normals
    from hairusd.stage.reader import triangulate

    for inward in (False, True):
        verts, counts, faces = _uv_sphere(2.0, 24, 48, inward)
        tris = triangulate(np.array(counts), np.array(faces))  # as the reader gives the renderer its meshes
        p = verts.astype(np.float64)
        n = vertex_normals(MeshPrim("/sphere", p, tris, np.eye(4)))
        sign = 1.0 if (n * p).sum(axis=1).mean() > 0 else -1.0  # outward normals: convex, positive
        assert sign == (-1.0 if inward else 1.0)
        # with the exact normals the estimate is exact at every vertex
        np.testing.assert_allclose(vertex_curvature(p, sign * p / 2.0, tris), sign * 0.5, rtol=1e-9)
        # with the mesh's own vertex normals (a few degrees off next to the poles' triangle fans): the median
        kappa = vertex_curvature(p, n, tris)
        assert np.median(kappa) == pytest.approx(sign * 0.5, rel=0.01)
        assert np.mean(np.abs(kappa - sign * 0.5) < 0.05) > 0.75


def _radial_fur_stage(path, hairs=20_000, points=5, length=0.5, width=0.004, seed=0, inward_skin=False):
    """Straight radial fur on a unit UV sphere (the skin), a camera looking at it and one distant key light.
    The layer's optical depth along the normal at the root: (pi/4) rho w L R / (R + L) = 1.67."""
    import hairusd  # noqa: F401
    from pxr import Gf, Usd, UsdGeom, UsdLux, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    verts, counts, faces = _uv_sphere(1.0, inward=inward_skin)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Skin")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(verts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(faces))
    rng = np.random.default_rng(seed)
    z, phi = rng.uniform(-1, 1, hairs), rng.uniform(0, 2 * np.pi, hairs)
    r = np.sqrt(1 - z * z)
    n = np.stack([r * np.cos(phi), z, r * np.sin(phi)], 1)
    pts = n[:, None, :] * (1 + length * np.linspace(0, 1, points))[None, :, None]
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Fur")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(hairs, points, np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.reshape(-1, 3).astype(np.float32)))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(hairs * points, width, np.float32)))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 6))
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(24.0)
    cam.CreateVerticalApertureAttr(24.0)
    light = UsdLux.DistantLight.Define(stage, "/World/Key")
    light.AddRotateXYZOp().Set(Gf.Vec3f(-30, 40, 0))  # from the upper right, in front
    light.CreateIntensityAttr(2.0)
    stage.GetRootLayer().Save()


def test_skin_scale_on_the_stage_is_the_closed_form(tmp_path):
    # through the stage: the skin's curvature comes from the mesh (either winding), the density from the roots
    from hairusd.errors import Diagnostics
    from hairusd.render.skin_shadow import skin_self_shadow
    from hairusd.scene.pipeline import build_scene

    for inward in (False, True):
        path = tmp_path / f"fur_{inward}.usda"
        _radial_fur_stage(path, inward_skin=inward)
        scene = build_scene(str(path), diagnostics=Diagnostics(echo=False))
        got = skin_self_shadow(scene.hair_prims()[0], scene.meshes())
        assert got.stats["skin_normal_curves"] == 20_000
        assert got.stats["skin_radius"] == pytest.approx(1.0, rel=0.02)
        tau = np.pi / 4 * 20_000 / (4 * np.pi) * 0.004 * 0.5 / 1.5
        assert got.scale == pytest.approx(tau, rel=0.05)


def test_skin_method_against_the_reference_and_the_bake_on_radial_fur(tmp_path, capsys):
    # the end-to-end check: radial fur on a sphere, where the skin-normal model is nearly exact, rendered
    # with --self-shadow none, skin and bake against the reference (the light fraction
    # through every fibre, traced exactly): the skin method's key-light transmittance over the hair within
    # 0.04 of the reference's, its light within 25%, its MAE under 0.3x that of none and 2x that of the bake
    from hairusd.errors import Diagnostics
    from hairusd.render.delegate import RenderOptions
    from hairusd.render.frame import render
    from hairusd.scene.filters import FilterSettings

    path = tmp_path / "fur.usda"
    _radial_fur_stage(path)
    rc, _, err = run_here(["bake", path], capsys)
    assert rc == 0, err
    res = (64, 64)
    kk = dict(shading="kajiya-kay")  # the shadows alone, with the seed's shading
    ref, _, _ = render(str(path), resolution=res, reference=True, diagnostics=Diagnostics(echo=False),
                       options=RenderOptions(**kk))
    hair = ref.rgba[..., 3] > 0.5
    assert hair.mean() > 0.3
    got = {}
    for method in ("none", "skin", "bake"):
        img, _, _ = render(str(path), resolution=res, options=RenderOptions(self_shadow=method, **kk),
                           filters=FilterSettings.off(), diagnostics=Diagnostics(echo=False))
        got[method] = (float(np.abs(img.rgba.astype(np.float64) - ref.rgba).mean()),
                       float(img.transmittance[hair].mean()),
                       float(img.rgba[..., :3].sum() / ref.rgba[..., :3].sum()))
    t_ref = float(ref.transmittance[hair].mean())
    assert 0.45 < t_ref < 0.7
    assert got["none"][1] == pytest.approx(1.0)
    assert got["skin"][1] == pytest.approx(t_ref, abs=0.04)
    # against the exact oracle the skin method carries 1.20x the light (the bake 1.02x); against the
    # older voxel-march reference, itself too bright, it read 1.12x
    assert got["skin"][2] == pytest.approx(1.0, abs=0.25)
    assert got["skin"][0] < 0.3 * got["none"][0]
    assert got["skin"][0] < 2.0 * got["bake"][0]  # as good as the bake, within a factor of two
