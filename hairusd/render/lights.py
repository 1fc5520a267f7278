"""Lights: every UsdLux light as the few light samples the core shades with (the delegate's sync_lights).

Each authored light (hairusd/prims.py LightPrim, world space) becomes a small set of camera-space samples
(the core's LightParams, src/common/records.hpp), all with the light's ``group`` (its index among the drawn
lights, the key light first: group 0's transmittance is the key-light AOV and the per-light shadow maps are
per group). The quantities follow UsdLux (OpenUSD's usdLux schema and its reference implementation):

- emission L = colour x colorTemperature's blackbody colour x intensity x 2^exposure (LightPrim.radiance);
- ``normalize`` divides L by the light's world-space emitting surface area (sphere 4 pi r^2, rect w h, disk
  pi r^2, cylinder's lateral surface 2 pi r l), so that its power does not change with its size (the
  samples' projected area carries the ratio);
- sphere: AREA_SAMPLES isotropic points on a shell of half its radius, each carrying 1/AREA_SAMPLES of its
  projected area pi r^2 (so its irradiance at distance d is L pi r^2 / d^2 in the point limit);
  ``treatAsPoint``: one sample at its centre with the same power;
- rect / disk: AREA_SAMPLES points stratified over the surface (a grid; two equal-area rings), one-sided,
  emitting along the light's -Z with the cosine at the emitter;
- cylinder: AREA_SAMPLES points along its X axis, projected area 2 r l sin(angle to the axis) (the
  lateral surface; the caps are not counted);
- an area light small from what it lights (its samples' spread under POINT_LIKE_ANGLE, 0.1 rad, seen from the nearest
  point of the hair and meshes' world box) is one sample at its centre with all of its power;
- shaping (ShapingAPI, sphere/rect/disk): the cone where its angle is authored, softened by
  cone:softness, and rect/disk focus as |cos|^focus (the core's light_at; see ``shaping``);
- distant: one direction, the light's +Z, L read as the illuminance it gives a surface facing it (the
  renderer's convention since its first light; angle does not scale it). One direction is enough for the
  ``angle`` (0.53 degrees by default): every shading lobe and shadow-map texel is far wider than the cone;
- dome: without a texture, one ambient sample of radiance L. With ``texture:file`` (latlong, read with
  OpenImageIO; ``automatic`` reads as latlong): the map's constant floor (its least value per channel)
  stays the ambient term, unshadowed by direction, and the rest is median-cut (Debevec 2005) into
  DOME_SAMPLES regions of equal energy, each a distant sample at its energy centroid carrying its
  region's integral. The light's transform orients the map (+Y up, Storm's latlong layout).

Units: the core's dome term is the Lambertian response to a constant dome (a constant radiance L gives
L), i.e. irradiance / pi; a textured dome's distant samples carry their region's integral of L over solid
angle divided by pi, so that samples + ambient integrate to the texture's irradiance / pi for every
normal (tests/test_lights.py).
"""
from __future__ import annotations

import functools
import math
import os

import numpy as np

from hairusd import _core
from hairusd.errors import InputError
from hairusd.prims import LightPrim

LIGHT_CODES = {"distant": 0, "sphere": 1, "rect": 2, "disk": 3, "dome": 4, "cylinder": 5}
DISTANT, SPHERE, RECT, DISK, DOME, CYLINDER = range(6)
AREA_SAMPLES = 8  # per sphere / rect / disk / cylinder light
# an area light whose extent seen from the nearest point of what it lights subtends less than this (radians,
# half-angle) is one sample at its centre with all of its power: a third of the R lobe's longitudinal spread
# at the default roughness (0.29 rad), and a sphere's irradiance outside it is the point's exactly, so that
# the samples would change a highlight's shape little and cost a light evaluation each
POINT_LIKE_ANGLE = 0.1
DOME_SAMPLES = 16  # shadowed directions of a textured dome (a power of two: median cut halves regions)
DOME_MAP_WIDTH = 256  # a dome texture is box-filtered down to at most this many columns before the cut
SPHERE_SHELL = 0.5  # a sphere light's samples lie on a shell of this fraction of its radius
CONE_HARD = 1e-6  # the cosine range of a hard cone edge (softness 0)
# an unshaped sample's shaping (the core's smoothstep of (c + 3) x 1 is 1 for every cosine c) and the
# rest of a sample's fields where a caller's record leaves them out
UNSHAPED = dict(cone_lo=-3.0, cone_scale=1.0, focus=0.0)
SAMPLE_DEFAULTS = dict(group=0, shadow=True, **UNSHAPED)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def _scales(m: np.ndarray) -> np.ndarray:
    """The lengths of the light's local X, Y, Z axes in world space (its transform's scale)."""
    return np.linalg.norm(m[:3, :3], axis=1)


def shaping(light: LightPrim) -> tuple[float, float, float]:
    """(cone_lo, cone_scale, focus) of the core's shaping: the cone is a smoothstep in the cosine c of
    the angle off the emission axis, from cos(angle) (0) to cos(angle x (1 - softness)) (1): UsdLux's
    smoothstep in the angle itself, taken in its cosine (the same ends, the same hard cut at softness
    0); focus multiplies by |c|^focus. Unshaped: (-3, 1, 0), i.e. 1 everywhere."""
    if light.cone_angle is None:
        return UNSHAPED["cone_lo"], UNSHAPED["cone_scale"], float(light.focus)
    lo = math.cos(math.radians(light.cone_angle))
    hi = math.cos(math.radians(light.cone_angle * (1.0 - light.cone_softness)))
    return lo, 1.0 / max(hi - lo, CONE_HARD), float(light.focus)


def _sample(kind: int, direction, position, radiance, area: float, group: int, light: LightPrim) -> dict:
    cone_lo, cone_scale, focus = shaping(light) if kind in (SPHERE, RECT, DISK) else tuple(UNSHAPED.values())
    return dict(kind=kind, direction=[float(v) for v in direction], position=[float(v) for v in position],
                radiance=[float(v) for v in radiance], area=float(area), group=int(group), shadow=bool(light.shadow),
                cone_lo=cone_lo, cone_scale=cone_scale, focus=focus, path=light.path)


def _rect_points(width: float, height: float) -> np.ndarray:
    """(AREA_SAMPLES, 3) cell centres of a grid over the rect (more cells along its longer side)."""
    nx = 4 if width >= height else 2
    ny = AREA_SAMPLES // nx
    x = (np.arange(nx) + 0.5) / nx - 0.5
    y = (np.arange(ny) + 0.5) / ny - 0.5
    gx, gy = np.meshgrid(x * width, y * height, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), np.zeros(nx * ny)], axis=1)


def _disk_points(radius: float) -> np.ndarray:
    """(AREA_SAMPLES, 3): two equal-area rings of AREA_SAMPLES / 2, at their area-median radii, the outer
    turned half a step."""
    per = AREA_SAMPLES // 2
    out = []
    for ring in range(2):
        r = radius * np.sqrt((ring + 0.5) / 2.0)
        phi = 2.0 * np.pi * (np.arange(per) + 0.5 * ring) / per
        out.append(np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros(per)], axis=1))
    return np.concatenate(out)


def _sphere_points(radius: float) -> np.ndarray:
    """(AREA_SAMPLES, 3) Fibonacci points on a shell of SPHERE_SHELL x radius."""
    k = np.arange(AREA_SAMPLES) + 0.5
    z = 1.0 - 2.0 * k / AREA_SAMPLES
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * np.arange(AREA_SAMPLES)
    return SPHERE_SHELL * radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def emitter_samples(light: LightPrim) -> tuple[int, np.ndarray, np.ndarray, float]:
    """An area light's samples in its own space: (kind, local points (K, 3), local axis, each sample's
    projected area). World-space sizes: the transform's scale counts. With ``normalize`` the area is
    divided by the emitting surface's (the ratio taken in closed form, so that a zero size is its limit)."""
    sx, sy, sz = _scales(light.to_world)
    n = AREA_SAMPLES
    if light.kind == "sphere":
        r = light.radius * float(np.cbrt(abs(sx * sy * sz)))  # a non-uniform scale reads as its mean
        area = 0.25 if light.normalize else np.pi * r * r  # projected pi r^2 over the surface 4 pi r^2
        if light.treat_as_point:
            return SPHERE, np.zeros((1, 3)), np.array([0.0, 0.0, -1.0]), area
        return SPHERE, _sphere_points(light.radius), np.array([0.0, 0.0, -1.0]), area / n
    if light.kind == "rect":
        area = 1.0 if light.normalize else light.width * light.height * sx * sy
        return RECT, _rect_points(light.width, light.height), np.array([0.0, 0.0, -1.0]), area / n
    if light.kind == "disk":
        area = 1.0 if light.normalize else np.pi * light.radius ** 2 * sx * sy
        return DISK, _disk_points(light.radius), np.array([0.0, 0.0, -1.0]), area / n
    if light.kind == "cylinder":
        r, length = light.radius * 0.5 * (sy + sz), light.length * sx
        area = 1.0 / np.pi if light.normalize else 2.0 * r * length  # projected 2 r l over the surface 2 pi r l
        x = light.length * ((np.arange(n) + 0.5) / n - 0.5)
        return CYLINDER, np.stack([x, np.zeros(n), np.zeros(n)], axis=1), np.array([1.0, 0.0, 0.0]), area / n
    raise ValueError(f"{light.path}: {light.kind} is not an area light")


def point_like(world_pts: np.ndarray, bound: tuple[np.ndarray, np.ndarray] | None) -> bool:
    """True when samples at world_pts (K, 3) span less than POINT_LIKE_ANGLE seen from the nearest point of
    the world box ``bound`` (lo, hi) outside them; False without a bound or from inside it."""
    if bound is None or len(world_pts) < 2:
        return False
    centre = world_pts.mean(axis=0)
    extent = float(np.linalg.norm(world_pts - centre, axis=1).max())
    nearest = np.clip(centre, bound[0], bound[1])
    distance = float(np.linalg.norm(centre - nearest))
    return distance > 0.0 and extent < POINT_LIKE_ANGLE * distance


def light_samples(light: LightPrim, group: int, to_camera: np.ndarray,
                  bound: tuple[np.ndarray, np.ndarray] | None = None) -> list[dict]:
    """One authored light's samples in the space ``to_camera`` (4x4, row vectors) maps world to; an area
    light that is point-like from the world box ``bound`` (what it lights) is one sample."""
    l2c = light.to_world @ to_camera
    if light.kind == "distant":
        return [_sample(DISTANT, _unit(l2c[2, :3]), l2c[3, :3], light.radiance, 1.0, group, light)]
    if light.kind == "dome":
        return dome_samples(light, group, l2c)
    kind, pts, axis, area = emitter_samples(light)
    if point_like(pts @ light.to_world[:3, :3] + light.to_world[3, :3], bound):
        pts, area = pts.mean(axis=0, keepdims=True), area * len(pts)
    world_pts = pts @ l2c[:3, :3] + l2c[3, :3]
    direction = _unit(axis @ l2c[:3, :3])
    return [_sample(kind, direction, p, light.radiance, area, group, light) for p in world_pts]


# ---- the dome -------------------------------------------------------------------------------------

def latlong_directions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) each texel's centre direction in the dome's space and (H,) the solid angle of a texel
    of each row. Storm's latlong layout: row 0 at +Y, u = (atan2(z, x) + pi/2) / 2 pi."""
    theta = np.pi * (np.arange(height) + 0.5) / height
    phi = 2.0 * np.pi * (np.arange(width) + 0.5) / width - 0.5 * np.pi
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack([st * np.cos(phi)[None, :], np.broadcast_to(ct, (height, width)), st * np.sin(phi)[None, :]], axis=2)
    band = np.cos(np.pi * np.arange(height) / height) - np.cos(np.pi * (np.arange(height) + 1) / height)
    return d, band * 2.0 * np.pi / width


@functools.lru_cache(maxsize=8)
def _read_map(path: str, mtime: float, size: int) -> np.ndarray:
    """(H, W, 3) float64 linear RGB of a dome texture, box-filtered to at most DOME_MAP_WIDTH columns."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(path)
    pixels = buf.get_pixels(oiio.FLOAT) if not buf.has_error else None
    if pixels is None or pixels.ndim != 3:
        raise InputError(f"{path}: cannot read as an image ({buf.geterror() or 'no pixels'})")
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    rgb = np.nan_to_num(np.asarray(rgb, np.float64), nan=0.0, posinf=0.0, neginf=0.0).clip(0.0, None)
    f = 1
    while rgb.shape[1] // f > DOME_MAP_WIDTH and rgb.shape[0] // (2 * f) >= 1:
        f *= 2
    h, w = rgb.shape[0] // f, rgb.shape[1] // f
    return rgb[: h * f, : w * f].reshape(h, f, w, f, 3).mean(axis=(1, 3))


def dome_map(path: str) -> np.ndarray:
    st = os.stat(path)
    return _read_map(path, st.st_mtime, st.st_size)


def _halves(energy: np.ndarray, box, sin_row: np.ndarray):
    """The box (r0, r1, c0, c1) cut at its energy median across its longer side (its width counted at the
    sine of its widest latitude), or None when it is a single texel."""
    r0, r1, c0, c1 = box
    rows, cols = r1 - r0, c1 - c0
    if rows < 2 and cols < 2:
        return None
    if cols < 2 or (rows >= 2 and rows >= cols * float(sin_row[r0:r1].max())):
        cum = np.cumsum(energy[r0:r1, c0:c1].sum(axis=1))
        k = int(np.clip(np.searchsorted(cum, 0.5 * cum[-1]) + 1, 1, rows - 1))
        return (r0, r0 + k, c0, c1), (r0 + k, r1, c0, c1)
    cum = np.cumsum(energy[r0:r1, c0:c1].sum(axis=0))
    k = int(np.clip(np.searchsorted(cum, 0.5 * cum[-1]) + 1, 1, cols - 1))
    return (r0, r1, c0, c0 + k), (r0, r1, c0 + k, c1)


def median_cut(energy: np.ndarray, regions: int) -> list[tuple[slice, slice]]:
    """Split the (H, W) energy map into ``regions`` rectangles (fewer only when the map has fewer
    texels), each cut at its energy median across its longer side (Debevec 2005); the region with the
    most energy is cut next, so that the regions end with about equal energy."""
    h, w = energy.shape
    sin_row = np.sin(np.pi * (np.arange(h) + 0.5) / h)
    boxes = [(0, h, 0, w)]
    total = lambda b: float(energy[b[0]:b[1], b[2]:b[3]].sum())  # noqa: E731
    while len(boxes) < regions:
        order = sorted(range(len(boxes)), key=lambda i: -total(boxes[i]))
        for i in order:
            halves = _halves(energy, boxes[i], sin_row)
            if halves is not None:
                boxes[i:i + 1] = list(halves)
                break
        else:
            break
    return [(slice(r0, r1), slice(c0, c1)) for r0, r1, c0, c1 in boxes]


def dome_decomposition(rgb: np.ndarray, regions: int = DOME_SAMPLES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A latlong map of radiance (H, W, 3) as (directions (K, 3) in the dome's space, their integrals of
    radiance over solid angle (K, 3), the constant ambient radiance (3,)): ambient x 4 pi + the integrals
    = the map's integral exactly."""
    h, w, _ = rgb.shape
    dirs, texel = latlong_directions(h, w)
    ambient = rgb.reshape(-1, 3).min(axis=0)
    rest = (rgb - ambient) * texel[:, None, None]  # each texel's integral above the floor
    energy = rest @ np.array([0.2126, 0.7152, 0.0722])
    out_d, out_e = [], []
    for rs, cs in median_cut(energy, regions):
        e = rest[rs, cs].reshape(-1, 3)
        wgt = energy[rs, cs].reshape(-1)
        if not e.any():
            continue
        centroid = (dirs[rs, cs].reshape(-1, 3) * (wgt if wgt.sum() > 0 else np.ones_like(wgt))[:, None]).sum(axis=0)
        out_d.append(_unit(centroid))
        out_e.append(e.sum(axis=0))
    return np.reshape(out_d, (-1, 3)), np.reshape(out_e, (-1, 3)), ambient


def dome_samples(light: LightPrim, group: int, l2c: np.ndarray) -> list[dict]:
    """A dome's samples: one ambient sample, and the texture's median-cut directions when it has one."""
    if not light.texture:
        return [_sample(DOME, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], light.radiance, 1.0, group, light)]
    dirs, integrals, ambient = dome_decomposition(dome_map(light.texture))
    tint = light.radiance  # colour x intensity x 2^exposure multiplies the map
    out = [_sample(DOME, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], ambient * tint, 1.0, group, light)]
    rot = l2c[:3, :3]
    for d, e in zip(dirs, integrals):
        out.append(_sample(DISTANT, _unit(d @ rot), [0.0, 0.0, 0.0], e * tint / np.pi, 1.0, group, light))
    return out


# ---- all lights, for the core and the meshes ----------------------------------------------------

def camera_space_lights(lights: list[LightPrim], to_camera: np.ndarray,
                        bound: tuple[np.ndarray, np.ndarray] | None = None) -> list[dict]:
    """Every drawable light's samples in camera space, grouped: the non-dome lights first in authored
    order (group 0 is the key), then the domes; ``bound``: the world box of what they light (area lights
    point-like from it are one sample)."""
    drawn = [li for li in lights if li.kind in LIGHT_CODES]
    ordered = [li for li in drawn if li.kind != "dome"] + [li for li in drawn if li.kind == "dome"]
    out = []
    for group, light in enumerate(ordered):
        out += light_samples(light, group, to_camera, bound)
    return out


def core_lights(lights: list[dict]) -> list[_core.Light]:
    """camera_space_lights' records as the core's typed lights."""
    fields = ("kind", "direction", "position", "radiance", "area", *SAMPLE_DEFAULTS)
    return [_core.Light(**{k: v for k, v in {**SAMPLE_DEFAULTS, **li}.items() if k in fields}) for li in lights]


def direction_and_falloff(sample: dict, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) unit directions from ``points`` to a non-dome sample and (N,) its falloff there, as the
    core's light_at computes them (src/shading/light_at.hpp), in numpy: the closed forms the tests check
    the core against."""
    axis = np.asarray(sample["direction"], np.float64)
    if sample["kind"] == DISTANT:
        return np.broadcast_to(axis, points.shape), np.ones(len(points))
    to_light = np.asarray(sample["position"]) - points
    d2 = np.maximum((to_light ** 2).sum(axis=1), 1e-12)
    L = to_light / np.sqrt(d2)[:, None]
    fall = sample["area"] / d2
    c = -(L @ axis)  # the cosine off the emission axis
    if sample["kind"] in (RECT, DISK):
        fall = fall * np.maximum(0.0, c)
    elif sample["kind"] == CYLINDER:
        fall = fall * np.sqrt(np.maximum(0.0, 1.0 - c * c))
    shape = {**UNSHAPED, **sample}
    t = np.clip((c - shape["cone_lo"]) * shape["cone_scale"], 0.0, 1.0)
    focus = shape["focus"]
    shaped = t * t * (3.0 - 2.0 * t) * (np.maximum(np.abs(c), 1e-30) ** focus if focus > 0 else 1.0)
    return L, fall * shaped
