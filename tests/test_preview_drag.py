"""The preview while the light is dragged (hairusd/preview/drag.py, the stride of src/shading/point_shading.*).

The key shaded at a stride: the points it shades are shaded exactly as at full density, the points between
are linear in u between them, and the other lights' share and the sRGB encoding are added after. The drag
view: holding a light slider shows every k-th hair, shaded by the same batches as the full view (its
points' colours are the full view's at the same curve points), and letting go shows the full view again,
shaded for the light where it was let go.
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  registers the schema before any stage is created
from hairusd import _core, preview
from hairusd.preview.shading import DRAG_SHADE_STRIDE
from hairusd.preview.viewer import light_from_angles

from test_preview_shading import SIZE, groom_stage, opened_preview


def _knots(curve: np.ndarray, stride: int) -> np.ndarray:
    """Per run of one curve's points: its first, every stride-th after it and its last (bool mask)."""
    n = len(curve)
    starts = np.flatnonzero(np.r_[True, curve[1:] != curve[:-1]])
    run = np.repeat(starts, np.diff(np.r_[starts, n]))
    last = np.r_[curve[1:] != curve[:-1], True]
    return ((np.arange(n) - run) % stride == 0) | last


@pytest.mark.parametrize("stride", [2, 4])
def test_a_stride_shades_its_points_exactly_and_interpolates_the_rest_in_u(tmp_path, stride):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        ps, view, h = win.point_shading, win.view, win.hair
        key, _rest = ps.light_records(view.world_to_camera, view.ortho, win.light, win.centre)
        full = ps.shade_with(view.world_to_camera, view.ortho, key)
        strided = ps.shade_with(view.world_to_camera, view.ortho, key, stride=stride)
        between = 0
        for p, f, s in zip(ps.prims, full, strided):
            curve, u = h.curve[p.start:p.end], h.u[p.start:p.end]
            knot = _knots(curve, stride)
            np.testing.assert_array_equal(s[knot], f[knot])  # the same shading at the points shaded
            at = np.flatnonzero(knot)
            for i in np.flatnonzero(~knot):
                lo, hi = at[at < i].max(), at[at > i].min()
                assert curve[lo] == curve[i] == curve[hi]
                t = (u[i] - u[lo]) / (u[hi] - u[lo])
                np.testing.assert_allclose(s[i], f[lo] + t * (f[hi] - f[lo]), rtol=1e-6, atol=1e-7)
                between += 1
        assert between > 0 and float(np.concatenate(full).max()) > 0.02  # lit, and points interpolated


def test_the_strided_key_over_the_other_lights_is_encoded_as_the_full_view(tmp_path):
    """shade(stride=k): the interpolated key plus the cached other lights, encoded as the render's PNG."""
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        ps, view = win.point_shading, win.view
        key, rest = ps.light_records(view.world_to_camera, view.ortho, win.light, win.centre)
        key_only = np.concatenate(ps.shade_with(view.world_to_camera, view.ortho, key, stride=DRAG_SHADE_STRIDE))
        others = np.concatenate(ps.shade_with(view.world_to_camera, view.ortho, rest))
        codes = np.zeros((len(key_only), 3), np.uint8)
        got = ps.shade(view.world_to_camera, view.ortho, win.light, win.centre, srgb8=codes, stride=DRAG_SHADE_STRIDE)
        np.testing.assert_allclose(got, key_only + others, rtol=1e-6, atol=1e-7 * float(got.max()))
        want = _core.srgb8(np.concatenate([got, np.ones((len(got), 1), np.float32)], 1)[None])[0, :, :3]
        np.testing.assert_array_equal(codes, want)


def test_a_stride_below_one_is_refused(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        ps, view = win.point_shading, win.view
        key, _ = ps.light_records(view.world_to_camera, view.ortho, win.light, win.centre)
        with pytest.raises(ValueError, match="stride must be at least 1"):
            ps.shade_with(view.world_to_camera, view.ortho, key, stride=0)


def _by_point(win, hair, rgb) -> dict:
    """Each drawn point's colour keyed by (prim, curve, u)."""
    out = {}
    for index, start, end in hair.prim_ranges:
        for i in range(start, end):
            out[(index, int(hair.curve[i]), float(hair.u[i]))] = tuple(int(v) for v in rgb[i])
    return out


def test_holding_a_light_slider_shows_every_kth_hair_and_letting_go_the_full_view(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win._controls()
        win.drag_budget = 30  # 66 segments drawn: a drag frame draws every 3rd hair
        full_before = np.asarray(win._rgb).copy()
        win.widgets["azimuth"].InvokeEvent("StartInteractionEvent")
        assert win.dragging and win.drag_view is not None
        dv = win.drag_view
        assert dv.hair.step == 3 and dv.hair.hairs_shown == 3 < win.hair.hairs_shown == 9
        assert dv.actor.GetVisibility() and not win.hair_actor.GetVisibility()
        overlay = lambda: win.plotter.actors["mode"].GetText(0)  # noqa: E731
        before = overlay()
        win.update_light(light_from_angles(120.0, 20.0, win.up_axis), render=False)
        assert overlay() == before  # the slider shows the angle while held
        np.testing.assert_array_equal(np.asarray(win._rgb), full_before)  # the hidden full view is left
        # the drag view's colours at its shaded points are the full view's at the same curve points
        w2c, ortho = win._camera_key()
        full = np.zeros_like(np.asarray(win._rgb))
        win.point_shading.shade(w2c, ortho, win.light, win.centre, srgb8=full)
        theirs, mine = _by_point(win, win.hair, full), _by_point(win, dv.hair, np.asarray(dv.rgb))
        knot = _knots(dv.hair.curve, DRAG_SHADE_STRIDE)
        keys = list(mine)
        assert all(mine[keys[i]] == theirs[keys[i]] for i in np.flatnonzero(knot))
        assert sum(mine[k] != _by_point(win, dv.hair, dv.hair.plain)[k] for k in keys) > 0  # shaded, not plain
        win.widgets["azimuth"].InvokeEvent("EndInteractionEvent")
        assert not win.dragging and win.hair_actor.GetVisibility() and not dv.actor.GetVisibility()
        assert "turned to azimuth 120 deg, elevation 20 deg" in overlay() != before
        np.testing.assert_array_equal(np.asarray(win._rgb), full)  # every point, for where it was let go


def test_a_drag_over_few_segments_keeps_every_hair_and_strides_the_key(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win.begin_drag()  # 66 segments: under the drag budget
        assert win.dragging and win.drag_view is None and win.hair_actor.GetVisibility()
        win.update_light(light_from_angles(-60.0, 10.0, win.up_axis), render=False)
        w2c, ortho = win._camera_key()
        want = np.zeros_like(np.asarray(win._rgb))
        win.point_shading.shade(w2c, ortho, win.light, win.centre, srgb8=want, stride=DRAG_SHADE_STRIDE)
        np.testing.assert_array_equal(np.asarray(win._rgb), want)
        win.end_drag(render=False)
        win.point_shading.shade(w2c, ortho, win.light, win.centre, srgb8=want)
        np.testing.assert_array_equal(np.asarray(win._rgb), want)


def test_the_self_shadow_view_while_dragging_is_the_full_views_grey_at_the_same_points(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE, mode="shadow") as win:
        win.drag_budget = 30
        win.begin_drag()
        win.update_light(light_from_angles(150.0, -10.0, win.up_axis), render=False)
        dv = win.drag_view
        win.end_drag(render=False)
        theirs, mine = _by_point(win, win.hair, np.asarray(win._rgb)), _by_point(win, dv.hair, np.asarray(dv.rgb))
        assert all(mine[k] == theirs[k] for k in mine)
        baked = ~np.isnan(dv.hair.depth)
        assert baked.any() and (~baked).any()  # a baked prim in grey, the unbaked one plain
        assert (np.asarray(dv.rgb)[baked].min(axis=1) == np.asarray(dv.rgb)[baked].max(axis=1)).all()


def test_a_prim_drawn_only_while_dragging_gets_its_own_batch_and_the_lobe_controls(tmp_path):
    """Prims /W/A (3 hairs) and /W/B (1 hair, the 4th of the curve order): the full view at every 2nd hair
    draws A's 1st and 3rd and no hair of B; the drag view at every 3rd draws A's 1st and B's. B's points
    are shaded as a full view of every hair shades them, and a lobe control reaches them."""
    from pxr import Usd, UsdGeom

    from test_preview_shading import _camera, _curly, _curves, _hairtypes, _lights

    path = tmp_path / "two.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    types = _hairtypes(stage)
    _curves(stage, "/W/A", _curly(3, 7, -2.0), baked=True, types=types)
    _curves(stage, "/W/B", _curly(1, 7, 2.0), baked=True, types=types[:1])
    _camera(stage)
    _lights(stage)
    stage.GetRootLayer().Save()
    every = preview.open_preview(str(path), off_screen=True, size=SIZE)  # every hair: the reference
    win = preview.open_preview(str(path), off_screen=True, size=SIZE, budget=12)  # 24 segments: every 2nd
    try:
        assert win.hair.step == 2 and [r[0] for r in win.hair.prim_ranges] == [0]
        win.drag_budget = 8  # every 3rd
        win.begin_drag()
        dv = win.drag_view
        assert [r[0] for r in dv.hair.prim_ranges] == [0, 1] and [p.shared for p in dv.shading.prims] == [True, False]
        light = light_from_angles(70.0, 30.0, win.up_axis)
        for w in (win, every):
            w.update_light(light, render=False)
        w2c, ortho = win._camera_key()
        mine = np.zeros_like(np.asarray(dv.rgb))
        dv.shading.shade(w2c, ortho, win.light, win.centre, srgb8=mine)
        want = _by_point(every, every.hair, np.asarray(every._rgb))
        got = _by_point(win, dv.hair, mine)
        assert all(got[k] == want[k] for k in got) and any(k[0] == 1 for k in got)
        win.set_control("R.intensity", 3.0, hairtype=win.hairtype, render=False)
        every.set_control("R.intensity", 3.0, hairtype=every.hairtype, render=False)
        dv.shading.shade(w2c, ortho, win.light, win.centre, srgb8=mine)
        changed = _by_point(win, dv.hair, mine)
        want = _by_point(every, every.hair, np.asarray(every._rgb))
        assert all(changed[k] == want[k] for k in changed)
        assert any(changed[k] != got[k] for k in changed if k[0] == 1)  # B's hair took the control
    finally:
        win.close()
        every.close()
