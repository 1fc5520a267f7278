"""Widths that cannot mean what they say: none authored, scaled by the prim's transform, one absurd
hair among normal ones, hair wider than the groom, a groom far from the origin, guide hair far below
a pixel. Each is drawn (or baked) sensibly and said in one warning line naming the prim.
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  (schema first)
from hairusd import cli
from hairusd.bake.selfshadow import bake_scene
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene
from pxr import Gf, Usd, UsdGeom, Vt


def groom(tmp_path, name="s.usda", n_curves=60, points_per_curve=8, width=0.01, scale=None, translate=None,
          widths=None, points_scale=1.0, camera=True):
    """A unit-sized tuft of straight hairs (y up), with a camera looking at it from +z."""
    path = tmp_path / name
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    rng = np.random.default_rng(7)
    roots = np.stack([rng.uniform(-0.5, 0.5, n_curves), np.zeros(n_curves), rng.uniform(-0.5, 0.5, n_curves)], 1)
    t = np.linspace(0.0, 1.0, points_per_curve)
    pts = (roots[:, None, :] + t[None, :, None] * np.array([0.0, 1.0, 0.0])).reshape(-1, 3) * points_scale
    c = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([points_per_curve] * n_curves))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    if widths is not None:
        c.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.asarray(widths, np.float32)))
        c.SetWidthsInterpolation("vertex" if len(widths) == len(pts) else "uniform")
    elif width is not None:
        c.CreateWidthsAttr(Vt.FloatArray([float(width)]))
        c.SetWidthsInterpolation("constant")
    x = UsdGeom.Xformable(c)
    if translate is not None:
        x.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if scale is not None:
        x.AddScaleOp().Set(Gf.Vec3f(scale, scale, scale))
    if camera:
        cam = UsdGeom.Camera.Define(stage, "/World/Cam")
        cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 3.0))
        cam.CreateFocalLengthAttr(35.0)
    stage.GetRootLayer().Save()
    return path


def render(path, tmp_path, capfd, *options, out="o.exr"):
    import OpenImageIO as oiio

    capfd.readouterr()
    rc = cli.main(["render", str(path), "-o", str(tmp_path / out), "--resolution", "96", "72", "--float",
                   *map(str, options)])
    err = capfd.readouterr().err
    assert rc == 0, err
    return oiio.ImageBuf(str(tmp_path / out)).get_pixels(oiio.FLOAT), err


def warnings_about(err, *words):
    return [ln for ln in err.splitlines() if all(w in ln for w in words)]


# -- no widths -------------------------------------------------------------------------------------------
def test_hair_without_widths_is_drawn_with_the_default_width_and_a_warning(tmp_path, capfd):
    from hairusd.scene.validate import DEFAULT_WIDTH_SEGMENT_FRACTION

    px, err = render(groom(tmp_path, width=None), tmp_path, capfd)
    assert px[..., 3].sum() > 1.0  # was an empty image
    lines = warnings_about(err, "/World/Hair", "no widths authored")
    assert len(lines) == 1
    # the segment length is 1/7: the default width is a tenth of it
    assert f"{DEFAULT_WIDTH_SEGMENT_FRACTION / 7:.3g} wide" in lines[0]
    # drawn exactly as if that constant width were authored
    ref, _ = render(groom(tmp_path, name="w.usda", width=np.float32(DEFAULT_WIDTH_SEGMENT_FRACTION / 7)),
                    tmp_path, capfd, out="w.exr")
    np.testing.assert_allclose(px, ref, atol=1e-6)


def test_info_says_the_default_width(tmp_path, capfd):
    capfd.readouterr()
    assert cli.main(["info", str(groom(tmp_path, width=None))]) == 0
    out = capfd.readouterr().out
    assert "no widths (drawn 0.01429 wide)" in out


def test_bake_of_hair_without_widths_uses_the_same_default(tmp_path):
    from hairusd.scene.validate import default_widths

    scene = build_scene(str(groom(tmp_path, width=None, camera=False)), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    assert hair.widths.values[0] == default_widths(hair).values[0]
    with_default = bake_scene(scene, resolution=16, directions=8)
    authored = build_scene(str(groom(tmp_path, name="w.usda", width=float(hair.widths.values[0]), camera=False)),
                           diagnostics=Diagnostics(echo=False))
    np.testing.assert_array_equal(with_default.prims[0].depth, bake_scene(authored, resolution=16,
                                                                          directions=8).prims[0].depth)


# -- the transform's scale -----------------------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1e-4, 3.0])
def test_render_widths_follow_the_transform_scale(tmp_path, capfd, scale):
    """The same world-space hair, authored once plainly and once in a scaled prim (points and widths
    divided by the scale): the two images agree (before, the scaled prim's widths ignored the
    scale: at 1e-4 every hair was 10,000 times too wide and the tuft filled the frame)."""
    plain, _ = render(groom(tmp_path, width=0.01), tmp_path, capfd)
    scaled, _ = render(groom(tmp_path, name="scaled.usda", width=0.01 / scale, scale=scale,
                             points_scale=1.0 / scale), tmp_path, capfd, out="scaled.exr")
    a, b = plain[..., 3], scaled[..., 3]
    assert a.sum() > 1.0
    assert abs(b.sum() / a.sum() - 1.0) < 0.01
    assert np.abs(a - b).max() < 0.05


def test_lod_sees_the_scaled_widths(tmp_path, capfd):
    """The LOD filter judges hair by its on-screen width: a scaled prim keeps the same hairs as the
    same hair authored plainly (before, it saw widths 1,000 times too wide)."""
    import json

    kept = []
    for name, kw in (("plain.usda", dict(width=0.01)),
                     ("scaled.usda", dict(width=0.01 / 1e-3, scale=1e-3, points_scale=1e3))):
        capfd.readouterr()
        assert cli.main(["render", str(groom(tmp_path, name=name, n_curves=3000, **kw)), "-o",
                         str(tmp_path / "o.exr"), "--resolution", "96", "72", "--json-stats",
                         str(tmp_path / "s.json")]) == 0
        stats = json.loads((tmp_path / "s.json").read_text())
        kept.append((stats["hairs_lod_dropped"], stats["hairs_lod_faded"], stats["hairs_rendered"]))
    assert kept[0][0] > 0  # the LOD does drop hairs here
    assert kept[1] == kept[0]


# -- one absurd width among normal ones --------------------------------------------------------------------
def test_one_huge_width_does_not_set_the_bake_scale(tmp_path, capfd):
    n_curves, k = 60, 8
    widths = np.full(n_curves * k, 0.01, np.float32)
    normal = build_scene(str(groom(tmp_path, widths=widths, camera=False)), diagnostics=Diagnostics(echo=False))
    widths[3 * k + 2] = 1e30  # one point of one hair
    diag = Diagnostics(echo=False)
    broken = build_scene(str(groom(tmp_path, name="b.usda", widths=widths, camera=False)), diagnostics=diag)
    ref = bake_scene(normal, resolution=24, directions=16)
    got = bake_scene(broken, resolution=24, directions=16)
    assert got.scale == pytest.approx(ref.scale, rel=1e-6)  # was 7e28
    d_ref, d_got = ref.prims[0].depth, got.prims[0].depth
    np.testing.assert_allclose(d_got, d_ref, atol=1e-6)  # (was every depth 0 or 1)
    assert len(0 < d_got) and ((d_got > 0.01) & (d_got < 0.99)).mean() > 0.2
    lines = [ln for ln in diag.lines if "/World/Hair" in ln and "wider than the prim" in ln]
    assert len(lines) == 1 and "1e+30" in lines[0]


def test_widths_wider_than_the_groom_warn(tmp_path, capfd):
    _, err = render(groom(tmp_path, width=5.0), tmp_path, capfd)
    lines = warnings_about(err, "/World/Hair", "wider than the prim")
    assert len(lines) == 1 and "up to 5" in lines[0]
    _, err = render(groom(tmp_path, name="fine.usda", width=0.01), tmp_path, capfd, out="fine.exr")
    assert not warnings_about(err, "wider than the prim")


# -- far from the origin -----------------------------------------------------------------------------------
def test_points_far_from_the_origin_warn_about_float32(tmp_path):
    diag = Diagnostics(echo=False)
    build_scene(str(groom(tmp_path, camera=False)), diagnostics=diag).hair_prims()
    assert not [ln for ln in diag.lines if "float32" in ln]
    stage_path = groom(tmp_path, name="far.usda", camera=False)
    stage = Usd.Stage.Open(str(stage_path))
    attr = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Hair")).GetPointsAttr()
    attr.Set(Vt.Vec3fArray.FromNumpy((np.asarray(attr.Get()) + np.float32(1e7)).astype(np.float32)))
    stage.GetRootLayer().Save()
    diag = Diagnostics(echo=False)
    build_scene(str(stage_path), diagnostics=diag).hair_prims()
    lines = [ln for ln in diag.lines if "float32" in ln]
    assert len(lines) == 1 and "/World/Hair" in lines[0] and "1e+07" in lines[0], diag.lines


def test_bake_far_from_the_origin_keeps_its_precision(tmp_path):
    """A groom placed 1e7 units out by its transform: in float32 world space it collapsed onto a 1-unit
    lattice (a 5^3 grid); centred on the hair's bounds, the bake is the untranslated one's."""
    near = build_scene(str(groom(tmp_path, camera=False)), diagnostics=Diagnostics(echo=False))
    far = build_scene(str(groom(tmp_path, name="far.usda", translate=(1e7, -2e7, 3e7), camera=False)),
                      diagnostics=Diagnostics(echo=False))
    a = bake_scene(near, resolution=24, directions=16)
    b = bake_scene(far, resolution=24, directions=16)
    assert b.stats["grid"] == a.stats["grid"]
    np.testing.assert_allclose(b.prims[0].depth, a.prims[0].depth, atol=0.02)
    cos = (b.prims[0].normal * a.prims[0].normal).sum(axis=1)
    assert np.median(cos) > 0.99


def test_bake_near_the_origin_is_not_recentred(tmp_path):
    from hairusd.bake.selfshadow import bake_origin

    scene = build_scene(str(groom(tmp_path, translate=(5.0, 0.0, 0.0), camera=False)),
                        diagnostics=Diagnostics(echo=False))
    assert bake_origin(scene.hair_prims()) is None  # (bit-identical bakes for every ordinary stage)


# -- guide hair far below a pixel ----------------------------------------------------------------------------
def test_hair_far_below_a_pixel_hints_at_min_width(tmp_path, capfd):
    path = groom(tmp_path, width=1e-5)
    _, err = render(path, tmp_path, capfd)
    lines = warnings_about(err, "--min-width")
    assert len(lines) == 1 and "/World/Hair" in lines[0]
    _, err = render(path, tmp_path, capfd, "--min-width", 1, out="m.exr")
    assert not warnings_about(err, "--min-width")
    _, err = render(groom(tmp_path, name="fine.usda", width=0.01), tmp_path, capfd, out="fine.exr")
    assert not warnings_about(err, "--min-width")
