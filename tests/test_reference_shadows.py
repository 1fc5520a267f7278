"""The reference self-shadowing (render --reference): optical depth through the actual strands."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hairusd import _core


def _slab(n=2000, width=0.01, seed=0):
    """n straight hairs along x (length 2) filling the slab y in [-0.5, 0.5], z in [-1, 0]."""
    rng = np.random.default_rng(seed)
    y, z = rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 0, n)
    a = np.stack([np.full(n, -1.0), y, z], 1)
    b = np.stack([np.full(n, 1.0), y, z], 1)
    pts = np.stack([a, b], 1).reshape(-1, 3)
    pad = np.array([[0, 0, -3], [0, 0, -3.001], [0, 0, 2], [0, 0, 2.001]])  # room around the slab
    pts = np.concatenate([pts, pad]).astype(np.float32)
    counts = np.array([2] * (n + 2), np.int32)
    widths = np.concatenate([np.full(2 * n, width), np.zeros(4)]).astype(np.float32)
    return pts, counts, widths, math.pi / 4 * width * 2 * n / 2.0  # sigma = pi/4 * w * L * n / V


@pytest.mark.parametrize("z0,fraction", [(-2.5, 1.0), (-0.5, 0.5), (0.5, 0.0)])
def test_optical_depth_through_a_slab_of_hair_matches_the_closed_form(z0, fraction):
    pts, counts, widths, sigma = _slab()
    volume = _core.ShadowVolume()
    volume.build(pts, counts, widths, 64)
    tau = volume.optical_depth(np.array([[0.1, 0.05, z0]], np.float32), np.array([[0, 0, 1.0]], np.float32))[0]
    # the splat blurs the slab's faces by about a voxel (5/64 here)
    assert tau == pytest.approx(sigma * fraction, abs=0.08 * sigma)


def test_oblique_rays_see_more_hair():
    pts, counts, widths, sigma = _slab()
    volume = _core.ShadowVolume()
    volume.build(pts, counts, widths, 64)
    d = np.array([[0.0, 0.6, 0.8]], np.float32)  # 1/cos = 1.25 times the path through the slab
    tau = volume.optical_depth(np.array([[0.0, -1.2, -2.0]], np.float32), d)[0]  # crosses z = -1 at y = -0.45
    assert tau == pytest.approx(1.25 * sigma, rel=0.1)


def _two_layer_stage(path):
    """A sheet of hair in front of a second sheet, lit from behind the camera by a distant light."""
    from pxr import Gf, Usd, UsdGeom, UsdLux, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    ys = np.linspace(-0.5, 0.5, 60)
    pts = []
    for z in (0.0, -0.3):  # front sheet at z = 0, back sheet behind it
        for y in ys:
            pts += [[-0.6, y, z], [0.6, y, z]]
    curves = UsdGeom.BasisCurves.Define(stage, "/Hair")
    curves.CreateTypeAttr("linear")
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.array(pts, np.float32)))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([2] * 120))
    curves.CreateWidthsAttr(Vt.FloatArray([0.012]))
    curves.SetWidthsInterpolation("constant")
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 4))
    light = UsdLux.DistantLight.Define(stage, "/Key")  # emits along -Z: from the camera's side
    light.CreateIntensityAttr(1.0)
    stage.GetRootLayer().Save()
    return path


def test_reference_render_shadows_the_back_layer_and_shares_the_fast_shading(tmp_path):
    from hairusd.errors import Diagnostics
    from hairusd.render.frame import render
    from hairusd.scene.filters import FilterSettings

    stage = str(_two_layer_stage(tmp_path / "layers.usda"))
    diag = Diagnostics(echo=False)
    # the fast path at the reference's 16 spp: the same ribbons and compositing, so the same coverage
    # (at 1 spp these 0.5 px hairs, 0.64 px apart, lose 10% of their alpha: analytic coverage
    # composites neighbours in a pixel as if they overlapped, which the supersampled reference shows)
    fast, _, _ = render(stage, resolution=(64, 48), diagnostics=diag, filters=FilterSettings.off(), spp=16)
    ref, _, _ = render(stage, resolution=(64, 48), diagnostics=diag, reference=True)
    assert ref.stats["spp"] == 16 and np.isfinite(ref.rgba).all()
    assert ref.rgba[..., 3].sum() == pytest.approx(fast.rgba[..., 3].sum(), rel=0.01)
    # the front sheet is unshadowed in both: the transmittance AOV is ~1 in front and < 1 behind
    covered = ref.rgba[..., 3] > 0.2
    assert ref.transmittance[covered].max() > 0.97
    assert ref.transmittance[covered].min() < 0.95
    # with the reference's tessellation too, shading differs by the shadows alone: darker, never brighter
    from hairusd.render.reference import reference_options
    same, _, _ = render(stage, resolution=(64, 48), diagnostics=diag, filters=FilterSettings.off(), spp=16,
                        options=reference_options())
    assert ref.rgba[..., :3].sum() < 0.98 * same.rgba[..., :3].sum()
    assert (ref.rgba[..., :3] <= same.rgba[..., :3] + 1e-4).all()
