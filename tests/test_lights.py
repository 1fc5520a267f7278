"""UsdLux lights as the core's light samples (hairusd/render/lights.py, src/shading/light_at.hpp): the
closed forms each kind must meet (power laws, normalize, exposure, colour temperature, one-sided
emitters), the textured dome's samples against its irradiance, the light's transform, shadow:enable,
that the core's light_at is the numpy mirror the meshes use, and the reader's bad light attributes."""
from __future__ import annotations

import math

import numpy as np
import pytest

import hairusd  # noqa: F401  (registers the schema before any stage is opened)
from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.prims import LightPrim
from hairusd.render import lights as L
from hairusd.scene.pipeline import build_scene
from pxr import Gf, Sdf, Usd, UsdLux

from helpers import core_view, hair_batch, tess_options


def light(kind, *, at=(0.0, 0.0, 0.0), m=None, **kw) -> LightPrim:
    to_world = np.eye(4) if m is None else np.array(m, np.float64)
    to_world[3, :3] = at
    return LightPrim(path=f"/{kind}", kind=kind, to_world=to_world, color=kw.pop("color", (1.0, 1.0, 1.0)),
                     intensity=kw.pop("intensity", 1.0), exposure=kw.pop("exposure", 0.0), **kw)


def irradiance(prim: LightPrim, points, normal=None) -> np.ndarray:
    """(N,) the red irradiance of the light's samples at ``points`` on a surface facing ``normal`` (None:
    facing each sample, i.e. the falloff alone)."""
    points = np.atleast_2d(np.asarray(points, np.float64))
    total = np.zeros(len(points))
    for s in L.light_samples(prim, 0, np.eye(4)):
        d, fall = L.direction_and_falloff(s, points)
        cos = 1.0 if normal is None else np.maximum(0.0, d @ np.asarray(normal, np.float64))
        total += s["radiance"][0] * fall * cos
    return total


def scaled(s: float) -> np.ndarray:
    return np.diag([s, s, s, 1.0])


# -- closed forms ----------------------------------------------------------------------------------

@pytest.mark.parametrize("d_over_r, tol", [(40.0, 1e-3), (3.0, 0.02)])
def test_sphere_irradiance_is_its_power_law(d_over_r, tol):
    r = 0.5
    for direction in ([1.0, 0.0, 0.0], [0.3, -0.8, 0.52]):
        p = d_over_r * r * np.asarray(direction) / np.linalg.norm(direction)
        e = irradiance(light("sphere", radius=r, intensity=3.0), p)[0]
        assert e == pytest.approx(3.0 * math.pi * r * r / (d_over_r * r) ** 2, rel=tol)
    # normalized: the radiance over the surface 4 pi r^2, whatever the radius
    for radius in (0.1, 0.5, 2.0):
        e = irradiance(light("sphere", radius=radius, intensity=3.0, normalize=True), [0.0, 0.0, 100.0])[0]
        assert e == pytest.approx(3.0 / (4.0 * 100.0 ** 2), rel=1e-3)


@pytest.mark.parametrize("kind, size", [("sphere", dict(radius=0.5)), ("rect", dict(width=1.0, height=0.5)),
                                        ("disk", dict(radius=0.5)), ("cylinder", dict(radius=0.1, length=1.0))])
def test_an_area_light_small_from_what_it_lights_is_one_sample_of_the_same_power(kind, size):
    """Far from the lit box (its samples' spread under POINT_LIKE_ANGLE there): one sample at its centre,
    the same irradiance (within the point limit's error); near it: AREA_SAMPLES."""
    m = np.eye(4)
    if kind in ("rect", "disk"):
        m[2, 2] = -1.0  # emit along +Z, towards the box
        m[1, 1] = -1.0
    prim = light(kind, at=(0.0, 0.0, -100.0), m=m, intensity=2.0, **size)
    box = (np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0]))
    far = L.light_samples(prim, 0, np.eye(4), box)
    full = L.light_samples(prim, 0, np.eye(4))
    assert len(far) == 1 and len(full) == L.AREA_SAMPLES
    p = np.array([[0.0, 0.0, 0.0], [0.5, -0.3, 0.8]])
    e_far = sum(s["radiance"][0] * L.direction_and_falloff(s, p)[1] for s in far)
    e_full = sum(s["radiance"][0] * L.direction_and_falloff(s, p)[1] for s in full)
    np.testing.assert_allclose(e_far, e_full, rtol=1e-3)
    near = light(kind, at=(0.0, 0.0, -3.0), m=m, intensity=2.0, **size)
    assert len(L.light_samples(near, 0, np.eye(4), box)) == L.AREA_SAMPLES


def test_treat_as_point_is_one_sample_of_the_spheres_power():
    s = L.light_samples(light("sphere", radius=0.5, treat_as_point=True), 0, np.eye(4))
    assert len(s) == 1 and s[0]["position"] == [0.0, 0.0, 0.0]
    far = [0.0, 30.0, 0.0]
    assert irradiance(light("sphere", radius=0.5, treat_as_point=True), far)[0] == pytest.approx(
        irradiance(light("sphere", radius=0.5), far)[0], rel=1e-3)
    assert len(L.light_samples(light("sphere"), 0, np.eye(4))) == L.AREA_SAMPLES


@pytest.mark.parametrize("kind, size", [("sphere", dict(radius=0.4)), ("rect", dict(width=2.0, height=0.5)),
                                        ("disk", dict(radius=0.7)), ("cylinder", dict(radius=0.2, length=3.0))])
def test_normalize_keeps_the_power_under_scaling_and_unnormalized_grows_with_the_area(kind, size):
    far = np.array([[0.0, 40.0, -60.0], [5.0, 1.0, -70.0]])  # in front of a rect/disk (they emit along -Z)
    base = irradiance(light(kind, normalize=True, **size), far)
    for s in (0.5, 3.0):
        np.testing.assert_allclose(irradiance(light(kind, normalize=True, m=scaled(s), **size), far), base, rtol=2e-3)
        np.testing.assert_allclose(irradiance(light(kind, m=scaled(s), **size), far),
                                   s * s * irradiance(light(kind, **size), far), rtol=2e-3)


def test_rect_and_disk_are_one_sided_and_match_their_near_field():
    # at one light size away (the rect's width, the disk's diameter) the samples are within 2% of the
    # exact irradiance (3% and 22% at a half and a quarter of it: the highlights there are blobs)
    w, h, d = 2.0, 1.0, 2.0
    front, back = [0.0, 0.0, -d], [0.0, 0.0, d]
    rect = light("rect", width=w, height=h, intensity=2.0)
    assert irradiance(rect, back, normal=[0, 0, -1])[0] == 0.0 and irradiance(rect, back)[0] == 0.0

    def corner(a, b):  # on the normal through a corner of an a x b patch, at distance d, radiance 1
        ra, rb = math.hypot(a, d), math.hypot(b, d)
        return 0.5 * (a / ra * math.atan(b / ra) + b / rb * math.atan(a / rb))

    exact = 2.0 * 4.0 * corner(w / 2, h / 2)
    assert irradiance(rect, front, normal=[0, 0, 1])[0] == pytest.approx(exact, rel=0.02)
    disk = light("disk", radius=1.0, intensity=2.0)
    assert irradiance(disk, back)[0] == 0.0
    assert irradiance(disk, front, normal=[0, 0, 1])[0] == pytest.approx(2.0 * math.pi / (1.0 + d * d), rel=0.02)
    far = [0.0, 0.0, -50.0]
    assert irradiance(rect, far)[0] == pytest.approx(2.0 * w * h / 50.0 ** 2, rel=1e-3)


def test_cylinder_emits_around_its_x_axis():
    tube = light("cylinder", radius=0.25, length=2.0, intensity=1.5)
    assert irradiance(tube, [0.0, 60.0, 0.0])[0] == pytest.approx(1.5 * 2 * 0.25 * 2.0 / 60.0 ** 2, rel=1e-3)
    assert irradiance(tube, [60.0, 0.0, 0.0])[0] == pytest.approx(0.0, abs=1e-9)  # end on: the caps do not emit
    side = irradiance(tube, [0.0, 0.0, 60.0])[0]
    oblique = irradiance(tube, [60.0 * math.cos(1.0), 0.0, 60.0 * math.sin(1.0)])[0]
    assert oblique == pytest.approx(side * math.sin(1.0), rel=1e-3)


def test_exposure_doubles_and_colour_scales():
    p = [[0.0, 0.0, -5.0]]
    for kind in ("sphere", "rect", "disk", "cylinder", "distant", "dome"):
        one = sum(np.array(s["radiance"]) * s["area"] for s in L.light_samples(light(kind), 0, np.eye(4)))
        two = sum(np.array(s["radiance"]) * s["area"]
                  for s in L.light_samples(light(kind, exposure=1.0, color=(1.0, 0.5, 0.25)), 0, np.eye(4)))
        np.testing.assert_allclose(two, 2.0 * one * [1.0, 0.5, 0.25], rtol=1e-12)
    assert irradiance(light("rect", exposure=-2.0), p)[0] == pytest.approx(irradiance(light("rect"), p)[0] / 4)


def test_shaping_cone_cuts_and_softens_and_focus_narrows():
    # a sphere at the origin shaped along its -Z: points 10 units away at angles off the axis
    def at(deg):
        a = math.radians(deg)
        return [10.0 * math.sin(a), 0.0, -10.0 * math.cos(a)]

    free = irradiance(light("sphere"), at(0.0))[0]
    hard = light("sphere", cone_angle=30.0)
    assert irradiance(hard, at(25.0))[0] == pytest.approx(free, rel=0.02)  # inside: unaltered (samples spread)
    assert irradiance(hard, at(40.0))[0] == 0.0 and irradiance(hard, at(150.0))[0] == 0.0
    soft = light("sphere", cone_angle=40.0, cone_softness=0.5)  # 1 inside 20 degrees, 0 beyond 40
    e = [irradiance(soft, at(a))[0] for a in (10.0, 25.0, 30.0, 35.0, 45.0)]
    assert e[0] == pytest.approx(free, rel=0.02) and e[-1] == 0.0 and e[0] > e[1] > e[2] > e[3] > 0.0
    assert irradiance(light("sphere", cone_angle=90.0), at(100.0))[0] == 0.0  # an authored cone cuts a sphere
    assert irradiance(light("sphere"), at(100.0))[0] == pytest.approx(free, rel=0.02)  # unshaped: everywhere
    # focus: a rect's emission times |cos|^focus off its axis, far away (the samples' spread drops out)
    far = [60.0 * math.sin(0.6), 0.0, -60.0 * math.cos(0.6)]
    assert irradiance(light("rect", focus=4.0), far)[0] == pytest.approx(
        irradiance(light("rect"), far)[0] * math.cos(0.6) ** 4, rel=2e-3)


def test_distant_is_one_direction_towards_its_plus_z():
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # local +Z becomes world -Y
    s = L.light_samples(light("distant", m=m, intensity=2.0, angle=5.0), 3, np.eye(4))
    assert len(s) == 1 and s[0]["kind"] == L.DISTANT and s[0]["group"] == 3
    np.testing.assert_allclose(s[0]["direction"], [0.0, -1.0, 0.0], atol=1e-12)
    assert s[0]["radiance"] == [2.0, 2.0, 2.0]


# -- the dome ----------------------------------------------------------------------------------------

def sky_map(h=32, w=64):
    """A latlong sky: a gradient, a dark ground and a bright sun disc (direction SUN)."""
    dirs, _ = L.latlong_directions(h, w)
    up = np.clip(dirs[..., 1], 0, 1)[..., None]
    img = np.where(dirs[..., 1:2] > 0, np.array([0.4, 0.6, 1.0]) * (0.3 + up), np.array([0.1, 0.08, 0.05]))
    return img + np.array([40.0, 35.0, 30.0]) * (dirs @ SUN > math.cos(math.radians(8.0)))[..., None]


SUN = np.array([0.6, 0.55, -0.58]) / np.linalg.norm([0.6, 0.55, -0.58])


@pytest.fixture
def sky_file(tmp_path):
    import OpenImageIO as oiio

    img = sky_map().astype(np.float32)
    buf = oiio.ImageBuf(oiio.ImageSpec(img.shape[1], img.shape[0], 3, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), img)
    path = tmp_path / "sky.exr"
    assert buf.write(str(path))
    return str(path)


def brute_irradiance(img, normals):
    """(N, 3) the map's irradiance / pi on surfaces facing ``normals``."""
    dirs, texel = L.latlong_directions(*img.shape[:2])
    cos = np.maximum(0.0, dirs.reshape(-1, 3) @ np.asarray(normals).T)  # (texels, N)
    return (cos.T @ (img * texel[:, None, None]).reshape(-1, 3)) / math.pi


def sample_irradiance(samples, normals):
    out = np.zeros((len(normals), 3))
    for s in samples:
        rad = np.asarray(s["radiance"])
        if s["kind"] == L.DOME:
            out += rad  # the ambient term: irradiance / pi of a constant dome of that radiance
        else:
            out += np.maximum(0.0, np.asarray(normals) @ np.asarray(s["direction"]))[:, None] * rad
    return out


def test_a_textured_domes_samples_integrate_to_its_irradiance(sky_file):
    img = sky_map().astype(np.float32).astype(np.float64)  # as the file holds it
    samples = L.light_samples(light("dome", texture=sky_file, intensity=0.5), 2, np.eye(4))
    assert [s["kind"] for s in samples] == [L.DOME] + [L.DISTANT] * L.DOME_SAMPLES
    assert {s["group"] for s in samples} == {2}
    # the whole map's integral exactly: 4 pi x ambient + pi x the distant samples' values
    _, texel = L.latlong_directions(*img.shape[:2])
    total = 0.5 * (img * texel[:, None, None]).reshape(-1, 3).sum(axis=0)
    got = 4 * math.pi * np.asarray(samples[0]["radiance"]) + math.pi * sum(np.asarray(s["radiance"]) for s in samples[1:])
    np.testing.assert_allclose(got, total, rtol=1e-9)
    # and the irradiance towards every normal: with DOME_SAMPLES (16) directions 2.1% of the mean
    # irradiance on average, 12.7% at worst (normals grazing the sun); converging with more (64: 3.2%)
    rng = np.random.default_rng(15)
    normals = np.concatenate([np.eye(3), -np.eye(3), rng.normal(size=(200, 3))])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    want = 0.5 * brute_irradiance(img, normals)
    err = np.abs(sample_irradiance(samples, normals) - want)
    assert err.mean() < 0.025 * want.mean() and err.max() < 0.15 * want.mean()
    dirs, values, ambient = L.dome_decomposition(0.5 * img, 64)
    fine = [dict(kind=L.DOME, radiance=ambient)] + [dict(kind=L.DISTANT, direction=d, radiance=v / math.pi)
                                                    for d, v in zip(dirs, values)]
    assert np.abs(sample_irradiance(fine, normals) - want).max() < 0.04 * want.mean()
    # the brightest sample lies in the sun disc (8 degrees: the cut shares the disc among a few regions)
    brightest = max(samples[1:], key=lambda s: s["radiance"][0])
    assert np.dot(brightest["direction"], SUN) > math.cos(math.radians(8.0))


def test_the_lights_transform_rotates_a_textured_dome(sky_file):
    a = math.radians(70.0)
    m = np.eye(4)
    m[:3, :3] = [[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]]  # rotateY 70
    plain = L.light_samples(light("dome", texture=sky_file), 0, np.eye(4))
    turned = L.light_samples(light("dome", texture=sky_file, m=m), 0, np.eye(4))
    assert turned[0] == plain[0]  # the ambient term
    for p, t in zip(plain[1:], turned[1:]):
        np.testing.assert_allclose(t["direction"], np.asarray(p["direction"]) @ m[:3, :3], atol=1e-12)
        assert t["radiance"] == p["radiance"]
    brightest = max(turned[1:], key=lambda s: s["radiance"][0])
    assert np.dot(brightest["direction"], SUN @ m[:3, :3]) > math.cos(math.radians(8.0))
    assert np.dot(brightest["direction"], SUN) < math.cos(math.radians(30.0))


def test_latlong_layout_is_storms():
    # Storm's ProjectToLatLong: u = (atan2(z, x) + pi/2) / 2 pi, v = acos(y) / pi, row 0 at v = 0
    h, w = 8, 16
    dirs, texel = L.latlong_directions(h, w)
    u = (np.arctan2(dirs[..., 2], dirs[..., 0]) + 0.5 * math.pi) / (2 * math.pi) % 1.0
    v = np.arccos(dirs[..., 1]) / math.pi
    np.testing.assert_allclose(u, ((np.arange(w) + 0.5) / w)[None, :].repeat(h, 0), atol=1e-12)
    np.testing.assert_allclose(v, ((np.arange(h) + 0.5) / h)[:, None].repeat(w, 1), atol=1e-12)
    assert texel.sum() * w == pytest.approx(4 * math.pi)


def test_a_dome_without_texture_is_one_ambient_sample():
    s = L.light_samples(light("dome", intensity=0.3, color=(1.0, 0.5, 0.5)), 1, np.eye(4))
    assert len(s) == 1 and s[0]["kind"] == L.DOME and s[0]["radiance"] == pytest.approx([0.3, 0.15, 0.15])


# -- groups, the core ---------------------------------------------------------------------------------

def test_groups_put_the_key_first_and_the_domes_last():
    lights = [light("dome"), light("rect"), light("distant"), light("other")]
    samples = L.camera_space_lights(lights, np.eye(4))
    assert [(s["kind"], s["group"]) for s in samples] == [(L.RECT, 0)] * L.AREA_SAMPLES + [(L.DISTANT, 1), (L.DOME, 2)]


ORTHO = dict(width=64, height=64, sx=1.0, sy=1.0, cx=32.0, cy=32.0, ortho=True, near=0.0, far=1e6)


def core_rgb(samples, point, tangent=(1.0, 0.0, 0.0), **shadow):
    """The core's shading of a straight hair through ``point`` (kd 1, ks 0, white): sum over samples of
    radiance x falloff x sin(T, L), read at the hair's middle vertex."""
    t = np.asarray(tangent, np.float32)
    pts = np.stack([np.asarray(point, np.float32) - 0.1 * t, np.asarray(point, np.float32) + 0.1 * t])
    batch = hair_batch(pts, [2], 0, widths=np.float32([0.5]), shading=(1.0, 0.0, 1.0, 1, 1, 1, 1),
                       base_color=(1.0, 1.0, 1.0), **shadow)
    rb = _core.Ribbons()
    _core.tessellate_curve_strips(rb, batch, core_view(ORTHO), L.core_lights(samples), tess_options(), 0,
                                  np.float32([0.0, 0.5, 1.0]))
    return rb.arrays()["rgb"][1]


def test_the_cores_light_at_is_the_mirror_for_every_kind():
    point = np.array([0.4, -0.3, -6.0])
    t = np.array([0.6, 0.8, 0.0])
    for prim in (light("sphere", at=(1, 2, -2)), light("rect", at=(0, 1, -2), width=3.0), light("disk", at=(2, 0, -3)),
                 light("cylinder", at=(-1, 1, -5), length=4.0), light("distant"),
                 light("sphere", at=(1, 2, -2), cone_angle=45.0, cone_softness=0.7),
                 light("disk", at=(2, 0, -3), radius=2.0, focus=3.0, cone_angle=40.0, cone_softness=0.3)):
        samples = L.light_samples(prim, 0, np.eye(4))
        want = 0.0
        for s in samples:
            d, fall = L.direction_and_falloff(s, point[None, :])
            want += s["radiance"][0] * fall[0] * np.linalg.norm(np.cross(t, d[0]))
        assert want > 0 and core_rgb(samples, point, t)[0] == pytest.approx(want, rel=1e-4), prim.kind


def test_shadow_enable_false_leaves_its_samples_unshadowed():
    # a baked hair deep in the volume: the sphere model darkens every light towards which it is enabled
    shadowed = dict(ss_normal=np.float32([[0, 0, -1]] * 2), ss_depth=np.float32([1.0, 1.0]), ss_scale=5.0)
    on = L.light_samples(light("sphere", at=(0, 0, 0)), 0, np.eye(4))
    off = L.light_samples(light("sphere", at=(0, 0, 0), shadow=False), 0, np.eye(4))
    assert all(s["shadow"] for s in on) and not any(s["shadow"] for s in off)
    point = [0.0, 0.0, -5.0]
    free = core_rgb(on, point)
    assert core_rgb(on, point, **shadowed)[0] < 0.1 * free[0]
    np.testing.assert_allclose(core_rgb(off, point, **shadowed), free, rtol=1e-6)
    dome_off = L.light_samples(light("dome", shadow=False), 0, np.eye(4))
    np.testing.assert_allclose(core_rgb(dome_off, point, **shadowed), core_rgb(dome_off, point), rtol=1e-6)


# -- the reader ---------------------------------------------------------------------------------------

def _stage(tmp_path, build):
    path = tmp_path / "lights.usda"
    stage = Usd.Stage.CreateNew(str(path))
    build(stage)
    stage.GetRootLayer().Save()
    diag = Diagnostics(echo=False)
    return build_scene(str(path), diagnostics=diag), diag, str(path)


def test_reader_takes_colour_temperature_exposure_shadow_and_the_shapes(tmp_path):
    def build(stage):
        s = UsdLux.SphereLight.Define(stage, "/L/Bulb")
        s.CreateEnableColorTemperatureAttr(True)
        s.CreateColorTemperatureAttr(3200.0)
        s.CreateColorAttr(Gf.Vec3f(1.0, 0.5, 1.0))
        s.CreateExposureAttr(1.0)
        s.CreateTreatAsPointAttr(True)
        c = UsdLux.CylinderLight.Define(stage, "/L/Tube")
        c.CreateLengthAttr(4.0)
        UsdLux.ShadowAPI.Apply(c.GetPrim()).CreateShadowEnableAttr(False)
        shaping = UsdLux.ShapingAPI.Apply(UsdLux.DiskLight.Define(stage, "/L/Spot").GetPrim())
        shaping.CreateShapingConeAngleAttr(35.0)
        shaping.CreateShapingConeSoftnessAttr(1.5)
        shaping.CreateShapingFocusAttr(2.0)
        d = UsdLux.DomeLight.Define(stage, "/L/Sky")
        d.CreateTextureFormatAttr("latlong")

    scene, diag, _ = _stage(tmp_path, build)
    got = {li.path: li for li in scene.lights()}
    bulb, tube = got["/L/Bulb"], got["/L/Tube"]
    want = np.array(UsdLux.BlackbodyTemperatureAsRgb(3200.0)) * [1.0, 0.5, 1.0]
    np.testing.assert_allclose(bulb.color, want, rtol=1e-6)
    np.testing.assert_allclose(bulb.radiance, 2.0 * want, rtol=1e-6)
    assert bulb.treat_as_point and bulb.shadow
    assert tube.length == 4.0 and not tube.shadow and tube.cone_angle is None and tube.focus == 0.0
    spot = got["/L/Spot"]
    assert (spot.cone_angle, spot.cone_softness, spot.focus) == (35.0, 1.0, 2.0)  # softness clamped to 1
    assert got["/L/Sky"].texture == "" and got["/L/Sky"].texture_format == "latlong"
    assert diag.lines == []


def test_bad_light_attributes_warn_once_naming_file_and_prim(tmp_path):
    def build(stage):
        UsdLux.SphereLight.Define(stage, "/L/Negative").CreateRadiusAttr(-1.0)
        UsdLux.RectLight.Define(stage, "/L/Flat").CreateWidthAttr(float("nan"))
        UsdLux.DomeLight.Define(stage, "/L/Missing").CreateTextureFileAttr(Sdf.AssetPath("./nowhere.exr"))
        UsdLux.DomeLight.Define(stage, "/L/Ball").CreateTextureFormatAttr("mirroredBall")
        UsdLux.DistantLight.Define(stage, "/L/Fine")

    (tmp_path / "ball.exr").write_bytes(b"not an image")

    def build_all(stage):
        build(stage)
        stage.GetPrimAtPath("/L/Ball").GetAttribute("inputs:texture:file").Set(Sdf.AssetPath("./ball.exr"))
        UsdLux.DomeLight.Define(stage, "/L/Junk").CreateTextureFileAttr(Sdf.AssetPath("./ball.exr"))

    scene, diag, path = _stage(tmp_path, build_all)
    got = {li.path: li for li in scene.lights()}
    assert sorted(got) == ["/L/Ball", "/L/Fine", "/L/Junk", "/L/Missing"]  # the two bad shapes skipped
    assert all(got[p].texture == "" for p in ("/L/Ball", "/L/Junk", "/L/Missing"))  # constant domes
    assert len(diag.lines) == 5
    for prim, words in [("/L/Negative", "inputs:radius -1"), ("/L/Flat", "inputs:width nan"),
                        ("/L/Missing", "'./nowhere.exr' not found"), ("/L/Ball", "format 'mirroredBall'"),
                        ("/L/Junk", "cannot be read")]:
        line = [ln for ln in diag.lines if f": {prim}:" in ln]
        assert len(line) == 1 and path in line[0] and words in line[0], (prim, diag.lines)
    samples = L.camera_space_lights(scene.lights(), np.eye(4))  # and they draw
    assert len(samples) == 4


def test_the_lights_sample_stage_has_every_kind(tmp_path):
    from pathlib import Path

    stage = Path(__file__).resolve().parent.parent / "sample_stages" / "lights.usda"
    diag = Diagnostics(echo=False)
    lights = build_scene(str(stage), diagnostics=diag).lights()
    assert sorted(li.kind for li in lights) == sorted(L.LIGHT_CODES)
    assert diag.lines == []
    dome = next(li for li in lights if li.kind == "dome")
    assert dome.texture.endswith("sky_latlong.hdr")
    samples = L.camera_space_lights(lights, np.eye(4))
    assert len({s["group"] for s in samples}) == 6
    assert not any(s["shadow"] for s in samples if s["path"].endswith("Panel"))
