"""`hairusd preview`: offscreen screenshots checked pixel by pixel against the camera and the models.

Every stage here is built in the test: straight linear hairs far apart (so each pixel belongs to one
hair), a perspective or orthographic camera, baked self-shadow primvars authored directly (so the
expected values are known exactly). Hair pixels are located by projecting the known hair points
with the stage camera (``hairusd.render.view``, the renderer's own projection), and their colours
are compared with the sphere self-shadow model and the cyan -> red depth ramp, both written out
again here rather than taken from the code under test.

Offscreen rendering needs an OpenGL that works without a display (EGL or OSMesa; .ci/run installs
Mesa's software EGL); the subprocess tests run without DISPLAY, as on CI.
"""
from __future__ import annotations

import colorsys
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import hairusd  # noqa: F401  registers the schema before any stage is created
from hairusd import preview
from hairusd.errors import Diagnostics, InputError

from helpers import REPO, hairusd_script, one_line
from hairusd.preview.colors import clip_segments, segment_starts, sphere_penetration
from hairusd.preview.data import gather_hair
from hairusd.preview.viewer import angles_from_light, light_from_angles
from hairusd.render.view import resolve_view
from hairusd.scene.pipeline import build_scene
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, Vt

SIZE = (320, 240)
CAMERAS = {
    "front": dict(pos=(0.0, 0.0, 20.0), look=(0.0, 0.0, 0.0), focal=50.0, hap=36.0, vap=24.0),
    "offset": dict(pos=(4.0, 3.0, 18.0), look=(0.5, 0.0, 0.0), focal=35.0, hap=36.0, vap=20.0, hoff=3.0,
                   voff=-2.0),
    "ortho": dict(pos=(0.0, 2.0, 20.0), look=(0.0, 0.0, 0.0), ortho=True, hap=140.0, vap=105.0),
}


# -- stages ---------------------------------------------------------------------------------------
def make_stage(path: Path, prims: list[dict], camera: dict | None = CAMERAS["front"], light_rotate=None,
               resolution=SIZE, up: str = "Y", skin_z: float | None = None) -> Path:
    """prims: dicts of hairs (list of (n, 3) arrays), optional normal/depth (per point, or one per hair),
    scale, color. A linear-curves prim each; a DistantLight rotated by light_rotate (XYZ degrees);
    with skin_z, a blue skin quad over x in [-6, 6], y in [-4, 4] at z = skin_z."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    root = UsdGeom.Xform.Define(stage, "/W")
    stage.SetDefaultPrim(root.GetPrim())
    if skin_z is not None:
        skin = UsdGeom.Mesh.Define(stage, "/W/Skin")
        skin.CreatePointsAttr([Gf.Vec3f(-6, -4, skin_z), Gf.Vec3f(6, -4, skin_z), Gf.Vec3f(6, 4, skin_z),
                               Gf.Vec3f(-6, 4, skin_z)])
        skin.CreateFaceVertexCountsAttr([4])
        skin.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        skin.CreateDisplayColorAttr([Gf.Vec3f(0.2, 0.4, 0.9)])
    for i, p in enumerate(prims):
        hairs = [np.asarray(h, np.float32) for h in p["hairs"]]
        curves = UsdGeom.BasisCurves.Define(stage, f"/W/Hair{i}")
        curve_type, basis, wrap = p.get("curve", ("linear", "bezier", "nonperiodic"))
        curves.CreateTypeAttr(curve_type)
        curves.CreateBasisAttr(basis)
        curves.CreateWrapAttr(wrap)
        curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(h) for h in hairs]))
        curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.concatenate(hairs)))
        curves.CreateWidthsAttr(Vt.FloatArray([0.02]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        api = UsdGeom.PrimvarsAPI(curves)
        api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*p.get("color", (0.8, 0.2, 0.1)))]))
        if "depth" in p:
            normals = np.concatenate([np.broadcast_to(np.asarray(n, np.float32), (len(h), 3))
                                      for n, h in zip(p["normal"], hairs)])
            depth = np.concatenate([np.broadcast_to(np.asarray(d, np.float32), (len(h),))
                                    for d, h in zip(p["depth"], hairs)])
            api.CreatePrimvar("selfShadow:normal", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.vertex).Set(
                Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(normals)))
            api.CreatePrimvar("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
                Vt.FloatArray.FromNumpy(np.ascontiguousarray(depth)))
            curves.GetPrim().CreateAttribute("hairusd:selfShadow:scale", Sdf.ValueTypeNames.Float).Set(
                float(p.get("scale", 1.0)))
    if camera is not None:
        cam = UsdGeom.Camera.Define(stage, "/W/Camera")
        m = Gf.Matrix4d()
        m.SetLookAt(Gf.Vec3d(*camera["pos"]), Gf.Vec3d(*camera["look"]),
                    Gf.Vec3d(0, 1, 0) if up == "Y" else Gf.Vec3d(0, 0, 1))
        cam.AddTransformOp().Set(m.GetInverse())
        if camera.get("ortho"):
            cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
        else:
            cam.CreateFocalLengthAttr(camera["focal"])
        cam.CreateHorizontalApertureAttr(camera["hap"])
        cam.CreateVerticalApertureAttr(camera["vap"])
        cam.CreateHorizontalApertureOffsetAttr(camera.get("hoff", 0.0))
        cam.CreateVerticalApertureOffsetAttr(camera.get("voff", 0.0))
        cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 1000.0))
        settings = UsdRender.Settings.Define(stage, "/Render/Settings")
        settings.CreateResolutionAttr(Gf.Vec2i(*resolution))
        settings.CreateCameraRel().SetTargets([cam.GetPath()])
    if light_rotate is not None:
        light = UsdLux.DistantLight.Define(stage, "/W/Key")
        light.AddRotateXYZOp().Set(Gf.Vec3f(*light_rotate))
    stage.GetRootLayer().Save()
    return path


def straight_hairs(n: int, points: int, spacing: float = 1.0, length: float = 8.0, z: float = 0.0):
    """n horizontal hairs centred on the origin, one above the other."""
    ys = (np.arange(n) - (n - 1) / 2) * spacing
    x = np.linspace(-length / 2, length / 2, points)
    return [np.stack([x, np.full(points, y), np.full(points, z)], axis=1) for y in ys]


def view_of(stage_path, size=SIZE):
    scene = build_scene(str(stage_path))
    return resolve_view(scene.cameras(), scene.render_settings(), Diagnostics(echo=False), resolution=size)


def read_png(path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.UINT8)[..., :3].astype(np.int32)


def background_of(img: np.ndarray) -> np.ndarray:
    return img[img.shape[0] // 2, 1]


def pixel_near(img: np.ndarray, x: float, y: float, expected, radius: int = 1) -> np.ndarray:
    """The pixel within radius of (x, y) (pixel coordinates, y down) closest to the expected colour."""
    ix, iy = int(math.floor(x)), int(math.floor(y))
    win = img[max(iy - radius, 0): iy + radius + 1, max(ix - radius, 0): ix + radius + 1].reshape(-1, 3)
    return win[np.argmin(np.abs(win - np.asarray(expected)).sum(axis=1))]


def all_background_near(img, x, y, bg, radius: int = 1) -> bool:
    ix, iy = int(math.floor(x)), int(math.floor(y))
    win = img[max(iy - radius, 0): iy + radius + 1, max(ix - radius, 0): ix + radius + 1].reshape(-1, 3)
    return bool((np.abs(win - bg).sum(axis=1) <= 3).all())


# -- the models, written out independently ----------------------------------------------------------
def srgb8(x: float) -> int:
    x = min(max(x, 0.0), 1.0)
    s = 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055
    return int(round(255 * s))


def expected_grey(n, d, scale, L) -> int:
    """docs/design.md §3: t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1 - (n.L)^2)), attenuation exp(-scale t)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    L = np.asarray(L, float) / np.linalg.norm(L)
    c = float(n @ L)
    r = 1.0 - d
    t = -r * c + math.sqrt(max(0.0, 1.0 - r * r * (1.0 - c * c)))
    return srgb8(math.exp(-scale * t))


def expected_depth_rgb(d: float) -> np.ndarray:
    """Cyan (hue 180 deg) at depth 0 to red (0 deg) at depth 1 around the hue circle."""
    return np.round(np.array(colorsys.hsv_to_rgb(0.5 * (1.0 - d), 1.0, 1.0)) * 255).astype(int)


# -- the command line, as on CI (no display) ------------------------------------------------------
def _script() -> list[str]:
    return hairusd_script()


def hairusd_cli(*args, cwd) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run(_script() + [str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)




# -- hair is where the hair is ----------------------------------------------------------------------
@pytest.mark.parametrize("camera", sorted(CAMERAS))
def test_screenshot_draws_hair_where_the_camera_projects_it(tmp_path, camera):
    rng = np.random.default_rng(7)
    hairs = []
    for _ in range(12):  # random straight-ish hairs of 6 points in a box in front of the camera
        a = rng.uniform([-5, -3.5, -2], [5, 3.5, 2])
        d = rng.normal(size=3)
        d[2] *= 0.3
        d *= rng.uniform(1.5, 3.0) / np.linalg.norm(d)
        bend = rng.normal(size=3) * 0.3
        t = np.linspace(0, 1, 6)[:, None]
        hairs.append(a + t * d + (t * t) * bend)
    stage = make_stage(tmp_path / "hair.usda", [dict(hairs=hairs)], camera=CAMERAS[camera])
    out = tmp_path / "shot.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    img = read_png(out)
    assert img.shape[:2] == (SIZE[1], SIZE[0])  # the stage's render settings resolution
    view = view_of(stage)
    bg = background_of(img)
    is_hair = np.abs(img - bg).sum(axis=2) > 30
    # 1. every projected hair point has a hair pixel within a pixel
    for h in hairs:
        for a, b in zip(h[:-1], h[1:]):
            for t in np.linspace(0.1, 0.9, 5):
                x, y, _ = view.project((a + (b - a) * t)[None])[0]
                ix, iy = int(math.floor(x)), int(math.floor(y))
                ys, xs = np.nonzero(is_hair[iy - 2: iy + 3, ix - 2: ix + 3])
                dist = np.hypot(xs + ix - 2 + 0.5 - x, ys + iy - 2 + 0.5 - y).min() if len(xs) else np.inf
                assert dist <= 1.0, (camera, x, y, dist)
    # 2. and no hair pixel is far from every projected segment (away from the text in the corners)
    segs = np.array([[view.project(a[None])[0, :2], view.project(b[None])[0, :2]]
                     for h in hairs for a, b in zip(h[:-1], h[1:])])  # (S, 2, 2) pixel x, y
    rows = slice(45, SIZE[1] - 25)
    ys, xs = np.nonzero(is_hair[rows])
    ys = ys + rows.start
    p = np.stack([xs + 0.5, ys + 0.5], axis=1)[:, None, :]  # (P, 1, 2)
    a, b = segs[None, :, 0], segs[None, :, 1]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    far = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1).min(axis=1)
    assert len(far) > 200
    assert far.max() <= 1.5, (camera, far.max())


@pytest.mark.parametrize("basis,wrap", [("bspline", "pinned"), ("catmullRom", "nonperiodic"), ("bezier", "periodic")])
def test_cubic_hair_is_drawn_on_the_curve_not_its_control_polygon(tmp_path, basis, wrap):
    from hairusd import _core

    n = 13 if basis == "bezier" and wrap != "periodic" else 12
    x = np.linspace(-5, 5, n)
    zig = [np.stack([x, 1.2 * (np.arange(n) % 2) - 0.6 + 2.2 * k, np.zeros(n)], axis=1) for k in (-1, 0, 1)]
    stage = make_stage(tmp_path / "cubic.usda", [dict(hairs=zig, curve=("cubic", basis, wrap))])
    stats, img = preview.screenshot(str(stage), None, size=SIZE, return_image=True)
    img = img.astype(np.int32)
    view = view_of(stage)
    is_hair = np.abs(img - background_of(img)).sum(axis=2) > 30
    codes = (1, ("bezier", "bspline", "catmullRom").index(basis), ("nonperiodic", "periodic", "pinned").index(wrap))
    counts = np.full(3, n, np.int32)
    segs = _core.segment_counts(counts, *codes)
    cid = np.repeat(np.arange(3, dtype=np.int32), 200)
    u = np.concatenate([np.linspace(0.05, s - 0.05, 200, dtype=np.float32) for s in segs])  # GL leaves line ends
    on_curve = _core.evaluate(np.concatenate(zig).astype(np.float32), 3, counts, *codes, cid, u)[0]
    for p in view.project(on_curve):  # every point of the curve has a hair pixel within 1.5 px (chords)
        ix, iy = int(math.floor(p[0])), int(math.floor(p[1]))
        ys, xs = np.nonzero(is_hair[iy - 2: iy + 3, ix - 2: ix + 3])
        assert len(xs) and np.hypot(xs + ix - 2 + 0.5 - p[0], ys + iy - 2 + 0.5 - p[1]).min() <= 1.5
    full_u = np.concatenate([np.linspace(0, s, 400, dtype=np.float32) for s in segs])
    curve_px = view.project(_core.evaluate(np.concatenate(zig).astype(np.float32), 3, counts, *codes,
                                           np.repeat(np.arange(3, dtype=np.int32), 400), full_u)[0])[:, :2]
    off = 0
    for p in view.project(np.concatenate(zig))[:, :2]:  # control points off the curve stay empty
        if np.linalg.norm(curve_px - p, axis=1).min() > 4.0:
            off += 1
            assert not is_hair[int(p[1]) - 1: int(p[1]) + 2, int(p[0]) - 1: int(p[0]) + 2].any()
    assert off >= 6


# -- the depth range ------------------------------------------------------------------------------
def test_depth_range_draws_only_points_in_range_in_the_ramp_colours(tmp_path):
    n_pts = 31  # depth k/30 at point k: the ramp's kinks (1/3, 2/3) fall on points
    hairs = straight_hairs(5, n_pts, spacing=1.2)
    depth = [np.linspace(0.0, 1.0, n_pts)] * 5
    stage = make_stage(tmp_path / "depth.usda", [dict(hairs=hairs, normal=[(0, 0, 1)] * 5, depth=depth)])
    view = view_of(stage)
    lo, hi = 0.3, 0.6
    out = tmp_path / "depth.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--depth-range", lo, hi, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    img = read_png(out)
    bg = background_of(img)
    px_per_depth = 8.0 * view.sx / 20.0  # hair length 8 at distance 20
    margin = 2.0 / px_per_depth
    drawn = hidden = 0
    for h in hairs:
        for d in np.linspace(0.005, 0.995, 100):
            x, y, _ = view.project((h[0] + (h[-1] - h[0]) * d)[None])[0]
            if lo + margin < d < hi - margin:
                want = expected_depth_rgb(d)
                got = pixel_near(img, x, y, want)
                assert np.abs(got - want).max() <= 3, (d, got, want)
                drawn += 1
            elif d < lo - margin or d > hi + margin:
                assert all_background_near(img, x, y, bg), (d, img[int(y), int(x)])
                hidden += 1
    assert drawn > 100 and hidden > 250
    # the whole range: cyan at depth 0, red at depth 1
    win = preview.open_preview(str(stage), off_screen=True, size=SIZE, depth_range=(0.0, 1.0))
    try:
        img = win.render_image().astype(np.int32)
    finally:
        win.close()
    for h in hairs:
        for d, want in ((0.01, (0, 255, 255)), (0.99, (255, 0, 0))):
            x, y, _ = view.project((h[0] + (h[-1] - h[0]) * d)[None])[0]
            assert np.abs(pixel_near(img, x, y, want) - want).max() <= 12


def test_clip_segments_cuts_at_the_range_ends():
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 0, 0], [6, 0, 0]], np.float32)
    offsets = np.array([0, 3, 5])
    depth = np.array([0.0, 0.5, 1.0, 0.4, np.nan], np.float32)  # second hair: one unbaked point
    seg = segment_starts(offsets, len(pts))
    assert seg.tolist() == [0, 1, 3]
    extra, extra_d, conn = clip_segments(pts, depth, seg, 0.25, 0.75)
    assert len(conn) == 2  # the NaN segment is never drawn
    ends = np.concatenate([pts, extra])[conn]
    assert np.allclose(ends[:, 0, 0], [0.5, 1.0]) and np.allclose(ends[:, 1, 0], [1.0, 1.5])
    depths = np.concatenate([depth, extra_d])[conn]
    assert np.allclose(depths, [[0.25, 0.5], [0.5, 0.75]])
    extra, extra_d, conn = clip_segments(pts, depth, seg, 0.0, 1.0)  # everything baked, nothing cut
    assert len(extra) == 0 and conn.tolist() == [[0, 1], [1, 2]]


# -- the light direction --------------------------------------------------------------------------
LIGHT_NORMALS = [(1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1), (0, 1, 0), (1, 1, 0), (-1, 0.5, 1)]
LIGHT_DEPTHS = [0.1, 0.3, 0.05, 0.5, 0.2, 0.0, 0.15]
SCALE = 1.5


def _light_stage(path, light_rotate=None):
    hairs = straight_hairs(len(LIGHT_NORMALS), 9, spacing=0.9)
    normals = [np.asarray(n, float) / np.linalg.norm(n) for n in LIGHT_NORMALS]
    return hairs, make_stage(path, [dict(hairs=hairs, normal=normals, depth=LIGHT_DEPTHS, scale=SCALE)],
                             light_rotate=light_rotate)


def _check_greys(img, hairs, view, L) -> list[int]:
    greys = []
    for h, n, d in zip(hairs, LIGHT_NORMALS, LIGHT_DEPTHS):
        want = expected_grey(n, d, SCALE, L)
        for t in (0.2, 0.5, 0.8):
            x, y, _ = view.project((h[0] + (h[-1] - h[0]) * t)[None])[0]
            got = pixel_near(img, x, y, (want,) * 3)
            assert np.abs(got - want).max() <= 2, (n, d, L, got, want)
        greys.append(want)
    return greys


def test_light_direction_changes_attenuation_as_the_sphere_model_says(tmp_path):
    hairs, stage = _light_stage(tmp_path / "light.usda")
    view = view_of(stage)
    seen = []
    for L in [(0, 0, 1), (1, 0, 0), (-1, 1, 1), (0, -1, 0.2)]:
        stats, img = preview.screenshot(str(stage), None, size=SIZE, light=L, return_image=True, mode="shadow")
        assert stats["mode"] == "shadow"
        seen.append(_check_greys(img.astype(np.int32), hairs, view, L))
    seen = np.array(seen)
    assert (seen.max(axis=0) - seen.min(axis=0)).max() > 100  # the light really changes the colours
    # facing the light: n = L gives t = d; facing away, t = 2 - d
    assert seen[0][2] == expected_grey((0, 0, 1), 0.05, SCALE, (0, 0, 1)) == srgb8(math.exp(-SCALE * 0.05))
    assert seen[0][3] == srgb8(math.exp(-SCALE * (2 - 0.5)))


def test_stage_key_light_sets_the_direction(tmp_path):
    # a DistantLight shines down its -Z: rotated 90 degrees about Y, the light lies towards +X
    hairs, stage = _light_stage(tmp_path / "keyed.usda", light_rotate=(0, 90, 0))
    out = tmp_path / "keyed.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--mode", "shadow", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _check_greys(read_png(out), hairs, view_of(stage), (1, 0, 0))


def test_light_option_sets_the_direction_by_its_angles_about_the_up_axis(tmp_path):
    # --light 90 0 on a Y-up stage: azimuth 90 from the front (+Z) is +X, on the horizon
    hairs, stage = _light_stage(tmp_path / "angles.usda", light_rotate=(0, 0, 0))
    out = tmp_path / "angles.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--light", 90, 0, "--mode", "shadow", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _check_greys(read_png(out), hairs, view_of(stage), (1, 0, 0))
    stats = preview.screenshot(str(stage), None, size=SIZE, light_angles=(90.0, 0.0))
    assert stats["light_source"] == "--light" and np.allclose(stats["light"], (1, 0, 0), atol=1e-6)


def test_a_light_from_near_the_camera_says_that_little_shadow_shows(tmp_path):
    # the front camera looks down -Z: a light along +Z comes from the camera, one along +X from the side
    _, stage = _light_stage(tmp_path / "front.usda")
    front = preview.screenshot(str(stage), None, size=SIZE, light=(0.1, 0.2, 1.0), mode="shadow")
    side = preview.screenshot(str(stage), None, size=SIZE, light=(1.0, 0.0, 0.2), mode="shadow")
    assert any("little self-shadow shows" in m for m in front["messages"])
    assert not any("little self-shadow shows" in m for m in side["messages"])


def test_turning_the_light_recolours_in_place(tmp_path):
    hairs, stage = _light_stage(tmp_path / "turn.usda", light_rotate=(0, 0, 0))  # towards +Z: azimuth 0
    view = view_of(stage)
    win = preview.open_preview(str(stage), off_screen=True, size=SIZE, mode="shadow")
    try:
        assert np.allclose(angles_from_light(win.light, "Y"), (0.0, 0.0), atol=1e-6)
        win._turn(90.0, 0.0)  # the arrow keys' and sliders' path: azimuth +90 -> towards +X
        assert np.allclose(win.light, (1, 0, 0), atol=1e-9)
        _check_greys(win.render_image().astype(np.int32), hairs, view, (1, 0, 0))
        win._turn(0.0, 30.0)
        L = light_from_angles(90.0, 30.0, "Y")
        assert np.allclose(L, (math.cos(math.radians(30)), 0.5, 0), atol=1e-9)
        _check_greys(win.render_image().astype(np.int32), hairs, view, L)
        assert "azimuth 90 deg, elevation 30 deg" in win.mode_line()
    finally:
        win.close()


@pytest.mark.parametrize("up", ["Y", "Z"])
def test_light_angles_round_trip(up):
    for az in (-170.0, -45.0, 0.0, 30.0, 135.0):
        for el in (-60.0, 0.0, 45.0):
            L = light_from_angles(az, el, up)
            assert np.isclose(np.linalg.norm(L), 1.0)
            assert np.allclose(angles_from_light(L, up), (az, el), atol=1e-9)


def test_sphere_model_limits():
    d = np.array([0.0, 0.25, 0.5, 1.0])
    assert np.allclose(sphere_penetration(np.ones(4), d), d)  # towards the escape normal: t = d
    assert np.allclose(sphere_penetration(-np.ones(4), d), 2 - d)  # against it: t = 2 - d
    assert np.allclose(sphere_penetration(np.zeros(4), d), np.sqrt(1 - (1 - d) ** 2))


# -- decimation, text, unbaked and bad input ------------------------------------------------------
def test_the_two_segment_counts_are_named_for_what_they_count(tmp_path):
    """The stage's control segments and the drawn line segments (cubic curves sampled several times per
    control segment) differ; the text names each, so that they cannot be read as one count."""
    stage = REPO / "sample_stages" / "longhair.usda"
    win = preview.open_preview(str(stage), off_screen=True, size=SIZE)
    try:
        h = win.hair
        first, second = win.info_lines()[:2]
        assert f"{h.segments_total:,} control segments" in first
        assert h.samples_per_segment > 1 and h.segments_shown != h.segments_total
        assert (f"{h.segments_shown:,} line segments, {h.samples_per_segment} per control segment"
                in second)
    finally:
        win.close()


def test_decimation_beyond_the_budget_shows_every_kth_hair_and_says_so(tmp_path):
    hairs = straight_hairs(100, 5, spacing=0.07)
    stage = make_stage(tmp_path / "many.usda", [dict(hairs=hairs, normal=[(0, 0, 1)] * 100, depth=[0.1] * 100)])
    win = preview.open_preview(str(stage), off_screen=True, size=SIZE, budget=100)  # 400 segments -> every 4th
    try:
        h = win.hair
        assert (h.step, h.hairs_total, h.hairs_shown, h.segments_shown) == (4, 100, 25, 100)
        assert np.allclose(h.points, np.concatenate(hairs[::4]))
        assert win.hair_poly.n_lines == 25 and win.hair_poly.n_points == 125  # one polyline dataset
        assert any("every 4th hair drawn (25 of 100 hairs as 100 line segments; budget 100 line segments" in ln
                   for ln in win.info_lines())
        text = win.plotter.actors["info"]
        assert "every 4th hair" in text.GetText(2)  # the upper-left corner text in the window
        assert "100 hairs" in text.GetText(2)
        # both overlays sit on a box, so that hair drawn behind them cannot hide them
        for name in ("info", "mode"):
            assert win.plotter.actors[name].GetTextProperty().GetBackgroundOpacity() > 0.5
    finally:
        win.close()
    full = gather_hair(build_scene(str(stage)).hair_prims())
    assert (full.step, full.hairs_shown) == (1, 100)


def test_decimation_keeps_the_global_order_across_prims(tmp_path):
    a, b = straight_hairs(7, 3), straight_hairs(6, 4, z=1.0)
    stage = make_stage(tmp_path / "two.usda", [dict(hairs=a), dict(hairs=b)])
    buf = gather_hair(build_scene(str(stage)).hair_prims(), budget=9)  # 14 + 18 = 32 segments -> every 4th
    assert buf.step == 4
    kept = [a[0], a[4], b[1], b[5]]  # global curve indices 0, 4, 8, 12
    assert np.allclose(buf.points, np.concatenate(kept))
    assert buf.offsets.tolist() == [0, 3, 6, 10, 14]


def test_unbaked_stage_asked_for_the_shadow_view_opens_with_a_message_and_the_plain_view(tmp_path):
    hairs = straight_hairs(4, 6)
    stage = make_stage(tmp_path / "plain.usda", [dict(hairs=hairs, color=(0.8, 0.2, 0.1))])
    out = tmp_path / "plain.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--mode", "shadow", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "no self-shadow bake" in proc.stderr and "hairusd bake" in proc.stderr
    img = read_png(out)
    view = view_of(stage)
    want = [srgb8(0.8), srgb8(0.2), srgb8(0.1)]
    for h in hairs:
        x, y, _ = view.project(h[len(h) // 2][None])[0]
        assert np.abs(pixel_near(img, x, y, want) - want).max() <= 1


def test_partly_baked_stage_draws_unbaked_prims_plain(tmp_path):
    baked = straight_hairs(2, 5, z=0.0)
    plain = [h + np.array([0, 3.0, 0]) for h in straight_hairs(2, 5)]
    stage = make_stage(tmp_path / "part.usda", [dict(hairs=baked, normal=[(0, 0, 1)] * 2, depth=[0.2] * 2,
                                                     scale=2.0),
                                                dict(hairs=plain, color=(0.1, 0.6, 0.2))])
    stats, img = preview.screenshot(str(stage), None, size=SIZE, light=(0, 0, 1), return_image=True, mode="shadow")
    img = img.astype(np.int32)
    assert stats["mode"] == "shadow" and stats["unbaked_prims"] == ["/W/Hair1"]
    view = view_of(stage)
    grey = srgb8(math.exp(-2.0 * 0.2))
    for hairs, want in ((baked, [grey] * 3), (plain, [srgb8(0.1), srgb8(0.6), srgb8(0.2)])):
        for h in hairs:
            x, y, _ = view.project(h[2][None])[0]
            assert np.abs(pixel_near(img, x, y, want) - want).max() <= 2


def test_skin_meshes_are_drawn_behind_the_hair(tmp_path):
    hairs = straight_hairs(3, 5, spacing=2.0)
    stage = make_stage(tmp_path / "skin.usda", [dict(hairs=hairs, normal=[(0, 0, 1)] * 3, depth=[0.3] * 3)],
                       skin_z=-1.0)
    stats, img = preview.screenshot(str(stage), None, size=SIZE, light=(0, 0, 1), return_image=True,
                                    mode="shadow")
    img = img.astype(np.int32)
    view = view_of(stage)
    x, y, _ = view.project(np.array([[0.0, 1.0, -1.0]]))[0]  # on the skin, between two hairs
    skin = img[int(y), int(x)]
    assert skin[2] > skin[0] + 40 and skin[2] > skin[1]  # blue, lit
    x, y, _ = view.project(np.array([[5.5, 3.5, -1.0]]))[0]
    assert np.abs(img[int(y), int(x)] - skin).max() <= 40  # the skin quad fills its projection
    grey = srgb8(math.exp(-0.3))
    for h in hairs:  # hair in front of the skin keeps its exact colour
        x, y, _ = view.project(h[1][None])[0]
        assert np.abs(pixel_near(img, x, y, [grey] * 3) - grey).max() <= 2


def test_stage_without_a_camera_frames_the_hair(tmp_path):
    stage = make_stage(tmp_path / "nocam.usda", [dict(hairs=straight_hairs(3, 4), normal=[(0, 0, 1)] * 3,
                                                      depth=[0.0] * 3)], camera=None, up="Z")
    stats, img = preview.screenshot(str(stage), None, size=(200, 150), return_image=True)
    assert stats["camera"] is None and stats["size"] == [200, 150]
    bg = img[75, 1].astype(int)
    assert (np.abs(img[30:130].astype(int) - bg).sum(axis=2) > 30).sum() > 100  # hair in view


def test_missing_and_unreadable_stages_exit_2_with_one_line(tmp_path):
    proc = hairusd_cli("preview", tmp_path / "nope.usda", "--screenshot", tmp_path / "x.png", cwd=tmp_path)
    assert proc.returncode == 2
    assert "nope.usda" in one_line(proc.stderr)
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n(((( this is not a stage\n")
    proc = hairusd_cli("preview", bad, cwd=tmp_path)
    assert proc.returncode == 2
    assert "bad.usda" in one_line(proc.stderr)
    assert not (tmp_path / "x.png").exists()


def test_bad_arguments_and_no_display_exit_2_with_one_line(tmp_path):
    stage = make_stage(tmp_path / "s.usda", [dict(hairs=straight_hairs(2, 3))])
    proc = hairusd_cli("preview", stage, "--screenshot", tmp_path / "x.png", "--depth-range", 0.6, 0.2,
                       cwd=tmp_path)
    assert proc.returncode == 2 and "--depth-range" in one_line(proc.stderr)
    proc = hairusd_cli("preview", stage, "--screenshot", tmp_path / "x.png", "--depth-range", 0.2, 0.6,
                       "--mode", "shadow", cwd=tmp_path)  # two views asked for: said, not one silently chosen
    assert proc.returncode == 2 and "--mode shadow" in one_line(proc.stderr)
    proc = hairusd_cli("preview", stage, "--screenshot", tmp_path / "x.png", "--size", 0, 10, cwd=tmp_path)
    assert proc.returncode == 2 and "--size" in one_line(proc.stderr)
    proc = hairusd_cli("preview", stage, "--screenshot", tmp_path / "no" / "x.png", cwd=tmp_path)
    assert proc.returncode == 2 and "does not exist" in one_line(proc.stderr)
    proc = hairusd_cli("preview", stage, cwd=tmp_path)  # interactive, but no display (as on CI)
    assert proc.returncode == 2 and "--screenshot" in one_line(proc.stderr)
    with pytest.raises(InputError):
        preview.screenshot(str(stage), None, depth_range=(float("nan"), 1.0))


def test_size_overrides_the_stage_resolution(tmp_path):
    stage = make_stage(tmp_path / "s.usda", [dict(hairs=straight_hairs(3, 4))])
    out = tmp_path / "big.png"
    proc = hairusd_cli("preview", stage, "--screenshot", out, "--size", 400, 200, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert read_png(out).shape[:2] == (200, 400)
    assert "400x200" in proc.stderr


@pytest.mark.parametrize("name", ["furball", "hardcases"])
def test_sample_stages_preview_after_a_bake(tmp_path, name):
    from hairusd.sample import default_stage_path

    src = default_stage_path().parent
    work = tmp_path / "stages"
    shutil.copytree(src, work)
    if name != "hardcases":
        proc = hairusd_cli("bake", work / f"{name}.usda", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    for extra in ([], ["--mode", "shadow"], ["--depth-range", "0.0", "0.5"]):
        out = tmp_path / f"{name}{len(extra)}.png"
        proc = hairusd_cli("preview", work / f"{name}.usda", "--screenshot", out, *extra, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        img = read_png(out)
        assert img.std() > 5  # something drawn
