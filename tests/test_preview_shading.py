"""The preview's shaded view (hairusd/preview/shading.py, src/shading/point_shading.*) and its artist-control
write-back (hairusd/preview/lobe_edits.py).

The shaded view is the render's own vertex shading of the drawn points: its per-point colours are
checked against the vertices the render's tessellator shades at the same curve points (the tessellator
run with one piece per control segment, so that its vertices are the curves' control points), for
the fibre model and Kajiya-Kay, with hairtype colour ramps, a bake on one prim and not the other, and
three kinds of light. Then what the user does: turning the light (to the back: the front goes dark
and the rim lights up), moving the camera (reshaded), the lobe controls (a slider changes the image),
and writing the controls back to the stage (authored values read back; the rest of the stage
untouched; an unwritable file is one line naming it, nothing lost).
"""
from __future__ import annotations

import contextlib
import math
import os
import stat

import numpy as np
import pytest

import hairusd  # noqa: F401  registers the schema before any stage is created
from hairusd import _core, preview, tokens
from hairusd.errors import Diagnostics, InputError
from hairusd.lobes import ArtistControls, read_artist_controls
from hairusd.preview import lobe_edits
from hairusd.preview.shading import moved_key
from hairusd.preview.viewer import camera_matrix, light_from_angles
from hairusd.render.delegate import HairRenderDelegate, RenderOptions, world_bound
from hairusd.scene.pipeline import build_scene
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, Vt

from helpers import hairusd_script, one_line  # noqa: F401
from test_preview import hairusd_cli, read_png

SIZE = (320, 240)


@contextlib.contextmanager
def opened_preview(*args, **kwargs):
    """preview.open_preview's window, closed on leaving (also when the test fails)."""
    win = preview.open_preview(*args, **kwargs)
    try:
        yield win
    finally:
        win.close()


# the point shading and the render's tessellator reach camera space by different products (world
# points x world->camera in float32 here, object points x object->camera in double there): the
# radiance differs by float rounding of the inputs, measured up to 4.4e-6 relative
SAME_SHADING_RTOL = 2e-5


# -- stages ---------------------------------------------------------------------------------------
def _curly(n: int, points: int, y0: float, z: float = 0.0) -> list[np.ndarray]:
    """n wavy hairs along x, one above the other (no three points in a line: the render merges none)."""
    t = np.linspace(0.0, 1.0, points)
    return [np.stack([-4.0 + 8.0 * t, y0 + 0.9 * k + 0.35 * np.sin(7.0 * t + k), z + 0.4 * np.cos(5.0 * t + k)], axis=1)
            for k in range(n)]


def _camera(stage, pos=(0.0, 0.0, 20.0)) -> None:
    cam = UsdGeom.Camera.Define(stage, "/W/Camera")
    m = Gf.Matrix4d()
    m.SetLookAt(Gf.Vec3d(*pos), Gf.Vec3d(0, 0, 0), Gf.Vec3d(0, 1, 0))
    cam.AddTransformOp().Set(m.GetInverse())
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 1000.0))
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(*SIZE))
    settings.CreateCameraRel().SetTargets([cam.GetPath()])


def _lights(stage) -> None:
    """A distant key (towards +Z+X), a sphere rim light behind and above, a dome fill."""
    key = UsdLux.DistantLight.Define(stage, "/W/Key")
    key.AddRotateXYZOp().Set(Gf.Vec3f(-20, 35, 0))
    key.CreateIntensityAttr(1.0)
    rim = UsdLux.SphereLight.Define(stage, "/W/Rim")
    rim.AddTranslateOp().Set(Gf.Vec3d(2.0, 6.0, -12.0))
    rim.CreateRadiusAttr(0.5)
    rim.CreateIntensityAttr(8.0)
    dome = UsdLux.DomeLight.Define(stage, "/W/Fill")
    dome.CreateIntensityAttr(0.2)


def _hairtypes(stage) -> list[Sdf.Path]:
    types = []
    for name, colors in (("Plain", [(0.55, 0.35, 0.2)]), ("Ramp", [(0.9, 0.75, 0.5), (0.25, 0.12, 0.06)])):
        prim = stage.DefinePrim(f"/W/HairTypes/{name}", "HairType")
        prim.CreateAttribute("hairusd:color", Sdf.ValueTypeNames.Color3fArray).Set(
            Vt.Vec3fArray([Gf.Vec3f(*c) for c in colors]))
        types.append(prim.GetPath())
    return types


def _curves(stage, path: str, hairs, baked: bool, types=None, color=(0.3, 0.5, 0.8), basis=None):
    curves = UsdGeom.BasisCurves.Define(stage, path)
    curves.CreateTypeAttr("linear" if basis is None else "cubic")
    if basis is not None:
        curves.CreateBasisAttr(basis)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(h) for h in hairs]))
    pts = np.concatenate(hairs).astype(np.float32)
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateWidthsAttr(Vt.FloatArray([0.05]))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    api = UsdGeom.PrimvarsAPI(curves)
    api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
        Vt.Vec3fArray([Gf.Vec3f(*color)]))
    if types:
        prim = curves.GetPrim()
        prim.ApplyAPI("HairAPI")
        prim.CreateRelationship(tokens.HAIR_TYPES_REL).SetTargets(types)
        api.CreatePrimvar("hairtype", Sdf.ValueTypeNames.IntArray, "uniform").Set(
            [k % len(types) for k in range(len(hairs))])
    if baked:  # escape normals turning along each hair, depths rising root -> tip
        rng = np.random.default_rng(3)
        n = rng.normal(size=(len(pts), 3)).astype(np.float32)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        depth = np.concatenate([np.linspace(0.05, 0.6, len(h)) for h in hairs]).astype(np.float32)
        api.CreatePrimvar("selfShadow:normal", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.vertex).Set(
            Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(n)))
        api.CreatePrimvar("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
            Vt.FloatArray.FromNumpy(depth))
        curves.GetPrim().CreateAttribute("hairusd:selfShadow:scale", Sdf.ValueTypeNames.Float).Set(1.5)


def groom_stage(path) -> str:
    """Two prims: hairtyped (a constant colour and a ramp) and baked; display-coloured and unbaked."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    _curves(stage, "/W/Groom", _curly(6, 9, -3.0), baked=True, types=_hairtypes(stage))
    _curves(stage, "/W/Loose", _curly(3, 7, 2.6, z=1.0), baked=False)
    _camera(stage)
    _lights(stage)
    stage.GetRootLayer().Save()
    return str(path)


# -- the shading is the render's ------------------------------------------------------------------
def _render_vertices(stage_path: str, view, shading: str) -> dict:
    """The render's shaded vertices per prim (ids are curve indices), one piece per control segment."""
    scene = build_scene(stage_path, diagnostics=Diagnostics(echo=False))
    hair_prims = scene.hair_prims()
    out = {}
    for hair in hair_prims:
        d = HairRenderDelegate(view, RenderOptions(adaptive=False, fixed_subdivisions=1, occlusion_culling=False,
                                                   shading=shading))
        d.sync_lights(scene.lights(), bound=world_bound(hair_prims, scene.meshes()))
        d.sync_hair(hair, 0)
        out[hair.path] = d.ribbons.arrays()
    return out


def _matches_the_render(stage: str, shading: str) -> int:
    """Opens the preview and checks every render vertex's colour against the preview's point there (the
    same curve, within a thousandth of a pixel; the render may merge straight runs into one piece, whose
    ends are control points); returns the vertices compared."""
    with opened_preview(stage, off_screen=True, size=SIZE, shading=shading) as win:
        view, ps, h = win.view, win.point_shading, win.hair
        assert win.mode == "shaded" and ps.model == shading and win.hair.step == 1
        mine = ps.shade(view.world_to_camera, view.ortho, win.light, win.centre)
        rendered = _render_vertices(stage, view, shading)
        proj = view.project(h.points)[:, :2]
        compared = 0
        for p in ps.prims:
            r = rendered[p.hair.path]
            s = slice(p.start, p.end)
            theirs = np.stack([r["x"], r["y"]], 1)
            for c in np.unique(r["id"]):
                ours = np.flatnonzero(h.curve[s] == c)
                at = np.flatnonzero(r["id"] == c)
                d = np.linalg.norm(proj[s][ours][None, :, :] - theirs[at][:, None, :], axis=2)
                nearest = d.argmin(axis=1)
                assert d[np.arange(len(at)), nearest].max() < 1e-3  # the same points
                got, want = mine[s][ours[nearest]], r["rgb"][at]
                np.testing.assert_allclose(got, want, rtol=SAME_SHADING_RTOL, atol=1e-6 * float(r["rgb"].max()))
                compared += len(at)
            assert r["rgb"].max() > 0.02  # lit
        # the colours drawn are those, as the render's PNG encodes them
        srgb = _core.srgb8(np.concatenate([mine, np.ones((len(mine), 1), np.float32)], 1)[None])[0, :, :3]
        np.testing.assert_array_equal(np.asarray(win._rgb), srgb)
        return compared


@pytest.mark.parametrize("shading", ["fiber", "kajiya-kay"])
def test_shaded_points_are_the_renders_shading_of_the_same_points(tmp_path, shading):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE, shading=shading) as win:
        ps = win.point_shading
        assert [p.baked for p in ps.prims] == [True, False]
        assert moved_key(ps.stage_lights, win.light, win.centre)[1] == "/W/Key" == win.light_source
        n_points = len(win.hair.points)
    assert _matches_the_render(stage, shading) == n_points  # no merged pieces on wavy hair: every point


@pytest.mark.parametrize("basis", ["catmullRom", "bspline"])
def test_points_on_cubic_curves_are_shaded_as_the_render_shades_them(tmp_path, basis):
    """Cubic curves are drawn through points evaluated on the curve (several per control segment): the
    render's vertices at the segments' ends are among them, their normal, depth, tangent and colour
    evaluated through the same basis."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "cubic.usda"))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    _curves(stage, "/W/Cubic", _curly(5, 8, -2.0), baked=True, types=_hairtypes(stage), basis=basis)
    _camera(stage)
    _lights(stage)
    stage.GetRootLayer().Save()
    with opened_preview(str(tmp_path / "cubic.usda"), off_screen=True, size=SIZE) as win:
        assert win.hair.samples_per_segment == 4 and len(win.hair.points) > 5 * 8
    assert _matches_the_render(str(tmp_path / "cubic.usda"), "fiber") >= 5 * 5


@pytest.mark.parametrize("name", ["arnold_ramp", "mtlx_chiang_melanin", "preview_surface"])
def test_shaded_points_take_the_bound_materials_as_the_render_does(name):
    from test_materials import stage

    assert _matches_the_render(stage(name), "fiber") > 100


def test_the_key_alone_over_the_cached_other_lights_is_all_the_lights_at_once(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        ps, view = win.point_shading, win.view
        key, rest = ps.light_records(view.world_to_camera, view.ortho, win.light, win.centre)
        assert len(key) == 1 and len(rest) == 2  # the distant key; the rim (point-like from the hair), the dome
        together = np.concatenate(ps.shade_with(view.world_to_camera, view.ortho, key + rest))
        split = ps.shade(view.world_to_camera, view.ortho, win.light, win.centre)
        np.testing.assert_allclose(split, together, rtol=1e-6, atol=1e-7 * float(together.max()))
        assert set(ps.light_paths()) == {"/W/Key", "/W/Rim", "/W/Fill"}


def test_the_eye_terms_kept_from_one_shading_give_the_next_the_same_colours(tmp_path):
    """The terms that depend on the camera alone, written while the other lights are shaded, read back by
    the key's shading (every point, and at a stride): bit for bit what computing them again gives."""
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        ps, view = win.point_shading, win.view
        w2c = view.world_to_camera
        key, rest = ps.light_records(w2c, view.ortho, win.light, win.centre)
        terms = [np.full((p.end - p.start, _core.POINT_EYE_TERMS), np.nan, np.float32) for p in ps.prims]
        others = ps.shade_with(w2c, view.ortho, rest, eye_terms=terms)
        assert all(np.isfinite(t).all() for t in terms)  # every point's written
        for a, b in zip(others, ps.shade_with(w2c, view.ortho, rest)):
            np.testing.assert_array_equal(a, b)
        for stride in (1, 4):
            again = ps.shade_with(w2c, view.ortho, key, stride=stride)
            kept = ps.shade_with(w2c, view.ortho, key, stride=stride, eye_terms=terms, reuse=True)
            for a, b in zip(again, kept):
                np.testing.assert_array_equal(a, b)
        # read back they are what is used: other terms give other colours
        wrong = [t * np.float32(0.5) for t in terms]
        moved = ps.shade_with(w2c, view.ortho, key, eye_terms=wrong, reuse=True)
        assert any(not np.array_equal(a, b) for a, b in zip(moved, again))
        with pytest.raises(ValueError, match="reuse_eye_terms needs eye_terms"):
            p = ps.prims[0]
            _core.shade_points(p.batch, p.points, w2c, key, reuse_eye_terms=True)


def test_a_stage_lit_by_a_dome_alone_gains_a_key_when_the_light_is_turned():
    from test_materials import stage

    with opened_preview(stage("preview_surface"), off_screen=True, size=SIZE) as win:
        ps = win.point_shading
        assert ps.key_path is None and ps.light_paths() == ["/World/Dome"]  # as the render lights it
        assert "(no key light: turning the light adds one)" in win.mode_line()
        before = np.asarray(win._rgb).astype(int)
        win.update_light(light_from_angles(40.0, 30.0, win.up_axis), render=False)
        assert ps.key_path == "(preview key)" and ps.light_paths() == ["(preview key)", "/World/Dome"]
        assert "by key (preview key) turned to azimuth 40 deg, elevation 30 deg" in win.mode_line()
        assert (np.asarray(win._rgb).astype(int) - before).sum(axis=1).min() >= 0  # a light added: never darker
        assert (np.asarray(win._rgb).astype(int) - before).sum() > 0


# -- what the user moves --------------------------------------------------------------------------
def test_a_light_moved_to_the_back_darkens_the_front_and_lights_the_rim(tmp_path):
    """A baked bundle of straight hairs along x (a ponytail's cross-section a disc in y, z), lit by its key
    alone, seen from the front (+z): lit from the front, the hair on the bundle's front is bright; with
    the light turned to the back that hair goes dark (the bundle shadows it), and the hair along the
    silhouette, lit through a thin edge (and the fibres' forward scattering), outshines it."""
    path = tmp_path / "bundle.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    rng = np.random.default_rng(5)
    r, a = np.sqrt(rng.uniform(0, 1, 2000)), rng.uniform(0, 2 * np.pi, 2000)
    x = np.linspace(-4.0, 4.0, 9)
    hairs = [np.stack([x, np.full(9, ri * math.cos(ai)), np.full(9, ri * math.sin(ai))], 1) for ri, ai in zip(r, a)]
    _curves(stage, "/W/Bundle", hairs, baked=False, color=(0.8, 0.6, 0.4))
    _camera(stage, pos=(0.0, 0.0, 14.0))
    UsdLux.DistantLight.Define(stage, "/W/Key").CreateIntensityAttr(1.0)
    stage.GetRootLayer().Save()
    del stage  # (its layer, held open, would hide the bake's new sublayer from this process)
    proc = hairusd_cli("bake", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with opened_preview(str(path), off_screen=True, size=SIZE) as win:
        p = win.hair.points
        assert win.point_shading.any_baked and "self-shadowed by the bake" in win.mode_line()
        front = p[:, 2] > 0.75  # the bundle's front
        rim = (np.abs(p[:, 1]) > 0.8) & (np.abs(p[:, 2]) < 0.3)  # along its silhouette
        assert front.sum() > 500 and rim.sum() > 500

        def lum(azimuth):
            win.update_light(light_from_angles(azimuth, 0.0, "Y"), render=False)
            w2c, ortho = win._camera_key()
            y = win.point_shading.shade(w2c, ortho, win.light, win.centre) @ np.array([0.2126, 0.7152, 0.0722])
            return float(y[front].mean()), float(y[rim].mean()), win.render_image()

        front_lit, front_lit_rim, img_front = lum(0.0)
        back_lit, back_lit_rim, img_back = lum(180.0)
        assert front_lit > 3.0 * back_lit, (front_lit, back_lit)  # the front goes dark
        assert back_lit_rim > 1.5 * back_lit, (back_lit_rim, back_lit)  # lit from behind, the rim outshines it
        assert back_lit_rim / back_lit > 2.0 * front_lit_rim / front_lit  # the rim gains on the front
        assert np.abs(img_front.astype(int) - img_back.astype(int)).sum(axis=2).max() > 60  # the image changed
        assert "azimuth 180 deg" in win.mode_line() and "/W/Key" in win.mode_line()


def test_unbaked_hair_is_shaded_unshadowed_and_says_so(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "loose.usda"))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    _curves(stage, "/W/Loose", _curly(3, 7, -1.0), baked=False)
    _camera(stage)
    stage.GetRootLayer().Save()
    proc = hairusd_cli("preview", tmp_path / "loose.usda", "--screenshot", tmp_path / "loose.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "shaded unshadowed: /W/Loose" in proc.stderr and "shaded view" in proc.stderr
    stats = preview.screenshot(str(tmp_path / "loose.usda"), None, size=SIZE)
    assert stats["mode"] == "shaded" and stats["self_shadow"].startswith("unshadowed")
    assert stats["lights"] == ["(default key)", "(default fill)"]  # the render's defaults, key turned


def test_moving_the_camera_reshades_for_the_new_eye(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win.render_image()
        before = np.asarray(win._rgb).copy()
        win.plotter.camera.Azimuth(40.0)  # what dragging the view does to the camera
        win.render_image()
        after = np.asarray(win._rgb).copy()
        cam = win.plotter.camera
        w2c = camera_matrix(cam)
        want = win.point_shading.shade(w2c, bool(cam.GetParallelProjection()), win.light, win.centre)
        srgb = _core.srgb8(np.concatenate([want, np.ones((len(want), 1), np.float32)], 1)[None])[0, :, :3]
        np.testing.assert_array_equal(after, srgb)  # shaded for the camera it is drawn from
        assert np.abs(after.astype(int) - before.astype(int)).max() > 10


def test_the_overlay_says_what_is_shown(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    stats, _ = preview.screenshot(stage, None, size=SIZE, return_image=True, light_angles=(30.0, 10.0))
    assert stats["mode"] == "shaded" and stats["shading"] == "fiber" and stats["key_light"] == "/W/Key"
    assert stats["hairs_drawn"] == stats["hairs_total"] == 9 and stats["points_drawn"] == 6 * 9 + 3 * 7
    assert "1 prim(s) without a bake unshadowed" in stats["self_shadow"]
    with opened_preview(stage, off_screen=True, size=SIZE, light_angles=(30.0, 10.0)) as win:
        line = win.mode_line()
        assert line.startswith("shaded (fibre model, as the render) by key /W/Key turned to azimuth 30 deg")
        assert "/W/Rim" in line and "/W/Fill" in line and "without a bake unshadowed" in line
        assert "all hair drawn (9 of 9 hairs" in win.info_lines()[1]
        win.set_mode("shadow", render=False)
        assert win.mode_line().startswith("self-shadow towards the key light")
        win.next_mode()
        assert win.mode == "depth"
        win.next_mode()
        assert win.mode == "shaded"


# -- the lobe controls ----------------------------------------------------------------------------
def test_a_lobe_slider_changes_the_shaded_image(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        assert win.hairtype == "/W/HairTypes/Plain"
        before = np.asarray(win._rgb).copy()
        plain = win.hair.curve % 2 == 0  # the groom's even curves are Plain's
        plain[win.point_shading.prims[0].end:] = False
        win.set_control("R.intensity", 4.0, render=False)
        after = np.asarray(win._rgb).copy()
        assert (after[plain].astype(int) - before[plain].astype(int)).sum() > 0  # brighter highlights
        others = ~plain
        np.testing.assert_array_equal(after[others], before[others])  # the other hairtype untouched


def test_the_window_controls_drive_the_view(tmp_path):
    """The sliders and keys of the interactive window, driven as their callbacks are (an offscreen
    plotter has the interactor and widgets, not a display)."""
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win._controls()
        assert sorted(win.widgets) == ["azimuth", "elevation", "high", "lobe", "low"]
        enabled = lambda: {n: bool(w.GetEnabled()) for n, w in win.widgets.items()}  # noqa: E731
        assert enabled() == dict(azimuth=True, elevation=True, low=False, high=False, lobe=True)
        rep = win.widgets["lobe"].GetRepresentation()
        assert (win.control.name, rep.GetMinimumValue(), rep.GetMaximumValue()) == ("R.intensity", 0.0, 4.0)
        win._cycle(control=1)  # c
        assert win.control.name == "R.shift" and rep.GetTitleText() == "R.shift of Plain"
        assert (rep.GetMinimumValue(), rep.GetMaximumValue()) == (-10.0, 10.0)
        win._on_lobe(2.5)  # the slider
        assert win.controls_of("/W/HairTypes/Plain").lobes["R"].shift == 2.5
        assert win.controls_of("/W/HairTypes/Ramp").lobes["R"].shift == 0.0
        assert "lobe control R.shift = 2.5 of /W/HairTypes/Plain" in win.plotter.actors["mode"].GetText(0)
        win._cycle(hairtype=1)  # t
        assert win.hairtype == "/W/HairTypes/Ramp" and rep.GetValue() == 0.0
        before = win.light.copy()
        win._turn(90.0, 0.0)  # an arrow key
        assert not np.allclose(win.light, before)
        assert win.widgets["azimuth"].GetRepresentation().GetValue() == pytest.approx(
            (math.degrees(math.atan2(before[0], before[2])) + 90.0 + 180.0) % 360.0 - 180.0)
        win.next_mode()  # m
        assert win.mode == "shadow" and not enabled()["lobe"]
        win.next_mode()
        assert win.mode == "depth" and enabled() == dict(azimuth=False, elevation=False, low=True, high=True,
                                                          lobe=False)
        win.next_mode()
        win._cycle(hairtype=1)  # back to Plain, whose R shift moved
        win._on_write()  # w
        assert win.messages[-1].startswith("wrote 1 lobe control(s) of /W/HairTypes/Plain")
    assert _read(stage, "/W/HairTypes/Plain").lobes["R"].shift == 2.5


def test_lobe_edits_parse_and_apply():
    c = ArtistControls()
    for text, check in (("R.intensity=1.5", lambda: c.lobes["R"].intensity == 1.5),
                        ("TRT.shift=-3", lambda: c.lobes["TRT"].shift == -3.0),
                        ("TT.color=1,0.8,0.6", lambda: c.lobes["TT"].color == (1.0, 0.8, 0.6)),
                        ("glint.width=12", lambda: c.glint_width == 12.0)):
        lobe_edits.apply_edit(c, *lobe_edits.parse_edit(text))
        assert check()
    for bad in ("R.gloss=1", "R.intensity", "R.intensity=x", "R.intensity=1,2", "TT.color=1,2"):
        with pytest.raises(InputError):
            lobe_edits.apply_edit(ArtistControls(), *lobe_edits.parse_edit(bad))


# -- writing the controls back --------------------------------------------------------------------
def _content(path: str) -> dict:
    """Every attribute value and relationship target of a stage, by property path, but the lobe controls."""
    stage = Usd.Stage.Open(path)
    out = {}
    for prim in stage.Traverse():
        for prop in prim.GetProperties():
            name = prop.GetName()
            if name.startswith(("hairusd:lobe:", "hairusd:glint:")):
                continue
            value = prop.Get() if isinstance(prop, Usd.Attribute) else prop.GetTargets()
            out[str(prop.GetPath())] = str(value)
        out[str(prim.GetPath())] = (prim.GetTypeName(), [s for s in prim.GetAppliedSchemas()
                                                        if s != tokens.HAIR_LOBES_API])
    return out


def _read(stage_path: str, prim: str) -> ArtistControls:
    stage = Usd.Stage.Open(stage_path)  # (kept alive while its prim is read)
    return read_artist_controls(stage.GetPrimAtPath(prim), Usd.TimeCode.Default())


def _edited() -> ArtistControls:
    c = ArtistControls()
    lobe_edits.apply_edit(c, "R.intensity", 1.5)
    lobe_edits.apply_edit(c, "TRT.shift", -2.5)
    lobe_edits.apply_edit(c, "TT.color", (1.0, 0.8, 0.6))
    lobe_edits.apply_edit(c, "glint.intensity", 0.5)
    return c


def test_written_controls_read_back_equal_and_the_rest_is_untouched(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    before = _content(stage)
    c = _edited()
    line = lobe_edits.write_controls(stage, "/W/HairTypes/Ramp", c)
    assert line == (f"wrote 4 lobe control(s) of /W/HairTypes/Ramp into {stage}: glint:intensity, lobe:R:intensity, "
                    "lobe:TRT:shift, lobe:TT:color")
    reopened = Usd.Stage.Open(stage)
    prim = reopened.GetPrimAtPath("/W/HairTypes/Ramp")
    assert prim.HasAPI(tokens.HAIR_LOBES_API)
    back = read_artist_controls(prim, Usd.TimeCode.Default())
    assert back.lobes["TT"].color == pytest.approx((1.0, 0.8, 0.6))
    back.lobes["TT"].color = c.lobes["TT"].color  # (float32 in the file)
    assert back == c
    assert _content(stage) == before
    other = read_artist_controls(reopened.GetPrimAtPath("/W/HairTypes/Plain"), Usd.TimeCode.Default())
    assert other.is_physical()
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".hairusd-")]  # no temporary left
    # writing the same values again changes nothing
    mtime = os.stat(stage).st_mtime_ns
    assert "unchanged" in lobe_edits.write_controls(stage, "/W/HairTypes/Ramp", c)
    assert os.stat(stage).st_mtime_ns == mtime


def test_an_animated_control_is_not_overwritten_by_a_default(tmp_path):
    """A default authored under time samples would not show at any time: the write is refused, one line
    naming the file, the prim and the attribute, and the file is unchanged."""
    stage = groom_stage(tmp_path / "groom.usda")
    s = Usd.Stage.Open(stage)
    name = tokens.lobe_attribute("R", "intensity")
    attr = s.GetPrimAtPath("/W/HairTypes/Ramp").CreateAttribute(name, Sdf.ValueTypeNames.Float)
    attr.Set(1.0, 1.0)
    attr.Set(2.0, 10.0)
    s.GetRootLayer().Save()
    data = open(stage, "rb").read()
    with pytest.raises(InputError) as e:
        lobe_edits.write_controls(stage, "/W/HairTypes/Ramp", _edited())
    msg = str(e.value)
    assert "\n" not in msg and stage in msg and "/W/HairTypes/Ramp" in msg and name in msg
    assert open(stage, "rb").read() == data


def test_writes_from_the_window_add_up(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win.set_control("R.intensity", 2.0, render=False)
        assert win.write_lobes().startswith("wrote 1 lobe control(s) of /W/HairTypes/Plain")
        win.set_control("TT.shift", 3.0, render=False)
        assert win.write_lobes().startswith("wrote 1 lobe control(s) of /W/HairTypes/Plain")
    got = _read(stage, "/W/HairTypes/Plain")
    assert got.lobes["R"].intensity == 2.0 and got.lobes["TT"].shift == 3.0


def _layered(tmp_path) -> tuple[str, str]:
    """A root layer over a sublayer that defines the groom and its hairtypes."""
    sub = groom_stage(tmp_path / "groom_def.usda")
    root = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    root.GetRootLayer().subLayerPaths.append("./groom_def.usda")
    root.GetRootLayer().Save()
    return str(tmp_path / "shot.usda"), sub


def test_controls_go_to_the_layer_that_defines_the_hairtype(tmp_path):
    root, sub = _layered(tmp_path)
    root_bytes = open(root, "rb").read()
    line = lobe_edits.write_controls(root, "/W/HairTypes/Plain", _edited())
    assert f"into {sub}" in line
    assert open(root, "rb").read() == root_bytes
    layer = Sdf.Layer.OpenAsAnonymous(sub)
    assert tokens.HAIR_LOBES_API in layer.GetPrimAtPath("/W/HairTypes/Plain").GetInfo("apiSchemas").prependedItems
    got = _read(root, "/W/HairTypes/Plain")
    assert got.lobes["R"].intensity == 1.5


def test_a_read_only_defining_layer_sends_the_controls_to_the_root_layer(tmp_path):
    root, sub = _layered(tmp_path)
    before = _content(root)
    os.chmod(sub, 0o444)
    sub_bytes = open(sub, "rb").read()
    line = lobe_edits.write_controls(root, "/W/HairTypes/Plain", _edited())
    assert f"into {root}" in line
    assert open(sub, "rb").read() == sub_bytes and stat.S_IMODE(os.stat(sub).st_mode) == 0o444
    layer = Sdf.Layer.OpenAsAnonymous(root)
    assert layer.GetPrimAtPath("/W/HairTypes/Plain").specifier == Sdf.SpecifierOver
    got = _read(root, "/W/HairTypes/Plain")
    assert got.lobes["TRT"].shift == -2.5 and got.glint_intensity == 0.5
    assert _content(root) == before


def test_an_unwritable_stage_gives_one_line_naming_it_and_nothing_is_lost(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    os.chmod(stage, 0o444)
    data = open(stage, "rb").read()
    with pytest.raises(InputError) as e:
        lobe_edits.write_controls(stage, "/W/HairTypes/Ramp", _edited())
    assert "\n" not in str(e.value) and stage in str(e.value) and "/W/HairTypes/Ramp" in str(e.value)
    assert open(stage, "rb").read() == data
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".hairusd-")]
    with pytest.raises(InputError) as e:
        lobe_edits.write_controls(stage, "/W/Groom", _edited())
    assert "no HairType prim" in str(e.value)
    # in the window: the line is shown, the window stays
    with opened_preview(stage, off_screen=True, size=SIZE) as win:
        win.set_control("R.intensity", 2.0, render=False)
        line = win.write_lobes()
        assert stage in line and "nothing changed" in line


def test_the_command_line_edits_and_writes_the_controls(tmp_path):
    stage = groom_stage(tmp_path / "groom.usda")
    out = tmp_path / "shot.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--hairtype", "/W/HairTypes/Ramp",
                       "--lobe", "R.intensity=1.5", "--lobe", "TT.color=1,0.8,0.6", "--write-lobes", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"hairusd: wrote 2 lobe control(s) of /W/HairTypes/Ramp into {stage}" in proc.stderr
    assert read_png(out).std() > 3
    got = _read(stage, "/W/HairTypes/Ramp")
    assert got.lobes["R"].intensity == 1.5 and got.lobes["TT"].color == pytest.approx((1.0, 0.8, 0.6))
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--lobe", "R.gloss=2", cwd=tmp_path)
    assert proc.returncode == 2 and "R.gloss" in one_line(proc.stderr)
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--hairtype", "/W/Nope", "--lobe", "R.width=2",
                       cwd=tmp_path)
    assert proc.returncode == 2 and "/W/Nope" in one_line(proc.stderr)
    os.chmod(stage, 0o444)
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--lobe", "R.width=2", "--write-lobes", cwd=tmp_path)
    assert proc.returncode == 2 and stage in one_line(proc.stderr) and "nothing changed" in proc.stderr
