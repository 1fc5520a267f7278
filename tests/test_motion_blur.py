"""Motion blur (render.motion, the reader's curve_motion_keys, the core's copies in tessellate/motion.*):
streaks as long as shutter x speed, the same image from velocities as from time samples of the same
motion, a moving transform, a zero shutter exactly as without motion blur, no blur from static hair,
and a prim whose topology changes within the shutter rendered sharp with one warning.

The stages are built here: a camera at the origin looking down -Z, straight vertical linear hairs at
depth 20 moving along +x (time-sampled points, velocities, or a time-sampled translate).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

import hairusd  # noqa: F401  registers the schema first
from hairusd import _core
from hairusd.errors import Diagnostics, InputError
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render
from hairusd.scene.filters import FilterSettings
from pxr import Gf, Usd, UsdGeom, UsdRender, Vt

from helpers import run_here

RES = (160, 120)
DEPTH = 20.0
SPEED = 2.0  # scene units per frame along +x
TCPS = 30.0  # not USD's default 24: velocities are per second, through the stage's rate
WIDTH = 0.05


def _hair_points(x: float, xs=(0.0,)) -> np.ndarray:
    """One straight vertical hair (2 points) per x offset in xs, at x + offset."""
    return np.array([[x + o, y, -DEPTH] for o in xs for y in (-2.0, 2.0)], np.float32).reshape(-1, 3)


def _stage(path, motion="points", shutter=None, static_xs=(), moving_xs=(0.0,), topology_change=False,
           disable_motion_blur=False):
    """A stage of straight hairs at frame 1: ``moving_xs`` move along +x at SPEED (by ``motion``: "points"
    time samples at frames 0, 1, 2; "velocities" at frame 1; "xform" a time-sampled translate; "none"),
    ``static_xs`` in the same prim stay; ``shutter`` (open, close) authored on the camera."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)
    stage.SetTimeCodesPerSecond(TCPS)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    if shutter is not None:
        cam.CreateShutterOpenAttr(shutter[0])
        cam.CreateShutterCloseAttr(shutter[1])
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(*RES))
    settings.CreateCameraRel().SetTargets(["/Cam"])
    if disable_motion_blur:
        settings.CreateDisableMotionBlurAttr(True)
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    group = UsdGeom.Xform.Define(stage, "/Groom")
    curves = UsdGeom.BasisCurves.Define(stage, "/Groom/Hair")
    curves.CreateTypeAttr("linear")
    n = len(moving_xs) + len(static_xs)
    curves.CreateWidthsAttr(Vt.FloatArray([WIDTH]))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)

    def points_at(frame):
        shift = SPEED * (frame - 1.0) if motion == "points" else 0.0
        return np.concatenate([_hair_points(shift, moving_xs), _hair_points(0.0, static_xs)])

    counts = curves.CreateCurveVertexCountsAttr(Vt.IntArray([2] * n))
    pts = curves.CreatePointsAttr()
    if motion == "points":
        for frame in (0.0, 1.0, 2.0):
            pts.Set(Vt.Vec3fArray.FromNumpy(points_at(frame)), frame)
    else:
        pts.Set(Vt.Vec3fArray.FromNumpy(points_at(1.0)), 1.0)
    if motion == "velocities":
        vel = np.zeros((2 * n, 3), np.float32)
        vel[: 2 * len(moving_xs), 0] = SPEED * TCPS  # units per second
        curves.CreateVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(vel), 1.0)
    if motion == "xform":
        op = group.AddTranslateOp()
        for frame in (0.0, 1.0, 2.0):
            op.Set(Gf.Vec3d(SPEED * (frame - 1.0), 0.0, 0.0), frame)
    if topology_change:  # a third point from frame 1.2 on
        counts.Set(Vt.IntArray([2] * n), 0.0)
        counts.Set(Vt.IntArray([3] + [2] * (n - 1)), 1.2)
        three = np.concatenate([points_at(2.0)[:1], points_at(2.0)])
        pts.Set(Vt.Vec3fArray.FromNumpy(three), 2.0)
    stage.GetRootLayer().Save()
    return str(path)


def _render(path, diagnostics=None, **options):
    """Render frame 1 without the scene filters; with no copy budget unless given (a budget spreads a
    lone hair's copies, which these tests count, further apart)."""
    options.setdefault("motion_budget", 0.0)
    result, view, _ = render(path, 1.0, options=RenderOptions(**options), filters=FilterSettings.off(),
                             diagnostics=diagnostics or Diagnostics(echo=False))
    return result, view


def _columns(rgba, threshold=1e-4) -> np.ndarray:
    """The pixel columns the hair covers."""
    return np.flatnonzero(rgba[..., 3].max(axis=0) > threshold)


def _px_per_unit(view) -> float:
    return view.sx / DEPTH


@pytest.mark.parametrize("shutter", [(0.0, 0.6), (-0.25, 0.25), (-0.5, 0.2)])  # streaks of 5.6..13.3 px
def test_a_translating_hair_streaks_shutter_times_speed(tmp_path, shutter):
    path = _stage(tmp_path / "h.usda", shutter=shutter)
    sharp, view = _render(path, motion_blur=False)
    blurred, _ = _render(path)  # the camera's shutter
    assert 1 <= len(_columns(sharp.rgba)) <= 2
    streak = SPEED * (shutter[1] - shutter[0]) * _px_per_unit(view)
    cols = _columns(blurred.rgba)
    # the hair's path over the shutter and its width, within the pixels' rounding and the copies' last
    # step (copies at (k + xi) / K cover (K - 1) / K of the path)
    expected = streak + WIDTH * _px_per_unit(view)
    assert expected - 2.0 <= len(cols) <= expected + 1.5, (len(cols), expected)
    assert np.all(np.diff(cols) == 1)  # one streak, no gaps between the copies
    start = view.cx + SPEED * shutter[0] * _px_per_unit(view)  # where the hair is at shutter open
    assert abs(cols[0] - start) <= 1.5
    # the streak holds the hair's opacity spread over it: the same total alpha as the sharp hair's
    assert blurred.rgba[..., 3].sum() == pytest.approx(sharp.rgba[..., 3].sum(), rel=0.03)


def test_the_shutter_option_overrides_the_camera(tmp_path):
    path = _stage(tmp_path / "h.usda", shutter=(-0.25, 0.25))
    _, view = _render(path, motion_blur=False)
    blurred, _ = _render(path, shutter=(0.0, 1.0))
    assert abs(len(_columns(blurred.rgba)) - SPEED * _px_per_unit(view)) <= 2.5


@pytest.mark.parametrize("motion", ["velocities", "xform"])
def test_velocities_and_a_moving_transform_give_the_time_samples_image(tmp_path, motion):
    shutter = (-0.5, 0.5)
    samples, _ = _render(_stage(tmp_path / "points.usda", "points", shutter))
    other, _ = _render(_stage(tmp_path / f"{motion}.usda", motion, shutter))
    assert len(_columns(samples.rgba)) > 15
    assert np.array_equal(_columns(other.rgba), _columns(samples.rgba))
    assert np.abs(other.rgba - samples.rgba).max() < 1e-4


def test_a_zero_shutter_renders_exactly_as_without_motion_blur(tmp_path):
    path = _stage(tmp_path / "h.usda")  # the camera authors no shutter: USD's 0, 0
    zero, _ = _render(path)
    off, _ = _render(path, motion_blur=False)
    explicit, _ = _render(path, shutter=(0.0, 0.0))
    assert "hairs_moving" not in zero.stats
    for other in (off, explicit):
        assert np.array_equal(zero.rgba, other.rgba) and np.array_equal(zero.depth, other.depth)


def test_no_motion_blur_and_disable_motion_blur_render_the_frames_instant(tmp_path):
    sharp, _ = _render(_stage(tmp_path / "a.usda", shutter=(-0.5, 0.5)), motion_blur=False)
    disabled, _ = _render(_stage(tmp_path / "b.usda", shutter=(-0.5, 0.5), disable_motion_blur=True))
    none, _ = _render(_stage(tmp_path / "c.usda"))
    assert np.array_equal(sharp.rgba, none.rgba) and np.array_equal(disabled.rgba, none.rgba)


def test_no_blur_leaks_from_static_hair(tmp_path):
    path = _stage(tmp_path / "h.usda", shutter=(-0.5, 0.5), moving_xs=(2.0,), static_xs=(-3.0,))
    sharp, view = _render(path, motion_blur=False)
    blurred, _ = _render(path)
    left = int(view.cx)  # the static hair is left of the centre, the moving one right of it
    assert _columns(sharp.rgba[:, :left]).size and _columns(blurred.rgba[:, left:]).size > 15
    assert np.array_equal(blurred.rgba[:, :left], sharp.rgba[:, :left])
    assert blurred.stats["hairs_moving"] == 2  # the prim's curves: the static one drawn once, unchanged


def test_hair_moving_less_than_a_pixel_is_drawn_once(tmp_path):
    path = _stage(tmp_path / "h.usda")
    sharp, view = _render(path, motion_blur=False)
    slow, _ = _render(path, shutter=(0.0, 0.5 / (SPEED * _px_per_unit(view))))  # half a pixel of motion
    fast, _ = _render(path, shutter=(0.0, 2.0))  # 44 px
    assert slow.stats["hairs_moving"] == 1
    assert slow.stats["segments"] == sharp.stats["segments"]
    assert fast.stats["segments"] == 16 * sharp.stats["segments"]  # capped at 16 copies


def test_the_copy_budget_bounds_a_prims_copies_and_spreads_them_over_the_shutter(tmp_path):
    xs = tuple(0.5 * i for i in range(8))  # 8 hairs at the same speed
    path = _stage(tmp_path / "h.usda", shutter=(-0.5, 0.5), moving_xs=xs)
    sharp, view = _render(path, motion_blur=False)
    budget = RenderOptions().motion_budget
    bounded, _ = _render(path, motion_budget=budget)
    free, _ = _render(path)
    assert bounded.stats["segments"] <= budget * sharp.stats["segments"] < free.stats["segments"]
    # two copies per hair at 1/2 the opacity, a half-shutter apart: the same total alpha, spread as wide
    span = lambda r: np.ptp(_columns(r.rgba))  # noqa: E731
    assert span(bounded) >= span(free) - 0.5 * SPEED * _px_per_unit(view) - 1
    assert bounded.rgba[..., 3].sum() == pytest.approx(free.rgba[..., 3].sum(), rel=0.03)


def test_a_topology_change_within_the_shutter_renders_sharp_with_one_warning(tmp_path):
    path = _stage(tmp_path / "h.usda", shutter=(-0.5, 0.5), topology_change=True)
    diag = Diagnostics(echo=False)
    blurred, _ = _render(path, diagnostics=diag)
    sharp, _ = _render(path, motion_blur=False)
    lines = [ln for ln in diag.lines if "topology" in ln]
    assert len(lines) == 1 and "/Groom/Hair" in lines[0] and "without motion blur" in lines[0]
    assert np.array_equal(blurred.rgba, sharp.rgba)


def test_the_render_command_takes_shutter_and_no_motion_blur(tmp_path, capsys):
    path = _stage(tmp_path / "h.usda", shutter=(-0.5, 0.5))
    rc, _, err = run_here(["render", path, "--frame", "1", "--shutter", "0.5", "0", "-o", tmp_path / "x.exr"], capsys)
    assert rc == 2 and "--shutter" in err and "OPEN <= CLOSE" in err
    rc, _, err = run_here(["render", path, "--shutter", "0", "1", "--no-motion-blur"], capsys)
    assert rc == 2 and "not allowed with" in err
    for name, extra in (("blurred", []), ("sharp", ["--no-motion-blur"])):
        rc, _, err = run_here(["render", path, "--frame", "1", "-o", tmp_path / f"{name}.exr", "--json-stats",
                               tmp_path / f"{name}.json", *extra], capsys)
        assert rc == 0, err
    assert json.loads((tmp_path / "blurred.json").read_text())["hairs_moving"] == 1
    assert json.loads((tmp_path / "sharp.json").read_text())["hairs_moving"] == 0
    import OpenImageIO as oiio

    a = oiio.ImageBuf(str(tmp_path / "blurred.exr")).get_pixels(oiio.FLOAT)
    b = oiio.ImageBuf(str(tmp_path / "sharp.exr")).get_pixels(oiio.FLOAT)
    assert np.ptp(_columns(b[..., :4])) <= 1 and np.ptp(_columns(a[..., :4])) >= 5  # copies apart


def test_the_core_checks_the_motion_keys():
    points = _hair_points(0.0)
    batch = _core.HairBatch(points, np.array([2], np.int32), 0, 0, 0, np.eye(4))
    keys = np.stack([points, points + 1])
    m = np.stack([np.eye(4)] * 2)
    batch.set_motion(np.array([0.0, 1.0], np.float32), keys, m, 16, 1.0, 0.0)
    with pytest.raises(ValueError, match="at least 2 keys"):
        batch.set_motion(np.array([0.0], np.float32), keys[:1], m[:1], 16, 1.0, 0.0)
    with pytest.raises(ValueError, match="increase"):
        batch.set_motion(np.array([1.0, 0.0], np.float32), keys, m, 16, 1.0, 0.0)
    with pytest.raises(ValueError, match=r"points must be float32 \(2, 2, 3\)"):
        batch.set_motion(np.array([0.0, 1.0], np.float32), keys[:, :1], m, 16, 1.0, 0.0)
    with pytest.raises(ValueError, match="max_copies"):
        batch.set_motion(np.array([0.0, 1.0], np.float32), keys, m, 0, 1.0, 0.0)
    batch.set_motion(None, None, None, 16, 1.0, 0.0)  # cleared


def test_a_shutter_that_closes_before_it_opens_is_refused(tmp_path):
    path = _stage(tmp_path / "h.usda", shutter=(0.5, -0.5))
    with pytest.raises(InputError, match="/Cam: shutter open 0.5, close -0.5"):
        _render(path)


def test_deep_shadow_maps_see_the_hair_over_the_same_shutter(tmp_path):
    """--self-shadow dsm: a light's map draws the moving hair's copies too (more segments than the
    frame's instant), so that its shadow blurs with it; a static stage's maps are the instant's."""
    path = _stage(tmp_path / "h.usda", shutter=(-0.25, 0.25))
    sharp, _ = _render(path, motion_blur=False, self_shadow="dsm")
    blurred, _ = _render(path, self_shadow="dsm")

    def map_segments(result):
        return [entry["segments"] for entry in result.stats["shadow_maps"]["per_light"]]

    sharp_segments, blurred_segments = map_segments(sharp), map_segments(blurred)
    assert len(sharp_segments) == len(blurred_segments) >= 1  # the default key light's map at least
    assert all(b > s for b, s in zip(blurred_segments, sharp_segments))
    still = _stage(tmp_path / "s.usda", motion="none", shutter=(-0.25, 0.25))
    a, _ = _render(still, self_shadow="dsm")
    b, _ = _render(still, motion_blur=False, self_shadow="dsm")
    assert map_segments(a) == map_segments(b)
